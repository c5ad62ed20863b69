//! Answers: each recorded together with the step it completes, in one write
//! transaction, so that an answer is stored exactly once and the journey can
//! never skip or repeat a step.

use sqlx::{FromRow, SqliteConnection, SqlitePool};

use super::Participant;

use crate::study::journey::StepKind;

/// What a step's answer holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Consent,
    Instructions,
    Training {
        position: usize,
        environment_id: usize,
        replays: u32,
    },
    Test {
        position: usize,
        question_index: usize,
        environment_id: usize,
        /// Hypothesis index of each option, in the order shown.
        option_order: Vec<usize>,
        choice_position: usize,
        chosen_hypothesis: usize,
        correct: bool,
        confidence: u8,
    },
    Control {
        choice: String,
        passed: bool,
    },
    Demographics {
        age: u8,
        gender: String,
    },
}

impl Answer {
    /// The kind of step this answers.
    pub fn kind(&self) -> StepKind {
        match self {
            Answer::Consent => StepKind::Consent,
            Answer::Instructions => StepKind::Instructions,
            Answer::Training { .. } => StepKind::Training,
            Answer::Test { .. } => StepKind::Test,
            Answer::Control { .. } => StepKind::Control,
            Answer::Demographics { .. } => StepKind::Demographics,
        }
    }
}

/// The outcome of recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recorded {
    Stored,
    /// The participant was no longer at this step (a concurrent submit of
    /// the same form won); nothing was written.
    StepMoved,
}

/// Stores the answer of step `step` and advances the participant to the
/// next step, if and only if they are at `step`. `last` marks the final
/// answer, which completes the participation. Inside a write transaction
/// the caller holds (the server's is [`super::Writer`]'s group commit).
/// Returns the participant as stored after it, or None if they were no
/// longer at `step` (a concurrent submit won): then nothing was written.
pub async fn record_answer_in(
    tx: &mut SqliteConnection,
    participant_id: i64,
    step: u32,
    answer: &Answer,
    last: bool,
    now_ms: i64,
) -> sqlx::Result<Option<Participant>> {
    let control_passed = match answer {
        Answer::Control { passed, .. } => Some(*passed),
        _ => None,
    };
    let moved = sqlx::query_as::<_, Participant>(
        "UPDATE participants SET step = step + 1, last_active_at = ?1,
             control_passed = COALESCE(?2, control_passed),
             status = CASE WHEN ?3 THEN 'completed' ELSE status END,
             completed_at = CASE WHEN ?3 THEN ?1 ELSE completed_at END
         WHERE id = ?4 AND step = ?5
         RETURNING *",
    )
    .bind(now_ms)
    .bind(control_passed)
    .bind(last)
    .bind(participant_id)
    .bind(step)
    .fetch_optional(&mut *tx)
    .await?;
    let Some(participant) = moved else {
        return Ok(None);
    };
    // The time the step was first shown (now, if its showing was never
    // recorded), kept; its answer time set.
    let (shown_at,): (i64,) = sqlx::query_as(
        "INSERT INTO step_events (participant_id, step, kind, shown_at, answered_at)
         VALUES (?1, ?2, ?3, ?4, ?4)
         ON CONFLICT (participant_id, step) DO UPDATE SET answered_at = excluded.answered_at
         RETURNING shown_at",
    )
    .bind(participant_id)
    .bind(step)
    .bind(answer.kind().name())
    .bind(now_ms)
    .fetch_one(&mut *tx)
    .await?;
    match answer {
        Answer::Consent | Answer::Instructions => {}
        Answer::Training {
            position,
            environment_id,
            replays,
        } => {
            sqlx::query(
                "INSERT INTO training_views (participant_id, position, environment_id, shown_at,
                     finished_at, replays) VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(participant_id)
            .bind(*position as i64)
            .bind(*environment_id as i64)
            .bind(shown_at)
            .bind(now_ms)
            .bind(*replays)
            .execute(&mut *tx)
            .await?;
        }
        Answer::Test {
            position,
            question_index,
            environment_id,
            option_order,
            choice_position,
            chosen_hypothesis,
            correct,
            confidence,
        } => {
            sqlx::query(
                "INSERT INTO test_answers (participant_id, position, question_index,
                     environment_id, option_order, choice_position, chosen_hypothesis, correct,
                     confidence, shown_at, answered_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(participant_id)
            .bind(*position as i64)
            .bind(*question_index as i64)
            .bind(*environment_id as i64)
            .bind(serde_json::to_string(option_order).expect("numbers serialise"))
            .bind(*choice_position as i64)
            .bind(*chosen_hypothesis as i64)
            .bind(*correct)
            .bind(*confidence)
            .bind(shown_at)
            .bind(now_ms)
            .execute(&mut *tx)
            .await?;
        }
        Answer::Control { choice, passed } => {
            sqlx::query(
                "INSERT INTO control_answers (participant_id, choice, passed, answered_at)
                 VALUES (?, ?, ?, ?)",
            )
            .bind(participant_id)
            .bind(choice)
            .bind(*passed)
            .bind(now_ms)
            .execute(&mut *tx)
            .await?;
        }
        Answer::Demographics { age, gender } => {
            sqlx::query(
                "INSERT INTO demographics (participant_id, age, gender, answered_at)
                 VALUES (?, ?, ?, ?)",
            )
            .bind(participant_id)
            .bind(*age)
            .bind(gender)
            .bind(now_ms)
            .execute(&mut *tx)
            .await?;
        }
    }
    Ok(Some(participant))
}

/// A stored test answer.
#[derive(Debug, Clone, FromRow, PartialEq)]
pub struct TestAnswerRow {
    pub position: i64,
    pub question_index: i64,
    pub environment_id: i64,
    pub option_order: String,
    pub choice_position: i64,
    pub chosen_hypothesis: i64,
    pub correct: bool,
    pub confidence: i64,
    pub shown_at: i64,
    pub answered_at: i64,
}

pub async fn test_answer_at(
    pool: &SqlitePool,
    participant_id: i64,
    position: usize,
) -> sqlx::Result<Option<TestAnswerRow>> {
    sqlx::query_as::<_, TestAnswerRow>(
        "SELECT position, question_index, environment_id, option_order, choice_position,
                chosen_hypothesis, correct, confidence, shown_at, answered_at
         FROM test_answers WHERE participant_id = ? AND position = ?",
    )
    .bind(participant_id)
    .bind(position as i64)
    .fetch_optional(pool)
    .await
}

pub async fn test_answers_of(
    pool: &SqlitePool,
    participant_id: i64,
) -> sqlx::Result<Vec<TestAnswerRow>> {
    sqlx::query_as::<_, TestAnswerRow>(
        "SELECT position, question_index, environment_id, option_order, choice_position,
                chosen_hypothesis, correct, confidence, shown_at, answered_at
         FROM test_answers WHERE participant_id = ? ORDER BY position",
    )
    .bind(participant_id)
    .fetch_all(pool)
    .await
}

pub async fn control_choice_of(
    pool: &SqlitePool,
    participant_id: i64,
) -> sqlx::Result<Option<String>> {
    let row: Option<(String,)> =
        sqlx::query_as("SELECT choice FROM control_answers WHERE participant_id = ?")
            .bind(participant_id)
            .fetch_optional(pool)
            .await?;
    Ok(row.map(|(c,)| c))
}

pub async fn demographics_of(
    pool: &SqlitePool,
    participant_id: i64,
) -> sqlx::Result<Option<(i64, String)>> {
    sqlx::query_as("SELECT age, gender FROM demographics WHERE participant_id = ?")
        .bind(participant_id)
        .fetch_optional(pool)
        .await
}
