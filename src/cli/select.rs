//! `exemplar select`: every condition's training sequence and the test
//! questions. Also home of the options shared with `exemplar evaluate`.

use clap::Args;
use serde::Serialize;

use super::{DomainArgs, UsageError};
use crate::driving::hypotheses::{Hypotheses, parse_theta};
use crate::driving::library::Domain;
use crate::teaching::{self, Condition, DistanceTable, TeachingConfig, TeachingPlan};

/// Options of the teaching computation (shared by `select` and `evaluate`).
#[derive(Args, Debug, Clone)]
pub struct TeachingArgs {
    #[command(flatten)]
    pub domain: DomainArgs,
    /// Seed of every random draw (random baselines, test questions).
    #[arg(long, allow_negative_numbers = true, default_value_t = TeachingConfig::default().seed)]
    pub seed: u64,
    /// Coverage starts once the next example would raise P by less than
    /// this; in (0, 1).
    #[arg(long, allow_negative_numbers = true, default_value_t = TeachingConfig::default().epsilon)]
    pub epsilon: f64,
    /// Least reward-based distance (under θ*) of a test question's wrong
    /// options from θ*'s trajectory.
    #[arg(long, allow_negative_numbers = true, default_value_t = TeachingConfig::default().question_threshold)]
    pub question_threshold: f64,
    /// The reward function to teach, `a,b,c,d,e`; must be a member of Θ
    /// (default: the domain's θ*).
    #[arg(long, allow_hyphen_values = true, value_name = "WEIGHTS")]
    pub theta_star: Option<String>,
    /// Report only these conditions (repeatable; default: all nine).
    #[arg(long = "condition", value_name = "NAME")]
    pub conditions: Vec<Condition>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl TeachingArgs {
    /// The configuration the arguments describe, checked against Θ before
    /// any expensive work.
    pub fn config(&self) -> Result<TeachingConfig, UsageError> {
        let settings = super::precompute::settings_for(&self.domain);
        let hyps = Hypotheses::grid(settings.theta_half_width);
        let target = match &self.theta_star {
            None => None,
            Some(text) => Some(target_index(&hyps, text)?),
        };
        let config = TeachingConfig {
            seed: self.seed,
            epsilon: self.epsilon,
            question_threshold: self.question_threshold,
            target,
            ..TeachingConfig::default()
        };
        config
            .validate(hyps.len())
            .map_err(|e| UsageError(e.to_string()))?;
        Ok(config)
    }

    pub fn wanted(&self, c: Condition) -> bool {
        self.conditions.is_empty() || self.conditions.contains(&c)
    }

    /// Loads the domain and plans the teaching.
    pub fn plan(&self) -> anyhow::Result<(Domain, DistanceTable, TeachingPlan)> {
        let config = self.config()?;
        let (domain, _) = super::precompute::load_domain(&self.domain);
        let t = std::time::Instant::now();
        let target = config.target.unwrap_or(domain.hypotheses.star);
        let table = DistanceTable::from_domain(&domain, target);
        let distances = t.elapsed().as_secs_f64();
        // Every teaching error comes from the inputs (the configuration, or
        // a grid too reduced to hold test questions).
        let mut plan = teaching::plan_with_table(&domain, &table, &config)
            .map_err(|e| UsageError(e.to_string()))?;
        plan.timings.distances = distances;
        Ok((domain, table, plan))
    }
}

/// The index in Θ of the weights given as `a,b,c,d,e`.
fn target_index(hyps: &Hypotheses, text: &str) -> Result<usize, UsageError> {
    let theta =
        parse_theta(text).map_err(|e| UsageError(format!("bad --theta-star {text:?}: {e}")))?;
    hyps.thetas
        .iter()
        .position(|t| {
            t.iter()
                .zip(&theta)
                .all(|(a, b)| (a - b).abs() <= 1e-9 * a.abs().max(1.0))
        })
        .ok_or_else(|| {
            UsageError(format!(
                "θ* {theta:?} (from --theta-star {text:?}) is not in Θ: Θ has {} hypotheses, the distance weight fixed at {} and the others θ*ₖ·2^j, j ∈ {:?}",
                hyps.len(),
                hyps.theta_star()[0],
                hyps.exponents
            ))
        })
}

#[derive(Args, Debug)]
pub struct SelectArgs {
    #[command(flatten)]
    pub teaching: TeachingArgs,
}

#[derive(Serialize)]
struct Output<'a> {
    target: usize,
    theta_star: [f64; 5],
    hypotheses: usize,
    environments: usize,
    profiles: usize,
    config: &'a TeachingConfig,
    timings: &'a teaching::Timings,
    conditions: Vec<&'a teaching::ConditionSelection>,
    questions: &'a [teaching::TestQuestion],
}

pub fn run(args: SelectArgs) -> anyhow::Result<()> {
    let a = &args.teaching;
    let (domain, _, plan) = a.plan()?;
    let conditions: Vec<_> = plan
        .conditions
        .iter()
        .filter(|c| a.wanted(c.condition))
        .collect();
    if a.json {
        let out = Output {
            target: plan.target,
            theta_star: domain.hypotheses.thetas[plan.target],
            hypotheses: plan.hypotheses,
            environments: plan.environments,
            profiles: plan.profiles,
            config: &plan.config,
            timings: &plan.timings,
            conditions,
            questions: &plan.questions,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_header(&domain, &plan);
    for c in conditions {
        print_condition(c);
    }
    println!(
        "\ntest questions (wrong options at reward distance ≥ {} under θ*):",
        plan.config.question_threshold
    );
    for q in &plan.questions {
        println!(
            "  {:<18} env {:>5} ({}): options {}",
            q.strategy.name(),
            q.env_id,
            q.class.name(),
            q.options
                .iter()
                .enumerate()
                .map(|(k, o)| format!(
                    "{}{}=#{} {} (gap {:.3})",
                    if o.correct { "*" } else { "" },
                    (b'A' + k as u8) as char,
                    o.hypothesis,
                    o.strategy.name(),
                    o.reward_gap
                ))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

pub fn print_header(domain: &Domain, plan: &TeachingPlan) {
    println!(
        "teaching θ = #{} {:?}: {} environments ({} distinct distance profiles) x {} hypotheses, seed {}",
        plan.target,
        domain.hypotheses.thetas[plan.target],
        plan.environments,
        plan.profiles,
        plan.hypotheses,
        plan.config.seed
    );
    println!(
        "distances {:.2} s, selection of all conditions {:.2} s, test questions {:.2} s",
        plan.timings.distances, plan.timings.selection, plan.timings.questions
    );
}

fn print_condition(c: &teaching::ConditionSelection) {
    let model = match &c.model {
        Some(m) => m.label(),
        None => "no model".to_string(),
    };
    let qualified = match c.parameter_qualified {
        Some(true) => ", rise criterion met",
        Some(false) => ", NO value met the rise criterion (largest rise taken)",
        None => "",
    };
    let coverage = if c.coverage_examples > 0 {
        format!(", then {} coverage examples", c.coverage_examples)
    } else {
        String::new()
    };
    println!(
        "\n{} — {}{}; {} examples; stop: {}{}",
        c.condition,
        model,
        qualified,
        c.environment_ids.len(),
        c.stop.describe(),
        coverage
    );
    if let Some(d) = &c.random_draws {
        println!(
            "  median of {} random sequences by exact-IRL P (min {:.4}, median {:.4}, max {:.4}; {:.1}% reach 1)",
            d.sequences,
            d.min_p,
            d.median_p,
            d.max_p,
            100.0 * d.fraction_certain
        );
    }
    println!(
        "   #    env  class       strategy            P({})",
        c.p_model
    );
    for k in 0..c.environment_ids.len() {
        println!(
            "  {:>2} {:>6}  {:<11} {:<19} {:.4}",
            k + 1,
            c.environment_ids[k],
            c.classes[k].name(),
            c.strategies[k].name(),
            c.p_after[k]
        );
    }
    if c.picks.len() > c.environment_ids.len() {
        println!(
            "  greedy picks with repeats: {}",
            c.picks
                .iter()
                .map(|p| format!("{} ({:.4})", p.env_id, p.p_after))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if !c.uncovered.is_empty() {
        println!(
            "  strategies without any environment: {}",
            c.uncovered
                .iter()
                .map(|s| s.name())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if !c.search.is_empty() {
        println!("  search:   value  unique   rise  final P  qualified  stop");
        for r in &c.search {
            println!(
                "         {:>7.0e}  {:>6}  {:>5.3}  {:>7.4}  {:<9}  {}",
                r.value,
                r.unique_environments,
                r.rise,
                r.final_p,
                r.qualified,
                r.stop.describe()
            );
        }
    }
}
