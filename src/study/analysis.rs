//! The live analysis of the valid participants (paper §6.1–6.2, §7.2): per
//! condition their confidence scores and accuracy, and the study's tests.
//! Pure: the web layer gathers the outcomes from the store and shows the
//! result.

use std::collections::BTreeMap;

use serde::Serialize;

use super::Condition;
use super::scoring::ParticipantScore;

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

/// A condition's participants summarised.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ConditionSummary {
    pub condition: Condition,
    pub n: usize,
    /// Mean total confidence score (points, −30…30).
    pub mean_score: Option<f64>,
    /// Mean accuracy (share correct, 0…1).
    pub mean_accuracy: Option<f64>,
}

/// The analysis of one mode's valid participants.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Analysis {
    pub participants: usize,
    pub answers: usize,
    pub conditions: Vec<ConditionSummary>,
}

fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// Analyses the outcomes; `conditions` are listed in this order (the
/// active ones), others that have data after them.
pub fn analyse(
    conditions: &[Condition],
    participants: &[ParticipantOutcome],
    answers: &[AnswerOutcome],
) -> Analysis {
    let mut by_condition: BTreeMap<Condition, Vec<&ParticipantOutcome>> = BTreeMap::new();
    for p in participants {
        by_condition.entry(p.condition).or_default().push(p);
    }
    let mut order: Vec<Condition> = conditions.to_vec();
    for c in by_condition.keys() {
        if !order.contains(c) {
            order.push(*c);
        }
    }
    let summaries = order
        .iter()
        .map(|&c| {
            let ps = by_condition.get(&c).map(Vec::as_slice).unwrap_or(&[]);
            let scores: Vec<f64> = ps.iter().map(|p| f64::from(p.score.total)).collect();
            let accuracies: Vec<f64> = ps.iter().filter_map(|p| p.score.accuracy()).collect();
            ConditionSummary {
                condition: c,
                n: ps.len(),
                mean_score: mean(&scores),
                mean_accuracy: mean(&accuracies),
            }
        })
        .collect();
    Analysis {
        participants: participants.len(),
        answers: answers.len(),
        conditions: summaries,
    }
}
