//! An experimenter's session on the dashboard in Chromium: refused without
//! a session, logs in, watches the numbers refresh, opens a participant
//! (whose replay keeps both cars in view in every scene), pauses arrivals
//! with a reason. axe-core finds nothing serious on the admin pages, and
//! the dashboard, its fit's plots drawn, is no wider than any screen.

use std::time::{Duration, Instant};

use fantoccini::{Client, Locator};

use crate::helpers;
use crate::support::{
    AXE_SCREENS, LAPTOP, PHONE, SCREENS, axe_serious, browser, check_scenes, click, driver,
    overflow, set_viewport, size_spread,
};

/// axe-core's serious and critical violations on the page at each screen.
async fn axe_at(c: &Client, page: &str) -> Vec<String> {
    let mut problems = Vec::new();
    for screen in AXE_SCREENS {
        set_viewport(c, screen).await;
        for v in axe_serious(c).await {
            problems.push(format!("{page} at {}×{}: axe: {v}", screen.0, screen.1));
        }
    }
    set_viewport(c, LAPTOP).await;
    problems
}

pub async fn an_experimenter_logs_in_reads_the_dashboard_opens_a_participant_and_pauses_the_study()
{
    let driver = driver();
    let app = helpers::spawn_app().await;
    let path = app.enter_mturk("W-ADMIN-1", "A-ADMIN-1", false).await;
    app.complete_journey(&path).await;
    let p = app.participant(&path).await;
    let b = browser(&driver).await;
    let c = b.c.clone();
    let mut problems = Vec::new();

    // Without a session: refused, with the way to log in.
    c.goto(&app.url("/admin")).await.unwrap();
    let body = c
        .find(Locator::Css("body"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(body.contains("Authentication required"), "{body}");

    c.goto(&app.url("/admin/login")).await.unwrap();
    problems.extend(axe_at(&c, "the login page").await);
    c.find(Locator::Css("input[name=token]"))
        .await
        .unwrap()
        .send_keys(helpers::ADMIN_TOKEN)
        .await
        .unwrap();
    click(&c, "form.login button[type=submit]").await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("table.counts"))
        .await
        .unwrap();
    let completed = c
        .find(Locator::Css("[data-stat='live.total.completed']"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(completed, "1");
    // The fit's panel with both plots: wait for the background fit and
    // recovery, then look again.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let fit = app.admin_json("/admin/api/fit?mode=live").await;
        if fit["current"] == true && !fit["recovery"].is_null() {
            break;
        }
        assert!(Instant::now() < deadline, "the fit never settled: {fit}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    c.refresh().await.unwrap();
    let plots = c
        .wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("#fit-plots"))
        .await
        .unwrap();
    assert_eq!(
        plots
            .find_all(Locator::Css("svg.plot[role=img]"))
            .await
            .unwrap()
            .len(),
        2
    );
    for screen in SCREENS {
        set_viewport(&c, screen).await;
        if let Some(o) = overflow(&c).await {
            problems.push(format!(
                "the dashboard at {}×{}: wider than the screen, {o}",
                screen.0, screen.1
            ));
        }
    }
    problems.extend(axe_at(&c, "the dashboard").await);
    // The page's script refreshes the numbers from /admin/api/stats: a
    // second participant shows up without a reload.
    let second = app.enter_mturk("W-ADMIN-2", "A-ADMIN-2", false).await;
    app.answer_current_step(&second).await;
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let assigned = c
            .find(Locator::Css("[data-stat='live.total.assigned']"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        if assigned == "2" {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the dashboard did not refresh: {assigned}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }

    // Open the participant: their scenes and answers.
    click(&c, &format!("a[href='/admin/participants/{}']", p.id)).await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("section.question"))
        .await
        .unwrap();
    let scenes = c.find_all(Locator::Css("svg.scene")).await.unwrap().len();
    assert_eq!(scenes, app.training_len(p.condition.name()) + 24);
    problems.extend(axe_at(&c, "the participant's page").await);
    // The replay shows what the participant saw: both cars in view in every
    // scene, at every moment, and each question's options alike in scale.
    for screen in [PHONE, LAPTOP] {
        set_viewport(&c, screen).await;
        if let Some(o) = overflow(&c).await {
            problems.push(format!("the participant's page at {screen:?}: {o}"));
        }
        let check = check_scenes(&c).await;
        assert_eq!(check.scenes, scenes);
        problems.extend(check.out_of_view);
        for (q, options) in check.robot_sizes[check.robot_sizes.len() - 24..]
            .chunks(4)
            .enumerate()
        {
            let spread = size_spread(options);
            if spread > 0.03 {
                problems.push(format!("question {q}: sizes differ by {spread:.3}"));
            }
        }
    }
    set_viewport(&c, LAPTOP).await;
    let chosen = c
        .find_all(Locator::Css(".option.chosen"))
        .await
        .unwrap()
        .len();
    assert_eq!(chosen, 6);

    // Back to the dashboard, pause arrivals with a reason.
    c.goto(&app.url("/admin")).await.unwrap();
    c.find(Locator::Css("#pause-form input[name=reason]"))
        .await
        .unwrap()
        .send_keys("pilot check")
        .await
        .unwrap();
    click(&c, "#pause-button").await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("strong.paused"))
        .await
        .unwrap();
    c.close().await.unwrap();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(
        exemplar::store::arrivals_paused(&app.state.pool, &app.config.study.id)
            .await
            .unwrap()
    );
    let (actor, reason): (String, String) =
        sqlx::query_as("SELECT actor, reason FROM audit_log WHERE action = 'pause'")
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
    assert!(actor.starts_with("session:"));
    assert_eq!(reason, "pilot check");
    let r = app
        .get("/?assignmentId=A3&hitId=H&workerId=W3&turkSubmitTo=https%3A%2F%2Fwww.mturk.com")
        .await;
    assert_eq!(r.status(), reqwest::StatusCode::SERVICE_UNAVAILABLE);
    app.stop().await;
}
