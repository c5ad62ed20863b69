//! The study server's HTTP side: shared state, the route table, start-up and
//! graceful shutdown. Handlers live in the submodules and stay thin: parse,
//! call `study` or `store`, render.

pub mod admin;
mod assets;
mod entry;
pub mod error;
mod extract;
mod participant;
pub mod plots;
pub mod svg;
mod templates;
pub mod tokens;

use std::collections::HashMap;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};

use anyhow::Context;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use axum::routing::{get, post};
use axum::{Json, Router, middleware};
use sqlx::SqlitePool;
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::trace::{DefaultOnFailure, TraceLayer};

use crate::config::Config;
use crate::driving::dynamics::rollout;
use crate::driving::env::Environment;
use crate::driving::library::{Domain, PrecomputeSettings};
use crate::study::plan::StudyPlan;
use crate::study::snapshot::PlanSnapshot;
use error::WebError;
use tokens::Keys;

/// Largest request body accepted (a form is well under 1 KiB).
pub const BODY_LIMIT: usize = 16 * 1024;

/// The pages may be framed by MTurk's worker sites only.
pub const FRAME_ANCESTORS: &str = "frame-ancestors 'self' https://www.mturk.com https://worker.mturk.com https://workersandbox.mturk.com";

/// What becomes available once start-up work is done.
pub struct Ready {
    pub domain: Arc<Domain>,
    pub plan: StudyPlan,
    /// The plan written down for the data (stored at installation).
    pub snapshot: PlanSnapshot,
    /// Its id in `plan_snapshots` (set when installed).
    pub plan_id: i64,
    /// Every scene the plan can show, rendered once: (element id,
    /// environment id, hypothesis) → SVG.
    scenes: HashMap<(String, usize, usize), String>,
}

impl Ready {
    /// Renders every scene of the plan: each training example (θ*'s
    /// trajectory), and each test option under each of the four letters.
    pub fn new(domain: Arc<Domain>, plan: StudyPlan) -> Ready {
        Ready::with_domain_key(domain, plan, None)
    }

    /// As [`Ready::new`], recording the domain's cache key in the snapshot.
    pub fn with_domain_key(
        domain: Arc<Domain>,
        plan: StudyPlan,
        domain_key: Option<String>,
    ) -> Ready {
        let snapshot = PlanSnapshot::new(&domain, &plan, domain_key);
        let mut ready = Ready {
            domain,
            plan,
            snapshot,
            plan_id: 0,
            scenes: HashMap::new(),
        };
        let star = ready.domain.hypotheses.star;
        let mut wanted: Vec<(String, usize, usize)> = Vec::new();
        for &e in ready.plan.training.values().flatten() {
            wanted.push((TRAINING_SCENE.to_string(), e, star));
        }
        for q in &ready.plan.questions {
            for &h in &q.options {
                for letter in OPTION_LETTERS {
                    wanted.push((option_scene_id(letter), q.environment_id, h));
                }
            }
        }
        let mut scenes = HashMap::new();
        for key in wanted {
            match ready.render_scene(&key.0, key.1, key.2) {
                Ok(svg) => {
                    scenes.insert(key, svg);
                }
                Err(e) => tracing::error!("rendering scene {key:?} at start-up: {e:#}"),
            }
        }
        ready.scenes = scenes;
        ready
    }

    /// The SVG of hypothesis `h`'s optimal trajectory in environment `env_id`.
    pub fn scene(&self, id: &str, env_id: usize, h: usize) -> anyhow::Result<String> {
        match self.scenes.get(&(id.to_string(), env_id, h)) {
            Some(svg) => Ok(svg.clone()),
            None => self.render_scene(id, env_id, h),
        }
    }

    /// Renders hypothesis `h`'s optimum in environment `env_id` afresh, as
    /// element `id` (ids must be unique on a page: the replay refers to them).
    pub fn render_scene(&self, id: &str, env_id: usize, h: usize) -> anyhow::Result<String> {
        let i = self
            .domain
            .index_of(env_id)
            .ok_or_else(|| anyhow::anyhow!("environment {env_id} is not in the domain"))?;
        let env = Environment::from_id(env_id)?;
        let states = rollout(&self.domain.optimum(i, h).controls);
        let label = match id.strip_prefix("option") {
            Some(letter) => format!("option {letter}"),
            None => "the self-driving car's trajectory".to_string(),
        };
        Ok(svg::trajectory_svg(id, &env, &states, &label))
    }
}

/// Element id of the training scene.
pub const TRAINING_SCENE: &str = "example";
/// Letters of the four options, in the order shown.
pub const OPTION_LETTERS: [char; 4] = ['A', 'B', 'C', 'D'];

pub fn option_scene_id(letter: char) -> String {
    format!("option{letter}")
}

pub struct Inner {
    /// Readers (WAL snapshots, many connections).
    pub pool: SqlitePool,
    /// The one writing connection (see `store::Pools`).
    pub writer: SqlitePool,
    pub config: Config,
    pub keys: Keys,
    /// The admin side's credentials, sessions' settings and login limiter.
    pub admin: admin::AdminAuth,
    ready: OnceLock<Ready>,
}

#[derive(Clone)]
pub struct AppState(Arc<Inner>);

impl std::ops::Deref for AppState {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

impl AppState {
    pub fn ready(&self) -> Result<&Ready, WebError> {
        self.0.ready.get().ok_or(WebError::NotReady)
    }
    pub fn pools(&self) -> crate::store::Pools {
        crate::store::Pools {
            read: self.pool.clone(),
            write: self.writer.clone(),
        }
    }
    pub fn is_ready(&self) -> bool {
        self.0.ready.get().is_some()
    }
    /// Installs the domain and plan after checking the plan against them;
    /// the plan's snapshot is stored first, so that every participant
    /// assigned under it can point at it.
    pub async fn set_ready(&self, mut ready: Ready) -> anyhow::Result<()> {
        ready
            .plan
            .validate(&ready.domain, &self.config.study.active_conditions)
            .context("the study plan does not fit the domain")?;
        ready.plan_id =
            crate::store::save_plan_snapshot(&self.writer, &ready.snapshot, crate::store::now_ms())
                .await
                .context("storing the plan snapshot")?;
        self.0
            .ready
            .set(ready)
            .map_err(|_| anyhow::anyhow!("the server was already ready"))
    }
}

/// The route table.
pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(entry::enter))
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/static/app.css", get(assets::css))
        .route("/static/app.js", get(assets::js))
        .route("/s/{token}", get(participant::show_current_step))
        .route("/s/{token}/consent", post(participant::record_consent))
        .route(
            "/s/{token}/instructions",
            post(participant::record_instructions_read),
        )
        .route(
            "/s/{token}/training/{k}",
            post(participant::record_training_viewed),
        )
        .route("/s/{token}/test/{k}", post(participant::record_test_answer))
        .route(
            "/s/{token}/control",
            post(participant::record_control_answer),
        )
        .route(
            "/s/{token}/about-you",
            post(participant::record_demographics),
        )
        .nest("/admin", admin::router(state.clone()))
        .route("/static/admin.css", get(assets::admin_css))
        .route("/static/admin.js", get(assets::admin_js))
        .fallback(error::not_found)
        .method_not_allowed_fallback(error::wrong_method)
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(middleware::from_fn(error::negotiate_errors))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(FRAME_ANCESTORS),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::REFERRER_POLICY,
            // The session token is in the URL: never send it elsewhere.
            HeaderValue::from_static("no-referrer"),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::CACHE_CONTROL,
            HeaderValue::from_static("no-store"),
        ))
        // 5xx causes are logged by WebError itself; a 503 from /readyz
        // during start-up is expected, not a failure worth an error line.
        .layer(
            TraceLayer::new_for_http()
                .on_failure(DefaultOnFailure::new().level(tracing::Level::DEBUG)),
        )
        .with_state(state)
}

async fn healthz() -> &'static str {
    "ok"
}

async fn readyz(State(state): State<AppState>) -> impl IntoResponse {
    match state.ready() {
        Ok(r) => (
            StatusCode::OK,
            Json(serde_json::json!({
                "ready": true,
                "environments": r.domain.env_ids.len(),
                "hypotheses": r.domain.hypotheses.len(),
                "questions": r.plan.questions.len(),
            })),
        ),
        Err(_) => (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(serde_json::json!({ "ready": false })),
        ),
    }
}

/// Builds the study plan from the domain, in the start-up thread.
pub type PlanBuilder = Box<dyn FnOnce(&Domain) -> anyhow::Result<StudyPlan> + Send>;

/// How the domain and plan are obtained.
pub enum Preparation {
    /// Already at hand (tests).
    Given(Ready),
    /// Someone else will call [`AppState::set_ready`] (tests of start-up).
    Later,
    /// Precompute (from the cache when valid) in the background, then build
    /// the plan with `plan` (teaching's selection connects here).
    Precompute {
        settings: PrecomputeSettings,
        use_cache: bool,
        plan: PlanBuilder,
    },
}

/// A bound, not yet running server: the same for production and tests.
pub struct Application {
    listener: tokio::net::TcpListener,
    state: AppState,
    addr: SocketAddr,
}

impl Application {
    /// Opens the database, binds the address, and starts the preparation
    /// (in the background, so that `/healthz` answers at once).
    pub async fn build(config: Config, preparation: Preparation) -> anyhow::Result<Application> {
        let pools = crate::store::connect(&config.db).await?;
        let key = crate::config::load_or_create_key(&config.worker_key_path())?;
        let admin = admin::AdminAuth::from_config(&config)?;
        let listener = tokio::net::TcpListener::bind(&config.bind)
            .await
            .with_context(|| format!("binding {}", config.bind))?;
        let addr = listener.local_addr()?;
        let state = AppState(Arc::new(Inner {
            pool: pools.read,
            writer: pools.write,
            keys: Keys::new(&key),
            admin,
            config,
            ready: OnceLock::new(),
        }));
        match preparation {
            Preparation::Given(ready) => state.set_ready(ready).await?,
            Preparation::Later => {}
            Preparation::Precompute {
                settings,
                use_cache,
                plan,
            } => {
                let state = state.clone();
                tokio::spawn(async move {
                    let dir = state.config.cache_dir.clone();
                    let result = tokio::task::spawn_blocking(move || {
                        let domain_key = hex::encode(crate::driving::cache::key(&settings));
                        let (domain, report) =
                            crate::driving::cache::load_or_compute(&dir, &settings, use_cache);
                        tracing::info!(
                            cache_used = report.cache_used,
                            seconds = report.seconds,
                            environments = domain.env_ids.len(),
                            "domain ready"
                        );
                        let plan = plan(&domain).context("building the study plan")?;
                        anyhow::Ok(Ready::with_domain_key(
                            Arc::new(domain),
                            plan,
                            Some(domain_key),
                        ))
                    })
                    .await;
                    let installed = match result.map_err(anyhow::Error::from).and_then(|r| r) {
                        Ok(ready) => state.set_ready(ready).await,
                        Err(e) => Err(e),
                    };
                    match installed {
                        Ok(()) => tracing::info!("ready: serving the study"),
                        Err(e) => tracing::error!("start-up failed, staying unready: {e:#}"),
                    }
                });
            }
        }
        Ok(Application {
            listener,
            state,
            addr,
        })
    }

    pub fn address(&self) -> SocketAddr {
        self.addr
    }

    pub fn state(&self) -> AppState {
        self.state.clone()
    }

    /// Serves until `shutdown` resolves; in-flight requests finish, then the
    /// database pool closes.
    pub async fn run_until(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<()> {
        let pools = self.state.pools();
        tracing::info!("listening on http://{}", self.addr);
        // The peer's address reaches the handlers (the admin login limiter).
        let app = router(self.state).into_make_service_with_connect_info::<SocketAddr>();
        axum::serve(self.listener, app)
            .with_graceful_shutdown(shutdown)
            .await
            .context("serving HTTP")?;
        pools.close().await;
        tracing::info!("stopped; the database is closed");
        Ok(())
    }
}
