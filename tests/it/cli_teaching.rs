//! `exemplar select`, `exemplar evaluate` and `exemplar pilot`: bad input is refused with
//! exit code 2 and a message naming the value, before any domain is
//! loaded; good input prints the sequences, Table 2 and the pilot (on the reduced grid
//! `--every 5`, whose precompute cache `teaching` shares: `every5`).

use std::process::Command;

fn exemplar(args: &[&str]) -> (i32, String, String) {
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
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn refused(args: &[&str], names: &str) {
    let (code, _, err) = exemplar(args);
    assert_eq!(code, 2, "{args:?}: {err}");
    assert!(err.contains(names), "{args:?} should name {names:?}: {err}");
}

#[test]
fn unknown_condition_or_model_names_are_refused_by_name() {
    refused(&["select", "--condition", "noise-star"], "noise-star");
    refused(&["evaluate", "--condition", "Exact"], "Exact");
    refused(&["evaluate", "--model", "det-cosine"], "det-cosine");
    refused(&["pilot", "--model", "det-cosine"], "det-cosine");
    refused(&["pilot", "--condition", "noise-star"], "noise-star");
    refused(&["pilot", "--epsilon", "2"], "epsilon 2");
}

#[test]
fn epsilon_seed_and_threshold_out_of_range_are_refused_by_value() {
    refused(&["select", "--epsilon", "1.5"], "epsilon 1.5");
    refused(&["select", "--epsilon", "0"], "epsilon 0");
    refused(&["evaluate", "--epsilon", "nan"], "epsilon NaN");
    refused(&["select", "--seed", "-1"], "-1");
    refused(
        &["select", "--seed", "18446744073709551616"],
        "18446744073709551616",
    );
    refused(&["select", "--question-threshold", "-0.5"], "-0.5");
}

#[test]
fn a_margin_that_is_not_above_zero_is_refused_by_name() {
    for (value, names) in [
        ("0", "teaching.margin 0"),
        ("-0.5", "teaching.margin -0.5"),
        ("nan", "EXEMPLAR_TEACHING_MARGIN"),
        ("many", "EXEMPLAR_TEACHING_MARGIN"),
    ] {
        for command in ["select", "precompute"] {
            let out = Command::new(env!("CARGO_BIN_EXE_exemplar"))
                .args([command, "--json"])
                .env("EXEMPLAR_TEACHING_MARGIN", value)
                .env(
                    "EXEMPLAR_CACHE_DIR",
                    std::env::temp_dir().join("exemplar-cli-test-unused"),
                )
                .output()
                .expect("runs");
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{command} margin {value}: {err}"
            );
            assert!(err.contains(names), "{command} margin {value}: {err}");
        }
    }
}

#[test]
fn theta_star_outside_the_hypothesis_space_is_refused_with_the_weights() {
    refused(&["select", "--theta-star", "-64,-0.3,-1,-0.1,-0.5"], "-0.3");
    let (code, _, err) = exemplar(&["evaluate", "--theta-star", "-64,-0.3,-1,-0.1,-0.5"]);
    assert_eq!(code, 2);
    assert!(err.contains("not in Θ"), "{err}");
    refused(&["select", "--theta-star", "-64,-0.1"], "5 weights");
}

#[test]
fn select_evaluate_and_pilot_have_help() {
    for sub in ["select", "evaluate", "pilot"] {
        let (code, out, _) = exemplar(&[sub, "--help"]);
        assert_eq!(code, 0);
        assert!(
            out.contains("--condition") && out.contains("--seed"),
            "{out}"
        );
    }
}

#[test]
fn select_and_evaluate_print_the_nine_sequences_and_table_2_on_a_reduced_grid() {
    let dir = crate::every5::cache_dir();
    let dir = dir.to_str().unwrap();
    let common = ["--every", "5", "--cache-dir", dir];

    let (code, out, err) = exemplar(&[&["select", "--json"], &common[..]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    let conditions = v["conditions"].as_array().unwrap();
    let names: Vec<&str> = conditions
        .iter()
        .map(|c| c["condition"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "exact",
            "det-reward",
            "det-euclid",
            "strategy",
            "prob-reward",
            "prob-euclid",
            "random",
            "coverage-random",
            "coverage-noise"
        ]
    );
    for c in conditions {
        let ids = c["environment_ids"].as_array().unwrap();
        assert!(!ids.is_empty());
        assert_eq!(ids.len(), c["p_after"].as_array().unwrap().len());
        assert_eq!(ids.len(), c["strategies"].as_array().unwrap().len());
    }
    assert_eq!(v["questions"].as_array().unwrap().len(), 6);
    // The plan's scenes checked against δ: each one listed is below it.
    let a = &v["ambiguity"];
    assert_eq!(a["delta"], 0.001);
    assert!(a["scenes"].as_u64().unwrap() >= 6, "{a}");
    for s in a["ambiguous"].as_array().unwrap() {
        assert!(s["why"]["margin"].as_f64().unwrap() < 0.001, "{s}");
        assert!(!s["shown_in"].as_array().unwrap().is_empty(), "{s}");
    }
    // The reward distances clamped to 0 are counted, goal-only ones
    // included, and are solver noise: none is a library optimum beaten
    // by more than rounding (which would be a solver fault).
    let t = &v["distance_table"];
    let clamped = t["clamped_negative_rewards"].as_u64().unwrap();
    let goal_only = t["goal_only_clamped_pairs"].as_u64().unwrap();
    let most_negative = t["most_negative_reward"].as_f64().unwrap();
    assert!(goal_only <= clamped, "{t}");
    assert_eq!(clamped == 0, most_negative == 0.0, "{t}");
    assert!((-1e-8..=0.0).contains(&most_negative), "{t}");

    let (code, out, err) = exemplar(&[&["evaluate", "--json"], &common[..]].concat());
    assert_eq!(code, 0, "{err}");
    let e: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    let p = e["p"].as_array().unwrap();
    assert_eq!(p.len(), 6);
    assert!(p.iter().all(|row| row.as_array().unwrap().len() == 9));
    assert_eq!(
        p[0][0].as_f64(),
        Some(1.0),
        "exact IRL after the exact sequence"
    );

    let (code, out, err) = exemplar(
        &[
            &[
                "evaluate",
                "--model",
                "prob-strategy",
                "--condition",
                "strategy",
            ],
            &common[..],
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("Table 2") && out.contains("Fig. 2"), "{out}");
    let rows: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("Table 2"))
        .skip(2)
        .take(1)
        .collect();
    assert!(rows[0].starts_with("strategy"), "{out}");
}

#[test]
fn pilot_prints_predicted_accuracy_and_score_per_model_and_condition_on_a_reduced_grid() {
    let dir = crate::every5::cache_dir();
    let dir = dir.to_str().unwrap();
    let common = ["--every", "5", "--cache-dir", dir];

    let (code, out, err) = exemplar(&[&["pilot", "--json"], &common[..]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    let models = v["models"].as_array().unwrap();
    assert_eq!(models.len(), 6);
    assert_eq!(models[0]["kind"], "exact");
    let conditions = v["conditions"].as_array().unwrap();
    assert_eq!(conditions.len(), 9);
    for c in conditions {
        assert!(!c["training"].as_array().unwrap().is_empty());
        let by_model = c["by_model"].as_array().unwrap();
        assert_eq!(by_model.len(), 6);
        for m in by_model {
            let questions = m["questions"].as_array().unwrap();
            assert_eq!(questions.len(), 6);
            for q in questions {
                let sum: f64 = q["choice"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| p.as_f64().unwrap())
                    .sum();
                assert!((sum - 1.0).abs() < 1e-9, "{q}");
                assert_eq!(q["options"].as_array().unwrap().len(), 4);
                assert_eq!(q["confidence"].as_array().unwrap().len(), 4);
            }
        }
    }
    // Exact IRL, certain after the exact sequence, answers all six right
    // with confidence 5.
    assert_eq!(conditions[0]["condition"], "exact");
    assert_eq!(conditions[0]["by_model"][0]["expected_accuracy"], 1.0);
    assert_eq!(conditions[0]["by_model"][0]["expected_score"], 30.0);

    let (code, out, err) = exemplar(
        &[
            &["pilot", "--model", "prob-strategy", "--condition", "random"],
            &common[..],
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("expected accuracy") && out.contains("expected total confidence score"),
        "{out}"
    );
    let rows: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.starts_with("Pilot: expected accuracy"))
        .skip(1)
        .take(2)
        .collect();
    assert!(rows[0].trim() == "random", "one column: {out}");
    assert!(rows[1].starts_with("strategy"), "one row: {out}");
}
