//! The experimenter's writes and their records: plan snapshots, pausing,
//! exclusions, admin sessions and the audit log. What the dashboard, the
//! participant list and page and the exports read is in `store::reads`.

use sqlx::{FromRow, SqliteConnection, SqlitePool};

use crate::study::snapshot::PlanSnapshot;

/// Stores a plan snapshot once (by its hash); returns its id.
pub async fn save_plan_snapshot(
    pool: &SqlitePool,
    snapshot: &PlanSnapshot,
    now_ms: i64,
) -> sqlx::Result<i64> {
    let hash = snapshot.hash();
    sqlx::query(
        "INSERT INTO plan_snapshots (hash, snapshot, created_at) VALUES (?, ?, ?)
         ON CONFLICT (hash) DO NOTHING",
    )
    .bind(&hash)
    .bind(snapshot.to_json())
    .bind(now_ms)
    .execute(pool)
    .await?;
    let (id,): (i64,) = sqlx::query_as("SELECT id FROM plan_snapshots WHERE hash = ?")
        .bind(&hash)
        .fetch_one(pool)
        .await?;
    Ok(id)
}

fn parse_snapshot(id: i64, json: &str) -> anyhow::Result<PlanSnapshot> {
    serde_json::from_str(json)
        .map_err(|e| anyhow::anyhow!("the stored plan snapshot {id} does not parse: {e}"))
}

/// Every stored plan snapshot, by id (on a connection, so that an export
/// reads them in its own transaction).
pub async fn plan_snapshots(
    conn: &mut SqliteConnection,
) -> anyhow::Result<std::collections::BTreeMap<i64, PlanSnapshot>> {
    let rows: Vec<(i64, String)> = sqlx::query_as("SELECT id, snapshot FROM plan_snapshots")
        .fetch_all(conn)
        .await?;
    rows.into_iter()
        .map(|(id, json)| Ok((id, parse_snapshot(id, &json)?)))
        .collect()
}

/// One stored plan snapshot.
pub async fn plan_snapshot(pool: &SqlitePool, id: i64) -> anyhow::Result<Option<PlanSnapshot>> {
    let row: Option<(String,)> = sqlx::query_as("SELECT snapshot FROM plan_snapshots WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await?;
    row.map(|(json,)| parse_snapshot(id, &json)).transpose()
}

pub(super) async fn is_paused(conn: &mut SqliteConnection, study_id: &str) -> sqlx::Result<bool> {
    let row: Option<(bool,)> = sqlx::query_as("SELECT paused FROM study_state WHERE study_id = ?")
        .bind(study_id)
        .fetch_optional(conn)
        .await?;
    Ok(row.is_some_and(|(p,)| p))
}

/// Whether arrivals are paused.
pub async fn arrivals_paused(pool: &SqlitePool, study_id: &str) -> sqlx::Result<bool> {
    let mut conn = pool.acquire().await?;
    is_paused(&mut conn, study_id).await
}

/// Who did an admin action, for the audit log.
#[derive(Debug, Clone)]
pub struct Actor(pub String);

/// An admin action, as the audit log names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuditAction {
    Login,
    Logout,
    Pause,
    Resume,
    Exclude,
    Include,
}

impl AuditAction {
    pub fn name(self) -> &'static str {
        match self {
            AuditAction::Login => "login",
            AuditAction::Logout => "logout",
            AuditAction::Pause => "pause",
            AuditAction::Resume => "resume",
            AuditAction::Exclude => "exclude",
            AuditAction::Include => "include",
        }
    }
}

async fn audit(
    conn: &mut SqliteConnection,
    actor: &Actor,
    action: AuditAction,
    study_id: &str,
    participant_id: Option<i64>,
    reason: &str,
    now_ms: i64,
) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO audit_log (at, actor, action, study_id, participant_id, reason)
         VALUES (?, ?, ?, ?, ?, ?)",
    )
    .bind(now_ms)
    .bind(&actor.0)
    .bind(action.name())
    .bind(study_id)
    .bind(participant_id)
    .bind(reason)
    .execute(conn)
    .await?;
    Ok(())
}

/// Records a login or logout.
pub async fn audit_session(
    pool: &SqlitePool,
    actor: &Actor,
    action: AuditAction,
    study_id: &str,
    now_ms: i64,
) -> sqlx::Result<()> {
    let mut conn = pool.acquire().await?;
    audit(&mut conn, actor, action, study_id, None, "", now_ms).await
}

/// Pauses or resumes arrivals, with the audit entry, in one transaction.
/// Returns false (and writes nothing) if it already was so.
pub async fn set_paused(
    pool: &SqlitePool,
    study_id: &str,
    paused: bool,
    actor: &Actor,
    reason: &str,
    now_ms: i64,
) -> sqlx::Result<bool> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    if is_paused(&mut tx, study_id).await? == paused {
        tx.rollback().await?;
        return Ok(false);
    }
    sqlx::query(
        "INSERT INTO study_state (study_id, paused, changed_at) VALUES (?1, ?2, ?3)
         ON CONFLICT (study_id) DO UPDATE SET paused = ?2, changed_at = ?3",
    )
    .bind(study_id)
    .bind(paused)
    .bind(now_ms)
    .execute(&mut *tx)
    .await?;
    let action = if paused {
        AuditAction::Pause
    } else {
        AuditAction::Resume
    };
    audit(&mut tx, actor, action, study_id, None, reason, now_ms).await?;
    tx.commit().await?;
    Ok(true)
}

/// The outcome of excluding or re-including.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExclusionChange {
    Changed,
    /// It already was so: nothing written.
    Unchanged,
    UnknownParticipant,
}

/// Excludes (`exclude`) or re-includes a participant by hand, with the
/// audit entry, in one transaction. Answers are not touched.
pub async fn set_excluded(
    pool: &SqlitePool,
    study_id: &str,
    participant_id: i64,
    exclude: bool,
    actor: &Actor,
    reason: &str,
    now_ms: i64,
) -> sqlx::Result<ExclusionChange> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    let exists: Option<(i64,)> =
        sqlx::query_as("SELECT id FROM participants WHERE id = ? AND study_id = ?")
            .bind(participant_id)
            .bind(study_id)
            .fetch_optional(&mut *tx)
            .await?;
    if exists.is_none() {
        tx.rollback().await?;
        return Ok(ExclusionChange::UnknownParticipant);
    }
    let changed = if exclude {
        sqlx::query(
            "INSERT INTO exclusions (participant_id, reason, excluded_at) VALUES (?, ?, ?)
             ON CONFLICT (participant_id) DO NOTHING",
        )
        .bind(participant_id)
        .bind(reason)
        .bind(now_ms)
        .execute(&mut *tx)
        .await?
        .rows_affected()
    } else {
        sqlx::query("DELETE FROM exclusions WHERE participant_id = ?")
            .bind(participant_id)
            .execute(&mut *tx)
            .await?
            .rows_affected()
    };
    if changed == 0 {
        tx.rollback().await?;
        return Ok(ExclusionChange::Unchanged);
    }
    let action = if exclude {
        AuditAction::Exclude
    } else {
        AuditAction::Include
    };
    audit(
        &mut tx,
        actor,
        action,
        study_id,
        Some(participant_id),
        reason,
        now_ms,
    )
    .await?;
    tx.commit().await?;
    Ok(ExclusionChange::Changed)
}

/// An entry of the audit log.
#[derive(Debug, Clone, FromRow, serde::Serialize)]
pub struct AuditEntry {
    pub id: i64,
    pub at: i64,
    pub actor: String,
    pub action: String,
    pub participant_id: Option<i64>,
    pub reason: String,
}

/// The latest audit entries (of one participant, or of the study).
pub async fn audit_entries(
    pool: &SqlitePool,
    study_id: &str,
    participant_id: Option<i64>,
    limit: i64,
) -> sqlx::Result<Vec<AuditEntry>> {
    sqlx::query_as::<_, AuditEntry>(
        "SELECT id, at, actor, action, participant_id, reason FROM audit_log
         WHERE study_id = ?1 AND (?2 IS NULL OR participant_id = ?2)
         ORDER BY id DESC LIMIT ?3",
    )
    .bind(study_id)
    .bind(participant_id)
    .bind(limit)
    .fetch_all(pool)
    .await
}

/// Stores a new admin session (the secret's hash and its CSRF token).
pub async fn create_admin_session(
    pool: &SqlitePool,
    secret_hash: &str,
    csrf_token: &str,
    now_ms: i64,
    expires_at: i64,
) -> sqlx::Result<()> {
    // Expired sessions go when a new one comes.
    sqlx::query("DELETE FROM admin_sessions WHERE expires_at <= ?")
        .bind(now_ms)
        .execute(pool)
        .await?;
    sqlx::query(
        "INSERT INTO admin_sessions (secret_hash, csrf_token, created_at, expires_at)
         VALUES (?, ?, ?, ?)",
    )
    .bind(secret_hash)
    .bind(csrf_token)
    .bind(now_ms)
    .bind(expires_at)
    .execute(pool)
    .await?;
    Ok(())
}

/// The CSRF token of an unexpired session.
pub async fn admin_session(
    pool: &SqlitePool,
    secret_hash: &str,
    now_ms: i64,
) -> sqlx::Result<Option<String>> {
    let row: Option<(String,)> = sqlx::query_as(
        "SELECT csrf_token FROM admin_sessions WHERE secret_hash = ? AND expires_at > ?",
    )
    .bind(secret_hash)
    .bind(now_ms)
    .fetch_optional(pool)
    .await?;
    Ok(row.map(|(c,)| c))
}

pub async fn delete_admin_session(pool: &SqlitePool, secret_hash: &str) -> sqlx::Result<()> {
    sqlx::query("DELETE FROM admin_sessions WHERE secret_hash = ?")
        .bind(secret_hash)
        .execute(pool)
        .await?;
    Ok(())
}
