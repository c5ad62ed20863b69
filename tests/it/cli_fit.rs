//! `exemplar fit` through the real binary: on a database a real server
//! wrote (the every-1000th grid, participants answering as a user model's
//! learner through `exemplar simulate`), before and after anyone took
//! part; refused naming the value for a bad count, lapse rate or database,
//! and naming the mismatch for a domain other than the plan's.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::one_server::{TOKEN, answers_200, cache_dir, free_port, serve, serve_with, stop};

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

    det_euclid_learners(port);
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

/// 27 simulated det-euclid learners (seed 4) take the study on `port`.
fn det_euclid_learners(port: u16) {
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
}

/// A server on `grid` answered by 27 simulated det-euclid learners: the
/// fit of their answers (`exemplar fit --json`, no bootstrap).
fn fit_of_a_study(dir: &Path, grid: (&str, &Path)) -> Value {
    let db = dir.join("answered.db");
    let port = free_port();
    let server = serve_with(port, &db, grid, &[]);
    wait_ready(port);
    det_euclid_learners(port);
    stop(server);
    let (code, out, err) = exemplar(
        &[
            "fit",
            "--json",
            "--mode",
            "debug",
            "--bootstrap",
            "0",
            "--every",
            grid.0,
            "--cache-dir",
            grid.1.to_str().unwrap(),
        ],
        Some(&db),
    );
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

fn wait_ready(port: u16) {
    let deadline = Instant::now() + Duration::from_secs(300);
    while !answers_200(port, "/readyz") {
        assert!(Instant::now() < deadline, "the server did not become ready");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// `select --fit` and `[teaching] fitted` on the fit of a real study (the
/// every-5th grid: the every-1000th holds too few environments for test
/// questions): the `fitted` condition is greedy under the fit's best model
/// at its τ/λ, the served plan's snapshot records the fit, and a fit file
/// of another domain, another Θ, without a fit or won by chance is refused
/// naming why.
#[test]
fn the_fitted_condition_teaches_with_the_fit_of_a_real_study() {
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    let every5 = crate::every5::cache_dir();
    let grid = ("5", every5.as_path());
    let fit = fit_of_a_study(dir, grid);
    let file = dir.join("fit.json");
    let text = serde_json::to_string_pretty(&fit).unwrap();
    std::fs::write(&file, &text).unwrap();
    let select = |fit_file: &Path, every: &str, cache: &Path| {
        exemplar(
            &[
                "select",
                "--json",
                "--every",
                every,
                "--cache-dir",
                cache.to_str().unwrap(),
                "--fit",
                fit_file.to_str().unwrap(),
            ],
            None,
        )
    };
    let (code, out, err) = select(&file, "5", &every5);
    assert_eq!(code, 0, "{err}");
    let plan: Value = serde_json::from_str(&out).unwrap();
    let best = fit["pooled"]["best"].as_str().unwrap();
    let best_fit = fit["pooled"]["models"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["model"] == best)
        .unwrap();
    let fitted = plan["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["condition"] == "fitted")
        .unwrap_or_else(|| panic!("no fitted condition: {out}"));
    assert_eq!(fitted["p_model"], best, "{fitted}");
    if let Some(v) = best_fit["parameter"].as_f64() {
        let ours = fitted["model"]["tau"]
            .as_f64()
            .or(fitted["model"]["lambda"].as_f64())
            .unwrap();
        assert_eq!(ours, v);
    }
    assert!(!fitted["environment_ids"].as_array().unwrap().is_empty());
    let source = &plan["config"]["fitted"]["source"];
    assert_eq!(source["plan_id"], 1);
    assert_eq!(source["participants"], fit["participants"]);
    assert_eq!(
        source["file_blake3"],
        blake3::hash(text.as_bytes()).to_hex().to_string()
    );

    // Refused, naming why.
    let (code, _, err) = select(&file, "1000", &cache_dir());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("fit.json") && err.contains("domain"), "{err}");
    let tampered = |name: &str, edit: &dyn Fn(&mut Value)| {
        let mut v = fit.clone();
        edit(&mut v);
        let path = dir.join(name);
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
        let (code, _, err) = select(&path, "5", &every5);
        assert_eq!(code, 2, "{name}: {err}");
        err
    };
    let err = tampered("theta.json", &|v| v["domain"]["hypotheses"] = 81.into());
    assert!(err.contains("Θ of 81 hypotheses"), "{err}");
    let err = tampered("chance.json", &|v| v["pooled"]["best"] = "chance".into());
    assert!(err.contains("chance fits the answers best"), "{err}");
    let err = tampered(
        "empty.json",
        &|v| v["pooled"] = serde_json::json!({"not_computable": "no valid participants yet", "reason": "no_participants"}),
    );
    assert!(
        err.contains("has no fit: no valid participants yet"),
        "{err}"
    );
    let (code, _, err) = select(&dir.join("absent.json"), "5", &every5);
    assert_eq!(code, 2);
    assert!(err.contains("absent.json"), "{err}");

    // Served: the snapshot records the fit and the fitted condition runs.
    let db = dir.join("fitted.db");
    let port = free_port();
    let conditions = "exact,fitted";
    let server = serve_with(
        port,
        &db,
        grid,
        &[
            ("EXEMPLAR_TEACHING_FITTED", file.to_str().unwrap()),
            ("EXEMPLAR_CONDITIONS", conditions),
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(300);
    while !answers_200(port, "/readyz") {
        assert!(
            Instant::now() < deadline,
            "the fitted server did not become ready"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    stop(server);
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let snapshots = runtime.block_on(async {
        let pool = exemplar::store::open_read_only(&db).await.unwrap();
        let s = exemplar::store::plan_snapshots(&mut pool.acquire().await.unwrap())
            .await
            .unwrap();
        pool.close().await;
        s
    });
    let snapshot = snapshots.values().next_back().unwrap();
    let recorded = snapshot
        .fitted
        .as_ref()
        .expect("the snapshot records the fit");
    assert_eq!(recorded.source.file_blake3, source["file_blake3"]);
    assert_eq!(recorded.model.kind().name(), best);
    let served = snapshot
        .conditions
        .iter()
        .find(|c| c.condition == exemplar::study::Condition::Fitted)
        .expect("the fitted condition is in the snapshot");
    let ids: Vec<u64> = served
        .examples
        .iter()
        .map(|e| e.environment_id.0 as u64)
        .collect();
    let selected: Vec<u64> = fitted["environment_ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(ids, selected);

    // Active without a fit file: refused before serving.
    let (code, _, err) = {
        let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args(["serve", "--check-config"])
            .env_remove("EXEMPLAR_CONFIG")
            .env("EXEMPLAR_CONDITIONS", conditions)
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    assert_ne!(code, 0, "{err}");
    assert!(err.contains("teaching.fitted"), "{err}");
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
