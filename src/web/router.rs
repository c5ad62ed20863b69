//! The route table and the layers around it.

use super::state::AppState;
use super::{admin, assets, entry, error, faults, limits, participant};
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderValue, StatusCode, header};
use axum::routing::{get, post};
use axum::{Router, middleware};
use std::time::Duration;
use tower::limit::ConcurrencyLimitLayer;
use tower_http::compression::CompressionLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::{DefaultOnFailure, TraceLayer};

/// Largest request body accepted (a form is well under 1 KiB).
pub const BODY_LIMIT: usize = 16 * 1024;

/// The content security policy of every page: only this server's own
/// scripts, styles and images, no plugins, no `<base>`, forms that post
/// here or to MTurk's submit hosts, framing by MTurk's worker sites only.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self' https://www.mturk.com https://workersandbox.mturk.com; frame-ancestors 'self' https://www.mturk.com https://worker.mturk.com https://workersandbox.mturk.com";

/// The route table.
pub fn router(state: AppState) -> Router {
    let limits = state.config.server.clone();
    Router::new()
        .route(
            "/",
            get(entry::enter).route_layer(middleware::from_fn_with_state(
                state.clone(),
                limits::limit_arrivals,
            )),
        )
        .route("/healthz", get(healthz))
        .route("/readyz", get(faults::readyz))
        .route("/static/app.css", get(assets::css))
        .route("/static/app.js", get(assets::js))
        .route("/s/{token}", get(participant::show_current_step))
        .route("/s/{token}/consent", post(participant::record_consent))
        .route(
            "/s/{token}/instructions",
            post(participant::record_instructions_read),
        )
        .route(
            "/s/{token}/training/{k}",
            post(participant::record_training_viewed),
        )
        .route("/s/{token}/test/{k}", post(participant::record_test_answer))
        .route(
            "/s/{token}/control",
            post(participant::record_control_answer),
        )
        .route(
            "/s/{token}/about-you",
            post(participant::record_demographics),
        )
        .nest("/admin", admin::router(state.clone()))
        .route("/static/admin.css", get(assets::admin_css))
        .route("/static/admin.js", get(assets::admin_js))
        .fallback(error::not_found)
        .method_not_allowed_fallback(error::wrong_method)
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        // A panic in a handler is a bug, but its client still gets an
        // answer (the error page), not a dropped connection.
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            error::panicked,
        ))
        .layer(middleware::from_fn(error::negotiate_errors))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            faults::note_storage_faults,
        ))
        // Pages, scenes and exports compressed for clients that ask.
        .layer(CompressionLayer::new())
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            Duration::from_secs(limits.request_timeout_secs),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CONTENT_SECURITY_POLICY),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::REFERRER_POLICY,
            // The session token is in the URL: never send it elsewhere.
            HeaderValue::from_static("no-referrer"),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::CACHE_CONTROL,
            HeaderValue::from_static("no-store"),
        ))
        // 5xx causes are logged by WebError itself; a 503 from /readyz
        // during start-up is expected, not a failure worth an error line.
        // Every log line of a request carries its id (x-request-id, also
        // sent back to the client).
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|request: &axum::http::Request<_>| {
                    let id = request
                        .headers()
                        .get("x-request-id")
                        .and_then(|v| v.to_str().ok())
                        .unwrap_or("-");
                    tracing::info_span!("request", id = %id, method = %request.method(), uri = %request.uri().path())
                })
                .on_failure(DefaultOnFailure::new().level(tracing::Level::DEBUG)),
        )
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .layer(ConcurrencyLimitLayer::new(limits.max_concurrent_requests))
        .with_state(state)
}

async fn healthz() -> &'static str {
    "ok"
}
