//! The admin side nobody can lock or stall (issue 24), measured: two modes of
//! `benches/admin.rs`, each printing one JSON object.
//!
//! - `--lockout`: the real server on loopback behind a "proxy" (trusted
//!   `X-Forwarded-For`): the right token's latency from one address before
//!   and after 12 failed attempts from another, and while failures from
//!   1,000 other addresses keep arriving.
//! - `--stall`: the real binary (`exemplar serve --every 150`) with 20
//!   participants taking the journey while the experimenter asks the
//!   planner for d = 0.001 (an effect no study can reach) over and over,
//!   and the dashboard with it; then SIGTERM, timed until the process is
//!   gone.
//! - `--planner`: the sample-size planner alone, timed per effect size
//!   (d = 0.002 to 3 and one too small), in this process.
//!
//! Bounded in count and time; loopback only.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use reqwest::StatusCode;
use tokio::sync::Mutex;

use super::helpers::{ADMIN_TOKEN, answer_fields, page_form, spawn_app_with};
use super::latency::summary;

fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap()
}

async fn timed(r: reqwest::RequestBuilder) -> (StatusCode, Duration) {
    let t = Instant::now();
    let resp = r.send().await.unwrap();
    let status = resp.status();
    let _ = resp.bytes().await;
    (status, t.elapsed())
}

/// The right token's latency from 198.51.100.2 around someone else's
/// failures. The route is `/admin/api/model` (authenticated, no analysis:
/// its time is the authentication's and the route's, nothing else).
pub async fn lockout(samples: usize) -> serde_json::Value {
    let app = spawn_app_with(|c| c.server.trust_forwarded_for = true, true).await;
    let c = client();
    let url = app.url("/admin/api/model");
    let from = |ip: String, token: &str| {
        c.get(&url)
            .bearer_auth(token)
            .header("x-forwarded-for", format!("10.9.9.9, {ip}"))
    };
    let right = "198.51.100.2".to_string();
    let sample = async |n: usize| {
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            let (status, d) = timed(from(right.clone(), ADMIN_TOKEN)).await;
            assert_eq!(status, StatusCode::OK);
            v.push(d);
        }
        v
    };
    // Warm the connection and the route.
    sample(20).await;
    let before = sample(samples).await;
    let mut failures = Vec::new();
    for _ in 0..12 {
        failures.push(
            timed(from("203.0.113.7".into(), "wrong-token-0123456789"))
                .await
                .0
                .as_u16(),
        );
    }
    let after = sample(samples).await;
    let (locked_status, _) = timed(from("203.0.113.7".into(), ADMIN_TOKEN)).await;
    // A flood of failures from 1,000 other addresses meanwhile.
    let stop = Arc::new(AtomicBool::new(false));
    let flood = {
        let (c, url, stop) = (c.clone(), url.clone(), stop.clone());
        tokio::spawn(async move {
            let mut sent = 0u32;
            while !stop.load(Ordering::Relaxed) && sent < 200_000 {
                let ip = format!("100.64.{}.{}", (sent / 250) % 4, sent % 250);
                let _ = c
                    .get(&url)
                    .bearer_auth("wrong-token-0123456789")
                    .header("x-forwarded-for", ip)
                    .send()
                    .await;
                sent += 1;
            }
            sent
        })
    };
    let during_flood = sample(samples).await;
    stop.store(true, Ordering::Relaxed);
    let flood_requests = flood.await.unwrap();
    let tracked = app.state.admin.tracked_networks();
    app.stop().await;
    let p50 = |v: &[Duration]| summary(v.to_vec())["p50_ms"].as_f64().unwrap();
    serde_json::json!({
        "route": "/admin/api/model, bearer, X-Forwarded-For trusted",
        "failures_from_203.0.113.7": failures,
        "right_token_from_203.0.113.7_after": locked_status.as_u16(),
        "right_token_from_198.51.100.2": {
            "before": summary(before.clone()),
            "after_12_failures_elsewhere": summary(after.clone()),
            "during_a_flood_of_failures": summary(during_flood.clone()),
            "p50_difference_after_ms": p50(&after) - p50(&before),
            "p50_difference_during_flood_ms": p50(&during_flood) - p50(&before),
        },
        "flood": {"requests": flood_requests, "addresses": flood_requests.min(1000), "networks_tracked_at_end": tracked},
    })
}

/// What the stall mode's participants saw.
#[derive(Default)]
struct Seen {
    pages: [Vec<Duration>; 2],
    saves: [Vec<Duration>; 2],
    failures: Vec<String>,
    journeys: usize,
}

/// One participant after another by direct link, until `stop`: a page and
/// a save per step, `think` between. `phase` 0 before the planner
/// requests, 1 while they run.
async fn journeys(
    base: String,
    think: Duration,
    stop: Arc<AtomicBool>,
    phase: Arc<std::sync::atomic::AtomicU8>,
    seen: Arc<Mutex<Seen>>,
) {
    let c = client();
    while !stop.load(Ordering::Relaxed) {
        let Ok(r) = c.get(format!("{base}/?direct=1")).send().await else {
            return;
        };
        let Some(path) = r
            .headers()
            .get("location")
            .and_then(|v| v.to_str().ok())
            .map(String::from)
        else {
            seen.lock()
                .await
                .failures
                .push(format!("entry: {}", r.status()));
            return;
        };
        for _ in 0..100 {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            let ph = phase.load(Ordering::Relaxed) as usize;
            let t = Instant::now();
            let Ok(r) = c.get(format!("{base}{path}")).send().await else {
                return;
            };
            let status = r.status();
            let html = r.text().await.unwrap_or_default();
            let elapsed = t.elapsed();
            if status != StatusCode::OK {
                seen.lock()
                    .await
                    .failures
                    .push(format!("GET {path}: {status}"));
                break;
            }
            seen.lock().await.pages[ph].push(elapsed);
            if html.contains("id=\"completion-code\"") {
                seen.lock().await.journeys += 1;
                break;
            }
            tokio::time::sleep(think).await;
            let Some(form) = page_form(&html) else {
                seen.lock()
                    .await
                    .failures
                    .push(format!("GET {path}: no form"));
                break;
            };
            let mut body = vec![("nonce", form.nonce.as_str())];
            body.extend(answer_fields(&form.action));
            let ph = phase.load(Ordering::Relaxed) as usize;
            let t = Instant::now();
            let Ok(r) = c
                .post(format!("{base}{}", form.action))
                .form(&body)
                .send()
                .await
            else {
                return;
            };
            let elapsed = t.elapsed();
            if r.status() != StatusCode::SEE_OTHER {
                let s = r.status();
                seen.lock()
                    .await
                    .failures
                    .push(format!("POST {}: {s}", form.action));
                break;
            }
            seen.lock().await.saves[ph].push(elapsed);
            tokio::time::sleep(think).await;
        }
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn spawn_server(dir: &Path, port: u16) -> Child {
    std::fs::write(
        dir.join("study.toml"),
        "[server]\narrivals_per_minute_per_address = 1000000\n\n[study]\ntarget_per_condition = 1000000\n",
    )
    .unwrap();
    Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["serve", "--every", "150", "--bind"])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--db")
        .arg(dir.join("exemplar.db"))
        // The crash test's cache of the same grid (written atomically).
        .arg("--cache-dir")
        .arg(Path::new(env!("CARGO_TARGET_TMPDIR")).join("crash-every150"))
        .arg("--config")
        .arg(dir.join("study.toml"))
        .env_remove("EXEMPLAR_CONFIG")
        .env("EXEMPLAR_ADMIN_TOKEN", ADMIN_TOKEN)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("serve.log")).unwrap())
        .spawn()
        .unwrap()
}

/// The stall scenario against the real binary; `seconds` of planner
/// requests with `load` participants.
pub async fn stall(load: usize, think: Duration, seconds: u64) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let mut server = spawn_server(dir.path(), port);
    let c = client();
    let started = Instant::now();
    loop {
        if let Ok(r) = c.get(format!("{base}/readyz")).send().await
            && r.status() == StatusCode::OK
        {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(900),
            "not ready: {}",
            std::fs::read_to_string(dir.path().join("serve.log")).unwrap_or_default()
        );
        assert!(server.try_wait().unwrap().is_none(), "serve exited");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let ready_seconds = started.elapsed().as_secs_f64();

    let stop = Arc::new(AtomicBool::new(false));
    let phase = Arc::new(std::sync::atomic::AtomicU8::new(0));
    let seen = Arc::new(Mutex::new(Seen::default()));
    let workers: Vec<_> = (0..load)
        .map(|_| {
            tokio::spawn(journeys(
                base.clone(),
                think,
                stop.clone(),
                phase.clone(),
                seen.clone(),
            ))
        })
        .collect();
    tokio::time::sleep(Duration::from_secs(5)).await;
    phase.store(1, Ordering::Relaxed);

    // The experimenter asks the planner for d = 0.001, through the API and
    // the dashboard (which also draws the plots), one after another.
    let (mut api, mut dashboard) = (Vec::new(), Vec::new());
    let mut answers = Vec::new();
    let until = Instant::now() + Duration::from_secs(seconds);
    while Instant::now() < until {
        let t = Instant::now();
        let r = c
            .get(format!("{base}/admin/api/stats?effect=0.001"))
            .bearer_auth(ADMIN_TOKEN)
            .send()
            .await
            .unwrap();
        let status = r.status();
        let v: serde_json::Value = r.json().await.unwrap_or_default();
        api.push(t.elapsed());
        if answers.is_empty() {
            answers.push(serde_json::json!({
                "status": status.as_u16(),
                "live_sample_size": v["modes"][0]["analysis"]["planner"]["sample_size"],
            }));
        }
        let (status, d) = timed(
            c.get(format!("{base}/admin?effect=0.001"))
                .bearer_auth(ADMIN_TOKEN),
        )
        .await;
        assert_eq!(status, StatusCode::OK);
        dashboard.push(d);
    }
    // SIGTERM with a planner request in flight and the participants going.
    let in_flight = {
        let c = c.clone();
        let url = format!("{base}/admin/api/stats?effect=0.001");
        tokio::spawn(async move {
            c.get(url)
                .bearer_auth(ADMIN_TOKEN)
                .send()
                .await
                .map(|r| r.status().as_u16())
        })
    };
    tokio::time::sleep(Duration::from_millis(5)).await;
    let t = Instant::now();
    let ok = Command::new("kill")
        .args(["-TERM", &server.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let exit = loop {
        if let Some(s) = server.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > Duration::from_secs(120) {
            let _ = server.kill();
            panic!("serve did not stop within 120 s of SIGTERM");
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    let sigterm_seconds = t.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    for w in workers {
        let _ = w.await;
    }
    let in_flight = in_flight.await.unwrap();
    let seen = std::mem::take(&mut *seen.lock().await);
    let [pages_before, pages_during] = seen.pages;
    let [saves_before, saves_during] = seen.saves;
    serde_json::json!({
        "server": "exemplar serve --every 150 (the real binary)",
        "ready_seconds": ready_seconds,
        "participants": load,
        "think_ms": think.as_millis() as u64,
        "planner_seconds": seconds,
        "planner_answer": answers,
        "api_stats_effect_0.001": summary(api),
        "dashboard_effect_0.001": summary(dashboard),
        "participants_before": {"page": summary(pages_before), "save": summary(saves_before)},
        "participants_during": {"page": summary(pages_during), "save": summary(saves_during)},
        "journeys_completed": seen.journeys,
        "failures_before_sigterm": seen.failures.iter().filter(|f| !f.contains("connect")).count(),
        "first_failures": seen.failures.iter().take(5).collect::<Vec<_>>(),
        "sigterm": {
            "seconds_to_exit": sigterm_seconds,
            "exit_code": exit.code(),
            "request_in_flight": in_flight.map_err(|e| e.to_string()),
        },
    })
}

/// The planner's cost per call at the study's α = 0.05 / power 0.8, from
/// the smallest fixture effect to the largest, and one refused at once.
pub fn planner(samples: usize) -> serde_json::Value {
    use exemplar::study::stats::sample_size;
    let cases: Vec<serde_json::Value> = [0.001, 0.002, 0.01, 0.1, 0.5, 1.0, 3.0]
        .iter()
        .map(|&d| {
            let mut times = Vec::with_capacity(samples);
            let mut last = None;
            for _ in 0..samples {
                let t = Instant::now();
                let r = std::hint::black_box(sample_size(std::hint::black_box(d), 0.05, 0.8));
                times.push(t.elapsed());
                last = Some(r);
            }
            let answer = match last.unwrap() {
                Ok(s) => serde_json::json!({
                    "n_exact": s.n_exact,
                    "n_per_group": s.n_per_group,
                    "achieved_power": s.achieved_power,
                }),
                Err(e) => serde_json::json!({"not_computable": e.to_string()}),
            };
            serde_json::json!({"effect_size": d, "answer": answer, "time": summary(times)})
        })
        .collect();
    serde_json::json!({"alpha": 0.05, "power": 0.8, "samples": samples, "cases": cases})
}
