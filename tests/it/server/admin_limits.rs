//! The admin side nobody can lock or stall (issue 24): failed logins limited
//! per client network behind a trusted proxy, `/admin/api/*` refusals as
//! JSON whatever the client accepts, and the planner answering at once for
//! an effect too small for any study, the participants' own included.

use std::time::Duration;

use exemplar::study::Condition;
use reqwest::StatusCode;
use reqwest::header::{ACCEPT, CONTENT_TYPE, RETRY_AFTER, WWW_AUTHENTICATE};

use crate::helpers::{
    ADMIN_TOKEN, TestApp, answer_fields, location, page_form, spawn_app, spawn_app_with,
};

/// A client whose requests cannot hang the test: a regression to the
/// planner's old search would otherwise wait forever.
fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .timeout(Duration::from_secs(120))
        .build()
        .unwrap()
}

/// A bearer request to the stats API as a proxy forwards it: the client's
/// address last in `X-Forwarded-For`.
async fn stats_from(app: &TestApp, client_ip: &str, token: &str) -> reqwest::Response {
    client()
        .get(app.url("/admin/api/stats"))
        .bearer_auth(token)
        .header("x-forwarded-for", format!("10.1.2.3, {client_ip}"))
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn failures_from_one_forwarded_address_never_refuse_the_right_token_from_another() {
    let app = spawn_app_with(|c| c.server.trust_forwarded_for = true, true).await;
    let attacker = "203.0.113.7";
    let mut statuses = Vec::new();
    for _ in 0..12 {
        statuses.push(
            stats_from(&app, attacker, "wrong-token-0123456789")
                .await
                .status(),
        );
    }
    assert_eq!(
        statuses,
        [
            [StatusCode::UNAUTHORIZED; 10].as_slice(),
            &[StatusCode::TOO_MANY_REQUESTS; 2]
        ]
        .concat(),
        "ten failures, then the attacker's address is limited"
    );
    // The experimenter, from elsewhere: the right token is not refused.
    let r = stats_from(&app, "198.51.100.2", ADMIN_TOKEN).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert!(r.json::<serde_json::Value>().await.unwrap()["modes"].is_array());
    // The attacker's address, even with the right token, is refused: so
    // that guessing cannot go on.
    let r = stats_from(&app, attacker, ADMIN_TOKEN).await;
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    let wait: u64 = r.headers()[RETRY_AFTER].to_str().unwrap().parse().unwrap();
    assert!((1..=60).contains(&wait), "{wait}");

    // The login form counts the same way, per forwarded address.
    let login = |ip: &'static str, token: &'static str| {
        let url = app.url("/admin/login");
        async move {
            client()
                .post(url)
                .header("x-forwarded-for", ip)
                .form(&[("token", token)])
                .send()
                .await
                .unwrap()
                .status()
        }
    };
    for _ in 0..10 {
        assert_eq!(
            login("203.0.113.8", "wrong-token-0123456789").await,
            StatusCode::UNAUTHORIZED
        );
    }
    assert_eq!(
        login("203.0.113.8", ADMIN_TOKEN).await,
        StatusCode::TOO_MANY_REQUESTS
    );
    assert_eq!(
        login("198.51.100.3", ADMIN_TOKEN).await,
        StatusCode::SEE_OTHER
    );
    app.stop().await;
}

/// Without `trust_forwarded_for` the header is the client's to forge, so it
/// is ignored: every request counts against the connection's address.
#[tokio::test]
async fn forwarded_for_is_ignored_unless_the_proxy_is_trusted() {
    let app = spawn_app().await;
    for _ in 0..10 {
        let r = stats_from(&app, "203.0.113.7", "wrong-token-0123456789").await;
        assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    }
    let r = stats_from(&app, "198.51.100.2", ADMIN_TOKEN).await;
    assert_eq!(
        r.status(),
        StatusCode::TOO_MANY_REQUESTS,
        "both came from 127.0.0.1"
    );
    app.stop().await;
}

#[tokio::test]
async fn every_admin_api_refusal_is_json_whatever_the_client_accepts() {
    let app = spawn_app().await;
    let c = client();
    for accept in [None, Some("text/html"), Some("*/*")] {
        let get = |path: &str, token: Option<&str>| {
            let mut r = c.get(app.url(path));
            if let Some(t) = token {
                r = r.bearer_auth(t);
            }
            if let Some(a) = accept {
                r = r.header(ACCEPT, a);
            }
            r.send()
        };
        let cases: Vec<(reqwest::Response, StatusCode, &str)> = vec![
            (
                get("/admin/api/stats", None).await.unwrap(),
                StatusCode::UNAUTHORIZED,
                "authentication",
            ),
            (
                get("/admin/api/model", Some("wrong-token-0123456789"))
                    .await
                    .unwrap(),
                StatusCode::UNAUTHORIZED,
                "authentication",
            ),
            (
                get("/admin/api/nothing-here", Some(ADMIN_TOKEN))
                    .await
                    .unwrap(),
                StatusCode::NOT_FOUND,
                "no such admin page",
            ),
            (
                get(
                    "/admin/api/environments/99999/trajectory",
                    Some(ADMIN_TOKEN),
                )
                .await
                .unwrap(),
                StatusCode::NOT_FOUND,
                "99999",
            ),
            (
                get("/admin/api/stats?effect=abc", Some(ADMIN_TOKEN))
                    .await
                    .unwrap(),
                StatusCode::BAD_REQUEST,
                "effect",
            ),
            (
                get("/admin/api/stats?alpha=0.7", Some(ADMIN_TOKEN))
                    .await
                    .unwrap(),
                StatusCode::BAD_REQUEST,
                "alpha",
            ),
            (
                get("/admin/api/stats?power=1", Some(ADMIN_TOKEN))
                    .await
                    .unwrap(),
                StatusCode::BAD_REQUEST,
                "power",
            ),
            (
                c.post(app.url("/admin/api/stats"))
                    .bearer_auth(ADMIN_TOKEN)
                    .send()
                    .await
                    .unwrap(),
                StatusCode::METHOD_NOT_ALLOWED,
                "kind of request",
            ),
        ];
        for (r, status, names) in cases {
            let url = r.url().to_string();
            assert_eq!(r.status(), status, "{url} ({accept:?})");
            assert!(
                r.headers()[CONTENT_TYPE]
                    .to_str()
                    .unwrap()
                    .starts_with("application/json"),
                "{url} ({accept:?}): {:?}",
                r.headers()[CONTENT_TYPE]
            );
            if status == StatusCode::UNAUTHORIZED {
                assert_eq!(r.headers()[WWW_AUTHENTICATE], "Bearer");
            }
            let body: serde_json::Value = r.json().await.unwrap();
            assert_eq!(body["status"], status.as_u16(), "{url}: {body}");
            let error = body["error"].as_str().unwrap();
            assert!(error.contains(names), "{url}: {error}");
            assert!(body["how_to_continue"].is_string());
        }
    }
    // 429 too, with its Retry-After: 3 failures above, 7 more use up the
    // address's 10, the 8th is refused.
    let mut last = None;
    for _ in 0..8 {
        last = Some(
            c.get(app.url("/admin/api/stats"))
                .bearer_auth("wrong-token-0123456789")
                .send()
                .await
                .unwrap(),
        );
    }
    let r = last.unwrap();
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers().contains_key(RETRY_AFTER));
    assert!(
        r.headers()[CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("application/json")
    );
    let body: serde_json::Value = r.json().await.unwrap();
    assert_eq!(body["status"], 429);
    // A page outside the API keeps its HTML refusal.
    let r = c
        .get(app.url("/admin/participants/1"))
        .header(ACCEPT, "text/html")
        .send()
        .await
        .unwrap();
    assert!(
        r.headers()[CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/html")
    );
    app.stop().await;
}

fn live(stats: &serde_json::Value) -> &serde_json::Value {
    crate::helpers::mode_stats(stats, "live")
}

#[tokio::test]
async fn the_planner_answers_at_once_for_an_effect_too_small_for_any_study() {
    let app = spawn_app().await;
    let c = client();
    let stats = |q: &'static str| {
        c.get(app.url(&format!("/admin/api/stats?{q}")))
            .bearer_auth(ADMIN_TOKEN)
            .send()
    };
    let r = stats("effect=0.001").await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let v: serde_json::Value = r.json().await.unwrap();
    let planner = &live(&v)["analysis"]["planner"];
    assert_eq!(planner["input"]["effect_size"], 0.001);
    let size = &planner["sample_size"];
    assert_eq!(size["reason"], "effect_too_small", "{size}");
    assert_eq!(size["max_n"], 1e7);
    assert!(size["n_normal"].as_f64().unwrap() > 1.5e7, "{size}");
    assert!(
        size["not_computable"]
            .as_str()
            .unwrap()
            .contains("participants per condition")
    );
    // The smallest effect the fixtures cover is sized, exactly.
    let v: serde_json::Value = stats("effect=-0.002").await.unwrap().json().await.unwrap();
    let size = &live(&v)["analysis"]["planner"]["sample_size"];
    assert_eq!(size["n_per_group"], 3_924_432, "{size}");
    assert!(size["achieved_power"].as_f64().unwrap() >= 0.8);
    // The dashboard says it in words.
    let html = c
        .get(app.url("/admin?effect=0.001"))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(html.contains("any study here can reach"), "{html}");
    app.stop().await;
}

/// Takes the participant at `path` through the whole journey, their six
/// answers' confidence scores adding up to `total` (±30, ±10, 1 or 0),
/// passing the control question.
async fn journey_with_total(app: &TestApp, path: &str, total: i32) {
    let token = path.trim_start_matches("/s/").to_string();
    let star = app.state.ready().unwrap().domain.hypotheses.star;
    let base: Vec<(bool, &str)> = match total.abs() {
        30 => vec![(true, "5"); 6],
        10 => vec![
            (true, "5"),
            (true, "5"),
            (true, "1"),
            (false, "1"),
            (true, "1"),
            (false, "1"),
        ],
        1 => vec![
            (true, "2"),
            (false, "1"),
            (true, "1"),
            (false, "1"),
            (true, "1"),
            (false, "1"),
        ],
        0 => [(true, "1"), (false, "1")].repeat(3),
        other => panic!("no answers for {other}"),
    };
    let answers: Vec<(bool, &str)> = base
        .into_iter()
        .map(|(c, k)| (c == (total >= 0), k))
        .collect();
    for _ in 0..100 {
        let html = app.page(path).await;
        if html.contains("id=\"completion-code\"") {
            return;
        }
        let form = page_form(&html).expect("a step page has a form");
        let mut body: Vec<(String, String)> = vec![("nonce".into(), form.nonce.clone())];
        if let Some(k) = form.action.rsplit_once("/test/").map(|(_, k)| k) {
            let k: usize = k.parse().unwrap();
            let view: serde_json::Value = app
                .admin_json(&format!("/admin/api/sessions/{token}"))
                .await;
            let shown: Vec<usize> =
                serde_json::from_value(view["questions"][k]["shown"].clone()).unwrap();
            let (correct, confidence) = answers[k];
            let choice = shown
                .iter()
                .position(|&h| (h == star) == correct)
                .expect("θ*'s option and another are shown");
            body.push(("choice".into(), choice.to_string()));
            body.push(("confidence".into(), confidence.into()));
        } else {
            body.extend(
                answer_fields(&form.action)
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v.to_string())),
            );
        }
        let r = app
            .client
            .post(app.url(&form.action))
            .form(&body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::SEE_OTHER, "{}", form.action);
        assert_eq!(location(&r), *path);
    }
    panic!("the journey did not end");
}

/// The case: 13 valid participants whose condition means are 1/6
/// and 1/7 made the planner size their observed d for minutes, stalling
/// the server. Now the stats answer, the effect signed and reported too
/// small for any study.
#[tokio::test]
async fn participants_whose_means_nearly_agree_do_not_stall_the_planner() {
    let app = spawn_app_with(
        |c| c.study.active_conditions = vec![Condition::DetEuclid, Condition::Exact],
        true,
    )
    .await;
    let totals = [30, -30, 30, -30, 1, 0, 0];
    let mut taken = std::collections::BTreeMap::<Condition, usize>::new();
    for i in 0..13 {
        // A condition's k-th participant gets totals[k] (the server decides
        // the condition): 6 of them add up to 1, and 7 too.
        let path = app
            .enter_mturk(&format!("W{i}"), &format!("AW{i}"), false)
            .await;
        let c = app.participant(&path).await.condition;
        let k = taken.entry(c).or_default();
        let total = totals[*k];
        *k += 1;
        journey_with_total(&app, &path, total).await;
    }
    let v: serde_json::Value = client()
        .get(app.url("/admin/api/stats"))
        .bearer_auth(ADMIN_TOKEN)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let analysis = &live(&v)["analysis"];
    assert_eq!(analysis["participants"], 13);
    let mean = |c: &str| {
        analysis["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["condition"] == c)
            .unwrap()["score"]["mean"]
            .as_f64()
            .unwrap()
    };
    let (euclid, exact) = (mean("det-euclid"), mean("exact"));
    let mut pair = [euclid, exact];
    pair.sort_by(f64::total_cmp);
    assert!((pair[0] - 1.0 / 7.0).abs() < 1e-12 && (pair[1] - 1.0 / 6.0).abs() < 1e-12);
    let observed = &analysis["planner"]["observed"][0];
    assert_eq!(observed["a"], "det-euclid");
    assert_eq!(observed["b"], "exact");
    let d = observed["cohens_d"].as_f64().unwrap();
    assert_eq!(d > 0.0, euclid > exact, "signed, a − b: {d}");
    assert!(d.abs() < 0.001, "{d}");
    assert_eq!(observed["sample_size"]["reason"], "effect_too_small");
    app.stop().await;
}
