//! `GET /admin`: counts per condition (live, sandbox and debug apart), the
//! live analysis, the participant list, and the actions (pause/resume
//! arrivals, exclude/re-include a participant); `GET /admin/api/stats`:
//! every number of the page as JSON (the page's script refreshes from it).

use std::collections::HashMap;

use axum::Extension;
use axum::Json;
use axum::extract::State;
use axum::response::{Html, IntoResponse, Redirect, Response};
use serde::{Deserialize, Serialize};

use askama::Template;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::{Form, Path, Query};
use super::analysis_view::{self, AnalysisView, Plots};
use super::auth::Identity;
use super::iso_time;
use crate::store::{
    self, ConditionCounts, ExclusionChange, ListStatus, ParticipantFilter, ParticipantRow,
};
use crate::study::analysis::{Computed, PlannerInput, TwoWay};
use crate::study::stats::Interval;
use crate::study::{Condition, Mode, Platform};

mod actions;
mod search;

pub use actions::*;
pub use search::*;

/// Participants per page of the list.
pub const PAGE_SIZE: i64 = 50;

/// The list's filters, as given in the query string.
#[derive(Debug, Clone, PartialEq)]
pub struct ListQuery {
    pub mode: Mode,
    pub condition: Option<Condition>,
    pub status: Option<ListStatus>,
    pub page: i64,
}

impl ListQuery {
    /// Parses `mode`, `condition`, `status` and `page`; a bad value is a 400
    /// naming it and the allowed values.
    pub fn parse(params: &HashMap<String, String>) -> Result<ListQuery, WebError> {
        let get = |k: &str| params.get(k).map(|s| s.trim()).filter(|s| !s.is_empty());
        let mode = match get("mode") {
            None => Mode::Live,
            Some(m) => m
                .parse::<Mode>()
                .map_err(|e| WebError::AdminInvalid(format!("mode: {e}")))?,
        };
        let condition = get("condition")
            .map(|c| {
                c.parse::<Condition>().map_err(|_| {
                    WebError::AdminInvalid(format!(
                        "condition: {c:?} is not a condition (one of: {})",
                        Condition::ALL.map(|c| c.name()).join(", ")
                    ))
                })
            })
            .transpose()?;
        let status = get("status")
            .map(|s| {
                ListStatus::ALL
                    .into_iter()
                    .find(|l| l.name() == s)
                    .ok_or_else(|| {
                        WebError::AdminInvalid(format!(
                            "status: {s:?} is not a status (one of: {})",
                            ListStatus::ALL.map(|l| l.name()).join(", ")
                        ))
                    })
            })
            .transpose()?;
        let page = match get("page") {
            None => 1,
            Some(p) => p.parse::<i64>().ok().filter(|&p| p >= 1).ok_or_else(|| {
                WebError::AdminInvalid(format!("page: {p:?} is not a page number (1, 2, …)"))
            })?,
        };
        Ok(ListQuery {
            mode,
            condition,
            status,
            page,
        })
    }

    /// The query string of this filter on another page.
    pub fn href(&self, page: i64) -> String {
        let mut q = format!("/admin?mode={}", self.mode);
        if let Some(c) = self.condition {
            q.push_str(&format!("&condition={c}"));
        }
        if let Some(s) = self.status {
            q.push_str(&format!("&status={}", s.name()));
        }
        q.push_str(&format!("&page={page}#participants"));
        q
    }
}

/// One condition's counts in one mode, with its target.
#[derive(Debug, Clone, Serialize)]
pub struct ConditionLine {
    pub condition: Condition,
    pub active: bool,
    /// Valid participants wanted (live and sandbox; debug has none).
    pub target: Option<u32>,
    pub counts: ConditionCounts,
}

/// Every number of the dashboard.
#[derive(Debug, Clone, Serialize)]
pub struct Stats {
    pub study_id: String,
    pub generated_at: String,
    pub paused: bool,
    pub ready: bool,
    /// The database's fault in force (a full disk, …): participants get
    /// 503 until it ends. None while it takes writes.
    pub storage_fault: Option<crate::web::faults::FaultView>,
    /// Minutes of inactivity after which an in-progress participant counts
    /// as expired.
    pub in_progress_cutoff_minutes: u64,
    /// Per mode (live, sandbox, debug), per condition.
    pub modes: Vec<ModeStats>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ModeStats {
    pub mode: Mode,
    pub conditions: Vec<ConditionLine>,
    pub totals: ConditionTotals,
    /// The live analysis of the valid participants (None before the
    /// domain is ready).
    pub analysis: Option<AnalysisView>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct ConditionTotals {
    pub assigned: i64,
    pub in_progress: i64,
    pub completed: i64,
    pub valid: i64,
    pub excluded: i64,
    pub expired: i64,
}

fn cutoff_ms(state: &AppState) -> i64 {
    state.clock.now_ms() - state.config.in_progress_cutoff().as_millis() as i64
}

/// Gathers the dashboard's numbers: the counts of every mode, and the
/// analysis (with the planner's `planner`) of the modes in `analyse`.
pub async fn gather_stats(
    state: &AppState,
    planner: PlannerInput,
    analyse: &[Mode],
) -> Result<Stats, WebError> {
    let study = &state.config.study;
    let counts = store::dashboard_counts(&state.pool, &study.id, cutoff_ms(state)).await?;
    let paused = store::arrivals_paused(&state.pool, &study.id).await?;
    let mut modes = Vec::new();
    // Live first: it is what the experimenter watches.
    for mode in [Mode::Live, Mode::Sandbox, Mode::Debug] {
        let mut conditions: Vec<Condition> = study.active_conditions.clone();
        for c in counts.iter().filter(|c| c.mode == mode) {
            if !conditions.contains(&c.condition) {
                conditions.push(c.condition);
            }
        }
        let mut totals = ConditionTotals::default();
        let lines: Vec<ConditionLine> = conditions
            .into_iter()
            .map(|condition| {
                let counts = counts
                    .iter()
                    .find(|c| c.mode == mode && c.condition == condition)
                    .cloned()
                    .unwrap_or(ConditionCounts {
                        mode,
                        condition,
                        assigned: 0,
                        in_progress: 0,
                        completed: 0,
                        valid: 0,
                        excluded: 0,
                        expired: 0,
                    });
                totals.assigned += counts.assigned;
                totals.in_progress += counts.in_progress;
                totals.completed += counts.completed;
                totals.valid += counts.valid;
                totals.excluded += counts.excluded;
                totals.expired += counts.expired;
                ConditionLine {
                    condition,
                    active: study.active_conditions.contains(&condition),
                    target: (mode != Mode::Debug).then_some(study.target_per_condition),
                    counts,
                }
            })
            .collect();
        let analysis = match state.ready() {
            Ok(_) if analyse.contains(&mode) => {
                Some(analysis_view::analysis_for(state, mode, planner).await?)
            }
            _ => None,
        };
        modes.push(ModeStats {
            mode,
            conditions: lines,
            totals,
            analysis,
        });
    }
    Ok(Stats {
        study_id: study.id.clone(),
        generated_at: iso_time(state.clock.now_ms()),
        paused,
        ready: state.is_ready(),
        storage_fault: crate::web::faults::current(state),
        in_progress_cutoff_minutes: study.in_progress_cutoff_minutes,
        modes,
    })
}

/// `GET /admin/api/stats` (planner: `?effect=0.5&alpha=0.05&power=0.8`).
pub async fn stats_json(
    State(state): State<AppState>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Json<Stats>, WebError> {
    let planner = analysis_view::planner_input(&params)?;
    Ok(Json(gather_stats(&state, planner, Mode::ALL).await?))
}

/// A participant as the list shows them.
pub struct ListRow {
    pub row: ParticipantRow,
    /// Where they are, as a person reads it ("training 2 of 4").
    pub step_name: String,
    pub created: String,
    pub last_active: String,
    /// Seconds per training example seen (None before the first).
    pub seconds_per_example: Option<String>,
    pub score: Option<i32>,
    pub excluded: bool,
}

#[derive(Template)]
#[template(path = "admin/dashboard.html")]
struct DashboardPage {
    stats: Stats,
    csrf: String,
    query: ListQuery,
    rows: Vec<ListRow>,
    total: i64,
    pages: i64,
    prev: Option<String>,
    next: Option<String>,
    conditions: Vec<&'static str>,
    statuses: Vec<&'static str>,
    modes: Vec<&'static str>,
    audit: Vec<(String, store::AuditEntry)>,
    /// A search for a participant, when one was asked for.
    search: Option<SearchView>,
    /// The analysis and plots of the list's mode.
    selected: Option<AnalysisView>,
    plots: Option<Plots>,
    /// The pilot of the served plan, once computed.
    pilot: Option<std::sync::Arc<crate::teaching::Pilot>>,
    /// The user models fitted to the list's mode (the last computed).
    fit: Option<super::fit_view::FitPanel>,
}

/// The pilot's prediction beside a condition's observed numbers.
pub struct PilotCells {
    /// The learner model predicted with.
    pub model: &'static str,
    pub score: String,
    pub accuracy: String,
}

/// The model whose pilot the dashboard shows for a condition: the model the
/// condition's sequence was selected for, and for the random baselines
/// (selected for none) noise\* = det-euclid, the model of the paper's
/// coverage study (exact IRL would say nothing: on the full grid it
/// predicts every condition perfectly).
pub fn dashboard_pilot_model(c: Condition) -> crate::teaching::ModelKind {
    c.optimized_model()
        .unwrap_or(crate::teaching::ModelKind::DetEuclid)
}

/// One line of an ANOVA table, formatted.
pub struct AnovaLine {
    pub source: String,
    pub sum_sq: String,
    pub df: usize,
    pub f: String,
    pub p: String,
}

/// A p-value as a table cell under the heading "p" shows it.
pub fn fmt_p(p: f64) -> String {
    if p < 1e-4 {
        "< 0.0001".into()
    } else {
        format!("{p:.4}")
    }
}

/// A p-value in a sentence: "p = 0.0312", "p < 0.0001".
pub fn fmt_p_is(p: f64) -> String {
    if p < 1e-4 {
        "p < 0.0001".into()
    } else {
        format!("p = {p:.4}")
    }
}

fn fmt_num(c: &Computed<f64>, digits: usize) -> String {
    match c {
        Computed::Value(v) => format!("{v:.digits$}"),
        Computed::NotComputable { .. } => "—".into(),
    }
}

fn fmt_interval(c: &Computed<Interval>, digits: usize) -> String {
    match c {
        Computed::Value(i) => format!("[{:.digits$}, {:.digits$}]", i.lower, i.upper),
        Computed::NotComputable { not_computable } => format!("not computable: {not_computable}"),
    }
}

fn anova_lines(t: &TwoWay) -> Result<Vec<AnovaLine>, String> {
    let a = t
        .anova
        .value()
        .ok_or_else(|| t.anova.reason().unwrap_or_default().to_string())?;
    let term = |source: String, term: &crate::study::stats::AnovaTerm| AnovaLine {
        source,
        sum_sq: format!("{:.3}", term.sum_sq),
        df: term.df,
        f: term
            .test
            .as_ref()
            .map(|f| format!("{:.3}", f.f))
            .unwrap_or_else(|e| format!("not computable: {e}")),
        p: term.test.as_ref().map(|f| fmt_p(f.p)).unwrap_or_default(),
    };
    Ok(vec![
        term(t.factor_a.to_string(), &a.a),
        term(t.factor_b.to_string(), &a.b),
        term(format!("{} × {}", t.factor_a, t.factor_b), &a.interaction),
        AnovaLine {
            source: "residual".into(),
            sum_sq: format!("{:.3}", a.residual.sum_sq),
            df: a.residual.df,
            f: String::new(),
            p: String::new(),
        },
    ])
}

impl DashboardPage {
    fn num(&self, c: &Computed<f64>, digits: usize) -> String {
        fmt_num(c, digits)
    }
    fn interval(&self, c: &Computed<Interval>, digits: usize) -> String {
        fmt_interval(c, digits)
    }
    fn p(&self, p: &f64) -> String {
        fmt_p(*p)
    }
    fn p_is(&self, p: &f64) -> String {
        fmt_p_is(*p)
    }
    fn anova(&self, t: &TwoWay) -> Result<Vec<AnovaLine>, String> {
        anova_lines(t)
    }
    fn mode_selected(&self, m: &str) -> bool {
        self.query.mode.name() == m
    }
    fn condition_selected(&self, c: &str) -> bool {
        self.query.condition.is_some_and(|q| q.name() == c)
    }
    fn status_selected(&self, s: &str) -> bool {
        self.query.status.is_some_and(|q| q.name() == s)
    }
    fn pilot_cells(&self, c: &Condition) -> Option<PilotCells> {
        let model = dashboard_pilot_model(*c);
        let m = self.pilot.as_ref()?.get(*c, model)?;
        Some(PilotCells {
            model: model.name(),
            score: format!("{:.2}", m.expected_score),
            accuracy: format!("{:.3}", m.expected_accuracy),
        })
    }
}

/// The list's rows with their scores (one query for the page's answers)
/// and their steps by name (from the plan each was served).
async fn list_rows(state: &AppState, rows: Vec<ParticipantRow>) -> Result<Vec<ListRow>, WebError> {
    let ids: Vec<i64> = rows.iter().map(|r| r.id).collect();
    let scores = store::scores_of(&state.pool, &ids).await?;
    let plans = if rows.is_empty() {
        Default::default()
    } else {
        store::plan_snapshots(&mut *state.pool.acquire().await?).await?
    };
    let mut out = Vec::with_capacity(rows.len());
    for row in rows {
        let step_name = row
            .plan_id
            .and_then(|id| plans.get(&id))
            .and_then(|plan| plan.journey(row.condition))
            .map(|j| j.describe(row.step.clamp(0, u32::MAX as i64) as u32))
            .unwrap_or_else(|| format!("step {}", row.step));
        let score = scores.get(&row.id).map(|s| s.total);
        let seconds_per_example = (row.training_seen > 0).then(|| {
            format!(
                "{:.1}",
                row.training_ms as f64 / 1000.0 / row.training_seen as f64
            )
        });
        out.push(ListRow {
            step_name,
            created: iso_time(row.created_at),
            last_active: iso_time(row.last_active_at),
            seconds_per_example,
            score,
            excluded: row.exclusion_reason.is_some() || row.control_passed == Some(false),
            row,
        });
    }
    Ok(out)
}

/// `GET /admin`: the dashboard (works without JavaScript; a script
/// refreshes its numbers every few seconds).
pub async fn show_dashboard(
    State(state): State<AppState>,
    Extension(identity): Extension<Identity>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    let query = ListQuery::parse(&params)?;
    let planner = analysis_view::planner_input(&params)?;
    let search = search_view(&state, &params).await?;
    // The analysis and its plots, the list's page, the audit log and the
    // fit are independent reads: they run at once, so that the list's and
    // the log's queries overlap the analysis instead of following it.
    let ((stats, selected, plots), (rows, total), audit, fit) = tokio::try_join!(
        analysis_and_plots(&state, planner, query.mode),
        list_page(&state, &query),
        recent_audit(&state),
        fit_panel(&state, query.mode),
    )?;
    let pages = ((total + PAGE_SIZE - 1) / PAGE_SIZE).max(1);
    let page = DashboardPage {
        stats,
        csrf: identity.form_token(),
        prev: (query.page > 1).then(|| query.href(query.page - 1)),
        next: (query.page < pages).then(|| query.href(query.page + 1)),
        query,
        rows,
        total,
        pages,
        conditions: Condition::ALL.map(|c| c.name()).to_vec(),
        statuses: ListStatus::ALL.map(|s| s.name()).to_vec(),
        modes: Mode::ALL.iter().map(|m| m.name()).collect(),
        audit,
        search,
        selected,
        plots,
        pilot: pilot_if_computed(&state),
        fit,
    };
    Ok(Html(page.render()?).into_response())
}

/// The search the dashboard was asked for, with its matches (None: none
/// asked for).
async fn search_view(
    state: &AppState,
    params: &HashMap<String, String>,
) -> Result<Option<SearchView>, WebError> {
    let Some(s) = search_of(state, params)? else {
        return Ok(None);
    };
    let found = store::search_participants(&state.pool, &state.config.study.id, &s).await?;
    Ok(Some(SearchView {
        text: s.text.clone(),
        rows: list_rows(state, found)
            .await?
            .into_iter()
            .map(|r| (matched_by(&s, &r.row), r))
            .collect(),
    }))
}

/// The counts, the analysis of `mode` only (the API has all three) and its
/// plots.
async fn analysis_and_plots(
    state: &AppState,
    planner: PlannerInput,
    mode: Mode,
) -> Result<(Stats, Option<AnalysisView>, Option<Plots>), WebError> {
    let stats = gather_stats(state, planner, &[mode]).await?;
    let selected = stats
        .modes
        .iter()
        .find(|m| m.mode == mode)
        .and_then(|m| m.analysis.clone());
    let plots = match &selected {
        Some(a) => Some(analysis_view::plots_for(state, a).await?),
        None => None,
    };
    Ok((stats, selected, plots))
}

/// The list's page of participants and how many the filter matches.
async fn list_page(state: &AppState, query: &ListQuery) -> Result<(Vec<ListRow>, i64), WebError> {
    let filter = ParticipantFilter {
        mode: Some(query.mode),
        condition: query.condition,
        status: query.status,
        valid_only: false,
        cutoff_ms: cutoff_ms(state),
    };
    let (rows, total) = store::participant_page(
        &state.pool,
        &state.config.study.id,
        &filter,
        (query.page - 1) * PAGE_SIZE,
        PAGE_SIZE,
    )
    .await?;
    Ok((list_rows(state, rows).await?, total))
}

/// The last ten entries of the audit log, with their times.
async fn recent_audit(state: &AppState) -> Result<Vec<(String, store::AuditEntry)>, WebError> {
    Ok(
        store::audit_entries(&state.pool, &state.config.study.id, None, 10)
            .await?
            .into_iter()
            .map(|e| (iso_time(e.at), e))
            .collect(),
    )
}

/// The fit panel: the last fit computed, never waited for (its
/// recomputation starts in the background when the valid participants
/// changed).
async fn fit_panel(
    state: &AppState,
    mode: Mode,
) -> Result<Option<super::fit_view::FitPanel>, WebError> {
    if !state.is_ready() {
        return Ok(None);
    }
    Ok(Some(super::fit_view::panel(
        &state.fits.latest(state, mode).await?,
    )))
}

/// The pilot if computed. The page never waits for it: the first view
/// starts it in the background, a later one shows it.
fn pilot_if_computed(state: &AppState) -> Option<std::sync::Arc<crate::teaching::Pilot>> {
    let pilot = state.pilot_if_computed();
    if pilot.is_none() && state.is_ready() {
        let state = state.clone();
        tokio::spawn(async move {
            if let Err(e) = state.pilot().await {
                tracing::error!("computing the pilot for the dashboard: {e}");
            }
        });
    }
    pilot
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::web::extract::params;

    #[test]
    fn the_list_defaults_to_live_and_names_a_bad_filter() {
        let q = ListQuery::parse(&params(&[])).unwrap();
        assert_eq!(
            (q.mode, q.condition, q.status, q.page),
            (Mode::Live, None, None, 1)
        );
        let q = ListQuery::parse(&params(&[
            ("mode", "debug"),
            ("condition", "det-euclid"),
            ("status", "expired"),
            ("page", "3"),
        ]))
        .unwrap();
        assert_eq!(q.condition, Some(Condition::DetEuclid));
        assert_eq!(
            q.href(4),
            "/admin?mode=debug&condition=det-euclid&status=expired&page=4#participants"
        );
        for (k, v) in [
            ("mode", "prod"),
            ("condition", "noise"),
            ("status", "gone"),
            ("page", "0"),
        ] {
            let e = ListQuery::parse(&params(&[(k, v)])).unwrap_err();
            assert!(matches!(e, WebError::AdminInvalid(_)));
            assert!(e.to_string().starts_with(k), "{e}");
        }
    }
}
