//! Start-up: binding, the database, the precompute in the background,
//! and the connection loop with graceful shutdown (`Application`).

use super::ready::Ready;
use super::router::router;
use super::state::{AppState, Inner};
use super::tokens::Keys;
use super::{admin, limits, startup, texts};
use crate::config::Config;
use crate::driving::library::{Domain, PrecomputeSettings};
use crate::study::plan::StudyPlan;
use anyhow::Context;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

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
        cache: crate::driving::cache::CacheUse,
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
        let state = AppState::new(Inner {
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
        });
        match preparation {
            Preparation::Given(ready) => state.set_ready(*ready).await?,
            Preparation::Later => {}
            Preparation::Precompute {
                settings,
                cache,
                plan,
            } => {
                let state = state.clone();
                tokio::spawn(async move {
                    let dir = state.config.cache_dir.clone();
                    let result = tokio::task::spawn_blocking(move || {
                        let domain_key = hex::encode(crate::driving::cache::key(&settings));
                        let (domain, report) =
                            crate::driving::cache::load_or_compute(&dir, &settings, cache);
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
