//! One simulated participant: arrive by the entry link, then repeatedly
//! `GET /s/{token}` (the server shows the current step), read the form,
//! pause, and post the answer, until the done page. A connection error or
//! a 5xx is retried with backoff and resumed from `GET /s/{token}`; a 429
//! waits for its Retry-After.

use std::time::Duration;

use rand::Rng;
use reqwest::StatusCode;
use tokio::time::Instant;

use super::answers::{Answerer, StepKind, TestAnswer};
use super::html::{Page, read_page};
use super::pilot::{LearnerQuestion, SessionView};
use super::summary::{Ack, ParticipantOutcome};
use super::{AnswerModel, Failure, Reply, Shared};

/// Consecutive failures of one participant: exponential backoff with
/// jitter, from 100 ms up to 5 s, for at most the retry budget.
#[derive(Debug, Default)]
pub(crate) struct Backoff {
    since: Option<Instant>,
    attempt: u32,
}

impl Backoff {
    /// Waits before the next attempt; false once the budget is spent. A
    /// Retry-After from the server (a 503 while starting) is honoured, up
    /// to 30 s.
    pub async fn wait(&mut self, shared: &Shared, retry_after: Option<u64>) -> bool {
        let now = Instant::now();
        let since = *self.since.get_or_insert(now);
        let budget = shared.config.retry_budget;
        let spent = now - since;
        if spent >= budget {
            return false;
        }
        let backoff = 0.1 * 2f64.powi(self.attempt.min(6) as i32);
        let jitter: f64 = rand::rng().random_range(0.5..1.5);
        let mut delay = Duration::from_secs_f64(backoff.min(5.0) * jitter);
        if let Some(s) = retry_after {
            delay = delay.max(Duration::from_secs(s.min(30)));
        }
        tokio::time::sleep(delay.min(budget - spent)).await;
        self.attempt += 1;
        true
    }

    pub fn reset(&mut self) {
        *self = Backoff::default();
    }
}

/// A 429 (arrivals limited per address: all simulated participants share
/// one): wait as told, outside the retry budget (the server is up).
async fn wait_limited(reply: &Reply) {
    let secs = reply.retry_after.unwrap_or(1).clamp(1, 60);
    let jitter: f64 = rand::rng().random_range(0.0..1.0);
    tokio::time::sleep(Duration::from_secs_f64(secs as f64 + jitter)).await;
}

/// The entry link of participant `i`: ids unique per run and participant.
fn entry_url(shared: &Shared, out: &ParticipantOutcome) -> reqwest::Url {
    let run = &shared.config.run_id;
    let i = out.participant;
    let mut url = shared.config.url.clone();
    url.set_fragment(None);
    {
        let mut q = url.query_pairs_mut();
        q.clear();
        match out.entry {
            "mturk" => {
                q.append_pair("assignmentId", &format!("SIMA-{run}-{i}"));
                q.append_pair("hitId", &format!("SIMH-{run}"));
                q.append_pair("workerId", &format!("SIMW-{run}-{i}"));
                q.append_pair("turkSubmitTo", "https://workersandbox.mturk.com");
            }
            "prolific" => {
                q.append_pair("PROLIFIC_PID", &format!("SIMP-{run}-{i}"));
                q.append_pair("STUDY_ID", &format!("SIMS-{run}"));
                q.append_pair("SESSION_ID", &format!("SIMX-{run}-{i}"));
            }
            _ => {
                q.append_pair("direct", "1");
            }
        }
    }
    url
}

fn message_of(reply: &Reply) -> String {
    match read_page(&reply.body) {
        Page::Refusal { message, .. } => format!("{}: {message}", reply.status.as_u16()),
        _ => format!("{}", reply.status),
    }
}

const GAVE_UP: &str = "gave up: the server was unreachable or failing for the whole retry budget";

/// GETs `url`, retrying failures of the connection with `backoff`; `None`,
/// with `out.stopped` set, once it gives up.
async fn get_retrying(
    shared: &Shared,
    url: &reqwest::Url,
    backoff: &mut Backoff,
    out: &mut ParticipantOutcome,
) -> Option<Reply> {
    loop {
        match shared.send(shared.client.get(url.clone())).await {
            Ok(r) => return Some(r),
            Err(Failure(_)) => {
                if !backoff.wait(shared, None).await {
                    out.stopped = Some(GAVE_UP.into());
                    return None;
                }
            }
        }
    }
}

/// Takes part; `out` records how far it got (also when the caller drops
/// this future at the deadline). An error ends the whole run (a broken
/// record file).
pub(crate) async fn take_part(shared: &Shared, out: &mut ParticipantOutcome) -> anyhow::Result<()> {
    let answerer = Answerer::new(shared.config.seed, out.participant as u64);
    out.final_step = "not entered".into();
    let entry = entry_url(shared, out);
    let mut backoff = Backoff::default();
    let resume = loop {
        let Some(reply) = get_retrying(shared, &entry, &mut backoff, out).await else {
            return Ok(());
        };
        if reply.status.is_redirection() {
            match reply.location.clone() {
                Some(l) => break l,
                None => {
                    shared.error("redirect without location");
                    out.stopped = Some("the entry link redirected nowhere".into());
                    return Ok(());
                }
            }
        }
        if reply.status == StatusCode::TOO_MANY_REQUESTS {
            wait_limited(&reply).await;
            continue;
        }
        let polite = matches!(read_page(&reply.body), Page::Refusal { polite: true, .. });
        if reply.status.is_client_error() || polite {
            out.final_step = "refused".into();
            out.refusal = Some(match read_page(&reply.body) {
                Page::Refusal { message, .. } => message,
                _ => reply.status.to_string(),
            });
            return Ok(());
        }
        if reply.status.is_server_error() {
            if !backoff.wait(shared, reply.retry_after).await {
                out.stopped = Some(GAVE_UP.into());
                return Ok(());
            }
            continue;
        }
        shared.error("entry without a session");
        out.stopped = Some(format!(
            "the entry link answered {} without a session",
            reply.status
        ));
        return Ok(());
    };
    let Ok(page_url) = shared.url(&resume) else {
        shared.error("bad link");
        out.stopped = Some(format!("the entry link redirected to {resume:?}"));
        return Ok(());
    };
    let token = match page_url.path().strip_prefix("/s/") {
        Some(t) if !t.is_empty() && !t.contains('/') => t.to_string(),
        _ => {
            shared.error("bad link");
            out.stopped = Some(format!(
                "the entry link redirected to {resume:?}, not a session"
            ));
            return Ok(());
        }
    };
    out.token = Some(token.clone());
    out.final_step = "consent".into();
    backoff.reset();
    let mut session: Option<SessionView> = None;
    let mut paused_for: Option<StepKind> = None;
    let mut refused_in_a_row = 0;
    loop {
        let Some(reply) = get_retrying(shared, &page_url, &mut backoff, out).await else {
            return Ok(());
        };
        if reply.status == StatusCode::TOO_MANY_REQUESTS {
            wait_limited(&reply).await;
            continue;
        }
        if reply.status.is_server_error() {
            if !backoff.wait(shared, reply.retry_after).await {
                out.stopped = Some(GAVE_UP.into());
                return Ok(());
            }
            continue;
        }
        if reply.status != StatusCode::OK {
            out.stopped = Some(format!("GET /s/… answered {}", message_of(&reply)));
            return Ok(());
        }
        backoff.reset();
        let form = match read_page(&reply.body) {
            Page::Done { code } => {
                out.final_step = "done".into();
                out.completion_code = Some(code);
                return Ok(());
            }
            Page::Step(form) => form,
            _ => {
                shared.error("unexpected page");
                out.stopped = Some("the session page has no form and no completion code".into());
                return Ok(());
            }
        };
        let Some(step) = StepKind::from_action(&form.action, &token) else {
            shared.error("unexpected page");
            out.stopped = Some(format!("the page's form posts to {:?}", form.action));
            return Ok(());
        };
        out.final_step = step.name().into();
        out.final_index = step.index();
        if let Some(pace) = shared.config.pace
            && paused_for != Some(step)
        {
            tokio::time::sleep(answerer.pause(step, pace)).await;
            paused_for = Some(step);
        }
        let learner = match (step, shared.config.model, &shared.pilot) {
            (StepKind::Test(k), AnswerModel::Learner(kind), Some(pilot)) => {
                if session.is_none() {
                    match shared
                        .admin_json::<SessionView>(&format!("/admin/api/sessions/{token}"))
                        .await
                    {
                        Ok(s) => session = Some(s),
                        Err(e) => {
                            shared.error("session view");
                            out.stopped = Some(format!("{e:#}"));
                            return Ok(());
                        }
                    }
                }
                let s = session.as_ref().expect("just read");
                match pilot
                    .questions(&s.condition, kind.name())
                    .and_then(|qs| LearnerQuestion::for_position(s, qs, k))
                {
                    Ok(q) => Some(q),
                    Err(e) => {
                        shared.error("pilot mismatch");
                        out.stopped = Some(e);
                        return Ok(());
                    }
                }
            }
            _ => None,
        };
        let test = match &learner {
            Some(q) => TestAnswer::Learner(q),
            None => TestAnswer::Random,
        };
        let fields = match answerer.fields(step, &form, test) {
            Ok(f) => f,
            Err(e) => {
                shared.error("unfillable form");
                out.stopped = Some(e);
                return Ok(());
            }
        };
        let Ok(action) = shared.url(&form.action) else {
            shared.error("bad link");
            out.stopped = Some(format!("the form posts to {:?}", form.action));
            return Ok(());
        };
        match shared.send(shared.client.post(action).form(&fields)).await {
            Ok(r) if r.status.is_redirection() => {
                refused_in_a_row = 0;
                out.answers_acknowledged += 1;
                if let Some(q) = &learner {
                    let chosen = fields
                        .iter()
                        .find(|(k, _)| k == "choice")
                        .and_then(|(_, v)| v.parse::<usize>().ok())
                        .unwrap_or(usize::MAX);
                    if chosen < 4 {
                        shared.learner_answer(q, chosen);
                    }
                }
                shared.acknowledged(Ack {
                    token: token.clone(),
                    step: step.name().into(),
                    index: step.index(),
                    fields: fields.into_iter().filter(|(k, _)| k != "nonce").collect(),
                })?;
            }
            Ok(r) if r.status == StatusCode::TOO_MANY_REQUESTS => wait_limited(&r).await,
            Ok(r) if r.status.is_server_error() => {
                // An error answer: nothing was stored. The GET shows where
                // the participant is.
                if !backoff.wait(shared, r.retry_after).await {
                    out.stopped = Some(GAVE_UP.into());
                    return Ok(());
                }
            }
            Ok(r) => {
                refused_in_a_row += 1;
                if refused_in_a_row >= 3 {
                    out.stopped = Some(format!(
                        "the server refused the {} answer three times: {}",
                        step.name(),
                        message_of(&r)
                    ));
                    return Ok(());
                }
            }
            Err(Failure(kind)) => {
                // Sent but unanswered, the answer may or may not be stored
                // (the GET tells); a refused connection sent nothing.
                if kind != "connect" {
                    shared.unconfirmed();
                }
                if !backoff.wait(shared, None).await {
                    out.stopped = Some(GAVE_UP.into());
                    return Ok(());
                }
            }
        }
    }
}
