//! The admin side: authentication, sessions, CSRF, the audit log, pausing
//! and exclusions, the dashboard, the participant page and the APIs.

use exemplar::store;
use exemplar::web::admin::route_table;
use reqwest::StatusCode;
use reqwest::header::{COOKIE, SET_COOKIE};

use crate::helpers::{ADMIN_TOKEN, TestApp, attr_after, location, spawn_app};
use exemplar::driving::env::EnvId;
use exemplar::driving::hypotheses::HypIndex;

/// A concrete path for a route template.
fn concrete(path: &str) -> String {
    let p = path
        .replace("{id}", "1")
        .replace("{name}", "confidence.svg")
        .replace("{token}", "0123456789abcdef0123456789abcdef");
    if p == "/" {
        "/admin".into()
    } else {
        format!("/admin{p}")
    }
}

async fn request(
    app: &TestApp,
    method: &reqwest::Method,
    path: &str,
    auth: Option<(&str, &str)>,
) -> reqwest::Response {
    let mut r = app.client.request(method.clone(), app.url(path));
    if let Some((k, v)) = auth {
        r = r.header(k, v);
    }
    r.send().await.unwrap()
}

/// Logs in through the form; returns the cookie header value.
async fn log_in(app: &TestApp) -> String {
    let r = app.post("/admin/login", &[("token", ADMIN_TOKEN)]).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(location(&r), "/admin");
    let cookie = r.headers()[SET_COOKIE].to_str().unwrap().to_string();
    cookie.split(';').next().unwrap().to_string()
}

async fn get_with_cookie(app: &TestApp, path: &str, cookie: &str) -> reqwest::Response {
    app.client
        .get(app.url(path))
        .header(COOKIE, cookie)
        .send()
        .await
        .unwrap()
}

async fn post_with_cookie(
    app: &TestApp,
    path: &str,
    cookie: &str,
    form: &[(&str, &str)],
) -> reqwest::Response {
    app.client
        .post(app.url(path))
        .header(COOKIE, cookie)
        .form(form)
        .send()
        .await
        .unwrap()
}

async fn audit_rows(app: &TestApp) -> i64 {
    let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM audit_log")
        .fetch_one(&app.state.pool)
        .await
        .unwrap();
    n
}

#[tokio::test]
async fn every_admin_route_refuses_without_the_token_and_says_nothing_of_why() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    app.complete_journey(&path).await;
    let before = app.counts().await;
    let table = route_table();
    assert!(
        table.len() >= 19,
        "the route table lost routes: {}",
        table.len()
    );
    let mut walked = 0;
    for (route, methods) in &table {
        if *route == "/login" {
            continue;
        }
        for method in *methods {
            let method = reqwest::Method::from_bytes(method.as_str().as_bytes()).unwrap();
            let path = concrete(route);
            // (Wrong credentials in an Authorization header count against
            // the address, so they are tried on a few routes below.)
            for auth in [None, Some(("cookie", "exemplar_admin=0123456789abcdef"))] {
                let r = request(&app, &method, &path, auth).await;
                assert_eq!(
                    r.status(),
                    StatusCode::UNAUTHORIZED,
                    "{method} {path} {auth:?}"
                );
                let body = r.text().await.unwrap();
                assert!(
                    body.to_lowercase().contains("authentication required"),
                    "{body}"
                );
                assert!(!body.contains("token is"), "{body}");
            }
            walked += 1;
        }
    }
    assert!(walked >= 18);
    // Unknown admin paths too: no hint of what exists. Never framed.
    let r = app.get("/admin/no/such/page").await;
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    assert_eq!(
        r.headers()["content-security-policy"],
        "frame-ancestors 'none'"
    );
    // A wrong bearer token, or another scheme, on a few routes.
    for path in ["/admin", "/admin/api/stats", "/admin/export/responses.csv"] {
        for value in [
            "Bearer test-admin-token-012345678X",
            "Basic YWRtaW46YWRtaW4=",
        ] {
            let r = request(
                &app,
                &reqwest::Method::GET,
                path,
                Some(("authorization", value)),
            )
            .await;
            assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "{path} {value}");
        }
    }
    assert_eq!(app.counts().await, before);
    assert_eq!(audit_rows(&app).await, 0);
    // And with the token, they answer.
    assert_eq!(
        app.admin_get("/admin/api/stats").await.status(),
        StatusCode::OK
    );
    assert_eq!(
        app.admin_get("/admin/no/such/page").await.status(),
        StatusCode::NOT_FOUND
    );
    app.stop().await;
}

#[tokio::test]
async fn a_login_opens_a_strict_http_only_session_that_logout_ends() {
    let app = spawn_app().await;
    let r = app.get("/admin/login").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert!(r.text().await.unwrap().contains("name=\"token\""));

    let r = app
        .post("/admin/login", &[("token", "wrong-token-wrong-token")])
        .await;
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    assert!(r.headers().get(SET_COOKIE).is_none());

    let r = app.post("/admin/login", &[("token", ADMIN_TOKEN)]).await;
    let set = r.headers()[SET_COOKIE].to_str().unwrap().to_string();
    for part in ["HttpOnly", "SameSite=Strict", "Path=/admin", "Max-Age="] {
        assert!(set.contains(part), "{set} lacks {part}");
    }
    assert!(!set.contains("Secure"), "not configured for HTTPS: {set}");
    let cookie = set.split(';').next().unwrap().to_string();
    let page = get_with_cookie(&app, "/admin", &cookie).await;
    assert_eq!(page.status(), StatusCode::OK);
    let html = page.text().await.unwrap();
    let csrf = attr_after(&html, "name=\"csrf\"", "value")
        .unwrap()
        .to_string();
    assert_eq!(csrf.len(), 64);

    // Logout needs the CSRF token too.
    let r = post_with_cookie(&app, "/admin/logout", &cookie, &[]).await;
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    assert_eq!(
        get_with_cookie(&app, "/admin", &cookie).await.status(),
        StatusCode::OK
    );
    let r = post_with_cookie(&app, "/admin/logout", &cookie, &[("csrf", &csrf)]).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        get_with_cookie(&app, "/admin", &cookie).await.status(),
        StatusCode::UNAUTHORIZED
    );
    let actions: Vec<(String,)> = sqlx::query_as("SELECT action FROM audit_log ORDER BY id")
        .fetch_all(&app.state.pool)
        .await
        .unwrap();
    assert_eq!(
        actions.into_iter().map(|a| a.0).collect::<Vec<_>>(),
        ["login", "logout"]
    );
    app.stop().await;
}

#[tokio::test]
async fn an_expired_session_is_refused() {
    let app = spawn_app().await;
    let cookie = log_in(&app).await;
    sqlx::query("UPDATE admin_sessions SET expires_at = 0")
        .execute(&app.state.writer)
        .await
        .unwrap();
    assert_eq!(
        get_with_cookie(&app, "/admin", &cookie).await.status(),
        StatusCode::UNAUTHORIZED
    );
    app.stop().await;
}

#[tokio::test]
async fn failed_attempts_are_limited_per_address_even_for_the_right_token_afterwards() {
    let app = spawn_app().await;
    for _ in 0..10 {
        let r = app
            .post("/admin/login", &[("token", "not-the-token-at-all")])
            .await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    }
    let r = app.post("/admin/login", &[("token", ADMIN_TOKEN)]).await;
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers().get("retry-after").is_some());
    let r = app.admin_get("/admin/api/stats").await;
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    app.stop().await;
}

#[tokio::test]
async fn a_state_change_without_this_sessions_csrf_token_is_refused_and_changes_nothing() {
    let app = spawn_app().await;
    let cookie = log_in(&app).await;
    let other = log_in(&app).await;
    let html = get_with_cookie(&app, "/admin", &other)
        .await
        .text()
        .await
        .unwrap();
    let others_csrf = attr_after(&html, "name=\"csrf\"", "value")
        .unwrap()
        .to_string();
    let audit = audit_rows(&app).await;
    for form in [
        vec![],
        vec![("csrf", "")],
        vec![("csrf", others_csrf.as_str())],
    ] {
        let r = post_with_cookie(&app, "/admin/pause", &cookie, &form).await;
        assert_eq!(r.status(), StatusCode::FORBIDDEN, "{form:?}");
    }
    assert!(
        !store::arrivals_paused(&app.state.pool, &app.config.study.id)
            .await
            .unwrap()
    );
    assert_eq!(audit_rows(&app).await, audit);
    app.stop().await;
}

#[tokio::test]
async fn pausing_turns_new_arrivals_away_politely_while_participants_in_progress_continue() {
    let app = spawn_app().await;
    let started = app.enter_mturk("W-BEFORE", "A-BEFORE", false).await;
    app.answer_current_step(&started).await.unwrap();
    let cookie = log_in(&app).await;
    let html = get_with_cookie(&app, "/admin", &cookie)
        .await
        .text()
        .await
        .unwrap();
    let csrf = attr_after(&html, "name=\"csrf\"", "value")
        .unwrap()
        .to_string();
    let r = post_with_cookie(
        &app,
        "/admin/pause",
        &cookie,
        &[("csrf", &csrf), ("reason", "checking the sandbox data")],
    )
    .await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let before = app.counts().await;
    let r = app
        .client
        .get(app.url("/"))
        .query(&[
            ("assignmentId", "A-NEW"),
            ("hitId", "H"),
            ("workerId", "W-NEW"),
            ("turkSubmitTo", "https://www.mturk.com"),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    let page = r.text().await.unwrap();
    assert!(
        page.contains("not accepting participants right now"),
        "{page}"
    );
    assert_eq!(app.counts().await.participants, before.participants);
    // The one who had started resumes (same assignment) and finishes.
    let again = app.enter_mturk("W-BEFORE", "A-BEFORE", false).await;
    assert_eq!(again, started);
    app.complete_journey(&started).await;
    let entry: (String, String, String) =
        sqlx::query_as("SELECT actor, action, reason FROM audit_log WHERE action = 'pause'")
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
    assert!(entry.0.starts_with("session:"));
    assert_eq!(entry.2, "checking the sandbox data");
    // Resume, by bearer token (scripts need no CSRF token).
    let r = app
        .client
        .post(app.url("/admin/resume"))
        .bearer_auth(ADMIN_TOKEN)
        .form(&[("reason", "done")])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    app.enter_mturk("W-NEW", "A-NEW", false).await;
    app.stop().await;
}

#[tokio::test]
async fn excluding_by_hand_is_audited_keeps_the_answers_and_leaves_the_balance() {
    let app = spawn_app().await;
    let path = app.enter_mturk("W-X", "A-X", false).await;
    app.complete_journey(&path).await;
    let p = app.participant(&path).await;
    let answers_before = app.counts().await;
    let post = |path: String, form: Vec<(&'static str, &'static str)>| {
        let app = &app;
        async move {
            app.client
                .post(app.url(&path))
                .bearer_auth(ADMIN_TOKEN)
                .form(&form)
                .send()
                .await
                .unwrap()
        }
    };
    // A reason is required; an unknown participant is a 404; nothing changes.
    let r = post(format!("/admin/participants/{}/exclude", p.id), vec![]).await;
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    assert!(r.text().await.unwrap().to_lowercase().contains("reason"));
    let r = post(
        "/admin/participants/999999/exclude".into(),
        vec![("reason", "x")],
    )
    .await;
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    let r = post(
        "/admin/participants/abc/exclude".into(),
        vec![("reason", "x")],
    )
    .await;
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    assert_eq!(audit_rows(&app).await, 0);

    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
    let live = &stats["modes"][0];
    assert_eq!(live["mode"], "live", "live comes first");
    assert_eq!(live["totals"]["valid"], 1);

    let r = post(
        format!("/admin/participants/{}/exclude", p.id),
        vec![("reason", "answered in 40 s")],
    )
    .await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
    let live = &stats["modes"][0];
    assert_eq!(
        (
            live["totals"]["valid"].clone(),
            live["totals"]["excluded"].clone()
        ),
        (0.into(), 1.into())
    );
    assert_eq!(live["analysis"]["participants"], 0);
    let page = app
        .admin_get(&format!("/admin/participants/{}", p.id))
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains("excluded by hand: answered in 40 s"));
    // Answers untouched; the audit log has who, when, why.
    let after = app.counts().await;
    assert_eq!(
        (
            after.test_answers,
            after.training_views,
            after.control_answers
        ),
        (
            answers_before.test_answers,
            answers_before.training_views,
            answers_before.control_answers
        )
    );
    let r = post(
        format!("/admin/participants/{}/include", p.id),
        vec![("reason", "mistake")],
    )
    .await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let log: Vec<(String, String, Option<i64>, String)> =
        sqlx::query_as("SELECT actor, action, participant_id, reason FROM audit_log ORDER BY id")
            .fetch_all(&app.state.pool)
            .await
            .unwrap();
    assert_eq!(
        log,
        vec![
            (
                "bearer".into(),
                "exclude".into(),
                Some(p.id),
                "answered in 40 s".into()
            ),
            (
                "bearer".into(),
                "include".into(),
                Some(p.id),
                "mistake".into()
            ),
        ]
    );
    // The audit log cannot be rewritten.
    assert!(
        sqlx::query("DELETE FROM audit_log")
            .execute(&app.state.writer)
            .await
            .is_err()
    );
    app.stop().await;
}

#[tokio::test]
async fn the_participant_page_replays_what_they_saw_in_the_order_they_saw_it() {
    let app = spawn_app().await;
    let path = app.enter_prolific("P-REPLAY", "S1").await;
    app.complete_journey(&path).await;
    let p = app.participant(&path).await;
    let page = app
        .admin_get(&format!("/admin/participants/{}", p.id))
        .await;
    assert_eq!(page.status(), StatusCode::OK);
    let html = page.text().await.unwrap();
    let training = app.training_len(p.condition.name());
    assert_eq!(
        html.matches("<svg class=\"scene\"").count(),
        training + 6 * 4
    );
    assert_eq!(html.matches("<strong>chosen</strong>").count(), 6);
    let answers = store::test_answers_of(&app.state.pool, p.id).await.unwrap();
    for (k, a) in answers.iter().enumerate() {
        let heading = format!(
            "Question {} (plan question {}, environment {}",
            k + 1,
            a.question_index,
            a.environment_id
        );
        assert!(html.contains(&heading), "{heading}");
    }
    assert!(html.contains("merge-or-forward (passed)"));
    assert!(html.contains("36 / female"));
    assert_eq!(
        app.admin_get("/admin/participants/424242").await.status(),
        StatusCode::NOT_FOUND
    );
    app.stop().await;
}

#[tokio::test]
async fn the_dashboard_counts_each_mode_apart_and_filters_its_list() {
    let app = spawn_app().await;
    app.complete_journey(&app.enter_direct().await).await;
    app.enter_mturk("W-S", "A-S", true).await;
    let html = app
        .admin_get("/admin?mode=debug")
        .await
        .text()
        .await
        .unwrap();
    assert!(html.contains("data-stat=\"debug.total.completed\">1<"));
    assert!(html.contains("data-stat=\"sandbox.total.in_progress\">1<"));
    assert!(html.contains("data-stat=\"live.total.assigned\">0<"));
    assert!(html.contains("Participants (debug; 1 match)"));
    let html = app
        .admin_get("/admin?mode=sandbox&status=completed")
        .await
        .text()
        .await
        .unwrap();
    assert!(html.contains("Participants (sandbox; 0 match)"));
    for bad in [
        "/admin?mode=prod",
        "/admin?status=lost",
        "/admin?page=-1",
        "/admin?condition=x",
    ] {
        let r = app.admin_get(bad).await;
        assert_eq!(r.status(), StatusCode::BAD_REQUEST, "{bad}");
    }
    app.stop().await;
}

#[tokio::test]
async fn the_apis_describe_the_model_the_conditions_and_any_trajectory() {
    let app = spawn_app().await;
    let model: serde_json::Value = app.admin_json("/admin/api/model").await;
    let n = model["hypotheses"].as_array().unwrap().len();
    assert_eq!(n, 81);
    assert_eq!(model["environments"], 21216);
    let conditions: serde_json::Value = app.admin_json("/admin/api/conditions").await;
    assert_eq!(conditions["conditions"].as_array().unwrap().len(), 9);
    assert_eq!(conditions["questions"].as_array().unwrap().len(), 6);
    let env = conditions["conditions"][0]["examples"][0]["environment_id"]
        .as_u64()
        .unwrap();
    let t: serde_json::Value = app
        .admin_json(&format!(
            "/admin/api/environments/{env}/trajectory?hypothesis=3"
        ))
        .await;
    assert_eq!(t["hypothesis"], 3);
    assert_eq!(t["states"].as_array().unwrap().len(), 51);
    assert!(t["reward"].as_f64().unwrap().is_finite());
    let r = app
        .admin_get(&format!(
            "/admin/api/environments/{env}/trajectory?hypothesis={n}"
        ))
        .await;
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    assert!(
        r.text()
            .await
            .unwrap()
            .to_lowercase()
            .contains("hypothesis")
    );
    let r = app.admin_get("/admin/api/environments/1/trajectory").await;
    assert_eq!(
        r.status(),
        StatusCode::NOT_FOUND,
        "1 is not in the reduced grid"
    );
    let r = app
        .admin_get("/admin/api/environments/99999/trajectory")
        .await;
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    app.stop().await;
}

#[tokio::test]
async fn the_live_analysis_summarises_the_valid_participants_and_shows_its_plots() {
    let app = spawn_app().await;
    for i in 0..12 {
        let p = app
            .enter_mturk(&format!("W-AN{i}"), &format!("A-AN{i}"), false)
            .await;
        app.complete_journey(&p).await;
    }
    let stats: serde_json::Value = app.admin_json("/admin/api/stats").await;
    let live = crate::helpers::mode_stats(&stats, "live");
    let analysis = &live["analysis"];
    assert_eq!(analysis["participants"], 12);
    assert_eq!(analysis["answers"], 72);
    // Each condition's mean is the mean of its participants' totals.
    let rows = store::response_rows(
        &app.state.pool,
        &app.config.study.id,
        store::RowsOf::Mode(exemplar::study::Mode::Live),
    )
    .await
    .unwrap();
    for c in analysis["conditions"].as_array().unwrap() {
        let name = c["condition"].as_str().unwrap();
        let mut totals: std::collections::BTreeMap<i64, i64> = Default::default();
        for r in rows.iter().filter(|r| r.condition.name() == name) {
            *totals.entry(r.participant_id).or_default() += if r.correct {
                r.confidence
            } else {
                -r.confidence
            };
        }
        assert_eq!(c["n"].as_u64().unwrap() as usize, totals.len(), "{name}");
        if !totals.is_empty() {
            let mean = totals.values().sum::<i64>() as f64 / totals.len() as f64;
            assert!(
                (c["score"]["mean"].as_f64().unwrap() - mean).abs() < 1e-12,
                "{name}"
            );
        } else {
            assert!(c["score"]["mean"]["not_computable"].is_string());
        }
    }
    assert_eq!(analysis["comparisons"].as_array().unwrap().len(), 4);
    assert!(
        analysis["caution"]
            .as_str()
            .unwrap()
            .contains("inflates the false-positive rate")
    );
    assert_eq!(analysis["planner"]["sample_size"]["n_per_group"], 64);

    let html = app
        .admin_get("/admin?effect=0.8&power=0.9")
        .await
        .text()
        .await
        .unwrap();
    assert!(html.contains("id=\"peeking\""));
    assert!(html.contains("id=\"per-condition\""));
    assert!(
        html.matches("class=\"plot\"").count() >= 4,
        "the four plots inline"
    );
    assert!(html.contains("class=\"plot\""));
    assert!(
        html.contains("<strong>34</strong> valid participants per condition"),
        "d = 0.8, power 0.9"
    );
    for bad in [
        "/admin?effect=0",
        "/admin?alpha=0.7",
        "/admin?power=2",
        "/admin/api/stats?effect=abc",
    ] {
        let r = app.admin_get(bad).await;
        assert_eq!(r.status(), StatusCode::BAD_REQUEST, "{bad}");
    }
    for plot in ["confidence", "strategies", "helpful", "arrivals"] {
        let r = app
            .admin_get(&format!("/admin/plots/{plot}.svg?mode=live"))
            .await;
        assert_eq!(r.status(), StatusCode::OK, "{plot}");
        assert_eq!(r.headers()["content-type"], "image/svg+xml");
        assert!(r.text().await.unwrap().starts_with("<svg"));
    }
    assert_eq!(
        app.admin_get("/admin/plots/pie.svg").await.status(),
        StatusCode::NOT_FOUND
    );
    app.stop().await;
}

async fn session_view(app: &TestApp, path: &str) -> serde_json::Value {
    let token = path.trim_start_matches("/s/");
    let r = app.admin_get(&format!("/admin/api/sessions/{token}")).await;
    assert_eq!(r.status(), StatusCode::OK);
    r.json().await.unwrap()
}

#[tokio::test]
async fn the_session_view_shows_the_options_in_the_order_the_test_page_offers_them() {
    let app = spawn_app().await;
    let path = app.enter_direct().await;
    let p = app.participant(&path).await;
    let v = session_view(&app, &path).await;
    assert_eq!(v["participant_id"], p.id);
    assert_eq!(v["condition"], p.condition.name());
    assert_eq!(v["mode"], "debug");
    assert_eq!(v["step"], "consent");
    let ready = app.state.ready().unwrap();
    let training: Vec<EnvId> = serde_json::from_value(v["training"].clone()).unwrap();
    assert_eq!(training, ready.plan.training_of(p.condition));
    assert_eq!(v["questions"].as_array().unwrap().len(), 6);
    // Walk to the first test question.
    while session_view(&app, &path).await["step"] != "test" {
        app.answer_current_step(&path).await.unwrap();
    }
    let mut tested = 0;
    let mut told_apart = 0;
    loop {
        let v = session_view(&app, &path).await;
        if v["step"] != "test" {
            break;
        }
        let html = app.page(&path).await;
        let action = helpers_form_action(&html);
        let k: usize = action.rsplit('/').next().unwrap().parse().unwrap();
        let q = &v["questions"][k];
        assert_eq!(q["position"], k);
        let env = EnvId(q["environment_id"].as_u64().unwrap() as usize);
        let shown: [HypIndex; 4] = serde_json::from_value(q["shown"].clone()).unwrap();
        let question = ready
            .plan
            .questions
            .iter()
            .find(|pq| pq.environment_id == env)
            .expect("a plan question");
        let mut a = shown;
        let mut b = question.options;
        a.sort_unstable();
        b.sort_unstable();
        assert_eq!(a, b, "shown is a permutation of the question's options");
        // The page's option at displayed position j (element optionA..D)
        // is the scene of hypothesis shown[j], and of no other option (the
        // stand-in plan's options may draw alike to the rendered precision:
        // those cannot be told apart, by the page or by a participant).
        for (j, letter) in ['A', 'B', 'C', 'D'].into_iter().enumerate() {
            let id = format!("option{letter}");
            let own = ready.scene(&id, env, shown[j]).unwrap().text.clone();
            assert!(html.contains(&own), "question {k}, option {letter}");
            for (i, &h) in shown.iter().enumerate() {
                let other = ready.scene(&id, env, h).unwrap().text.clone();
                if i != j && other != own {
                    told_apart += 1;
                    assert!(
                        !html.contains(&other),
                        "question {k}, option {letter} shows hypothesis {h}"
                    );
                }
            }
        }
        // Choosing displayed position 2 stores hypothesis shown[2]; the view
        // of the answered question keeps the same order (now the stored one).
        let form = exemplar_form(&html);
        let r = app
            .post(
                &action,
                &[("nonce", &form), ("choice", "2"), ("confidence", "3")],
            )
            .await;
        assert_eq!(r.status(), StatusCode::SEE_OTHER);
        let stored = store::test_answer_at(&app.state.pool, p.id, k)
            .await
            .unwrap()
            .unwrap();
        assert_eq!(stored.chosen_hypothesis, shown[2].as_i64());
        assert_eq!(
            session_view(&app, &path).await["questions"][k]["shown"],
            q["shown"]
        );
        tested += 1;
    }
    assert_eq!(tested, 6);
    assert!(told_apart >= 6 * 6, "most options draw apart: {told_apart}");
    assert_eq!(session_view(&app, &path).await["step"], "control");

    for bad in ["ffffffffffffffffffffffffffffffff", "not-a-token"] {
        let r = app.admin_get(&format!("/admin/api/sessions/{bad}")).await;
        assert_eq!(r.status(), StatusCode::NOT_FOUND, "{bad}");
        assert!(r.text().await.unwrap().contains(bad));
    }
    app.stop().await;
}

fn helpers_form_action(html: &str) -> String {
    crate::helpers::page_form(html).unwrap().action
}

fn exemplar_form(html: &str) -> String {
    crate::helpers::page_form(html).unwrap().nonce
}

#[tokio::test]
async fn the_pilot_predicts_every_condition_under_every_model_with_choice_distributions() {
    let app = spawn_app().await;
    let before = app.admin_get("/admin").await.text().await.unwrap();
    assert!(
        before.contains("id=\"pilot-note\""),
        "the dashboard says where the pilot is"
    );
    let r = app.admin_get("/admin/api/pilot").await;
    assert_eq!(r.status(), StatusCode::OK);
    let pilot: serde_json::Value = r.json().await.unwrap();
    let ready = app.state.ready().unwrap();
    let models = pilot["models"].as_array().unwrap();
    let kinds: Vec<&str> = models.iter().map(|m| m["kind"].as_str().unwrap()).collect();
    assert_eq!(
        kinds,
        [
            "exact",
            "det-reward",
            "det-euclid",
            "strategy",
            "prob-reward",
            "prob-euclid"
        ]
    );
    assert!(models[0]["parameter"].is_null());
    assert!(models[1]["parameter"].as_f64().unwrap() > 0.0);
    let conditions = pilot["conditions"].as_array().unwrap();
    assert_eq!(conditions.len(), 9);
    for c in conditions {
        let condition: exemplar::study::Condition =
            c["condition"].as_str().unwrap().parse().unwrap();
        let training: Vec<EnvId> = serde_json::from_value(c["training"].clone()).unwrap();
        assert_eq!(training, ready.plan.training_of(condition));
        let by_model = c["by_model"].as_array().unwrap();
        assert_eq!(by_model.len(), 6);
        for m in by_model {
            let questions = m["questions"].as_array().unwrap();
            assert_eq!(questions.len(), ready.plan.questions.len());
            let mut p_correct = 0.0;
            let mut score = 0.0;
            for (q, plan_q) in questions.iter().zip(&ready.plan.questions) {
                assert_eq!(q["environment_id"], plan_q.environment_id.0);
                let options: [HypIndex; 4] = serde_json::from_value(q["options"].clone()).unwrap();
                assert_eq!(options, plan_q.options, "the plan's canonical order");
                assert_eq!(q["correct"], plan_q.correct);
                let choice: [f64; 4] = serde_json::from_value(q["choice"].clone()).unwrap();
                let sum: f64 = choice.iter().sum();
                assert!(
                    (sum - 1.0).abs() < 1e-9,
                    "{} {}: {choice:?}",
                    c["condition"],
                    m["model"]
                );
                assert!(choice.iter().all(|p| (0.0..=1.0 + 1e-12).contains(p)));
                let confidence: [u8; 4] = serde_json::from_value(q["confidence"].clone()).unwrap();
                let mut expected = 0.0;
                for j in 0..4 {
                    assert!((1..=5).contains(&confidence[j]));
                    let sign = if j == plan_q.correct { 1.0 } else { -1.0 };
                    expected += choice[j] * sign * f64::from(confidence[j]);
                }
                assert!((q["expected_score"].as_f64().unwrap() - expected).abs() < 1e-9);
                p_correct += choice[plan_q.correct];
                score += expected;
            }
            let n = questions.len() as f64;
            assert!((m["expected_accuracy"].as_f64().unwrap() - p_correct / n).abs() < 1e-9);
            assert!((m["expected_score"].as_f64().unwrap() - score).abs() < 1e-9);
        }
    }
    // Computed once: a second request answers the same, from the cache.
    assert!(app.state.pilot_if_computed().is_some());
    let again: serde_json::Value = app.admin_json("/admin/api/pilot").await;
    assert_eq!(again, pilot);
    // The dashboard now shows each condition's prediction beside its data.
    let html = app.admin_get("/admin").await.text().await.unwrap();
    let exact = pilot["conditions"][0]["by_model"][0]["expected_accuracy"]
        .as_f64()
        .unwrap();
    assert!(
        html.contains(&format!("data-pilot-accuracy=\"exact\">{exact:.3}<")),
        "exact's own model is exact IRL"
    );
    let random = conditions
        .iter()
        .find(|c| c["condition"] == "random")
        .unwrap();
    let noise_star = random["by_model"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["model"] == "det-euclid")
        .unwrap();
    assert!(html.contains(&format!(
        "data-pilot-score=\"random\">{:.2}<",
        noise_star["expected_score"].as_f64().unwrap()
    )));
    app.stop().await;
}
