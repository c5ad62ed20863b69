//! What the experimenter's side reads: the dashboard's counts, the
//! participant list and page, the rows of the exports and the answers of
//! the live analysis. Scores are not computed here: `study::scoring` is
//! their one definition, applied to the answers these queries return.

use sqlx::{FromRow, SqliteConnection, SqlitePool};

use crate::driving::hypotheses::HypIndex;
use crate::study::{Condition, Mode, Platform, Status};

/// The SQL condition on `participants p` that makes a participant valid
/// (completed, passed the control question, not excluded by hand), with
/// the study id and mode bound: written once for every query of the valid
/// participants.
macro_rules! valid_participant {
    () => {
        "p.study_id = ? AND p.mode = ? AND p.status = 'completed' AND p.control_passed = 1
         AND p.id NOT IN (SELECT participant_id FROM exclusions)"
    };
}

/// Participants of one (mode, condition) by where they are. The categories
/// overlap as the dashboard shows them: `completed` = `valid` + the
/// completed ones among `excluded`.
#[derive(Debug, Clone, FromRow, serde::Serialize, PartialEq, Eq)]
pub struct ConditionCounts {
    pub mode: Mode,
    pub condition: Condition,
    /// Every participant ever assigned.
    pub assigned: i64,
    /// In progress, not excluded, active within the cutoff.
    pub in_progress: i64,
    pub completed: i64,
    /// Completed, passed the control question, not excluded by hand.
    pub valid: i64,
    /// Failed the control question or excluded by hand.
    pub excluded: i64,
    /// In progress but inactive past the cutoff (expired or returned), not
    /// excluded.
    pub expired: i64,
}

pub async fn dashboard_counts(
    pool: &SqlitePool,
    study_id: &str,
    cutoff_ms: i64,
) -> sqlx::Result<Vec<ConditionCounts>> {
    sqlx::query_as::<_, ConditionCounts>(
        "SELECT p.mode, p.condition, COUNT(*) AS assigned,
            COALESCE(SUM(p.status = 'in_progress' AND p.last_active_at >= ?2
                AND e.participant_id IS NULL), 0) AS in_progress,
            COALESCE(SUM(p.status = 'completed'), 0) AS completed,
            COALESCE(SUM(p.status = 'completed' AND p.control_passed = 1
                AND e.participant_id IS NULL), 0) AS valid,
            COALESCE(SUM(p.control_passed = 0 OR e.participant_id IS NOT NULL), 0) AS excluded,
            COALESCE(SUM(p.status = 'in_progress' AND p.last_active_at < ?2
                AND e.participant_id IS NULL AND COALESCE(p.control_passed, 1) = 1), 0) AS expired
         FROM participants p LEFT JOIN exclusions e ON e.participant_id = p.id
         WHERE p.study_id = ?1
         GROUP BY p.mode, p.condition",
    )
    .bind(study_id)
    .bind(cutoff_ms)
    .fetch_all(pool)
    .await
}

/// Which participants a list shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ListStatus {
    InProgress,
    Completed,
    Valid,
    Excluded,
    Expired,
}

impl ListStatus {
    pub const ALL: [ListStatus; 5] = [
        ListStatus::InProgress,
        ListStatus::Completed,
        ListStatus::Valid,
        ListStatus::Excluded,
        ListStatus::Expired,
    ];
    pub fn name(self) -> &'static str {
        match self {
            ListStatus::InProgress => "in_progress",
            ListStatus::Completed => "completed",
            ListStatus::Valid => "valid",
            ListStatus::Excluded => "excluded",
            ListStatus::Expired => "expired",
        }
    }
    /// The SQL condition (on `p` and `e` of [`participant_rows`]).
    fn sql(self) -> &'static str {
        match self {
            ListStatus::InProgress => {
                "p.status = 'in_progress' AND p.last_active_at >= ?5 AND e.participant_id IS NULL"
            }
            ListStatus::Completed => "p.status = 'completed'",
            ListStatus::Valid => {
                "p.status = 'completed' AND p.control_passed = 1 AND e.participant_id IS NULL"
            }
            ListStatus::Excluded => "(p.control_passed = 0 OR e.participant_id IS NOT NULL)",
            ListStatus::Expired => {
                "p.status = 'in_progress' AND p.last_active_at < ?5 AND e.participant_id IS NULL"
            }
        }
    }
}

/// A filter of the participant list and the exports.
#[derive(Debug, Clone, Default)]
pub struct ParticipantFilter {
    pub mode: Option<Mode>,
    pub condition: Option<Condition>,
    pub status: Option<ListStatus>,
    /// Leave out the excluded (failed control or by hand).
    pub valid_only: bool,
    /// In-progress participants inactive before this time (ms) are expired.
    pub cutoff_ms: i64,
}

/// One participant as the list, the page and `participants.csv` show them:
/// the stored record with its training aggregates and exclusion.
#[derive(Debug, Clone, FromRow, serde::Serialize, PartialEq)]
pub struct ParticipantRow {
    pub id: i64,
    pub platform: Platform,
    pub mode: Mode,
    pub condition: Condition,
    pub status: Status,
    pub step: i64,
    pub worker_hash: Option<String>,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub prolific_study_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub plan_id: Option<i64>,
    pub control_passed: Option<bool>,
    pub control_choice: Option<String>,
    pub age: Option<i64>,
    pub gender: Option<String>,
    pub exclusion_reason: Option<String>,
    pub created_at: i64,
    pub last_active_at: i64,
    pub completed_at: Option<i64>,
    /// Training examples seen, their total time on page (ms) and replays.
    pub training_seen: i64,
    pub training_ms: i64,
    pub replays: i64,
    /// The code shown on their completion page (Prolific participants are
    /// shown the study's instead).
    pub completion_code: String,
}

/// The columns of a [`ParticipantRow`], for the participants `p` (with
/// their hand exclusion `e`) that a `WHERE` clause after it selects. The
/// training aggregates are correlated subqueries on `training_views`'
/// primary key, so that only the selected participants' views are read (a
/// joined `GROUP BY` over the whole table cost a scan of every view per
/// page).
const PARTICIPANT_ROW_COLUMNS: &str = "SELECT p.id, p.platform, p.mode, p.condition, p.status,
        p.step, p.worker_hash, p.assignment_id, p.hit_id, p.prolific_study_id,
        p.prolific_session_id, p.plan_id, p.control_passed, c.choice AS control_choice, d.age,
        d.gender, e.reason AS exclusion_reason, p.created_at, p.last_active_at, p.completed_at,
        (SELECT COUNT(*) FROM training_views t WHERE t.participant_id = p.id) AS training_seen,
        (SELECT COALESCE(SUM(t.finished_at - t.shown_at), 0) FROM training_views t
            WHERE t.participant_id = p.id) AS training_ms,
        (SELECT COALESCE(SUM(t.replays), 0) FROM training_views t
            WHERE t.participant_id = p.id) AS replays,
        p.completion_code
     FROM participants p
     LEFT JOIN exclusions e ON e.participant_id = p.id
     LEFT JOIN control_answers c ON c.participant_id = p.id
     LEFT JOIN demographics d ON d.participant_id = p.id";

/// The participants `p` (with `e`) a filter selects; binds ?1 study, ?2
/// mode, ?3 condition, ?4 valid only, ?5 the cutoff.
const PARTICIPANT_FILTER: &str = " WHERE p.study_id = ?1 AND (?2 IS NULL OR p.mode = ?2)
       AND (?3 IS NULL OR p.condition = ?3)
       AND (?4 = 0 OR (COALESCE(p.control_passed, 1) = 1 AND e.participant_id IS NULL))";

/// The filter's `WHERE` clause with its status condition. A given mode or
/// condition is repeated as a plain equality: `?2 IS NULL OR …` alone
/// cannot use an index.
fn participant_filter_sql(filter: &ParticipantFilter) -> String {
    let mut sql = PARTICIPANT_FILTER.to_string();
    if filter.mode.is_some() {
        sql.push_str(" AND p.mode = ?2");
    }
    if filter.condition.is_some() {
        sql.push_str(" AND p.condition = ?3");
    }
    if let Some(s) = filter.status {
        sql.push_str(&format!(" AND {}", s.sql()));
    }
    sql
}

/// A page of the participant list (newest activity first) and the number of
/// participants the filter matches.
pub async fn participant_page(
    pool: &SqlitePool,
    study_id: &str,
    filter: &ParticipantFilter,
    offset: i64,
    limit: i64,
) -> sqlx::Result<(Vec<ParticipantRow>, i64)> {
    // The page's ids first (participants and exclusions only), then their
    // rows: the joins and aggregates are computed for one page, not for
    // every participant the filter matches.
    let order = "ORDER BY p.last_active_at DESC, p.id DESC";
    let sql = format!(
        "{PARTICIPANT_ROW_COLUMNS} WHERE p.id IN (SELECT p.id FROM participants p
             LEFT JOIN exclusions e ON e.participant_id = p.id{} {order} LIMIT ?6 OFFSET ?7)
         {order}",
        participant_filter_sql(filter)
    );
    let rows = sqlx::query_as::<_, ParticipantRow>(sqlx::AssertSqlSafe(sql))
        .bind(study_id)
        .bind(filter.mode)
        .bind(filter.condition)
        .bind(filter.valid_only)
        .bind(filter.cutoff_ms)
        .bind(limit)
        .bind(offset)
        .fetch_all(pool)
        .await?;
    // The other joins are on unique keys: they never change the count.
    let count_sql = format!(
        "SELECT COUNT(*) FROM participants p LEFT JOIN exclusions e ON e.participant_id = p.id{}",
        participant_filter_sql(filter)
    );
    let (total,): (i64,) = sqlx::query_as(sqlx::AssertSqlSafe(count_sql))
        .bind(study_id)
        .bind(filter.mode)
        .bind(filter.condition)
        .bind(filter.valid_only)
        .bind(filter.cutoff_ms)
        .fetch_one(pool)
        .await?;
    Ok((rows, total))
}

/// One participant's row.
pub async fn participant_row(
    pool: &SqlitePool,
    study_id: &str,
    participant_id: i64,
) -> sqlx::Result<Option<ParticipantRow>> {
    sqlx::query_as::<_, ParticipantRow>(sqlx::AssertSqlSafe(format!(
        "{PARTICIPANT_ROW_COLUMNS} WHERE p.study_id = ?1 AND p.id = ?2"
    )))
    .bind(study_id)
    .bind(participant_id)
    .fetch_optional(pool)
    .await
}

/// What a search of the participants looks for: the text typed (a
/// completion code, an MTurk assignment id, a Prolific session id) and the
/// keyed hashes of it as a worker id of each platform.
#[derive(Debug, Clone)]
pub struct ParticipantSearch {
    pub text: String,
    pub worker_hashes: Vec<String>,
}

/// At most this many participants are shown for one search (a code or an
/// id belongs to one; a worker id to one per mode).
pub const SEARCH_LIMIT: i64 = 20;

/// The participants of a study (every mode) whose completion code (in any
/// case), assignment id, Prolific session id or worker id is the text
/// searched for, by id.
pub async fn search_participants(
    pool: &SqlitePool,
    study_id: &str,
    search: &ParticipantSearch,
) -> sqlx::Result<Vec<ParticipantRow>> {
    let hashes = serde_json::to_string(&search.worker_hashes).expect("strings serialise");
    sqlx::query_as::<_, ParticipantRow>(sqlx::AssertSqlSafe(format!(
        "{PARTICIPANT_ROW_COLUMNS} WHERE p.study_id = ?1
           AND (p.completion_code = upper(?2) OR p.assignment_id = ?2
                OR p.prolific_session_id = ?2
                OR p.worker_hash IN (SELECT value FROM json_each(?3)))
         ORDER BY p.id LIMIT ?4"
    )))
    .bind(study_id)
    .bind(&search.text)
    .bind(hashes)
    .bind(SEARCH_LIMIT)
    .fetch_all(pool)
    .await
}

/// A test answer with its participant's attributes, as the analysis,
/// the participant page and `responses.csv` read it.
#[derive(Debug, Clone, FromRow, serde::Serialize, PartialEq)]
pub struct ResponseRow {
    pub participant_id: i64,
    pub mode: Mode,
    pub condition: Condition,
    pub plan_id: Option<i64>,
    /// Completed, passed the control question, not excluded.
    pub valid: bool,
    pub position: i64,
    pub question_index: i64,
    pub environment_id: i64,
    pub option_order: super::OptionOrder,
    pub choice_position: i64,
    pub chosen_hypothesis: i64,
    pub correct: bool,
    pub confidence: i64,
    pub shown_at: i64,
    pub answered_at: i64,
    /// JSON arrays of four (see the migration `option_viewing`), or NULL.
    pub option_replays: Option<String>,
    pub options_played: Option<String>,
}

/// `CROSS JOIN` keeps the answers' primary key as the outer loop, so that
/// rows come in (participant, position) order without sorting them all
/// first (the planner would otherwise start from the participants' index).
pub const RESPONSE_ROW_SELECT: &str = "SELECT a.participant_id, p.mode, p.condition, p.plan_id,
        (p.status = 'completed' AND COALESCE(p.control_passed, 0) = 1
            AND e.participant_id IS NULL) AS valid,
        a.position, a.question_index, a.environment_id, a.option_order, a.choice_position,
        a.chosen_hypothesis, a.correct, a.confidence, a.shown_at, a.answered_at,
        a.option_replays, a.options_played
     FROM test_answers a CROSS JOIN participants p ON p.id = a.participant_id
     LEFT JOIN exclusions e ON e.participant_id = p.id
     WHERE p.study_id = ?1 AND (?2 IS NULL OR p.mode = ?2) AND (?3 IS NULL OR p.id = ?3)";

/// Whose rows of a study a read returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowsOf {
    /// The participants' of one mode (live or preview).
    Mode(Mode),
    /// One participant's, by id.
    Participant(i64),
}

impl RowsOf {
    fn mode(self) -> Option<Mode> {
        match self {
            RowsOf::Mode(m) => Some(m),
            _ => None,
        }
    }

    fn participant(self) -> Option<i64> {
        match self {
            RowsOf::Participant(id) => Some(id),
            _ => None,
        }
    }
}

/// Test answers of a study, of `whose`, by participant and position.
pub async fn response_rows(
    pool: &SqlitePool,
    study_id: &str,
    whose: RowsOf,
) -> sqlx::Result<Vec<ResponseRow>> {
    by_participant_and_position(pool, RESPONSE_ROW_SELECT, "a", study_id, whose).await
}

/// The rows of `select` of a study's export, streamed in (participant,
/// position) order: `alias` is its per-participant table, `filter` an SQL
/// condition appended to its WHERE (e.g. only the valid participants),
/// ?2 the mode or all (None).
pub fn export_rows<'c, T>(
    conn: &'c mut SqliteConnection,
    select: &str,
    alias: &str,
    filter: &str,
    study_id: &'c str,
    mode: Option<Mode>,
) -> futures_util::stream::BoxStream<'c, sqlx::Result<T>>
where
    T: for<'r> FromRow<'r, sqlx::sqlite::SqliteRow> + Send + Unpin + 'c,
{
    let sql = format!("{select}{filter} ORDER BY {alias}.participant_id, {alias}.position");
    sqlx::query_as::<_, T>(sqlx::AssertSqlSafe(sql))
        .bind(study_id)
        .bind(mode)
        .bind(None::<i64>)
        .fetch(conn)
}

/// The rows of `select` (whose per-participant table is `alias`, with
/// `participant_id` and `position`, and whose parameters are ?1 the study,
/// ?2 the mode or NULL, ?3 the participant or NULL), by participant and
/// position.
async fn by_participant_and_position<T>(
    pool: &SqlitePool,
    select: &str,
    alias: &str,
    study_id: &str,
    whose: RowsOf,
) -> sqlx::Result<Vec<T>>
where
    T: for<'r> FromRow<'r, sqlx::sqlite::SqliteRow> + Send + Unpin,
{
    // `?3 IS NULL OR …` cannot use an index: one participant's rows are
    // found by the primary key only with a plain equality beside it.
    let one = if whose.participant().is_some() {
        format!(" AND {alias}.participant_id = ?3")
    } else {
        String::new()
    };
    let sql = format!("{select}{one} ORDER BY {alias}.participant_id, {alias}.position");
    sqlx::query_as::<_, T>(sqlx::AssertSqlSafe(sql))
        .bind(study_id)
        .bind(whose.mode())
        .bind(whose.participant())
        .fetch_all(pool)
        .await
}

/// A training example as shown to a participant.
#[derive(Debug, Clone, FromRow, serde::Serialize, PartialEq)]
pub struct TrainingRow {
    pub participant_id: i64,
    pub mode: Mode,
    pub condition: Condition,
    pub plan_id: Option<i64>,
    pub position: i64,
    pub environment_id: i64,
    pub shown_at: i64,
    pub finished_at: i64,
    pub replays: i64,
}

/// `CROSS JOIN`: as in [`RESPONSE_ROW_SELECT`]; `e` (the exclusion) is
/// joined for the export's filter, as there.
pub const TRAINING_ROW_SELECT: &str = "SELECT t.participant_id, p.mode, p.condition, p.plan_id,
        t.position, t.environment_id, t.shown_at, t.finished_at, t.replays
     FROM training_views t CROSS JOIN participants p ON p.id = t.participant_id
     LEFT JOIN exclusions e ON e.participant_id = p.id
     WHERE p.study_id = ?1 AND (?2 IS NULL OR p.mode = ?2) AND (?3 IS NULL OR p.id = ?3)";

/// Training examples shown in a study, to `whose`, by participant and
/// position.
pub async fn training_rows(
    pool: &SqlitePool,
    study_id: &str,
    whose: RowsOf,
) -> sqlx::Result<Vec<TrainingRow>> {
    by_participant_and_position(pool, TRAINING_ROW_SELECT, "t", study_id, whose).await
}

/// One step of a participant's journey: when it was shown and answered.
#[derive(Debug, Clone, FromRow, serde::Serialize, PartialEq)]
pub struct StepEventRow {
    pub step: i64,
    pub kind: String,
    pub shown_at: i64,
    pub answered_at: Option<i64>,
}

pub async fn step_events_of(
    pool: &SqlitePool,
    participant_id: i64,
) -> sqlx::Result<Vec<StepEventRow>> {
    sqlx::query_as::<_, StepEventRow>(
        "SELECT step, kind, shown_at, answered_at FROM step_events
         WHERE participant_id = ? ORDER BY step",
    )
    .bind(participant_id)
    .fetch_all(pool)
    .await
}

/// Arrival and completion times (ms) of one mode, for the plot over time,
/// each in time order.
pub async fn arrival_times(
    pool: &SqlitePool,
    study_id: &str,
    mode: Mode,
) -> sqlx::Result<(Vec<i64>, Vec<i64>)> {
    // One row, as JSON: see `valid_answers`.
    let (json,): (String,) = sqlx::query_as(
        "SELECT json_group_array(json_array(created_at, completed_at)) FROM participants
         WHERE study_id = ? AND mode = ?",
    )
    .bind(study_id)
    .bind(mode)
    .fetch_one(pool)
    .await?;
    let rows: Vec<(i64, Option<i64>)> =
        serde_json::from_str(&json).map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
    let mut arrivals: Vec<i64> = rows.iter().map(|r| r.0).collect();
    arrivals.sort_unstable();
    let mut completions: Vec<i64> = rows.iter().filter_map(|r| r.1).collect();
    completions.sort_unstable();
    Ok((arrivals, completions))
}

/// A valid participant's answer, as the analysis reads it.
#[derive(Debug, Clone, FromRow, PartialEq)]
pub struct ValidAnswer {
    pub participant_id: i64,
    pub condition: Condition,
    pub plan_id: Option<i64>,
    pub question_index: i64,
    /// The hypothesis of the option chosen (what the fit needs).
    pub chosen_hypothesis: i64,
    pub correct: bool,
    pub confidence: i64,
}

impl ValidAnswer {
    /// The answer as the fit of the user models reads it.
    pub fn choice(&self) -> crate::study::fit::Choice {
        crate::study::fit::Choice {
            participant_id: self.participant_id,
            condition: self.condition,
            question_index: self.question_index as usize,
            chosen_hypothesis: HypIndex(self.chosen_hypothesis as usize),
        }
    }
}

/// The answers of the valid participants of one mode (completed, passed the
/// control question, not excluded by hand), by participant and position
/// (from a pool, or inside an export's read transaction).
pub async fn valid_answers(
    db: impl sqlx::SqliteExecutor<'_>,
    study_id: &str,
    mode: Mode,
) -> sqlx::Result<Vec<ValidAnswer>> {
    // Every answer in one row, as a JSON array: this is read on each
    // refresh of the dashboard, and at study scale handing tens of
    // thousands of rows one by one from SQLite's thread to the caller took
    // several times as long as the query (benches/admin.rs).
    let (json,): (String,) = sqlx::query_as(concat!(
        "SELECT json_group_array(json_array(a.participant_id, a.position, p.condition, p.plan_id,
                    a.question_index, a.chosen_hypothesis, a.correct, a.confidence))
         FROM test_answers a JOIN participants p ON p.id = a.participant_id
         WHERE ",
        valid_participant!()
    ))
    .bind(study_id)
    .bind(mode)
    .fetch_one(db)
    .await?;
    type Packed = (i64, i64, String, Option<i64>, i64, i64, i64, i64);
    let mut rows: Vec<Packed> =
        serde_json::from_str(&json).map_err(|e| sqlx::Error::Decode(Box::new(e)))?;
    // The array's order is the scan's; the order of the answers is this.
    rows.sort_by_key(|r| (r.0, r.1));
    rows.into_iter()
        .map(
            |(
                participant_id,
                _,
                condition,
                plan_id,
                question_index,
                chosen_hypothesis,
                correct,
                confidence,
            )| {
                Ok(ValidAnswer {
                    participant_id,
                    condition: condition
                        .parse()
                        .map_err(|e: crate::study::UnknownCondition| {
                            sqlx::Error::Decode(Box::new(e))
                        })?,
                    plan_id,
                    question_index,
                    chosen_hypothesis,
                    correct: correct != 0,
                    confidence,
                })
            },
        )
        .collect()
}

/// How many valid participants of one mode were served each plan (None:
/// before plans were stored), without reading their answers.
pub async fn valid_per_plan(
    db: impl sqlx::SqliteExecutor<'_>,
    study_id: &str,
    mode: Mode,
) -> sqlx::Result<Vec<(Option<i64>, i64)>> {
    sqlx::query_as(concat!(
        "SELECT p.plan_id, COUNT(*) FROM participants p
         WHERE ",
        valid_participant!(),
        "
         GROUP BY p.plan_id"
    ))
    .bind(study_id)
    .bind(mode)
    .fetch_all(db)
    .await
}

/// What the valid participants of one mode are, cheaply: (how many, the sum
/// of their ids). The admin side's fit is recomputed when it changes (a
/// completion, an exclusion, an inclusion).
pub async fn valid_set_version(
    db: impl sqlx::SqliteExecutor<'_>,
    study_id: &str,
    mode: Mode,
) -> sqlx::Result<(i64, i64)> {
    sqlx::query_as(concat!(
        "SELECT COUNT(*), COALESCE(SUM(p.id), 0) FROM participants p
         WHERE ",
        valid_participant!()
    ))
    .bind(study_id)
    .bind(mode)
    .fetch_one(db)
    .await
}

/// The scores of the given participants (those with answers), from one
/// query over their answers' primary keys.
pub async fn scores_of(
    pool: &SqlitePool,
    participant_ids: &[i64],
) -> sqlx::Result<std::collections::HashMap<i64, crate::study::scoring::ParticipantScore>> {
    use crate::study::scoring::ParticipantScore;
    if participant_ids.is_empty() {
        return Ok(Default::default());
    }
    let ids = serde_json::to_string(participant_ids).expect("numbers serialise");
    let rows: Vec<(i64, bool, i64)> = sqlx::query_as(
        "SELECT a.participant_id, a.correct, a.confidence FROM test_answers a
         WHERE a.participant_id IN (SELECT value FROM json_each(?))
         ORDER BY a.participant_id, a.position",
    )
    .bind(ids)
    .fetch_all(pool)
    .await?;
    Ok(rows
        .chunk_by(|a, b| a.0 == b.0)
        .map(|answers| {
            (
                answers[0].0,
                ParticipantScore::of(answers.iter().map(|a| (a.1, a.2.clamp(1, 5) as u8))),
            )
        })
        .collect())
}

/// A participant of a platform as the approval files need them.
#[derive(Debug, Clone, FromRow, PartialEq)]
pub struct ApprovalRow {
    pub id: i64,
    pub platform: Platform,
    pub mode: Mode,
    pub status: Status,
    pub assignment_id: Option<String>,
    pub hit_id: Option<String>,
    pub prolific_study_id: Option<String>,
    pub prolific_session_id: Option<String>,
    pub control_passed: Option<bool>,
    pub control_choice: Option<String>,
    pub exclusion_reason: Option<String>,
    pub last_active_at: i64,
}

/// The MTurk and Prolific participants of a study (one mode, or all), by id.
pub async fn approval_rows(
    conn: &mut SqliteConnection,
    study_id: &str,
    mode: Option<Mode>,
) -> sqlx::Result<Vec<ApprovalRow>> {
    sqlx::query_as::<_, ApprovalRow>(
        "SELECT p.id, p.platform, p.mode, p.status, p.assignment_id, p.hit_id,
            p.prolific_study_id, p.prolific_session_id, p.control_passed,
            c.choice AS control_choice, e.reason AS exclusion_reason, p.last_active_at
         FROM participants p
         LEFT JOIN exclusions e ON e.participant_id = p.id
         LEFT JOIN control_answers c ON c.participant_id = p.id
         WHERE p.study_id = ?1 AND (?2 IS NULL OR p.mode = ?2)
           AND p.platform IN ('mturk', 'prolific')
         ORDER BY p.id",
    )
    .bind(study_id)
    .bind(mode)
    .fetch_all(conn)
    .await
}
