//! `exemplar serve`: the study server. Start-up loads the configuration,
//! opens the database, binds, and precomputes (or loads) the domain in the
//! background while `/healthz` already answers; `/readyz` turns 200 when
//! the domain and plan are ready. Ctrl-C or SIGTERM stops it gracefully.

use std::path::PathBuf;

use clap::Args;

use crate::config::{Config, Overrides};
use crate::driving::library::Domain;
use crate::study::plan::StudyPlan;
use crate::web::{Application, Preparation};

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on [default: 127.0.0.1:3000].
    #[arg(long, env = "EXEMPLAR_BIND")]
    pub bind: Option<String>,
    /// SQLite database file [default: ./data/exemplar.db].
    #[arg(long, env = "EXEMPLAR_DB")]
    pub db: Option<PathBuf>,
    /// Precompute cache directory [default: ./data/cache].
    #[arg(long, env = "EXEMPLAR_CACHE_DIR")]
    pub cache_dir: Option<PathBuf>,
    /// Study configuration (TOML) [default: the built-in one].
    #[arg(long, env = "EXEMPLAR_CONFIG")]
    pub config: Option<PathBuf>,
    /// Serve a reduced grid of every K-th environment (for trials).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub every: Option<u32>,
    /// Recompute the domain even if a valid cache exists.
    #[arg(long)]
    pub no_cache: bool,
    /// Load and validate the configuration (defaults, file, environment,
    /// options), print it as JSON (the admin token only as set or not),
    /// and exit without starting.
    #[arg(long)]
    pub check_config: bool,
}

/// The plan served: teaching's selection of every condition's training
/// sequence and of the test questions, with the default teaching
/// configuration (seed 1), reproducible to the bit. On a reduced grid where
/// teaching cannot select (e.g. no test environment of some strategy), the
/// deterministic stand-in plan, with a warning, so the journey can still be
/// tried.
fn teaching_plan(domain: &Domain) -> anyhow::Result<StudyPlan> {
    let config = crate::teaching::TeachingConfig::default();
    match crate::teaching::plan(domain, &config) {
        Ok(plan) => {
            for c in &plan.conditions {
                tracing::info!(
                    "condition {}: environments {:?}",
                    c.condition.name(),
                    c.environment_ids
                );
            }
            Ok(StudyPlan::from_teaching(&plan))
        }
        Err(e) => {
            tracing::warn!(
                "teaching could not select a plan on this domain ({e}); serving the deterministic stand-in plan (StudyPlan::for_tests)"
            );
            anyhow::ensure!(
                domain.env_ids.len() >= 12,
                "the stand-in plan needs at least 12 environments (use a smaller --every)"
            );
            Ok(StudyPlan::for_tests(domain))
        }
    }
}

pub fn run(args: ServeArgs) -> anyhow::Result<()> {
    let config = Config::load(&Overrides {
        config_file: args.config,
        bind: args.bind,
        db: args.db,
        cache_dir: args.cache_dir,
        every: args.every,
    })?;
    if args.check_config {
        println!("{}", serde_json::to_string_pretty(&config.to_json())?);
        return Ok(());
    }
    let settings = super::precompute::settings_for(&super::DomainArgs {
        cache_dir: config.cache_dir.clone(),
        every: config.every,
        refine: None,
        refine_iterations: None,
        refine_patience: None,
        refine_min_gain: None,
        blend_rounds: None,
        exact_polish_iterations: None,
        exact_polish_candidates: None,
        no_cache: args.no_cache,
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let result = runtime.block_on(async move {
        let app = Application::build(
            config,
            Preparation::Precompute {
                settings,
                use_cache: !args.no_cache,
                plan: Box::new(teaching_plan),
            },
        )
        .await?;
        app.run_until(shutdown_signal()).await
    });
    // A precompute still running in the background must not hold the exit
    // (its cache file is written atomically, so stopping it is safe).
    runtime.shutdown_timeout(std::time::Duration::from_secs(2));
    result
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
    tracing::info!("shutting down: finishing in-flight requests");
}
