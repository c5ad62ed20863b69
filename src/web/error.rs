//! The web layer's one error type. Every refusal is a 4xx page that says what
//! is wrong and how to go on (JSON for clients that ask with `Accept:
//! application/json`); causes of 5xx are logged and never shown.

use askama::Template;
use axum::Json;
use axum::extract::Request;
use axum::extract::rejection::{FormRejection, PathRejection, QueryRejection};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use serde::Serialize;

use crate::store::health::FaultKind;

/// `Retry-After` of a 503 while the server is starting (seconds).
pub const NOT_READY_RETRY_AFTER_SECS: &str = "5";

/// `Retry-After` of a 503 while the database refuses writes (seconds).
pub const STORAGE_RETRY_AFTER_SECS: &str = "10";

#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// Missing or malformed request parameters.
    #[error("{0}")]
    BadRequest(String),
    /// No participant has this session token.
    #[error("this study link is not valid")]
    UnknownParticipant,
    #[error("there is no such page")]
    NotFound,
    /// A GET of an address that only takes a form, or the like.
    #[error("this address does not take this kind of request")]
    WrongMethod,
    /// A form that this server did not issue for this step.
    #[error("this form was not issued for this step of your session")]
    ForgedForm { resume: String },
    /// A POST for a step that comes later than the participant's.
    #[error("this step comes later in the study: steps are taken in order")]
    OutOfOrder { resume: String },
    /// A different answer to a step that was already answered.
    #[error("this question was already answered, and a stored answer cannot be changed")]
    AlreadyAnswered { resume: String },
    /// A well-formed answer with a value that is not allowed.
    #[error("{message}")]
    InvalidAnswer { message: String, resume: String },
    /// The worker already took part in this study.
    #[error("you have already taken part in this study")]
    RepeatWorker,
    /// Every condition has the participants it needs.
    #[error("this study has all the participants it needs")]
    StudyFull,
    /// `/?direct=1` while direct links are switched off.
    #[error("this server does not start sessions from direct links")]
    DirectLinksOff,
    /// The participant was assigned under another plan than the one served
    /// now (the server was restarted with a different domain, teaching or
    /// configuration mid-study): continuing would mix two plans' examples.
    #[error("this study was changed while you were taking part, so your session cannot continue")]
    PlanChanged,
    /// The experimenter paused arrivals.
    #[error("this study is not accepting participants right now")]
    Paused,
    /// An axum extractor refused the request (status kept: 400, 413, 415, 422).
    #[error("{message}")]
    Rejected { status: StatusCode, message: String },
    /// An admin route without a valid token or session (no hint of which
    /// part was wrong).
    #[error("authentication required")]
    Unauthorized,
    /// An admin form without this session's CSRF token.
    #[error("this form is stale or was not issued by this server")]
    CsrfRejected,
    /// Too many failed logins from this address.
    #[error("too many failed attempts; try again in {retry_after_secs} seconds")]
    TooManyAttempts { retry_after_secs: u64 },
    /// An admin request with a bad value (named in the message).
    #[error("{0}")]
    AdminInvalid(String),
    /// An admin request for something that does not exist.
    #[error("{0}")]
    AdminNotFound(String),
    /// The domain and plan are still being prepared.
    #[error("the study is starting up")]
    NotReady,
    /// An admin computation (the analysis, a plot) did not end in time.
    #[error("{what} took longer than {seconds} seconds")]
    TookTooLong { what: &'static str, seconds: u64 },
    /// The database cannot take writes right now (a full disk, a
    /// read-only file, an I/O error, a lock held beyond the timeout):
    /// nothing of this request was stored. `detail` is logged (by the
    /// write health, once a minute), never shown.
    #[error("the study cannot store answers right now: {}", .kind.describe())]
    Storage { kind: FaultKind, detail: String },
    /// The server is shutting down (its database is closed).
    #[error("the server is restarting")]
    Stopping,
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

impl From<sqlx::Error> for WebError {
    fn from(e: sqlx::Error) -> Self {
        if matches!(e, sqlx::Error::PoolClosed) {
            return WebError::Stopping;
        }
        match FaultKind::of(&e) {
            Some(kind) => WebError::Storage {
                kind,
                detail: e.to_string(),
            },
            None => WebError::Internal(anyhow::Error::new(e).context("database")),
        }
    }
}

/// A storage fault met while answering, for the layer that reports it to
/// the write health (`web::faults::note_storage_faults`).
#[derive(Debug, Clone)]
pub struct StorageFaultSeen {
    pub kind: FaultKind,
    pub detail: String,
}

impl From<askama::Error> for WebError {
    fn from(e: askama::Error) -> Self {
        WebError::Internal(anyhow::Error::new(e).context("rendering a template"))
    }
}

fn rejected(status: StatusCode, body: String) -> WebError {
    // Never pass a 5xx of an extractor through as the user's fault.
    let status = if status.is_client_error() {
        status
    } else {
        StatusCode::BAD_REQUEST
    };
    WebError::Rejected {
        status,
        message: body,
    }
}

impl From<FormRejection> for WebError {
    fn from(r: FormRejection) -> Self {
        rejected(r.status(), r.body_text())
    }
}
impl From<QueryRejection> for WebError {
    fn from(r: QueryRejection) -> Self {
        rejected(r.status(), r.body_text())
    }
}
impl From<PathRejection> for WebError {
    fn from(r: PathRejection) -> Self {
        rejected(r.status(), r.body_text())
    }
}

/// The machine-readable form of an error, also attached to the HTML
/// response so that [`negotiate_errors`] can answer JSON instead.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorBody {
    pub status: u16,
    pub error: String,
    pub how_to_continue: String,
    pub resume: Option<String>,
    /// The storage fault that stopped the request (`disk_full`,
    /// `read_only`, `io_error`, `busy`), for the experimenter's tools.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fault: Option<&'static str>,
}

/// The page an error is shown as (`templates/error.html`).
#[derive(Template)]
#[template(path = "error.html")]
pub struct ErrorPage<'a> {
    pub title: &'a str,
    /// The error, as a sentence.
    pub message: String,
    /// A refusal that is nobody's mistake (a repeat worker): no alarm colour.
    pub polite: bool,
    pub body: &'a ErrorBody,
}

impl ErrorPage<'_> {
    /// Renders, falling back to plain text: an error page must not fail.
    pub fn render_page(&self) -> String {
        self.render().unwrap_or_else(|e| {
            tracing::error!("rendering the error page: {e}");
            format!("{}: {}", self.body.error, self.body.how_to_continue)
        })
    }
}

impl WebError {
    pub fn status(&self) -> StatusCode {
        match self {
            WebError::BadRequest(_) | WebError::AdminInvalid(_) => StatusCode::BAD_REQUEST,
            WebError::Unauthorized => StatusCode::UNAUTHORIZED,
            WebError::CsrfRejected => StatusCode::FORBIDDEN,
            WebError::TooManyAttempts { .. } => StatusCode::TOO_MANY_REQUESTS,
            WebError::AdminNotFound(_) => StatusCode::NOT_FOUND,
            WebError::UnknownParticipant | WebError::NotFound => StatusCode::NOT_FOUND,
            WebError::WrongMethod => StatusCode::METHOD_NOT_ALLOWED,
            WebError::ForgedForm { .. }
            | WebError::RepeatWorker
            | WebError::StudyFull
            | WebError::DirectLinksOff => StatusCode::FORBIDDEN,
            WebError::OutOfOrder { .. }
            | WebError::AlreadyAnswered { .. }
            | WebError::PlanChanged => StatusCode::CONFLICT,
            WebError::InvalidAnswer { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            WebError::Rejected { status, .. } => *status,
            WebError::NotReady
            | WebError::Paused
            | WebError::TookTooLong { .. }
            | WebError::Storage { .. }
            | WebError::Stopping => StatusCode::SERVICE_UNAVAILABLE,
            WebError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn resume(&self) -> Option<String> {
        match self {
            WebError::ForgedForm { resume }
            | WebError::OutOfOrder { resume }
            | WebError::AlreadyAnswered { resume }
            | WebError::InvalidAnswer { resume, .. } => Some(resume.clone()),
            _ => None,
        }
    }

    fn how_to_continue(&self) -> &'static str {
        match self {
            WebError::BadRequest(_) | WebError::Rejected { .. } => {
                "Open the study again from the link on Mechanical Turk or Prolific; if this keeps happening, contact the researchers."
            }
            WebError::UnknownParticipant | WebError::NotFound | WebError::WrongMethod => {
                "Open the study from the link on Mechanical Turk or Prolific: that link takes you to your own session."
            }
            WebError::ForgedForm { .. }
            | WebError::OutOfOrder { .. }
            | WebError::AlreadyAnswered { .. } => {
                "Nothing was changed. Follow the link below to continue where you are in the study."
            }
            WebError::InvalidAnswer { .. } => {
                "Nothing was stored. Go back to the question and choose one of the offered answers."
            }
            WebError::RepeatWorker => {
                "Thank you for your interest! This study takes each person only once. Please return the task so that others can take it."
            }
            WebError::StudyFull => {
                "Thank you for your interest! All places are taken. Please return the task so that others can find theirs."
            }
            WebError::DirectLinksOff => {
                "Open the study from the link on Mechanical Turk or Prolific."
            }
            WebError::PlanChanged => {
                "Your answers so far are kept. Please return the task, or contact the researchers, who can see your session and will compensate you for your time."
            }
            WebError::Paused => {
                "Thank you for your interest! The researchers have paused the study for now. Please try again later, or return the task."
            }
            WebError::Unauthorized => {
                "Log in at /admin/login, or send the header Authorization: Bearer <token>."
            }
            WebError::CsrfRejected => {
                "Nothing was changed. Reload the page and submit the form again."
            }
            WebError::TooManyAttempts { .. } => "Nothing was changed. Wait, then try again.",
            WebError::AdminInvalid(_) => {
                "Nothing was changed. Correct the value named above and try again."
            }
            WebError::AdminNotFound(_) => "Nothing was changed. Check the id and try again.",
            WebError::NotReady => "Please wait a minute and reload this page.",
            WebError::TookTooLong { .. } => {
                "Nothing was changed. The server is busy with other computations: try again in a little while."
            }
            WebError::Storage { .. } => {
                "Your answers so far are kept. Please wait a minute, then reload this page; if you were sending an answer, go back and send it again: it is stored once."
            }
            WebError::Stopping => {
                "Your answers so far are kept. Please wait a minute, then reload this page."
            }
            WebError::Internal(_) => {
                "Something went wrong on our side. Your earlier answers are stored; reload the page in a moment."
            }
        }
    }

    fn body(&self) -> ErrorBody {
        let error = match self {
            WebError::Internal(_) => "internal error".to_string(),
            e => e.to_string(),
        };
        ErrorBody {
            status: self.status().as_u16(),
            error,
            how_to_continue: self.how_to_continue().to_string(),
            resume: self.resume(),
            fault: match self {
                WebError::Storage { kind, .. } => Some(kind.name()),
                _ => None,
            },
        }
    }
}

impl IntoResponse for WebError {
    fn into_response(self) -> Response {
        match &self {
            WebError::Internal(e) => tracing::error!(error = ?e, "internal error"),
            // Said once a minute by the write health, not once a request.
            WebError::Storage { .. } | WebError::Stopping => {}
            _ => tracing::info!(status = self.status().as_u16(), "refused: {self}"),
        }
        let body = self.body();
        let polite = matches!(
            self,
            WebError::RepeatWorker | WebError::StudyFull | WebError::Paused | WebError::PlanChanged
        );
        let mut message = body.error.clone();
        if let Some(first) = message.get(..1) {
            message.replace_range(..1, &first.to_uppercase());
        }
        let page = ErrorPage {
            title: match self {
                WebError::Storage { .. } | WebError::Stopping => "Please try again in a minute",
                _ if polite => "Thank you",
                _ => "This did not work",
            },
            message,
            polite,
            body: &body,
        };
        let html = page.render_page();
        let mut response = (self.status(), Html(html)).into_response();
        match &self {
            WebError::NotReady => {
                // A start from the cache is ready within a second or two; the
                // cold precompute happens before anyone is sent here.
                response.headers_mut().insert(
                    header::RETRY_AFTER,
                    HeaderValue::from_static(NOT_READY_RETRY_AFTER_SECS),
                );
            }
            WebError::TookTooLong { .. } => {
                response
                    .headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from_static("10"));
            }
            WebError::Storage { kind, detail } => {
                response.headers_mut().insert(
                    header::RETRY_AFTER,
                    HeaderValue::from_static(STORAGE_RETRY_AFTER_SECS),
                );
                response.extensions_mut().insert(StorageFaultSeen {
                    kind: *kind,
                    detail: detail.clone(),
                });
            }
            WebError::Stopping => {
                response.headers_mut().insert(
                    header::RETRY_AFTER,
                    HeaderValue::from_static(NOT_READY_RETRY_AFTER_SECS),
                );
            }
            WebError::TooManyAttempts { retry_after_secs } => {
                if let Ok(v) = HeaderValue::from_str(&retry_after_secs.to_string()) {
                    response.headers_mut().insert(header::RETRY_AFTER, v);
                }
            }
            WebError::Unauthorized => {
                response
                    .headers_mut()
                    .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            _ => {}
        }
        response.extensions_mut().insert(body);
        response
    }
}

/// Answers JSON instead of the error page when the client asks for JSON,
/// and always under `/admin/api/` (DESIGN §6: every API response, refusals
/// included, is JSON, whatever the client accepts).
pub async fn negotiate_errors(request: Request, next: Next) -> Response {
    let wants_json = request.uri().path().starts_with("/admin/api/")
        || request
            .headers()
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.contains("application/json"));
    let response = next.run(request).await;
    if !wants_json {
        return response;
    }
    match response.extensions().get::<ErrorBody>().cloned() {
        Some(body) => {
            let status = response.status();
            let mut json = (status, Json(body)).into_response();
            // The refusal's own headers (Retry-After, WWW-Authenticate, the
            // admin side's frame-ancestors) stay; only the body changes.
            for (name, value) in response.headers() {
                if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
                    json.headers_mut().append(name, value.clone());
                }
            }
            json
        }
        None => response,
    }
}

/// The answer to a request whose handler panicked (the panic itself is
/// reported by the panic hook).
pub fn panicked(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    WebError::Internal(anyhow::anyhow!("a request handler panicked")).into_response()
}

/// The fallback of the router: an unknown path.
pub async fn not_found() -> WebError {
    WebError::NotFound
}

/// A known path with a method it does not take.
pub async fn wrong_method() -> WebError {
    WebError::WrongMethod
}
