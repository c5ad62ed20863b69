//! The rows of each CSV file, read from one read transaction.

use std::collections::HashMap;

use sqlx::{FromRow, SqliteConnection, SqlitePool};

use super::super::iso_time;
use super::ExportFilter;
use super::columns::{
    APPROVAL_FILES, CODEBOOK_COLUMNS, FILES, PARTICIPANT_COLUMNS, RESPONSE_COLUMNS,
    TRAINING_COLUMNS,
};
use super::writer::{ChunkedCsv, Chunks, Out, Stop, flag, neutralise, opt, secs};
use crate::driving::hypotheses::HypIndex;
use crate::store;
use crate::study::scoring::{ParticipantScore, confidence_score};
use crate::study::{Condition, Mode, Platform, Status};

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
    completion_code: String,
}

const EXPORT_PARTICIPANTS: &str = "SELECT p.id, p.platform, p.mode, p.condition, p.status,
        p.worker_hash, p.assignment_id, p.hit_id, p.prolific_study_id, p.prolific_session_id,
        p.plan_id, p.control_passed, c.choice AS control_choice, d.age, d.gender,
        e.reason AS exclusion_reason, p.created_at, p.last_active_at, p.completed_at,
        COALESCE(t.seen, 0) AS training_seen, COALESCE(t.replays, 0) AS replays,
        s.consent_ms, s.instructions_ms, s.training_ms, s.test_ms, s.control_ms, s.demographics_ms,
        p.completion_code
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
) -> Result<(), Stop> {
    w.header(PARTICIPANT_COLUMNS).await?;
    let scores = scores(conn, study_id, filter).await?;
    let rows = sqlx::query_as::<_, ExportParticipant>(EXPORT_PARTICIPANTS)
        .bind(study_id)
        .bind(filter.mode)
        .bind(filter.include_excluded)
        .fetch(&mut *conn);
    w.rows(rows, |p| {
        let score = scores.get(&p.id).copied().unwrap_or_default();
        let failed = p.control_passed == Some(false);
        let by_hand = p.exclusion_reason.is_some();
        let valid = p.status == Status::Completed && p.control_passed == Some(true) && !by_hand;
        // As the dashboard counts them: in progress, inactive past the
        // cutoff, not excluded.
        let expired = p.status == Status::InProgress
            && p.last_active_at < filter.expired_before_ms
            && !failed
            && !by_hand;
        // Prolific participants are shown the study's code, not their own.
        let code = match p.platform {
            Platform::Prolific => String::new(),
            _ => p.completion_code.clone(),
        };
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
            flag(valid).into(),
            flag(expired).into(),
            code,
        ];
        debug_assert_eq!(record.len(), PARTICIPANT_COLUMNS.len());
        Ok(record)
    })
    .await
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
) -> Result<(), Stop> {
    w.header(RESPONSE_COLUMNS).await?;
    let plans = store::plan_snapshots(conn).await?;
    let rows = store::export_rows::<store::ResponseRow>(
        &mut *conn,
        store::RESPONSE_ROW_SELECT,
        "a",
        valid_clause(filter),
        study_id,
        filter.mode,
    );
    w.rows(rows, |a| {
        let order = a.option_order.0;
        let plan = a.plan_id.and_then(|id| plans.get(&id));
        let question = plan.and_then(|p| p.questions.get(a.question_index as usize));
        let strategy_of = |h: HypIndex| -> String {
            question
                .and_then(|q| q.options.iter().find(|o| o.hypothesis == h))
                .map(|o| o.strategy.clone())
                .unwrap_or_default()
        };
        let confidence = a.confidence.clamp(1, 5) as u8;
        // θ*'s option, where this participant saw it.
        let correct_option = question
            .and_then(|q| q.options.get(q.correct))
            .and_then(|o| order.iter().position(|&h| h == o.hypothesis))
            .and_then(|k| crate::web::OPTION_LETTERS.get(k))
            .map(|c| c.to_string())
            .unwrap_or_default();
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
            crate::web::OPTION_LETTERS
                .get(a.choice_position as usize)
                .map(|c| c.to_string())
                .unwrap_or_default(),
            a.chosen_hypothesis.to_string(),
            strategy_of(HypIndex(a.chosen_hypothesis as usize)),
            flag(a.correct).into(),
            a.confidence.to_string(),
            confidence_score(a.correct, confidence).to_string(),
            opt(plan.and_then(|p| p.helpful_environments(a.condition, a.question_index as usize))),
            iso_time(a.shown_at),
            iso_time(a.answered_at),
            secs(Some(a.answered_at - a.shown_at)),
            json_list(a.option_replays.as_deref()),
            json_list(a.options_played.as_deref()),
            correct_option,
        ];
        debug_assert_eq!(record.len(), RESPONSE_COLUMNS.len());
        Ok(record)
    })
    .await
}

/// A stored JSON array of numbers as the export's `;` list (empty for NULL,
/// and for what does not parse, which the store never writes).
fn json_list(stored: Option<&str>) -> String {
    stored
        .and_then(|s| serde_json::from_str::<Vec<i64>>(s).ok())
        .map(|v| {
            v.iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(";")
        })
        .unwrap_or_default()
}

async fn write_training(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    w: &mut ChunkedCsv,
) -> Result<(), Stop> {
    w.header(TRAINING_COLUMNS).await?;
    let plans = store::plan_snapshots(conn).await?;
    let rows = store::export_rows::<store::TrainingRow>(
        &mut *conn,
        store::TRAINING_ROW_SELECT,
        "t",
        valid_clause(filter),
        study_id,
        filter.mode,
    );
    w.rows(rows, |t| {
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
        debug_assert_eq!(record.len(), TRAINING_COLUMNS.len());
        Ok(record)
    })
    .await
}

async fn write_codebook(w: &mut ChunkedCsv) -> Result<(), Stop> {
    w.header(CODEBOOK_COLUMNS).await?;
    for (file, columns) in FILES.into_iter().chain(APPROVAL_FILES) {
        for c in columns {
            w.row([file, c.name, c.kind, c.unit, c.meaning, c.allowed])
                .await?;
        }
    }
    Ok(w.flush().await?)
}

pub(super) async fn write_file(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    file: CsvFile,
    w: &mut ChunkedCsv,
) -> Result<(), Stop> {
    match file {
        CsvFile::Participants => write_participants(conn, study_id, filter, w).await,
        CsvFile::Responses => write_responses(conn, study_id, filter, w).await,
        CsvFile::Training => write_training(conn, study_id, filter, w).await,
        CsvFile::Codebook => write_codebook(w).await,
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
    let result: Result<(), Stop> = async {
        let mut tx = pool.begin().await?;
        let r = write_file(&mut tx, &study_id, &filter, file, &mut w).await;
        tx.rollback().await?;
        r
    }
    .await;
    if let Err(Stop::Failed(e)) = result {
        // The status line has gone already: end the body with an error so
        // that the client sees a broken download, never a short file.
        tracing::error!("export {}: {e:#}", file.name());
        let _ = out
            .send(Err(std::io::Error::other(format!("export failed: {e}"))))
            .await;
    }
}
