//! `exemplar export`: the admin exports written offline from the database
//! file alone (read-only; safe while the server runs).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::UsageError;
use crate::store;
use crate::study::Mode;
use crate::web::admin::export::{self, ExportFilter};

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The study's SQLite database.
    #[arg(long, env = "EXEMPLAR_DB", default_value = "./data/exemplar.db")]
    pub db: PathBuf,
    /// Directory to write participants.csv, responses.csv, training.csv,
    /// codebook.csv, study.json and bundle.zip into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Which participants: sandbox, live, debug, or all.
    #[arg(long, default_value = "live")]
    pub mode: String,
    /// Leave out participants excluded from analysis (failed the control
    /// question or excluded by hand); by default they are included, flagged.
    #[arg(long)]
    pub omit_excluded: bool,
    /// The study id (default: the only one in the database).
    #[arg(long)]
    pub study_id: Option<String>,
    /// The study's configuration, for its in-progress cutoff (who counts
    /// as expired; who is asked to return on Prolific) [env:
    /// EXEMPLAR_CONFIG; default: the built-in settings, 30 minutes].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let mode = match args.mode.as_str() {
        "all" => None,
        m => Some(
            m.parse::<Mode>()
                .map_err(|e| UsageError(format!("bad --mode: {e}, or all")))?,
        ),
    };
    let config = super::load_config(args.config.as_deref(), |_| Ok(()))?;
    let filter = ExportFilter {
        mode,
        include_excluded: !args.omit_excluded,
        expired_before_ms: store::now_ms() - config.in_progress_cutoff().as_millis() as i64,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let pool = store::open_read_only(&args.db)
            .await
            .map_err(|e| UsageError(format!("{e:#}")))?;
        let study_id = study_id(&pool, args.study_id).await?;
        let files = export::all_files(&pool, &study_id, &filter, None, None, None).await?;
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        let zip = export::zip_files(&files)?;
        let mut written = Vec::new();
        for (name, bytes) in files
            .iter()
            .map(|(n, b)| (*n, b.as_slice()))
            .chain([("bundle.zip", zip.as_slice())])
        {
            let path = args.out.join(name);
            std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
            written.push(serde_json::json!({ "file": path, "bytes": bytes.len() }));
        }
        pool.close().await;
        if args.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({
                    "study_id": study_id,
                    "mode": filter.mode.map_or("all", |m| m.name()),
                    "include_excluded": filter.include_excluded,
                    "files": written,
                }))?
            );
        } else {
            for w in &written {
                println!(
                    "wrote {} ({} bytes)",
                    w["file"].as_str().unwrap_or_default(),
                    w["bytes"]
                );
            }
        }
        anyhow::Ok(())
    })
}

/// The study id given, or the only one in the database (the default id
/// when it holds none yet); several without a choice is a usage error.
pub(super) async fn study_id(
    pool: &sqlx::SqlitePool,
    given: Option<String>,
) -> anyhow::Result<String> {
    let ids = store::study_ids(pool).await?;
    match (given, ids.as_slice()) {
        (Some(id), _) => Ok(id),
        (None, [only]) => Ok(only.clone()),
        (None, []) => Ok(crate::config::StudyConfig::default().id),
        (None, many) => Err(UsageError(format!(
            "the database holds several studies ({}): choose one with --study-id",
            many.join(", ")
        ))
        .into()),
    }
}
