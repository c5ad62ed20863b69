//! The go-live preflight (`exemplar preflight`; `serve` logs the same at
//! start-up): every check a live study needs, each a small function of the
//! configuration and of [`Facts`] gathered once from the disk (the study's
//! text files, the domain cache's header, the database opened as the server
//! opens it, the last backup's record).
//!
//! A check is a [`Check`] in [`CHECKS`]: a name, what it makes sure of, and
//! a function that passes with what it found or fails with the problem and
//! how to fix it. To add one, write the function, add it to the list, and
//! gather what it needs from the disk in [`gather`] (checks themselves do
//! no I/O, so each is tested on facts made by hand).

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::{Config, DEFAULT_PROLIFIC_CODE};
use crate::driving::cache::{self, CacheError};
use crate::store::BackupRecord;

/// A backup older than this fails the check (docs/operating.md schedules
/// one an hour; a day without one is a broken cron job).
pub const BACKUP_MAX_AGE_HOURS: i64 = 24;

/// What the checks look at, gathered once.
#[derive(Debug)]
pub struct Facts {
    /// Each study text file the configuration names: (setting, path, its
    /// size in bytes or why it cannot be used).
    pub texts: Vec<(&'static str, PathBuf, Result<usize, String>)>,
    /// The domain cache's header against the configuration (its payload's
    /// length).
    pub cache: Result<u64, CacheError>,
    /// Whether a file can be made in the cache directory (or, where it does
    /// not exist yet, in its nearest existing parent): Ok, or why not.
    pub cache_dir_writable: Result<(), String>,
    /// The `[testing]` settings present, as `key = value` (none is the
    /// only live value).
    pub test_only_settings: Vec<String>,
    pub database: DatabaseFacts,
    /// The last backup recorded beside the database.
    pub last_backup: Result<Option<BackupRecord>, String>,
    pub now_ms: i64,
}

/// The database as the server would open it.
#[derive(Debug, Clone, PartialEq)]
pub struct DatabaseFacts {
    pub path: PathBuf,
    pub exists: bool,
    /// Opened with the server's options and its write lock taken (an
    /// existing database), or a scratch database created beside where it
    /// will be (none yet): Ok, or why not.
    pub writable: Result<(), String>,
    /// `PRAGMA synchronous` (2 = FULL, 3 = EXTRA) and `PRAGMA journal_mode`
    /// of that connection.
    pub synchronous: Option<i64>,
    pub journal_mode: Option<String>,
}

/// A check's finding.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Pass(String),
    Fail { problem: String, fix: String },
}

fn fail(problem: impl Into<String>, fix: impl Into<String>) -> Verdict {
    Verdict::Fail {
        problem: problem.into(),
        fix: fix.into(),
    }
}

/// One check of the list.
pub struct Check {
    pub name: &'static str,
    /// What it makes sure of.
    pub about: &'static str,
    pub run: fn(&Config, &Facts) -> Verdict,
}

/// Every check, in the order they are reported.
pub const CHECKS: &[Check] = &[
    Check {
        name: "consent",
        about: "participants read the consent your ethics board approved, not the placeholder",
        run: check_consent,
    },
    Check {
        name: "study_texts",
        about: "the instructions' opening and the completion message, when set, can be read",
        run: check_study_texts,
    },
    Check {
        name: "direct_links",
        about: "nobody who finds the server can start debug sessions",
        run: check_direct_links,
    },
    Check {
        name: "prolific_completion_code",
        about: "the Prolific completion code is the study's own, not the default",
        run: check_prolific_code,
    },
    Check {
        name: "admin_token",
        about: "the admin token is one you chose, not one printed in the log",
        run: check_admin_token,
    },
    Check {
        name: "secure_cookie",
        about: "the admin login cookie travels over HTTPS only",
        run: check_secure_cookie,
    },
    Check {
        name: "forwarded_for",
        about: "behind a reverse proxy, the per-address limits see participants, not the proxy",
        run: check_forwarded_for,
    },
    Check {
        name: "domain_cache",
        about: "the domain is precomputed for this configuration, so the server is ready at once",
        run: check_domain_cache,
    },
    Check {
        name: "cache_dir_writable",
        about: "a domain the server computes is kept, so the next start does not compute it again",
        run: check_cache_dir_writable,
    },
    Check {
        name: "test_only_settings",
        about: "no setting that makes the server fail on purpose ([testing]) is present",
        run: check_test_only_settings,
    },
    Check {
        name: "database_writable",
        about: "the database (or its directory) can be written",
        run: check_database_writable,
    },
    Check {
        name: "database_durable",
        about: "every acknowledged answer is on disk before it is acknowledged",
        run: check_database_durable,
    },
    Check {
        name: "backup",
        about: "the last backup, if one was made, is recent",
        run: check_backup,
    },
];

fn text_fact<'f>(
    facts: &'f Facts,
    key: &str,
) -> Option<&'f (&'static str, PathBuf, Result<usize, String>)> {
    facts.texts.iter().find(|(k, _, _)| *k == key)
}

fn check_consent(config: &Config, facts: &Facts) -> Verdict {
    match (&config.study.consent_file, text_fact(facts, "consent_file")) {
        (None, _) | (_, None) => fail(
            "the built-in placeholder consent is in use (no ethics board approved it)",
            "write your approved consent text as Markdown and set [study] consent_file (or EXEMPLAR_CONSENT_FILE)",
        ),
        (Some(_), Some((_, path, Ok(bytes)))) => {
            Verdict::Pass(format!("the consent is {} ({bytes} bytes)", path.display()))
        }
        (Some(_), Some((_, _, Err(e)))) => fail(
            e.clone(),
            "fix the file or the path in [study] consent_file",
        ),
    }
}

fn check_study_texts(_: &Config, facts: &Facts) -> Verdict {
    let others: Vec<_> = facts
        .texts
        .iter()
        .filter(|(k, _, _)| *k != "consent_file")
        .collect();
    let broken: Vec<&str> = others
        .iter()
        .filter_map(|(_, _, r)| r.as_ref().err().map(String::as_str))
        .collect();
    if !broken.is_empty() {
        return fail(broken.join("; "), "fix the files or their paths in [study]");
    }
    if others.is_empty() {
        Verdict::Pass("the built-in instructions' opening and completion message are used".into())
    } else {
        Verdict::Pass(
            others
                .iter()
                .map(|(k, p, _)| format!("{k} = {}", p.display()))
                .collect::<Vec<_>>()
                .join(", "),
        )
    }
}

fn check_direct_links(config: &Config, _: &Facts) -> Verdict {
    if config.study.direct_links {
        fail(
            "direct links are on: anyone who finds the server can start debug sessions at /?direct=1",
            "set [study] direct_links = false (or EXEMPLAR_DIRECT_LINKS=0)",
        )
    } else {
        Verdict::Pass("direct links are off".into())
    }
}

fn check_prolific_code(config: &Config, _: &Facts) -> Verdict {
    let code = config.study.prolific_completion_code.trim();
    if code.is_empty() || code == DEFAULT_PROLIFIC_CODE {
        fail(
            format!(
                "the Prolific completion code is the default {DEFAULT_PROLIFIC_CODE:?}: Prolific would not accept participants' submissions"
            ),
            "set [study] prolific_completion_code (or EXEMPLAR_PROLIFIC_COMPLETION_CODE) to the code of your Prolific study (any code of your own if you recruit on MTurk only)",
        )
    } else {
        Verdict::Pass(format!("the Prolific completion code is {code:?}"))
    }
}

fn check_admin_token(config: &Config, _: &Facts) -> Verdict {
    if config.admin.token.is_some() {
        Verdict::Pass("an admin token is configured".into())
    } else {
        fail(
            "no admin token is configured: the server generates one and prints it in its log (fine for a pilot; for a live study the log is no place for the key to every answer)",
            "set EXEMPLAR_ADMIN_TOKEN (at least 16 characters, e.g. from `openssl rand -hex 24`) or [admin] token",
        )
    }
}

fn check_secure_cookie(config: &Config, _: &Facts) -> Verdict {
    if config.admin.secure_cookie {
        Verdict::Pass("the admin cookie is marked Secure".into())
    } else {
        fail(
            "the admin login cookie is not marked Secure: a browser would also send it over plain HTTP",
            "serve behind HTTPS (deploy/Caddyfile) and set [admin] secure_cookie = true (or EXEMPLAR_ADMIN_SECURE_COOKIE=1)",
        )
    }
}

/// Whether the server is evidently behind a reverse proxy, and why: it
/// listens on loopback only, so the platforms (whose links must be HTTPS)
/// can reach it only through something on this machine; or its admin cookie
/// is marked Secure, so it is reached over HTTPS, which it does not speak
/// itself. A server bound to a public address without either is taken to
/// be reached directly.
pub fn proxy_evidence(config: &Config) -> Option<String> {
    let host = config
        .bind
        .parse::<SocketAddr>()
        .map(|a| a.ip())
        .ok()
        .or_else(|| {
            let host = config
                .bind
                .rsplit_once(':')
                .map_or(&*config.bind, |(h, _)| h);
            let host = host.trim_start_matches('[').trim_end_matches(']');
            (host.eq_ignore_ascii_case("localhost"))
                .then_some(IpAddr::from([127, 0, 0, 1]))
                .or_else(|| host.parse().ok())
        });
    if host.is_some_and(|ip| ip.is_loopback()) {
        Some(format!(
            "the server listens on loopback only (bind = {}), so participants reach it through a proxy on this machine",
            config.bind
        ))
    } else if config.admin.secure_cookie {
        Some("the admin cookie is marked Secure, so the server is reached over HTTPS, which a proxy in front of it speaks".into())
    } else {
        None
    }
}

fn check_forwarded_for(config: &Config, _: &Facts) -> Verdict {
    match (proxy_evidence(config), config.server.trust_forwarded_for) {
        (Some(_), true) => {
            Verdict::Pass("behind a proxy, client addresses are taken from X-Forwarded-For".into())
        }
        (Some(why), false) => fail(
            format!(
                "{why}, but trust_forwarded_for is off: every participant would share the proxy's address and its arrival limit ({} a minute)",
                config.server.arrivals_per_minute_per_address
            ),
            "set [server] trust_forwarded_for = true (or EXEMPLAR_TRUST_FORWARDED_FOR=1), with a proxy that sets X-Forwarded-For (Caddy, nginx)",
        ),
        (None, true) => Verdict::Pass(format!(
            "trust_forwarded_for is on; make sure only your proxy can reach {}",
            config.bind
        )),
        (None, false) => Verdict::Pass(format!(
            "the server is reached directly at {} (no proxy evident): the connection's address is the client's",
            config.bind
        )),
    }
}

fn check_domain_cache(config: &Config, facts: &Facts) -> Verdict {
    let dir = config.cache_dir.display();
    let fix = "run `exemplar precompute` with the same configuration (--config, --every, …) before going live";
    match &facts.cache {
        Ok(bytes) => Verdict::Pass(format!(
            "{} matches the configuration ({:.1} MB)",
            cache::path(&config.cache_dir).display(),
            *bytes as f64 / 1e6
        )),
        Err(CacheError::Missing) => fail(
            format!(
                "there is no domain cache in {dir}: the server's first start computes it (33–87 s measured on 2 cores; README) and /readyz stays 503 until then"
            ),
            fix,
        ),
        Err(CacheError::Stale) => fail(
            format!(
                "the domain cache in {dir} was built from other settings or by another version of exemplar: the server would recompute it"
            ),
            fix,
        ),
        Err(e) => fail(
            format!("the domain cache in {dir} cannot be used: {e}"),
            fix,
        ),
    }
}

fn check_cache_dir_writable(config: &Config, facts: &Facts) -> Verdict {
    let dir = config.cache_dir.display();
    match (&facts.cache_dir_writable, &facts.cache) {
        (Ok(()), _) => Verdict::Pass(format!("{dir} can be written")),
        // A cache that matches is only ever read: a read-only directory
        // (e.g. one baked into an image) is fine then.
        (Err(e), Ok(_)) => Verdict::Pass(format!(
            "{dir} cannot be written ({e}), but its cache matches and is only read"
        )),
        (Err(e), Err(_)) => fail(
            format!(
                "the cache directory {dir} cannot be written ({e}): the server would compute the domain at every start and keep it in memory only"
            ),
            "give the server's user write access to the cache directory (or choose --cache-dir elsewhere), then run `exemplar precompute`",
        ),
    }
}

fn check_test_only_settings(_: &Config, facts: &Facts) -> Verdict {
    if facts.test_only_settings.is_empty() {
        Verdict::Pass("no [testing] setting is present".into())
    } else {
        fail(
            format!(
                "settings for tests are present ({}): the server would fail on purpose",
                facts.test_only_settings.join(", ")
            ),
            "remove the [testing] section from the configuration file",
        )
    }
}

fn check_database_writable(_: &Config, facts: &Facts) -> Verdict {
    let db = &facts.database;
    match (&db.writable, db.exists) {
        (Ok(()), true) => Verdict::Pass(format!("{} opens for writing", db.path.display())),
        (Ok(()), false) => Verdict::Pass(format!(
            "no database at {} yet: the first start creates it, and its directory can be written",
            db.path.display()
        )),
        (Err(e), _) => fail(
            format!("the database {} cannot be written: {e}", db.path.display()),
            "give the server's user write access to the database and its directory (SQLite writes -wal and -shm files beside it), or choose --db elsewhere",
        ),
    }
}

fn check_database_durable(_: &Config, facts: &Facts) -> Verdict {
    let db = &facts.database;
    let sync = match db.synchronous {
        Some(0) => "OFF",
        Some(1) => "NORMAL",
        Some(2) => "FULL",
        Some(3) => "EXTRA",
        _ => "unknown",
    };
    let journal = db.journal_mode.as_deref().unwrap_or("unknown");
    if matches!(db.synchronous, Some(2 | 3)) && journal.eq_ignore_ascii_case("wal") {
        Verdict::Pass(format!(
            "synchronous = {sync}, journal_mode = {journal}: each answer is on disk when acknowledged"
        ))
    } else {
        fail(
            format!(
                "the database would run with synchronous = {sync}, journal_mode = {journal}: a power cut could lose acknowledged answers"
            ),
            "keep the database on a local disk that supports SQLite's WAL (not a network share), opened with the server's own settings (store::connect_options)",
        )
    }
}

fn check_backup(config: &Config, facts: &Facts) -> Verdict {
    let fix = "back up from cron, e.g. hourly: `exemplar backup --db DB --out backups/$(date +%F-%H%M).db`";
    match &facts.last_backup {
        Ok(None) => Verdict::Pass(format!(
            "no backup of {} recorded yet (exemplar backup records each); schedule one before participants arrive",
            config.db.display()
        )),
        Ok(Some(b)) => {
            let hours = (facts.now_ms - b.at_ms) as f64 / 3.6e6;
            if !b.file.exists() {
                fail(
                    format!("the last backup recorded, {}, is gone", b.file.display()),
                    fix,
                )
            } else if hours > BACKUP_MAX_AGE_HOURS as f64 {
                fail(
                    format!(
                        "the last backup ({}) is {hours:.0} hours old",
                        b.file.display()
                    ),
                    fix,
                )
            } else {
                Verdict::Pass(format!(
                    "the last backup is {hours:.1} hours old ({}, {} participants)",
                    b.file.display(),
                    b.participants
                ))
            }
        }
        Err(e) => fail(e.clone(), fix),
    }
}

/// One check's outcome, as printed and as `--json` gives it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Outcome {
    pub check: &'static str,
    pub ok: bool,
    /// What was found (passed) or what is wrong (failed).
    pub detail: String,
    /// How to fix it (failed only).
    pub fix: Option<String>,
}

/// The whole preflight.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub ok: bool,
    pub passed: usize,
    pub failed: usize,
    pub checks: Vec<Outcome>,
}

impl Report {
    /// One line per check, then the count.
    pub fn table(&self) -> String {
        let width = CHECKS.iter().map(|c| c.name.len()).max().unwrap_or(0);
        let mut s = String::new();
        for o in &self.checks {
            let mark = if o.ok { "PASS" } else { "FAIL" };
            s.push_str(&format!("{mark}  {:<width$}  {}", o.check, o.detail));
            if let Some(fix) = &o.fix {
                s.push_str(&format!("; fix: {fix}"));
            }
            s.push('\n');
        }
        if self.ok {
            s.push_str(&format!("all {} checks pass\n", self.passed));
        } else {
            s.push_str(&format!(
                "{} of {} checks fail: not ready for a live study\n",
                self.failed,
                self.checks.len()
            ));
        }
        s
    }
}

/// Runs every check on the facts.
pub fn evaluate(config: &Config, facts: &Facts) -> Report {
    let checks: Vec<Outcome> = CHECKS
        .iter()
        .map(|c| match (c.run)(config, facts) {
            Verdict::Pass(detail) => Outcome {
                check: c.name,
                ok: true,
                detail,
                fix: None,
            },
            Verdict::Fail { problem, fix } => Outcome {
                check: c.name,
                ok: false,
                detail: problem,
                fix: Some(fix),
            },
        })
        .collect();
    let failed = checks.iter().filter(|o| !o.ok).count();
    Report {
        ok: failed == 0,
        passed: checks.len() - failed,
        failed,
        checks,
    }
}

/// Gathers the facts of `config` from the disk. Changes nothing: an
/// existing database is opened and its write lock taken and given back;
/// where none exists yet, a scratch database is made beside where it will
/// be and removed.
pub async fn gather(config: &Config) -> Facts {
    let study = &config.study;
    let texts = [
        ("consent_file", &study.consent_file),
        ("instructions_file", &study.instructions_file),
        ("completion_file", &study.completion_file),
    ]
    .into_iter()
    .filter_map(|(key, path)| {
        let path = path.as_ref()?;
        let read = crate::web::texts::read_text(key, path)
            .map(|t| t.len())
            .map_err(|e| e.to_string());
        Some((key, path.clone(), read))
    })
    .collect();
    Facts {
        texts,
        cache: cache::peek(&config.cache_dir, &config.precompute_settings()),
        cache_dir_writable: probe_dir(&config.cache_dir),
        test_only_settings: config.test_only_settings(),
        database: probe_database(&config.db).await,
        last_backup: BackupRecord::read(&config.db).map_err(|e| format!("{e:#}")),
        now_ms: crate::store::now_ms(),
    }
}

/// The nearest directory of `path` that exists (where a database that
/// does not exist yet would be written, its directories being created).
fn existing_dir(path: &Path) -> PathBuf {
    let mut dir = path.parent().unwrap_or(Path::new("."));
    loop {
        if dir.as_os_str().is_empty() {
            return PathBuf::from(".");
        }
        if dir.is_dir() {
            return dir.to_path_buf();
        }
        match dir.parent() {
            Some(p) => dir = p,
            None => return PathBuf::from("."),
        }
    }
}

/// Whether a new file can be made in `dir`, or in its nearest existing
/// parent where it does not exist yet (the server creates the rest): a
/// probe file made and removed, so nothing is left behind.
fn probe_dir(dir: &Path) -> Result<(), String> {
    let at = if dir.is_dir() {
        dir.to_path_buf()
    } else {
        existing_dir(dir)
    };
    crate::writable::probe(&at).map_err(|e| format!("{}: {e}", at.display()))
}

async fn probe_database(db: &Path) -> DatabaseFacts {
    use sqlx::{ConnectOptions, Connection};
    let exists = db.is_file();
    let target = if exists {
        db.to_path_buf()
    } else {
        existing_dir(db).join(format!(".exemplar-preflight-{}.db", std::process::id()))
    };
    // (synchronous, journal mode, whether the write lock could be taken)
    let probe = async {
        let options = crate::store::connect_options(&target)
            .map_err(|e| format!("{e:#}"))?
            .create_if_missing(!exists);
        let mut conn = options.connect().await.map_err(|e| e.to_string())?;
        let sync: (i64,) = sqlx::query_as("PRAGMA synchronous")
            .fetch_one(&mut conn)
            .await
            .map_err(|e| e.to_string())?;
        let journal: (String,) = sqlx::query_as("PRAGMA journal_mode")
            .fetch_one(&mut conn)
            .await
            .map_err(|e| e.to_string())?;
        // The write lock, taken and given back: a read-only file or
        // directory fails here.
        let write = async {
            sqlx::query("BEGIN IMMEDIATE").execute(&mut conn).await?;
            sqlx::query("ROLLBACK").execute(&mut conn).await
        }
        .await;
        let _ = conn.close().await;
        Ok::<_, String>((
            sync.0,
            journal.0,
            write.map(|_| ()).map_err(|e| e.to_string()),
        ))
    };
    let result = probe.await;
    if !exists {
        for suffix in ["", "-wal", "-shm", "-journal"] {
            let mut name = target.as_os_str().to_owned();
            name.push(suffix);
            let _ = std::fs::remove_file(PathBuf::from(name));
        }
    }
    let (synchronous, journal_mode, writable) = match result {
        Ok((s, j, w)) => (Some(s), Some(j), w),
        Err(e) => (None, None, Err(e)),
    };
    DatabaseFacts {
        path: db.to_path_buf(),
        exists,
        writable,
        synchronous,
        journal_mode,
    }
}

/// What `serve` logs at start-up: each failing check as a warning (a pilot
/// may run with them; a live study should not).
pub async fn log_at_startup(config: &Config) {
    let report = evaluate(config, &gather(config).await);
    for o in report.checks.iter().filter(|o| !o.ok) {
        tracing::warn!(
            check = o.check,
            "preflight: {}; fix: {}",
            o.detail,
            o.fix.as_deref().unwrap_or_default()
        );
    }
    if report.ok {
        tracing::info!("preflight: all {} checks pass", report.passed);
    } else {
        tracing::warn!(
            "preflight: {} of {} checks fail (fine for a pilot, not for a live study; `exemplar preflight` lists them)",
            report.failed,
            report.checks.len()
        );
    }
}

#[cfg(test)]
mod tests;
