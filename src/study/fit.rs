//! Fitting the user models to the answers people gave (beyond the paper,
//! which ends on "more work is needed to investigate what an appropriate
//! model for user inferences would be"; issue 25). Pure: the design (what
//! each group of participants was shown and asked) and their choices in,
//! maximum-likelihood fits out. The formulas are in `docs/statistics.md`,
//! "Fitting the user models".
//!
//! * **Choice rule** — the in-silico pilot's (`teaching::pilot`): a learner
//!   of model M who saw group g's training examples holds the belief
//!   b(θ) ∝ Πₑ l_θ(e) over Θ and picks option j of a question with
//!   probability π_j = Σ_θ b(θ)·share_θ(j) (ties within the pilot's
//!   tolerance share θ's weight). With a lapse rate ε a person answers at
//!   random instead: P(j) = (1 − ε)·π_j + ε/4.
//! * **Likelihood** — of every answer of every participant, independent
//!   given the model: ln L = Σ n_{gqj}·ln P_{gqj}, with n the number of
//!   participants of group g who chose option j of question q. The counts
//!   are all the fit needs, so 10,000 participants cost no more than 10.
//! * **Maximisation** — ε ∈ [0, 1] is profiled out exactly for each value
//!   of the model's parameter (ln L is concave in ε: [`best_lapse`]). The
//!   parameter (τ or λ) is searched in log₁₀ space over [−5, 5] (the range
//!   of teaching's grid) on a grid of 20 points per decade; then refined:
//!   for a probabilistic model by golden-section search between the best
//!   grid point's neighbours, to 10⁻¹⁰ in log₁₀ λ; for a deterministic
//!   model exactly, since its likelihood is a step function of τ that only
//!   changes where τ crosses a hypothesis's largest distance over a group's
//!   examples — every such value in the range is tried, and the estimate
//!   is the smallest τ of the best step, reported with the step's interval.
//! * **Comparison** — AIC = 2k − 2 ln L, BIC = k·ln n (n answers), Akaike
//!   weights, and the likelihood-ratio test against the chance model
//!   (every answer a guess among four), df = k. The chance model is the
//!   boundary ε = 1 of every other, so the χ² p-value is conservative.
//!
//! Bootstrap intervals and model-win shares are in [`bootstrap`],
//! simulated identifiability (recovery) in [`recovery`].

use std::fmt;
use std::str::FromStr;

use rayon::prelude::*;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::stats::{NotComputable, serialize_computed};
use crate::teaching::models::{Metric, ModelKind, UserModel};

pub use design::{Choice, Counts, Design, DesignGroup, FitError, Responses};
pub use lapse::{best_lapse, best_lapse_from, log_likelihood};

pub mod bootstrap;
mod design;
pub mod fitted;
mod lapse;
pub mod recovery;
pub mod report;
#[cfg(test)]
mod tests;

/// The lower end of the parameter search, log₁₀ (τ or λ ≥ 10⁻⁵).
pub const LOG10_MIN: f64 = -5.0;
/// The upper end of the parameter search, log₁₀ (τ or λ ≤ 10⁵).
pub const LOG10_MAX: f64 = 5.0;
/// Grid points per decade of the parameter search.
pub const GRID_PER_DECADE: usize = 20;
/// The lapse rate's Newton steps stop when a step is this small (the
/// rounding of g(ε) itself moves ε by about 10⁻¹⁴ near the root).
pub const LAPSE_TOLERANCE: f64 = 1e-12;
/// Golden-section search stops when the bracket is this narrow (log₁₀).
pub const REFINE_TOLERANCE: f64 = 1e-10;

/// The search grid, log₁₀ of the parameter: −5, −4.95, …, 5 (201 points,
/// each computed as (k − 100)/20 so that it is the same number everywhere).
pub fn grid() -> Vec<f64> {
    let half = 5 * GRID_PER_DECADE as i64;
    (-half..=half)
        .map(|k| k as f64 / GRID_PER_DECADE as f64)
        .collect()
}

/// A model the fit compares: one of the six user models, or chance.
/// How far a model's maximum is searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// Golden-section or exact step search after the grid (reported fits).
    Refined,
    /// The best grid point, with a parabolic step for probabilistic models
    /// (bootstrap and recovery).
    Grid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FitModel {
    User(ModelKind),
    Chance,
}

impl FitModel {
    /// The six user models in Table 2's order, then chance.
    pub const ALL: [FitModel; 7] = [
        FitModel::User(ModelKind::Exact),
        FitModel::User(ModelKind::DetReward),
        FitModel::User(ModelKind::DetEuclid),
        FitModel::User(ModelKind::Strategy),
        FitModel::User(ModelKind::ProbReward),
        FitModel::User(ModelKind::ProbEuclid),
        FitModel::Chance,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FitModel::User(k) => k.name(),
            FitModel::Chance => "chance",
        }
    }

    /// k of AIC and BIC: the lapse rate, and τ or λ where the model has one.
    pub fn free_parameters(self) -> usize {
        match self {
            FitModel::Chance => 0,
            FitModel::User(k) if k.has_parameter() => 2,
            FitModel::User(_) => 1,
        }
    }

    fn index(self) -> usize {
        FitModel::ALL
            .iter()
            .position(|&m| m == self)
            .expect("every model is listed")
    }
}

impl fmt::Display for FitModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for FitModel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown model {0:?}: expected one of exact, det-reward, det-euclid, strategy, prob-reward, prob-euclid, chance"
)]
pub struct UnknownFitModel(pub String);

impl FromStr for FitModel {
    type Err = UnknownFitModel;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "chance" {
            return Ok(FitModel::Chance);
        }
        s.parse()
            .map(FitModel::User)
            .map_err(|_| UnknownFitModel(s.to_string()))
    }
}

/// The likelihood-ratio test of a model against chance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LikelihoodRatio {
    /// 2·(ln L_model − ln L_chance).
    pub statistic: f64,
    pub df: usize,
    /// P(χ²_df ≥ statistic).
    pub p_value: f64,
}

/// One model's maximum-likelihood fit to one scope's answers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelFit {
    pub model: FitModel,
    /// k of AIC and BIC.
    pub free_parameters: usize,
    /// τ or λ at the maximum (null for exact, strategy and chance).
    pub parameter: Option<f64>,
    pub log10_parameter: Option<f64>,
    /// Deterministic models: the interval [lower, upper) of τ on which the
    /// likelihood is at its maximum (the estimate is its lower end).
    pub parameter_interval: Option<[f64; 2]>,
    /// ε at the maximum.
    pub lapse: f64,
    pub log_likelihood: f64,
    /// ln L with ε = 0 at the same parameter, or why it is −∞ (a chosen
    /// option the model gives probability 0).
    #[serde(serialize_with = "serialize_computed")]
    pub without_lapse: Result<f64, NotComputable>,
    pub aic: f64,
    pub bic: f64,
    /// AIC − the smallest AIC of the scope.
    pub delta_aic: f64,
    /// exp(−Δ/2) / Σ exp(−Δ/2) over the scope's models.
    pub akaike_weight: f64,
    /// Against chance (null for chance itself).
    pub vs_chance: Option<LikelihoodRatio>,
    /// The parameter ended at an end of the searched range.
    pub at_range_end: bool,
}

/// The fits of every model to one scope (all participants, or one
/// condition's).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScopeFit {
    pub participants: usize,
    pub answers: usize,
    /// One per model, in [`FitModel::ALL`]'s order.
    pub models: Vec<ModelFit>,
    /// The model of smallest AIC (ties: fewer parameters, then the order
    /// of [`FitModel::ALL`]).
    pub best: FitModel,
    /// The model of smallest BIC (the same ties).
    pub best_bic: FitModel,
}

impl ScopeFit {
    pub fn get(&self, m: FitModel) -> &ModelFit {
        &self.models[m.index()]
    }
}

/// A model's maximum before the information criteria are added.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Maximum {
    pub log10_parameter: Option<f64>,
    pub interval: Option<[f64; 2]>,
    pub lapse: f64,
    pub log_likelihood: f64,
}

/// Each parameterised model's predictions on the grid, computed once per
/// design and shared by every fit of it (bootstrap resamples, recovery's
/// simulated studies).
#[derive(Debug, Clone)]
pub struct Fitter<'a> {
    pub design: &'a Design,
    pub grid: Vec<f64>,
    /// [model][grid point]: groups × questions × 4 (empty for models
    /// without a parameter).
    on_grid: Vec<Vec<Vec<f64>>>,
    /// [model]: the predictions of exact and strategy (empty otherwise).
    fixed: Vec<Vec<f64>>,
}

impl<'a> Fitter<'a> {
    pub fn new(design: &'a Design) -> Fitter<'a> {
        let grid = grid();
        let users: Vec<ModelKind> = ModelKind::ALL.to_vec();
        let on_grid = users
            .iter()
            .map(|&k| {
                if k.has_parameter() {
                    grid.par_iter()
                        .map(|&x| design.predictions(&k.with_parameter(10f64.powf(x))))
                        .collect()
                } else {
                    Vec::new()
                }
            })
            .collect();
        let fixed = users
            .iter()
            .map(|&k| {
                if k.has_parameter() {
                    Vec::new()
                } else {
                    design.predictions(&k.with_parameter(0.0))
                }
            })
            .collect();
        Fitter {
            design,
            grid,
            on_grid,
            fixed,
        }
    }

    /// Every group's index (the pooled scope).
    pub fn all_groups(&self) -> Vec<usize> {
        (0..self.design.groups.len()).collect()
    }

    /// The cells of `flat` (groups × block) that belong to `scope`.
    /// (Consecutive groups, as the pooled scope and a single condition
    /// are, are one slice of `flat`: borrowed, not copied.)
    fn gather<'f>(&self, flat: &'f [f64], scope: &[usize]) -> std::borrow::Cow<'f, [f64]> {
        let block = self.design.block();
        let consecutive = scope.windows(2).all(|w| w[1] == w[0] + 1);
        match (scope.first(), scope.last()) {
            (Some(&first), Some(&last)) if consecutive => {
                std::borrow::Cow::Borrowed(&flat[first * block..(last + 1) * block])
            }
            _ => scope
                .iter()
                .flat_map(|&g| flat[g * block..(g + 1) * block].iter().copied())
                .collect(),
        }
    }

    fn predict_scope(&self, model: &UserModel, scope: &[usize]) -> Vec<f64> {
        let block = self.design.block();
        let mut out = vec![0.0; scope.len() * block];
        for (o, &g) in out.chunks_mut(block).zip(scope) {
            self.design.group_predictions(g, model, o);
        }
        out
    }

    /// The maximum of `model` on the scope's counts (`counts` already
    /// gathered to `scope`), searched as `search` says.
    pub fn maximum(
        &self,
        model: FitModel,
        counts: &[f64],
        scope: &[usize],
        search: Search,
    ) -> Maximum {
        let kind = match model {
            FitModel::Chance => {
                let total: f64 = counts.iter().sum();
                return Maximum {
                    log10_parameter: None,
                    interval: None,
                    lapse: 1.0,
                    log_likelihood: total * 0.25f64.ln(),
                };
            }
            FitModel::User(k) => k,
        };
        let m = model.index();
        if !kind.has_parameter() {
            let pi = self.gather(&self.fixed[m], scope);
            let (lapse, ll) = best_lapse(counts, &pi);
            return Maximum {
                log10_parameter: None,
                interval: None,
                lapse,
                log_likelihood: ll,
            };
        }
        let mut previous = 0.5;
        let profile: Vec<(f64, f64)> = self.on_grid[m]
            .iter()
            .map(|pi| {
                let best = best_lapse_from(counts, &self.gather(pi, scope), previous);
                previous = best.0;
                best
            })
            .collect();
        let k = first_best(profile.iter().map(|p| p.1));
        let at_grid = Maximum {
            log10_parameter: Some(self.grid[k]),
            interval: None,
            lapse: profile[k].0,
            log_likelihood: profile[k].1,
        };
        let deterministic = matches!(kind, ModelKind::DetReward | ModelKind::DetEuclid);
        match (search, deterministic) {
            (Search::Grid, true) => at_grid,
            (Search::Grid, false) => self.parabolic(at_grid, k, &profile),
            (Search::Refined, true) => self.exact_steps(kind, counts, scope, at_grid),
            (Search::Refined, false) => self.golden(kind, counts, scope, k),
        }
    }

    fn parabolic(&self, at_grid: Maximum, k: usize, profile: &[(f64, f64)]) -> Maximum {
        if k == 0 || k + 1 == profile.len() {
            return at_grid;
        }
        let (a, b, c) = (profile[k - 1].1, profile[k].1, profile[k + 1].1);
        let curvature = a - 2.0 * b + c;
        if curvature.is_nan() || curvature >= 0.0 || !a.is_finite() || !c.is_finite() {
            return at_grid;
        }
        let h = self.grid[k + 1] - self.grid[k];
        let shift = (0.5 * h * (a - c) / curvature).clamp(-h, h);
        Maximum {
            log10_parameter: Some(self.grid[k] + shift),
            ..at_grid
        }
    }

    fn golden(&self, kind: ModelKind, counts: &[f64], scope: &[usize], k: usize) -> Maximum {
        let lo = self.grid[k.saturating_sub(1)];
        let hi = self.grid[(k + 1).min(self.grid.len() - 1)];
        let f = |x: f64| {
            best_lapse(
                counts,
                &self.predict_scope(&kind.with_parameter(10f64.powf(x)), scope),
            )
        };
        let r = (5f64.sqrt() - 1.0) / 2.0;
        let (mut a, mut b) = (lo, hi);
        let mut c = b - r * (b - a);
        let mut d = a + r * (b - a);
        let (mut fc, mut fd) = (f(c), f(d));
        while b - a > REFINE_TOLERANCE {
            if fc.1 >= fd.1 {
                b = d;
                d = c;
                fd = fc;
                c = b - r * (b - a);
                fc = f(c);
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + r * (b - a);
                fd = f(d);
            }
        }
        // The best point seen among the grid point and the last two.
        let grid_point = f(self.grid[k]);
        let mut best = (self.grid[k], grid_point);
        for cand in [(c, fc), (d, fd)] {
            if cand.1.1 > best.1.1 {
                best = cand;
            }
        }
        Maximum {
            log10_parameter: Some(best.0),
            interval: None,
            lapse: best.1.0,
            log_likelihood: best.1.1,
        }
    }

    fn exact_steps(
        &self,
        kind: ModelKind,
        counts: &[f64],
        scope: &[usize],
        at_grid: Maximum,
    ) -> Maximum {
        let metric = if kind == ModelKind::DetReward {
            Metric::Reward
        } else {
            Metric::Euclidean
        };
        let taus = self.design.thresholds(metric, scope);
        let fits: Vec<(f64, f64)> = taus
            .par_iter()
            .map(|&t| best_lapse(counts, &self.predict_scope(&kind.with_parameter(t), scope)))
            .collect();
        let k = first_best(fits.iter().map(|p| p.1));
        if fits[k].1 < at_grid.log_likelihood - TIE * (1.0 + at_grid.log_likelihood.abs()) {
            // Cannot happen (every grid value lies on one of the steps);
            // keep the grid's if rounding says otherwise.
            return at_grid;
        }
        let upper = taus.get(k + 1).copied().unwrap_or(10f64.powf(LOG10_MAX));
        Maximum {
            log10_parameter: Some(taus[k].log10()),
            interval: Some([taus[k], upper]),
            lapse: fits[k].0,
            log_likelihood: fits[k].1,
        }
    }

    /// Every model's fit to the groups in `scope` of `counts`.
    pub fn fit_scope(
        &self,
        counts: &Counts,
        scope: &[usize],
        search: Search,
    ) -> Result<ScopeFit, NotComputable> {
        let participants: usize = scope.iter().map(|&g| counts.per_group[g]).sum();
        if participants == 0 {
            return Err(NotComputable::NoParticipants);
        }
        let cells = self.gather(&counts.cells, scope);
        let answers = participants * self.design.questions.len();
        let maxima: Vec<Maximum> = FitModel::ALL
            .par_iter()
            .map(|&m| self.maximum(m, &cells, scope, search))
            .collect();
        Ok(self.compare(&maxima, &cells, scope, participants, answers))
    }

    fn compare(
        &self,
        maxima: &[Maximum],
        cells: &[f64],
        scope: &[usize],
        participants: usize,
        answers: usize,
    ) -> ScopeFit {
        let chance = maxima[FitModel::Chance.index()].log_likelihood;
        let n = answers as f64;
        let aic: Vec<f64> = FitModel::ALL
            .iter()
            .zip(maxima)
            .map(|(m, x)| 2.0 * m.free_parameters() as f64 - 2.0 * x.log_likelihood)
            .collect();
        let best_aic = aic.iter().copied().fold(f64::INFINITY, f64::min);
        let weights: Vec<f64> = aic.iter().map(|a| (-(a - best_aic) / 2.0).exp()).collect();
        let total: f64 = weights.iter().sum();
        let models: Vec<ModelFit> = FitModel::ALL
            .iter()
            .zip(maxima)
            .enumerate()
            .map(|(i, (&m, x))| {
                let k = m.free_parameters();
                let ll = x.log_likelihood;
                let parameter = x.log10_parameter.map(|l| 10f64.powf(l));
                ModelFit {
                    model: m,
                    free_parameters: k,
                    parameter,
                    log10_parameter: x.log10_parameter,
                    parameter_interval: x.interval,
                    lapse: x.lapse,
                    log_likelihood: ll,
                    without_lapse: self.without_lapse(m, parameter, cells, scope),
                    aic: aic[i],
                    bic: k as f64 * n.ln() - 2.0 * ll,
                    delta_aic: aic[i] - best_aic,
                    akaike_weight: weights[i] / total,
                    vs_chance: (m != FitModel::Chance).then(|| likelihood_ratio(ll, chance, k)),
                    at_range_end: x
                        .log10_parameter
                        .is_some_and(|l| l <= LOG10_MIN + 1e-12 || l >= LOG10_MAX - 1e-12),
                }
            })
            .collect();
        let bic: Vec<f64> = models.iter().map(|m| m.bic).collect();
        ScopeFit {
            participants,
            answers,
            best: best_of(&aic),
            best_bic: best_of(&bic),
            models,
        }
    }

    fn without_lapse(
        &self,
        m: FitModel,
        parameter: Option<f64>,
        cells: &[f64],
        scope: &[usize],
    ) -> Result<f64, NotComputable> {
        let pi = match m {
            FitModel::Chance => return Ok(cells.iter().sum::<f64>() * 0.25f64.ln()),
            FitModel::User(k) => {
                self.predict_scope(&k.with_parameter(parameter.unwrap_or(0.0)), scope)
            }
        };
        let impossible: f64 = cells
            .iter()
            .zip(&pi)
            .filter(|(n, p)| **n > 0.0 && **p == 0.0)
            .map(|(n, _)| n)
            .sum();
        if impossible > 0.0 {
            return Err(NotComputable::ImpossibleWithoutLapse {
                answers: impossible as usize,
            });
        }
        Ok(log_likelihood(cells, &pi, 0.0))
    }
}

/// Log-likelihoods within this relative distance of each other are equal:
/// plateaus of a deterministic model differ by rounding alone (π = 1 −
/// 2 ulp where every kept θ agrees), and the estimate must not depend on
/// it.
pub const TIE: f64 = 1e-10;

/// The first index whose value is within [`TIE`] of the largest (the
/// smallest parameter among equal maxima).
fn first_best(mut values: impl Iterator<Item = f64> + Clone) -> usize {
    let max = values.clone().fold(f64::NEG_INFINITY, f64::max);
    values
        .position(|v| v >= max - TIE * (1.0 + max.abs()))
        .unwrap_or(0)
}

/// The model of the smallest criterion (AIC or BIC, one per model in
/// [`FitModel::ALL`]'s order); ties (within 10⁻⁹) go to fewer parameters,
/// then to the earlier model.
pub fn best_of(criterion: &[f64]) -> FitModel {
    let min = criterion.iter().copied().fold(f64::INFINITY, f64::min);
    FitModel::ALL
        .iter()
        .zip(criterion)
        .filter(|(_, a)| **a - min <= 1e-9 * (1.0 + min.abs()))
        .map(|(m, _)| *m)
        .min_by_key(|m| (m.free_parameters(), m.index()))
        .expect("at least one model")
}

fn likelihood_ratio(ll: f64, chance: f64, df: usize) -> LikelihoodRatio {
    let statistic = (2.0 * (ll - chance)).max(0.0);
    let p_value = if df == 0 {
        1.0
    } else {
        ChiSquared::new(df as f64).expect("df > 0").sf(statistic)
    };
    LikelihoodRatio {
        statistic,
        df,
        p_value,
    }
}
