//! Bounded load test of the study server on loopback: 200 simulated
//! participants take the whole journey at once (every answer checked as
//! stored, per-condition balance), then a fixed number of training-page
//! views and of answer saves measure throughput. Client and server share
//! this machine's cores. Prints one JSON object.
//!
//! `cargo bench --bench load` (options: `-- --participants N --requests N
//! --concurrency N --think-ms MS`; `--think-ms 0` is the no-pause stress
//! case, where all 200 participants have a request in flight at once).

#[path = "../tests/server/helpers.rs"]
#[allow(dead_code)]
mod helpers;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use helpers::{TestApp, answer_fields, page_form, spawn_app};
use tokio::sync::Mutex;

#[derive(Default)]
struct Latencies {
    pages: Vec<Duration>,
    saves: Vec<Duration>,
}

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i].as_secs_f64() * 1e3
}

fn summary(mut v: Vec<Duration>) -> serde_json::Value {
    v.sort();
    serde_json::json!({
        "count": v.len(),
        "p50_ms": percentile(&v, 0.50),
        "p99_ms": percentile(&v, 0.99),
        "max_ms": percentile(&v, 1.0),
    })
}

/// One participant's whole journey, timing every page and every save; a
/// person reads each page for a while (uniform in 0..2×`think_ms`).
async fn journey(app: &TestApp, i: usize, lat: &Mutex<Latencies>, think_ms: u64) -> String {
    use rand::Rng;
    let think = || Duration::from_millis(rand::rng().random_range(0..=2 * think_ms));
    tokio::time::sleep(think()).await;
    let t = Instant::now();
    let path = app
        .enter_mturk(&format!("LOAD{i}"), &format!("LA{i}"), false)
        .await;
    lat.lock().await.saves.push(t.elapsed());
    for _ in 0..100 {
        let t = Instant::now();
        let html = app.page(&path).await;
        lat.lock().await.pages.push(t.elapsed());
        if html.contains("id=\"completion-code\"") {
            return path;
        }
        tokio::time::sleep(think()).await;
        let form = page_form(&html).expect("a form");
        let mut body = vec![("nonce", form.nonce.as_str())];
        body.extend(answer_fields(&form.action));
        let t = Instant::now();
        let r = app.post(&form.action, &body).await;
        lat.lock().await.saves.push(t.elapsed());
        assert_eq!(r.status(), reqwest::StatusCode::SEE_OTHER);
    }
    panic!("journey did not end");
}

fn main() {
    let participants = arg("--participants", 200);
    let requests = arg("--requests", 5000);
    let concurrency = arg("--concurrency", 32);
    let think_ms = arg("--think-ms", 300) as u64;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let report = runtime.block_on(async move {
        let app = Arc::new(spawn_app().await);
        let lat = Arc::new(Mutex::new(Latencies::default()));

        // 1. The whole journey, all participants at once.
        let t = Instant::now();
        let tasks: Vec<_> = (0..participants)
            .map(|i| {
                let (app, lat) = (app.clone(), lat.clone());
                tokio::spawn(async move { journey(&app, i, &lat, think_ms).await })
            })
            .collect();
        let mut paths = Vec::new();
        for task in tasks {
            paths.push(task.await.unwrap());
        }
        let journey_seconds = t.elapsed().as_secs_f64();
        let counts = app.counts().await;
        let mut completed = 0;
        for p in &paths {
            let p = app.participant(p).await;
            completed += usize::from(p.status == exemplar::study::Status::Completed);
        }
        let per_condition: BTreeMap<exemplar::study::Condition, i64> =
            exemplar::store::condition_counts(
                &app.state.pool,
                &app.config.study.id,
                exemplar::study::Mode::Live,
            )
            .await
            .unwrap()
            .into_iter()
            .collect();
        let spread =
            per_condition.values().max().unwrap_or(&0) - per_condition.values().min().unwrap_or(&0);
        let Latencies { pages, saves } = std::mem::take(&mut *lat.lock().await);

        // 2. Training-page views: a fixed number, `concurrency` at a time.
        let viewer = app.enter_direct().await;
        for _ in 0..2 {
            let html = app.page(&viewer).await;
            let f = page_form(&html).unwrap();
            let mut body = vec![("nonce", f.nonce.as_str())];
            body.extend(answer_fields(&f.action));
            app.post(&f.action, &body).await;
        }
        assert!(app.page(&viewer).await.contains("Example 1"));
        let page_lat = Arc::new(Mutex::new(Vec::with_capacity(requests)));
        let t = Instant::now();
        let per_worker = requests / concurrency;
        let tasks: Vec<_> = (0..concurrency)
            .map(|_| {
                let (app, viewer, page_lat) = (app.clone(), viewer.clone(), page_lat.clone());
                tokio::spawn(async move {
                    for _ in 0..per_worker {
                        let t = Instant::now();
                        let r = app.get(&viewer).await;
                        assert_eq!(r.status(), reqwest::StatusCode::OK);
                        r.bytes().await.unwrap();
                        page_lat.lock().await.push(t.elapsed());
                    }
                })
            })
            .collect();
        for task in tasks {
            task.await.unwrap();
        }
        let page_seconds = t.elapsed().as_secs_f64();
        let page_lat = std::mem::take(&mut *page_lat.lock().await);

        // 3. Answer saves: `requests / 4` participants each consent once.
        let savers = requests / 4;
        let mut forms = Vec::with_capacity(savers);
        for _ in 0..savers {
            let p = app.enter_direct().await;
            let f = page_form(&app.page(&p).await).unwrap();
            forms.push(f);
        }
        let forms = Arc::new(Mutex::new(forms));
        let save_lat = Arc::new(Mutex::new(Vec::with_capacity(savers)));
        let t = Instant::now();
        let tasks: Vec<_> = (0..concurrency)
            .map(|_| {
                let (app, forms, save_lat) = (app.clone(), forms.clone(), save_lat.clone());
                tokio::spawn(async move {
                    loop {
                        let Some(f) = forms.lock().await.pop() else {
                            break;
                        };
                        let t = Instant::now();
                        let r = app
                            .post(&f.action, &[("nonce", &f.nonce), ("agree", "yes")])
                            .await;
                        assert_eq!(r.status(), reqwest::StatusCode::SEE_OTHER);
                        save_lat.lock().await.push(t.elapsed());
                    }
                })
            })
            .collect();
        for task in tasks {
            task.await.unwrap();
        }
        let save_seconds = t.elapsed().as_secs_f64();
        let save_lat = std::mem::take(&mut *save_lat.lock().await);
        let saved = app.counts().await;

        serde_json::json!({
            "machine_cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
            "journey": {
                "participants": participants,
                "think_ms_mean": think_ms,
                "completed": completed,
                "seconds": journey_seconds,
                "test_answers_stored": counts.test_answers,
                "test_answers_expected": 6 * participants,
                "demographics_stored": counts.demographics,
                "per_condition": per_condition,
                "per_condition_spread": spread,
                "page": summary(pages),
                "answer_save": summary(saves),
            },
            "training_page": {
                "requests": page_lat.len(),
                "concurrency": concurrency,
                "requests_per_second": page_lat.len() as f64 / page_seconds,
                "latency": summary(page_lat),
            },
            "answer_save": {
                "requests": save_lat.len(),
                "concurrency": concurrency,
                "requests_per_second": save_lat.len() as f64 / save_seconds,
                "latency": summary(save_lat),
                "step_events_after": saved.step_events,
            },
        })
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
