//! Bicycle dynamics (paper eq. 5, read with its text: u1 is the steering
//! rate, u2 the acceleration), integrated by semi-implicit Euler with
//! piecewise-constant controls. Also the adjoint of one step, for the
//! optimizer's analytic gradients.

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

/// sin and cos of a small argument |d| ≤ 0.8 by their Taylor series to
/// degree 19/18 (truncation below 2·10⁻¹⁹, under half an ulp of the result),
/// evaluated by Horner's rule in d² with the coefficients folded at compile
/// time (a chain of divisions would cost more than libm).
#[inline]
fn small_sin_cos(d: f64) -> (f64, f64) {
    // (−1)ᵏ/(2k+1)! and (−1)ᵏ/(2k)! for k = 1..=9.
    const SIN: [f64; 9] = {
        let mut c = [0.0; 9];
        let mut f = 1.0; // (2k+1)!
        let mut k = 1;
        while k <= 9 {
            f *= (2 * k) as f64 * (2 * k + 1) as f64;
            c[k - 1] = if k % 2 == 1 { -1.0 / f } else { 1.0 / f };
            k += 1;
        }
        c
    };
    const COS: [f64; 9] = {
        let mut c = [0.0; 9];
        let mut f = 1.0; // (2k)!
        let mut k = 1;
        while k <= 9 {
            f *= (2 * k - 1) as f64 * (2 * k) as f64;
            c[k - 1] = if k % 2 == 1 { -1.0 / f } else { 1.0 / f };
            k += 1;
        }
        c
    };
    let z = d * d;
    let mut ps = SIN[8];
    let mut pc = COS[8];
    for k in (0..8).rev() {
        ps = ps * z + SIN[k];
        pc = pc * z + COS[k];
    }
    (d + d * z * ps, 1.0 + z * pc)
}

/// π/2 in two parts (Cody–Waite): `FRAC_PI_2` and the rest.
const HALF_PI_HI: f64 = std::f64::consts::FRAC_PI_2;
const HALF_PI_LO: f64 = 6.123_233_995_736_766e-17;

/// (sin h, cos h). The car's heading stays near π/2 (driving up the road),
/// where this reduces to a short series about π/2; elsewhere it is libm's.
/// Agrees with libm to within a few ulps (tested); the precompute spends a
/// quarter of its time here, and this is about three times faster.
#[inline]
pub fn heading_sin_cos(h: f64) -> (f64, f64) {
    let d = (h - HALF_PI_HI) - HALF_PI_LO;
    if d.abs() <= 0.8 {
        let (sd, cd) = small_sin_cos(d);
        (cd, -sd)
    } else {
        h.sin_cos()
    }
}

/// tan of the steering angle, which stays within ±0.2 rad (plus what the
/// penalty allows): the series quotient near 0, libm's elsewhere.
#[inline]
pub fn steer_tan(s: f64) -> f64 {
    if s.abs() <= 0.8 {
        let (sn, cs) = small_sin_cos(s);
        sn / cs
    } else {
        s.tan()
    }
}

#[inline]
pub fn step(s: &State, omega: f64, accel: f64) -> (State, StepCache) {
    let steer = s[S] + DT * omega;
    let v = s[V] + DT * accel;
    let tan_s = steer_tan(steer);
    let h = s[H] + DT * v * tan_s / WHEELBASE;
    let (sin_h, cos_h) = heading_sin_cos(h);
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

/// Given the gradient `a` of the cost with respect to the state after a
/// step, returns the gradient with respect to the state before it and the
/// gradient with respect to the step's (ω, a).
#[inline]
pub fn step_adjoint(a: &State, c: &StepCache) -> (State, [f64; 2]) {
    let v = c.v_new;
    let gh = a[H] - a[X] * DT * v * c.sin_h + a[Y] * DT * v * c.cos_h;
    let gv = a[V] + a[X] * DT * c.cos_h + a[Y] * DT * c.sin_h + gh * DT * c.tan_s / WHEELBASE;
    let gs = a[S] + gh * DT * v * (1.0 + c.tan_s * c.tan_s) / WHEELBASE;
    ([a[X], a[Y], gh, gv, gs], [gs * DT, gv * DT])
}

/// Rolls the controls out from the initial state.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_trigonometry_agrees_with_libm() {
        // Relative to the size of the result, within a few ulps.
        let mut worst: f64 = 0.0;
        for i in -20_000..=20_000 {
            let h = START_HEADING + i as f64 * 1e-4 + 1e-7;
            let (s, c) = heading_sin_cos(h);
            let (sl, cl) = h.sin_cos();
            worst = worst.max((s - sl).abs() / (1e-300 + sl.abs()));
            worst = worst.max((c - cl).abs() / (1e-300 + cl.abs()));
            let a = i as f64 * 4e-5;
            let t = steer_tan(a);
            worst = worst.max((t - a.tan()).abs() / (1e-300 + a.tan().abs()));
        }
        assert!(worst < 8.0 * f64::EPSILON, "worst relative error {worst:e}");
        // Far from the series' range the libm path is taken.
        assert_eq!(heading_sin_cos(-1.0), (-1.0f64).sin_cos());
        assert_eq!(steer_tan(1.2), 1.2f64.tan());
        // Exactly at π/2, cos is the tiny true value, not 0 or its negative.
        let (_, c) = heading_sin_cos(START_HEADING);
        assert_eq!(c, START_HEADING.cos());
    }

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
}
