//! The live analysis as the dashboard shows it: the outcomes of one mode's
//! valid participants gathered from the store and analysed by
//! `study::analysis`; and the plots.

use std::collections::HashMap;

use axum::extract::State;
use axum::response::Response;
use serde::Serialize;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::Path;
use crate::store::{self, ResponseRow};
use crate::study::Mode;
use crate::study::analysis::{self, Analysis, AnswerOutcome, ParticipantOutcome};
use crate::study::scoring::{ParticipantScore, confidence_score};
use crate::study::snapshot::PlanSnapshot;

/// The analysis of one mode.
#[derive(Debug, Clone, Serialize)]
pub struct AnalysisView {
    pub mode: Mode,
    #[serde(flatten)]
    pub analysis: Analysis,
}

/// The score of one participant's answers.
pub fn score_of(answers: &[ResponseRow]) -> ParticipantScore {
    ParticipantScore::of(
        answers
            .iter()
            .map(|a| (a.correct, a.confidence.clamp(1, 5) as u8)),
    )
}

/// Gathers and analyses the valid participants of `mode`.
pub async fn analysis_for(state: &AppState, mode: Mode) -> Result<AnalysisView, WebError> {
    let rows = store::valid_answers(&state.pool, &state.config.study.id, mode).await?;
    let plans: HashMap<i64, _> = store::plan_snapshots(&state.pool)
        .await?
        .into_iter()
        .collect();
    let participants: Vec<ParticipantOutcome> = rows
        .chunk_by(|a, b| a.participant_id == b.participant_id)
        .map(|answers| ParticipantOutcome {
            participant_id: answers[0].participant_id,
            condition: answers[0].condition,
            score: ParticipantScore::of(
                answers
                    .iter()
                    .map(|a| (a.correct, a.confidence.clamp(1, 5) as u8)),
            ),
        })
        .collect();
    let answers: Vec<AnswerOutcome> = rows
        .iter()
        .map(|r| AnswerOutcome {
            condition: r.condition,
            question_index: r.question_index as usize,
            confidence_score: confidence_score(r.correct, r.confidence.clamp(1, 5) as u8),
            helpful_environments: r.plan_id.and_then(|id| plans.get(&id)).and_then(
                |p: &PlanSnapshot| p.helpful_environments(r.condition, r.question_index as usize),
            ),
        })
        .collect();
    Ok(AnalysisView {
        mode,
        analysis: analysis::analyse(
            &state.config.study.active_conditions,
            &participants,
            &answers,
        ),
    })
}

/// `GET /admin/plots/{name}`: the dashboard's plots as SVG downloads.
pub async fn plot_svg(
    State(_state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Response, WebError> {
    Err(WebError::AdminNotFound(format!(
        "there is no plot {name:?}"
    )))
}
