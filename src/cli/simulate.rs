//! `exemplar simulate`: simulated participants take the real journey over
//! HTTP against a running server (see `crate::simulate`), then a summary
//! table (or `--json`). Exit 0 when every participant completed or was
//! refused on entry, 1 when some are unfinished, 2 for bad input.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::UsageError;
use crate::simulate::{self, AnswerModel, EntryMix, SimConfig};

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// The server's base URL (plain HTTP; loopback unless --allow-remote).
    #[arg(long)]
    pub url: String,
    /// How many participants take part in all.
    #[arg(long, value_parser = positive, allow_hyphen_values = true)]
    pub participants: usize,
    /// How many take part at the same time.
    #[arg(long, value_parser = positive, allow_hyphen_values = true)]
    pub concurrency: usize,
    /// How test questions are answered: random, or a user model's learner
    /// (exact, det-reward, det-euclid, strategy, prob-reward, prob-euclid:
    /// needs the admin token).
    #[arg(long, default_value = "random", value_parser = parse_model)]
    pub model: AnswerModel,
    /// Seed of every answer and pause.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The link participants arrive by: mturk (sandbox), prolific (live),
    /// direct (debug), or mixed (in turn).
    #[arg(long, default_value = "mixed", value_parser = parse_entry)]
    pub entry: EntryMix,
    /// Submit each page at once instead of after a human-like pause.
    #[arg(long)]
    pub no_pauses: bool,
    /// Scale the pauses (0.1 = ten times faster than a person).
    #[arg(long, default_value_t = 1.0, value_parser = parse_pace)]
    pub pace: f64,
    /// Stop everything after this many seconds and report.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub max_seconds: u64,
    /// How long a participant retries while the server is unreachable or
    /// failing (5xx), before giving up.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(0..=86_400))]
    pub retry_seconds: u64,
    /// Per request.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=600))]
    pub request_timeout_secs: u64,
    /// The admin token (for --model other than random).
    #[arg(long, env = "EXEMPLAR_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Write every acknowledged answer as a JSON line to FILE.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Allow a server that is not on this machine's loopback.
    #[arg(long)]
    pub allow_remote: bool,
    /// Part of the simulated worker ids (default: from the clock).
    #[arg(long)]
    pub run_id: Option<String>,
}

fn positive(s: &str) -> Result<usize, String> {
    match s.trim().parse::<i64>() {
        Ok(n) if n >= 1 => Ok(n as usize),
        Ok(n) => Err(format!("{n} is not positive: give at least 1")),
        Err(_) => Err(format!("{s:?} is not a whole number")),
    }
}

fn parse_model(s: &str) -> Result<AnswerModel, String> {
    s.parse()
}

fn parse_entry(s: &str) -> Result<EntryMix, String> {
    s.parse()
}

fn parse_pace(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s:?} is not a positive number (e.g. 0.1)")),
    }
}

/// The run's settings from the arguments; bad values are usage errors.
pub fn config(args: &SimulateArgs) -> Result<SimConfig, UsageError> {
    let url = simulate::parse_base_url(&args.url, args.allow_remote).map_err(UsageError)?;
    let mut c = SimConfig::new(url);
    c.participants = args.participants;
    c.concurrency = args.concurrency;
    c.model = args.model;
    c.seed = args.seed;
    c.entry = args.entry;
    c.pace = (!args.no_pauses).then_some(args.pace);
    c.max_duration = Duration::from_secs(args.max_seconds);
    c.retry_budget = Duration::from_secs(args.retry_seconds);
    c.request_timeout = Duration::from_secs(args.request_timeout_secs);
    c.admin_token = args.admin_token.clone().filter(|t| !t.is_empty());
    c.record = args.record.clone();
    c.allow_remote = args.allow_remote;
    if let Some(id) = &args.run_id {
        c.run_id = id.clone();
    }
    c.check().map_err(UsageError)?;
    Ok(c)
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let config = config(&args)?;
    let progress = if std::io::stderr().is_terminal() && !args.json {
        let bar = ProgressBar::new(config.participants as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} participants, {msg}",
            )?
            .progress_chars("=> "),
        );
        bar.enable_steady_tick(Duration::from_millis(200));
        bar
    } else {
        ProgressBar::hidden()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let summary = runtime.block_on(simulate::run(config, Some(progress)))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.table());
    }
    if summary.unfinished > 0 {
        anyhow::bail!(
            "{} of {} participants did not finish (see the summary)",
            summary.unfinished,
            summary.requested
        );
    }
    Ok(())
}
