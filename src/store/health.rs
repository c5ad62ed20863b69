//! Whether the database takes writes. A write that fails because of the
//! machine (a full disk, a read-only file or folder, an I/O error, a lock
//! held beyond the busy timeout) is a *fault*, not a bug: the server
//! answers 503 and keeps going, `/readyz` turns 503 with the fault, the
//! dashboard shows it, and the log says it once a minute per kind, not
//! once per request. The writer's probe (`store::Writer`) ends a fault:
//! while one lasts it tries a small write that needs a new page every
//! half second, and the first that succeeds with no write failed in the
//! [`QUIET`] before it clears it.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde::Serialize;

/// What kind of fault a failed write met.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// SQLITE_FULL, or the operating system's "no space left".
    DiskFull,
    /// SQLITE_READONLY, or a read-only file system.
    ReadOnly,
    /// SQLITE_IOERR, SQLITE_CANTOPEN and other failures of the disk.
    Io,
    /// SQLITE_BUSY / SQLITE_LOCKED beyond the busy timeout, or no
    /// connection within the pool's timeout.
    Busy,
}

impl FaultKind {
    pub const ALL: [FaultKind; 4] = [
        FaultKind::DiskFull,
        FaultKind::ReadOnly,
        FaultKind::Io,
        FaultKind::Busy,
    ];

    /// The kind of fault `e` is, or None for an error that is not the
    /// machine's (a constraint, a bad query: a bug, answered 500).
    pub fn of(e: &sqlx::Error) -> Option<FaultKind> {
        match e {
            sqlx::Error::Database(d) => {
                // The extended result code; its low byte is the primary one.
                let code: i32 = d.code()?.parse().ok()?;
                match code & 0xff {
                    13 => Some(FaultKind::DiskFull),
                    8 => Some(FaultKind::ReadOnly),
                    10 | 14 => Some(FaultKind::Io),
                    5 | 6 => Some(FaultKind::Busy),
                    _ => None,
                }
            }
            sqlx::Error::Io(io) => Some(match io.kind() {
                std::io::ErrorKind::StorageFull => FaultKind::DiskFull,
                std::io::ErrorKind::ReadOnlyFilesystem => FaultKind::ReadOnly,
                _ => FaultKind::Io,
            }),
            sqlx::Error::PoolTimedOut => Some(FaultKind::Busy),
            _ => None,
        }
    }

    /// Its name in JSON (`/readyz`, the admin API).
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::DiskFull => "disk_full",
            FaultKind::ReadOnly => "read_only",
            FaultKind::Io => "io_error",
            FaultKind::Busy => "busy",
        }
    }

    /// What it means, in words.
    pub fn describe(self) -> &'static str {
        match self {
            FaultKind::DiskFull => "the disk holding the database is full",
            FaultKind::ReadOnly => "the database file or its folder is read-only",
            FaultKind::Io => "the disk holding the database reports input/output errors",
            FaultKind::Busy => "another program holds the database's write lock",
        }
    }

    /// What the experimenter can do about it.
    pub fn remedy(self) -> &'static str {
        match self {
            FaultKind::DiskFull => {
                "free space on the database's disk; the server resumes by itself"
            }
            FaultKind::ReadOnly => {
                "make the database file, its -wal and -shm files and their folder writable again (or remount the disk read-write); the server resumes by itself"
            }
            FaultKind::Io => {
                "check the disk (dmesg, SMART); the server resumes by itself when writes succeed, but take a backup first"
            }
            FaultKind::Busy => {
                "stop the other program writing to the database (a second server, an sqlite3 shell inside a transaction); the server resumes by itself"
            }
        }
    }
}

/// The fault now in force.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fault {
    pub kind: FaultKind,
    /// The first failed write of this fault (the server's clock, ms).
    pub since_ms: i64,
    /// SQLite's (or the system's) message of the latest failure.
    pub detail: String,
    /// Writes that failed since it began (the probe's not counted).
    pub failed_writes: u64,
}

/// How often one kind of log line may be written.
pub const LOG_EVERY: Duration = Duration::from_secs(60);

/// How long no write may have failed for a probe's success to end a fault.
/// On a real full disk the probe sometimes succeeds: in WAL mode it may
/// land in WAL space already allocated, while the writes that need the
/// disk to grow go on failing (a 24 MB tmpfs filled for 30 s showed
/// `/readyz` 200 twice in its first 1.5 s without this).
pub const QUIET: Duration = Duration::from_secs(1);

/// A line the caller should log (the limiter decided it may).
#[derive(Debug, Clone, PartialEq)]
pub enum LogLine {
    /// Writes fail; `suppressed` more failures of this kind since the
    /// previous line of it.
    Failing { fault: Fault, suppressed: u64 },
    /// A write succeeded again after `fault`; `episodes` faults ended since
    /// the previous line of this kind (more than one when faults come and go
    /// within a minute).
    Recovered {
        fault: Fault,
        after: Duration,
        episodes: u64,
    },
}

#[derive(Debug, Default)]
struct Window {
    last: Option<Instant>,
    suppressed: u64,
}

impl Window {
    /// Whether a line may be written at `now`; counts it as suppressed if not.
    fn admit(&mut self, now: Instant) -> Option<u64> {
        match self.last {
            Some(last) if now.saturating_duration_since(last) < LOG_EVERY => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now);
                Some(std::mem::take(&mut self.suppressed))
            }
        }
    }
}

#[derive(Debug, Default)]
struct State {
    fault: Option<(Fault, Instant)>,
    /// The latest failed write (a participant's or the probe's).
    last_failure: Option<Instant>,
    failing: HashMap<FaultKind, Window>,
    recovered: Window,
}

/// The database's write health, shared by the writer (which reports every
/// write), the web layer (which reports faults it meets elsewhere, e.g. an
/// admin's write) and the readers of it (`/readyz`, the dashboard).
#[derive(Debug, Default)]
pub struct WriteHealth {
    state: Mutex<State>,
}

impl WriteHealth {
    pub fn new() -> WriteHealth {
        WriteHealth::default()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // Every change is a few assignments: a poisoned lock is still whole.
        self.state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The fault in force, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.lock().fault.as_ref().map(|(f, _)| f.clone())
    }

    /// A write failed with a fault of `kind` at `now_ms` (the server's
    /// clock) and `now`; returns the line to log, if one is due.
    pub fn failed_at(
        &self,
        kind: FaultKind,
        detail: &str,
        now_ms: i64,
        now: Instant,
    ) -> Option<LogLine> {
        self.record(kind, detail, now_ms, now, 1)
    }

    /// The probe failed: the fault goes on (its kind and detail as the
    /// probe found them), and the log's minute line is written if due, but
    /// no participant's write is counted.
    pub fn probe_failed_at(
        &self,
        kind: FaultKind,
        detail: &str,
        now_ms: i64,
        now: Instant,
    ) -> Option<LogLine> {
        self.record(kind, detail, now_ms, now, 0)
    }

    fn record(
        &self,
        kind: FaultKind,
        detail: &str,
        now_ms: i64,
        now: Instant,
        writes: u64,
    ) -> Option<LogLine> {
        let mut s = self.lock();
        s.last_failure = Some(s.last_failure.map_or(now, |l| l.max(now)));
        let fault = match &mut s.fault {
            Some((f, _)) => {
                // A fault that changes kind (a full disk made read-only)
                // stays one fault, since its first failure.
                f.kind = kind;
                f.failed_writes += writes;
                f.detail = detail.to_string();
                f.clone()
            }
            None => {
                let f = Fault {
                    kind,
                    since_ms: now_ms,
                    detail: detail.to_string(),
                    failed_writes: writes,
                };
                s.fault = Some((f.clone(), now));
                f
            }
        };
        let suppressed = s.failing.entry(kind).or_default().admit(now)?;
        Some(LogLine::Failing { fault, suppressed })
    }

    /// A write that needs new space succeeded (the probe): the fault ends,
    /// unless a write failed within [`QUIET`] before `now`. Returns the
    /// line to log, if one is due.
    pub fn succeeded_at(&self, now: Instant) -> Option<LogLine> {
        let mut s = self.lock();
        if s.last_failure
            .is_some_and(|l| now.saturating_duration_since(l) < QUIET)
        {
            return None;
        }
        let (fault, began) = s.fault.take()?;
        let after = now.saturating_duration_since(began);
        let episodes = s.recovered.admit(now)? + 1;
        Some(LogLine::Recovered {
            fault,
            after,
            episodes,
        })
    }

    /// [`WriteHealth::failed_at`] now, logging what is due.
    pub fn failed(&self, kind: FaultKind, detail: &str, now_ms: i64) {
        if let Some(line) = self.failed_at(kind, detail, now_ms, Instant::now()) {
            log(&line);
        }
    }

    /// [`WriteHealth::succeeded_at`] now, logging what is due.
    pub fn succeeded(&self) {
        if let Some(line) = self.succeeded_at(Instant::now()) {
            log(&line);
        }
    }

    /// Notes `e` if it is a fault; returns its kind.
    pub fn note(&self, e: &sqlx::Error, now_ms: i64) -> Option<FaultKind> {
        let kind = FaultKind::of(e)?;
        self.failed(kind, &e.to_string(), now_ms);
        Some(kind)
    }

    /// Notes the probe's failure `e` (see [`WriteHealth::probe_failed_at`]).
    pub fn note_probe(&self, e: &sqlx::Error, now_ms: i64) {
        if let Some(kind) = FaultKind::of(e)
            && let Some(line) = self.probe_failed_at(kind, &e.to_string(), now_ms, Instant::now())
        {
            log(&line);
        }
    }
}

/// Bytes of the probe's row: more than a page (4 KiB), so that it needs
/// at least one new page of the database, as the study's growing tables
/// do, and fails where they would.
const PROBE_BYTES: i64 = 4_200;

/// The probe's write, inside the caller's transaction: a row that needs a
/// new page. Rows are never deleted (a deleted row's pages would be reused
/// by the next probe without any new space): one row per fault that ended.
pub async fn probe_write_in(tx: &mut sqlx::SqliteConnection, now_ms: i64) -> sqlx::Result<()> {
    sqlx::query("INSERT INTO write_probes (probed_at, filler) VALUES (?, zeroblob(?))")
        .bind(now_ms)
        .bind(PROBE_BYTES)
        .execute(tx)
        .await?;
    Ok(())
}

/// Writes a line the limiter let through.
pub fn log(line: &LogLine) {
    match line {
        LogLine::Failing { fault, suppressed } => tracing::error!(
            fault = fault.kind.name(),
            since_ms = fault.since_ms,
            failed_writes = fault.failed_writes,
            suppressed = *suppressed,
            "the database cannot take writes: {} ({}); participants are answered 503 and keep their answers; {} (this line is repeated at most once a minute)",
            fault.kind.describe(),
            fault.detail,
            fault.kind.remedy(),
        ),
        LogLine::Recovered {
            fault,
            after,
            episodes,
        } => tracing::warn!(
            fault = fault.kind.name(),
            failed_writes = fault.failed_writes,
            episodes = *episodes,
            "the database takes writes again after {:.1} s of \"{}\"; serving normally",
            after.as_secs_f64(),
            fault.kind.describe(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_lasts_from_its_first_failure_until_a_success() {
        let h = WriteHealth::new();
        let t0 = Instant::now();
        assert_eq!(h.fault(), None);
        assert!(h.succeeded_at(t0).is_none(), "nothing to recover from");
        h.failed_at(FaultKind::DiskFull, "full", 1_000, t0);
        h.failed_at(FaultKind::DiskFull, "full again", 2_000, t0);
        let f = h.fault().unwrap();
        assert_eq!(
            (f.kind, f.since_ms, f.failed_writes),
            (FaultKind::DiskFull, 1_000, 2)
        );
        assert_eq!(f.detail, "full again");
        let line = h.succeeded_at(t0 + Duration::from_secs(3)).unwrap();
        assert!(
            matches!(line, LogLine::Recovered { after, .. } if after == Duration::from_secs(3))
        );
        assert_eq!(h.fault(), None);
    }

    #[test]
    fn a_probe_that_succeeds_while_writes_still_fail_does_not_end_the_fault() {
        let h = WriteHealth::new();
        let t0 = Instant::now();
        h.failed_at(FaultKind::DiskFull, "full", 5, t0);
        h.failed_at(
            FaultKind::DiskFull,
            "full",
            5,
            t0 + Duration::from_millis(600),
        );
        assert!(h.succeeded_at(t0 + Duration::from_millis(700)).is_none());
        assert_eq!(h.fault().map(|f| f.failed_writes), Some(2));
        h.probe_failed_at(
            FaultKind::DiskFull,
            "full",
            5,
            t0 + Duration::from_millis(1200),
        );
        assert!(h.succeeded_at(t0 + Duration::from_millis(2100)).is_none());
        assert!(h.succeeded_at(t0 + Duration::from_millis(2200)).is_some());
        assert_eq!(h.fault(), None);
    }

    #[test]
    fn the_probes_failures_keep_the_fault_and_its_log_but_count_no_write() {
        let h = WriteHealth::new();
        let t0 = Instant::now();
        h.failed_at(FaultKind::DiskFull, "full", 5, t0);
        for s in 1..=120u64 {
            h.probe_failed_at(
                FaultKind::ReadOnly,
                "read-only",
                5,
                t0 + Duration::from_secs(s),
            );
        }
        let f = h.fault().unwrap();
        assert_eq!(
            (f.kind, f.failed_writes, f.since_ms),
            (FaultKind::ReadOnly, 1, 5)
        );
    }

    #[test]
    fn the_log_says_each_kind_at_most_once_a_minute() {
        let h = WriteHealth::new();
        let t0 = Instant::now();
        let mut lines = Vec::new();
        // Ten failures a second for three minutes, of two kinds.
        for tenth in 0..1_800u64 {
            let now = t0 + Duration::from_millis(100 * tenth);
            let kind = if tenth % 2 == 0 {
                FaultKind::DiskFull
            } else {
                FaultKind::Io
            };
            if let Some(l) = h.failed_at(kind, "x", tenth as i64, now) {
                lines.push((now - t0, l));
            }
        }
        for kind in [FaultKind::DiskFull, FaultKind::Io] {
            let times: Vec<Duration> = lines
                .iter()
                .filter(|(_, l)| matches!(l, LogLine::Failing { fault, .. } if fault.kind == kind))
                .map(|(t, _)| *t)
                .collect();
            assert_eq!(times.len(), 3, "{kind:?}: {times:?}");
            assert!(times.windows(2).all(|w| w[1] - w[0] >= LOG_EVERY));
        }
        // The second line of a kind counts the failures it stood for.
        let suppressed: Vec<u64> = lines
            .iter()
            .filter_map(|(_, l)| match l {
                LogLine::Failing { fault, suppressed } if fault.kind == FaultKind::DiskFull => {
                    Some(*suppressed)
                }
                _ => None,
            })
            .collect();
        assert_eq!(suppressed, [0, 299, 299]);
    }

    #[test]
    fn faults_that_come_and_go_within_a_minute_log_one_recovery() {
        let h = WriteHealth::new();
        let t0 = Instant::now();
        let mut recoveries = Vec::new();
        for s in 0..10u64 {
            let now = t0 + Duration::from_secs(s * 5);
            h.failed_at(FaultKind::Busy, "locked", 0, now);
            if let Some(l) = h.succeeded_at(now + Duration::from_secs(1)) {
                recoveries.push(l);
            }
        }
        assert_eq!(recoveries.len(), 1, "{recoveries:?}");
        h.failed_at(FaultKind::Busy, "locked", 0, t0 + Duration::from_secs(61));
        // This line stands for itself and the nine not logged.
        let l = h.succeeded_at(t0 + Duration::from_secs(62)).unwrap();
        assert!(
            matches!(l, LogLine::Recovered { episodes: 10, .. }),
            "{l:?}"
        );
    }

    #[test]
    fn only_the_machines_errors_are_faults() {
        assert_eq!(
            FaultKind::of(&sqlx::Error::PoolTimedOut),
            Some(FaultKind::Busy)
        );
        let io = std::io::Error::from(std::io::ErrorKind::StorageFull);
        assert_eq!(
            FaultKind::of(&sqlx::Error::Io(io)),
            Some(FaultKind::DiskFull)
        );
        assert_eq!(FaultKind::of(&sqlx::Error::RowNotFound), None);
        assert_eq!(FaultKind::of(&sqlx::Error::PoolClosed), None);
    }
}
