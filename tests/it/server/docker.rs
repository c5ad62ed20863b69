//! The Dockerfile, tested as far as this machine allows (it cannot pull
//! base images): its runtime stage is read instruction by instruction, its
//! command line is run with its environment (`serve --check-config`, which
//! loads and validates the configuration the container would use), and its
//! HEALTHCHECK command is run against a real server.

use std::collections::BTreeMap;
use std::path::Path;

use crate::helpers::{spawn_app, spawn_app_with};

/// One instruction of a Dockerfile: its keyword and its arguments, with
/// line continuations joined and comments dropped.
#[derive(Debug)]
struct Instruction {
    keyword: String,
    args: String,
}

fn parse_dockerfile(text: &str) -> Vec<Instruction> {
    let mut out = Vec::new();
    let mut current = String::new();
    for line in text.lines() {
        let trimmed = line.trim();
        if trimmed.starts_with('#') || (trimmed.is_empty() && current.is_empty()) {
            continue;
        }
        if let Some(head) = trimmed.strip_suffix('\\') {
            current.push_str(head);
            current.push(' ');
            continue;
        }
        current.push_str(trimmed);
        let (keyword, args) = current.split_once(' ').unwrap_or((&current, ""));
        out.push(Instruction {
            keyword: keyword.to_ascii_uppercase(),
            args: args.trim().to_string(),
        });
        current.clear();
    }
    assert!(current.is_empty(), "the Dockerfile ends in a continuation");
    out
}

/// An exec-form argument list (`["a", "b"]`).
fn exec_form(args: &str) -> Vec<String> {
    serde_json::from_str(args).unwrap_or_else(|e| panic!("not an exec-form list: {args} ({e})"))
}

/// `K=V K2=V2` pairs of an ENV instruction (values without spaces).
fn env_pairs(args: &str) -> Vec<(String, String)> {
    args.split_whitespace()
        .map(|kv| {
            let (k, v) = kv.split_once('=').expect("ENV K=V");
            (k.to_string(), v.trim_matches('"').to_string())
        })
        .collect()
}

/// The runtime (last) stage's instructions.
fn runtime_stage() -> Vec<Instruction> {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Dockerfile"))
        .expect("a Dockerfile at the top level");
    let all = parse_dockerfile(&text);
    let froms: Vec<usize> = all
        .iter()
        .enumerate()
        .filter(|(_, i)| i.keyword == "FROM")
        .map(|(k, _)| k)
        .collect();
    assert!(froms.len() >= 2, "multi-stage: a build and a runtime stage");
    all.into_iter().skip(*froms.last().unwrap()).collect()
}

fn only<'a>(stage: &'a [Instruction], keyword: &str) -> &'a Instruction {
    let found: Vec<_> = stage.iter().filter(|i| i.keyword == keyword).collect();
    assert_eq!(found.len(), 1, "one {keyword} in the runtime stage");
    found[0]
}

fn runtime_env(stage: &[Instruction]) -> BTreeMap<String, String> {
    stage
        .iter()
        .filter(|i| i.keyword == "ENV")
        .flat_map(|i| env_pairs(&i.args))
        .collect()
}

#[test]
fn the_runtime_stage_is_slim_unprivileged_and_keeps_its_data_on_a_volume() {
    let stage = runtime_stage();
    let from = &stage[0].args;
    assert!(from.contains("slim"), "slim runtime image, not {from}");
    let user = &only(&stage, "USER").args;
    assert!(
        !user.starts_with("root") && !user.starts_with('0'),
        "runs as a non-root user, not {user}"
    );
    assert_eq!(exec_form(&only(&stage, "VOLUME").args), ["/data"]);
    let env = runtime_env(&stage);
    for key in ["EXEMPLAR_DB", "EXEMPLAR_CACHE_DIR"] {
        assert!(env[key].starts_with("/data/"), "{key} on the volume");
    }
    let port = env["EXEMPLAR_BIND"].rsplit(':').next().unwrap().to_string();
    assert_eq!(only(&stage, "EXPOSE").args, port, "EXPOSE the bound port");
    // Every file the image copies from the build context exists and is not
    // excluded from it.
    let ignore =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(".dockerignore"))
            .expect("a .dockerignore");
    for entry in ["/target", "/data", "/.git"] {
        assert!(
            ignore.lines().any(|l| l.trim() == entry),
            ".dockerignore leaves out {entry}"
        );
    }
    for copy in stage
        .iter()
        .filter(|i| i.keyword == "COPY" && !i.args.starts_with("--from"))
    {
        let source = copy.args.split_whitespace().next().unwrap();
        assert!(
            Path::new(env!("CARGO_MANIFEST_DIR")).join(source).is_file(),
            "COPY {source}: no such file"
        );
    }
}

#[test]
fn the_image_reads_the_study_texts_from_the_data_volume() {
    let stage = runtime_stage();
    let env = runtime_env(&stage);
    // Relative paths are from the working directory, which is the volume.
    assert_eq!(only(&stage, "WORKDIR").args, "/data");
    let mut argv = exec_form(&only(&stage, "ENTRYPOINT").args);
    argv.extend(exec_form(&only(&stage, "CMD").args));
    let volume = tempfile::tempdir().unwrap();
    let check = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args(&argv[1..])
            .arg("--check-config")
            .env_clear()
            .envs(&env)
            .env("EXEMPLAR_CONSENT_FILE", "consent.md")
            .current_dir(volume.path())
            .output()
            .unwrap()
    };
    let missing = check();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("consent.md"));
    std::fs::write(volume.path().join("consent.md"), "Approved consent.\n").unwrap();
    let found = check();
    assert!(
        found.status.success(),
        "{}",
        String::from_utf8_lossy(&found.stderr)
    );
    let config: serde_json::Value = serde_json::from_slice(&found.stdout).unwrap();
    assert_eq!(config["study"]["consent_file"], "consent.md");
}

#[test]
fn the_image_command_line_parses_with_the_image_environment() {
    let stage = runtime_stage();
    let env = runtime_env(&stage);
    let mut argv = exec_form(&only(&stage, "ENTRYPOINT").args);
    argv.extend(exec_form(&only(&stage, "CMD").args));
    assert_eq!(argv[0], "exemplar", "the entry point is the binary");
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(&argv[1..])
        .arg("--check-config")
        .env_clear()
        .envs(&env)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{argv:?} --check-config: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(config["bind"], env["EXEMPLAR_BIND"].as_str());
    assert_eq!(config["db"], env["EXEMPLAR_DB"].as_str());
    assert_eq!(config["cache_dir"], env["EXEMPLAR_CACHE_DIR"].as_str());
    assert_eq!(config["admin"]["token"], "(none)");
    // Nothing was created by checking.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);

    // A bad value in the container's environment is named.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(&argv[1..])
        .arg("--check-config")
        .env_clear()
        .envs(&env)
        .env("EXEMPLAR_TRUST_FORWARDED_FOR", "sometimes")
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("EXEMPLAR_TRUST_FORWARDED_FOR") && stderr.contains("sometimes"),
        "{stderr}"
    );
}

/// The HEALTHCHECK's command with its URL pointed at `address`.
fn healthcheck_command(address: &str) -> Vec<String> {
    let stage = runtime_stage();
    let check = only(&stage, "HEALTHCHECK");
    let (_, cmd) = check
        .args
        .split_once("CMD")
        .expect("HEALTHCHECK ... CMD [...]");
    let mut argv = exec_form(cmd.trim());
    assert_eq!(
        &argv[..2],
        ["exemplar", "healthcheck"],
        "no curl in a slim image"
    );
    let url = argv.iter().position(|a| a == "--url").expect("--url") + 1;
    assert!(
        argv[url].starts_with("http://127.0.0.1:"),
        "asks its own loopback port"
    );
    argv[url] = address.to_string();
    argv
}

async fn run_healthcheck(argv: Vec<String>) -> std::process::Output {
    tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args(&argv[1..])
            .output()
            .unwrap()
    })
    .await
    .unwrap()
}

#[tokio::test]
async fn the_image_healthcheck_passes_on_a_ready_server_and_fails_on_a_starting_one() {
    let app = spawn_app().await;
    let out = run_healthcheck(healthcheck_command(&app.address)).await;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    app.stop().await;

    let starting = spawn_app_with(|_| {}, false).await;
    let out = run_healthcheck(healthcheck_command(&starting.address)).await;
    assert_eq!(out.status.code(), Some(1));
    starting.stop().await;
}
