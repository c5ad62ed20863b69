//! How decisively a hypothesis's optimum wins in each environment: its
//! *margin*, the reward gap under that hypothesis between its optimum and
//! the best trajectory of the library that takes a **different strategy**
//! (for a merge, that includes the best abandoned one against a finished
//! one). Where the margin is below a threshold δ, which strategy the car
//! takes there is decided by the solver's rounding rather than by the
//! reward: the environment is *ambiguous*. `precompute --json` counts and
//! lists them, and `select --json` names every scene of the plan that is
//! (docs/model.md, "Margins"). Environments of the *other* class have one
//! strategy (their goal), so no rival and no margin.
//!
//! The rivals are the environment's library: its candidates (specific,
//! blended, polished, and the coarse sub-grid's goal-only optima that some
//! hypothesis takes) and the hypothesis's own goal-only optimum driven in
//! this environment, each with its strategy here; a trajectory that runs
//! into the other car is none. Rewards are the domain's
//! ([`Normalization::reward`]).

use rayon::prelude::*;
use serde::Serialize;

use super::env::{EnvId, Environment};
use super::features::{self, Features};
use super::hypotheses::HypIndex;
use super::library::{Domain, EnvIndex};
use super::strategy::{self, EnvClass, Strategy};

/// The default threshold δ, in reward units (θ's reward of a trajectory);
/// docs/model.md, "Margins", says how it compares with the solver's own
/// reproducibility.
pub const DEFAULT_MARGIN: f64 = 1e-3;

/// Checks a threshold δ (also the command line's parser).
pub fn check_margin(v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!(
            "{v} is not a margin: a reward difference > 0 (e.g. {DEFAULT_MARGIN})"
        ))
    }
}

/// One environment's margin for one hypothesis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margin {
    /// The strategy of the hypothesis's optimum.
    pub strategy: Strategy,
    /// Its reward.
    pub reward: f64,
    /// The best trajectory of another strategy and its reward; None when
    /// the library has none (then nothing can take the optimum's place).
    pub rival: Option<(Strategy, f64)>,
}

impl Margin {
    /// Reward of the optimum minus the rival's (∞ without a rival; ≥ 0,
    /// since the optimum is the best of the library).
    pub fn gap(&self) -> f64 {
        self.rival.map_or(f64::INFINITY, |(_, r)| self.reward - r)
    }

    /// Whether the optimum wins by less than `delta`.
    pub fn ambiguous(&self, delta: f64) -> bool {
        self.gap() < delta
    }
}

/// Hypothesis `h`'s margin in the environment at `at`; None for an
/// environment of the *other* class (one strategy only).
pub fn margin(domain: &Domain, at: EnvIndex, h: HypIndex) -> Option<Margin> {
    let lib = &domain.libraries[at.0];
    if lib.class == EnvClass::Other {
        return None;
    }
    let env = Environment::from_id(domain.env_ids[at.0]).expect("valid id");
    let theta = &domain.hypotheses.thetas[h.0];
    let reward = |raw: &Features| domain.reward(env.goal, theta, raw);
    let optimum = domain.optimum(at, h);
    let best = reward(&optimum.raw);
    let mut rival: Option<(Strategy, f64)> = None;
    let mut consider = |s: Strategy, r: f64| {
        if s != optimum.strategy && rival.is_none_or(|(_, b)| r > b) {
            rival = Some((s, r));
        }
    };
    for c in &lib.candidates {
        consider(c.strategy, reward(&c.raw));
    }
    // The hypothesis's own goal-only optimum, driven here.
    let track = env.other_track();
    let controls = &domain.goal_only[env.goal.index()].controls[h.0];
    let (states, centres) = features::rollout_with_centres(controls);
    if !strategy::collides_with_centres(&states, &centres, &track) {
        let mut raw = domain.goal_only[env.goal.index()].own[h.0];
        raw[features::DISTANCE] = features::distance_of_centres(&centres, &track);
        let s = strategy::strategy_of_centres(lib.class, env.goal, &centres, &track);
        consider(s, reward(&raw));
    }
    Some(Margin {
        strategy: optimum.strategy,
        reward: best,
        rival,
    })
}

/// Every environment's margin for hypothesis `h`, by environment index.
pub fn margins(domain: &Domain, h: HypIndex) -> Vec<Option<Margin>> {
    (0..domain.env_ids.len())
        .into_par_iter()
        .map(|i| margin(domain, EnvIndex(i), h))
        .collect()
}

/// An ambiguous environment, as `precompute --json` lists it.
#[derive(Debug, Clone, Serialize)]
pub struct AmbiguousEnvironment {
    pub env_id: EnvId,
    pub class: EnvClass,
    pub strategy: Strategy,
    pub reward: f64,
    pub rival: Strategy,
    pub rival_reward: f64,
    pub margin: f64,
}

/// The smallest margins' quantiles (type 7, [`crate::quantile`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarginQuantiles {
    pub min: f64,
    pub p1: f64,
    pub p5: f64,
    pub median: f64,
}

/// The margins of θ\*'s optima over the domain: how many environments are
/// ambiguous at δ, per strategy, and which.
#[derive(Debug, Clone, Serialize)]
pub struct MarginReport {
    pub delta: f64,
    /// Environments with a rival strategy (every interacting class).
    pub with_rival: usize,
    pub ambiguous: usize,
    /// Per strategy of θ\*'s optimum: (environments, of them ambiguous).
    pub by_strategy: Vec<(Strategy, usize, usize)>,
    /// The margins' spread over the environments with a rival.
    pub quantiles: MarginQuantiles,
    /// Every ambiguous environment, by id.
    pub environments: Vec<AmbiguousEnvironment>,
}

impl MarginReport {
    pub fn of(domain: &Domain, h: HypIndex, delta: f64) -> MarginReport {
        let all = margins(domain, h);
        let mut by_strategy: Vec<(Strategy, usize, usize)> = Vec::new();
        let mut gaps = Vec::new();
        let mut environments = Vec::new();
        for (i, m) in all.iter().enumerate() {
            let Some(m) = m else { continue };
            let ambiguous = m.ambiguous(delta);
            match by_strategy.iter_mut().find(|(s, _, _)| *s == m.strategy) {
                Some(row) => {
                    row.1 += 1;
                    row.2 += usize::from(ambiguous);
                }
                None => by_strategy.push((m.strategy, 1, usize::from(ambiguous))),
            }
            let Some((rival, rival_reward)) = m.rival else {
                continue;
            };
            gaps.push(m.gap());
            if ambiguous {
                environments.push(AmbiguousEnvironment {
                    env_id: domain.env_ids[i],
                    class: domain.libraries[i].class,
                    strategy: m.strategy,
                    reward: m.reward,
                    rival,
                    rival_reward,
                    margin: m.gap(),
                });
            }
        }
        by_strategy.sort_by_key(|(s, _, _)| s.index());
        gaps.sort_by(f64::total_cmp);
        let q = |p: f64| crate::quantile::quantile(&gaps, p);
        MarginReport {
            delta,
            with_rival: gaps.len(),
            ambiguous: environments.len(),
            by_strategy,
            quantiles: MarginQuantiles {
                min: q(0.0),
                p1: q(0.01),
                p5: q(0.05),
                median: q(0.5),
            },
            environments,
        }
    }
}
