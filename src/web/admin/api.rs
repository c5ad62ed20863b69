//! The admin JSON APIs of DESIGN §6: the model, the conditions' sequences,
//! any (environment, hypothesis) optimum in full; and for the simulator,
//! the in-silico pilot of the served plan and what one session is shown.

use std::collections::HashMap;

use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::{Path, Query};
use crate::driving::describe::{ModelDescription, TrajectoryDescription};
use crate::driving::env::{EnvId, N_ENVIRONMENTS};
use crate::driving::hypotheses::HypIndex;
use crate::study::snapshot::{ConditionSnapshot, QuestionSnapshot};

/// `GET /admin/api/model`: every constant, Θ, θ*, the features and their
/// normalisation, the environment count.
pub async fn model_json(State(state): State<AppState>) -> Result<Json<ModelDescription>, WebError> {
    Ok(Json(ModelDescription::of(&state.ready()?.domain)))
}

#[derive(Serialize)]
pub struct Conditions<'a> {
    pub active: &'a [crate::study::Condition],
    /// Each condition's training sequence with θ*'s strategy per example.
    pub conditions: &'a [ConditionSnapshot],
    pub questions: &'a [QuestionSnapshot],
    /// Teaching's record of the selection: P under each condition's model
    /// after every example, the chosen τ/λ and its search, why it stopped
    /// (null for the stand-in plan of a reduced grid).
    pub selection: Option<&'a serde_json::Value>,
}

/// `GET /admin/api/conditions`.
pub async fn conditions_json(
    State(state): State<AppState>,
) -> Result<Json<serde_json::Value>, WebError> {
    let ready = state.ready()?;
    let body = Conditions {
        active: &state.config.study.active_conditions,
        conditions: &ready.snapshot.conditions,
        questions: &ready.snapshot.questions,
        selection: ready.plan.selection.as_ref(),
    };
    Ok(Json(
        serde_json::to_value(body).map_err(anyhow::Error::from)?,
    ))
}

/// `GET /admin/api/environments/{id}/trajectory?hypothesis={index}`
/// (θ* when no hypothesis is given).
pub async fn trajectory_json(
    State(state): State<AppState>,
    Path(raw_id): Path<String>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Json<TrajectoryDescription>, WebError> {
    let domain = &state.ready()?.domain;
    let env_id: EnvId = raw_id.parse().map_err(|_| {
        WebError::AdminNotFound(format!(
            "there is no environment {raw_id:?} (ids are 0 to {})",
            N_ENVIRONMENTS - 1
        ))
    })?;
    let i = domain.index_of(env_id).ok_or_else(|| {
        WebError::AdminNotFound(format!(
            "environment {env_id} is not in the served domain ({} environments of 0 to {})",
            domain.env_ids.len(),
            N_ENVIRONMENTS - 1
        ))
    })?;
    let n = domain.hypotheses.len();
    let h = match params.get("hypothesis").map(|s| s.trim()) {
        None | Some("") => domain.hypotheses.star,
        Some(raw) => raw
            .parse::<usize>()
            .ok()
            .filter(|&h| h < n)
            .ok_or_else(|| {
                WebError::AdminInvalid(format!(
                    "hypothesis: {raw:?} is out of range: Θ has {n} hypotheses (0 to {})",
                    n - 1
                ))
            })?,
    };
    if let Some(k) = params.keys().find(|k| k.as_str() != "hypothesis") {
        return Err(WebError::AdminInvalid(format!(
            "{k}: not a parameter of this API (only hypothesis)"
        )));
    }
    Ok(Json(TrajectoryDescription::of_library(domain, i.0, h)))
}

/// `GET /admin/api/pilot`: the in-silico pilot of the served plan (every
/// condition's predicted test performance under every user model; see
/// `teaching::pilot`), computed on the first request and kept.
pub async fn pilot_json(
    State(state): State<AppState>,
) -> Result<Json<std::sync::Arc<crate::teaching::Pilot>>, WebError> {
    Ok(Json(state.pilot().await?))
}

/// A test question as one participant is shown it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShownQuestion {
    /// Position in the participant's question order (0-based; the test
    /// step `/s/{token}/test/{position}`).
    pub position: usize,
    pub environment_id: EnvId,
    /// Hypothesis of the option at each displayed position 0..3 (the radio
    /// button's `value` on the test page).
    pub shown: [HypIndex; 4],
}

/// What one participant is shown (also what the simulator reads back).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionView {
    pub participant_id: i64,
    pub condition: crate::study::Condition,
    pub mode: crate::study::Mode,
    /// The current step's kind (consent, instructions, training, test,
    /// control, demographics, done).
    pub step: crate::study::journey::StepKind,
    /// Training environment ids, in the order shown.
    pub training: Vec<EnvId>,
    /// Every test question in the order shown.
    pub questions: Vec<ShownQuestion>,
}

/// `GET /admin/api/sessions/{token}`: the session's condition, mode,
/// current step, training sequence and test questions with the options in
/// the order this participant sees them. Answered questions report the
/// order stored with the answer; the others the order their pages will
/// show (derived from the participant's seed, as the pages derive it).
pub async fn session_json(
    State(state): State<AppState>,
    Path(token): Path<String>,
) -> Result<Json<SessionView>, WebError> {
    let unknown = || {
        WebError::AdminNotFound(format!(
            "there is no participant with session token {token:?} (the token is the part after /s/ of a participant's link)"
        ))
    };
    if !super::super::tokens::is_session_token(&token) {
        return Err(unknown());
    }
    let ready = state.ready()?;
    let p = crate::store::participant_by_token(&state.pool, &token)
        .await?
        .ok_or_else(unknown)?;
    let plan = &ready.plan;
    let journey = crate::study::journey::Journey {
        training: plan.training_of(p.condition).len(),
        questions: plan.questions.len(),
    };
    let order = p.question_order().map_err(|e| {
        anyhow::anyhow!(
            "participant {}'s stored question order does not parse: {e}",
            p.id
        )
    })?;
    let answered = crate::store::test_answers_of(&state.pool, p.id).await?;
    let mut questions = Vec::with_capacity(order.len());
    for (position, &q) in order.iter().enumerate() {
        let question = plan.questions.get(q).ok_or_else(|| {
            anyhow::anyhow!("participant {}'s question {q} is not in the plan", p.id)
        })?;
        let shown = match answered.iter().find(|a| a.position == position as i64) {
            Some(a) => a.option_order.0,
            None => plan.shown_options(p.seed(), q),
        };
        questions.push(ShownQuestion {
            position,
            environment_id: question.environment_id,
            shown,
        });
    }
    Ok(Json(SessionView {
        participant_id: p.id,
        condition: p.condition,
        mode: p.mode,
        step: journey.step(p.step as u32).kind(),
        training: plan.training_of(p.condition).to_vec(),
        questions,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::journey::StepKind;
    use crate::study::{Condition, Mode};

    #[test]
    fn the_session_view_keeps_its_wire_format_and_reads_back_as_sent() {
        let view = SessionView {
            participant_id: 3,
            condition: Condition::CoverageNoise,
            mode: Mode::Debug,
            step: StepKind::Demographics,
            training: vec![EnvId(3), EnvId(9)],
            questions: vec![ShownQuestion {
                position: 0,
                environment_id: EnvId(8),
                shown: [41, 31, 21, 11].map(HypIndex),
            }],
        };
        let json = serde_json::to_string(&view).unwrap();
        assert_eq!(
            json,
            r#"{"participant_id":3,"condition":"coverage-noise","mode":"debug","step":"demographics","training":[3,9],"questions":[{"position":0,"environment_id":8,"shown":[41,31,21,11]}]}"#
        );
        assert_eq!(serde_json::from_str::<SessionView>(&json).unwrap(), view);
    }
}
