//! The optimizer's seeds: open-loop controls covering every strategy (keep
//! the lane, change left or right; brake, hold or speed up). Built from the
//! dynamics' control layout only, so that the objective's and the solver's
//! tests can start from them without importing the optimizer.

use super::dynamics::Controls;
use super::params::N_VARS;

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
