//! The store's answer path on a real database: each answer is one query of
//! several statements (the participant advanced, the step's event, the
//! answer's row), and every part must happen together or not at all.

use exemplar::store::{self, Answer, Participant};
use exemplar::study::Status;
use exemplar::study::journey::StepKind;

use super::balance::admit;
use exemplar::driving::env::EnvId;
use exemplar::driving::hypotheses::HypIndex;

/// Records one answer in a transaction of its own, as the writer's
/// fallback does.
async fn record(
    pools: &store::Pools,
    p: &Participant,
    step: u32,
    answer: &Answer,
    now_ms: i64,
) -> Option<Participant> {
    let mut tx = pools.write.begin().await.unwrap();
    let stored = store::record_answer_in(&mut tx, p.id, step, answer, now_ms)
        .await
        .unwrap();
    tx.commit().await.unwrap();
    stored
}

async fn shown(pools: &store::Pools, p: &Participant, step: u32, kind: StepKind, now: i64) -> i64 {
    let mut tx = pools.write.begin().await.unwrap();
    let at = store::mark_shown_in(&mut tx, p.id, step, kind, now)
        .await
        .unwrap();
    tx.commit().await.unwrap();
    at
}

async fn events(pools: &store::Pools, p: &Participant) -> Vec<(i64, String, i64, Option<i64>)> {
    sqlx::query_as(
        "SELECT step, kind, shown_at, answered_at FROM step_events
         WHERE participant_id = ? ORDER BY step",
    )
    .bind(p.id)
    .fetch_all(&pools.read)
    .await
    .unwrap()
}

async fn rows(pools: &store::Pools, table: &str, p: &Participant) -> i64 {
    // `table` is one of this file's literals.
    let (n,): (i64,) = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT COUNT(*) FROM {table} WHERE participant_id = ?"
    )))
    .bind(p.id)
    .fetch_one(&pools.read)
    .await
    .unwrap();
    n
}

#[tokio::test]
async fn every_answer_kind_is_stored_with_its_step_and_a_stale_one_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let pools = store::connect(&dir.path().join("a.db")).await.unwrap();
    let p = admit(&pools, 0, 0, 0).await;
    assert_eq!(p.step, 0);

    // Consent, never recorded as shown: shown and answered now.
    let after = record(&pools, &p, 0, &Answer::Consent, 1_000)
        .await
        .expect("at step 0");
    assert_eq!((after.step, after.last_active_at), (1, 1_000));
    // The same form again (a double submit): nothing is written.
    assert!(
        record(&pools, &p, 0, &Answer::Consent, 1_500)
            .await
            .is_none()
    );
    assert_eq!(
        events(&pools, &p).await,
        vec![(0, "consent".into(), 1_000, Some(1_000))]
    );

    // A training view shown at 2,000 and finished at 9,000 keeps its showing.
    assert_eq!(shown(&pools, &p, 1, StepKind::Training, 2_000).await, 2_000);
    assert_eq!(shown(&pools, &p, 1, StepKind::Training, 2_500).await, 2_000);
    let training = Answer::Training {
        position: 0,
        environment_id: EnvId(77),
        replays: 2,
    };
    record(&pools, &p, 1, &training, 9_000)
        .await
        .expect("at step 1");
    let view: (i64, i64, i64, i64) = sqlx::query_as(
        "SELECT environment_id, shown_at, finished_at, replays FROM training_views
         WHERE participant_id = ?",
    )
    .bind(p.id)
    .fetch_one(&pools.read)
    .await
    .unwrap();
    assert_eq!(view, (77, 2_000, 9_000, 2));
    // A stale training answer for the step just done: no second view.
    assert!(record(&pools, &p, 1, &training, 9_500).await.is_none());
    assert_eq!(rows(&pools, "training_views", &p).await, 1);

    // A test answer, shown at 10,000.
    shown(&pools, &p, 2, StepKind::Test, 10_000).await;
    let test = Answer::Test {
        position: 0,
        question_index: 3,
        environment_id: EnvId(5),
        option_order: [9, 1, 4, 2].map(HypIndex),
        choice_position: 2,
        chosen_hypothesis: HypIndex(4),
        correct: true,
        confidence: 5,
        viewing: store::OptionViewing {
            replays: Some([0, 2, 0, 1]),
            played: Some([true, true, false, true]),
        },
    };
    record(&pools, &p, 2, &test, 12_000)
        .await
        .expect("at step 2");
    let stored = store::test_answer_at(&pools.read, p.id, 0)
        .await
        .unwrap()
        .expect("the test answer");
    assert_eq!(
        (
            stored.question_index,
            stored.option_order.0,
            stored.choice_position,
            stored.chosen_hypothesis,
            stored.correct,
            stored.confidence,
            stored.shown_at,
            stored.answered_at
        ),
        (3, [9, 1, 4, 2].map(HypIndex), 2, 4, true, 5, 10_000, 12_000)
    );
    // The order is kept as the JSON text the exports and older rows have.
    let (text,): (String,) = sqlx::query_as("SELECT option_order FROM test_answers")
        .fetch_one(&pools.read)
        .await
        .unwrap();
    assert_eq!(text, "[9,1,4,2]");
    assert_eq!(
        (
            stored.option_replays.as_deref(),
            stored.options_played.as_deref()
        ),
        (Some("[0,2,0,1]"), Some("[1,1,0,1]"))
    );
    assert!(record(&pools, &p, 2, &test, 12_001).await.is_none());
    assert_eq!(rows(&pools, "test_answers", &p).await, 1);

    // The control question sets control_passed with its row.
    let control = Answer::Control {
        choice: "blue".into(),
        passed: false,
    };
    let after = record(&pools, &p, 3, &control, 13_000)
        .await
        .expect("at step 3");
    assert_eq!(after.control_passed, Some(false));
    assert_eq!(
        store::control_choice_of(&pools.read, p.id).await.unwrap(),
        Some("blue".into())
    );

    // The last answer completes the participation.
    let demographics = Answer::Demographics {
        age: 33,
        gender: "other".into(),
    };
    let after = record(&pools, &p, 4, &demographics, 14_000)
        .await
        .expect("at step 4");
    assert_eq!(after.status, Status::Completed);
    assert_eq!(after.completed_at, Some(14_000));
    assert_eq!(
        store::demographics_of(&pools.read, p.id).await.unwrap(),
        Some((33, "other".into()))
    );
    // A stale demographics answer: no second row, still completed once.
    assert!(record(&pools, &p, 4, &demographics, 15_000).await.is_none());
    assert_eq!(rows(&pools, "demographics", &p).await, 1);
    assert_eq!(rows(&pools, "control_answers", &p).await, 1);
    let steps: Vec<i64> = events(&pools, &p).await.iter().map(|e| e.0).collect();
    assert_eq!(steps, vec![0, 1, 2, 3, 4]);
    assert!(events(&pools, &p).await.iter().all(|e| e.3.is_some()));
    pools.close().await;
}

/// A failing statement late in an answer's query (here the test answer's
/// CHECK on the choice position) rolls the whole answer back with the
/// transaction: the participant stays at the step, with no event.
#[tokio::test]
async fn an_answer_whose_row_is_refused_leaves_the_participant_where_they_were() {
    let dir = tempfile::tempdir().unwrap();
    let pools = store::connect(&dir.path().join("r.db")).await.unwrap();
    let p = admit(&pools, 0, 0, 0).await;
    let bad = Answer::Test {
        position: 0,
        question_index: 0,
        environment_id: EnvId(5),
        option_order: [0, 1, 2, 3].map(HypIndex),
        choice_position: 9,
        chosen_hypothesis: HypIndex(4),
        correct: true,
        confidence: 3,
        viewing: store::OptionViewing::default(),
    };
    let mut tx = pools.write.begin().await.unwrap();
    let refused = store::record_answer_in(&mut tx, p.id, 0, &bad, 1_000).await;
    assert!(refused.is_err(), "choice position 9 breaks the CHECK");
    tx.rollback().await.unwrap();
    let again = store::participant_by_token(&pools.read, &p.token)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(again.step, 0);
    assert!(events(&pools, &p).await.is_empty());
    assert_eq!(rows(&pools, "test_answers", &p).await, 0);
    pools.close().await;
}
