//! `exemplar preflight`: every check a live study needs (`crate::preflight`),
//! one line each with pass or fail and how to fix it; exit 1 if any fails.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use super::{DomainArgs, UsageError};

#[derive(Args, Debug)]
pub struct PreflightArgs {
    /// SQLite database file [env: EXEMPLAR_DB; default: ./data/exemplar.db].
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// The configuration file and the domain's settings the server will be
    /// started with (the cache is checked against them).
    #[command(flatten)]
    pub domain: DomainArgs,
    /// Print the outcome as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Exit 0 when every check passes, 1 when one fails, 2 for a configuration
/// that does not load.
pub fn run(args: PreflightArgs) -> anyhow::Result<ExitCode> {
    if args.domain.no_cache {
        return Err(UsageError(
            "--no-cache has no meaning here: preflight computes nothing".into(),
        )
        .into());
    }
    let config = super::load_config(args.domain.config.as_deref(), |c| {
        if let Some(d) = &args.db {
            c.db = d.clone();
        }
        args.domain.apply(c);
        Ok(())
    })?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let facts = runtime.block_on(crate::preflight::gather(&config));
    let report = crate::preflight::evaluate(&config, &facts);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    Ok(if report.ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
