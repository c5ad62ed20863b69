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

/// Given the gradient `a` of the cost with respect to the state after a
/// step, returns the gradient with respect to the state before it and the
/// gradient with respect to the step's (ω, a).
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
