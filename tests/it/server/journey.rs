//! Whole journeys, resumption, balance, immutability.

use std::collections::BTreeMap;

use exemplar::store;
use exemplar::study::scoring::{ParticipantScore, helpful_environments_of};
use exemplar::study::{Condition, Mode, Platform, Status};
use reqwest::StatusCode;

use crate::helpers::{answer_fields, page_form, spawn_app, spawn_app_with};
use exemplar::driving::env::EnvId;

#[tokio::test]
async fn a_sandbox_mturk_worker_takes_the_whole_journey_and_gets_the_external_submit_form() {
    let app = spawn_app().await;
    let path = app.enter_mturk("WORKER1", "ASSIGN1", true).await;
    let first = app.get(&path).await;
    let csp = first.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .to_string();
    assert!(csp.contains("frame-ancestors") && csp.contains("https://workersandbox.mturk.com"));
    assert_eq!(first.headers()["referrer-policy"], "no-referrer");
    let done = app.complete_journey(&path).await;
    assert!(done.contains(r#"action="https://workersandbox.mturk.com/mturk/externalSubmit""#));
    assert!(done.contains(r#"name="assignmentId" value="ASSIGN1""#));

    let p = app.participant(&path).await;
    assert_eq!((p.platform, p.mode), (Platform::Mturk, Mode::Sandbox));
    assert_eq!(p.status, Status::Completed);
    assert_eq!(p.control_passed, Some(true));
    assert!(done.contains(&p.completion_code));
    assert!(
        p.worker_hash
            .as_deref()
            .is_some_and(|h| h.len() == 64 && h != "WORKER1")
    );
    let counts = app.counts().await;
    assert_eq!(
        counts.training_views as usize,
        app.training_len(p.condition.name())
    );
    assert_eq!(counts.test_answers, 6);
    assert_eq!((counts.control_answers, counts.demographics), (1, 1));
    // Every question once, in the participant's recorded order.
    let answers = store::test_answers_of(&app.state.pool, p.id).await.unwrap();
    let shown: Vec<usize> = answers.iter().map(|a| a.question_index as usize).collect();
    assert_eq!(shown, p.question_order().unwrap());
    // Option 0 chosen each time: correct exactly where θ* was shown first.
    let star = app.state.ready().ok().unwrap().domain.hypotheses.star as i64;
    for a in &answers {
        assert_eq!(a.correct, a.chosen_hypothesis == star);
        assert_eq!(a.option_order[0].as_i64(), a.chosen_hypothesis);
        assert_eq!(a.confidence, 4);
    }
    // Helpful environments (§6.2) derive from what was shown, per question.
    let ready = app.state.ready().ok().unwrap();
    let training = ready.plan.training_of(p.condition);
    let shown: Vec<i64> = sqlx::query_as::<_, (i64,)>(
        "SELECT environment_id FROM training_views WHERE participant_id = ? ORDER BY position",
    )
    .bind(p.id)
    .fetch_all(&app.state.pool)
    .await
    .unwrap()
    .into_iter()
    .map(|(e,)| e)
    .collect();
    assert_eq!(
        shown,
        training.iter().map(|e| e.as_i64()).collect::<Vec<_>>()
    );
    for a in &answers {
        let h = helpful_environments_of(
            &ready.domain,
            training,
            EnvId::from_stored(a.environment_id),
        )
        .unwrap();
        assert!(h.unsigned_abs() as usize <= training.len());
    }
    let score = ParticipantScore::of(
        answers
            .iter()
            .map(|a| (a.correct, u8::try_from(a.confidence).unwrap())),
    )
    .total as i64;
    let correct = answers.iter().filter(|a| a.correct).count() as i64;
    assert_eq!(score, 4 * correct - 4 * (6 - correct));
    app.stop().await;
}

#[tokio::test]
async fn a_live_mturk_worker_is_counted_as_live() {
    let app = spawn_app().await;
    let path = app.enter_mturk("WORKER2", "ASSIGN2", false).await;
    let done = app.complete_journey(&path).await;
    assert!(done.contains(r#"action="https://www.mturk.com/mturk/externalSubmit""#));
    assert_eq!(app.participant(&path).await.mode, Mode::Live);
}

#[tokio::test]
async fn a_prolific_participant_is_sent_back_with_the_completion_code() {
    let app = spawn_app_with(|c| c.study.prolific_completion_code = "C0DE42".into(), true).await;
    let path = app.enter_prolific("5f0c0ffee", "SESSION9").await;
    let done = app.complete_journey(&path).await;
    assert!(done.contains("https://app.prolific.com/submissions/complete?cc=C0DE42"));
    let p = app.participant(&path).await;
    assert_eq!((p.platform, p.mode), (Platform::Prolific, Mode::Live));
    assert_eq!(p.prolific_session_id.as_deref(), Some("SESSION9"));
}

#[tokio::test]
async fn a_direct_link_runs_in_debug_mode_and_is_counted_apart() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    let done = app.complete_journey(&path).await;
    let p = app.participant(&path).await;
    assert_eq!((p.platform, p.mode), (Platform::Direct, Mode::Debug));
    assert!(done.contains(&p.completion_code));
    assert!(!done.contains("externalSubmit"));
    let live = store::condition_counts(&app.state.pool, &app.config.study.id, Mode::Live)
        .await
        .unwrap();
    assert!(live.is_empty());
}

#[tokio::test]
async fn an_mturk_preview_shows_the_description_and_stores_nothing() {
    let app = spawn_app().await;
    let r = app
        .get("/?assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE&hitId=H1&turkSubmitTo=https%3A%2F%2Fwww.mturk.com")
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let html = r.text().await.unwrap();
    assert!(html.contains("Accept the task to begin"));
    assert_eq!(app.counts().await, Default::default());
}

#[tokio::test]
async fn a_worker_who_already_took_part_is_turned_away_politely() {
    let app = spawn_app().await;
    let path = app.enter_mturk("REPEAT1", "A1", false).await;
    app.complete_journey(&path).await;
    let before = app.counts().await;
    // Another assignment of the same worker, in live mode.
    let r = app
        .get("/?assignmentId=A2&hitId=H2&workerId=REPEAT1&turkSubmitTo=https%3A%2F%2Fwww.mturk.com")
        .await;
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    let html = r.text().await.unwrap();
    assert!(html.contains("already taken part"));
    assert!(html.contains("Thank you"));
    assert_eq!(app.counts().await, before);
    // The same assignment reopened resumes, here at the completion page.
    assert_eq!(app.enter_mturk("REPEAT1", "A1", false).await, path);
    // A Prolific participant with a new session is refused too.
    let p = app.enter_prolific("PID7", "S1").await;
    let r = app
        .get("/?PROLIFIC_PID=PID7&STUDY_ID=STUDY1&SESSION_ID=S2")
        .await;
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    assert_eq!(app.enter_prolific("PID7", "S1").await, p);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_simultaneous_arrivals_stay_balanced_across_conditions() {
    let app = std::sync::Arc::new(spawn_app().await);
    let arrivals = 1000;
    let mut tasks = Vec::new();
    for i in 0..arrivals {
        let app = app.clone();
        tasks.push(tokio::spawn(async move {
            app.enter_mturk(&format!("W{i}"), &format!("A{i}"), false)
                .await
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    let counts: BTreeMap<Condition, i64> =
        store::condition_counts(&app.state.pool, &app.config.study.id, Mode::Live)
            .await
            .unwrap()
            .into_iter()
            .collect();
    assert_eq!(counts.values().sum::<i64>(), arrivals as i64);
    assert_eq!(counts.len(), Condition::ALL.len());
    let (lo, hi) = (
        counts.values().min().unwrap(),
        counts.values().max().unwrap(),
    );
    assert!(hi - lo <= 1, "unbalanced: {counts:?}");
    eprintln!("1000 simultaneous arrivals per condition: {counts:?}");
}

#[tokio::test]
async fn only_active_conditions_are_assigned() {
    let app = spawn_app_with(
        |c| {
            c.study.active_conditions = vec![Condition::CoverageRandom, Condition::CoverageNoise];
        },
        true,
    )
    .await;
    for i in 0..4 {
        app.enter_mturk(&format!("X{i}"), &format!("B{i}"), false)
            .await;
    }
    let counts = store::condition_counts(&app.state.pool, &app.config.study.id, Mode::Live)
        .await
        .unwrap();
    let names: Vec<&str> = counts.iter().map(|(c, _)| c.name()).collect();
    assert!(
        names.iter().all(|n| n.starts_with("coverage-")),
        "{names:?}"
    );
    assert_eq!(
        counts.iter().map(|(_, n)| *n).collect::<Vec<_>>(),
        vec![2, 2]
    );
}

#[tokio::test]
async fn a_reload_or_a_second_tab_resumes_at_the_same_step() {
    let app = spawn_app().await;
    let path = app.enter_mturk("RELOAD1", "R1", false).await;
    app.answer_current_step(&path).await; // consent
    app.answer_current_step(&path).await; // instructions
    let a = app.page(&path).await;
    let b = app.page(&path).await;
    assert!(a.contains("Example 1 of"));
    assert_eq!(page_form(&a).unwrap().action, page_form(&b).unwrap().action);
    // Re-entering from the MTurk link lands in the same session.
    assert_eq!(app.enter_mturk("RELOAD1", "R1", false).await, path);
    assert_eq!(app.participant(&path).await.step, 2);
    // The time the step was first shown is kept across reloads.
    let shown: (i64,) =
        sqlx::query_as("SELECT COUNT(*) FROM step_events WHERE participant_id = ? AND step = 2")
            .bind(app.participant(&path).await.id)
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
    assert_eq!(shown.0, 1);
}

#[tokio::test]
async fn a_stored_answer_cannot_be_changed_and_a_double_submit_is_harmless() {
    let app = spawn_app().await;
    let path = app.enter_mturk("IMM1", "I1", false).await;
    // Up to the first test question.
    loop {
        let html = app.page(&path).await;
        if page_form(&html).unwrap().action.contains("/test/") {
            break;
        }
        app.answer_current_step(&path).await;
    }
    let html = app.page(&path).await;
    let form = page_form(&html).unwrap();
    let answer = [
        ("nonce", form.nonce.as_str()),
        ("choice", "2"),
        ("confidence", "3"),
    ];
    let r = app.post(&form.action, &answer).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let p = app.participant(&path).await;
    let stored = store::test_answer_at(&app.state.pool, p.id, 0)
        .await
        .unwrap()
        .unwrap();
    let before = app.counts().await;
    // The same answer again (a double click): harmless.
    let r = app.post(&form.action, &answer).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    // A different answer to the same question: refused, nothing changes.
    let changed = [
        ("nonce", form.nonce.as_str()),
        ("choice", "1"),
        ("confidence", "5"),
    ];
    let r = app.post(&form.action, &changed).await;
    assert_eq!(r.status(), StatusCode::CONFLICT);
    assert!(r.text().await.unwrap().contains("cannot be changed"));
    assert_eq!(app.counts().await, before);
    let again = store::test_answer_at(&app.state.pool, p.id, 0)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(again, stored);
    // Even the database refuses an update.
    let update = sqlx::query("UPDATE test_answers SET confidence = 1 WHERE participant_id = ?")
        .bind(p.id)
        .execute(&app.state.writer)
        .await;
    let message = update.unwrap_err().to_string();
    assert!(message.contains("immutable"), "{message}");
}

#[tokio::test]
async fn concurrent_double_submits_store_one_answer() {
    let app = std::sync::Arc::new(spawn_app().await);
    let path = app.enter_direct().await;
    let html = app.page(&path).await;
    let form = page_form(&html).unwrap();
    let mut tasks = Vec::new();
    for _ in 0..8 {
        let (app, form) = (app.clone(), form.clone());
        tasks.push(tokio::spawn(async move {
            let mut body = vec![("nonce", form.nonce.as_str())];
            body.extend(answer_fields(&form.action));
            app.post(&form.action, &body).await.status()
        }));
    }
    for t in tasks {
        assert_eq!(t.await.unwrap(), StatusCode::SEE_OTHER);
    }
    assert_eq!(app.participant(&path).await.step, 1);
}

#[tokio::test]
async fn a_condition_with_its_target_of_valid_participants_takes_no_more() {
    let app = spawn_app_with(
        |c| {
            c.study.active_conditions = vec![Condition::Exact, Condition::Random];
            c.study.target_per_condition = 1;
        },
        true,
    )
    .await;
    let first = app.enter_mturk("FULL1", "F1", false).await;
    app.complete_journey(&first).await;
    let second = app.enter_mturk("FULL2", "F2", false).await;
    app.complete_journey(&second).await;
    let (a, b) = (
        app.participant(&first).await,
        app.participant(&second).await,
    );
    assert_ne!(a.condition, b.condition);
    let before = app.counts().await;
    let r = app
        .get("/?assignmentId=F3&hitId=H&workerId=FULL3&turkSubmitTo=https%3A%2F%2Fwww.mturk.com")
        .await;
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    assert!(
        r.text()
            .await
            .unwrap()
            .contains("all the participants it needs")
    );
    assert_eq!(app.counts().await, before);
    // Sandbox and debug sessions are counted apart and still admitted.
    app.enter_mturk("FULL3", "F3", true).await;
    app.enter_direct().await;
}
