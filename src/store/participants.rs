//! Participants: arrival, balanced assignment, lookup, progress.

use rand::SeedableRng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use sqlx::{FromRow, SqliteConnection, SqlitePool};

use crate::study::Condition;
use crate::study::journey::{participant_seed, question_order};

/// A participant as stored.
#[derive(Debug, Clone, FromRow, PartialEq)]
pub struct Participant {
    pub id: i64,
    pub study_id: String,
    pub token: String,
    pub platform: String,
    pub mode: String,
    pub worker_hash: Option<String>,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub turk_submit_to: Option<String>,
    pub prolific_study_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub condition: String,
    pub seed: i64,
    pub question_order: String,
    pub status: String,
    pub step: i64,
    pub control_passed: Option<bool>,
    pub completion_code: String,
    pub created_at: i64,
    pub last_active_at: i64,
    pub completed_at: Option<i64>,
}

impl Participant {
    pub fn condition(&self) -> Option<Condition> {
        self.condition.parse().ok()
    }
    pub fn question_order(&self) -> Vec<usize> {
        serde_json::from_str(&self.question_order).unwrap_or_default()
    }
    pub fn seed(&self) -> u64 {
        self.seed as u64
    }
}

/// Who arrives: everything known before a condition is assigned.
#[derive(Debug, Clone)]
pub struct Arrival {
    pub study_id: String,
    pub platform: &'static str,
    pub mode: &'static str,
    pub worker_hash: Option<String>,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub turk_submit_to: Option<String>,
    pub prolific_study_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub token: String,
    pub completion_code: String,
}

/// The outcome of an arrival.
#[derive(Debug, Clone)]
pub enum Assignment {
    /// A new participant, in the least-filled condition.
    Created(Participant),
    /// This worker is already in the study (same study and mode).
    Existing(Participant),
    /// Every active condition has its target of valid participants.
    Full,
}

/// How balance is counted.
#[derive(Debug, Clone)]
pub struct Balance<'a> {
    pub active: &'a [Condition],
    pub questions: usize,
    pub study_seed: u64,
    /// In-progress participants last active before this time (ms) no longer count.
    pub cutoff_ms: i64,
    /// Valid participants wanted per condition; a condition that has them
    /// takes no one else. None: no limit (debug mode).
    pub target: Option<u32>,
    pub now_ms: i64,
}

pub async fn participant_by_token(
    pool: &SqlitePool,
    token: &str,
) -> sqlx::Result<Option<Participant>> {
    sqlx::query_as::<_, Participant>("SELECT * FROM participants WHERE token = ?")
        .bind(token)
        .fetch_optional(pool)
        .await
}

async fn participant_by_worker(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: &str,
    worker_hash: &str,
) -> sqlx::Result<Option<Participant>> {
    sqlx::query_as::<_, Participant>(
        "SELECT * FROM participants WHERE study_id = ? AND mode = ? AND worker_hash = ?",
    )
    .bind(study_id)
    .bind(mode)
    .bind(worker_hash)
    .fetch_optional(conn)
    .await
}

/// Participants per condition who count for the balance: completed and
/// valid (passed the control question), or in progress and active since the
/// cutoff. Counted per study and mode (sandbox, live and debug apart).
pub async fn balance_counts(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: &str,
    cutoff_ms: i64,
) -> sqlx::Result<Vec<(String, i64)>> {
    sqlx::query_as(
        "SELECT condition, COUNT(*) FROM participants
         WHERE study_id = ? AND mode = ?
           AND ((status = 'completed' AND control_passed = 1)
             OR (status = 'in_progress' AND last_active_at >= ?))
         GROUP BY condition",
    )
    .bind(study_id)
    .bind(mode)
    .bind(cutoff_ms)
    .fetch_all(conn)
    .await
}

/// Participants per condition who completed and passed the control question.
pub async fn valid_counts(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: &str,
) -> sqlx::Result<Vec<(String, i64)>> {
    sqlx::query_as(
        "SELECT condition, COUNT(*) FROM participants
         WHERE study_id = ? AND mode = ? AND status = 'completed' AND control_passed = 1
         GROUP BY condition",
    )
    .bind(study_id)
    .bind(mode)
    .fetch_all(conn)
    .await
}

fn count_in(counts: &[(String, i64)], c: Condition) -> i64 {
    counts
        .iter()
        .find(|(name, _)| name == c.name())
        .map_or(0, |(_, n)| *n)
}

/// Admits a participant: a returning worker gets their existing record; a
/// new one is assigned, among the active conditions still short of their
/// target, the one with the fewest counted participants (ties at random,
/// reproducibly from the study seed and the arrival number). All inside one
/// write transaction.
pub async fn assign_participant(
    pool: &SqlitePool,
    arrival: &Arrival,
    balance: &Balance<'_>,
) -> sqlx::Result<Assignment> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    if let Some(hash) = &arrival.worker_hash
        && let Some(p) =
            participant_by_worker(&mut tx, &arrival.study_id, arrival.mode, hash).await?
    {
        tx.rollback().await?;
        return Ok(Assignment::Existing(p));
    }
    let (arrivals,): (i64,) =
        sqlx::query_as("SELECT COUNT(*) FROM participants WHERE study_id = ?")
            .bind(&arrival.study_id)
            .fetch_one(&mut *tx)
            .await?;
    let open: Vec<Condition> = match balance.target {
        None => balance.active.to_vec(),
        Some(target) => {
            let valid = valid_counts(&mut tx, &arrival.study_id, arrival.mode).await?;
            balance
                .active
                .iter()
                .copied()
                .filter(|&c| count_in(&valid, c) < i64::from(target))
                .collect()
        }
    };
    if open.is_empty() {
        tx.rollback().await?;
        return Ok(Assignment::Full);
    }
    let counts =
        balance_counts(&mut tx, &arrival.study_id, arrival.mode, balance.cutoff_ms).await?;
    let fewest = open
        .iter()
        .map(|&c| count_in(&counts, c))
        .min()
        .unwrap_or(0);
    let candidates: Vec<Condition> = open
        .iter()
        .copied()
        .filter(|&c| count_in(&counts, c) == fewest)
        .collect();
    let arrival_number = arrivals as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(balance.study_seed ^ arrival_number.rotate_left(17));
    let condition = *candidates
        .choose(&mut rng)
        .ok_or_else(|| sqlx::Error::Protocol("no active condition".into()))?;
    let seed = participant_seed(balance.study_seed, arrival_number);
    let order = serde_json::to_string(&question_order(seed, balance.questions))
        .expect("a list of numbers serialises");
    let p = sqlx::query_as::<_, Participant>(
        "INSERT INTO participants (study_id, token, platform, mode, worker_hash, assignment_id,
             hit_id, turk_submit_to, prolific_study_id, prolific_session_id, condition, seed,
             question_order, completion_code, created_at, last_active_at)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
         RETURNING *",
    )
    .bind(&arrival.study_id)
    .bind(&arrival.token)
    .bind(arrival.platform)
    .bind(arrival.mode)
    .bind(&arrival.worker_hash)
    .bind(&arrival.assignment_id)
    .bind(&arrival.hit_id)
    .bind(&arrival.turk_submit_to)
    .bind(&arrival.prolific_study_id)
    .bind(&arrival.prolific_session_id)
    .bind(condition.name())
    .bind(seed as i64)
    .bind(order)
    .bind(&arrival.completion_code)
    .bind(balance.now_ms)
    .bind(balance.now_ms)
    .fetch_one(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(Assignment::Created(p))
}

/// Records, once, when a step was first shown; returns that time. A reload
/// only reads.
pub async fn mark_step_shown(
    pools: &super::Pools,
    participant_id: i64,
    step: u32,
    kind: &str,
    now_ms: i64,
) -> sqlx::Result<i64> {
    let shown: Option<(i64,)> =
        sqlx::query_as("SELECT shown_at FROM step_events WHERE participant_id = ? AND step = ?")
            .bind(participant_id)
            .bind(step)
            .fetch_optional(&pools.read)
            .await?;
    if let Some((t,)) = shown {
        return Ok(t);
    }
    let pool = &pools.write;
    sqlx::query(
        "INSERT INTO step_events (participant_id, step, kind, shown_at) VALUES (?, ?, ?, ?)
         ON CONFLICT (participant_id, step) DO NOTHING",
    )
    .bind(participant_id)
    .bind(step)
    .bind(kind)
    .bind(now_ms)
    .execute(pool)
    .await?;
    let (shown,): (i64,) =
        sqlx::query_as("SELECT shown_at FROM step_events WHERE participant_id = ? AND step = ?")
            .bind(participant_id)
            .bind(step)
            .fetch_one(pool)
            .await?;
    Ok(shown)
}

/// Per-condition participant counts by status, for the dashboard and tests.
pub async fn condition_counts(
    pool: &SqlitePool,
    study_id: &str,
    mode: &str,
) -> sqlx::Result<Vec<(String, i64)>> {
    sqlx::query_as(
        "SELECT condition, COUNT(*) FROM participants WHERE study_id = ? AND mode = ?
         GROUP BY condition ORDER BY condition",
    )
    .bind(study_id)
    .bind(mode)
    .fetch_all(pool)
    .await
}
