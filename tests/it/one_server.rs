//! One server per database, through the real binary: a second `serve` on a
//! database in use exits at once (code 2) naming the database and the
//! first server's pid; a port that cannot be bound leaves no database (nor
//! its directory, key or lock) behind.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A free port the system never hands out on its own: below the ephemeral
/// range (`/proc/sys/net/ipv4/ip_local_port_range`; 32768 by default), so
/// that while a test's server is killed and restarted on it, no other
/// test's `bind(…:0)` (servers, clients) can take it in between and be
/// mistaken for the restarted server. One range of 1,000 ports below the
/// ephemeral ones, tried from an offset of this process's id; a port some
/// other program holds is skipped.
pub fn restartable_port() -> u16 {
    use std::sync::atomic::{AtomicU16, Ordering};
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let low = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|r| r.split_whitespace().next()?.parse::<u16>().ok())
        .unwrap_or(32768);
    let base = low.saturating_sub(1000).max(1024);
    let start = (std::process::id() % 1000) as u16;
    for _ in 0..1000 {
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let port = base + (start + k) % 1000;
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
    panic!("no free port in {base}..{}", base + 1000)
}

pub fn serve(port: u16, db: &Path) -> Child {
    serve_with(port, db, ("1000", &cache_dir()), &[])
}

/// [`serve`] on another grid (`--every`, its cache directory) with more
/// environment variables (configuration overrides).
pub fn serve_with(port: u16, db: &Path, grid: (&str, &Path), env: &[(&str, &str)]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["serve", "--every", grid.0, "--bind"])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--db")
        .arg(db)
        .arg("--cache-dir")
        .arg(grid.1)
        .env_remove("EXEMPLAR_CONFIG")
        .env("EXEMPLAR_ADMIN_TOKEN", TOKEN)
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The admin token of [`serve`]'s servers.
pub const TOKEN: &str = "one-server-test-token-0123456789";

/// The cache directory of [`serve`]'s every-1000th grid.
pub fn cache_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("one-server-every1000")
}

fn healthz(port: u16) -> bool {
    answers_200(port, "/healthz")
}

/// Whether GET `path` answers 200.
pub fn answers_200(port: u16, path: &str) -> bool {
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return false;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    if write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .is_err()
    {
        return false;
    }
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    out.starts_with("HTTP/1.1 200")
}

fn wait_healthy(port: u16) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !healthz(port) {
        assert!(Instant::now() < deadline, "serve did not start");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits for the process to exit (bounded); its exit code and stderr.
fn wait_exit(mut child: Child, bound: Duration) -> (i32, String) {
    let deadline = Instant::now() + bound;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            panic!("the process did not exit within {bound:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status.code().unwrap_or(-1), err)
}

pub fn stop(child: Child) -> (i32, String) {
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    wait_exit(child, Duration::from_secs(30))
}

#[test]
fn a_second_serve_on_a_database_in_use_exits_at_once_naming_it_and_the_first() {
    let dir = tempfile::tempdir().unwrap();
    let db: PathBuf = dir.path().join("data/exemplar.db");
    let (port_a, port_b) = (free_port(), free_port());
    let first = serve(port_a, &db);
    let first_pid = first.id();
    wait_healthy(port_a);

    let (code, err) = wait_exit(serve(port_b, &db), Duration::from_secs(30));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&db.display().to_string()), "{err}");
    assert!(err.contains(&format!("pid {first_pid}")), "{err}");
    assert!(!healthz(port_b), "the second never served");
    assert!(healthz(port_a), "the first goes on");

    let (code, err) = stop(first);
    assert_eq!(code, 0, "{err}");
    // The lock went with the first server: the database can be served again.
    let again = serve(port_b, &db);
    wait_healthy(port_b);
    let (code, err) = stop(again);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn serve_on_a_port_in_use_creates_no_database() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let (code, err) = wait_exit(
        serve(port, &data.join("exemplar.db")),
        Duration::from_secs(30),
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains(&format!("binding 127.0.0.1:{port}")), "{err}");
    assert!(
        !data.exists(),
        "nothing created: {:?}",
        std::fs::read_dir(dir.path()).unwrap().collect::<Vec<_>>()
    );
}
