//! The fit of the user models against the independent Python reference of
//! `tests/fixtures/fit/` (`make_fixtures.py`: the learners' posteriors and
//! the choice rule recomputed in NumPy from `exemplar trajectory
//! --all-hypotheses` on the every-5th grid, maximised with SciPy), and the
//! simulated recovery on the reduced grid's plan.

use serde_json::Value;

use exemplar::driving::env::EnvId;
use exemplar::study::fit::recovery::{RecoverySettings, recovery};
use exemplar::study::fit::{
    Design, DesignGroup, FitModel, Fitter, Responses, ScopeFit, Search, log_likelihood,
};
use exemplar::teaching::{ModelKind, TestQuestion};

fn reference() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/fit/reference.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).expect("the fixture")).expect("JSON")
}

fn design(r: &Value) -> Design {
    let f = crate::teaching::fixture();
    assert_eq!(r["hypotheses"], f.domain.hypotheses.len());
    let groups = r["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| DesignGroup {
            condition: g["condition"].as_str().unwrap().parse().unwrap(),
            training: serde_json::from_value(g["training"].clone()).unwrap(),
        })
        .collect();
    let questions = r["questions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| TestQuestion {
            environment_id: EnvId(q["environment_id"].as_u64().unwrap() as usize),
            options: serde_json::from_value(q["options"].clone()).unwrap(),
            correct: q["correct"].as_u64().unwrap() as usize,
        })
        .collect();
    Design::new(f.domain, &f.table, groups, questions).expect("the fixture's design")
}

fn participants(r: &Value) -> Vec<Responses> {
    r["participants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Responses {
            group: p["group"].as_u64().unwrap() as usize,
            choices: serde_json::from_value(p["choices"].clone()).unwrap(),
        })
        .collect()
}

fn kind(name: &str) -> ModelKind {
    name.parse().expect("a user model")
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn predictions_equal_the_python_references() {
    let r = reference();
    let d = design(&r);
    let mut worst = 0.0f64;
    for p in r["predictions"].as_array().unwrap() {
        let name = p["model"].as_str().unwrap();
        let (g, q) = (
            p["group"].as_u64().unwrap() as usize,
            p["question"].as_u64().unwrap() as usize,
        );
        let pi = if name == "chance" {
            vec![0.25; d.groups.len() * d.block()]
        } else {
            d.predictions(&kind(name).with_parameter(p["parameter"].as_f64().unwrap_or(0.0)))
        };
        for j in 0..4 {
            let want = p["choice"][j].as_f64().unwrap();
            worst = worst.max((pi[g * d.block() + q * 4 + j] - want).abs());
        }
    }
    assert!(worst < 1e-12, "largest difference {worst:e}");
}

#[test]
fn log_likelihoods_equal_the_python_references_to_1e_9() {
    let r = reference();
    let d = design(&r);
    let counts = d.counts(&participants(&r)).unwrap();
    let mut checked = 0;
    for p in r["points"].as_array().unwrap() {
        let name = p["model"].as_str().unwrap();
        let lapse = p["lapse"].as_f64().unwrap();
        let ours = if name == "chance" {
            counts.cells.iter().sum::<f64>() * 0.25f64.ln()
        } else {
            let model = kind(name).with_parameter(p["parameter"].as_f64().unwrap_or(0.0));
            log_likelihood(&counts.cells, &d.predictions(&model), lapse)
        };
        match p["loglik"].as_f64() {
            Some(want) => assert!(relative(ours, want) < 1e-9, "{p}: ours {ours}"),
            None => assert_eq!(ours, f64::NEG_INFINITY, "{p}: ours {ours}"),
        }
        checked += 1;
    }
    assert!(checked >= 50, "{checked} points");
}

#[test]
fn maxima_equal_scipys_to_1e_6_in_log_parameter_and_lapse() {
    let r = reference();
    let d = design(&r);
    let people = participants(&r);
    let counts = d.counts(&people).unwrap();
    let fitter = Fitter::new(&d);
    let scope_fit = |scope: &str| -> ScopeFit {
        let groups: Vec<usize> = if scope == "pooled" {
            fitter.all_groups()
        } else {
            vec![
                d.groups
                    .iter()
                    .position(|g| g.condition.name() == scope)
                    .expect("a group"),
            ]
        };
        fitter
            .fit_scope(&counts, &groups, Search::Refined)
            .expect("participants")
    };
    let mut checked = 0;
    for f in r["fits"].as_array().unwrap() {
        let model: FitModel = f["model"].as_str().unwrap().parse().unwrap();
        let fit = scope_fit(f["scope"].as_str().unwrap());
        let ours = fit.get(model);
        let label = format!("{model} on {}", f["scope"]);
        match model {
            FitModel::User(ModelKind::DetReward | ModelKind::DetEuclid) => {
                // A step function of τ: the maximum over every step, and
                // an estimate on that step's plateau.
                let exact = &f["step_maximum"];
                let want = exact["loglik"].as_f64().unwrap();
                assert!(
                    relative(ours.log_likelihood, want) < 1e-9,
                    "{label}: {} vs {want}",
                    ours.log_likelihood
                );
                assert!(
                    (ours.lapse - exact["lapse"].as_f64().unwrap()).abs() < 1e-6,
                    "{label}: ε {}",
                    ours.lapse
                );
                let x = ours.log10_parameter.unwrap();
                let plateau = &exact["log10_plateau"];
                let (lo, hi) = (plateau[0].as_f64().unwrap(), plateau[1].as_f64().unwrap());
                assert!(
                    x >= lo - 1e-9 && x <= hi + 1e-9,
                    "{label}: log10 τ {x} outside [{lo}, {hi}]"
                );
                // SciPy's grid-and-bracket search never beats the steps.
                assert!(ours.log_likelihood >= f["loglik"].as_f64().unwrap() - 1e-9 * want.abs());
            }
            _ => {
                let want = f["loglik"].as_f64().unwrap();
                assert!(
                    relative(ours.log_likelihood, want) < 1e-9,
                    "{label}: {} vs {want}",
                    ours.log_likelihood
                );
                if let Some(l) = f["lapse"].as_f64() {
                    assert!(
                        (ours.lapse - l).abs() < 1e-6,
                        "{label}: ε {} vs {l}",
                        ours.lapse
                    );
                }
                if let Some(x) = f["log10_parameter"].as_f64() {
                    let got = ours.log10_parameter.unwrap();
                    assert!((got - x).abs() < 1e-6, "{label}: log10 λ {got} vs {x}");
                }
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 28);
}

#[test]
fn recovery_on_the_reduced_plan_finds_the_generating_model_where_predictions_differ() {
    let f = crate::teaching::fixture();
    let plan = &f.plan;
    let d = Design::of_plan(f.domain, &f.table, plan, |_| true).unwrap();
    let fitter = Fitter::new(&d);
    let settings = RecoverySettings {
        participants_per_condition: 100,
        studies: 20,
        lapses: vec![0.1],
        seed: 3,
    };
    let r = recovery(&fitter, &plan.models, &settings);
    assert_eq!(r.rows.len(), plan.models.len());
    for row in &r.rows {
        let total: f64 = row.wins.iter().sum();
        assert!((total - 1.0).abs() < 1e-12);
        // A model that no other reproduces is recovered by BIC in most
        // studies; one some other reproduces exactly is listed so.
        let FitModel::User(k) = row.generating else {
            unreachable!()
        };
        let twins: Vec<_> = r
            .divergences
            .iter()
            .filter(|x| x.generating == row.generating && x.indistinguishable)
            .collect();
        if twins.is_empty() {
            assert!(
                row.recovered_bic >= 0.8,
                "{k}: {:?} (BIC {:?})",
                row.wins,
                row.wins_bic
            );
        }
    }
}
