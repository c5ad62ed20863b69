//! The optimality gap of the precompute: for random (environment, θ)
//! pairs, the library's optimum against the best of a 32-start reference
//! optimization (the 20 strategy seeds and 12 random perturbed ones), all
//! under the final normalisation. The *smoothed* reference optimizes the
//! smoothed turning term (ε = 0.01) and scores exactly; the *exact* one
//! also continues every start's solution towards the exact term
//! ([`optimize::solve_exact`]), so it both optimizes and scores the reward
//! the library is scored by.

use rand::Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::dynamics::{self, Controls, round_controls};
use super::env::{EnvId, Environment};
use super::features;
use super::hypotheses::HypIndex;
use super::library::{Domain, EnvIndex};
use super::objective::Problem;
use super::optimize::{self, Lateral, SolverSettings};
use super::params::{EXACT_CONTINUATION, FEASIBILITY_TOLERANCE, TURN_SMOOTHING};
use super::strategy;
use crate::quantile::quantile;
use crate::seeded::{self, ChaCha8Rng};

pub const REFERENCE_STARTS: usize = 32;

/// The stream of the gap's draws: the pairs from `--gap-seed`'s, each
/// pair's random starts from its own seed drawn there. Stream 0, the
/// generator's default stream (the draws of `ChaCha8Rng::seed_from_u64`).
const GAP_STREAM: u64 = 0;

#[derive(Debug, Clone, Serialize)]
pub struct GapSample {
    pub env: EnvId,
    pub hypothesis: usize,
    pub library_reward: f64,
    pub reference_reward: f64,
    /// (reference − library) / |reference|; negative when the library wins.
    pub relative_gap: f64,
    /// True when the optimum is θ's own goal-only optimum, which never
    /// enters the other car's field (exactly optimal if c0(θ) is).
    pub goal_only: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct GapReport {
    pub pairs: usize,
    pub seed: u64,
    pub median: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
    /// Pairs whose gap exceeds 1 % (the p99 of N pairs, type 7, is at most
    /// 1 % when fewer than N/100 of them do).
    pub above_one_percent: usize,
    pub library_better_or_equal: usize,
    /// Pairs whose optimum is the goal-only optimum, and their worst gap.
    pub goal_only_pairs: usize,
    pub goal_only_max: f64,
    /// The other pairs (the other car matters), and their p90 and worst gap.
    pub interacting_pairs: usize,
    pub interacting_p90: f64,
    pub interacting_max: f64,
    pub worst: Vec<GapSample>,
}

fn random_start(rng: &mut ChaCha8Rng) -> Controls {
    let lateral = [Lateral::Keep, Lateral::Left, Lateral::Right][rng.random_range(0..3)];
    let accel = rng.random_range(-15.0..10.0);
    let start = rng.random_range(0..5);
    let mut u = optimize::seed(lateral, accel, start);
    for v in u.iter_mut() {
        *v += rng.random_range(-0.05..0.05);
    }
    u
}

/// Which references a gap check measures against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum References {
    /// The smoothed reference alone.
    Smoothed,
    /// The smoothed one and the exact one (the best of the smoothed
    /// solutions and their continuations towards |Δh|), from the same
    /// starts.
    SmoothedAndExact,
}

impl References {
    fn exact(self) -> bool {
        self == References::SmoothedAndExact
    }
}

/// Which (environment, hypothesis) pairs a gap check draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pairs {
    /// Any pair, uniformly.
    Any,
    /// Only pairs where the other car matters (the hard ones).
    Interacting,
}

/// The reference optima's rewards for hypothesis `h` in environment index
/// `i`: the smoothed reference's, and the exact one's if `references` asks.
pub fn reference_rewards(
    domain: &Domain,
    i: usize,
    h: usize,
    rng: &mut ChaCha8Rng,
    references: References,
) -> (f64, Option<f64>) {
    let exact = references.exact();
    let env = Environment::from_id(domain.env_ids[i]).expect("valid");
    let track = env.other_track();
    let theta = &domain.hypotheses.thetas[h];
    let p = Problem {
        goal: env.goal,
        weights: domain.normalization.raw_weights(env.goal, theta),
        other: Some(&track),
        keep_lane: false,
        turn_smoothing: TURN_SMOOTHING,
    };
    let mut starts = optimize::standard_seeds();
    while starts.len() < REFERENCE_STARTS {
        starts.push(random_start(rng));
    }
    let settings = SolverSettings {
        max_iterations: 200,
        ..SolverSettings::default()
    };
    // Feasible and clear of the other car, as every library candidate is.
    let reward = |u: &Controls| {
        let states = dynamics::rollout(u);
        (features::constraint_violation(&states) <= FEASIBILITY_TOLERANCE
            && !strategy::collides(&states, &track))
        .then(|| {
            domain.reward(
                env.goal,
                theta,
                &features::raw_features(env.goal, &states, &track),
            )
        })
    };
    let mut smoothed = f64::NEG_INFINITY;
    let mut best_exact = f64::NEG_INFINITY;
    for s in &starts {
        let mut u = round_controls(&optimize::solve(&p, s, &settings).controls);
        if let Some(r) = reward(&u) {
            smoothed = smoothed.max(r);
            best_exact = best_exact.max(r);
        }
        if exact {
            for eps in EXACT_CONTINUATION {
                u = round_controls(
                    &optimize::solve(&p.with_smoothing(eps), &u, &settings).controls,
                );
                if let Some(r) = reward(&u) {
                    best_exact = best_exact.max(r);
                }
            }
        }
    }
    (smoothed, exact.then_some(best_exact))
}

/// The smoothed reference optimum's reward (see [`reference_rewards`]).
pub fn reference_reward(domain: &Domain, i: usize, h: usize, rng: &mut ChaCha8Rng) -> f64 {
    reference_rewards(domain, i, h, rng, References::Smoothed).0
}

/// Whether the optimum of hypothesis h in environment index i is its own
/// goal-only optimum (the other car plays no part).
fn is_goal_only(domain: &Domain, i: usize, h: usize) -> bool {
    domain.libraries[i]
        .best
        .get(h)
        .is_none_or(|&b| b == super::library::OWN_GOAL_ONLY)
}

/// The gap on `pairs` random pairs of kind `draw` against the smoothed
/// reference.
pub fn check_gap(domain: &Domain, pairs: usize, seed: u64, draw: Pairs) -> GapReport {
    check_gaps(domain, pairs, seed, draw, References::Smoothed).smoothed
}

/// The gaps against both references, on the same pairs.
#[derive(Debug, Clone, Serialize)]
pub struct GapChecks {
    pub smoothed: GapReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact: Option<GapReport>,
}

/// [`check_gap`] against each of `references`, on the same pairs.
pub fn check_gaps(
    domain: &Domain,
    pairs: usize,
    seed: u64,
    draw: Pairs,
    references: References,
) -> GapChecks {
    let mut rng = seeded::stream(seed, GAP_STREAM);
    let mut picks: Vec<(usize, usize, u64)> = Vec::with_capacity(pairs);
    let mut draws = 0usize;
    while picks.len() < pairs && draws < 10_000_000 {
        draws += 1;
        let i = rng.random_range(0..domain.env_ids.len());
        let h = rng.random_range(0..domain.hypotheses.len());
        let s: u64 = rng.random();
        if draw == Pairs::Interacting && is_goal_only(domain, i, h) {
            continue;
        }
        picks.push((i, h, s));
    }
    let measured: Vec<Measured> = picks
        .par_iter()
        .map(|&(i, h, s)| {
            let mut rng = seeded::stream(s, GAP_STREAM);
            let env = Environment::from_id(domain.env_ids[i]).expect("valid");
            let o = domain.optimum(EnvIndex(i), HypIndex(h));
            let lib = domain.reward(env.goal, &domain.hypotheses.thetas[h], &o.raw);
            let (smoothed, exact) = reference_rewards(domain, i, h, &mut rng, references);
            Measured {
                env: env.id,
                hypothesis: h,
                library: lib,
                smoothed,
                exact,
                goal_only: is_goal_only(domain, i, h),
            }
        })
        .collect();
    let report = |reference: &dyn Fn(&Measured) -> f64| {
        let samples = measured
            .iter()
            .map(|m| {
                let r = reference(m);
                GapSample {
                    env: m.env,
                    hypothesis: m.hypothesis,
                    library_reward: m.library,
                    reference_reward: r,
                    relative_gap: (r - m.library) / r.abs().max(1e-12),
                    goal_only: m.goal_only,
                }
            })
            .collect();
        summarise(samples, seed)
    };
    GapChecks {
        smoothed: report(&|m| m.smoothed),
        exact: references
            .exact()
            .then(|| report(&|m| m.exact.expect("exact reference computed"))),
    }
}

/// One pair of [`check_gaps`]: the library's reward and the references'.
struct Measured {
    env: EnvId,
    hypothesis: usize,
    library: f64,
    smoothed: f64,
    exact: Option<f64>,
    goal_only: bool,
}

fn summarise(mut samples: Vec<GapSample>, seed: u64) -> GapReport {
    let sorted_gaps = |goal_only: Option<bool>| {
        let mut g: Vec<f64> = samples
            .iter()
            .filter(|s| goal_only.is_none_or(|k| s.goal_only == k))
            .map(|s| s.relative_gap.max(0.0))
            .collect();
        g.sort_by(f64::total_cmp);
        g
    };
    let own = sorted_gaps(Some(true));
    let inter = sorted_gaps(Some(false));
    let mut gaps: Vec<f64> = samples.iter().map(|s| s.relative_gap.max(0.0)).collect();
    gaps.sort_by(f64::total_cmp);
    samples.sort_by(|a, b| b.relative_gap.total_cmp(&a.relative_gap));
    GapReport {
        pairs: samples.len(),
        seed,
        median: quantile(&gaps, 0.5),
        p90: quantile(&gaps, 0.9),
        p99: quantile(&gaps, 0.99),
        max: gaps.last().copied().unwrap_or(f64::NAN),
        above_one_percent: gaps.iter().filter(|&&g| g > 0.01).count(),
        library_better_or_equal: samples.iter().filter(|s| s.relative_gap <= 0.0).count(),
        goal_only_pairs: own.len(),
        goal_only_max: own.last().copied().unwrap_or(0.0),
        interacting_pairs: inter.len(),
        interacting_p90: quantile(&inter, 0.9),
        interacting_max: inter.last().copied().unwrap_or(0.0),
        worst: samples.into_iter().take(10).collect(),
    }
}
