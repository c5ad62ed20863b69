//! `exemplar trajectory`: one optimal trajectory in full.

use clap::Args;

use super::{DomainArgs, UsageError};
use crate::driving::describe::TrajectoryDescription;
use crate::driving::dynamics::{self, Controls, States};
use crate::driving::env::{EnvId, Environment, OtherTrack};
use crate::driving::features::Features;
use crate::driving::hypotheses::{HypIndex, parse_theta};
use crate::driving::library::{Domain, EnvIndex};
use crate::driving::objective::Problem;
use crate::driving::optimize::{self, SolverSettings};
use crate::driving::params::{DT, FEATURE_NAMES, TURN_SMOOTHING};
use crate::driving::strategy;

#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("which").required(true).args(["hypothesis", "theta", "all_hypotheses"])))]
pub struct TrajectoryArgs {
    /// Environment id (0..21215).
    #[arg(long)]
    pub env: EnvId,
    /// Index of a hypothesis in Θ.
    #[arg(long)]
    pub hypothesis: Option<usize>,
    /// Any weight vector `a,b,c,d,e` (solved by multi-start if not in Θ).
    #[arg(long, allow_hyphen_values = true)]
    pub theta: Option<String>,
    /// Every hypothesis of Θ in this environment, one JSON object per line
    /// (the `--json` form of each, in Θ's order).
    #[arg(long, conflicts_with = "svg")]
    pub all_hypotheses: bool,
    #[arg(long, conflicts_with = "svg")]
    pub json: bool,
    /// Print the animated SVG scene that the study server shows.
    #[arg(long)]
    pub svg: bool,
    #[command(flatten)]
    pub domain: DomainArgs,
}

pub fn run(args: TrajectoryArgs) -> anyhow::Result<()> {
    let env = Environment::from_id(args.env).map_err(|e| UsageError(e.to_string()))?;
    let theta_arg = match &args.theta {
        Some(t) => Some(parse_theta(t).map_err(|e| UsageError(format!("bad --theta {t:?}: {e}")))?),
        None => None,
    };
    let config = args.domain.load_config()?;
    let settings = config.precompute_settings();
    if let Some(h) = args.hypothesis {
        let n = crate::driving::hypotheses::Hypotheses::grid(settings.theta_half_width).len();
        if h >= n {
            return Err(UsageError(format!(
                "hypothesis index {h} is out of range: Θ has {n} hypotheses (0..{})",
                n - 1
            ))
            .into());
        }
    }
    let (domain, _) = super::precompute::load_domain(&config, args.domain.cache_use());
    let Some(i) = domain.index_of(env.id) else {
        return Err(UsageError(format!(
            "environment {} is not in the reduced grid (--every {}); use an id that is a multiple of it",
            env.id, config.every
        ))
        .into());
    };
    let track = env.other_track();
    let class = domain.libraries[i.0].class;
    if args.all_hypotheses {
        return print_all_hypotheses(&domain, &env, i, &track);
    }
    // A θ given by value that is a member of Θ uses the library.
    let hypothesis = args
        .hypothesis
        .or_else(|| theta_arg.and_then(|t| domain.hypotheses.thetas.iter().position(|x| *x == t)));
    let (theta, controls, source) = match hypothesis {
        Some(h) => {
            let o = domain.optimum(i, HypIndex(h));
            (domain.hypotheses.thetas[h], o.controls, "library")
        }
        None => {
            let theta = theta_arg.expect("clap requires one of the two");
            let best = multi_start(&domain, &env, &track, &theta);
            (theta, best, "multi-start optimization (θ not in Θ)")
        }
    };
    let states = dynamics::rollout(&controls);
    let strategy = strategy::strategy_of(class, env.goal, &states, &track).name();
    let out = TrajectoryDescription::new(
        &domain, &env, hypothesis, theta, &controls, strategy, source,
    );
    if args.svg {
        print_svg(&env, &track, &states)?;
    } else if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print_text(&env, &out, &states);
    }
    Ok(())
}

/// `--all-hypotheses`: the library's trajectory of every θ of Θ in
/// environment `i`, one JSON object per line.
fn print_all_hypotheses(
    domain: &Domain,
    env: &Environment,
    i: EnvIndex,
    track: &OtherTrack,
) -> anyhow::Result<()> {
    use std::io::Write;
    let class = domain.libraries[i.0].class;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (h, &theta) in domain.hypotheses.thetas.iter().enumerate() {
        let controls = domain.optimum(i, HypIndex(h)).controls;
        let states = dynamics::rollout(&controls);
        let strategy = strategy::strategy_of(class, env.goal, &states, track).name();
        let description =
            TrajectoryDescription::new(domain, env, Some(h), theta, &controls, strategy, "library");
        serde_json::to_writer(&mut out, &description)?;
        writeln!(out)?;
    }
    out.flush()?;
    Ok(())
}

/// The optimum for a θ outside Θ: the cheapest of the standard seeds'
/// solutions, each rounded as the library's are.
fn multi_start(
    domain: &Domain,
    env: &Environment,
    track: &OtherTrack,
    theta: &Features,
) -> Controls {
    let p = Problem {
        goal: env.goal,
        weights: domain.normalization.raw_weights(env.goal, theta),
        other: Some(track),
        keep_lane: false,
        turn_smoothing: TURN_SMOOTHING,
    };
    optimize::standard_seeds()
        .iter()
        .map(|s| {
            dynamics::round_controls(&optimize::solve(&p, s, &SolverSettings::default()).controls)
        })
        .min_by(|a, b| p.cost(a).total_cmp(&p.cost(b)))
        .expect("seeds")
}

/// `--svg`: the animated scene the study server shows.
fn print_svg(env: &Environment, track: &OtherTrack, states: &States) -> anyhow::Result<()> {
    use crate::web::svg;
    let frame = svg::Frame::fit(track, &[states])
        .map_err(|e| anyhow::anyhow!("environment {}, this trajectory: {e}", env.id))?;
    let label = svg::describe(env, &format!("Environment {}", env.id));
    println!(
        "{}",
        svg::trajectory_svg("scene", env, states, &frame, &label)
    );
    Ok(())
}

/// The plain-text form: the environment, θ, strategy and reward, each
/// feature raw and normalised, and every fifth state.
fn print_text(env: &Environment, out: &TrajectoryDescription, states: &States) {
    let raw = out.raw_features;
    println!(
        "environment {} ({:?}; other car: gap {}, lane {:?}, speed {} -> {} over {} s), class {}",
        env.id,
        env.goal,
        env.gap,
        env.lane,
        env.initial_speed,
        env.final_speed,
        env.accel_time,
        out.class
    );
    println!("theta {:?} ({})", out.theta, out.source);
    println!("strategy {}, reward {:.6}", out.strategy, out.reward);
    for (k, name) in FEATURE_NAMES.iter().enumerate() {
        println!(
            "  {name:<26} raw {:>14.6}  normalised {:>10.6}",
            raw[k], out.normalized_features[k]
        );
    }
    println!("   t      x        y    heading  speed   steer");
    for (t, s) in states.iter().enumerate().step_by(5) {
        println!(
            "{:4.1} {:7.2} {:8.2} {:8.4} {:6.2} {:7.4}",
            t as f64 * DT,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4]
        );
    }
}
