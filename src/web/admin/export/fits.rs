//! The fits of `study.json`: per stored plan and exported mode, the user
//! models fitted to exactly the valid answers the export reads (the fit
//! cache's when it holds the same data, else computed here with the same
//! resamples and seed).

use super::super::super::AppState;
use super::super::super::error::WebError;
use super::super::fit_view::{FitView, RESAMPLES, SEED, choices_under, fit_plot};
use crate::store;
use crate::study::Mode;
use crate::study::fit::report::{FitReport, report};
use crate::study::fit::{Choice, Design};
use crate::teaching::DistanceTable;
use serde::Serialize;

/// One stored plan's fit to one mode's valid participants, as `study.json`
/// holds it.
#[derive(Debug, Serialize)]
pub struct ExportedFit {
    pub plan_id: i64,
    pub mode: Mode,
    /// Valid participants of the mode (under any plan) and the sum of
    /// their ids: the data version the fit is of.
    pub version: (i64, i64),
    /// Valid participants of the mode who answered under this plan.
    pub answered_under_plan: usize,
    /// Of those, without exactly one answer to each of its questions.
    pub left_out: usize,
    /// The fit report as `GET /admin/api/fit` gives it (without the
    /// wall-clock `seconds`, so that two exports of the same data are
    /// byte-identical), or why there is none (`not_computable`, `reason`).
    pub fit: serde_json::Value,
}

/// Why an exported fit is missing, in the form every "not computable" has.
#[derive(Serialize)]
struct Refusal {
    not_computable: String,
    reason: &'static str,
}

/// The fits of `study.json` under way: everything read, the fits that
/// had to be computed running on blocking threads. The bundle starts them
/// before it writes the CSVs, which then overlap the computation.
pub struct PendingFits(Vec<PendingFit>);

/// One entry of [`PendingFits`].
struct PendingFit {
    entry: ExportedFit,
    report: Pending,
}

/// Where an exported fit's report comes from.
enum Pending {
    /// Nothing to fit: `entry.fit` says why.
    Nothing,
    /// The cache's, of the same plan and data.
    Cached(FitReport),
    /// Being computed. `offer`: the valid participants of the mode, when
    /// the plan is the served one (its fit then goes to the cache too).
    Computing {
        handle: tokio::task::JoinHandle<Result<FitReport, String>>,
        offer: Option<usize>,
    },
}

/// Starts the fits of `study.json`: for every stored plan and every mode in
/// `modes`, the fit of the valid participants who answered under it, read
/// through `conn` (the export's read transaction, so of exactly the data
/// exported). A fit the cache holds for the same plan and data version is
/// taken from it; any other is computed here on a blocking thread, as the
/// cache would (the same resamples and seed), so the numbers are the same
/// either way. A plan made on another domain, or without participants, is
/// a "not computable" with its reason.
///
/// Reads through `conn` now; the fits that have to be computed run while
/// the caller goes on ([`PendingFits::finish`] collects them).
pub async fn start_export_fits(
    state: &AppState,
    conn: &mut sqlx::SqliteConnection,
    modes: &[Mode],
    plans: &std::collections::BTreeMap<i64, crate::study::snapshot::PlanSnapshot>,
) -> Result<PendingFits, WebError> {
    let ready = state.ready()?;
    let study = &state.config.study.id;
    let mut out = Vec::new();
    for &mode in modes {
        let version = store::valid_set_version(&mut *conn, study, mode).await?;
        let per_plan = store::valid_per_plan(&mut *conn, study, mode).await?;
        let cached = state
            .fits
            .last(mode)
            .filter(|f| f.version == version && f.plan_id == ready.plan_id);
        // The answers are read only if a fit has to be computed.
        let mut rows: Option<Vec<store::ValidAnswer>> = None;
        for (&plan_id, snapshot) in plans {
            let answered = per_plan
                .iter()
                .find(|(p, _)| *p == Some(plan_id))
                .map_or(0, |&(_, n)| n as usize);
            let mut entry = ExportedFit {
                plan_id,
                mode,
                version,
                answered_under_plan: answered,
                left_out: 0,
                fit: serde_json::Value::Null,
            };
            let report = if answered == 0 {
                entry.fit =
                    serde_json::to_value(crate::study::stats::NotComputable::NoParticipants)
                        .map_err(anyhow::Error::from)?;
                Pending::Nothing
            } else if let Some(view) = cached.as_ref().filter(|_| plan_id == ready.plan_id) {
                Pending::Cached(view.report.clone())
            } else {
                if rows.is_none() {
                    rows = Some(store::valid_answers(&mut *conn, study, mode).await?);
                }
                let rows = rows.as_deref().unwrap_or_default();
                let (choices, everyone) = choices_under(rows, plan_id);
                Pending::Computing {
                    handle: compute_for_export(state, ready, plan_id, snapshot, choices),
                    offer: (plan_id == ready.plan_id).then_some(everyone),
                }
            };
            out.push(PendingFit { entry, report });
        }
    }
    Ok(PendingFits(out))
}

impl PendingFits {
    /// Waits for the fits under way; the served plan's goes to the cache
    /// too, so the next export and dashboard view of the same data read it.
    pub async fn finish(self, state: &AppState) -> Result<Vec<ExportedFit>, WebError> {
        let mut out = Vec::new();
        for PendingFit { mut entry, report } in self.0 {
            let report = match report {
                Pending::Nothing => {
                    out.push(entry);
                    continue;
                }
                Pending::Cached(r) => Ok(r),
                Pending::Computing { handle, offer } => {
                    let computed = handle
                        .await
                        .map_err(|e| anyhow::anyhow!("the export's fit failed: {e}"))?;
                    if let (Ok(r), Some(everyone)) = (&computed, offer) {
                        state.fits.offer(
                            FitView {
                                version: entry.version,
                                plan_id: entry.plan_id,
                                left_out: everyone - r.participants,
                                report: r.clone(),
                                plot: fit_plot(r, entry.mode).into(),
                            },
                            entry.mode,
                        );
                    }
                    computed
                }
            };
            match report {
                Ok(report) => {
                    entry.left_out = entry
                        .answered_under_plan
                        .saturating_sub(report.participants);
                    let mut v = serde_json::to_value(&report).map_err(anyhow::Error::from)?;
                    if let Some(o) = v.as_object_mut() {
                        o.remove("seconds");
                    }
                    entry.fit = v;
                }
                Err(why) => {
                    entry.fit = serde_json::to_value(Refusal {
                        not_computable: why,
                        reason: "plan_not_fittable",
                    })
                    .map_err(anyhow::Error::from)?
                }
            }
            out.push(entry);
        }
        Ok(out)
    }
}

/// Starts the fit of `choices` (the valid answers under plan `plan_id`) on
/// a blocking thread, as the cache computes it; the served plan's design is
/// the cache's when built, another plan's is built here on the served
/// domain. Err: why the plan cannot be fitted.
fn compute_for_export(
    state: &AppState,
    ready: &crate::web::Ready,
    plan_id: i64,
    snapshot: &crate::study::snapshot::PlanSnapshot,
    choices: Vec<Choice>,
) -> tokio::task::JoinHandle<Result<FitReport, String>> {
    let design = (plan_id == ready.plan_id)
        .then(|| state.fits.built_design())
        .flatten();
    let (domain, key) = (ready.domain.clone(), ready.snapshot.domain_key.clone());
    let snapshot = snapshot.clone();
    tokio::task::spawn_blocking(move || {
        let built;
        let design = match &design {
            Some(d) => &d.0,
            None => {
                let star = snapshot.theta_star_index;
                if star >= domain.hypotheses.len() {
                    return Err(format!(
                        "the plan teaches hypothesis {star}, but the served domain's Θ has {}",
                        domain.hypotheses.len()
                    ));
                }
                let table = DistanceTable::from_domain(&domain, star);
                built = Design::of_snapshot(&domain, key.as_deref(), &table, &snapshot)
                    .map_err(|e| e.to_string())?;
                &built
            }
        };
        let (responses, _) = design.responses(&choices);
        report(design, &responses, RESAMPLES, SEED).map_err(|e| e.to_string())
    })
}
