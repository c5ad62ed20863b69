//! The hand-built problem of the pilot's tests: Θ = {θ0 = θ*, θ1, θ2},
//! environments 10 and 20 with reward (and Euclidean) distances
//! (0, 0, 2) and (0, 0.5, 0); question A (θ* is option 2) and question B
//! (every θ prefers option 0). Group 0 saw environment 10, group 1
//! environment 20.

use super::bootstrap::bootstrap;
use super::recovery::{RecoverySettings, draw, recovery};
use super::*;
use crate::driving::env::EnvId;
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::EnvIndex;
use crate::driving::strategy::{EnvClass, Strategy};
use crate::study::Condition;
use crate::teaching::distances::{DistanceTable, EnvDistances};
use crate::teaching::pilot::{belief, best_shares, predict_question};
use crate::teaching::questions::TestQuestion;

fn table() -> DistanceTable {
    let e = |id, r: [f64; 3]| EnvDistances {
        env_id: EnvId(id),
        class: EnvClass::Merging,
        reward: r.to_vec(),
        euclid: r.to_vec(),
        strategy: vec![
            Strategy::MergeAhead,
            Strategy::MergeAhead,
            Strategy::MergeBehind,
        ],
    };
    DistanceTable::from_environments(3, 0, vec![e(10, [0.0, 0.0, 2.0]), e(20, [0.0, 0.5, 0.0])])
}

fn shares(rewards: [[f64; 4]; 3]) -> Vec<[f64; 4]> {
    rewards.iter().map(best_shares).collect()
}

fn design() -> Design {
    let q = |id, correct| TestQuestion {
        environment_id: EnvId(id),
        options: [0, 1, 2, 0].map(HypIndex),
        correct,
    };
    Design::from_shares(
        &table(),
        vec![
            DesignGroup {
                condition: Condition::Exact,
                training: vec![EnvId(10)],
            },
            DesignGroup {
                condition: Condition::Random,
                training: vec![EnvId(20)],
            },
        ],
        vec![q(30, 2), q(40, 0)],
        vec![
            shares([
                [0.0, 0.5, 1.0, 0.2],
                [1.0, 0.0, 0.3, 1.0],
                [0.2, 0.9, 0.1, 0.0],
            ]),
            shares([
                [3.0, 1.0, 1.0, 0.0],
                [2.0, 1.5, -1.0, 0.0],
                [0.0, -0.5, -1.0, -2.0],
            ]),
        ],
    )
    .expect("a valid design")
}

fn models() -> Vec<UserModel> {
    vec![
        UserModel::Exact,
        UserModel::Strategy,
        ModelKind::DetReward.with_parameter(0.7),
        ModelKind::DetEuclid.with_parameter(3.0),
        ModelKind::ProbReward.with_parameter(0.37),
        ModelKind::ProbEuclid.with_parameter(4.2),
    ]
}

fn participants(choices: &[(usize, [usize; 2])]) -> Vec<Responses> {
    choices
        .iter()
        .map(|&(group, c)| Responses {
            group,
            choices: c.to_vec(),
        })
        .collect()
}

#[test]
fn predictions_are_the_pilots_choice_distributions() {
    let d = design();
    let t = table();
    for m in models() {
        let pi = d.predictions(&m);
        for (g, envs) in [[EnvIndex(0)], [EnvIndex(1)]].iter().enumerate() {
            let b = belief(&t, &m, envs);
            for (q, s) in d.shares.iter().enumerate() {
                let (choice, _, _) = predict_question(&b, s, d.questions[q].correct);
                for j in 0..4 {
                    let ours = pi[g * d.block() + q * 4 + j];
                    assert!(
                        (ours - choice[j]).abs() < 1e-14,
                        "{m:?} g{g} q{q} j{j}: {ours} vs {}",
                        choice[j]
                    );
                }
            }
        }
    }
}

#[test]
fn the_lapse_rate_solves_the_hand_derived_optimum_and_its_boundaries() {
    // 3 answers of probability 1 and one of probability 0:
    // ln L = 3 ln(1 − 3ε/4) + ln(ε/4), maximal at ε = 1/3.
    let (e, ll) = best_lapse(&[3.0, 1.0], &[1.0, 0.0]);
    assert!((e - 1.0 / 3.0).abs() < 1e-12, "{e}");
    let expected = 3.0 * (0.75f64).ln() + (1.0f64 / 12.0).ln();
    assert!((ll - expected).abs() < 1e-12, "{ll} vs {expected}");
    // Every answer as predicted with certainty: no lapse.
    assert_eq!(best_lapse(&[5.0, 0.0], &[1.0, 0.0]).0, 0.0);
    // Answers only where the model puts no weight: chance.
    let (e, ll) = best_lapse(&[2.0, 2.0], &[0.0, 0.0]);
    assert_eq!(e, 1.0);
    assert!((ll - 4.0 * 0.25f64.ln()).abs() < 1e-12);
    // Nothing to fit.
    assert_eq!(best_lapse(&[0.0], &[0.3]), (0.0, 0.0));
}

#[test]
fn the_lapse_rate_is_the_maximum_of_a_fine_scan() {
    let counts = [4.0, 1.0, 2.0, 0.0, 3.0, 1.0, 0.0, 1.0];
    let pi = [0.6, 0.1, 0.2, 0.1, 0.7, 0.05, 0.05, 0.2];
    let (e, ll) = best_lapse(&counts, &pi);
    assert!(e > 0.0 && e < 1.0, "{e}");
    assert!((ll - log_likelihood(&counts, &pi, e)).abs() < 1e-12);
    for k in 0..=10_000 {
        let other = k as f64 / 10_000.0;
        assert!(
            log_likelihood(&counts, &pi, other) <= ll + 1e-12,
            "ε = {other} beats {e}"
        );
    }
}

#[test]
fn a_deterministic_models_estimate_is_the_best_step_of_tau_with_its_interval() {
    let d = design();
    let fitter = Fitter::new(&d);
    // Group 0's learners keep θ2 only when τ ≥ 2; group 1's keep θ1 when
    // τ ≥ 0.5. Answers that θ1 explains (options 0 and 3 of question A)
    // favour 0.5 ≤ τ < 2 in group 1.
    let people = participants(&[
        (1, [0, 0]),
        (1, [3, 0]),
        (1, [2, 0]),
        (0, [2, 0]),
        (0, [0, 0]),
    ]);
    let counts = d.counts(&people).unwrap();
    let fit = fitter
        .fit_scope(&counts, &fitter.all_groups(), Search::Refined)
        .unwrap();
    let det = fit.get(FitModel::User(ModelKind::DetReward));
    let steps = [1e-5, 0.5, 2.0, 10.0];
    let best_step = steps
        .iter()
        .map(|&t| {
            best_lapse(
                &counts.cells,
                &d.predictions(&ModelKind::DetReward.with_parameter(t)),
            )
            .1
        })
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (det.log_likelihood - best_step).abs() < 1e-12,
        "{} vs {best_step}",
        det.log_likelihood
    );
    let [lo, hi] = det.parameter_interval.expect("an interval");
    assert_eq!(det.parameter, Some(lo));
    let inside = best_lapse(
        &counts.cells,
        &d.predictions(&ModelKind::DetReward.with_parameter(0.5 * (lo + hi))),
    )
    .1;
    assert!((inside - det.log_likelihood).abs() < 1e-12);
}

#[test]
fn a_probabilistic_models_estimate_is_a_local_maximum_no_grid_point_beats() {
    let d = design();
    let fitter = Fitter::new(&d);
    let people = participants(&[
        (0, [2, 0]),
        (0, [0, 0]),
        (0, [2, 0]),
        (0, [1, 1]),
        (1, [2, 0]),
        (1, [3, 0]),
    ]);
    let counts = d.counts(&people).unwrap();
    let fit = fitter
        .fit_scope(&counts, &fitter.all_groups(), Search::Refined)
        .unwrap();
    for kind in [ModelKind::ProbReward, ModelKind::ProbEuclid] {
        let m = fit.get(FitModel::User(kind));
        let x = m.log10_parameter.unwrap();
        let at = |x: f64| {
            best_lapse(
                &counts.cells,
                &d.predictions(&kind.with_parameter(10f64.powf(x))),
            )
            .1
        };
        assert!((at(x) - m.log_likelihood).abs() < 1e-12);
        for g in grid() {
            assert!(
                at(g) <= m.log_likelihood + 1e-12,
                "{kind}: grid point {g} beats {x}"
            );
        }
        if !m.at_range_end {
            assert!(at(x - 1e-4) <= m.log_likelihood && at(x + 1e-4) <= m.log_likelihood);
        }
    }
}

#[test]
fn information_criteria_weights_and_the_test_against_chance_follow_their_formulas() {
    let d = design();
    let fitter = Fitter::new(&d);
    let people = participants(&[
        (0, [2, 0]),
        (0, [0, 0]),
        (1, [2, 0]),
        (1, [1, 0]),
        (1, [2, 3]),
    ]);
    let counts = d.counts(&people).unwrap();
    let fit = fitter
        .fit_scope(&counts, &fitter.all_groups(), Search::Refined)
        .unwrap();
    assert_eq!((fit.participants, fit.answers), (5, 10));
    let chance = fit.get(FitModel::Chance);
    assert!((chance.log_likelihood - 10.0 * 0.25f64.ln()).abs() < 1e-12);
    assert!(chance.vs_chance.is_none());
    let weights: f64 = fit.models.iter().map(|m| m.akaike_weight).sum();
    assert!((weights - 1.0).abs() < 1e-12);
    let min_aic = fit
        .models
        .iter()
        .map(|m| m.aic)
        .fold(f64::INFINITY, f64::min);
    for m in &fit.models {
        let k = m.free_parameters as f64;
        assert!((m.aic - (2.0 * k - 2.0 * m.log_likelihood)).abs() < 1e-12);
        assert!((m.bic - (k * 10f64.ln() - 2.0 * m.log_likelihood)).abs() < 1e-12);
        assert!((m.delta_aic - (m.aic - min_aic)).abs() < 1e-12);
        if let Some(lr) = m.vs_chance {
            assert!(
                (lr.statistic - 2.0 * (m.log_likelihood - chance.log_likelihood)).abs() < 1e-12
            );
            assert_eq!(lr.df, m.free_parameters);
            assert!((0.0..=1.0).contains(&lr.p_value));
        }
    }
    assert_eq!(fit.get(fit.best).delta_aic, 0.0);
}

#[test]
fn an_answer_a_model_rules_out_makes_its_likelihood_without_lapse_not_computable() {
    let d = design();
    let fitter = Fitter::new(&d);
    // Question B: every learner picks option 0 surely; option 2 has π = 0.
    let people = participants(&[(0, [2, 2]), (1, [2, 0])]);
    let counts = d.counts(&people).unwrap();
    let fit = fitter
        .fit_scope(&counts, &fitter.all_groups(), Search::Refined)
        .unwrap();
    let exact = fit.get(FitModel::User(ModelKind::Exact));
    assert_eq!(
        exact.without_lapse,
        Err(NotComputable::ImpossibleWithoutLapse { answers: 1 })
    );
    assert!(exact.log_likelihood.is_finite() && exact.lapse > 0.0);
    let json = serde_json::to_value(exact).unwrap();
    assert_eq!(json["without_lapse"]["reason"], "impossible_without_lapse");
}

#[test]
fn no_participants_and_malformed_answers_are_refused_with_the_reason() {
    let d = design();
    let fitter = Fitter::new(&d);
    let counts = d.counts(&[]).unwrap();
    assert_eq!(
        fitter.fit_scope(&counts, &[0, 1], Search::Refined),
        Err(NotComputable::NoParticipants)
    );
    let bad = |group, choices: Vec<usize>| d.counts(&[Responses { group, choices }]).unwrap_err();
    assert_eq!(
        bad(2, vec![0, 0]),
        FitError::UnknownGroup {
            index: 0,
            group: 2,
            groups: 2
        }
    );
    assert_eq!(
        bad(0, vec![0]),
        FitError::AnswerCount {
            index: 0,
            got: 1,
            expected: 2
        }
    );
    assert_eq!(
        bad(0, vec![0, 4]),
        FitError::OptionOutOfRange {
            index: 0,
            question: 1,
            option: 4
        }
    );
    let unknown = Design::from_shares(
        &table(),
        vec![DesignGroup {
            condition: Condition::Exact,
            training: vec![EnvId(99)],
        }],
        d.questions.clone(),
        d.shares.clone(),
    );
    assert_eq!(
        unknown.unwrap_err(),
        FitError::UnknownEnvironment(EnvId(99))
    );
}

#[test]
fn models_that_predict_the_same_choices_are_reported_indistinguishable() {
    let d = design();
    let fitter = Fitter::new(&d);
    // Below τ = 0.5 det-reward keeps what exact keeps; prob-reward with a
    // huge λ does too.
    let generators = [UserModel::Exact, ModelKind::DetReward.with_parameter(1e-3)];
    let r = recovery(
        &fitter,
        &generators,
        &RecoverySettings {
            participants_per_condition: 200,
            studies: 20,
            lapses: vec![0.0, 0.2],
            seed: 7,
        },
    );
    let pair = |a, b| {
        r.divergences
            .iter()
            .find(|x| x.generating == FitModel::User(a) && x.fitted == FitModel::User(b))
            .unwrap()
    };
    assert!(pair(ModelKind::Exact, ModelKind::DetReward).indistinguishable);
    assert!(pair(ModelKind::DetReward, ModelKind::Exact).indistinguishable);
    assert!(!pair(ModelKind::Exact, ModelKind::Strategy).indistinguishable);
    // Data from either model: the simpler exact wins unless the noise of
    // 200 participants per group lets another fit better by more than
    // its extra parameter costs, which AIC allows about as often as
    // P(χ²₁ > 2) = 0.157 for a model with one parameter more; BIC's
    // ln(400 answers) ≈ 6 per parameter rarely.
    for lapse in [0.0, 0.2] {
        for g in [ModelKind::Exact, ModelKind::DetReward] {
            let row = r.row(FitModel::User(g), lapse).unwrap();
            assert!(row.wins[0] >= 0.75, "{g} at ε = {lapse}: {:?}", row.wins);
            assert!(
                row.wins_bic[0] >= 0.95,
                "{g} at ε = {lapse}: {:?}",
                row.wins_bic
            );
            let total: f64 = row.wins.iter().sum();
            assert!((total - 1.0).abs() < 1e-12);
        }
    }
    // The same settings give the same result.
    let again = recovery(&fitter, &generators, &r.settings);
    assert_eq!(again, r);
}

#[test]
fn the_bootstrap_is_reproducible_and_its_win_shares_sum_to_one() {
    let d = design();
    let fitter = Fitter::new(&d);
    let people = participants(&[
        (0, [2, 0]),
        (0, [0, 0]),
        (0, [3, 0]),
        (1, [2, 0]),
        (1, [1, 0]),
        (1, [2, 0]),
    ]);
    let scopes = vec![vec![0, 1], vec![0], vec![1]];
    let a = bootstrap(&fitter, &people, &scopes, 64, 11);
    assert_eq!(a, bootstrap(&fitter, &people, &scopes, 64, 11));
    for b in a.iter().map(|b| b.as_ref().unwrap()) {
        assert_eq!(b.resamples, 64);
        let wins: f64 = b.models.iter().map(|m| m.wins).sum();
        assert!((wins - 1.0).abs() < 1e-12);
        for m in &b.models {
            assert!(m.lapse_ci95[0] <= m.lapse_ci95[1]);
            assert_eq!(
                m.log10_parameter_ci95.is_some(),
                m.model.free_parameters() == 2
            );
        }
    }
    let empty = bootstrap(&fitter, &people[..3], &[vec![1]], 8, 1);
    assert_eq!(empty, vec![None]);
}

#[test]
fn draws_follow_the_cumulative_distribution_and_never_pick_a_zero() {
    let p = [0.75, 0.0, 0.0, 0.25];
    assert_eq!(draw(&p, 0.0), 0);
    assert_eq!(draw(&p, 0.7499), 0);
    assert_eq!(draw(&p, 0.75), 3);
    assert_eq!(draw(&[0.5, 0.499_999_9, 0.0, 0.0], 0.999_999_99), 1);
}

#[test]
fn model_names_round_trip_and_count_their_parameters() {
    for m in FitModel::ALL {
        assert_eq!(m.name().parse::<FitModel>(), Ok(m));
    }
    assert_eq!(FitModel::Chance.free_parameters(), 0);
    assert_eq!(FitModel::User(ModelKind::Strategy).free_parameters(), 1);
    assert_eq!(FitModel::User(ModelKind::ProbEuclid).free_parameters(), 2);
    assert!("noisy".parse::<FitModel>().is_err());
    assert_eq!(grid().len(), 201);
    assert_eq!((grid()[0], grid()[200], grid()[100]), (-5.0, 5.0, 0.0));
}

#[test]
fn the_bootstraps_log_likelihood_and_delta_aic_intervals_are_those_of_the_resamples() {
    let d = design();
    let fitter = Fitter::new(&d);
    // Everyone of a group answered alike: every resample is the data
    // itself, so each interval is the grid fit's value at both ends.
    let alike = participants(&[(0, [2, 0]), (0, [2, 0]), (1, [1, 0]), (1, [1, 0])]);
    let all = fitter.all_groups();
    let b = bootstrap(&fitter, &alike, std::slice::from_ref(&all), 16, 5)[0]
        .clone()
        .unwrap();
    let counts = d.counts(&alike).unwrap();
    let grid_fit = fitter.fit_scope(&counts, &all, Search::Grid).unwrap();
    for (m, f) in b.models.iter().zip(&grid_fit.models) {
        assert_eq!(m.model, f.model);
        assert_eq!(m.log_likelihood_ci95, [f.log_likelihood; 2], "{}", m.model);
        assert_eq!(m.delta_aic_ci95, [f.delta_aic; 2], "{}", m.model);
    }
    // Mixed answers: ΔAIC ≥ 0, ordered ends, ln L ≤ 0, and a model that won
    // every resample has ΔAIC 0 in each.
    let mixed = participants(&[
        (0, [2, 0]),
        (0, [0, 0]),
        (0, [3, 1]),
        (1, [2, 0]),
        (1, [1, 0]),
        (1, [2, 2]),
    ]);
    let b = bootstrap(&fitter, &mixed, &[all], 200, 9)[0]
        .clone()
        .unwrap();
    for m in &b.models {
        let [lo, hi] = m.delta_aic_ci95;
        assert!(0.0 <= lo && lo <= hi, "{}: {lo} {hi}", m.model);
        let [lo, hi] = m.log_likelihood_ci95;
        assert!(lo <= hi && hi <= 0.0, "{}: {lo} {hi}", m.model);
        if m.wins == 1.0 {
            assert_eq!(m.delta_aic_ci95, [0.0, 0.0]);
        }
    }
    let chance = b
        .models
        .iter()
        .find(|m| m.model == FitModel::Chance)
        .unwrap();
    // Chance's ln L is −N ln 4 whatever the resample.
    assert_eq!(chance.log_likelihood_ci95, [12.0 * 0.25f64.ln(); 2]);
}
