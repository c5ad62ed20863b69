//! The database refusing writes while the server runs (a full disk, a
//! read-only file, a lock held elsewhere), and what start-up refuses (a
//! changed or unusable worker-id key, an unwritable cache): every request
//! gets an answer, nothing stored is lost, and the server recovers by
//! itself (issue 27).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use exemplar::store;
use exemplar::web::{Application, Preparation};
use reqwest::StatusCode;
use sqlx::{ConnectOptions as _, Connection as _, Executor as _};

use crate::helpers::{
    ADMIN_TOKEN, TestApp, page_form, spawn_app, spawn_app_preparing, spawn_app_with,
};

/// Polls `/readyz` until it answers `want`; how long that took.
async fn readyz_turns(app: &TestApp, want: StatusCode, bound: Duration) -> Duration {
    let start = Instant::now();
    loop {
        let r = app.get("/readyz").await;
        if r.status() == want {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < bound,
            "/readyz still {} after {bound:?}: {}",
            r.status(),
            r.text().await.unwrap()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn readyz_json(app: &TestApp) -> (StatusCode, serde_json::Value) {
    let r = app.get("/readyz").await;
    (r.status(), r.json().await.unwrap())
}

/// The answer rows of one participant: (step, training views, test answers).
async fn rows_of(app: &TestApp, id: i64) -> (i64, i64, i64) {
    sqlx::query_as(
        "SELECT (SELECT step FROM participants WHERE id = ?1),
                (SELECT COUNT(*) FROM training_views WHERE participant_id = ?1),
                (SELECT COUNT(*) FROM test_answers WHERE participant_id = ?1)",
    )
    .bind(id)
    .fetch_one(&app.state.pool)
    .await
    .unwrap()
}

#[tokio::test]
async fn a_full_database_answers_503_keeps_every_answer_and_resumes_by_itself() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    for _ in 0..3 {
        app.answer_current_step(&path).await.unwrap();
    }
    let p = app.participant(&path).await;
    let before = rows_of(&app, p.id).await;

    // As full as it is now: a write that needs another page fails.
    app.state
        .writes
        .injected_faults()
        .set_max_page_count(Some(1));
    let mut statuses: BTreeMap<u16, usize> = BTreeMap::new();
    let mut refusal = None;
    for _ in 0..500 {
        let r = app.get("/?direct=1").await;
        *statuses.entry(r.status().as_u16()).or_default() += 1;
        if r.status() == StatusCode::SERVICE_UNAVAILABLE {
            refusal = Some(r);
            break;
        }
    }
    let r = refusal.unwrap_or_else(|| panic!("no arrival met the full database: {statuses:?}"));
    assert!(
        statuses.keys().all(|s| *s == 303 || *s == 503),
        "{statuses:?}"
    );
    assert_eq!(r.headers()["retry-after"], "10");
    let html = r.text().await.unwrap();
    assert!(html.contains("Your answers so far are kept"), "{html}");
    assert!(html.contains("go back and send it again"), "{html}");

    let (status, v) = readyz_json(&app).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(v["ready"], false);
    assert_eq!(v["fault"], "disk_full");
    let reason = v["reason"].as_str().unwrap();
    assert!(
        reason.contains("the disk holding the database is full"),
        "{reason}"
    );

    // The experimenter sees it, with the time it began.
    let dashboard = app.admin_get("/admin").await.text().await.unwrap();
    assert!(dashboard.contains("id=\"storage-fault\""), "no banner");
    assert!(dashboard.contains("the disk holding the database is full"));
    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
    assert_eq!(stats["storage_fault"]["fault"], "disk_full");
    assert_eq!(stats["storage_fault"]["since"], v["since"]);

    // While it lasts the probe keeps failing: still 503 a second later.
    tokio::time::sleep(Duration::from_millis(1200)).await;
    assert_eq!(readyz_json(&app).await.0, StatusCode::SERVICE_UNAVAILABLE);
    // The participant's answers are as they were.
    assert_eq!(rows_of(&app, p.id).await, before);

    // Space returns: ready again without a restart, and they finish.
    app.state.writes.injected_faults().set_max_page_count(None);
    readyz_turns(&app, StatusCode::OK, Duration::from_secs(30)).await;
    let done = app.complete_journey(&path).await;
    assert!(done.contains("id=\"completion-code\""));
    assert_eq!(app.get("/?direct=1").await.status(), StatusCode::SEE_OTHER);
    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
    assert!(
        stats["storage_fault"].is_null(),
        "{}",
        stats["storage_fault"]
    );
    app.stop().await;
}

#[tokio::test]
async fn a_database_made_read_only_while_serving_refuses_with_503_and_a_resubmit_is_stored_once() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    app.answer_current_step(&path).await.unwrap();
    let html = app.page(&path).await;
    let form = page_form(&html).unwrap();
    assert!(form.action.ends_with("/instructions"), "{}", form.action);
    let before = app.counts().await;

    app.state.writes.injected_faults().set_read_only(true);
    let r = app.post(&form.action, &[("nonce", &form.nonce)]).await;
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert!(r.headers().contains_key("retry-after"));
    assert_eq!(app.counts().await, before, "nothing stored");
    let (status, v) = readyz_json(&app).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(v["fault"], "read_only");
    // A page already shown needs no write: it is still served.
    assert!(app.page(&path).await.contains(&form.nonce));
    // The admin side: JSON naming the fault.
    let r = app
        .client
        .post(app.url("/admin/pause"))
        .bearer_auth(ADMIN_TOKEN)
        .header("accept", "application/json")
        .form(&[("reason", "trying")])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    let body: serde_json::Value = r.json().await.unwrap();
    assert_eq!(body["fault"], "read_only", "{body}");
    assert!(
        body["error"]
            .as_str()
            .unwrap()
            .contains("the database file or its folder is read-only"),
        "{body}"
    );
    assert_eq!(app.counts().await, before, "nothing stored");

    app.state.writes.injected_faults().set_read_only(false);
    readyz_turns(&app, StatusCode::OK, Duration::from_secs(30)).await;
    // Going back and sending the same form again: stored, once.
    let r = app.post(&form.action, &[("nonce", &form.nonce)]).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let r = app.post(&form.action, &[("nonce", &form.nonce)]).await;
    assert_eq!(
        r.status(),
        StatusCode::SEE_OTHER,
        "a double submit is harmless"
    );
    let after = app.counts().await;
    assert_eq!(after.steps, before.steps + 1);
    // The step's event (its first showing) now has its answer time.
    assert_eq!(after.step_events, before.step_events);
    app.stop().await;
}

#[tokio::test]
async fn a_write_lock_held_beyond_the_busy_timeout_is_a_503_until_it_is_released() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    let form = page_form(&app.page(&path).await).unwrap();
    let before = app.counts().await;
    // Another program holds SQLite's write lock (the server's busy
    // timeout is 10 s).
    let mut other = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(&app.config.db)
        .connect()
        .await
        .unwrap();
    other.execute("BEGIN IMMEDIATE").await.unwrap();
    let r = app
        .post(&form.action, &[("nonce", &form.nonce), ("agree", "yes")])
        .await;
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    let (status, v) = readyz_json(&app).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert_eq!(v["fault"], "busy");
    other.execute("ROLLBACK").await.unwrap();
    other.close().await.unwrap();
    readyz_turns(&app, StatusCode::OK, Duration::from_secs(30)).await;
    assert_eq!(app.counts().await, before);
    let r = app
        .post(&form.action, &[("nonce", &form.nonce), ("agree", "yes")])
        .await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    app.stop().await;
}

/// Builds (and drops) an application on `dir`'s database and key.
async fn build_on(dir: &std::path::Path) -> anyhow::Result<Application> {
    let mut config = exemplar::config::Config {
        bind: "127.0.0.1:0".into(),
        db: dir.join("exemplar.db"),
        cache_dir: dir.join("cache"),
        ..Default::default()
    };
    config.admin.token = Some(ADMIN_TOKEN.into());
    Application::build(config, Preparation::Later).await
}

fn refusal(result: anyhow::Result<Application>) -> String {
    let e = result.err().expect("start-up is refused");
    assert!(
        e.downcast_ref::<store::checks::StartupRefusal>().is_some(),
        "not a refusal (exit 2): {e:#}"
    );
    format!("{e:#}")
}

#[tokio::test]
async fn a_worker_key_that_changed_or_cannot_be_read_stops_the_start_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("worker-id.key");
    drop(build_on(dir.path()).await.unwrap());
    let original = std::fs::read(&key_file).unwrap();
    drop(build_on(dir.path()).await.expect("the same key starts"));

    // Another (well-formed) key.
    std::fs::write(&key_file, "ab".repeat(32)).unwrap();
    let msg = refusal(build_on(dir.path()).await);
    assert!(msg.contains(&key_file.display().to_string()), "{msg}");
    assert!(msg.contains("is not the key the database"), "{msg}");

    // Not readable as a key (a folder in its place is unreadable even for root).
    std::fs::remove_file(&key_file).unwrap();
    std::fs::create_dir(&key_file).unwrap();
    let msg = refusal(build_on(dir.path()).await);
    assert!(msg.contains(&key_file.display().to_string()), "{msg}");
    assert!(msg.contains("cannot be used"), "{msg}");
    std::fs::remove_dir(&key_file).unwrap();
    std::fs::write(&key_file, "not hex").unwrap();
    let msg = refusal(build_on(dir.path()).await);
    assert!(
        msg.contains("cannot be used") && msg.contains("not hex"),
        "{msg}"
    );

    // Gone: a new key would not recognise anyone, so none is made.
    std::fs::remove_file(&key_file).unwrap();
    let msg = refusal(build_on(dir.path()).await);
    assert!(msg.contains("is missing"), "{msg}");
    assert!(!key_file.exists(), "no new key was written");

    std::fs::write(&key_file, &original).unwrap();
    drop(
        build_on(dir.path())
            .await
            .expect("the right key starts again"),
    );
}

#[tokio::test]
async fn a_database_with_worker_ids_but_no_recorded_key_refuses_to_make_a_new_key() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("exemplar.db");
    let app = crate::helpers::spawn_app_with(|c| c.db = db.clone(), true).await;
    app.enter_mturk("W-KEY-1", "A-KEY-1", true).await;
    let key_file = app.config.worker_key_path();
    let dir = dir.path();
    // A database from before fingerprints were recorded.
    sqlx::query("DELETE FROM worker_key")
        .execute(&app.state.writer)
        .await
        .unwrap();
    app.stop().await;
    std::fs::remove_file(&key_file).unwrap();
    let msg = refusal(build_on(dir).await);
    assert!(
        msg.contains("is missing") && msg.contains("worker ids"),
        "{msg}"
    );
    assert!(!key_file.exists());
}

#[tokio::test]
async fn an_unwritable_cache_directory_serves_the_domain_from_memory() {
    let dir = tempfile::tempdir().unwrap();
    // A path through a file cannot be created, even by root.
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let cache_dir = file.join("cache");
    let e = exemplar::driving::cache::check_dir_writable(&cache_dir).unwrap_err();
    assert!(e.contains(&cache_dir.display().to_string()), "{e}");
    let settings = crate::helpers::reduced_settings();
    let (domain, report) = tokio::task::spawn_blocking({
        let (dir, settings) = (cache_dir.clone(), settings.clone());
        move || {
            exemplar::driving::cache::load_or_compute(
                &dir,
                &settings,
                exemplar::driving::cache::CacheUse::Reuse,
            )
        }
    })
    .await
    .unwrap();
    assert_eq!(domain.env_ids.len(), 24);
    let problem = report.cache_write_problem.expect("the write failed");
    assert!(
        problem.contains(&cache_dir.display().to_string()),
        "{problem}"
    );
    let app = spawn_app_preparing(
        |c| c.cache_dir = cache_dir.clone(),
        Preparation::Precompute {
            settings,
            cache: exemplar::driving::cache::CacheUse::Reuse,
            plan: Box::new(|domain| Ok(exemplar::study::plan::StudyPlan::for_tests(domain))),
        },
    )
    .await;
    readyz_turns(&app, StatusCode::OK, Duration::from_secs(300)).await;
    let path = app.enter_direct().await;
    assert!(app.page(&path).await.contains("Consent"));
    assert!(!cache_dir.exists());
    app.stop().await;
}

/// What [`full_disk_during_journeys`] measured.
struct FullDisk {
    /// From the first failed write to the first `/readyz` 503 seen.
    unready_after: Duration,
    /// From the space returning (the cap lifted) to the first `/readyz`
    /// 200 seen; the first successful write lies between the two.
    ready_after: Duration,
    /// Answers acknowledged while the disk was full (none: every write
    /// fails) and in all.
    acknowledged_while_full: usize,
    acknowledged: usize,
    errors: BTreeMap<String, u64>,
    elapsed: Duration,
}

/// `participants` take the journey (MTurk links, `pace` times a person's
/// pauses) while the database is full for `full_for`, starting once a
/// quarter of their answers is in: every request gets an HTTP status,
/// every acknowledged answer is stored as posted, everyone finishes after
/// the space returns, without a restart.
async fn full_disk_during_journeys(participants: usize, full_for: Duration, pace: f64) -> FullDisk {
    let app = spawn_app_with(|c| c.study.target_per_condition = participants as u32, true).await;
    let started = Instant::now();
    let record = tempfile::NamedTempFile::new().unwrap();
    let mut config = exemplar::simulate::SimConfig::new(app.url("").parse().unwrap());
    config.participants = participants;
    config.concurrency = participants;
    config.model = exemplar::simulate::AnswerModel::Random;
    config.entry = exemplar::simulate::EntryMix::Mturk;
    config.seed = 27;
    config.pace = Some(pace);
    // Longer than the fault: nobody gives up while the disk is full.
    config.retry_budget = full_for + Duration::from_secs(120);
    config.max_duration = Duration::from_secs(1200);
    config.record = Some(record.path().to_path_buf());
    let simulation = tokio::spawn(exemplar::simulate::run(config, None));

    // `/readyz` watched every 50 ms, on the server's clock.
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let watcher = {
        let (client, url, state) = (app.client.clone(), app.url("/readyz"), app.state.clone());
        tokio::spawn(async move {
            let mut seen: Vec<(i64, u16)> = Vec::new();
            loop {
                let status = client.get(&url).send().await.unwrap().status().as_u16();
                seen.push((state.clock.now_ms(), status));
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_millis(50)) => {}
                    _ = stop_rx.changed() => return seen,
                }
            }
        })
    };

    let expected = participants * 12;
    while crate::crash::recorded(record.path()).len() < expected / 4 {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let before_full = crate::crash::recorded(record.path()).len();
    app.state.writes.injected_faults().set_disk_full(true);
    let mut since = None;
    let full_until = Instant::now() + full_for;
    while Instant::now() < full_until {
        if since.is_none() {
            since = app.state.writes.health().fault().map(|f| f.since_ms);
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let since = since.expect("a write failed while the disk was full");
    let acknowledged_while_full = crate::crash::recorded(record.path()).len() - before_full;
    // An answer in flight when the disk filled may still be acknowledged;
    // none sent after it.
    assert!(
        acknowledged_while_full <= participants,
        "{acknowledged_while_full} acknowledged while full"
    );
    let freed_ms = app.state.clock.now_ms();
    app.state.writes.injected_faults().set_disk_full(false);

    let summary = simulation.await.unwrap().unwrap();
    stop_tx.send(true).unwrap();
    let seen = watcher.await.unwrap();
    let first_unready = seen
        .iter()
        .find(|(t, s)| *t >= since && *s == 503)
        .expect("/readyz turned 503")
        .0;
    let first_ready = seen
        .iter()
        .find(|(t, s)| *t >= freed_ms && *s == 200)
        .expect("/readyz turned 200 again")
        .0;

    // Every request got an HTTP status; the refusals were 503s.
    for kind in summary.errors.keys() {
        assert_eq!(kind, "http 503", "{:?}", summary.errors);
    }
    assert!(
        summary.errors.contains_key("http 503"),
        "nobody met the full disk"
    );
    assert_eq!(summary.answers_unconfirmed, 0);
    assert_eq!(
        summary.completed, participants,
        "{:?}",
        summary.participants
    );
    let checked = crate::crash::check_stored(&app.state.pool, &summary.acknowledged).await;
    assert_eq!(checked, summary.answers_acknowledged);
    let (tests, people): (i64, i64) = sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM test_answers), (SELECT COUNT(*) FROM participants)",
    )
    .fetch_one(&app.state.pool)
    .await
    .unwrap();
    assert_eq!(people as usize, participants, "one participant each");
    assert_eq!(tests as usize, participants * 6);
    let integrity: (String,) = sqlx::query_as("PRAGMA integrity_check")
        .fetch_one(&app.state.pool)
        .await
        .unwrap();
    assert_eq!(integrity.0, "ok");
    app.stop().await;
    FullDisk {
        unready_after: Duration::from_millis((first_unready - since) as u64),
        ready_after: Duration::from_millis((first_ready - freed_ms) as u64),
        acknowledged_while_full,
        acknowledged: summary.answers_acknowledged,
        errors: summary.errors,
        elapsed: started.elapsed(),
    }
}

impl std::fmt::Display for FullDisk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "/readyz 503 {:?} after the first failed write, 200 {:?} after the space returned; {} answers acknowledged ({} while full); errors {:?}; {:.1?} in all",
            self.unready_after,
            self.ready_after,
            self.acknowledged,
            self.acknowledged_while_full,
            self.errors,
            self.elapsed
        )
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_disk_full_during_journeys_answers_every_request_loses_nothing_and_everyone_finishes() {
    let m = full_disk_during_journeys(10, Duration::from_secs(4), 0.03).await;
    eprintln!("{m}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "slow: 50 participants through 30 s of a full disk, a few minutes"]
async fn a_disk_full_for_30_s_during_50_journeys_answers_every_request_loses_nothing_and_everyone_finishes()
 {
    let m = full_disk_during_journeys(50, Duration::from_secs(30), 0.25).await;
    eprintln!("{m}");
}
