//! The training sequences of the nine conditions.
//!
//! * **Greedy** (paper §3.2): repeatedly add the environment whose example
//!   most raises P_M(θ* | ξ_{E1..t}); stop when none raises it or after
//!   `max_examples`. An environment may be picked again (for probabilistic
//!   models a repeat still raises P); the sequence shown is its *unique*
//!   environments in order of first pick, which is what the τ/λ search
//!   counts. Environments with identical distance profiles are one choice,
//!   shown as the profile's lowest environment id; among equally good
//!   profiles the one with the lowest id wins.
//! * **τ/λ search**: every value of the grid is run; a value qualifies when
//!   P of the shown sequence rises by at least `min_rise` from its first
//!   example to its last. The qualifying value with the most unique
//!   environments wins, ties going to the higher final P, then to the
//!   earlier grid value. If none qualifies, the value with the largest rise
//!   wins (ties: more environments, then earlier), flagged as unqualified.
//! * **Coverage** (eq. 6) on noise* (deterministic Euclidean with its τ):
//!   greedy until the next example's gain would be below ε, then, while a
//!   strategy is uncovered, the example that maximises P among environments
//!   where θ* takes an uncovered strategy.
//! * **Random**: `random_sequences` draws of `random_length` distinct
//!   environments; sorted by exact-IRL P (ties by draw order), the one at
//!   position ⌊(n−1)/2⌋. **Coverage-random**: one uniformly drawn
//!   environment per strategy, in shuffled order.
//!
//! Parallelism: the (model, τ/λ) runs are the outermost loop (rayon); each
//! run is sequential. One greedy step costs O(profiles × hypotheses) for
//! probabilistic models and O(profiles × hypotheses / 64) for binary ones.

use rand::Rng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::Serialize;

use super::distances::DistanceTable;
use super::models::{ModelKind, UserModel, posterior_trace};
use super::{Condition, TeachingConfig, streams};
use crate::driving::strategy::{EnvClass, Strategy};

/// Why a greedy selection stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// P_M(θ*) reached 1: nothing can raise it.
    PosteriorIsOne,
    /// No environment raises P_M(θ*).
    NoEnvironmentRaisesP,
    /// The example limit was reached.
    MaxExamples,
    /// The next example would raise P_M(θ*) by less than ε (coverage).
    GainBelowEpsilon,
    /// A random baseline: no stopping rule.
    Baseline,
}

impl StopReason {
    pub fn describe(self) -> &'static str {
        match self {
            StopReason::PosteriorIsOne => "P reached 1",
            StopReason::NoEnvironmentRaisesP => "no environment raises P",
            StopReason::MaxExamples => "reached the example limit",
            StopReason::GainBelowEpsilon => "the next gain would be below epsilon",
            StopReason::Baseline => "random baseline",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Greedy,
    Coverage,
}

/// One greedy pick (a repeat of an earlier environment included).
#[derive(Debug, Clone, Serialize)]
pub struct Pick {
    pub env_id: usize,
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
    pub environment_indices: Vec<usize>,
    pub environment_ids: Vec<usize>,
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

/// The exact-IRL posteriors of the random baseline's draws.
#[derive(Debug, Clone, Serialize)]
pub struct RandomDraws {
    pub sequences: usize,
    pub min_p: f64,
    pub median_p: f64,
    pub max_p: f64,
    /// Fraction of the draws with P_exact(θ*) = 1.
    pub fraction_certain: f64,
}

/// Likelihoods of one model over all profiles, in the form its greedy
/// search scans fastest.
enum Engine {
    /// Bit h of profile p's row: θ_h consistent with p's example.
    Binary { words: usize, bits: Vec<u64> },
    /// Likelihood of θ_h under p's example (f32: the scan is bandwidth-bound).
    Dense { hyps: usize, lik: Vec<f32> },
}

enum Belief {
    Binary(Vec<u64>),
    Dense(Vec<f64>),
}

impl Engine {
    fn build(table: &DistanceTable, model: &UserModel) -> Engine {
        let profiles = table.profiles();
        if model.is_binary() {
            let words = table.words();
            let mut bits = vec![0u64; profiles * words];
            for (p, row) in bits.chunks_exact_mut(words).enumerate() {
                model.consistent_bits(table, p, row);
            }
            Engine::Binary { words, bits }
        } else {
            let hyps = table.hypotheses();
            let mut lik = vec![0f32; profiles * hyps];
            let mut row = vec![0.0; hyps];
            for (p, out) in lik.chunks_exact_mut(hyps).enumerate() {
                model.likelihood_row(table, p, &mut row);
                for (o, l) in out.iter_mut().zip(&row) {
                    *o = *l as f32;
                }
            }
            Engine::Dense { hyps, lik }
        }
    }

    fn prior(&self, hypotheses: usize) -> Belief {
        match self {
            Engine::Binary { words, .. } => {
                let mut alive = vec![u64::MAX; *words];
                let extra = words * 64 - hypotheses;
                if extra > 0 {
                    alive[words - 1] >>= extra;
                }
                Belief::Binary(alive)
            }
            Engine::Dense { hyps, .. } => Belief::Dense(vec![1.0; *hyps]),
        }
    }

    /// Σ_θ of the unnormalised posterior after adding profile p's example.
    fn score(&self, belief: &Belief, p: usize) -> f64 {
        match (self, belief) {
            (Engine::Binary { words, bits }, Belief::Binary(alive)) => {
                let row = &bits[p * words..(p + 1) * words];
                row.iter()
                    .zip(alive)
                    .map(|(a, b)| (a & b).count_ones())
                    .sum::<u32>() as f64
            }
            (Engine::Dense { hyps, lik }, Belief::Dense(w)) => {
                dot(&lik[p * hyps..(p + 1) * hyps], w)
            }
            _ => unreachable!("belief matches engine"),
        }
    }
}

/// Σ l_h·w_h with eight fixed accumulators (vectorises; fixed order, so
/// reproducible).
fn dot(l: &[f32], w: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let lc = l.chunks_exact(8);
    let wc = w.chunks_exact(8);
    let (lr, wr) = (lc.remainder(), wc.remainder());
    for (a, b) in lc.zip(wc) {
        for k in 0..8 {
            acc[k] += f64::from(a[k]) * b[k];
        }
    }
    let mut s: f64 = acc.iter().sum();
    for (a, b) in lr.iter().zip(wr) {
        s += f64::from(*a) * b;
    }
    s
}

impl Belief {
    fn total_and_target(&self, target: usize) -> (f64, f64) {
        match self {
            Belief::Binary(alive) => {
                let n: u32 = alive.iter().map(|w| w.count_ones()).sum();
                let t = (alive[target / 64] >> (target % 64) & 1) as f64;
                (n as f64, t)
            }
            Belief::Dense(w) => (w.iter().sum(), w[target]),
        }
    }

    /// Updates by profile p's example, with the exact (f64) likelihoods
    /// for dense models so that reported P equals [`posterior_trace`]'s.
    fn updated(&self, engine: &Engine, table: &DistanceTable, model: &UserModel, p: usize) -> Self {
        match (self, engine) {
            (Belief::Binary(alive), Engine::Binary { words, bits }) => Belief::Binary(
                alive
                    .iter()
                    .zip(&bits[p * words..(p + 1) * words])
                    .map(|(a, b)| a & b)
                    .collect(),
            ),
            (Belief::Dense(w), Engine::Dense { hyps, .. }) => {
                let mut row = vec![0.0; *hyps];
                model.likelihood_row(table, p, &mut row);
                Belief::Dense(w.iter().zip(&row).map(|(w, l)| w * l).collect())
            }
            _ => unreachable!("belief matches engine"),
        }
    }
}

/// The result of one greedy run.
#[derive(Debug, Clone)]
struct GreedyRun {
    model: UserModel,
    /// (profile, phase, P after).
    picks: Vec<(usize, Phase, f64)>,
    stop: StopReason,
    uncovered: Vec<Strategy>,
}

impl GreedyRun {
    /// Unique profiles in order of first pick.
    fn shown_profiles(&self) -> Vec<usize> {
        let mut seen = Vec::new();
        for &(p, _, _) in &self.picks {
            if !seen.contains(&p) {
                seen.push(p);
            }
        }
        seen
    }

    fn shown_environments(&self, table: &DistanceTable) -> Vec<usize> {
        self.shown_profiles()
            .into_iter()
            .map(|p| table.representative(p))
            .collect()
    }
}

/// Options of [`greedy`] beyond the model.
#[derive(Debug, Clone, Copy)]
struct GreedyOptions {
    max_examples: usize,
    /// Stop the P phase when the next gain is below this (coverage).
    epsilon: Option<f64>,
    /// Add coverage examples after the P phase.
    coverage: bool,
}

/// The best profile among `allowed` (lowest score; ties to the lowest
/// profile index, i.e. the lowest representative environment id).
fn best_profile(
    engine: &Engine,
    belief: &Belief,
    allowed: impl Iterator<Item = usize>,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for p in allowed {
        let s = engine.score(belief, p);
        if best.is_none_or(|(_, b)| s < b) {
            best = Some((p, s));
        }
    }
    best
}

fn greedy(table: &DistanceTable, model: UserModel, options: GreedyOptions) -> GreedyRun {
    let engine = Engine::build(table, &model);
    let target = table.target();
    let mut belief = engine.prior(table.hypotheses());
    let posterior = |b: &Belief| {
        let (total, t) = b.total_and_target(target);
        t / total
    };
    let mut picks = Vec::new();
    let stop = loop {
        if picks.len() >= options.max_examples {
            break StopReason::MaxExamples;
        }
        let current = posterior(&belief);
        if current >= 1.0 {
            break StopReason::PosteriorIsOne;
        }
        let Some((p, _)) = best_profile(&engine, &belief, 0..table.profiles()) else {
            break StopReason::NoEnvironmentRaisesP;
        };
        let next = belief.updated(&engine, table, &model, p);
        let p_next = posterior(&next);
        if p_next <= current {
            break StopReason::NoEnvironmentRaisesP;
        }
        if let Some(eps) = options.epsilon
            && p_next - current < eps
        {
            break StopReason::GainBelowEpsilon;
        }
        belief = next;
        picks.push((p, Phase::Greedy, p_next));
    };
    let mut uncovered = Vec::new();
    if options.coverage {
        let mut missing: Vec<Strategy> = Strategy::ALL
            .into_iter()
            .filter(|s| {
                !picks
                    .iter()
                    .any(|&(p, _, _)| table.profile_strategy(p) == *s)
            })
            .collect();
        while !missing.is_empty() {
            let allowed =
                (0..table.profiles()).filter(|&p| missing.contains(&table.profile_strategy(p)));
            let Some((p, _)) = best_profile(&engine, &belief, allowed) else {
                uncovered = missing;
                break;
            };
            belief = belief.updated(&engine, table, &model, p);
            picks.push((p, Phase::Coverage, posterior(&belief)));
            missing.retain(|&s| s != table.profile_strategy(p));
        }
    }
    GreedyRun {
        model,
        picks,
        stop,
        uncovered,
    }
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

fn selection_from_run(
    table: &DistanceTable,
    condition: Condition,
    run: &GreedyRun,
    search: Vec<SearchRow>,
    parameter_qualified: Option<bool>,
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
        search,
        parameter_qualified,
        uncovered: run.uncovered.clone(),
        coverage_examples: run.picks.iter().filter(|p| p.1 == Phase::Coverage).count(),
        random_draws: None,
    }
}

fn baseline_selection(
    table: &DistanceTable,
    condition: Condition,
    envs: Vec<usize>,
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

/// The random baseline: the median-informative of many random sequences,
/// with the spread of all draws.
pub fn random_baseline(
    table: &DistanceTable,
    config: &TeachingConfig,
) -> (Vec<usize>, RandomDraws) {
    let n = table.environments();
    let len = config.random_length.min(n);
    let mut rng = streams::rng(config.seed, streams::RANDOM_BASELINE);
    let sequences: Vec<Vec<usize>> = (0..config.random_sequences)
        .map(|_| rand::seq::index::sample(&mut rng, n, len).into_vec())
        .collect();
    let engine = Engine::build(table, &UserModel::Exact);
    let prior = engine.prior(table.hypotheses());
    let target = table.target();
    let p: Vec<f64> = sequences
        .par_iter()
        .map(|s| {
            let mut b = match &prior {
                Belief::Binary(a) => Belief::Binary(a.clone()),
                Belief::Dense(w) => Belief::Dense(w.clone()),
            };
            for &e in s {
                b = b.updated(&engine, table, &UserModel::Exact, table.profile_of(e));
            }
            let (total, t) = b.total_and_target(target);
            t / total
        })
        .collect();
    let mut order: Vec<usize> = (0..sequences.len()).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]).then(a.cmp(&b)));
    let median = order[(order.len() - 1) / 2];
    let draws = RandomDraws {
        sequences: sequences.len(),
        min_p: p[order[0]],
        median_p: p[median],
        max_p: p[order[order.len() - 1]],
        fraction_certain: p.iter().filter(|&&v| v >= 1.0).count() as f64 / p.len() as f64,
    };
    (sequences[median].clone(), draws)
}

/// Coverage-random: one random environment per strategy, shuffled; the
/// strategies with no environment are returned too.
pub fn coverage_random(
    table: &DistanceTable,
    config: &TeachingConfig,
) -> (Vec<usize>, Vec<Strategy>) {
    let mut rng = streams::rng(config.seed, streams::COVERAGE_RANDOM);
    let mut by_strategy: Vec<Vec<usize>> = vec![Vec::new(); Strategy::LABELS.len()];
    for i in 0..table.environments() {
        by_strategy[table.env_strategy(i).index()].push(i);
    }
    let mut picks = Vec::new();
    let mut uncovered = Vec::new();
    for s in Strategy::ALL {
        let members = &by_strategy[s.index()];
        if members.is_empty() {
            uncovered.push(s);
        } else {
            picks.push(members[rng.random_range(0..members.len())]);
        }
    }
    picks.shuffle(&mut rng);
    (picks, uncovered)
}

/// Each model's greedy run with the τ/λ its search chose: (kind, run,
/// search rows, whether the value qualified), in [`ModelKind::ALL`] order.
type ChosenRun = (ModelKind, GreedyRun, Vec<SearchRow>, Option<bool>);

/// The greedy runs of every model and τ/λ value (the outermost rayon loop),
/// and per model the run of the value its search chose.
fn searched_runs(table: &DistanceTable, config: &TeachingConfig) -> Vec<ChosenRun> {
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
    let mut chosen: Vec<ChosenRun> = Vec::new();
    for kind in ModelKind::ALL {
        let of_kind: Vec<&(ModelKind, f64, GreedyRun)> =
            runs.iter().filter(|r| r.0 == kind).collect();
        if kind.has_parameter() {
            let rows: Vec<SearchRow> = of_kind
                .iter()
                .map(|(_, v, run)| search_row(table, run, *v, config.min_rise))
                .collect();
            let best = choose_parameter(&rows);
            let qualified = rows[best].qualified;
            chosen.push((kind, of_kind[best].2.clone(), rows, Some(qualified)));
        } else {
            chosen.push((kind, of_kind[0].2.clone(), Vec::new(), None));
        }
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
        .map(|c| c.1.model)
        .collect()
}

/// Selects all nine conditions; also returns the six models with the τ/λ
/// their searches chose.
pub fn select_all(
    table: &DistanceTable,
    config: &TeachingConfig,
) -> (Vec<ConditionSelection>, Vec<UserModel>) {
    let chosen = searched_runs(table, config);
    let models: Vec<UserModel> = chosen.iter().map(|c| c.1.model).collect();
    let of = |kind: ModelKind| chosen.iter().find(|c| c.0 == kind).expect("every kind");

    let noise_star = of(ModelKind::DetEuclid);
    let coverage_run = greedy(
        table,
        noise_star.1.model,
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
            Condition::CoverageNoise => {
                selection_from_run(table, c, &coverage_run, noise_star.2.clone(), noise_star.3)
            }
            _ => {
                let kind = c.optimized_model().expect("a model condition");
                let (_, run, rows, q) = of(kind);
                selection_from_run(table, c, run, rows.clone(), *q)
            }
        })
        .collect();
    (conditions, models)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teaching::distances::EnvDistances;

    /// Four hypotheses (θ0 = θ*), four environments: env 1 rules out θ1,
    /// env 2 rules out θ1 and θ2, env 3 rules out θ3, env 4 nothing.
    fn table() -> DistanceTable {
        use Strategy::*;
        let e = |id, r: [f64; 4], s: Strategy| EnvDistances {
            env_id: id,
            class: s.class(),
            reward: r.to_vec(),
            euclid: r.map(|v| 10.0 * v).to_vec(),
            strategy: vec![s; 4],
        };
        DistanceTable::from_environments(
            4,
            0,
            vec![
                e(1, [0.0, 1.0, 0.0, 0.0], MergeAhead),
                e(2, [0.0, 1.0, 1.0, 0.0], MergeBehind),
                e(3, [0.0, 0.0, 0.0, 1.0], BrakeFollow),
                e(4, [0.0, 0.0, 0.0, 0.0], OtherMerge),
            ],
        )
    }

    fn opts(max: usize) -> GreedyOptions {
        GreedyOptions {
            max_examples: max,
            epsilon: None,
            coverage: false,
        }
    }

    #[test]
    fn greedy_exact_picks_the_most_eliminating_environment_first_and_stops_at_one() {
        let t = table();
        let run = greedy(&t, UserModel::Exact, opts(10));
        let ids: Vec<usize> = run
            .shown_environments(&t)
            .iter()
            .map(|&i| t.env_id(i))
            .collect();
        assert_eq!(ids, vec![2, 3]);
        assert_eq!(
            run.picks.iter().map(|p| p.2).collect::<Vec<_>>(),
            vec![0.5, 1.0]
        );
        assert_eq!(run.stop, StopReason::PosteriorIsOne);
    }

    #[test]
    fn greedy_stops_when_no_environment_raises_p() {
        let t = table();
        // τ = 5: every distance is within τ, so nothing is ever eliminated.
        let run = greedy(&t, ModelKind::DetReward.with_parameter(5.0), opts(10));
        assert!(run.picks.is_empty());
        assert_eq!(run.stop, StopReason::NoEnvironmentRaisesP);
    }

    #[test]
    fn greedy_respects_the_example_limit() {
        let t = table();
        let run = greedy(&t, UserModel::Exact, opts(1));
        assert_eq!(run.picks.len(), 1);
        assert_eq!(run.stop, StopReason::MaxExamples);
    }

    #[test]
    fn probabilistic_greedy_may_repeat_an_environment_but_shows_it_once() {
        let t = table();
        let run = greedy(&t, ModelKind::ProbReward.with_parameter(0.1), opts(10));
        assert_eq!(run.picks.len(), 10);
        let shown = run.shown_profiles();
        assert!(shown.len() < 10, "{shown:?}");
        // P after each pick rises.
        assert!(run.picks.windows(2).all(|w| w[1].2 > w[0].2));
    }

    #[test]
    fn coverage_adds_the_best_example_of_each_uncovered_strategy() {
        let t = table();
        let run = greedy(
            &t,
            UserModel::Exact,
            GreedyOptions {
                max_examples: 10,
                epsilon: Some(0.01),
                coverage: true,
            },
        );
        let strategies: Vec<Strategy> = run
            .shown_profiles()
            .iter()
            .map(|&p| t.profile_strategy(p))
            .collect();
        // Greedy: env 2 (behind), env 3 (follow); coverage: env 1 (ahead),
        // env 4 (other merge); four strategies have no environment.
        assert_eq!(
            strategies,
            vec![
                Strategy::MergeBehind,
                Strategy::BrakeFollow,
                Strategy::MergeAhead,
                Strategy::OtherMerge
            ]
        );
        assert_eq!(run.uncovered.len(), 4);
        assert!(run.picks[2..].iter().all(|p| p.1 == Phase::Coverage));
    }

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
    fn baselines_are_reproducible_from_the_seed_and_differ_across_seeds() {
        let t = table();
        let cfg = TeachingConfig {
            random_length: 2,
            random_sequences: 11,
            ..TeachingConfig::default()
        };
        assert_eq!(random_baseline(&t, &cfg).0, random_baseline(&t, &cfg).0);
        let (a, missing) = coverage_random(&t, &cfg);
        assert_eq!(a.len(), 4);
        assert_eq!(missing.len(), 4);
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, vec![0, 1, 2, 3]);
        let differs = (2..20).any(|seed| {
            coverage_random(
                &t,
                &TeachingConfig {
                    seed,
                    ..cfg.clone()
                },
            )
            .0 != a
        });
        assert!(differs);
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
