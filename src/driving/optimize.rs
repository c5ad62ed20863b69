//! The trajectory optimizer: L-BFGS over unconstrained variables z, with the
//! controls u = u_max·tanh(z) so the control bounds hold exactly; the state
//! constraints (road, steering angle, speed) are exterior penalties in the
//! cost and checked afterwards. Seeds cover every strategy (keep the lane,
//! change left or right; brake, hold or speed up).

use nalgebra::{SMatrix, SVector};

use super::dynamics::{Controls, controls_from_fn};
use super::features::Problem;
use super::params::{MAX_ACCEL, MAX_STEER_RATE, N_VARS, SEGMENTS};

/// Settings of one solve.
#[derive(Debug, Clone, Copy)]
pub struct SolverSettings {
    /// Projected-Newton iterations at most.
    pub max_iterations: usize,
    /// Stop when the projected gradient's largest entry falls below this.
    pub gradient_tolerance: f64,
    /// Stop when two iterations in a row improve the cost by less than this,
    /// relatively.
    pub cost_tolerance: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            max_iterations: 60,
            gradient_tolerance: 1e-9,
            cost_tolerance: 1e-12,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Solution {
    pub controls: Controls,
    pub cost: f64,
    pub iterations: usize,
    pub evaluations: usize,
}

/// Bounds of (steering rate, acceleration).
const BOUND: [f64; 2] = [MAX_STEER_RATE, MAX_ACCEL];

#[inline]
fn bound(i: usize) -> f64 {
    BOUND[i % 2]
}

fn project(u: &mut Controls) {
    for (i, v) in u.iter_mut().enumerate() {
        *v = v.clamp(-bound(i), bound(i));
    }
}

/// Largest entry of the projected gradient u − P(u − g).
fn projected_gradient_norm(u: &Controls, g: &Controls) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..N_VARS {
        let p = (u[i] - g[i]).clamp(-bound(i), bound(i));
        worst = worst.max((u[i] - p).abs());
    }
    worst
}

/// Minimises the problem's cost over the control box by a projected
/// Levenberg–Marquardt (trust-region) Newton method: Newton steps on the free
/// variables with a finite-difference Hessian of the analytic gradient,
/// damped by μ·I where μ adapts to the ratio of actual to predicted
/// decrease; variables at an active bound are held there and every step is
/// projected onto the box. The problem is badly conditioned (the lateral
/// controls act through a triple integration), nonconvex, and its optima are
/// often bang-bang, which defeats quasi-Newton methods and smooth
/// reparameterisations alike.
pub fn solve(p: &Problem, start: &Controls, settings: &SolverSettings) -> Solution {
    let mut u = *start;
    project(&mut u);
    let mut g = [0.0; N_VARS];
    let mut f = p.cost_and_gradient(&u, &mut g);
    let mut evaluations = 1;
    let mut iterations = 0;
    let mut small = 0;
    let mut mu: f64 = -1.0; // set from the first Hessian
    let mut hess = hessian(p, &u, &g, &mut evaluations);
    while iterations < settings.max_iterations {
        if projected_gradient_norm(&u, &g) < settings.gradient_tolerance {
            break;
        }
        iterations += 1;
        let eps = 1e-9;
        let active: [bool; N_VARS] = std::array::from_fn(|i| {
            (u[i] <= -bound(i) + eps && g[i] > 0.0) || (u[i] >= bound(i) - eps && g[i] < 0.0)
        });
        let mut h = hess;
        for i in 0..N_VARS {
            for j in 0..N_VARS {
                if active[i] || active[j] {
                    h[(i, j)] = if i == j { 1.0 } else { 0.0 };
                }
            }
        }
        let scale = (0..N_VARS).map(|i| h[(i, i)].abs()).fold(1e-12, f64::max);
        if mu < 0.0 {
            mu = 1e-3;
        }
        let rhs = SVector::<f64, N_VARS>::from_fn(|i, _| if active[i] { 0.0 } else { -g[i] });
        // Marquardt scaling: damping proportional to the diagonal, so that
        // weakly curved directions (acceleration under small weights) are
        // held back as much as stiff ones (steering).
        let diag = SMatrix::<f64, N_VARS, N_VARS>::from_diagonal(&SVector::<f64, N_VARS>::from_fn(
            |i, _| h[(i, i)].abs().max(1e-9 * scale),
        ));
        let mut accepted = false;
        for _ in 0..30 {
            let m = h + diag * mu;
            let Some(ch) = m.cholesky() else {
                mu = (mu * 4.0).max(1e-9);
                continue;
            };
            let dv = ch.solve(&rhs);
            let mut un = u;
            for i in 0..N_VARS {
                un[i] += dv[i];
            }
            project(&mut un);
            let delta = SVector::<f64, N_VARS>::from_fn(|i, _| un[i] - u[i]);
            let gvec = SVector::<f64, N_VARS>::from_row_slice(&g);
            // Predicted decrease of the quadratic model along the projected step.
            let predicted = -(gvec.dot(&delta) + 0.5 * delta.dot(&(hess * delta)));
            let mut gn = [0.0; N_VARS];
            let fn_ = p.cost_and_gradient(&un, &mut gn);
            evaluations += 1;
            let actual = f - fn_;
            let ratio = if predicted > 0.0 { actual / predicted } else { -1.0 };
            if std::env::var("EXEMPLAR_TRACE").is_ok() { eprintln!("it {iterations} f {f:.8} pred {predicted:.3e} act {actual:.3e} ratio {ratio:.3} mu {mu:.3e} scale {scale:.3e} active {}", active.iter().filter(|a| **a).count()); }
            if actual > 0.0 && ratio > 1e-4 {
                if ratio > 0.75 {
                    mu = (mu / 4.0).max(1e-12);
                } else if ratio < 0.25 {
                    mu *= 2.0;
                }
                if actual <= settings.cost_tolerance * (1.0 + fn_.abs()) {
                    small += 1;
                } else {
                    small = 0;
                }
                u = un;
                f = fn_;
                g = gn;
                accepted = true;
                break;
            }
            mu = (mu * 4.0).max(1e-9);
        }
        if !accepted || small >= 2 {
            break;
        }
        hess = hessian(p, &u, &g, &mut evaluations);
    }
    Solution {
        controls: u,
        cost: f,
        iterations,
        evaluations,
    }
}

/// Forward-difference Hessian of the analytic gradient, symmetrised.
fn hessian(
    p: &Problem,
    u: &Controls,
    g: &Controls,
    evaluations: &mut usize,
) -> SMatrix<f64, N_VARS, N_VARS> {
    let mut h = SMatrix::<f64, N_VARS, N_VARS>::zeros();
    for i in 0..N_VARS {
        let step = 1e-7 * bound(i);
        let mut ui = *u;
        ui[i] += step;
        let mut gi = [0.0; N_VARS];
        p.cost_and_gradient(&ui, &mut gi);
        *evaluations += 1;
        for j in 0..N_VARS {
            h[(j, i)] = (gi[j] - g[j]) / step;
        }
    }
    (h + h.transpose()) * 0.5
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

/// Open-loop controls that change one lane (about 12 units) in ~1.5 s,
/// starting at segment `start`, with a constant acceleration.
pub fn seed(lateral: Lateral, accel: f64, start: usize) -> Controls {
    let sign = match lateral {
        Lateral::Keep => 0.0,
        Lateral::Left => 1.0,
        Lateral::Right => -1.0,
    };
    // Steering-rate pulses +r, −r, −r, +r over four half-second segments
    // give a heading bump and return the steering angle to zero.
    let r = 0.16;
    controls_from_fn(|k| {
        let w = if k >= start && k < start + 4 {
            let phase = k - start;
            if phase == 0 || phase == 3 { r } else { -r }
        } else {
            0.0
        };
        (sign * w, accel)
    })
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
    debug_assert!(seeds.iter().all(|s| s.len() == 2 * SEGMENTS));
    seeds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::dynamics::rollout;
    use crate::driving::env::Goal;
    use crate::driving::params::{LANE_WIDTH, STEPS};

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
        let p = Problem {
            goal: Goal::MergeRight,
            weights: [-64.0, -0.1 / 100.0, -1.0 / 5e4, -0.1 / 10.0, -0.5 / 5000.0],
            other: None,
        };
        let start = seed(Lateral::Keep, 0.0, 0);
        let before = p.cost(&start);
        let sol = solve(&p, &start, &SolverSettings::default());
        assert!(sol.cost < 0.5 * before, "{} vs {before}", sol.cost);
        let s = rollout(&sol.controls);
        assert!(s[STEPS][0] > 0.8 * LANE_WIDTH, "x_T = {}", s[STEPS][0]);
    }
}
