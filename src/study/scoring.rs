//! Scoring of answers (paper §6.1) and helpful environments (§6.2): the one
//! definition of each, used by the dashboard, the API, the analysis and the
//! exports.

use crate::driving::env::EnvId;
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::Domain;
use crate::driving::strategy::Strategy;

/// The confidence score of one answer (+confidence when correct,
/// −confidence when wrong), defined beside the pilot that predicts it, so
/// that teaching needs nothing from the study above it.
pub use crate::teaching::pilot::confidence_score;

/// A participant's score over the answers they gave: the total confidence
/// score (points, −5·n … 5·n; −30 … 30 over the six questions) and the
/// accuracy (share of correct answers, 0 … 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct ParticipantScore {
    pub answered: usize,
    pub correct: usize,
    /// Sum of the answers' confidence scores (points).
    pub total: i32,
}

impl ParticipantScore {
    /// Scores answers given as (correct, confidence 1–5).
    pub fn of(answers: impl IntoIterator<Item = (bool, u8)>) -> ParticipantScore {
        answers
            .into_iter()
            .fold(ParticipantScore::default(), |s, (correct, confidence)| {
                ParticipantScore {
                    answered: s.answered + 1,
                    correct: s.correct + usize::from(correct),
                    total: s.total + confidence_score(correct, confidence),
                }
            })
    }

    /// Correct answers over answers given (None before the first answer).
    pub fn accuracy(&self) -> Option<f64> {
        (self.answered > 0).then(|| self.correct as f64 / self.answered as f64)
    }
}

/// Helpful environments shown in strategy A, given x training examples in A
/// and y in the opposite strategy B of the same class: x if x > 0, else −y.
pub fn helpful_environments(in_strategy: usize, in_opposite: usize) -> i64 {
    if in_strategy > 0 {
        in_strategy as i64
    } else {
        -(in_opposite as i64)
    }
}

/// The opposite strategy of the same class (merge ahead ↔ merge behind, …).
pub fn opposite(s: Strategy) -> Strategy {
    let [a, b] = s.class().strategies();
    if s == a { b } else { a }
}

/// Helpful environments for a test question whose correct answer takes
/// strategy `answer`, given the strategies of the training examples shown.
pub fn helpful_for(answer: Strategy, shown: &[Strategy]) -> i64 {
    let x = shown.iter().filter(|&&s| s == answer).count();
    let y = shown.iter().filter(|&&s| s == opposite(answer)).count();
    helpful_environments(x, y)
}

/// θ*'s strategy in each environment (None for one not in the domain).
pub fn theta_star_strategies(domain: &Domain, env_ids: &[EnvId]) -> Vec<Option<Strategy>> {
    let star = domain.hypotheses.star;
    env_ids
        .iter()
        .map(|&e| {
            domain
                .index_of(e)
                .map(|i| domain.optimum(i, HypIndex(star)).strategy)
        })
        .collect()
}

/// A participant's helpful environments for one test question: the training
/// environments they saw and the question's environment.
pub fn helpful_environments_of(
    domain: &Domain,
    training: &[EnvId],
    question_env: EnvId,
) -> Option<i64> {
    let shown: Vec<Strategy> = theta_star_strategies(domain, training)
        .into_iter()
        .flatten()
        .collect();
    let answer = theta_star_strategies(domain, &[question_env])[0]?;
    Some(helpful_for(answer, &shown))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn helpful_environments_count_examples_of_the_answer_strategy_first() {
        use Strategy::*;
        assert_eq!(opposite(MergeAhead), MergeBehind);
        assert_eq!(opposite(TailgateYield), TailgateSpeedUp);
        let shown = [MergeBehind, MergeBehind, BrakeFollow, OtherMerge];
        assert_eq!(helpful_for(MergeAhead, &shown), -2);
        assert_eq!(helpful_for(MergeBehind, &shown), 2);
        assert_eq!(helpful_for(BrakePass, &shown), -1);
        assert_eq!(helpful_for(TailgateYield, &shown), 0);
    }

    #[test]
    fn a_participant_scores_the_sum_of_their_answers_and_the_share_correct() {
        let s = ParticipantScore::of([(true, 5), (false, 2), (true, 1), (false, 5)]);
        assert_eq!((s.answered, s.correct, s.total), (4, 2, 5 - 2 + 1 - 5));
        assert_eq!(s.accuracy(), Some(0.5));
        let best = ParticipantScore::of([(true, 5); 6]);
        let worst = ParticipantScore::of([(false, 5); 6]);
        assert_eq!((best.total, worst.total), (30, -30));
        assert_eq!(ParticipantScore::default().accuracy(), None);
    }

    #[test]
    fn wrong_and_confident_scores_worst() {
        assert_eq!(confidence_score(true, 5), 5);
        assert_eq!(confidence_score(false, 1), -1);
        assert_eq!(confidence_score(false, 5), -5);
    }

    #[test]
    fn helpful_environments_count_the_shown_strategy_or_minus_the_opposite() {
        assert_eq!(helpful_environments(2, 3), 2);
        assert_eq!(helpful_environments(0, 3), -3);
        assert_eq!(helpful_environments(0, 0), 0);
    }
}
