//! The admin JSON APIs of DESIGN §6: the model, the conditions' sequences,
//! and any (environment, hypothesis) optimum in full.

use std::collections::HashMap;

use axum::Json;
use axum::extract::State;
use serde::Serialize;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::{Path, Query};
use crate::driving::describe::{ModelDescription, TrajectoryDescription};
use crate::driving::env::N_ENVIRONMENTS;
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
    let env_id: usize = raw_id.parse().map_err(|_| {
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
    Ok(Json(TrajectoryDescription::of_library(domain, i, h)))
}
