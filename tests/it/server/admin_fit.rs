//! `GET /admin/api/fit`: never computed on the request path — the first
//! request after new data starts one recomputation and answers at once with
//! what it has; a later one finds the fit of the participants as they are,
//! and the plan's recovery at the target per condition.

use std::io::Read;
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

/// `participants` simulated learners of `model` through the real journey,
/// in debug mode.
async fn simulate_learners(app: &TestApp, participants: usize, model: &str, seed: u64) {
    let mut c = SimConfig::new(simulate::parse_base_url(&app.address, false).unwrap());
    c.participants = participants;
    c.concurrency = 6;
    c.pace = None;
    c.entry = EntryMix::Direct;
    c.model = model.parse().unwrap();
    c.admin_token = Some(ADMIN_TOKEN.into());
    c.seed = seed;
    c.run_id = format!("fit-{seed}");
    c.max_duration = Duration::from_secs(120);
    let s = simulate::run(c, None).await.unwrap();
    assert_eq!(s.completed, participants, "{}", s.table());
}

/// The fit of `/admin/api/fit` as `study.json` holds it: the report
/// alone, without the wall-clock seconds and the cache's bookkeeping.
fn as_exported(api_fit: &Value) -> Value {
    let mut v = api_fit.clone();
    let o = v.as_object_mut().unwrap();
    for k in ["seconds", "version", "plan_id", "left_out"] {
        assert!(o.remove(k).is_some(), "{k} in {api_fit}");
    }
    v
}

/// The entry of `fits` for `plan` and `mode`.
fn entry<'a>(fits: &'a Value, plan: i64, mode: &str) -> &'a Value {
    fits.as_array()
        .unwrap()
        .iter()
        .find(|f| f["plan_id"] == plan && f["mode"] == mode)
        .unwrap_or_else(|| panic!("no fit of plan {plan} in {mode}: {fits}"))
}

#[tokio::test]
async fn study_json_holds_the_same_fit_as_the_api_whether_cached_or_computed_for_the_export() {
    let app = spawn_app().await;
    simulate_learners(&app, 14, "prob-euclid", 5).await;
    let plan = app.state.ready().unwrap().plan_id;

    // Nobody asked for the fit yet: the export computes it itself.
    let first: Value = app
        .admin_get("/admin/export/study.json?mode=all")
        .await
        .json()
        .await
        .unwrap();
    let fits = &first["fits"];
    assert_eq!(
        fits.as_array().unwrap().len(),
        3,
        "one plan, three modes: {fits}"
    );
    let debug = entry(fits, plan, "debug");
    assert_eq!(debug["answered_under_plan"], 14, "{debug}");
    assert_eq!(debug["left_out"], 0);
    assert_eq!(debug["fit"]["participants"], 14);
    assert_eq!(debug["fit"]["resamples"], 200);
    assert_eq!(debug["fit"]["seed"], 1);
    assert!(debug["fit"].get("seconds").is_none(), "{debug}");
    // The modes without participants say why, as every "not computable".
    for mode in ["live", "sandbox"] {
        let e = entry(fits, plan, mode);
        assert_eq!(e["fit"]["reason"], "no_participants", "{e}");
        assert_eq!(e["fit"]["not_computable"], "no valid participants yet");
    }

    // The cache's fit, once settled, is the export's to the last digit.
    let api = settled(&app, "debug").await;
    assert_eq!(api["fit"]["participants"], 14);
    assert_eq!(
        debug["fit"],
        as_exported(&api["fit"]),
        "computed for the export vs the API"
    );
    assert_eq!(debug["version"], api["fit"]["version"]);
    let models = debug["fit"]["pooled"]["models"].as_array().unwrap();
    assert_eq!(models.len(), 7);
    for m in models {
        assert!(m["log_likelihood"].as_f64().unwrap().is_finite(), "{m}");
    }
    let boot = debug["fit"]["pooled_bootstrap"]["models"]
        .as_array()
        .unwrap();
    for m in boot {
        let [lo, hi] = [0, 1].map(|i| m["delta_aic_ci95"][i].as_f64().unwrap());
        assert!(0.0 <= lo && lo <= hi, "{m}");
    }

    // Now taken from the cache: the same numbers, and the same bytes as
    // the first export's fits (a fixed seed, no wall-clock field).
    let second: Value = app
        .admin_get("/admin/export/study.json?mode=all")
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(second["fits"], first["fits"]);
    // The bundle's study.json holds the same fit (one mode here).
    let r = app.admin_get("/admin/export/bundle.zip?mode=debug").await;
    assert_eq!(r.status(), 200);
    let mut zip =
        zip::ZipArchive::new(std::io::Cursor::new(r.bytes().await.unwrap().to_vec())).unwrap();
    let mut text = String::new();
    zip.by_name("study.json")
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    let bundled: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(bundled["fits"].as_array().unwrap().len(), 1);
    assert_eq!(entry(&bundled["fits"], plan, "debug"), debug);

    // A new participant: the cache is stale, the export fits the 15.
    simulate_learners(&app, 1, "exact", 6).await;
    let third: Value = app
        .admin_get("/admin/export/study.json?mode=debug")
        .await
        .json()
        .await
        .unwrap();
    let fresh = entry(&third["fits"], plan, "debug");
    assert_eq!(fresh["fit"]["participants"], 15, "{fresh}");
    let api = settled(&app, "debug").await;
    assert_eq!(fresh["fit"], as_exported(&api["fit"]));
    app.stop().await;
}

#[tokio::test]
async fn the_fit_panel_shows_both_plots_from_the_cache_and_each_downloads() {
    let app = spawn_app().await;
    simulate_learners(&app, 12, "det-euclid", 8).await;
    // Before the fit is computed: the panel says so, the download is the
    // plot's "no data yet" panel.
    let r = app.admin_get("/admin/plots/fit.svg?mode=debug").await;
    assert_eq!(r.status(), 200);
    let early = r.text().await.unwrap();
    let api = settled(&app, "debug").await;
    assert!(api["fit"]["participants"] == 12, "{api}");
    assert!(early.starts_with("<svg ") && early.contains("User models fitted to the choices"));

    let page = app
        .admin_get("/admin?mode=debug")
        .await
        .text()
        .await
        .unwrap();
    let plots = &page[page.find("id=\"fit-plots\"").expect("the fit's plots")..];
    let plots = &plots[..plots.find("</div>").unwrap()];
    assert_eq!(plots.matches("<svg ").count(), 2, "{plots}");
    assert!(plots.contains("aria-label=\"User models fitted to the choices: ΔAIC"));
    assert!(plots.contains("Model recovery: 30 participants per condition, ε = 0.1"));
    assert!(plots.contains("All conditions pooled: 12 valid participants (debug), 72 answers."));
    assert!(plots.contains("href=\"/admin/plots/fit.svg?mode=debug\""));
    assert!(plots.contains("href=\"/admin/plots/recovery.svg\""));

    for (name, title) in [
        (
            "fit.svg?mode=debug",
            "User models fitted to the choices: ΔAIC",
        ),
        (
            "recovery.svg",
            "Model recovery: 30 participants per condition",
        ),
    ] {
        let r = app.admin_get(&format!("/admin/plots/{name}")).await;
        assert_eq!(r.status(), 200);
        assert_eq!(r.headers()["content-type"], "image/svg+xml");
        let svg = r.text().await.unwrap();
        assert!(svg.contains(title), "{name}");
        // The same drawing as the page's.
        let body = &svg[svg.find("<title>").unwrap()..];
        assert!(
            page.contains(body.trim_end()),
            "{name} differs from the page's"
        );
    }
    // The drawn numbers are the API's: the best model's ΔAIC is 0.0.
    let best = api["fit"]["pooled"]["best"].as_str().unwrap();
    assert!(plots.contains(&format!("{best}: ΔAIC 0.0")), "{best}");
    app.stop().await;
}
