//! The balance rule of the store, driven with explicit clocks: completed
//! participants count only if they passed the control question; in-progress
//! ones only until the cutoff after their last answer.

use exemplar::store::{self, Arrival, Assignment, Balance, Participant};
use exemplar::study::{Condition, Mode, Platform};

fn arrival(i: usize) -> Arrival {
    Arrival {
        study_id: "s".into(),
        platform: Platform::Mturk,
        mode: Mode::Live,
        worker_hash: Some(format!("hash{i}")),
        assignment_id: Some(format!("A{i}")),
        hit_id: Some("H".into()),
        turk_submit_to: Some("https://www.mturk.com".into()),
        prolific_study_id: None,
        prolific_session_id: None,
        token: format!("{i:032x}"),
        completion_code: "CODE".into(),
        plan_id: None,
    }
}

async fn admit(pools: &store::Pools, i: usize, now_ms: i64, cutoff_ms: i64) -> Participant {
    let active = [Condition::Exact, Condition::Random];
    let balance = Balance {
        active: &active,
        questions: 6,
        study_seed: 1,
        cutoff_ms,
        now_ms,
        target: None,
    };
    match store::assign_participant(&pools.write, &arrival(i), &balance)
        .await
        .unwrap()
    {
        Assignment::Created(p) => p,
        other => panic!("new worker {i}: {other:?}"),
    }
}

fn other(c: Condition) -> Condition {
    if c == Condition::Exact {
        Condition::Random
    } else {
        Condition::Exact
    }
}

#[tokio::test]
async fn expired_in_progress_and_invalid_completed_participants_stop_counting() {
    let dir = tempfile::tempdir().unwrap();
    let pools = store::connect(&dir.path().join("b.db")).await.unwrap();
    let minute = 60_000;
    // An in-progress participant holds a slot: the next goes elsewhere.
    let p0 = admit(&pools, 0, 0, 0).await;
    let p1 = admit(&pools, 1, minute, 0).await;
    assert_eq!(p1.condition, other(p0.condition));
    // p0 completes and passes the control question; p1 goes quiet.
    sqlx::query("UPDATE participants SET status = 'completed', control_passed = 1 WHERE id = ?")
        .bind(p0.id)
        .execute(&pools.write)
        .await
        .unwrap();
    // 40 minutes later, with a 30-minute cutoff, p1 no longer counts: the
    // next participant takes p1's condition.
    let now = 41 * minute;
    let p2 = admit(&pools, 2, now, now - 30 * minute).await;
    assert_eq!(p2.condition, p1.condition);
    // A completed participant who failed the control question does not count.
    sqlx::query("UPDATE participants SET status = 'completed', control_passed = 0 WHERE id = ?")
        .bind(p2.id)
        .execute(&pools.write)
        .await
        .unwrap();
    let p3 = admit(&pools, 3, now, now - 30 * minute).await;
    assert_eq!(p3.condition, p1.condition);
    // The same worker again is recognised.
    let active = [Condition::Exact];
    let again = store::assign_participant(
        &pools.write,
        &arrival(0),
        &Balance {
            active: &active,
            questions: 6,
            study_seed: 1,
            cutoff_ms: 0,
            now_ms: now,
            target: None,
        },
    )
    .await
    .unwrap();
    assert!(matches!(again, Assignment::Existing(p) if p.id == p0.id));
    pools.close().await;
}
