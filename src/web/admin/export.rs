//! The exports: `participants.csv`, `responses.csv`, `training.csv`, their
//! `codebook.csv`, `study.json`, and `bundle.zip` with all of them. Each
//! CSV's header and its codebook rows come from one column list, so they
//! cannot drift apart. Rows are read from one read transaction (a
//! consistent snapshot, also while participants keep answering) and
//! streamed: the first bytes leave at once and memory stays bounded (the
//! per-participant scores, a few bytes each, are the only thing held).
//! `exemplar export` writes the same files offline through the same code.

use std::collections::HashMap;

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use futures_util::TryStreamExt;
use serde::Serialize;
use sqlx::{FromRow, SqliteConnection, SqlitePool};
use tokio::sync::mpsc;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::Query;
use super::iso_time;
use crate::store;
use crate::study::scoring::{ParticipantScore, confidence_score};
use crate::study::snapshot::PlanSnapshot;
use crate::study::{Condition, Mode, Platform, Status};

/// One column of an export, as the codebook describes it.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Column {
    pub name: &'static str,
    /// integer, number, boolean (0/1), text, time (RFC 3339 UTC), list
    /// (values separated by `;`).
    pub kind: &'static str,
    pub unit: &'static str,
    pub meaning: &'static str,
    pub allowed: &'static str,
}

const fn col(
    name: &'static str,
    kind: &'static str,
    unit: &'static str,
    meaning: &'static str,
    allowed: &'static str,
) -> Column {
    Column {
        name,
        kind,
        unit,
        meaning,
        allowed,
    }
}

const CONDITIONS: &str = "exact; det-reward; det-euclid; strategy; prob-reward; prob-euclid; random; coverage-random; coverage-noise";
const STRATEGIES: &str = "merge_ahead; merge_behind; brake_follow; brake_pass; tailgate_speed_up; tailgate_yield; other_merge; other_forward; merge_abandoned (a merge that does not end in the right lane; see docs/model.md)";

pub const PARTICIPANT_COLUMNS: &[Column] = &[
    col(
        "participant_id",
        "integer",
        "",
        "The participant's id in this database",
        "1, 2, …",
    ),
    col(
        "worker_id_hash",
        "text",
        "",
        "HMAC-SHA-256 of the platform's worker id (pseudonymous; the key is kept outside the database); empty for direct links",
        "64 hex digits or empty",
    ),
    col(
        "platform",
        "text",
        "",
        "Where the participant came from",
        "mturk; prolific; direct",
    ),
    col(
        "mode",
        "text",
        "",
        "Pool counted apart: MTurk sandbox, live, or debug (direct links)",
        "sandbox; live; debug",
    ),
    col(
        "condition",
        "text",
        "",
        "Assigned condition (DESIGN §5)",
        CONDITIONS,
    ),
    col(
        "status",
        "text",
        "",
        "Where the participant is",
        "in_progress; completed",
    ),
    col(
        "excluded",
        "boolean",
        "",
        "Excluded from analysis: failed the control question or excluded by hand",
        "0; 1",
    ),
    col(
        "exclusion",
        "text",
        "",
        "Why excluded",
        "none; control_failed; by_hand; control_failed+by_hand",
    ),
    col(
        "exclusion_reason",
        "text",
        "",
        "The experimenter's reason for a hand exclusion",
        "free text or empty",
    ),
    col(
        "control_answer",
        "text",
        "",
        "Answer to the control question (the two possible driving goals)",
        "follow-or-overtake; merge-or-forward; left-or-stop; fast-or-slow; empty if not reached",
    ),
    col(
        "control_passed",
        "boolean",
        "",
        "Whether the control answer is right (merge-or-forward)",
        "0; 1; empty if not reached",
    ),
    col(
        "age",
        "integer",
        "years",
        "Self-reported age",
        "18–120 or empty",
    ),
    col(
        "gender",
        "text",
        "",
        "Self-reported gender",
        "female; male; other; undisclosed; empty",
    ),
    col(
        "answered",
        "integer",
        "questions",
        "Test questions answered",
        "0–6",
    ),
    col(
        "correct",
        "integer",
        "questions",
        "Test questions answered correctly (chose θ*'s trajectory)",
        "0–6",
    ),
    col(
        "total_score",
        "integer",
        "points",
        "Sum of the answers' confidence scores (+confidence if correct, −confidence if wrong)",
        "−30…30",
    ),
    col(
        "accuracy",
        "number",
        "share",
        "correct / answered",
        "0…1 or empty",
    ),
    col("created_at", "time", "UTC", "Arrival", "RFC 3339"),
    col("last_active_at", "time", "UTC", "Last answer", "RFC 3339"),
    col(
        "completed_at",
        "time",
        "UTC",
        "Completion (the last answer)",
        "RFC 3339 or empty",
    ),
    col(
        "consent_seconds",
        "number",
        "s",
        "Time on the consent page (shown to answered)",
        "≥ 0 or empty",
    ),
    col(
        "instructions_seconds",
        "number",
        "s",
        "Time on the instructions",
        "≥ 0 or empty",
    ),
    col(
        "training_seconds",
        "number",
        "s",
        "Total time on the training examples",
        "≥ 0 or empty",
    ),
    col(
        "test_seconds",
        "number",
        "s",
        "Total time on the six test questions",
        "≥ 0 or empty",
    ),
    col(
        "control_seconds",
        "number",
        "s",
        "Time on the control question",
        "≥ 0 or empty",
    ),
    col(
        "demographics_seconds",
        "number",
        "s",
        "Time on the age and gender page",
        "≥ 0 or empty",
    ),
    col(
        "training_examples_seen",
        "integer",
        "examples",
        "Training examples completed",
        "0–10",
    ),
    col(
        "replays",
        "integer",
        "replays",
        "Replays of training scenes (counted by the page's script; 0 without JavaScript)",
        "≥ 0",
    ),
    col(
        "plan_id",
        "integer",
        "",
        "The plan snapshot they were served (study.json: plans)",
        "id or empty",
    ),
    col(
        "assignment_id",
        "text",
        "",
        "MTurk assignment id (for approving and paying)",
        "text or empty",
    ),
    col("hit_id", "text", "", "MTurk HIT id", "text or empty"),
    col(
        "prolific_study_id",
        "text",
        "",
        "Prolific STUDY_ID",
        "text or empty",
    ),
    col(
        "prolific_session_id",
        "text",
        "",
        "Prolific SESSION_ID",
        "text or empty",
    ),
];

/// The columns responses.csv and training.csv share: whose row it is.
const PARTICIPANT_ID: Column = col(
    "participant_id",
    "integer",
    "",
    "participants.csv participant_id",
    "1, 2, …",
);
const MODE: Column = col(
    "mode",
    "text",
    "",
    "The participant's mode",
    "sandbox; live; debug",
);
const CONDITION: Column = col(
    "condition",
    "text",
    "",
    "The participant's condition",
    CONDITIONS,
);
const GOAL: Column = col(
    "goal",
    "text",
    "",
    "The environment's goal",
    "merge_right; forward",
);

pub const RESPONSE_COLUMNS: &[Column] = &[
    PARTICIPANT_ID,
    MODE,
    CONDITION,
    col(
        "valid",
        "boolean",
        "",
        "The participant completed, passed the control question and is not excluded",
        "0; 1",
    ),
    col(
        "position",
        "integer",
        "",
        "Position of the question as shown to this participant",
        "1–6",
    ),
    col(
        "question_index",
        "integer",
        "",
        "Index of the question in the plan (the same question for every participant)",
        "0–5",
    ),
    col(
        "environment_id",
        "integer",
        "",
        "Test environment (docs/model.md: ids)",
        "0–21215",
    ),
    GOAL,
    col(
        "theta_star_strategy",
        "text",
        "",
        "Strategy of θ*'s trajectory there (the right answer's)",
        STRATEGIES,
    ),
    col(
        "option_hypotheses",
        "list",
        "",
        "Hypothesis index (in Θ) of options A;B;C;D as shown",
        "4 indices",
    ),
    col(
        "option_strategies",
        "list",
        "",
        "Strategy of options A;B;C;D as shown",
        "4 strategies",
    ),
    col(
        "choice",
        "text",
        "",
        "The option chosen, as shown",
        "A; B; C; D",
    ),
    col(
        "chosen_hypothesis",
        "integer",
        "",
        "Hypothesis index of the chosen option",
        "index in Θ",
    ),
    col(
        "chosen_strategy",
        "text",
        "",
        "Strategy of the chosen option",
        STRATEGIES,
    ),
    col(
        "correct",
        "boolean",
        "",
        "The chosen option is θ*'s trajectory",
        "0; 1",
    ),
    col(
        "confidence",
        "integer",
        "points",
        "Self-reported confidence",
        "1–5",
    ),
    col(
        "confidence_score",
        "integer",
        "points",
        "+confidence if correct, −confidence if wrong (paper §6.1)",
        "−5…5",
    ),
    col(
        "helpful_environments",
        "integer",
        "examples",
        "Paper §6.2: training examples in the answer's strategy, or minus those in the other strategy of its class if none",
        "−10…10 or empty",
    ),
    col(
        "shown_at",
        "time",
        "UTC",
        "When the question was first shown",
        "RFC 3339",
    ),
    col(
        "answered_at",
        "time",
        "UTC",
        "When it was answered",
        "RFC 3339",
    ),
    col(
        "seconds_to_answer",
        "number",
        "s",
        "answered_at − shown_at",
        "≥ 0",
    ),
];

pub const TRAINING_COLUMNS: &[Column] = &[
    PARTICIPANT_ID,
    MODE,
    CONDITION,
    col(
        "position",
        "integer",
        "",
        "Position in the condition's training sequence",
        "1–10",
    ),
    col(
        "environment_id",
        "integer",
        "",
        "Training environment",
        "0–21215",
    ),
    GOAL,
    col(
        "strategy",
        "text",
        "",
        "Strategy of θ*'s trajectory shown",
        STRATEGIES,
    ),
    col(
        "shown_at",
        "time",
        "UTC",
        "When the example was first shown",
        "RFC 3339",
    ),
    col(
        "finished_at",
        "time",
        "UTC",
        "When the participant went on",
        "RFC 3339",
    ),
    col(
        "seconds_on_page",
        "number",
        "s",
        "finished_at − shown_at",
        "≥ 0",
    ),
    col(
        "replays",
        "integer",
        "replays",
        "Replays of the scene (0 without JavaScript)",
        "≥ 0",
    ),
];

pub const CODEBOOK_COLUMNS: &[Column] = &[
    col(
        "file",
        "text",
        "",
        "The export the column belongs to",
        "participants.csv; responses.csv; training.csv",
    ),
    col("column", "text", "", "Column name (the file's header)", ""),
    col(
        "type",
        "text",
        "",
        "integer; number; boolean (0/1); text; time (RFC 3339, UTC); list (values separated by ;)",
        "",
    ),
    col("unit", "text", "", "Unit of the values, if any", ""),
    col("meaning", "text", "", "What the column holds", ""),
    col("allowed_values", "text", "", "The values it can take", ""),
];

/// The three data files with their columns.
pub const FILES: [(&str, &[Column]); 3] = [
    ("participants.csv", PARTICIPANT_COLUMNS),
    ("responses.csv", RESPONSE_COLUMNS),
    ("training.csv", TRAINING_COLUMNS),
];

/// What an export includes.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportFilter {
    /// One mode (live by default) or every mode.
    pub mode: Option<Mode>,
    /// Include participants excluded from analysis (flagged) or not.
    pub include_excluded: bool,
}

impl Default for ExportFilter {
    fn default() -> Self {
        ExportFilter {
            mode: Some(Mode::Live),
            include_excluded: true,
        }
    }
}

impl ExportFilter {
    /// `mode` (sandbox, live, debug or all; default live) and `excluded`
    /// (include or omit; default include). A bad value is a 400 naming it.
    pub fn parse(params: &HashMap<String, String>) -> Result<ExportFilter, WebError> {
        let mut f = ExportFilter::default();
        for (k, v) in params {
            match k.as_str() {
                "mode" if v == "all" => f.mode = None,
                "mode" => {
                    f.mode = Some(
                        v.parse::<Mode>()
                            .map_err(|e| WebError::AdminInvalid(format!("mode: {e}, or all")))?,
                    )
                }
                "excluded" => {
                    f.include_excluded = match v.as_str() {
                        "include" => true,
                        "omit" => false,
                        _ => {
                            return Err(WebError::AdminInvalid(format!(
                                "excluded: {v:?} is not include or omit"
                            )));
                        }
                    }
                }
                _ => {
                    return Err(WebError::AdminInvalid(format!(
                        "{k}: not a filter of the exports (mode, excluded)"
                    )));
                }
            }
        }
        Ok(f)
    }
}

/// A text cell that a spreadsheet would run as a formula gets a leading `'`.
pub fn neutralise(text: &str) -> String {
    match text.chars().next() {
        Some('=' | '+' | '-' | '@' | '\t' | '\r') => format!("'{text}"),
        _ => text.to_string(),
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

fn secs(ms: Option<i64>) -> String {
    ms.map(|ms| format!("{:.3}", ms as f64 / 1000.0))
        .unwrap_or_default()
}

fn flag(b: bool) -> &'static str {
    if b { "1" } else { "0" }
}

/// Chunks of an export on their way to the client or a file.
pub type Chunks = mpsc::Sender<Result<Bytes, std::io::Error>>;

/// Where an export's bytes go.
enum Out {
    /// To a streamed response, in chunks.
    Stream(Chunks),
    /// Into memory (the bundle and the offline export).
    Memory(Vec<u8>),
}

/// A CSV writer that hands its bytes on in chunks of about 32 KiB.
struct ChunkedCsv {
    csv: csv::Writer<Vec<u8>>,
    out: Out,
}

/// The receiver went away (the client disconnected): stop quietly.
#[derive(Debug)]
struct Gone;

impl ChunkedCsv {
    fn new(out: Out) -> ChunkedCsv {
        ChunkedCsv {
            csv: Self::writer(),
            out,
        }
    }

    fn writer() -> csv::Writer<Vec<u8>> {
        csv::WriterBuilder::new().from_writer(Vec::with_capacity(40 * 1024))
    }

    async fn row<I, S>(&mut self, record: I) -> Result<(), Gone>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<[u8]>,
    {
        self.csv
            .write_record(record)
            .expect("writing CSV into memory cannot fail");
        if self.csv.get_ref().len() >= 32 * 1024 {
            self.flush().await?;
        }
        Ok(())
    }

    async fn header(&mut self, columns: &[Column]) -> Result<(), Gone> {
        self.row(columns.iter().map(|c| c.name)).await?;
        // The header leaves at once: the first byte does not wait for rows.
        self.flush().await
    }

    async fn flush(&mut self) -> Result<(), Gone> {
        let full = std::mem::replace(&mut self.csv, Self::writer());
        let bytes = full.into_inner().expect("flushing into memory cannot fail");
        if bytes.is_empty() {
            return Ok(());
        }
        match &mut self.out {
            Out::Stream(tx) => tx.send(Ok(Bytes::from(bytes))).await.map_err(|_| Gone),
            Out::Memory(v) => {
                v.extend_from_slice(&bytes);
                Ok(())
            }
        }
    }
}

/// Which file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CsvFile {
    Participants,
    Responses,
    Training,
    Codebook,
}

impl CsvFile {
    pub fn name(self) -> &'static str {
        match self {
            CsvFile::Participants => "participants.csv",
            CsvFile::Responses => "responses.csv",
            CsvFile::Training => "training.csv",
            CsvFile::Codebook => "codebook.csv",
        }
    }
}

#[derive(FromRow)]
struct ExportParticipant {
    id: i64,
    platform: Platform,
    mode: Mode,
    condition: Condition,
    status: Status,
    worker_hash: Option<String>,
    assignment_id: Option<String>,
    hit_id: Option<String>,
    prolific_study_id: Option<String>,
    prolific_session_id: Option<String>,
    plan_id: Option<i64>,
    control_passed: Option<bool>,
    control_choice: Option<String>,
    age: Option<i64>,
    gender: Option<String>,
    exclusion_reason: Option<String>,
    created_at: i64,
    last_active_at: i64,
    completed_at: Option<i64>,
    training_seen: i64,
    replays: i64,
    consent_ms: Option<i64>,
    instructions_ms: Option<i64>,
    training_ms: Option<i64>,
    test_ms: Option<i64>,
    control_ms: Option<i64>,
    demographics_ms: Option<i64>,
}

const EXPORT_PARTICIPANTS: &str = "SELECT p.id, p.platform, p.mode, p.condition, p.status,
        p.worker_hash, p.assignment_id, p.hit_id, p.prolific_study_id, p.prolific_session_id,
        p.plan_id, p.control_passed, c.choice AS control_choice, d.age, d.gender,
        e.reason AS exclusion_reason, p.created_at, p.last_active_at, p.completed_at,
        COALESCE(t.seen, 0) AS training_seen, COALESCE(t.replays, 0) AS replays,
        s.consent_ms, s.instructions_ms, s.training_ms, s.test_ms, s.control_ms, s.demographics_ms
     FROM participants p
     LEFT JOIN exclusions e ON e.participant_id = p.id
     LEFT JOIN control_answers c ON c.participant_id = p.id
     LEFT JOIN demographics d ON d.participant_id = p.id
     LEFT JOIN (SELECT participant_id, COUNT(*) AS seen, SUM(replays) AS replays
                FROM training_views GROUP BY participant_id) t ON t.participant_id = p.id
     LEFT JOIN (SELECT participant_id,
                  SUM(CASE WHEN kind = 'consent' THEN answered_at - shown_at END) AS consent_ms,
                  SUM(CASE WHEN kind = 'instructions' THEN answered_at - shown_at END) AS instructions_ms,
                  SUM(CASE WHEN kind = 'training' THEN answered_at - shown_at END) AS training_ms,
                  SUM(CASE WHEN kind = 'test' THEN answered_at - shown_at END) AS test_ms,
                  SUM(CASE WHEN kind = 'control' THEN answered_at - shown_at END) AS control_ms,
                  SUM(CASE WHEN kind = 'demographics' THEN answered_at - shown_at END) AS demographics_ms
                FROM step_events GROUP BY participant_id) s ON s.participant_id = p.id
     WHERE p.study_id = ?1 AND (?2 IS NULL OR p.mode = ?2)
       AND (?3 = 1 OR (COALESCE(p.control_passed, 1) = 1 AND e.participant_id IS NULL))
     ORDER BY p.id";

/// The scores of every participant (the only per-participant state an
/// export keeps in memory).
async fn scores(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
) -> sqlx::Result<HashMap<i64, ParticipantScore>> {
    let rows: Vec<(i64, bool, i64)> = sqlx::query_as(
        "SELECT a.participant_id, a.correct, a.confidence FROM test_answers a
         CROSS JOIN participants p ON p.id = a.participant_id
         WHERE p.study_id = ?1 AND (?2 IS NULL OR p.mode = ?2) ORDER BY a.participant_id",
    )
    .bind(study_id)
    .bind(filter.mode)
    .fetch_all(&mut *conn)
    .await?;
    let mut out: HashMap<i64, Vec<(bool, u8)>> = HashMap::new();
    for (id, correct, confidence) in rows {
        out.entry(id)
            .or_default()
            .push((correct, confidence.clamp(1, 5) as u8));
    }
    Ok(out
        .into_iter()
        .map(|(id, answers)| (id, ParticipantScore::of(answers)))
        .collect())
}

async fn write_participants(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    w: &mut ChunkedCsv,
) -> anyhow::Result<Result<(), Gone>> {
    if let Err(g) = w.header(PARTICIPANT_COLUMNS).await {
        return Ok(Err(g));
    }
    let scores = scores(conn, study_id, filter).await?;
    let mut rows = sqlx::query_as::<_, ExportParticipant>(EXPORT_PARTICIPANTS)
        .bind(study_id)
        .bind(filter.mode)
        .bind(filter.include_excluded)
        .fetch(&mut *conn);
    while let Some(p) = rows.try_next().await? {
        let score = scores.get(&p.id).copied().unwrap_or_default();
        let failed = p.control_passed == Some(false);
        let by_hand = p.exclusion_reason.is_some();
        let exclusion = match (failed, by_hand) {
            (false, false) => "none",
            (true, false) => "control_failed",
            (false, true) => "by_hand",
            (true, true) => "control_failed+by_hand",
        };
        let record = [
            p.id.to_string(),
            opt(p.worker_hash),
            p.platform.to_string(),
            p.mode.to_string(),
            p.condition.to_string(),
            p.status.to_string(),
            flag(failed || by_hand).into(),
            exclusion.into(),
            neutralise(&opt(p.exclusion_reason)),
            neutralise(&opt(p.control_choice)),
            opt(p.control_passed.map(flag)),
            opt(p.age),
            neutralise(&opt(p.gender)),
            score.answered.to_string(),
            score.correct.to_string(),
            score.total.to_string(),
            opt(score.accuracy().map(|a| format!("{a:.6}"))),
            iso_time(p.created_at),
            iso_time(p.last_active_at),
            opt(p.completed_at.map(iso_time)),
            secs(p.consent_ms),
            secs(p.instructions_ms),
            secs(p.training_ms),
            secs(p.test_ms),
            secs(p.control_ms),
            secs(p.demographics_ms),
            p.training_seen.to_string(),
            p.replays.to_string(),
            opt(p.plan_id),
            neutralise(&opt(p.assignment_id)),
            neutralise(&opt(p.hit_id)),
            neutralise(&opt(p.prolific_study_id)),
            neutralise(&opt(p.prolific_session_id)),
        ];
        debug_assert_eq!(record.len(), PARTICIPANT_COLUMNS.len());
        if let Err(g) = w.row(&record).await {
            return Ok(Err(g));
        }
    }
    Ok(w.flush().await)
}

fn valid_clause(filter: &ExportFilter) -> &'static str {
    if filter.include_excluded {
        ""
    } else {
        " AND COALESCE(p.control_passed, 1) = 1 AND e.participant_id IS NULL"
    }
}

async fn write_responses(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    w: &mut ChunkedCsv,
) -> anyhow::Result<Result<(), Gone>> {
    if let Err(g) = w.header(RESPONSE_COLUMNS).await {
        return Ok(Err(g));
    }
    let plans = store::plan_snapshots(conn).await?;
    let mut rows = store::export_rows::<store::ResponseRow>(
        &mut *conn,
        store::RESPONSE_ROW_SELECT,
        "a",
        valid_clause(filter),
        study_id,
        filter.mode,
    );
    while let Some(a) = rows.try_next().await? {
        let order: Vec<usize> = serde_json::from_str(&a.option_order).map_err(|e| {
            anyhow::anyhow!(
                "participant {}'s stored option order {:?} does not parse: {e}",
                a.participant_id,
                a.option_order
            )
        })?;
        let plan = a.plan_id.and_then(|id| plans.get(&id));
        let question = plan.and_then(|p| p.questions.get(a.question_index as usize));
        let strategy_of = |h: usize| -> String {
            question
                .and_then(|q| q.options.iter().find(|o| o.hypothesis == h))
                .map(|o| o.strategy.clone())
                .unwrap_or_default()
        };
        let confidence = a.confidence.clamp(1, 5) as u8;
        let record = [
            a.participant_id.to_string(),
            a.mode.to_string(),
            a.condition.to_string(),
            flag(a.valid).into(),
            (a.position + 1).to_string(),
            a.question_index.to_string(),
            a.environment_id.to_string(),
            question.map(|q| q.goal.clone()).unwrap_or_default(),
            question.map(|q| q.strategy.clone()).unwrap_or_default(),
            order
                .iter()
                .map(|h| h.to_string())
                .collect::<Vec<_>>()
                .join(";"),
            order
                .iter()
                .map(|&h| strategy_of(h))
                .collect::<Vec<_>>()
                .join(";"),
            super::super::OPTION_LETTERS
                .get(a.choice_position as usize)
                .map(|c| c.to_string())
                .unwrap_or_default(),
            a.chosen_hypothesis.to_string(),
            strategy_of(a.chosen_hypothesis as usize),
            flag(a.correct).into(),
            a.confidence.to_string(),
            confidence_score(a.correct, confidence).to_string(),
            opt(plan.and_then(|p| p.helpful_environments(a.condition, a.question_index as usize))),
            iso_time(a.shown_at),
            iso_time(a.answered_at),
            secs(Some(a.answered_at - a.shown_at)),
        ];
        debug_assert_eq!(record.len(), RESPONSE_COLUMNS.len());
        if let Err(g) = w.row(&record).await {
            return Ok(Err(g));
        }
    }
    Ok(w.flush().await)
}

async fn write_training(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    w: &mut ChunkedCsv,
) -> anyhow::Result<Result<(), Gone>> {
    if let Err(g) = w.header(TRAINING_COLUMNS).await {
        return Ok(Err(g));
    }
    let plans = store::plan_snapshots(conn).await?;
    let mut rows = store::export_rows::<store::TrainingRow>(
        &mut *conn,
        store::TRAINING_ROW_SELECT,
        "t",
        valid_clause(filter),
        study_id,
        filter.mode,
    );
    while let Some(t) = rows.try_next().await? {
        let example = t
            .plan_id
            .and_then(|id| plans.get(&id))
            .and_then(|p| p.condition(t.condition))
            .and_then(|c| c.examples.get(t.position as usize));
        let record = [
            t.participant_id.to_string(),
            t.mode.to_string(),
            t.condition.to_string(),
            (t.position + 1).to_string(),
            t.environment_id.to_string(),
            example.map(|e| e.goal.clone()).unwrap_or_default(),
            example.map(|e| e.strategy.clone()).unwrap_or_default(),
            iso_time(t.shown_at),
            iso_time(t.finished_at),
            secs(Some(t.finished_at - t.shown_at)),
            t.replays.to_string(),
        ];
        if let Err(g) = w.row(&record).await {
            return Ok(Err(g));
        }
    }
    Ok(w.flush().await)
}

async fn write_codebook(w: &mut ChunkedCsv) -> Result<(), Gone> {
    w.header(CODEBOOK_COLUMNS).await?;
    for (file, columns) in FILES {
        for c in columns {
            w.row([file, c.name, c.kind, c.unit, c.meaning, c.allowed])
                .await?;
        }
    }
    w.flush().await
}

async fn write_file(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    file: CsvFile,
    w: &mut ChunkedCsv,
) -> anyhow::Result<Result<(), Gone>> {
    match file {
        CsvFile::Participants => write_participants(conn, study_id, filter, w).await,
        CsvFile::Responses => write_responses(conn, study_id, filter, w).await,
        CsvFile::Training => write_training(conn, study_id, filter, w).await,
        CsvFile::Codebook => Ok(write_codebook(w).await),
    }
}

/// Streams one CSV file into `out`, from one read transaction.
pub async fn stream_file(
    pool: SqlitePool,
    study_id: String,
    filter: ExportFilter,
    file: CsvFile,
    out: Chunks,
) {
    let mut w = ChunkedCsv::new(Out::Stream(out.clone()));
    let result: anyhow::Result<Result<(), Gone>> = async {
        let mut tx = pool.begin().await?;
        let r = write_file(&mut tx, &study_id, &filter, file, &mut w).await;
        tx.rollback().await?;
        r
    }
    .await;
    if let Err(e) = result {
        // The status line has gone already: end the body with an error so
        // that the client sees a broken download, never a short file.
        tracing::error!("export {}: {e:#}", file.name());
        let _ = out
            .send(Err(std::io::Error::other(format!("export failed: {e}"))))
            .await;
    }
}

fn attachment(name: &str, content_type: &'static str, body: Body) -> Response {
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    r
}

/// Streams `file` under the filter of `params` (a bad filter is a 400).
fn stream_csv(
    state: &AppState,
    params: &HashMap<String, String>,
    file: CsvFile,
) -> Result<Response, WebError> {
    let filter = ExportFilter::parse(params)?;
    let (tx, rx) = mpsc::channel(4);
    tokio::spawn(stream_file(
        state.pool.clone(),
        state.config.study.id.clone(),
        filter,
        file,
        tx,
    ));
    Ok(attachment(
        file.name(),
        "text/csv; charset=utf-8",
        Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx)),
    ))
}

/// `GET /admin/export/participants.csv?mode=live&excluded=include`.
pub async fn export_participants_csv(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    stream_csv(&state, &params, CsvFile::Participants)
}

/// `GET /admin/export/responses.csv`.
pub async fn export_responses_csv(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    stream_csv(&state, &params, CsvFile::Responses)
}

/// `GET /admin/export/training.csv`.
pub async fn export_training_csv(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    stream_csv(&state, &params, CsvFile::Training)
}

/// `GET /admin/export/codebook.csv`.
pub async fn export_codebook_csv(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    stream_csv(&state, &params, CsvFile::Codebook)
}

/// What `study.json` holds.
#[derive(Debug, Serialize)]
pub struct StudyDescription {
    pub software: &'static str,
    pub software_version: &'static str,
    pub exported_at: String,
    pub study_id: String,
    pub filter: serde_json::Value,
    /// The study configuration (None offline, where only the database is read).
    pub configuration: Option<serde_json::Value>,
    /// The model constants, Θ, θ* and the normalisation of the served
    /// domain (None offline).
    pub model: Option<serde_json::Value>,
    /// Every plan the server has served, by id (`plan_id` in the CSVs),
    /// each with its domain's cache key and software version.
    pub plans: Vec<PlanEntry>,
}

#[derive(Debug, Serialize)]
pub struct PlanEntry {
    pub id: i64,
    pub plan: PlanSnapshot,
}

/// Builds `study.json` from the database (plans) and what the server knows.
pub async fn study_description(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
) -> anyhow::Result<StudyDescription> {
    // In id order (a BTreeMap's).
    let plans: Vec<PlanEntry> = store::plan_snapshots(conn)
        .await?
        .into_iter()
        .map(|(id, plan)| PlanEntry { id, plan })
        .collect();
    Ok(StudyDescription {
        software: env!("CARGO_PKG_NAME"),
        software_version: env!("CARGO_PKG_VERSION"),
        exported_at: iso_time(store::now_ms()),
        study_id: study_id.to_string(),
        filter: serde_json::json!({
            "mode": filter.mode.map_or("all", |m| m.name()),
            "excluded": if filter.include_excluded { "include" } else { "omit" },
        }),
        configuration,
        model,
        plans,
    })
}

fn server_description_parts(
    state: &AppState,
) -> (Option<serde_json::Value>, Option<serde_json::Value>) {
    let study = &state.config.study;
    let configuration = serde_json::json!({
        "study_id": study.id,
        "active_conditions": study.active_conditions,
        "target_per_condition": study.target_per_condition,
        "in_progress_cutoff_minutes": study.in_progress_cutoff_minutes,
        "seed": study.seed,
        "every": state.config.every,
    });
    let model = state.ready().ok().and_then(|r| {
        serde_json::to_value(crate::driving::describe::ModelDescription::of(&r.domain)).ok()
    });
    (Some(configuration), model)
}

/// `GET /admin/export/study.json`.
pub async fn export_study_json(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let filter = ExportFilter::parse(&params)?;
    let (configuration, model) = server_description_parts(&state);
    let mut conn = state.pool.acquire().await?;
    let d = study_description(
        &mut conn,
        &state.config.study.id,
        &filter,
        configuration,
        model,
    )
    .await?;
    let json = serde_json::to_vec_pretty(&d).map_err(anyhow::Error::from)?;
    Ok(attachment(
        "study.json",
        "application/json",
        Body::from(json),
    ))
}

/// Every export file, (name, bytes), all read from one read transaction
/// (one consistent snapshot of the database).
pub async fn all_files(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
) -> anyhow::Result<Vec<(&'static str, Vec<u8>)>> {
    let mut files = Vec::new();
    each_file(
        pool,
        study_id,
        filter,
        configuration,
        model,
        |name, bytes| {
            files.push((name, bytes));
            Ok(())
        },
    )
    .await?;
    Ok(files)
}

/// Hands each export file to `take` as soon as it is written, all read
/// from one read transaction.
async fn each_file(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
    mut take: impl FnMut(&'static str, Vec<u8>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let mut tx = pool.begin().await?;
    for file in [
        CsvFile::Participants,
        CsvFile::Responses,
        CsvFile::Training,
        CsvFile::Codebook,
    ] {
        let mut w = ChunkedCsv::new(Out::Memory(Vec::new()));
        write_file(&mut tx, study_id, filter, file, &mut w)
            .await?
            .expect("memory is never gone");
        let Out::Memory(bytes) = w.out else {
            unreachable!("written into memory")
        };
        take(file.name(), bytes)?;
    }
    let d = study_description(&mut tx, study_id, filter, configuration, model).await?;
    take("study.json", serde_json::to_vec_pretty(&d)?)?;
    tx.rollback().await?;
    Ok(())
}

/// The bundle of every export file: each is deflated on a blocking thread
/// while the next one is read (the same archive as [`zip_files`] of
/// [`all_files`]).
pub async fn bundle(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
) -> anyhow::Result<Vec<u8>> {
    let (tx, rx) = std::sync::mpsc::channel::<(&'static str, Vec<u8>)>();
    let zipper = tokio::task::spawn_blocking(move || {
        let mut zip = Zipper::new();
        for (name, bytes) in rx {
            zip.add(name, &bytes)?;
        }
        zip.finish()
    });
    let read = each_file(
        pool,
        study_id,
        filter,
        configuration,
        model,
        |name, bytes| {
            tx.send((name, bytes))
                .map_err(|_| anyhow::anyhow!("the bundle's zip thread stopped"))
        },
    )
    .await;
    drop(tx);
    let zipped = zipper.await?;
    read?;
    zipped
}

/// A zip archive being written in memory.
struct Zipper(zip::ZipWriter<std::io::Cursor<Vec<u8>>>);

impl Zipper {
    fn new() -> Zipper {
        Zipper(zip::ZipWriter::new(std::io::Cursor::new(Vec::new())))
    }

    fn add(&mut self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        use std::io::Write;
        // Deflate's fastest level: the CSV text still shrinks about
        // fivefold, in a fraction of the default level's time
        // (benches/admin.rs).
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .compression_level(Some(1));
        self.0.start_file(name, options)?;
        self.0.write_all(bytes)?;
        Ok(())
    }

    fn finish(self) -> anyhow::Result<Vec<u8>> {
        Ok(self.0.finish()?.into_inner())
    }
}

/// Zips the files (deflated).
pub fn zip_files(files: &[(&str, Vec<u8>)]) -> anyhow::Result<Vec<u8>> {
    let mut zip = Zipper::new();
    for (name, bytes) in files {
        zip.add(name, bytes)?;
    }
    zip.finish()
}

/// `GET /admin/export/bundle.zip`: every file above in one archive, built
/// in memory from one snapshot (see [`bundle`]).
pub async fn export_bundle_zip(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let filter = ExportFilter::parse(&params)?;
    let (configuration, model) = server_description_parts(&state);
    let zip = bundle(
        &state.pool,
        &state.config.study.id,
        &filter,
        configuration,
        model,
    )
    .await?;
    Ok(attachment("bundle.zip", "application/zip", Body::from(zip)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_a_spreadsheet_would_run_are_neutralised() {
        for (raw, safe) in [
            ("=HYPERLINK(\"x\")", "'=HYPERLINK(\"x\")"),
            ("+1", "'+1"),
            ("-cmd", "'-cmd"),
            ("@SUM(A1)", "'@SUM(A1)"),
            ("\tx", "'\tx"),
            ("plain", "plain"),
            ("", ""),
        ] {
            assert_eq!(neutralise(raw), safe);
        }
    }

    #[test]
    fn export_filters_default_to_live_with_excluded_and_name_bad_values() {
        let p = |pairs: &[(&str, &str)]| -> HashMap<String, String> {
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        };
        assert_eq!(
            ExportFilter::parse(&p(&[])).unwrap(),
            ExportFilter::default()
        );
        let f = ExportFilter::parse(&p(&[("mode", "all"), ("excluded", "omit")])).unwrap();
        assert_eq!((f.mode, f.include_excluded), (None, false));
        for (k, v) in [("mode", "prod"), ("excluded", "yes"), ("format", "xlsx")] {
            let e = ExportFilter::parse(&p(&[(k, v)])).unwrap_err().to_string();
            assert!(e.starts_with(k), "{e}");
        }
    }

    #[test]
    fn every_column_is_described_once_per_file() {
        for (file, columns) in FILES {
            let mut names: Vec<&str> = columns.iter().map(|c| c.name).collect();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), columns.len(), "{file} repeats a column");
            assert!(
                columns
                    .iter()
                    .all(|c| !c.meaning.is_empty() && !c.kind.is_empty())
            );
        }
    }
}
