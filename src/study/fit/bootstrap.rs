//! The participant bootstrap of the fit: resample the participants of each
//! group with replacement (stratified, so every resample keeps each
//! condition's size), refit every model, and report per model the share of
//! resamples it wins (smallest AIC, ties as [`super::best_of`]) and the
//! 95 % percentile intervals (type 7 quantiles, [`quantile`]) of its
//! estimates, of its ln L and of its ΔAIC (its AIC minus the smallest AIC
//! of the same resample).
//!
//! Each resample fits on the grid (20 points per decade, a parabolic step
//! for the probabilistic models; see [`Fitter::maximum`]), not with the
//! point fit's refinement: an interval is far wider than the grid's step,
//! and this keeps 1,000 resamples of 10,000 participants within seconds.
//! Resample r draws from its own ChaCha8 stream of the seed, so the result
//! does not depend on the number of threads.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::{Counts, FitModel, Fitter, Responses, Search};
use crate::quantile::quantile;

/// Resamples when none are asked for.
pub const DEFAULT_RESAMPLES: usize = 1000;

/// One model over the resamples of one scope.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BootstrapModel {
    pub model: FitModel,
    /// Share of resamples in which this model had the smallest AIC.
    pub wins: f64,
    /// 2.5th and 97.5th percentiles of log₁₀ τ or λ (null without one).
    pub log10_parameter_ci95: Option<[f64; 2]>,
    /// 2.5th and 97.5th percentiles of ε.
    pub lapse_ci95: [f64; 2],
    /// 2.5th and 97.5th percentiles of ln L (nats).
    pub log_likelihood_ci95: [f64; 2],
    /// 2.5th and 97.5th percentiles of ΔAIC, each resample's AIC of this
    /// model minus the smallest AIC of that resample: the comparison is
    /// paired, so the resamples' shared variation (a resample of easier
    /// participants raises every model's ln L) cancels.
    pub delta_aic_ci95: [f64; 2],
}

/// The bootstrap of one scope.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bootstrap {
    pub resamples: usize,
    pub seed: u64,
    /// In [`FitModel::ALL`]'s order.
    pub models: Vec<BootstrapModel>,
}

/// What one resample's fit of one scope gave, per model, and the winner.
struct Draw {
    estimates: Vec<Estimate>,
    best: FitModel,
}

struct Estimate {
    log10_parameter: Option<f64>,
    lapse: f64,
    log_likelihood: f64,
    delta_aic: f64,
}

/// The bootstrap of every scope in `scopes` (each a list of group indices)
/// from the same `resamples` resamples of `participants`. A scope without
/// participants gets None.
pub fn bootstrap(
    fitter: &Fitter<'_>,
    participants: &[Responses],
    scopes: &[Vec<usize>],
    resamples: usize,
    seed: u64,
) -> Vec<Option<Bootstrap>> {
    let groups = fitter.design.groups.len();
    let mut members: Vec<Vec<&Responses>> = vec![Vec::new(); groups];
    for p in participants {
        members[p.group].push(p);
    }
    let block = fitter.design.block();
    let draws: Vec<Vec<Option<Draw>>> = (0..resamples)
        .into_par_iter()
        .map(|r| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(r as u64);
            let mut cells = vec![0.0; groups * block];
            for (g, list) in members.iter().enumerate() {
                for _ in 0..list.len() {
                    let p = list[rng.random_range(0..list.len())];
                    for (q, &j) in p.choices.iter().enumerate() {
                        cells[g * block + q * 4 + j] += 1.0;
                    }
                }
            }
            let counts = Counts {
                cells,
                per_group: members.iter().map(Vec::len).collect(),
            };
            scopes
                .iter()
                .map(|scope| {
                    let fit = fitter.fit_scope(&counts, scope, Search::Grid).ok()?;
                    Some(Draw {
                        estimates: fit
                            .models
                            .iter()
                            .map(|m| Estimate {
                                log10_parameter: m.log10_parameter,
                                lapse: m.lapse,
                                log_likelihood: m.log_likelihood,
                                delta_aic: m.delta_aic,
                            })
                            .collect(),
                        best: fit.best,
                    })
                })
                .collect()
        })
        .collect();
    (0..scopes.len())
        .map(|s| {
            let of_scope: Vec<&Draw> = draws.iter().filter_map(|d| d[s].as_ref()).collect();
            if of_scope.is_empty() {
                return None;
            }
            Some(summarise(&of_scope, seed))
        })
        .collect()
}

fn summarise(draws: &[&Draw], seed: u64) -> Bootstrap {
    let n = draws.len() as f64;
    let models = FitModel::ALL
        .iter()
        .enumerate()
        .map(|(i, &model)| {
            let sorted = |value: fn(&Estimate) -> Option<f64>| {
                let mut v: Vec<f64> = draws
                    .iter()
                    .filter_map(|d| value(&d.estimates[i]))
                    .collect();
                v.sort_by(f64::total_cmp);
                v
            };
            let ci95 = |v: &[f64]| [quantile(v, 0.025), quantile(v, 0.975)];
            let parameters = sorted(|e| e.log10_parameter);
            BootstrapModel {
                model,
                wins: draws.iter().filter(|d| d.best == model).count() as f64 / n,
                log10_parameter_ci95: (!parameters.is_empty()).then(|| ci95(&parameters)),
                lapse_ci95: ci95(&sorted(|e| Some(e.lapse))),
                log_likelihood_ci95: ci95(&sorted(|e| Some(e.log_likelihood))),
                delta_aic_ci95: ci95(&sorted(|e| Some(e.delta_aic))),
            }
        })
        .collect();
    Bootstrap {
        resamples: draws.len(),
        seed,
        models,
    }
}
