//! Start-up checks of what the database needs around it: a writable file
//! and folder, and the worker-id key its worker hashes were made with.
//! Each failure is a [`StartupRefusal`] naming the path and what to do
//! (`exemplar serve` exits 2 on one), rather than a server that starts and
//! then fails every write, or silently stops recognising returning
//! workers. The checks are also what `exemplar preflight` can call.

use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use sqlx::SqlitePool;

/// The server cannot start as configured; the message names the path.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct StartupRefusal(pub String);

fn why(e: &std::io::Error) -> String {
    match e.kind() {
        ErrorKind::ReadOnlyFilesystem => format!("the file system is read-only: {e}"),
        ErrorKind::PermissionDenied => format!("permission denied: {e}"),
        _ => e.to_string(),
    }
}

/// The database's folder (`.` for a bare file name).
pub fn folder_of(db: &Path) -> PathBuf {
    db.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf()
}

/// Checks that the database at `db` can be written: its folder exists (or
/// is created) and takes new files (SQLite keeps its `-wal` and `-shm`
/// files beside the database), and the database and those files, where
/// they exist, open for writing. Creates the folder; nothing else is left
/// behind.
pub fn check_writable(db: &Path) -> Result<(), StartupRefusal> {
    let dir = folder_of(db);
    std::fs::create_dir_all(&dir).map_err(|e| {
        StartupRefusal(format!(
            "cannot create the database's folder {} ({}); create it, or give --db (EXEMPLAR_DB) a path in a writable folder",
            dir.display(),
            why(&e)
        ))
    })?;
    if let Err(e) = crate::writable::probe(&dir) {
        return Err(StartupRefusal(format!(
            "the database's folder {} is read-only ({}): SQLite keeps the database's -wal and -shm files beside it, so the folder must be writable; make it writable, or give --db (EXEMPLAR_DB) a path in a writable folder",
            dir.display(),
            why(&e)
        )));
    }
    for suffix in ["", "-wal", "-shm"] {
        let file = PathBuf::from(format!("{}{suffix}", db.display()));
        match std::fs::OpenOptions::new().write(true).open(&file) {
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::NotFound => {}
            Err(e) => {
                return Err(StartupRefusal(format!(
                    "the database file {} is read-only ({}); make it writable for the server's user (and its -wal and -shm files), or copy it to a writable place and give that to --db",
                    file.display(),
                    why(&e)
                )));
            }
        }
    }
    Ok(())
}

/// The fingerprint of the worker-id key recorded in the database, if any
/// (none in a database from before the `worker_key` table, read without
/// migrating it).
pub async fn worker_key_fingerprint(pool: &SqlitePool) -> sqlx::Result<Option<String>> {
    let (table,): (i64,) = sqlx::query_as(
        "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'worker_key')",
    )
    .fetch_one(pool)
    .await?;
    if table == 0 {
        return Ok(None);
    }
    let row: Option<(String,)> = sqlx::query_as("SELECT fingerprint FROM worker_key WHERE id = 1")
        .fetch_optional(pool)
        .await?;
    Ok(row.map(|(f,)| f))
}

/// Records the worker-id key's fingerprint (the first start, or the first
/// since the table exists).
pub async fn record_worker_key_fingerprint(
    pool: &SqlitePool,
    fingerprint: &str,
    now_ms: i64,
) -> sqlx::Result<()> {
    sqlx::query("INSERT INTO worker_key (id, fingerprint, recorded_at) VALUES (1, ?, ?)")
        .bind(fingerprint)
        .bind(now_ms)
        .execute(pool)
        .await?;
    Ok(())
}

/// Whether any participant was stored with a worker hash (made with
/// some key).
pub async fn has_worker_hashes(pool: &SqlitePool) -> sqlx::Result<bool> {
    let (n,): (i64,) =
        sqlx::query_as("SELECT EXISTS (SELECT 1 FROM participants WHERE worker_hash IS NOT NULL)")
            .fetch_one(pool)
            .await?;
    Ok(n == 1)
}
