//! The exports: every CSV parsed back and compared with the database; the
//! codebook against the headers; filters; the bundle; the offline export.

use exemplar::store;
use exemplar::study::scoring::ParticipantScore;
use exemplar::web::admin::export::{APPROVAL_FILES, FILES};
use reqwest::StatusCode;

use crate::helpers::{Table, TestApp, answer_fields, page_form, parse_csv as parse, spawn_app};

async fn fetch(app: &TestApp, path: &str) -> (Vec<String>, Table) {
    let r = app.admin_get(path).await;
    assert_eq!(r.status(), StatusCode::OK, "{path}");
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    parse(&r.text().await.unwrap())
}

/// Takes the journey answering the control question wrong.
async fn journey_failing_control(app: &TestApp, path: &str) {
    for _ in 0..100 {
        let html = app.page(path).await;
        if html.contains("id=\"completion-code\"") {
            return;
        }
        let form = page_form(&html).unwrap();
        let mut body: Vec<(&str, &str)> = vec![("nonce", &form.nonce)];
        if form.action.ends_with("/control") {
            body.push(("choice", "fast-or-slow"));
        } else {
            body.extend(answer_fields(&form.action));
        }
        let r = app.post(&form.action, &body).await;
        assert_eq!(r.status(), StatusCode::SEE_OTHER);
    }
}

#[tokio::test]
async fn an_export_with_no_data_is_its_header_alone() {
    let app = spawn_app().await;
    for (file, columns) in FILES {
        let (headers, rows) = fetch(&app, &format!("/admin/export/{file}")).await;
        assert_eq!(headers, columns.iter().map(|c| c.name).collect::<Vec<_>>());
        assert!(rows.is_empty());
    }
    app.stop().await;
}

#[tokio::test]
async fn every_export_parses_back_to_what_the_database_holds() {
    let app = spawn_app().await;
    let mut paths = Vec::new();
    for i in 0..3 {
        let p = app
            .enter_mturk(&format!("W{i}"), &format!("-A{i}"), false)
            .await;
        app.complete_journey(&p).await;
        paths.push(p);
    }
    let failing = app.enter_prolific("P-FAIL", "S-FAIL").await;
    journey_failing_control(&app, &failing).await;
    let half = app.enter_mturk("W-HALF", "A-HALF", false).await;
    for _ in 0..4 {
        app.answer_current_step(&half).await;
    }
    app.complete_journey(&app.enter_direct().await).await;

    // participants.csv: one row per live participant, scores from the answers.
    let (_, people) = fetch(&app, "/admin/export/participants.csv").await;
    assert_eq!(people.len(), 5, "live only by default");
    for row in &people {
        let id: i64 = row["participant_id"].parse().unwrap();
        let answers = store::test_answers_of(&app.state.pool, id).await.unwrap();
        let score = ParticipantScore::of(answers.iter().map(|a| (a.correct, a.confidence as u8)));
        assert_eq!(row["answered"], score.answered.to_string());
        assert_eq!(row["total_score"], score.total.to_string());
        assert_eq!(row["mode"], "live");
        let worker = sqlx::query_as::<_, (Option<String>,)>(
            "SELECT worker_hash FROM participants WHERE id = ?",
        )
        .bind(id)
        .fetch_one(&app.state.pool)
        .await
        .unwrap()
        .0;
        assert_eq!(Some(row["worker_id_hash"].clone()), worker);
    }
    let by_platform = |p: &str| people.iter().filter(|r| r["platform"] == p).count();
    assert_eq!((by_platform("mturk"), by_platform("prolific")), (4, 1));
    let fail = people.iter().find(|r| r["platform"] == "prolific").unwrap();
    assert_eq!(
        (
            fail["excluded"].as_str(),
            fail["exclusion"].as_str(),
            fail["control_answer"].as_str(),
            fail["control_passed"].as_str()
        ),
        ("1", "control_failed", "fast-or-slow", "0")
    );
    // A cell a spreadsheet would run is neutralised.
    assert!(people.iter().any(|r| r["assignment_id"] == "'-A0"));
    let partial = people
        .iter()
        .find(|r| r["assignment_id"] == "A-HALF")
        .unwrap();
    assert_eq!(
        (partial["status"].as_str(), partial["completed_at"].as_str()),
        ("in_progress", "")
    );

    // responses.csv: one row per stored live answer, each field as stored.
    let (_, responses) = fetch(&app, "/admin/export/responses.csv").await;
    let stored = store::response_rows(
        &app.state.pool,
        &app.config.study.id,
        store::RowsOf::Mode(exemplar::study::Mode::Live),
    )
    .await
    .unwrap();
    assert_eq!(responses.len(), stored.len());
    assert_eq!(responses.len(), 4 * 6);
    for (row, a) in responses.iter().zip(&stored) {
        assert_eq!(row["participant_id"], a.participant_id.to_string());
        assert_eq!(row["position"], (a.position + 1).to_string());
        assert_eq!(row["question_index"], a.question_index.to_string());
        assert_eq!(row["environment_id"], a.environment_id.to_string());
        assert_eq!(row["chosen_hypothesis"], a.chosen_hypothesis.to_string());
        assert_eq!(row["correct"], if a.correct { "1" } else { "0" });
        let order = a.option_order.0;
        assert_eq!(
            row["option_hypotheses"],
            order
                .iter()
                .map(|h| h.to_string())
                .collect::<Vec<_>>()
                .join(";")
        );
        assert_eq!(
            row["choice"],
            ["A", "B", "C", "D"][a.choice_position as usize]
        );
        let s = if a.correct {
            a.confidence
        } else {
            -a.confidence
        };
        assert_eq!(row["confidence_score"], s.to_string());
        assert!(!row["theta_star_strategy"].is_empty());
        assert_eq!(row["option_strategies"].split(';').count(), 4);
        assert!(row["helpful_environments"].parse::<i64>().is_ok());
    }

    // training.csv: one row per example seen.
    let (_, training) = fetch(&app, "/admin/export/training.csv").await;
    let (n,): (i64,) = sqlx::query_as(
        "SELECT COUNT(*) FROM training_views t JOIN participants p ON p.id = t.participant_id WHERE p.mode = 'live'",
    )
    .fetch_one(&app.state.pool)
    .await
    .unwrap();
    assert_eq!(training.len() as i64, n);
    assert!(training.iter().all(|r| !r["strategy"].is_empty()));

    // Filters: all modes; excluded omitted.
    let (_, all) = fetch(&app, "/admin/export/participants.csv?mode=all").await;
    assert_eq!(all.len(), 6);
    let (_, valid) = fetch(&app, "/admin/export/participants.csv?excluded=omit").await;
    assert_eq!(valid.len(), 4);
    let (_, valid_responses) = fetch(&app, "/admin/export/responses.csv?excluded=omit").await;
    assert_eq!(valid_responses.len(), 3 * 6);
    let before = app.counts().await;
    let r = app
        .admin_get("/admin/export/responses.csv?mode=everything")
        .await;
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    assert!(r.text().await.unwrap().to_lowercase().contains("mode"));
    assert_eq!(app.counts().await, before);
    app.stop().await;
}

#[tokio::test]
async fn the_codebook_describes_every_column_of_every_file() {
    let app = spawn_app().await;
    let (headers, rows) = fetch(&app, "/admin/export/codebook.csv").await;
    assert_eq!(
        headers,
        [
            "file",
            "column",
            "type",
            "unit",
            "meaning",
            "allowed_values"
        ]
    );
    // The approval files' columns are described too.
    for (file, columns) in APPROVAL_FILES {
        let described: Vec<&str> = rows
            .iter()
            .filter(|r| r["file"] == file)
            .map(|r| r["column"].as_str())
            .collect();
        assert_eq!(
            described,
            columns.iter().map(|c| c.name).collect::<Vec<_>>()
        );
    }
    let conditions = rows
        .iter()
        .find(|r| r["file"] == "participants.csv" && r["column"] == "condition")
        .unwrap();
    assert!(
        conditions["allowed_values"].contains("det-euclid (")
            && conditions["allowed_values"].contains("noise*")
    );
    assert!(
        rows.iter().all(|r| !r["meaning"].contains("DESIGN")),
        "no text cites the design notes"
    );
    for (file, columns) in FILES {
        let described: Vec<&str> = rows
            .iter()
            .filter(|r| r["file"] == file)
            .map(|r| r["column"].as_str())
            .collect();
        let (header, _) = fetch(&app, &format!("/admin/export/{file}")).await;
        assert_eq!(described, header, "{file}");
        assert_eq!(columns.len(), header.len());
    }
    app.stop().await;
}

#[tokio::test]
async fn the_bundle_and_the_offline_export_hold_the_same_files() {
    let app = spawn_app().await;
    app.complete_journey(&app.enter_mturk("W-B", "A-B", false).await)
        .await;
    let r = app.admin_get("/admin/export/bundle.zip").await;
    assert_eq!(r.status(), StatusCode::OK);
    let bytes = r.bytes().await.unwrap();
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes.to_vec())).unwrap();
    let mut names: Vec<String> = (0..zip.len())
        .map(|i| zip.by_index(i).unwrap().name().to_string())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "codebook.csv",
            "mturk-approvals.csv",
            "mturk-approvals.sh",
            "participants.csv",
            "prolific-actions.sh",
            "prolific-approvals.csv",
            "prolific-approve.json",
            "responses.csv",
            "study.json",
            "training.csv"
        ]
    );
    let mut responses = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("responses.csv").unwrap(), &mut responses)
        .unwrap();
    assert_eq!(parse(&responses).1.len(), 6);
    let mut study = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("study.json").unwrap(), &mut study).unwrap();
    let study: serde_json::Value = serde_json::from_str(&study).unwrap();
    assert_eq!(study["study_id"], app.config.study.id.as_str());
    assert_eq!(study["plans"].as_array().unwrap().len(), 1);
    assert_eq!(
        study["plans"][0]["plan"]["questions"]
            .as_array()
            .unwrap()
            .len(),
        6
    );
    assert!(study["model"]["hypotheses"].is_array());

    // The offline export, from the database file, while the server runs.
    let out = tempfile::tempdir().unwrap();
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["export", "--json", "--db"])
        .arg(&app.config.db)
        .arg("--out")
        .arg(out.path())
        .status()
        .unwrap();
    assert!(status.success());
    let offline = std::fs::read_to_string(out.path().join("responses.csv")).unwrap();
    assert_eq!(offline, responses);
    // The approval files too (the same decisions; the scripts' first lines
    // say when they were written).
    let mut online = String::new();
    std::io::Read::read_to_string(
        &mut zip.by_name("mturk-approvals.csv").unwrap(),
        &mut online,
    )
    .unwrap();
    assert_eq!(
        std::fs::read_to_string(out.path().join("mturk-approvals.csv")).unwrap(),
        online
    );
    assert_eq!(parse(&online).1.len(), 1);
    assert!(out.path().join("bundle.zip").is_file());
    let r = std::process::Command::new(env!("CARGO_BIN_EXE_exemplar"))
        .args(["export", "--mode", "prod", "--db"])
        .arg(&app.config.db)
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--mode"));
    app.stop().await;
}
