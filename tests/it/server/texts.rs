//! The study's texts from the configuration: the consent, the instructions'
//! opening and the completion message from Markdown files, the title, time
//! and payment on the landing page, shown instead of the built-in ones.

use crate::helpers::{spawn_app, spawn_app_with};

const CONSENT: &str = "# The Example Lab's study\n\nApproved by the **Example Board** (protocol 2027-17). \
See [the board](https://irb.example.edu/).\n\n<script>alert('consent')</script>\n";
const OPENING: &str = "Thank you for helping the *Example Lab*.\n";
const COMPLETION: &str = "We are grateful. Questions: <mail@example.edu>\n";

#[tokio::test]
async fn configured_texts_replace_the_placeholders_with_their_html_escaped() {
    let dir = tempfile::tempdir().unwrap();
    let files = [
        ("consent.md", CONSENT),
        ("opening.md", OPENING),
        ("done.md", COMPLETION),
    ];
    for (name, text) in files {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let app = spawn_app_with(
        |c| {
            c.study.consent_file = Some(dir.path().join("consent.md"));
            c.study.instructions_file = Some(dir.path().join("opening.md"));
            c.study.completion_file = Some(dir.path().join("done.md"));
            c.study.title = "Driving with the Example Lab".into();
            c.study.time_estimate = "about 12 minutes".into();
            c.study.payment = "You are paid $2.40 on approval.".into();
        },
        true,
    )
    .await;
    let landing = app.page("/").await;
    assert!(
        landing.contains("<h1>Driving with the Example Lab</h1>"),
        "{landing}"
    );
    assert!(landing.contains("<title>Driving with the Example Lab</title>"));
    assert!(landing.contains("(about 12 minutes)"));
    assert!(landing.contains("You are paid $2.40 on approval."));

    let path = app.enter_direct().await;
    let consent = app.page(&path).await;
    assert!(
        consent.contains("<h1>The Example Lab&#39;s study</h1>")
            || consent.contains("<h1>The Example Lab's study</h1>"),
        "{consent}"
    );
    assert!(
        consent.contains("<strong>Example Board</strong>"),
        "{consent}"
    );
    assert!(consent.contains("<a href=\"https://irb.example.edu/\">the board</a>"));
    assert!(
        !consent.contains("<script>alert"),
        "raw HTML is shown, not run"
    );
    assert!(consent.contains("&lt;script&gt;"), "{consent}");
    assert!(
        !consent.contains("no risks beyond those of everyday"),
        "the placeholder is gone"
    );
    // The agreement itself stays.
    assert!(consent.contains("name=\"agree\""));
    app.answer_current_step(&path).await;
    let instructions = app.page(&path).await;
    assert!(
        instructions.contains("Thank you for helping the <em>Example Lab</em>."),
        "{instructions}"
    );
    assert!(!instructions.contains("The road runs from left to right"));
    // The legend of the scenes stays.
    assert!(instructions.contains("yellow car"));
    let done = app.complete_journey(&path).await;
    assert!(done.contains("We are grateful."), "{done}");
    assert!(
        done.contains("<a href=\"mailto:mail@example.edu\">mail@example.edu</a>"),
        "{done}"
    );
    let code = app.participant(&path).await.completion_code;
    assert!(done.contains(&code), "the completion code is still shown");
    app.stop().await;
}

#[tokio::test]
async fn without_configured_texts_the_built_in_ones_are_shown() {
    let app = spawn_app().await;
    let landing = app.page("/").await;
    assert!(landing.contains("<h1>How does a self-driving car drive?</h1>"));
    assert!(landing.contains("(about 10 minutes)"));
    assert!(
        !landing.contains("id=\"payment\""),
        "no payment line unless one is set"
    );
    let path = app.enter_direct().await;
    let consent = app.page(&path).await;
    assert!(consent.contains("no risks beyond those of everyday"));
    assert!(!consent.contains("id=\"consent-text\""));
    let done = app.complete_journey(&path).await;
    assert!(done.contains("You have finished the study."));
    app.stop().await;
}

#[tokio::test]
async fn a_missing_text_file_starts_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = exemplar::config::Config {
        bind: "127.0.0.1:0".into(),
        db: dir.path().join("exemplar.db"),
        ..Default::default()
    };
    config.study.consent_file = Some(dir.path().join("nope.md"));
    let e = exemplar::web::Application::build(config, exemplar::web::Preparation::Later)
        .await
        .err()
        .expect("a missing consent file is refused");
    assert!(e.to_string().contains("nope.md"), "{e}");
    assert!(!dir.path().join("exemplar.db").exists());
}
