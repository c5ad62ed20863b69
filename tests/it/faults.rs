//! Faults of the machine around the real server (`exemplar serve`, a child
//! process on a reduced grid): a log that cannot be written, a database
//! that cannot take more data, a read-only database, an unusable key file,
//! a SIGTERM in the middle of a group commit. Each says so and loses
//! nothing (issue 27; what each looks like: docs/server.md, "Faults").

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use reqwest::StatusCode;

const TOKEN: &str = "faults-test-admin-token-0123456789";

/// A `serve` child process on a reduced grid (the crash test's cache).
struct Serve {
    dir: PathBuf,
    db: PathBuf,
    port: u16,
    child: Option<Child>,
}

/// The reduced grid's cache, shared with the crash test (written
/// atomically): its precompute is not the point here.
fn shared_cache() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("crash-every150")
}

impl Serve {
    fn new(dir: &Path) -> Serve {
        std::fs::write(
            dir.join("study.toml"),
            "[server]\narrivals_per_minute_per_address = 1000000\n",
        )
        .unwrap();
        Serve {
            dir: dir.to_path_buf(),
            db: dir.join("exemplar.db"),
            // A port no other test can take while this server restarts.
            port: crate::one_server::restartable_port(),
            child: None,
        }
    }

    fn db(&self) -> PathBuf {
        self.db.clone()
    }

    fn log(&self) -> PathBuf {
        self.dir.join("serve.log")
    }

    fn command(&self) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_exemplar"));
        c.args(["serve", "--every", "150", "--bind"])
            .arg(format!("127.0.0.1:{}", self.port))
            .arg("--db")
            .arg(self.db())
            .arg("--cache-dir")
            .arg(shared_cache())
            .arg("--config")
            .arg(self.dir.join("study.toml"))
            .env("EXEMPLAR_ADMIN_TOKEN", TOKEN)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null());
        c
    }

    /// Starts with the log in `serve.log`.
    fn start(&mut self) {
        let log = std::fs::File::create(self.log()).unwrap();
        let mut c = self.command();
        c.stderr(log);
        self.child = Some(c.spawn().unwrap());
    }

    fn url(&self, path: &str) -> String {
        format!("http://127.0.0.1:{}{path}", self.port)
    }

    async fn wait_ready(&mut self, bound: Duration) {
        let start = Instant::now();
        let client = reqwest::Client::new();
        while start.elapsed() < bound {
            if let Ok(r) = client.get(self.url("/readyz")).send().await
                && r.status() == StatusCode::OK
            {
                return;
            }
            if let Some(status) = self.child.as_mut().unwrap().try_wait().unwrap() {
                panic!(
                    "serve exited ({status}) before it was ready; its log:\n{}",
                    std::fs::read_to_string(self.log()).unwrap_or_default()
                );
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        panic!(
            "serve was not ready within {bound:?}; its log:\n{}",
            std::fs::read_to_string(self.log()).unwrap_or_default()
        );
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .timeout(Duration::from_secs(30))
        .build()
        .unwrap()
}

/// Before issue 27 every log line the server wrote to a full disk
/// panicked inside the log subscriber (its `eprintln!` of the write
/// error), and the request that logged lost its connection: `/dev/full`
/// fails every write as a full disk does.
#[tokio::test]
async fn a_log_on_a_full_disk_takes_no_request_down() {
    let dir = tempfile::tempdir().unwrap();
    let mut serve = Serve::new(dir.path());
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full (Linux)");
    let mut c = serve.command();
    c.stderr(full);
    serve.child = Some(c.spawn().unwrap());
    serve.wait_ready(Duration::from_secs(600)).await;
    let client = client();
    for i in 0..20 {
        // Each arrival logs a line ("participant admitted").
        let r = client
            .get(serve.url("/?direct=1"))
            .send()
            .await
            .unwrap_or_else(|e| panic!("arrival {i} got no answer: {e}"));
        assert_eq!(r.status(), StatusCode::SEE_OTHER, "arrival {i}");
        let page = r.headers()["location"].to_str().unwrap().to_string();
        let r = client.get(serve.url(&page)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        // A refusal logs a line too ("refused: …").
        let r = client
            .post(serve.url(&format!("{page}/consent")))
            .form(&[("nonce", "forged"), ("agree", "yes")])
            .send()
            .await
            .unwrap_or_else(|e| panic!("refusal {i} got no answer: {e}"));
        assert_eq!(r.status(), StatusCode::FORBIDDEN);
    }
    let child = serve.child.as_mut().unwrap();
    assert!(
        child.try_wait().unwrap().is_none(),
        "serve is still running"
    );
}

impl Serve {
    /// SIGTERM, then the exit status.
    fn terminate(&mut self) -> std::process::ExitStatus {
        let mut child = self.child.take().expect("running");
        let ok = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        child.wait().unwrap()
    }

    /// Runs `serve` to its end (a start that is refused); its exit code
    /// and log.
    fn run_to_exit(&self) -> (Option<i32>, String) {
        let out = self.command().stderr(Stdio::piped()).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(self.log()).unwrap_or_default()
    }
}

/// Makes a file or folder read-only to this process for as long as it
/// lives: by its mode, or, for root (whom modes do not stop), by a
/// read-only bind mount over it.
struct ReadOnly {
    path: PathBuf,
    mode: u32,
    mounted: bool,
}

fn writable(path: &Path) -> bool {
    if path.is_dir() {
        let probe = path.join(".writable-probe");
        let ok = std::fs::File::create(&probe).is_ok();
        let _ = std::fs::remove_file(probe);
        ok
    } else {
        std::fs::OpenOptions::new().write(true).open(path).is_ok()
    }
}

impl ReadOnly {
    fn make(path: &Path) -> ReadOnly {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(path).unwrap().permissions().mode();
        let ro = if path.is_dir() { 0o555 } else { 0o444 };
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(ro)).unwrap();
        let mut guard = ReadOnly {
            path: path.to_path_buf(),
            mode,
            mounted: false,
        };
        if writable(path) {
            let mount = |args: &[&str]| {
                Command::new("mount")
                    .args(args)
                    .arg(path)
                    .arg(path)
                    .status()
                    .is_ok_and(|s| s.success())
            };
            guard.mounted = mount(&["--bind"]) && {
                let p = path.to_str().unwrap();
                Command::new("mount")
                    .args(["-o", "remount,bind,ro", p])
                    .status()
                    .is_ok_and(|s| s.success())
            };
            assert!(
                !writable(path),
                "cannot make {} read-only here: the tests run as root, whom file modes do not stop, and a read-only bind mount failed (run them as another user, or with CAP_SYS_ADMIN)",
                path.display()
            );
        }
        guard
    }
}

impl Drop for ReadOnly {
    fn drop(&mut self) {
        use std::os::unix::fs::PermissionsExt;
        if self.mounted {
            let _ = Command::new("umount").arg(&self.path).status();
        }
        let _ = std::fs::set_permissions(&self.path, std::fs::Permissions::from_mode(self.mode));
    }
}

#[tokio::test]
async fn a_read_only_database_or_folder_at_start_up_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    let mut serve = Serve::new(dir.path());
    // The database lives in its own folder (the configuration and log
    // stay writable beside it).
    let db = data.join("exemplar.db");
    serve.db = db.clone();
    serve.start();
    serve.wait_ready(Duration::from_secs(600)).await;
    assert!(serve.terminate().success());
    {
        let _ro = ReadOnly::make(&db);
        let (code, log) = serve.run_to_exit();
        assert_eq!(code, Some(2), "{log}");
        assert!(
            log.contains(&format!("the database file {} is read-only", db.display())),
            "{log}"
        );
    }
    {
        let _ro = ReadOnly::make(&data);
        let (code, log) = serve.run_to_exit();
        assert_eq!(code, Some(2), "{log}");
        assert!(
            log.contains(&format!(
                "the database's folder {} is read-only",
                data.display()
            )),
            "{log}"
        );
    }
    // Writable again: it starts.
    serve.start();
    serve.wait_ready(Duration::from_secs(60)).await;
    assert!(serve.terminate().success());
}

/// The database's size in pages, read beside the server.
async fn page_count(db: &Path) -> i64 {
    let pool = exemplar::store::open_read_only(db).await.unwrap();
    let (n,): (i64,) = sqlx::query_as("PRAGMA page_count")
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    n
}

#[tokio::test]
async fn a_full_database_is_logged_once_a_minute_and_every_request_gets_a_status() {
    let dir = tempfile::tempdir().unwrap();
    let mut serve = Serve::new(dir.path());
    serve.start();
    serve.wait_ready(Duration::from_secs(600)).await;
    assert!(serve.terminate().success());
    // Room for a few participants, then full.
    let pages = page_count(&serve.db()).await + 3;
    std::fs::write(
        dir.path().join("study.toml"),
        format!(
            "[server]\narrivals_per_minute_per_address = 1000000\n\n[testing]\nmax_page_count = {pages}\n"
        ),
    )
    .unwrap();
    serve.start();
    serve.wait_ready(Duration::from_secs(60)).await;

    let mut config = exemplar::simulate::SimConfig::new(serve.url("").parse().unwrap());
    config.participants = 16;
    config.concurrency = 16;
    config.pace = None;
    config.entry = exemplar::simulate::EntryMix::Mixed;
    // They give up on a database that stays full; those whose page loads
    // keep succeeding (each success resets the backoff) are stopped by the
    // deadline, after many refusals: enough to show that the fault is
    // logged once, not once per refusal.
    config.retry_budget = Duration::from_secs(6);
    config.max_duration = Duration::from_secs(12);
    let summary = exemplar::simulate::run(config, None).await.unwrap();
    eprintln!(
        "{} completed, {} unfinished, errors {:?}",
        summary.completed, summary.unfinished, summary.errors
    );
    // Every request got an HTTP status, and every refusal was a 503.
    for (kind, n) in &summary.errors {
        assert_eq!(kind, "http 503", "{n} requests: {kind}");
    }
    assert!(
        summary.errors.contains_key("http 503"),
        "the database never filled"
    );
    let (status, v) = {
        let r = client().get(serve.url("/readyz")).send().await.unwrap();
        (r.status(), r.json::<serde_json::Value>().await.unwrap())
    };
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(v["fault"], "disk_full", "{v}");
    let pool = exemplar::store::open_read_only(&serve.db()).await.unwrap();
    let checked = crate::crash::check_stored(&pool, &summary.acknowledged).await;
    assert_eq!(checked, summary.answers_acknowledged);
    pool.close().await;
    assert!(serve.terminate().success());

    // Within a minute: one line of the fault, one of the test-only setting.
    let log = serve.log_text();
    let fault_lines = log
        .lines()
        .filter(|l| l.contains("the database cannot take writes"))
        .count();
    assert_eq!(fault_lines, 1, "{log}");
    let warnings = log
        .lines()
        .filter(|l| l.contains("the test-only setting testing.max_page_count"))
        .count();
    assert_eq!(warnings, 1, "{log}");
    assert!(!log.contains("internal error"), "{log}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_during_a_group_commit_stores_every_acknowledged_answer() {
    use sqlx::{ConnectOptions as _, Connection as _, Executor as _};
    let dir = tempfile::tempdir().unwrap();
    let mut serve = Serve::new(dir.path());
    serve.start();
    serve.wait_ready(Duration::from_secs(600)).await;

    let record = dir.path().join("acks.jsonl");
    let mut config = exemplar::simulate::SimConfig::new(serve.url("").parse().unwrap());
    config.participants = 16;
    config.concurrency = 16;
    // Journeys of several seconds: they span the SIGTERM.
    config.pace = Some(0.03);
    config.seed = 11;
    // A retried arrival resumes its assignment (MTurk-style links).
    config.entry = exemplar::simulate::EntryMix::Mturk;
    config.retry_budget = Duration::from_secs(120);
    config.max_duration = Duration::from_secs(300);
    config.record = Some(record.clone());
    let simulation = tokio::spawn(exemplar::simulate::run(config, None));
    tokio::time::sleep(Duration::from_millis(1500)).await;

    // Another connection holds the write lock: the writer's next group
    // waits inside its transaction (the busy timeout is 10 s) while
    // answers queue behind it.
    let mut lock = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(serve.db())
        .connect()
        .await
        .unwrap();
    lock.execute("BEGIN IMMEDIATE").await.unwrap();
    tokio::time::sleep(Duration::from_millis(700)).await;
    let at_sigterm = crate::crash::recorded(&record).len();
    let pid = serve.child.as_ref().unwrap().id();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid.to_string()])
            .status()
            .unwrap()
            .success()
    );
    tokio::time::sleep(Duration::from_millis(300)).await;
    lock.execute("ROLLBACK").await.unwrap();
    lock.close().await.unwrap();
    let status = serve.child.take().unwrap().wait().unwrap();
    assert!(status.success(), "serve exits 0 on SIGTERM: {status}");
    let acknowledged = crate::crash::recorded(&record);
    assert!(
        acknowledged.len() > at_sigterm,
        "no answer was waiting in a group at the SIGTERM ({at_sigterm} before it)"
    );
    // Everything acknowledged, the held group included, is on disk.
    let pool = exemplar::store::open_read_only(&serve.db()).await.unwrap();
    assert_eq!(
        crate::crash::check_stored(&pool, &acknowledged).await,
        acknowledged.len()
    );
    pool.close().await;

    // Back up: everyone resumes and finishes.
    serve.start();
    serve.wait_ready(Duration::from_secs(60)).await;
    let summary = simulation.await.unwrap().unwrap();
    eprintln!(
        "{} answers acknowledged, {} before the SIGTERM, {} during it; errors {:?}",
        summary.answers_acknowledged,
        at_sigterm,
        acknowledged.len() - at_sigterm,
        summary.errors
    );
    assert_eq!(summary.completed, 16, "{:?}", summary.participants);
    // No answer while stopping was a 5xx other than 503.
    for kind in summary.errors.keys() {
        assert!(
            !kind.starts_with("http 5") || kind == "http 503",
            "{kind}: {:?}",
            summary.errors
        );
    }
    let pool = exemplar::store::open_read_only(&serve.db()).await.unwrap();
    assert_eq!(
        crate::crash::check_stored(&pool, &summary.acknowledged).await,
        summary.answers_acknowledged
    );
    let (participants, completed): (i64, i64) =
        sqlx::query_as("SELECT COUNT(*), SUM(status = 'completed') FROM participants")
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(
        (participants, completed),
        (16, 16),
        "one participant each, all finished"
    );
    pool.close().await;
    assert!(serve.terminate().success());
}
