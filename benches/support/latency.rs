//! Latency summaries shared by the benches that time requests
//! (`benches/admin.rs`, `benches/load.rs`).

use std::time::Duration;

use exemplar::quantile::quantile;

/// Count, p50, p99 and max of latencies, in ms, as JSON; percentiles by
/// the crate's one rule ([`quantile`]: type 7, linear between order
/// statistics); all 0 for no latencies.
pub fn summary(mut v: Vec<Duration>) -> serde_json::Value {
    v.sort();
    let ms: Vec<f64> = v.iter().map(|d| d.as_secs_f64() * 1e3).collect();
    let at = |q: f64| if ms.is_empty() { 0.0 } else { quantile(&ms, q) };
    serde_json::json!({
        "count": ms.len(),
        "p50_ms": at(0.50),
        "p99_ms": at(0.99),
        "max_ms": at(1.0),
    })
}
