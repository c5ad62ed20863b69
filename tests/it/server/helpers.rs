//! `spawn_app()`: the real application on port 0 with a fresh temporary
//! database, over a reduced domain computed once per test binary.

use std::sync::{Arc, OnceLock};

use exemplar::config::Config;
use exemplar::driving::env::{EnvId, N_ENVIRONMENTS};
use exemplar::driving::library::{Domain, PrecomputeSettings, precompute};
use exemplar::store::{self, TableCounts};
use exemplar::study::Condition;
use exemplar::study::plan::StudyPlan;
use exemplar::web::{AppState, Application, Preparation, Ready};
use reqwest::StatusCode;
use tokio::sync::oneshot;

static DOMAIN: OnceLock<Arc<Domain>> = OnceLock::new();

/// The admin token of test servers.
pub const ADMIN_TOKEN: &str = "test-admin-token-0123456789";

/// 24 environments spread over the grid (both goals, every lane), with the
/// 81-hypothesis Θ: seconds to compute.
pub fn domain() -> Arc<Domain> {
    DOMAIN
        .get_or_init(|| Arc::new(precompute(&reduced_settings())))
        .clone()
}

pub async fn ready() -> Ready {
    let domain = tokio::task::spawn_blocking(domain).await.unwrap();
    let plan = StudyPlan::for_tests(&domain);
    tokio::task::spawn_blocking(move || Ready::new(domain, plan))
        .await
        .unwrap()
        .expect("every scene of the stand-in plan renders")
}

pub struct TestApp {
    pub address: String,
    pub client: reqwest::Client,
    pub state: AppState,
    pub config: Config,
    _dir: tempfile::TempDir,
    shutdown: Option<oneshot::Sender<()>>,
    server: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}, true).await
}

/// `configure` adjusts the configuration; `prepared` false leaves the server
/// unready until the test calls `state.set_ready`.
pub async fn spawn_app_with(configure: impl FnOnce(&mut Config), prepared: bool) -> TestApp {
    let preparation = if prepared {
        Preparation::Given(Box::new(ready().await))
    } else {
        Preparation::Later
    };
    spawn_app_preparing(configure, preparation).await
}

/// The reduced grid of [`domain`], as precompute settings.
pub fn reduced_settings() -> PrecomputeSettings {
    PrecomputeSettings {
        theta_half_width: 1,
        environments: Some(EnvId::every(N_ENVIRONMENTS / 24 + 1)),
        ..Default::default()
    }
}

pub async fn spawn_app_preparing(
    configure: impl FnOnce(&mut Config),
    preparation: Preparation,
) -> TestApp {
    let time = Arc::new(exemplar::store::clock::SystemTime::new());
    spawn_app_timed(configure, preparation, time).await
}

/// [`spawn_app_preparing`] with the server's clock reading `time` (a
/// test's `ManualTime`).
pub async fn spawn_app_timed(
    configure: impl FnOnce(&mut Config),
    preparation: Preparation,
    time: Arc<dyn exemplar::store::clock::TimeSource>,
) -> TestApp {
    let dir = tempfile::tempdir().unwrap();
    let mut config = Config {
        bind: "127.0.0.1:0".into(),
        db: dir.path().join("exemplar.db"),
        cache_dir: dir.path().join("cache"),
        ..Config::default()
    };
    config.admin.token = Some(ADMIN_TOKEN.into());
    // Every simulated participant arrives from 127.0.0.1.
    config.server.arrivals_per_minute_per_address = 1_000_000;
    configure(&mut config);
    let app = Application::build_with_time(config.clone(), preparation, time)
        .await
        .unwrap();
    let address = format!("http://{}", app.address());
    let state = app.state();
    let (tx, rx) = oneshot::channel::<()>();
    let server = tokio::spawn(app.run_until(async {
        let _ = rx.await;
    }));
    TestApp {
        address,
        client: reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap(),
        state,
        config,
        _dir: dir,
        shutdown: Some(tx),
        server: Some(server),
    }
}

/// The fields of the one form on a page.
#[derive(Debug, Clone)]
pub struct PageForm {
    pub action: String,
    pub nonce: String,
}

pub fn attr_after<'a>(html: &'a str, marker: &str, attr: &str) -> Option<&'a str> {
    let at = html.find(marker)?;
    let rest = &html[at..];
    let start = rest.find(&format!("{attr}=\""))? + attr.len() + 2;
    let end = rest[start..].find('"')?;
    Some(&rest[start..start + end])
}

pub fn page_form(html: &str) -> Option<PageForm> {
    Some(PageForm {
        action: attr_after(html, "<form method=\"post\"", "action")?.to_string(),
        nonce: attr_after(html, "name=\"nonce\"", "value")?.to_string(),
    })
}

impl TestApp {
    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.address, path)
    }

    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.unwrap()
    }

    pub async fn post(&self, path: &str, form: &[(&str, &str)]) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .form(form)
            .send()
            .await
            .unwrap()
    }

    /// A GET with the admin bearer token.
    pub async fn admin_get(&self, path: &str) -> reqwest::Response {
        self.client
            .get(self.url(path))
            .bearer_auth(ADMIN_TOKEN)
            .send()
            .await
            .unwrap()
    }

    /// An admin GET's body as JSON, whatever its status.
    pub async fn admin_json(&self, path: &str) -> serde_json::Value {
        self.admin_get(path).await.json().await.unwrap()
    }

    pub async fn counts(&self) -> TableCounts {
        store::table_counts(&self.state.pool).await.unwrap()
    }

    /// Arrives from MTurk; returns the participant's path (`/s/{token}`).
    pub async fn enter_mturk(&self, worker: &str, assignment: &str, sandbox: bool) -> String {
        let host = if sandbox {
            "https://workersandbox.mturk.com"
        } else {
            "https://www.mturk.com"
        };
        let r = self
            .client
            .get(self.url("/"))
            .query(&[
                ("assignmentId", assignment),
                ("hitId", "HIT1"),
                ("workerId", worker),
                ("turkSubmitTo", host),
            ])
            .send()
            .await
            .unwrap();
        assert_eq!(
            r.status(),
            StatusCode::SEE_OTHER,
            "{}",
            r.text().await.unwrap()
        );
        location(&r)
    }

    pub async fn enter_prolific(&self, pid: &str, session: &str) -> String {
        let r = self
            .client
            .get(self.url("/"))
            .query(&[
                ("PROLIFIC_PID", pid),
                ("STUDY_ID", "STUDY1"),
                ("SESSION_ID", session),
            ])
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), StatusCode::SEE_OTHER);
        location(&r)
    }

    pub async fn enter_direct(&self) -> String {
        let r = self.get("/?direct=1").await;
        assert_eq!(r.status(), StatusCode::SEE_OTHER);
        location(&r)
    }

    /// The current page of a participant.
    pub async fn page(&self, path: &str) -> String {
        let r = self.get(path).await;
        assert_eq!(r.status(), StatusCode::OK);
        r.text().await.unwrap()
    }

    /// Answers the current step as a person would; returns the step's action
    /// path, or None when the participant is done.
    pub async fn answer_current_step(&self, path: &str) -> Option<String> {
        let html = self.page(path).await;
        if html.contains("id=\"completion-code\"") {
            return None;
        }
        let form = page_form(&html).expect("a step page has a form");
        let fields = answer_fields(&form.action);
        let mut body: Vec<(&str, &str)> = vec![("nonce", &form.nonce)];
        body.extend(fields.iter().map(|(k, v)| (*k, *v)));
        let r = self.post(&form.action, &body).await;
        assert_eq!(
            r.status(),
            StatusCode::SEE_OTHER,
            "{}: {}",
            form.action,
            r.text().await.unwrap()
        );
        Some(form.action)
    }

    /// Takes the whole journey; returns the completion page.
    pub async fn complete_journey(&self, path: &str) -> String {
        for _ in 0..100 {
            if self.answer_current_step(path).await.is_none() {
                return self.page(path).await;
            }
        }
        panic!("the journey did not end");
    }

    pub async fn participant(&self, path: &str) -> store::Participant {
        let token = path.trim_start_matches("/s/");
        store::participant_by_token(&self.state.pool, token)
            .await
            .unwrap()
            .expect("participant exists")
    }

    pub fn training_len(&self, condition: &str) -> usize {
        let c: Condition = condition.parse().unwrap();
        self.state.ready().ok().unwrap().plan.training_of(c).len()
    }

    pub async fn stop(mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(server) = self.server.take() {
            server.await.unwrap().unwrap();
        }
    }
}

/// What a person fills in for the step whose form posts to `action`.
pub fn answer_fields(action: &str) -> Vec<(&'static str, &'static str)> {
    if action.ends_with("/consent") {
        vec![("agree", "yes")]
    } else if action.contains("/training/") {
        vec![("replays", "1")]
    } else if action.contains("/test/") {
        vec![("choice", "0"), ("confidence", "4")]
    } else if action.ends_with("/control") {
        vec![("choice", "merge-or-forward")]
    } else if action.ends_with("/about-you") {
        vec![("age", "36"), ("gender", "female")]
    } else {
        vec![]
    }
}

pub fn location(r: &reqwest::Response) -> String {
    r.headers()
        .get("location")
        .expect("a redirect has a location")
        .to_str()
        .unwrap()
        .to_string()
}

/// One mode's entry (`live`, `sandbox`, `debug`) of `/admin/api/stats`.
pub fn mode_stats<'a>(stats: &'a serde_json::Value, mode: &str) -> &'a serde_json::Value {
    stats["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["mode"] == mode)
        .unwrap()
}

/// A CSV export's rows, each a map from column to value.
pub type Table = Vec<std::collections::HashMap<String, String>>;

/// A CSV export: its header and its rows.
pub fn parse_csv(text: &str) -> (Vec<String>, Table) {
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let headers: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| {
            headers
                .iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect();
    (headers, rows)
}
