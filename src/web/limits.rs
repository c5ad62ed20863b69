//! Per-address limits: the client's address (the connection's, or the last
//! `X-Forwarded-For` entry behind a trusted proxy), and the arrivals limiter
//! (GCRA from `governor`, keyed by address) in front of `GET /`.

use std::net::{IpAddr, SocketAddr};
use std::num::NonZeroU32;

use axum::extract::{ConnectInfo, Request, State};
use axum::http::HeaderMap;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use governor::clock::{Clock, DefaultClock};
use governor::{DefaultKeyedRateLimiter, Quota, RateLimiter};

use super::AppState;
use super::error::WebError;

/// The address a request counts against.
pub fn client_address(peer: SocketAddr, headers: &HeaderMap, trust_forwarded_for: bool) -> IpAddr {
    if trust_forwarded_for
        && let Some(ip) = headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .filter_map(|s| s.trim().parse::<IpAddr>().ok())
            .next_back()
    {
        return ip;
    }
    peer.ip()
}

/// Arrivals per address.
pub struct ArrivalLimiter {
    limiter: DefaultKeyedRateLimiter<IpAddr>,
}

impl ArrivalLimiter {
    pub fn per_minute(n: u32) -> ArrivalLimiter {
        let n = NonZeroU32::new(n).unwrap_or(NonZeroU32::MIN);
        ArrivalLimiter {
            limiter: RateLimiter::keyed(Quota::per_minute(n).allow_burst(n)),
        }
    }

    /// Ok, or the seconds until this address may arrive again.
    pub fn check(&self, ip: IpAddr) -> Result<(), u64> {
        if self.limiter.len() > 100_000 {
            self.limiter.retain_recent();
        }
        self.limiter.check_key(&ip).map_err(|not_until| {
            not_until
                .wait_time_from(DefaultClock::default().now())
                .as_secs()
                .max(1)
        })
    }
}

/// Limits arrivals: a `GET /` with study parameters (an MTurk, Prolific or
/// direct entry) counts; the bare landing page and MTurk's preview do not.
pub async fn limit_arrivals(
    State(state): State<AppState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    request: Request,
    next: Next,
) -> Response {
    let query = request.uri().query().unwrap_or("");
    let arrival = !query.is_empty() && !query.contains("ASSIGNMENT_ID_NOT_AVAILABLE");
    if arrival {
        let ip = client_address(
            peer,
            request.headers(),
            state.config.server.trust_forwarded_for,
        );
        if let Err(retry_after_secs) = state.arrivals.check(ip) {
            tracing::info!(%ip, "arrival limited");
            return WebError::TooManyAttempts { retry_after_secs }.into_response();
        }
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forwarded_for_counts_only_behind_a_trusted_proxy() {
        let peer: SocketAddr = "127.0.0.1:5000".parse().unwrap();
        let mut h = HeaderMap::new();
        h.insert("x-forwarded-for", "10.0.0.1, 203.0.113.7".parse().unwrap());
        assert_eq!(client_address(peer, &h, false), peer.ip());
        assert_eq!(
            client_address(peer, &h, true),
            "203.0.113.7".parse::<IpAddr>().unwrap()
        );
        assert_eq!(client_address(peer, &HeaderMap::new(), true), peer.ip());
    }

    #[test]
    fn an_address_gets_its_quota_and_then_waits_while_others_do_not() {
        let l = ArrivalLimiter::per_minute(3);
        let a: IpAddr = "192.0.2.1".parse().unwrap();
        for _ in 0..3 {
            assert!(l.check(a).is_ok());
        }
        let wait = l.check(a).unwrap_err();
        assert!((1..=60).contains(&wait), "{wait}");
        assert!(l.check("192.0.2.2".parse().unwrap()).is_ok());
    }
}
