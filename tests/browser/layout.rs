//! Every page a participant can see, on every screen: no page wider than
//! its viewport at 320, 360, 390, 414 and 1280 px; no axe-core violation
//! of impact serious or critical at 320×640, 390×844 and 1280×800; every
//! control a touch target of at least 24×24 px, and the Replay buttons and
//! the answers' labels 44 px tall on a phone; in every scene, at 9 equally
//! spaced moments, both cars wholly in view; on every test page the four
//! robot cars drawn the same size.

use fantoccini::{Client, Locator};

use crate::helpers;
use crate::support::{
    AXE_SCREENS, LAPTOP, PHONE, SCREENS, axe_serious, browser, check_scenes, click, driver, h1,
    set_viewport, size_spread, small_targets, wait_for_next_page,
};

/// What the audits saw: the scenes checked, and the largest difference
/// between the four robot cars' sizes on a test page (reported).
#[derive(Default)]
struct Seen {
    scenes: usize,
    widest_spread: f64,
}

/// The problems found on the page now, each naming the page and the screen.
async fn audit(c: &Client, page: &str, axe: &[(u32, u32)], seen: &mut Seen) -> Vec<String> {
    let mut problems = Vec::new();
    for screen in SCREENS {
        set_viewport(c, screen).await;
        let at = format!("{page} at {}×{}", screen.0, screen.1);
        if let Some(o) = crate::support::overflow(c).await {
            problems.push(format!("{at}: wider than the screen, {o}"));
        }
        if axe.contains(&screen) {
            for v in axe_serious(c).await {
                problems.push(format!("{at}: axe: {v}"));
            }
        }
        for t in small_targets(c, screen.0 <= 414).await {
            problems.push(format!("{at}: small target {t}"));
        }
    }
    for screen in [PHONE, LAPTOP] {
        set_viewport(c, screen).await;
        let at = format!("{page} at {}×{}", screen.0, screen.1);
        let scenes = check_scenes(c).await;
        seen.scenes += scenes.scenes;
        problems.extend(scenes.out_of_view.iter().map(|o| format!("{at}: {o}")));
        if scenes.robot_moves.iter().any(|&m| m < 1.0) {
            problems.push(format!(
                "{at}: a scene's robot car did not move when seeked: {:?}",
                scenes.robot_moves
            ));
        }
        if scenes.scenes == 4 {
            let spread = size_spread(&scenes.robot_sizes);
            seen.widest_spread = seen.widest_spread.max(spread);
            if spread > 0.03 {
                problems.push(format!(
                    "{at}: the four robot cars' sizes differ by {:.1} % ({:?})",
                    100.0 * spread,
                    scenes.robot_sizes
                ));
            }
        }
    }
    set_viewport(c, LAPTOP).await;
    problems
}

/// Fills the page's form as a person would and submits it.
async fn answer(c: &Client, page: &str) {
    if page.starts_with("Consent") || c.find(Locator::Css("input[name=agree]")).await.is_ok() {
        click(c, "input[name=agree]").await;
    }
    if page.starts_with("Question") {
        click(c, ".option label.choice").await;
        click(c, "input[name=confidence][value='4']").await;
    } else if page == "One more question" {
        click(c, "input[value='merge-or-forward']").await;
    } else if page == "About you" {
        c.find(Locator::Css("input[name=age]"))
            .await
            .unwrap()
            .send_keys("35")
            .await
            .unwrap();
        click(c, "input[name=gender][value='female']").await;
    }
    click(c, "button[type=submit]").await;
}

/// The quick tier: the first page of each kind (the preview, a refusal,
/// consent, instructions, the first example and question, the control
/// question, demographics, the completion page).
pub async fn every_kind_of_page_fits_every_screen_passes_axe_has_large_targets_and_keeps_both_cars_in_view()
 {
    audit_journey(false).await;
}

/// The slow tier: every page of a journey (every example and question).
pub async fn every_page_of_a_journey_fits_every_screen_passes_axe_has_large_targets_and_keeps_both_cars_in_view()
 {
    audit_journey(true).await;
}

async fn audit_journey(every_page: bool) {
    let driver = driver();
    let app = helpers::spawn_app().await;
    let b = browser(&driver).await;
    let c = &b.c;
    let mut problems = Vec::new();
    let mut audited = Vec::new();
    let mut seen = Seen::default();

    // The MTurk preview, and a refusal (an unknown session).
    c.goto(&app.url("/?assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE&hitId=H1&turkSubmitTo=https%3A%2F%2Fwww.mturk.com"))
        .await
        .unwrap();
    problems.extend(audit(c, "the preview", &AXE_SCREENS, &mut seen).await);
    audited.push("preview".to_string());
    c.goto(&app.url("/s/00000000000000000000000000000000"))
        .await
        .unwrap();
    problems.extend(audit(c, "the refusal of an unknown link", &AXE_SCREENS, &mut seen).await);
    audited.push(h1(c).await);

    // Every page of a journey.
    c.goto(&app.url("/?assignmentId=ASSIGNL&hitId=HITL&workerId=LAYOUT1&turkSubmitTo=https%3A%2F%2Fworkersandbox.mturk.com"))
        .await
        .unwrap();
    for _ in 0..40 {
        let page = h1(c).await;
        let page = if page.is_empty() {
            "Consent".to_string()
        } else {
            page
        };
        let first_of_its_kind = !page.starts_with("Example") && !page.starts_with("Question")
            || page.starts_with("Example 1 ")
            || page.starts_with("Question 1 ");
        if every_page || first_of_its_kind {
            problems.extend(audit(c, &page, &AXE_SCREENS, &mut seen).await);
            audited.push(page.clone());
        }
        if page == "Thank you!" {
            break;
        }
        answer(c, &page).await;
        wait_for_next_page(c, &page).await;
    }
    let questions = audited.iter().filter(|p| p.starts_with("Question")).count();
    assert_eq!(
        questions,
        if every_page { 6 } else { 1 },
        "questions audited: {audited:?}"
    );
    assert!(
        audited.iter().any(|p| p.starts_with("Example")),
        "{audited:?}"
    );
    for kind in [
        "Consent",
        "Instructions",
        "One more question",
        "About you",
        "Thank you!",
    ] {
        assert!(
            audited.iter().any(|p| p == kind),
            "{kind} not audited: {audited:?}"
        );
    }
    // Every audited training scene and option, at two sizes.
    let training = audited.iter().filter(|p| p.starts_with("Example")).count();
    assert_eq!(
        seen.scenes,
        2 * (training + 4 * questions),
        "scenes checked"
    );
    eprintln!(
        "layout: {} pages audited at {} screens, {} scenes seeked to 9 moments, the four robot cars' sizes within {:.2} %",
        audited.len(),
        SCREENS.len(),
        seen.scenes,
        100.0 * seen.widest_spread
    );
    b.c.clone().close().await.unwrap();
    assert!(
        problems.is_empty(),
        "{} problems on {} pages:\n{}",
        problems.len(),
        audited.len(),
        problems.join("\n")
    );
    app.stop().await;
}
