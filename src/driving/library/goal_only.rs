//! The goal-only library: every hypothesis's optimum with no other car,
//! by continuation over Θ, and the fixed point of the normalisation; its
//! rollouts, whose envelope tells which environments interact.

use rayon::prelude::*;

use crate::driving::dynamics::{self, Controls, States, round_controls};
use crate::driving::env::{Goal, OtherTrack};
use crate::driving::features::{self, Centres, Features, Normalization};
use crate::driving::hypotheses::Hypotheses;
use crate::driving::objective::Problem;
use crate::driving::optimize::{self, SolverSettings};
use crate::driving::params::{
    DISTANCE_CUTOFF, EXACT_CONTINUATION, FINEST_TURN_SMOOTHING, N_FEATURES, SIGMA_ACROSS,
    SIGMA_ALONG, STEPS, TURN_SMOOTHING,
};
use crate::driving::strategy;

use super::GoalOnlyLibrary;
use super::columns::Columns;

/// Per step, the bounding box of the body centres of a set of trajectories.
pub struct Envelope {
    lo: Vec<(f64, f64)>,
    hi: Vec<(f64, f64)>,
}

impl Envelope {
    pub fn of(centres: &[Centres]) -> Self {
        let n = STEPS + 1;
        let mut lo = vec![(f64::INFINITY, f64::INFINITY); n];
        let mut hi = vec![(f64::NEG_INFINITY, f64::NEG_INFINITY); n];
        for c in centres {
            for t in 0..n {
                let (x, y) = c[t];
                lo[t] = (lo[t].0.min(x), lo[t].1.min(y));
                hi[t] = (hi[t].0.max(x), hi[t].1.max(y));
            }
        }
        Envelope { lo, hi }
    }

    /// True when the other car is, at every step, farther from the box
    /// than the Gaussian's support along one axis.
    pub fn clear_of(&self, other: &OtherTrack) -> bool {
        let reach_x = SIGMA_ACROSS * (2.0 * DISTANCE_CUTOFF).sqrt();
        let reach_y = SIGMA_ALONG * (2.0 * DISTANCE_CUTOFF).sqrt();
        (1..self.lo.len()).all(|t| {
            let (x, y) = (other.x[t], other.y[t]);
            x < self.lo[t].0 - reach_x
                || x > self.hi[t].0 + reach_x
                || y < self.lo[t].1 - reach_y
                || y > self.hi[t].1 + reach_y
        })
    }
}

/// A goal's goal-only optima rolled out once: their states, body centres
/// and the envelope of those, shared by every environment of the goal.
pub struct GoalOnlyTrajectories {
    pub states: Vec<States>,
    pub centres: Vec<Centres>,
    pub envelope: Envelope,
}

impl GoalOnlyTrajectories {
    pub fn of(library: &GoalOnlyLibrary) -> Self {
        let states: Vec<States> = library.controls.iter().map(dynamics::rollout).collect();
        let centres: Vec<Centres> = states.iter().map(features::body_centres).collect();
        let envelope = Envelope::of(&centres);
        GoalOnlyTrajectories {
            states,
            centres,
            envelope,
        }
    }

    /// Whether some goal-only optimum enters the other car's field
    /// (the environment is then "interacting").
    pub fn any_interacts(&self, track: &OtherTrack) -> bool {
        !self.envelope.clear_of(track)
            && self
                .centres
                .iter()
                .any(|c| strategy::first_interaction_of(c, track).is_some())
    }
}

/// One goal's goal-only library with its rollouts: what every environment
/// of the goal reads of it.
#[derive(Clone, Copy)]
pub struct GoalOnlyView<'a> {
    pub library: &'a GoalOnlyLibrary,
    pub trajectories: &'a GoalOnlyTrajectories,
}

/// Normalisation from the seed rollouts, used only to start the fixed point.
pub(super) fn seed_normalization() -> Normalization {
    let mut items = Vec::new();
    for s in optimize::standard_seeds() {
        let states = dynamics::rollout(&s);
        for goal in Goal::ALL {
            items.push((goal, features::own_features(goal, &states)));
        }
    }
    Normalization::from_features(items.iter().map(|(g, f)| (*g, f)))
}

/// The goal-only optimum of every hypothesis. From scratch: θ* from every
/// seed of the goal, then continuation over the Θ grid in layers of
/// increasing exponent distance from θ*, each hypothesis warm-started from
/// the best solution of its neighbours in the previous layer. With
/// `previous` (a normalisation refit): each warm-started from its own
/// previous solution.
pub fn goal_only_library(
    goal: Goal,
    hyps: &Hypotheses,
    norm: &Normalization,
    previous: Option<&GoalOnlyLibrary>,
    settings: &SolverSettings,
) -> (GoalOnlyLibrary, usize) {
    let problems = GoalOnlyProblems { goal, hyps, norm };
    let warm = SolverSettings {
        max_iterations: 30,
        ..*settings
    };
    if let Some(prev) = previous {
        // The previous solutions are already continued towards the exact
        // term: one warm solve at the finest ε each.
        let controls: Vec<Controls> = (0..hyps.len())
            .into_par_iter()
            .map(|h| solve_fine(&problems.of(h), &prev.controls[h], &warm))
            .collect();
        let (lib, more) = polish_goal_only(goal, hyps, norm, library_of(goal, controls), settings);
        return (lib, hyps.len() + more);
    }
    let (smoothed, mut solves) = continue_over_grid(&problems, settings, &warm);
    let controls = continue_to_exact(&problems, smoothed, &warm);
    solves += EXACT_CONTINUATION.len() * hyps.len();
    let (lib, more) = polish_goal_only(goal, hyps, norm, library_of(goal, controls), settings);
    (lib, solves + more)
}

/// The goal-only problems of one goal under one normalisation.
struct GoalOnlyProblems<'a> {
    goal: Goal,
    hyps: &'a Hypotheses,
    norm: &'a Normalization,
}

impl GoalOnlyProblems<'_> {
    /// Hypothesis `h`'s goal-only problem, smoothed.
    fn of(&self, h: usize) -> Problem<'static> {
        Problem {
            goal: self.goal,
            weights: self.norm.raw_weights(self.goal, &self.hyps.thetas[h]),
            other: None,
            keep_lane: false,
            turn_smoothing: TURN_SMOOTHING,
        }
    }
}

/// The goal-only library of these controls (one per hypothesis), with
/// each one's own features.
fn library_of(goal: Goal, controls: Vec<Controls>) -> GoalOnlyLibrary {
    let own = controls
        .iter()
        .map(|u| features::own_features(goal, &dynamics::rollout(u)))
        .collect();
    GoalOnlyLibrary { controls, own }
}

/// The seeds of θ*'s goal-only solve.
fn goal_only_seeds(goal: Goal) -> Vec<Controls> {
    match goal {
        Goal::MergeRight => {
            let mut v = vec![optimize::seed(optimize::Lateral::Keep, 0.0, 0)];
            for a in [-6.0, 0.0, 8.0] {
                for start in [0, 1] {
                    v.push(optimize::seed(optimize::Lateral::Right, a, start));
                }
            }
            v
        }
        Goal::Forward => [-6.0, 0.0, 8.0]
            .iter()
            .map(|&a| optimize::seed(optimize::Lateral::Keep, a, 0))
            .collect(),
    }
}

/// The Θ grid's coordinates: hypothesis h's exponent indices and its
/// layer, its exponent distance from θ*.
struct Grid {
    /// Exponents per weight.
    n: usize,
    /// θ*'s coordinates.
    centre: [usize; 4],
}

impl Grid {
    /// Θ's grid, layered around θ*.
    fn of(hyps: &Hypotheses) -> Self {
        let mut grid = Grid {
            n: hyps.exponents.len(),
            centre: [0; 4],
        };
        grid.centre = grid.coords(hyps.star);
        grid
    }

    fn coords(&self, h: usize) -> [usize; 4] {
        let n = self.n;
        [h / (n * n * n), (h / (n * n)) % n, (h / n) % n, h % n]
    }

    fn layer_of(&self, h: usize) -> usize {
        let c = self.coords(h);
        (0..4).map(|k| c[k].abs_diff(self.centre[k])).sum()
    }

    /// The solutions of h's neighbours in the previous layer (`layer` − 1),
    /// as starts for h.
    fn neighbour_starts(
        &self,
        h: usize,
        layer: usize,
        controls: &[Option<Controls>],
    ) -> Vec<Controls> {
        let n = self.n;
        let c = self.coords(h);
        let mut starts = Vec::new();
        for k in 0..4 {
            for step in [-1i64, 1] {
                let v = c[k] as i64 + step;
                if v < 0 || v >= n as i64 {
                    continue;
                }
                let mut d = c;
                d[k] = v as usize;
                let j = ((d[0] * n + d[1]) * n + d[2]) * n + d[3];
                if self.layer_of(j) + 1 == layer
                    && let Some(u) = controls[j]
                {
                    starts.push(u);
                }
            }
        }
        starts
    }
}

/// θ* from every seed of the goal, then the continuation over the Θ grid
/// layer by layer (smoothed), with the number of solves.
fn continue_over_grid(
    problems: &GoalOnlyProblems<'_>,
    settings: &SolverSettings,
    warm: &SolverSettings,
) -> (Vec<Controls>, usize) {
    let hyps = problems.hyps;
    let seeds = goal_only_seeds(problems.goal);
    let grid = Grid::of(hyps);
    let mut controls: Vec<Option<Controls>> = vec![None; hyps.len()];
    let mut solves = seeds.len();
    controls[hyps.star] = Some(solve_from(&problems.of(hyps.star), &seeds, settings).0);
    let max_layer = (0..hyps.len()).map(|h| grid.layer_of(h)).max().unwrap_or(0);
    for layer in 1..=max_layer {
        let members: Vec<usize> = (0..hyps.len())
            .filter(|&h| grid.layer_of(h) == layer)
            .collect();
        let solved: Vec<(usize, Controls, usize)> = members
            .par_iter()
            .map(|&h| {
                let starts = grid.neighbour_starts(h, layer, &controls);
                let (u, k) = solve_from(&problems.of(h), &starts, warm);
                (h, u, k)
            })
            .collect();
        for (h, u, k) in solved {
            controls[h] = Some(u);
            solves += k;
        }
    }
    let controls = controls
        .into_iter()
        .map(|c| c.expect("every layer solved"))
        .collect();
    (controls, solves)
}

/// Each smoothed optimum continued towards the exact turning term: the
/// best under the exact cost of it and of its continuation's steps.
fn continue_to_exact(
    problems: &GoalOnlyProblems<'_>,
    smoothed: Vec<Controls>,
    warm: &SolverSettings,
) -> Vec<Controls> {
    smoothed
        .into_par_iter()
        .enumerate()
        .map(|(h, mut u)| {
            let p = problems.of(h);
            let mut best = (p.exact_cost(&u), u);
            for eps in EXACT_CONTINUATION {
                u = round_controls(&optimize::solve(&p.with_smoothing(eps), &u, warm).controls);
                let c = p.exact_cost(&u);
                if c < best.0 {
                    best = (c, u);
                }
            }
            best.1
        })
        .collect()
}

/// Consistency sweeps: a hypothesis whose own goal-only solution is beaten,
/// under its own weights, by another hypothesis's solution cannot be at its
/// optimum; it is re-solved from the better one. Repeats until no
/// hypothesis improves (at most 5 sweeps).
pub(super) fn polish_goal_only(
    goal: Goal,
    hyps: &Hypotheses,
    norm: &Normalization,
    mut lib: GoalOnlyLibrary,
    settings: &SolverSettings,
) -> (GoalOnlyLibrary, usize) {
    let warm = SolverSettings {
        max_iterations: 40,
        ..*settings
    };
    let mut solves = 0;
    for _ in 0..5 {
        // Each optimum normalised once per sweep, not once per hypothesis,
        // and held in columns, so that one hypothesis's rewards of all of
        // them are a loop that vectorises: `Normalization::reward`'s to
        // the bit (the same products summed in the same order; an f64
        // sum starts from −0, which adds nothing).
        let normed: Vec<Features> = lib.own.iter().map(|f| norm.normalize(goal, f)).collect();
        let columns = Columns::of(normed.iter());
        let fixes: Vec<(usize, Controls, Features)> = (0..hyps.len())
            .into_par_iter()
            .map_init(Vec::new, |rewards, h| {
                let theta = &hyps.thetas[h];
                columns.rewards_into(theta, rewards);
                let own = rewards[h];
                let (best, r) = rewards
                    .iter()
                    .copied()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .expect("non-empty");
                if r <= own + 1e-9 * own.abs().max(1e-6) {
                    return None;
                }
                let p = Problem {
                    goal,
                    weights: norm.raw_weights(goal, theta),
                    other: None,
                    keep_lane: false,
                    turn_smoothing: TURN_SMOOTHING,
                };
                let u = solve_fine(&p, &lib.controls[best], &warm);
                let f = features::own_features(goal, &dynamics::rollout(&u));
                // Keep the better of the re-solve and the borrowed solution.
                if norm.reward(goal, theta, &f) >= r {
                    Some((h, u, f))
                } else {
                    Some((h, lib.controls[best], lib.own[best]))
                }
            })
            .flatten()
            .collect();
        solves += fixes.len();
        tracing::debug!(
            "goal-only consistency sweep ({goal:?}): {} re-solved",
            fixes.len()
        );
        if fixes.is_empty() {
            break;
        }
        for (h, u, f) in fixes {
            lib.controls[h] = u;
            lib.own[h] = f;
        }
    }
    (lib, solves)
}

pub(super) fn max_relative_change(a: &Normalization, b: &Normalization) -> f64 {
    let mut worst: f64 = 0.0;
    for g in 0..2 {
        for k in 1..N_FEATURES {
            let scale = (a.max[g][k] - a.min[g][k]).abs().max(1e-12);
            worst = worst
                .max((a.min[g][k] - b.min[g][k]).abs() / scale)
                .max((a.max[g][k] - b.max[g][k]).abs() / scale);
        }
    }
    worst
}

/// The best (least costly) of the solves from each start, and the number
/// of solves.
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
