//! `exemplar serve`: the study server. Start-up loads the configuration,
//! opens the database, binds, and precomputes (or loads) the domain in the
//! background while `/healthz` already answers; `/readyz` turns 200 when
//! the domain and plan are ready. Ctrl-C or SIGTERM stops it gracefully.

use std::path::PathBuf;

use clap::Args;

use super::DomainArgs;
use crate::driving::library::Domain;
use crate::study::plan::StudyPlan;
use crate::teaching::TeachingConfig;
use crate::web::{Application, Preparation};

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on [env: EXEMPLAR_BIND; default: 127.0.0.1:3000].
    #[arg(long)]
    pub bind: Option<String>,
    /// SQLite database file [env: EXEMPLAR_DB; default: ./data/exemplar.db].
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// The configuration file, the cache and the domain's settings
    /// (--every serves a reduced grid, for trials).
    #[command(flatten)]
    pub domain: DomainArgs,
    /// Load and validate the configuration (defaults, file, environment,
    /// options), print it as JSON (the admin token only as set or not),
    /// and exit without starting.
    #[arg(long)]
    pub check_config: bool,
}

/// The plan served: teaching's selection of every condition's training
/// sequence and of the test questions with the configuration's teaching
/// settings, reproducible to the bit. On a reduced grid where teaching
/// cannot select (e.g. no test environment of some strategy), the
/// deterministic stand-in plan, with a warning, so the journey can still be
/// tried.
fn teaching_plan(domain: &Domain, config: &TeachingConfig) -> anyhow::Result<StudyPlan> {
    match crate::teaching::plan(domain, config) {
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
    let config = super::load_config(args.domain.config.as_deref(), |c| {
        if let Some(b) = &args.bind {
            c.bind = b.clone();
        }
        if let Some(d) = &args.db {
            c.db = d.clone();
        }
        args.domain.apply(c);
        Ok(())
    })?;
    if args.check_config {
        // The study's texts are the configuration's too (`serve` reads them
        // in `Application::build`, before it binds or creates anything).
        crate::web::texts::StudyTexts::load(&config.study)
            .map_err(|e| super::UsageError(e.to_string()))?;
        println!("{}", serde_json::to_string_pretty(&config.to_json())?);
        return Ok(());
    }
    let settings = config.precompute_settings();
    let teaching = config.teaching_config()?;
    let cache = args.domain.cache_use();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let checked = config.clone();
    let result = runtime.block_on(async move {
        let app = Application::build(
            config,
            Preparation::Precompute {
                settings,
                cache,
                plan: Box::new(move |domain: &Domain| teaching_plan(domain, &teaching)),
            },
        )
        .await
        // A study text that cannot be used, a database in use by another
        // server, or a database, folder or key the server cannot use: the
        // operator's to fix, exit 2 naming it.
        .map_err(|e| {
            let refusal = e
                .downcast_ref::<crate::web::texts::TextError>()
                .map(ToString::to_string)
                .or_else(|| {
                    e.downcast_ref::<crate::store::checks::StartupRefusal>()
                        .map(ToString::to_string)
                })
                .or_else(|| {
                    e.downcast_ref::<crate::store::DatabaseInUse>()
                        .map(ToString::to_string)
                });
            match refusal {
                Some(message) => anyhow::Error::new(super::UsageError(message)),
                None => e,
            }
        })?;
        // What `exemplar preflight` would say, as warnings: a pilot may run
        // with them, a live study should not.
        crate::preflight::log_at_startup(&checked).await;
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
