//! Start-up checks that need the database and the files beside it. Each
//! refusal is a [`StartupRefusal`] naming the file (`exemplar serve` exits
//! 2), never a server that starts and then quietly misbehaves.

use std::path::Path;

use sqlx::SqlitePool;

use crate::config::Config;
use crate::store::checks::{self, StartupRefusal};

/// What [`check_worker_key`] found.
pub enum WorkerKey {
    /// The key file holds the key the database was made with.
    Matches(Vec<u8>),
    /// A key, and a database that has recorded none (its first start, or
    /// a database from before fingerprints): it is recorded at start-up.
    Unrecorded(Vec<u8>),
    /// No key file, and a database without worker ids: one is created at
    /// start-up.
    Missing,
}

/// Checks the worker-id key against the one this database's worker hashes
/// were made with (its fingerprint, recorded at the first start). Writes
/// nothing (for `preflight` too, on a read-only pool). An unreadable key,
/// a missing one where the database holds worker ids, or a different one
/// is a [`StartupRefusal`]: with another key, returning workers would not
/// be recognised and could take part twice.
pub async fn check_worker_key(pool: &SqlitePool, config: &Config) -> anyhow::Result<WorkerKey> {
    let path = config.worker_key_path();
    let recorded = checks::worker_key_fingerprint(pool).await?;
    let Some(key) = crate::config::read_key(&path).map_err(|e| unusable(&path, &e))? else {
        if recorded.is_some() || checks::has_worker_hashes(pool).await? {
            return Err(StartupRefusal(format!(
                "the worker-id key {} is missing, but the database {} holds worker ids hashed with a key: a new key would not recognise returning workers. Put back the key file that belongs to this database (`exemplar backup` copies it beside each backup as ….worker-id.key), or set worker_key_file (EXEMPLAR_WORKER_KEY_FILE) to where it is",
                path.display(),
                config.db.display()
            ))
            .into());
        }
        return Ok(WorkerKey::Missing);
    };
    match recorded {
        Some(r) if r != super::tokens::key_fingerprint(&key) => Err(StartupRefusal(format!(
            "the worker-id key {} is not the key the database {} was made with (it changed since an earlier start): returning workers would not be recognised. Put back the key file that belongs to this database (`exemplar backup` copies it beside each backup as ….worker-id.key)",
            path.display(),
            config.db.display()
        ))
        .into()),
        Some(_) => Ok(WorkerKey::Matches(key)),
        None => Ok(WorkerKey::Unrecorded(key)),
    }
}

/// The worker-id key for serving: checked ([`check_worker_key`]), created
/// for a database without worker ids, and its fingerprint recorded.
pub async fn worker_key(
    pool: &SqlitePool,
    config: &Config,
    now_ms: i64,
) -> anyhow::Result<Vec<u8>> {
    let key = match check_worker_key(pool, config).await? {
        WorkerKey::Matches(key) => return Ok(key),
        WorkerKey::Unrecorded(key) => key,
        WorkerKey::Missing => crate::config::create_key(&config.worker_key_path())?,
    };
    let fingerprint = super::tokens::key_fingerprint(&key);
    checks::record_worker_key_fingerprint(pool, &fingerprint, now_ms).await?;
    Ok(key)
}

fn unusable(path: &Path, e: &anyhow::Error) -> anyhow::Error {
    StartupRefusal(format!(
        "the worker-id key {} cannot be used ({e:#}); it must hold the hex key written at the first start (mode 0600, readable by the server's user)",
        path.display()
    ))
    .into()
}

/// Logs the test-only settings present: a configuration that makes the
/// server fail on purpose must not pass unnoticed.
pub fn warn_of_test_settings(config: &Config) {
    for setting in config.test_only_settings() {
        tracing::warn!(
            "the test-only setting {setting} is present: this configuration makes the server fail on purpose and is not for a live study (remove the [testing] section)"
        );
    }
}
