//! Identifiability before recruiting (issue 25): simulate studies whose
//! participants answer as a user model's learner would, fit every model to
//! each, and count which model wins. If data from det-euclid are
//! attributed to det-euclid in only 41 % of simulated studies of the
//! planned size, the study cannot tell that model apart, whatever people
//! do.
//!
//! A simulated participant of group g answers question q with option j
//! drawn from P = (1 − ε)·π + ε/4 by the inverse cumulative distribution
//! of one uniform draw ([`draw`], the rule `exemplar simulate --model`
//! uses for a learner's answers); each study draws from its own ChaCha8
//! stream of the seed. Every study is fitted on the grid (as the
//! bootstrap's resamples are), and the winner is the smallest AIC with
//! ties to the simpler model ([`super::best_of`]).
//!
//! Beside the counts, [`divergence`] says which pairs no sample size can
//! separate: the expected log-likelihood advantage, per participant of
//! every group, of the generating model over the best fit of another.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::{Counts, FitModel, Fitter, Search};
use crate::quantile::quantile;
use crate::teaching::models::UserModel;

/// Simulated studies per (model, lapse rate) when none are asked for.
pub const DEFAULT_STUDIES: usize = 50;
/// Lapse rates simulated when none are asked for.
pub const DEFAULT_LAPSES: [f64; 3] = [0.0, 0.1, 0.3];
/// Below this divergence (nats per participant of every group) two models
/// predict the same choices: no sample size tells them apart.
pub const INDISTINGUISHABLE: f64 = 1e-9;

/// The option drawn by uniform `u` ∈ [0, 1) from `p` (inverse cumulative
/// distribution; rounding that leaves `u` past the total lands on the last
/// option of positive probability).
pub fn draw(p: &[f64], u: f64) -> usize {
    let mut acc = 0.0;
    for (j, &q) in p.iter().enumerate() {
        acc += q;
        if u < acc {
            return j;
        }
    }
    p.iter().rposition(|&q| q > 0.0).unwrap_or(p.len() - 1)
}

/// `per_group` simulated participants of every group of the design, each
/// answering as a learner of `model` with lapse rate `lapse` (draws from
/// `seed`'s stream 0).
pub fn simulate(
    design: &super::Design,
    model: &UserModel,
    lapse: f64,
    per_group: usize,
    seed: u64,
) -> Vec<super::Responses> {
    let pi = design.predictions(model);
    let block = design.block();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..design.groups.len())
        .flat_map(|g| std::iter::repeat_n(g, per_group))
        .map(|group| super::Responses {
            group,
            choices: (0..design.questions.len())
                .map(|q| {
                    let at = group * block + q * 4;
                    let p: [f64; 4] =
                        std::array::from_fn(|j| (1.0 - lapse) * pi[at + j] + lapse / 4.0);
                    draw(&p, rng.random::<f64>())
                })
                .collect(),
        })
        .collect()
}

/// What the recovery simulates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecoverySettings {
    /// Simulated participants per group (condition).
    pub participants_per_condition: usize,
    /// Simulated studies per (generating model, lapse rate).
    pub studies: usize,
    pub lapses: Vec<f64>,
    pub seed: u64,
}

/// Summary of an estimate over the simulated studies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    pub median: f64,
    /// 2.5th and 97.5th percentiles.
    pub ci95: [f64; 2],
}

/// The studies simulated from one model at one lapse rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecoveryRow {
    pub generating: FitModel,
    /// τ or λ the participants were simulated with.
    pub parameter: Option<f64>,
    pub lapse: f64,
    /// Per fitted model, in [`FitModel::ALL`]'s order: the share of the
    /// studies it won.
    pub wins: Vec<f64>,
    /// The share won by the generating model.
    pub recovered: f64,
    /// As `wins` with the winner by BIC (k·ln n penalises a parameter
    /// more than AIC's 2 once n > 7 answers).
    pub wins_bic: Vec<f64>,
    pub recovered_bic: f64,
    /// The generating model's own estimates over the studies.
    pub log10_parameter: Option<Spread>,
    pub estimated_lapse: Spread,
}

/// How far another model's best fit stays from the generating model's
/// predictions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    pub generating: FitModel,
    pub fitted: FitModel,
    /// Expected ln L advantage of the generating model, per participant of
    /// every group (nats): Σ_g Σ_q KL(π_gen ‖ best P_fitted). With n
    /// participants per condition the expected advantage is n times this.
    pub nats_per_participant: f64,
    /// Below [`INDISTINGUISHABLE`]: the same predicted choices.
    pub indistinguishable: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recovery {
    pub settings: RecoverySettings,
    /// The columns of every row's `wins`.
    pub models: Vec<FitModel>,
    pub rows: Vec<RecoveryRow>,
    /// Every (generating, fitted) pair of user models, at lapse 0.
    pub divergences: Vec<Divergence>,
}

impl Recovery {
    /// The row of `generating` at `lapse`.
    pub fn row(&self, generating: FitModel, lapse: f64) -> Option<&RecoveryRow> {
        self.rows
            .iter()
            .find(|r| r.generating == generating && r.lapse == lapse)
    }
}

/// Simulates and fits `settings.studies` studies per generating model in
/// `generators` (each at its parameter) and lapse rate.
pub fn recovery(
    fitter: &Fitter<'_>,
    generators: &[UserModel],
    settings: &RecoverySettings,
) -> Recovery {
    let groups = fitter.design.groups.len();
    let block = fitter.design.block();
    let all = fitter.all_groups();
    let jobs: Vec<(usize, usize)> = (0..generators.len())
        .flat_map(|g| (0..settings.lapses.len()).map(move |l| (g, l)))
        .collect();
    let rows = jobs
        .par_iter()
        .map(|&(gi, li)| {
            let model = generators[gi];
            let lapse = settings.lapses[li];
            let pi = fitter.design.predictions(&model);
            let p: Vec<f64> = pi
                .iter()
                .map(|&x| (1.0 - lapse) * x + lapse / 4.0)
                .collect();
            let fits: Vec<Study> = (0..settings.studies)
                .into_par_iter()
                .map(|s| {
                    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
                    rng.set_stream(
                        ((gi * settings.lapses.len() + li) * settings.studies + s) as u64,
                    );
                    let mut cells = vec![0.0; groups * block];
                    for g in 0..groups {
                        for _ in 0..settings.participants_per_condition {
                            for q in 0..fitter.design.questions.len() {
                                let at = g * block + q * 4;
                                let j = draw(&p[at..at + 4], rng.random::<f64>());
                                cells[at + j] += 1.0;
                            }
                        }
                    }
                    let counts = Counts {
                        cells,
                        per_group: vec![settings.participants_per_condition; groups],
                    };
                    let fit = fitter
                        .fit_scope(&counts, &all, Search::Grid)
                        .expect("every group has participants");
                    let own = fit.get(FitModel::User(model.kind()));
                    Study {
                        best: fit.best,
                        best_bic: fit.best_bic,
                        log10_parameter: own.log10_parameter,
                        lapse: own.lapse,
                    }
                })
                .collect();
            row(
                FitModel::User(model.kind()),
                model.parameter(),
                lapse,
                &fits,
            )
        })
        .collect();
    Recovery {
        settings: settings.clone(),
        models: FitModel::ALL.to_vec(),
        rows,
        divergences: divergences(fitter, generators),
    }
}

/// What one simulated study's fit gave.
struct Study {
    best: FitModel,
    best_bic: FitModel,
    log10_parameter: Option<f64>,
    lapse: f64,
}

fn row(generating: FitModel, parameter: Option<f64>, lapse: f64, fits: &[Study]) -> RecoveryRow {
    let n = fits.len().max(1) as f64;
    let shares = |winner: fn(&Study) -> FitModel| -> Vec<f64> {
        FitModel::ALL
            .iter()
            .map(|&m| fits.iter().filter(|f| winner(f) == m).count() as f64 / n)
            .collect()
    };
    let wins = shares(|f| f.best);
    let wins_bic = shares(|f| f.best_bic);
    let own = FitModel::ALL
        .iter()
        .position(|&m| m == generating)
        .expect("listed");
    let mut params: Vec<f64> = fits.iter().filter_map(|f| f.log10_parameter).collect();
    let mut lapses: Vec<f64> = fits.iter().map(|f| f.lapse).collect();
    params.sort_by(f64::total_cmp);
    lapses.sort_by(f64::total_cmp);
    RecoveryRow {
        generating,
        parameter,
        lapse,
        recovered: wins[own],
        wins,
        recovered_bic: wins_bic[own],
        wins_bic,
        log10_parameter: (!params.is_empty()).then(|| spread(&params)),
        estimated_lapse: spread(&lapses),
    }
}

fn spread(sorted: &[f64]) -> Spread {
    Spread {
        median: quantile(sorted, 0.5),
        ci95: [quantile(sorted, 0.025), quantile(sorted, 0.975)],
    }
}

/// The expected advantage of each generator over every other user model's
/// best fit (refined, as the point fit is, and ε), on the generator's expected counts (one
/// participant per group, no lapse).
pub fn divergences(fitter: &Fitter<'_>, generators: &[UserModel]) -> Vec<Divergence> {
    let all = fitter.all_groups();
    generators
        .iter()
        .flat_map(|gen_model| {
            let pi = fitter.design.predictions(gen_model);
            let own: f64 = pi.iter().filter(|&&p| p > 0.0).map(|p| p * p.ln()).sum();
            let generating = FitModel::User(gen_model.kind());
            FitModel::ALL
                .iter()
                .filter(move |&&m| m != generating && m != FitModel::Chance)
                .map(|&fitted| {
                    let best = fitter
                        .maximum(fitted, &pi, &all, Search::Refined)
                        .log_likelihood;
                    let d = (own - best).max(0.0);
                    Divergence {
                        generating,
                        fitted,
                        nats_per_participant: d,
                        indistinguishable: d < INDISTINGUISHABLE,
                    }
                })
                .collect::<Vec<_>>()
        })
        .collect()
}
