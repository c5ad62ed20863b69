//! Control-limited iterative LQR (Tassa, Mansard & Todorov 2014) for one
//! trajectory problem: per-step controls, exact first derivatives of the
//! dynamics, exact first and second derivatives of every stage cost, a box
//! QP for the control bounds in the backward pass, and a line search with
//! Levenberg–Marquardt regularisation. The stage costs here are the one
//! definition of the optimizer's objective (the negative reward with
//! smoothed turning, plus exterior penalties for the state constraints);
//! [`Problem::cost`] and [`Problem::cost_and_gradient`] call into them, and
//! tests check them against the exact features and finite differences.

use nalgebra::{SMatrix, SVector};

use super::dynamics::{self, Controls, H, S, State, StepCache, V, X, Y};
use super::env::{Goal, body_offset};
use super::features::{self, ACCELERATION, DISTANCE, GOAL, Problem, SPEED_DEVIATION, TURNING};
use super::params::{
    DISTANCE_CUTOFF, DT, GAMMA, LANE_WIDTH, MAX_ACCEL, MAX_SPEED, MAX_STEER, MAX_STEER_RATE,
    MIN_SPEED, PENALTY_WEIGHT, ROAD_LIMIT, SIGMA_ACROSS, SIGMA_ALONG, STEPS, WHEELBASE,
};

type M5 = SMatrix<f64, 5, 5>;
type M2 = SMatrix<f64, 2, 2>;
type M25 = SMatrix<f64, 2, 5>;
#[cfg(test)]
type M52 = SMatrix<f64, 5, 2>;
type V5 = SVector<f64, 5>;
type V2 = SVector<f64, 2>;

/// γ^t for t = 0..=STEPS.
const GAMMA_POW: [f64; STEPS + 1] = {
    let mut g = [1.0; STEPS + 1];
    let mut t = 1;
    while t <= STEPS {
        g[t] = g[t - 1] * GAMMA;
        t += 1;
    }
    g
};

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
    /// Stopped early because it could not have reached its target.
    pub abandoned: bool,
}

fn u_at(u: &Controls, t: usize) -> [f64; 2] {
    let k = dynamics::segment_of(t);
    [u[2 * k], u[2 * k + 1]]
}

/// Cost of the state after step t−1 (t ≥ 1) with its gradient and Hessian.
#[cfg(test)]
fn state_cost(p: &Problem, t: usize, s: &State, derivs: Option<(&mut V5, &mut M5)>) -> f64 {
    state_cost_with(p, t, s, s[H].sin_cos(), derivs)
}

/// [`state_cost`] with the heading's (sin, cos) already known.
#[inline(always)]
fn state_cost_with(
    p: &Problem,
    t: usize,
    s: &State,
    (sin_h, cos_h): (f64, f64),
    derivs: Option<(&mut V5, &mut M5)>,
) -> f64 {
    let w = &p.weights;
    let g = GAMMA_POW[t - 1];
    let s0 = dynamics::initial_state();
    let mut c = 0.0;
    let mut lx = V5::zeros();
    let mut lxx = M5::zeros();
    // Speed deviation.
    let dev = s[V] - s0[V];
    c -= w[SPEED_DEVIATION] * g * dev * dev;
    lx[V] -= w[SPEED_DEVIATION] * g * 2.0 * dev;
    lxx[(V, V)] -= w[SPEED_DEVIATION] * g * 2.0;
    // Turning, smoothed.
    let dh = s[H] - s0[H];
    let eps = p.turn_smoothing;
    if eps > 0.0 {
        let r = (dh * dh + eps * eps).sqrt();
        c -= w[TURNING] * g * (r - eps);
        lx[H] -= w[TURNING] * g * dh / r;
        lxx[(H, H)] -= w[TURNING] * g * eps * eps / (r * r * r);
    } else {
        // The exact term: its derivative where it has one (costs only).
        c -= w[TURNING] * g * dh.abs();
        lx[H] -= w[TURNING] * g * dh.signum();
    }
    // Goal.
    match p.goal {
        Goal::MergeRight => {
            let short = (s0[X] + LANE_WIDTH) - s[X];
            // Undiscounted (see `params::GAMMA`).
            let g = 1.0;
            if short > 0.0 {
                c -= w[GOAL] * g * short * short;
                lx[X] += w[GOAL] * g * 2.0 * short;
                lxx[(X, X)] -= w[GOAL] * g * 2.0;
            }
        }
        Goal::Forward => {
            // Σ γ^{t−1}(y_t − y_{t−1}) telescopes into a linear term per y_t.
            let coef = if t == STEPS { g } else { g - g * GAMMA };
            c += w[GOAL] * coef * s[Y];
            lx[Y] += w[GOAL] * coef;
        }
    }
    // Body centre and its derivatives with respect to (x, y, h).
    let d = body_offset();
    let cx = s[X] + d * cos_h;
    let cy = s[Y] + d * sin_h;
    // Adds a cost with gradient (gx, gy) and Hessian [[hxx, hxy], [hxy, hyy]]
    // in the body centre to the state derivatives.
    let add_centre = |gx: f64, gy: f64, hxx: f64, hxy: f64, hyy: f64, lx: &mut V5, lxx: &mut M5| {
        // J = [[1, 0, −d sin h], [0, 1, d cos h]].
        let jx = [1.0, 0.0, -d * sin_h];
        let jy = [0.0, 1.0, d * cos_h];
        let idx = [X, Y, H];
        for a in 0..3 {
            lx[idx[a]] += gx * jx[a] + gy * jy[a];
            for b in 0..3 {
                lxx[(idx[a], idx[b])] += hxx * jx[a] * jx[b]
                    + hxy * (jx[a] * jy[b] + jy[a] * jx[b])
                    + hyy * jy[a] * jy[b];
            }
        }
        lxx[(H, H)] += gx * (-d * cos_h) + gy * (-d * sin_h);
    };
    if let Some(o) = p.other {
        let dx = cx - o.x[t];
        let dy = cy - o.y[t];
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
            c += k * f;
            let (ex, ey) = (dx * ax, dy * ay);
            add_centre(
                k * f1 * ex,
                k * f1 * ey,
                k * (f2 * ex * ex + f1 * ax),
                k * f2 * ex * ey,
                k * (f2 * ey * ey + f1 * ay),
                &mut lx,
                &mut lxx,
            );
        }
    }
    if p.keep_lane {
        let over = cx.abs() - features::LANE_KEEP_LIMIT;
        if over > 0.0 {
            c += PENALTY_WEIGHT * over * over;
            add_centre(
                PENALTY_WEIGHT * 2.0 * over * cx.signum(),
                0.0,
                PENALTY_WEIGHT * 2.0,
                0.0,
                0.0,
                &mut lx,
                &mut lxx,
            );
        }
    }
    let over = cx.abs() - ROAD_LIMIT;
    if over > 0.0 {
        c += PENALTY_WEIGHT * over * over;
        add_centre(
            PENALTY_WEIGHT * 2.0 * over * cx.signum(),
            0.0,
            PENALTY_WEIGHT * 2.0,
            0.0,
            0.0,
            &mut lx,
            &mut lxx,
        );
    }
    let over = s[S].abs() - MAX_STEER;
    if over > 0.0 {
        c += PENALTY_WEIGHT * over * over;
        lx[S] += PENALTY_WEIGHT * 2.0 * over * s[S].signum();
        lxx[(S, S)] += PENALTY_WEIGHT * 2.0;
    }
    if s[V] < MIN_SPEED {
        let e = MIN_SPEED - s[V];
        c += PENALTY_WEIGHT * e * e;
        lx[V] -= PENALTY_WEIGHT * 2.0 * e;
        lxx[(V, V)] += PENALTY_WEIGHT * 2.0;
    } else if s[V] > MAX_SPEED {
        let e = s[V] - MAX_SPEED;
        c += PENALTY_WEIGHT * e * e;
        lx[V] += PENALTY_WEIGHT * 2.0 * e;
        lxx[(V, V)] += PENALTY_WEIGHT * 2.0;
    }
    if let Some((gx, hx)) = derivs {
        *gx = lx;
        *hx = lxx;
    }
    c
}

/// Cost of the control at step t (acceleration squared), with derivatives.
fn control_cost(p: &Problem, t: usize, u: [f64; 2]) -> (f64, V2, M2) {
    let k = -p.weights[ACCELERATION] * GAMMA_POW[t] * DT * DT;
    let a = u[1];
    (
        k * a * a,
        V2::new(0.0, 2.0 * k * a),
        M2::new(0.0, 0.0, 0.0, 2.0 * k),
    )
}

/// Jacobians of the semi-implicit Euler step.
#[cfg(test)]
fn step_jacobians(s: &State, u: [f64; 2]) -> (M5, M52) {
    step_jacobians_cached(&dynamics::step(s, u[0], u[1]).1)
}

/// Jacobians of the semi-implicit Euler step from the values its forward
/// evaluation kept (dense; the solver uses [`sparse_jacobians`]).
#[cfg(test)]
fn step_jacobians_cached(c: &StepCache) -> (M5, M52) {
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
/// products below are written out with constant indices.
struct SparseJacobians {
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

fn sparse_jacobians(c: &StepCache) -> SparseJacobians {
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
    fn fx_t(&self, w: [f64; 5]) -> [f64; 5] {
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
    fn fu_t(&self, w: [f64; 5]) -> [f64; 2] {
        [
            self.xw * w[X] + self.yw * w[Y] + self.hw * w[H] + DT * w[S],
            self.xa * w[X] + self.ya * w[Y] + self.ha * w[H] + DT * w[V],
        ]
    }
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

/// Rolls out and returns states and the total cost.
type Caches = [StepCache; STEPS];

fn rollout_cost(p: &Problem, u: &Controls) -> ([State; STEPS + 1], Caches, f64) {
    let mut states = [[0.0; 5]; STEPS + 1];
    let mut caches = [StepCache::default(); STEPS];
    states[0] = dynamics::initial_state();
    let mut cost = 0.0;
    for t in 0..STEPS {
        let ut = u_at(u, t);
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
fn state_derivatives(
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
        let jac = sparse_jacobians(&caches[t]);
        let (_, lu, _) = control_cost(p, t, u_at(u, t));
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

/// Minimises 0.5 dᵀQd + qᵀd over lo ≤ d ≤ hi for 2-D d, exactly, by
/// enumerating the active sets. Returns d and which components are free.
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
        let ut = u_at(u, t);
        let jac = sparse_jacobians(&caches[t]);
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
pub fn solve(p: &Problem, start: &Controls, settings: &IlqrSettings) -> IlqrSolution {
    assert_eq!(
        super::params::STEPS_PER_SEGMENT,
        1,
        "iLQR works with per-step controls"
    );
    let mut u = *start;
    for (i, v) in u.iter_mut().enumerate() {
        *v = v.clamp(LO[i % 2], HI[i % 2]);
    }
    let (mut states, mut caches, mut cost) = rollout_cost(p, &u);
    let start_cost = cost;
    let mut rollouts = 1;
    let mut lambda = 1e-6;
    let mut iterations = 0;
    let mut last_alpha: usize = 0;
    let mut k_ff = [V2::zeros(); STEPS];
    let mut k_fb = [M25::zeros(); STEPS];
    while iterations < settings.max_iterations {
        if let Some(target) = settings.target
            && iterations >= 3
            && cost > target
        {
            let pace = (start_cost - cost) / iterations as f64;
            if cost - pace * (settings.max_iterations - iterations) as f64 > target {
                return IlqrSolution {
                    controls: u,
                    cost,
                    iterations,
                    rollouts,
                    abandoned: true,
                };
            }
        }
        iterations += 1;
        // Backward pass, raising the regularisation until it succeeds.
        let expected = loop {
            match backward(p, &u, &states, &caches, lambda, &mut k_ff, &mut k_fb) {
                Some(e) => break e,
                None => {
                    lambda = (lambda * 10.0).max(1e-6);
                    if lambda > 1e10 {
                        return IlqrSolution {
                            controls: u,
                            cost,
                            iterations,
                            rollouts,
                            abandoned: false,
                        };
                    }
                }
            }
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
            let mut un = u;
            let mut cn_caches = [StepCache::default(); STEPS];
            let mut sn = [[0.0; 5]; STEPS + 1];
            sn[0] = states[0];
            let mut cn = 0.0;
            for t in 0..STEPS {
                let dx = V5::from_fn(|i, _| sn[t][i] - states[t][i]);
                let du = k_ff[t] * alpha + k_fb[t] * dx;
                let ut = u_at(&u, t);
                let unt = [
                    (ut[0] + du[0]).clamp(LO[0], HI[0]),
                    (ut[1] + du[1]).clamp(LO[1], HI[1]),
                ];
                let k = dynamics::segment_of(t);
                un[2 * k] = unt[0];
                un[2 * k + 1] = unt[1];
                cn += control_cost(p, t, unt).0;
                let (st, sc) = dynamics::step(&sn[t], unt[0], unt[1]);
                sn[t + 1] = st;
                cn_caches[t] = sc;
                cn += state_cost_with(p, t + 1, &st, (sc.sin_h, sc.cos_h), None);
            }
            rollouts += 1;
            let predicted = -(alpha * expected.0 + alpha * alpha * expected.1);
            let actual = cost - cn;
            if actual > 0.0 && (predicted <= 0.0 || actual / predicted > 1e-4) {
                let done = actual < settings.tolerance * (1.0 + cost.abs());
                u = un;
                states = sn;
                caches = cn_caches;
                cost = cn;
                // A full or half step: trust the model more. A step of a
                // tenth or less: the model overreached, so regularise more
                // (lowering λ there, as before, made the next step overreach
                // again: 20 % more rollouts for the same iterations).
                lambda = if ai < 3 {
                    (lambda / 3.0).max(1e-9)
                } else {
                    (lambda * 3.0).max(1e-6)
                };
                accepted = true;
                last_alpha = ai;
                if done {
                    return IlqrSolution {
                        controls: u,
                        cost,
                        iterations,
                        rollouts,
                        abandoned: false,
                    };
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
    IlqrSolution {
        controls: u,
        cost,
        iterations,
        rollouts,
        abandoned: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::env::{Environment, Lane};
    use crate::driving::optimize::{Lateral, seed};
    use crate::driving::params::TURN_SMOOTHING;

    /// A merge with the other car in the target lane, 100 units ahead at
    /// 20 units/s: the distance term is active along a right lane change.
    fn merge_track() -> crate::driving::env::OtherTrack {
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

    fn merge_problem(track: &crate::driving::env::OtherTrack) -> Problem<'_> {
        Problem {
            goal: Goal::MergeRight,
            weights: [-64.0, -0.01, -0.003, -0.2, -0.01],
            other: Some(track),
            keep_lane: false,
            turn_smoothing: TURN_SMOOTHING,
        }
    }

    #[test]
    fn stage_cost_derivatives_match_finite_differences() {
        let track = merge_track();
        let p = merge_problem(&track);
        let states = dynamics::rollout(&seed(Lateral::Right, 0.0, 0));
        let mut checked_gaussian = false;
        for t in 1..=STEPS {
            let s = states[t];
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

    #[test]
    fn sparse_backward_products_equal_the_dense_ones() {
        let s = [1.0, 5.0, 1.45, 42.0, 0.05];
        let c = dynamics::step(&s, 0.1, -3.0).1;
        let (fx, fu) = step_jacobians_cached(&c);
        let vx = V5::from_fn(|i, _| 0.3 * i as f64 - 0.7);
        let m = M5::from_fn(|i, j| ((i * 5 + j) as f64 * 0.37).sin());
        let vxx = m + m.transpose();
        let (a, b, cc, d, e) = sparse_products(&sparse_jacobians(&c), &vx, &vxx);
        assert!((a - fx.transpose() * vx).norm() < 1e-12);
        assert!((b - fu.transpose() * vx).norm() < 1e-12);
        assert!((cc - fx.transpose() * vxx * fx).norm() < 1e-12);
        assert!((d - fu.transpose() * vxx * fu).norm() < 1e-12);
        assert!((e - fu.transpose() * vxx * fx).norm() < 1e-12);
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
            let a = dynamics::step(&up, u[0], u[1]).0;
            let b = dynamics::step(&dn, u[0], u[1]).0;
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
            let a = dynamics::step(&s, up[0], up[1]).0;
            let b = dynamics::step(&s, dn[0], dn[1]).0;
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
