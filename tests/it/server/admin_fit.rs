//! `GET /admin/api/fit`: never computed on the request path — the first
//! request after new data starts one recomputation and answers at once with
//! what it has; a later one finds the fit of the participants as they are,
//! and the plan's recovery at the target per condition.

use std::time::{Duration, Instant};

use exemplar::simulate::{self, EntryMix, SimConfig};
use serde_json::Value;

use crate::helpers::{ADMIN_TOKEN, TestApp, spawn_app};

/// Asks until the fit is current and the recovery is there (bounded).
async fn settled(app: &TestApp, mode: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let v = app.admin_json(&format!("/admin/api/fit?mode={mode}")).await;
        if v["current"] == true && !v["recovery"].is_null() {
            return v;
        }
        assert!(Instant::now() < deadline, "the fit never settled: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test]
async fn the_fit_is_computed_in_the_background_and_follows_the_valid_participants() {
    let app = spawn_app().await;
    let first = app.admin_json("/admin/api/fit?mode=debug").await;
    assert_eq!(first["current"], false, "{first}");
    assert_eq!(first["computing"], true, "{first}");
    assert!(first["fit"].is_null());
    let empty = settled(&app, "debug").await;
    assert_eq!(empty["fit"]["participants"], 0);
    assert_eq!(
        empty["fit"]["pooled"]["reason"], "no_participants",
        "{empty}"
    );

    let mut c = SimConfig::new(simulate::parse_base_url(&app.address, false).unwrap());
    c.participants = 18;
    c.concurrency = 6;
    c.pace = None;
    c.entry = EntryMix::Direct;
    c.model = "det-euclid".parse().unwrap();
    c.admin_token = Some(ADMIN_TOKEN.into());
    c.seed = 3;
    c.run_id = "fit".into();
    c.max_duration = Duration::from_secs(120);
    let s = simulate::run(c, None).await.unwrap();
    assert_eq!(s.completed, 18, "{}", s.table());

    // New valid participants: the stale fit is answered, and recomputed.
    let stale = app.admin_json("/admin/api/fit?mode=debug").await;
    assert_eq!(stale["current"], false, "{stale}");
    assert_eq!(stale["fit"]["participants"], 0);
    let fit = settled(&app, "debug").await;
    let f = &fit["fit"];
    assert_eq!(f["participants"], 18, "{fit}");
    assert_eq!(f["left_out"], 0);
    let models = f["pooled"]["models"].as_array().unwrap();
    let chance = models.iter().find(|m| m["model"] == "chance").unwrap();
    let expected = -(18.0 * 6.0) * 4f64.ln();
    assert!((chance["log_likelihood"].as_f64().unwrap() - expected).abs() < 1e-9);
    assert_eq!(f["pooled_bootstrap"]["resamples"], 200);
    let recovery = &fit["recovery"];
    assert_eq!(recovery["settings"]["participants_per_condition"], 30);
    assert_eq!(recovery["rows"].as_array().unwrap().len(), 6);
    // The dashboard shows the same fit, read from the cache.
    let page = app
        .admin_get("/admin?mode=debug")
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains("id=\"fit-table\""), "no fit table");
    assert!(page.contains("Of the 18 valid participants"));
    assert!(
        page.contains("With 30 participants per condition, data from det-euclid are attributed to det-euclid in"),
        "no recovery sentence"
    );
    // The live mode has no one.
    assert_eq!(settled(&app, "live").await["fit"]["participants"], 0);

    let r = app.admin_get("/admin/api/fit?mode=prod").await;
    assert_eq!(r.status(), 400);
    assert!(r.text().await.unwrap().contains("mode"));
    app.stop().await;
}
