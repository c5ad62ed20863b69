//! The live analysis of the valid participants (paper §6.1–6.2, §7.2), for
//! one mode at a time. Pure: the web layer gathers the outcomes from the
//! store, this module computes, the page shows. Every statistic comes from
//! `study::stats`; a statistic that cannot be computed on the data so far
//! carries the reason instead of a number.
//!
//! Units: a participant's confidence score is the sum over their six
//! answers of ±confidence (points, −30…30); accuracy is their share of
//! correct answers (0…1); helpful environments are counts of training
//! examples (§6.2), signed.

use std::collections::BTreeMap;

use serde::Serialize;

use super::Condition;
use super::scoring::ParticipantScore;
use super::stats::{self, NotComputable};

/// One valid participant's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticipantOutcome {
    pub participant_id: i64,
    pub condition: Condition,
    pub score: ParticipantScore,
}

/// One answer of a valid participant.
#[derive(Debug, Clone, PartialEq)]
pub struct AnswerOutcome {
    pub condition: Condition,
    /// The question's index in the plan.
    pub question_index: usize,
    /// +confidence or −confidence (points, −5…5).
    pub confidence_score: i32,
    /// Paper §6.2 (None when the plan snapshot is unknown).
    pub helpful_environments: Option<i64>,
}

/// A statistic, or why it cannot be computed yet. In JSON the value
/// itself, or `{"not_computable": "<sentence>", "reason": "<name>", …}`
/// (the one form of [`NotComputable`], also inside the statistics).
#[derive(Debug, Clone, PartialEq)]
pub enum Computed<T> {
    Value(T),
    NotComputable { not_computable: NotComputable },
}

impl<T: Serialize> Serialize for Computed<T> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Computed::Value(v) => v.serialize(serializer),
            Computed::NotComputable { not_computable } => not_computable.serialize(serializer),
        }
    }
}

impl<T> Computed<T> {
    pub fn value(&self) -> Option<&T> {
        match self {
            Computed::Value(v) => Some(v),
            Computed::NotComputable { .. } => None,
        }
    }
    /// The sentence saying why it is not computable (None if it is).
    pub fn reason(&self) -> Option<String> {
        match self {
            Computed::Value(_) => None,
            Computed::NotComputable { not_computable } => Some(not_computable.to_string()),
        }
    }
}

impl<T> From<stats::Result<T>> for Computed<T> {
    fn from(r: stats::Result<T>) -> Self {
        match r {
            Ok(v) => Computed::Value(v),
            Err(not_computable) => Computed::NotComputable { not_computable },
        }
    }
}

/// A mean with its 95 % confidence interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeanWithInterval {
    pub mean: Computed<f64>,
    pub sd: Computed<f64>,
    pub ci95: Computed<stats::Interval>,
}

fn mean_with_interval(x: &[f64]) -> MeanWithInterval {
    match stats::summary(x) {
        Ok(s) => MeanWithInterval {
            mean: Computed::Value(s.mean),
            sd: s.sd.into(),
            ci95: s.ci95.into(),
        },
        Err(e) => MeanWithInterval {
            mean: Err(e.clone()).into(),
            sd: Err(e.clone()).into(),
            ci95: Err(e).into(),
        },
    }
}

/// A condition's valid participants summarised.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ConditionSummary {
    pub condition: Condition,
    pub n: usize,
    /// Confidence score (points, −30…30).
    pub score: MeanWithInterval,
    /// Accuracy (share correct, 0…1).
    pub accuracy: MeanWithInterval,
}

/// A two-way ANOVA with how its factors were coded.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TwoWay {
    pub factor_a: &'static str,
    pub levels_a: Vec<&'static str>,
    pub factor_b: &'static str,
    pub levels_b: Vec<&'static str>,
    /// `cells[i][j]`: the condition at level i of A and level j of B.
    pub cells: Vec<Vec<Option<Condition>>>,
    pub coding: &'static str,
    pub anova: Computed<stats::TwoWayAnova>,
}

/// One of the paper's pairwise comparisons.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PairComparison {
    pub a: Condition,
    pub b: Condition,
    /// Welch's t on the participants' confidence scores (difference a − b,
    /// points; Cohen's d with the pooled SD).
    pub welch: Computed<stats::WelchTest>,
    /// Holm-adjusted p over the comparisons that could be computed.
    pub p_holm: Option<f64>,
}

/// Pearson's r between helpful environments and confidence score.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HelpfulCorrelation {
    /// Over answers: (helpful environments, ±confidence).
    pub per_answer: Computed<stats::Pearson>,
    /// Over (condition, question) cells: their mean helpful environments
    /// (constant within a cell) and mean answer score.
    pub per_cell: Computed<stats::Pearson>,
    pub cells: Vec<HelpfulCell>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HelpfulCell {
    pub condition: Condition,
    pub question_index: usize,
    pub n: usize,
    pub helpful_environments: f64,
    /// Mean ±confidence of the cell's answers (points, −5…5).
    pub mean_score: f64,
}

/// The planner's inputs.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PlannerInput {
    /// Cohen's d to detect.
    pub effect_size: f64,
    pub alpha: f64,
    pub power: f64,
}

impl Default for PlannerInput {
    fn default() -> Self {
        PlannerInput {
            effect_size: 0.5,
            alpha: 0.05,
            power: 0.8,
        }
    }
}

/// n per condition for a two-sided two-sample t-test.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Planner {
    pub input: PlannerInput,
    pub sample_size: Computed<stats::SampleSize>,
    /// For each comparison: the effect observed so far (signed d, a − b)
    /// and the n per condition it would need at the same α and power.
    pub observed: Vec<ObservedEffect>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ObservedEffect {
    pub a: Condition,
    pub b: Condition,
    pub cohens_d: f64,
    pub sample_size: Computed<stats::SampleSize>,
}

/// The analysis of one mode's valid participants.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Analysis {
    pub participants: usize,
    pub answers: usize,
    pub conditions: Vec<ConditionSummary>,
    /// Study 1: distance × determinism over the noise conditions.
    pub study1_two_way: TwoWay,
    /// Study 1: one-way ANOVA on the confidence score over its seven conditions.
    pub study1_one_way: Computed<stats::OneWayAnova>,
    /// Study 2: coverage × model over random, det-euclid (noise*),
    /// coverage-random and coverage-noise.
    pub study2_two_way: TwoWay,
    pub comparisons: Vec<PairComparison>,
    pub helpful: HelpfulCorrelation,
    pub planner: Planner,
    pub caution: &'static str,
}

/// The note shown beside every p-value.
pub const PEEKING_CAUTION: &str = "These tests are recomputed as participants arrive. Looking at p-values while recruiting, and stopping when one is small, inflates the false-positive rate well above α: decide the sample size in advance (the planner below) and test once it is reached.";

/// The paper's pairwise comparisons (§7.2).
pub const COMPARISONS: [(Condition, Condition); 4] = [
    (Condition::DetEuclid, Condition::Exact),
    (Condition::DetEuclid, Condition::Random),
    (Condition::CoverageNoise, Condition::Random),
    (Condition::CoverageRandom, Condition::Random),
];

fn two_way(
    scores: &BTreeMap<Condition, Vec<f64>>,
    factor_a: &'static str,
    levels_a: Vec<&'static str>,
    factor_b: &'static str,
    levels_b: Vec<&'static str>,
    cells: Vec<Vec<Option<Condition>>>,
    coding: &'static str,
) -> TwoWay {
    let data: Vec<Vec<Vec<f64>>> = cells
        .iter()
        .map(|row| {
            row.iter()
                .map(|c| c.and_then(|c| scores.get(&c).cloned()).unwrap_or_default())
                .collect()
        })
        .collect();
    TwoWay {
        anova: stats::two_way_anova(&data).into(),
        factor_a,
        levels_a,
        factor_b,
        levels_b,
        cells,
        coding,
    }
}

/// Analyses the outcomes; `conditions` are listed in this order (the
/// active ones), others that have data after them.
pub fn analyse(
    conditions: &[Condition],
    participants: &[ParticipantOutcome],
    answers: &[AnswerOutcome],
    planner: PlannerInput,
) -> Analysis {
    let (scores, accuracies) = by_condition(participants);
    let summaries = summaries(conditions, &scores, &accuracies);
    let study1_two_way = study1_two_way(&scores);
    let study1_one_way = study1_one_way(&scores);
    let study2_two_way = study2_two_way(&scores);
    let comparisons = comparisons(&scores);
    let helpful = helpful_correlation(answers);
    let planner = plan_sample_size(planner, &comparisons);
    Analysis {
        participants: participants.len(),
        answers: answers.len(),
        conditions: summaries,
        study1_two_way,
        study1_one_way,
        study2_two_way,
        comparisons,
        helpful,
        planner,
        caution: PEEKING_CAUTION,
    }
}

/// Each condition's participants' confidence scores, and their accuracies
/// (of those who answered), in the participants' order.
fn by_condition(
    participants: &[ParticipantOutcome],
) -> (BTreeMap<Condition, Vec<f64>>, BTreeMap<Condition, Vec<f64>>) {
    let mut scores: BTreeMap<Condition, Vec<f64>> = BTreeMap::new();
    let mut accuracies: BTreeMap<Condition, Vec<f64>> = BTreeMap::new();
    for p in participants {
        scores
            .entry(p.condition)
            .or_default()
            .push(f64::from(p.score.total));
        if let Some(a) = p.score.accuracy() {
            accuracies.entry(p.condition).or_default().push(a);
        }
    }
    (scores, accuracies)
}

/// A summary per condition: `conditions` in their order, then any other
/// that has data.
fn summaries(
    conditions: &[Condition],
    scores: &BTreeMap<Condition, Vec<f64>>,
    accuracies: &BTreeMap<Condition, Vec<f64>>,
) -> Vec<ConditionSummary> {
    let mut order: Vec<Condition> = conditions.to_vec();
    for c in scores.keys() {
        if !order.contains(c) {
            order.push(*c);
        }
    }
    let empty = Vec::new();
    order
        .iter()
        .map(|c| ConditionSummary {
            condition: *c,
            n: scores.get(c).map_or(0, Vec::len),
            score: mean_with_interval(scores.get(c).unwrap_or(&empty)),
            accuracy: mean_with_interval(accuracies.get(c).unwrap_or(&empty)),
        })
        .collect()
}

/// Study 1: distance × determinism over the noise conditions.
fn study1_two_way(scores: &BTreeMap<Condition, Vec<f64>>) -> TwoWay {
    use Condition::*;
    two_way(
        scores,
        "distance",
        vec!["reward", "euclid", "strategy"],
        "determinism",
        vec!["deterministic", "probabilistic"],
        vec![
            vec![Some(DetReward), Some(ProbReward)],
            vec![Some(DetEuclid), Some(ProbEuclid)],
            vec![Some(Strategy), None],
        ],
        "The strategy-based models coincide for both effects, so the strategy condition is coded deterministic and the strategy × probabilistic cell is empty: the interaction then has 1 degree of freedom (reward/euclid × det/prob).",
    )
}

/// Study 1: one-way ANOVA over its conditions that have data.
fn study1_one_way(scores: &BTreeMap<Condition, Vec<f64>>) -> Computed<stats::OneWayAnova> {
    let first: Vec<Vec<f64>> = Condition::ALL
        .iter()
        .filter(|c| c.in_first_study())
        .filter_map(|c| scores.get(c).cloned())
        .collect();
    if first.len() < 2 {
        Err(NotComputable::TooFewGroups { got: first.len() }).into()
    } else {
        stats::one_way_anova(&first).into()
    }
}

/// Study 2: coverage × model.
fn study2_two_way(scores: &BTreeMap<Condition, Vec<f64>>) -> TwoWay {
    use Condition::*;
    two_way(
        scores,
        "coverage",
        vec!["without", "with"],
        "model",
        vec!["random", "noise* (det-euclid)"],
        vec![
            vec![Some(Random), Some(DetEuclid)],
            vec![Some(CoverageRandom), Some(CoverageNoise)],
        ],
        "random and det-euclid (noise*) are the study's conditions without coverage; coverage-random and coverage-noise add coverage to each (paper §7).",
    )
}

/// The paper's pairwise comparisons: Welch's t each, Holm-adjusted over
/// those that could be computed.
fn comparisons(scores: &BTreeMap<Condition, Vec<f64>>) -> Vec<PairComparison> {
    let empty = Vec::new();
    let welch: Vec<Computed<stats::WelchTest>> = COMPARISONS
        .iter()
        .map(|(a, b)| {
            stats::welch_t_test(
                scores.get(a).unwrap_or(&empty),
                scores.get(b).unwrap_or(&empty),
            )
            .into()
        })
        .collect();
    let raw_p: Vec<f64> = welch
        .iter()
        .filter_map(|w| w.value().map(|w| w.p))
        .collect();
    let mut holm = stats::holm(&raw_p).unwrap_or_default().into_iter();
    COMPARISONS
        .iter()
        .zip(welch)
        .map(|(&(a, b), welch)| PairComparison {
            p_holm: welch.value().and_then(|_| holm.next()),
            a,
            b,
            welch,
        })
        .collect()
}

/// Pearson's r between helpful environments and confidence score, over
/// the answers and over the (condition, question) cells.
fn helpful_correlation(answers: &[AnswerOutcome]) -> HelpfulCorrelation {
    let with_helpful: Vec<(f64, f64)> = answers
        .iter()
        .filter_map(|a| {
            a.helpful_environments
                .map(|h| (h as f64, f64::from(a.confidence_score)))
        })
        .collect();
    let (hx, hy): (Vec<f64>, Vec<f64>) = with_helpful.iter().copied().unzip();
    let mut cell_sums: BTreeMap<(Condition, usize), (usize, f64, f64)> = BTreeMap::new();
    for a in answers {
        if let Some(h) = a.helpful_environments {
            let e = cell_sums
                .entry((a.condition, a.question_index))
                .or_insert((0, 0.0, 0.0));
            e.0 += 1;
            e.1 += h as f64;
            e.2 += f64::from(a.confidence_score);
        }
    }
    let cells: Vec<HelpfulCell> = cell_sums
        .into_iter()
        .map(|((condition, question_index), (n, h, s))| HelpfulCell {
            condition,
            question_index,
            n,
            helpful_environments: h / n as f64,
            mean_score: s / n as f64,
        })
        .collect();
    let cx: Vec<f64> = cells.iter().map(|c| c.helpful_environments).collect();
    let cy: Vec<f64> = cells.iter().map(|c| c.mean_score).collect();
    HelpfulCorrelation {
        per_answer: stats::pearson(&hx, &hy).into(),
        per_cell: stats::pearson(&cx, &cy).into(),
        cells,
    }
}

/// The planner: n per condition for the input's effect, and for the effect
/// each comparison observed so far.
fn plan_sample_size(planner: PlannerInput, comparisons: &[PairComparison]) -> Planner {
    let observed = comparisons
        .iter()
        .filter_map(|c| {
            let d = c.welch.value()?.cohens_d;
            Some(ObservedEffect {
                a: c.a,
                b: c.b,
                cohens_d: d,
                // The two-sided test's n does not depend on the sign.
                sample_size: stats::sample_size(d, planner.alpha, planner.power).into(),
            })
        })
        .collect();
    Planner {
        sample_size: stats::sample_size(planner.effect_size, planner.alpha, planner.power).into(),
        input: planner,
        observed,
    }
}

#[cfg(test)]
mod tests;
