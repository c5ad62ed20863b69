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

use std::sync::Arc;

use sqlx::{SqliteConnection, SqlitePool};
use tokio::sync::{mpsc, oneshot};

use super::cache::{CAPACITY, ParticipantCache};
use super::{
    Answer, Arrival, Assignment, Balance, Participant, Recorded, assign_in, mark_shown_in,
    record_answer_in,
};
use crate::study::journey::StepKind;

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
        last: bool,
        now_ms: i64,
    },
    Shown {
        participant_id: i64,
        token: String,
        step: u32,
        kind: StepKind,
        now_ms: i64,
    },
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
}

struct Request {
    job: Job,
    reply: oneshot::Sender<sqlx::Result<Outcome>>,
}

/// The handle of the writing task (cheap to clone).
#[derive(Debug, Clone)]
pub struct Writer {
    queue: mpsc::Sender<Request>,
    cache: Arc<ParticipantCache>,
    read: SqlitePool,
}

impl Writer {
    /// Starts the writing task on `write` (the one-connection pool); reads
    /// that fill the cache go to `read`.
    pub fn start(pools: &super::Pools) -> Writer {
        let (queue, jobs) = mpsc::channel(QUEUE);
        let cache = Arc::new(ParticipantCache::new(CAPACITY));
        tokio::spawn(run(pools.write.clone(), jobs, cache.clone()));
        tokio::spawn(checkpoints(pools.write.clone()));
        Writer {
            queue,
            cache,
            read: pools.read.clone(),
        }
    }

    async fn send(&self, job: Job) -> sqlx::Result<Outcome> {
        let (reply, answer) = oneshot::channel();
        self.queue
            .send(Request { job, reply })
            .await
            .map_err(|_| sqlx::Error::PoolClosed)?;
        answer.await.map_err(|_| sqlx::Error::PoolClosed)?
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
        last: bool,
        now_ms: i64,
    ) -> sqlx::Result<Recorded> {
        let job = Job::Answer {
            participant_id,
            step,
            answer,
            last,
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
/// or readers). If that connection fails, the writer's automatic
/// checkpoints are turned back on.
async fn checkpoints(write: SqlitePool) {
    use sqlx::{ConnectOptions, Executor};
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
            tracing::warn!(error = %e, "checkpoint failed: checkpoints go back into the commits");
            let _ = write.execute("PRAGMA wal_autocheckpoint = 1000").await;
            return;
        }
    }
}

/// The writing task: groups, transactions, cache, answers.
async fn run(pool: SqlitePool, mut jobs: mpsc::Receiver<Request>, cache: Arc<ParticipantCache>) {
    let mut group: Vec<Request> = Vec::with_capacity(MAX_GROUP);
    while let Some(first) = jobs.recv().await {
        group.push(first);
        while group.len() < MAX_GROUP {
            match jobs.try_recv() {
                Ok(r) => group.push(r),
                Err(_) => break,
            }
        }
        let results = commit_group(&pool, &group).await;
        for (request, result) in group.drain(..).zip(results) {
            if let Ok(outcome) = &result {
                learn(&cache, outcome);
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

/// Runs a group in one transaction; on any failure, each job alone.
async fn commit_group(pool: &SqlitePool, group: &[Request]) -> Vec<sqlx::Result<Outcome>> {
    let together = async {
        let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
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
            tracing::warn!(error = %e, jobs = group.len(), "a group commit failed: its jobs run one by one");
            let mut results = Vec::with_capacity(group.len());
            for r in group {
                results.push(alone(pool, &r.job).await);
            }
            results
        }
    }
}

async fn alone(pool: &SqlitePool, job: &Job) -> sqlx::Result<Outcome> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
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
            last,
            now_ms,
        } => Outcome::Answer(
            record_answer_in(tx, *participant_id, *step, answer, *last, *now_ms).await?,
        ),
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
    })
}
