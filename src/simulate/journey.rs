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
use super::html::{Form, Page, read_page};
use super::pilot::LearnerQuestion;
use super::summary::{Ack, ParticipantOutcome};
use super::{AnswerModel, Failure, Reply, Shared};
use crate::web::admin::api::SessionView;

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
    let mut journey = Journey {
        answerer: Answerer::new(shared.config.seed, out.participant as u64),
        shared,
        out,
        backoff: Backoff::default(),
        session: None,
        paused_for: None,
        refused_in_a_row: 0,
    };
    match journey.run().await {
        Err(Stop::Run(e)) => Err(e),
        Ok(()) | Err(Stop::Recorded) => Ok(()),
    }
}

/// Why a journey stops.
enum Stop {
    /// `out` records how it ended: done, refused, or stopped and why.
    Recorded,
    /// The whole run must end (a broken record file).
    Run(anyhow::Error),
}

impl From<anyhow::Error> for Stop {
    fn from(e: anyhow::Error) -> Stop {
        Stop::Run(e)
    }
}

/// A participant's journey in progress: the stages of [`take_part`] and
/// what they share between steps.
struct Journey<'a> {
    shared: &'a Shared,
    out: &'a mut ParticipantOutcome,
    answerer: Answerer,
    backoff: Backoff,
    /// The server's view of the session, read at the first test question
    /// when answering as a learner.
    session: Option<SessionView>,
    /// The step last paused on (a step shown again is not read again).
    paused_for: Option<StepKind>,
    refused_in_a_row: u32,
}

impl Journey<'_> {
    /// Enters, then answers step after step until the journey stops.
    async fn run(&mut self) -> Result<(), Stop> {
        self.out.final_step = "not entered".into();
        let resume = self.enter().await?;
        let (page_url, token) = self.session_link(&resume)?;
        self.out.token = Some(token.clone());
        self.out.final_step = "consent".into();
        self.backoff.reset();
        loop {
            self.take_step(&page_url, &token).await?;
        }
    }

    /// Records that the journey stopped, and why.
    fn stopped(&mut self, why: String) -> Stop {
        self.out.stopped = Some(why);
        Stop::Recorded
    }

    /// Waits out a failure with the backoff (and the server's Retry-After);
    /// stops once the retry budget is spent.
    async fn wait_or_give_up(&mut self, retry_after: Option<u64>) -> Result<(), Stop> {
        if self.backoff.wait(self.shared, retry_after).await {
            Ok(())
        } else {
            Err(self.stopped(GAVE_UP.into()))
        }
    }

    /// GETs `url`, retrying failures of the connection.
    async fn get(&mut self, url: &reqwest::Url) -> Result<Reply, Stop> {
        get_retrying(self.shared, url, &mut self.backoff, self.out)
            .await
            .ok_or(Stop::Recorded)
    }

    /// Follows the entry link until it redirects to the session; returns
    /// where to (a refusal, or a failure past the retry budget, stops).
    async fn enter(&mut self) -> Result<String, Stop> {
        let entry = entry_url(self.shared, self.out);
        loop {
            let reply = self.get(&entry).await?;
            if reply.status.is_redirection() {
                match reply.location.clone() {
                    Some(l) => return Ok(l),
                    None => {
                        self.shared.error("redirect without location");
                        return Err(self.stopped("the entry link redirected nowhere".into()));
                    }
                }
            }
            if reply.status == StatusCode::TOO_MANY_REQUESTS {
                wait_limited(&reply).await;
                continue;
            }
            let polite = matches!(read_page(&reply.body), Page::Refusal { polite: true, .. });
            if reply.status.is_client_error() || polite {
                self.out.final_step = "refused".into();
                self.out.refusal = Some(match read_page(&reply.body) {
                    Page::Refusal { message, .. } => message,
                    _ => reply.status.to_string(),
                });
                return Err(Stop::Recorded);
            }
            if reply.status.is_server_error() {
                self.wait_or_give_up(reply.retry_after).await?;
                continue;
            }
            self.shared.error("entry without a session");
            return Err(self.stopped(format!(
                "the entry link answered {} without a session",
                reply.status
            )));
        }
    }

    /// The session page the entry link redirected to, and its token.
    fn session_link(&mut self, resume: &str) -> Result<(reqwest::Url, String), Stop> {
        let Ok(page_url) = self.shared.url(resume) else {
            self.shared.error("bad link");
            return Err(self.stopped(format!("the entry link redirected to {resume:?}")));
        };
        match page_url.path().strip_prefix("/s/") {
            Some(t) if !t.is_empty() && !t.contains('/') => {
                let token = t.to_string();
                Ok((page_url, token))
            }
            _ => {
                self.shared.error("bad link");
                Err(self.stopped(format!(
                    "the entry link redirected to {resume:?}, not a session"
                )))
            }
        }
    }

    /// One step: the current page's form, filled after a pause and posted.
    async fn take_step(&mut self, page_url: &reqwest::Url, token: &str) -> Result<(), Stop> {
        let form = self.current_form(page_url).await?;
        let Some(step) = StepKind::from_action(&form.action, token) else {
            self.shared.error("unexpected page");
            return Err(self.stopped(format!("the page's form posts to {:?}", form.action)));
        };
        self.out.final_step = step.name().into();
        self.out.final_index = step.index();
        if let Some(pace) = self.shared.config.pace
            && self.paused_for != Some(step)
        {
            tokio::time::sleep(self.answerer.pause(step, pace)).await;
            self.paused_for = Some(step);
        }
        let learner = self.learner_question(step, token).await?;
        let test = match &learner {
            Some(q) => TestAnswer::Learner(q),
            None => TestAnswer::Random,
        };
        let fields = match self.answerer.fields(step, &form, test) {
            Ok(f) => f,
            Err(e) => {
                self.shared.error("unfillable form");
                return Err(self.stopped(e));
            }
        };
        let Ok(action) = self.shared.url(&form.action) else {
            self.shared.error("bad link");
            return Err(self.stopped(format!("the form posts to {:?}", form.action)));
        };
        self.post(step, action, fields, learner.as_ref(), token)
            .await
    }

    /// GETs the session page until it shows a step's form (a 429 or a 5xx
    /// is waited out); the done page ends the journey.
    async fn current_form(&mut self, page_url: &reqwest::Url) -> Result<Form, Stop> {
        loop {
            let reply = self.get(page_url).await?;
            if reply.status == StatusCode::TOO_MANY_REQUESTS {
                wait_limited(&reply).await;
                continue;
            }
            if reply.status.is_server_error() {
                self.wait_or_give_up(reply.retry_after).await?;
                continue;
            }
            if reply.status != StatusCode::OK {
                return Err(self.stopped(format!("GET /s/… answered {}", message_of(&reply))));
            }
            self.backoff.reset();
            return match read_page(&reply.body) {
                Page::Done { code } => {
                    self.out.final_step = "done".into();
                    self.out.completion_code = Some(code);
                    Err(Stop::Recorded)
                }
                Page::Step(form) => Ok(form),
                _ => {
                    self.shared.error("unexpected page");
                    Err(self.stopped("the session page has no form and no completion code".into()))
                }
            };
        }
    }

    /// The learner's question at a test step when answering as the pilot's
    /// learner (the session's view read once); None otherwise.
    async fn learner_question(
        &mut self,
        step: StepKind,
        token: &str,
    ) -> Result<Option<LearnerQuestion>, Stop> {
        let shared = self.shared;
        let (StepKind::Test(k), AnswerModel::Learner(kind), Some(pilot)) =
            (step, shared.config.model, &shared.pilot)
        else {
            return Ok(None);
        };
        if self.session.is_none() {
            match shared
                .admin_json::<SessionView>(&format!("/admin/api/sessions/{token}"))
                .await
            {
                Ok(s) => self.session = Some(s),
                Err(e) => {
                    shared.error("session view");
                    return Err(self.stopped(format!("{e:#}")));
                }
            }
        }
        let s = self.session.as_ref().expect("just read");
        match super::pilot::questions(pilot, s.condition, kind)
            .and_then(|qs| LearnerQuestion::for_position(s, qs, k))
        {
            Ok(q) => Ok(Some(q)),
            Err(e) => {
                shared.error("pilot mismatch");
                Err(self.stopped(e))
            }
        }
    }

    /// Posts the answer: acknowledged (a redirect), waited out (429, 5xx,
    /// no answer: the next GET shows where the participant is) or refused
    /// (three times in a row stops).
    async fn post(
        &mut self,
        step: StepKind,
        action: reqwest::Url,
        fields: Vec<(String, String)>,
        learner: Option<&LearnerQuestion>,
        token: &str,
    ) -> Result<(), Stop> {
        let shared = self.shared;
        match shared.send(shared.client.post(action).form(&fields)).await {
            Ok(r) if r.status.is_redirection() => {
                self.refused_in_a_row = 0;
                self.out.answers_acknowledged += 1;
                if let Some(q) = learner {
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
                    token: token.to_string(),
                    step: step.name().into(),
                    index: step.index(),
                    fields: fields.into_iter().filter(|(k, _)| k != "nonce").collect(),
                })?;
            }
            Ok(r) if r.status == StatusCode::TOO_MANY_REQUESTS => wait_limited(&r).await,
            Ok(r) if r.status.is_server_error() => {
                // An error answer: nothing was stored. The GET shows where
                // the participant is.
                self.wait_or_give_up(r.retry_after).await?;
            }
            Ok(r) => {
                self.refused_in_a_row += 1;
                if self.refused_in_a_row >= 3 {
                    return Err(self.stopped(format!(
                        "the server refused the {} answer three times: {}",
                        step.name(),
                        message_of(&r)
                    )));
                }
            }
            Err(Failure(kind)) => {
                // Sent but unanswered, the answer may or may not be stored
                // (the GET tells); a refused connection sent nothing.
                if kind != "connect" {
                    shared.unconfirmed();
                }
                self.wait_or_give_up(None).await?;
            }
        }
        Ok(())
    }
}
