//! The whole journey with the keyboard alone: Tab to a control, Space to
//! tick or choose it, Enter to press a button; no mouse anywhere. Replay is
//! pressed with Enter too, and counted.

use fantoccini::Client;
use fantoccini::key::Key;

use crate::helpers;
use crate::support::{PHONE, browser, driver, h1, js, set_viewport, wait_for_next_page};

/// Presses Tab until the focused element matches `css` (at most 80 times),
/// then `key`.
async fn tab_to_and_press(c: &Client, css: &str, key: &str) {
    for _ in 0..80 {
        let focused = js(
            c,
            &format!(
                "return document.activeElement !== null && document.activeElement.matches({css:?});"
            ),
        )
        .await;
        if focused == serde_json::json!(true) {
            c.active_element()
                .await
                .unwrap()
                .send_keys(key)
                .await
                .unwrap();
            return;
        }
        c.active_element()
            .await
            .unwrap()
            .send_keys(&char::from(Key::Tab).to_string())
            .await
            .unwrap();
    }
    panic!("{css} cannot be reached with Tab on {:?}", h1(c).await);
}

const SPACE: &str = " ";

fn enter() -> String {
    char::from(Key::Enter).to_string()
}

pub async fn the_whole_journey_can_be_taken_with_the_keyboard_alone() {
    let driver = driver();
    let app = helpers::spawn_app().await;
    let b = browser(&driver).await;
    let c = &b.c;
    set_viewport(c, PHONE).await;
    c.goto(&app.url("/?assignmentId=ASSIGNK&hitId=HITK&workerId=KEYS1&turkSubmitTo=https%3A%2F%2Fworkersandbox.mturk.com"))
        .await
        .unwrap();
    let mut pages = Vec::new();
    for _ in 0..40 {
        let page = h1(c).await;
        pages.push(page.clone());
        match page.as_str() {
            "Consent" => {
                tab_to_and_press(c, "input[name=agree]", SPACE).await;
                tab_to_and_press(c, "button[type=submit]", &enter()).await;
            }
            "Instructions" => tab_to_and_press(c, "button[type=submit]", &enter()).await,
            p if p.starts_with("Example") => {
                if p.starts_with("Example 1 ") {
                    tab_to_and_press(c, "#example_replay", &enter()).await;
                    let replays = js(
                        c,
                        "return document.querySelector('input[name=replays]').value;",
                    )
                    .await;
                    assert_eq!(replays, "1", "Enter on Replay is counted");
                }
                tab_to_and_press(c, "button[type=submit]", &enter()).await;
            }
            p if p.starts_with("Question") => {
                tab_to_and_press(c, "input[name=choice]", SPACE).await;
                tab_to_and_press(c, "input[name=confidence]", SPACE).await;
                tab_to_and_press(c, "button[type=submit]", &enter()).await;
            }
            "One more question" => {
                // Into the radio group, then down to the right answer.
                tab_to_and_press(c, "input[name=choice]", SPACE).await;
                for _ in 0..6 {
                    let right = js(
                        c,
                        "return document.querySelector('input[value=merge-or-forward]').checked;",
                    )
                    .await;
                    if right == serde_json::json!(true) {
                        break;
                    }
                    c.active_element()
                        .await
                        .unwrap()
                        .send_keys(&char::from(Key::Down).to_string())
                        .await
                        .unwrap();
                }
                tab_to_and_press(c, "button[type=submit]", &enter()).await;
            }
            "About you" => {
                tab_to_and_press(c, "input[name=age]", "52").await;
                tab_to_and_press(c, "input[name=gender]", SPACE).await;
                tab_to_and_press(c, "button[type=submit]", &enter()).await;
            }
            "Thank you!" => break,
            other => panic!("unexpected page {other:?}"),
        }
        wait_for_next_page(c, &page).await;
    }
    b.c.clone().close().await.unwrap();
    assert_eq!(
        pages.last().map(String::as_str),
        Some("Thank you!"),
        "{pages:?}"
    );
    let (status, passed): (String, Option<bool>) =
        sqlx::query_as("SELECT status, control_passed FROM participants")
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
    assert_eq!((status.as_str(), passed), ("completed", Some(true)));
    let counts = app.counts().await;
    assert_eq!(counts.test_answers, 6);
    app.stop().await;
}
