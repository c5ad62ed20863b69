//! The HTTP handlers of `/admin/export/*`.

use std::collections::HashMap;

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use tokio::sync::mpsc;

use super::super::super::AppState;
use super::super::super::error::WebError;
use super::super::super::extract::Query;
use super::ExportFilter;
use super::bundle::bundle;
use super::description::study_description;
use super::tables::{CsvFile, stream_file};

fn attachment(name: &str, content_type: &'static str, body: Body) -> Response {
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{name}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    r
}

/// The filter of `params` (a bad one is a 400), with the server's
/// in-progress cutoff.
fn filter_of(state: &AppState, params: &HashMap<String, String>) -> Result<ExportFilter, WebError> {
    Ok(ExportFilter {
        expired_before_ms: crate::store::now_ms()
            - state.config.in_progress_cutoff().as_millis() as i64,
        ..ExportFilter::parse(params)?
    })
}

/// Streams `file` under the filter of `params` (a bad filter is a 400).
fn stream_csv(
    state: &AppState,
    params: &HashMap<String, String>,
    file: CsvFile,
) -> Result<Response, WebError> {
    let filter = filter_of(state, params)?;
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
    let filter = filter_of(&state, &params)?;
    let (configuration, model) = server_description_parts(&state);
    // One read transaction: the plans and the fits' answers of one
    // snapshot.
    let mut tx = state.pool.begin().await?;
    let d = study_description(
        &mut tx,
        &state.config.study.id,
        &filter,
        configuration,
        model,
        Some(&state),
    )
    .await?;
    tx.rollback().await?;
    let json = serde_json::to_vec_pretty(&d).map_err(anyhow::Error::from)?;
    Ok(attachment(
        "study.json",
        "application/json",
        Body::from(json),
    ))
}

/// `GET /admin/export/bundle.zip`: every file above in one archive, built
/// in memory from one snapshot (see [`bundle`]).
pub async fn export_bundle_zip(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let filter = filter_of(&state, &params)?;
    let (configuration, model) = server_description_parts(&state);
    let zip = bundle(
        &state.pool,
        &state.config.study.id,
        &filter,
        configuration,
        model,
        Some(&state),
    )
    .await?;
    Ok(attachment("bundle.zip", "application/zip", Body::from(zip)))
}
