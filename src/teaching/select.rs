//! The training sequences of the nine conditions, from the greedy runs of
//! [`super::engine`] and the baselines of [`super::baselines`].
//!
//! * **τ/λ search**: every value of the grid is run; a value qualifies when
//!   P of the shown sequence rises by at least `min_rise` from its first
//!   example to its last. The qualifying value with the most unique
//!   environments wins, ties going to the higher final P, then to the
//!   earlier grid value. If none qualifies, the value with the largest rise
//!   wins (ties: more environments, then earlier), flagged as unqualified.
//! * Each model's condition shows the greedy sequence of its chosen value;
//!   **coverage-noise** runs greedy with coverage on noise* (deterministic
//!   Euclidean with its τ); **random** and **coverage-random** are the
//!   baselines.
//!
//! Parallelism: the (model, τ/λ) runs are the outermost loop (rayon); each
//! run is sequential.

use rayon::prelude::*;
use serde::Serialize;

use super::baselines::{RandomDraws, coverage_random, random_baseline};
use super::distances::DistanceTable;
use super::engine::{GreedyOptions, GreedyRun, Phase, StopReason, greedy};
use super::models::{ModelKind, UserModel, posterior_trace};
use super::{Condition, TeachingConfig};
use crate::driving::env::EnvId;
use crate::driving::library::EnvIndex;
use crate::driving::strategy::{EnvClass, Strategy};

/// One greedy pick (a repeat of an earlier environment included).
#[derive(Debug, Clone, Serialize)]
pub struct Pick {
    pub env_id: EnvId,
    pub phase: Phase,
    /// P_M(θ*) after this pick, counting repeats.
    pub p_after: f64,
}

/// One value of the τ/λ search.
#[derive(Debug, Clone, Serialize)]
pub struct SearchRow {
    pub value: f64,
    pub unique_environments: usize,
    /// P of the shown sequence after its last example minus after its first.
    pub rise: f64,
    pub final_p: f64,
    pub qualified: bool,
    pub stop: StopReason,
}

/// A condition's training sequence and how it was chosen.
#[derive(Debug, Clone, Serialize)]
pub struct ConditionSelection {
    pub condition: Condition,
    /// The model optimised, with its chosen τ/λ (None: random baselines).
    pub model: Option<UserModel>,
    /// The environments shown, in order (indices into the domain).
    #[serde(skip)]
    pub environment_indices: Vec<EnvIndex>,
    pub environment_ids: Vec<EnvId>,
    pub classes: Vec<EnvClass>,
    pub strategies: Vec<Strategy>,
    /// The model under which `p_after` is computed: the optimised one, or
    /// exact IRL for the baselines.
    pub p_model: ModelKind,
    /// P(θ*) after each shown example.
    pub p_after: Vec<f64>,
    /// Every greedy pick, repeats included (empty for baselines).
    pub picks: Vec<Pick>,
    pub stop: StopReason,
    /// The τ/λ search (empty without a parameter).
    pub search: Vec<SearchRow>,
    /// Whether the chosen τ/λ met the rise criterion (None: no parameter).
    pub parameter_qualified: Option<bool>,
    /// Strategies that could not be covered (coverage conditions).
    pub uncovered: Vec<Strategy>,
    /// Examples added for coverage (coverage-noise).
    pub coverage_examples: usize,
    /// How the random baseline's sequence ranks among all drawn (random).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub random_draws: Option<RandomDraws>,
}

fn search_row(table: &DistanceTable, run: &GreedyRun, value: f64, min_rise: f64) -> SearchRow {
    let shown = run.shown_environments(table);
    let trace = posterior_trace(table, &run.model, &shown);
    let (first, last) = match (trace.first(), trace.last()) {
        (Some(&f), Some(&l)) => (f, l),
        _ => (0.0, 0.0),
    };
    let rise = last - first;
    SearchRow {
        value,
        unique_environments: shown.len(),
        rise,
        final_p: trace
            .last()
            .copied()
            .unwrap_or(1.0 / table.hypotheses() as f64),
        qualified: !shown.is_empty() && rise >= min_rise - 1e-12,
        stop: run.stop,
    }
}

/// The chosen row of a τ/λ search (see the module doc for the rule).
pub fn choose_parameter(rows: &[SearchRow]) -> usize {
    use std::cmp::Ordering;
    let better_qualified = |a: &SearchRow, b: &SearchRow| -> Ordering {
        a.unique_environments
            .cmp(&b.unique_environments)
            .then(a.final_p.total_cmp(&b.final_p))
    };
    let better_fallback = |a: &SearchRow, b: &SearchRow| -> Ordering {
        a.rise
            .total_cmp(&b.rise)
            .then(a.unique_environments.cmp(&b.unique_environments))
    };
    let any_qualified = rows.iter().any(|r| r.qualified);
    let mut best = None::<usize>;
    for (i, r) in rows.iter().enumerate() {
        if any_qualified && !r.qualified {
            continue;
        }
        let wins = match best {
            None => true,
            Some(b) => {
                let ord = if any_qualified {
                    better_qualified(r, &rows[b])
                } else {
                    better_fallback(r, &rows[b])
                };
                ord == Ordering::Greater
            }
        };
        if wins {
            best = Some(i);
        }
    }
    best.expect("a non-empty grid")
}

/// The selection of a condition shown `run`'s sequence, its parameter chosen
/// by `search` (the same run, except for coverage-noise's).
fn selection_from_run(
    table: &DistanceTable,
    condition: Condition,
    run: &GreedyRun,
    search: &ModelSearch,
) -> ConditionSelection {
    let shown = run.shown_environments(table);
    let p_after = posterior_trace(table, &run.model, &shown);
    ConditionSelection {
        condition,
        model: Some(run.model),
        environment_ids: shown.iter().map(|&i| table.env_id(i)).collect(),
        classes: shown.iter().map(|&i| table.env_class(i)).collect(),
        strategies: shown.iter().map(|&i| table.env_strategy(i)).collect(),
        environment_indices: shown,
        p_model: run.model.kind(),
        p_after,
        picks: run
            .picks
            .iter()
            .map(|&(p, phase, p_after)| Pick {
                env_id: table.env_id(table.representative(p)),
                phase,
                p_after,
            })
            .collect(),
        stop: run.stop,
        search: search.rows.clone(),
        parameter_qualified: search.qualified,
        uncovered: run.uncovered.clone(),
        coverage_examples: run.picks.iter().filter(|p| p.1 == Phase::Coverage).count(),
        random_draws: None,
    }
}

fn baseline_selection(
    table: &DistanceTable,
    condition: Condition,
    envs: Vec<EnvIndex>,
    uncovered: Vec<Strategy>,
) -> ConditionSelection {
    let p_after = posterior_trace(table, &UserModel::Exact, &envs);
    ConditionSelection {
        condition,
        model: None,
        environment_ids: envs.iter().map(|&i| table.env_id(i)).collect(),
        classes: envs.iter().map(|&i| table.env_class(i)).collect(),
        strategies: envs.iter().map(|&i| table.env_strategy(i)).collect(),
        environment_indices: envs,
        p_model: ModelKind::Exact,
        p_after,
        picks: Vec::new(),
        stop: StopReason::Baseline,
        search: Vec::new(),
        parameter_qualified: None,
        uncovered,
        coverage_examples: 0,
        random_draws: None,
    }
}

/// A model's τ/λ search: the greedy run of the value chosen, with every
/// value's row.
#[derive(Debug, Clone)]
struct ModelSearch {
    kind: ModelKind,
    run: GreedyRun,
    /// One row per value of the grid (empty: the model has no parameter).
    rows: Vec<SearchRow>,
    /// Whether the chosen value met the rise criterion (None: no parameter).
    qualified: Option<bool>,
}

/// The greedy runs of every model and τ/λ value (the outermost rayon loop),
/// and per model the run of the value its search chose, in
/// [`ModelKind::ALL`] order.
fn searched_runs(table: &DistanceTable, config: &TeachingConfig) -> Vec<ModelSearch> {
    let plain = GreedyOptions {
        max_examples: config.max_examples,
        epsilon: None,
        coverage: false,
    };
    let searched = [
        ModelKind::DetReward,
        ModelKind::DetEuclid,
        ModelKind::ProbReward,
        ModelKind::ProbEuclid,
    ];
    let mut jobs: Vec<(ModelKind, f64)> = vec![(ModelKind::Exact, 0.0), (ModelKind::Strategy, 0.0)];
    for kind in searched {
        for &v in &config.parameter_grid {
            jobs.push((kind, v));
        }
    }
    let runs: Vec<(ModelKind, f64, GreedyRun)> = jobs
        .par_iter()
        .map(|&(kind, v)| (kind, v, greedy(table, kind.with_parameter(v), plain)))
        .collect();
    let mut chosen = Vec::new();
    for kind in ModelKind::ALL {
        let values: Vec<f64> = runs
            .iter()
            .filter(|(k, _, _)| *k == kind)
            .map(|(_, v, _)| *v)
            .collect();
        let of_kind: Vec<&GreedyRun> = runs
            .iter()
            .filter(|(k, _, _)| *k == kind)
            .map(|(_, _, run)| run)
            .collect();
        chosen.push(if kind.has_parameter() {
            let rows: Vec<SearchRow> = of_kind
                .iter()
                .zip(&values)
                .map(|(run, &v)| search_row(table, run, v, config.min_rise))
                .collect();
            let best = choose_parameter(&rows);
            ModelSearch {
                kind,
                run: of_kind[best].clone(),
                qualified: Some(rows[best].qualified),
                rows,
            }
        } else {
            ModelSearch {
                kind,
                run: of_kind[0].clone(),
                rows: Vec::new(),
                qualified: None,
            }
        });
    }
    chosen
}

/// The six user models with the τ/λ their searches choose on this table
/// (what [`select_all`] returns beside the sequences, without selecting
/// the coverage and random conditions): for a plan whose sequences did not
/// come from teaching (the server's stand-in plan), the models teaching
/// would use on its domain.
pub fn select_models(table: &DistanceTable, config: &TeachingConfig) -> Vec<UserModel> {
    searched_runs(table, config)
        .iter()
        .map(|s| s.run.model)
        .collect()
}

/// Selects all nine conditions; also returns the six models with the τ/λ
/// their searches chose.
pub fn select_all(
    table: &DistanceTable,
    config: &TeachingConfig,
) -> (Vec<ConditionSelection>, Vec<UserModel>) {
    let chosen = searched_runs(table, config);
    let models: Vec<UserModel> = chosen.iter().map(|s| s.run.model).collect();
    let of = |kind: ModelKind| chosen.iter().find(|s| s.kind == kind).expect("every kind");

    let noise_star = of(ModelKind::DetEuclid);
    let coverage_run = greedy(
        table,
        noise_star.run.model,
        GreedyOptions {
            max_examples: config.max_examples,
            epsilon: Some(config.epsilon),
            coverage: true,
        },
    );
    let (random, random_draws) = random_baseline(table, config);
    let (cov_random, cov_random_missing) = coverage_random(table, config);

    let conditions = Condition::ALL
        .iter()
        .map(|&c| match c {
            Condition::Random => ConditionSelection {
                random_draws: Some(random_draws.clone()),
                ..baseline_selection(table, c, random.clone(), Vec::new())
            },
            Condition::CoverageRandom => {
                baseline_selection(table, c, cov_random.clone(), cov_random_missing.clone())
            }
            Condition::CoverageNoise => selection_from_run(table, c, &coverage_run, noise_star),
            _ => {
                let search = of(c.optimized_model().expect("a model condition"));
                selection_from_run(table, c, &search.run, search)
            }
        })
        .chain(config.fitted.as_ref().map(|f| {
            // The fit chose the parameter: no search.
            let search = ModelSearch {
                kind: f.model.kind(),
                run: greedy(
                    table,
                    f.model,
                    GreedyOptions {
                        max_examples: config.max_examples,
                        epsilon: None,
                        coverage: false,
                    },
                ),
                rows: Vec::new(),
                qualified: None,
            };
            selection_from_run(table, Condition::Fitted, &search.run, &search)
        }))
        .collect();
    (conditions, models)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teaching::fixtures::four_environments as table;

    #[test]
    fn parameter_choice_prefers_more_environments_then_higher_p_and_falls_back_to_rise() {
        let row = |u, rise, p, q| SearchRow {
            value: 0.0,
            unique_environments: u,
            rise,
            final_p: p,
            qualified: q,
            stop: StopReason::NoEnvironmentRaisesP,
        };
        let rows = vec![
            row(9, 0.05, 0.3, false),
            row(3, 0.5, 0.9, true),
            row(4, 0.2, 0.6, true),
            row(4, 0.3, 0.7, true),
            row(4, 0.4, 0.7, true),
        ];
        assert_eq!(choose_parameter(&rows), 3);
        let none = vec![
            row(2, 0.01, 0.1, false),
            row(5, 0.05, 0.1, false),
            row(1, 0.05, 0.2, false),
        ];
        assert_eq!(choose_parameter(&none), 1);
    }

    #[test]
    fn select_models_gives_the_models_of_select_all_and_their_kinds_in_order() {
        let t = table();
        let cfg = TeachingConfig {
            random_length: 2,
            random_sequences: 5,
            ..TeachingConfig::default()
        };
        let models = select_models(&t, &cfg);
        assert_eq!(models, select_all(&t, &cfg).1);
        assert_eq!(
            models.iter().map(|m| m.kind()).collect::<Vec<_>>(),
            ModelKind::ALL
        );
        // Each parameterised model carries a value of the grid.
        for m in &models {
            if let Some(v) = m.parameter() {
                assert!(cfg.parameter_grid.contains(&v), "{m:?}");
            }
        }
    }
}
