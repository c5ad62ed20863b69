//! Answers: each recorded together with the step it completes, in one write
//! transaction, so that an answer is stored exactly once and the journey can
//! never skip or repeat a step.

use sqlx::{FromRow, SqliteConnection, SqlitePool};

use super::Participant;

use crate::driving::env::EnvId;
use crate::driving::hypotheses::HypIndex;
use crate::study::journey::StepKind;

/// What a step's answer holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Consent,
    Instructions,
    Training {
        position: usize,
        environment_id: EnvId,
        replays: u32,
    },
    Test {
        position: usize,
        question_index: usize,
        environment_id: EnvId,
        /// Hypothesis index of each option, in the order shown.
        option_order: [HypIndex; 4],
        choice_position: usize,
        chosen_hypothesis: HypIndex,
        correct: bool,
        confidence: u8,
        /// How the options were watched (None without the page's script).
        viewing: OptionViewing,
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

/// How a test page's four options were watched, in the order shown, as the
/// page's script counted it: `None` where the script did not run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OptionViewing {
    /// Replays of each option.
    pub replays: Option<[u32; 4]>,
    /// Whether each option was played to its end before the answer.
    pub played: Option<[bool; 4]>,
}

impl OptionViewing {
    fn replays_json(&self) -> Option<String> {
        self.replays
            .map(|r| serde_json::to_string(&r).expect("numbers serialise"))
    }
    fn played_json(&self) -> Option<String> {
        self.played
            .map(|p| serde_json::to_string(&p.map(u8::from)).expect("numbers serialise"))
    }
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

    /// Whether storing this answer completes the participation: the
    /// demographics are every journey's last step (`study::journey`).
    pub fn completes(&self) -> bool {
        self.kind() == StepKind::Demographics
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

/// The first statements of every answer's SQL: the participant advanced
/// from `step` (?5) to the next, if and only if they are at it, returned
/// as stored; then, only if that row changed, the step's event: its first
/// showing kept (now, ?1, if it was never recorded) and its answer time
/// set. `changes()` is the row count of the statement before, so a
/// participant no longer at `step` gets nothing written at all.
macro_rules! advance_sql {
    () => {
        "UPDATE participants SET step = step + 1, last_active_at = ?1,
             control_passed = COALESCE(?2, control_passed),
             status = CASE WHEN ?3 THEN 'completed' ELSE status END,
             completed_at = CASE WHEN ?3 THEN ?1 ELSE completed_at END
         WHERE id = ?4 AND step = ?5
         RETURNING *;
         INSERT INTO step_events (participant_id, step, kind, shown_at, answered_at)
             SELECT ?4, ?5, ?6, ?1, ?1 WHERE changes() = 1
             ON CONFLICT (participant_id, step) DO UPDATE SET answered_at = excluded.answered_at;"
    };
}

/// The step's first showing, for the answer rows that keep it.
macro_rules! shown_at_sql {
    () => {
        "(SELECT shown_at FROM step_events WHERE participant_id = ?4 AND step = ?5)"
    };
}

/// Each answer kind's SQL: `advance_sql!`, then the answer's own row,
/// written only if the step's event was (`changes()` again). One string,
/// so the whole answer is one round trip to the connection's thread
/// (parameters ?7 on are the answer's).
const ADVANCE_ONLY: &str = advance_sql!();
const TRAINING: &str = concat!(
    advance_sql!(),
    "INSERT INTO training_views (participant_id, position, environment_id, shown_at,
         finished_at, replays)
     SELECT ?4, ?7, ?8, ",
    shown_at_sql!(),
    ", ?1, ?9 WHERE changes() = 1;"
);
const TEST: &str = concat!(
    advance_sql!(),
    "INSERT INTO test_answers (participant_id, position, question_index, environment_id,
         option_order, choice_position, chosen_hypothesis, correct, confidence, shown_at,
         answered_at, option_replays, options_played)
     SELECT ?4, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ",
    shown_at_sql!(),
    ", ?1, ?15, ?16 WHERE changes() = 1;"
);
const CONTROL: &str = concat!(
    advance_sql!(),
    "INSERT INTO control_answers (participant_id, choice, passed, answered_at)
     SELECT ?4, ?7, ?8, ?1 WHERE changes() = 1;"
);
const DEMOGRAPHICS: &str = concat!(
    advance_sql!(),
    "INSERT INTO demographics (participant_id, age, gender, answered_at)
     SELECT ?4, ?7, ?8, ?1 WHERE changes() = 1;"
);

/// Stores the answer of step `step` and advances the participant to the
/// next step, if and only if they are at `step`; the last answer (see
/// [`Answer::completes`]) completes the participation. Inside a write transaction
/// the caller holds (the server's is [`super::Writer`]'s group commit).
/// Returns the participant as stored after it, or None if they were no
/// longer at `step` (a concurrent submit won): then nothing was written.
///
/// All of it is one query of several statements (`advance_sql!` and the
/// answer's row), so one round trip to SQLite's thread: the writer, which
/// runs every save in turn, spends its time in SQLite rather than in
/// switching threads (docs/server.md).
pub async fn record_answer_in(
    tx: &mut SqliteConnection,
    participant_id: i64,
    step: u32,
    answer: &Answer,
    now_ms: i64,
) -> sqlx::Result<Option<Participant>> {
    let control_passed = match answer {
        Answer::Control { passed, .. } => Some(*passed),
        _ => None,
    };
    let sql = match answer {
        Answer::Consent | Answer::Instructions => ADVANCE_ONLY,
        Answer::Training { .. } => TRAINING,
        Answer::Test { .. } => TEST,
        Answer::Control { .. } => CONTROL,
        Answer::Demographics { .. } => DEMOGRAPHICS,
    };
    let query = sqlx::query_as::<_, Participant>(sql)
        .bind(now_ms)
        .bind(control_passed)
        .bind(answer.completes())
        .bind(participant_id)
        .bind(step)
        .bind(answer.kind().name());
    let query = match answer {
        Answer::Consent | Answer::Instructions => query,
        Answer::Training {
            position,
            environment_id,
            replays,
        } => query
            .bind(*position as i64)
            .bind(environment_id.as_i64())
            .bind(*replays),
        Answer::Test {
            position,
            question_index,
            environment_id,
            option_order,
            choice_position,
            chosen_hypothesis,
            correct,
            confidence,
            viewing,
        } => query
            .bind(*position as i64)
            .bind(*question_index as i64)
            .bind(environment_id.as_i64())
            .bind(OptionOrder::from(*option_order))
            .bind(*choice_position as i64)
            .bind(chosen_hypothesis.as_i64())
            .bind(*correct)
            .bind(*confidence)
            .bind(viewing.replays_json())
            .bind(viewing.played_json()),
        Answer::Control { choice, passed } => query.bind(choice.as_str()).bind(*passed),
        Answer::Demographics { age, gender } => query.bind(*age).bind(gender.as_str()),
    };
    // Every statement runs to its end (`fetch_all`: a row limit would stop
    // the query after the participant's row); only the UPDATE returns rows.
    let mut advanced = query.fetch_all(&mut *tx).await?;
    debug_assert!(advanced.len() <= 1, "one participant per id");
    Ok(advanced.pop())
}

/// The hypothesis index of each of a test question's four options, in the
/// order shown: a column of JSON text (`[9,1,4,2]`), read and written
/// typed, so that a stored order is four indices or its row does not read.
pub type OptionOrder = sqlx::types::Json<[HypIndex; 4]>;

/// A stored test answer.
#[derive(Debug, Clone, FromRow, PartialEq)]
pub struct TestAnswerRow {
    pub position: i64,
    pub question_index: i64,
    pub environment_id: i64,
    pub option_order: OptionOrder,
    pub choice_position: i64,
    pub chosen_hypothesis: i64,
    pub correct: bool,
    pub confidence: i64,
    pub shown_at: i64,
    pub answered_at: i64,
    /// JSON arrays of four (replays; played 0/1), NULL without the script.
    pub option_replays: Option<String>,
    pub options_played: Option<String>,
}

pub async fn test_answer_at(
    pool: &SqlitePool,
    participant_id: i64,
    position: usize,
) -> sqlx::Result<Option<TestAnswerRow>> {
    sqlx::query_as::<_, TestAnswerRow>(
        "SELECT position, question_index, environment_id, option_order, choice_position,
                chosen_hypothesis, correct, confidence, shown_at, answered_at,
                option_replays, options_played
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
                chosen_hypothesis, correct, confidence, shown_at, answered_at,
                option_replays, options_played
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
