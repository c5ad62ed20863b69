//! Start-up: the precompute and the plan run in the background while
//! `/healthz` answers; `/readyz` turns 200 only when both succeeded.

use std::time::{Duration, Instant};

use exemplar::study::plan::StudyPlan;
use exemplar::web::Preparation;
use reqwest::StatusCode;

use crate::helpers::{TestApp, reduced_settings, spawn_app_preparing};
use exemplar::driving::env::EnvId;

async fn wait_for_ready(app: &TestApp, limit: Duration) -> bool {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if app.get("/readyz").await.status() == StatusCode::OK {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    false
}

#[tokio::test]
async fn the_background_precompute_turns_readyz_200_while_healthz_answers_throughout() {
    let app = spawn_app_preparing(
        |_| {},
        Preparation::Precompute {
            settings: reduced_settings(),
            cache: exemplar::driving::cache::CacheUse::Reuse,
            plan: Box::new(|domain| Ok(StudyPlan::for_tests(domain))),
        },
    )
    .await;
    assert_eq!(app.get("/healthz").await.status(), StatusCode::OK);
    assert!(wait_for_ready(&app, Duration::from_secs(300)).await);
    let v: serde_json::Value = app.get("/readyz").await.json().await.unwrap();
    assert_eq!(v["environments"], 24);
    assert!(
        app.config.cache_dir.join("domain.bin").exists(),
        "the cache is written"
    );
    let path = app.enter_direct().await;
    assert!(app.page(&path).await.contains("Consent"));
    app.stop().await;
}

#[tokio::test]
async fn a_plan_that_cannot_be_built_leaves_the_server_unready() {
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let app = spawn_app_preparing(
        |_| {},
        Preparation::Precompute {
            settings: reduced_settings(),
            cache: exemplar::driving::cache::CacheUse::Reuse,
            plan: Box::new(move |_| {
                let _ = tx.send(());
                anyhow::bail!("no selection")
            }),
        },
    )
    .await;
    tokio::time::timeout(Duration::from_secs(300), rx)
        .await
        .unwrap()
        .unwrap();
    assert!(!wait_for_ready(&app, Duration::from_millis(500)).await);
    assert_eq!(app.get("/healthz").await.status(), StatusCode::OK);
    assert_eq!(
        app.get("/?direct=1").await.status(),
        StatusCode::SERVICE_UNAVAILABLE
    );
    assert_eq!(app.counts().await, Default::default());
}

/// Such a plan would fail every scene's rendering and its snapshot: it is
/// refused, naming the environment, before either.
#[tokio::test]
async fn a_plan_with_an_environment_outside_the_domain_is_refused_naming_it() {
    let domain = tokio::task::spawn_blocking(crate::helpers::domain)
        .await
        .unwrap();
    let mut plan = StudyPlan::for_tests(&domain);
    let missing = (0..21_216)
        .map(EnvId)
        .find(|e| domain.index_of(*e).is_none())
        .unwrap();
    plan.questions[0].environment_id = missing;
    let err = tokio::task::spawn_blocking(move || exemplar::web::Ready::new(domain, plan))
        .await
        .unwrap()
        .err()
        .expect("the plan does not fit the domain");
    let msg = format!("{err:#}");
    assert!(
        msg.contains(&format!(
            "environment {missing} is not in the precomputed domain"
        )),
        "{msg}"
    );
}
