//! The trajectory optimizer's entry point and its seeds. The solver is
//! control-limited iLQR (`ilqr.rs`): the control bounds hold exactly; the
//! state constraints (road, steering angle, speed) are exterior penalties in
//! the cost and checked afterwards. Seeds cover every strategy (keep the
//! lane, change left or right; brake, hold or speed up).

use super::dynamics::{Controls, round_controls};
use super::objective::Problem;
use super::params::{EXACT_CONTINUATION, N_VARS};

pub use super::ilqr::{IlqrSettings as SolverSettings, IlqrSolution as Solution};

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

/// Lateral manoeuvre of a seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lateral {
    Keep,
    Left,
    Right,
}

/// Longitudinal manoeuvre of a seed (constant acceleration).
pub const SEED_ACCELS: [f64; 4] = [-15.0, -6.0, 0.0, 8.0];

/// Open-loop controls that change one lane (about 12 units) in ~2 s,
/// starting after `start` half-seconds, with a constant acceleration.
pub fn seed(lateral: Lateral, accel: f64, start: usize) -> Controls {
    let sign = match lateral {
        Lateral::Keep => 0.0,
        Lateral::Left => 1.0,
        Lateral::Right => -1.0,
    };
    // Steering-rate pulses +r, −r, −r, +r over four half-seconds give a
    // heading bump and return the steering angle to zero.
    let r = 0.16;
    let half = 0.5 / super::params::DT;
    let mut u = [0.0; N_VARS];
    for t in 0..super::params::STEPS {
        let phase = (t as f64 / half).floor() as i64 - start as i64;
        let w = match phase {
            0 | 3 => r,
            1 | 2 => -r,
            _ => 0.0,
        };
        let k = super::dynamics::segment_of(t);
        u[2 * k] = sign * w;
        u[2 * k + 1] = accel;
    }
    u
}

/// The standard seed set: every lateral manoeuvre × every acceleration,
/// lane changes starting at once and after one second.
pub fn standard_seeds() -> Vec<Controls> {
    let mut seeds = Vec::new();
    for lat in [Lateral::Keep, Lateral::Left, Lateral::Right] {
        for &a in &SEED_ACCELS {
            seeds.push(seed(lat, a, 0));
            if lat != Lateral::Keep {
                seeds.push(seed(lat, a, 2));
            }
        }
    }
    seeds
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
