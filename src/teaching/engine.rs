//! The belief engine and the greedy search (paper §3.2): a user model's
//! likelihoods over every distance profile, laid out for the fastest scan
//! (bit rows for binary models, f32 rows for probabilistic ones), the
//! belief P_M(θ | examples so far), and greedy selection on it.
//!
//! * **Greedy**: repeatedly add the environment whose example most raises
//!   P_M(θ* | ξ_{E1..t}); stop when none raises it or after `max_examples`.
//!   An environment may be picked again (for probabilistic models a repeat
//!   still raises P); the sequence shown is its *unique* environments in
//!   order of first pick. Environments with identical distance profiles are
//!   one choice, shown as the profile's lowest environment id; among
//!   equally good profiles the one with the lowest id wins.
//! * **Coverage** (eq. 6): greedy until the next example's gain would be
//!   below ε, then, while a strategy is uncovered, the example that
//!   maximises P among environments where θ* takes an uncovered strategy.
//!
//! Each run is sequential; one greedy step costs O(profiles × hypotheses)
//! for probabilistic models and O(profiles × hypotheses / 64) for binary
//! ones. The conditions built on these runs are in [`super::select`].

use serde::Serialize;

use super::distances::DistanceTable;
use super::models::UserModel;
use crate::driving::library::EnvIndex;
use crate::driving::strategy::Strategy;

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

/// Which part of a greedy run picked an example.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Greedy,
    Coverage,
}

/// Likelihoods of one model over all profiles, in the form its greedy
/// search scans fastest.
pub(super) enum Engine {
    /// Bit h of profile p's row: θ_h consistent with p's example.
    Binary { words: usize, bits: Vec<u64> },
    /// Likelihood of θ_h under p's example (f32: the scan is bandwidth-bound).
    Dense { hyps: usize, lik: Vec<f32> },
}

#[derive(Clone)]
pub(super) enum Belief {
    Binary(Vec<u64>),
    Dense(Vec<f64>),
}

impl Engine {
    pub(super) fn build(table: &DistanceTable, model: &UserModel) -> Engine {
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

    pub(super) fn prior(&self, hypotheses: usize) -> Belief {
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
    pub(super) fn score(&self, belief: &Belief, p: usize) -> f64 {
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
    pub(super) fn total_and_target(&self, target: usize) -> (f64, f64) {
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
    pub(super) fn updated(
        &self,
        engine: &Engine,
        table: &DistanceTable,
        model: &UserModel,
        p: usize,
    ) -> Self {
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
pub(super) struct GreedyRun {
    pub model: UserModel,
    /// (profile, phase, P after).
    pub picks: Vec<(usize, Phase, f64)>,
    pub stop: StopReason,
    pub uncovered: Vec<Strategy>,
}

impl GreedyRun {
    /// Unique profiles in order of first pick.
    pub fn shown_profiles(&self) -> Vec<usize> {
        let mut seen = Vec::new();
        for &(p, _, _) in &self.picks {
            if !seen.contains(&p) {
                seen.push(p);
            }
        }
        seen
    }

    pub fn shown_environments(&self, table: &DistanceTable) -> Vec<EnvIndex> {
        self.shown_profiles()
            .into_iter()
            .map(|p| table.representative(p))
            .collect()
    }
}

/// Options of [`greedy`] beyond the model.
#[derive(Debug, Clone, Copy)]
pub(super) struct GreedyOptions {
    pub max_examples: usize,
    /// Stop the P phase when the next gain is below this (coverage).
    pub epsilon: Option<f64>,
    /// Add coverage examples after the P phase.
    pub coverage: bool,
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

pub(super) fn greedy(table: &DistanceTable, model: UserModel, options: GreedyOptions) -> GreedyRun {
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
        let showable = (0..table.profiles()).filter(|&p| table.showable(p));
        let Some((p, _)) = best_profile(&engine, &belief, showable) else {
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
            let allowed = (0..table.profiles())
                .filter(|&p| table.showable(p) && missing.contains(&table.profile_strategy(p)));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teaching::ModelKind;
    use crate::teaching::fixtures::four_environments as table;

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
            .map(|&i| t.env_id(i).0)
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
}
