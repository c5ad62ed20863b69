//! Power and sample size of the two-sided two-sample t-test: the planner
//! and the noncentral t distribution it needs (hand-written, as `statrs`
//! has none).

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};
use statrs::function::{beta::beta_reg, gamma::ln_gamma};

use super::{NotComputable, Result};

/// P(T > t) for T noncentral t with `df` degrees of freedom and
/// noncentrality `nc`. Hand-written because `statrs` 0.19 has no noncentral
/// t: the Poisson-weighted series of incomplete beta functions of Lenth
/// (1989, AS 243), each term from `statrs`' `beta_reg`, summed outwards from
/// the Poisson mode until the remaining weight cannot change the sum (as
/// Boost does). For t ≥ 0, with x = t² / (t² + df) and λ = nc² / 2,
///
/// P(T > t) = ½ Σⱼ [Pⱼ I₁₋ₓ(df/2, j + ½) + (nc / √2) Qⱼ I₁₋ₓ(df/2, j + 1)],
/// Pⱼ = e^{−λ} λʲ / j!, Qⱼ = e^{−λ} λʲ / Γ(j + 3/2);
///
/// for t < 0, P(T > t) = 1 − P(T' > −t) with T' of noncentrality −nc.
/// Checked against SciPy's Boost-based `nct` to 1e-10 relative, except in
/// the tail opposite the noncentrality (t > 0 with nc < 0, or t < 0 with
/// nc > 0), where the Qⱼ terms are negative and cancel: there the error is
/// about 1e-14 absolute, which is all the power needs. Meant for
/// |nc| ≤ [`MAX_NONCENTRALITY`] (at most 50 000 terms each side of the mode
/// are summed, which covers the Poisson weights to 70 standard deviations
/// there); refuses df ≤ 0, a NaN t, or a larger |nc|.
pub fn noncentral_t_sf(t: f64, df: f64, nc: f64) -> Result<f64> {
    check_noncentral_t(t, df, nc)?;
    Ok(nct_sf(t, df, nc))
}

/// P(T ≤ t) for the noncentral t; see [`noncentral_t_sf`]. For t ≥ 0 this
/// is 1 − P(T > t): the direct series would need Φ(−nc), and `statrs` 0.19's
/// `erfc` is off by up to ~1e-10 relative, which the complement avoids.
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
    if !(df > 0.0 && df.is_finite()) {
        return Err(NotComputable::OutOfRange {
            name: "df",
            value: df,
            allowed: "(0, ∞)",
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
    if t < 0.0 {
        return 1.0 - nct_sf(-t, df, -nc);
    }
    let one_minus_x = df / (t * t + df);
    poisson_beta_series(nc, |a| beta_reg(df / 2.0, a, one_minus_x))
}

fn nct_cdf(t: f64, df: f64, nc: f64) -> f64 {
    if t < 0.0 {
        nct_sf(-t, df, -nc)
    } else {
        1.0 - nct_sf(t, df, nc)
    }
}

/// The largest |noncentrality| the series is used for.
pub const MAX_NONCENTRALITY: f64 = 1000.0;
const MAX_TERMS: usize = 50_000;

/// ½ Σⱼ [Pⱼ B(j + ½) + (nc/√2) Qⱼ B(j + 1)] for a bounded B (0 ≤ B ≤ 1),
/// summed from the mode of the Poisson weights outwards.
fn poisson_beta_series(nc: f64, b: impl Fn(f64) -> f64) -> f64 {
    let lambda = nc * nc / 2.0;
    if lambda == 0.0 {
        return 0.5 * b(0.5);
    }
    let q_scale = nc / std::f64::consts::SQRT_2;
    let j0 = lambda.floor();
    let log_base = -lambda + j0 * lambda.ln();
    let p0 = (log_base - ln_gamma(j0 + 1.0)).exp();
    let q0 = q_scale * (log_base - ln_gamma(j0 + 1.5)).exp();
    let term = |j: f64, p: f64, q: f64| p * b(j + 0.5) + q * b(j + 1.0);
    let mut sum = term(j0, p0, q0);
    // Forward: weights fall geometrically (ratio < λ / (j + 1) < 1), so the
    // rest is at most the next weight / (1 − ratio).
    let (mut j, mut p, mut q) = (j0, p0, q0);
    for _ in 0..MAX_TERMS {
        p *= lambda / (j + 1.0);
        q *= lambda / (j + 1.5);
        j += 1.0;
        let ratio = lambda / (j + 1.0);
        let bound = (p + q.abs()) / (1.0 - ratio);
        if bound <= 1e-17 * sum.abs() || bound < 1e-300 {
            break;
        }
        sum += term(j, p, q);
    }
    // Backward to j = 0: weights fall faster still (ratio j / λ).
    let (mut j, mut p, mut q) = (j0, p0, q0);
    for _ in 0..MAX_TERMS {
        if j == 0.0 {
            break;
        }
        p *= j / lambda;
        q *= (j + 0.5) / lambda;
        j -= 1.0;
        sum += term(j, p, q);
        let ratio = (j + 0.5) / lambda;
        if ratio < 1.0 && (p + q.abs()) / (1.0 - ratio) <= 1e-17 * sum.abs() {
            break;
        }
    }
    0.5 * sum
}

/// Power of the two-sided two-sample t-test at level `alpha` with
/// `n_per_group` participants in each group (fractional allowed, > 1) and
/// standardized effect size `effect_size` (Cohen's d), as statsmodels
/// `TTestIndPower().power(d, n, alpha, ratio=1, alternative="two-sided")`:
/// with df = 2n − 2, δ = d √(n/2) and c = t(1 − α/2, df),
/// power = P(T > c) + P(T < −c) for T ~ noncentral t(df, δ). A probability.
pub fn power(n_per_group: f64, effect_size: f64, alpha: f64) -> Result<f64> {
    check_alpha(alpha)?;
    if !(n_per_group > 1.0 && n_per_group.is_finite()) {
        return Err(NotComputable::OutOfRange {
            name: "n per group",
            value: n_per_group,
            allowed: "(1, ∞)",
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
    let crit = StudentsT::new(0.0, 1.0, df)
        .expect("df > 0")
        .inverse_cdf(1.0 - alpha / 2.0);
    nct_sf(crit, df, nc) + nct_cdf(-crit, df, nc)
}

fn check_alpha(alpha: f64) -> Result<()> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(NotComputable::OutOfRange {
            name: "α",
            value: alpha,
            allowed: "(0, 1)",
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
const MAX_N: f64 = 1e9;

/// n per group for the two-sided two-sample t-test (equal groups) to reach
/// `target_power` at level `alpha` for effect size `effect_size` (Cohen's d,
/// sign ignored), as statsmodels `TTestIndPower().solve_power(effect_size=d,
/// alpha=α, power=p, ratio=1, alternative="two-sided")`. Solved by bisection
/// on the monotone power curve to 1e-12 relative.
pub fn sample_size(effect_size: f64, alpha: f64, target_power: f64) -> Result<SampleSize> {
    check_alpha(alpha)?;
    if !(target_power > alpha && target_power < 1.0) {
        return Err(NotComputable::OutOfRange {
            name: "power",
            value: target_power,
            allowed: "(α, 1)",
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
    let reach = |n: f64| power_unchecked(n, d, alpha) - target_power;
    let n_exact = if reach(MIN_N) >= 0.0 {
        MIN_N
    } else {
        // Bracket from the normal approximation 2 ((z₁₋α/₂ + z_power) / d)².
        let normal = Normal::standard();
        let z = normal.inverse_cdf(1.0 - alpha / 2.0) + normal.inverse_cdf(target_power);
        let mut hi = (2.0 * (z / d).powi(2) + 2.0).clamp(MIN_N * 2.0, MAX_N);
        let mut lo = MIN_N;
        while reach(hi) < 0.0 {
            if hi >= MAX_N {
                return Err(NotComputable::PowerNotReached { max_n: MAX_N });
            }
            lo = hi;
            hi = (hi * 2.0).min(MAX_N);
        }
        while hi - lo > 1e-12 * hi {
            let mid = 0.5 * (lo + hi);
            if reach(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let n_per_group = n_exact.ceil() as usize;
    Ok(SampleSize {
        n_exact,
        n_per_group,
        achieved_power: power_unchecked(n_per_group as f64, d, alpha),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::super::close;

    #[test]
    fn noncentral_t_with_zero_noncentrality_is_students_t() {
        let t = StudentsT::new(0.0, 1.0, 7.5).unwrap();
        for x in [-3.0, -0.5, 0.0, 0.7, 2.5] {
            let cdf = noncentral_t_cdf(x, 7.5, 0.0).unwrap();
            assert!(close(cdf, t.cdf(x), 1e-14), "{x}");
            let sf = noncentral_t_sf(x, 7.5, 0.0).unwrap();
            assert!(close(sf, t.sf(x), 1e-14), "{x}");
        }
    }

    #[test]
    fn noncentral_t_at_zero_is_the_normal_cdf_of_minus_nc() {
        // P(T ≤ 0) = P(Z + δ ≤ 0) = Φ(−δ) whatever the df: the Poisson
        // weights of the series must add up to Φ(δ).
        for (nc, phi_minus_nc) in [
            (1.0, 0.158_655_253_931_457_05),
            (2.5, 0.006_209_665_325_776_132),
            (-2.5, 0.993_790_334_674_224),
        ] {
            for df in [3.0, 50.0] {
                let cdf = noncentral_t_cdf(0.0, df, nc).unwrap();
                assert!(close(cdf, phi_minus_nc, 1e-12), "{nc} {df}: {cdf}");
            }
        }
        assert!(noncentral_t_sf(1.0, 0.0, 1.0).is_err());
        assert!(noncentral_t_cdf(f64::NAN, 3.0, 1.0).is_err());
        assert!(noncentral_t_cdf(1.0, 3.0, 2000.0).is_err());
    }

    #[test]
    fn power_at_the_planned_n_is_the_target() {
        let plan = sample_size(0.5, 0.05, 0.8).unwrap();
        // The well-known answer: 63.77 per group, so 64.
        assert_eq!(plan.n_per_group, 64);
        assert!(close(power(plan.n_exact, 0.5, 0.05).unwrap(), 0.8, 1e-9));
        assert!(plan.achieved_power >= 0.8);
        assert!(power(63.0, 0.5, 0.05).unwrap() < 0.8);
        // with d = 0 the power is α
        assert!(close(power(20.0, 0.0, 0.05).unwrap(), 0.05, 1e-12));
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
}
