//! The statistics of the live analysis (issue 9; paper §6.1–6.2 and §7.2):
//! descriptive summaries with 95 % confidence intervals, Welch's t-test with
//! Cohen's d, Holm's adjustment, one-way ANOVA, two-way ANOVA with Type II
//! sums of squares, Pearson's r, and the sample-size planner of a two-sided
//! two-sample t-test. Pure: numbers in, numbers out, no I/O.
//!
//! Every statistic is checked against SciPy / statsmodels on the fixtures of
//! `tests/fixtures/stats/` (see `docs/statistics.md`). Distributions come
//! from `statrs`; the one hand-written distribution is the noncentral t of
//! the planner, which `statrs` does not have (see [`noncentral_t_sf`]).
//! The planner and that distribution live in `stats/power.rs`, the
//! analyses of variance in `stats/anova.rs`; the summaries, Welch, Holm and
//! Pearson here.
//!
//! Units: every statistic is in the unit of its input (for the study a
//! confidence score in points, −5…5 per answer or −30…30 per participant,
//! or an accuracy as a fraction correct), except the dimensionless ones (t, F, r, d, p, power) and
//! degrees of freedom and sample sizes (counts). A degenerate input never
//! yields NaN: it yields [`NotComputable`] with the reason, for the page.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

mod anova;
mod power;

pub use anova::{
    AnovaTerm, FTest, OneWayAnova, Residual, TwoWayAnova, one_way_anova, two_way_anova,
};
pub use power::{
    MAX_N, MAX_NONCENTRALITY, MAX_POWER, MIN_ALPHA, MIN_DF, SampleSize, noncentral_t_cdf,
    noncentral_t_sf, power, sample_size,
};

/// The confidence level of every interval in this module.
pub const CONFIDENCE_LEVEL: f64 = 0.95;

/// Why a statistic cannot be computed from the data at hand; its `Display`
/// is the sentence shown on the page in place of the number.
///
/// In JSON, everywhere a statistic could stand, the one form
/// `{"not_computable": "<the sentence>", "reason": "<snake_case name>", …}`
/// with the variant's fields beside them (e.g. `"needed": 2, "got": 1`):
/// see [`serialize_computed`] for `Result` fields and `docs/admin.md`.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize)]
// The derived form (tag and fields) is kept as an inherent function, used
// inside the one public form below.
#[serde(remote = "Self", tag = "reason", rename_all = "snake_case")]
pub enum NotComputable {
    #[error("needs at least {needed} observations, has {got}")]
    TooFewObservations { needed: usize, got: usize },
    #[error("no valid participants yet")]
    NoParticipants,
    #[error(
        "−∞ without a lapse rate: {answers} answers chose an option this model gives probability 0"
    )]
    ImpossibleWithoutLapse { answers: usize },
    #[error("zero variance: the values do not vary")]
    ZeroVariance,
    #[error("needs at least 2 groups, has {got}")]
    TooFewGroups { got: usize },
    #[error("factor {factor} needs at least 2 levels with observations, has {got}")]
    TooFewLevels { factor: &'static str, got: usize },
    #[error("group {index} has no observations")]
    EmptyGroup { index: usize },
    #[error("no residual degrees of freedom: each group or cell has a single observation")]
    NoResidualDf,
    #[error("no variation within groups (residual sum of squares is zero)")]
    ZeroResidual,
    #[error("the term has no degrees of freedom in this design (its cells are missing)")]
    NoTermDf,
    #[error("{which} is constant")]
    ConstantInput { which: &'static str },
    #[error("x has {x} values, y has {y}")]
    LengthMismatch { x: usize, y: usize },
    #[error("value {index} is not a finite number")]
    NonFinite { index: usize },
    #[error("the cells do not form a grid: row {row} has {got} columns, row 0 has {expected}")]
    RaggedGrid {
        row: usize,
        got: usize,
        expected: usize,
    },
    #[error("{name} = {value} is outside {allowed}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        allowed: &'static str,
    },
    /// The planner's bound: an effect this small is reported, not searched
    /// for (the normal approximation of its n is above `max_n`).
    #[error(
        "an effect of d = {effect_size} needs about {n_normal:.0} participants per condition, more than the {max_n} any study here can reach"
    )]
    EffectTooSmall {
        effect_size: f64,
        n_normal: f64,
        max_n: f64,
    },
}

impl Serialize for NotComputable {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Json<'a> {
            not_computable: String,
            #[serde(flatten, serialize_with = "NotComputable::serialize")]
            detail: &'a NotComputable,
        }
        Json {
            not_computable: self.to_string(),
            detail: self,
        }
        .serialize(serializer)
    }
}

/// A statistic, or why it cannot be computed.
pub type Result<T> = std::result::Result<T, NotComputable>;

/// Serialises a [`Result`] field as the value itself or the
/// [`NotComputable`] form (not serde's `{"Ok": …}` / `{"Err": …}`).
pub fn serialize_computed<T: Serialize, S: serde::Serializer>(
    r: &Result<T>,
    serializer: S,
) -> std::result::Result<S::Ok, S::Error> {
    match r {
        Ok(v) => v.serialize(serializer),
        Err(e) => e.serialize(serializer),
    }
}

/// A closed interval `[lower, upper]`, in the unit of the statistic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    pub lower: f64,
    pub upper: f64,
}

fn check_finite(x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(NotComputable::NonFinite { index }),
        None => Ok(()),
    }
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sum of squared deviations from the mean (two-pass).
fn sum_sq_dev(x: &[f64], m: f64) -> f64 {
    x.iter().map(|v| (v - m) * (v - m)).sum()
}

/// Whether every value equals the first (so that the variance is exactly
/// zero, whatever rounding the two-pass sum would leave).
fn is_constant(x: &[f64]) -> bool {
    x.iter().all(|&v| v == x[0])
}

/// The two-sided critical value t with P(|T| > t) = 1 − level for T ~ t(df).
fn t_critical(df: f64) -> f64 {
    let dist = StudentsT::new(0.0, 1.0, df).expect("df > 0");
    dist.inverse_cdf(0.5 + CONFIDENCE_LEVEL / 2.0)
}

/// Two-sided p-value of a t statistic with `df` degrees of freedom.
fn t_two_sided_p(t: f64, df: f64) -> f64 {
    let dist = StudentsT::new(0.0, 1.0, df).expect("df > 0");
    (2.0 * dist.sf(t.abs())).min(1.0)
}

/// Upper-tail p-value of an F statistic.
fn f_upper_p(f: f64, df1: f64, df2: f64) -> f64 {
    FisherSnedecor::new(df1, df2).expect("df > 0").sf(f)
}

// ---------------------------------------------------------------------------
// Descriptive summary
// ---------------------------------------------------------------------------

/// Mean of a sample with its spread and the 95 % t-based interval of the
/// mean; all in the unit of the sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Number of observations.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (divisor n − 1); needs n ≥ 2.
    #[serde(serialize_with = "serialize_computed")]
    pub sd: Result<f64>,
    /// mean ± t(0.975, n − 1) · sd / √n; needs n ≥ 2 and sd > 0.
    #[serde(serialize_with = "serialize_computed")]
    pub ci95: Result<Interval>,
}

/// The [`Summary`] of a sample; not computable only for an empty sample or a
/// non-finite value (n = 1 and zero variance give a mean without interval).
pub fn summary(x: &[f64]) -> Result<Summary> {
    check_finite(x)?;
    let n = x.len();
    if n == 0 {
        return Err(NotComputable::TooFewObservations { needed: 1, got: 0 });
    }
    let m = mean(x);
    let (sd, ci95) = if n < 2 {
        let e = NotComputable::TooFewObservations { needed: 2, got: n };
        (Err(e.clone()), Err(e))
    } else if is_constant(x) {
        (Ok(0.0), Err(NotComputable::ZeroVariance))
    } else {
        let sd = (sum_sq_dev(x, m) / (n - 1) as f64).sqrt();
        let half = t_critical((n - 1) as f64) * sd / (n as f64).sqrt();
        (
            Ok(sd),
            Ok(Interval {
                lower: m - half,
                upper: m + half,
            }),
        )
    };
    Ok(Summary {
        n,
        mean: m,
        sd,
        ci95,
    })
}

// ---------------------------------------------------------------------------
// Welch's t-test
// ---------------------------------------------------------------------------

/// Welch's unequal-variance t-test of `a` against `b` (two-sided), as
/// `scipy.stats.ttest_ind(a, b, equal_var=False)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WelchTest {
    pub n_a: usize,
    pub n_b: usize,
    /// t = (mean_a − mean_b) / √(s_a²/n_a + s_b²/n_b), dimensionless.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom (fractional).
    pub df: f64,
    /// Two-sided p-value from t(df).
    pub p: f64,
    /// mean_a − mean_b, in the unit of the samples.
    pub mean_difference: f64,
    /// 95 % interval of the difference, ± t(0.975, df) · standard error, in
    /// the unit of the samples (scipy's `confidence_interval()`).
    pub ci95: Interval,
    /// Cohen's d = (mean_a − mean_b) / s_pooled with
    /// s_pooled² = ((n_a − 1) s_a² + (n_b − 1) s_b²) / (n_a + n_b − 2);
    /// dimensionless.
    pub cohens_d: f64,
}

/// Welch's t-test; needs n ≥ 2 in each sample and a nonzero variance in at
/// least one (one constant sample is fine: df is then n_other − 1, as SciPy).
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Result<WelchTest> {
    check_finite(a)?;
    check_finite(b)?;
    for s in [a, b] {
        if s.len() < 2 {
            return Err(NotComputable::TooFewObservations {
                needed: 2,
                got: s.len(),
            });
        }
    }
    if is_constant(a) && is_constant(b) {
        return Err(NotComputable::ZeroVariance);
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (ma, mb) = (mean(a), mean(b));
    let (ssa, ssb) = (sum_sq_dev(a, ma), sum_sq_dev(b, mb));
    let (va, vb) = (ssa / (na - 1.0), ssb / (nb - 1.0));
    let (ea, eb) = (va / na, vb / nb);
    let se = (ea + eb).sqrt();
    let diff = ma - mb;
    let t = diff / se;
    let df = (ea + eb).powi(2) / (ea * ea / (na - 1.0) + eb * eb / (nb - 1.0));
    let half = t_critical(df) * se;
    let pooled = ((ssa + ssb) / (na + nb - 2.0)).sqrt();
    Ok(WelchTest {
        n_a: a.len(),
        n_b: b.len(),
        t,
        df,
        p: t_two_sided_p(t, df),
        mean_difference: diff,
        ci95: Interval {
            lower: diff - half,
            upper: diff + half,
        },
        cohens_d: diff / pooled,
    })
}

// ---------------------------------------------------------------------------
// Holm's step-down adjustment
// ---------------------------------------------------------------------------

/// Holm-adjusted p-values, in the order given, as statsmodels
/// `multipletests(p, method="holm")[1]`: with p₍₁₎ ≤ … ≤ p₍ₘ₎ sorted,
/// adj₍ᵢ₎ = min(1, max_{j ≤ i} (m − j + 1) p₍ⱼ₎). An empty list gives an
/// empty list; a value outside [0, 1] is refused.
pub fn holm(p: &[f64]) -> Result<Vec<f64>> {
    if let Some(index) = p.iter().position(|v| !(0.0..=1.0).contains(v)) {
        return Err(NotComputable::OutOfRange {
            name: "p",
            value: p[index],
            allowed: "[0, 1]",
        });
    }
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0_f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max((m - rank) as f64 * p[i]);
        adjusted[i] = running.min(1.0);
    }
    Ok(adjusted)
}

// ---------------------------------------------------------------------------
// Pearson's r
// ---------------------------------------------------------------------------

/// Pearson's correlation with its two-sided p-value, as
/// `scipy.stats.pearsonr`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pearson {
    pub n: usize,
    /// r ∈ [−1, 1], dimensionless.
    pub r: f64,
    /// Two-sided p from t = r √((n − 2) / (1 − r²)) on n − 2 df.
    pub p: f64,
}

/// Pearson's r of paired samples; needs n ≥ 3 pairs and neither variable
/// constant.
pub fn pearson(x: &[f64], y: &[f64]) -> Result<Pearson> {
    if x.len() != y.len() {
        return Err(NotComputable::LengthMismatch {
            x: x.len(),
            y: y.len(),
        });
    }
    check_finite(x)?;
    check_finite(y)?;
    let n = x.len();
    if n < 3 {
        return Err(NotComputable::TooFewObservations { needed: 3, got: n });
    }
    if is_constant(x) {
        return Err(NotComputable::ConstantInput { which: "x" });
    }
    if is_constant(y) {
        return Err(NotComputable::ConstantInput { which: "y" });
    }
    let (mx, my) = (mean(x), mean(y));
    let (sx, sy) = (sum_sq_dev(x, mx).sqrt(), sum_sq_dev(y, my).sqrt());
    let r = x
        .iter()
        .zip(y)
        .map(|(a, b)| ((a - mx) / sx) * ((b - my) / sy))
        .sum::<f64>()
        .clamp(-1.0, 1.0);
    let df = (n - 2) as f64;
    let one_minus_r2 = (1.0 - r) * (1.0 + r);
    let p = if one_minus_r2 == 0.0 {
        0.0
    } else {
        t_two_sided_p(r * (df / one_minus_r2).sqrt(), df)
    };
    Ok(Pearson { n, r, p })
}

/// `a` equals `b` to `tol` relative (absolute below 1), for the tests.
#[cfg(test)]
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_one_to_five_has_the_textbook_interval() {
        // mean 3, sd √2.5, t(0.975, 4) = 2.7764451051977987
        let s = summary(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(s.n, 5);
        assert!(close(s.mean, 3.0, 1e-15));
        assert!(close(s.sd.clone().unwrap(), 2.5_f64.sqrt(), 1e-15));
        let half = 2.776_445_105_197_798_7 * 2.5_f64.sqrt() / 5.0_f64.sqrt();
        let ci = s.ci95.unwrap();
        assert!(close(ci.lower, 3.0 - half, 1e-12), "{ci:?}");
        assert!(close(ci.upper, 3.0 + half, 1e-12), "{ci:?}");
    }

    #[test]
    fn summary_of_one_value_or_a_constant_has_no_interval() {
        let one = summary(&[4.0]).unwrap();
        assert_eq!(one.mean, 4.0);
        assert_eq!(
            one.ci95,
            Err(NotComputable::TooFewObservations { needed: 2, got: 1 })
        );
        let flat = summary(&[2.0, 2.0, 2.0]).unwrap();
        assert_eq!(flat.sd, Ok(0.0));
        assert_eq!(flat.ci95, Err(NotComputable::ZeroVariance));
        assert!(summary(&[]).is_err());
        assert_eq!(
            summary(&[1.0, f64::NAN]),
            Err(NotComputable::NonFinite { index: 1 })
        );
    }

    #[test]
    fn welch_of_hand_computed_samples() {
        // a = 1,2,3 (mean 2, var 1), b = 4,6 (mean 5, var 2):
        // se² = 1/3 + 1 = 4/3, t = −3/√(4/3), df = (4/3)² / ((1/3)²/2 + 1²/1)
        let w = welch_t_test(&[1.0, 2.0, 3.0], &[4.0, 6.0]).unwrap();
        let se2: f64 = 4.0 / 3.0;
        assert!(close(w.t, -3.0 / se2.sqrt(), 1e-14));
        assert!(close(w.df, se2 * se2 / (1.0 / 18.0 + 1.0), 1e-14));
        assert!(close(w.mean_difference, -3.0, 1e-15));
        // pooled variance (2·1 + 1·2) / 3 = 4/3
        assert!(close(w.cohens_d, -3.0 / se2.sqrt(), 1e-14));
        assert!(w.ci95.lower < -3.0 && w.ci95.upper > -3.0);
        assert!(w.p > 0.0 && w.p < 1.0);
    }

    #[test]
    fn welch_refuses_small_or_flat_samples() {
        assert_eq!(
            welch_t_test(&[1.0], &[1.0, 2.0]),
            Err(NotComputable::TooFewObservations { needed: 2, got: 1 })
        );
        assert_eq!(
            welch_t_test(&[1.0, 1.0], &[3.0, 3.0, 3.0]),
            Err(NotComputable::ZeroVariance)
        );
        // One flat sample is still a test: df = n_other − 1.
        let w = welch_t_test(&[1.0, 1.0], &[2.0, 3.0, 4.0]).unwrap();
        assert!(close(w.df, 2.0, 1e-14));
    }

    #[test]
    fn holm_multiplies_by_remaining_count_and_keeps_monotone() {
        let adj = holm(&[0.01, 0.04, 0.03, 0.5]).unwrap();
        // sorted 0.01·4, 0.03·3, 0.04·2, 0.5·1 → 0.04, 0.09, max(0.09,0.08), 0.5
        let want = [0.04, 0.09, 0.09, 0.5];
        for (a, w) in adj.iter().zip(want) {
            assert!(close(*a, w, 1e-15), "{adj:?}");
        }
        assert_eq!(holm(&[0.6, 0.7]).unwrap(), vec![1.0, 1.0]);
        assert!(holm(&[]).unwrap().is_empty());
        assert!(holm(&[1.5]).is_err());
    }

    #[test]
    fn pearson_of_a_line_is_one_and_refuses_constants() {
        let p = pearson(&[1.0, 2.0, 3.0, 4.0], &[3.0, 5.0, 7.0, 9.0]).unwrap();
        assert!(close(p.r, 1.0, 1e-15));
        assert_eq!(p.p, 0.0);
        // r = 0.8 on 5 points: t = 0.8 √(3 / 0.36)
        let q = pearson(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1.0, 3.0, 2.0, 5.0, 4.0]).unwrap();
        assert!(close(q.r, 0.8, 1e-14));
        assert!(close(
            q.p,
            t_two_sided_p(0.8 * (3.0 / 0.36_f64).sqrt(), 3.0),
            1e-12
        ));
        assert_eq!(
            pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]),
            Err(NotComputable::ConstantInput { which: "x" })
        );
        assert!(pearson(&[1.0, 2.0], &[1.0, 2.0]).is_err());
        assert!(pearson(&[1.0, 2.0, 3.0], &[1.0, 2.0]).is_err());
    }
}
