//! The command line (clap). Each subcommand lives in its own module; errors
//! that come from bad input exit with code 2 and name the bad value.

mod backup;
mod evaluate;
mod export;
mod fit;
mod healthcheck;
mod model;
mod pilot;
mod precompute;
mod preflight;
mod progress;
mod select;
mod serve;
mod simulate;
mod trajectory;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use crate::config::Config;

#[derive(Parser)]
#[command(
    name = "exemplar",
    version,
    about = "Teach a car's reward function by examples: the domain, the teaching, the study server"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Precompute the optimal trajectory of every (environment, hypothesis) pair, with a disk cache.
    Precompute(precompute::PrecomputeArgs),
    /// Show one optimal trajectory: controls, states, features, reward, strategy.
    Trajectory(trajectory::TrajectoryArgs),
    /// Print every model constant, Θ, θ*, the features and their normalisation.
    Model(model::ModelArgs),
    /// Run the study server (participants' pages, /healthz, /readyz).
    Serve(serve::ServeArgs),
    /// Select every condition's training sequence (greedy under each user
    /// model, with the τ/λ search, coverage and the random baselines) and
    /// the test questions.
    Select(select::SelectArgs),
    /// Evaluate every condition's sequence under every user model (Table 2)
    /// and count examples per strategy (Fig. 2).
    Evaluate(evaluate::EvaluateArgs),
    /// The in-silico pilot: every condition's predicted test performance
    /// (expected accuracy, expected confidence score, choice distributions)
    /// for a learner of every user model.
    Pilot(pilot::PilotArgs),
    /// Write the admin exports (CSV files, codebook, study.json, bundle.zip)
    /// from the database file, read-only (also while the server runs).
    Export(export::ExportArgs),
    /// Fit the user models to the answers in a study's database (maximum
    /// likelihood with a lapse rate; AIC, BIC, bootstrap), or with
    /// --recovery N check that the planned study can tell them apart
    Fit(fit::FitArgs),
    /// Copy the database consistently while the server runs (VACUUM INTO),
    /// with the worker-id key beside it.
    Backup(backup::BackupArgs),
    /// Ask a running server whether it is ready (GET /readyz): exit 0 if so.
    Healthcheck(healthcheck::HealthcheckArgs),
    /// Simulated participants take the whole journey over HTTP against a
    /// running server (random answers, or a user model's), with a summary.
    Simulate(simulate::SimulateArgs),
    /// Check that a configuration is ready for a live study (consent,
    /// direct links, completion code, admin token and cookie, proxy, domain
    /// cache, database, backups): one line per check; exit 1 if any fails.
    Preflight(preflight::PreflightArgs),
}

/// Options shared by every command that needs the precomputed domain: the
/// configuration file and the command line's overrides of its domain
/// settings (defaults → file → environment → these; see [`Config::load`]).
#[derive(Args, Debug, Clone)]
pub struct DomainArgs {
    /// Configuration file (TOML, see docs/study.example.toml) [env:
    /// EXEMPLAR_CONFIG; default: none, the built-in settings].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Directory of the precompute cache [env: EXEMPLAR_CACHE_DIR; default: ./data/cache].
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Compute only every K-th environment (a reduced grid for quick runs;
    /// 1 = all) [env: EXEMPLAR_EVERY; default: 1].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub every: Option<u32>,
    #[command(flatten)]
    pub precompute: PrecomputeFlags,
    /// Recompute even if a valid cache exists (the cache is then rewritten).
    #[arg(long)]
    pub no_cache: bool,
}

impl DomainArgs {
    /// What `--no-cache` asks of the domain's cache.
    pub fn cache_use(&self) -> crate::driving::cache::CacheUse {
        if self.no_cache {
            crate::driving::cache::CacheUse::Recompute
        } else {
            crate::driving::cache::CacheUse::Reuse
        }
    }
}

/// The `[precompute]` settings as command-line options, each named as its
/// key (`--refine-min-gain` sets `refine_min_gain`); applied by their serde
/// names, so a key is written here and in [`crate::driving::library::PrecomputeTuning`]
/// only (a test checks the two agree).
#[derive(Args, Debug, Clone, Default, serde::Serialize)]
pub struct PrecomputeFlags {
    /// At most this many interacting hypotheses solved individually per
    /// environment (the precompute's main accuracy/speed trade-off).
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine: Option<usize>,
    /// iLQR iterations of each refinement solve.
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine_iterations: Option<usize>,
    /// Stop refining an environment after this many consecutive solves
    /// that each gained less than --refine-min-gain.
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine_patience: Option<usize>,
    /// Relative reward gain below which a refinement solve counts as
    /// finding nothing new (e.g. 0.003).
    #[arg(long, value_parser = parse_min_gain)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine_min_gain: Option<f64>,
    /// Rounds of midpoint blends between neighbouring hypotheses'
    /// candidates (0 = none).
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub blend_rounds: Option<usize>,
    /// iLQR iterations per ε of the exact polish of the interacting
    /// environments' best candidates (0 = none).
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact_polish_iterations: Option<usize>,
    /// At most this many candidates polished per interacting environment.
    #[arg(long)]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact_polish_candidates: Option<usize>,
}

impl DomainArgs {
    /// The configuration with these options applied last.
    pub fn load_config(&self) -> Result<Config, UsageError> {
        load_config(self.config.as_deref(), |c| {
            self.apply(c);
            Ok(())
        })
    }

    /// Sets the configuration's domain settings these options give.
    pub fn apply(&self, c: &mut Config) {
        fn set<T: Clone>(slot: &mut T, value: &Option<T>) {
            if let Some(v) = value {
                *slot = v.clone();
            }
        }
        set(&mut c.cache_dir, &self.cache_dir);
        set(&mut c.every, &self.every);
        crate::config::merge_keys(&mut c.precompute, &self.precompute)
            .expect("every flag is a key of [precompute]");
    }
}

/// [`Config::load`], its errors (all from the user's file, environment or
/// options) as usage errors.
pub fn load_config(
    file: Option<&std::path::Path>,
    command_line: impl FnOnce(&mut Config) -> anyhow::Result<()>,
) -> Result<Config, UsageError> {
    Config::load(file, command_line).map_err(|e| UsageError(format!("{e:#}")))
}

fn parse_min_gain(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("{s:?} is not a number (e.g. 0.003)"))?;
    crate::config::check_min_gain(v)
}

/// An error caused by the user's input: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

pub fn main() -> ExitCode {
    init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Precompute(a) => precompute::run(a).map(|()| ExitCode::SUCCESS),
        Command::Trajectory(a) => trajectory::run(a).map(|()| ExitCode::SUCCESS),
        Command::Model(a) => model::run(a).map(|()| ExitCode::SUCCESS),
        Command::Serve(a) => serve::run(a).map(|()| ExitCode::SUCCESS),
        Command::Select(a) => select::run(a).map(|()| ExitCode::SUCCESS),
        Command::Evaluate(a) => evaluate::run(a).map(|()| ExitCode::SUCCESS),
        Command::Pilot(a) => pilot::run(a).map(|()| ExitCode::SUCCESS),
        Command::Export(a) => export::run(a).map(|()| ExitCode::SUCCESS),
        Command::Fit(a) => fit::run(a).map(|()| ExitCode::SUCCESS),
        Command::Backup(a) => backup::run(a).map(|()| ExitCode::SUCCESS),
        Command::Healthcheck(a) => healthcheck::run(a).map(|()| ExitCode::SUCCESS),
        Command::Simulate(a) => simulate::run(a).map(|()| ExitCode::SUCCESS),
        Command::Preflight(a) => preflight::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            if let Some(u) = e.downcast_ref::<UsageError>() {
                eprintln!("error: {u}");
                ExitCode::from(2)
            } else {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        }
    }
}

fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let json = std::env::var("EXEMPLAR_LOG_JSON").is_ok_and(|v| v == "1");
    // A log that cannot be written (its disk full, a closed pipe) must not
    // take requests down with it: by default the subscriber reports such a
    // failure with `eprintln!`, which panics when stderr is that same full
    // disk, dropping the connection of whichever request logged (issue 27).
    // Colour codes only for a person at a terminal: a log file, journald or
    // a container's log gets plain text (and NO_COLOR is honoured).
    let colour = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("NO_COLOR").is_none();
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(colour)
        .with_writer(std::io::stderr)
        .log_internal_errors(false);
    if json {
        builder.json().init();
    } else {
        builder.init();
    }
}
