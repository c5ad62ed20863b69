//! Test questions that tell the user models apart (beyond the paper:
//! `[teaching] questions = "discriminative"`; the paper's rule,
//! [`super::questions`], stays the default).
//!
//! The rule keeps everything the paper's questions are: one question per
//! strategy of the merging, braking and tailgating classes, in an
//! environment not used for training, with θ*'s trajectory, one more of its
//! strategy and two of the class's other strategy, every wrong option at
//! least `question_threshold` below θ* and
//! [`MIN_OPTION_SEPARATION`](super::questions::MIN_OPTION_SEPARATION) apart.
//! Only *which* environment and *which* options change: among a seeded
//! sample of candidates it takes the six that make the models' predicted
//! choices most different, as the fit of the answers will measure it.
//!
//! * **Learners.** Every condition's training sequence, seen by each of the
//!   six models at the τ/λ its condition's search chose (the *generators*),
//!   and by each model at every point of a coarse grid of its parameter
//!   (log₁₀ τ or λ from −5 to 5 in steps of ½, [`ALTERNATIVE_STEP`]; exact
//!   and strategy have none): the *alternatives* a fit could pick.
//! * **Choice.** The pilot's rule ([`super::pilot`]): p_j = Σ_θ P(θ) ·
//!   share_θ(j); an alternative's choices are mixed with a lapse rate,
//!   (1 − ε)·p + ε/4, ε ∈ [`LAPSES`].
//! * **Divergence of a pair.** For generator g and another model f,
//!   D(g, f) = min over f's alternatives and ε of Σ_conditions Σ_questions
//!   KL(p_g ‖ p_f,ε): the expected log-likelihood advantage, per participant
//!   of every condition, of g over f's best fit on the grid (the quantity
//!   `study::fit::recovery::divergences` reports after the fact, there with
//!   f's parameter refined).
//! * **Objective.** F = Σ_(g, f) min(D(g, f), [`DIVERGENCE_CAP`]). The cap
//!   stops pairs already told apart from buying more; pairs that no
//!   question can separate (a model nested in another, e.g. exact in
//!   det-reward) add 0 whatever is asked.
//! * **Search.** Per strategy, the eligible environments in a seeded order
//!   ([`CANDIDATE_ENVIRONMENTS`] of them with enough options) and
//!   [`OPTION_SETS`] seeded draws of options in each; then a greedy pick,
//!   strategy by strategy, followed by coordinate ascent (each strategy's
//!   question re-chosen with the others fixed) until a sweep changes
//!   nothing ([`MAX_SWEEPS`] at most). Ties keep the earlier candidate.
//!
//! Deterministic for a seed: the candidates' order comes from the seed, the
//! sums from fixed orders (rayon only maps independent candidates).

use std::collections::{HashMap, HashSet};

use rayon::prelude::*;
use serde::Serialize;

use super::distances::DistanceTable;
use super::models::{ModelKind, UserModel};
use super::pilot::{belief, best_shares, option_rewards};
use super::questions::{OptionPools, SelectedQuestion, eligible_shuffled, physical_key};
use super::select::ConditionSelection;
use super::{TeachingConfig, TeachingError, streams};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::Domain;
use crate::driving::strategy::{EnvClass, Strategy};

/// Environments tried per strategy (the first of a seeded order that can
/// hold a question).
pub const CANDIDATE_ENVIRONMENTS: usize = 48;
/// Option sets drawn per environment.
pub const OPTION_SETS: usize = 4;
/// Divergence (nats per participant of every condition) beyond which a pair
/// counts as told apart: 100 participants per condition then expect an
/// advantage of 25 nats.
pub const DIVERGENCE_CAP: f64 = 0.25;
/// The alternatives' lapse rates.
pub const LAPSES: [f64; 5] = [0.0, 0.01, 0.03, 0.1, 0.3];
/// Step of the alternatives' log₁₀ τ / λ grid over [−5, 5].
pub const ALTERNATIVE_STEP: f64 = 0.5;
/// Coordinate-ascent sweeps at most.
pub const MAX_SWEEPS: usize = 4;

/// How well a set of questions separates the models.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Discrimination {
    /// F = Σ min(D, cap) over the pairs.
    pub objective: f64,
    pub cap: f64,
    /// Candidate questions the search scored (0 when only scoring a set).
    pub candidates: usize,
    pub pairs: Vec<PairDivergence>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairDivergence {
    pub generating: ModelKind,
    pub fitted: ModelKind,
    /// D(g, f) in nats per participant of every condition (uncapped).
    pub nats_per_participant: f64,
}

/// One learner: a model at one parameter.
struct Learner {
    kind: ModelKind,
}

/// Every learner's belief after every condition's sequence (row = learner
/// × condition, one weight per θ).
struct Beliefs {
    /// The generators first (one per kind, in `models`' order), then the
    /// alternatives.
    learners: Vec<Learner>,
    generators: usize,
    conditions: usize,
    /// Row r's belief is `distinct[of_row[r]]` (many learners believe the
    /// same: det models at neighbouring τ, prob models at tiny λ).
    of_row: Vec<usize>,
    distinct: Vec<Row>,
}

/// A belief: its nonzero weights by θ (most beliefs after a training
/// sequence keep few hypotheses), or all of them.
enum Row {
    Sparse(Vec<(u32, f64)>),
    Dense(Vec<f64>),
}

impl Row {
    fn new(w: Vec<f64>) -> Row {
        let nonzero = w.iter().filter(|&&v| v != 0.0).count();
        if nonzero * 4 <= w.len() {
            Row::Sparse(
                w.iter()
                    .enumerate()
                    .filter(|&(_, &v)| v != 0.0)
                    .map(|(h, &v)| (h as u32, v))
                    .collect(),
            )
        } else {
            Row::Dense(w)
        }
    }
}

/// Per θ, which option is best: its index, or [`TIED`] when several tie
/// (then the shares are looked up).
struct Best {
    index: Vec<u8>,
    shares: Vec<[f64; 4]>,
}

const TIED: u8 = u8::MAX;

impl Best {
    fn of(shares: Vec<[f64; 4]>) -> Best {
        let index = shares
            .iter()
            .map(|s| match s.iter().position(|&v| v == 1.0) {
                Some(j) => j as u8,
                None => TIED,
            })
            .collect();
        Best { index, shares }
    }

    /// p_j = Σ_θ belief(θ) · share_θ(j).
    fn choices(&self, belief: &Row) -> [f64; 4] {
        let mut p = [0.0; 4];
        let mut add = |h: usize, b: f64| {
            let k = self.index[h];
            if k == TIED {
                for (pj, s) in p.iter_mut().zip(&self.shares[h]) {
                    *pj += b * s;
                }
            } else {
                p[k as usize] += b;
            }
        };
        match belief {
            Row::Sparse(w) => w.iter().for_each(|&(h, b)| add(h as usize, b)),
            Row::Dense(w) => w.iter().enumerate().for_each(|(h, &b)| add(h, b)),
        }
        p
    }
}

impl Beliefs {
    fn new(table: &DistanceTable, conditions: &[ConditionSelection], models: &[UserModel]) -> Self {
        let mut all: Vec<UserModel> = models.to_vec();
        let steps = (10.0 / ALTERNATIVE_STEP).round() as usize;
        for kind in ModelKind::ALL {
            if kind.has_parameter() {
                for k in 0..=steps {
                    let x = -5.0 + k as f64 * ALTERNATIVE_STEP;
                    all.push(kind.with_parameter(10f64.powf(x)));
                }
            } else {
                all.push(kind.with_parameter(0.0));
            }
        }
        let rows: Vec<(usize, usize)> = (0..all.len())
            .flat_map(|l| (0..conditions.len()).map(move |c| (l, c)))
            .collect();
        let rows: Vec<Vec<f64>> = rows
            .par_iter()
            .map(|&(l, c)| belief(table, &all[l], &conditions[c].environment_indices))
            .collect();
        let mut index: HashMap<Vec<u64>, usize> = HashMap::new();
        let mut distinct = Vec::new();
        let of_row = rows
            .into_iter()
            .map(|w| {
                let bits: Vec<u64> = w.iter().map(|v| v.to_bits()).collect();
                *index.entry(bits).or_insert_with(|| {
                    distinct.push(Row::new(w));
                    distinct.len() - 1
                })
            })
            .collect();
        Beliefs {
            learners: all.iter().map(|m| Learner { kind: m.kind() }).collect(),
            generators: models.len(),
            conditions: conditions.len(),
            of_row,
            distinct,
        }
    }

    /// For each (generator g, alternative a of another kind, lapse e):
    /// Σ_conditions KL(p_g ‖ (1 − ε)·p_a + ε/4) on one question.
    fn divergences(&self, best: &Best) -> Vec<f64> {
        let distinct: Vec<[f64; 4]> = self.distinct.iter().map(|b| best.choices(b)).collect();
        let p: Vec<[f64; 4]> = self.of_row.iter().map(|&r| distinct[r]).collect();
        let c_n = self.conditions;
        let alternatives = self.learners.len() - self.generators;
        // ln of every alternative's lapsed choices, once: [a][e][c][j].
        let width = c_n * 4;
        let mut ln_q = vec![0.0; alternatives * LAPSES.len() * width];
        for a in 0..alternatives {
            for (e, &eps) in LAPSES.iter().enumerate() {
                for c in 0..c_n {
                    for j in 0..4 {
                        let q = (1.0 - eps) * p[(self.generators + a) * c_n + c][j] + eps / 4.0;
                        ln_q[(a * LAPSES.len() + e) * width + c * 4 + j] = q.ln();
                    }
                }
            }
        }
        let mut out = vec![0.0; self.generators * alternatives * LAPSES.len()];
        for g in 0..self.generators {
            // (p, ln p) of the generator's positive choices.
            let terms: Vec<(usize, f64, f64)> = (0..width)
                .map(|k| (k, p[g * c_n + k / 4][k % 4]))
                .filter(|&(_, pg)| pg > 0.0)
                .map(|(k, pg)| (k, pg, pg.ln()))
                .collect();
            for a in 0..alternatives {
                if self.learners[self.generators + a].kind == self.learners[g].kind {
                    continue;
                }
                for e in 0..LAPSES.len() {
                    let row = &ln_q[(a * LAPSES.len() + e) * width..][..width];
                    // KL(p_g ‖ q) = Σ p (ln p − ln q); ln q = −∞ where p > 0
                    // makes it +∞, as it should.
                    let d: f64 = terms.iter().map(|&(k, pg, lp)| pg * (lp - row[k])).sum();
                    out[(g * alternatives + a) * LAPSES.len() + e] = d.max(0.0);
                }
            }
        }
        out
    }

    /// The pairs' divergences of a set of questions (summed per-question
    /// divergences, minimised over each model's alternatives).
    fn pairs(&self, per_question: &[&[f64]]) -> Vec<PairDivergence> {
        let alternatives = self.learners.len() - self.generators;
        let mut out = Vec::new();
        for g in 0..self.generators {
            let gk = self.learners[g].kind;
            for fk in ModelKind::ALL.into_iter().filter(|&k| k != gk) {
                let mut best = f64::INFINITY;
                for a in 0..alternatives {
                    if self.learners[self.generators + a].kind != fk {
                        continue;
                    }
                    for e in 0..LAPSES.len() {
                        let at = (g * alternatives + a) * LAPSES.len() + e;
                        let d: f64 = per_question.iter().map(|v| v[at]).sum();
                        best = best.min(d);
                    }
                }
                out.push(PairDivergence {
                    generating: gk,
                    fitted: fk,
                    nats_per_participant: best,
                });
            }
        }
        out
    }

    fn objective(&self, per_question: &[&[f64]]) -> f64 {
        self.pairs(per_question)
            .iter()
            .map(|p| p.nats_per_participant.min(DIVERGENCE_CAP))
            .sum()
    }
}

/// Per θ, each option's share of being best.
fn best_of(domain: &Domain, q: &SelectedQuestion) -> Best {
    let options: [HypIndex; 4] = std::array::from_fn(|k| q.options[k].hypothesis);
    let rewards = option_rewards(domain, q.env_index, &options);
    Best::of(rewards.iter().map(best_shares).collect())
}

/// How well `questions` separate the plan's models (any rule's questions).
pub fn discrimination(
    domain: &Domain,
    table: &DistanceTable,
    conditions: &[ConditionSelection],
    models: &[UserModel],
    questions: &[SelectedQuestion],
) -> Discrimination {
    let beliefs = Beliefs::new(table, conditions, models);
    let per: Vec<Vec<f64>> = questions
        .par_iter()
        .map(|q| beliefs.divergences(&best_of(domain, q)))
        .collect();
    let refs: Vec<&[f64]> = per.iter().map(Vec::as_slice).collect();
    Discrimination {
        objective: beliefs.objective(&refs),
        cap: DIVERGENCE_CAP,
        candidates: 0,
        pairs: beliefs.pairs(&refs),
    }
}

/// The six questions of the discriminative rule, and how well they
/// separate the models.
pub fn select_discriminative(
    domain: &Domain,
    table: &DistanceTable,
    conditions: &[ConditionSelection],
    models: &[UserModel],
    config: &TeachingConfig,
) -> Result<(Vec<SelectedQuestion>, Discrimination), TeachingError> {
    let mut rng = crate::seeded::stream(config.seed, streams::DISCRIMINATIVE_QUESTIONS);
    let used: HashSet<_> = conditions
        .iter()
        .flat_map(|c| c.environment_indices.iter())
        .map(|&i| physical_key(table.env_id(i)))
        .collect();
    // Candidates per strategy, in the seeded order.
    let mut candidates: Vec<Vec<SelectedQuestion>> = Vec::new();
    for strategy in Strategy::ALL
        .into_iter()
        .filter(|s| s.class() != EnvClass::Other)
    {
        let eligible = eligible_shuffled(table, strategy, &used, &mut rng);
        let mut pool = Vec::new();
        let mut environments = 0;
        for i in eligible {
            if environments == CANDIDATE_ENVIRONMENTS {
                break;
            }
            let Some(pools) = OptionPools::of(domain, table, i, config.question_threshold) else {
                continue;
            };
            let mut seen = HashSet::new();
            for _ in 0..OPTION_SETS {
                if let Some(q) = pools
                    .draw(&mut rng)
                    .filter(|q| super::questions::decisive(domain, table, q))
                {
                    let mut set: Vec<HypIndex> = q.options.iter().map(|o| o.hypothesis).collect();
                    set.sort_unstable();
                    if seen.insert(set) {
                        pool.push(q);
                    }
                }
            }
            if !seen.is_empty() {
                environments += 1;
            }
        }
        if pool.is_empty() {
            return Err(TeachingError::NoTestEnvironment {
                strategy: strategy.name(),
                threshold: config.question_threshold,
            });
        }
        candidates.push(pool);
    }
    let beliefs = Beliefs::new(table, conditions, models);
    let scored: Vec<Vec<Vec<f64>>> = candidates
        .iter()
        .map(|pool| {
            pool.par_iter()
                .map(|q| beliefs.divergences(&best_of(domain, q)))
                .collect()
        })
        .collect();
    let chosen = ascend(&beliefs, &scored);
    let refs: Vec<&[f64]> = chosen
        .iter()
        .enumerate()
        .map(|(s, &k)| scored[s][k].as_slice())
        .collect();
    let discrimination = Discrimination {
        objective: beliefs.objective(&refs),
        cap: DIVERGENCE_CAP,
        candidates: candidates.iter().map(Vec::len).sum(),
        pairs: beliefs.pairs(&refs),
    };
    let questions = chosen
        .iter()
        .enumerate()
        .map(|(s, &k)| candidates[s][k].clone())
        .collect();
    Ok((questions, discrimination))
}

/// Greedy, then coordinate ascent: the index of the chosen candidate of
/// every strategy.
fn ascend(beliefs: &Beliefs, scored: &[Vec<Vec<f64>>]) -> Vec<usize> {
    let value = |chosen: &[Option<usize>]| -> f64 {
        let refs: Vec<&[f64]> = chosen
            .iter()
            .enumerate()
            .filter_map(|(s, k)| k.map(|k| scored[s][k].as_slice()))
            .collect();
        beliefs.objective(&refs)
    };
    let best_for = |chosen: &[Option<usize>], s: usize| -> usize {
        let mut trial = chosen.to_vec();
        let mut best = (f64::NEG_INFINITY, 0);
        for k in 0..scored[s].len() {
            trial[s] = Some(k);
            let v = value(&trial);
            if v > best.0 + 1e-12 {
                best = (v, k);
            }
        }
        best.1
    };
    let mut chosen: Vec<Option<usize>> = vec![None; scored.len()];
    for s in 0..scored.len() {
        chosen[s] = Some(best_for(&chosen, s));
    }
    for _ in 0..MAX_SWEEPS {
        let mut changed = false;
        for s in 0..scored.len() {
            let current = value(&chosen);
            let k = best_for(&chosen, s);
            let mut trial = chosen.clone();
            trial[s] = Some(k);
            if value(&trial) > current + 1e-12 {
                chosen = trial;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    chosen
        .into_iter()
        .map(|k| k.expect("every strategy chosen"))
        .collect()
}
