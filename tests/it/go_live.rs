//! Going live from the command line: `exemplar preflight` on the defaults
//! and on the documented go-live configuration (docs/go-live.example.toml),
//! and `serve` refusing a bad study text or key before it starts anything.

use std::path::Path;
use std::process::{Command, Output};

/// Every reduced-grid run here: one environment in 5,000 (five of them).
const EVERY: &str = "5000";

/// `exemplar` in `dir`, with no `EXEMPLAR_*` variable but `env`.
fn exemplar_in(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_exemplar"));
    c.current_dir(dir).args(args);
    for (k, _) in std::env::vars().filter(|(k, _)| k.starts_with("EXEMPLAR_")) {
        c.env_remove(k);
    }
    c.envs(env.iter().copied()).output().expect("runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn line_of<'a>(out: &'a str, check: &str) -> &'a str {
    out.lines()
        .find(|l| l.split_whitespace().nth(1) == Some(check))
        .unwrap_or_else(|| panic!("no line for {check}: {out}"))
}

#[test]
fn preflight_on_the_defaults_fails_naming_consent_direct_links_and_the_completion_code() {
    let dir = tempfile::tempdir().unwrap();
    let out = exemplar_in(dir.path(), &["preflight", "--every", EVERY], &[]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}{}", text(&out.stderr));
    for check in ["consent", "direct_links", "prolific_completion_code"] {
        let line = line_of(&stdout, check);
        assert!(line.starts_with("FAIL"), "{line}");
        assert!(line.contains("fix:"), "{line}");
    }
    assert!(line_of(&stdout, "consent").contains("placeholder"));
    assert!(line_of(&stdout, "direct_links").contains("direct_links = false"));
    assert!(line_of(&stdout, "prolific_completion_code").contains("\"EXEMPLAR\""));
    // The same as JSON.
    let out = exemplar_in(dir.path(), &["preflight", "--every", EVERY, "--json"], &[]);
    assert_eq!(out.status.code(), Some(1));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["ok"], false);
    let failed: Vec<&str> = report["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["ok"] == false)
        .map(|c| c["check"].as_str().unwrap())
        .collect();
    for check in ["consent", "direct_links", "prolific_completion_code"] {
        assert!(failed.contains(&check), "{failed:?}");
    }
    // A preflight changes nothing: no database, no cache.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn preflight_on_the_documented_go_live_configuration_passes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/docs/go-live.example.toml"),
        d.join("go-live.toml"),
    )
    .unwrap();
    std::fs::write(
        d.join("consent.md"),
        "You are invited to take part in a study of the Example Lab.\n",
    )
    .unwrap();
    let token = [("EXEMPLAR_ADMIN_TOKEN", "a-token-nobody-else-knows-0123")];
    let domain = ["--config", "go-live.toml", "--every", EVERY];
    let pre = exemplar_in(d, &[&["precompute"][..], &domain[..]].concat(), &[]);
    assert!(pre.status.success(), "{}", text(&pre.stderr));
    let preflight = |extra: &[&str]| {
        exemplar_in(
            d,
            &[&["preflight"][..], &domain[..], extra].concat(),
            &token,
        )
    };
    let out = preflight(&[]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}{}", text(&out.stderr));
    assert!(stdout.ends_with("all 13 checks pass\n"), "{stdout}");
    assert!(line_of(&stdout, "consent").contains("consent.md"));

    // A backup is recorded beside the database and judged by its age; one
    // that vanished fails.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        exemplar::store::connect(&d.join("data/exemplar.db"))
            .await
            .unwrap()
            .close()
            .await
    });
    let backup = exemplar_in(
        d,
        &[
            "backup",
            "--db",
            "data/exemplar.db",
            "--out",
            "backups/b.db",
        ],
        &[],
    );
    assert!(backup.status.success(), "{}", text(&backup.stderr));
    let out = preflight(&[]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(
        line_of(&stdout, "backup").contains("backups/b.db"),
        "{stdout}"
    );
    std::fs::remove_file(d.join("backups/b.db")).unwrap();
    let out = preflight(&[]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(line_of(&stdout, "backup").starts_with("FAIL"), "{stdout}");
    assert!(line_of(&stdout, "backup").contains("gone"), "{stdout}");

    // A cache of other settings fails, and says to precompute.
    let out = preflight(&["--refine", "3"]);
    let stdout = text(&out.stdout);
    let line = line_of(&stdout, "domain_cache");
    assert!(
        line.starts_with("FAIL") && line.contains("other settings"),
        "{line}"
    );
    assert!(line.contains("exemplar precompute"), "{line}");

    // A test-only setting left in a live configuration fails, named.
    let mut toml = std::fs::read_to_string(d.join("go-live.toml")).unwrap();
    toml.push_str("\n[testing]\nmax_page_count = 40\n");
    std::fs::write(d.join("go-live.toml"), toml).unwrap();
    let out = preflight(&[]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let line = line_of(&stdout, "test_only_settings");
    assert!(
        line.starts_with("FAIL") && line.contains("max_page_count = 40"),
        "{line}"
    );
}

#[test]
fn serve_refuses_a_missing_large_or_unknown_setting_before_it_starts_anything() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let serve = |config: &str| {
        std::fs::write(d.join("study.toml"), config).unwrap();
        exemplar_in(
            d,
            &["serve", "--config", "study.toml", "--bind", "127.0.0.1:0"],
            &[],
        )
    };
    let out = serve("[study]\nconsent_file = \"missing-consent.md\"\n");
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("consent_file") && err.contains("missing-consent.md"),
        "{err}"
    );

    std::fs::write(d.join("huge.md"), "a".repeat(64 * 1024 + 1)).unwrap();
    let out = serve("[study]\ncompletion_file = \"huge.md\"\n");
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("completion_file") && err.contains("huge.md") && err.contains("64 KiB"),
        "{err}"
    );

    let out = serve("[study]\nconsent_fle = \"consent.md\"\n");
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("consent_fle"), "{err}");

    // Nothing was started: no database, no key, no cache.
    let mut left: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["huge.md", "study.toml"]);
}
