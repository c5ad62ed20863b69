//! The optimizer's objective: one [`Problem`] (maximise w·φ(ξ) in one
//! environment under the hard constraints), its stage costs with exact
//! first and second derivatives, the total cost, and its gradient with
//! respect to the controls. The cost is the negative reward with smoothed
//! turning plus exterior penalties for the state constraints; the stage
//! costs here are its one definition, used by [`Problem::cost`],
//! [`Problem::cost_and_gradient`] and the solver ([`super::ilqr`]), and
//! tests check them against the exact features ([`super::features`]) and
//! finite differences.

use super::dynamics::{self, Controls, M2, M5, State, StepCache, V, V2, V5, Y, controls_at};
use super::env::{Goal, OtherTrack};
use super::features::{ACCELERATION, Features, GOAL};
use super::params::{DT, GAMMA, LANE_WIDTH, MAX_ACCEL, ROAD_LIMIT, STEPS};

mod terms;

use terms::{BodyCentre, StageCost};

/// One optimization problem: maximise w·φ(ξ) (raw features, weights from
/// [`super::features::Normalization::raw_weights`]) in one environment, subject to the hard
/// constraints.
#[derive(Clone)]
pub struct Problem<'a> {
    pub goal: Goal,
    pub weights: Features,
    /// None: no other car (the goal-only problem).
    pub other: Option<&'a OtherTrack>,
    /// Also keep the body centre inside the centre lane (|x_c| ≤ w/2 − 1):
    /// finds the best trajectory of the in-lane strategies (follow, speed
    /// up) when the unconstrained optimizer would leave the lane.
    pub keep_lane: bool,
    /// ε of the optimizer's turning term sqrt(Δh² + ε²) − ε: the smoothed
    /// solve uses [`super::params::TURN_SMOOTHING`], the continuation
    /// towards the exact |Δh| smaller values ([`super::params::EXACT_CONTINUATION`]),
    /// and 0 is the exact term (for costs only: it has no derivative at the kink).
    pub turn_smoothing: f64,
}

/// Half-width of the band the body centre keeps to with `keep_lane`.
pub const LANE_KEEP_LIMIT: f64 = LANE_WIDTH / 2.0 - 1.0;

impl Problem<'_> {
    /// The optimizer's cost (negative reward with smoothed turning, plus
    /// penalties) and its gradient with respect to the controls: the
    /// stage costs the solver uses ([`super::ilqr`]) and their adjoint.
    pub fn cost_and_gradient(&self, u: &Controls, grad: &mut Controls) -> f64 {
        cost_and_gradient(self, u, grad)
    }

    pub fn cost(&self, u: &Controls) -> f64 {
        total_cost(self, u)
    }

    /// The cost with the exact turning term |Δh| (what every reward uses),
    /// penalties included.
    pub fn exact_cost(&self, u: &Controls) -> f64 {
        Problem {
            turn_smoothing: 0.0,
            ..self.clone()
        }
        .cost(u)
    }

    /// The same problem with another smoothing of the turning term.
    pub fn with_smoothing(&self, turn_smoothing: f64) -> Self {
        Problem {
            turn_smoothing,
            ..self.clone()
        }
    }
}

/// γ^t for t = 0..=STEPS.
pub const GAMMA_POW: [f64; STEPS + 1] = {
    let mut g = [1.0; STEPS + 1];
    let mut t = 1;
    while t <= STEPS {
        g[t] = g[t - 1] * GAMMA;
        t += 1;
    }
    g
};

/// The forward goal's coefficient of y_t (t = 1..=STEPS; 0 at t = 0):
/// Σ γ^{t−1}(y_t − y_{t−1}) telescopes into γ^{t−1} − γ^t per y_t, and
/// γ^{STEPS−1} for the last.
pub const PROGRESS_COEF: [f64; STEPS + 1] = {
    let mut c = [0.0; STEPS + 1];
    let mut t = 1;
    while t <= STEPS {
        let g = GAMMA_POW[t - 1];
        c[t] = if t == STEPS { g } else { g - g * GAMMA };
        t += 1;
    }
    c
};

/// Cost of the state after step t−1 (t ≥ 1) with its gradient and Hessian.
#[cfg(test)]
fn state_cost(p: &Problem, t: usize, s: &State, derivs: Option<(&mut V5, &mut M5)>) -> f64 {
    state_cost_with(p, t, s, s[dynamics::H].sin_cos(), derivs)
}

/// [`state_cost`] with the heading's (sin, cos) already known.
#[inline(always)]
pub fn state_cost_with(
    p: &Problem,
    t: usize,
    s: &State,
    (sin_h, cos_h): (f64, f64),
    derivs: Option<(&mut V5, &mut M5)>,
) -> f64 {
    let w = &p.weights;
    let g = GAMMA_POW[t - 1];
    let s0 = dynamics::initial_state();
    let mut sc = StageCost {
        c: 0.0,
        lx: V5::zeros(),
        lxx: M5::zeros(),
    };
    sc.speed_deviation(w, g, s, &s0);
    sc.turning(w, g, s, &s0, p.turn_smoothing);
    sc.goal(p.goal, w, t, s, &s0);
    let centre = BodyCentre::of(s, sin_h, cos_h);
    if let Some(o) = p.other {
        sc.distance(&centre, o, w, g, t);
    }
    if p.keep_lane {
        sc.band(&centre, LANE_KEEP_LIMIT);
    }
    sc.band(&centre, ROAD_LIMIT);
    sc.state_limits(s);
    if let Some((gx, hx)) = derivs {
        *gx = sc.lx;
        *hx = sc.lxx;
    }
    sc.c
}

/// A lower bound on the cost a rollout can still add, for the line
/// search's early rejection ([`super::ilqr`]). Every stage cost is a sum of
/// terms that are each at least zero when no weight is positive (the
/// penalties, the control cost, the distance, speed and turning terms, the
/// merge goal's shortfall), except the forward goal's progress: its terms
/// w·c_τ·y_τ are negative. They are bounded through y_τ's largest value: no
/// faster than full acceleration from the current speed, straight ahead.
/// (The distance taper, rounded, can dip below zero by about 10⁻²⁰ near
/// its cutoff: far inside [`CostFloor::MARGIN`].)
#[derive(Debug, Clone, Copy)]
pub struct CostFloor {
    /// The forward goal's weight (0 for the merge goal: nothing to bound).
    progress_weight: f64,
}

/// Sums over τ = n+1..=STEPS of the forward goal's coefficients c_τ, of
/// c_τ·j and of c_τ·j(j+1)/2 (j = τ − n), for n = 0..=STEPS.
const PROGRESS_SUMS: [[f64; 3]; STEPS + 1] = {
    let mut sums = [[0.0; 3]; STEPS + 1];
    let mut n = 0;
    while n <= STEPS {
        let mut tau = n + 1;
        while tau <= STEPS {
            let coef = PROGRESS_COEF[tau];
            let j = (tau - n) as f64;
            sums[n][0] += coef;
            sums[n][1] += coef * j;
            sums[n][2] += coef * j * (j + 1.0) / 2.0;
            tau += 1;
        }
        n += 1;
    }
    sums
};

impl CostFloor {
    /// The relative margin kept below the bound: far above the rounding of
    /// the sums still to come (relative 1e-16 per addition), so that the
    /// rounded total cannot fall below the bound less the margin.
    pub const MARGIN: f64 = 1e-9;

    /// None when some weight is positive: a stage cost could then be
    /// negative in ways this bound does not follow.
    pub fn of(p: &Problem) -> Option<Self> {
        if p.weights.iter().all(|&w| w <= 0.0) {
            Some(CostFloor {
                progress_weight: match p.goal {
                    Goal::Forward => p.weights[GOAL],
                    Goal::MergeRight => 0.0,
                },
            })
        } else {
            None
        }
    }

    /// At most what the costs of the controls of steps n.. and the states
    /// n+1..=STEPS add to a rollout whose state n is `s`. Each step moves y
    /// by at most DT·|v| and changes v by at most DT·MAX_ACCEL (the
    /// controls are clamped), so y_{n+j} ≤ y + DT·(j|v| + DT·MAX_ACCEL·j(j+1)/2).
    #[inline]
    pub fn rest(&self, n: usize, s: &State) -> f64 {
        if self.progress_weight == 0.0 {
            return 0.0;
        }
        let [c, cj, cjj] = PROGRESS_SUMS[n];
        self.progress_weight * (c * s[Y] + DT * (cj * s[V].abs() + DT * MAX_ACCEL * cjj))
    }
}

/// Cost of the control at step t (acceleration squared), with derivatives.
pub fn control_cost(p: &Problem, t: usize, u: [f64; 2]) -> (f64, V2, M2) {
    let k = -p.weights[ACCELERATION] * GAMMA_POW[t] * DT * DT;
    let a = u[1];
    (
        k * a * a,
        V2::new(0.0, 2.0 * k * a),
        M2::new(0.0, 0.0, 0.0, 2.0 * k),
    )
}

/// The cache of every step of a rollout (for the Jacobians).
pub type Caches = [StepCache; STEPS];

/// Rolls out and returns states, step caches and the total cost.
pub fn rollout_cost(p: &Problem, u: &Controls) -> ([State; STEPS + 1], Caches, f64) {
    let mut states = [[0.0; 5]; STEPS + 1];
    let mut caches = [StepCache::default(); STEPS];
    states[0] = dynamics::initial_state();
    let mut cost = 0.0;
    for t in 0..STEPS {
        let ut = controls_at(u, t);
        cost += control_cost(p, t, ut).0;
        let (s, c) = dynamics::step(&states[t], ut[0], ut[1]);
        states[t + 1] = s;
        caches[t] = c;
        cost += state_cost_with(p, t + 1, &s, (c.sin_h, c.cos_h), None);
    }
    (states, caches, cost)
}

/// Gradient and Hessian of the cost of the state after step t − 1 (zero
/// for t = 0, the fixed initial state), from a rollout's states and caches.
#[inline(always)]
pub fn state_derivatives(
    p: &Problem,
    t: usize,
    states: &[State; STEPS + 1],
    caches: &Caches,
) -> (V5, M5) {
    let (mut lx, mut lxx) = (V5::zeros(), M5::zeros());
    if t > 0 {
        let c = &caches[t - 1];
        state_cost_with(
            p,
            t,
            &states[t],
            (c.sin_h, c.cos_h),
            Some((&mut lx, &mut lxx)),
        );
    }
    (lx, lxx)
}

/// The problem's total cost: the negative reward with smoothed turning,
/// plus the constraint penalties ([`Problem::cost`]).
pub fn total_cost(p: &Problem, u: &Controls) -> f64 {
    rollout_cost(p, u).2
}

/// The total cost and its gradient with respect to every control, by the
/// first-order half of the backward pass (the adjoint of the rollout):
/// the same stage costs and Jacobians the solver uses.
pub fn cost_and_gradient(p: &Problem, u: &Controls, grad: &mut Controls) -> f64 {
    let (states, caches, cost) = rollout_cost(p, u);
    let mut vx = state_derivatives(p, STEPS, &states, &caches).0;
    for t in (0..STEPS).rev() {
        let jac = dynamics::sparse_jacobians(&caches[t]);
        let (_, lu, _) = control_cost(p, t, controls_at(u, t));
        let w = [vx[0], vx[1], vx[2], vx[3], vx[4]];
        let gu = jac.fu_t(w);
        let k = dynamics::segment_of(t);
        grad[2 * k] = lu[0] + gu[0];
        grad[2 * k + 1] = lu[1] + gu[1];
        let lx = state_derivatives(p, t, &states, &caches).0;
        vx = lx + V5::from(jac.fx_t(w));
    }
    cost
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::driving::dynamics::controls_from_fn;
    use crate::driving::env::{Environment, Lane};
    use crate::driving::features::{
        self, SPEED_DEVIATION, TURNING, constraint_violation, own_features,
    };
    use crate::driving::params::{N_VARS, TURN_SMOOTHING};
    use crate::driving::seeds::{Lateral, seed};

    /// A merge with the other car in the target lane, 100 units ahead at
    /// 20 units/s: the distance term is active along a right lane change.
    pub(crate) fn merge_track() -> crate::driving::env::OtherTrack {
        Environment::all()
            .find(|e| {
                e.goal == Goal::MergeRight
                    && e.gap == 100.0
                    && e.lane == Lane::Right
                    && e.initial_speed == 20.0
            })
            .unwrap()
            .other_track()
    }

    pub(crate) fn merge_problem(track: &crate::driving::env::OtherTrack) -> Problem<'_> {
        Problem {
            goal: Goal::MergeRight,
            weights: [-64.0, -0.01, -0.003, -0.2, -0.01],
            other: Some(track),
            keep_lane: false,
            turn_smoothing: TURN_SMOOTHING,
        }
    }

    /// A right lane change with a varying acceleration: stays on the road.
    fn wiggly_controls() -> Controls {
        let mut u = seed(Lateral::Right, 0.0, 1);
        for k in 0..crate::driving::params::SEGMENTS {
            u[2 * k + 1] = 4.0 * (0.7 * k as f64).cos() - 1.0;
        }
        u
    }

    fn check_gradient(p: &Problem, u: &Controls) {
        let mut g = [0.0; N_VARS];
        p.cost_and_gradient(u, &mut g);
        for i in 0..N_VARS {
            let h = 1e-6;
            let mut up = *u;
            let mut dn = *u;
            up[i] += h;
            dn[i] -= h;
            let fd = (p.cost(&up) - p.cost(&dn)) / (2.0 * h);
            let scale = fd.abs().max(g[i].abs()).max(1e-3);
            assert!(
                (fd - g[i]).abs() / scale < 1e-4,
                "variable {i}: analytic {} vs finite difference {fd}",
                g[i]
            );
        }
    }

    #[test]
    fn analytic_gradient_matches_finite_differences() {
        // The other car is close, so the Gaussian is active.
        let track = merge_track();
        let near = features::distance_of_centres(
            &features::body_centres(&dynamics::rollout(&wiggly_controls())),
            &track,
        );
        assert!(near > 0.05, "the Gaussian must be active: {near}");
        let weights = [-64.0, -0.01, -0.003, -0.2, -0.001];
        for goal in Goal::ALL {
            let p = Problem {
                goal,
                weights,
                other: Some(&track),
                keep_lane: false,
                turn_smoothing: TURN_SMOOTHING,
            };
            check_gradient(&p, &wiggly_controls());
        }
    }

    #[test]
    fn penalties_have_correct_gradients_too() {
        // Hard left turn and braking: leaves the lane and the road, exceeds
        // the steering bound and reverses.
        let u = controls_from_fn(|k| (0.6 + 0.05 * k as f64, -15.0 - k as f64));
        let states = dynamics::rollout(&u);
        assert!(constraint_violation(&states) > 1.0);
        for keep_lane in [false, true] {
            let p = Problem {
                goal: Goal::Forward,
                weights: [-64.0, -0.01, -0.003, -0.2, -0.01],
                other: None,
                keep_lane,
                turn_smoothing: TURN_SMOOTHING,
            };
            check_gradient(&p, &u);
        }
        // The lane's band adds to the road's.
        let with_lane = |keep_lane| {
            Problem {
                goal: Goal::Forward,
                weights: [0.0; 5],
                other: None,
                keep_lane,
                turn_smoothing: TURN_SMOOTHING,
            }
            .cost(&u)
        };
        assert!(with_lane(true) > with_lane(false));
    }

    #[test]
    fn exact_and_smoothed_turning_agree_away_from_the_kink() {
        let u = wiggly_controls();
        let states = dynamics::rollout(&u);
        assert_eq!(constraint_violation(&states), 0.0);
        let f = own_features(Goal::MergeRight, &states);
        let p = Problem {
            goal: Goal::MergeRight,
            weights: [0.0, 0.0, 0.0, -1.0, 0.0],
            other: None,
            keep_lane: false,
            turn_smoothing: TURN_SMOOTHING,
        };
        let smoothed = p.cost(&u);
        // |sqrt(d² + ε²) − ε − |d|| ≤ ε per step.
        assert!((smoothed - f[TURNING]).abs() <= STEPS as f64 * TURN_SMOOTHING);
        assert!(f[TURNING] > 0.1, "the test must turn");
    }

    #[test]
    fn stage_cost_derivatives_match_finite_differences() {
        let track = merge_track();
        let p = merge_problem(&track);
        let states = dynamics::rollout(&seed(Lateral::Right, 0.0, 0));
        let mut checked_gaussian = false;
        for (t, &s) in states.iter().enumerate().skip(1) {
            let (mut gx, mut hx) = (V5::zeros(), M5::zeros());
            state_cost(&p, t, &s, Some((&mut gx, &mut hx)));
            let (cx, cy) = features::body_centre(&s);
            checked_gaussian |= features::gaussian(cx - track.x[t], cy - track.y[t]) > 1e-3;
            for i in 0..5 {
                let h = 1e-5;
                let mut up = s;
                let mut dn = s;
                up[i] += h;
                dn[i] -= h;
                let fd = (state_cost(&p, t, &up, None) - state_cost(&p, t, &dn, None)) / (2.0 * h);
                assert!(
                    (fd - gx[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "t {t} grad {i}: {} vs {fd}",
                    gx[i]
                );
                let (mut gu, mut hd) = (V5::zeros(), M5::zeros());
                let (mut gd, mut hu) = (V5::zeros(), M5::zeros());
                state_cost(&p, t, &up, Some((&mut gu, &mut hu)));
                state_cost(&p, t, &dn, Some((&mut gd, &mut hd)));
                for j in 0..5 {
                    let fd = (gu[j] - gd[j]) / (2.0 * h);
                    assert!(
                        (fd - hx[(j, i)]).abs() < 1e-4 * (1.0 + fd.abs()),
                        "t {t} hess {j},{i}: {} vs {fd}",
                        hx[(j, i)]
                    );
                }
            }
        }
        assert!(checked_gaussian, "the test must exercise the Gaussian");
    }

    /// What a rollout still adds after state n is never below the cost
    /// floor's bound, for either goal, at every n, over controls drawn at
    /// random within their bounds. Every term but the forward goal's is at
    /// least zero, and the forward goal's terms are bounded by the floor:
    /// exactly (to the margin) when the car drives straight at full
    /// acceleration. A positive weight has no floor.
    #[test]
    fn no_rollout_adds_less_than_the_cost_floor() {
        use crate::driving::params::{MAX_ACCEL, MAX_STEER_RATE};
        use rand::Rng;
        let track = merge_track();
        let mut rng = crate::seeded::stream(11, 0);
        let mut checked = 0;
        for goal in [Goal::Forward, Goal::MergeRight] {
            let p = Problem {
                goal,
                ..merge_problem(&track)
            };
            let floor = CostFloor::of(&p).expect("no positive weight");
            // The same problem without its goal term.
            let no_goal = Problem {
                weights: [p.weights[0], p.weights[1], p.weights[2], p.weights[3], 0.0],
                ..p.clone()
            };
            for draw in 0..40 {
                let mut u = [0.0; N_VARS];
                for k in 0..crate::driving::params::SEGMENTS {
                    (u[2 * k], u[2 * k + 1]) = match draw {
                        0 => (0.0, MAX_ACCEL),
                        _ => (
                            rng.random_range(-MAX_STEER_RATE..=MAX_STEER_RATE),
                            rng.random_range(-MAX_ACCEL..=MAX_ACCEL),
                        ),
                    };
                }
                let (states, caches, total) = rollout_cost(&p, &u);
                // The terms in the order the rollout adds them, and the
                // forward goal's own terms.
                let mut terms = Vec::new();
                let mut progress = vec![0.0; STEPS + 1];
                for t in 0..STEPS {
                    let c = &caches[t];
                    let sc = (c.sin_h, c.cos_h);
                    let others = control_cost(&p, t, controls_at(&u, t)).0
                        + state_cost_with(&no_goal, t + 1, &states[t + 1], sc, None);
                    assert!(others >= 0.0, "{goal:?}, draw {draw}, step {t}: {others}");
                    terms.push(control_cost(&p, t, controls_at(&u, t)).0);
                    terms.push(state_cost_with(&p, t + 1, &states[t + 1], sc, None));
                    if goal == Goal::Forward {
                        progress[t + 1] = p.weights[GOAL] * PROGRESS_COEF[t + 1] * states[t + 1][Y];
                    }
                }
                assert_eq!(terms.iter().sum::<f64>().to_bits(), total.to_bits());
                for n in 0..=STEPS {
                    let rest: f64 = terms[2 * n..].iter().sum();
                    let bound = floor.rest(n, &states[n]);
                    let margin = CostFloor::MARGIN * (bound.abs() + 1.0);
                    assert!(
                        rest >= bound - margin,
                        "{goal:?}, draw {draw}, n = {n}: the rest {rest} is below the floor {bound}"
                    );
                    let progress_rest: f64 = progress[n + 1..].iter().sum();
                    assert!(progress_rest >= bound - margin, "{goal:?}, n = {n}");
                    if draw == 0 {
                        assert!(
                            progress_rest <= bound + margin,
                            "{goal:?}, n = {n}: straight at full acceleration, the \
                             progress {progress_rest} should meet the floor {bound}"
                        );
                    }
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 2 * 40 * (STEPS + 1));
        let mut positive = merge_problem(&track);
        positive.weights[SPEED_DEVIATION] = 0.01;
        assert!(CostFloor::of(&positive).is_none());
    }
}
