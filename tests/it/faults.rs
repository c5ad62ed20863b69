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
    port: u16,
    child: Option<Child>,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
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
            port: free_port(),
            child: None,
        }
    }

    fn db(&self) -> PathBuf {
        self.dir.join("exemplar.db")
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
    assert!(child.try_wait().unwrap().is_none(), "serve is still running");
}
