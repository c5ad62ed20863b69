//! Power and sample size of the two-sided two-sample t-test: the planner
//! and the noncentral t distribution it needs (hand-written, as `statrs`
//! has none).
//!
//! Every quantity is an expectation over the scaled chi distribution,
//! T = (Z + δ)/S with S² = χ²_ν/ν, so that
//!
//! P(T ≤ t) = E[Φ(tS − δ)],  P(T > t) = E[Φ(δ − tS)],
//!
//! each computed by [`expect`] with the trapezoidal rule in y = ln(χ²_ν/ν),
//! where the density is smooth, unimodal and decays at least
//! exponentially on both sides: for such integrands the rule converges
//! geometrically in the step (halving it squares the error), so halving
//! until two sums agree to 1e-9 gives the integral to rounding. Φ comes from `libm`'s `erfc`
//! (FreeBSD's, below 1 ulp), so both tails keep their relative digits, and
//! nothing depends on an incomplete beta function whose accuracy falls as
//! the degrees of freedom grow (statrs' `beta_reg` loses about 1e-7 of the
//! power at ν = 300 000, which moved the planner's n by 3 at d = 0.01).

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal};

use super::{NotComputable, Result};

/// The largest |noncentrality| accepted: far beyond any power short of 1,
/// and it bounds the number of quadrature nodes (the step follows 1/|δ|).
pub const MAX_NONCENTRALITY: f64 = 1000.0;
/// The fewest degrees of freedom accepted: below, the density's left tail
/// (∝ e^{νy/2}) is so long that the node count would grow without bound.
pub const MIN_DF: f64 = 0.5;

/// P(T > t) for T noncentral t with `df` degrees of freedom and
/// noncentrality `nc`, to about 1e-15 relative (both tails: the sum has
/// no cancellation). Checked against SciPy's Boost-based `nct` and, where
/// the two differ (SciPy's upper tail at df = 10⁷ is 1 − cdf, off by
/// 5e-10 relative), against mpmath at 40 digits. Refuses df < 0.5, a NaN
/// t, or |nc| above [`MAX_NONCENTRALITY`].
pub fn noncentral_t_sf(t: f64, df: f64, nc: f64) -> Result<f64> {
    check_noncentral_t(t, df, nc)?;
    Ok(nct_sf(t, df, nc))
}

/// P(T ≤ t) for the noncentral t; see [`noncentral_t_sf`].
pub fn noncentral_t_cdf(t: f64, df: f64, nc: f64) -> Result<f64> {
    check_noncentral_t(t, df, nc)?;
    Ok(nct_cdf(t, df, nc))
}

fn check_noncentral_t(t: f64, df: f64, nc: f64) -> Result<()> {
    if t.is_nan() {
        return Err(NotComputable::OutOfRange {
            name: "t",
            value: t,
            allowed: "[−∞, ∞]",
        });
    }
    if !(df >= MIN_DF && df.is_finite()) {
        return Err(NotComputable::OutOfRange {
            name: "df",
            value: df,
            allowed: "[0.5, ∞)",
        });
    }
    if nc.is_nan() || nc.abs() > MAX_NONCENTRALITY {
        return Err(NotComputable::OutOfRange {
            name: "noncentrality",
            value: nc,
            allowed: "[−1000, 1000]",
        });
    }
    Ok(())
}

fn nct_sf(t: f64, df: f64, nc: f64) -> f64 {
    if t == f64::INFINITY {
        return 0.0;
    }
    if t == f64::NEG_INFINITY {
        return 1.0;
    }
    let [sf] = expect(df, nc, |s| [normal_cdf(nc - t * s)]);
    sf
}

fn nct_cdf(t: f64, df: f64, nc: f64) -> f64 {
    if t == f64::INFINITY {
        return 1.0;
    }
    if t == f64::NEG_INFINITY {
        return 0.0;
    }
    let [cdf] = expect(df, nc, |s| [normal_cdf(t * s - nc)]);
    cdf
}

/// Φ(z), accurate in both tails.
fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// φ(z).
fn normal_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// e^y − 1 − y to full relative precision (the series near 0, where
/// `expm1(y) − y` would cancel).
fn exp_m1_m_id(y: f64) -> f64 {
    if y.abs() >= 0.5 {
        return y.exp_m1() - y;
    }
    let mut term = 0.5 * y * y;
    let mut sum = term;
    let mut k = 2.0;
    while term.abs() > 1e-17 * sum.abs() {
        k += 1.0;
        term *= y / k;
        sum += term;
    }
    sum
}

/// How far below the mode's density the quadrature range reaches: e^−40
/// of the mode (4e-18), past which the weight left out cannot move an
/// expectation of a probability by more than rounding.
const LOG_WEIGHT_FLOOR: f64 = 40.0;
/// Halvings of the step at most (from the first step, half the density's
/// or the integrand's scale); the first agreement ends it, usually the first.
const MAX_HALVINGS: usize = 6;
/// Two successive sums agreeing this closely end the halving. The rule's
/// error is ~exp(−c/h), so halving the step squares it: when the coarser
/// sum is within 1e-9, the finer one is within ~1e-18, i.e. at rounding.
const AGREEMENT: f64 = 1e-9;

/// E[f(S)] for S² = χ²_ν/ν, each of the K components of `f`; `nc` sets the
/// scale on which f may vary (Φ(±(tS − δ)) turns over within about 1/|δ|
/// in y around its transition).
///
/// With y = ln(S²), the density of y is ∝ exp(−a (e^y − 1 − y)), a = ν/2:
/// its mode at 0, curvature a, a left tail ∝ e^{a y}, a right tail falling
/// as exp(−a e^y). The nodes are y = k h over the range where the
/// density is above e^−60 of the mode, weights normalised by their own sum
/// (so no Γ(ν/2) is needed, nor its rounding at large ν).
fn expect<const K: usize>(df: f64, nc: f64, f: impl Fn(f64) -> [f64; K]) -> [f64; K] {
    let a = 0.5 * df;
    let log_weight = |y: f64| -a * exp_m1_m_id(y);
    // The range: where a (e^y − 1 − y) reaches the floor, on each side
    // (both sides monotone in |y|).
    let reach = |sign: f64| {
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        while -log_weight(sign * hi) < LOG_WEIGHT_FLOOR {
            hi *= 2.0;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if -log_weight(sign * mid) < LOG_WEIGHT_FLOOR {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    };
    let (left, right) = (reach(-1.0), reach(1.0));
    let scale = (1.0 / a.sqrt()).min(1.0 / (2.0 + nc.abs()));
    let mut h = scale / 2.0;
    // Sums over the nodes k h, k from −⌈left/h⌉ to ⌈right/h⌉; each halving
    // adds the midpoints.
    let mut num = [Neumaier::default(); K];
    let mut den = Neumaier::default();
    let add = |y: f64, num: &mut [Neumaier; K], den: &mut Neumaier| {
        let w = log_weight(y).exp();
        let v = f((0.5 * y).exp());
        for (n, v) in num.iter_mut().zip(v) {
            n.add(w * v);
        }
        den.add(w);
    };
    let (k0, k1) = (-(left / h).ceil() as i64, (right / h).ceil() as i64);
    for k in k0..=k1 {
        add(k as f64 * h, &mut num, &mut den);
    }
    let ratio = |num: &[Neumaier; K], den: &Neumaier| {
        let d = den.sum();
        std::array::from_fn(|i| num[i].sum() / d)
    };
    let mut estimate: [f64; K] = ratio(&num, &den);
    for _ in 0..MAX_HALVINGS {
        let (k0, k1) = (-(left / h).ceil() as i64, (right / h).ceil() as i64);
        for k in k0..k1 {
            add((k as f64 + 0.5) * h, &mut num, &mut den);
        }
        h *= 0.5;
        let finer = ratio(&num, &den);
        let agree = finer
            .iter()
            .zip(&estimate)
            .all(|(f, e)| (f - e).abs() <= AGREEMENT * f.abs() || (f - e).abs() < 1e-300);
        estimate = finer;
        if agree {
            break;
        }
    }
    estimate
}

/// A compensated sum (Neumaier's): the weights span many magnitudes.
#[derive(Debug, Clone, Copy, Default)]
struct Neumaier {
    sum: f64,
    compensation: f64,
}

impl Neumaier {
    fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if self.sum.abs() >= x.abs() {
            self.compensation += (self.sum - t) + x;
        } else {
            self.compensation += (x - t) + self.sum;
        }
        self.sum = t;
    }
    fn sum(&self) -> f64 {
        self.sum + self.compensation
    }
}

/// The upper critical value c of Student's t with `df` degrees of freedom:
/// P(T > c) = `upper` (0 < upper < ½). Newton's method on ln P(T > c)
/// against ln c, from the Cornish–Fisher expansion; the derivative is
/// the density E[S φ(cS)], from the same quadrature.
fn t_upper_critical(df: f64, upper: f64) -> f64 {
    let z = Normal::standard().inverse_cdf(1.0 - upper);
    let (z2, nu) = (z * z, df);
    let mut c =
        z + z * (z2 + 1.0) / (4.0 * nu) + z * (5.0 * z2 * z2 + 16.0 * z2 + 3.0) / (96.0 * nu * nu);
    if !(c.is_finite() && c > 0.0) {
        c = z.max(1e-3);
    }
    let target = upper.ln();
    for _ in 0..100 {
        let [sf, pdf] = expect(df, 0.0, |s| [normal_cdf(-c * s), s * normal_pdf(c * s)]);
        if !(sf > 0.0 && pdf > 0.0) {
            break;
        }
        // d ln sf / d ln c = −c pdf / sf.
        let step = (sf.ln() - target) / (c * pdf / sf);
        let next = c * step.clamp(-5.0, 5.0).exp();
        let done = (next - c).abs() <= 1e-15 * c;
        c = next;
        if done {
            break;
        }
    }
    c
}

/// Power of the two-sided two-sample t-test at level `alpha` with
/// `n_per_group` participants in each group (fractional allowed, ≥ 1.25,
/// i.e. df ≥ 0.5) and standardized effect size `effect_size` (Cohen's d),
/// as statsmodels `TTestIndPower().power(d, n, alpha, ratio=1,
/// alternative="two-sided")`: with df = 2n − 2, δ = d √(n/2) and
/// c = t(1 − α/2, df), power = P(T > c) + P(T < −c) for T ~ noncentral
/// t(df, δ). A probability.
pub fn power(n_per_group: f64, effect_size: f64, alpha: f64) -> Result<f64> {
    check_alpha(alpha)?;
    if !(n_per_group >= 1.0 + MIN_DF / 2.0 && n_per_group.is_finite()) {
        return Err(NotComputable::OutOfRange {
            name: "n per group",
            value: n_per_group,
            allowed: "[1.25, ∞)",
        });
    }
    if !effect_size.is_finite() {
        return Err(NotComputable::OutOfRange {
            name: "effect size",
            value: effect_size,
            allowed: "(−∞, ∞)",
        });
    }
    let nc = effect_size * (n_per_group / 2.0).sqrt();
    if nc.abs() > MAX_NONCENTRALITY {
        return Err(NotComputable::OutOfRange {
            name: "noncentrality d·√(n/2)",
            value: nc,
            allowed: "[−1000, 1000]",
        });
    }
    Ok(power_unchecked(n_per_group, effect_size, alpha))
}

fn power_unchecked(n: f64, d: f64, alpha: f64) -> f64 {
    let df = 2.0 * n - 2.0;
    let nc = d * (n / 2.0).sqrt();
    let c = t_upper_critical(df, alpha / 2.0);
    let [p] = expect(df, nc, |s| {
        [normal_cdf(nc - c * s) + normal_cdf(-nc - c * s)]
    });
    p.min(1.0)
}

/// The smallest α the planner takes: below it the critical value's tail
/// leaves the quadrature's range (and no study uses it).
pub const MIN_ALPHA: f64 = 1e-10;
/// The largest power the planner aims for.
pub const MAX_POWER: f64 = 0.9999;

fn check_alpha(alpha: f64) -> Result<()> {
    if (MIN_ALPHA..0.5).contains(&alpha) {
        Ok(())
    } else {
        Err(NotComputable::OutOfRange {
            name: "α",
            value: alpha,
            allowed: "[1e-10, 0.5)",
        })
    }
}

/// The planner's answer: participants per group (condition).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SampleSize {
    /// The n per group, fractional, at which the power equals the target
    /// (statsmodels' `solve_power`); 2 when two already suffice.
    pub n_exact: f64,
    /// ⌈n_exact⌉: participants to recruit per group.
    pub n_per_group: usize,
    /// The power actually reached with `n_per_group`.
    pub achieved_power: f64,
}

/// The smallest n the planner proposes: below it the test has no df to speak
/// of, and statsmodels' search starts there too.
const MIN_N: f64 = 2.0;
/// The largest n per group the planner sizes: no study on this server
/// recruits ten million per condition, and an effect that needs more is
/// reported as too small instead of searched for.
pub const MAX_N: f64 = 1e7;

/// n per group for the two-sided two-sample t-test (equal groups) to reach
/// `target_power` at level `alpha` for effect size `effect_size` (Cohen's d,
/// sign ignored), as statsmodels `TTestIndPower().solve_power(effect_size=d,
/// alpha=α, power=p, ratio=1, alternative="two-sided")`.
///
/// Bounded whatever the input: an effect whose normal-approximation n,
/// 2 ((z₁₋α/₂ + z_power)/d)², is above [`MAX_N`] is
/// [`NotComputable::EffectTooSmall`] at once (for a power of 0.5 or more
/// the exact n is larger still; for a power barely above α the rule is
/// stricter than it need be). Otherwise the root is bracketed within
/// [2, MAX_N], starting from Guenther's n_normal + z²₁₋α/₂/4, and found by
/// the Illinois method to 1e-13 relative: a handful of power evaluations of
/// a few hundred quadrature nodes each, about a millisecond in all.
pub fn sample_size(effect_size: f64, alpha: f64, target_power: f64) -> Result<SampleSize> {
    check_alpha(alpha)?;
    if !(target_power > alpha && target_power <= MAX_POWER) {
        return Err(NotComputable::OutOfRange {
            name: "power",
            value: target_power,
            allowed: "(α, 0.9999]",
        });
    }
    let d = effect_size.abs();
    if !(d > 0.0 && d.is_finite()) {
        return Err(NotComputable::OutOfRange {
            name: "effect size",
            value: effect_size,
            allowed: "a nonzero finite number",
        });
    }
    let normal = Normal::standard();
    let z = normal.inverse_cdf(1.0 - alpha / 2.0) + normal.inverse_cdf(target_power);
    let n_normal = 2.0 * (z / d).powi(2);
    if n_normal > MAX_N {
        return Err(NotComputable::EffectTooSmall {
            effect_size: d,
            n_normal,
            max_n: MAX_N,
        });
    }
    let reach = |n: f64| power_unchecked(n, d, alpha) - target_power;
    let at_min = reach(MIN_N);
    let n_exact = if at_min >= 0.0 {
        MIN_N
    } else {
        // A tight bracket around Guenther's approximation n_normal + z²/4
        // (z = z₁₋α/₂), widened where it misses: the root then takes a few
        // steps instead of a dozen.
        let z_alpha = normal.inverse_cdf(1.0 - alpha / 2.0);
        let guess = n_normal + z_alpha * z_alpha / 4.0;
        let (mut lo, mut f_lo) = (MIN_N, at_min);
        let near = (0.99 * guess - 0.5).clamp(MIN_N, MAX_N);
        let f_near = if near > MIN_N { reach(near) } else { at_min };
        let (mut hi, mut f_hi) = if f_near >= 0.0 {
            (near, f_near)
        } else {
            (lo, f_lo) = (near, f_near);
            let hi = (1.01 * guess + 0.5).clamp(lo * 1.01, MAX_N);
            (hi, reach(hi))
        };
        while f_hi < 0.0 {
            if hi >= MAX_N {
                return Err(NotComputable::EffectTooSmall {
                    effect_size: d,
                    n_normal,
                    max_n: MAX_N,
                });
            }
            (lo, f_lo) = (hi, f_hi);
            hi = (hi * 2.0).min(MAX_N);
            f_hi = reach(hi);
        }
        illinois(reach, (lo, f_lo), (hi, f_hi), 1e-13)
    };
    let n_per_group = n_exact.ceil() as usize;
    Ok(SampleSize {
        n_exact,
        n_per_group,
        achieved_power: power_unchecked(n_per_group as f64, d, alpha),
    })
}

/// The root of an increasing `f` in [lo, hi] (f(lo) < 0 ≤ f(hi)) by the
/// Illinois variant of regula falsi, to `rel` of the bracket's top; at most
/// 200 steps (it needs about ten).
fn illinois(
    f: impl Fn(f64) -> f64,
    (mut a, mut fa): (f64, f64),
    (mut b, mut fb): (f64, f64),
    rel: f64,
) -> f64 {
    if fb == 0.0 {
        return b;
    }
    let mut side = 0i8;
    for _ in 0..200 {
        if b - a <= rel * b {
            break;
        }
        let mut x = (a * fb - b * fa) / (fb - fa);
        if !(x > a && x < b) {
            x = 0.5 * (a + b);
        }
        let fx = f(x);
        if fx == 0.0 {
            return x;
        }
        if fx < 0.0 {
            (a, fa) = (x, fx);
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        } else {
            (b, fb) = (x, fx);
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
    }
    // The bracket's ends straddle the root; the one with the smaller
    // residual is nearer.
    if fa.abs() < fb.abs() { a } else { b }
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::super::close;
    use statrs::distribution::StudentsT;

    #[test]
    fn noncentral_t_with_zero_noncentrality_is_students_t() {
        let t = StudentsT::new(0.0, 1.0, 7.5).unwrap();
        for x in [-3.0, -0.5, 0.0, 0.7, 2.5] {
            let cdf = noncentral_t_cdf(x, 7.5, 0.0).unwrap();
            assert!(close(cdf, t.cdf(x), 1e-13), "{x}");
            let sf = noncentral_t_sf(x, 7.5, 0.0).unwrap();
            assert!(close(sf, t.sf(x), 1e-13), "{x}");
        }
    }

    #[test]
    fn noncentral_t_at_zero_is_the_normal_cdf_of_minus_nc() {
        // P(T ≤ 0) = P(Z + δ ≤ 0) = Φ(−δ) whatever the df: the weights of
        // the quadrature must add up to 1 around any integrand.
        for (nc, phi_minus_nc) in [
            (1.0, 0.158_655_253_931_457_05),
            (2.5, 0.006_209_665_325_776_132),
            (-2.5, 0.993_790_334_674_224),
        ] {
            for df in [0.5, 3.0, 50.0, 2e7] {
                let cdf = noncentral_t_cdf(0.0, df, nc).unwrap();
                assert!(close(cdf, phi_minus_nc, 1e-14), "{nc} {df}: {cdf}");
            }
        }
        assert!(noncentral_t_sf(1.0, 0.4, 1.0).is_err());
        assert!(noncentral_t_cdf(f64::NAN, 3.0, 1.0).is_err());
        assert!(noncentral_t_cdf(1.0, 3.0, 2000.0).is_err());
        assert_eq!(noncentral_t_cdf(f64::INFINITY, 3.0, 1.0), Ok(1.0));
    }

    #[test]
    fn the_critical_value_is_students_quantile() {
        // SciPy's t.isf(upper, df), at few, some and very many df.
        for (df, upper, want) in [
            (2.0, 0.025, 4.302_652_729_749_464),
            (30.0, 0.005, 2.749_995_653_567_226),
            (1e9, 0.025, 1.959_963_986_912_325_3),
        ] {
            let c = t_upper_critical(df, upper);
            assert!(close(c, want, 1e-12), "{df} {upper}: {c}");
        }
    }

    #[test]
    fn power_at_the_planned_n_is_the_target() {
        let plan = sample_size(0.5, 0.05, 0.8).unwrap();
        // The well-known answer: 63.77 per group, so 64.
        assert_eq!(plan.n_per_group, 64);
        assert!(close(power(plan.n_exact, 0.5, 0.05).unwrap(), 0.8, 1e-12));
        assert!(plan.achieved_power >= 0.8);
        assert!(power(63.0, 0.5, 0.05).unwrap() < 0.8);
        // with d = 0 the power is α
        assert!(close(power(20.0, 0.0, 0.05).unwrap(), 0.05, 1e-13));
        // at the smallest effect the fixtures cover the achieved power is
        // not below the target (it was 0.7957 with the incomplete-beta series)
        let small = sample_size(0.002, 0.05, 0.8).unwrap();
        assert!(small.achieved_power >= 0.8, "{small:?}");
    }

    #[test]
    fn planner_refuses_impossible_requests() {
        assert!(sample_size(0.0, 0.05, 0.8).is_err());
        assert!(sample_size(0.5, 0.0, 0.8).is_err());
        assert!(sample_size(0.5, 0.05, 1.0).is_err());
        assert!(sample_size(0.5, 0.05, 0.04).is_err());
        assert!(power(1.0, 0.5, 0.05).is_err());
        // a huge effect: two per group already suffice
        let plan = sample_size(50.0, 0.05, 0.8).unwrap();
        assert_eq!((plan.n_exact, plan.n_per_group), (2.0, 2));
    }

    #[test]
    fn an_effect_too_small_for_any_study_is_reported_not_searched() {
        for d in [0.001, 1e-6, -1e-9, f64::MIN_POSITIVE] {
            match sample_size(d, 0.05, 0.8) {
                Err(NotComputable::EffectTooSmall {
                    n_normal, max_n, ..
                }) => {
                    assert!(n_normal > max_n, "{d}: {n_normal}");
                    assert_eq!(max_n, MAX_N);
                }
                other => panic!("{d}: {other:?}"),
            }
        }
        // just inside the bound it is sized, and needs fewer than MAX_N
        let plan = sample_size(0.0013, 0.05, 0.8).unwrap();
        assert!(plan.n_exact > 9e6 && plan.n_exact <= MAX_N, "{plan:?}");
    }
}
