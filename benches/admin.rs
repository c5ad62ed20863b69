//! Benchmark of the experimenter's side at study scale (issue 9, "Must
//! reach": with 10,000 participants × 6 answers every export in ≤ 2 s, the
//! dashboard and `/admin/api/stats` in ≤ 100 ms, while participants keep
//! being served).
//!
//! The real server starts on loopback with a fresh database; the live mode
//! is filled directly through the server's writing connection (large
//! transactions) with completed participants over the nine conditions —
//! training views, step events, six test answers consistent with the plan,
//! the control answer (about 5 % fail it), demographics, about 1 % excluded
//! by hand — and some still in progress (active or expired). Then a
//! background load of simulated participants takes the real journey over
//! HTTP (half of them arriving live from MTurk, half by direct link) while
//! one admin client, as an experimenter would, downloads every export and
//! reads the dashboard, the stats API and participant pages, each repeated.
//! Client and server share this machine's cores. Bounded in count and
//! time; prints one JSON object.
//!
//! `cargo bench --bench admin` (options: `-- --participants N --load N
//! --think-ms MS --repeats N --export-repeats N --baseline-seconds S
//! --keep-db PATH --explore`; `--load 0` measures the admin side alone;
//! `--keep-db` keeps a copy of the filled database for `EXPLAIN QUERY
//! PLAN`; `--explore` adds the valid answers' join read three ways, to
//! show the cost of handing rows from SQLite to the caller one by one).
//!
//! Two other modes (`support/limits.rs`, issue 24): `-- --lockout
//! [--samples N]` times the right admin token around others' failed
//! logins; `-- --stall [--load N --think-ms MS --planner-seconds S]` runs
//! the real binary with participants while the planner is asked for
//! d = 0.001, then times SIGTERM; `-- --planner [--samples N]` times the
//! sample-size planner alone.

#[path = "../tests/it/server/helpers.rs"]
#[allow(dead_code)]
mod helpers;

#[path = "support/latency.rs"]
mod latency;

#[path = "support/limits.rs"]
mod limits;

use latency::summary;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use exemplar::study::Condition;
use exemplar::study::journey::{
    CONTROL_CHOICES, CONTROL_CORRECT, GENDERS, Journey, Step, option_order, participant_seed,
    question_order,
};
use helpers::{ADMIN_TOKEN, TestApp, answer_fields, page_form, spawn_app_with};
use rand::seq::{IndexedRandom, SliceRandom};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reqwest::StatusCode;
use tokio::sync::Mutex;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn text_arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

fn max_ms(v: &[Duration]) -> f64 {
    v.iter().max().map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// What the fill wrote.
#[derive(Debug, Default, serde::Serialize)]
struct Filled {
    completed: usize,
    in_progress_active: usize,
    in_progress_expired: usize,
    failed_control: usize,
    excluded_by_hand: usize,
    test_answers: usize,
    training_views: usize,
    step_events: usize,
    seconds: f64,
}

const MINUTE: i64 = 60_000;

/// Milliseconds a person spends on a step of this kind.
fn step_ms(rng: &mut ChaCha8Rng, step: Step, speeder: bool) -> i64 {
    let (lo, hi) = match step {
        Step::Consent => (5_000, 40_000),
        Step::Instructions => (20_000, 120_000),
        Step::Training(_) if speeder => (800, 3_000),
        Step::Training(_) => (8_000, 45_000),
        Step::Test(_) if speeder => (1_500, 4_000),
        Step::Test(_) => (8_000, 60_000),
        Step::Control => (4_000, 20_000),
        Step::Demographics | Step::Done => (5_000, 25_000),
    };
    rng.random_range(lo..hi)
}

fn kind_of(step: Step) -> &'static str {
    match step {
        Step::Consent => "consent",
        Step::Instructions => "instructions",
        Step::Training(_) => "training",
        Step::Test(_) => "test",
        Step::Control => "control",
        Step::Demographics | Step::Done => "demographics",
    }
}

/// Fills the live mode with `completed` participants who finished and
/// `in_progress` who did not, through the server's writing connection.
async fn fill(app: &TestApp, completed: usize, in_progress: usize) -> sqlx::Result<Filled> {
    let started = Instant::now();
    let ready = app.state.ready().expect("the test server is ready");
    let plan = &ready.plan;
    let study = &app.config.study;
    let mut rng = ChaCha8Rng::seed_from_u64(20_181_215);
    let now = exemplar::store::now_ms();
    let first_arrival = now - 14 * 24 * 60 * MINUTE;
    let last_arrival = now - 120 * MINUTE;
    let total = completed + in_progress;
    // Balanced like the server's assignment: each round of nine arrivals
    // covers every condition once, in a random order.
    let mut conditions: Vec<Condition> = Vec::with_capacity(total);
    while conditions.len() < total {
        let mut round = study.active_conditions.clone();
        round.shuffle(&mut rng);
        conditions.extend(round);
    }
    conditions.truncate(total);
    let mut out = Filled::default();
    let mut tx = app.state.writer.begin().await?;
    for (i, &condition) in conditions.iter().enumerate() {
        if i > 0 && i % 1000 == 0 {
            tx.commit().await?;
            tx = app.state.writer.begin().await?;
        }
        let done = i < completed;
        let training = plan.training_of(condition);
        let journey = Journey {
            training: training.len(),
            questions: plan.questions.len(),
        };
        let seed = participant_seed(study.seed, i as u64);
        let order = question_order(seed, plan.questions.len());
        // Where they are: completed ones are past the end; the others
        // somewhere between the instructions and the demographics.
        let (created, reached) = if done {
            let span = (last_arrival - first_arrival) as f64;
            let created = first_arrival + (span * i as f64 / completed.max(1) as f64) as i64;
            (created, journey.done_number())
        } else {
            let created = now - rng.random_range(2 * MINUTE..180 * MINUTE);
            (created, rng.random_range(1..journey.done_number()))
        };
        let speeder = rng.random_bool(0.03);
        let fails_control = rng.random_bool(0.05);
        // How well this participant understood the robot: conditions
        // differ a little, people more.
        let p_correct = 0.35
            + 0.05
                * (Condition::ALL
                    .iter()
                    .position(|&c| c == condition)
                    .unwrap_or(0)
                    % 4) as f64
            + rng.random_range(-0.1..0.2);
        let mturk = rng.random_bool(0.8);
        let (platform, worker) = if mturk {
            ("mturk", format!("A{:013}", 3_000_000 + i))
        } else {
            (
                "prolific",
                format!("{:024x}", 0x5f00_0000_0000_u64 + i as u64),
            )
        };
        let token = blake3::hash(format!("bench token {i}").as_bytes()).to_hex()[..32].to_string();
        let code =
            blake3::hash(format!("bench code {i}").as_bytes()).to_hex()[..10].to_ascii_uppercase();

        // Walk the steps, writing what each leaves behind.
        let mut t = created;
        let mut events: Vec<(u32, &str, i64, Option<i64>)> = Vec::new();
        let mut training_rows = Vec::new();
        let mut answers = Vec::new();
        let mut control: Option<(&str, bool, i64)> = None;
        let mut demographics: Option<(i64, &str, i64)> = None;
        for number in 0..=reached.min(journey.done_number() - 1) {
            let step = journey.step(number);
            let shown = t + rng.random_range(150..900);
            if number == reached {
                // Shown, not answered yet.
                events.push((number, kind_of(step), shown, None));
                t = shown;
                break;
            }
            let answered = shown + step_ms(&mut rng, step, speeder);
            events.push((number, kind_of(step), shown, Some(answered)));
            match step {
                Step::Training(k) => {
                    let replays = if rng.random_bool(0.1) {
                        0
                    } else {
                        [0, 0, 1, 1, 1, 2, 3][rng.random_range(0..7)]
                    };
                    training_rows.push((k, training[k], shown, answered, replays));
                }
                Step::Test(k) => {
                    let q = order[k];
                    let question = &plan.questions[q];
                    let shown_options = option_order(seed, q).map(|c| question.options[c]);
                    let right = question.options[question.correct];
                    let right_position = shown_options.iter().position(|&h| h == right).unwrap();
                    let choice = if rng.random_bool(p_correct.clamp(0.05, 0.95)) {
                        right_position
                    } else {
                        *[0, 1, 2, 3]
                            .into_iter()
                            .filter(|&p| p != right_position)
                            .collect::<Vec<_>>()
                            .choose(&mut rng)
                            .unwrap()
                    };
                    let chosen = shown_options[choice];
                    let confidence = [1, 2, 3, 3, 4, 4, 4, 5, 5][rng.random_range(0..9)];
                    answers.push((
                        k,
                        q,
                        question.environment_id,
                        serde_json::to_string(&shown_options).unwrap(),
                        choice,
                        chosen,
                        chosen == right,
                        confidence,
                        shown,
                        answered,
                    ));
                }
                Step::Control => {
                    let choice = if fails_control {
                        CONTROL_CHOICES
                            .iter()
                            .map(|(k, _)| *k)
                            .filter(|k| *k != CONTROL_CORRECT)
                            .collect::<Vec<_>>()
                            .choose(&mut rng)
                            .copied()
                            .unwrap()
                    } else {
                        CONTROL_CORRECT
                    };
                    control = Some((choice, choice == CONTROL_CORRECT, answered));
                }
                Step::Demographics => {
                    let gender = [0, 0, 1, 1, 1, 2, 3][rng.random_range(0..7)];
                    demographics = Some((rng.random_range(18..71), GENDERS[gender].0, answered));
                }
                _ => {}
            }
            t = answered;
        }
        let last_active = if done {
            t
        } else {
            // The last answer (the shown time of the current step is not
            // activity); never in the future.
            events
                .iter()
                .filter_map(|e| e.3)
                .max()
                .unwrap_or(created)
                .min(now - 1_000)
        };
        let id = sqlx::query(
            "INSERT INTO participants (study_id, token, platform, mode, worker_hash,
                 assignment_id, hit_id, turk_submit_to, prolific_study_id, prolific_session_id,
                 condition, seed, question_order, status, step, control_passed, completion_code,
                 created_at, last_active_at, completed_at, plan_id)
             VALUES (?, ?, ?, 'live', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&study.id)
        .bind(&token)
        .bind(platform)
        .bind(app.state.keys.worker_hash(platform, &worker))
        .bind(mturk.then(|| format!("3BENCH{i:014}")))
        .bind(mturk.then_some("3BENCHHIT0000000000000"))
        .bind(mturk.then_some("https://www.mturk.com"))
        .bind((!mturk).then_some("64f0bench00000000000000"))
        .bind((!mturk).then(|| format!("{:024x}", 0xbe00_0000_0000_u64 + i as u64)))
        .bind(condition)
        .bind(seed as i64)
        .bind(serde_json::to_string(&order).unwrap())
        .bind(if done { "completed" } else { "in_progress" })
        .bind(reached)
        .bind(control.map(|c| c.1))
        .bind(code)
        .bind(created)
        .bind(last_active)
        .bind(done.then_some(t))
        .bind(ready.plan_id)
        .execute(&mut *tx)
        .await?
        .last_insert_rowid();
        for (step, kind, shown, answered) in &events {
            sqlx::query(
                "INSERT INTO step_events (participant_id, step, kind, shown_at, answered_at)
                 VALUES (?, ?, ?, ?, ?)",
            )
            .bind(id)
            .bind(*step)
            .bind(*kind)
            .bind(*shown)
            .bind(*answered)
            .execute(&mut *tx)
            .await?;
        }
        for (k, env, shown, finished, replays) in &training_rows {
            sqlx::query(
                "INSERT INTO training_views (participant_id, position, environment_id, shown_at,
                     finished_at, replays) VALUES (?, ?, ?, ?, ?, ?)",
            )
            .bind(id)
            .bind(*k as i64)
            .bind(env.as_i64())
            .bind(*shown)
            .bind(*finished)
            .bind(*replays)
            .execute(&mut *tx)
            .await?;
        }
        for (k, q, env, options, choice, chosen, correct, confidence, shown, answered) in &answers {
            sqlx::query(
                "INSERT INTO test_answers (participant_id, position, question_index,
                     environment_id, option_order, choice_position, chosen_hypothesis, correct,
                     confidence, shown_at, answered_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(id)
            .bind(*k as i64)
            .bind(*q as i64)
            .bind(env.as_i64())
            .bind(options)
            .bind(*choice as i64)
            .bind(chosen.as_i64())
            .bind(*correct)
            .bind(*confidence)
            .bind(*shown)
            .bind(*answered)
            .execute(&mut *tx)
            .await?;
        }
        if let Some((choice, passed, at)) = control {
            sqlx::query(
                "INSERT INTO control_answers (participant_id, choice, passed, answered_at)
                 VALUES (?, ?, ?, ?)",
            )
            .bind(id)
            .bind(choice)
            .bind(passed)
            .bind(at)
            .execute(&mut *tx)
            .await?;
            out.failed_control += usize::from(!passed);
        }
        if let Some((age, gender, at)) = demographics {
            sqlx::query(
                "INSERT INTO demographics (participant_id, age, gender, answered_at)
                 VALUES (?, ?, ?, ?)",
            )
            .bind(id)
            .bind(age)
            .bind(gender)
            .bind(at)
            .execute(&mut *tx)
            .await?;
        }
        // The experimenter excludes the odd speeder by hand.
        if done && speeder && rng.random_bool(0.3) {
            sqlx::query(
                "INSERT INTO exclusions (participant_id, reason, excluded_at) VALUES (?, ?, ?)",
            )
            .bind(id)
            .bind("clicked through the training examples in about a second each")
            .bind(t + 3 * 60 * MINUTE)
            .execute(&mut *tx)
            .await?;
            out.excluded_by_hand += 1;
        }
        if done {
            out.completed += 1;
        } else if last_active >= now - study.in_progress_cutoff_minutes as i64 * MINUTE {
            out.in_progress_active += 1;
        } else {
            out.in_progress_expired += 1;
        }
        out.test_answers += answers.len();
        out.training_views += training_rows.len();
        out.step_events += events.len();
    }
    tx.commit().await?;
    out.seconds = started.elapsed().as_secs_f64();
    Ok(out)
}

/// Latencies of the simulated participants, by phase (0: before the admin
/// load, 1: during it).
#[derive(Default)]
struct Served {
    pages: [Vec<Duration>; 2],
    saves: [Vec<Duration>; 2],
    failures: Vec<String>,
}

/// One simulated participant after another, until `stop`: the whole
/// journey, a page and a save per step, a person's pause between.
async fn participant_worker(
    app: Arc<TestApp>,
    worker: usize,
    think_ms: u64,
    stop: Arc<AtomicBool>,
    phase: Arc<AtomicU8>,
    served: Arc<Mutex<Served>>,
    journeys: Arc<AtomicUsize>,
) {
    let think = move || Duration::from_millis(rand::rng().random_range(0..=2 * think_ms));
    let mut k = 0;
    while !stop.load(Ordering::Relaxed) {
        k += 1;
        let ph = phase.load(Ordering::Relaxed) as usize;
        let t = Instant::now();
        // Half arrive live from MTurk (counted with the filled data, and
        // assigned against it), half by direct link (debug).
        let path = if worker.is_multiple_of(2) {
            app.enter_mturk(
                &format!("LOADW{worker}X{k}"),
                &format!("LA{worker}X{k}"),
                false,
            )
            .await
        } else {
            app.enter_direct().await
        };
        served.lock().await.saves[ph].push(t.elapsed());
        for _ in 0..100 {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            let ph = phase.load(Ordering::Relaxed) as usize;
            let t = Instant::now();
            let r = app.get(&path).await;
            let status = r.status();
            let html = r.text().await.unwrap_or_default();
            let elapsed = t.elapsed();
            if status != StatusCode::OK {
                served
                    .lock()
                    .await
                    .failures
                    .push(format!("GET {path}: {status}"));
                break;
            }
            served.lock().await.pages[ph].push(elapsed);
            if html.contains("id=\"completion-code\"") {
                journeys.fetch_add(1, Ordering::Relaxed);
                break;
            }
            tokio::time::sleep(think()).await;
            let Some(form) = page_form(&html) else {
                served
                    .lock()
                    .await
                    .failures
                    .push(format!("GET {path}: no form"));
                break;
            };
            let mut body = vec![("nonce", form.nonce.as_str())];
            body.extend(answer_fields(&form.action));
            let ph = phase.load(Ordering::Relaxed) as usize;
            let t = Instant::now();
            let r = app.post(&form.action, &body).await;
            let elapsed = t.elapsed();
            if r.status() != StatusCode::SEE_OTHER {
                served
                    .lock()
                    .await
                    .failures
                    .push(format!("POST {}: {}", form.action, r.status()));
                break;
            }
            served.lock().await.saves[ph].push(elapsed);
            tokio::time::sleep(think()).await;
        }
    }
}

/// One timed admin download: until the headers, the first body byte and
/// the last one.
struct Download {
    headers: Duration,
    first_byte: Duration,
    total: Duration,
    bytes: usize,
    lines: usize,
}

async fn admin_download(app: &TestApp, path: &str) -> Download {
    let t = Instant::now();
    let mut r = app
        .client
        .get(app.url(path))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap();
    let headers = t.elapsed();
    assert_eq!(r.status(), StatusCode::OK, "{path}");
    let mut first_byte = None;
    let (mut bytes, mut lines) = (0, 0);
    while let Some(chunk) = r.chunk().await.unwrap() {
        first_byte.get_or_insert_with(|| t.elapsed());
        bytes += chunk.len();
        lines += chunk.iter().filter(|&&b| b == b'\n').count();
    }
    let total = t.elapsed();
    Download {
        headers,
        first_byte: first_byte.unwrap_or(total),
        total,
        bytes,
        lines,
    }
}

/// Repeats a download; the first (cold) one is reported apart.
/// Waits (at most 5 minutes) until the live fit and the recovery are in
/// the fit cache, so that the dashboard is timed with its fit panel and
/// both plots; says how long that took and whether the fit was of the data
/// as it then was (participants keep arriving under load).
async fn fit_panel_drawn(app: &TestApp) -> serde_json::Value {
    let t = Instant::now();
    let _ = admin_download(app, "/admin").await;
    loop {
        let v = app.admin_json("/admin/api/fit?mode=live").await;
        let drawn = !v["fit"].is_null() && !v["recovery"].is_null();
        if drawn || t.elapsed() > Duration::from_secs(300) {
            return serde_json::json!({
                "drawn": drawn,
                "current": v["current"],
                "waited_seconds": t.elapsed().as_secs_f64(),
                "participants_fitted": v["fit"]["participants"],
                "recovery_per_condition": v["recovery"]["settings"]["participants_per_condition"],
            });
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

async fn measure(app: &TestApp, path: &str, repeats: usize, target_ms: f64) -> serde_json::Value {
    let cold = admin_download(app, path).await;
    let (mut headers, mut first, mut total) = (Vec::new(), Vec::new(), Vec::new());
    let (mut bytes, mut lines) = (0, 0);
    for _ in 0..repeats {
        let d = admin_download(app, path).await;
        headers.push(d.headers);
        first.push(d.first_byte);
        total.push(d.total);
        (bytes, lines) = (d.bytes, d.lines);
    }
    serde_json::json!({
        "path": path,
        "target_ms": target_ms,
        "met": max_ms(&total) <= target_ms && cold.total.as_secs_f64() * 1e3 <= target_ms,
        "cold_ms": cold.total.as_secs_f64() * 1e3,
        "full": summary(total),
        "first_byte": summary(first),
        "headers": summary(headers),
        "bytes": bytes,
        "lines": lines,
    })
}

/// The store's queries behind the dashboard and the stats, called
/// directly (no HTTP), to tell the database's share of a page's time.
async fn time_store_queries(
    app: &TestApp,
    repeats: usize,
    participants: usize,
) -> serde_json::Value {
    use exemplar::store;
    use exemplar::study::Mode;
    let pool = &app.state.pool;
    let study = &app.config.study.id;
    let cutoff = store::now_ms() - 30 * MINUTE;
    let mut out = serde_json::Map::new();
    macro_rules! time {
        ($name:expr, $call:expr) => {{
            let mut v = Vec::with_capacity(repeats);
            for _ in 0..repeats {
                let t = Instant::now();
                let _ = $call.await.unwrap();
                v.push(t.elapsed());
            }
            out.insert($name.to_string(), summary(v));
        }};
    }
    time!(
        "dashboard_counts",
        store::dashboard_counts(pool, study, cutoff)
    );
    time!(
        "valid_answers_live",
        store::valid_answers(pool, study, Mode::Live)
    );
    let mut conn = pool.acquire().await.unwrap();
    time!("plan_snapshots", store::plan_snapshots(&mut conn));
    drop(conn);
    time!(
        "arrival_times_live",
        store::arrival_times(pool, study, Mode::Live)
    );
    let filter = store::ParticipantFilter {
        mode: Some(Mode::Live),
        cutoff_ms: cutoff,
        ..Default::default()
    };
    time!(
        "participant_page_1",
        store::participant_page(pool, study, &filter, 0, 50)
    );
    let id = (participants / 2).max(1) as i64;
    time!("participant_row", store::participant_row(pool, study, id));
    time!(
        "response_rows_one_participant",
        store::response_rows(pool, study, store::RowsOf::Participant(id))
    );
    time!(
        "training_rows_one_participant",
        store::training_rows(pool, study, store::RowsOf::Participant(id))
    );
    if std::env::args().any(|a| a == "--explore") {
        let plain = "SELECT a.participant_id, p.condition, p.plan_id, a.question_index, a.correct,
                a.confidence
         FROM test_answers a JOIN participants p ON p.id = a.participant_id
         WHERE p.study_id = ? AND p.mode = 'live' AND p.status = 'completed'
           AND p.control_passed = 1
           AND p.id NOT IN (SELECT participant_id FROM exclusions)
         ORDER BY p.id, a.position";
        time!(
            "x_plain",
            sqlx::query_as::<_, (i64, String, Option<i64>, i64, bool, i64)>(plain)
                .bind(study)
                .fetch_all(pool)
        );
        let ints = "SELECT p.id, p.condition, p.plan_id, COUNT(*),
                SUM((a.question_index * 16 + a.correct * 8 + a.confidence) << (8 * a.position))
         FROM participants p JOIN test_answers a ON a.participant_id = p.id
         WHERE p.study_id = ? AND p.mode = 'live' AND p.status = 'completed'
           AND p.control_passed = 1
           AND p.id NOT IN (SELECT participant_id FROM exclusions)
         GROUP BY p.id ORDER BY p.id";
        time!(
            "x_ints",
            sqlx::query_as::<_, (i64, String, Option<i64>, i64, i64)>(ints)
                .bind(study)
                .fetch_all(pool)
        );
        let count = "SELECT COUNT(*), SUM(a.confidence)
         FROM test_answers a JOIN participants p ON p.id = a.participant_id
         WHERE p.study_id = ? AND p.mode = 'live' AND p.status = 'completed'
           AND p.control_passed = 1
           AND p.id NOT IN (SELECT participant_id FROM exclusions)";
        time!(
            "x_sql_only",
            sqlx::query_as::<_, (i64, i64)>(count)
                .bind(study)
                .fetch_all(pool)
        );
    }
    serde_json::Value::Object(out)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--planner") {
        let report = limits::planner(arg("--samples", 200));
        println!("{}", serde_json::to_string_pretty(&report).unwrap());
        return;
    }
    if args.iter().any(|a| a == "--lockout" || a == "--stall") {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .unwrap();
        let report = if args.iter().any(|a| a == "--lockout") {
            runtime.block_on(limits::lockout(arg("--samples", 300)))
        } else {
            runtime.block_on(limits::stall(
                arg("--load", 20),
                Duration::from_millis(arg("--think-ms", 250) as u64),
                arg("--planner-seconds", 20) as u64,
            ))
        };
        println!("{}", serde_json::to_string_pretty(&report).unwrap());
        return;
    }
    let participants = arg("--participants", 10_000);
    let in_progress = arg("--in-progress", participants / 20);
    let load = arg("--load", 20);
    let think_ms = arg("--think-ms", 250) as u64;
    let repeats = arg("--repeats", 30);
    let export_repeats = arg("--export-repeats", 5);
    let baseline_seconds = arg("--baseline-seconds", 5) as u64;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let report = runtime.block_on(async move {
        let load_before = load_average();
        // A study of this size wants more than the default 30 per
        // condition: live arrivals must still be admitted.
        let app = Arc::new(
            spawn_app_with(|c| c.study.target_per_condition = 1_000_000, true).await,
        );
        let filled = fill(&app, participants, in_progress).await.unwrap();
        let db_bytes = std::fs::metadata(&app.config.db).map_or(0, |m| m.len());
        // A copy of the filled database, to study its query plans offline.
        if let Some(copy) = text_arg("--keep-db") {
            let _ = std::fs::remove_file(&copy);
            sqlx::query("VACUUM INTO ?")
                .bind(&copy)
                .execute(&app.state.writer)
                .await
                .unwrap();
            eprintln!("the filled database is copied to {copy}");
        }
        eprintln!("filled: {filled:?}");

        // The participants keep coming.
        let stop = Arc::new(AtomicBool::new(false));
        let phase = Arc::new(AtomicU8::new(0));
        let served = Arc::new(Mutex::new(Served::default()));
        let journeys = Arc::new(AtomicUsize::new(0));
        let workers: Vec<_> = (0..load)
            .map(|w| {
                tokio::spawn(participant_worker(
                    app.clone(),
                    w,
                    think_ms,
                    stop.clone(),
                    phase.clone(),
                    served.clone(),
                    journeys.clone(),
                ))
            })
            .collect();
        tokio::time::sleep(Duration::from_secs(if load > 0 { baseline_seconds } else { 0 }))
            .await;
        phase.store(1, Ordering::Relaxed);
        let journeys_before_admin = journeys.load(Ordering::Relaxed);

        // The experimenter.
        let admin_started = Instant::now();
        let admin = tokio::time::timeout(Duration::from_secs(900), async {
            let mut exports = serde_json::Map::new();
            for file in [
                "participants.csv",
                "responses.csv",
                "training.csv",
                "codebook.csv",
                "study.json",
                "bundle.zip",
            ] {
                let path = format!("/admin/export/{file}");
                exports.insert(
                    file.into(),
                    measure(&app, &path, export_repeats, 2000.0).await,
                );
                eprintln!("{file}: {}", exports[file]["full"]);
            }
            // The dashboard with its fit panel as an experimenter sees it
            // after a while: the fit and the plan's recovery computed in
            // the background (the first view starts the recovery).
            let fit_panel = fit_panel_drawn(&app).await;
            eprintln!("fit panel: {fit_panel}");
            let dashboard = measure(&app, "/admin", repeats, 100.0).await;
            eprintln!("dashboard: {}", dashboard["full"]);
            let filtered = measure(
                &app,
                "/admin?mode=live&condition=det-euclid&status=valid&page=5",
                repeats,
                100.0,
            )
            .await;
            let stats = measure(&app, "/admin/api/stats", repeats, 100.0).await;
            eprintln!("stats: {}", stats["full"]);
            // Participant pages: a spread of the filled ids.
            let mut pages = Vec::new();
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            let cold = admin_download(&app, "/admin/participants/1").await.total;
            for _ in 0..repeats {
                let id = rng.random_range(1..=participants.max(1));
                pages.push(
                    admin_download(&app, &format!("/admin/participants/{id}"))
                        .await
                        .total,
                );
            }
            let queries = time_store_queries(&app, repeats, participants).await;
            serde_json::json!({
                "store_queries": queries,
                "exports": exports,
                "fit_panel_before_dashboard": fit_panel,
                "dashboard": dashboard,
                "dashboard_filtered": filtered,
                "api_stats": stats,
                "participant_page": {
                    "path": "/admin/participants/{id} (random filled ids)",
                    "cold_ms": cold.as_secs_f64() * 1e3,
                    "full": summary(pages),
                },
            })
        })
        .await
        .expect("the admin measurements end within 15 minutes");
        let admin_seconds = admin_started.elapsed().as_secs_f64();
        let load_during = load_average();
        stop.store(true, Ordering::Relaxed);
        let mut crashed = 0;
        for w in workers {
            crashed += usize::from(w.await.is_err());
        }
        let served = std::mem::take(&mut *served.lock().await);
        let counts = app.counts().await;
        let [pages_before, pages_during] = served.pages;
        let [saves_before, saves_during] = served.saves;
        let report = serde_json::json!({
            "parameters": {
                "participants_completed": participants,
                "participants_in_progress": in_progress,
                "admin_repeats": repeats,
                "export_repeats": export_repeats,
                "background_participants": load,
                "background_think_ms_mean": think_ms,
                "baseline_seconds": baseline_seconds,
                "domain": "reduced test domain (tests/it/server/helpers.rs), StudyPlan::for_tests",
            },
            "machine": {
                "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
                "loadavg_before": load_before,
                "loadavg_during_admin": load_during,
                "note": "client, background participants and server share the machine's cores, with whatever else runs on it (see loadavg)",
            },
            "filled": filled,
            "database_bytes_after_fill": db_bytes,
            "table_counts_at_end": counts,
            "admin": admin,
            "admin_seconds": admin_seconds,
            "background": {
                "journeys_completed_before_admin": journeys_before_admin,
                "journeys_completed_total": journeys.load(Ordering::Relaxed),
                "failures": served.failures.len(),
                "workers_crashed": crashed,
                "first_failures": served.failures.iter().take(5).collect::<Vec<_>>(),
                "before_admin": { "page": summary(pages_before), "save": summary(saves_before) },
                "during_admin": { "page": summary(pages_during), "save": summary(saves_during) },
            },
        });
        Arc::try_unwrap(app).ok().expect("every worker is done").stop().await;
        report
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
