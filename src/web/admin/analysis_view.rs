//! The live analysis as the dashboard shows it: the outcomes of one mode's
//! valid participants gathered from the store and analysed by
//! `study::analysis`; and the plots (Figs. 2–4, helpful environments,
//! arrivals over time), inline on the dashboard and as SVG downloads.

use std::collections::HashMap;

use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::super::AppState;
use super::super::error::WebError;
use super::super::extract::{Path, Query};
use super::super::plots;
use crate::driving::strategy::Strategy;
use crate::store;
use crate::study::Mode;
use crate::study::analysis::{self, Analysis, AnswerOutcome, ParticipantOutcome, PlannerInput};
use crate::study::scoring::{ParticipantScore, confidence_score};
use crate::study::snapshot::PlanSnapshot;

/// The analysis of one mode.
#[derive(Debug, Clone, Serialize)]
pub struct AnalysisView {
    pub mode: Mode,
    #[serde(flatten)]
    pub analysis: Analysis,
    /// (helpful environments, confidence score) of every answer, for the
    /// plot (not in the JSON: the analysis has the correlation).
    #[serde(skip)]
    pub helpful_points: Vec<(i64, i64)>,
}

/// The planner's inputs from `effect`, `alpha` and `power` (defaults 0.5,
/// 0.05, 0.8); a bad value is a 400 naming it.
pub fn planner_input(params: &HashMap<String, String>) -> Result<PlannerInput, WebError> {
    let mut input = PlannerInput::default();
    let read = |name: &str,
                ok: &dyn Fn(f64) -> bool,
                allowed: &str|
     -> Result<Option<f64>, WebError> {
        match params.get(name).map(|s| s.trim()).filter(|s| !s.is_empty()) {
            None => Ok(None),
            Some(raw) => raw
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && ok(*v))
                .map(Some)
                .ok_or_else(|| WebError::AdminInvalid(format!("{name}: {raw:?} is not {allowed}"))),
        }
    };
    if let Some(v) = read(
        "effect",
        &|v| v > 0.0 && v <= 10.0,
        "an effect size (Cohen's d) in (0, 10]",
    )? {
        input.effect_size = v;
    }
    if let Some(v) = read(
        "alpha",
        &|v| v > 0.0 && v < 0.5,
        "a significance level in (0, 0.5)",
    )? {
        input.alpha = v;
    }
    if let Some(v) = read("power", &|v| v > 0.0 && v < 1.0, "a power in (0, 1)")? {
        input.power = v;
    }
    if input.power <= input.alpha {
        return Err(WebError::AdminInvalid(format!(
            "power: {} must exceed alpha ({})",
            input.power, input.alpha
        )));
    }
    Ok(input)
}

/// The valid participants' outcomes and answers of one mode.
async fn outcomes(
    state: &AppState,
    mode: Mode,
) -> Result<(Vec<ParticipantOutcome>, Vec<AnswerOutcome>), WebError> {
    let rows = store::valid_answers(&state.pool, &state.config.study.id, mode).await?;
    let plans = store::plan_snapshots(&mut *state.pool.acquire().await?).await?;
    let participants = rows
        .chunk_by(|a, b| a.participant_id == b.participant_id)
        .map(|answers| ParticipantOutcome {
            participant_id: answers[0].participant_id,
            condition: answers[0].condition,
            score: ParticipantScore::of(
                answers
                    .iter()
                    .map(|a| (a.correct, a.confidence.clamp(1, 5) as u8)),
            ),
        })
        .collect();
    let answers = rows
        .iter()
        .map(|r| AnswerOutcome {
            condition: r.condition,
            question_index: r.question_index as usize,
            confidence_score: confidence_score(r.correct, r.confidence.clamp(1, 5) as u8),
            helpful_environments: r
                .plan_id
                .and_then(|id| plans.get(&id))
                .and_then(|p| p.helpful_environments(r.condition, r.question_index as usize)),
        })
        .collect();
    Ok((participants, answers))
}

/// Gathers and analyses the valid participants of `mode`.
pub async fn analysis_for(
    state: &AppState,
    mode: Mode,
    planner: PlannerInput,
) -> Result<AnalysisView, WebError> {
    let (participants, answers) = outcomes(state, mode).await?;
    let helpful_points = answers
        .iter()
        .filter_map(|a| Some((a.helpful_environments?, i64::from(a.confidence_score))))
        .collect();
    Ok(AnalysisView {
        mode,
        helpful_points,
        analysis: analysis::analyse(
            &state.config.study.active_conditions,
            &participants,
            &answers,
            planner,
        ),
    })
}

/// The four plots of one mode.
pub struct Plots {
    pub confidence: String,
    pub strategies: String,
    pub helpful: String,
    pub arrivals: String,
}

/// Figs. 3–4: mean confidence score per condition with its interval, drawn
/// within the possible totals of `questions` answers (±5 each).
pub fn confidence_plot(a: &Analysis, questions: usize) -> String {
    let points: Vec<plots::ConditionPoint> = a
        .conditions
        .iter()
        .filter_map(|c| {
            Some(plots::ConditionPoint {
                label: c.condition.name().to_string(),
                mean: *c.score.mean.value()?,
                ci: c.score.ci95.value().map(|i| (i.lower, i.upper)),
                n: c.n,
            })
        })
        .collect();
    let most = 5.0 * questions as f64;
    plots::confidence_by_condition(&points, (-most, most))
}

/// Fig. 2: training examples per strategy per condition, from the plan
/// (the paper's eight strategies and the abandoned merge).
pub fn strategy_plot(snapshot: &PlanSnapshot) -> String {
    let names: Vec<&str> = Strategy::LABELS.iter().map(|s| s.name()).collect();
    let rows: Vec<plots::StrategyRow> = snapshot
        .conditions
        .iter()
        .map(|c| plots::StrategyRow {
            label: c.condition.name().to_string(),
            counts: names
                .iter()
                .map(|s| c.examples.iter().filter(|e| e.strategy == *s).count())
                .collect(),
        })
        .collect();
    plots::strategy_grid(&rows, &names)
}

/// Renders every plot of an analysed mode.
pub async fn plots_for(state: &AppState, view: &AnalysisView) -> Result<Plots, WebError> {
    Ok(Plots {
        confidence: confidence_plot(&view.analysis, state.ready()?.plan.questions.len()),
        strategies: strategy_plot(&state.ready()?.snapshot),
        helpful: helpful_plot(view),
        arrivals: arrivals_plot(state, view.mode).await?,
    })
}

/// Helpful environments against each answer's confidence score, with the
/// (condition, question) cell means.
pub fn helpful_plot(view: &AnalysisView) -> String {
    let cells: Vec<(f64, f64)> = view
        .analysis
        .helpful
        .cells
        .iter()
        .map(|c| (c.helpful_environments, c.mean_score))
        .collect();
    plots::helpful_vs_score(&view.helpful_points, &cells)
}

/// Arrivals and completions of `mode` over time.
pub async fn arrivals_plot(state: &AppState, mode: Mode) -> Result<String, WebError> {
    let (arrivals, completions) =
        store::arrival_times(&state.pool, &state.config.study.id, mode).await?;
    Ok(plots::arrivals_over_time(&arrivals, &completions))
}

/// `GET /admin/plots/{name}?mode=live`: `confidence.svg`, `strategies.svg`,
/// `helpful.svg` or `arrivals.svg`.
pub async fn plot_svg(
    State(state): State<AppState>,
    Path(name): Path<String>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    const NAMES: [&str; 4] = [
        "confidence.svg",
        "strategies.svg",
        "helpful.svg",
        "arrivals.svg",
    ];
    if !NAMES.contains(&name.as_str()) {
        return Err(WebError::AdminNotFound(format!(
            "there is no plot {name:?} (plots: {})",
            NAMES.join(", ")
        )));
    }
    let mode = match params.get("mode").map(String::as_str) {
        None | Some("") => Mode::Live,
        Some(m) => m
            .parse::<Mode>()
            .map_err(|e| WebError::AdminInvalid(format!("mode: {e}")))?,
    };
    // Only what the plot asked for is read and drawn.
    let svg = match name.as_str() {
        "strategies.svg" => strategy_plot(&state.ready()?.snapshot),
        "arrivals.svg" => arrivals_plot(&state, mode).await?,
        plot => {
            let view = analysis_for(&state, mode, PlannerInput::default()).await?;
            if plot == "confidence.svg" {
                confidence_plot(&view.analysis, state.ready()?.plan.questions.len())
            } else {
                helpful_plot(&view)
            }
        }
    };
    let mut r = svg.into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(plots::CONTENT_TYPE),
    );
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{mode}-{name}\"")) {
        r.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(r)
}
