//! The likelihood of the choices under a model's probabilities with a lapse
//! rate ε (a share of answers given at random), and its maximum over ε.

use super::LAPSE_TOLERANCE;

/// ln L at lapse rate `lapse`: Σ n·ln((1 − ε)π + ε/4) over the cells with
/// n > 0; −∞ when a chosen option has probability 0.
pub fn log_likelihood(counts: &[f64], pi: &[f64], lapse: f64) -> f64 {
    counts
        .iter()
        .zip(pi)
        .filter(|(n, _)| **n > 0.0)
        .map(|(n, p)| n * ((1.0 - lapse) * p + lapse / 4.0).ln())
        .sum()
}

/// The lapse rate ε ∈ [0, 1] that maximises [`log_likelihood`], and the
/// maximum. ln L(ε) is concave, with derivative
/// g(ε) = Σ n·(¼ − π)/((1 − ε)π + ε/4), decreasing in ε: ε = 1 when
/// g(1) = N − 4·Σ nπ ≥ 0 (the model predicts the choices no better than
/// chance), ε = 0 when every chosen option has π > 0 and g(0) ≤ 0, else the
/// root of g, by Newton steps kept inside a shrinking bracket.
pub fn best_lapse(counts: &[f64], pi: &[f64]) -> (f64, f64) {
    best_lapse_from(counts, pi, 0.5)
}

/// [`best_lapse`], the Newton steps starting from `start` (a neighbouring
/// grid point's ε: the same root in a few steps).
pub fn best_lapse_from(counts: &[f64], pi: &[f64], start: f64) -> (f64, f64) {
    // One pass for N, Σnπ and g(0) (which is +∞ when a chosen option has
    // π = 0).
    let (mut total, mut explained, mut g0) = (0.0, 0.0, 0.0);
    for (&n, &p) in counts.iter().zip(pi) {
        if n > 0.0 {
            total += n;
            explained += n * p;
            g0 += n * (0.25 - p) / p;
        }
    }
    if total == 0.0 {
        return (0.0, 0.0);
    }
    if total - 4.0 * explained >= 0.0 {
        return (1.0, total * 0.25f64.ln());
    }
    if g0 <= 0.0 {
        return (0.0, log_likelihood(counts, pi, 0.0));
    }
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut e = if start > 0.0 && start < 1.0 {
        start
    } else {
        0.5
    };
    for _ in 0..200 {
        let (g, dg) = lapse_derivatives(counts, pi, e);
        if g > 0.0 {
            lo = e;
        } else {
            hi = e;
        }
        let newton = if dg < 0.0 { e - g / dg } else { f64::NAN };
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        let done = (next - e).abs() <= LAPSE_TOLERANCE || hi - lo <= LAPSE_TOLERANCE;
        e = next;
        if done {
            break;
        }
    }
    (e, log_likelihood(counts, pi, e))
}

/// g(ε) and g′(ε) for 0 < ε < 1 (where every denominator is positive, so
/// cells with n = 0 add exactly 0 and need no test): four running sums, so
/// that the loop vectorises, added in a fixed order.
fn lapse_derivatives(counts: &[f64], pi: &[f64], e: f64) -> (f64, f64) {
    let (mut g, mut dg) = ([0.0f64; 4], [0.0f64; 4]);
    let (keep, floor) = (1.0 - e, e / 4.0);
    let mut chunks = counts.chunks_exact(4).zip(pi.chunks_exact(4));
    for (n, p) in chunks.by_ref() {
        for k in 0..4 {
            let a = 0.25 - p[k];
            let inv = 1.0 / (keep * p[k] + floor);
            let t = n[k] * a * inv;
            g[k] += t;
            dg[k] -= t * a * inv;
        }
    }
    let rest = counts.len() - counts.len() % 4;
    for (n, p) in counts[rest..].iter().zip(&pi[rest..]) {
        let a = 0.25 - p;
        let inv = 1.0 / (keep * p + floor);
        let t = n * a * inv;
        g[0] += t;
        dg[0] -= t * a * inv;
    }
    (
        (g[0] + g[1]) + (g[2] + g[3]),
        (dg[0] + dg[1]) + (dg[2] + dg[3]),
    )
}
