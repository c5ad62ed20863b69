//! The study server's HTTP side: shared state, the route table, start-up and
//! graceful shutdown. Handlers live in the submodules and stay thin: parse,
//! call `study` or `store`, render.

pub mod admin;
mod assets;
mod entry;
pub mod error;
mod extract;
pub mod faults;
pub mod gzip;
pub mod limits;
mod participant;
pub mod plots;
pub mod startup;
pub mod svg;
mod templates;
pub mod texts;
pub mod tokens;

use std::collections::HashMap;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};

use anyhow::Context;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderValue, StatusCode, header};
use axum::routing::{get, post};
use axum::{Router, middleware};
use sqlx::SqlitePool;
use std::time::Duration;
use tower::limit::ConcurrencyLimitLayer;
use tower_http::compression::CompressionLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::timeout::TimeoutLayer;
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

/// The content security policy of every page: only this server's own
/// scripts, styles and images, no plugins, no `<base>`, forms that post
/// here or to MTurk's submit hosts, framing by MTurk's worker sites only.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self' https://www.mturk.com https://workersandbox.mturk.com; frame-ancestors 'self' https://www.mturk.com https://worker.mturk.com https://workersandbox.mturk.com";

/// What becomes available once start-up work is done.
pub struct Ready {
    pub domain: Arc<Domain>,
    pub plan: StudyPlan,
    /// The plan written down for the data (stored at installation).
    pub snapshot: PlanSnapshot,
    /// Its id in `plan_snapshots` (set when installed).
    pub plan_id: i64,
    /// Every scene the plan can show, rendered and compressed once:
    /// (element id, environment id, hypothesis) → SVG.
    scenes: HashMap<(String, usize, usize), Arc<gzip::Piece>>,
    /// The frame of each test question's environment (fitted to its four
    /// options, shared by them) and of each training example's (fitted to
    /// θ*'s trajectory): environment id → frame.
    frames: HashMap<usize, svg::Frame>,
}

impl Ready {
    /// Renders every scene of the plan: each training example (θ*'s
    /// trajectory), and each test option under each of the four letters.
    /// The plan is checked against the domain first (its environments and
    /// hypotheses; which conditions run is checked at installation), and a
    /// scene that cannot be rendered, or framed with both cars in view, is
    /// an error naming the environment and hypothesis: the plan cannot be
    /// served.
    pub fn new(domain: Arc<Domain>, plan: StudyPlan) -> anyhow::Result<Ready> {
        Ready::with_domain_key(domain, plan, None)
    }

    /// As [`Ready::new`], recording the domain's cache key in the snapshot.
    pub fn with_domain_key(
        domain: Arc<Domain>,
        plan: StudyPlan,
        domain_key: Option<String>,
    ) -> anyhow::Result<Ready> {
        plan.validate(&domain, &[])
            .context("the plan does not fit the domain")?;
        let snapshot = PlanSnapshot::new(&domain, &plan, domain_key);
        let mut ready = Ready {
            domain,
            plan,
            snapshot,
            plan_id: 0,
            scenes: HashMap::new(),
            frames: HashMap::new(),
        };
        let star = ready.domain.hypotheses.star;
        let mut frames = HashMap::new();
        for q in &ready.plan.questions {
            let e = q.environment_id;
            let frame = ready.fit_frame(e, &q.options).with_context(|| {
                format!(
                    "framing test question of environment {e} with hypotheses {:?}",
                    q.options
                )
            })?;
            frames.insert(e, frame);
        }
        for &e in ready.plan.training.values().flatten() {
            if let std::collections::hash_map::Entry::Vacant(slot) = frames.entry(e) {
                let frame = ready.fit_frame(e, &[star]).with_context(|| {
                    format!("framing the training example of environment {e}, hypothesis {star}")
                })?;
                slot.insert(frame);
            }
        }
        ready.frames = frames;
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
            let svg = ready.render_scene(&key.0, key.1, key.2).with_context(|| {
                format!(
                    "rendering the plan's scene {} of environment {}, hypothesis {}",
                    key.0, key.1, key.2
                )
            })?;
            scenes.insert(key, Arc::new(gzip::Piece::new(svg)));
        }
        ready.scenes = scenes;
        Ok(ready)
    }

    /// The frame that keeps the other car and every one of `hypotheses`'
    /// optima in environment `env_id` in view.
    fn fit_frame(&self, env_id: usize, hypotheses: &[usize]) -> anyhow::Result<svg::Frame> {
        let i = self
            .domain
            .index_of(env_id)
            .ok_or_else(|| anyhow::anyhow!("environment {env_id} is not in the domain"))?;
        let env = Environment::from_id(env_id)?;
        let states: Vec<_> = hypotheses
            .iter()
            .map(|&h| rollout(&self.domain.optimum(i, h).controls))
            .collect();
        let refs: Vec<_> = states.iter().collect();
        Ok(svg::Frame::fit(&env.other_track(), &refs)?)
    }

    /// The frame scenes of environment `env_id` are shown in: the plan's
    /// (a test question's, shared by its options, or a training
    /// example's), else one fitted to hypothesis `h`'s optimum alone.
    pub fn frame(&self, env_id: usize, h: usize) -> anyhow::Result<svg::Frame> {
        match self.frames.get(&env_id) {
            Some(frame) => Ok(frame.clone()),
            None => self.fit_frame(env_id, &[h]),
        }
    }

    /// The SVG of hypothesis `h`'s optimal trajectory in environment
    /// `env_id`, with its compressed blocks (rendered now if the plan does
    /// not show it).
    pub fn scene(&self, id: &str, env_id: usize, h: usize) -> anyhow::Result<Arc<gzip::Piece>> {
        match self.scenes.get(&(id.to_string(), env_id, h)) {
            Some(scene) => Ok(scene.clone()),
            None => Ok(Arc::new(gzip::Piece::new(
                self.render_scene(id, env_id, h)?,
            ))),
        }
    }

    /// Renders hypothesis `h`'s optimum in environment `env_id` afresh, as
    /// element `id` (ids must be unique on a page: the replay refers to
    /// them), in the environment's frame ([`Ready::frame`]).
    pub fn render_scene(&self, id: &str, env_id: usize, h: usize) -> anyhow::Result<String> {
        let i = self
            .domain
            .index_of(env_id)
            .ok_or_else(|| anyhow::anyhow!("environment {env_id} is not in the domain"))?;
        let env = Environment::from_id(env_id)?;
        let states = rollout(&self.domain.optimum(i, h).controls);
        let frame = self.frame(env_id, h)?;
        // Options are "option{letter}" on the participant's pages and
        // "q{k}{letter}" on the admin's replay.
        let letter = id.chars().last().filter(|c| OPTION_LETTERS.contains(c));
        let what = match letter {
            Some(letter) if id.starts_with("option") || id.starts_with('q') => {
                format!("Option {letter}")
            }
            _ => "The self-driving car's drive".to_string(),
        };
        Ok(svg::trajectory_svg(
            id,
            &env,
            &states,
            &frame,
            &svg::describe(&env, &what),
        ))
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
    /// The participants' writes in group commits, and the participant
    /// cache they keep (`store::Writer`).
    pub writes: crate::store::Writer,
    pub config: Config,
    /// The study's texts from the configuration, rendered at start-up.
    pub texts: texts::StudyTexts,
    pub keys: Keys,
    /// The admin side's credentials, sessions' settings and login limiter.
    pub admin: admin::AdminAuth,
    /// Arrivals per address.
    pub arrivals: limits::ArrivalLimiter,
    /// Where the admin side's statistics and plots are computed.
    pub compute: admin::Compute,
    /// Every time the server stores or compares (`store::clock`).
    pub clock: crate::store::clock::Clock,
    ready: OnceLock<Ready>,
    /// The in-silico pilot of the served plan, computed on first use.
    pilot: tokio::sync::OnceCell<Arc<crate::teaching::Pilot>>,
    /// The admin side's fits of the user models, per mode.
    pub fits: admin::fit_view::FitCache,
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
    /// The pilot of the served plan: computed once (off the async threads)
    /// by the first caller, which the others wait for, then kept.
    pub async fn pilot(&self) -> Result<Arc<crate::teaching::Pilot>, WebError> {
        self.ready()?;
        let state = self.clone();
        self.0
            .pilot
            .get_or_try_init(|| async move {
                tokio::task::spawn_blocking(move || {
                    let ready = state.ready()?;
                    let t = std::time::Instant::now();
                    let teaching = state.config.teaching_config()?;
                    let pilot = ready
                        .plan
                        .pilot(&ready.domain, &teaching)
                        .context("computing the pilot of the served plan")?;
                    tracing::info!(seconds = t.elapsed().as_secs_f64(), "pilot computed");
                    Ok::<_, WebError>(Arc::new(pilot))
                })
                .await
                .map_err(anyhow::Error::from)?
            })
            .await
            .cloned()
    }
    /// The pilot if it has been computed already.
    pub fn pilot_if_computed(&self) -> Option<Arc<crate::teaching::Pilot>> {
        self.0.pilot.get().cloned()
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
            crate::store::save_plan_snapshot(&self.writer, &ready.snapshot, self.clock.now_ms())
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
    let limits = state.config.server.clone();
    Router::new()
        .route(
            "/",
            get(entry::enter).route_layer(middleware::from_fn_with_state(
                state.clone(),
                limits::limit_arrivals,
            )),
        )
        .route("/healthz", get(healthz))
        .route("/readyz", get(faults::readyz))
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
        // A panic in a handler is a bug, but its client still gets an
        // answer (the error page), not a dropped connection.
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            error::panicked,
        ))
        .layer(middleware::from_fn(error::negotiate_errors))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            faults::note_storage_faults,
        ))
        // Pages, scenes and exports compressed for clients that ask.
        .layer(CompressionLayer::new())
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            Duration::from_secs(limits.request_timeout_secs),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CONTENT_SECURITY_POLICY),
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
        // Every log line of a request carries its id (x-request-id, also
        // sent back to the client).
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|request: &axum::http::Request<_>| {
                    let id = request
                        .headers()
                        .get("x-request-id")
                        .and_then(|v| v.to_str().ok())
                        .unwrap_or("-");
                    tracing::info_span!("request", id = %id, method = %request.method(), uri = %request.uri().path())
                })
                .on_failure(DefaultOnFailure::new().level(tracing::Level::DEBUG)),
        )
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .layer(ConcurrencyLimitLayer::new(limits.max_concurrent_requests))
        .with_state(state)
}

async fn healthz() -> &'static str {
    "ok"
}

/// Builds the study plan from the domain, in the start-up thread.
pub type PlanBuilder = Box<dyn FnOnce(&Domain) -> anyhow::Result<StudyPlan> + Send>;

/// How the domain and plan are obtained.
pub enum Preparation {
    /// Already at hand (tests).
    Given(Box<Ready>),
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
    /// This server's claim on the database, until it stops.
    _lock: crate::store::DatabaseLock,
}

impl Application {
    /// Binds the address, takes the database's lock, opens the database,
    /// and starts the preparation (in the background, so that `/healthz`
    /// answers at once). Binding comes first, so that a busy port leaves no
    /// database, key or token file behind; the lock before the database, so
    /// that a second server on it stops before touching it
    /// ([`crate::store::DatabaseInUse`]).
    pub async fn build(config: Config, preparation: Preparation) -> anyhow::Result<Application> {
        let time = Arc::new(crate::store::clock::SystemTime::new());
        Application::build_with_time(config, preparation, time).await
    }

    /// [`Application::build`] with the clock's source given (tests that
    /// move the wall clock: `store::clock::ManualTime`).
    pub async fn build_with_time(
        config: Config,
        preparation: Preparation,
        time: Arc<dyn crate::store::clock::TimeSource>,
    ) -> anyhow::Result<Application> {
        startup::warn_of_test_settings(&config);
        // Before anything is created: a bad text file starts nothing.
        let texts = texts::StudyTexts::load(&config.study)?;
        let listener = tokio::net::TcpListener::bind(&config.bind)
            .await
            .with_context(|| format!("binding {}", config.bind))?;
        let addr = listener.local_addr()?;
        // A read-only database or folder is said as such, before the lock
        // file (which needs the folder writable) could fail on it.
        crate::store::checks::check_writable(&config.db)?;
        let lock = crate::store::DatabaseLock::acquire(&config.db)?;
        let pools = crate::store::connect(&config.db).await?;
        let clock = crate::store::clock::Clock::start(
            time,
            crate::store::newest_time_ms(&pools.read).await?,
        );
        let key = startup::worker_key(&pools.write, &config, clock.now_ms()).await?;
        let admin = admin::AdminAuth::from_config(&config)?;
        let writes = crate::store::Writer::start(&pools, clock.clone());
        if let Some(pages) = config.testing.max_page_count {
            writes.injected_faults().set_max_page_count(Some(pages));
        }
        let state = AppState(Arc::new(Inner {
            writes,
            pool: pools.read,
            writer: pools.write,
            keys: Keys::new(&key),
            admin,
            arrivals: limits::ArrivalLimiter::per_minute(
                config.server.arrivals_per_minute_per_address,
            ),
            compute: admin::Compute::for_server(Duration::from_secs(
                config.server.request_timeout_secs,
            )),
            clock,
            config,
            texts,
            ready: OnceLock::new(),
            pilot: tokio::sync::OnceCell::new(),
            fits: Default::default(),
        }));
        match preparation {
            Preparation::Given(ready) => state.set_ready(*ready).await?,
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
                        Ready::with_domain_key(Arc::new(domain), plan, Some(domain_key))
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
            _lock: lock,
        })
    }

    pub fn address(&self) -> SocketAddr {
        self.addr
    }

    pub fn state(&self) -> AppState {
        self.state.clone()
    }

    /// Serves until `shutdown` resolves; in-flight requests finish (for up
    /// to the request timeout), then the database pool closes.
    ///
    /// The connection loop is hyper-util's, not `axum::serve`, for its
    /// timers: a connection that does not send a whole request header
    /// within `server.header_read_timeout_secs` is closed, and so is one
    /// that stays silent that long between keep-alive requests.
    pub async fn run_until(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<()> {
        use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
        use hyper_util::server::conn::auto::Builder;
        use hyper_util::server::graceful::GracefulShutdown;
        use tower::ServiceExt;

        let pools = self.state.pools();
        let limits = self.state.config.server.clone();
        let header_timeout = Duration::from_secs(limits.header_read_timeout_secs);
        tracing::info!("listening on http://{}", self.addr);
        let app = router(self.state);
        let mut builder = Builder::new(TokioExecutor::new());
        builder
            .http1()
            .timer(TokioTimer::new())
            .header_read_timeout(header_timeout)
            .keep_alive(true);
        builder
            .http2()
            .timer(TokioTimer::new())
            .keep_alive_interval(Some(header_timeout))
            .keep_alive_timeout(header_timeout);
        let graceful = GracefulShutdown::new();
        let shutdown = std::pin::pin!(shutdown);
        let mut shutdown = shutdown;
        loop {
            let (stream, peer) = tokio::select! {
                accepted = self.listener.accept() => match accepted {
                    Ok(a) => a,
                    Err(e) => {
                        // Out of file descriptors and the like: wait, go on.
                        tracing::warn!("accepting a connection: {e}");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                },
                () = &mut shutdown => break,
            };
            let _ = stream.set_nodelay(true);
            let app = app.clone();
            let service = hyper::service::service_fn(
                move |mut request: hyper::Request<hyper::body::Incoming>| {
                    request
                        .extensions_mut()
                        .insert(axum::extract::ConnectInfo(peer));
                    app.clone().oneshot(request)
                },
            );
            let connection = builder
                .serve_connection_with_upgrades(TokioIo::new(stream), service)
                .into_owned();
            let connection = graceful.watch(connection);
            tokio::spawn(async move {
                if let Err(e) = connection.await {
                    tracing::debug!("connection from {peer}: {e}");
                }
            });
        }
        drop(self.listener);
        let grace = Duration::from_secs(limits.request_timeout_secs);
        if tokio::time::timeout(grace, graceful.shutdown())
            .await
            .is_err()
        {
            tracing::warn!("connections still open after {grace:?}: closing them");
        }
        pools.close().await;
        tracing::info!("stopped; the database is closed");
        Ok(())
    }
}
