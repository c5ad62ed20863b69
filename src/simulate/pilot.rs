//! What a model-based participant needs from the server's admin API: the
//! pilot (`GET /admin/api/pilot`: per condition and user model, each test
//! question's choice distribution over its options in the plan's canonical
//! order, and the confidence stated with each choice) and the session view
//! (`GET /admin/api/sessions/{token}`, the server's own
//! [`SessionView`]: the hypotheses this participant sees at each displayed
//! position). [`LearnerQuestion::for_position`] joins them into a
//! distribution over displayed positions.
//!
//! The pilot is read into the fields the simulator uses, typed as the
//! server's (`Condition`, `ModelKind`): the server's own type,
//! `teaching::Pilot`, is serialize-only (teaching's types have no
//! `Deserialize`).

use std::str::FromStr;

use serde::{Deserialize, Deserializer};

use crate::study::Condition;
use crate::teaching::ModelKind;
use crate::web::admin::api::SessionView;

/// `GET /admin/api/pilot`.
#[derive(Debug, Clone, Deserialize)]
pub struct Pilot {
    pub conditions: Vec<PilotCondition>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct PilotCondition {
    pub condition: Condition,
    #[serde(default)]
    pub training: Vec<usize>,
    pub by_model: Vec<PilotModel>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct PilotModel {
    #[serde(deserialize_with = "model_kind")]
    pub model: ModelKind,
    #[serde(default)]
    pub expected_accuracy: Option<f64>,
    pub questions: Vec<PilotQuestion>,
}

/// A user model by the name the server writes (`ModelKind::name`).
fn model_kind<'de, D: Deserializer<'de>>(d: D) -> Result<ModelKind, D::Error> {
    let name = String::deserialize(d)?;
    ModelKind::from_str(&name).map_err(serde::de::Error::custom)
}

#[derive(Debug, Clone, Deserialize)]
pub struct PilotQuestion {
    pub environment_id: usize,
    /// Hypothesis index of each option, canonical order.
    pub options: Vec<usize>,
    /// Index into `options` of the correct one (θ*'s trajectory).
    pub correct: usize,
    /// Probability that the learner picks each option.
    pub choice: Vec<f64>,
    /// The confidence (1–5) the learner states with each option.
    pub confidence: Vec<f64>,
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

impl Pilot {
    /// The pilot's questions for `condition` under `model`.
    pub fn questions(
        &self,
        condition: Condition,
        model: ModelKind,
    ) -> Result<&[PilotQuestion], String> {
        let (c, m) = (condition.name(), model.name());
        let pc = self
            .conditions
            .iter()
            .find(|pc| pc.condition == condition)
            .ok_or_else(|| format!("the pilot has no condition {c:?}"))?;
        let pm = pc
            .by_model
            .iter()
            .find(|pm| pm.model == model)
            .ok_or_else(|| format!("the pilot of condition {c:?} has no user model {m:?}"))?;
        Ok(&pm.questions)
    }

    /// The user models the pilot covers (those of its first condition).
    pub fn models(&self) -> Vec<ModelKind> {
        self.conditions
            .first()
            .map(|c| c.by_model.iter().map(|m| m.model).collect())
            .unwrap_or_default()
    }
}

impl LearnerQuestion {
    /// The learner's answer distribution for the question the participant
    /// sees at `position`, mapping the pilot's canonical options onto the
    /// displayed ones through the session's `shown`.
    pub fn for_position(
        session: &SessionView,
        questions: &[PilotQuestion],
        position: usize,
    ) -> Result<LearnerQuestion, String> {
        let sq = session
            .questions
            .iter()
            .find(|q| q.position == position)
            .ok_or_else(|| format!("the session view has no question at position {position}"))?;
        // A question is its environment and its set of options.
        let sorted = |v: &[usize]| {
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
        if pq.options.len() != 4
            || pq.choice.len() != 4
            || pq.confidence.len() != 4
            || pq.correct >= 4
        {
            return Err(format!(
                "the pilot's question in environment {} does not have four options",
                pq.environment_id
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
            confidence[p] = pq.confidence[j].round().clamp(1.0, 5.0) as u8;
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
        let qs = pilot.questions(Condition::Exact, ModelKind::Exact).unwrap();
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
        assert_eq!(pilot.models(), vec![ModelKind::Exact]);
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
            pilot
                .questions(Condition::Random, ModelKind::Exact)
                .unwrap_err()
                .contains("\"random\"")
        );
        assert!(
            pilot
                .questions(Condition::Exact, ModelKind::Strategy)
                .unwrap_err()
                .contains("\"strategy\"")
        );
        let qs = pilot.questions(Condition::Exact, ModelKind::Exact).unwrap();
        session.questions[1].shown = [30, 10, 40, 99];
        let e = LearnerQuestion::for_position(&session, qs, 1).unwrap_err();
        assert!(e.contains("hypothesis 99"), "{e}");
        session.questions[1].environment_id = 5;
        let e = LearnerQuestion::for_position(&session, qs, 1).unwrap_err();
        assert!(e.contains("environment 5"), "{e}");
        let e = LearnerQuestion::for_position(&session, qs, 4).unwrap_err();
        assert!(e.contains("position 4"), "{e}");
    }
}
