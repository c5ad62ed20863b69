//! The trajectory optimizer's entry point (its seeds are in `seeds.rs`,
//! re-exported here). The solver is
//! control-limited iLQR (`ilqr.rs`): the control bounds hold exactly; the
//! state constraints (road, steering angle, speed) are exterior penalties in
//! the cost and checked afterwards. Seeds cover every strategy (keep the
//! lane, change left or right; brake, hold or speed up).

use super::dynamics::{Controls, round_controls};
use super::objective::Problem;
use super::params::EXACT_CONTINUATION;

pub use super::ilqr::{IlqrSettings as SolverSettings, IlqrSolution as Solution};
pub use super::seeds::{Lateral, SEED_ACCELS, seed, standard_seeds};

/// Minimises the problem's cost from the given initial controls, by
/// control-limited iLQR (see [`super::ilqr`]).
pub fn solve(p: &Problem, start: &Controls, settings: &SolverSettings) -> Solution {
    super::ilqr::solve(p, start, settings)
}

/// A smoothed solve continued towards the exact turning term: solved with
/// the problem's ε, then warm-started through each ε of
/// [`EXACT_CONTINUATION`]. Every stage's controls are rounded as stored
/// (f32); the one with the lowest exact cost is returned with that cost.
/// The smoothed optimum lingers a little off the start heading, where the
/// smoothed term is nearly free and the exact one is not.
pub fn solve_exact(p: &Problem, start: &Controls, settings: &SolverSettings) -> (Controls, f64) {
    let mut u = round_controls(&solve(p, start, settings).controls);
    let mut best = (u, p.exact_cost(&u));
    for eps in EXACT_CONTINUATION {
        u = round_controls(&solve(&p.with_smoothing(eps), &u, settings).controls);
        let c = p.exact_cost(&u);
        if c < best.1 {
            best = (u, c);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::dynamics::rollout;
    use crate::driving::env::Goal;
    use crate::driving::params::{LANE_WIDTH, STEPS, TURN_SMOOTHING};

    /// A goal-only merge under weights of the size the normalisation gives.
    fn goal_only_merge() -> Problem<'static> {
        Problem {
            goal: Goal::MergeRight,
            weights: [-64.0, -0.1 / 100.0, -1.0 / 5e4, -0.1 / 10.0, -0.5 / 5000.0],
            other: None,
            keep_lane: false,
            turn_smoothing: TURN_SMOOTHING,
        }
    }

    #[test]
    fn right_seed_changes_one_lane_to_the_right() {
        let s = rollout(&seed(Lateral::Right, 0.0, 0));
        let x = s[STEPS][0];
        assert!((x - LANE_WIDTH).abs() < 4.0, "x = {x}");
        let s = rollout(&seed(Lateral::Left, 0.0, 0));
        assert!((s[STEPS][0] + LANE_WIDTH).abs() < 4.0);
    }

    #[test]
    fn solver_lowers_the_cost_of_a_merge() {
        let p = goal_only_merge();
        let start = seed(Lateral::Keep, 0.0, 0);
        let before = p.cost(&start);
        let sol = solve(&p, &start, &SolverSettings::default());
        assert!(sol.cost < 0.5 * before, "{} vs {before}", sol.cost);
        let s = rollout(&sol.controls);
        assert!(s[STEPS][0] > 0.8 * LANE_WIDTH, "x_T = {}", s[STEPS][0]);
    }

    /// θ*'s goal-only merge under weights of the size the normalisation
    /// gives: the smoothed optimum leaves the heading a little off the start
    /// heading, which the exact |Δh| charges; the continuation removes it.
    #[test]
    fn continuing_towards_the_exact_turning_term_lowers_the_exact_cost() {
        let p = goal_only_merge();
        let start = seed(Lateral::Right, 0.0, 0);
        let settings = SolverSettings::default();
        let smoothed = round_controls(&solve(&p, &start, &settings).controls);
        let (u, c) = solve_exact(&p, &start, &settings);
        assert_eq!(c, p.exact_cost(&u));
        assert!(
            c < p.exact_cost(&smoothed) - 1e-3 * c.abs(),
            "exact cost {c} against the smoothed optimum's {}",
            p.exact_cost(&smoothed)
        );
        // The smoothed and exact costs differ by at most ε per step.
        let gap = (p.cost(&smoothed) - p.exact_cost(&smoothed)).abs();
        assert!(gap <= STEPS as f64 * TURN_SMOOTHING * 0.1 / 10.0, "{gap}");
    }
}
