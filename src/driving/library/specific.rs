//! Step 2 of the precompute: the specific candidates of one interacting
//! environment (one where some goal-only optimum enters the other car's
//! field). [`specific_candidates`] runs a [`SpecificSearch`] through its
//! stages, in order:
//!
//! 1. *Seed the locals*: θ*'s local optima from every strategy seed, each
//!    continued towards the exact turning term.
//! 2. *Continue to the design hypotheses*: each local warm-started under
//!    every hypothesis of the design set.
//! 3. *Refine*: the hypotheses whose goal-only optimum interacts, solved
//!    one by one in farthest-point order until the solves stop paying.
//! 4. *Blend*: midpoints of neighbouring hypotheses' candidates.
//! 5. *Polish*: the candidates serving the most hypotheses continued
//!    through the ε of the exact continuation.
//! 6. *Collect*: the solved candidates and the blends and polished ones
//!    still preferred somewhere.

use crate::driving::dynamics::{self, Controls, States, round_controls};
use crate::driving::env::{Environment, OtherTrack};
use crate::driving::features::{self, Centres, Features, Normalization};
use crate::driving::hypotheses::Hypotheses;
use crate::driving::objective::Problem;
use crate::driving::optimize::{self, SolverSettings};
use crate::driving::params::{
    EXACT_CONTINUATION, FEASIBILITY_TOLERANCE, N_VARS, STEPS, TURN_SMOOTHING, WARM_TURN_SMOOTHING,
};
use crate::driving::strategy::{self, EnvClass};

use super::goal_only::GoalOnlyView;
use super::{PrecomputeSettings, exponent_index};

mod refine;

use refine::{Grid, Served};

/// A candidate optimized in one environment: its controls (at f32
/// precision, which is how they were rounded and are stored) and raw features.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecificCandidate {
    pub controls: [f32; N_VARS],
    pub raw: Features,
}

/// What [`specific_candidates`] finds in one interacting environment.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecificCandidates {
    /// Every feasible local optimum kept, with its raw features.
    pub candidates: Vec<SpecificCandidate>,
    /// Optimizer solves spent.
    pub solves: usize,
    /// Solutions discarded as infeasible or through the other car.
    pub discarded: usize,
    /// Solutions discarded for features outside the normalisation's ranges
    /// ([`Refinement::within_ranges`]).
    pub outside_ranges: usize,
}

/// What every environment's search shares.
#[derive(Clone, Copy)]
pub struct SpecificContext<'a> {
    pub hyps: &'a Hypotheses,
    /// The normalisation the candidates are solved and scored under.
    pub norm: &'a Normalization,
    /// Indices in Θ of the design hypotheses ([`design_indices`]).
    pub design: &'a [usize],
    pub refine: Refinement,
    /// The solver settings of θ*'s seed solves.
    pub solver: &'a SolverSettings,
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
            max_hypotheses: settings.tuning.refine,
            iterations: settings.tuning.refine_iterations,
            patience: settings.tuning.refine_patience,
            min_gain: settings.tuning.refine_min_gain,
            blend_rounds: settings.tuning.blend_rounds,
            exact_polish_iterations: settings.tuning.exact_polish_iterations,
            exact_polish_candidates: settings.tuning.exact_polish_candidates,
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

/// Indices in Θ of the settings' design hypotheses.
pub fn design_indices(hyps: &Hypotheses, settings: &PrecomputeSettings) -> Vec<usize> {
    settings
        .design
        .iter()
        .filter_map(|&e| exponent_index(hyps, e))
        .collect()
}

/// The specific candidates of one interacting environment (see the module
/// documentation for the stages).
pub fn specific_candidates(
    env: &Environment,
    goal_only: GoalOnlyView<'_>,
    ctx: &SpecificContext<'_>,
) -> SpecificCandidates {
    let track = env.other_track();
    let mut search = SpecificSearch::new(env, &track, goal_only, ctx);
    let locals = search.seed_locals();
    search.continue_to_design(&locals);
    let mut served = search.served();
    search.refine(&mut served);
    search.blend(&mut served);
    search.polish(&mut served);
    search.collect(&served)
}

/// A candidate during the search: full-precision controls, raw features,
/// and its strategy slot: 0 for the class's first strategy, 1 for the other
/// (a homotopy class the optimizer will not leave).
struct Kept {
    controls: Controls,
    raw: Features,
    slot: usize,
}

/// Why a trajectory is no candidate.
enum Rejected {
    /// Off the road, past a bound, or through the other car.
    Infeasible,
    /// Features outside the normalisation's ranges.
    OutsideRanges,
}

/// One interacting environment's search: what it reads, and the candidates
/// and counts its stages add to.
struct SpecificSearch<'a> {
    env: &'a Environment,
    track: &'a OtherTrack,
    goal_only: GoalOnlyView<'a>,
    hyps: &'a Hypotheses,
    norm: &'a Normalization,
    design: &'a [usize],
    refine: Refinement,
    solver: &'a SolverSettings,
    grid: Grid,
    class: EnvClass,
    /// The other car is in our lane: the in-lane strategy (follow, speed
    /// up) is also solved with the car held in its lane.
    in_lane_class: bool,
    /// Every candidate kept, in order.
    out: Vec<Kept>,
    /// The hypothesis each solved candidate was optimized for.
    origin: Vec<usize>,
    /// How many of `out` were solved (the rest are blends and polished
    /// ones, kept at the end only where some hypothesis prefers them).
    solved: usize,
    solves: usize,
    discarded: usize,
    outside: usize,
}

impl<'a> SpecificSearch<'a> {
    fn new(
        env: &'a Environment,
        track: &'a OtherTrack,
        goal_only: GoalOnlyView<'a>,
        ctx: &SpecificContext<'a>,
    ) -> Self {
        let hyps = ctx.hyps;
        let class = strategy::classify_environment(
            env.goal,
            &goal_only.trajectories.states[hyps.star],
            track,
        );
        SpecificSearch {
            env,
            track,
            goal_only,
            hyps,
            norm: ctx.norm,
            design: ctx.design,
            refine: ctx.refine,
            solver: ctx.solver,
            grid: Grid::of(hyps),
            class,
            in_lane_class: matches!(class, EnvClass::Braking | EnvClass::Tailgating),
            out: Vec::new(),
            origin: Vec::new(),
            solved: 0,
            solves: 0,
            discarded: 0,
            outside: 0,
        }
    }

    /// The problem of hypothesis `h` in this environment, out of lane
    /// allowed, at turning smoothing `eps`.
    fn problem(&self, h: usize, eps: f64) -> Problem<'a> {
        Problem {
            goal: self.env.goal,
            weights: self.norm.raw_weights(self.env.goal, &self.hyps.thetas[h]),
            other: Some(self.track),
            keep_lane: false,
            turn_smoothing: eps,
        }
    }

    /// A trajectory's strategy slot, from its body centres. A merge's slot
    /// is where it ends against the other car, finished or not (an
    /// abandoned merge is a failed attempt at the one or the other).
    fn slot_of_centres(&self, centres: &Centres) -> usize {
        if self.class == EnvClass::Merging {
            return usize::from(centres[STEPS].1 <= self.track.y[STEPS]);
        }
        usize::from(
            strategy::strategy_of_centres(self.class, self.env.goal, centres, self.track)
                != self.class.strategies()[0],
        )
    }

    fn slot_of(&self, states: &States) -> usize {
        self.slot_of_centres(&features::body_centres(states))
    }

    /// A trajectory's raw features if it is a candidate. A trajectory
    /// through the other car is none, whatever its reward: the Gaussian
    /// under weight −64 does not rule it out alone.
    fn features_of(&self, states: &States, centres: &Centres) -> Result<Features, Rejected> {
        if features::constraint_violation_of_centres(states, centres) > FEASIBILITY_TOLERANCE
            || strategy::collides_with_centres(states, centres, self.track)
        {
            return Err(Rejected::Infeasible);
        }
        let f = features::raw_features_of_centres(self.env.goal, states, centres, self.track);
        if self.refine.within_ranges && !self.norm.contains(self.env.goal, &f) {
            return Err(Rejected::OutsideRanges);
        }
        Ok(f)
    }

    /// Keeps solution `u`, optimized for hypothesis `h`, if it is a
    /// candidate (counting it as discarded if not).
    fn keep(&mut self, u: Controls, h: usize) -> bool {
        let (states, centres) = features::rollout_with_centres(&u);
        match self.features_of(&states, &centres) {
            Ok(f) => {
                let slot = self.slot_of_centres(&centres);
                self.out.push(Kept {
                    controls: u,
                    raw: f,
                    slot,
                });
                self.origin.push(h);
                true
            }
            Err(Rejected::Infeasible) => {
                self.discarded += 1;
                false
            }
            Err(Rejected::OutsideRanges) => {
                self.outside += 1;
                false
            }
        }
    }

    /// Stage 1: θ*'s distinct local optima, best first, from the goal-only
    /// optimum of θ* and one seed per manoeuvre, each continued towards the
    /// exact turning term; the feasible ones are kept. The later solves
    /// start from them or from candidates solved from them, and move far
    /// (to other hypotheses' optima): they run at WARM_TURN_SMOOTHING, and
    /// the best candidates are polished at the end.
    fn seed_locals(&mut self) -> Vec<Controls> {
        let star = self.hyps.star;
        let goal_only_star = &self.goal_only.library.controls[star];
        let p_star = self.problem(star, TURN_SMOOTHING);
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
        let mut found: Vec<(f64, Controls)> = seeds
            .iter()
            .map(|s| {
                self.solves += 1 + EXACT_CONTINUATION.len();
                let (u, c) = optimize::solve_exact(&p_star, s, self.solver);
                (c, u)
            })
            .collect();
        // θ* may prefer to leave its lane, and the unconstrained optimizer
        // then never returns to the in-lane strategy.
        if self.in_lane_class {
            let p_lane = Problem {
                keep_lane: true,
                ..p_star.clone()
            };
            for s in [
                *goal_only_star,
                optimize::seed(optimize::Lateral::Keep, -15.0, 0),
                optimize::seed(optimize::Lateral::Keep, 8.0, 0),
            ] {
                self.solves += 1 + EXACT_CONTINUATION.len();
                let (u, _) = optimize::solve_exact(&p_lane, &s, self.solver);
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
        for &u in &locals {
            self.keep(u, star);
        }
        locals
    }

    /// Stage 2: every local warm-started under each design hypothesis,
    /// best-first under it. The first of each strategy slot is solved in
    /// full; a later one is abandoned once it cannot beat the best solve of
    /// its slot so far.
    fn continue_to_design(&mut self, locals: &[Controls]) {
        let warm = SolverSettings {
            max_iterations: 20,
            tolerance: 1e-8,
            target: None,
        };
        let local_slots: Vec<usize> = locals
            .iter()
            .map(|l| self.slot_of(&dynamics::rollout(l)))
            .collect();
        for &h in self.design {
            if h == self.hyps.star {
                continue;
            }
            let p = self.problem(h, WARM_TURN_SMOOTHING);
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
                self.solves += 1;
                if sol.abandoned {
                    continue;
                }
                if self.keep(round_controls(&sol.controls), h) {
                    let its = self.out[self.out.len() - 1].slot;
                    if best_of_slot[its].is_none_or(|c| sol.cost < c) {
                        best_of_slot[its] = Some(sol.cost);
                    }
                }
            }
        }
    }

    /// Stage 6: the solved candidates, and the blends and polished ones
    /// still some hypothesis's best (the others lost to later ones
    /// everywhere), at f32 precision.
    fn collect(self, served: &Served) -> SpecificCandidates {
        let mut wanted = vec![false; self.out.len()];
        for k in served.bests() {
            wanted[k] = true;
        }
        let solved = self.solved;
        let candidates = self
            .out
            .into_iter()
            .enumerate()
            .filter(|(k, _)| *k < solved || wanted[*k])
            .map(|(_, c)| SpecificCandidate {
                controls: c.controls.map(|v| v as f32),
                raw: c.raw,
            })
            .collect();
        SpecificCandidates {
            candidates,
            solves: self.solves,
            discarded: self.discarded,
            outside_ranges: self.outside,
        }
    }
}
