//! `exemplar::simulate` against the real server: whole journeys by every
//! entry, every acknowledged answer found in the database, the dashboard's
//! counts, a paused study, a server that is down for a while, the
//! deadline, and the command line end to end.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use exemplar::simulate::{self, Ack, EntryMix, SimConfig, Summary};
use exemplar::store;
use reqwest::StatusCode;

use crate::helpers::{ADMIN_TOKEN, TestApp, spawn_app, spawn_app_with};

fn config(app_address: &str, participants: usize, concurrency: usize) -> SimConfig {
    let mut c = SimConfig::new(simulate::parse_base_url(app_address, false).unwrap());
    c.participants = participants;
    c.concurrency = concurrency;
    c.pace = None;
    c.entry = EntryMix::Mixed;
    c.seed = 11;
    c.retry_budget = Duration::from_secs(20);
    c.max_duration = Duration::from_secs(120);
    c
}

/// Checks that `ack` is stored as posted; returns the participant's id.
async fn assert_stored(app: &TestApp, ack: &Ack) -> i64 {
    let p = store::participant_by_token(&app.state.pool, &ack.token)
        .await
        .unwrap()
        .unwrap_or_else(|| panic!("no participant with token {}", ack.token));
    let field = |name: &str| -> &str {
        ack.fields
            .get(name)
            .unwrap_or_else(|| panic!("{ack:?} lacks {name}"))
    };
    let pool = &app.state.pool;
    match ack.step.as_str() {
        "consent" | "instructions" => {
            let step = if ack.step == "consent" {
                assert_eq!(field("agree"), "yes");
                0
            } else {
                1
            };
            let (answered,): (Option<i64>,) = sqlx::query_as(
                "SELECT answered_at FROM step_events WHERE participant_id = ? AND step = ?",
            )
            .bind(p.id)
            .bind(step as i64)
            .fetch_one(pool)
            .await
            .unwrap();
            assert!(answered.is_some(), "{ack:?}");
        }
        "training" => {
            let (replays,): (i64,) = sqlx::query_as(
                "SELECT replays FROM training_views WHERE participant_id = ? AND position = ?",
            )
            .bind(p.id)
            .bind(ack.index as i64)
            .fetch_one(pool)
            .await
            .unwrap();
            assert_eq!(replays.to_string(), field("replays"), "{ack:?}");
        }
        "test" => {
            let row = store::test_answer_at(pool, p.id, ack.index)
                .await
                .unwrap()
                .unwrap_or_else(|| panic!("{ack:?} is not stored"));
            assert_eq!(row.choice_position.to_string(), field("choice"));
            assert_eq!(row.confidence.to_string(), field("confidence"));
        }
        "control" => {
            assert_eq!(
                store::control_choice_of(pool, p.id)
                    .await
                    .unwrap()
                    .as_deref(),
                Some(field("choice"))
            );
        }
        "demographics" => {
            let (age, gender) = store::demographics_of(pool, p.id).await.unwrap().unwrap();
            assert_eq!(
                (age.to_string().as_str(), gender.as_str()),
                (field("age"), field("gender"))
            );
        }
        other => panic!("unknown step {other:?}"),
    }
    p.id
}

/// Every acknowledged answer is stored, and each participant's stored
/// answers are exactly the acknowledged ones (none were lost here).
async fn assert_all_stored(app: &TestApp, summary: &Summary) {
    let mut per_participant: BTreeMap<i64, usize> = BTreeMap::new();
    for ack in &summary.acknowledged {
        *per_participant
            .entry(assert_stored(app, ack).await)
            .or_default() += 1;
    }
    for (id, acked) in per_participant {
        let p = sqlx::query_as::<_, (i64,)>("SELECT step FROM participants WHERE id = ?")
            .bind(id)
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
        assert_eq!(p.0 as usize, acked, "participant {id}");
    }
}

fn completed_in(stats: &serde_json::Value, mode: &str) -> (i64, i64) {
    let m = stats["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["mode"] == mode)
        .unwrap_or_else(|| panic!("no mode {mode} in {stats}"));
    (
        m["totals"]["completed"].as_i64().unwrap(),
        m["totals"]["valid"].as_i64().unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_simulated_participants_by_every_entry_complete_and_every_acknowledged_answer_is_stored()
 {
    let app = spawn_app().await;
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("acks.jsonl");
    let mut c = config(&app.address, 20, 5);
    c.record = Some(record.clone());
    let summary = simulate::run(c, None).await.unwrap();
    assert_eq!(
        (summary.completed, summary.refused, summary.unfinished),
        (20, 0, 0),
        "{}",
        summary.table()
    );
    assert!(summary.errors.is_empty(), "{:?}", summary.errors);
    assert_eq!(summary.answers_unconfirmed, 0);
    let entries: BTreeMap<&str, usize> =
        summary
            .participants
            .iter()
            .fold(BTreeMap::new(), |mut m, o| {
                *m.entry(o.entry).or_default() += 1;
                m
            });
    assert_eq!(
        entries,
        BTreeMap::from([("direct", 6), ("mturk", 7), ("prolific", 7)])
    );
    // Every step of every journey was acknowledged once.
    let mut expected = 0;
    for o in &summary.participants {
        let token = o.token.as_deref().unwrap();
        let p = store::participant_by_token(&app.state.pool, token)
            .await
            .unwrap()
            .unwrap();
        expected += 2 + app.training_len(p.condition.name()) + 6 + 2;
        assert_eq!(p.platform.name(), o.entry);
        let code = o.completion_code.as_deref().unwrap();
        if o.entry == "prolific" {
            assert_eq!(code, app.config.study.prolific_completion_code);
        } else {
            assert_eq!(code, p.completion_code);
        }
    }
    assert_eq!(summary.answers_acknowledged, expected);
    assert_eq!(summary.acknowledged.len(), expected);
    assert_all_stored(&app, &summary).await;
    // Random answers: all four positions and all five confidences occur.
    let tests: Vec<&Ack> = summary
        .acknowledged
        .iter()
        .filter(|a| a.step == "test")
        .collect();
    assert_eq!(tests.len(), 20 * 6);
    let choices: BTreeSet<&str> = tests.iter().map(|a| a.fields["choice"].as_str()).collect();
    let confidences: BTreeSet<&str> = tests
        .iter()
        .map(|a| a.fields["confidence"].as_str())
        .collect();
    assert_eq!(choices.len(), 4, "{choices:?}");
    assert_eq!(confidences.len(), 5, "{confidences:?}");
    // --record holds the same acknowledgements, one JSON line each.
    let mut recorded: Vec<Ack> = std::fs::read_to_string(&record)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut acked = summary.acknowledged.clone();
    let key = |a: &Ack| (a.token.clone(), a.step.clone(), a.index);
    recorded.sort_by_key(key);
    acked.sort_by_key(key);
    assert_eq!(recorded, acked);
    // The dashboard counts them: MTurk (sandbox), Prolific (live), direct
    // (debug); all pass the control question.
    let stats: serde_json::Value = app
        .admin_get("/admin/api/stats")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(completed_in(&stats, "sandbox"), (7, 7));
    assert_eq!(completed_in(&stats, "live"), (7, 7));
    assert_eq!(completed_in(&stats, "debug"), (6, 6));
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_seed_gives_the_same_answers_and_another_seed_others() {
    let app = spawn_app().await;
    let answers = |s: &Summary| -> BTreeMap<(usize, usize), (String, String)> {
        let index: BTreeMap<&str, usize> = s
            .participants
            .iter()
            .map(|o| (o.token.as_deref().unwrap(), o.participant))
            .collect();
        s.acknowledged
            .iter()
            .filter(|a| a.step == "test")
            .map(|a| {
                (
                    (index[a.token.as_str()], a.index),
                    (a.fields["choice"].clone(), a.fields["confidence"].clone()),
                )
            })
            .collect()
    };
    let mut c = config(&app.address, 6, 3);
    c.run_id = "first".into();
    let first = simulate::run(c.clone(), None).await.unwrap();
    c.run_id = "second".into();
    let second = simulate::run(c.clone(), None).await.unwrap();
    c.run_id = "third".into();
    c.seed = 12;
    let third = simulate::run(c, None).await.unwrap();
    for s in [&first, &second, &third] {
        assert_eq!(s.completed, 6, "{}", s.table());
    }
    assert_eq!(answers(&first).len(), 36);
    assert_eq!(answers(&first), answers(&second));
    assert_ne!(answers(&first), answers(&third));
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_paused_study_turns_simulated_participants_away_politely_and_stores_nothing() {
    let app = spawn_app().await;
    let r = app
        .client
        .post(app.url("/admin/pause"))
        .bearer_auth(ADMIN_TOKEN)
        .form(&[("reason", "simulating a pause")])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let before = app.counts().await;
    // A pause turns away every entry, debug links too.
    let summary = simulate::run(config(&app.address, 6, 3), None)
        .await
        .unwrap();
    assert_eq!(
        (summary.completed, summary.refused, summary.unfinished),
        (0, 6, 0),
        "{}",
        summary.table()
    );
    assert_eq!(summary.answers_acknowledged, 0);
    assert!(summary.acknowledged.is_empty());
    assert_eq!(summary.refusals.len(), 1, "{:?}", summary.refusals);
    let message = summary.refusals.keys().next().unwrap();
    assert!(
        message.contains("not accepting participants right now"),
        "{message}"
    );
    assert_eq!(summary.errors.get("http 503"), Some(&6));
    assert!(
        summary
            .participants
            .iter()
            .all(|o| o.final_step == "refused" && o.token.is_none())
    );
    assert_eq!(app.counts().await, before);
    assert!(summary.table().contains("not accepting participants"));
    app.stop().await;
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn participants_wait_for_a_server_that_is_down_and_resume_after_a_restart() {
    let port = free_port();
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("exemplar.db");
    let address = format!("http://127.0.0.1:{port}");
    let mut c = config(&address, 6, 6);
    // Short pauses, so that the journeys are under way when the server stops.
    c.pace = Some(0.02);
    c.retry_budget = Duration::from_secs(60);
    let sim = tokio::spawn(simulate::run(c, None));
    // Nothing listens yet: every participant meets connection errors.
    tokio::time::sleep(Duration::from_millis(700)).await;
    let configure = |c: &mut exemplar::config::Config| {
        c.bind = format!("127.0.0.1:{port}");
        c.db = db.clone();
    };
    let first = spawn_app_with(configure, true).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let midway = first.counts().await;
    first.stop().await;
    tokio::time::sleep(Duration::from_millis(700)).await;
    let second = spawn_app_with(configure, true).await;
    let summary = sim.await.unwrap().unwrap();
    assert_eq!(summary.completed, 6, "{}", summary.table());
    assert!(
        summary.errors.get("connect").copied().unwrap_or(0) > 0,
        "{:?}",
        summary.errors
    );
    // The server stopped in the middle of the journeys.
    assert!(
        midway.steps > 0 && (midway.steps as usize) < summary.answers_acknowledged,
        "{midway:?} vs {}",
        summary.answers_acknowledged
    );
    assert_all_stored(&second, &summary).await;
    second.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_deadline_stops_every_participant_and_reports_them_unfinished() {
    let app = spawn_app().await;
    let mut c = config(&app.address, 4, 2);
    // Human pauses: nobody finishes in a second.
    c.pace = Some(1.0);
    c.max_duration = Duration::from_secs(1);
    let summary = simulate::run(c, None).await.unwrap();
    assert!(summary.deadline_reached);
    assert_eq!(
        (summary.completed, summary.unfinished),
        (0, 4),
        "{}",
        summary.table()
    );
    // Two started (concurrency 2) and stopped on their first page; two never started.
    let started = summary
        .participants
        .iter()
        .filter(|o| o.token.is_some())
        .count();
    assert_eq!(started, 2);
    assert!(
        summary
            .participants
            .iter()
            .filter(|o| o.token.is_none())
            .all(|o| o.final_step == "not started")
    );
    assert_all_stored(&app, &summary).await;
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_command_prints_a_json_summary_and_records_acknowledged_answers() {
    let app = spawn_app().await;
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("acks.jsonl");
    let (url, file) = (app.address.clone(), record.clone());
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args(["simulate", "--url", &url, "--participants", "3"])
            .args([
                "--concurrency",
                "3",
                "--no-pauses",
                "--entry",
                "mturk",
                "--json",
            ])
            .arg("--record")
            .arg(&file)
            .env_remove("EXEMPLAR_ADMIN_TOKEN")
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["completed"], 3, "{json}");
    assert_eq!(json["model"], "random");
    let acked = json["answers_acknowledged"].as_u64().unwrap() as usize;
    let lines = std::fs::read_to_string(&record).unwrap();
    assert_eq!(lines.lines().count(), acked);
    assert_eq!(app.counts().await.steps as usize, acked);
    assert!(json["latency"]["p99_ms"].as_f64().unwrap() > 0.0);
    assert!(
        json["participants"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p["entry"] == "mturk" && p["completion_code"].is_string())
    );
    app.stop().await;
}
