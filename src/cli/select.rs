//! `exemplar select`: every condition's training sequence and the test
//! questions. Also home of the options shared with `exemplar evaluate`.

use clap::Args;
use serde::Serialize;

use super::{DomainArgs, UsageError};
use crate::config::Config;
use crate::driving::hypotheses::parse_theta;
use crate::driving::library::Domain;
use crate::teaching::{self, Condition, DistanceTable, TeachingConfig, TeachingPlan};

/// Options of the teaching computation (shared by `select`, `evaluate` and
/// `pilot`): the command line's overrides of the configuration's teaching
/// settings ([`crate::config::TeachingSettings`]), and what to report.
#[derive(Args, Debug, Clone)]
pub struct TeachingArgs {
    #[command(flatten)]
    pub domain: DomainArgs,
    /// Seed of every random draw (random baselines, test questions) [env:
    /// EXEMPLAR_TEACHING_SEED; default: 1].
    #[arg(long, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Coverage starts once the next example would raise P by less than
    /// this; in (0, 1) [env: EXEMPLAR_TEACHING_EPSILON; default: 0.001].
    #[arg(long, allow_negative_numbers = true)]
    pub epsilon: Option<f64>,
    /// Least reward-based distance (under θ*) of a test question's wrong
    /// options from θ*'s trajectory [env:
    /// EXEMPLAR_TEACHING_QUESTION_THRESHOLD; default: 0.01].
    #[arg(long, allow_negative_numbers = true)]
    pub question_threshold: Option<f64>,
    /// The reward function to teach, `a,b,c,d,e`; must be a member of Θ
    /// [env: EXEMPLAR_TEACHING_THETA_STAR; default: the domain's θ*].
    #[arg(long, allow_hyphen_values = true, value_name = "WEIGHTS")]
    pub theta_star: Option<String>,
    /// How the test questions are chosen: paper (§6.1) or discriminative
    /// (those that best tell the user models apart) [env:
    /// EXEMPLAR_TEACHING_QUESTIONS; default: paper].
    #[arg(long, value_name = "RULE")]
    pub questions: Option<teaching::QuestionRule>,
    /// Ambiguous scenes (docs/model.md, "Margins"): report (select as the
    /// paper does and list them) or avoid (never show one) [env:
    /// EXEMPLAR_TEACHING_AMBIGUOUS; default: report].
    #[arg(long, value_name = "RULE")]
    pub ambiguous: Option<teaching::AmbiguousScenes>,
    /// δ: a scene where θ*'s optimum beats another strategy by less is
    /// ambiguous; > 0 [env: EXEMPLAR_TEACHING_MARGIN; default: 0.001].
    #[arg(long, allow_negative_numbers = true)]
    pub margin: Option<f64>,
    /// A fit file (`exemplar fit --json`): adds the `fitted` condition,
    /// greedy under the fit's best model at its τ/λ [env:
    /// EXEMPLAR_TEACHING_FITTED; default: none].
    #[arg(long, value_name = "FIT.json")]
    pub fit: Option<std::path::PathBuf>,
    /// Report only these conditions (repeatable; default: all nine).
    #[arg(long = "condition", value_name = "NAME")]
    pub conditions: Vec<Condition>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

impl TeachingArgs {
    /// The configuration with these options applied last, and teaching's
    /// part of it checked against Θ before any expensive work.
    pub fn config(&self) -> Result<(Config, TeachingConfig), UsageError> {
        let config = super::load_config(self.domain.config.as_deref(), |c| {
            self.domain.apply(c);
            let t = &mut c.teaching;
            if let Some(v) = self.seed {
                t.seed = v;
            }
            if let Some(v) = self.epsilon {
                t.epsilon = v;
            }
            if let Some(v) = self.question_threshold {
                t.question_threshold = v;
            }
            if let Some(v) = self.questions {
                t.questions = v;
            }
            if let Some(v) = self.ambiguous {
                t.ambiguous = v;
            }
            if let Some(v) = self.margin {
                t.margin = v;
            }
            if let Some(path) = &self.fit {
                t.fitted = Some(path.clone());
            }
            if let Some(text) = &self.theta_star {
                t.theta_star = Some(
                    parse_theta(text)
                        .map_err(|e| UsageError(format!("bad --theta-star {text:?}: {e}")))?,
                );
            }
            Ok(())
        })?;
        let teaching = config
            .teaching_config()
            .map_err(|e| UsageError(format!("{e:#}")))?;
        Ok((config, teaching))
    }

    pub fn wanted(&self, c: Condition) -> bool {
        self.conditions.is_empty() || self.conditions.contains(&c)
    }

    /// Loads the domain and plans the teaching.
    pub fn plan(&self) -> anyhow::Result<(Domain, DistanceTable, TeachingPlan)> {
        let (config, teaching) = self.config()?;
        let (domain, _) = super::precompute::load_domain(&config, self.domain.cache_use());
        let t = std::time::Instant::now();
        let target = teaching.target.unwrap_or(domain.hypotheses.star);
        let table = DistanceTable::for_teaching(&domain, target, &teaching);
        let distances = t.elapsed().as_secs_f64();
        // Every teaching error comes from the inputs (the configuration, or
        // a grid too reduced to hold test questions).
        let mut plan = teaching::plan_with_table(&domain, &table, &teaching)
            .map_err(|e| UsageError(e.to_string()))?;
        plan.timings.distances = distances;
        Ok((domain, table, plan))
    }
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
    /// The reward distances clamped to 0 (solver noise: docs/teaching.md).
    distance_table: &'a teaching::distances::TableStats,
    config: &'a TeachingConfig,
    timings: &'a teaching::Timings,
    conditions: Vec<&'a teaching::ConditionSelection>,
    questions: &'a [teaching::SelectedQuestion],
    discrimination: &'a teaching::Discrimination,
    /// The plan's scenes that are ambiguous at `[teaching] margin`.
    ambiguity: teaching::ambiguity::PlanAmbiguity,
}

pub fn run(args: SelectArgs) -> anyhow::Result<()> {
    let a = &args.teaching;
    let (domain, table, plan) = a.plan()?;
    let ambiguity = teaching::ambiguity::check(&domain, &plan, plan.config.margin);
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
            distance_table: &table.stats,
            config: &plan.config,
            timings: &plan.timings,
            conditions,
            questions: &plan.questions,
            discrimination: &plan.discrimination,
            ambiguity,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_header(&domain, &plan);
    for c in conditions {
        print_condition(c);
    }
    println!(
        "\ntest questions ({} rule; wrong options at reward distance ≥ {} under θ*):",
        plan.config.questions, plan.config.question_threshold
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
    print_discrimination(&plan.discrimination);
    print_ambiguity(&ambiguity);
    Ok(())
}

/// The plan's scenes that rounding could decide.
fn print_ambiguity(a: &teaching::ambiguity::PlanAmbiguity) {
    use teaching::ambiguity::Ambiguity;
    println!(
        "\nambiguous scenes at margin {} (docs/model.md, \"Margins\"): {} of {}",
        a.delta,
        a.ambiguous.len(),
        a.scenes
    );
    for s in &a.ambiguous {
        let why = match s.why {
            Ambiguity::ThetaStar {
                strategy,
                rival,
                margin,
            } => format!(
                "θ*'s {} beats {} by {margin:.1e}",
                strategy.name(),
                rival.name()
            ),
            Ambiguity::Option { hypothesis, margin } => {
                format!("option #{hypothesis} is its own best by {margin:.1e}")
            }
        };
        println!("  env {:>5} ({}): {why}", s.env_id, s.shown_in.join(", "));
    }
}

/// How far apart the questions put the models: the pairs least told apart.
fn print_discrimination(d: &teaching::Discrimination) {
    let mut pairs: Vec<_> = d.pairs.iter().collect();
    pairs.sort_by(|a, b| a.nats_per_participant.total_cmp(&b.nats_per_participant));
    println!(
        "\nhow the questions tell the models apart: objective {:.4} (sum over pairs of min(D, {})){}",
        d.objective,
        d.cap,
        if d.candidates > 0 {
            format!(", best of {} candidate questions", d.candidates)
        } else {
            String::new()
        }
    );
    println!(
        "  least separated pairs (D: nats per participant of every condition, data from the first model, the second fitted):"
    );
    for p in pairs.iter().take(8) {
        println!(
            "    {:<12} -> {:<12} {:.4}",
            p.generating.name(),
            p.fitted.name(),
            p.nats_per_participant
        );
    }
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
    if let Some(f) = &plan.config.fitted {
        let s = &f.source;
        println!(
            "fitted condition: {} from {} (study {}, mode {}, plan {}, {} participants; best by {}: ln L {:.3}, AIC {:.3}, lapse {:.3})",
            f.model.label(),
            s.file,
            s.study_id,
            s.mode,
            s.plan_id.map_or("-".to_string(), |p| p.to_string()),
            s.participants,
            s.criterion,
            s.log_likelihood,
            s.aic,
            s.lapse
        );
    }
}

fn print_condition(c: &teaching::ConditionSelection) {
    let model = match &c.model {
        Some(m) => m.label(),
        None => "no model".to_string(),
    };
    let model = if c.condition == Condition::Fitted {
        format!("{model}, as fitted")
    } else {
        model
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
