//! The participants' writes, committed in groups. Every arrival, answer and
//! first showing of a step is a job sent to one task, which holds SQLite's
//! single write connection: it takes every job waiting, runs them one after
//! another inside one `BEGIN IMMEDIATE` transaction, commits once, and only
//! then answers each job. Under `synchronous = FULL` a commit costs a sync
//! of the log, so a group of answers costs one sync instead of one each,
//! and nothing is acknowledged before its commit is durable.
//!
//! A job that fails (or a commit that fails) rolls the whole group back;
//! each job of the group is then run again in a transaction of its own, so
//! that one bad job costs the others nothing but time and gets its own
//! error.
//!
//! The writer also keeps the participant cache ([`ParticipantCache`])
//! written through: after a commit, before any job is answered, every
//! participant the group changed is put in the cache as committed.
//!
//! It reports every fault it meets to the database's [`WriteHealth`], and
//! while a fault lasts it probes: every [`PROBE_EVERY`] a write that needs a
//! new page, whose success ends the fault (`/readyz` turns 200 again).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use sqlx::{Executor, SqliteConnection, SqlitePool};
use tokio::sync::{mpsc, oneshot};

use super::cache::{CAPACITY, ParticipantCache};
use super::clock::Clock;
use super::health::WriteHealth;
use super::{
    Answer, Arrival, Assignment, Balance, Participant, Recorded, assign_in, mark_shown_in,
    record_answer_in,
};
use crate::study::journey::StepKind;

/// How often the writer probes while a fault lasts.
pub const PROBE_EVERY: Duration = Duration::from_millis(500);

/// Jobs taken into one transaction at most.
pub const MAX_GROUP: usize = 256;

/// Jobs waiting at most (a sender waits when the queue is full).
const QUEUE: usize = 4096;

#[derive(Debug)]
enum Job {
    Assign {
        arrival: Box<Arrival>,
        balance: Balance,
    },
    Answer {
        participant_id: i64,
        step: u32,
        answer: Answer,
        now_ms: i64,
    },
    Shown {
        participant_id: i64,
        token: String,
        step: u32,
        kind: StepKind,
        now_ms: i64,
    },
    /// A write that needs a new page of the database (`write_probes`).
    Probe { now_ms: i64 },
}

/// What a job did: its answer, and what the cache must learn of it.
#[derive(Debug)]
enum Outcome {
    Assign(Assignment),
    /// The participant as stored, or None if the step had moved.
    Answer(Option<Participant>),
    Shown {
        token: String,
        step: u32,
        at: i64,
    },
    Probed,
}

struct Request {
    job: Job,
    reply: oneshot::Sender<sqlx::Result<Outcome>>,
}

/// Faults a test injects into the writing connection (the `[testing]`
/// settings, or a test's own calls): a database capped at a number of
/// pages, a full disk, and a connection that may not write, as a
/// read-only file. Each makes SQLite itself fail the writes, with its own
/// errors. Disarmed (no statement at all) unless a test arms it.
#[derive(Debug, Default)]
pub struct InjectedFaults {
    armed: AtomicBool,
    /// 0: no cap.
    max_page_count: AtomicU64,
    read_only: AtomicBool,
    disk_full: AtomicBool,
}

/// SQLite's largest page count (its default cap).
const NO_PAGE_CAP: u64 = 4_294_967_294;

impl InjectedFaults {
    /// Caps the database at `pages` (SQLite's `max_page_count`: a write
    /// that needs a page beyond it fails with SQLITE_FULL); a cap below
    /// the database's size holds it at its size (1: "as full as it is
    /// now"). None lifts the cap.
    pub fn set_max_page_count(&self, pages: Option<u64>) {
        self.max_page_count
            .store(pages.unwrap_or(0), Ordering::SeqCst);
        self.armed.store(true, Ordering::SeqCst);
    }

    /// Forbids or allows writes on the writing connection (SQLite's
    /// `query_only`: a write fails with SQLITE_READONLY).
    pub fn set_read_only(&self, on: bool) {
        self.read_only.store(on, Ordering::SeqCst);
        self.armed.store(true, Ordering::SeqCst);
    }

    /// A full disk, or space again: while on, the database is held at its
    /// size and every transaction starts by writing a row that needs a new
    /// page, so that every write fails with SQLITE_FULL, as every commit
    /// does when the write-ahead log cannot grow. (A cap alone,
    /// [`InjectedFaults::set_max_page_count`], fails only the writes that
    /// need a page.)
    pub fn set_disk_full(&self, on: bool) {
        self.disk_full.store(on, Ordering::SeqCst);
        self.armed.store(true, Ordering::SeqCst);
    }

    fn disk_full(&self) -> bool {
        self.disk_full.load(Ordering::SeqCst)
    }

    /// The statements that put the connection in the injected state, run
    /// before each transaction (`query_only` refuses even `BEGIN
    /// IMMEDIATE`, so they cannot wait for it).
    fn pragmas(&self) -> Option<String> {
        if !self.armed.load(Ordering::SeqCst) {
            return None;
        }
        let cap = match self.max_page_count.load(Ordering::SeqCst) {
            _ if self.disk_full() => 1,
            0 => NO_PAGE_CAP,
            n => n,
        };
        let read_only = u8::from(self.read_only.load(Ordering::SeqCst));
        Some(format!(
            "PRAGMA query_only = 0; PRAGMA max_page_count = {cap}; PRAGMA query_only = {read_only};"
        ))
    }
}

/// What every transaction of the writer shares.
#[derive(Debug)]
struct Shared {
    pool: SqlitePool,
    health: Arc<WriteHealth>,
    faults: Arc<InjectedFaults>,
    clock: Clock,
}

impl Shared {
    async fn begin(&self) -> sqlx::Result<sqlx::Transaction<'static, sqlx::Sqlite>> {
        if let Some(sql) = self.faults.pragmas() {
            // The pool has one connection: the transaction runs on it.
            self.pool.execute(sqlx::AssertSqlSafe(sql)).await?;
        }
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        if self.faults.disk_full() {
            super::health::probe_write_in(&mut tx, 0).await?;
        }
        Ok(tx)
    }

    /// Reports a failure to the health; returns whether it was a fault.
    fn report(&self, e: &sqlx::Error) -> bool {
        self.health.note(e, self.clock.now_ms()).is_some()
    }
}

/// The handle of the writing task (cheap to clone).
#[derive(Debug, Clone)]
pub struct Writer {
    queue: mpsc::Sender<Request>,
    cache: Arc<ParticipantCache>,
    read: SqlitePool,
    health: Arc<WriteHealth>,
    faults: Arc<InjectedFaults>,
}

impl Writer {
    /// Starts the writing task on `write` (the one-connection pool); reads
    /// that fill the cache go to `read`; faults are timed by `clock`.
    pub fn start(pools: &super::Pools, clock: Clock) -> Writer {
        let (queue, jobs) = mpsc::channel(QUEUE);
        let cache = Arc::new(ParticipantCache::new(CAPACITY));
        let health = Arc::new(WriteHealth::new());
        let faults = Arc::new(InjectedFaults::default());
        let shared = Arc::new(Shared {
            pool: pools.write.clone(),
            health: health.clone(),
            faults: faults.clone(),
            clock: clock.clone(),
        });
        tokio::spawn(run(shared.clone(), jobs, cache.clone()));
        tokio::spawn(checkpoints(pools.write.clone(), shared));
        tokio::spawn(probes(queue.downgrade(), health.clone(), clock));
        Writer {
            queue,
            cache,
            read: pools.read.clone(),
            health,
            faults,
        }
    }

    async fn send(&self, job: Job) -> sqlx::Result<Outcome> {
        let (reply, answer) = oneshot::channel();
        // The writing task ends only with the runtime (or by a bug).
        self.queue
            .send(Request { job, reply })
            .await
            .map_err(|_| sqlx::Error::WorkerCrashed)?;
        answer.await.map_err(|_| sqlx::Error::WorkerCrashed)?
    }

    /// Whether the database takes writes.
    pub fn health(&self) -> &Arc<WriteHealth> {
        &self.health
    }

    /// Faults a test injects (see [`InjectedFaults`]).
    pub fn injected_faults(&self) -> &InjectedFaults {
        &self.faults
    }

    /// Forgets a participant's cached row: the database knows better
    /// (an answer found stored that the cache did not know of).
    pub fn forget(&self, token: &str) {
        self.cache.forget(token);
    }

    /// [`super::assign_participant`], in a group commit.
    pub async fn assign(&self, arrival: Arrival, balance: Balance) -> sqlx::Result<Assignment> {
        let arrival = Box::new(arrival);
        match self.send(Job::Assign { arrival, balance }).await? {
            Outcome::Assign(a) => Ok(a),
            other => unreachable!("an assignment answered with {other:?}"),
        }
    }

    /// [`super::record_answer`], in a group commit.
    pub async fn record_answer(
        &self,
        participant_id: i64,
        step: u32,
        answer: Answer,
        now_ms: i64,
    ) -> sqlx::Result<Recorded> {
        let job = Job::Answer {
            participant_id,
            step,
            answer,
            now_ms,
        };
        match self.send(job).await? {
            Outcome::Answer(Some(_)) => Ok(Recorded::Stored),
            Outcome::Answer(None) => Ok(Recorded::StepMoved),
            other => unreachable!("an answer answered with {other:?}"),
        }
    }

    /// The participant holding `token`: from the cache, or read (and kept).
    pub async fn participant(&self, token: &str) -> sqlx::Result<Option<Arc<Participant>>> {
        if let Some(c) = self.cache.get(token) {
            return Ok(Some(c.participant));
        }
        Ok(super::participant_by_token(&self.read, token)
            .await?
            .map(|p| self.cache.fill(p)))
    }

    /// Records, once, when the participant's current step was first shown,
    /// and returns that time. A reload neither writes nor, once the time
    /// is known, reads.
    pub async fn step_shown(
        &self,
        p: &Participant,
        kind: StepKind,
        now_ms: i64,
    ) -> sqlx::Result<i64> {
        let step = p.step as u32;
        if let Some(at) = self
            .cache
            .get(&p.token)
            .filter(|c| c.participant.step == p.step)
            .and_then(|c| c.shown_at)
        {
            return Ok(at);
        }
        if let Some(at) = super::step_shown_at(&self.read, p.id, step).await? {
            self.cache.shown(&p.token, p.step, at);
            return Ok(at);
        }
        let job = Job::Shown {
            participant_id: p.id,
            token: p.token.clone(),
            step,
            kind,
            now_ms,
        };
        match self.send(job).await? {
            Outcome::Shown { at, .. } => Ok(at),
            other => unreachable!("a showing answered with {other:?}"),
        }
    }

    /// The cache (for tests that change the database behind the server's
    /// back, and must then forget as a restart would).
    pub fn cache(&self) -> &ParticipantCache {
        &self.cache
    }
}

/// How often the log is copied into the database, off the write path.
const CHECKPOINT_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

/// SQLite copies the write-ahead log back into the database (a
/// checkpoint, with its syncs) inside whichever commit finds the log past
/// 1,000 pages, which then takes several times as long as the others. The
/// server's writer turns that off and checkpoints from a connection of its
/// own instead, passively (never waiting for, nor holding up, the writer
/// or readers). A checkpoint that fails because of the machine (a full
/// disk cannot take the pages the log holds) is reported and tried again
/// at the next turn; if the connection itself fails, the writer's
/// automatic checkpoints are turned back on.
async fn checkpoints(write: SqlitePool, shared: Arc<Shared>) {
    use sqlx::ConnectOptions;
    let options = write.connect_options();
    let mut conn = match options.connect().await {
        Ok(c) => c,
        Err(e) => {
            tracing::warn!(error = %e, "no checkpoint connection: checkpoints stay in the commits");
            return;
        }
    };
    if let Err(e) = write.execute("PRAGMA wal_autocheckpoint = 0").await {
        tracing::warn!(error = %e, "could not move checkpoints off the write path");
        return;
    }
    loop {
        tokio::time::sleep(CHECKPOINT_EVERY).await;
        if write.is_closed() {
            return;
        }
        if let Err(e) = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").await {
            if shared.report(&e) {
                continue;
            }
            tracing::warn!(error = %e, "checkpoint failed: checkpoints go back into the commits");
            let _ = write.execute("PRAGMA wal_autocheckpoint = 1000").await;
            return;
        }
    }
}

/// While a fault lasts, a probe every [`PROBE_EVERY`] through the writer
/// (so that it never races a group for the one connection).
async fn probes(queue: mpsc::WeakSender<Request>, health: Arc<WriteHealth>, clock: Clock) {
    loop {
        tokio::time::sleep(PROBE_EVERY).await;
        if health.fault().is_none() {
            continue;
        }
        let Some(queue) = queue.upgrade() else { return };
        let (reply, answer) = oneshot::channel();
        let job = Job::Probe {
            now_ms: clock.now_ms(),
        };
        if queue.send(Request { job, reply }).await.is_err() {
            return;
        }
        // The writer reports the outcome to the health itself.
        let _ = answer.await;
    }
}

/// The writing task: groups, transactions, cache, answers.
async fn run(shared: Arc<Shared>, mut jobs: mpsc::Receiver<Request>, cache: Arc<ParticipantCache>) {
    let mut group: Vec<Request> = Vec::with_capacity(MAX_GROUP);
    while let Some(first) = jobs.recv().await {
        group.push(first);
        while group.len() < MAX_GROUP {
            match jobs.try_recv() {
                Ok(r) => group.push(r),
                Err(_) => break,
            }
        }
        // A probe runs alone: its failure is the point, not the group's.
        let probes: Vec<Request> = group
            .extract_if(.., |r| matches!(r.job, Job::Probe { .. }))
            .collect();
        for probe in probes {
            let result = alone(&shared, &probe.job).await;
            match &result {
                Ok(_) => shared.health.succeeded(),
                Err(e) => shared.health.note_probe(e, shared.clock.now_ms()),
            }
            let _ = probe.reply.send(result);
        }
        if group.is_empty() {
            continue;
        }
        let results = commit_group(&shared, &group).await;
        for (request, result) in group.drain(..).zip(results) {
            match &result {
                Ok(outcome) => learn(&cache, outcome),
                Err(e) => {
                    shared.report(e);
                }
            }
            // A job whose sender has gone (the client left) was still done.
            let _ = request.reply.send(result);
        }
    }
}

/// What the cache learns from a committed job.
fn learn(cache: &ParticipantCache, outcome: &Outcome) {
    match outcome {
        Outcome::Assign(Assignment::Created(p)) => cache.committed(p.clone()),
        Outcome::Answer(Some(p)) => cache.committed(p.clone()),
        Outcome::Shown { token, step, at } => cache.shown(token, i64::from(*step), *at),
        _ => {}
    }
}

/// Runs a group in one transaction; on any failure, each job alone (on a
/// full disk some jobs may still fit: an answer that fills a page that
/// has room).
async fn commit_group(shared: &Shared, group: &[Request]) -> Vec<sqlx::Result<Outcome>> {
    let together = async {
        let mut tx = shared.begin().await?;
        let mut outcomes = Vec::with_capacity(group.len());
        for r in group {
            outcomes.push(run_job(&mut tx, &r.job).await?);
        }
        tx.commit().await?;
        Ok::<_, sqlx::Error>(outcomes)
    };
    match together.await {
        Ok(outcomes) => outcomes.into_iter().map(Ok).collect(),
        Err(e) if group.len() == 1 => vec![Err(e)],
        Err(e) => {
            // A fault is logged by the health, at most once a minute.
            if !shared.report(&e) {
                tracing::warn!(error = %e, jobs = group.len(), "a group commit failed: its jobs run one by one");
            }
            let mut results = Vec::with_capacity(group.len());
            for r in group {
                results.push(alone(shared, &r.job).await);
            }
            results
        }
    }
}

async fn alone(shared: &Shared, job: &Job) -> sqlx::Result<Outcome> {
    let mut tx = shared.begin().await?;
    let outcome = run_job(&mut tx, job).await?;
    tx.commit().await?;
    Ok(outcome)
}

async fn run_job(tx: &mut SqliteConnection, job: &Job) -> sqlx::Result<Outcome> {
    Ok(match job {
        Job::Assign { arrival, balance } => Outcome::Assign(assign_in(tx, arrival, balance).await?),
        Job::Answer {
            participant_id,
            step,
            answer,
            now_ms,
        } => Outcome::Answer(record_answer_in(tx, *participant_id, *step, answer, *now_ms).await?),
        Job::Shown {
            participant_id,
            token,
            step,
            kind,
            now_ms,
        } => Outcome::Shown {
            token: token.clone(),
            step: *step,
            at: mark_shown_in(tx, *participant_id, *step, *kind, *now_ms).await?,
        },
        Job::Probe { now_ms } => {
            super::health::probe_write_in(tx, *now_ms).await?;
            Outcome::Probed
        }
    })
}
