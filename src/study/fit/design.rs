//! What each group of participants was shown and asked, reduced to what
//! the choice rule needs, and their answers counted (see [`super`]).

use rayon::prelude::*;
use serde::Serialize;

use crate::driving::library::{Domain, EnvIndex};
use crate::study::Condition;
use crate::teaching::TeachingPlan;
use crate::teaching::distances::DistanceTable;
use crate::teaching::models::{Metric, UserModel};
use crate::teaching::pilot::{PilotError, question_shares};
use crate::teaching::questions::TestQuestion;

use super::{LOG10_MAX, LOG10_MIN};
use crate::driving::env::EnvId;
use crate::driving::hypotheses::HypIndex;
use crate::study::snapshot::PlanSnapshot;

/// One stored answer, as the fit reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    pub participant_id: i64,
    pub condition: Condition,
    /// The question's index in the plan.
    pub question_index: usize,
    /// The hypothesis of the option chosen.
    pub chosen_hypothesis: HypIndex,
}

impl Design {
    /// The design of a stored plan: its conditions' training sequences and
    /// its test questions, on `domain` (which must be the one the plan was
    /// made on: Θ, θ* and, where both are known, the domain's cache key).
    pub fn of_snapshot(
        domain: &Domain,
        domain_key: Option<&str>,
        table: &DistanceTable,
        snapshot: &PlanSnapshot,
    ) -> Result<Design, FitError> {
        let n = domain.hypotheses.len();
        if snapshot.hypotheses != n {
            return Err(FitError::OtherDomain(format!(
                "the plan was made with Θ of {} hypotheses, this domain has {n}",
                snapshot.hypotheses
            )));
        }
        let star = domain.hypotheses.thetas[snapshot.theta_star_index].to_vec();
        if star != snapshot.theta_star {
            return Err(FitError::OtherDomain(format!(
                "the plan teaches θ* = {:?} (hypothesis {}), which is {star:?} in this domain",
                snapshot.theta_star, snapshot.theta_star_index
            )));
        }
        if let (Some(ours), Some(theirs)) = (domain_key, snapshot.domain_key.as_deref())
            && ours != theirs
        {
            return Err(FitError::OtherDomain(format!(
                "the plan was made on the domain {theirs}, this is {ours}: give the --config (and --every) the server ran with"
            )));
        }
        let groups = snapshot
            .conditions
            .iter()
            .map(|c| DesignGroup {
                condition: c.condition,
                training: c.examples.iter().map(|e| e.environment_id).collect(),
            })
            .collect();
        let questions = snapshot
            .questions
            .iter()
            .map(|q| {
                let options: [HypIndex; 4] = q
                    .options
                    .iter()
                    .map(|o| o.hypothesis)
                    .collect::<Vec<_>>()
                    .try_into()
                    .map_err(|v: Vec<HypIndex>| {
                        FitError::OtherDomain(format!(
                            "question in environment {} has {} options, not 4",
                            q.environment_id,
                            v.len()
                        ))
                    })?;
                Ok(TestQuestion {
                    environment_id: q.environment_id,
                    options,
                    correct: q.correct,
                })
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        Design::new(domain, table, groups, questions)
    }

    /// Each participant's answers to the design's questions (`choices` by
    /// participant, any order within), and how many participants were left
    /// out: in a condition the design does not have, or without exactly
    /// one answer to every question by an option it offers.
    pub fn responses(&self, choices: &[Choice]) -> (Vec<Responses>, usize) {
        let mut out = Vec::new();
        let mut skipped = 0;
        for one in choices.chunk_by(|a, b| a.participant_id == b.participant_id) {
            let group = self
                .groups
                .iter()
                .position(|g| g.condition == one[0].condition);
            let mut answers = vec![None; self.questions.len()];
            let mut valid = group.is_some();
            for c in one {
                let option = self
                    .questions
                    .get(c.question_index)
                    .and_then(|q| q.options.iter().position(|&h| h == c.chosen_hypothesis));
                match (option, answers.get_mut(c.question_index)) {
                    (Some(j), Some(slot @ None)) => *slot = Some(j),
                    _ => valid = false,
                }
            }
            let choices: Option<Vec<usize>> = answers.into_iter().collect();
            match (valid, group, choices) {
                (true, Some(group), Some(choices)) => out.push(Responses { group, choices }),
                _ => skipped += 1,
            }
        }
        (out, skipped)
    }
}

/// One group of participants: those shown the same training sequence (a
/// condition of one plan).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesignGroup {
    pub condition: Condition,
    /// Training environment ids, in the order shown.
    pub training: Vec<EnvId>,
}

/// Why a design or a set of answers cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("environment {0} is not in the domain's distance table")]
    UnknownEnvironment(EnvId),
    /// A test question the domain does not have (the pilot's checks).
    #[error(transparent)]
    Question(#[from] PilotError),
    #[error("the design has no test questions")]
    NoQuestions,
    #[error("participant {index} is in group {group}, but the design has {groups} groups")]
    UnknownGroup {
        index: usize,
        group: usize,
        groups: usize,
    },
    #[error("participant {index} gave {got} answers; the design has {expected} test questions")]
    AnswerCount {
        index: usize,
        got: usize,
        expected: usize,
    },
    #[error("{0}")]
    OtherDomain(String),
    #[error("participant {index} chose option {option} of question {question}: options are 0..3")]
    OptionOutOfRange {
        index: usize,
        question: usize,
        option: usize,
    },
}

/// Per group, what each model's belief needs from its training examples,
/// per hypothesis θ.
#[derive(Debug, Clone)]
struct GroupSummary {
    /// Σₑ d(θ) (probabilistic models: Πₑ e^{−λd} = e^{−λΣd}).
    reward_sum: Vec<f64>,
    euclid_sum: Vec<f64>,
    /// Whether θ's optimum has θ*'s strategy in every example.
    strategy: Vec<bool>,
    /// Deterministic models keep θ iff maxₑ d(θ) ≤ τ: per metric, the
    /// maxima in ascending order, and the running sums of the questions'
    /// option shares over the hypotheses in that order.
    det: [Threshold; 2],
}

#[derive(Debug, Clone)]
struct Threshold {
    sorted_max: Vec<f64>,
    /// (hypotheses + 1) blocks of questions × 4: block m is the sum of the
    /// shares of the first m hypotheses in `sorted_max`'s order.
    cumulative: Vec<f64>,
}

/// What every group was shown and asked: the training sequences and the
/// test questions, reduced to what the choice rule needs.
#[derive(Debug, Clone)]
pub struct Design {
    pub groups: Vec<DesignGroup>,
    pub questions: Vec<TestQuestion>,
    hypotheses: usize,
    /// [question][θ]: each option's share of being best under θ.
    pub(super) shares: Vec<Vec<[f64; 4]>>,
    summaries: Vec<GroupSummary>,
}

impl Design {
    /// The design of `groups` answering `questions` in `domain`.
    pub fn new(
        domain: &Domain,
        table: &DistanceTable,
        groups: Vec<DesignGroup>,
        questions: Vec<TestQuestion>,
    ) -> Result<Design, FitError> {
        let shares = question_shares(domain, table, &questions)?;
        Design::from_shares(table, groups, questions, shares)
    }

    /// The design of teaching's plan: the conditions `keep` accepts (in the
    /// plan's order), each shown its sequence, on the plan's questions.
    pub fn of_plan(
        domain: &Domain,
        table: &DistanceTable,
        plan: &TeachingPlan,
        keep: impl Fn(Condition) -> bool,
    ) -> Result<Design, FitError> {
        let groups = plan
            .conditions
            .iter()
            .filter(|c| keep(c.condition))
            .map(|c| DesignGroup {
                condition: c.condition,
                training: c.environment_ids.clone(),
            })
            .collect();
        let questions = plan.questions.iter().map(|q| q.question()).collect();
        Design::new(domain, table, groups, questions)
    }

    /// As [`Design::new`], with each question's per-θ option shares given
    /// (`shares[question][θ]`; hand-built tables in tests).
    pub fn from_shares(
        table: &DistanceTable,
        groups: Vec<DesignGroup>,
        questions: Vec<TestQuestion>,
        shares: Vec<Vec<[f64; 4]>>,
    ) -> Result<Design, FitError> {
        if questions.is_empty() {
            return Err(FitError::NoQuestions);
        }
        assert_eq!(
            questions.len(),
            shares.len(),
            "one share table per question"
        );
        let n = table.hypotheses();
        let summaries = groups
            .iter()
            .map(|g| {
                let envs = g
                    .training
                    .iter()
                    .map(|&e| table.index_of(e).ok_or(FitError::UnknownEnvironment(e)))
                    .collect::<Result<Vec<EnvIndex>, _>>()?;
                Ok(summarise(table, &envs, &shares, n))
            })
            .collect::<Result<Vec<_>, FitError>>()?;
        Ok(Design {
            groups,
            questions,
            hypotheses: n,
            shares,
            summaries,
        })
    }

    pub fn hypotheses(&self) -> usize {
        self.hypotheses
    }

    /// Cells per group: questions × 4 options.
    pub fn block(&self) -> usize {
        self.questions.len() * 4
    }

    /// π of group `g` under `model`: questions × 4, written into `out`.
    pub fn group_predictions(&self, g: usize, model: &UserModel, out: &mut [f64]) {
        let s = &self.summaries[g];
        let block = self.block();
        assert_eq!(out.len(), block, "one block of questions × 4");
        match *model {
            UserModel::Exact => s.det[0].predict(0.0, block, out),
            UserModel::Deterministic { metric, tau } => {
                s.det[metric_index(metric)].predict(tau, block, out)
            }
            UserModel::Strategy => {
                self.weighted(|h| if s.strategy[h] { 1.0 } else { 0.0 }, out);
            }
            UserModel::Probabilistic { metric, lambda } => {
                let sums = match metric {
                    Metric::Reward => &s.reward_sum,
                    Metric::Euclidean => &s.euclid_sum,
                };
                self.weighted(|h| (-lambda * sums[h]).exp(), out);
            }
        }
    }

    /// π of every group under `model`: groups × questions × 4.
    pub fn predictions(&self, model: &UserModel) -> Vec<f64> {
        let block = self.block();
        let mut out = vec![0.0; self.groups.len() * block];
        out.par_chunks_mut(block)
            .enumerate()
            .for_each(|(g, o)| self.group_predictions(g, model, o));
        out
    }

    /// π from unnormalised belief weights `w(θ)` (θ*'s is 1, so the total
    /// is at least 1).
    fn weighted(&self, w: impl Fn(usize) -> f64, out: &mut [f64]) {
        let weights: Vec<f64> = (0..self.hypotheses).map(w).collect();
        let total: f64 = weights.iter().sum();
        for (q, shares) in self.shares.iter().enumerate() {
            let mut p = [0.0; 4];
            for (b, s) in weights.iter().zip(shares) {
                for j in 0..4 {
                    p[j] += b * s[j];
                }
            }
            for j in 0..4 {
                out[q * 4 + j] = p[j] / total;
            }
        }
    }

    /// The values of τ at which a deterministic model's predictions for
    /// the groups in `scope` change, within [10^LOG10_MIN, 10^LOG10_MAX],
    /// ascending and distinct.
    pub(super) fn thresholds(&self, metric: Metric, scope: &[usize]) -> Vec<f64> {
        let (lo, hi) = (10f64.powf(LOG10_MIN), 10f64.powf(LOG10_MAX));
        let mut all: Vec<f64> = scope
            .iter()
            .flat_map(|&g| {
                self.summaries[g].det[metric_index(metric)]
                    .sorted_max
                    .iter()
                    .copied()
            })
            .filter(|&t| t > lo && t <= hi)
            .collect();
        all.push(lo);
        all.sort_by(f64::total_cmp);
        all.dedup();
        all
    }

    /// The choice counts of `participants`: groups × questions × 4.
    pub fn counts(&self, participants: &[Responses]) -> Result<Counts, FitError> {
        let block = self.block();
        let mut cells = vec![0.0; self.groups.len() * block];
        let mut per_group = vec![0; self.groups.len()];
        for (index, p) in participants.iter().enumerate() {
            self.check(index, p)?;
            per_group[p.group] += 1;
            for (q, &j) in p.choices.iter().enumerate() {
                cells[p.group * block + q * 4 + j] += 1.0;
            }
        }
        Ok(Counts { cells, per_group })
    }

    fn check(&self, index: usize, p: &Responses) -> Result<(), FitError> {
        if p.group >= self.groups.len() {
            return Err(FitError::UnknownGroup {
                index,
                group: p.group,
                groups: self.groups.len(),
            });
        }
        if p.choices.len() != self.questions.len() {
            return Err(FitError::AnswerCount {
                index,
                got: p.choices.len(),
                expected: self.questions.len(),
            });
        }
        if let Some((question, &option)) = p.choices.iter().enumerate().find(|(_, j)| **j >= 4) {
            return Err(FitError::OptionOutOfRange {
                index,
                question,
                option,
            });
        }
        Ok(())
    }
}

fn metric_index(m: Metric) -> usize {
    match m {
        Metric::Reward => 0,
        Metric::Euclidean => 1,
    }
}

fn summarise(
    table: &DistanceTable,
    envs: &[EnvIndex],
    shares: &[Vec<[f64; 4]>],
    n: usize,
) -> GroupSummary {
    let mut reward_sum = vec![0.0; n];
    let mut euclid_sum = vec![0.0; n];
    let mut maxima = [vec![0.0f64; n], vec![0.0f64; n]];
    let mut strategy = vec![true; n];
    for &e in envs {
        let p = table.profile_of(e);
        for (h, (&r, &d)) in table
            .reward_row(p)
            .iter()
            .zip(table.euclid_row(p))
            .enumerate()
        {
            let (r, d) = (f64::from(r), f64::from(d));
            reward_sum[h] += r;
            euclid_sum[h] += d;
            maxima[0][h] = maxima[0][h].max(r);
            maxima[1][h] = maxima[1][h].max(d);
            strategy[h] &= table.same_strategy(p, h);
        }
    }
    let det = maxima.map(|max| Threshold::new(&max, shares));
    GroupSummary {
        reward_sum,
        euclid_sum,
        strategy,
        det,
    }
}

impl Threshold {
    fn new(max: &[f64], shares: &[Vec<[f64; 4]>]) -> Threshold {
        let mut order: Vec<usize> = (0..max.len()).collect();
        // Stable: equal maxima keep Θ's order.
        order.sort_by(|&a, &b| max[a].total_cmp(&max[b]));
        let block = shares.len() * 4;
        let mut cumulative = vec![0.0; (max.len() + 1) * block];
        for (m, &h) in order.iter().enumerate() {
            let (done, rest) = cumulative.split_at_mut((m + 1) * block);
            let prev = &done[m * block..];
            let next = &mut rest[..block];
            for (q, s) in shares.iter().enumerate() {
                for j in 0..4 {
                    next[q * 4 + j] = prev[q * 4 + j] + s[h][j];
                }
            }
        }
        Threshold {
            sorted_max: order.iter().map(|&h| max[h]).collect(),
            cumulative,
        }
    }

    /// π when the hypotheses with maxₑ d ≤ τ are kept (at least θ*, whose
    /// distances are 0).
    fn predict(&self, tau: f64, block: usize, out: &mut [f64]) {
        let m = self.sorted_max.partition_point(|&d| d <= tau).max(1);
        let row = &self.cumulative[m * block..(m + 1) * block];
        for (o, &c) in out.iter_mut().zip(row) {
            *o = c / m as f64;
        }
    }
}

/// One participant's answers: their group and, per test question in the
/// design's order, the option chosen (its index in the canonical order).
#[derive(Debug, Clone, PartialEq)]
pub struct Responses {
    pub group: usize,
    pub choices: Vec<usize>,
}

/// How many participants of each group chose each option of each question
/// (groups × questions × 4), and how many participants each group has.
#[derive(Debug, Clone, PartialEq)]
pub struct Counts {
    pub cells: Vec<f64>,
    pub per_group: Vec<usize>,
}

impl Counts {
    pub fn participants(&self) -> usize {
        self.per_group.iter().sum()
    }
}
