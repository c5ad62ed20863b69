//! `study.json`: what the study was, its configuration, its model, every
//! plan it served, and the user models fitted to each plan's valid
//! participants of every exported mode.

use serde::Serialize;
use sqlx::SqliteConnection;

use super::super::super::AppState;
use super::super::iso_time;
use super::ExportFilter;
use super::fits::{ExportedFit, PendingFits, start_export_fits};
use crate::store;
use crate::study::snapshot::PlanSnapshot;

/// What `study.json` holds.
#[derive(Debug, Serialize)]
pub struct StudyDescription {
    pub software: &'static str,
    pub software_version: &'static str,
    pub exported_at: String,
    pub study_id: String,
    pub filter: serde_json::Value,
    /// The study configuration (None offline, where only the database is read).
    pub configuration: Option<serde_json::Value>,
    /// The model constants, Θ, θ* and the normalisation of the served
    /// domain (None offline).
    pub model: Option<serde_json::Value>,
    /// Every plan the server has served, by id (`plan_id` in the CSVs),
    /// each with its domain's cache key and software version.
    pub plans: Vec<PlanEntry>,
    /// Per stored plan and exported mode, the user models fitted to its
    /// valid participants (`GET /admin/api/fit`'s report, seed
    /// [`super::super::fit_view::SEED`], 200 resamples). None offline
    /// (`exemplar export` loads no domain: use `exemplar fit`).
    pub fits: Option<Vec<ExportedFit>>,
}

#[derive(Debug, Serialize)]
pub struct PlanEntry {
    pub id: i64,
    pub plan: PlanSnapshot,
}

/// Builds `study.json` from the database (plans, answers) and what the
/// server knows; `server` fits the user models (None offline, or before
/// the domain is ready: no fits).
pub async fn study_description(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
    server: Option<&AppState>,
) -> anyhow::Result<StudyDescription> {
    start_study_description(conn, study_id, filter, configuration, model, server)
        .await?
        .finish()
        .await
}

/// `study.json` read, its fits under way ([`PendingFits`]): what is read
/// through `conn` is read now, and the fits are computed while the caller
/// goes on reading (the bundle's CSVs).
pub struct PendingDescription {
    description: StudyDescription,
    fits: Option<(AppState, PendingFits)>,
}

/// Reads `study.json`'s part of the snapshot and starts its fits.
pub async fn start_study_description(
    conn: &mut SqliteConnection,
    study_id: &str,
    filter: &ExportFilter,
    configuration: Option<serde_json::Value>,
    model: Option<serde_json::Value>,
    server: Option<&AppState>,
) -> anyhow::Result<PendingDescription> {
    // In id order (a BTreeMap's).
    let snapshots = store::plan_snapshots(&mut *conn).await?;
    let fits = match server.filter(|s| s.is_ready()) {
        Some(state) => {
            let modes: &[crate::study::Mode] = match &filter.mode {
                Some(m) => std::slice::from_ref(m),
                None => crate::study::Mode::ALL,
            };
            let pending = start_export_fits(state, conn, modes, &snapshots)
                .await
                .map_err(|e| anyhow::anyhow!("the fit of study.json: {e}"))?;
            Some((state.clone(), pending))
        }
        None => None,
    };
    let plans: Vec<PlanEntry> = snapshots
        .into_iter()
        .map(|(id, plan)| PlanEntry { id, plan })
        .collect();
    let description = StudyDescription {
        software: env!("CARGO_PKG_NAME"),
        software_version: env!("CARGO_PKG_VERSION"),
        exported_at: iso_time(store::now_ms()),
        study_id: study_id.to_string(),
        filter: serde_json::json!({
            "mode": filter.mode.map_or("all", |m| m.name()),
            "excluded": if filter.include_excluded { "include" } else { "omit" },
        }),
        configuration,
        model,
        plans,
        fits: None,
    };
    Ok(PendingDescription { description, fits })
}

impl PendingDescription {
    /// `study.json` once its fits are computed.
    pub async fn finish(self) -> anyhow::Result<StudyDescription> {
        let mut d = self.description;
        if let Some((state, pending)) = self.fits {
            d.fits = Some(
                pending
                    .finish(&state)
                    .await
                    .map_err(|e| anyhow::anyhow!("the fit of study.json: {e}"))?,
            );
        }
        Ok(d)
    }
}
