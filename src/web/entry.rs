//! `GET /`: where participants arrive. MTurk's ExternalQuestion parameters,
//! Prolific's, or a direct (debug) link; anything else is the landing page.

use std::collections::HashMap;

use axum::extract::State;
use axum::response::{Html, IntoResponse, Redirect, Response};

use askama::Template;

use super::error::WebError;
use super::extract::Query;
use super::templates::LandingPage;
use super::tokens::{new_completion_code, new_session_token};
use super::{AppState, Ready};
use crate::store::{Arrival, Assignment, Balance};
use crate::study::{Mode, Platform};

/// MTurk's assignment id while a worker previews the HIT.
pub const PREVIEW_ASSIGNMENT: &str = "ASSIGNMENT_ID_NOT_AVAILABLE";

/// A validated arrival.
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// No study parameters: the description.
    Landing,
    /// MTurk preview: the description, nothing stored.
    Preview,
    Mturk {
        assignment_id: String,
        hit_id: String,
        worker_id: String,
        turk_submit_to: String,
        sandbox: bool,
    },
    Prolific {
        pid: String,
        study_id: String,
        session_id: String,
    },
    Direct,
}

fn id_param(params: &HashMap<String, String>, name: &str) -> Result<String, WebError> {
    let v = params
        .get(name)
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .ok_or_else(|| WebError::BadRequest(format!("the link lacks the parameter {name}")))?;
    let ok = v.len() <= 128
        && v.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.');
    if !ok {
        return Err(WebError::BadRequest(format!(
            "the parameter {name} is malformed (letters, digits, '_', '-' and '.' only, at most 128)"
        )));
    }
    Ok(v.to_string())
}

/// `turkSubmitTo` decides sandbox or live; only MTurk's two hosts are accepted
/// (the completion form posts there).
fn submit_host(params: &HashMap<String, String>) -> Result<(String, bool), WebError> {
    let raw = params
        .get("turkSubmitTo")
        .map(|s| s.trim().trim_end_matches('/'))
        .filter(|s| !s.is_empty())
        .ok_or_else(|| WebError::BadRequest("the link lacks the parameter turkSubmitTo".into()))?;
    match raw {
        "https://www.mturk.com" => Ok((raw.to_string(), false)),
        "https://workersandbox.mturk.com" => Ok((raw.to_string(), true)),
        _ => Err(WebError::BadRequest(
            "the parameter turkSubmitTo is not a Mechanical Turk address".into(),
        )),
    }
}

impl Entry {
    pub fn parse(params: &HashMap<String, String>) -> Result<Entry, WebError> {
        let mturk = ["assignmentId", "hitId", "workerId", "turkSubmitTo"];
        let prolific = ["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"];
        if mturk.iter().any(|k| params.contains_key(*k)) {
            let assignment_id = id_param(params, "assignmentId")?;
            if assignment_id == PREVIEW_ASSIGNMENT {
                return Ok(Entry::Preview);
            }
            let hit_id = id_param(params, "hitId")?;
            let worker_id = id_param(params, "workerId")?;
            let (turk_submit_to, sandbox) = submit_host(params)?;
            return Ok(Entry::Mturk {
                assignment_id,
                hit_id,
                worker_id,
                turk_submit_to,
                sandbox,
            });
        }
        if prolific.iter().any(|k| params.contains_key(*k)) {
            return Ok(Entry::Prolific {
                pid: id_param(params, "PROLIFIC_PID")?,
                study_id: id_param(params, "STUDY_ID")?,
                session_id: id_param(params, "SESSION_ID")?,
            });
        }
        match params.get("direct").map(String::as_str) {
            None => Ok(Entry::Landing),
            Some("1") => Ok(Entry::Direct),
            Some(_) => Err(WebError::BadRequest(
                "the parameter direct must be 1".into(),
            )),
        }
    }
}

/// `GET /`: the landing page, or an arrival admitted (a redirect to its
/// session) or refused.
pub async fn enter(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let entry = Entry::parse(&params)?;
    let arrival = match entry {
        Entry::Landing => return landing(&state, false),
        Entry::Preview => return landing(&state, true),
        Entry::Mturk {
            assignment_id,
            hit_id,
            worker_id,
            turk_submit_to,
            sandbox,
        } => Arrival {
            worker_hash: Some(state.keys.worker_hash(Platform::Mturk.name(), &worker_id)),
            assignment_id: Some(assignment_id),
            hit_id: Some(hit_id),
            turk_submit_to: Some(turk_submit_to),
            ..new_arrival(
                &state,
                Platform::Mturk,
                if sandbox { Mode::Sandbox } else { Mode::Live },
            )
        },
        Entry::Prolific {
            pid,
            study_id,
            session_id,
        } => Arrival {
            worker_hash: Some(state.keys.worker_hash(Platform::Prolific.name(), &pid)),
            prolific_study_id: Some(study_id),
            prolific_session_id: Some(session_id),
            ..new_arrival(&state, Platform::Prolific, Mode::Live)
        },
        Entry::Direct if !state.config.study.direct_links => {
            return Err(WebError::DirectLinksOff);
        }
        Entry::Direct => new_arrival(&state, Platform::Direct, Mode::Debug),
    };
    let ready = state.ready()?;
    let arrival = Arrival {
        plan_id: Some(ready.plan_id),
        ..arrival
    };
    let balance = balance(&state, ready, arrival.mode);
    let admitted = state.writes.assign(arrival.clone(), balance).await?;
    admitted_or_refused(&arrival, admitted)
}

/// The study's description: for a visitor without study parameters, or
/// for an MTurk worker previewing the HIT (without the debug link).
fn landing(state: &AppState, preview: bool) -> Result<Response, WebError> {
    Ok(Html(
        LandingPage {
            preview,
            debug: !preview && state.config.study.direct_links,
            title: &state.config.study.title,
            time_estimate: &state.config.study.time_estimate,
            payment: &state.config.study.payment,
        }
        .render()?,
    )
    .into_response())
}

/// An arrival on `platform` in `mode` with a fresh session token and
/// completion code; the platform's ids are filled in by the caller.
fn new_arrival(state: &AppState, platform: Platform, mode: Mode) -> Arrival {
    Arrival {
        study_id: state.config.study.id.clone(),
        platform,
        mode,
        worker_hash: None,
        assignment_id: None,
        hit_id: None,
        turk_submit_to: None,
        prolific_study_id: None,
        prolific_session_id: None,
        token: new_session_token(),
        completion_code: new_completion_code(),
        plan_id: None,
    }
}

/// What the assignment balances over, now: the active conditions, the
/// sessions still in progress and, outside debug mode, the target.
fn balance(state: &AppState, ready: &Ready, mode: Mode) -> Balance {
    let now = state.clock.now_ms();
    Balance {
        active: state.config.study.active_conditions.clone(),
        questions: ready.plan.questions.len(),
        study_seed: state.config.study.seed,
        cutoff_ms: now - state.config.in_progress_cutoff().as_millis() as i64,
        now_ms: now,
        // Debug sessions never fill the study, nor are refused when it is full.
        target: (mode != Mode::Debug).then_some(state.config.study.target_per_condition),
    }
}

/// The answer to an arrival: its session, the session it resumes, or why
/// it is refused.
fn admitted_or_refused(arrival: &Arrival, admitted: Assignment) -> Result<Response, WebError> {
    match admitted {
        Assignment::Created(p) => {
            tracing::info!(condition = %p.condition, mode = %p.mode, platform = %p.platform, "participant admitted");
            Ok(Redirect::to(&format!("/s/{}", p.token)).into_response())
        }
        Assignment::Full => Err(WebError::StudyFull),
        Assignment::Paused => Err(WebError::Paused),
        Assignment::Existing(p) => {
            // The same assignment (MTurk) or session (Prolific) resumes; any
            // other is a second participation.
            let same = match arrival.platform {
                Platform::Mturk => p.assignment_id == arrival.assignment_id,
                Platform::Prolific => p.prolific_session_id == arrival.prolific_session_id,
                Platform::Direct => false,
            };
            if same {
                Ok(Redirect::to(&format!("/s/{}", p.token)).into_response())
            } else {
                Err(WebError::RepeatWorker)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::web::extract::params;

    #[test]
    fn mturk_parameters_give_sandbox_or_live_from_turk_submit_to() {
        let mut p = params(&[
            ("assignmentId", "A1"),
            ("hitId", "H1"),
            ("workerId", "W1"),
            ("turkSubmitTo", "https://workersandbox.mturk.com"),
        ]);
        assert!(matches!(
            Entry::parse(&p),
            Ok(Entry::Mturk { sandbox: true, .. })
        ));
        p.insert("turkSubmitTo".into(), "https://www.mturk.com/".into());
        assert!(matches!(
            Entry::parse(&p),
            Ok(Entry::Mturk { sandbox: false, .. })
        ));
        p.insert("turkSubmitTo".into(), "https://evil.example".into());
        assert!(Entry::parse(&p).is_err());
        p.insert("assignmentId".into(), PREVIEW_ASSIGNMENT.into());
        assert_eq!(Entry::parse(&p).unwrap(), Entry::Preview);
    }

    #[test]
    fn missing_or_malformed_parameters_are_refused() {
        assert!(Entry::parse(&params(&[("assignmentId", "A1"), ("hitId", "H")])).is_err());
        assert!(Entry::parse(&params(&[("PROLIFIC_PID", "P"), ("STUDY_ID", "S")])).is_err());
        assert!(
            Entry::parse(&params(&[
                ("PROLIFIC_PID", "P<script>"),
                ("STUDY_ID", "S"),
                ("SESSION_ID", "X")
            ]))
            .is_err()
        );
        assert_eq!(Entry::parse(&params(&[])).unwrap(), Entry::Landing);
        assert_eq!(
            Entry::parse(&params(&[("direct", "1")])).unwrap(),
            Entry::Direct
        );
    }
}
