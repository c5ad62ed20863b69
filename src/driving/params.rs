//! Every constant of the driving domain, in one place, each with its reason
//! (the long form is `docs/model.md`). Nothing here is computed.

use serde::Serialize;

/// Lane width `w` (DESIGN §3). Lanes are centred at x = −w, 0, +w.
pub const LANE_WIDTH: f64 = 12.0;
/// Number of lanes; the road spans x ∈ [−1.5w, 1.5w].
pub const ROAD_HALF_WIDTH: f64 = 1.5 * LANE_WIDTH;
/// Integration step (s). 0.1 s keeps the relative motion of the two cars per
/// step (≤ 6 units) below the along-track width of the distance Gaussian, so
/// a pass cannot tunnel between samples.
pub const DT: f64 = 0.1;
/// Number of integration steps: a 5 s horizon.
pub const STEPS: usize = 50;
/// Controls are piecewise constant over segments of this many steps: one
/// step (0.1 s), so 50 × 2 = 100 decision variables.
pub const STEPS_PER_SEGMENT: usize = 1;
pub const SEGMENTS: usize = STEPS / STEPS_PER_SEGMENT;
pub const N_VARS: usize = 2 * SEGMENTS;
/// Wheelbase L (units): a car of length 14 has a wheelbase of about 8.
pub const WHEELBASE: f64 = 8.0;
/// Body size of both cars, for footprints and drawing.
pub const CAR_LENGTH: f64 = 14.0;
pub const CAR_WIDTH: f64 = 6.0;
/// Steering-rate bound (rad/s): a lane change at speed 50 takes about 1.5 s.
pub const MAX_STEER_RATE: f64 = 0.3;
/// Acceleration bound (units/s²), about 0.6 g at 3.24 units per metre.
pub const MAX_ACCEL: f64 = 20.0;
/// Steering-angle bound (rad): keeps tan away from its pole at π/2.
pub const MAX_STEER: f64 = 0.2;
/// Speed bounds (units/s): no reversing; twice the start speed at most.
pub const MIN_SPEED: f64 = 0.0;
pub const MAX_SPEED: f64 = 100.0;
/// The car's body centre must stay this far inside the road edges.
pub const ROAD_LIMIT: f64 = ROAD_HALF_WIDTH - CAR_WIDTH / 2.0;
/// Initial state of the autonomous car.
pub const START_SPEED: f64 = 50.0;
pub const START_HEADING: f64 = std::f64::consts::FRAC_PI_2;
/// Discount factor γ per step: mildly favours earlier rewards (γ^49 ≈ 0.61).
/// It applies to every feature but the merge goal's, which is summed
/// undiscounted as the paper prints it (Σ_{t=1}^T max(0, x_0 + w − x_t)²):
/// discounted, the last second of a merge abandoned late cost only 0.6 of
/// the first.
pub const GAMMA: f64 = 0.99;
/// Standard deviations of the distance Gaussian along and across the other
/// car's heading. Across: 2.5 so a car in the next lane (12 away) costs
/// nothing. Along: 3.75, so the field ends 16.8 behind or ahead of the
/// other car's body centre (2.8 units between bumpers): θ* can complete a
/// merge ahead of or behind the other car. With 8 (field 35.8 long), being
/// anywhere near the other car in its lane cost more under weight −64 than
/// the whole normalised merge cost could (0.5), so θ*'s optimum moved into
/// the right lane and back out in most merging environments (docs/model.md).
pub const SIGMA_ALONG: f64 = 3.75;
pub const SIGMA_ACROSS: f64 = 2.5;
/// The Gaussian is tapered to exactly zero where its exponent
/// ½[(Δ_along/σ_along)² + (Δ_across/σ_across)²] reaches this value (4.5σ;
/// 11.2 units across, 16.8 along): a car in the next lane, 12 units away,
/// costs nothing, and a trajectory that never comes near the other car has a
/// distance feature of exactly 0, which makes its goal-only optimum exactly
/// optimal (see docs/model.md). The taper is C¹: f(e) = e^{−e} − e^{−c}(1 + c − e).
pub const DISTANCE_CUTOFF: f64 = 10.0;
/// Smoothing of |Δh| for the optimizer only: sqrt(Δh² + ε²) − ε.
pub const TURN_SMOOTHING: f64 = 1e-2;
/// After a smoothed solve, ε is continued down through these values, each
/// solve warm-started from the last, and the solution best under the exact
/// |Δh| is kept: the stored trajectories are then (locally) optimal for the
/// exact reward they are scored by.
pub const EXACT_CONTINUATION: [f64; 2] = [1e-3, 1e-4];
/// The last ε of the continuation: the goal-only library's warm solves
/// (normalisation refits, consistency sweeps), which start from continued
/// solutions and move little, run at it.
pub const FINEST_TURN_SMOOTHING: f64 = EXACT_CONTINUATION[EXACT_CONTINUATION.len() - 1];
/// ε of the warm solves of the specific candidates (axis hypotheses,
/// refinement), which move from one hypothesis's optimum to another's. At
/// 1e-4 they barely moved (the kink at the start heading stalls iLQR: on a
/// 1/5 grid the interacting pairs' gap p90 went from 0.7 % to 22 %); 3e-3
/// did better than 1e-2 and 1e-3 under the exact objective (docs/model.md).
pub const WARM_TURN_SMOOTHING: f64 = 3e-3;
/// Exterior-penalty weight for the hard constraints inside the optimizer.
pub const PENALTY_WEIGHT: f64 = 1e3;
/// A candidate violating a hard constraint by more than this is discarded.
pub const FEASIBILITY_TOLERANCE: f64 = 1e-2;

/// Number of reward features.
pub const N_FEATURES: usize = 5;
pub const FEATURE_NAMES: [&str; N_FEATURES] = [
    "distance_to_other_car",
    "acceleration_squared",
    "speed_deviation_squared",
    "turning",
    "distance_from_goal",
];

/// The robot's true reward weights θ* (paper §4).
pub const THETA_STAR: [f64; N_FEATURES] = [-64.0, -0.1, -1.0, -0.1, -0.5];

/// All the constants above, for `exemplar model --json` and the cache key.
#[derive(Debug, Clone, Serialize)]
pub struct ModelConstants {
    pub lane_width: f64,
    pub road_half_width: f64,
    pub road_limit: f64,
    pub dt: f64,
    pub steps: usize,
    pub horizon_s: f64,
    pub steps_per_segment: usize,
    pub segments: usize,
    pub wheelbase: f64,
    pub car_length: f64,
    pub car_width: f64,
    pub max_steer_rate: f64,
    pub max_accel: f64,
    pub max_steer: f64,
    pub min_speed: f64,
    pub max_speed: f64,
    pub start_speed: f64,
    pub start_heading: f64,
    pub gamma: f64,
    pub merge_goal_discounted: bool,
    pub sigma_along: f64,
    pub sigma_across: f64,
    pub distance_cutoff: f64,
    pub turn_smoothing: f64,
    pub exact_continuation: [f64; 2],
    pub warm_turn_smoothing: f64,
    pub penalty_weight: f64,
    pub feasibility_tolerance: f64,
    pub integrator: &'static str,
    pub feature_names: [&'static str; N_FEATURES],
    pub theta_star: [f64; N_FEATURES],
}

pub fn constants() -> ModelConstants {
    ModelConstants {
        lane_width: LANE_WIDTH,
        road_half_width: ROAD_HALF_WIDTH,
        road_limit: ROAD_LIMIT,
        dt: DT,
        steps: STEPS,
        horizon_s: DT * STEPS as f64,
        steps_per_segment: STEPS_PER_SEGMENT,
        segments: SEGMENTS,
        wheelbase: WHEELBASE,
        car_length: CAR_LENGTH,
        car_width: CAR_WIDTH,
        max_steer_rate: MAX_STEER_RATE,
        max_accel: MAX_ACCEL,
        max_steer: MAX_STEER,
        min_speed: MIN_SPEED,
        max_speed: MAX_SPEED,
        start_speed: START_SPEED,
        start_heading: START_HEADING,
        gamma: GAMMA,
        merge_goal_discounted: false,
        sigma_along: SIGMA_ALONG,
        sigma_across: SIGMA_ACROSS,
        distance_cutoff: DISTANCE_CUTOFF,
        turn_smoothing: TURN_SMOOTHING,
        exact_continuation: EXACT_CONTINUATION,
        warm_turn_smoothing: WARM_TURN_SMOOTHING,
        penalty_weight: PENALTY_WEIGHT,
        feasibility_tolerance: FEASIBILITY_TOLERANCE,
        integrator: "semi-implicit Euler: steer and speed first, then heading from the new speed and steer, then position from the new heading and speed; piecewise-constant controls",
        feature_names: FEATURE_NAMES,
        theta_star: THETA_STAR,
    }
}
