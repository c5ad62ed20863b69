//! What a model-based participant needs from the server's admin API: the
//! pilot (`GET /admin/api/pilot`: per condition and user model, each test
//! question's choice distribution over its options in the plan's canonical
//! order, and the confidence stated with each choice) and the session view
//! (`GET /admin/api/sessions/{token}`, the server's own
//! [`SessionView`]: the hypotheses this participant sees at each displayed
//! position). [`LearnerQuestion::for_position`] joins them into a
//! distribution over displayed positions.
//!
//! Both are read into the server's own types (`teaching::Pilot`,
//! [`SessionView`]).

use crate::driving::hypotheses::HypIndex;
use crate::study::Condition;
use crate::teaching::ModelKind;
pub use crate::teaching::pilot::{Pilot, QuestionPilot};
use crate::web::admin::api::SessionView;

/// The pilot's questions for `condition` under `model` ([`Pilot::get`]).
pub fn questions(
    pilot: &Pilot,
    condition: Condition,
    model: ModelKind,
) -> Result<&[QuestionPilot], String> {
    pilot
        .get(condition, model)
        .map(|pm| &pm.questions[..])
        .ok_or_else(|| {
            format!(
                "the pilot has no user model {:?} in condition {:?}",
                model.name(),
                condition.name()
            )
        })
}

/// The user models the pilot covers.
pub fn models(pilot: &Pilot) -> Vec<ModelKind> {
    pilot.models.iter().map(|m| m.kind).collect()
}

/// One test question as a learner answers it, in displayed positions.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerQuestion {
    /// P(choose displayed position p).
    pub choice: [f64; 4],
    /// The confidence stated when choosing displayed position p.
    pub confidence: [u8; 4],
    /// The displayed position of the correct option.
    pub correct: usize,
}

impl LearnerQuestion {
    /// The learner's answer distribution for the question the participant
    /// sees at `position`, mapping the pilot's canonical options onto the
    /// displayed ones through the session's `shown`.
    pub fn for_position(
        session: &SessionView,
        questions: &[QuestionPilot],
        position: usize,
    ) -> Result<LearnerQuestion, String> {
        let sq = session
            .questions
            .iter()
            .find(|q| q.position == position)
            .ok_or_else(|| format!("the session view has no question at position {position}"))?;
        // A question is its environment and its set of options.
        let sorted = |v: &[HypIndex]| {
            let mut v = v.to_vec();
            v.sort_unstable();
            v
        };
        let in_env = || {
            questions
                .iter()
                .filter(|q| q.environment_id == sq.environment_id)
        };
        let pq = in_env()
            .find(|q| sorted(&q.options) == sorted(&sq.shown))
            .or_else(|| in_env().next())
            .ok_or_else(|| {
                format!(
                    "the pilot has no question in environment {}",
                    sq.environment_id
                )
            })?;
        if pq.correct >= 4 {
            return Err(format!(
                "the pilot's question in environment {} names option {} as correct, not one of 0..3",
                pq.environment_id, pq.correct
            ));
        }
        let mut choice = [0.0; 4];
        let mut confidence = [1u8; 4];
        let mut correct = None;
        let mut used = [false; 4];
        for (p, h) in sq.shown.iter().enumerate() {
            let j = pq
                .options
                .iter()
                .enumerate()
                .position(|(j, o)| o == h && !used[j])
                .ok_or_else(|| {
                    format!(
                        "hypothesis {h} shown at position {p} of environment {} is not among the pilot's options {:?}",
                        sq.environment_id, pq.options
                    )
                })?;
            used[j] = true;
            let pj = pq.choice[j];
            if !(pj.is_finite() && pj >= 0.0) {
                return Err(format!("the pilot's choice probability {pj} is not one"));
            }
            choice[p] = pj;
            confidence[p] = pq.confidence[j].clamp(1, 5);
            if j == pq.correct {
                correct = Some(p);
            }
        }
        let total: f64 = choice.iter().sum();
        if (total - 1.0).abs() > 1e-6 {
            return Err(format!(
                "the pilot's choice distribution in environment {} sums to {total}, not 1",
                pq.environment_id
            ));
        }
        Ok(LearnerQuestion {
            choice,
            confidence,
            correct: correct.expect("four distinct positions cover the correct option"),
        })
    }

    /// The displayed position drawn with `u` uniform in [0, 1).
    pub fn draw(&self, u: f64) -> usize {
        crate::study::fit::recovery::draw(&self.choice, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::env::EnvId;

    fn pilot_json() -> &'static str {
        r#"{"models":[{"kind":"exact","label":"Exact","parameter":null}],
            "conditions":[{"condition":"exact","training":[3,9],
              "by_model":[{"model":"exact","expected_accuracy":0.5,"expected_score":1.0,
                "questions":[
                  {"environment_id":7,"options":[10,20,30,40],"correct":2,
                   "choice":[0.0,0.25,0.75,0.0],"confidence":[1,2,4,1],"expected_score":2.0},
                  {"environment_id":8,"options":[11,21,31,41],"correct":0,
                   "choice":[1.0,0.0,0.0,0.0],"confidence":[5,1,1,1],"expected_score":5.0}]}]}]}"#
    }

    fn session_json() -> &'static str {
        r#"{"participant_id":3,"condition":"exact","mode":"debug","step":"test","training":[3,9],
            "questions":[{"position":0,"environment_id":8,"shown":[41,31,21,11]},
                         {"position":1,"environment_id":7,"shown":[30,10,40,20]}]}"#
    }

    #[test]
    fn canonical_options_map_onto_displayed_positions() {
        let pilot: Pilot = serde_json::from_str(pilot_json()).unwrap();
        let session: SessionView = serde_json::from_str(session_json()).unwrap();
        let qs = questions(&pilot, Condition::Exact, ModelKind::Exact).unwrap();
        // Environment 7 at position 1: shown [30, 10, 40, 20] = canonical
        // [2, 0, 3, 1], so P = [0.75, 0, 0, 0.25], confidences [4, 1, 1, 2].
        let q = LearnerQuestion::for_position(&session, qs, 1).unwrap();
        assert_eq!(q.choice, [0.75, 0.0, 0.0, 0.25]);
        assert_eq!(q.confidence, [4, 1, 1, 2]);
        assert_eq!(q.correct, 0);
        // Environment 8 at position 0: canonical 0 (hypothesis 11) is shown last.
        let q = LearnerQuestion::for_position(&session, qs, 0).unwrap();
        assert_eq!(q.choice, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!((q.correct, q.confidence[3]), (3, 5));
        assert_eq!(models(&pilot), vec![ModelKind::Exact]);
    }

    #[test]
    fn drawing_follows_the_cumulative_distribution_and_never_picks_a_zero() {
        let q = LearnerQuestion {
            choice: [0.75, 0.0, 0.0, 0.25],
            confidence: [4, 1, 1, 2],
            correct: 0,
        };
        assert_eq!(q.draw(0.0), 0);
        assert_eq!(q.draw(0.7499), 0);
        assert_eq!(q.draw(0.75), 3);
        assert_eq!(q.draw(0.999_999), 3);
        // A sum a hair under 1 still lands on a possible option.
        let q = LearnerQuestion {
            choice: [0.5, 0.499_999_9, 0.0, 0.0],
            ..q
        };
        assert_eq!(q.draw(0.999_999_99), 1);
    }

    #[test]
    fn mismatches_between_the_pilot_and_the_session_are_named() {
        let pilot: Pilot = serde_json::from_str(pilot_json()).unwrap();
        let mut session: SessionView = serde_json::from_str(session_json()).unwrap();
        assert!(
            questions(&pilot, Condition::Random, ModelKind::Exact)
                .unwrap_err()
                .contains("\"random\"")
        );
        assert!(
            questions(&pilot, Condition::Exact, ModelKind::Strategy)
                .unwrap_err()
                .contains("\"strategy\"")
        );
        let qs = questions(&pilot, Condition::Exact, ModelKind::Exact).unwrap();
        session.questions[1].shown = [30, 10, 40, 99].map(HypIndex);
        let e = LearnerQuestion::for_position(&session, qs, 1).unwrap_err();
        assert!(e.contains("hypothesis 99"), "{e}");
        session.questions[1].environment_id = EnvId(5);
        let e = LearnerQuestion::for_position(&session, qs, 1).unwrap_err();
        assert!(e.contains("environment 5"), "{e}");
        let e = LearnerQuestion::for_position(&session, qs, 4).unwrap_err();
        assert!(e.contains("position 4"), "{e}");
    }
}
