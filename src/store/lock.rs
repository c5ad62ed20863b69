//! One server per database: an exclusive lock on `<database>.lock` beside
//! the database, taken before the database is opened and held while the
//! server runs. Two servers on one database would each keep their own
//! participant cache and balance assignments without seeing the other's
//! (the second used to start and answer `/readyz` 200). The lock is the
//! operating system's (std's `File::try_lock`: `flock` on Unix), so it
//! goes with the process however that ends, a crash or SIGKILL included:
//! the file left behind never blocks the next start. The file holds the
//! holder's pid, for the refusal's message.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;

/// The lock of a database, held until dropped.
#[derive(Debug)]
pub struct DatabaseLock {
    _file: File,
    path: PathBuf,
}

/// Another process holds the database's lock.
#[derive(Debug, thiserror::Error)]
#[error(
    "the database {db} is in use by another exemplar server ({holder}; lock file {lock}): stop that one first, or give this one another --db"
)]
pub struct DatabaseInUse {
    pub db: PathBuf,
    pub lock: PathBuf,
    /// "pid 1234", or why the pid is not known.
    pub holder: String,
}

/// `<database>.lock`, beside it.
pub fn lock_path(db: &Path) -> PathBuf {
    let mut name = db.file_name().unwrap_or_default().to_os_string();
    name.push(".lock");
    db.with_file_name(name)
}

impl DatabaseLock {
    /// Takes the lock of `db` (creating its directory and the lock file,
    /// not the database), or fails at once with [`DatabaseInUse`].
    pub fn acquire(db: &Path) -> anyhow::Result<DatabaseLock> {
        if let Some(dir) = db.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let path = lock_path(db);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening the lock file {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {
                file.set_len(0)?;
                file.rewind()?;
                writeln!(file, "{}", std::process::id())
                    .with_context(|| format!("writing {}", path.display()))?;
                Ok(DatabaseLock { _file: file, path })
            }
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let holder = match text.trim().parse::<u32>() {
                    Ok(pid) => format!("pid {pid}"),
                    Err(_) => "pid not yet written".to_string(),
                };
                Err(DatabaseInUse {
                    db: db.to_path_buf(),
                    lock: path,
                    holder,
                }
                .into())
            }
            Err(TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("locking {}", path.display()))
            }
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_a_database_is_refused_naming_it_and_the_holder() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("sub/exemplar.db");
        let first = DatabaseLock::acquire(&db).unwrap();
        assert_eq!(first.path(), dir.path().join("sub/exemplar.db.lock"));
        assert!(!db.exists(), "the lock does not create the database");
        let err = DatabaseLock::acquire(&db).unwrap_err();
        let in_use = err.downcast_ref::<DatabaseInUse>().expect("DatabaseInUse");
        assert_eq!(in_use.holder, format!("pid {}", std::process::id()));
        let msg = err.to_string();
        assert!(msg.contains(&db.display().to_string()), "{msg}");
        // Released with its holder; the file left behind does not matter.
        drop(first);
        let again = DatabaseLock::acquire(&db).unwrap();
        assert!(again.path().exists());
    }
}
