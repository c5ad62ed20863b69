//! The five reward features of paper §4, φ(ξ) = Σ_t γᵗ φ(s_t, a_t, s_{t+1}),
//! the hard constraints' violation, and the features' min–max
//! normalisation. The optimizer's objective built on them is
//! [`super::objective`].

use serde::{Deserialize, Serialize};

use super::dynamics::{self, Controls, H, S, State, States, V, X, Y};
use super::env::{Goal, OtherTrack, body_offset};
use super::params::{
    DISTANCE_CUTOFF, GAMMA, LANE_WIDTH, MAX_SPEED, MAX_STEER, MIN_SPEED, N_FEATURES, ROAD_LIMIT,
    SIGMA_ACROSS, SIGMA_ALONG, STEPS,
};

pub type Features = [f64; N_FEATURES];

pub const DISTANCE: usize = 0;
pub const ACCELERATION: usize = 1;
pub const SPEED_DEVIATION: usize = 2;
pub const TURNING: usize = 3;
pub const GOAL: usize = 4;

/// Body centre of a state.
#[inline]
pub fn body_centre(s: &State) -> (f64, f64) {
    let d = body_offset();
    (s[X] + d * s[H].cos(), s[Y] + d * s[H].sin())
}

/// The tapered distance Gaussian and its derivative with respect to the
/// exponent e, for a body centre at offset (dx, dy) from the other car's body
/// centre (the other car always heads +y, so "along" is y).
#[inline]
pub fn gaussian_and_slope(dx: f64, dy: f64) -> (f64, f64) {
    let e = 0.5 * (dy * dy / (SIGMA_ALONG * SIGMA_ALONG) + dx * dx / (SIGMA_ACROSS * SIGMA_ACROSS));
    if e >= DISTANCE_CUTOFF {
        (0.0, 0.0)
    } else {
        let ee = (-e).exp();
        let ec = (-DISTANCE_CUTOFF).exp();
        (ee - ec * (1.0 + DISTANCE_CUTOFF - e), ec - ee)
    }
}

#[inline]
pub fn gaussian(dx: f64, dy: f64) -> f64 {
    gaussian_and_slope(dx, dy).0
}

/// Goal feature of one step: merge is max(0, (x0 + w) − x)² (summed
/// undiscounted), forward is
/// minus the forward progress of the step, so a negative weight rewards
/// progress (the paper's s_T[1] would punish it).
#[inline]
fn goal_step(goal: Goal, s0: &State, prev: &State, next: &State) -> f64 {
    match goal {
        Goal::MergeRight => {
            let short = (s0[X] + LANE_WIDTH) - next[X];
            if short > 0.0 { short * short } else { 0.0 }
        }
        Goal::Forward => -(next[Y] - prev[Y]),
    }
}

/// The four environment-independent features (all but distance).
pub fn own_features(goal: Goal, states: &States) -> Features {
    let s0 = &states[0];
    let mut f = [0.0; N_FEATURES];
    let mut g = 1.0;
    for t in 0..STEPS {
        let (p, n) = (&states[t], &states[t + 1]);
        let dv = n[V] - p[V];
        let dev = n[V] - s0[V];
        f[ACCELERATION] += g * dv * dv;
        f[SPEED_DEVIATION] += g * dev * dev;
        f[TURNING] += g * (n[H] - s0[H]).abs();
        // The merge goal is summed undiscounted (see `params::GAMMA`).
        let goal_discount = match goal {
            Goal::MergeRight => 1.0,
            Goal::Forward => g,
        };
        f[GOAL] += goal_discount * goal_step(goal, s0, p, n);
        g *= GAMMA;
    }
    f
}

/// The body centre of every state of a trajectory.
pub type Centres = [(f64, f64); STEPS + 1];

pub fn body_centres(states: &States) -> Centres {
    std::array::from_fn(|t| body_centre(&states[t]))
}

/// The controls' rollout ([`dynamics::rollout`]) and its body centres, the
/// centres from the sines and cosines of the headings that the rollout's
/// steps computed: [`body_centres`]'s values to the bit (a test checks),
/// without computing them again.
pub fn rollout_with_centres(u: &Controls) -> (States, Centres) {
    let d = body_offset();
    let mut states = [[0.0; 5]; STEPS + 1];
    let mut centres = [(0.0, 0.0); STEPS + 1];
    states[0] = dynamics::initial_state();
    centres[0] = body_centre(&states[0]);
    for t in 0..STEPS {
        let k = dynamics::segment_of(t);
        let (s, c) = dynamics::step(&states[t], u[2 * k], u[2 * k + 1]);
        states[t + 1] = s;
        centres[t + 1] = (s[X] + d * c.cos_h, s[Y] + d * c.sin_h);
    }
    (states, centres)
}

/// The distance feature against the other car's track, from the
/// trajectory's body centres ([`body_centres`], or kept from its rollout:
/// [`rollout_with_centres`]).
pub fn distance_of_centres(centres: &Centres, other: &OtherTrack) -> f64 {
    let mut total = 0.0;
    let mut g = 1.0;
    for t in 0..STEPS {
        let (cx, cy) = centres[t + 1];
        total += g * gaussian(cx - other.x[t + 1], cy - other.y[t + 1]);
        g *= GAMMA;
    }
    total
}

pub fn raw_features(goal: Goal, states: &States, other: &OtherTrack) -> Features {
    raw_features_of_centres(goal, states, &body_centres(states), other)
}

/// [`raw_features`] of a trajectory whose body centres are known.
pub fn raw_features_of_centres(
    goal: Goal,
    states: &States,
    centres: &Centres,
    other: &OtherTrack,
) -> Features {
    let mut f = own_features(goal, states);
    f[DISTANCE] = distance_of_centres(centres, other);
    f
}

/// Largest violation of a hard constraint (0 when feasible).
pub fn constraint_violation(states: &States) -> f64 {
    constraint_violation_of_centres(states, &body_centres(states))
}

/// [`constraint_violation`] of a trajectory whose body centres are known.
pub fn constraint_violation_of_centres(states: &States, centres: &Centres) -> f64 {
    let mut worst: f64 = 0.0;
    for (s, &(cx, _)) in states[1..].iter().zip(&centres[1..]) {
        worst = worst
            .max(cx.abs() - ROAD_LIMIT)
            .max(s[S].abs() - MAX_STEER)
            .max(MIN_SPEED - s[V])
            .max(s[V] - MAX_SPEED);
    }
    worst.max(0.0)
}

/// Min–max normalisation of the four normalised features (the distance
/// feature stays raw, as in the paper). The goal feature has its own range
/// per goal, since its meaning differs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// `[goal][feature]`; entry DISTANCE is (0, 1), the identity.
    pub min: [[f64; N_FEATURES]; 2],
    pub max: [[f64; N_FEATURES]; 2],
}

impl Normalization {
    pub fn identity() -> Self {
        Normalization {
            min: [[0.0; N_FEATURES]; 2],
            max: [[1.0; N_FEATURES]; 2],
        }
    }

    /// Tightest ranges over the given raw feature vectors.
    pub fn from_features<'a>(items: impl Iterator<Item = (Goal, &'a Features)>) -> Self {
        let mut min = [[f64::INFINITY; N_FEATURES]; 2];
        let mut max = [[f64::NEG_INFINITY; N_FEATURES]; 2];
        for (goal, f) in items {
            for k in 1..N_FEATURES {
                min[goal.index()][k] = min[goal.index()][k].min(f[k]);
                max[goal.index()][k] = max[goal.index()][k].max(f[k]);
            }
        }
        // Environment-independent features share one range over both goals.
        for k in 1..GOAL {
            let lo = min[0][k].min(min[1][k]);
            let hi = max[0][k].max(max[1][k]);
            min[0][k] = lo;
            min[1][k] = lo;
            max[0][k] = hi;
            max[1][k] = hi;
        }
        for g in 0..2 {
            min[g][DISTANCE] = 0.0;
            max[g][DISTANCE] = 1.0;
            for k in 1..N_FEATURES {
                if max[g][k] - min[g][k] <= 1e-12 || max[g][k].is_nan() || min[g][k].is_nan() {
                    max[g][k] = min[g][k] + 1.0;
                }
            }
        }
        Normalization { min, max }
    }

    /// Whether every normalised feature of `raw` lies in [0, 1], i.e. the
    /// raw features inside the ranges.
    pub fn contains(&self, goal: Goal, raw: &Features) -> bool {
        let g = goal.index();
        (1..N_FEATURES).all(|k| raw[k] >= self.min[g][k] && raw[k] <= self.max[g][k])
    }

    pub fn range(&self, goal: Goal, k: usize) -> f64 {
        self.max[goal.index()][k] - self.min[goal.index()][k]
    }

    pub fn normalize(&self, goal: Goal, raw: &Features) -> Features {
        let mut n = *raw;
        for k in 1..N_FEATURES {
            n[k] = (raw[k] - self.min[goal.index()][k]) / self.range(goal, k);
        }
        n
    }

    /// Weights on raw features equivalent (up to a constant) to θ on
    /// normalised features.
    pub fn raw_weights(&self, goal: Goal, theta: &Features) -> Features {
        let mut w = *theta;
        for k in 1..N_FEATURES {
            w[k] = theta[k] / self.range(goal, k);
        }
        w
    }

    pub fn reward(&self, goal: Goal, theta: &Features, raw: &Features) -> f64 {
        let n = self.normalize(goal, raw);
        (0..N_FEATURES).map(|k| theta[k] * n[k]).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The centres kept from a rollout's own sines and cosines are
    /// [`body_centres`] of its states, bit for bit, over every strategy's
    /// seed (straight, changing lanes either way, braking and speeding up).
    #[test]
    fn a_rollouts_kept_centres_are_its_states_body_centres_to_the_bit() {
        use crate::driving::optimize::{Lateral, seed};
        let mut compared = 0;
        for lat in [Lateral::Keep, Lateral::Left, Lateral::Right] {
            for a in [-15.0, -4.0, 0.0, 3.0, 8.0] {
                for start in 0..3 {
                    let (states, centres) = rollout_with_centres(&seed(lat, a, start));
                    assert_eq!(states, dynamics::rollout(&seed(lat, a, start)));
                    for (c, b) in centres.iter().zip(&body_centres(&states)) {
                        assert_eq!(
                            (c.0.to_bits(), c.1.to_bits()),
                            (b.0.to_bits(), b.1.to_bits())
                        );
                        compared += 1;
                    }
                }
            }
        }
        assert_eq!(compared, 45 * (STEPS + 1));
    }

    #[test]
    fn normalisation_maps_extremes_to_zero_and_one() {
        let a = [0.5, 1.0, 10.0, 0.0, 3.0];
        let b = [0.2, 3.0, 30.0, 2.0, 7.0];
        let n = Normalization::from_features(
            [(Goal::MergeRight, &a), (Goal::MergeRight, &b)].into_iter(),
        );
        let na = n.normalize(Goal::MergeRight, &a);
        let nb = n.normalize(Goal::MergeRight, &b);
        assert_eq!(na[1..], [0.0, 0.0, 0.0, 0.0]);
        assert_eq!(nb[1..], [1.0, 1.0, 1.0, 1.0]);
        assert_eq!((na[0], nb[0]), (0.5, 0.2), "distance stays raw");
    }
}
