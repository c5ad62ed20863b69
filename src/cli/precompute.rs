//! `exemplar precompute`: run (or load) the precompute and report on it.

use std::collections::BTreeMap;

use clap::Args;
use serde::Serialize;

use super::DomainArgs;
use crate::config::Config;
use crate::driving::cache::{self, LoadReport};
use crate::driving::env::Environment;
use crate::driving::gap::{self, GapChecks, GapReport};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::{
    Domain, EnvIndex, MergeCompletion, PrecomputeStats, Validation, merge_completion,
    validate_theta_star,
};
use crate::driving::margins::MarginReport;

#[derive(Args, Debug)]
pub struct PrecomputeArgs {
    #[command(flatten)]
    pub domain: DomainArgs,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also measure the optimality gap on N random (environment, θ) pairs
    /// against a 32-start reference optimization.
    #[arg(long, value_name = "N")]
    pub check_gap: Option<usize>,
    /// Draw the pairs of --check-gap only where the other car matters.
    #[arg(long)]
    pub gap_interacting_only: bool,
    /// Also measure --check-gap against a reference that optimizes the
    /// exact turning term (each start continued through ε = 1e-3, 1e-4),
    /// reported beside the smoothed reference's gap.
    #[arg(long, requires = "check_gap")]
    pub exact: bool,
    /// Check θ*'s optimum in every environment: on the road, and clear of
    /// the other car wherever some trajectory of the library is.
    #[arg(long)]
    pub validate: bool,
    /// Seed of the random pairs of --check-gap.
    #[arg(long, default_value_t = 1)]
    pub gap_seed: u64,
}

/// Loads or computes the domain the configuration describes (from a valid
/// cache as `cache` allows), with a progress bar on a terminal and log
/// lines otherwise.
pub fn load_domain(config: &Config, cache: cache::CacheUse) -> (Domain, LoadReport) {
    let settings = config.precompute_settings();
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let bar = super::progress::TerminalBar::default();
        cache::load_or_compute_observed(&config.cache_dir, &settings, cache, &bar)
    } else {
        cache::load_or_compute(&config.cache_dir, &settings, cache)
    }
}

#[derive(Serialize)]
struct Report {
    environments: usize,
    hypotheses: usize,
    theta_star_index: usize,
    load: LoadReport,
    precompute: PrecomputeStats,
    library_candidates: usize,
    library_candidates_per_interacting_environment: f64,
    environments_per_class: BTreeMap<&'static str, usize>,
    environments_per_theta_star_strategy: BTreeMap<&'static str, usize>,
    merges: MergeCompletion,
    /// How decisively θ*'s optimum wins over another strategy, and the
    /// ambiguous environments at `[teaching] margin` δ.
    margins: MarginReport,
    /// Against the smoothed reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    gap: Option<GapReport>,
    /// Against the exact reference (with --exact).
    #[serde(skip_serializing_if = "Option::is_none")]
    gap_exact: Option<GapReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    validation: Option<Validation>,
}

pub fn run(args: PrecomputeArgs) -> anyhow::Result<()> {
    let config = args.domain.load_config()?;
    let (domain, load) = load_domain(&config, args.domain.cache_use());
    let mut per_class = BTreeMap::new();
    let mut per_strategy = BTreeMap::new();
    let star = domain.hypotheses.star;
    for (i, lib) in domain.libraries.iter().enumerate() {
        *per_class.entry(lib.class.name()).or_insert(0) += 1;
        let o = domain.optimum(EnvIndex(i), HypIndex(star));
        *per_strategy.entry(o.strategy.name()).or_insert(0) += 1;
    }
    let candidates: usize = domain.libraries.iter().map(|l| l.candidates.len()).sum();
    let interacting = domain.stats.interacting_environments.max(1);
    let (gap, gap_exact) = match args.check_gap {
        Some(n) => {
            let GapChecks { smoothed, exact } = gap::check_gaps(
                &domain,
                n,
                args.gap_seed,
                if args.gap_interacting_only {
                    gap::Pairs::Interacting
                } else {
                    gap::Pairs::Any
                },
                if args.exact {
                    gap::References::SmoothedAndExact
                } else {
                    gap::References::Smoothed
                },
            );
            (Some(smoothed), exact)
        }
        None => (None, None),
    };
    let report = Report {
        environments: domain.env_ids.len(),
        hypotheses: domain.hypotheses.len(),
        theta_star_index: star,
        load,
        precompute: domain.stats.clone(),
        library_candidates: candidates + 2 * domain.hypotheses.len(),
        library_candidates_per_interacting_environment: domain.stats.specific_candidates as f64
            / interacting as f64,
        environments_per_class: per_class,
        environments_per_theta_star_strategy: per_strategy,
        merges: merge_completion(&domain),
        margins: MarginReport::of(&domain, HypIndex(star), config.teaching.margin),
        gap,
        gap_exact,
        validation: args.validate.then(|| validate_theta_star(&domain)),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn print_report(r: &Report) {
    if let Some(v) = &r.validation {
        print_validation(v);
    }
    println!(
        "{} environments x {} hypotheses (theta* = #{})",
        r.environments, r.hypotheses, r.theta_star_index
    );
    if r.load.cache_used {
        println!(
            "loaded from cache {} in {:.2} s",
            r.load.cache_file.display(),
            r.load.seconds
        );
    } else {
        println!(
            "computed in {:.1} s ({}); cache written to {}",
            r.load.seconds,
            r.load.cache_problem.as_deref().unwrap_or(""),
            r.load.cache_file.display()
        );
    }
    print_library(r);
    print_merges(&r.merges);
    print_margins(&r.margins);
    for (what, g) in [("smoothed", &r.gap), ("exact", &r.gap_exact)] {
        let Some(g) = g else { continue };
        print_gap(what, g);
    }
}

/// `--validate`: θ*'s optimum off the road or colliding, and where.
fn print_validation(v: &Validation) {
    println!(
        "validation of theta*'s optimum over {} environments: {} off the road, {} avoidable collisions {:?}, {} unavoidable collisions {:?}",
        v.environments,
        v.off_road.len(),
        v.avoidable_collisions.len(),
        v.avoidable_collisions,
        v.unavoidable_collisions.len(),
        v.unavoidable_collisions
    );
}

/// The library's stages (solves, candidates, seconds) and the environments
/// per class and per strategy of θ*'s optimum.
fn print_library(r: &Report) {
    let s = &r.precompute;
    println!(
        "  goal-only library: {} solves, {:.1} s; {} normalisation rounds",
        s.goal_only_solves, s.seconds_goal_only, s.normalization_rounds
    );
    println!(
        "  interacting environments: {}; specific solves: {}; candidates: {} ({:.1} per environment, {} infeasible discarded); {:.1} s",
        s.interacting_environments,
        s.specific_solves,
        s.specific_candidates,
        r.library_candidates_per_interacting_environment,
        s.discarded_infeasible,
        s.seconds_specific
    );
    println!("  selection of every optimum: {:.1} s", s.seconds_selection);
    println!("environments per class:");
    for (k, v) in &r.environments_per_class {
        println!("  {k:<12} {v:>6}");
    }
    println!("environments per strategy of theta*'s optimum:");
    for (k, v) in &r.environments_per_theta_star_strategy {
        println!("  {k:<18} {v:>6}");
    }
}

/// How decisively θ*'s optima win, and which do not by δ.
fn print_margins(m: &MarginReport) {
    let q = m.quantiles;
    println!(
        "theta*'s margins over another strategy ({} environments): min {:.2e}, 1% {:.2e}, 5% {:.2e}, median {:.2e}",
        m.with_rival, q.min, q.p1, q.p5, q.median
    );
    let listed: Vec<String> = m
        .environments
        .iter()
        .take(12)
        .map(|e| {
            format!(
                "{} ({} by {:.1e} over {})",
                e.env_id,
                e.strategy.name(),
                e.margin,
                e.rival.name()
            )
        })
        .collect();
    let mut line = format!("{} ambiguous at delta = {}", m.ambiguous, m.delta);
    if !listed.is_empty() {
        line += ": ";
        line += &listed.join(", ");
    }
    if m.ambiguous > listed.len() {
        line += ", ... (--json lists all)";
    }
    println!("{line}");
}

/// How θ*'s merges and passes end.
fn print_merges(m: &MergeCompletion) {
    println!(
        "theta*'s merges: {} of {} merging environments finish in the right lane ({:.1}%); unfinished though a clean finish exists: {} {:?}; no clean finish in the library: {}",
        m.finished,
        m.merging_environments,
        100.0 * m.finished as f64 / m.merging_environments.max(1) as f64,
        m.unfinished_but_feasible.len(),
        &m.unfinished_but_feasible[..m.unfinished_but_feasible.len().min(12)],
        m.unfinished_infeasible.len()
    );
    println!(
        "theta*'s passes: {} brake_pass environments, {} still behind the other car at the end",
        m.brake_pass,
        m.brake_pass_behind_at_end.len()
    );
}

/// `--check-gap`: the optimality gap against the `what` reference, and the
/// eight worst pairs.
fn print_gap(what: &str, g: &GapReport) {
    println!(
        "optimality gap against the {what} reference over {} random pairs (seed {}): median {:.4}%, p90 {:.4}%, p99 {:.4}%, max {:.4}%; {} above 1%; library at least as good in {}",
        g.pairs,
        g.seed,
        100.0 * g.median,
        100.0 * g.p90,
        100.0 * g.p99,
        100.0 * g.max,
        g.above_one_percent,
        g.library_better_or_equal
    );
    println!(
        "  goal-only optima: {} pairs, worst {:.4}%; the other car matters: {} pairs, p90 {:.4}%, worst {:.4}%",
        g.goal_only_pairs,
        100.0 * g.goal_only_max,
        g.interacting_pairs,
        100.0 * g.interacting_p90,
        100.0 * g.interacting_max
    );
    for w in g.worst.iter().take(8) {
        let e = Environment::from_id(w.env).expect("valid");
        println!(
            "  env {} ({:?}, gap {}, lane {:?}, v {} -> {} over {} s), hypothesis {}{}: library {:.5}, reference {:.5} ({:.3}%)",
            w.env,
            e.goal,
            e.gap,
            e.lane,
            e.initial_speed,
            e.final_speed,
            e.accel_time,
            w.hypothesis,
            if w.goal_only { " (goal-only)" } else { "" },
            w.library_reward,
            w.reference_reward,
            100.0 * w.relative_gap
        );
    }
}
