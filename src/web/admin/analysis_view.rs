//! The live analysis as the dashboard shows it: the outcomes of one mode's
//! valid participants gathered from the store and analysed by
//! `study::analysis`; and the plots (Figs. 2–4, helpful environments,
//! arrivals over time), inline on the dashboard and as SVG downloads.

use std::collections::{BTreeMap, HashMap};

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
use crate::study::stats;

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
    // Signed, as every d on the page; the two-sided test's n ignores the sign.
    if let Some(v) = read(
        "effect",
        &|v| v != 0.0 && v.abs() <= 10.0,
        "a nonzero effect size (Cohen's d) in [−10, 10]",
    )? {
        input.effect_size = v;
    }
    if let Some(v) = read(
        "alpha",
        &|v| (stats::MIN_ALPHA..0.5).contains(&v),
        "a significance level in [1e-10, 0.5)",
    )? {
        input.alpha = v;
    }
    if let Some(v) = read(
        "power",
        &|v| v > 0.0 && v <= stats::MAX_POWER,
        "a power in (0, 0.9999]",
    )? {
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

/// The valid participants' outcomes and answers of one mode, from the
/// store's rows and the plan snapshots.
fn outcomes(
    rows: &[store::ValidAnswer],
    plans: &BTreeMap<i64, PlanSnapshot>,
) -> (Vec<ParticipantOutcome>, Vec<AnswerOutcome>) {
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
    (participants, answers)
}

/// Gathers and analyses the valid participants of `mode`: the reads here,
/// the scoring and the statistics on the compute threads
/// ([`super::Compute`]).
pub async fn analysis_for(
    state: &AppState,
    mode: Mode,
    planner: PlannerInput,
) -> Result<AnalysisView, WebError> {
    let rows = store::valid_answers(&state.pool, &state.config.study.id, mode).await?;
    let plans = store::plan_snapshots(&mut *state.pool.acquire().await?).await?;
    let conditions = state.config.study.active_conditions.clone();
    state
        .compute
        .run("the live analysis", move || {
            let (participants, answers) = outcomes(&rows, &plans);
            let helpful_points = answers
                .iter()
                .filter_map(|a| Some((a.helpful_environments?, i64::from(a.confidence_score))))
                .collect();
            AnalysisView {
                mode,
                helpful_points,
                analysis: analysis::analyse(&conditions, &participants, &answers, planner),
            }
        })
        .await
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

/// Renders every plot of an analysed mode (on the compute threads).
pub async fn plots_for(state: &AppState, view: &AnalysisView) -> Result<Plots, WebError> {
    state.ready()?;
    let (arrivals, completions) =
        store::arrival_times(&state.pool, &state.config.study.id, view.mode).await?;
    let questions = state.ready()?.plan.questions.len();
    let (shared, view) = (state.clone(), view.clone());
    state
        .compute
        .run("drawing the plots", move || {
            Ok(Plots {
                confidence: confidence_plot(&view.analysis, questions),
                strategies: strategy_plot(&shared.ready()?.snapshot),
                helpful: helpful_plot(&view),
                arrivals: plots::arrivals_over_time(&arrivals, &completions),
            })
        })
        .await?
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

/// Arrivals and completions of `mode` over time (drawn on the compute
/// threads).
pub async fn arrivals_plot(state: &AppState, mode: Mode) -> Result<String, WebError> {
    let (arrivals, completions) =
        store::arrival_times(&state.pool, &state.config.study.id, mode).await?;
    state
        .compute
        .run("drawing the plot", move || {
            plots::arrivals_over_time(&arrivals, &completions)
        })
        .await
}

/// `GET /admin/plots/{name}?mode=live`: `confidence.svg`, `strategies.svg`,
/// `helpful.svg`, `arrivals.svg`, or the fit's `fit.svg` and
/// `recovery.svg` (the fit cache's, drawn when it was computed: a "no data
/// yet" panel while it is being computed).
pub async fn plot_svg(
    State(state): State<AppState>,
    Path(name): Path<String>,
    Query(params): Query<HashMap<String, String>>,
) -> Result<Response, WebError> {
    const NAMES: [&str; 6] = [
        "confidence.svg",
        "strategies.svg",
        "helpful.svg",
        "arrivals.svg",
        "fit.svg",
        "recovery.svg",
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
        "strategies.svg" => {
            let shared = state.clone();
            state
                .compute
                .run("drawing the plot", move || {
                    Ok::<_, WebError>(strategy_plot(&shared.ready()?.snapshot))
                })
                .await??
        }
        "arrivals.svg" => arrivals_plot(&state, mode).await?,
        "fit.svg" | "recovery.svg" => {
            let answer = state.fits.latest(&state, mode).await?;
            let drawn = if name == "fit.svg" {
                answer.fit.map(|f| f.plot.clone())
            } else {
                answer.recovery_plot
            };
            match drawn {
                Some(svg) => svg.to_string(),
                None if name == "fit.svg" => plots::model_fit(&[], 0, ""),
                None => plots::recovery_matrix(&Default::default()),
            }
        }
        plot => {
            let view = analysis_for(&state, mode, PlannerInput::default()).await?;
            let confidence = plot == "confidence.svg";
            let questions = state.ready()?.plan.questions.len();
            state
                .compute
                .run("drawing the plot", move || {
                    if confidence {
                        confidence_plot(&view.analysis, questions)
                    } else {
                        helpful_plot(&view)
                    }
                })
                .await?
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
