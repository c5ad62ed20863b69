//! Simulated participants over real HTTP (`exemplar simulate`): each enters
//! through an MTurk-, Prolific- or direct-style link, follows the server's
//! redirects, reads each page's one form and submits it, as a browser
//! does, until the done page gives its completion code. Answers are
//! uniformly random, or drawn from a user model's predicted choices (the
//! server's pilot, `GET /admin/api/pilot`) for what this participant is
//! actually shown (`GET /admin/api/sessions/{token}`).
//!
//! Robust to a crashing server: on a connection error or a 5xx a
//! participant backs off and resumes with `GET /s/{token}` (the server
//! knows the step); only an answer whose POST the server answered with a
//! redirect counts as acknowledged. [`run`] returns every acknowledged
//! answer, so a test can check each is stored.

mod answers;
mod html;
mod journey;
mod pilot;
mod summary;

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::PathBuf;
use std::str::FromStr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use indicatif::ProgressBar;
use reqwest::{StatusCode, Url};
use tokio::time::Instant;

pub use answers::{Answerer, StepKind};
pub use html::{Form, Input, Page, read_page};
pub use pilot::{LearnerQuestion, Pilot};
pub use summary::{Ack, Latency, LearnerCheck, ParticipantOutcome, Summary};

use crate::teaching::models::ModelKind;

/// How the simulated participants answer the test questions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnswerModel {
    /// A uniformly random choice and confidence.
    Random,
    /// As a learner of this user model would (needs the admin token).
    Learner(ModelKind),
}

impl AnswerModel {
    pub fn name(self) -> &'static str {
        match self {
            AnswerModel::Random => "random",
            AnswerModel::Learner(k) => k.name(),
        }
    }
}

impl FromStr for AnswerModel {
    type Err = String;
    fn from_str(s: &str) -> Result<AnswerModel, String> {
        if s == "random" {
            return Ok(AnswerModel::Random);
        }
        ModelKind::from_str(s)
            .map(AnswerModel::Learner)
            .map_err(|_| {
                let names: Vec<&str> = ModelKind::ALL.iter().map(|k| k.name()).collect();
                format!("unknown model {s:?}: one of random, {}", names.join(", "))
            })
    }
}

/// Which link the participants arrive by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntryMix {
    /// `?assignmentId=…&hitId=…&workerId=…&turkSubmitTo=<the sandbox>`
    /// (counted as sandbox).
    Mturk,
    /// `?PROLIFIC_PID=…&STUDY_ID=…&SESSION_ID=…` (counted as live: the
    /// server has no Prolific sandbox).
    Prolific,
    /// `?direct=1` (debug mode).
    Direct,
    /// MTurk, Prolific and direct in turn.
    Mixed,
}

impl EntryMix {
    fn of(self, participant: usize) -> &'static str {
        match self {
            EntryMix::Mturk => "mturk",
            EntryMix::Prolific => "prolific",
            EntryMix::Direct => "direct",
            EntryMix::Mixed => ["mturk", "prolific", "direct"][participant % 3],
        }
    }
}

impl FromStr for EntryMix {
    type Err = String;
    fn from_str(s: &str) -> Result<EntryMix, String> {
        match s {
            "mturk" => Ok(EntryMix::Mturk),
            "prolific" => Ok(EntryMix::Prolific),
            "direct" => Ok(EntryMix::Direct),
            "mixed" => Ok(EntryMix::Mixed),
            _ => Err(format!(
                "unknown entry {s:?}: one of mturk, prolific, direct, mixed"
            )),
        }
    }
}

/// A run's settings.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The server's base URL (plain HTTP).
    pub url: Url,
    pub participants: usize,
    /// Participants taking part at the same time.
    pub concurrency: usize,
    pub model: AnswerModel,
    pub seed: u64,
    pub entry: EntryMix,
    /// Scale of the human-like pauses; None: no pauses.
    pub pace: Option<f64>,
    /// Everything stops after this long.
    pub max_duration: Duration,
    /// How long a participant keeps retrying while the server is
    /// unreachable or answers 5xx, before giving up.
    pub retry_budget: Duration,
    /// Per request.
    pub request_timeout: Duration,
    /// Bearer token of the admin API (needed by a model other than random).
    pub admin_token: Option<String>,
    /// JSON lines of every acknowledged answer, written as they arrive.
    pub record: Option<PathBuf>,
    /// Part of every simulated worker/assignment/session id, so that runs
    /// against the same database do not meet as repeat workers.
    pub run_id: String,
    /// Allow a server that is not on this machine's loopback.
    pub allow_remote: bool,
}

impl SimConfig {
    pub fn new(url: Url) -> SimConfig {
        let millis = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0);
        SimConfig {
            url,
            participants: 1,
            concurrency: 1,
            model: AnswerModel::Random,
            seed: 1,
            entry: EntryMix::Mixed,
            pace: Some(1.0),
            max_duration: Duration::from_secs(600),
            retry_budget: Duration::from_secs(60),
            request_timeout: Duration::from_secs(30),
            admin_token: None,
            record: None,
            run_id: format!("{:x}", millis & 0xff_ffff_ffff),
            allow_remote: false,
        }
    }

    /// Checks the settings; the message names the bad value.
    pub fn check(&self) -> Result<(), String> {
        check_base_url(&self.url, self.allow_remote)?;
        if self.participants == 0 {
            return Err("--participants must be at least 1, not 0".into());
        }
        if self.concurrency == 0 {
            return Err("--concurrency must be at least 1, not 0".into());
        }
        if let Some(p) = self.pace
            && !(p.is_finite() && p > 0.0)
        {
            return Err(format!("--pace must be a positive number, not {p}"));
        }
        if let AnswerModel::Learner(k) = self.model
            && self.admin_token.as_deref().is_none_or(str::is_empty)
        {
            return Err(format!(
                "--model {} answers from the server's pilot (GET /admin/api/pilot), which needs the admin token: pass --admin-token TOKEN or set EXEMPLAR_ADMIN_TOKEN (or use --model random)",
                k.name()
            ));
        }
        let id_ok = !self.run_id.is_empty()
            && self.run_id.len() <= 40
            && self
                .run_id
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if !id_ok {
            return Err(format!(
                "run id {:?} must be 1-40 letters, digits, '-' or '_'",
                self.run_id
            ));
        }
        Ok(())
    }
}

/// Parses `--url`: plain HTTP, and on loopback (127.0.0.0/8, ::1,
/// localhost) unless `allow_remote`.
pub fn parse_base_url(raw: &str, allow_remote: bool) -> Result<Url, String> {
    let url = Url::parse(raw).map_err(|e| {
        format!("--url {raw:?} is not a URL ({e}); give the server's address, e.g. http://127.0.0.1:3000")
    })?;
    check_base_url(&url, allow_remote)?;
    Ok(url)
}

fn check_base_url(url: &Url, allow_remote: bool) -> Result<(), String> {
    if url.scheme() != "http" {
        return Err(format!(
            "--url {url} uses {:?}: the simulator speaks plain HTTP only (no TLS); give the server's own http:// address",
            url.scheme()
        ));
    }
    let host = url
        .host_str()
        .ok_or_else(|| format!("--url {url} has no host"))?;
    // An IPv6 host comes in brackets.
    let bare = host.trim_start_matches('[').trim_end_matches(']');
    let loopback = bare.eq_ignore_ascii_case("localhost")
        || bare
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback());
    if !loopback && !allow_remote {
        return Err(format!(
            "--url {url} is not on this machine's loopback (127.0.0.0/8, ::1, localhost); simulated participants go to another server only with --allow-remote"
        ));
    }
    Ok(())
}

/// An HTTP answer, read whole.
#[derive(Debug)]
pub(crate) struct Reply {
    pub status: StatusCode,
    pub location: Option<String>,
    pub retry_after: Option<u64>,
    pub body: String,
}

/// A request that got no (complete) answer: the kind, for the errors
/// table.
#[derive(Debug)]
pub(crate) struct Failure(pub &'static str);

#[derive(Default)]
struct Tally {
    latencies_ms: Vec<f64>,
    errors: BTreeMap<String, u64>,
    rate_limit_waits: u64,
    acks: Vec<Ack>,
    unconfirmed: usize,
    learner: LearnerCheck,
}

/// What every participant of a run shares.
pub(crate) struct Shared {
    pub config: SimConfig,
    pub client: reqwest::Client,
    pub pilot: Option<Pilot>,
    pub deadline: Instant,
    tally: Mutex<Tally>,
    record: Option<Mutex<std::fs::File>>,
    progress: Option<ProgressBar>,
}

impl Shared {
    pub fn url(&self, path: &str) -> Result<Url, Failure> {
        self.config.url.join(path).map_err(|_| Failure("bad link"))
    }

    /// Sends a request and reads the whole answer, timing it.
    pub async fn send(&self, request: reqwest::RequestBuilder) -> Result<Reply, Failure> {
        let start = std::time::Instant::now();
        let kind = |e: &reqwest::Error| {
            if e.is_timeout() {
                "timeout"
            } else if e.is_connect() {
                "connect"
            } else {
                "connection lost"
            }
        };
        let response = match request.send().await {
            Ok(r) => r,
            Err(e) => {
                let k = kind(&e);
                self.error(k);
                return Err(Failure(k));
            }
        };
        let status = response.status();
        let header = |name| {
            response
                .headers()
                .get(name)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string)
        };
        let location = header(reqwest::header::LOCATION);
        let retry_after = header(reqwest::header::RETRY_AFTER).and_then(|v| v.parse().ok());
        let body = match response.text().await {
            Ok(b) => b,
            Err(e) => {
                let k = kind(&e);
                self.error(k);
                return Err(Failure(k));
            }
        };
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let mut t = self.tally.lock().expect("tally lock");
        t.latencies_ms.push(ms);
        // A 429 is the server's arrival limit doing its job (every
        // simulated participant shares one address): waited for, not an
        // error.
        if status == StatusCode::TOO_MANY_REQUESTS {
            t.rate_limit_waits += 1;
        } else if !(status.is_success() || status.is_redirection()) {
            *t.errors
                .entry(format!("http {}", status.as_u16()))
                .or_default() += 1;
        }
        Ok(Reply {
            status,
            location,
            retry_after,
            body,
        })
    }

    pub fn error(&self, kind: &str) {
        *self
            .tally
            .lock()
            .expect("tally lock")
            .errors
            .entry(kind.to_string())
            .or_default() += 1;
    }

    pub fn unconfirmed(&self) {
        self.tally.lock().expect("tally lock").unconfirmed += 1;
    }

    /// A test answer of a model-based run, against the pilot's prediction.
    pub fn learner_answer(&self, q: &LearnerQuestion, chosen: usize) {
        let mut t = self.tally.lock().expect("tally lock");
        t.learner.test_answers += 1;
        t.learner.correct += usize::from(chosen == q.correct);
        t.learner.expected_correct += q.choice[q.correct];
        t.learner.impossible += usize::from(q.choice[chosen] == 0.0);
    }

    pub fn acknowledged(&self, ack: Ack) -> anyhow::Result<()> {
        if let Some(file) = &self.record {
            let mut line = serde_json::to_string(&ack)?;
            line.push('\n');
            let mut f = file.lock().expect("record lock");
            f.write_all(line.as_bytes())
                .context("writing the --record file")?;
        }
        self.tally.lock().expect("tally lock").acks.push(ack);
        if let Some(p) = &self.progress {
            p.set_message(format!(
                "{} answers",
                self.tally.lock().expect("tally lock").acks.len()
            ));
        }
        Ok(())
    }

    /// An admin API JSON document (bearer token), retried like a page.
    pub async fn admin_json<T: serde::de::DeserializeOwned>(
        &self,
        path: &str,
    ) -> anyhow::Result<T> {
        let token = self
            .config
            .admin_token
            .as_deref()
            .context("the admin API needs the admin token")?;
        let url = self
            .url(path)
            .map_err(|_| anyhow::anyhow!("bad admin path {path}"))?;
        let mut backoff = journey::Backoff::default();
        loop {
            let request = self
                .client
                .get(url.clone())
                .bearer_auth(token)
                .header(reqwest::header::ACCEPT, "application/json");
            match self.send(request).await {
                Ok(r) if r.status.is_success() => {
                    return serde_json::from_str(&r.body)
                        .with_context(|| format!("{url} answered JSON of an unexpected shape"));
                }
                Ok(r) if r.status == StatusCode::UNAUTHORIZED => {
                    anyhow::bail!("{url}: the server refused the admin token (401)")
                }
                Ok(r) if r.status == StatusCode::NOT_FOUND => anyhow::bail!(
                    "{url} answered 404: {}",
                    r.body.chars().take(300).collect::<String>()
                ),
                Ok(r)
                    if r.status.is_client_error() && r.status != StatusCode::TOO_MANY_REQUESTS =>
                {
                    anyhow::bail!(
                        "{url} answered {}: {}",
                        r.status,
                        r.body.chars().take(300).collect::<String>()
                    )
                }
                Ok(r) => {
                    if !backoff.wait(self, r.retry_after).await {
                        anyhow::bail!("{url} kept answering {} for the retry budget", r.status);
                    }
                }
                Err(Failure(kind)) => {
                    if !backoff.wait(self, None).await {
                        anyhow::bail!("{url}: {kind} for the retry budget");
                    }
                }
            }
        }
    }
}

/// Runs the simulation; `progress` counts finished participants.
pub async fn run(config: SimConfig, progress: Option<ProgressBar>) -> anyhow::Result<Summary> {
    config.check().map_err(anyhow::Error::msg)?;
    let start = Instant::now();
    let mut shared = Shared::new(config, start, progress.clone())?;
    if let AnswerModel::Learner(kind) = shared.config.model {
        shared.pilot = Some(shared.read_pilot(kind).await?);
    }
    let shared = Arc::new(shared);
    let n = shared.config.participants;
    if let Some(p) = &progress {
        p.set_length(n as u64);
    }
    let mut outcomes = take_part_all(&shared, n).await?;
    let mut started: Vec<bool> = vec![false; n];
    for o in &outcomes {
        started[o.participant] = true;
    }
    for (i, s) in started.iter().enumerate() {
        if !s {
            outcomes.push(ParticipantOutcome::new(i, shared.config.entry.of(i)));
        }
    }
    outcomes.sort_by_key(|o| o.participant);
    if let Some(p) = &progress {
        p.finish_and_clear();
    }
    let shared = Arc::into_inner(shared).context("participants still running")?;
    Ok(summarise(shared, outcomes, start))
}

impl Shared {
    /// What the run's participants share: the record file (created
    /// empty), an HTTP client that follows no redirect, the deadline.
    fn new(
        config: SimConfig,
        start: Instant,
        progress: Option<ProgressBar>,
    ) -> anyhow::Result<Shared> {
        let record = match &config.record {
            Some(path) => Some(Mutex::new(std::fs::File::create(path).with_context(
                || format!("creating the --record file {}", path.display()),
            )?)),
            None => None,
        };
        let client = reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .timeout(config.request_timeout)
            .user_agent(concat!("exemplar-simulate/", env!("CARGO_PKG_VERSION")))
            .build()
            .context("building the HTTP client")?;
        Ok(Shared {
            deadline: start + config.max_duration,
            config,
            client,
            pilot: None,
            tally: Mutex::new(Tally::default()),
            record,
            progress,
        })
    }

    /// The server's pilot, which must hold the user model `kind` the
    /// participants answer as.
    async fn read_pilot(&self, kind: ModelKind) -> anyhow::Result<Pilot> {
        let pilot: Pilot = self
            .admin_json("/admin/api/pilot")
            .await
            .context("reading the server's pilot (GET /admin/api/pilot)")?;
        if !pilot::models(&pilot).contains(&kind) {
            let names: Vec<&str> = pilot::models(&pilot)
                .into_iter()
                .map(ModelKind::name)
                .collect();
            anyhow::bail!(
                "the server's pilot has no user model {:?} (it has {names:?})",
                kind.name(),
            );
        }
        Ok(pilot)
    }
}

/// Participants `0..n` taken in turn by `--concurrency` workers; the
/// outcomes of those started (an error of one ends the run).
async fn take_part_all(shared: &Arc<Shared>, n: usize) -> anyhow::Result<Vec<ParticipantOutcome>> {
    let next = Arc::new(AtomicUsize::new(0));
    let mut workers = tokio::task::JoinSet::new();
    for _ in 0..shared.config.concurrency.min(n) {
        workers.spawn(worker(shared.clone(), next.clone(), n));
    }
    let mut outcomes: Vec<ParticipantOutcome> = Vec::with_capacity(n);
    let mut failure = None;
    while let Some(r) = workers.join_next().await {
        match r.context("a simulated participant panicked")? {
            Ok(done) => outcomes.extend(done),
            Err(e) => failure = Some(e),
        }
    }
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(outcomes)
}

/// One worker: takes the next participant not yet started until there is
/// none or the deadline has passed, which stops the one under way.
async fn worker(
    shared: Arc<Shared>,
    next: Arc<AtomicUsize>,
    n: usize,
) -> anyhow::Result<Vec<ParticipantOutcome>> {
    let mut done = Vec::new();
    loop {
        let i = next.fetch_add(1, Ordering::Relaxed);
        if i >= n || Instant::now() >= shared.deadline {
            break;
        }
        let mut outcome = ParticipantOutcome::new(i, shared.config.entry.of(i));
        let result = tokio::select! {
            r = journey::take_part(&shared, &mut outcome) => r,
            _ = tokio::time::sleep_until(shared.deadline) => {
                outcome.stopped = Some("--max-seconds reached".into());
                Ok(())
            }
        };
        if let Some(p) = &shared.progress {
            p.inc(1);
        }
        done.push(outcome);
        result?;
    }
    anyhow::Ok(done)
}

/// The run's summary from every participant's outcome and the tally.
fn summarise(shared: Shared, outcomes: Vec<ParticipantOutcome>, start: Instant) -> Summary {
    let n = shared.config.participants;
    let tally = shared.tally.into_inner().expect("tally lock");
    let completed = outcomes.iter().filter(|o| o.completed()).count();
    let refused = outcomes.iter().filter(|o| o.refused()).count();
    let mut refusals = BTreeMap::new();
    for message in outcomes.iter().filter_map(|o| o.refusal.clone()) {
        *refusals.entry(message).or_default() += 1;
    }
    let config = &shared.config;
    Summary {
        url: config.url.to_string(),
        run_id: config.run_id.clone(),
        model: config.model.name().to_string(),
        seed: config.seed,
        requested: n,
        completed,
        refused,
        unfinished: n - completed - refused,
        answers_acknowledged: tally.acks.len(),
        answers_unconfirmed: tally.unconfirmed,
        latency: Latency::of(tally.latencies_ms),
        errors: tally.errors,
        rate_limit_waits: tally.rate_limit_waits,
        refusals,
        elapsed_seconds: start.elapsed().as_secs_f64(),
        deadline_reached: Instant::now() >= shared.deadline && completed + refused < n,
        learner: matches!(config.model, AnswerModel::Learner(_)).then_some(tally.learner),
        participants: outcomes,
        acknowledged: tally.acks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_http_on_loopback_is_accepted_without_allow_remote() {
        for ok in [
            "http://127.0.0.1:3000",
            "http://127.8.9.10/",
            "http://localhost:8080",
            "http://[::1]:3000",
        ] {
            assert!(parse_base_url(ok, false).is_ok(), "{ok}");
        }
        let e = parse_base_url("http://192.0.2.7:3000", false).unwrap_err();
        assert!(
            e.contains("192.0.2.7") && e.contains("--allow-remote"),
            "{e}"
        );
        assert!(parse_base_url("http://192.0.2.7:3000", true).is_ok());
        let e = parse_base_url("https://127.0.0.1", true).unwrap_err();
        assert!(e.contains("https") && e.contains("plain HTTP"), "{e}");
        let e = parse_base_url("not a url", false).unwrap_err();
        assert!(e.contains("\"not a url\""), "{e}");
    }

    #[test]
    fn a_pilot_model_needs_the_admin_token_and_counts_must_be_positive() {
        let mut c = SimConfig::new(parse_base_url("http://127.0.0.1:1", false).unwrap());
        assert!(c.check().is_ok());
        c.model = "prob-reward".parse().unwrap();
        let e = c.check().unwrap_err();
        assert!(
            e.contains("--admin-token") && e.contains("EXEMPLAR_ADMIN_TOKEN"),
            "{e}"
        );
        c.admin_token = Some("t".repeat(20));
        assert!(c.check().is_ok());
        c.participants = 0;
        assert!(c.check().unwrap_err().contains("--participants"));
        c.participants = 1;
        c.concurrency = 0;
        assert!(c.check().unwrap_err().contains("--concurrency"));
        let e = "clever".parse::<AnswerModel>().unwrap_err();
        assert!(e.contains("\"clever\"") && e.contains("det-euclid"), "{e}");
        assert!("mixed".parse::<EntryMix>().is_ok());
        assert!(
            "email"
                .parse::<EntryMix>()
                .unwrap_err()
                .contains("\"email\"")
        );
    }

    #[test]
    fn a_mixed_run_cycles_through_the_three_entries() {
        let e: Vec<&str> = (0..6).map(|i| EntryMix::Mixed.of(i)).collect();
        assert_eq!(
            e,
            ["mturk", "prolific", "direct", "mturk", "prolific", "direct"]
        );
    }
}
