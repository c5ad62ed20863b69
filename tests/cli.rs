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
fn hypothesis_index_out_of_range_is_refused_with_the_bound() {
    let (code, err) = exemplar(&["trajectory", "--env", "0", "--hypothesis", "2401"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("2401") && err.contains("0..2400"), "{err}");
}

#[test]
fn every_subcommand_has_help() {
    for sub in ["precompute", "trajectory", "model"] {
        let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args([sub, "--help"])
            .output()
            .unwrap();
        assert!(out.status.success());
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"));
    }
}
