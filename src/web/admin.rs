//! The experimenter's side under `/admin`: the dashboard, a participant's
//! replay, the JSON APIs, the plots and the exports. Every route but the
//! login form sits behind [`auth::require_admin`]; the route table is one
//! list ([`routes`]) so that a test can walk all of it.

pub mod analysis_view;
pub mod api;
pub mod auth;
pub mod compute;
pub mod dashboard;
pub mod export;
pub mod fit_view;
pub mod participant_page;

use axum::http::Method;
use axum::routing::{MethodRouter, get, post};
use axum::{Router, middleware};

pub use auth::AdminAuth;
pub use compute::Compute;

use super::AppState;
use super::error::WebError;

/// One admin route: its path under `/admin` and the methods it takes.
pub struct AdminRoute {
    pub path: &'static str,
    pub methods: &'static [Method],
    handler: MethodRouter<AppState>,
}

fn route(
    path: &'static str,
    methods: &'static [Method],
    handler: MethodRouter<AppState>,
) -> AdminRoute {
    AdminRoute {
        path,
        methods,
        handler,
    }
}

const GET: &[Method] = &[Method::GET];
const POST: &[Method] = &[Method::POST];
const GET_POST: &[Method] = &[Method::GET, Method::POST];

/// Every admin route.
pub fn routes() -> Vec<AdminRoute> {
    vec![
        route("/", GET, get(dashboard::show_dashboard)),
        route("/login", GET_POST, get(auth::show_login).post(auth::log_in)),
        route("/logout", POST, post(auth::log_out)),
        route("/pause", POST, post(dashboard::pause_arrivals)),
        route("/resume", POST, post(dashboard::resume_arrivals)),
        route(
            "/participants/{id}",
            GET,
            get(participant_page::show_participant),
        ),
        route(
            "/participants/{id}/exclude",
            POST,
            post(dashboard::exclude_participant),
        ),
        route(
            "/participants/{id}/include",
            POST,
            post(dashboard::include_participant),
        ),
        route("/api/stats", GET, get(dashboard::stats_json)),
        route("/api/search", GET, get(dashboard::search_json)),
        route("/api/model", GET, get(api::model_json)),
        route("/api/conditions", GET, get(api::conditions_json)),
        route("/api/pilot", GET, get(api::pilot_json)),
        route("/api/fit", GET, get(fit_view::fit_json)),
        route("/api/sessions/{token}", GET, get(api::session_json)),
        route(
            "/api/environments/{id}/trajectory",
            GET,
            get(api::trajectory_json),
        ),
        route("/plots/{name}", GET, get(analysis_view::plot_svg)),
        route(
            "/export/participants.csv",
            GET,
            get(export::export_participants_csv),
        ),
        route(
            "/export/responses.csv",
            GET,
            get(export::export_responses_csv),
        ),
        route(
            "/export/training.csv",
            GET,
            get(export::export_training_csv),
        ),
        route(
            "/export/codebook.csv",
            GET,
            get(export::export_codebook_csv),
        ),
        route("/export/study.json", GET, get(export::export_study_json)),
        route("/export/bundle.zip", GET, get(export::export_bundle_zip)),
    ]
}

/// (path under `/admin`, methods) of every route, for tests and docs.
pub fn route_table() -> Vec<(&'static str, &'static [Method])> {
    routes().into_iter().map(|r| (r.path, r.methods)).collect()
}

/// The admin router, to be nested at `/admin`: every route and the
/// fallback behind the authentication layer.
pub fn router(state: AppState) -> Router<AppState> {
    routes()
        .into_iter()
        .fold(Router::new(), |r, a| r.route(a.path, a.handler))
        .fallback(admin_not_found)
        .layer(middleware::from_fn_with_state(state, auth::require_admin))
}

/// Stored times as the admin side shows them (kept in the store's clock).
pub use crate::store::clock::iso_time;

async fn admin_not_found() -> WebError {
    WebError::AdminNotFound("there is no such admin page".into())
}
