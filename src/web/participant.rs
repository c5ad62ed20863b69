//! A participant's pages: `GET /s/{token}` always shows the current step (so
//! a reload or a second tab resumes), and each step's form posts to its own
//! route. An answer is stored together with the step it completes; a POST
//! for a later step is refused, one for an earlier step is harmless if it
//! repeats the stored answer and refused if it would change it.

use std::sync::Arc;

use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{Html, IntoResponse, Redirect, Response};
use serde::Deserialize;

use askama::Template;

use super::error::WebError;
use super::extract::{Form, Path};
use super::gzip::{self, Part, Piece};
use super::templates::{
    ConsentPage, ControlPage, DemographicsPage, DonePage, InstructionsPage, MturkSubmit,
    OptionView, TestPage, TrainingPage,
};
use super::{AppState, Ready};
use crate::driving::env::{EnvId, Environment, Goal};
use crate::driving::hypotheses::HypIndex;
use crate::store::{self, Answer, Participant, Recorded};
use crate::study::journey::{CONTROL_CHOICES, CONTROL_CORRECT, GENDERS, Journey, Step};
use crate::study::plan::StudyPlan;
use crate::study::{Condition, Platform};

/// A participant with what their journey looks like.
struct Session<'a> {
    p: Arc<Participant>,
    ready: &'a Ready,
    condition: Condition,
    journey: Journey,
}

impl<'a> Session<'a> {
    async fn load(state: &'a AppState, token: &str) -> Result<Session<'a>, WebError> {
        let ready = state.ready()?;
        if !super::tokens::is_session_token(token) {
            return Err(WebError::UnknownParticipant);
        }
        let p = state
            .writes
            .participant(token)
            .await?
            .ok_or(WebError::UnknownParticipant)?;
        if p.plan_id.is_some_and(|id| id != ready.plan_id) {
            tracing::warn!(
                participant = p.id,
                assigned_plan = p.plan_id,
                served_plan = ready.plan_id,
                "a participant of another plan came back: refused (restart with the plan they were assigned under to let them finish)"
            );
            return Err(WebError::PlanChanged);
        }
        let condition = p.condition;
        let journey = Journey {
            training: ready.plan.training_of(condition).len(),
            questions: ready.plan.questions.len(),
        };
        Ok(Session {
            p,
            ready,
            condition,
            journey,
        })
    }

    fn plan(&self) -> &StudyPlan {
        &self.ready.plan
    }

    fn resume(&self) -> String {
        format!("/s/{}", self.p.token)
    }

    fn action(&self, step: Step) -> String {
        let t = &self.p.token;
        match step {
            Step::Consent => format!("/s/{t}/consent"),
            Step::Instructions => format!("/s/{t}/instructions"),
            Step::Training(k) => format!("/s/{t}/training/{k}"),
            Step::Test(k) => format!("/s/{t}/test/{k}"),
            Step::Control => format!("/s/{t}/control"),
            Step::Demographics | Step::Done => format!("/s/{t}/about-you"),
        }
    }

    fn progress(&self, number: u32) -> u32 {
        number * 100 / self.journey.done_number().max(1)
    }

    /// The plan's question shown at position k, with its options in the
    /// order this participant sees them (hypothesis index per position).
    fn question_at(&self, k: usize) -> Result<(usize, [HypIndex; 4]), WebError> {
        let order = self.p.question_order().map_err(|e| {
            anyhow::anyhow!(
                "participant {}'s stored question order does not parse: {e}",
                self.p.id
            )
        })?;
        let q = *order
            .get(k)
            .ok_or_else(|| anyhow::anyhow!("participant {} has no question {k}", self.p.id))?;
        Ok((q, self.plan().shown_options(self.p.seed(), q)))
    }

    fn scene(&self, id: &str, env_id: EnvId, h: HypIndex) -> Result<Arc<Piece>, WebError> {
        Ok(self.ready.scene(id, env_id, h)?)
    }
}

/// The instructions' figure, drawn once.
fn legend_figure() -> &'static str {
    static FIGURE: std::sync::LazyLock<String> =
        std::sync::LazyLock::new(super::svg::legend_figure);
    &FIGURE
}

fn goal_text(env_id: EnvId) -> &'static str {
    match Environment::from_id(env_id).map(|e| e.goal) {
        Ok(Goal::MergeRight) => "merge into the right lane",
        _ => "drive forward",
    }
}

/// Where a scene goes in `training.html` and `test.html` (the scenes are
/// joined in afterwards, compressed once: `web::gzip`).
const SCENE_PLACE: &str = "<!--exemplar:scene-->";

/// A page with its scenes in their places: gzipped from the scenes'
/// blocks for a client that takes gzip, plain otherwise.
fn page_with_scenes(
    html: &str,
    scenes: &[Arc<Piece>],
    headers: &HeaderMap,
) -> Result<Response, WebError> {
    let texts: Vec<&str> = html.split(SCENE_PLACE).collect();
    if texts.len() != scenes.len() + 1 {
        return Err(anyhow::anyhow!(
            "the page has {} places for {} scenes",
            texts.len() - 1,
            scenes.len()
        )
        .into());
    }
    let mut parts = Vec::with_capacity(texts.len() + scenes.len());
    for (i, text) in texts.iter().enumerate() {
        parts.push(Part::Text(text));
        if let Some(scene) = scenes.get(i) {
            parts.push(Part::Piece(scene));
        }
    }
    let vary = (header::VARY, HeaderValue::from_static("accept-encoding"));
    let accept = headers
        .get(header::ACCEPT_ENCODING)
        .and_then(|v| v.to_str().ok());
    Ok(if gzip::accepts_gzip(accept) {
        (
            [
                (
                    header::CONTENT_TYPE,
                    HeaderValue::from_static("text/html; charset=utf-8"),
                ),
                (header::CONTENT_ENCODING, HeaderValue::from_static("gzip")),
                vary,
            ],
            gzip::join_gzip(&parts),
        )
            .into_response()
    } else {
        ([vary], Html(gzip::join_plain(&parts))).into_response()
    })
}

/// `GET /s/{token}`: the participant's current step.
pub async fn show_current_step(
    State(state): State<AppState>,
    Path(token): Path<String>,
    headers: HeaderMap,
) -> Result<Response, WebError> {
    let s = Session::load(&state, &token).await?;
    let number = s.p.step as u32;
    let step = s.journey.step(number);
    if step != Step::Done {
        state
            .writes
            .step_shown(&s.p, step.kind(), state.clock.now_ms())
            .await?;
    }
    let nonce = state.keys.form_nonce(&token, number);
    let progress = s.progress(number);
    let action = s.action(step);
    let mut scenes = Vec::new();
    let html = match step {
        Step::Consent => ConsentPage {
            progress,
            action,
            nonce,
            consent: state.texts.consent.as_deref(),
        }
        .render()?,
        Step::Instructions => InstructionsPage {
            progress,
            action,
            nonce,
            figure: legend_figure(),
            opening: state.texts.instructions.as_deref(),
        }
        .render()?,
        Step::Training(k) => {
            let env_id = s.plan().training_of(s.condition)[k];
            let star = HypIndex(s.ready.domain.hypotheses.star);
            scenes.push(s.scene(super::TRAINING_SCENE, env_id, star)?);
            TrainingPage {
                progress,
                action,
                nonce,
                number: k + 1,
                total: s.journey.training,
                goal: goal_text(env_id),
                zoom: s.ready.frame(env_id, star)?.zoom_factor(),
            }
            .render()?
        }
        Step::Test(k) => {
            let (q, shown) = s.question_at(k)?;
            let env_id = s.plan().questions[q].environment_id;
            let mut options = Vec::with_capacity(4);
            for (position, &h) in shown.iter().enumerate() {
                let letter = super::OPTION_LETTERS[position];
                scenes.push(s.scene(&super::option_scene_id(letter), env_id, h)?);
                options.push(OptionView { position, letter });
            }
            TestPage {
                progress,
                action,
                nonce,
                number: k + 1,
                total: s.journey.questions,
                goal: goal_text(env_id),
                options,
                zoom: s.ready.frame(env_id, shown[0])?.zoom_factor(),
            }
            .render()?
        }
        Step::Control => ControlPage {
            progress,
            action,
            nonce,
            choices: CONTROL_CHOICES.to_vec(),
        }
        .render()?,
        Step::Demographics => DemographicsPage {
            progress,
            action,
            nonce,
            genders: GENDERS.to_vec(),
        }
        .render()?,
        Step::Done => done_page(&state, &s.p)?,
    };
    if scenes.is_empty() {
        Ok(Html(html).into_response())
    } else {
        page_with_scenes(&html, &scenes, &headers)
    }
}

fn done_page(state: &AppState, p: &Participant) -> Result<String, WebError> {
    let message = state.texts.completion.as_deref();
    let page = match p.platform {
        Platform::Mturk => DonePage {
            message,
            code: p.completion_code.clone(),
            mturk: Some(MturkSubmit {
                submit_url: format!(
                    "{}/mturk/externalSubmit",
                    p.turk_submit_to
                        .as_deref()
                        .unwrap_or("https://www.mturk.com")
                ),
                assignment_id: p.assignment_id.clone().unwrap_or_default(),
            }),
            prolific_url: None,
        },
        Platform::Prolific => {
            let code = state.config.study.prolific_completion_code.clone();
            DonePage {
                message,
                prolific_url: Some(format!(
                    "https://app.prolific.com/submissions/complete?cc={code}"
                )),
                code,
                mturk: None,
            }
        }
        Platform::Direct => DonePage {
            message,
            code: p.completion_code.clone(),
            mturk: None,
            prolific_url: None,
        },
    };
    Ok(page.render()?)
}

/// The common path of every answer: order, nonce, validation, storage.
async fn submit(
    state: &AppState,
    token: &str,
    step: Step,
    nonce: &str,
    answer: impl FnOnce(&Session<'_>) -> Result<Answer, String>,
) -> Result<Response, WebError> {
    let s = Session::load(state, token).await?;
    let resume = s.resume();
    let number = s.journey.number(step).ok_or(WebError::NotFound)?;
    let current = s.p.step as u32;
    if number > current {
        return Err(WebError::OutOfOrder { resume });
    }
    if number == current && !state.keys.check_form_nonce(token, number, nonce) {
        return Err(WebError::ForgedForm { resume });
    }
    let answer = answer(&s).map_err(|message| WebError::InvalidAnswer {
        message,
        resume: resume.clone(),
    })?;
    if number == current {
        match state
            .writes
            .record_answer(s.p.id, number, answer.clone(), state.clock.now_ms())
            .await?
        {
            Recorded::Stored => return Ok(Redirect::to(&resume).into_response()),
            // The step moved under the cached row (a concurrent submit, or
            // a commit reported failed that was durable after all, as an
            // I/O error can leave it): the next page comes from the
            // database.
            Recorded::StepMoved => state.writes.forget(token),
        }
    }
    // An earlier step, or a concurrent submit won: harmless if it repeats
    // the stored answer.
    if repeats_stored_answer(state, s.p.id, &answer).await? {
        Ok(Redirect::to(&resume).into_response())
    } else {
        Err(WebError::AlreadyAnswered { resume })
    }
}

async fn repeats_stored_answer(
    state: &AppState,
    participant_id: i64,
    answer: &Answer,
) -> Result<bool, WebError> {
    let pool = &state.pool;
    Ok(match answer {
        // Nothing to change: seeing a page again is no new answer.
        Answer::Consent | Answer::Instructions | Answer::Training { .. } => true,
        Answer::Test {
            position,
            choice_position,
            confidence,
            ..
        } => store::test_answer_at(pool, participant_id, *position)
            .await?
            .is_some_and(|row| {
                row.choice_position == *choice_position as i64
                    && row.confidence == i64::from(*confidence)
            }),
        Answer::Control { choice, .. } => {
            store::control_choice_of(pool, participant_id)
                .await?
                .as_ref()
                == Some(choice)
        }
        Answer::Demographics { age, gender } => store::demographics_of(pool, participant_id)
            .await?
            .is_some_and(|(a, g)| a == i64::from(*age) && &g == gender),
    })
}

#[derive(Deserialize)]
pub struct NonceForm {
    #[serde(default)]
    nonce: String,
}

#[derive(Deserialize)]
pub struct ConsentForm {
    #[serde(default)]
    nonce: String,
    agree: Option<String>,
}

pub async fn record_consent(
    State(state): State<AppState>,
    Path(token): Path<String>,
    Form(form): Form<ConsentForm>,
) -> Result<Response, WebError> {
    submit(&state, &token, Step::Consent, &form.nonce, |_| {
        match form.agree.as_deref() {
            Some("yes") => Ok(Answer::Consent),
            _ => Err("to take part, tick the box that you agree".into()),
        }
    })
    .await
}

pub async fn record_instructions_read(
    State(state): State<AppState>,
    Path(token): Path<String>,
    Form(form): Form<NonceForm>,
) -> Result<Response, WebError> {
    submit(&state, &token, Step::Instructions, &form.nonce, |_| {
        Ok(Answer::Instructions)
    })
    .await
}

#[derive(Deserialize)]
pub struct TrainingForm {
    #[serde(default)]
    nonce: String,
    #[serde(default)]
    replays: Option<String>,
}

/// Replays counted by the page's script; absent without JavaScript.
fn parse_replays(raw: Option<&str>) -> Result<u32, String> {
    match raw.map(str::trim).filter(|s| !s.is_empty()) {
        None => Ok(0),
        Some(s) => s
            .parse::<u32>()
            .ok()
            .filter(|&n| n <= 10_000)
            .ok_or_else(|| format!("replays must be a whole number from 0 to 10000, not {s:?}")),
    }
}

pub async fn record_training_viewed(
    State(state): State<AppState>,
    Path((token, k)): Path<(String, usize)>,
    Form(form): Form<TrainingForm>,
) -> Result<Response, WebError> {
    submit(&state, &token, Step::Training(k), &form.nonce, |s| {
        Ok(Answer::Training {
            position: k,
            environment_id: s.plan().training_of(s.condition)[k],
            replays: parse_replays(form.replays.as_deref())?,
        })
    })
    .await
}

#[derive(Deserialize)]
pub struct TestForm {
    #[serde(default)]
    nonce: String,
    choice: Option<String>,
    confidence: Option<String>,
    /// Replays of the four options as shown, "a,b,c,d" (the page's script).
    #[serde(default)]
    replays: Option<String>,
    /// Whether each option was played to its end, "1,0,1,1" (the script).
    #[serde(default)]
    played: Option<String>,
}

/// Four comma-separated values of the page's script (absent or empty
/// without JavaScript), each parsed by `one`.
fn parse_four<T: Copy + Default>(
    raw: Option<&str>,
    what: &str,
    one: impl Fn(&str) -> Option<T>,
) -> Result<Option<[T; 4]>, String> {
    let Some(raw) = raw.map(str::trim).filter(|s| !s.is_empty()) else {
        return Ok(None);
    };
    let values: Vec<Option<T>> = raw.split(',').map(|v| one(v.trim())).collect();
    if values.len() != 4 || values.iter().any(Option::is_none) {
        return Err(format!("{what}, not {raw:?}"));
    }
    let mut four = [T::default(); 4];
    for (slot, v) in four.iter_mut().zip(values) {
        *slot = v.expect("checked");
    }
    Ok(Some(four))
}

fn parse_viewing(form: &TestForm) -> Result<store::OptionViewing, String> {
    Ok(store::OptionViewing {
        replays: parse_four(
            form.replays.as_deref(),
            "replays must be four whole numbers from 0 to 10000, one per option",
            |v| v.parse::<u32>().ok().filter(|&n| n <= 10_000),
        )?,
        played: parse_four(
            form.played.as_deref(),
            "played must be four flags 0 or 1, one per option",
            |v| match v {
                "0" => Some(false),
                "1" => Some(true),
                _ => None,
            },
        )?,
    })
}

pub async fn record_test_answer(
    State(state): State<AppState>,
    Path((token, k)): Path<(String, usize)>,
    Form(form): Form<TestForm>,
) -> Result<Response, WebError> {
    submit(&state, &token, Step::Test(k), &form.nonce, |s| {
        let choice = form
            .choice
            .as_deref()
            .ok_or("choose one of the four options")?;
        let choice_position = choice
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&c| c < 4)
            .ok_or_else(|| format!("the option {choice:?} was not offered: choose A, B, C or D"))?;
        let confidence = form
            .confidence
            .as_deref()
            .ok_or("say how confident you are, from 1 to 5")?;
        let confidence = confidence
            .trim()
            .parse::<u8>()
            .ok()
            .filter(|c| (1..=5).contains(c))
            .ok_or_else(|| format!("confidence must be 1, 2, 3, 4 or 5, not {confidence:?}"))?;
        let viewing = parse_viewing(&form)?;
        let (q, shown) = s.question_at(k).map_err(|e| e.to_string())?;
        let question = &s.plan().questions[q];
        let chosen = shown[choice_position];
        Ok(Answer::Test {
            position: k,
            question_index: q,
            environment_id: question.environment_id,
            option_order: shown,
            choice_position,
            chosen_hypothesis: chosen,
            correct: chosen == question.options[question.correct],
            confidence,
            viewing,
        })
    })
    .await
}

#[derive(Deserialize)]
pub struct ControlForm {
    #[serde(default)]
    nonce: String,
    choice: Option<String>,
}

pub async fn record_control_answer(
    State(state): State<AppState>,
    Path(token): Path<String>,
    Form(form): Form<ControlForm>,
) -> Result<Response, WebError> {
    submit(&state, &token, Step::Control, &form.nonce, |_| {
        let choice = form.choice.as_deref().ok_or("choose one of the answers")?;
        if !CONTROL_CHOICES.iter().any(|(key, _)| *key == choice) {
            return Err(format!("the answer {choice:?} was not offered"));
        }
        Ok(Answer::Control {
            choice: choice.to_string(),
            passed: choice == CONTROL_CORRECT,
        })
    })
    .await
}

#[derive(Deserialize)]
pub struct DemographicsForm {
    #[serde(default)]
    nonce: String,
    age: Option<String>,
    gender: Option<String>,
}

pub async fn record_demographics(
    State(state): State<AppState>,
    Path(token): Path<String>,
    Form(form): Form<DemographicsForm>,
) -> Result<Response, WebError> {
    submit(&state, &token, Step::Demographics, &form.nonce, |_| {
        let age = form.age.as_deref().ok_or("enter your age")?;
        let age = age
            .trim()
            .parse::<u8>()
            .ok()
            .filter(|a| (18..=120).contains(a))
            .ok_or_else(|| format!("age must be a whole number from 18 to 120, not {age:?}"))?;
        let gender = form.gender.as_deref().ok_or("choose a gender option")?;
        if !GENDERS.iter().any(|(key, _)| *key == gender) {
            return Err(format!("the gender option {gender:?} was not offered"));
        }
        Ok(Answer::Demographics {
            age,
            gender: gender.to_string(),
        })
    })
    .await
}
