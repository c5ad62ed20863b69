//! On a phone the lower options of a test page are out of view at first:
//! they wait at their start until scrolled to, then play; the page says
//! which options have not been played to the end; what was played and
//! replayed reaches the database with the answer.

use std::time::Duration;

use crate::helpers;
use crate::support::{PHONE, browser, click, driver, h1, js, set_viewport, wait_for_next_page};

/// Each scene's own clock (s) and its status line, in the order shown.
async fn clocks(c: &fantoccini::Client) -> (Vec<f64>, Vec<String>, String) {
    let v = js(
        c,
        "return [Array.from(document.querySelectorAll('svg.scene')).map(s => s.getCurrentTime()),
                 Array.from(document.querySelectorAll('.play-status')).map(s => s.textContent),
                 document.querySelector('.unplayed').hidden ? ''
                     : document.querySelector('.unplayed').textContent];",
    )
    .await;
    (
        v[0].as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect(),
        v[1].as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_str().unwrap().to_string())
            .collect(),
        v[2].as_str().unwrap().to_string(),
    )
}

pub async fn scenes_start_when_seen_and_the_page_says_which_options_were_not_played() {
    let driver = driver();
    let app = helpers::spawn_app().await;
    let path = app.enter_mturk("W-SEEN-1", "A-SEEN-1", true).await;
    // Straight to the first question.
    while !app.page(&path).await.contains("Question 1 of") {
        app.answer_current_step(&path).await;
    }
    let b = browser(&driver).await;
    let c = &b.c;
    set_viewport(c, PHONE).await;
    c.goto(&app.url(&path)).await.unwrap();
    assert!(h1(c).await.starts_with("Question 1"));
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (t, status, summary) = clocks(c).await;
    // On a 390×844 screen option A is in view, D is not.
    assert!(t[0] > 1.0, "option A plays in view: {t:?}");
    assert_eq!(t[3], 0.0, "option D waits at its start: {t:?}");
    assert_eq!(status[3], "Not played yet", "{status:?}");
    assert!(status[0] == "Playing\u{2026}", "{status:?}");
    assert!(
        summary.contains('D') && summary.contains("not been played"),
        "{summary:?}"
    );
    // Scrolled to, D plays; 5 s later it has played to the end.
    js(
        c,
        "document.querySelectorAll('svg.scene')[3].scrollIntoView({block: 'center'}); return 0;",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let (t, _, _) = clocks(c).await;
    assert!(t[3] > 0.5, "option D plays once seen: {t:?}");
    tokio::time::sleep(Duration::from_millis(5000)).await;
    let (_, status, _) = clocks(c).await;
    assert_eq!(status[3], "Played", "{status:?}");
    // Replay D twice (keyboard-free clicks), then answer.
    click(c, "#optionD_replay").await;
    click(c, "#optionD_replay").await;
    let fields = js(
        c,
        "return [document.querySelector('input[name=replays]').value,
                 document.querySelector('input[name=played]').value];",
    )
    .await;
    assert_eq!(fields[0], "0,0,0,2", "{fields:?}");
    click(c, ".option label.choice").await;
    click(c, "input[name=confidence][value='2']").await;
    let page = h1(c).await;
    click(c, "button[type=submit]").await;
    wait_for_next_page(c, &page).await;
    b.c.clone().close().await.unwrap();

    let p = app.participant(&path).await;
    let stored = exemplar::store::test_answer_at(&app.state.pool, p.id, 0)
        .await
        .unwrap()
        .expect("the answer");
    assert_eq!(stored.option_replays.as_deref(), Some("[0,0,0,2]"));
    let played: Vec<u8> = serde_json::from_str(stored.options_played.as_deref().unwrap()).unwrap();
    assert_eq!(played[3], 1, "D was played to its end: {played:?}");
    app.stop().await;
}
