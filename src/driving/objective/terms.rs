//! The terms of one stage cost of [`super::state_cost_with`], each with
//! its exact gradient and Hessian in the state: the reward's features of
//! one state (speed deviation, turning, goal, distance to the other car)
//! and the state constraints' penalties. Each term adds to the cost and
//! its derivatives in place, in the order the stage cost adds them, so the
//! sums are the same to the bit.

use super::PROGRESS_COEF;
use crate::driving::dynamics::{H, M5, S, State, V, V5, X, Y};
use crate::driving::env::{Goal, OtherTrack, body_offset};
use crate::driving::features::{DISTANCE, Features, GOAL, SPEED_DEVIATION, TURNING};
use crate::driving::params::{
    DISTANCE_CUTOFF, LANE_WIDTH, MAX_SPEED, MAX_STEER, MIN_SPEED, PENALTY_WEIGHT, SIGMA_ACROSS,
    SIGMA_ALONG,
};

/// A stage cost as its terms are added, in [`super::state_cost_with`]'s order:
/// the cost and its gradient and Hessian in the state.
pub(super) struct StageCost {
    pub(super) c: f64,
    pub(super) lx: V5,
    pub(super) lxx: M5,
}

/// The body centre at one state, with what its derivatives with respect
/// to (x, y, h) need: the heading's (sin, cos) and the centre's offset d
/// from the rear-axle reference point.
pub(super) struct BodyCentre {
    cx: f64,
    cy: f64,
    d: f64,
    sin_h: f64,
    cos_h: f64,
}

impl BodyCentre {
    #[inline(always)]
    pub(super) fn of(s: &State, sin_h: f64, cos_h: f64) -> Self {
        let d = body_offset();
        BodyCentre {
            cx: s[X] + d * cos_h,
            cy: s[Y] + d * sin_h,
            d,
            sin_h,
            cos_h,
        }
    }
}

impl StageCost {
    /// Speed deviation.
    #[inline(always)]
    pub(super) fn speed_deviation(&mut self, w: &Features, g: f64, s: &State, s0: &State) {
        let dev = s[V] - s0[V];
        self.c -= w[SPEED_DEVIATION] * g * dev * dev;
        self.lx[V] -= w[SPEED_DEVIATION] * g * 2.0 * dev;
        self.lxx[(V, V)] -= w[SPEED_DEVIATION] * g * 2.0;
    }

    /// Turning, smoothed by `eps` (exact for `eps` = 0).
    #[inline(always)]
    pub(super) fn turning(&mut self, w: &Features, g: f64, s: &State, s0: &State, eps: f64) {
        let dh = s[H] - s0[H];
        if eps > 0.0 {
            let r = (dh * dh + eps * eps).sqrt();
            self.c -= w[TURNING] * g * (r - eps);
            self.lx[H] -= w[TURNING] * g * dh / r;
            self.lxx[(H, H)] -= w[TURNING] * g * eps * eps / (r * r * r);
        } else {
            // The exact term: its derivative where it has one (costs only).
            self.c -= w[TURNING] * g * dh.abs();
            self.lx[H] -= w[TURNING] * g * dh.signum();
        }
    }

    /// The goal: for a merge, the undiscounted squared shortfall of the
    /// lane change; forward, the progress, a linear term per y_t.
    #[inline(always)]
    pub(super) fn goal(&mut self, goal: Goal, w: &Features, t: usize, s: &State, s0: &State) {
        match goal {
            Goal::MergeRight => {
                let short = (s0[X] + LANE_WIDTH) - s[X];
                // Undiscounted (see `params::GAMMA`).
                let g = 1.0;
                if short > 0.0 {
                    self.c -= w[GOAL] * g * short * short;
                    self.lx[X] += w[GOAL] * g * 2.0 * short;
                    self.lxx[(X, X)] -= w[GOAL] * g * 2.0;
                }
            }
            Goal::Forward => {
                // Σ γ^{t−1}(y_t − y_{t−1}) telescopes into a linear term per y_t.
                let coef = PROGRESS_COEF[t];
                self.c += w[GOAL] * coef * s[Y];
                self.lx[Y] += w[GOAL] * coef;
            }
        }
    }

    /// Adds a cost with gradient (gx, gy) and Hessian [[hxx, hxy], [hxy, hyy]]
    /// in the body centre to the state derivatives.
    #[inline(always)]
    fn add_centre(&mut self, centre: &BodyCentre, gx: f64, gy: f64, hxx: f64, hxy: f64, hyy: f64) {
        let (d, sin_h, cos_h) = (centre.d, centre.sin_h, centre.cos_h);
        // J = [[1, 0, −d sin h], [0, 1, d cos h]].
        let jx = [1.0, 0.0, -d * sin_h];
        let jy = [0.0, 1.0, d * cos_h];
        let idx = [X, Y, H];
        for a in 0..3 {
            self.lx[idx[a]] += gx * jx[a] + gy * jy[a];
            for b in 0..3 {
                self.lxx[(idx[a], idx[b])] += hxx * jx[a] * jx[b]
                    + hxy * (jx[a] * jy[b] + jy[a] * jx[b])
                    + hyy * jy[a] * jy[b];
            }
        }
        self.lxx[(H, H)] += gx * (-d * cos_h) + gy * (-d * sin_h);
    }

    /// The distance to the other car at step `t`: the tapered Gaussian.
    #[inline(always)]
    pub(super) fn distance(
        &mut self,
        centre: &BodyCentre,
        o: &OtherTrack,
        w: &Features,
        g: f64,
        t: usize,
    ) {
        let dx = centre.cx - o.x[t];
        let dy = centre.cy - o.y[t];
        let (ax, ay) = (
            1.0 / (SIGMA_ACROSS * SIGMA_ACROSS),
            1.0 / (SIGMA_ALONG * SIGMA_ALONG),
        );
        let e = 0.5 * (dx * dx * ax + dy * dy * ay);
        if e < DISTANCE_CUTOFF {
            let ee = (-e).exp();
            let ec = (-DISTANCE_CUTOFF).exp();
            let f = ee - ec * (1.0 + DISTANCE_CUTOFF - e);
            let f1 = ec - ee;
            let f2 = ee;
            let k = -w[DISTANCE] * g;
            self.c += k * f;
            let (ex, ey) = (dx * ax, dy * ay);
            self.add_centre(
                centre,
                k * f1 * ex,
                k * f1 * ey,
                k * (f2 * ex * ex + f1 * ax),
                k * f2 * ex * ey,
                k * (f2 * ey * ey + f1 * ay),
            );
        }
    }

    /// A lateral band of the body centre: a one-sided quadratic penalty
    /// beyond |x_c| = limit.
    #[inline(always)]
    pub(super) fn band(&mut self, centre: &BodyCentre, limit: f64) {
        let cx = centre.cx;
        let over = cx.abs() - limit;
        if over > 0.0 {
            self.c += PENALTY_WEIGHT * over * over;
            self.add_centre(
                centre,
                PENALTY_WEIGHT * 2.0 * over * cx.signum(),
                0.0,
                PENALTY_WEIGHT * 2.0,
                0.0,
                0.0,
            );
        }
    }

    /// The penalties of the steering angle's bound and the speed's range.
    #[inline(always)]
    pub(super) fn state_limits(&mut self, s: &State) {
        let over = s[S].abs() - MAX_STEER;
        if over > 0.0 {
            self.c += PENALTY_WEIGHT * over * over;
            self.lx[S] += PENALTY_WEIGHT * 2.0 * over * s[S].signum();
            self.lxx[(S, S)] += PENALTY_WEIGHT * 2.0;
        }
        if s[V] < MIN_SPEED {
            let e = MIN_SPEED - s[V];
            self.c += PENALTY_WEIGHT * e * e;
            self.lx[V] -= PENALTY_WEIGHT * 2.0 * e;
            self.lxx[(V, V)] += PENALTY_WEIGHT * 2.0;
        } else if s[V] > MAX_SPEED {
            let e = s[V] - MAX_SPEED;
            self.c += PENALTY_WEIGHT * e * e;
            self.lx[V] += PENALTY_WEIGHT * 2.0 * e;
            self.lxx[(V, V)] += PENALTY_WEIGHT * 2.0;
        }
    }
}
