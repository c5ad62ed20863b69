//! What the web side does with the database's faults (`store::health`):
//! `/readyz` tells them, the dashboard shows them, and a fault met outside
//! the writer (an admin's write) is reported like one met inside it.

use axum::Json;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::AppState;
use super::error::{NOT_READY_RETRY_AFTER_SECS, STORAGE_RETRY_AFTER_SECS, StorageFaultSeen};
use crate::store::health::Fault;

/// A fault as the dashboard and `/readyz` show it.
#[derive(Debug, Clone, Serialize)]
pub struct FaultView {
    /// `disk_full`, `read_only`, `io_error` or `busy`.
    pub fault: &'static str,
    pub description: &'static str,
    pub remedy: &'static str,
    /// The first failed write (ISO 8601, UTC).
    pub since: String,
    pub failed_writes: u64,
}

impl FaultView {
    pub fn of(f: &Fault) -> FaultView {
        FaultView {
            fault: f.kind.name(),
            description: f.kind.describe(),
            remedy: f.kind.remedy(),
            since: crate::store::clock::iso_time(f.since_ms),
            failed_writes: f.failed_writes,
        }
    }
}

/// The fault in force, as shown.
pub fn current(state: &AppState) -> Option<FaultView> {
    state.writes.health().fault().as_ref().map(FaultView::of)
}

/// `GET /readyz`: 200 once the domain and plan are ready and while the
/// database takes writes; 503 with the reason otherwise.
pub async fn readyz(State(state): State<AppState>) -> Response {
    let unready = |reason: String, retry: &'static str, extra: serde_json::Value| {
        let mut body = serde_json::json!({ "ready": false, "reason": reason });
        if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
            b.extend(e.clone());
        }
        let mut r = (StatusCode::SERVICE_UNAVAILABLE, Json(body)).into_response();
        r.headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from_static(retry));
        r
    };
    let ready = match state.ready() {
        Ok(r) => r,
        Err(_) => {
            return unready(
                "the study is starting up: the domain and plan are being prepared".into(),
                NOT_READY_RETRY_AFTER_SECS,
                serde_json::json!({}),
            );
        }
    };
    if let Some(f) = current(&state) {
        return unready(
            format!(
                "the database cannot take writes since {}: {}",
                f.since, f.description
            ),
            STORAGE_RETRY_AFTER_SECS,
            serde_json::to_value(&f).unwrap_or_default(),
        );
    }
    (
        StatusCode::OK,
        Json(serde_json::json!({
            "ready": true,
            "environments": ready.domain.env_ids.len(),
            "hypotheses": ready.domain.hypotheses.len(),
            "questions": ready.plan.questions.len(),
        })),
    )
        .into_response()
}

/// Reports a storage fault that a request met outside the writer (which
/// reports its own) to the write health, so that `/readyz` and the
/// dashboard learn of it too.
pub async fn note_storage_faults(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    let response = next.run(request).await;
    if let Some(seen) = response.extensions().get::<StorageFaultSeen>() {
        let health = state.writes.health();
        // One already in force was reported where it happened.
        if health.fault().is_none() {
            health.failed(seen.kind, &seen.detail, state.clock.now_ms());
        }
    }
    response
}
