//! Participants: arrival, balanced assignment, lookup, progress.

use rand::seq::IndexedRandom;
use sqlx::{FromRow, SqliteConnection, SqlitePool};

use crate::study::journey::{StepKind, participant_seed, question_order};
use crate::study::{Condition, Mode, Platform, Status};

/// A participant as stored.
#[derive(Debug, Clone, FromRow, PartialEq)]
pub struct Participant {
    pub id: i64,
    pub study_id: String,
    pub token: String,
    pub platform: Platform,
    pub mode: Mode,
    pub worker_hash: Option<String>,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub turk_submit_to: Option<String>,
    pub prolific_study_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub condition: Condition,
    pub seed: i64,
    pub question_order: String,
    pub status: Status,
    pub step: i64,
    pub control_passed: Option<bool>,
    pub completion_code: String,
    pub created_at: i64,
    pub last_active_at: i64,
    pub completed_at: Option<i64>,
    /// The plan snapshot they were assigned under (None before migration 2).
    pub plan_id: Option<i64>,
}

impl Participant {
    /// The order in which they see the plan's questions. A stored order that
    /// does not parse is an error, not an empty order.
    pub fn question_order(&self) -> Result<Vec<usize>, serde_json::Error> {
        serde_json::from_str(&self.question_order)
    }
    pub fn seed(&self) -> u64 {
        self.seed as u64
    }
}

/// Who arrives: everything known before a condition is assigned.
#[derive(Debug, Clone)]
pub struct Arrival {
    pub study_id: String,
    pub platform: Platform,
    pub mode: Mode,
    pub worker_hash: Option<String>,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub turk_submit_to: Option<String>,
    pub prolific_study_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub token: String,
    pub completion_code: String,
    /// The plan snapshot being served.
    pub plan_id: Option<i64>,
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
    /// The experimenter paused arrivals (returning participants continue).
    Paused,
}

/// How balance is counted.
#[derive(Debug, Clone)]
pub struct Balance {
    pub active: Vec<Condition>,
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
    mode: Mode,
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

/// In-progress participants per condition, not excluded, last active in
/// `[?3, ?4)`: a range of the `participants_in_progress` index (its plan
/// is checked by a test).
pub const IN_PROGRESS_RANGE_SQL: &str = "SELECT condition, COUNT(*) FROM participants
     WHERE study_id = ?1 AND mode = ?2 AND status = 'in_progress'
       AND last_active_at >= ?3 AND last_active_at < ?4
       AND NOT EXISTS (SELECT 1 FROM exclusions WHERE participant_id = participants.id)
     GROUP BY condition";

async fn in_progress_between(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: Mode,
    from_ms: i64,
    to_ms: i64,
) -> sqlx::Result<Vec<(Condition, i64)>> {
    sqlx::query_as(IN_PROGRESS_RANGE_SQL)
        .bind(study_id)
        .bind(mode)
        .bind(from_ms)
        .bind(to_ms)
        .fetch_all(conn)
        .await
}

/// A study and mode's `condition_tallies` as read, with the watermark
/// their `expired` counts are taken at (`expiry_sweeps`; none yet: nothing
/// is counted as expired).
struct Tallies {
    watermark: i64,
    /// (condition, valid, in progress, expired)
    rows: Vec<(Condition, i64, i64, i64)>,
}

impl Tallies {
    async fn read(
        conn: &mut SqliteConnection,
        study_id: &str,
        mode: Mode,
    ) -> sqlx::Result<Tallies> {
        let watermark: Option<(i64,)> =
            sqlx::query_as("SELECT watermark FROM expiry_sweeps WHERE study_id = ? AND mode = ?")
                .bind(study_id)
                .bind(mode)
                .fetch_optional(&mut *conn)
                .await?;
        let rows = sqlx::query_as(
            "SELECT condition, valid, in_progress, expired FROM condition_tallies
             WHERE study_id = ? AND mode = ?",
        )
        .bind(study_id)
        .bind(mode)
        .fetch_all(conn)
        .await?;
        Ok(Tallies {
            watermark: watermark.map_or(i64::MIN, |(w,)| w),
            rows,
        })
    }

    fn row(&self, c: Condition) -> (i64, i64, i64) {
        self.rows
            .iter()
            .find(|t| t.0 == c)
            .map_or((0, 0, 0), |t| (t.1, t.2, t.3))
    }

    fn valid(&self, c: Condition) -> i64 {
        self.row(c).0
    }

    /// Moves the watermark forward to `cutoff_ms`, counting as expired
    /// those last active between the old watermark and the new one: the
    /// participants who expired since the last arrival, not the study's
    /// size. Inside the caller's write transaction (the triggers keep the
    /// counts true between sweeps); the tallies read are kept in step.
    async fn sweep(
        &mut self,
        tx: &mut SqliteConnection,
        study_id: &str,
        mode: Mode,
        cutoff_ms: i64,
    ) -> sqlx::Result<()> {
        if cutoff_ms <= self.watermark {
            return Ok(());
        }
        let newly = in_progress_between(tx, study_id, mode, self.watermark, cutoff_ms).await?;
        sqlx::query(
            "INSERT INTO expiry_sweeps (study_id, mode, watermark) VALUES (?, ?, ?)
             ON CONFLICT (study_id, mode) DO UPDATE SET watermark = excluded.watermark",
        )
        .bind(study_id)
        .bind(mode)
        .bind(cutoff_ms)
        .execute(&mut *tx)
        .await?;
        self.watermark = cutoff_ms;
        for (condition, n) in newly {
            sqlx::query(
                "UPDATE condition_tallies SET expired = expired + ?
                 WHERE study_id = ? AND mode = ? AND condition = ?",
            )
            .bind(n)
            .bind(study_id)
            .bind(mode)
            .bind(condition)
            .execute(&mut *tx)
            .await?;
            if let Some(row) = self.rows.iter_mut().find(|t| t.0 == condition) {
                row.3 += n;
            }
        }
        Ok(())
    }

    /// The balance counts of `conditions` at `cutoff_ms`: valid + in
    /// progress − expired before the watermark, corrected by the
    /// in-progress participants between the watermark and the cutoff
    /// (none right after a sweep to that cutoff, as at an arrival).
    async fn balance(
        &self,
        conn: &mut SqliteConnection,
        study_id: &str,
        mode: Mode,
        cutoff_ms: i64,
        conditions: &[Condition],
    ) -> sqlx::Result<Vec<(Condition, i64)>> {
        // Above the watermark: more have expired than counted; below it, fewer.
        let (from, to, sign) = if cutoff_ms >= self.watermark {
            (self.watermark, cutoff_ms, -1)
        } else {
            (cutoff_ms, self.watermark, 1)
        };
        let between = if from < to {
            in_progress_between(conn, study_id, mode, from, to).await?
        } else {
            Vec::new()
        };
        Ok(conditions
            .iter()
            .map(|&c| {
                let (valid, in_progress, expired) = self.row(c);
                let count = valid + in_progress - expired + sign * count_in(&between, c);
                (c, count)
            })
            .collect())
    }
}

/// Participants of each of `conditions` who count for the balance:
/// completed and valid (passed the control question, not excluded by
/// hand), or in progress, not excluded, and active since the cutoff.
/// Counted per study and mode (sandbox, live and debug apart), from the
/// trigger-kept tallies (migration 20261216000001). Read only: any
/// connection.
pub async fn balance_counts(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: Mode,
    cutoff_ms: i64,
    conditions: &[Condition],
) -> sqlx::Result<Vec<(Condition, i64)>> {
    Tallies::read(conn, study_id, mode)
        .await?
        .balance(conn, study_id, mode, cutoff_ms, conditions)
        .await
}

/// Participants per condition who completed, passed the control question
/// and were not excluded by hand.
pub async fn valid_counts(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: Mode,
) -> sqlx::Result<Vec<(Condition, i64)>> {
    let tallies = Tallies::read(conn, study_id, mode).await?;
    Ok(tallies
        .rows
        .into_iter()
        .filter(|t| t.1 > 0)
        .map(|t| (t.0, t.1))
        .collect())
}

/// The same two counts as [`balance_counts`] and [`valid_counts`], by
/// scanning every participant: the definition the tallies must agree
/// with (tests compare them).
pub async fn balance_counts_by_scan(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: Mode,
    cutoff_ms: i64,
) -> sqlx::Result<(Vec<(Condition, i64)>, Vec<(Condition, i64)>)> {
    let balance = sqlx::query_as(
        "SELECT condition, COUNT(*) FROM participants
         WHERE study_id = ? AND mode = ?
           AND ((status = 'completed' AND control_passed = 1)
             OR (status = 'in_progress' AND last_active_at >= ?))
           AND id NOT IN (SELECT participant_id FROM exclusions)
         GROUP BY condition ORDER BY condition",
    )
    .bind(study_id)
    .bind(mode)
    .bind(cutoff_ms)
    .fetch_all(&mut *conn)
    .await?;
    let valid = sqlx::query_as(
        "SELECT condition, COUNT(*) FROM participants
         WHERE study_id = ? AND mode = ? AND status = 'completed' AND control_passed = 1
           AND id NOT IN (SELECT participant_id FROM exclusions)
         GROUP BY condition ORDER BY condition",
    )
    .bind(study_id)
    .bind(mode)
    .fetch_all(&mut *conn)
    .await?;
    Ok((balance, valid))
}

/// Participants admitted to a study so far, all modes (the trigger-kept
/// `study_arrivals`): the arrival number of the next one.
pub async fn arrivals_so_far(conn: &mut SqliteConnection, study_id: &str) -> sqlx::Result<i64> {
    let row: Option<(i64,)> =
        sqlx::query_as("SELECT arrivals FROM study_arrivals WHERE study_id = ?")
            .bind(study_id)
            .fetch_optional(conn)
            .await?;
    Ok(row.map_or(0, |(n,)| n))
}

fn count_in(counts: &[(Condition, i64)], c: Condition) -> i64 {
    counts
        .iter()
        .find(|(name, _)| *name == c)
        .map_or(0, |(_, n)| *n)
}

/// Admits a participant: a returning worker gets their existing record; a
/// new one is assigned, among the active conditions still short of their
/// target, the one with the fewest counted participants (ties at random,
/// reproducibly from the study seed and the arrival number). All inside one
/// write transaction. (The server admits through [`super::Writer`], which
/// runs [`assign_in`] in a group commit.)
pub async fn assign_participant(
    pool: &SqlitePool,
    arrival: &Arrival,
    balance: &Balance,
) -> sqlx::Result<Assignment> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    let assignment = assign_in(&mut tx, arrival, balance).await?;
    tx.commit().await?;
    Ok(assignment)
}

/// The assignment's statements, inside a write transaction the caller
/// holds (it writes nothing unless it returns `Created`).
pub async fn assign_in(
    tx: &mut SqliteConnection,
    arrival: &Arrival,
    balance: &Balance,
) -> sqlx::Result<Assignment> {
    if let Some(hash) = &arrival.worker_hash
        && let Some(p) = participant_by_worker(tx, &arrival.study_id, arrival.mode, hash).await?
    {
        return Ok(Assignment::Existing(p));
    }
    if super::is_paused(tx, &arrival.study_id).await? {
        return Ok(Assignment::Paused);
    }
    let arrivals = arrivals_so_far(tx, &arrival.study_id).await?;
    let mut tallies = Tallies::read(tx, &arrival.study_id, arrival.mode).await?;
    let open: Vec<Condition> = match balance.target {
        None => balance.active.clone(),
        Some(target) => balance
            .active
            .iter()
            .copied()
            .filter(|&c| tallies.valid(c) < i64::from(target))
            .collect(),
    };
    if open.is_empty() {
        return Ok(Assignment::Full);
    }
    tallies
        .sweep(tx, &arrival.study_id, arrival.mode, balance.cutoff_ms)
        .await?;
    let counts = tallies
        .balance(
            tx,
            &arrival.study_id,
            arrival.mode,
            balance.cutoff_ms,
            &open,
        )
        .await?;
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
    // Stream 0 of a seed of the study's and the arrival's (`crate::seeded`).
    let mut rng = crate::seeded::stream(balance.study_seed ^ arrival_number.rotate_left(17), 0);
    // `open` is not empty, so neither is `candidates`.
    let condition = *candidates
        .choose(&mut rng)
        .expect("the least-filled open conditions are not empty");
    let seed = participant_seed(balance.study_seed, arrival_number);
    let order = serde_json::to_string(&question_order(seed, balance.questions))
        .expect("a list of numbers serialises");
    let p = sqlx::query_as::<_, Participant>(
        "INSERT INTO participants (study_id, token, platform, mode, worker_hash, assignment_id,
             hit_id, turk_submit_to, prolific_study_id, prolific_session_id, condition, seed,
             question_order, completion_code, created_at, last_active_at, plan_id)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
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
    .bind(condition)
    .bind(seed as i64)
    .bind(order)
    .bind(&arrival.completion_code)
    .bind(balance.now_ms)
    .bind(balance.now_ms)
    .bind(arrival.plan_id)
    .fetch_one(&mut *tx)
    .await?;
    Ok(Assignment::Created(p))
}

/// When step `step` was first shown to a participant, if it was.
pub async fn step_shown_at(
    pool: &SqlitePool,
    participant_id: i64,
    step: u32,
) -> sqlx::Result<Option<i64>> {
    let shown: Option<(i64,)> =
        sqlx::query_as("SELECT shown_at FROM step_events WHERE participant_id = ? AND step = ?")
            .bind(participant_id)
            .bind(step)
            .fetch_optional(pool)
            .await?;
    Ok(shown.map(|(t,)| t))
}

/// Records, once, when a step was first shown, inside the caller's write
/// transaction; returns that time (an earlier one if it was recorded
/// already).
pub async fn mark_shown_in(
    tx: &mut SqliteConnection,
    participant_id: i64,
    step: u32,
    kind: StepKind,
    now_ms: i64,
) -> sqlx::Result<i64> {
    // One query of two statements, so one round trip to SQLite's thread.
    let (shown,): (i64,) = sqlx::query_as(
        "INSERT INTO step_events (participant_id, step, kind, shown_at) VALUES (?1, ?2, ?3, ?4)
             ON CONFLICT (participant_id, step) DO NOTHING;
         SELECT shown_at FROM step_events WHERE participant_id = ?1 AND step = ?2;",
    )
    .bind(participant_id)
    .bind(step)
    .bind(kind.name())
    .bind(now_ms)
    .fetch_one(&mut *tx)
    .await?;
    Ok(shown)
}

/// Per-condition participant counts by status, for the dashboard and tests.
pub async fn condition_counts(
    pool: &SqlitePool,
    study_id: &str,
    mode: Mode,
) -> sqlx::Result<Vec<(Condition, i64)>> {
    sqlx::query_as(
        "SELECT condition, COUNT(*) FROM participants WHERE study_id = ? AND mode = ?
         GROUP BY condition ORDER BY condition",
    )
    .bind(study_id)
    .bind(mode)
    .fetch_all(pool)
    .await
}
