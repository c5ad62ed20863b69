//! The wall clock jumping back or forward by hours while the server runs,
//! and standing behind the stored times at a restart: expiry of
//! in-progress participants, the balance and its watermark, and admin
//! sessions follow the server's clock (`store::clock`), which the jumps do
//! not move (issue 27). The clock is a test's `ManualTime`.

use std::sync::Arc;
use std::time::Duration;

use exemplar::store::{self, clock::ManualTime};
use exemplar::study::{Condition, Mode};
use exemplar::web::Preparation;
use reqwest::StatusCode;
use reqwest::header::{COOKIE, SET_COOKIE};

use crate::helpers::{ADMIN_TOKEN, TestApp, ready, spawn_app_timed};

const HOUR: i64 = 3_600_000;
const START: i64 = 1_800_000_000_000;

/// In progress (active within the cutoff) and expired (in progress but
/// inactive longer), sandbox, as the admin API counts them.
async fn in_progress_and_expired(app: &TestApp) -> (i64, i64) {
    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
    let sandbox = crate::helpers::mode_stats(&stats, "sandbox");
    let totals = &sandbox["totals"];
    (
        totals["in_progress"].as_i64().unwrap(),
        totals["expired"].as_i64().unwrap(),
    )
}

/// The balance the next arrival would see, from the tallies and by a
/// scan of every participant, at the server's cutoff: they must agree.
async fn balance(app: &TestApp) -> Vec<(Condition, i64)> {
    let cutoff = app.state.clock.now_ms() - app.config.in_progress_cutoff().as_millis() as i64;
    let study = &app.config.study.id;
    let mut conn = app.state.pool.acquire().await.unwrap();
    let tallied = store::balance_counts(
        &mut conn,
        study,
        Mode::Sandbox,
        cutoff,
        &[Condition::Exact, Condition::Random],
    )
    .await
    .unwrap();
    let (scanned, _) = store::balance_counts_by_scan(&mut conn, study, Mode::Sandbox, cutoff)
        .await
        .unwrap();
    let scanned_of = |c| scanned.iter().find(|(s, _)| *s == c).map_or(0, |(_, n)| *n);
    for (c, n) in &tallied {
        assert_eq!(
            *n,
            scanned_of(*c),
            "the tallies and the scan disagree on {c}"
        );
    }
    tallied
}

async fn created_times(app: &TestApp) -> Vec<i64> {
    sqlx::query_as::<_, (i64,)>("SELECT created_at FROM participants ORDER BY id")
        .fetch_all(&app.state.pool)
        .await
        .unwrap()
        .into_iter()
        .map(|(t,)| t)
        .collect()
}

async fn spawn_on(db: &std::path::Path, time: Arc<ManualTime>) -> TestApp {
    let db = db.to_path_buf();
    spawn_app_timed(
        move |c| {
            c.db = db;
            c.study.active_conditions = vec![Condition::Exact, Condition::Random];
            c.study.in_progress_cutoff_minutes = 30;
        },
        Preparation::Given(Box::new(ready().await)),
        time,
    )
    .await
}

#[tokio::test]
async fn wall_clock_jumps_of_hours_change_no_expiry_balance_or_session_lifetime() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("exemplar.db");
    let time = ManualTime::new(START);
    let app = spawn_on(&db, time.clone()).await;
    for i in 0..4 {
        app.enter_mturk(&format!("W-CLOCK-{i}"), &format!("A-CLOCK-{i}"), true)
            .await;
    }
    assert_eq!(
        balance(&app).await,
        [(Condition::Exact, 2), (Condition::Random, 2)]
    );
    let r = app.post("/admin/login", &[("token", ADMIN_TOKEN)]).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let cookie = r.headers()[SET_COOKIE]
        .to_str()
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let dashboard = |cookie: String| {
        let app = &app;
        async move {
            app.client
                .get(app.url("/admin"))
                .header(COOKIE, cookie)
                .send()
                .await
                .unwrap()
                .status()
        }
    };

    // Forward five hours: by the wall clock all four would have expired
    // and the session would be over.
    time.jump_wall(5 * HOUR);
    time.advance(Duration::from_secs(60));
    assert_eq!(in_progress_and_expired(&app).await, (4, 0));
    assert_eq!(
        balance(&app).await,
        [(Condition::Exact, 2), (Condition::Random, 2)]
    );
    assert_eq!(dashboard(cookie.clone()).await, StatusCode::OK);
    app.enter_mturk("W-CLOCK-4", "A-CLOCK-4", true).await;
    app.enter_mturk("W-CLOCK-5", "A-CLOCK-5", true).await;
    assert_eq!(
        balance(&app).await,
        [(Condition::Exact, 3), (Condition::Random, 3)]
    );

    // Thirty-one minutes pass: now they have expired, all six.
    time.advance(Duration::from_secs(31 * 60));
    assert_eq!(in_progress_and_expired(&app).await, (0, 6));
    assert_eq!(
        balance(&app).await,
        [(Condition::Exact, 0), (Condition::Random, 0)]
    );

    // Back ten hours: a new arrival is newer than every stored one, and
    // expires thirty minutes later, not ten and a half hours later.
    time.jump_wall(-10 * HOUR);
    app.enter_mturk("W-CLOCK-6", "A-CLOCK-6", true).await;
    let times = created_times(&app).await;
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    assert_eq!(in_progress_and_expired(&app).await, (1, 6));
    assert_eq!(balance(&app).await.iter().map(|(_, n)| n).sum::<i64>(), 1);
    time.advance(Duration::from_secs(31 * 60));
    assert_eq!(in_progress_and_expired(&app).await, (0, 7));
    balance(&app).await;

    // The session lasts its eight hours of the server's clock.
    assert_eq!(dashboard(cookie.clone()).await, StatusCode::OK);
    time.advance(Duration::from_secs(8 * 3600));
    assert_eq!(dashboard(cookie).await, StatusCode::UNAUTHORIZED);
    let newest = *created_times(&app).await.last().unwrap();
    app.stop().await;

    // A restart with the wall clock a day behind the stored times: new
    // rows still come after the old ones.
    let behind = ManualTime::new(START - 24 * HOUR);
    let app = spawn_on(&db, behind.clone()).await;
    assert!(app.state.clock.now_ms() >= newest);
    app.enter_mturk("W-CLOCK-7", "A-CLOCK-7", true).await;
    let times = created_times(&app).await;
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    // The time the server was down counts as none: the participant last
    // active at the newest stored time is active again, the others have
    // expired; thirty-one minutes later, everyone has.
    assert_eq!(in_progress_and_expired(&app).await, (2, 6));
    behind.advance(Duration::from_secs(31 * 60));
    assert_eq!(in_progress_and_expired(&app).await, (0, 8));
    balance(&app).await;
    app.stop().await;
}
