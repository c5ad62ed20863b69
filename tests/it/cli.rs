//! Bad input on the command line: exit code 2 and a message naming the
//! bad value, before any work is done.

use std::process::Command;

fn exemplar(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(args)
        .env(
            "EXEMPLAR_CACHE_DIR",
            std::env::temp_dir().join("exemplar-cli-test-unused"),
        )
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn unknown_environment_is_refused_with_its_id() {
    let (code, err) = exemplar(&["trajectory", "--env", "21216", "--hypothesis", "0"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("21216"), "{err}");
}

#[test]
fn theta_of_wrong_length_or_not_finite_is_refused() {
    let (code, err) = exemplar(&["trajectory", "--env", "0", "--theta", "-64,-1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("5 weights") && err.contains("got 2"), "{err}");
    let (code, err) = exemplar(&["trajectory", "--env", "0", "--theta", "-64,-1,NaN,-1,-1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("weight 2"), "{err}");
}

#[test]
fn refinement_gain_out_of_range_or_not_a_number_is_refused_with_the_value() {
    for (bad, says) in [
        ("1.5", "out of range"),
        ("-0.1", "out of range"),
        ("lots", "not a number"),
    ] {
        let arg = format!("--refine-min-gain={bad}");
        let (code, err) = exemplar(&["precompute", &arg]);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(bad) && err.contains(says), "{bad}: {err}");
    }
}

#[test]
fn hypothesis_index_out_of_range_is_refused_with_the_bound() {
    let (code, err) = exemplar(&["trajectory", "--env", "0", "--hypothesis", "2401"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("2401") && err.contains("0..2400"), "{err}");
}

#[test]
fn every_subcommand_has_help() {
    for sub in [
        "precompute",
        "trajectory",
        "model",
        "serve",
        "simulate",
        "export",
        "backup",
        "preflight",
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args([sub, "--help"])
            .output()
            .unwrap();
        assert!(out.status.success());
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"));
    }
}

/// `exemplar serve` answers /healthz at once (the precompute runs in the
/// background, /readyz 503 meanwhile) and stops cleanly on SIGTERM, closing
/// the database, even while the precompute is still running.
#[test]
fn serve_answers_healthz_during_start_up_and_stops_cleanly_on_sigterm() {
    use std::io::{Read, Write};
    use std::time::{Duration, Instant};

    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["serve", "--bind", &format!("127.0.0.1:{port}")])
        .arg("--db")
        .arg(dir.path().join("db/exemplar.db"))
        .arg("--cache-dir")
        .arg(dir.path().join("cache"))
        .env_remove("EXEMPLAR_CONFIG")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let get = |path: &str| -> Option<String> {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
        s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
        write!(
            s,
            "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        )
        .ok()?;
        let mut out = String::new();
        s.read_to_string(&mut out).ok()?;
        Some(out)
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    let health = loop {
        if let Some(r) = get("/healthz") {
            break r;
        }
        assert!(Instant::now() < deadline, "serve did not start");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(health.starts_with("HTTP/1.1 200"), "{health}");
    let ready = get("/readyz").unwrap();
    assert!(
        ready.starts_with("HTTP/1.1 503"),
        "the full precompute takes a while: {ready}"
    );
    assert!(dir.path().join("db/exemplar.db").exists());
    assert!(dir.path().join("db/worker-id.key").exists());
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    let code = loop {
        if let Some(code) = child.try_wait().unwrap() {
            break code;
        }
        assert!(Instant::now() < deadline, "serve did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut log = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut log)
        .unwrap();
    assert!(code.success(), "{code:?}: {log}");
    assert!(log.contains("the database is closed"), "{log}");
    // Its stderr is a pipe, not a terminal: plain text, no colour codes.
    assert!(!log.contains('\u{1b}'), "{log}");
    // The preflight's failures on the defaults, as warnings.
    assert!(
        log.contains("preflight: direct links are on") && log.contains("checks fail"),
        "{log}"
    );
}

/// `exemplar simulate` with `args` after `--url URL`, without an admin
/// token in the environment.
fn simulate(url: &str, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["simulate", "--url", url])
        .args(args)
        .env_remove("EXEMPLAR_ADMIN_TOKEN")
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn simulate_refuses_a_url_off_loopback_or_not_plain_http_naming_it() {
    let (code, err) = simulate(
        "http://192.0.2.7:3000",
        &["--participants", "1", "--concurrency", "1"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("192.0.2.7") && err.contains("--allow-remote"),
        "{err}"
    );
    let (code, err) = simulate(
        "https://127.0.0.1:3000",
        &["--participants", "1", "--concurrency", "1"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("https") && err.contains("plain HTTP"), "{err}");
    let (code, err) = simulate(
        "127.0.0.1 port 3000",
        &["--participants", "1", "--concurrency", "1"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("\"127.0.0.1 port 3000\""), "{err}");
}

#[test]
fn simulate_refuses_counts_below_one_naming_the_value() {
    for (flag, bad) in [
        ("--participants", "0"),
        ("--participants", "-3"),
        ("--concurrency", "0"),
        ("--participants", "many"),
    ] {
        let other = if flag == "--participants" {
            "--concurrency"
        } else {
            "--participants"
        };
        let args = [other, "2", flag, bad];
        let (code, err) = simulate("http://127.0.0.1:9", &args);
        assert_eq!(code, 2, "{flag} {bad}: {err}");
        assert!(
            err.contains(flag) && err.contains(bad),
            "{flag} {bad}: {err}"
        );
    }
}

#[test]
fn simulate_refuses_an_unknown_model_and_a_pilot_model_without_the_admin_token() {
    let (code, err) = simulate(
        "http://127.0.0.1:9",
        &[
            "--participants",
            "1",
            "--concurrency",
            "1",
            "--model",
            "clever",
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("clever") && err.contains("prob-reward"),
        "{err}"
    );
    let (code, err) = simulate(
        "http://127.0.0.1:9",
        &[
            "--participants",
            "1",
            "--concurrency",
            "1",
            "--model",
            "prob-reward",
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("prob-reward")
            && err.contains("--admin-token")
            && err.contains("EXEMPLAR_ADMIN_TOKEN"),
        "{err}"
    );
}

/// `serve --check-config` with the environment and options given.
fn check_config(env: &[(&str, &str)], args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["serve", "--check-config"])
        .args(args)
        .env_remove("EXEMPLAR_CONFIG")
        .envs(env.iter().copied())
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_command_line_overrides_the_environment_which_overrides_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("study.toml");
    std::fs::write(
        &file,
        "every = 2\n[precompute]\nrefine = 3\nblend_rounds = 0\n[teaching]\nseed = 4\n",
    )
    .unwrap();
    let env = [
        ("EXEMPLAR_CONFIG", file.to_str().unwrap()),
        ("EXEMPLAR_EVERY", "5"),
        ("EXEMPLAR_PRECOMPUTE_REFINE", "6"),
        ("EXEMPLAR_TEACHING_SEED", "7"),
    ];
    let (code, out, err) = check_config(&env, &["--every", "9"]);
    assert_eq!(code, 0, "{err}");
    let c: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(c["every"], 9, "the command line wins");
    assert_eq!(
        c["precompute"]["refine"], 6,
        "the environment beats the file"
    );
    assert_eq!(
        c["precompute"]["blend_rounds"], 0,
        "the file beats the default"
    );
    assert_eq!(c["teaching"]["seed"], 7);
    assert_eq!(c["teaching"]["epsilon"], 0.001, "the default");
}

#[test]
fn a_bad_configuration_value_is_refused_with_its_name_and_value() {
    let (code, _, err) = check_config(&[("EXEMPLAR_TEACHING_EPSILON", "2")], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("epsilon 2"), "{err}");
    let (code, _, err) = check_config(&[("EXEMPLAR_PRECOMPUTE_REFINE", "many")], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("EXEMPLAR_PRECOMPUTE_REFINE") && err.contains("many"),
        "{err}"
    );
    let (code, err) = exemplar(&["select", "--epsilon", "0", "--every", "1000"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("epsilon 0"), "{err}");
}
