//! `exemplar fit` through the real binary: on a database a real server
//! wrote (the every-1000th grid, participants answering as a user model's
//! learner through `exemplar simulate`), before and after anyone took
//! part; refused naming the value for a bad count, lapse rate or database,
//! and naming the mismatch for a domain other than the plan's.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::one_server::{TOKEN, answers_200, cache_dir, free_port, serve, stop};

fn exemplar(args: &[&str], db: Option<&Path>) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_exemplar"));
    c.args(args)
        .env_remove("EXEMPLAR_CONFIG")
        .env_remove("EXEMPLAR_DB");
    if let Some(db) = db {
        c.arg("--db").arg(db);
    }
    let out = c.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn fit_json(db: &Path, extra: &[&str]) -> Value {
    let cache = cache_dir();
    let mut args = vec![
        "fit",
        "--json",
        "--mode",
        "debug",
        "--every",
        "1000",
        "--cache-dir",
    ];
    args.push(cache.to_str().unwrap());
    args.extend_from_slice(extra);
    let (code, out, err) = exemplar(&args, Some(db));
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

#[test]
fn fit_reads_the_answers_a_real_server_stored_and_refuses_another_domain() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("exemplar.db");
    let port = free_port();
    let server = serve(port, &db);
    let deadline = Instant::now() + Duration::from_secs(300);
    while !answers_200(port, "/readyz") {
        assert!(Instant::now() < deadline, "the server did not become ready");
        std::thread::sleep(Duration::from_millis(200));
    }

    // The plan is stored, nobody has taken part: not computable, with why.
    let empty = fit_json(&db, &["--bootstrap", "0"]);
    assert_eq!(empty["plan_id"], 1);
    assert_eq!(empty["participants"], 0);
    assert_eq!(empty["pooled"]["reason"], "no_participants", "{empty}");
    assert_eq!(empty["conditions"].as_array().unwrap().len(), 9);

    let url = format!("http://127.0.0.1:{port}");
    let (code, _, err) = exemplar(
        &[
            "simulate",
            "--url",
            &url,
            "--participants",
            "27",
            "--concurrency",
            "3",
            "--model",
            "det-euclid",
            "--no-pauses",
            "--entry",
            "direct",
            "--seed",
            "4",
            "--admin-token",
            TOKEN,
        ],
        None,
    );
    assert_eq!(code, 0, "{err}");
    // Read while the server runs (the database is opened read-only).
    let fit = fit_json(&db, &["--bootstrap", "40"]);
    stop(server);

    assert_eq!(fit["participants"], 27, "{fit}");
    assert_eq!(fit["answers"], 27 * 6);
    assert_eq!(fit["left_out"]["incomplete"], 0);
    let per_group: u64 = fit["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["participants"].as_u64().unwrap())
        .sum();
    assert_eq!(per_group, 27);
    let pooled = &fit["pooled"];
    let models = pooled["models"].as_array().unwrap();
    assert_eq!(models.len(), 7);
    let chance = models.iter().find(|m| m["model"] == "chance").unwrap();
    let expected = -(27.0 * 6.0) * 4f64.ln();
    assert!((chance["log_likelihood"].as_f64().unwrap() - expected).abs() < 1e-9);
    // Learners of det-euclid answer far better than chance under their
    // own model.
    let det = models.iter().find(|m| m["model"] == "det-euclid").unwrap();
    assert!(
        det["vs_chance"]["p_value"].as_f64().unwrap() < 1e-6,
        "{det}"
    );
    assert!(pooled["best"].is_string());
    let boot = &fit["pooled_bootstrap"];
    assert_eq!(boot["resamples"], 40);
    let wins: f64 = boot["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["wins"].as_f64().unwrap())
        .sum();
    assert!((wins - 1.0).abs() < 1e-9);

    // The every-5th domain is not the one the plan was made on.
    let every5 = crate::every5::cache_dir();
    let (code, _, err) = exemplar(
        &[
            "fit",
            "--mode",
            "debug",
            "--every",
            "5",
            "--cache-dir",
            every5.to_str().unwrap(),
        ],
        Some(&db),
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("plan 1") && err.contains("domain"), "{err}");
    // A plan the database does not have.
    let cache = cache_dir();
    let (code, _, err) = exemplar(
        &[
            "fit",
            "--plan",
            "9",
            "--every",
            "1000",
            "--cache-dir",
            cache.to_str().unwrap(),
        ],
        Some(&db),
    );
    assert_eq!(code, 2);
    assert!(err.contains("--plan 9"), "{err}");
}

#[test]
fn bad_counts_lapse_rates_and_databases_are_refused_naming_them() {
    for (args, named) in [
        (vec!["fit", "--recovery", "0"], "--recovery"),
        (vec!["fit", "--recovery", "many"], "--recovery"),
        (
            vec!["fit", "--recovery", "10", "--studies", "0"],
            "--studies",
        ),
        (vec!["fit", "--recovery", "10", "--lapse", "0.1,1.5"], "1.5"),
        (vec!["fit", "--mode", "prod"], "--mode"),
    ] {
        let (code, _, err) = exemplar(&args, None);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
    }
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nothing.db");
    let (code, _, err) = exemplar(&["fit"], Some(&missing));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nothing.db"), "{err}");
}
