//! The fit of the user models on the admin side (`GET /admin/api/fit`, the
//! dashboard's panel): the valid participants of a mode fitted as
//! `exemplar fit` does, and the served plan's recovery at the target
//! number of participants per condition.
//!
//! Never on the request path: a request reads what was last computed and,
//! when the valid participants have changed since (another completion, an
//! exclusion), starts one recomputation in the background — at most one
//! per mode at a time, in its own
//! lane — and says so (`current`, `computing`). The dashboard
//! therefore costs one cheap query for the fit, whatever the data.
//!
//! The lane is one blocking thread at a time, apart from the admin side's
//! [`super::Compute`] permits: a fit recomputed after every completion
//! must not make the next dashboard view's analysis wait its turn.
//!
//! Each fit and the recovery are drawn ([`fit_plot`], [`recovery_plot`])
//! when computed and kept with them, so the dashboard and the plots'
//! downloads only read. `study.json` takes its fits from here when they are
//! of its data (`export/fits.rs`).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use axum::Json;
use axum::extract::State;
use serde::Serialize;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::Query;
use super::super::plots;
use crate::store;
use crate::study::Mode;
use crate::study::fit::recovery::{self, Recovery, RecoverySettings};
use crate::study::fit::report::{FitReport, report};
use crate::study::fit::{Choice, Design, Fitter};
use crate::teaching::DistanceTable;

/// Bootstrap resamples of the admin side's fit (`exemplar fit` takes 1,000
/// by default; 200 keep a recomputation of a large study near a second).
pub const RESAMPLES: usize = 200;
/// The recovery simulates at most this many participants per condition
/// (a study's target can be far larger, and the recovery's cost grows
/// with it; past a thousand the shares no longer change in practice).
pub const RECOVERY_MAX_PER_CONDITION: usize = 1000;
/// The recovery's lapse rate on the dashboard.
pub const RECOVERY_LAPSE: f64 = 0.1;
/// Seed of the admin side's bootstrap and recovery, and of the fits in
/// `study.json`: fixed, so that the same answers give the same numbers in
/// the dashboard, the API and every export.
pub const SEED: u64 = 1;

/// One fit of one mode's valid participants.
#[derive(Debug, Serialize)]
pub struct FitView {
    /// (valid participants, sum of their ids) when it was computed.
    pub version: (i64, i64),
    pub plan_id: i64,
    /// Valid participants who answered under another plan, or without all
    /// answers to this plan's questions.
    pub left_out: usize,
    #[serde(flatten)]
    pub report: FitReport,
    /// The dashboard's plot of `report`, drawn once with it.
    #[serde(skip)]
    pub plot: Arc<str>,
}

/// What `GET /admin/api/fit` answers.
#[derive(Debug, Serialize)]
pub struct FitAnswer {
    pub mode: Mode,
    /// The fit is of the valid participants as they are now.
    pub current: bool,
    /// A recomputation is under way (ask again).
    pub computing: bool,
    /// The last fit computed (null until the first one finishes).
    pub fit: Option<Arc<FitView>>,
    /// The served plan's recovery at the target participants per condition
    /// (null until computed).
    pub recovery: Option<Arc<Recovery>>,
    /// Its heat map, drawn once with it.
    #[serde(skip)]
    pub recovery_plot: Option<Arc<str>>,
}

/// The background lane's threads: as many as the machine's cores, each at
/// nice 10 (on Linux, where the nice value is per thread), so that a fit
/// or recovery recomputed in the background takes what CPU the requests
/// leave (a nice-10 thread gets about a tenth of a contended core) and an
/// experimenter's view or a participant's page never waits behind it.
/// Elsewhere, the threads keep the server's priority.
fn lane_pool() -> &'static rayon::ThreadPool {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("fit-lane-{i}"))
            .start_handler(|_| lower_this_threads_priority())
            .build()
            .expect("the fit lane's threads")
    })
}

#[cfg(target_os = "linux")]
fn lower_this_threads_priority() {
    // On Linux a thread id names the thread alone.
    let me = rustix::thread::gettid();
    if let Err(e) = rustix::process::setpriority_process(Some(me), 10) {
        tracing::debug!("the fit lane keeps the server's priority: setpriority: {e}");
    }
}

#[cfg(not(target_os = "linux"))]
fn lower_this_threads_priority() {}

/// The plan's recovery and its heat map.
struct Recovered {
    recovery: Arc<Recovery>,
    plot: Arc<str>,
}

#[derive(Default)]
struct Slot {
    latest: Option<Arc<FitView>>,
    computing: bool,
    /// When the last computation finished, and how long it took.
    last_run: Option<(std::time::Instant, std::time::Duration)>,
}

/// The live fits take at most this share of the lane's one thread: after
/// a fit that took d, the next starts no sooner than d·(1/share − 1)
/// later. A study whose participants complete every second would
/// otherwise keep a core refitting (a fit of 10,000 takes about a second
/// with its bootstrap) while the experimenter's views wait for the other;
/// a small study's fit (milliseconds) is still redone at once.
pub const LIVE_FIT_SHARE: f64 = 0.1;

impl Slot {
    /// How long until the next fit may start.
    fn wait(&self) -> std::time::Duration {
        let Some((finished, took)) = self.last_run else {
            return std::time::Duration::ZERO;
        };
        let gap = took.mul_f64(1.0 / LIVE_FIT_SHARE - 1.0);
        gap.saturating_sub(finished.elapsed())
    }
}

/// The admin side's fits, per mode, and the plan's recovery.
pub struct FitCache {
    design: tokio::sync::OnceCell<Arc<(Design, Vec<crate::teaching::UserModel>)>>,
    modes: Mutex<HashMap<Mode, Slot>>,
    recovery: Mutex<(Option<Recovered>, bool)>,
    /// The background lane: one computation at a time.
    lane: Arc<tokio::sync::Semaphore>,
}

impl Default for FitCache {
    fn default() -> FitCache {
        FitCache {
            design: Default::default(),
            modes: Default::default(),
            recovery: Default::default(),
            lane: Arc::new(tokio::sync::Semaphore::new(1)),
        }
    }
}

impl FitCache {
    /// Runs `f` on a blocking thread once the lane is free, its parallel
    /// parts on the lane's own low-priority threads ([`lane_pool`]).
    async fn background<T: Send + 'static>(
        &self,
        what: &'static str,
        f: impl FnOnce() -> Result<T, WebError> + Send + 'static,
    ) -> Result<T, WebError> {
        let permit = self
            .lane
            .clone()
            .acquire_owned()
            .await
            .map_err(anyhow::Error::from)?;
        tokio::task::spawn_blocking(move || {
            let _permit = permit;
            lane_pool().install(f)
        })
        .await
        .map_err(|e| anyhow::anyhow!("{what} failed: {e}"))?
    }

    /// The served plan's design and user models (τ/λ as teaching chose
    /// them), built once off the async threads.
    async fn design(
        &self,
        state: &AppState,
    ) -> Result<Arc<(Design, Vec<crate::teaching::UserModel>)>, WebError> {
        state.ready()?;
        let state = state.clone();
        self.design
            .get_or_try_init(|| async move {
                let s = state.clone();
                state
                    .fits
                    .background("the fit's design", move || {
                        let ready = s.ready()?;
                        let star = ready.snapshot.theta_star_index;
                        let table = DistanceTable::from_domain(&ready.domain, star);
                        let design =
                            Design::of_snapshot(&ready.domain, None, &table, &ready.snapshot)
                                .map_err(anyhow::Error::from)?;
                        let models = if ready.plan.models.is_empty() {
                            crate::teaching::select::select_models(
                                &table,
                                &s.config.teaching_config()?,
                            )
                        } else {
                            ready.plan.models.clone()
                        };
                        Ok::<_, WebError>(Arc::new((design, models)))
                    })
                    .await
            })
            .await
            .cloned()
    }

    /// The last fit of `mode` and the recovery, starting their
    /// recomputation in the background when out of date.
    pub async fn latest(&self, state: &AppState, mode: Mode) -> Result<FitAnswer, WebError> {
        state.ready()?;
        let version = store::valid_set_version(&state.pool, &state.config.study.id, mode).await?;
        let (fit, current, start, computing) = {
            let mut modes = self.modes.lock().expect("not poisoned");
            let slot = modes.entry(mode).or_default();
            let current = slot.latest.as_ref().is_some_and(|f| f.version == version);
            let start = !current && !slot.computing;
            slot.computing |= start;
            (slot.latest.clone(), current, start, slot.computing)
        };
        if start {
            let state = state.clone();
            tokio::spawn(async move {
                let wait = {
                    let modes = state.fits.modes.lock().expect("not poisoned");
                    modes.get(&mode).map(Slot::wait).unwrap_or_default()
                };
                tokio::time::sleep(wait).await;
                let t = std::time::Instant::now();
                let result = fit_now(&state, mode).await;
                let mut modes = state.fits.modes.lock().expect("not poisoned");
                let slot = modes.entry(mode).or_default();
                slot.computing = false;
                slot.last_run = Some((std::time::Instant::now(), t.elapsed()));
                match result {
                    Ok(view) => slot.latest = Some(Arc::new(view)),
                    Err(e) => tracing::warn!("the fit of mode {} failed: {e}", mode.name()),
                }
            });
        }
        let (recovery, recovery_plot) = self
            .recovery(state)
            .map_or((None, None), |(r, p)| (Some(r), Some(p)));
        Ok(FitAnswer {
            mode,
            current,
            computing,
            fit,
            recovery,
            recovery_plot,
        })
    }

    /// The served plan's design and user models, if built yet.
    pub(in crate::web::admin) fn built_design(
        &self,
    ) -> Option<Arc<(Design, Vec<crate::teaching::UserModel>)>> {
        self.design.get().cloned()
    }

    /// The last fit of `mode` computed, whatever the data now (no
    /// recomputation is started).
    pub(in crate::web::admin) fn last(&self, mode: Mode) -> Option<Arc<FitView>> {
        let modes = self.modes.lock().expect("not poisoned");
        modes.get(&mode).and_then(|s| s.latest.clone())
    }

    /// Keeps `view` (a fit computed elsewhere: by an export) as the mode's
    /// latest, unless that is already of the same data.
    pub(in crate::web::admin) fn offer(&self, view: FitView, mode: Mode) {
        let mut modes = self.modes.lock().expect("not poisoned");
        let slot = modes.entry(mode).or_default();
        if slot
            .latest
            .as_ref()
            .is_none_or(|f| f.version != view.version)
        {
            slot.latest = Some(Arc::new(view));
        }
    }

    /// The recovery and its plot if computed; starts it once otherwise.
    fn recovery(&self, state: &AppState) -> Option<(Arc<Recovery>, Arc<str>)> {
        let mut r = self.recovery.lock().expect("not poisoned");
        if r.0.is_none() && !r.1 {
            r.1 = true;
            let state = state.clone();
            tokio::spawn(async move {
                let result = recovery_now(&state).await;
                let mut r = state.fits.recovery.lock().expect("not poisoned");
                r.1 = false;
                match result {
                    Ok(v) => r.0 = Some(v),
                    Err(e) => tracing::warn!("the plan's recovery failed: {e}"),
                }
            });
        }
        r.0.as_ref().map(|x| (x.recovery.clone(), x.plot.clone()))
    }
}

/// The fit of `mode`'s valid participants as they are now (their data
/// version and answers read in one read transaction, so the version is
/// that of the answers fitted).
async fn fit_now(state: &AppState, mode: Mode) -> Result<FitView, WebError> {
    let design = state.fits.design(state).await?;
    let ready = state.ready()?;
    let plan_id = ready.plan_id;
    let mut tx = state.pool.begin().await?;
    let version = store::valid_set_version(&mut *tx, &state.config.study.id, mode).await?;
    let rows = store::valid_answers(&mut *tx, &state.config.study.id, mode).await?;
    tx.rollback().await?;
    state
        .fits
        .background("the fit", move || {
            let (choices, everyone) = choices_under(&rows, plan_id);
            let (responses, _) = design.0.responses(&choices);
            let report =
                report(&design.0, &responses, RESAMPLES, SEED).map_err(anyhow::Error::from)?;
            let plot = fit_plot(&report, mode).into();
            Ok::<_, WebError>(FitView {
                version,
                plan_id,
                left_out: everyone - responses.len(),
                report,
                plot,
            })
        })
        .await
}

async fn recovery_now(state: &AppState) -> Result<Recovered, WebError> {
    let design = state.fits.design(state).await?;
    let per_condition =
        (state.config.study.target_per_condition.max(1) as usize).min(RECOVERY_MAX_PER_CONDITION);
    state
        .fits
        .background("the plan's recovery", move || {
            let fitter = Fitter::new(&design.0);
            let settings = RecoverySettings {
                participants_per_condition: per_condition,
                studies: recovery::DEFAULT_STUDIES,
                lapses: vec![RECOVERY_LAPSE],
                seed: SEED,
            };
            let recovery = recovery::recovery(&fitter, &design.1, &settings);
            let plot = recovery_plot(&recovery).into();
            Ok(Recovered {
                recovery: Arc::new(recovery),
                plot,
            })
        })
        .await
}

/// The pooled fit's plot: each model's ΔAIC with the bootstrap's 95 %
/// interval of it (ΔAIC rather than ln L: the resamples' shared variation
/// cancels within each, see docs/admin.md).
pub fn fit_plot(report: &FitReport, mode: Mode) -> String {
    let Ok(pooled) = &report.pooled else {
        return plots::model_fit(&[], report.resamples, "");
    };
    let models: Vec<plots::ModelDelta> = pooled
        .models
        .iter()
        .map(|m| plots::ModelDelta {
            label: m.model.name().to_string(),
            delta_aic: m.delta_aic,
            ci95: report
                .pooled_bootstrap
                .as_ref()
                .and_then(|b| b.models.iter().find(|x| x.model == m.model))
                .map(|x| (x.delta_aic_ci95[0], x.delta_aic_ci95[1])),
            best: m.model == pooled.best,
        })
        .collect();
    let resamples = report.pooled_bootstrap.as_ref().map_or(0, |b| b.resamples);
    plots::model_fit(
        &models,
        resamples,
        &format!(
            "All conditions pooled: {} valid participants ({}), {} answers.",
            report.participants,
            mode.name(),
            report.answers
        ),
    )
}

/// The recovery's heat map at the dashboard's lapse rate (the first one
/// simulated, if that is not among them).
pub fn recovery_plot(r: &Recovery) -> String {
    let lapse = if r.settings.lapses.contains(&RECOVERY_LAPSE) {
        RECOVERY_LAPSE
    } else {
        r.settings.lapses.first().copied().unwrap_or(RECOVERY_LAPSE)
    };
    let rows: Vec<&recovery::RecoveryRow> = r.rows.iter().filter(|x| x.lapse == lapse).collect();
    plots::recovery_matrix(&plots::RecoveryMatrix {
        generating: rows
            .iter()
            .map(|x| x.generating.name().to_string())
            .collect(),
        winning: r.models.iter().map(|m| m.name().to_string()).collect(),
        shares: rows.iter().map(|x| x.wins.clone()).collect(),
        participants_per_condition: r.settings.participants_per_condition,
        lapse,
        studies: r.settings.studies,
    })
}

/// One model's line of the dashboard's fit table, formatted.
pub struct FitRow {
    pub model: &'static str,
    pub k: usize,
    pub parameter: String,
    pub lapse: String,
    pub log_likelihood: String,
    pub delta_aic: String,
    pub weight: String,
    pub wins: String,
}

/// The dashboard's panel: what [`FitAnswer`] says, in words and cells.
pub struct FitPanel {
    pub status: String,
    pub not_computable: Option<String>,
    pub rows: Vec<FitRow>,
    pub best: String,
    pub recovery: Vec<String>,
    /// The pooled fit's plot (None until the first fit is computed).
    pub plot: Option<Arc<str>>,
    /// The recovery's heat map (None until it is computed).
    pub recovery_plot: Option<Arc<str>>,
}

/// The panel of `answer` (pooled fit; the recovery's sentences).
pub fn panel(answer: &FitAnswer) -> FitPanel {
    let status = match (&answer.fit, answer.current) {
        (None, _) => "Being computed in the background; reload the page to see it.".to_string(),
        (Some(f), true) => format!(
            "Of the {} valid participants ({} answers) under the served plan; {} left out.",
            f.report.participants, f.report.answers, f.left_out
        ),
        (Some(f), false) => format!(
            "Of {} valid participants; newer participants are being fitted in the background — reload to see them.",
            f.report.participants
        ),
    };
    let (mut not_computable, mut rows, mut best) = (None, Vec::new(), String::new());
    if let Some(f) = &answer.fit {
        match &f.report.pooled {
            Err(e) => not_computable = Some(e.to_string()),
            Ok(s) => {
                let wins = |m| {
                    f.report
                        .pooled_bootstrap
                        .as_ref()
                        .and_then(|b| b.models.iter().find(|x| x.model == m))
                        .map_or("—".to_string(), |x| format!("{:.0} %", 100.0 * x.wins))
                };
                rows = s
                    .models
                    .iter()
                    .map(|m| FitRow {
                        model: m.model.name(),
                        k: m.free_parameters,
                        parameter: m.parameter.map_or("—".to_string(), |p| format!("{p:.3e}")),
                        lapse: format!("{:.3}", m.lapse),
                        log_likelihood: format!("{:.2}", m.log_likelihood),
                        delta_aic: format!("{:.2}", m.delta_aic),
                        weight: format!("{:.3}", m.akaike_weight),
                        wins: wins(m.model),
                    })
                    .collect();
                best = format!("Best by AIC: {}; by BIC: {}.", s.best, s.best_bic);
            }
        }
    }
    let recovery = answer.recovery.as_ref().map_or_else(
        || vec!["The plan's recovery (can this study tell the models apart?) is being computed; reload to see it.".to_string()],
        |r| {
            r.rows
                .iter()
                .map(|row| {
                    format!(
                        "With {} participants per condition, data from {} are attributed to {} in {:.0} % of simulated studies (lapse rate {}; by BIC {:.0} %).",
                        r.settings.participants_per_condition,
                        row.generating,
                        row.generating,
                        100.0 * row.recovered,
                        row.lapse,
                        100.0 * row.recovered_bic
                    )
                })
                .collect()
        },
    );
    FitPanel {
        status,
        not_computable,
        rows,
        best,
        recovery,
        plot: answer.fit.as_ref().map(|f| f.plot.clone()),
        recovery_plot: answer.recovery_plot.clone(),
    }
}

/// `GET /admin/api/fit?mode=live` (default live): the last fit of the
/// mode's valid participants and the plan's recovery; see the module.
pub async fn fit_json(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Json<FitAnswer>, WebError> {
    let mode = match params.get("mode") {
        None => Mode::Live,
        Some(m) => m
            .parse()
            .map_err(|e| WebError::AdminInvalid(format!("mode: {e} (sandbox, live or debug)")))?,
    };
    Ok(Json(state.fits.latest(&state, mode).await?))
}

/// The choices of the valid answers `rows` given under plan `plan_id`, and
/// how many valid participants `rows` holds under any plan (`rows` in
/// participant order, as the store reads them).
pub(in crate::web::admin) fn choices_under(
    rows: &[store::ValidAnswer],
    plan_id: i64,
) -> (Vec<Choice>, usize) {
    let choices = rows
        .iter()
        .filter(|r| r.plan_id == Some(plan_id))
        .map(store::ValidAnswer::choice)
        .collect();
    let mut everyone: Vec<i64> = rows.iter().map(|r| r.participant_id).collect();
    everyone.dedup();
    (choices, everyone.len())
}
