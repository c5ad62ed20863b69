//! The exports: `participants.csv`, `responses.csv`, `training.csv`, their
//! `codebook.csv`, `study.json`, and `bundle.zip` with all of them. Each
//! CSV's header and its codebook rows come from one column list, so they
//! cannot drift apart. Rows are read from one read transaction (a
//! consistent snapshot, also while participants keep answering) and
//! streamed: the first bytes leave at once and memory stays bounded (the
//! per-participant scores, a few bytes each, are the only thing held).
//! `exemplar export` writes the same files offline through the same code.

//!
//! - `columns`: each file's columns (header and codebook rows);
//! - `writer`: the chunked CSV writer and its cell formats;
//! - `tables`: the rows of each CSV file;
//! - `description`: `study.json`;
//! - `approvals`: the platforms' approval files;
//! - `bundle`: every file from one snapshot, and `bundle.zip`;
//! - `handlers`: the HTTP handlers.

pub mod approvals;
mod bundle;
mod columns;
mod description;
mod fits;
mod handlers;
mod tables;
mod writer;

use std::collections::HashMap;

use super::super::error::WebError;
use crate::study::Mode;

pub use bundle::{all_files, bundle, zip_files};
pub use columns::{
    APPROVAL_FILES, CODEBOOK_COLUMNS, Column, FILES, MTURK_APPROVAL_COLUMNS, PARTICIPANT_COLUMNS,
    PROLIFIC_APPROVAL_COLUMNS, RESPONSE_COLUMNS, TRAINING_COLUMNS,
};
pub use description::{PlanEntry, StudyDescription, study_description};
pub use fits::ExportedFit;
pub use handlers::{
    export_bundle_zip, export_codebook_csv, export_participants_csv, export_responses_csv,
    export_study_json, export_training_csv,
};
pub use tables::{CsvFile, stream_file};
pub use writer::{Chunks, neutralise};

/// What an export includes.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportFilter {
    /// One mode (live by default) or every mode.
    pub mode: Option<Mode>,
    /// Include participants excluded from analysis (flagged) or not.
    pub include_excluded: bool,
    /// Participants in progress last active before this time (ms) are
    /// expired (the dashboard's in-progress cutoff; not a query parameter).
    pub expired_before_ms: i64,
}

impl Default for ExportFilter {
    fn default() -> Self {
        ExportFilter {
            mode: Some(Mode::Live),
            include_excluded: true,
            expired_before_ms: crate::store::now_ms()
                - crate::config::StudyConfig::default().in_progress_cutoff_minutes as i64 * 60_000,
        }
    }
}

impl ExportFilter {
    /// `mode` (sandbox, live, debug or all; default live) and `excluded`
    /// (include or omit; default include). A bad value is a 400 naming it.
    pub fn parse(params: &HashMap<String, String>) -> Result<ExportFilter, WebError> {
        let mut f = ExportFilter::default();
        for (k, v) in params {
            match k.as_str() {
                "mode" if v == "all" => f.mode = None,
                "mode" => {
                    f.mode = Some(
                        v.parse::<Mode>()
                            .map_err(|e| WebError::AdminInvalid(format!("mode: {e}, or all")))?,
                    )
                }
                "excluded" => {
                    f.include_excluded = match v.as_str() {
                        "include" => true,
                        "omit" => false,
                        _ => {
                            return Err(WebError::AdminInvalid(format!(
                                "excluded: {v:?} is not include or omit"
                            )));
                        }
                    }
                }
                _ => {
                    return Err(WebError::AdminInvalid(format!(
                        "{k}: not a filter of the exports (mode, excluded)"
                    )));
                }
            }
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::web::extract::params;

    #[test]
    fn export_filters_default_to_live_with_excluded_and_name_bad_values() {
        let d = ExportFilter::parse(&params(&[])).unwrap();
        assert_eq!((d.mode, d.include_excluded), (Some(Mode::Live), true));
        let f = ExportFilter::parse(&params(&[("mode", "all"), ("excluded", "omit")])).unwrap();
        assert_eq!((f.mode, f.include_excluded), (None, false));
        for (k, v) in [("mode", "prod"), ("excluded", "yes"), ("format", "xlsx")] {
            let e = ExportFilter::parse(&params(&[(k, v)]))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(k), "{e}");
        }
    }
}
