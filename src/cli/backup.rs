//! `exemplar backup`: a consistent copy of the study database, taken while
//! the server runs (SQLite's `VACUUM INTO` reads one snapshot of the WAL
//! database and writes a compact, self-contained file), with the key files
//! beside it so that the copy can be restored whole.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use super::UsageError;

#[derive(Args, Debug)]
pub struct BackupArgs {
    /// The study's SQLite database.
    #[arg(long, env = "EXEMPLAR_DB", default_value = "./data/exemplar.db")]
    pub db: PathBuf,
    /// The backup file to write (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Also copy the worker-id key (`worker-id.key` beside the database, or
    /// this file): without it, returning workers are not recognised after a
    /// restore. It is written beside the backup as `<out>.worker-id.key`.
    #[arg(long, env = "EXEMPLAR_WORKER_KEY_FILE")]
    pub worker_key_file: Option<PathBuf>,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: BackupArgs) -> anyhow::Result<()> {
    let out_text = check_out(&args.out)?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let started = std::time::Instant::now();
    let (participants, answers) = runtime.block_on(copy_and_check(&args, &out_text))?;
    let key_copy = copy_worker_key(&args)?;
    let bytes = std::fs::metadata(&args.out)?.len();
    // For `exemplar preflight` (is the last backup recent?). A database
    // directory this user cannot write is no reason to fail the backup.
    let record = crate::store::BackupRecord {
        at_ms: crate::store::now_ms(),
        file: std::path::absolute(&args.out).unwrap_or_else(|_| args.out.clone()),
        bytes,
        participants,
    };
    if let Err(e) = record.write(&args.db) {
        eprintln!(
            "warning: could not record the backup beside the database ({}): {e}",
            crate::store::BackupRecord::path_for(&args.db).display()
        );
    }
    let report = serde_json::json!({
        "backup": args.out,
        "bytes": bytes,
        "participants": participants,
        "test_answers": answers,
        "worker_key": key_copy,
        "seconds": started.elapsed().as_secs_f64(),
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "backed up {} ({} participants, {} test answers) to {}{}",
            args.db.display(),
            participants,
            answers,
            args.out.display(),
            key_copy
                .map(|k| format!("; worker-id key to {}", k.display()))
                .unwrap_or_else(|| "; no worker-id key found beside the database".into())
        );
    }
    Ok(())
}

/// `--out` as text for SQLite, once it is known to be new and its
/// directory exists.
fn check_out(out: &Path) -> anyhow::Result<String> {
    if out.exists() {
        return Err(UsageError(format!(
            "--out {} exists already: choose a new file (a backup never overwrites)",
            out.display()
        ))
        .into());
    }
    let out_text = out
        .to_str()
        .ok_or_else(|| UsageError(format!("--out {out:?} is not valid UTF-8")))?
        .to_string();
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| {
            UsageError(format!(
                "--out {}: cannot create its directory {} ({e}): choose a writable place",
                out.display(),
                dir.display()
            ))
        })?;
    }
    Ok(out_text)
}

/// Writes the copy with `VACUUM INTO` and checks it: it opens, passes
/// SQLite's integrity check, and holds the rows. Returns its participants
/// and test answers.
async fn copy_and_check(args: &BackupArgs, out_text: &str) -> anyhow::Result<(i64, i64)> {
    let pool = crate::store::open_read_only(&args.db)
        .await
        .map_err(|e| UsageError(format!("{e:#}")))?;
    sqlx::query("VACUUM INTO ?")
        .bind(out_text)
        .execute(&pool)
        .await
        .with_context(|| format!("writing the backup {}", args.out.display()))?;
    pool.close().await;
    let copy = crate::store::open_read_only(&args.out).await?;
    let (ok,): (String,) = sqlx::query_as("PRAGMA integrity_check")
        .fetch_one(&copy)
        .await?;
    anyhow::ensure!(
        ok == "ok",
        "the backup fails SQLite's integrity check: {ok}"
    );
    let counts = crate::store::table_counts(&copy).await?;
    copy.close().await;
    Ok((counts.participants, counts.test_answers))
}

/// Copies the worker-id key, where there is one, beside the backup as
/// `<out>.worker-id.key`; returns where to.
fn copy_worker_key(args: &BackupArgs) -> anyhow::Result<Option<PathBuf>> {
    let key = args.worker_key_file.clone().unwrap_or_else(|| {
        args.db
            .parent()
            .map(|p| p.join("worker-id.key"))
            .unwrap_or_else(|| PathBuf::from("worker-id.key"))
    });
    if !key.is_file() {
        return Ok(None);
    }
    let mut name = args.out.clone().into_os_string();
    name.push(".worker-id.key");
    let dest = PathBuf::from(name);
    let bytes = std::fs::read(&key).with_context(|| format!("reading {}", key.display()))?;
    crate::config::write_private(&dest, &bytes)
        .with_context(|| format!("writing {}", dest.display()))?;
    Ok(Some(dest))
}
