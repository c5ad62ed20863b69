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
//!
//! Units: every statistic is in the unit of its input (for the study a
//! confidence score in points, −5…5 per answer or −30…30 per participant,
//! or an accuracy as a fraction correct), except the dimensionless ones (t, F, r, d, p, power) and
//! degrees of freedom and sample sizes (counts). A degenerate input never
//! yields NaN: it yields [`NotComputable`] with the reason, for the page.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, Normal, StudentsT};
use statrs::function::{beta::beta_reg, gamma::ln_gamma};

/// The confidence level of every interval in this module.
pub const CONFIDENCE_LEVEL: f64 = 0.95;

/// Why a statistic cannot be computed from the data at hand; its `Display`
/// is the sentence shown on the page in place of the number.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum NotComputable {
    #[error("needs at least {needed} observations, has {got}")]
    TooFewObservations { needed: usize, got: usize },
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
    #[error("the power is not reached below {max_n} per group")]
    PowerNotReached { max_n: f64 },
}

/// A statistic, or why it cannot be computed.
pub type Result<T> = std::result::Result<T, NotComputable>;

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
    pub sd: Result<f64>,
    /// mean ± t(0.975, n − 1) · sd / √n; needs n ≥ 2 and sd > 0.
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
// ANOVA
// ---------------------------------------------------------------------------

/// An F test: the statistic and its upper-tail p-value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FTest {
    /// F = (SS_term / df_term) / (SS_residual / df_residual), dimensionless.
    pub f: f64,
    pub p: f64,
}

/// One-way ANOVA over k groups, as `scipy.stats.f_oneway`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OneWayAnova {
    /// Between-groups sum of squares Σ nᵢ (ȳᵢ − ȳ)², in the unit² of y.
    pub ss_between: f64,
    /// Within-groups sum of squares Σᵢ Σ (y − ȳᵢ)², in the unit² of y.
    pub ss_within: f64,
    /// k − 1.
    pub df_between: usize,
    /// N − k.
    pub df_within: usize,
    pub f: f64,
    pub p: f64,
}

/// One-way ANOVA; needs ≥ 2 groups, each nonempty (a group of one is fine),
/// N > k, and some variation within groups.
pub fn one_way_anova<G: AsRef<[f64]>>(groups: &[G]) -> Result<OneWayAnova> {
    let k = groups.len();
    if k < 2 {
        return Err(NotComputable::TooFewGroups { got: k });
    }
    for (index, g) in groups.iter().enumerate() {
        check_finite(g.as_ref())?;
        if g.as_ref().is_empty() {
            return Err(NotComputable::EmptyGroup { index });
        }
    }
    let n: usize = groups.iter().map(|g| g.as_ref().len()).sum();
    if n <= k {
        return Err(NotComputable::NoResidualDf);
    }
    let grand = groups.iter().flat_map(|g| g.as_ref()).sum::<f64>() / n as f64;
    let (mut ss_between, mut ss_within) = (0.0, 0.0);
    let mut all_constant = true;
    for g in groups {
        let g = g.as_ref();
        let m = mean(g);
        ss_between += g.len() as f64 * (m - grand) * (m - grand);
        ss_within += sum_sq_dev(g, m);
        all_constant &= is_constant(g);
    }
    if all_constant {
        return Err(NotComputable::ZeroResidual);
    }
    let (df_between, df_within) = (k - 1, n - k);
    let f = (ss_between / df_between as f64) / (ss_within / df_within as f64);
    Ok(OneWayAnova {
        ss_between,
        ss_within,
        df_between,
        df_within,
        f,
        p: f_upper_p(f, df_between as f64, df_within as f64),
    })
}

/// One term of an ANOVA table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnovaTerm {
    /// Type II sum of squares, in the unit² of y.
    pub sum_sq: f64,
    /// Degrees of freedom: the rank the term adds to the design.
    pub df: usize,
    /// The F test of the term; not computable when df = 0.
    pub test: Result<FTest>,
}

/// The residual line of an ANOVA table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Residual {
    /// Residual sum of squares of the full model, in the unit² of y.
    pub sum_sq: f64,
    /// N − rank of the full model's design.
    pub df: usize,
}

/// Two-way ANOVA with interaction, Type II sums of squares, as statsmodels
/// `anova_lm(ols("y ~ C(a)*C(b)", data).fit(), typ=2)` on a complete design.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TwoWayAnova {
    /// Observations used.
    pub n: usize,
    /// Factor A (the rows of the grid): SS(A | B).
    pub a: AnovaTerm,
    /// Factor B (the columns of the grid): SS(B | A).
    pub b: AnovaTerm,
    /// The interaction: SS(A×B | A, B).
    pub interaction: AnovaTerm,
    pub residual: Residual,
}

/// Least-squares projection of `y` on the columns of `x`: the fitted values
/// and the rank of `x` (singular values above `max σ · max(N, p) · ε`, the
/// rule of numpy's `matrix_rank`).
fn project(x: &DMatrix<f64>, y: &DVector<f64>) -> (DVector<f64>, usize) {
    let svd = x.clone().svd(true, false);
    let u = svd.u.expect("U requested");
    let s = &svd.singular_values;
    let tol = s.max() * x.nrows().max(x.ncols()) as f64 * f64::EPSILON;
    let mut fitted = DVector::zeros(y.len());
    let mut rank = 0;
    for (i, &si) in s.iter().enumerate() {
        if si > tol {
            let ui = u.column(i);
            fitted += ui * ui.dot(y);
            rank += 1;
        }
    }
    (fitted, rank)
}

/// Two-way ANOVA over a grid of cells: `cells[i][j]` holds the observations
/// at level i of factor A and level j of factor B. Cells may be empty: every
/// degree of freedom comes from the rank of the design matrices (treatment
/// coding), so a missing cell costs the interaction one df instead of
/// producing a spurious term. Sums of squares by model comparison:
///
/// - SS(A | B)      = RSS(B) − RSS(A + B)
/// - SS(B | A)      = RSS(A) − RSS(A + B)
/// - SS(A×B | A, B) = RSS(A + B) − RSS(A × B)
///
/// each computed as ‖ŷ_larger − ŷ_smaller‖² (nested projections), with
/// df = the difference of the two designs' ranks.
pub fn two_way_anova<C: AsRef<[f64]>>(cells: &[Vec<C>]) -> Result<TwoWayAnova> {
    let levels_b = cells.first().map_or(0, Vec::len);
    for (row, r) in cells.iter().enumerate() {
        if r.len() != levels_b {
            return Err(NotComputable::RaggedGrid {
                row,
                got: r.len(),
                expected: levels_b,
            });
        }
    }
    let levels_a = cells.len();
    let mut obs: Vec<(usize, usize, f64)> = Vec::new();
    for (i, r) in cells.iter().enumerate() {
        for (j, c) in r.iter().enumerate() {
            check_finite(c.as_ref())?;
            obs.extend(c.as_ref().iter().map(|&y| (i, j, y)));
        }
    }
    let used = |along_a: bool| {
        let count = if along_a { levels_a } else { levels_b };
        (0..count)
            .filter(|&l| {
                obs.iter()
                    .any(|&(i, j, _)| if along_a { i == l } else { j == l })
            })
            .count()
    };
    for (along_a, factor) in [(true, "A"), (false, "B")] {
        let got = used(along_a);
        if got < 2 {
            return Err(NotComputable::TooFewLevels { factor, got });
        }
    }
    let n = obs.len();
    let grand = obs.iter().map(|o| o.2).sum::<f64>() / n as f64;
    // Centred: the fits all have an intercept, so nothing changes but the
    // rounding.
    let y = DVector::from_iterator(n, obs.iter().map(|o| o.2 - grand));

    // Treatment coding: intercept, A levels 1.., B levels 1.., products.
    let indicator = |on: bool| if on { 1.0 } else { 0.0 };
    let design = |with_a: bool, with_b: bool, with_ab: bool| {
        let rows: Vec<Vec<f64>> = obs
            .iter()
            .map(|&(i, j, _)| {
                let mut row = vec![1.0];
                if with_a {
                    row.extend((1..levels_a).map(|l| indicator(i == l)));
                }
                if with_b {
                    row.extend((1..levels_b).map(|m| indicator(j == m)));
                }
                if with_ab {
                    for l in 1..levels_a {
                        row.extend((1..levels_b).map(|m| indicator(i == l && j == m)));
                    }
                }
                row
            })
            .collect();
        DMatrix::from_fn(n, rows[0].len(), |r, c| rows[r][c])
    };
    let (fit_a, rank_a) = project(&design(true, false, false), &y);
    let (fit_b, rank_b) = project(&design(false, true, false), &y);
    let (fit_add, rank_add) = project(&design(true, true, false), &y);
    let (fit_full, rank_full) = project(&design(true, true, true), &y);

    if n <= rank_full {
        return Err(NotComputable::NoResidualDf);
    }
    let df_res = n - rank_full;
    // Zero exactly when every cell is constant; the projection would leave
    // rounding noise of order ε‖y‖ instead.
    let cells_constant = cells
        .iter()
        .flatten()
        .all(|c| c.as_ref().is_empty() || is_constant(c.as_ref()));
    if cells_constant {
        return Err(NotComputable::ZeroResidual);
    }
    let rss = (&y - &fit_full).norm_squared();
    let mse = rss / df_res as f64;
    let term = |larger: &DVector<f64>, smaller: &DVector<f64>, df: usize| {
        let sum_sq = (larger - smaller).norm_squared();
        let test = if df == 0 {
            Err(NotComputable::NoTermDf)
        } else {
            let f = sum_sq / df as f64 / mse;
            Ok(FTest {
                f,
                p: f_upper_p(f, df as f64, df_res as f64),
            })
        };
        AnovaTerm { sum_sq, df, test }
    };
    Ok(TwoWayAnova {
        n,
        a: term(&fit_add, &fit_b, rank_add - rank_b),
        b: term(&fit_add, &fit_a, rank_add - rank_a),
        interaction: term(&fit_full, &fit_add, rank_full - rank_add),
        residual: Residual {
            sum_sq: rss,
            df: df_res,
        },
    })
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

// ---------------------------------------------------------------------------
// Power and sample size of the two-sided two-sample t-test
// ---------------------------------------------------------------------------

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

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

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
    fn one_way_anova_of_hand_computed_groups() {
        // groups 1,2,3 | 4,5,6: SSB = 2·3·1.5² = 13.5, SSW = 4, F = 13.5 / 1
        let a = one_way_anova(&[vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]).unwrap();
        assert!(close(a.ss_between, 13.5, 1e-14));
        assert!(close(a.ss_within, 4.0, 1e-14));
        assert_eq!((a.df_between, a.df_within), (1, 4));
        assert!(close(a.f, 13.5, 1e-14));
        // F(1, 4) = t(4)²: p equals the pooled t-test's
        assert!(close(a.p, t_two_sided_p(13.5_f64.sqrt(), 4.0), 1e-12));
    }

    #[test]
    fn one_way_anova_refuses_degenerate_designs() {
        assert_eq!(
            one_way_anova(&[vec![1.0, 2.0]]),
            Err(NotComputable::TooFewGroups { got: 1 })
        );
        assert_eq!(
            one_way_anova(&[vec![1.0, 2.0], vec![]]),
            Err(NotComputable::EmptyGroup { index: 1 })
        );
        assert_eq!(
            one_way_anova(&[vec![1.0], vec![2.0]]),
            Err(NotComputable::NoResidualDf)
        );
        assert_eq!(
            one_way_anova(&[vec![1.0, 1.0], vec![2.0, 2.0]]),
            Err(NotComputable::ZeroResidual)
        );
    }

    #[test]
    fn two_way_anova_of_a_balanced_additive_grid() {
        // y = row effect (0, 2) + column effect (0, 1) ± 1: no interaction.
        let cells = vec![
            vec![vec![-1.0, 1.0], vec![0.0, 2.0]],
            vec![vec![1.0, 3.0], vec![2.0, 4.0]],
        ];
        let t = two_way_anova(&cells).unwrap();
        // balanced: SS_A = 8·1² = 8, SS_B = 8·0.5² = 2, SS_AB = 0, RSS = 8
        assert!(close(t.a.sum_sq, 8.0, 1e-12), "{t:?}");
        assert!(close(t.b.sum_sq, 2.0, 1e-12), "{t:?}");
        assert!(t.interaction.sum_sq.abs() < 1e-12, "{t:?}");
        assert!(close(t.residual.sum_sq, 8.0, 1e-12), "{t:?}");
        assert_eq!(
            (t.a.df, t.b.df, t.interaction.df, t.residual.df),
            (1, 1, 1, 4)
        );
        assert!(close(t.a.test.clone().unwrap().f, 4.0, 1e-12));
    }

    #[test]
    fn two_way_anova_with_an_empty_cell_gives_the_interaction_one_df() {
        // 3 × 2 with cell (2, 1) empty, as study 1's strategy condition.
        let cells = vec![
            vec![vec![1.0, 2.0, 4.0], vec![2.0, 3.0]],
            vec![vec![3.0, 5.0], vec![1.0, 4.0, 4.0]],
            vec![vec![2.0, 6.0, 7.0], vec![]],
        ];
        let t = two_way_anova(&cells).unwrap();
        assert_eq!((t.a.df, t.b.df, t.interaction.df), (2, 1, 1));
        assert_eq!(t.residual.df, 13 - 5);
        // RSS of the cell-means model, by hand.
        let rss: f64 = cells
            .iter()
            .flatten()
            .filter(|c| !c.is_empty())
            .map(|c| sum_sq_dev(c, mean(c)))
            .sum();
        assert!(close(t.residual.sum_sq, rss, 1e-12));
    }

    #[test]
    fn two_way_anova_without_spare_cells_has_no_interaction_test() {
        // Only the three cells of a "corner": the interaction adds no rank.
        let cells = vec![
            vec![vec![1.0, 2.0], vec![3.0, 5.0]],
            vec![vec![2.0, 4.0], vec![]],
        ];
        let t = two_way_anova(&cells).unwrap();
        assert_eq!(t.interaction.df, 0);
        assert_eq!(t.interaction.test, Err(NotComputable::NoTermDf));
        assert!(t.a.test.is_ok() && t.b.test.is_ok());
        let ragged = vec![vec![vec![1.0]], vec![vec![1.0], vec![2.0]]];
        assert!(matches!(
            two_way_anova(&ragged),
            Err(NotComputable::RaggedGrid { row: 1, .. })
        ));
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
