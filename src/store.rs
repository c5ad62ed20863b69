//! The study's SQLite database: connection, embedded migrations, and every
//! query, each a named function. Writes that must see a consistent picture
//! (assignment, recording an answer and advancing the step) run inside one
//! `BEGIN IMMEDIATE` transaction, which takes SQLite's single write lock up
//! front so that read-then-write cannot race.

mod admin;
mod answers;
pub mod cache;
pub mod checks;
pub mod clock;
pub mod health;
mod lock;
mod participants;
mod reads;
mod types;
mod writer;

pub use admin::*;
pub use answers::*;
pub use lock::{DatabaseInUse, DatabaseLock, lock_path};
pub use participants::*;
pub use reads::*;
pub use writer::{InjectedFaults, MAX_GROUP, PROBE_EVERY, Writer};

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

/// The database's two pools. SQLite has one writer at a time; with many
/// writing connections, waiters sleep in SQLite's busy handler (in steps of
/// up to 100 ms). One writing connection instead queues writers fairly in
/// the async pool, while readers use WAL's concurrent snapshots.
#[derive(Debug, Clone)]
pub struct Pools {
    pub read: SqlitePool,
    pub write: SqlitePool,
}

impl Pools {
    pub async fn close(&self) {
        self.write.close().await;
        self.read.close().await;
    }
}

/// Bytes of the database file that connections map into memory.
const MMAP_SIZE: &str = "268435456";

/// How the server connects to its database (`exemplar preflight` opens it
/// the same way to check what the server would get).
pub fn connect_options(path: &Path) -> anyhow::Result<SqliteConnectOptions> {
    Ok(SqliteConnectOptions::from_str("sqlite://")?
        .filename(path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        // FULL: every commit is fsynced before the answer is acknowledged.
        // Under NORMAL with WAL a power cut can lose the last acknowledged
        // answers, which the study promises never to lose (docs/server.md:
        // what it costs).
        .synchronous(SqliteSynchronous::Full)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10))
        // Pages are read from a memory map, not copied by a system call each
        // (the admin side reads whole tables: benches/admin.rs).
        .pragma("mmap_size", MMAP_SIZE))
}

/// Opens (creating it and its directory on first run) the database in WAL
/// mode and runs the embedded migrations. A database or folder that
/// cannot be written is refused first ([`checks::check_writable`], which
/// creates a missing folder): SQLite would open it read-only and fail
/// every write later.
pub async fn connect(path: &Path) -> anyhow::Result<Pools> {
    use anyhow::Context;
    checks::check_writable(path)?;
    let options = connect_options(path)?;
    let write = SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(options.clone())
        .await
        .with_context(|| format!("opening the database {}", path.display()))?;
    sqlx::migrate!()
        .run(&write)
        .await
        .context("running the database migrations")?;
    let read = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options.read_only(true))
        .await
        .with_context(|| format!("opening the database {} for reading", path.display()))?;
    Ok(Pools { read, write })
}

/// Opens an existing database for reading only (no migrations, no writes):
/// for offline exports, also while a server is using it (WAL readers see a
/// consistent snapshot per transaction).
pub async fn open_read_only(path: &Path) -> anyhow::Result<SqlitePool> {
    use anyhow::Context;
    anyhow::ensure!(
        path.is_file(),
        "there is no database at {} (give the server's --db file)",
        path.display()
    );
    let options = SqliteConnectOptions::from_str("sqlite://")?
        .filename(path)
        .read_only(true)
        .busy_timeout(Duration::from_secs(10));
    SqlitePoolOptions::new()
        .max_connections(2)
        .connect_with(options)
        .await
        .with_context(|| format!("opening the database {} for reading", path.display()))
}

/// The study ids present in a database.
pub async fn study_ids(pool: &SqlitePool) -> sqlx::Result<Vec<String>> {
    let rows: Vec<(String,)> =
        sqlx::query_as("SELECT DISTINCT study_id FROM participants ORDER BY study_id")
            .fetch_all(pool)
            .await?;
    Ok(rows.into_iter().map(|(s,)| s).collect())
}

/// The newest time stored (a participant's last activity, an admin
/// session's start, a plan's installation, an audited action), or `i64::MIN` in an empty
/// database: the server's clock never starts before it (`store::clock`).
pub async fn newest_time_ms(pool: &SqlitePool) -> sqlx::Result<i64> {
    let (t,): (Option<i64>,) = sqlx::query_as(
        "SELECT MAX(t) FROM (SELECT MAX(last_active_at) AS t FROM participants
                             UNION ALL SELECT MAX(created_at) FROM admin_sessions
                             UNION ALL SELECT MAX(created_at) FROM plan_snapshots
                             UNION ALL SELECT MAX(at) FROM audit_log)",
    )
    .fetch_one(pool)
    .await?;
    Ok(t.unwrap_or(i64::MIN))
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// Row counts of every table, to check that a refused request changed nothing.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct TableCounts {
    pub participants: i64,
    pub step_events: i64,
    pub training_views: i64,
    pub test_answers: i64,
    pub control_answers: i64,
    pub demographics: i64,
    /// Sum of every participant's step number.
    pub steps: i64,
}

pub async fn table_counts(pool: &SqlitePool) -> sqlx::Result<TableCounts> {
    let row: (i64, i64, i64, i64, i64, i64, i64) = sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM participants), (SELECT COUNT(*) FROM step_events),
                (SELECT COUNT(*) FROM training_views), (SELECT COUNT(*) FROM test_answers),
                (SELECT COUNT(*) FROM control_answers), (SELECT COUNT(*) FROM demographics),
                (SELECT COALESCE(SUM(step), 0) FROM participants)",
    )
    .fetch_one(pool)
    .await?;
    Ok(TableCounts {
        participants: row.0,
        step_events: row.1,
        training_views: row.2,
        test_answers: row.3,
        control_answers: row.4,
        demographics: row.5,
        steps: row.6,
    })
}

/// What `exemplar backup` records of the last backup, beside the database
/// (`<db>.last-backup.json`), for `exemplar preflight` to judge its age.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BackupRecord {
    /// When the backup finished (ms since the epoch).
    pub at_ms: i64,
    pub file: std::path::PathBuf,
    pub bytes: u64,
    pub participants: i64,
}

impl BackupRecord {
    pub fn path_for(db: &Path) -> std::path::PathBuf {
        let mut name = db.as_os_str().to_owned();
        name.push(".last-backup.json");
        std::path::PathBuf::from(name)
    }

    /// The record beside `db`: None if no backup was recorded.
    pub fn read(db: &Path) -> anyhow::Result<Option<BackupRecord>> {
        use anyhow::Context;
        let path = Self::path_for(db);
        match std::fs::read(&path) {
            Ok(bytes) => Ok(Some(serde_json::from_slice(&bytes).with_context(|| {
                format!("{} is not a backup record", path.display())
            })?)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }

    /// Records this backup beside `db`.
    pub fn write(&self, db: &Path) -> std::io::Result<()> {
        let bytes = serde_json::to_vec_pretty(self).expect("a record serialises");
        crate::config::write_private(&Self::path_for(db), &bytes)
    }
}
