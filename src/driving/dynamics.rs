//! Bicycle dynamics (paper eq. 5, read with its text: u1 is the steering
//! rate, u2 the acceleration), integrated by semi-implicit Euler with
//! piecewise-constant controls. Also the step's exact Jacobians: the
//! objective's gradient ([`super::objective`]) and the solver's
//! linearisation ([`super::ilqr`]) both take them from here.

use super::params::{
    DT, N_VARS, SEGMENTS, START_HEADING, START_SPEED, STEPS, STEPS_PER_SEGMENT, WHEELBASE,
};

/// `[x, y, heading, speed, steering angle]`; (x, y) is the rear axle.
pub type State = [f64; 5];
/// Controls of every segment, interleaved: `[ω0, a0, ω1, a1, …]`.
pub type Controls = [f64; N_VARS];
pub type States = [State; STEPS + 1];

pub const X: usize = 0;
pub const Y: usize = 1;
pub const H: usize = 2;
pub const V: usize = 3;
pub const S: usize = 4;

pub fn initial_state() -> State {
    [0.0, 0.0, START_HEADING, START_SPEED, 0.0]
}

/// The segment whose controls act during step t.
#[inline]
pub fn segment_of(t: usize) -> usize {
    t / STEPS_PER_SEGMENT
}

/// Intermediate values of one step, kept for the adjoint.
#[derive(Clone, Copy, Default)]
pub struct StepCache {
    pub v_new: f64,
    pub tan_s: f64,
    pub cos_h: f64,
    pub sin_h: f64,
}

#[inline]
pub fn step(s: &State, omega: f64, accel: f64) -> (State, StepCache) {
    let steer = s[S] + DT * omega;
    let v = s[V] + DT * accel;
    let tan_s = steer.tan();
    let h = s[H] + DT * v * tan_s / WHEELBASE;
    let (sin_h, cos_h) = h.sin_cos();
    let x = s[X] + DT * v * cos_h;
    let y = s[Y] + DT * v * sin_h;
    (
        [x, y, h, v, steer],
        StepCache {
            v_new: v,
            tan_s,
            cos_h,
            sin_h,
        },
    )
}

/// The states of the controls' rollout from the initial state.
pub fn rollout(u: &Controls) -> States {
    let mut states = [[0.0; 5]; STEPS + 1];
    states[0] = initial_state();
    for t in 0..STEPS {
        let k = segment_of(t);
        states[t + 1] = step(&states[t], u[2 * k], u[2 * k + 1]).0;
    }
    states
}

/// Rounds controls to f32 precision: what the library stores, so that every
/// trajectory can be rebuilt bit-for-bit from its stored controls.
pub fn round_controls(u: &Controls) -> Controls {
    let mut r = *u;
    for v in r.iter_mut() {
        *v = *v as f32 as f64;
    }
    r
}

pub fn controls_from_fn(f: impl Fn(usize) -> (f64, f64)) -> Controls {
    let mut u = [0.0; N_VARS];
    for k in 0..SEGMENTS {
        let (w, a) = f(k);
        u[2 * k] = w;
        u[2 * k + 1] = a;
    }
    u
}

/// Vectors and matrices over the state (5) and one step's controls (2),
/// for derivatives.
pub type V5 = nalgebra::SVector<f64, 5>;
pub type V2 = nalgebra::SVector<f64, 2>;
pub type M5 = nalgebra::SMatrix<f64, 5, 5>;
pub type M2 = nalgebra::SMatrix<f64, 2, 2>;
#[cfg(test)]
pub type M52 = nalgebra::SMatrix<f64, 5, 2>;

/// The (ω, a) acting during step t.
#[inline]
pub fn controls_at(u: &Controls, t: usize) -> [f64; 2] {
    let k = segment_of(t);
    [u[2 * k], u[2 * k + 1]]
}

/// Jacobians of the semi-implicit Euler step.
#[cfg(test)]
pub fn step_jacobians(s: &State, u: [f64; 2]) -> (M5, M52) {
    step_jacobians_cached(&step(s, u[0], u[1]).1)
}

/// Jacobians of the semi-implicit Euler step from the values its forward
/// evaluation kept (dense; the solver uses [`sparse_jacobians`]).
#[cfg(test)]
pub fn step_jacobians_cached(c: &StepCache) -> (M5, M52) {
    let (v, tan_s, sin_h, cos_h) = (c.v_new, c.tan_s, c.sin_h, c.cos_h);
    let sec2 = 1.0 + tan_s * tan_s;
    // Partial derivatives of h' with respect to (h, v, s) and (ω, a).
    let dh_dv = DT * tan_s / WHEELBASE;
    let dh_ds = DT * v * sec2 / WHEELBASE;
    let mut fx = M5::identity();
    let mut fu = M52::zeros();
    // steer' and v'.
    fu[(S, 0)] = DT;
    fu[(V, 1)] = DT;
    // h'.
    fx[(H, V)] = dh_dv;
    fx[(H, S)] = dh_ds;
    fu[(H, 0)] = dh_ds * DT;
    fu[(H, 1)] = dh_dv * DT;
    // x' = x + dt v' cos h', y' = y + dt v' sin h'.
    let rows = [
        (X, DT * cos_h, -DT * v * sin_h),
        (Y, DT * sin_h, DT * v * cos_h),
    ];
    for (r, d_dv, d_dh) in rows {
        fx[(r, H)] = d_dh;
        fx[(r, V)] = d_dv + d_dh * dh_dv;
        fx[(r, S)] = d_dh * dh_ds;
        fu[(r, 0)] = d_dh * dh_ds * DT;
        fu[(r, 1)] = (d_dv + d_dh * dh_dv) * DT;
    }
    (fx, fu)
}

/// The step's Jacobians in sparse form: f_x = I + N, where N has eight
/// nonzeros (rows x, y, h), and f_u, whose s and v rows are dt·e₀ and
/// dt·e₁ and whose x, y, h rows are dense. The pattern is fixed, so the
/// products with them (here, and the solver's second-order ones) are
/// written out with constant indices.
pub struct SparseJacobians {
    /// N: (x, h), (x, v), (x, s), (y, h), (y, v), (y, s), (h, v), (h, s).
    xh: f64,
    xv: f64,
    xs: f64,
    yh: f64,
    yv: f64,
    ys: f64,
    hv: f64,
    hs: f64,
    /// f_u's rows x, y, h: (ω, a).
    xw: f64,
    xa: f64,
    yw: f64,
    ya: f64,
    hw: f64,
    ha: f64,
}

/// The step's Jacobians from the values its forward evaluation kept.
#[inline]
pub fn sparse_jacobians(c: &StepCache) -> SparseJacobians {
    let (v, tan_s, sin_h, cos_h) = (c.v_new, c.tan_s, c.sin_h, c.cos_h);
    let sec2 = 1.0 + tan_s * tan_s;
    let dh_dv = DT * tan_s / WHEELBASE;
    let dh_ds = DT * v * sec2 / WHEELBASE;
    let (xv, xh) = (DT * cos_h, -DT * v * sin_h);
    let (yv, yh) = (DT * sin_h, DT * v * cos_h);
    SparseJacobians {
        xh,
        xv: xv + xh * dh_dv,
        xs: xh * dh_ds,
        yh,
        yv: yv + yh * dh_dv,
        ys: yh * dh_ds,
        hv: dh_dv,
        hs: dh_ds,
        xw: xh * dh_ds * DT,
        xa: (xv + xh * dh_dv) * DT,
        yw: yh * dh_ds * DT,
        ya: (yv + yh * dh_dv) * DT,
        hw: dh_ds * DT,
        ha: dh_dv * DT,
    }
}

impl SparseJacobians {
    /// f_xᵀ w for a 5-vector w (also a row of M times f_x).
    #[inline(always)]
    pub fn fx_t(&self, w: [f64; 5]) -> [f64; 5] {
        [
            w[X],
            w[Y],
            w[H] + self.xh * w[X] + self.yh * w[Y],
            w[V] + self.xv * w[X] + self.yv * w[Y] + self.hv * w[H],
            w[S] + self.xs * w[X] + self.ys * w[Y] + self.hs * w[H],
        ]
    }

    /// f_uᵀ w for a 5-vector w.
    #[inline(always)]
    pub fn fu_t(&self, w: [f64; 5]) -> [f64; 2] {
        [
            self.xw * w[X] + self.yw * w[Y] + self.hw * w[H] + DT * w[S],
            self.xa * w[X] + self.ya * w[Y] + self.ha * w[H] + DT * w[V],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_controls_drive_straight_at_constant_speed() {
        let s = rollout(&[0.0; N_VARS]);
        let last = s[STEPS];
        assert!(last[X].abs() < 1e-9);
        assert!((last[Y] - START_SPEED * DT * STEPS as f64).abs() < 1e-9);
        assert_eq!(last[V], START_SPEED);
    }

    #[test]
    fn negative_steering_turns_right() {
        let u = controls_from_fn(|k| if k == 0 { (-0.2, 0.0) } else { (0.0, 0.0) });
        let s = rollout(&u);
        assert!(s[STEPS][X] > 1.0, "x = {}", s[STEPS][X]);
        assert!(s[STEPS][H] < START_HEADING);
    }

    #[test]
    fn dynamics_jacobians_match_finite_differences() {
        let s = [1.0, 5.0, 1.45, 42.0, 0.05];
        let u = [0.1, -3.0];
        let (fx, fu) = step_jacobians(&s, u);
        for i in 0..5 {
            let h = 1e-6;
            let mut up = s;
            let mut dn = s;
            up[i] += h;
            dn[i] -= h;
            let a = step(&up, u[0], u[1]).0;
            let b = step(&dn, u[0], u[1]).0;
            for r in 0..5 {
                let fd = (a[r] - b[r]) / (2.0 * h);
                assert!(
                    (fd - fx[(r, i)]).abs() < 1e-6,
                    "fx[{r},{i}] {} vs {fd}",
                    fx[(r, i)]
                );
            }
        }
        for i in 0..2 {
            let h = 1e-6;
            let mut up = u;
            let mut dn = u;
            up[i] += h;
            dn[i] -= h;
            let a = step(&s, up[0], up[1]).0;
            let b = step(&s, dn[0], dn[1]).0;
            for r in 0..5 {
                let fd = (a[r] - b[r]) / (2.0 * h);
                assert!(
                    (fd - fu[(r, i)]).abs() < 1e-6,
                    "fu[{r},{i}] {} vs {fd}",
                    fu[(r, i)]
                );
            }
        }
    }
}
