//! A person takes the whole journey, clicking: the first example plays (the
//! robot car moves, its outlines appear second by second, the paths at the
//! end), its Replay restarts it and is counted; on the first question
//! replaying an option does not choose it; the answers are stored.

use std::time::Duration;

use fantoccini::{Client, Locator};
use serde_json::json;

use crate::helpers;
use crate::support::{browser, click, driver, h1, js, wait_for_next_page};

/// What the first scene shows now: the robot car's animated position in
/// scene units, the opacity of its first outline (1 s) and of the paths,
/// and the replays counted in the form.
#[derive(Debug, Clone, PartialEq)]
struct SceneState {
    u: f64,
    v: f64,
    first_outline: f64,
    paths: f64,
    replays: String,
}

async fn scene_state(c: &Client) -> SceneState {
    let v = js(
        c,
        r#"const scene = document.querySelector('svg.scene');
           const m = scene.querySelector('[data-car=robot]').transform.animVal.getItem(0).matrix;
           const outline = getComputedStyle(scene.querySelector('.outlines')).opacity;
           const paths = getComputedStyle(scene.querySelector('.paths')).opacity;
           const replays = document.querySelector('input[name=replays]').value;
           return [m.e, m.f, Number(outline), Number(paths), replays];"#,
    )
    .await;
    SceneState {
        u: v[0].as_f64().unwrap(),
        v: v[1].as_f64().unwrap(),
        first_outline: v[2].as_f64().unwrap(),
        paths: v[3].as_f64().unwrap(),
        replays: v[4].as_str().unwrap().to_string(),
    }
}

pub async fn a_person_takes_the_whole_journey_in_chromium_and_the_animation_plays_and_replays() {
    let driver = driver();
    let app = helpers::spawn_app().await;
    let b = browser(&driver).await;
    let c = &b.c;

    c.goto(&app.url("/?assignmentId=ASSIGNB&hitId=HITB&workerId=BROWSER1&turkSubmitTo=https%3A%2F%2Fworkersandbox.mturk.com"))
        .await
        .unwrap();
    click(c, "input[name=agree]").await;
    click(c, "button[type=submit]").await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::XPath("//h1[text()='Instructions']"))
        .await
        .unwrap();
    assert!(
        c.find(Locator::Css("svg.legend-figure")).await.is_ok(),
        "the instructions show the labelled example"
    );
    click(c, "button[type=submit]").await;

    // The first example: in view at once, so it plays; the robot car
    // moves, drops its first outline after a second; the paths come at
    // the end; Replay restarts it all.
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("svg.scene"))
        .await
        .unwrap();
    let early = scene_state(c).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let later = scene_state(c).await;
    assert!(
        later.u > early.u + 10.0,
        "the car does not move: {early:?} → {later:?}"
    );
    assert_eq!(early.first_outline, 0.0, "no outline at the start");
    assert_eq!(
        later.first_outline, 1.0,
        "the 1 s outline is shown by 1.5 s"
    );
    assert_eq!(later.paths, 0.0, "the paths are hidden while the cars move");
    tokio::time::sleep(Duration::from_millis(4500)).await;
    let end = scene_state(c).await;
    assert_eq!(end.paths, 1.0, "the paths appear at the end: {end:?}");
    click(c, "#example_replay").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let replayed = scene_state(c).await;
    assert!(
        replayed.u < end.u - 10.0,
        "replay restarts the motion: {end:?} → {replayed:?}"
    );
    assert_eq!(
        (replayed.paths, replayed.first_outline),
        (0.0, 0.0),
        "replay hides the paths and outlines again: {replayed:?}"
    );
    assert_eq!(replayed.replays, "1", "the replay is counted");
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let moving = scene_state(c).await;
    assert!(
        moving.u > replayed.u + 10.0,
        "the replay plays: {replayed:?} → {moving:?}"
    );

    // The rest of the journey, as a person clicks it.
    for _ in 0..40 {
        let h1 = h1(c).await;
        if h1.starts_with("Example") {
            click(c, "button[type=submit]").await;
        } else if h1.starts_with("Question") {
            if h1.starts_with("Question 1 ") {
                // Replaying an option does not choose it.
                click(c, "#optionC_replay").await;
                let chosen = js(
                    c,
                    "return document.querySelector('input[name=choice]:checked') !== null;",
                )
                .await;
                assert_eq!(chosen, json!(false), "a replay chose an option");
            }
            click(c, ".option label.choice").await;
            click(c, "input[name=confidence][value='3']").await;
            click(c, "button[type=submit]").await;
        } else if h1 == "One more question" {
            click(c, "input[value='merge-or-forward']").await;
            click(c, "button[type=submit]").await;
        } else if h1 == "About you" {
            c.find(Locator::Css("input[name=age]"))
                .await
                .unwrap()
                .send_keys("41")
                .await
                .unwrap();
            click(c, "input[name=gender][value='male']").await;
            click(c, "button[type=submit]").await;
        } else if h1 == "Thank you!" {
            break;
        } else {
            panic!("unexpected page {h1:?}");
        }
        wait_for_next_page(c, &h1).await;
    }
    let code = c
        .find(Locator::Css("#completion-code"))
        .await
        .expect("the completion page")
        .text()
        .await
        .unwrap();
    let form = c.find(Locator::Css("#mturk-submit")).await.unwrap();
    assert_eq!(
        form.attr("action").await.unwrap().as_deref(),
        Some("https://workersandbox.mturk.com/mturk/externalSubmit")
    );
    b.c.clone().close().await.unwrap();

    let counts = app.counts().await;
    assert_eq!(counts.test_answers, 6);
    assert_eq!((counts.control_answers, counts.demographics), (1, 1));
    let (p,): (String,) = sqlx::query_as("SELECT completion_code FROM participants")
        .fetch_one(&app.state.pool)
        .await
        .unwrap();
    assert_eq!(p, code.trim());
    let (replays,): (i64,) =
        sqlx::query_as("SELECT replays FROM training_views WHERE position = 0")
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
    assert_eq!(replays, 1, "the replay of the first example is stored");
    // The first question: option C's replay counted, in the order shown.
    let (replays, played): (Option<String>, Option<String>) = sqlx::query_as(
        "SELECT option_replays, options_played FROM test_answers WHERE position = 0",
    )
    .fetch_one(&app.state.pool)
    .await
    .unwrap();
    assert_eq!(replays.as_deref(), Some("[0,0,1,0]"));
    assert!(
        played.is_some_and(|p| p.starts_with('[') && p.len() == 9),
        "four flags"
    );
    app.stop().await;
}
