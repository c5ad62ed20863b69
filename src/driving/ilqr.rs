//! Control-limited iterative LQR (Tassa, Mansard & Todorov 2014) for one
//! trajectory problem: per-step controls, the exact first derivatives of the
//! dynamics ([`dynamics::SparseJacobians`]), the exact first and second
//! derivatives of every stage cost ([`super::objective`]), a box QP for the
//! control bounds in the backward pass, and a line search with
//! Levenberg–Marquardt regularisation. The solver only: what it minimises
//! is the objective module's.

use super::dynamics::{self, Controls, M2, M5, SparseJacobians, State, V2, V5, controls_at};
use super::objective::{
    Caches, CostFloor, Problem, control_cost, rollout_cost, state_cost_with, state_derivatives,
};
use super::params::{MAX_ACCEL, MAX_STEER_RATE, STEPS};

/// A feedback gain: controls (2) by state (5).
type M25 = nalgebra::SMatrix<f64, 2, 5>;

const ALPHAS: [f64; 8] = [1.0, 0.5, 0.25, 0.1, 0.03, 0.01, 0.003, 0.001];
const LO: [f64; 2] = [-MAX_STEER_RATE, -MAX_ACCEL];
const HI: [f64; 2] = [MAX_STEER_RATE, MAX_ACCEL];

/// Settings of one solve.
#[derive(Debug, Clone, Copy)]
pub struct IlqrSettings {
    pub max_iterations: usize,
    /// Stop when an iteration improves the cost by less than this, relatively.
    pub tolerance: f64,
    /// A cost the solve is meant to beat. From the third iteration on, the
    /// solve is abandoned once it could not get below this within
    /// `max_iterations` at the average pace of its iterations so far (a
    /// converging solve slows down, so the projection is optimistic and
    /// abandons only hopeless solves).
    pub target: Option<f64>,
}

impl Default for IlqrSettings {
    fn default() -> Self {
        IlqrSettings {
            max_iterations: 100,
            tolerance: 1e-10,
            target: None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct IlqrSolution {
    pub controls: Controls,
    pub cost: f64,
    pub iterations: usize,
    pub rollouts: usize,
    /// Line-search rollouts stopped part-way because the step was already
    /// sure to be rejected ([`CostFloor`]).
    pub cut_short: usize,
    /// Stopped early because it could not have reached its target.
    pub abandoned: bool,
}

/// The products of the backward pass, exploiting the sparsity:
/// (f_xᵀ v, f_uᵀ v, f_xᵀ V f_x, f_uᵀ V f_u, f_uᵀ V f_x).
#[inline(always)]
fn sparse_products(j: &SparseJacobians, vx: &V5, vxx: &M5) -> (V5, V2, M5, M2, M25) {
    use std::array::from_fn;
    // V's columns (V is symmetric, so they are also its rows).
    let v: [[f64; 5]; 5] = from_fn(|c| from_fn(|r| vxx[(r, c)]));
    let fx_v = j.fx_t(from_fn(|i| vx[i]));
    let fu_v = j.fu_t(from_fn(|i| vx[i]));
    // Row r of V f_x is f_xᵀ applied to row r of V; the columns of V f_x,
    // each through f_xᵀ again, are the columns of f_xᵀ V f_x.
    let a_rows: [[f64; 5]; 5] = from_fn(|r| j.fx_t(v[r]));
    let q_cols: [[f64; 5]; 5] = from_fn(|c| j.fx_t(from_fn(|r| a_rows[r][c])));
    let q_xx = M5::from_fn(|r, c| q_cols[c][r]);
    // B = f_uᵀ V: its column c is f_uᵀ (column c of V).
    let b_cols: [[f64; 2]; 5] = from_fn(|c| j.fu_t(v[c]));
    let b_row = |a: usize| -> [f64; 5] { from_fn(|c| b_cols[c][a]) };
    let (b0, b1) = (b_row(0), b_row(1));
    // B f_u and B f_x, row by row.
    let (u0, u1) = (j.fu_t(b0), j.fu_t(b1));
    let (x0, x1) = (j.fx_t(b0), j.fx_t(b1));
    (
        V5::from(fx_v),
        V2::from(fu_v),
        q_xx,
        M2::new(u0[0], u0[1], u1[0], u1[1]),
        M25::from_fn(|r, c| if r == 0 { x0[c] } else { x1[c] }),
    )
}

/// Minimises 0.5 dᵀQd + qᵀd over lo ≤ d ≤ hi for 2-D d, exactly, by
/// enumerating the active sets. Returns d and which components are free.
#[inline(always)]
fn box_qp(q_uu: &M2, q_inv: &M2, q_u: &V2, lo: [f64; 2], hi: [f64; 2]) -> (V2, [bool; 2]) {
    let obj = |d: &V2| 0.5 * d.dot(&(q_uu * d)) + q_u.dot(d);
    let inside = |d: &V2| (0..2).all(|i| d[i] >= lo[i] - 1e-12 && d[i] <= hi[i] + 1e-12);
    let mut best: Option<(f64, V2, [bool; 2])> = None;
    let consider = |d: V2, free: [bool; 2], best: &mut Option<(f64, V2, [bool; 2])>| {
        if inside(&d) {
            let o = obj(&d);
            if best.as_ref().is_none_or(|b| o < b.0) {
                *best = Some((o, d, free));
            }
        }
    };
    {
        // The unconstrained minimum of a convex QP is optimal when feasible.
        let d = -(q_inv * q_u);
        if inside(&d) {
            return (d, [true, true]);
        }
        consider(d, [true, true], &mut best);
    }
    for fixed in 0..2 {
        let free = 1 - fixed;
        for val in [lo[fixed], hi[fixed]] {
            let qff = q_uu[(free, free)];
            if qff > 0.0 {
                let mut d = V2::zeros();
                d[fixed] = val;
                d[free] =
                    (-(q_u[free] + q_uu[(free, fixed)] * val) / qff).clamp(lo[free], hi[free]);
                let mut f = [false; 2];
                f[free] = d[free] > lo[free] && d[free] < hi[free];
                consider(d, f, &mut best);
            }
        }
    }
    for a in [lo[0], hi[0]] {
        for b in [lo[1], hi[1]] {
            consider(V2::new(a, b), [false, false], &mut best);
        }
    }
    let (_, d, free) = best.expect("the corners are always inside");
    (d, free)
}

/// The backward pass: feedforward and feedback gains into `k_ff`, `k_fb`,
/// and the expected decrease's linear and quadratic parts, or None when a
/// regularised Q_uu is not positive definite.
#[inline(always)]
fn backward(
    p: &Problem,
    u: &Controls,
    states: &[State; STEPS + 1],
    caches: &Caches,
    lambda: f64,
    k_ff: &mut [V2; STEPS],
    k_fb: &mut [M25; STEPS],
) -> Option<(f64, f64)> {
    let (mut vx, mut vxx) = state_derivatives(p, STEPS, states, caches);
    let mut expected = (0.0, 0.0);
    for t in (0..STEPS).rev() {
        let ut = controls_at(u, t);
        let jac = dynamics::sparse_jacobians(&caches[t]);
        let (_, lu, luu) = control_cost(p, t, ut);
        let (lx, lxx) = state_derivatives(p, t, states, caches);
        let (fx_v, fu_v, fx_vxx_fx, fu_vxx_fu, fu_vxx_fx) = sparse_products(&jac, &vx, &vxx);
        let qx = lx + fx_v;
        let qu = lu + fu_v;
        let qxx = lxx + fx_vxx_fx;
        let quu = luu + fu_vxx_fu;
        let qux = fu_vxx_fx;
        let quu_reg = quu + M2::identity() * lambda * (1.0 + quu.diagonal().abs().max());
        // Positive definite 2×2: a > 0 and det > 0; its inverse in closed form.
        let det = quu_reg[(0, 0)] * quu_reg[(1, 1)] - quu_reg[(0, 1)] * quu_reg[(1, 0)];
        if !(quu_reg[(0, 0)] > 0.0 && det > 0.0) {
            return None;
        }
        let quu_inv = M2::new(
            quu_reg[(1, 1)] / det,
            -quu_reg[(0, 1)] / det,
            -quu_reg[(1, 0)] / det,
            quu_reg[(0, 0)] / det,
        );
        let lo = [LO[0] - ut[0], LO[1] - ut[1]];
        let hi = [HI[0] - ut[0], HI[1] - ut[1]];
        let (kk, free) = box_qp(&quu_reg, &quu_inv, &qu, lo, hi);
        let mut big_k = M25::zeros();
        if free[0] && free[1] {
            big_k = -(quu_inv * qux);
        } else {
            for i in 0..2 {
                if free[i] && quu_reg[(i, i)] > 0.0 {
                    for j in 0..5 {
                        big_k[(i, j)] = -qux[(i, j)] / quu_reg[(i, i)];
                    }
                }
            }
        }
        k_ff[t] = kk;
        k_fb[t] = big_k;
        expected.0 += kk.dot(&qu);
        expected.1 += 0.5 * kk.dot(&(quu * kk));
        // V_x = Q_x + Kᵀ(Q_uu k + Q_u) + Q_uxᵀ k and, with T = Q_uu K + Q_ux,
        // V_xx = Q_xx + Kᵀ T + Q_uxᵀ K (symmetrised).
        let w = quu * kk + qu;
        let tm = quu * big_k + qux;
        for i in 0..5 {
            vx[i] = qx[i]
                + big_k[(0, i)] * w[0]
                + big_k[(1, i)] * w[1]
                + qux[(0, i)] * kk[0]
                + qux[(1, i)] * kk[1];
        }
        for i in 0..5 {
            for j in i..5 {
                let a = qxx[(i, j)]
                    + big_k[(0, i)] * tm[(0, j)]
                    + big_k[(1, i)] * tm[(1, j)]
                    + qux[(0, i)] * big_k[(0, j)]
                    + qux[(1, i)] * big_k[(1, j)];
                let b = qxx[(j, i)]
                    + big_k[(0, j)] * tm[(0, i)]
                    + big_k[(1, j)] * tm[(1, i)]
                    + qux[(0, j)] * big_k[(0, i)]
                    + qux[(1, j)] * big_k[(1, i)];
                let m = 0.5 * (a + b);
                vxx[(i, j)] = m;
                vxx[(j, i)] = m;
            }
        }
    }
    Some(expected)
}

/// Solves the problem from the given controls (one pair per step).
///
/// On an x86-64 CPU with AVX2 and FMA (about every one since 2015) the
/// solver runs as code compiled for them, found at run time so that the
/// binary still runs everywhere (the figures: docs/history.md, "After
/// version 12: the same domain to the bit"). The results are the same to
/// the bit either way (Rust never fuses a multiply and an add unless told
/// to, and the vectorised loops keep the order of every sum), so the
/// domain does not depend on the machine; a test compares the two builds.
pub fn solve(p: &Problem, start: &Controls, settings: &IlqrSettings) -> IlqrSolution {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has the features the function is compiled for.
        #[allow(unsafe_code)]
        return unsafe { solve_avx2(p, start, settings) };
    }
    solve_here::<true>(p, start, settings)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn solve_avx2(p: &Problem, start: &Controls, settings: &IlqrSettings) -> IlqrSolution {
    solve_here::<true>(p, start, settings)
}

/// A rollout of the solve: the controls, the states they lead to and each
/// step's cache (for the Jacobians).
#[derive(Clone, Copy)]
struct Rollout {
    u: Controls,
    states: [State; STEPS + 1],
    caches: Caches,
}

/// The backward pass's control law: per step, the feedforward and feedback
/// gains.
struct Gains {
    k_ff: [V2; STEPS],
    k_fb: [M25; STEPS],
}

impl Gains {
    #[inline(always)]
    fn zeros() -> Self {
        Gains {
            k_ff: [V2::zeros(); STEPS],
            k_fb: [M25::zeros(); STEPS],
        }
    }
}

/// What a solve counts for its [`IlqrSolution`].
#[derive(Clone, Copy)]
struct Counts {
    iterations: usize,
    rollouts: usize,
    cut_short: usize,
}

impl Counts {
    /// The solution of a solve stopped at `now` with these counts.
    #[inline(always)]
    fn solution(self, now: &Rollout, cost: f64, abandoned: bool) -> IlqrSolution {
        IlqrSolution {
            controls: now.u,
            cost,
            iterations: self.iterations,
            rollouts: self.rollouts,
            cut_short: self.cut_short,
            abandoned,
        }
    }
}

/// The start clamped to the control bounds, rolled out, with its cost.
#[inline(always)]
fn start_rollout(p: &Problem, start: &Controls) -> (Rollout, f64) {
    let mut u = *start;
    for (i, v) in u.iter_mut().enumerate() {
        *v = v.clamp(LO[i % 2], HI[i % 2]);
    }
    let (states, caches, cost) = rollout_cost(p, &u);
    (Rollout { u, states, caches }, cost)
}

/// Whether a solve with a target cannot reach it any more (see
/// [`IlqrSettings::target`]): checked from the third iteration on.
#[inline(always)]
fn out_of_reach(settings: &IlqrSettings, iterations: usize, start_cost: f64, cost: f64) -> bool {
    if let Some(target) = settings.target
        && iterations >= 3
        && cost > target
    {
        let pace = (start_cost - cost) / iterations as f64;
        return cost - pace * (settings.max_iterations - iterations) as f64 > target;
    }
    false
}

/// The backward pass, raising the regularisation `lambda` until it
/// succeeds; None once λ passes 1e10.
#[inline(always)]
fn regularised_backward(
    p: &Problem,
    now: &Rollout,
    lambda: &mut f64,
    gains: &mut Gains,
) -> Option<(f64, f64)> {
    loop {
        match backward(
            p,
            &now.u,
            &now.states,
            &now.caches,
            *lambda,
            &mut gains.k_ff,
            &mut gains.k_fb,
        ) {
            Some(e) => return Some(e),
            None => {
                *lambda = (*lambda * 10.0).max(1e-6);
                if *lambda > 1e10 {
                    return None;
                }
            }
        }
    }
}

/// The line search's acceptance test: a step is taken when it lowers the
/// cost by a share of what the model predicted.
#[inline(always)]
fn accepts(actual: f64, predicted: f64) -> bool {
    actual > 0.0 && (predicted <= 0.0 || actual / predicted > 1e-4)
}

/// A decrease at or below which [`accepts`] fails for sure. The test is
/// monotone in the new cost (each of its operations is), so a lower bound
/// on the new cost that fails it rejects the step. A decrease of at most
/// this fails it for sure (a hair under 1e-4 of the prediction, so that
/// the rounded division cannot reach 1e-4), without a division.
#[inline(always)]
fn sure_to_fail(predicted: f64) -> f64 {
    if predicted > 0.0 {
        predicted * (1e-4 * (1.0 - 1e-12))
    } else {
        0.0
    }
}

/// λ after a step of `ALPHAS[ai]` is accepted. A full or half step: trust
/// the model more. A step of a tenth or less: the model overreached, so
/// regularise more (lowering λ there, as before, made the next step
/// overreach again: 20 % more rollouts for the same iterations).
#[inline(always)]
fn lambda_after_step(ai: usize, lambda: f64) -> f64 {
    if ai < 3 {
        (lambda / 3.0).max(1e-9)
    } else {
        (lambda * 3.0).max(1e-6)
    }
}

/// The line search's early rejection of one trial: the cost it must lower
/// and the decrease at or below which the step fails for sure.
struct EarlyRejection<'a> {
    floor: &'a CostFloor,
    cost: f64,
    sure_to_fail: f64,
}

impl EarlyRejection<'_> {
    /// Rejected already if even the least the rest can add leaves too small
    /// a decrease: the rest is not rolled out (about a third of each
    /// rejected rollout; the outcome is the same to the bit). The margin is
    /// far above the rounding of the sums still to come, which cannot take
    /// the total below it. `cn` is the cost up to state `t + 1`, `st`.
    #[inline(always)]
    fn rejects(&self, t: usize, st: &State, cn: f64) -> bool {
        let rest = self.floor.rest(t + 1, st);
        let least = cn + rest - CostFloor::MARGIN * (cn.abs() + rest.abs() + 1.0);
        self.cost - least <= self.sure_to_fail
    }
}

/// One trial of the line search: the step of length `alpha` from `now`
/// under `gains`, rolled out into `trial`; its cost, or None when the
/// early rejection stopped it part-way.
#[inline(always)]
fn trial_rollout(
    p: &Problem,
    now: &Rollout,
    gains: &Gains,
    alpha: f64,
    early: Option<EarlyRejection<'_>>,
    trial: &mut Rollout,
) -> Option<f64> {
    let mut cn = 0.0;
    for t in 0..STEPS {
        let dx = V5::from_fn(|i, _| trial.states[t][i] - now.states[t][i]);
        let du = gains.k_ff[t] * alpha + gains.k_fb[t] * dx;
        let ut = controls_at(&now.u, t);
        let unt = [
            (ut[0] + du[0]).clamp(LO[0], HI[0]),
            (ut[1] + du[1]).clamp(LO[1], HI[1]),
        ];
        let k = dynamics::segment_of(t);
        trial.u[2 * k] = unt[0];
        trial.u[2 * k + 1] = unt[1];
        cn += control_cost(p, t, unt).0;
        let (st, sc) = dynamics::step(&trial.states[t], unt[0], unt[1]);
        trial.states[t + 1] = st;
        trial.caches[t] = sc;
        cn += state_cost_with(p, t + 1, &st, (sc.sin_h, sc.cos_h), None);
        if let Some(early) = &early
            && early.rejects(t, &st, cn)
        {
            return None;
        }
    }
    Some(cn)
}

/// [`solve`], compiled for whatever its caller is compiled for. With
/// `EARLY_REJECTION`, a line-search rollout stops as soon as its step is
/// sure to be rejected; the solution is the same to the bit without it (a
/// test compares them).
#[inline(always)]
fn solve_here<const EARLY_REJECTION: bool>(
    p: &Problem,
    start: &Controls,
    settings: &IlqrSettings,
) -> IlqrSolution {
    assert_eq!(
        super::params::STEPS_PER_SEGMENT,
        1,
        "iLQR works with per-step controls"
    );
    let (mut now, mut cost) = start_rollout(p, start);
    let start_cost = cost;
    let mut counts = Counts {
        iterations: 0,
        rollouts: 1,
        cut_short: 0,
    };
    let mut lambda = 1e-6;
    let mut last_alpha: usize = 0;
    let mut gains = Gains::zeros();
    let floor = if EARLY_REJECTION {
        CostFloor::of(p)
    } else {
        None
    };
    // The line search's trial: every trial rollout writes each of its
    // controls, states and steps (the controls are per step).
    let mut trial = now;
    while counts.iterations < settings.max_iterations {
        if out_of_reach(settings, counts.iterations, start_cost, cost) {
            return counts.solution(&now, cost, true);
        }
        counts.iterations += 1;
        let Some(expected) = regularised_backward(p, &now, &mut lambda, &mut gains) else {
            return counts.solution(&now, cost, false);
        };
        // Converged when even the full step promises (almost) nothing: the
        // line search would only try ever shorter steps in vain.
        if -(expected.0 + expected.1) < settings.tolerance * (1.0 + cost.abs()) {
            break;
        }
        // Forward pass with a line search.
        let mut accepted = false;
        // Start one step above the last accepted step length.
        let first = last_alpha.saturating_sub(1);
        for (ai, &alpha) in ALPHAS.iter().enumerate().skip(first) {
            let predicted = -(alpha * expected.0 + alpha * alpha * expected.1);
            let early = floor.as_ref().map(|floor| EarlyRejection {
                floor,
                cost,
                sure_to_fail: sure_to_fail(predicted),
            });
            let tried = trial_rollout(p, &now, &gains, alpha, early, &mut trial);
            counts.rollouts += 1;
            let Some(cn) = tried else {
                counts.cut_short += 1;
                continue;
            };
            let actual = cost - cn;
            if accepts(actual, predicted) {
                let done = actual < settings.tolerance * (1.0 + cost.abs());
                now = trial;
                cost = cn;
                lambda = lambda_after_step(ai, lambda);
                accepted = true;
                last_alpha = ai;
                if done {
                    return counts.solution(&now, cost, false);
                }
                break;
            }
        }
        if !accepted {
            last_alpha = 0;
            lambda = (lambda * 10.0).max(1e-6);
            if lambda > 1e10 {
                break;
            }
        }
    }
    counts.solution(&now, cost, false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::objective::tests::{merge_problem, merge_track};
    use crate::driving::seeds::{Lateral, seed};

    #[test]
    fn sparse_backward_products_equal_the_dense_ones() {
        let s = [1.0, 5.0, 1.45, 42.0, 0.05];
        let c = dynamics::step(&s, 0.1, -3.0).1;
        let (fx, fu) = dynamics::step_jacobians_cached(&c);
        let vx = V5::from_fn(|i, _| 0.3 * i as f64 - 0.7);
        let m = M5::from_fn(|i, j| ((i * 5 + j) as f64 * 0.37).sin());
        let vxx = m + m.transpose();
        let (a, b, cc, d, e) = sparse_products(&dynamics::sparse_jacobians(&c), &vx, &vxx);
        assert!((a - fx.transpose() * vx).norm() < 1e-12);
        assert!((b - fu.transpose() * vx).norm() < 1e-12);
        assert!((cc - fx.transpose() * vxx * fx).norm() < 1e-12);
        assert!((d - fu.transpose() * vxx * fu).norm() < 1e-12);
        assert!((e - fu.transpose() * vxx * fx).norm() < 1e-12);
    }

    /// The settings and seeds of the bit-for-bit comparisons of two builds
    /// or two modes of the solver.
    const COMPARED_SETTINGS: IlqrSettings = IlqrSettings {
        max_iterations: 60,
        tolerance: 1e-10,
        target: None,
    };
    const COMPARED_SEEDS: [(Lateral, f64, usize); 3] = [
        (Lateral::Keep, -15.0, 0),
        (Lateral::Right, 0.0, 0),
        (Lateral::Left, 8.0, 1),
    ];

    /// Two solves of one problem from one start agree to the bit.
    fn assert_same_solution(a: &IlqrSolution, b: &IlqrSolution) {
        assert_eq!(a.cost.to_bits(), b.cost.to_bits());
        assert_eq!(a.iterations, b.iterations);
        assert_eq!(a.rollouts, b.rollouts);
        for (x, y) in a.controls.iter().zip(&b.controls) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }

    /// Stopping a line-search rollout once its step is sure to be rejected
    /// changes nothing: the solves with and without it agree to the bit,
    /// over merging, lane-keeping and forward problems from several seeds,
    /// and the early stop did happen.
    #[test]
    fn early_rejection_solves_to_the_same_bits() {
        let track = merge_track();
        let merge = merge_problem(&track);
        let keep_lane = Problem {
            keep_lane: true,
            turn_smoothing: 1e-4,
            ..merge.clone()
        };
        let forward = Problem {
            goal: crate::driving::env::Goal::Forward,
            ..merge.clone()
        };
        let settings = COMPARED_SETTINGS;
        let mut cut_short = 0;
        for p in [&merge, &keep_lane, &forward] {
            for (lat, a, start) in COMPARED_SEEDS {
                let u = seed(lat, a, start);
                let early = solve_here::<true>(p, &u, &settings);
                let full = solve_here::<false>(p, &u, &settings);
                assert!(full.iterations > 3, "the solve must do some work");
                assert_eq!(full.cut_short, 0);
                assert_same_solution(&early, &full);
                cut_short += early.cut_short;
            }
        }
        assert!(cut_short > 0, "no rollout was stopped early");
    }

    /// The solver built for AVX2 and FMA gives the generic build's
    /// solution to the bit, so the domain does not depend on the CPU.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_build_of_the_solver_solves_to_the_same_bits() {
        if !(std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma"))
        {
            eprintln!("skipped: this CPU has no AVX2 and FMA");
            return;
        }
        let track = merge_track();
        let merge = merge_problem(&track);
        let keep_lane = Problem {
            keep_lane: true,
            turn_smoothing: 1e-4,
            ..merge.clone()
        };
        let no_car = Problem {
            other: None,
            goal: crate::driving::env::Goal::Forward,
            ..merge.clone()
        };
        let settings = COMPARED_SETTINGS;
        let mut compared = 0;
        for p in [&merge, &keep_lane, &no_car] {
            for (lat, a, start) in COMPARED_SEEDS {
                let u = seed(lat, a, start);
                let generic = solve_here::<true>(p, &u, &settings);
                // SAFETY: the CPU was checked for the features above.
                #[allow(unsafe_code)]
                let avx2 = unsafe { solve_avx2(p, &u, &settings) };
                assert!(generic.iterations > 3, "the solve must do some work");
                assert_same_solution(&generic, &avx2);
                compared += 1;
            }
        }
        assert_eq!(compared, 9);
    }

    #[test]
    fn a_solve_that_cannot_reach_its_target_is_abandoned_and_one_that_can_is_not() {
        let track = merge_track();
        let p = merge_problem(&track);
        let start = seed(Lateral::Keep, 0.0, 0);
        let settings = IlqrSettings {
            max_iterations: 20,
            tolerance: 1e-8,
            target: None,
        };
        let free = solve(&p, &start, &settings);
        assert!(!free.abandoned);
        assert!(free.iterations > 3, "{} iterations", free.iterations);
        // Far below anything reachable: given up at the first check.
        let hopeless = solve(
            &p,
            &start,
            &IlqrSettings {
                target: Some(free.cost - 1e3 * (1.0 + free.cost.abs())),
                ..settings
            },
        );
        assert!(hopeless.abandoned);
        assert_eq!(hopeless.iterations, 3);
        // A target the free solve beats: never abandoned, the same solve.
        let reachable = solve(
            &p,
            &start,
            &IlqrSettings {
                target: Some(free.cost + 1e-6 * (1.0 + free.cost.abs())),
                ..settings
            },
        );
        assert!(!reachable.abandoned);
        assert_eq!(reachable.controls, free.controls);
        assert_eq!(reachable.iterations, free.iterations);
    }
}
