//! The precompute: for every environment and every hypothesis θ ∈ Θ, the
//! optimal trajectory, as the best member of a per-environment library of
//! locally optimal candidates.
//!
//! The construction (docs/model.md §"Optimal trajectories"):
//!
//! 1. *Goal-only library.* For each goal and each θ, the optimum c0(θ) with
//!    no other car. The distance Gaussian is tapered to exactly zero, so in
//!    any environment where c0(θ) never enters the other car's field, c0(θ)
//!    is exactly optimal (every trajectory's reward is at most its goal-only
//!    reward, which c0(θ) maximises).
//! 2. *Specific candidates.* In every environment where some c0(θ) does
//!    enter the field, the optimizer is run from every strategy seed under
//!    θ*, and each distinct local optimum is continued to every hypothesis
//!    of a design set (warm starts).
//! 3. *Optimum of θ in E.* c0(θ) when it stays out of the field; otherwise
//!    the best under θ of c0(θ), E's specific candidates, and the goal-only
//!    optima of a coarse sub-grid of Θ.
//! 4. *Normalisation.* Min–max over every candidate (the goal-only library
//!    and all specific candidates). The goal-only library is re-solved until
//!    the normalisation is a fixed point, so c0(θ) is exact under the final
//!    normalisation. Its ranges are set by the goal-only library and a
//!    pilot's candidates before the main run, which discards any candidate
//!    outside them: every specific candidate is solved under the final
//!    normalisation.

use std::collections::HashMap;
use std::time::Instant;

use rayon::prelude::*;

use super::progress::Progress;
use serde::Serialize;

use super::dynamics::{self, Controls, States, round_controls};
use super::env::{Environment, Goal, N_ENVIRONMENTS};
use super::features::{self, Centres, Features, Normalization};
use super::hypotheses::Hypotheses;
use super::objective::Problem;
use super::optimize::{self, SolverSettings};
use super::params::{
    EXACT_CONTINUATION, FEASIBILITY_TOLERANCE, FINEST_TURN_SMOOTHING, N_FEATURES, N_VARS,
    TURN_SMOOTHING, WARM_TURN_SMOOTHING,
};
use super::strategy::{self, EnvClass, Strategy};

mod goal_only;
mod select;
mod validate;

pub use goal_only::*;
pub use select::*;
pub use validate::*;

/// Settings of the precompute. Every field is part of the cache key.
#[derive(Debug, Clone, Serialize)]
pub struct PrecomputeSettings {
    /// Exponent half-width of Θ (3 → 2,401 hypotheses).
    pub theta_half_width: i32,
    /// Environment ids to compute; None = all 21,216.
    pub environments: Option<Vec<usize>>,
    pub max_iterations: usize,
    /// Design hypotheses (exponent offsets from θ*) to which every local
    /// optimum found under θ* is continued.
    pub design: Vec<[i32; 4]>,
    /// Exponents of the coarse sub-grid of goal-only optima added to every
    /// interacting environment's library.
    pub coarse_exponents: Vec<i32>,
    /// At most this many interacting hypotheses per environment solved
    /// individually (chosen by farthest-point sampling in exponent space).
    pub refine_per_environment: usize,
    /// iLQR iterations of each refinement solve (warm-started).
    pub refine_iterations: usize,
    /// The refinement of an environment stops early once this many
    /// consecutive solves have each raised their hypothesis's reward by
    /// less than `refine_min_gain` (relative) over its best candidate: the
    /// library already serves that environment's hypotheses.
    pub refine_patience: usize,
    pub refine_min_gain: f64,
    /// Rounds of midpoint blends between the candidates of neighbouring
    /// hypotheses (see [`specific_candidates`]); 0 = none.
    pub blend_rounds: usize,
    /// iLQR iterations per ε of the exact polish of an interacting
    /// environment's candidates (see [`specific_candidates`]); 0 = none.
    pub exact_polish_iterations: usize,
    /// At most this many candidates polished per interacting environment.
    pub exact_polish_candidates: usize,
}

impl Default for PrecomputeSettings {
    fn default() -> Self {
        let mut design = Vec::new();
        for k in 0..4 {
            for s in [-3, 3] {
                let mut e = [0; 4];
                e[k] = s;
                design.push(e);
            }
        }
        PrecomputeSettings {
            theta_half_width: 3,
            environments: None,
            max_iterations: 60,
            design,
            coarse_exponents: vec![-3, 0, 3],
            refine_per_environment: 128,
            refine_iterations: 20,
            refine_patience: 16,
            refine_min_gain: 3e-3,
            blend_rounds: 2,
            exact_polish_iterations: 10,
            exact_polish_candidates: 16,
        }
    }
}

/// Where a candidate comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // most candidates are specific
pub enum Source {
    /// The goal-only optimum of hypothesis i.
    GoalOnly(u16),
    /// Optimized in this environment; controls stored at f32 precision.
    Specific([f32; N_VARS]),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub source: Source,
    pub raw: Features,
    pub strategy: Strategy,
}

/// A candidate optimized in one environment: its controls (at f32
/// precision, which is how they were rounded and are stored) and raw features.
pub type SpecificCandidate = ([f32; N_VARS], Features);
/// (environment index, candidates with their raw features, solves,
/// discarded, discarded outside the ranges).
type SpecificResult = (usize, Vec<SpecificCandidate>, usize, usize, usize);

/// Marks "the optimum is θ's own goal-only optimum c0(θ)".
pub const OWN_GOAL_ONLY: u16 = u16::MAX;

/// The per-environment result.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvLibrary {
    pub class: EnvClass,
    /// Candidates referenced by `best` (and all specific ones).
    pub candidates: Vec<Candidate>,
    /// Per hypothesis: index into `candidates`, or OWN_GOAL_ONLY. Empty
    /// when every hypothesis's optimum is its own goal-only optimum and the
    /// class is *other*.
    pub best: Vec<u16>,
    /// Per hypothesis: the strategy of its optimum (empty like `best`).
    pub strategy: Vec<u8>,
    /// Number of optimizer solves spent on this environment.
    pub solves: u32,
}

/// The goal-only library of one goal, indexed by hypothesis.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalOnlyLibrary {
    pub controls: Vec<Controls>,
    pub own: Vec<Features>,
}

/// Everything the precompute produces.
#[derive(Debug, Clone)]
pub struct Domain {
    pub hypotheses: Hypotheses,
    pub normalization: Normalization,
    pub goal_only: [GoalOnlyLibrary; 2],
    /// Environment ids, in order; `libraries[i]` belongs to `env_ids[i]`.
    pub env_ids: Vec<usize>,
    pub libraries: Vec<EnvLibrary>,
    pub stats: PrecomputeStats,
}

#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct PrecomputeStats {
    pub environments: usize,
    pub hypotheses: usize,
    pub interacting_environments: usize,
    pub goal_only_solves: usize,
    pub pilot_solves: usize,
    pub specific_solves: usize,
    pub specific_candidates: usize,
    pub discarded_infeasible: usize,
    /// Candidates of the main run discarded for features outside the
    /// normalisation's ranges (see [`Refinement::within_ranges`]).
    #[serde(default)]
    pub discarded_outside_ranges: usize,
    pub normalization_rounds: usize,
    pub seconds_goal_only: f64,
    pub seconds_specific: f64,
    pub seconds_selection: f64,
}

/// A resolved optimum: everything about ξ_E^θ.
#[derive(Debug, Clone)]
pub struct Optimum {
    pub controls: Controls,
    pub raw: Features,
    pub strategy: Strategy,
}

impl Domain {
    pub fn index_of(&self, env_id: usize) -> Option<usize> {
        if self.env_ids.len() == N_ENVIRONMENTS {
            return Some(env_id).filter(|&i| i < N_ENVIRONMENTS);
        }
        self.env_ids.binary_search(&env_id).ok()
    }

    pub fn reward(&self, goal: Goal, theta: &Features, raw: &Features) -> f64 {
        self.normalization.reward(goal, theta, raw)
    }

    /// The optimal trajectory of hypothesis `h` in the environment at index `i`.
    pub fn optimum(&self, i: usize, h: usize) -> Optimum {
        let env = Environment::from_id(self.env_ids[i]).expect("valid id");
        let lib = &self.libraries[i];
        let goal_only = &self.goal_only[env.goal.index()];
        let pick = lib.best.get(h).copied().unwrap_or(OWN_GOAL_ONLY);
        if pick == OWN_GOAL_ONLY {
            let strategy = match lib.strategy.get(h) {
                Some(&s) => Strategy::from_index(s as usize).expect("stored strategy"),
                None => strategy::strategy_of(
                    EnvClass::Other,
                    env.goal,
                    &dynamics::rollout(&goal_only.controls[h]),
                    &env.other_track(),
                ),
            };
            let mut raw = goal_only.own[h];
            raw[features::DISTANCE] = 0.0;
            Optimum {
                controls: goal_only.controls[h],
                raw,
                strategy,
            }
        } else {
            let c = &lib.candidates[pick as usize];
            Optimum {
                controls: self.candidate_controls(env.goal, c),
                raw: c.raw,
                strategy: c.strategy,
            }
        }
    }

    pub fn candidate_controls(&self, goal: Goal, c: &Candidate) -> Controls {
        match c.source {
            Source::GoalOnly(j) => self.goal_only[goal.index()].controls[j as usize],
            Source::Specific(u) => u.map(|v| v as f64),
        }
    }
}

fn solve_from(p: &Problem, starts: &[Controls], settings: &SolverSettings) -> (Controls, usize) {
    let mut best: Option<(f64, Controls)> = None;
    for s in starts {
        let sol = optimize::solve(p, s, settings);
        let u = round_controls(&sol.controls);
        let c = p.cost(&u);
        if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
            best = Some((c, u));
        }
    }
    (best.expect("at least one start").1, starts.len())
}

/// A warm solve at the finest ε of the continuation, from a start that is
/// already (nearly) optimal for the exact objective: the better of the
/// start and the solve under the exact objective.
fn solve_fine(p: &Problem, start: &Controls, settings: &SolverSettings) -> Controls {
    let fine = p.with_smoothing(FINEST_TURN_SMOOTHING);
    let u = round_controls(&optimize::solve(&fine, start, settings).controls);
    if p.exact_cost(&u) <= p.exact_cost(start) {
        u
    } else {
        *start
    }
}

/// Indices in Θ of the settings' design hypotheses.
pub fn design_indices(hyps: &Hypotheses, settings: &PrecomputeSettings) -> Vec<usize> {
    settings
        .design
        .iter()
        .filter_map(|&e| exponent_index(hyps, e))
        .collect()
}

fn exponent_index(hyps: &Hypotheses, e: [i32; 4]) -> Option<usize> {
    let n = hyps.exponents.len();
    let pos = |x: i32| hyps.exponents.iter().position(|&v| v == x);
    let mut idx = 0;
    for v in e {
        idx = idx * n + pos(v)?;
    }
    Some(idx)
}

/// Specific candidates of one interacting environment: raw features and
/// controls of every feasible local optimum; the number of solves; the
/// candidates discarded as infeasible or through the other car; and those
/// discarded for features outside the normalisation's ranges
/// ([`Refinement::within_ranges`]).
pub fn specific_candidates(
    env: &Environment,
    library: &GoalOnlyLibrary,
    goal_only: &GoalOnlyTrajectories,
    hyps: &Hypotheses,
    norm: &Normalization,
    design: &[usize],
    refine: Refinement,
    settings: &SolverSettings,
) -> (Vec<SpecificCandidate>, usize, usize, usize) {
    let goal_only_controls = &library.controls;
    let goal_only_star = &goal_only_controls[hyps.star];
    let goal_only_states = &goal_only.states;
    let track = env.other_track();
    let star = hyps.theta_star();
    let p_star = Problem {
        goal: env.goal,
        weights: norm.raw_weights(env.goal, star),
        other: Some(&track),
        keep_lane: false,
        turn_smoothing: TURN_SMOOTHING,
    };
    let mut solves = 0;
    // Seeds: the goal-only optimum of θ* and one per manoeuvre.
    let mut seeds = vec![*goal_only_star];
    for (lat, a, start) in [
        (optimize::Lateral::Keep, -15.0, 0),
        (optimize::Lateral::Keep, 8.0, 0),
        (optimize::Lateral::Left, 0.0, 0),
        (optimize::Lateral::Right, 0.0, 0),
        (optimize::Lateral::Right, -10.0, 1),
    ] {
        seeds.push(optimize::seed(lat, a, start));
    }
    // θ*'s local optima, each continued towards the exact turning term.
    // The later solves here start from them or from candidates solved from
    // them, and move far (to other hypotheses' optima): they run at
    // WARM_TURN_SMOOTHING, and the best candidates are polished at the end.
    let mut found: Vec<(f64, Controls)> = seeds
        .iter()
        .map(|s| {
            solves += 1 + EXACT_CONTINUATION.len();
            let (u, c) = optimize::solve_exact(&p_star, s, settings);
            (c, u)
        })
        .collect();
    // Where the other car is in our lane, the in-lane strategy (follow,
    // speed up) is also solved with the car held in its lane: θ* may prefer
    // to leave it, and the unconstrained optimizer then never returns.
    let class = strategy::classify_environment(env.goal, &goal_only_states[hyps.star], &track);
    let in_lane_class = matches!(class, EnvClass::Braking | EnvClass::Tailgating);
    if in_lane_class {
        let p_lane = Problem {
            keep_lane: true,
            ..p_star.clone()
        };
        for s in [
            *goal_only_star,
            optimize::seed(optimize::Lateral::Keep, -15.0, 0),
            optimize::seed(optimize::Lateral::Keep, 8.0, 0),
        ] {
            solves += 1 + EXACT_CONTINUATION.len();
            let (u, _) = optimize::solve_exact(&p_lane, &s, settings);
            found.push((p_star.exact_cost(&u), u));
        }
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut locals: Vec<Controls> = Vec::new();
    for (_, u) in found {
        let duplicate = locals.iter().any(|l| {
            l.iter()
                .zip(&u)
                .enumerate()
                .map(|(i, (a, b))| (a - b).abs() / if i % 2 == 0 { 0.3 } else { 20.0 })
                .fold(0.0, f64::max)
                < 0.05
        });
        if !duplicate {
            locals.push(u);
        }
    }
    // The hypothesis each candidate was optimized for.
    let mut origin: Vec<usize> = Vec::new();
    let mut discarded = 0;
    // Candidates discarded for features outside the normalisation's ranges.
    let mut outside = 0;
    let in_range = |f: &Features| !refine.within_ranges || norm.contains(env.goal, f);
    // Per candidate, its strategy slot: 0 for the class's first strategy,
    // 1 for the other (a homotopy class the optimizer will not leave).
    // A merge's slot is where it ends against the other car, finished or
    // not (an abandoned merge is a failed attempt at the one or the other).
    let slot_of_centres = |centres: &Centres| -> usize {
        if class == EnvClass::Merging {
            return usize::from(centres[super::params::STEPS].1 <= track.y[super::params::STEPS]);
        }
        usize::from(
            strategy::strategy_of_centres(class, env.goal, centres, &track)
                != class.strategies()[0],
        )
    };
    let slot_of = |states: &States| slot_of_centres(&features::body_centres(states));
    // (controls, raw features, strategy slot) of every candidate.
    let mut out: Vec<(Controls, Features, usize)> = Vec::new();
    let mut keep = |u: Controls,
                    h: usize,
                    out: &mut Vec<(Controls, Features, usize)>,
                    origin: &mut Vec<usize>| {
        let states = dynamics::rollout(&u);
        // A trajectory through the other car is no candidate, whatever its
        // reward: the Gaussian under weight −64 does not rule it out alone.
        if features::constraint_violation(&states) > FEASIBILITY_TOLERANCE
            || strategy::collides(&states, &track)
        {
            discarded += 1;
            return false;
        }
        let f = features::raw_features(env.goal, &states, &track);
        if !in_range(&f) {
            outside += 1;
            return false;
        }
        out.push((u, f, slot_of(&states)));
        origin.push(h);
        true
    };
    for &u in &locals {
        keep(u, hyps.star, &mut out, &mut origin);
    }
    let warm = SolverSettings {
        max_iterations: 20,
        tolerance: 1e-8,
        target: None,
    };
    let local_slots: Vec<usize> = locals
        .iter()
        .map(|l| slot_of(&dynamics::rollout(l)))
        .collect();
    for &h in design {
        if h == hyps.star {
            continue;
        }
        let p = Problem {
            goal: env.goal,
            weights: norm.raw_weights(env.goal, &hyps.thetas[h]),
            other: Some(&track),
            keep_lane: false,
            turn_smoothing: WARM_TURN_SMOOTHING,
        };
        // The locals best-first under this hypothesis. The first of each
        // strategy slot is solved in full; a later one is abandoned once it
        // cannot beat the best solve of its slot so far.
        let mut order: Vec<(f64, usize, usize)> = locals
            .iter()
            .zip(&local_slots)
            .enumerate()
            .map(|(i, (l, &sl))| (p.cost(l), i, sl))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best_of_slot: [Option<f64>; 2] = [None, None];
        for (_, i, sl) in order {
            let sol = optimize::solve(
                &p,
                &locals[i],
                &SolverSettings {
                    target: best_of_slot[sl],
                    ..warm
                },
            );
            solves += 1;
            if sol.abandoned {
                continue;
            }
            if keep(round_controls(&sol.controls), h, &mut out, &mut origin) {
                let its = out[out.len() - 1].2;
                if best_of_slot[its].is_none_or(|c| sol.cost < c) {
                    best_of_slot[its] = Some(sol.cost);
                }
            }
        }
    }
    // Refinement over the hypotheses whose goal-only optimum enters the
    // other car's field, in farthest-point order: repeatedly solve the one
    // farthest (exponent L1 distance) from every hypothesis some candidate
    // was optimized for, warm-started from its best candidate so far.
    let n = hyps.exponents.len();
    let coords = |h: usize| -> [i64; 4] {
        [
            (h / (n * n * n)) as i64,
            ((h / (n * n)) % n) as i64,
            ((h / n) % n) as i64,
            (h % n) as i64,
        ]
    };
    let all_coords: Vec<[i64; 4]> = (0..hyps.len()).map(coords).collect();
    let distance = |a: usize, b: usize| -> i64 {
        let (x, y) = (&all_coords[a], &all_coords[b]);
        (0..4).map(|k| (x[k] - y[k]).abs()).sum()
    };
    // Per hypothesis, the best start of each strategy slot: refinement
    // solves from each, so a strategy that only some hypotheses prefer is
    // not lost.
    struct Entry {
        h: usize,
        best: [Option<(f64, usize)>; 2],
        own: (f64, usize),
        far: i64,
        /// The gain observed at the nearest hypothesis solved so far (1
        /// before any): where solving paid, the sampling is denser.
        near_gain: f64,
    }
    impl Entry {
        /// Its best candidate so far over both slots: (reward, index).
        fn top(&self) -> Option<(f64, usize)> {
            self.best
                .iter()
                .flatten()
                .copied()
                .max_by(|x, y| x.0.total_cmp(&y.0))
        }
    }
    let update = |best: &mut [Option<(f64, usize)>; 2], r: f64, k: usize, sl: usize| {
        if best[sl].is_none_or(|(br, _)| r > br) {
            best[sl] = Some((r, k));
        }
    };
    // Rewards are dot products with normalised features (as
    // `Normalization::reward` computes them), each candidate normalised once.
    let normed: Vec<Features> = out
        .iter()
        .map(|(_, f, _)| norm.normalize(env.goal, f))
        .collect();
    let mut entries: Vec<Entry> = (0..hyps.len())
        .filter(|&h| strategy::first_interaction_of(&goal_only.centres[h], &track).is_some())
        .map(|h| {
            let theta = &hyps.thetas[h];
            // Its goal-only optimum's features here, from what is kept of it.
            let mut own = library.own[h];
            own[features::DISTANCE] = features::distance_of_centres(&goal_only.centres[h], &track);
            let mut e = Entry {
                h,
                best: [None, None],
                own: (
                    norm.reward(env.goal, theta, &own),
                    slot_of_centres(&goal_only.centres[h]),
                ),
                far: origin
                    .iter()
                    .map(|&o| distance(h, o))
                    .min()
                    .unwrap_or(i64::MAX),
                near_gain: 1.0,
            };
            for (k, ((_, _, sl), nf)) in out.iter().zip(&normed).enumerate() {
                update(&mut e.best, dot(theta, nf), k, *sl);
            }
            e
        })
        .collect();
    let refine_warm = SolverSettings {
        max_iterations: refine.iterations,
        tolerance: 1e-8,
        target: None,
    };
    let columns = ThetaColumns::of(entries.iter().map(|e| &hyps.thetas[e.h]));
    let mut rewards: Vec<f64> = Vec::with_capacity(entries.len());
    let mut quiet = 0;
    for _ in 0..refine.max_hypotheses {
        if quiet >= refine.patience {
            break;
        }
        let Some(pick) = entries
            .iter()
            .enumerate()
            .filter(|(_, e)| e.far > 0)
            .max_by(|(i, a), (j, b)| {
                let score = |e: &Entry| e.far as f64 * (e.near_gain + refine.min_gain);
                score(a).total_cmp(&score(b)).then(j.cmp(i))
            })
            .map(|(i, _)| i)
        else {
            break;
        };
        let h = entries[pick].h;
        let p = Problem {
            goal: env.goal,
            weights: norm.raw_weights(env.goal, &hyps.thetas[h]),
            other: Some(&track),
            keep_lane: false,
            turn_smoothing: WARM_TURN_SMOOTHING,
        };
        // Solved: this hypothesis is not picked again whatever the outcome.
        entries[pick].far = 0;
        let own = entries[pick].own;
        let best_of = |e: &Entry| e.top().map_or(f64::NEG_INFINITY, |b| b.0);
        let before = best_of(&entries[pick]);
        for sl in 0..2 {
            let start = match entries[pick].best[sl] {
                Some((r, k)) if own.1 != sl || r >= own.0 => out[k].0,
                _ if own.1 == sl => goal_only_controls[h],
                _ => continue,
            };
            // A start that is not the hypothesis's best so far is solved
            // to beat that best, and abandoned when it cannot.
            let target = match entries[pick].top() {
                Some((_, k)) if out[k].0 != start => Some(p.cost(&out[k].0)),
                _ => None,
            };
            let p = Problem {
                keep_lane: in_lane_class && sl == 0,
                ..p.clone()
            };
            let sol = optimize::solve(
                &p,
                &start,
                &SolverSettings {
                    target,
                    ..refine_warm
                },
            );
            solves += 1;
            if sol.abandoned {
                continue;
            }
            if !keep(round_controls(&sol.controls), h, &mut out, &mut origin) {
                continue;
            }
            let k = out.len() - 1;
            // The solve may have changed strategy: file it under its own.
            let (nf, its_slot) = (norm.normalize(env.goal, &out[k].1), out[k].2);
            columns.rewards_into(&nf, &mut rewards);
            for (e, &r) in entries.iter_mut().zip(&rewards) {
                update(&mut e.best, r, k, its_slot);
            }
        }
        let after = best_of(&entries[pick]);
        let gain = if before.is_finite() {
            ((after - before) / after.abs().max(1e-12)).max(0.0)
        } else {
            1.0
        };
        for e in entries.iter_mut() {
            let d = distance(e.h, h);
            if d < e.far {
                e.far = d;
                e.near_gain = gain;
            } else if d == e.far {
                e.near_gain = e.near_gain.max(gain);
            }
        }
        if gain < refine.min_gain {
            quiet += 1;
        } else {
            quiet = 0;
        }
    }
    // Blends: where neighbouring hypotheses (one exponent step apart) take
    // different candidates of the same strategy, the optimum of the
    // hypotheses between them lies between those trajectories. The midpoint
    // of their controls is a candidate too, kept where some hypothesis
    // prefers it to every other candidate: a rollout instead of a solve.
    // At the end only the blends still preferred somewhere stay.
    let solved = out.len();
    let mut index = vec![usize::MAX; hyps.len()];
    for (j, e) in entries.iter().enumerate() {
        index[e.h] = j;
    }
    for _ in 0..refine.blend_rounds {
        // (candidate a, candidate b, the entries that proposed them).
        let mut pairs: Vec<(usize, usize, usize, usize)> = Vec::new();
        for (i, e) in entries.iter().enumerate() {
            let c = all_coords[e.h];
            for k in 0..4 {
                if c[k] + 1 >= n as i64 {
                    continue;
                }
                let mut nc = c;
                nc[k] += 1;
                let hn = nc.iter().fold(0, |acc, &x| acc * n + x as usize);
                let j = index[hn];
                let Some(other) = entries.get(j) else {
                    continue;
                };
                for sl in 0..2 {
                    if let (Some((_, a)), Some((_, b))) = (e.best[sl], other.best[sl])
                        && a != b
                    {
                        pairs.push((a.min(b), a.max(b), i, j));
                    }
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup_by_key(|p| (p.0, p.1));
        let mut added = 0;
        for (a, b, i, j) in pairs {
            let mut u = [0.0; N_VARS];
            for (k, v) in u.iter_mut().enumerate() {
                *v = 0.5 * (out[a].0[k] + out[b].0[k]);
            }
            let u = round_controls(&u);
            let states = dynamics::rollout(&u);
            if features::constraint_violation(&states) > FEASIBILITY_TOLERANCE
                || strategy::collides(&states, &track)
            {
                continue;
            }
            let f = features::raw_features(env.goal, &states, &track);
            if !in_range(&f) {
                continue;
            }
            let nf = norm.normalize(env.goal, &f);
            // The two hypotheses that proposed it first (cheap); it rarely
            // wins elsewhere when it wins for neither.
            let beats = |e: usize| {
                let r = dot(&hyps.thetas[entries[e].h], &nf);
                entries[e].best.iter().flatten().all(|&(br, _)| r > br)
            };
            if !(beats(i) || beats(j)) {
                continue;
            }
            columns.rewards_into(&nf, &mut rewards);
            let wins = entries
                .iter()
                .zip(&rewards)
                .any(|(e, &r)| e.best.iter().flatten().all(|&(br, _)| r > br));
            if !wins {
                continue;
            }
            let sl = slot_of(&states);
            let k = out.len();
            for (e, &r) in entries.iter_mut().zip(&rewards) {
                update(&mut e.best, r, k, sl);
            }
            out.push((u, f, sl));
            added += 1;
        }
        if added == 0 {
            break;
        }
    }
    // Exact polish: the candidates that are some hypothesis's best so far
    // were optimized with a smoothed turning term (or are blends). The
    // `exact_polish_candidates` of them that serve the most hypotheses are
    // continued through the ε of the exact continuation, each under the
    // first hypothesis it serves, and kept where that raises some
    // hypothesis's exact reward.
    if refine.exact_polish_iterations > 0 {
        // (hypotheses served, candidate, first entry served).
        let mut serves: Vec<(usize, usize, usize)> = Vec::new();
        for (j, e) in entries.iter().enumerate() {
            if let Some((_, k)) = e.top() {
                match serves.iter_mut().find(|s| s.1 == k) {
                    Some(s) => s.0 += 1,
                    None => serves.push((1, k, j)),
                }
            }
        }
        serves.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        serves.truncate(refine.exact_polish_candidates);
        let polish = SolverSettings {
            max_iterations: refine.exact_polish_iterations,
            tolerance: 1e-8,
            target: None,
        };
        for (_, k, j) in serves {
            let h = entries[j].h;
            let p = Problem {
                goal: env.goal,
                weights: norm.raw_weights(env.goal, &hyps.thetas[h]),
                other: Some(&track),
                keep_lane: in_lane_class && out[k].2 == 0,
                turn_smoothing: TURN_SMOOTHING,
            };
            let mut u = out[k].0;
            for eps in EXACT_CONTINUATION {
                u = round_controls(&optimize::solve(&p.with_smoothing(eps), &u, &polish).controls);
                solves += 1;
            }
            let states = dynamics::rollout(&u);
            if features::constraint_violation(&states) > FEASIBILITY_TOLERANCE
                || strategy::collides(&states, &track)
            {
                continue;
            }
            let f = features::raw_features(env.goal, &states, &track);
            if !in_range(&f) {
                continue;
            }
            let nf = norm.normalize(env.goal, &f);
            let sl = slot_of(&states);
            columns.rewards_into(&nf, &mut rewards);
            let kk = out.len();
            for (e, &r) in entries.iter_mut().zip(&rewards) {
                update(&mut e.best, r, kk, sl);
            }
            out.push((u, f, sl));
        }
    }
    // Drop the blends and polished candidates that lost to later ones
    // everywhere.
    let mut wanted = vec![false; out.len()];
    for e in &entries {
        if let Some((_, k)) = e.top() {
            wanted[k] = true;
        }
    }
    let out = out
        .into_iter()
        .enumerate()
        .filter(|(k, _)| *k < solved || wanted[*k])
        .map(|(_, (u, f, _))| (u.map(|v| v as f32), f))
        .collect();
    (out, solves, discarded, outside)
}

fn dot(a: &Features, b: &Features) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A list of hypotheses' θ held in columns, to take one candidate's reward
/// under all of them in a loop that vectorises. Each reward is summed in
/// the order of [`dot`] (so compares the same; only a zero's sign can
/// differ).
struct ThetaColumns([Vec<f64>; N_FEATURES]);

impl ThetaColumns {
    fn of<'a>(thetas: impl Iterator<Item = &'a Features> + Clone) -> Self {
        ThetaColumns(std::array::from_fn(|f| {
            thetas.clone().map(|t| t[f]).collect()
        }))
    }

    /// The reward of normalised features `nf` under each hypothesis, into `out`.
    fn rewards_into(&self, nf: &Features, out: &mut Vec<f64>) {
        let [t0, t1, t2, t3, t4] = &self.0;
        out.clear();
        out.extend(
            t0.iter()
                .zip(t1)
                .zip(t2)
                .zip(t3)
                .zip(t4)
                .map(|((((a, b), c), d), e)| {
                    a * nf[0] + b * nf[1] + c * nf[2] + d * nf[3] + e * nf[4]
                }),
        );
    }
}

/// How hard [`specific_candidates`] refines one environment.
#[derive(Debug, Clone, Copy)]
pub struct Refinement {
    pub max_hypotheses: usize,
    pub iterations: usize,
    pub patience: usize,
    pub min_gain: f64,
    pub blend_rounds: usize,
    pub exact_polish_iterations: usize,
    pub exact_polish_candidates: usize,
    /// Discard every candidate whose features fall outside the ranges of
    /// the normalisation it is solved under (the main run: its ranges are
    /// then final, and every candidate is optimized for the weights it is
    /// scored by).
    pub within_ranges: bool,
}

impl Refinement {
    pub fn of(settings: &PrecomputeSettings) -> Self {
        Refinement {
            max_hypotheses: settings.refine_per_environment,
            iterations: settings.refine_iterations,
            patience: settings.refine_patience,
            min_gain: settings.refine_min_gain,
            blend_rounds: settings.blend_rounds,
            exact_polish_iterations: settings.exact_polish_iterations,
            exact_polish_candidates: settings.exact_polish_candidates,
            within_ranges: true,
        }
    }

    /// No refinement at all.
    pub fn none() -> Self {
        Refinement {
            max_hypotheses: 0,
            blend_rounds: 0,
            exact_polish_iterations: 0,
            within_ranges: false,
            ..Refinement::of(&PrecomputeSettings::default())
        }
    }
}

/// Runs the whole precompute.
pub fn precompute(settings: &PrecomputeSettings) -> Domain {
    precompute_observed(settings, &super::progress::LogLines::default())
}

/// [`precompute`], reporting each stage's progress to `progress`.
pub fn precompute_observed(settings: &PrecomputeSettings, progress: &dyn Progress) -> Domain {
    let hyps = Hypotheses::grid(settings.theta_half_width);
    let solver = SolverSettings {
        max_iterations: settings.max_iterations,
        ..SolverSettings::default()
    };
    let env_ids: Vec<usize> = match &settings.environments {
        Some(ids) => {
            let mut ids = ids.clone();
            ids.sort_unstable();
            ids.dedup();
            ids
        }
        None => (0..N_ENVIRONMENTS).collect(),
    };
    let envs: Vec<Environment> = env_ids
        .iter()
        .map(|&id| Environment::from_id(id).expect("valid id"))
        .collect();
    let mut stats = PrecomputeStats {
        environments: envs.len(),
        hypotheses: hyps.len(),
        ..Default::default()
    };

    // 1. Goal-only library under a normalisation that is its own fixed point.
    let t0 = Instant::now();
    let mut norm = seed_normalization();
    let mut goal_only: Vec<GoalOnlyLibrary> = Vec::new();
    for goal in Goal::ALL {
        let (lib, n) = goal_only_library(goal, &hyps, &norm, None, &solver);
        stats.goal_only_solves += n;
        goal_only.push(lib);
    }
    let refit = |goal_only: &mut Vec<GoalOnlyLibrary>,
                 extra: &[(Goal, Features)],
                 norm: &mut Normalization,
                 stats: &mut PrecomputeStats| {
        for _ in 0..6 {
            let items = goal_only
                .iter()
                .zip(Goal::ALL)
                .flat_map(|(l, g)| l.own.iter().map(move |f| (g, f)))
                .chain(extra.iter().map(|(g, f)| (*g, f)));
            let next = Normalization::from_features(items);
            let change = max_relative_change(norm, &next);
            tracing::debug!("normalisation round: max relative change {change:.3e}");
            *norm = next;
            stats.normalization_rounds += 1;
            if change < 1e-6 {
                break;
            }
            for (g, goal) in Goal::ALL.iter().enumerate() {
                let (lib, n) = goal_only_library(*goal, &hyps, norm, Some(&goal_only[g]), &solver);
                stats.goal_only_solves += n;
                goal_only[g] = lib;
            }
        }
    };
    refit(&mut goal_only, &[], &mut norm, &mut stats);
    stats.seconds_goal_only = t0.elapsed().as_secs_f64();

    // 2. Specific candidates where some goal-only optimum interacts.
    let t1 = Instant::now();
    let trajectories: Vec<GoalOnlyTrajectories> =
        goal_only.iter().map(GoalOnlyTrajectories::of).collect();
    let interacting: Vec<bool> = envs
        .par_iter()
        .map(|e| trajectories[e.goal.index()].any_interacts(&e.other_track()))
        .collect();
    stats.interacting_environments = interacting.iter().filter(|&&b| b).count();
    let design = design_indices(&hyps, settings);
    // Physically identical environments (twins) share their candidates.
    let mut first_of_motion: HashMap<super::env::PhysicalKey, usize> = HashMap::new();
    let mut todo = Vec::new();
    for (i, e) in envs.iter().enumerate() {
        if interacting[i] {
            let key = e.physical_key();
            if let std::collections::hash_map::Entry::Vacant(v) = first_of_motion.entry(key) {
                v.insert(i);
                todo.push(i);
            }
        }
    }
    // A pilot on every 8th environment first: its candidates and the
    // goal-only library set the normalisation's ranges, which are final: the
    // main run discards any candidate outside them and the pilot's
    // candidates join their environments' libraries, so the main run
    // optimizes under exactly the final normalisation.
    let pilot: Vec<usize> = todo.iter().copied().step_by(8).collect();
    let run_specific = |ids: &[usize],
                        norm: &Normalization,
                        goal_only: &[GoalOnlyLibrary],
                        trajectories: &[GoalOnlyTrajectories],
                        refine: Refinement,
                        what: &'static str| {
        progress.begin(what, ids.len());
        let out: Vec<SpecificResult> = ids
            .par_iter()
            .map(|&i| {
                let g = envs[i].goal.index();
                let (c, solves, discarded, outside) = specific_candidates(
                    &envs[i],
                    &goal_only[g],
                    &trajectories[g],
                    &hyps,
                    norm,
                    &design,
                    refine,
                    &solver,
                );
                progress.advance();
                (i, c, solves, discarded, outside)
            })
            .collect();
        progress.end();
        out
    };
    // The pilot skips the refinement: the extremes that set the
    // normalisation come from the strategy seeds and the axis hypotheses.
    let pilot_out = run_specific(
        &pilot,
        &norm,
        &goal_only,
        &trajectories,
        Refinement::none(),
        "pilot candidates",
    );
    stats.pilot_solves = pilot_out.iter().map(|p| p.2).sum();
    let pilot_extra: Vec<(Goal, Features)> = pilot_out
        .iter()
        .flat_map(|(i, c, _, _, _)| c.iter().map(|(_, f)| (envs[*i].goal, *f)))
        .collect();
    refit(&mut goal_only, &pilot_extra, &mut norm, &mut stats);
    drop(pilot_extra);
    let trajectories: Vec<GoalOnlyTrajectories> =
        goal_only.iter().map(GoalOnlyTrajectories::of).collect();
    let computed = run_specific(
        &todo,
        &norm,
        &goal_only,
        &trajectories,
        Refinement::of(settings),
        "specific candidates",
    );
    let mut specific: HashMap<usize, (Vec<SpecificCandidate>, usize)> = HashMap::new();
    for (i, c, solves, discarded, outside) in computed {
        stats.specific_solves += solves;
        stats.discarded_infeasible += discarded;
        stats.discarded_outside_ranges += outside;
        specific.insert(i, (c, solves));
    }
    // The pilot's candidates stay in their environments' libraries: they
    // set (with the goal-only library) the normalisation's ranges, which
    // every later candidate keeps to, so the final normalisation over every
    // candidate is the one the main run optimized under.
    for (i, c, _, _, _) in pilot_out {
        specific
            .get_mut(&i)
            .expect("a pilot environment is computed")
            .0
            .extend(c);
    }
    stats.seconds_specific = t1.elapsed().as_secs_f64();

    // 3. Final normalisation over every candidate (the pilot's ranges, so
    // nothing moves and the goal-only library is not re-solved).
    let t2 = Instant::now();
    let envs_ref = &envs;
    let extra: Vec<(Goal, Features)> = specific
        .iter()
        .flat_map(|(&i, (c, _))| c.iter().map(move |(_, f)| (envs_ref[i].goal, *f)))
        .collect();
    stats.specific_candidates = specific.values().map(|(c, _)| c.len()).sum();
    let t_refit = Instant::now();
    refit(&mut goal_only, &extra, &mut norm, &mut stats);
    stats.seconds_goal_only += t_refit.elapsed().as_secs_f64();
    let trajectories: Vec<GoalOnlyTrajectories> =
        goal_only.iter().map(GoalOnlyTrajectories::of).collect();
    let coarse: Vec<usize> = {
        let ex = &settings.coarse_exponents;
        let mut v = Vec::new();
        for &a in ex {
            for &b in ex {
                for &c in ex {
                    for &d in ex {
                        if let Some(i) = exponent_index(&hyps, [a, b, c, d]) {
                            v.push(i);
                        }
                    }
                }
            }
        }
        v
    };
    let star = hyps.star;
    let libraries: Vec<EnvLibrary> = envs
        .par_iter()
        .map(|env| {
            let key = env.physical_key();
            let spec = first_of_motion.get(&key).and_then(|j| specific.get(j));
            select_optima(
                env,
                &hyps,
                &norm,
                &goal_only[env.goal.index()],
                &trajectories[env.goal.index()],
                spec.map(|(c, _)| c.as_slice()).unwrap_or(&[]),
                &coarse,
                star,
                spec.map(|(_, s)| *s as u32).unwrap_or(0),
            )
        })
        .collect();
    stats.seconds_selection = t2.elapsed().as_secs_f64();

    let goal_only: [GoalOnlyLibrary; 2] = goal_only.try_into().expect("two goals");
    Domain {
        hypotheses: hyps,
        normalization: norm,
        goal_only,
        env_ids,
        libraries,
        stats,
    }
}
