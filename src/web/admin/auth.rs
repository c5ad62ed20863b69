//! Who may use the admin side: the admin token (bearer, for scripts) or a
//! browser session opened with it (an HttpOnly, SameSite=Strict cookie whose
//! secret is stored hashed), with a CSRF token on every state-changing form
//! of a session, constant-time comparisons, and a limit on failed attempts
//! per client network ([`FailureLimiter`]).

use std::hash::Hash;
use std::net::{IpAddr, Ipv6Addr, SocketAddr};
use std::num::NonZeroU32;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use axum::extract::{ConnectInfo, Request, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use governor::clock::{Clock, DefaultClock};
use governor::nanos::Nanos;
use governor::state::StateStore;
use governor::state::keyed::{DashMapStateStore, ShrinkableKeyedStateStore};
use governor::{Quota, RateLimiter};
use rand::RngCore;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use askama::Template;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::Form;
use super::super::limits::client_address;
use crate::config::Config;
use crate::store::{self, Actor, AuditAction};

/// Name of the session cookie.
pub const SESSION_COOKIE: &str = "exemplar_admin";
/// Failed attempts a client network may make at once; then one more per
/// [`FAILURE_REPLENISH`].
pub const MAX_FAILURES: u32 = 10;
pub const FAILURE_REPLENISH: Duration = Duration::from_secs(60);
/// Client networks whose failures are remembered at most (about 100 bytes
/// each): past that, after forgetting those whose failures have expired,
/// new networks share one limit ([`Net::Overflow`]).
pub const MAX_TRACKED_NETWORKS: usize = 100_000;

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

/// The network a failed attempt counts against: an IPv4 address, or an
/// IPv6 address's /64 (one subscriber's prefix: an attacker with a /64
/// would otherwise get 2⁶⁴ fresh limits); IPv4-mapped IPv6 as IPv4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Net {
    Addr(IpAddr),
    /// Networks beyond [`MAX_TRACKED_NETWORKS`], together.
    Overflow,
}

impl Net {
    pub fn of(ip: IpAddr) -> Net {
        match ip {
            IpAddr::V4(v4) => Net::Addr(IpAddr::V4(v4)),
            IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
                Some(v4) => Net::Addr(IpAddr::V4(v4)),
                None => Net::Addr(IpAddr::V6(Ipv6Addr::from_bits(
                    v6.to_bits() & !u128::from(u64::MAX),
                ))),
            },
        }
    }
}

/// A check of the failure limiter: `record` a failure, or only ask whether
/// one more would be allowed (for a right token, which never counts).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct Attempt {
    net: Net,
    record: bool,
}

/// governor's own keyed store (a DashMap of GCRA states per network), with
/// one addition governor lacks: a probe that measures without recording.
/// governor replaces a state only when the decision closure succeeds, so a
/// probe turns every decision into an error that carries it out.
#[derive(Clone, Default)]
struct FailureStore(Arc<DashMapStateStore<Net>>);

impl StateStore for FailureStore {
    type Key = Attempt;

    fn measure_and_replace<T, F, E>(&self, key: &Attempt, f: F) -> Result<T, E>
    where
        F: Fn(Option<Nanos>) -> Result<(T, Nanos), E>,
    {
        if key.record {
            return self.0.measure_and_replace(&key.net, f);
        }
        if !self.0.contains_key(&key.net) {
            // Never failed (or forgotten): a fresh state, and none is made.
            return f(None).map(|(t, _)| t);
        }
        let kept = self.0.measure_and_replace(&key.net, |tat| {
            Err::<(std::convert::Infallible, Nanos), _>(f(tat).map(|(t, _)| t))
        });
        match kept {
            Ok(never) => match never {},
            Err(decision) => decision,
        }
    }
}

impl ShrinkableKeyedStateStore<Attempt> for FailureStore {
    fn retain_recent(&self, drop_below: Nanos) {
        ShrinkableKeyedStateStore::retain_recent(&*self.0, drop_below);
    }
    fn len(&self) -> usize {
        ShrinkableKeyedStateStore::len(&*self.0)
    }
    fn is_empty(&self) -> bool {
        ShrinkableKeyedStateStore::is_empty(&*self.0)
    }
}

/// Failed admin attempts per client network: GCRA from `governor` (the
/// arrivals' limiter), [`MAX_FAILURES`] at once, then one per
/// [`FAILURE_REPLENISH`]. A network that used them up is refused (429)
/// even with the right token, so that guessing cannot go on; any other
/// network is not affected. Memory is bounded by `max_tracked`.
pub struct FailureLimiter {
    limiter: RateLimiter<Attempt, FailureStore, DefaultClock>,
    /// The limiter's own store, for its size.
    store: FailureStore,
    max_tracked: usize,
}

impl FailureLimiter {
    pub fn new(max_failures: u32, replenish: Duration, max_tracked: usize) -> FailureLimiter {
        let burst = NonZeroU32::new(max_failures).unwrap_or(NonZeroU32::MIN);
        let quota = Quota::with_period(replenish)
            .expect("a nonzero period")
            .allow_burst(burst);
        let store = FailureStore::default();
        FailureLimiter {
            limiter: RateLimiter::new(quota, store.clone(), DefaultClock::default()),
            store,
            max_tracked: max_tracked.max(1),
        }
    }

    /// The key of `ip`'s network; when the table is full (after forgetting
    /// expired states) and `ip`'s network is not in it, the shared one.
    fn key_of(&self, ip: IpAddr) -> Net {
        let net = Net::of(ip);
        let store = &self.store.0;
        if store.len() >= self.max_tracked && !store.contains_key(&net) {
            self.limiter.retain_recent();
            if store.len() >= self.max_tracked && !store.contains_key(&net) {
                return Net::Overflow;
            }
        }
        net
    }

    fn seconds_until(not_until: governor::NotUntil<<DefaultClock as Clock>::Instant>) -> u64 {
        not_until
            .wait_time_from(DefaultClock::default().now())
            .as_secs()
            .max(1)
    }

    /// Counts a failure from `ip`: Ok while its network has attempts left,
    /// else the seconds until it has one.
    pub fn record_failure(&self, ip: IpAddr) -> Result<(), u64> {
        let net = self.key_of(ip);
        self.limiter
            .check_key(&Attempt { net, record: true })
            .map_err(Self::seconds_until)
    }

    /// Whether `ip`'s network may still try (nothing is counted): Ok, or
    /// the seconds until it may.
    pub fn check(&self, ip: IpAddr) -> Result<(), u64> {
        let net = self.key_of(ip);
        self.limiter
            .check_key(&Attempt { net, record: false })
            .map_err(Self::seconds_until)
    }

    /// Networks remembered now.
    pub fn tracked(&self) -> usize {
        self.limiter.len()
    }
}

/// The admin side's credentials and settings, and the failed-attempt
/// limiter.
pub struct AdminAuth {
    /// SHA-256 (hex) of the admin token.
    token_hash: String,
    session_ttl: Duration,
    secure_cookie: bool,
    /// Take the client's address from `X-Forwarded-For` (the arrivals' rule).
    trust_forwarded_for: bool,
    failures: FailureLimiter,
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
            trust_forwarded_for: config.server.trust_forwarded_for,
            failures: FailureLimiter::new(MAX_FAILURES, FAILURE_REPLENISH, MAX_TRACKED_NETWORKS),
        })
    }

    /// Client networks whose failures the limiter remembers now.
    pub fn tracked_networks(&self) -> usize {
        self.failures.tracked()
    }

    pub fn token_matches(&self, presented: &str) -> bool {
        ct_eq(&sha256_hex(presented), &self.token_hash)
    }

    /// The client's address, by the arrivals' rule (the last
    /// `X-Forwarded-For` entry behind a trusted proxy).
    fn client(&self, peer: SocketAddr, headers: &HeaderMap) -> IpAddr {
        client_address(peer, headers, self.trust_forwarded_for)
    }

    /// Decides a presented token from `ip`: the right one passes unless
    /// this network used up its attempts (then nothing is counted); a
    /// wrong one is a failure of this network, 401 while it has attempts
    /// left, 429 after. Either way a blocked network learns nothing.
    fn judge(&self, ip: IpAddr, right: bool) -> Result<(), WebError> {
        let verdict = if right {
            self.failures.check(ip)
        } else {
            self.failures.record_failure(ip)
        };
        match verdict {
            Err(retry_after_secs) => Err(WebError::TooManyAttempts { retry_after_secs }),
            Ok(()) if right => Ok(()),
            Ok(()) => {
                tracing::info!(client = %ip, "failed admin authentication");
                Err(WebError::Unauthorized)
            }
        }
    }

    fn cookie(&self, value: &str, max_age: Duration) -> HeaderValue {
        let max_age = i64::try_from(max_age.as_secs()).unwrap_or(i64::MAX);
        let c = cookie::Cookie::build((SESSION_COOKIE, value))
            .path("/admin")
            .http_only(true)
            .same_site(cookie::SameSite::Strict)
            .max_age(cookie::time::Duration::seconds(max_age))
            .secure(self.secure_cookie);
        HeaderValue::from_str(&c.to_string()).expect("a cookie of hex and ASCII")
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
        .flat_map(cookie::Cookie::split_parse)
        .filter_map(Result::ok)
        .find(|c| c.name() == SESSION_COOKIE)
        .map(|c| c.value().to_string())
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
        let right = token.is_some_and(|t| auth.token_matches(t));
        auth.judge(auth.client(peer, headers), right)?;
        Identity {
            actor: Actor("bearer".into()),
            csrf_token: None,
            secret_hash: None,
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
    headers: HeaderMap,
    Form(form): Form<LoginForm>,
) -> Result<Response, WebError> {
    let auth = &state.admin;
    let right = auth.token_matches(form.token.trim());
    match auth.judge(auth.client(peer, &headers), right) {
        Ok(()) => {}
        Err(WebError::Unauthorized) => {
            let page = LoginPage {
                message: Some("That token is not right.".into()),
            };
            return Ok((WebError::Unauthorized.status(), Html(page.render()?)).into_response());
        }
        Err(e) => return Err(e),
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
            trust_forwarded_for: true,
            failures: FailureLimiter::new(MAX_FAILURES, FAILURE_REPLENISH, 64),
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
    fn a_network_is_blocked_after_too_many_failures_and_others_are_not() {
        let a = auth("0123456789abcdef-token");
        let ip: IpAddr = "203.0.113.9".parse().unwrap();
        for _ in 0..MAX_FAILURES {
            assert!(matches!(a.judge(ip, false), Err(WebError::Unauthorized)));
        }
        // Blocked: wrong and right tokens alike, so guessing stops here.
        for right in [false, true] {
            match a.judge(ip, right) {
                Err(WebError::TooManyAttempts { retry_after_secs }) => {
                    assert!((1..=60).contains(&retry_after_secs), "{retry_after_secs}")
                }
                other => panic!("{right}: {other:?}"),
            }
        }
        // Another network, even the neighbouring address, is not.
        assert!(a.judge("203.0.113.10".parse().unwrap(), true).is_ok());
        // A right token counts nothing: it can be used any number of times.
        let other: IpAddr = "198.51.100.1".parse().unwrap();
        for _ in 0..3 * MAX_FAILURES {
            assert!(a.judge(other, true).is_ok());
        }
        assert!(matches!(a.judge(other, false), Err(WebError::Unauthorized)));
    }

    #[test]
    fn ipv6_counts_per_64_and_mapped_ipv4_as_ipv4() {
        let a: IpAddr = "2001:db8:1:2:aaaa::1".parse().unwrap();
        let b: IpAddr = "2001:db8:1:2:ffff::9".parse().unwrap();
        let c: IpAddr = "2001:db8:1:3::1".parse().unwrap();
        assert_eq!(Net::of(a), Net::of(b));
        assert_ne!(Net::of(a), Net::of(c));
        assert_eq!(
            Net::of("::ffff:192.0.2.4".parse().unwrap()),
            Net::of("192.0.2.4".parse().unwrap())
        );
        let limiter = FailureLimiter::new(2, FAILURE_REPLENISH, 64);
        for _ in 0..2 {
            assert!(limiter.record_failure(a).is_ok());
        }
        assert!(limiter.check(b).is_err(), "the same /64");
        assert!(limiter.check(c).is_ok());
    }

    #[test]
    fn the_limiter_remembers_a_bounded_number_of_networks() {
        let limiter = FailureLimiter::new(3, FAILURE_REPLENISH, 16);
        for i in 0..1_000u32 {
            let ip = IpAddr::from(std::net::Ipv4Addr::from(0x0a00_0000 + i));
            let _ = limiter.record_failure(ip);
        }
        // 16 networks and the shared one of those beyond.
        assert_eq!(limiter.tracked(), 17);
        // One in the table keeps its own limit (one failure of three);
        // one beyond it shares the overflow's, used up by the flood (the
        // one case where others' failures refuse a right token: a flood
        // from more networks than the table holds).
        let tracked = IpAddr::from(std::net::Ipv4Addr::from(0x0a00_0000));
        assert!(limiter.check(tracked).is_ok());
        let beyond = IpAddr::from(std::net::Ipv4Addr::from(0x0b00_0001));
        assert!(limiter.check(beyond).is_err());
        // Probing makes no entry.
        for i in 0..100u32 {
            let _ = limiter.check(IpAddr::from(std::net::Ipv4Addr::from(0x0c00_0000 + i)));
        }
        assert_eq!(limiter.tracked(), 17);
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
