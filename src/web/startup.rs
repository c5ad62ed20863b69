//! Start-up checks that need the database and the files beside it. Each
//! refusal is a [`StartupRefusal`] naming the file (`exemplar serve` exits
//! 2), never a server that starts and then quietly misbehaves.

use std::path::Path;

use sqlx::SqlitePool;

use crate::config::Config;
use crate::store::checks::{self, StartupRefusal};

/// The worker-id key, checked against the one this database's worker
/// hashes were made with (its fingerprint, recorded at the first start).
/// A missing key is created only for a database that has no worker hashes
/// yet; an unreadable, missing or different one is refused: with another
/// key, returning workers would not be recognised and could take part
/// twice.
pub async fn worker_key(
    pool: &SqlitePool,
    config: &Config,
    now_ms: i64,
) -> anyhow::Result<Vec<u8>> {
    let path = config.worker_key_path();
    let recorded = checks::worker_key_fingerprint(pool).await?;
    let key = match crate::config::read_key(&path).map_err(|e| unusable(&path, &e))? {
        Some(key) => key,
        None if recorded.is_some() || checks::has_worker_hashes(pool).await? => {
            return Err(StartupRefusal(format!(
                "the worker-id key {} is missing, but the database {} holds worker ids hashed with a key: a new key would not recognise returning workers. Put back the key file that belongs to this database (`exemplar backup` copies it beside each backup as ….worker-id.key), or set worker_key_file (EXEMPLAR_WORKER_KEY_FILE) to where it is",
                path.display(),
                config.db.display()
            ))
            .into());
        }
        None => crate::config::create_key(&path)?,
    };
    let fingerprint = super::tokens::key_fingerprint(&key);
    match recorded {
        Some(r) if r != fingerprint => Err(StartupRefusal(format!(
            "the worker-id key {} is not the key the database {} was made with (it changed since an earlier start): returning workers would not be recognised. Put back the key file that belongs to this database (`exemplar backup` copies it beside each backup as ….worker-id.key)",
            path.display(),
            config.db.display()
        ))
        .into()),
        Some(_) => Ok(key),
        None => {
            checks::record_worker_key_fingerprint(pool, &fingerprint, now_ms).await?;
            Ok(key)
        }
    }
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
