//! `GET /admin/participants/{id}`: everything one participant went through,
//! in order and replayable: the scenes of every training example they were
//! shown, each test question with its four options in the order they saw
//! them, their choice, its correctness, confidence and confidence score,
//! the control answer, demographics, the time of every step, and the
//! exclusion controls.

use axum::Extension;
use axum::extract::State;
use axum::response::{Html, IntoResponse, Response};

use askama::Template;

use super::super::error::WebError;
use super::super::extract::Path;
use super::super::{AppState, OPTION_LETTERS, Ready};
use super::auth::Identity;
use super::dashboard::participant_id;
use super::iso_time;
use crate::driving::env::EnvId;
use crate::driving::hypotheses::HypIndex;
use crate::store::{self, AuditEntry, ParticipantRow, ResponseRow, StepEventRow, TrainingRow};
use crate::study::scoring::{ParticipantScore, confidence_score};
use crate::study::snapshot::PlanSnapshot;

pub struct StepView {
    pub step: i64,
    pub kind: String,
    pub shown: String,
    pub answered: String,
    /// Seconds from shown to answered.
    pub seconds: String,
}

pub struct TrainingView {
    pub position: i64,
    pub environment_id: i64,
    pub strategy: String,
    pub seconds: String,
    pub replays: i64,
    /// The scene's element id (its Replay button is `{scene}_replay`).
    pub scene: String,
    pub svg: String,
}

pub struct OptionView {
    pub letter: char,
    pub hypothesis: HypIndex,
    pub strategy: String,
    pub chosen: bool,
    pub correct: bool,
    pub scene: String,
    pub svg: String,
}

pub struct AnswerView {
    pub position: i64,
    pub question_index: i64,
    pub environment_id: i64,
    pub strategy: String,
    pub options: Vec<OptionView>,
    pub correct: bool,
    pub confidence: i64,
    pub confidence_score: i32,
    pub helpful: Option<i64>,
    pub seconds: String,
}

#[derive(Template)]
#[template(path = "admin/participant.html")]
struct ParticipantPage {
    p: ParticipantRow,
    created: String,
    last_active: String,
    completed: String,
    csrf: String,
    steps: Vec<StepView>,
    training: Vec<TrainingView>,
    answers: Vec<AnswerView>,
    score: ParticipantScore,
    accuracy: String,
    audit: Vec<(String, AuditEntry)>,
    plan_note: Option<String>,
    /// Where they are, by name ("test 3 of 6").
    step_name: String,
    /// What every Prolific participant is shown (`[study]
    /// prolific_completion_code`).
    prolific_code: String,
}

fn seconds(from: i64, to: i64) -> String {
    format!("{:.1}", (to - from) as f64 / 1000.0)
}

fn step_view(e: &StepEventRow) -> StepView {
    StepView {
        step: e.step,
        kind: e.kind.clone(),
        shown: iso_time(e.shown_at),
        answered: e.answered_at.map(iso_time).unwrap_or_default(),
        seconds: e
            .answered_at
            .map(|a| seconds(e.shown_at, a))
            .unwrap_or_default(),
    }
}

/// `GET /admin/participants/{id}`.
pub async fn show_participant(
    State(state): State<AppState>,
    Extension(identity): Extension<Identity>,
    Path(raw_id): Path<String>,
) -> Result<Response, WebError> {
    let id = participant_id(&raw_id)?;
    let study = &state.config.study.id;
    let p = store::participant_row(&state.pool, study, id)
        .await?
        .ok_or_else(|| WebError::AdminNotFound(format!("there is no participant {id}")))?;
    let ready = state.ready()?;
    // What they were shown is described by their own plan's snapshot.
    let own = match p.plan_id {
        Some(pid) => store::plan_snapshot(&state.pool, pid).await?,
        None => None,
    };
    let snapshot: Option<&PlanSnapshot> = own.as_ref();
    let plan_note = plan_note(p.plan_id, snapshot, ready);
    let steps = store::step_events_of(&state.pool, id)
        .await?
        .iter()
        .map(step_view)
        .collect();
    let training = store::training_rows(&state.pool, study, store::RowsOf::Participant(id))
        .await?
        .iter()
        .map(|t| training_view(ready, snapshot, &p, t))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let responses =
        store::response_rows(&state.pool, study, store::RowsOf::Participant(id)).await?;
    let score = ParticipantScore::of(
        responses
            .iter()
            .map(|a| (a.correct, a.confidence.clamp(1, 5) as u8)),
    );
    let answers = responses
        .iter()
        .map(|a| answer_view(ready, snapshot, &p, a))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let audit = store::audit_entries(&state.pool, study, Some(id), 50)
        .await?
        .into_iter()
        .map(|e| (iso_time(e.at), e))
        .collect();
    let step_name = snapshot
        .and_then(|s| s.journey(p.condition))
        .map(|j| j.describe(p.step.clamp(0, u32::MAX as i64) as u32))
        .unwrap_or_else(|| format!("step {}", p.step));
    let page = ParticipantPage {
        step_name,
        prolific_code: state.config.study.prolific_completion_code.clone(),
        created: iso_time(p.created_at),
        last_active: iso_time(p.last_active_at),
        completed: p.completed_at.map(iso_time).unwrap_or_default(),
        csrf: identity.form_token(),
        steps,
        training,
        answers,
        accuracy: score
            .accuracy()
            .map(|a| format!("{:.0} %", 100.0 * a))
            .unwrap_or_else(|| "—".into()),
        score,
        audit,
        plan_note,
        p,
    };
    Ok(Html(page.render()?).into_response())
}

/// A note when the scenes cannot be those the participant saw: they were
/// served another plan than the current one, or their plan's snapshot is
/// missing.
fn plan_note(
    plan_id: Option<i64>,
    snapshot: Option<&PlanSnapshot>,
    ready: &Ready,
) -> Option<String> {
    match (plan_id, snapshot) {
        (Some(pid), Some(_)) if pid == ready.plan_id => None,
        (Some(pid), Some(_)) => Some(format!(
            "This participant was served plan {pid}; the server now serves plan {}. The scenes below are drawn from the current domain.",
            ready.plan_id
        )),
        _ => Some("No plan snapshot is recorded for this participant.".into()),
    }
}

/// A training example as shown, with its strategy from the participant's
/// plan and its scene under θ*.
fn training_view(
    ready: &Ready,
    snapshot: Option<&PlanSnapshot>,
    p: &ParticipantRow,
    t: &TrainingRow,
) -> anyhow::Result<TrainingView> {
    let star = HypIndex(ready.domain.hypotheses.star);
    let strategy = snapshot
        .and_then(|s| s.condition(p.condition))
        .and_then(|c| c.examples.get(t.position as usize))
        .map(|e| e.strategy.clone())
        .unwrap_or_default();
    Ok(TrainingView {
        position: t.position + 1,
        environment_id: t.environment_id,
        strategy,
        seconds: seconds(t.shown_at, t.finished_at),
        replays: t.replays,
        scene: format!("t{}", t.position),
        svg: ready.render_scene(
            &format!("t{}", t.position),
            EnvId::from_stored(t.environment_id),
            star,
        )?,
    })
}

/// A test answer with its options in the order the participant saw them,
/// each with its scene, and what they chose.
fn answer_view(
    ready: &Ready,
    snapshot: Option<&PlanSnapshot>,
    p: &ParticipantRow,
    a: &ResponseRow,
) -> anyhow::Result<AnswerView> {
    let star = HypIndex(ready.domain.hypotheses.star);
    let question = snapshot.and_then(|s| s.questions.get(a.question_index as usize));
    let mut options = Vec::new();
    for (k, h) in a.option_order.0.into_iter().enumerate() {
        let letter = OPTION_LETTERS[k];
        options.push(OptionView {
            letter,
            hypothesis: h,
            strategy: question
                .and_then(|q| q.options.iter().find(|o| o.hypothesis == h))
                .map(|o| o.strategy.clone())
                .unwrap_or_default(),
            chosen: k as i64 == a.choice_position,
            correct: h == star,
            scene: format!("q{}{letter}", a.position),
            svg: ready.render_scene(
                &format!("q{}{letter}", a.position),
                EnvId::from_stored(a.environment_id),
                h,
            )?,
        });
    }
    Ok(AnswerView {
        position: a.position + 1,
        question_index: a.question_index,
        environment_id: a.environment_id,
        strategy: question.map(|q| q.strategy.clone()).unwrap_or_default(),
        options,
        correct: a.correct,
        confidence: a.confidence,
        confidence_score: confidence_score(a.correct, a.confidence.clamp(1, 5) as u8),
        helpful: snapshot
            .and_then(|s| s.helpful_environments(p.condition, a.question_index as usize)),
        seconds: seconds(a.shown_at, a.answered_at),
    })
}
