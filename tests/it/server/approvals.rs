//! Checking codes and approving workers: the completion code in the exports
//! and on the participant's page, the search by code or id, and the
//! platforms' approval files parsed back and compared with the database.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::Read;

use exemplar::store;
use reqwest::StatusCode;

use crate::helpers::{
    ADMIN_TOKEN, TestApp, answer_fields, page_form, parse_csv as parse, spawn_app,
};

/// Takes the journey giving `control` as the control answer.
async fn journey_answering_control(app: &TestApp, path: &str, control: &str) {
    for _ in 0..100 {
        let html = app.page(path).await;
        if html.contains("id=\"completion-code\"") {
            return;
        }
        let form = page_form(&html).unwrap();
        let mut body: Vec<(&str, &str)> = vec![("nonce", &form.nonce)];
        if form.action.ends_with("/control") {
            body.push(("choice", control));
        } else {
            body.extend(answer_fields(&form.action));
        }
        assert_eq!(
            app.post(&form.action, &body).await.status(),
            StatusCode::SEE_OTHER
        );
    }
    panic!("the journey did not end");
}

async fn post_admin(app: &TestApp, path: &str, form: &[(&str, &str)]) -> reqwest::Response {
    app.client
        .post(app.url(path))
        .bearer_auth(ADMIN_TOKEN)
        .form(form)
        .send()
        .await
        .unwrap()
}

/// The files of the bundle of `query`, by name.
async fn bundle(app: &TestApp, query: &str) -> BTreeMap<String, String> {
    let r = app
        .admin_get(&format!("/admin/export/bundle.zip{query}"))
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let bytes = r.bytes().await.unwrap().to_vec();
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).unwrap();
    (0..zip.len())
        .map(|i| {
            let mut f = zip.by_index(i).unwrap();
            let mut text = String::new();
            f.read_to_string(&mut text).unwrap();
            (f.name().to_string(), text)
        })
        .collect()
}

/// The single-quoted word after `flag` in a script line.
fn quoted_after<'a>(line: &'a str, flag: &str) -> Option<&'a str> {
    let rest = &line[line.find(flag)? + flag.len()..];
    let rest = rest.trim_start().strip_prefix('\'')?;
    Some(&rest[..rest.find('\'')?])
}

/// Every kind of participant an approval file has to tell apart.
struct Cast {
    valid: String,
    failed: String,
    excluded: String,
    unfinished: String,
    sandbox: String,
    prolific_valid: String,
    prolific_failed: String,
    prolific_active: String,
    prolific_gone: String,
}

async fn cast(app: &TestApp) -> Cast {
    let valid = app.enter_mturk("W-OK", "A-OK", false).await;
    app.complete_journey(&valid).await;
    let failed = app.enter_mturk("W-FAIL", "A-FAIL", false).await;
    journey_answering_control(app, &failed, "follow-or-overtake").await;
    let excluded = app.enter_mturk("W-EXCL", "A-EXCL", false).await;
    app.complete_journey(&excluded).await;
    let id = app.participant(&excluded).await.id;
    let r = post_admin(
        app,
        &format!("/admin/participants/{id}/exclude"),
        &[("reason", "same answers as participant 1, 20 s apart")],
    )
    .await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let unfinished = app.enter_mturk("W-HALF", "A-HALF", false).await;
    app.answer_current_step(&unfinished).await;
    let sandbox = app.enter_mturk("W-SBX", "A-SBX", true).await;
    app.complete_journey(&sandbox).await;
    let prolific_valid = app.enter_prolific("P-OK", "S-OK").await;
    app.complete_journey(&prolific_valid).await;
    let prolific_failed = app.enter_prolific("P-FAIL", "S-FAIL").await;
    journey_answering_control(app, &prolific_failed, "fast-or-slow").await;
    let prolific_active = app.enter_prolific("P-ACT", "S-ACT").await;
    app.answer_current_step(&prolific_active).await;
    let prolific_gone = app.enter_prolific("P-GONE", "S-GONE").await;
    app.answer_current_step(&prolific_gone).await;
    // Gone for a day: past any in-progress cutoff.
    let gone = app.participant(&prolific_gone).await.id;
    sqlx::query("UPDATE participants SET last_active_at = last_active_at - 86400000 WHERE id = ?")
        .bind(gone)
        .execute(&app.state.writer)
        .await
        .unwrap();
    app.complete_journey(&app.enter_direct().await).await;
    Cast {
        valid,
        failed,
        excluded,
        unfinished,
        sandbox,
        prolific_valid,
        prolific_failed,
        prolific_active,
        prolific_gone,
    }
}

#[tokio::test]
async fn the_approval_files_parse_back_to_the_rule_applied_to_the_database() {
    let app = spawn_app().await;
    let c = cast(&app).await;
    let files = bundle(&app, "?mode=all").await;
    for name in [
        "mturk-approvals.csv",
        "mturk-approvals.sh",
        "prolific-approvals.csv",
        "prolific-approve.json",
        "prolific-actions.sh",
    ] {
        assert!(files.contains_key(name), "{name} in {:?}", files.keys());
    }

    // MTurk: every assignment that reached the completion page, with the
    // decision the database's facts call for.
    let (headers, mturk) = parse(&files["mturk-approvals.csv"]);
    assert_eq!(
        &headers[..4],
        ["AssignmentId", "HITId", "Approve", "Reject"]
    );
    let by_assignment: HashMap<&str, &HashMap<String, String>> = mturk
        .iter()
        .map(|r| (r["AssignmentId"].as_str(), r))
        .collect();
    assert_eq!(
        by_assignment.keys().copied().collect::<BTreeSet<_>>(),
        BTreeSet::from(["A-OK", "A-FAIL", "A-EXCL", "A-SBX"]),
        "the unfinished assignment was never submitted"
    );
    for (path, decision) in [
        (&c.valid, "approve"),
        (&c.failed, "reject"),
        (&c.excluded, "review"),
        (&c.sandbox, "approve"),
    ] {
        let p = app.participant(path).await;
        let row = by_assignment[p.assignment_id.as_deref().unwrap()];
        assert_eq!(row["HITId"], p.hit_id.clone().unwrap());
        assert_eq!(row["participant_id"], p.id.to_string());
        assert_eq!(row["mode"], p.mode.to_string());
        assert_eq!(row["decision"], decision, "{row:?}");
        let passed = p.control_passed == Some(true);
        assert_eq!(row["Approve"] == "x", decision == "approve", "{row:?}");
        assert_eq!(!row["Reject"].is_empty(), decision == "reject", "{row:?}");
        assert_eq!(passed, decision != "reject");
    }
    let reject = &by_assignment["A-FAIL"]["Reject"];
    assert!(
        reject.contains("Follow the gray car, or overtake it"),
        "{reject}"
    );
    assert!(by_assignment["A-EXCL"]["note"].contains("20 s apart"));
    assert!(
        !by_assignment["A-EXCL"]["Reject"].contains("20 s apart"),
        "the experimenter's note is not the worker's"
    );

    // The AWS CLI script says the same, the sandbox to its own endpoint.
    let script = &files["mturk-approvals.sh"];
    assert!(script.starts_with("#!/bin/sh\n"));
    let commands = |verb: &str| -> BTreeSet<String> {
        script
            .lines()
            .filter(|l| l.starts_with(&format!("aws mturk {verb} ")))
            .map(|l| quoted_after(l, "--assignment-id").unwrap().to_string())
            .collect()
    };
    assert_eq!(
        commands("approve-assignment"),
        BTreeSet::from(["A-OK".to_string(), "A-SBX".to_string()])
    );
    assert_eq!(
        commands("reject-assignment"),
        BTreeSet::from(["A-FAIL".to_string()])
    );
    let reject_line = script
        .lines()
        .find(|l| l.starts_with("aws mturk reject-assignment"))
        .unwrap();
    assert_eq!(
        quoted_after(reject_line, "--requester-feedback").map(|f| f.len() > 40),
        Some(true)
    );
    assert!(reject_line.contains("$LIVE"));
    assert!(
        script
            .lines()
            .any(|l| l.contains("'A-SBX'") && l.contains("$SANDBOX"))
    );
    assert!(script.contains("SANDBOX='--region us-east-1 --endpoint-url https://mturk-requester-sandbox.us-east-1.amazonaws.com'"));
    assert!(
        script
            .lines()
            .filter(|l| l.contains("'A-EXCL'"))
            .all(|l| l.starts_with('#'))
    );

    // Prolific: every submission with its action.
    let (_, prolific) = parse(&files["prolific-approvals.csv"]);
    let actions: BTreeMap<&str, (&str, &str)> = prolific
        .iter()
        .map(|r| {
            (
                r["submission_id"].as_str(),
                (r["action"].as_str(), r["reason"].as_str()),
            )
        })
        .collect();
    assert_eq!(actions.len(), 4);
    assert_eq!(actions["S-OK"].0, "approve");
    assert_eq!(actions["S-FAIL"].0, "request_return");
    assert!(actions["S-FAIL"].1.contains("as fast as possible"));
    assert_eq!(actions["S-ACT"].0, "review");
    assert_eq!(
        actions["S-GONE"],
        ("request_return", "Didn't finish the study")
    );
    for (path, session) in [
        (&c.prolific_valid, "S-OK"),
        (&c.prolific_failed, "S-FAIL"),
        (&c.prolific_active, "S-ACT"),
        (&c.prolific_gone, "S-GONE"),
    ] {
        let p = app.participant(path).await;
        assert_eq!(p.prolific_session_id.as_deref(), Some(session));
        let row = prolific
            .iter()
            .find(|r| r["submission_id"] == session)
            .unwrap();
        assert_eq!(row["study_id"], p.prolific_study_id.unwrap());
        assert_eq!(row["participant_id"], p.id.to_string());
    }
    let body: serde_json::Value = serde_json::from_str(&files["prolific-approve.json"]).unwrap();
    assert_eq!(body, serde_json::json!({ "submission_ids": ["S-OK"] }));
    let script = &files["prolific-actions.sh"];
    assert!(script.contains("--data @prolific-approve.json"));
    let returns: BTreeSet<&str> = script
        .lines()
        .filter(|l| l.contains("/request-return/"))
        .map(|l| quoted_after(l, "\"$API/submissions/\"").unwrap())
        .collect();
    assert_eq!(returns, BTreeSet::from(["S-FAIL", "S-GONE"]));

    // The default bundle is live only: the sandbox assignment is not in it.
    let live = bundle(&app, "").await;
    let (_, mturk_live) = parse(&live["mturk-approvals.csv"]);
    assert!(mturk_live.iter().all(|r| r["mode"] == "live"));
    assert_eq!(mturk_live.len(), 3);
    let half = app.participant(&c.unfinished).await;
    assert!(!by_assignment.contains_key(half.assignment_id.as_deref().unwrap()));
    app.stop().await;
}

#[tokio::test]
async fn completion_codes_are_exported_shown_and_found() {
    let app = spawn_app().await;
    let c = cast(&app).await;
    let valid = app.participant(&c.valid).await;
    let prolific = app.participant(&c.prolific_valid).await;

    // participants.csv: the code, valid and expired at the end.
    let r = app
        .admin_get("/admin/export/participants.csv?mode=all")
        .await;
    let (headers, rows) = parse(&r.text().await.unwrap());
    assert_eq!(
        headers[headers.len() - 3..],
        ["valid", "expired", "completion_code"]
    );
    for row in &rows {
        let id: i64 = row["participant_id"].parse().unwrap();
        let (code, platform, status, passed): (String, String, String, Option<bool>) =
            sqlx::query_as(
                "SELECT completion_code, platform, status, control_passed FROM participants WHERE id = ?",
            )
            .bind(id)
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
        let expected = if platform == "prolific" {
            ""
        } else {
            code.as_str()
        };
        assert_eq!(row["completion_code"], expected, "{row:?}");
        let valid = status == "completed" && passed == Some(true) && row["exclusion"] != "by_hand";
        assert_eq!(row["valid"], if valid { "1" } else { "0" }, "{row:?}");
    }
    let expired: Vec<&str> = rows
        .iter()
        .filter(|r| r["expired"] == "1")
        .map(|r| r["prolific_session_id"].as_str())
        .collect();
    assert_eq!(expired, ["S-GONE"]);

    // responses.csv: the option that was θ*'s, as shown.
    let r = app.admin_get("/admin/export/responses.csv?mode=all").await;
    let (_, responses) = parse(&r.text().await.unwrap());
    assert!(!responses.is_empty());
    for row in &responses {
        assert!(["A", "B", "C", "D"].contains(&row["correct_option"].as_str()));
        assert_eq!(
            row["correct"] == "1",
            row["choice"] == row["correct_option"],
            "{row:?}"
        );
    }

    // The participant's page shows the code and the step by name.
    let page = app
        .admin_get(&format!("/admin/participants/{}", valid.id))
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains(&valid.completion_code));
    assert!(page.contains("completed (done)"), "{page}");
    let page = app
        .admin_get(&format!("/admin/participants/{}", prolific.id))
        .await
        .text()
        .await
        .unwrap();
    assert!(page.contains("the study's Prolific code"));
    let list = app
        .admin_get("/admin?mode=live")
        .await
        .text()
        .await
        .unwrap();
    assert!(
        list.contains("<td>instructions</td>"),
        "the unfinished participant's step by name"
    );

    // The search: by code (in any case), assignment, session and worker id.
    let search = |q: String| {
        let app = &app;
        async move {
            let r = app
                .client
                .get(app.url("/admin/api/search"))
                .query(&[("q", q)])
                .bearer_auth(ADMIN_TOKEN)
                .header("accept", "application/json")
                .send()
                .await
                .unwrap();
            (r.status(), r.json::<serde_json::Value>().await.unwrap())
        }
    };
    for (q, id, matched) in [
        (valid.completion_code.clone(), valid.id, "completion code"),
        (
            valid.completion_code.to_lowercase(),
            valid.id,
            "completion code",
        ),
        ("A-OK".to_string(), valid.id, "MTurk assignment id"),
        ("W-OK".to_string(), valid.id, "MTurk worker id"),
        ("S-OK".to_string(), prolific.id, "Prolific session id"),
        ("P-OK".to_string(), prolific.id, "Prolific participant id"),
    ] {
        let (status, found) = search(q.clone()).await;
        assert_eq!(status, StatusCode::OK);
        let matches = found["matches"].as_array().unwrap();
        assert_eq!(matches.len(), 1, "{q}: {found}");
        assert_eq!(matches[0]["participant_id"], id, "{q}");
        assert_eq!(matches[0]["matched"], serde_json::json!([matched]), "{q}");
    }
    let (status, found) = search("NOSUCHCODE".into()).await;
    assert_eq!(status, StatusCode::OK, "no match is an empty result");
    assert_eq!(found["matches"], serde_json::json!([]));
    let (status, found) = search("x".repeat(201)).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert!(found.to_string().contains("q:"), "{found}");
    // On the dashboard.
    let html = app
        .admin_get(&format!("/admin?q={}", valid.completion_code))
        .await
        .text()
        .await
        .unwrap();
    assert!(html.contains(&format!("<a href=\"/admin/participants/{}\">", valid.id)));
    assert!(html.contains("id=\"search-result\""));
    let html = app.admin_get("/admin?q=NOSUCHCODE").await;
    assert_eq!(html.status(), StatusCode::OK);
    assert!(
        html.text()
            .await
            .unwrap()
            .contains("No participant of this study has")
    );
    app.stop().await;
}

#[tokio::test]
async fn pausing_arrivals_needs_a_reason_and_resuming_does_not() {
    let app = spawn_app().await;
    let r = post_admin(&app, "/admin/pause", &[("reason", "  ")]).await;
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    let body = r.text().await.unwrap();
    assert!(body.to_lowercase().contains("reason"), "{body}");
    assert!(
        !store::arrivals_paused(&app.state.pool, &app.config.study.id)
            .await
            .unwrap()
    );
    let r = post_admin(&app, "/admin/pause", &[("reason", "a bug in question 3")]).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert!(
        store::arrivals_paused(&app.state.pool, &app.config.study.id)
            .await
            .unwrap()
    );
    let html = app.admin_get("/admin").await.text().await.unwrap();
    assert!(html.contains("Reason (optional"), "resuming asks for none");
    let r = post_admin(&app, "/admin/resume", &[]).await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let html = app.admin_get("/admin").await.text().await.unwrap();
    assert!(
        html.contains("maxlength=\"500\" required"),
        "pausing asks for one"
    );
    app.stop().await;
}
