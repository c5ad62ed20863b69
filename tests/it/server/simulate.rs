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
    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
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

/// The pilot's question of `condition` under `model` in environment `env`.
fn pilot_question<'a>(
    pilot: &'a serde_json::Value,
    condition: &str,
    model: &str,
    env: i64,
) -> &'a serde_json::Value {
    let c = pilot["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["condition"] == condition)
        .unwrap_or_else(|| panic!("no condition {condition} in the pilot"));
    let m = c["by_model"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["model"] == model)
        .unwrap();
    m["questions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|q| q["environment_id"] == env)
        .unwrap()
}

/// What the test answers of a run say against `model`'s pilot, worked out
/// here from the JSON APIs independently of the simulator.
#[derive(Debug, Default)]
struct AgainstPilot {
    answers: usize,
    /// Answers taking an option the pilot gives probability 0.
    impossible: usize,
    /// Answers whose confidence is not the pilot's for the chosen option.
    wrong_confidence: usize,
    /// Answers taking the pilot's most likely option, and their expectation.
    modal: usize,
    modal_expected: f64,
    modal_variance: f64,
    correct: usize,
}

async fn against_pilot(app: &TestApp, summary: &Summary, model: &str) -> AgainstPilot {
    let pilot: serde_json::Value = app.admin_json("/admin/api/pilot").await;
    let mut a = AgainstPilot::default();
    let mut sessions: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    for ack in summary.acknowledged.iter().filter(|a| a.step == "test") {
        if !sessions.contains_key(&ack.token) {
            let r = app
                .admin_get(&format!("/admin/api/sessions/{}", ack.token))
                .await;
            assert_eq!(r.status(), StatusCode::OK);
            sessions.insert(ack.token.clone(), r.json().await.unwrap());
        }
        let session = &sessions[&ack.token];
        let sq = session["questions"]
            .as_array()
            .unwrap()
            .iter()
            .find(|q| q["position"] == ack.index)
            .unwrap();
        let q = pilot_question(
            &pilot,
            session["condition"].as_str().unwrap(),
            model,
            sq["environment_id"].as_i64().unwrap(),
        );
        let position: usize = ack.fields["choice"].parse().unwrap();
        let hypothesis = &sq["shown"][position];
        let options = q["options"].as_array().unwrap();
        let j = options.iter().position(|o| o == hypothesis).unwrap();
        let p: Vec<f64> = q["choice"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        a.answers += 1;
        a.impossible += usize::from(p[j] == 0.0);
        a.wrong_confidence += usize::from(
            q["confidence"][j].as_u64().unwrap().to_string() != ack.fields["confidence"],
        );
        let mode = (0..4).max_by(|&x, &y| p[x].total_cmp(&p[y])).unwrap();
        a.modal += usize::from(j == mode);
        a.modal_expected += p[mode];
        a.modal_variance += p[mode] * (1.0 - p[mode]);
        a.correct += usize::from(q["correct"] == j);
    }
    a
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn learners_answer_as_the_pilot_predicts_for_what_each_participant_is_shown() {
    let app = spawn_app().await;
    // On the stand-in plan no model is certain of an answer, but the
    // deterministic ones give two of the four options probability 0 in
    // every question, and a clear favourite: a learner that mapped the
    // displayed positions wrongly, or answered at random, would take an
    // impossible option about half the time.
    let pilot: serde_json::Value = app.admin_json("/admin/api/pilot").await;
    let zeros = |model: &str| -> usize {
        pilot["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|c| c["by_model"].as_array().unwrap())
            .filter(|m| m["model"] == model)
            .flat_map(|m| m["questions"].as_array().unwrap())
            .flat_map(|q| q["choice"].as_array().unwrap())
            .filter(|p| p.as_f64() == Some(0.0))
            .count()
    };
    let run = |model: &str, seed: u64, participants: usize| {
        let mut c = config(&app.address, participants, 6);
        c.model = model.parse().unwrap();
        c.admin_token = Some(ADMIN_TOKEN.into());
        c.seed = seed;
        c.run_id = format!("{model}-{seed}");
        simulate::run(c, None)
    };
    for (model, participants) in [("exact", 36), ("det-reward", 18)] {
        assert!(
            zeros(model) >= 9 * 6,
            "{model} has too few impossible options to test"
        );
        let s = run(model, 5, participants).await.unwrap();
        assert_eq!(s.completed, participants, "{}", s.table());
        let a = against_pilot(&app, &s, model).await;
        assert_eq!(a.answers, participants * 6);
        assert_eq!((a.impossible, a.wrong_confidence), (0, 0), "{model}: {a:?}");
        // The favourite is taken about as often as the pilot says (a fixed
        // seed; within 4 standard deviations), and not always.
        let sd = a.modal_variance.sqrt();
        assert!(
            (a.modal as f64 - a.modal_expected).abs() <= 4.0 * sd + 1.0,
            "{model}: {a:?}"
        );
        assert!(
            a.modal < a.answers,
            "{model} never left its favourite: {a:?}"
        );
        let check = s.learner.unwrap();
        assert_eq!(
            (check.test_answers, check.correct, check.impossible),
            (a.answers, a.correct, 0),
            "{model}"
        );
        assert!((check.expected_correct - a.correct as f64).abs() <= 4.0 * sd + 1.0);
    }
    // Random answers fail the same checks: they can tell.
    let mut c = config(&app.address, 18, 6);
    c.run_id = "random-against-pilot".into();
    let s = simulate::run(c, None).await.unwrap();
    let r = against_pilot(&app, &s, "exact").await;
    assert!(r.impossible > 0 && r.wrong_confidence > 0, "{r:?}");
    assert!(
        (r.modal as f64 - r.modal_expected).abs() > 4.0 * r.modal_variance.sqrt() + 1.0,
        "{r:?}"
    );
    app.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn participants_limited_on_arrival_wait_their_turn_and_all_complete() {
    // 30 arrivals a minute from one address, one more every 2 s after.
    let app = spawn_app_with(|c| c.server.arrivals_per_minute_per_address = 30, true).await;
    // All 32 arrive at once, so the 31st finds the burst spent however
    // slowly the machine runs (with 8 at a time, a loaded machine spread
    // the arrivals past the refill and none waited).
    let mut c = config(&app.address, 32, 32);
    // The budget is for a failing server, not for a limited one.
    c.retry_budget = Duration::from_secs(1);
    let summary = simulate::run(c, None).await.unwrap();
    assert_eq!(summary.completed, 32, "{}", summary.table());
    assert!(summary.rate_limit_waits >= 1, "{}", summary.table());
    assert!(
        summary.errors.is_empty(),
        "waits for the limit are not errors: {:?}",
        summary.errors
    );
    assert!(summary.table().contains("rate-limit waits"));
    assert_all_stored(&app, &summary).await;
    app.stop().await;
}
