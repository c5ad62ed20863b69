//! Who may use the admin side: the admin token (bearer, for scripts) or a
//! browser session opened with it (an HttpOnly, SameSite=Strict cookie whose
//! secret is stored hashed), with a CSRF token on every state-changing form
//! of a session, constant-time comparisons, and a per-address limit on
//! failed attempts.

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::Context;
use axum::extract::{ConnectInfo, Request, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use rand::RngCore;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use askama::Template;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::Form;
use crate::config::Config;
use crate::store::{self, Actor, AuditAction};

/// Name of the session cookie.
pub const SESSION_COOKIE: &str = "exemplar_admin";
/// Failed attempts allowed per address within [`FAILURE_WINDOW`].
pub const MAX_FAILURES: u32 = 10;
pub const FAILURE_WINDOW: Duration = Duration::from_secs(10 * 60);

fn sha256_hex(s: &str) -> String {
    hex::encode(Sha256::digest(s.as_bytes()))
}

fn random_hex() -> String {
    let mut b = [0u8; 32];
    rand::rng().fill_bytes(&mut b);
    hex::encode(b)
}

fn ct_eq(a: &str, b: &str) -> bool {
    a.as_bytes().ct_eq(b.as_bytes()).into()
}

/// The admin side's credentials and settings, and the failed-attempt counts.
pub struct AdminAuth {
    /// SHA-256 (hex) of the admin token.
    token_hash: String,
    session_ttl: Duration,
    secure_cookie: bool,
    failures: Mutex<HashMap<IpAddr, (u32, Instant)>>,
}

impl AdminAuth {
    /// The configured token, or the stored hash of a generated one, or (on
    /// first start) a new token: printed once in the log, its hash written
    /// atomically beside the database.
    pub fn from_config(config: &Config) -> anyhow::Result<AdminAuth> {
        let token_hash = match &config.admin.token {
            Some(t) => sha256_hex(t),
            None => load_or_generate_token_hash(&config.admin_token_path())?,
        };
        Ok(AdminAuth {
            token_hash,
            session_ttl: Duration::from_secs(config.admin.session_minutes * 60),
            secure_cookie: config.admin.secure_cookie,
            failures: Mutex::new(HashMap::new()),
        })
    }

    pub fn token_matches(&self, presented: &str) -> bool {
        ct_eq(&sha256_hex(presented), &self.token_hash)
    }

    /// Seconds until this address may try again, if it is blocked.
    fn blocked_for(&self, ip: IpAddr) -> Option<u64> {
        let mut failures = self.failures.lock().expect("not poisoned");
        let (count, since) = *failures.get(&ip)?;
        let elapsed = since.elapsed();
        if elapsed >= FAILURE_WINDOW {
            failures.remove(&ip);
            return None;
        }
        (count >= MAX_FAILURES).then(|| (FAILURE_WINDOW - elapsed).as_secs().max(1))
    }

    fn record_failure(&self, ip: IpAddr) {
        let mut failures = self.failures.lock().expect("not poisoned");
        // Bounded: forget stale entries when the table grows.
        if failures.len() > 10_000 {
            failures.retain(|_, (_, since)| since.elapsed() < FAILURE_WINDOW);
        }
        let entry = failures.entry(ip).or_insert((0, Instant::now()));
        if entry.1.elapsed() >= FAILURE_WINDOW {
            *entry = (0, Instant::now());
        }
        entry.0 += 1;
    }

    fn check_blocked(&self, ip: IpAddr) -> Result<(), WebError> {
        match self.blocked_for(ip) {
            Some(retry_after_secs) => Err(WebError::TooManyAttempts { retry_after_secs }),
            None => Ok(()),
        }
    }

    fn cookie(&self, value: &str, max_age: Duration) -> HeaderValue {
        let secure = if self.secure_cookie { "; Secure" } else { "" };
        HeaderValue::from_str(&format!(
            "{SESSION_COOKIE}={value}; Path=/admin; HttpOnly; SameSite=Strict; Max-Age={}{secure}",
            max_age.as_secs()
        ))
        .expect("a cookie of hex and ASCII")
    }
}

fn load_or_generate_token_hash(path: &Path) -> anyhow::Result<String> {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            let hash = text.trim().to_string();
            anyhow::ensure!(
                hash.len() == 64 && hash.bytes().all(|b| b.is_ascii_hexdigit()),
                "{} does not hold a SHA-256 in hex; delete it to generate a new admin token",
                path.display()
            );
            tracing::info!(
                "admin token: the one printed at first start (its hash is in {}; delete that file for a new one)",
                path.display()
            );
            Ok(hash.to_ascii_lowercase())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            let token = random_hex();
            let hash = sha256_hex(&token);
            crate::config::write_private(path, format!("{hash}\n").as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            tracing::warn!(
                "generated the admin token {token} — shown this once; only its hash is kept in {}. Log in at /admin/login or send Authorization: Bearer <token>",
                path.display()
            );
            Ok(hash)
        }
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Who is calling, once authenticated (a request extension).
#[derive(Debug, Clone)]
pub struct Identity {
    pub actor: Actor,
    /// The session's CSRF token; None for the bearer token (no cookie, so no
    /// cross-site request can carry it).
    pub csrf_token: Option<String>,
    /// The session cookie's secret hash (for logout).
    secret_hash: Option<String>,
}

impl Identity {
    /// Checks the CSRF token a session's form carries (bearer calls need none).
    pub fn check_csrf(&self, presented: &str) -> Result<(), WebError> {
        match &self.csrf_token {
            None => Ok(()),
            Some(expected) if !presented.is_empty() && ct_eq(expected, presented) => Ok(()),
            Some(_) => Err(WebError::CsrfRejected),
        }
    }

    /// The CSRF token to put in the forms of a page (empty for bearer).
    pub fn form_token(&self) -> String {
        self.csrf_token.clone().unwrap_or_default()
    }
}

fn session_secret(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(name, _)| *name == SESSION_COOKIE)
        .map(|(_, value)| value.trim().to_string())
        .filter(|v| !v.is_empty())
}

fn bearer(headers: &HeaderMap) -> Option<&str> {
    let v = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = v.split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then_some(token.trim())
}

/// The paths under `/admin` open without credentials: the login form.
pub const OPEN_PATHS: [&str; 1] = ["/login"];

/// Refuses every admin request without a valid bearer token or session,
/// except the login form. Runs on the nested router, so the paths it sees
/// are relative to `/admin`, the fallback (unknown paths) included.
pub async fn require_admin(
    State(state): State<AppState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    request: Request,
    next: Next,
) -> Response {
    let mut response = match authenticate(&state, peer, request, next).await {
        Ok(r) => r,
        Err(e) => e.into_response(),
    };
    // The admin pages, refusals included, are never framed, by anyone.
    response.headers_mut().insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("frame-ancestors 'none'"),
    );
    response
}

async fn authenticate(
    state: &AppState,
    peer: SocketAddr,
    mut request: Request,
    next: Next,
) -> Result<Response, WebError> {
    if OPEN_PATHS.contains(&request.uri().path()) {
        return Ok(next.run(request).await);
    }
    let auth = &state.admin;
    let headers = request.headers();
    let identity = if let Some(token) = headers.get(header::AUTHORIZATION).map(|_| bearer(headers))
    {
        auth.check_blocked(peer.ip())?;
        match token {
            Some(t) if auth.token_matches(t) => Identity {
                actor: Actor("bearer".into()),
                csrf_token: None,
                secret_hash: None,
            },
            _ => {
                auth.record_failure(peer.ip());
                return Err(WebError::Unauthorized);
            }
        }
    } else if let Some(secret) = session_secret(headers) {
        let hash = sha256_hex(&secret);
        match store::admin_session(&state.pool, &hash, state.clock.now_ms()).await? {
            Some(csrf) => Identity {
                actor: Actor(format!("session:{}", &hash[..12])),
                csrf_token: Some(csrf),
                secret_hash: Some(hash),
            },
            None => return Err(WebError::Unauthorized),
        }
    } else {
        return Err(WebError::Unauthorized);
    };
    request.extensions_mut().insert(identity);
    Ok(next.run(request).await)
}

#[derive(Template)]
#[template(path = "admin/login.html")]
struct LoginPage {
    message: Option<String>,
}

/// `GET /admin/login`: the login form.
pub async fn show_login() -> Result<Response, WebError> {
    Ok(Html(LoginPage { message: None }.render()?).into_response())
}

#[derive(Deserialize)]
pub struct LoginForm {
    #[serde(default)]
    token: String,
}

/// `POST /admin/login`: a right token opens a session (cookie) and goes to
/// the dashboard; a wrong one is a 401 with the form again, counted against
/// the address.
pub async fn log_in(
    State(state): State<AppState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Form(form): Form<LoginForm>,
) -> Result<Response, WebError> {
    let auth = &state.admin;
    auth.check_blocked(peer.ip())?;
    if !auth.token_matches(form.token.trim()) {
        auth.record_failure(peer.ip());
        tracing::info!(peer = %peer.ip(), "failed admin login");
        let page = LoginPage {
            message: Some("That token is not right.".into()),
        };
        return Ok((WebError::Unauthorized.status(), Html(page.render()?)).into_response());
    }
    let secret = random_hex();
    let hash = sha256_hex(&secret);
    let now = state.clock.now_ms();
    let ttl = auth.session_ttl;
    store::create_admin_session(
        &state.writer,
        &hash,
        &random_hex(),
        now,
        now + ttl.as_millis() as i64,
    )
    .await?;
    let actor = Actor(format!("session:{}", &hash[..12]));
    store::audit_session(
        &state.writer,
        &actor,
        AuditAction::Login,
        &state.config.study.id,
        now,
    )
    .await?;
    let mut response = Redirect::to("/admin").into_response();
    response
        .headers_mut()
        .insert(header::SET_COOKIE, auth.cookie(&secret, ttl));
    Ok(response)
}

#[derive(Deserialize)]
pub struct CsrfForm {
    #[serde(default)]
    pub csrf: String,
}

/// `POST /admin/logout`: ends the session (CSRF-protected).
pub async fn log_out(
    State(state): State<AppState>,
    axum::Extension(identity): axum::Extension<Identity>,
    Form(form): Form<CsrfForm>,
) -> Result<Response, WebError> {
    identity.check_csrf(&form.csrf)?;
    if let Some(hash) = &identity.secret_hash {
        store::delete_admin_session(&state.writer, hash).await?;
        store::audit_session(
            &state.writer,
            &identity.actor,
            AuditAction::Logout,
            &state.config.study.id,
            state.clock.now_ms(),
        )
        .await?;
    }
    let mut response = Redirect::to("/admin/login").into_response();
    response
        .headers_mut()
        .insert(header::SET_COOKIE, state.admin.cookie("", Duration::ZERO));
    Ok(response)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn auth(token: &str) -> AdminAuth {
        AdminAuth {
            token_hash: sha256_hex(token),
            session_ttl: Duration::from_secs(60),
            secure_cookie: true,
            failures: Mutex::new(HashMap::new()),
        }
    }

    #[test]
    fn only_the_exact_token_matches() {
        let a = auth("0123456789abcdef-token");
        assert!(a.token_matches("0123456789abcdef-token"));
        assert!(!a.token_matches("0123456789abcdef-toke"));
        assert!(!a.token_matches(""));
    }

    #[test]
    fn an_address_is_blocked_after_too_many_failures_and_others_are_not() {
        let a = auth("0123456789abcdef-token");
        let ip: IpAddr = "127.0.0.9".parse().unwrap();
        for _ in 0..MAX_FAILURES - 1 {
            a.record_failure(ip);
        }
        assert!(a.check_blocked(ip).is_ok());
        a.record_failure(ip);
        assert!(matches!(
            a.check_blocked(ip),
            Err(WebError::TooManyAttempts { .. })
        ));
        assert!(a.check_blocked("127.0.0.10".parse().unwrap()).is_ok());
    }

    #[test]
    fn the_session_cookie_is_http_only_strict_and_secure_when_configured() {
        let c = auth("0123456789abcdef-token").cookie("abc", Duration::from_secs(60));
        let c = c.to_str().unwrap();
        assert!(c.starts_with("exemplar_admin=abc;"));
        for part in [
            "HttpOnly",
            "SameSite=Strict",
            "Secure",
            "Path=/admin",
            "Max-Age=60",
        ] {
            assert!(c.contains(part), "{c} lacks {part}");
        }
    }

    #[test]
    fn a_generated_token_is_stored_hashed_and_reread() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/admin-token.sha256");
        let first = load_or_generate_token_hash(&path).unwrap();
        assert_eq!(load_or_generate_token_hash(&path).unwrap(), first);
        assert_eq!(std::fs::read_to_string(&path).unwrap().trim(), first);
        std::fs::write(&path, "not a hash").unwrap();
        assert!(load_or_generate_token_hash(&path).is_err());
    }

    #[test]
    fn the_session_cookie_is_found_among_others() {
        let mut h = HeaderMap::new();
        h.insert(
            header::COOKIE,
            HeaderValue::from_static("a=1; exemplar_admin=s3cret; b=2"),
        );
        assert_eq!(session_secret(&h).as_deref(), Some("s3cret"));
        let id = Identity {
            actor: Actor("x".into()),
            csrf_token: Some("tok".into()),
            secret_hash: None,
        };
        assert!(id.check_csrf("tok").is_ok());
        assert!(id.check_csrf("").is_err());
        assert!(id.check_csrf("tok2").is_err());
    }
}
