//! The configuration's tests: defaults, TOML, environment and command
//! line in that order, and bad settings named.

use super::*;

#[test]
fn defaults_need_no_file_and_no_environment() {
    let c = Config::default();
    assert_eq!(c.bind, "127.0.0.1:3000");
    assert_eq!(c.db, PathBuf::from("./data/exemplar.db"));
    assert_eq!(c.cache_dir, PathBuf::from("./data/cache"));
    assert_eq!(c.study.active_conditions.len(), 9);
    assert_eq!(c.in_progress_cutoff(), Duration::from_secs(1800));
    assert_eq!(c.worker_key_path(), PathBuf::from("./data/worker-id.key"));
    c.validate().unwrap();
}

#[test]
fn toml_then_environment_override_the_defaults() {
    let mut c = Config::from_toml(
        "bind = \"127.0.0.1:8080\"\n[study]\nactive_conditions = [\"exact\", \"random\"]\ntarget_per_condition = 5\n",
    )
    .unwrap();
    assert_eq!(c.bind, "127.0.0.1:8080");
    assert_eq!(
        c.study.active_conditions,
        vec![Condition::Exact, Condition::Random]
    );
    c.apply_env(|k| match k {
        "EXEMPLAR_BIND" => Some("127.0.0.1:9".into()),
        "EXEMPLAR_ADMIN_TOKEN" => Some("a-secret-of-some-length".into()),
        "EXEMPLAR_CONDITIONS" => Some("coverage-random, coverage-noise".into()),
        _ => None,
    })
    .unwrap();
    assert_eq!(c.bind, "127.0.0.1:9");
    assert_eq!(c.admin.token.as_deref(), Some("a-secret-of-some-length"));
    assert_eq!(
        c.study.active_conditions,
        vec![Condition::CoverageRandom, Condition::CoverageNoise]
    );
    assert_eq!(c.study.target_per_condition, 5);
}

#[test]
fn the_documented_example_file_parses_to_exactly_the_defaults() {
    let c = Config::from_toml(include_str!("../../docs/study.example.toml")).unwrap();
    assert_eq!(c.to_json(), Config::default().to_json());
    // And it shows every setting: each key of the defaults is in it.
    let text = include_str!("../../docs/study.example.toml");
    for (section, value) in Config::default().to_json().as_object().unwrap() {
        match value.as_object() {
            Some(keys) => {
                assert!(text.contains(&format!("[{section}]")), "[{section}]");
                for key in keys.keys() {
                    assert!(text.contains(&format!("{key} =")), "{section}.{key}");
                }
            }
            None => assert!(text.contains(&format!("{section} =")), "{section}"),
        }
    }
}

#[test]
fn unknown_keys_and_conditions_are_rejected() {
    assert!(Config::from_toml("bnd = \"x\"").is_err());
    assert!(Config::from_toml("[study]\nactive_conditions = [\"nope\"]").is_err());
    assert!(Config::from_toml("[teaching]\nsed = 3").is_err());
    let mut c = Config::default();
    assert!(c.apply_env(|_| Some("nope".into())).is_err());
}

/// Loads with a file of `toml`, the environment `env` and the command
/// line setting what `cli` sets.
fn load(toml: &str, env: &[(&str, &str)], cli: impl FnOnce(&mut Config)) -> anyhow::Result<Config> {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("study.toml");
    std::fs::write(&file, toml).unwrap();
    let env: Vec<(String, String)> = env
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    Config::load_from(
        Some(&file),
        |k| env.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone()),
        |c| {
            cli(c);
            Ok(())
        },
    )
}

#[test]
fn domain_and_teaching_settings_flow_from_defaults_through_toml_and_environment_to_the_command_line()
 {
    let d = load("", &[], |_| {}).unwrap();
    assert_eq!(d.to_json(), Config::default().to_json());
    assert_eq!(d.teaching_config().unwrap(), TeachingConfig::default());
    assert_eq!(
        crate::driving::cache::key(&d.precompute_settings()),
        crate::driving::cache::key(&PrecomputeSettings::default())
    );

    let toml = "every = 3\n[precompute]\nrefine = 7\nblend_rounds = 1\n\
                [teaching]\nseed = 5\nepsilon = 0.01\nmax_examples = 4\n";
    let f = load(toml, &[], |_| {}).unwrap();
    assert_eq!(
        (f.every, f.precompute.refine, f.precompute.blend_rounds),
        (3, 7, 1)
    );
    let t = f.teaching_config().unwrap();
    assert_eq!((t.seed, t.epsilon, t.max_examples), (5, 0.01, 4));
    assert_eq!(t.questions, crate::teaching::QuestionRule::Paper);
    let d = load("[teaching]\nquestions = \"discriminative\"\n", &[], |_| {}).unwrap();
    assert_eq!(
        d.teaching_config().unwrap().questions,
        crate::teaching::QuestionRule::Discriminative
    );
    let e = load(
        "",
        &[("EXEMPLAR_TEACHING_QUESTIONS", "discriminative")],
        |_| {},
    )
    .unwrap();
    assert_eq!(
        e.teaching_config().unwrap().questions,
        crate::teaching::QuestionRule::Discriminative
    );
    // Untouched keys keep their defaults.
    assert_eq!(t.min_rise, TeachingConfig::default().min_rise);
    let s = f.precompute_settings();
    assert_eq!((s.tuning.refine, s.tuning.blend_rounds), (7, 1));
    assert_eq!(s.environments.as_ref().map(|e| e[1]), Some(EnvId(3)));

    let env = [
        ("EXEMPLAR_EVERY", "11"),
        ("EXEMPLAR_PRECOMPUTE_REFINE", "9"),
        ("EXEMPLAR_TEACHING_SEED", "6"),
        ("EXEMPLAR_TEACHING_PARAMETER_GRID", "0.1, 1, 10"),
        ("EXEMPLAR_TEACHING_THETA_STAR", "-64,-0.1,-1,-0.1,-0.5"),
    ];
    let e = load(toml, &env, |_| {}).unwrap();
    assert_eq!((e.every, e.precompute.refine), (11, 9));
    assert_eq!(e.precompute.blend_rounds, 1, "from the file");
    let t = e.teaching_config().unwrap();
    assert_eq!((t.seed, t.epsilon), (6, 0.01));
    assert_eq!(t.parameter_grid, vec![0.1, 1.0, 10.0]);
    let hyps = Hypotheses::grid(PrecomputeSettings::default().theta_half_width);
    assert_eq!(t.target, Some(hyps.star));

    let c = load(toml, &env, |c| {
        c.every = 2;
        c.teaching.seed = 8;
    })
    .unwrap();
    assert_eq!((c.every, c.precompute.refine), (2, 9));
    assert_eq!(c.teaching_config().unwrap().seed, 8);
}

#[test]
fn a_bad_setting_names_itself_and_its_value() {
    /// (file, environment, what the error must say).
    type Case<'a> = (&'a str, &'a [(&'a str, &'a str)], &'a [&'a str]);
    let cases: [Case; 11] = [
        (
            "",
            &[("EXEMPLAR_TEACHING_SEED", "x1")],
            &["EXEMPLAR_TEACHING_SEED", "x1"],
        ),
        ("", &[("EXEMPLAR_EVERY", "-2")], &["EXEMPLAR_EVERY", "-2"]),
        (
            "",
            &[("EXEMPLAR_TEACHING_PARAMETER_GRID", "1,ten")],
            &["EXEMPLAR_TEACHING_PARAMETER_GRID", "ten"],
        ),
        ("[teaching]\nepsilon = 1.5\n", &[], &["epsilon", "1.5"]),
        (
            "[teaching]\ntheta_star = [-64.0, -0.3, -1.0, -0.1, -0.5]\n",
            &[],
            &["theta_star", "-0.3", "not in Θ"],
        ),
        (
            "[precompute]\nrefine_min_gain = 2.0\n",
            &[],
            &["refine_min_gain", "2"],
        ),
        ("every = 0\n", &[], &["every", "0"]),
        (
            "[teaching]\nquestions = \"clever\"\n",
            &[],
            &["clever", "paper", "discriminative"],
        ),
        (
            "",
            &[("EXEMPLAR_TEACHING_QUESTIONS", "best")],
            &["EXEMPLAR_TEACHING_QUESTIONS", "best", "discriminative"],
        ),
        (
            "[teaching]\nambiguous = \"hide\"\n",
            &[],
            &["hide", "report", "avoid"],
        ),
        (
            "",
            &[("EXEMPLAR_TEACHING_AMBIGUOUS", "sometimes")],
            &["EXEMPLAR_TEACHING_AMBIGUOUS", "sometimes"],
        ),
    ];
    for (toml, env, says) in cases {
        let e = format!("{:#}", load(toml, env, |_| {}).unwrap_err());
        for s in says {
            assert!(e.contains(s), "{toml:?} {env:?}: {e:?} lacks {s:?}");
        }
    }
}

#[test]
fn every_key_of_precompute_and_teaching_has_its_environment_variable() {
    let defaults = Config::default().to_json();
    for section in ["precompute", "teaching"] {
        let keys = defaults[section].as_object().unwrap();
        for (key, value) in keys {
            // Each key set to a value of its kind, as text.
            let text = match value {
                serde_json::Value::Number(n) if n.is_u64() => (n.as_u64().unwrap() + 1).to_string(),
                serde_json::Value::Number(n) => (n.as_f64().unwrap() / 2.0).to_string(),
                serde_json::Value::Array(items) => items
                    .iter()
                    .take(3)
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(","),
                serde_json::Value::String(s) if key == "questions" => {
                    assert_eq!(s, "paper");
                    "discriminative".to_string()
                }
                serde_json::Value::String(s) if key == "ambiguous" => {
                    assert_eq!(s, "report");
                    "avoid".to_string()
                }
                serde_json::Value::Null if key == "theta_star" => "-64,-0.1,-1,-0.1,-0.5".into(),
                serde_json::Value::Null if key == "fitted" => continue, // read from a file
                other => panic!("[{section}] {key} = {other}: no case for it in this test"),
            };
            let name = format!("EXEMPLAR_{section}_{key}").to_uppercase();
            let mut c = Config::default();
            c.apply_env(|n| (n == name).then(|| text.clone()))
                .unwrap_or_else(|e| panic!("{name}={text}: {e:#}"));
            let after = c.to_json();
            assert_ne!(after[section][key], *value, "{name}={text} changed nothing");
            // Only that key.
            for (other, v) in keys {
                if other != key {
                    assert_eq!(after[section][other], *v, "{name} moved {other}");
                }
            }
        }
    }
}

#[test]
fn every_precompute_flag_is_a_key_of_the_section_and_every_key_a_flag() {
    use crate::cli::PrecomputeFlags;
    let flags = PrecomputeFlags {
        refine: Some(1),
        refine_iterations: Some(2),
        refine_patience: Some(3),
        refine_min_gain: Some(0.25),
        blend_rounds: Some(4),
        exact_polish_iterations: Some(5),
        exact_polish_candidates: Some(6),
    };
    let mut p = PrecomputeTuning::default();
    merge_keys(&mut p, &flags).unwrap();
    let set = serde_json::to_value(&flags).unwrap();
    let all = serde_json::to_value(&p).unwrap();
    // Every key set, to its flag's value.
    assert_eq!(
        set, all,
        "a key of [precompute] without a flag, or the reverse"
    );
    // Unset flags change nothing.
    let mut q = PrecomputeTuning::default();
    merge_keys(&mut q, &PrecomputeFlags::default()).unwrap();
    assert_eq!(q, PrecomputeTuning::default());
}
