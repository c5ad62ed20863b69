//! The state every handler shares (`AppState`).

use super::error::WebError;
use super::ready::Ready;
use super::tokens::Keys;
use super::{admin, limits, texts};
use crate::config::Config;
use anyhow::Context;
use sqlx::SqlitePool;
use std::sync::{Arc, OnceLock};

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
    pub(super) ready: OnceLock<Ready>,
    /// The in-silico pilot of the served plan, computed on first use.
    pub(super) pilot: tokio::sync::OnceCell<Arc<crate::teaching::Pilot>>,
    /// The admin side's fits of the user models, per mode.
    pub fits: admin::fit_view::FitCache,
}

#[derive(Clone)]
pub struct AppState(Arc<Inner>);

impl AppState {
    /// The state of a server being started.
    pub(super) fn new(inner: Inner) -> AppState {
        AppState(Arc::new(inner))
    }
}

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
