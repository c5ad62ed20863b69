//! Which scenes of a plan are *ambiguous* at a threshold δ
//! ([`crate::driving::margins`]): a training example or test question
//! where θ\*'s optimum beats every trajectory of another strategy by less
//! than δ, and a test question one of whose options is not the best of the
//! four, under its own hypothesis, by δ. There, which strategy the car
//! takes, or which option a learner of that hypothesis should pick, is
//! decided by the solver's rounding rather than by the reward.
//!
//! A check of a plan, not a rule of its selection: `select --json`
//! reports it (docs/model.md, "Margins").

use serde::Serialize;

use super::TeachingPlan;
use crate::driving::env::{EnvId, Environment};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::{Domain, EnvIndex};
use crate::driving::margins;
use crate::driving::strategy::Strategy;

/// Why a scene is ambiguous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Ambiguity {
    /// θ\*'s optimum wins by less than δ over the best trajectory of
    /// `rival`, another strategy.
    ThetaStar {
        strategy: Strategy,
        rival: Strategy,
        margin: f64,
    },
    /// A test question's option, the optimum of `hypothesis`, is better
    /// than the best other option under that hypothesis by less than δ.
    Option { hypothesis: HypIndex, margin: f64 },
}

/// One ambiguous scene and where the plan shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AmbiguousScene {
    pub env_id: EnvId,
    /// The conditions that train on it, or `question k` (1-based).
    pub shown_in: Vec<String>,
    pub why: Ambiguity,
}

/// A plan's scenes checked against δ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanAmbiguity {
    pub delta: f64,
    /// Distinct environments checked (training examples and questions).
    pub scenes: usize,
    pub ambiguous: Vec<AmbiguousScene>,
}

/// The scenes of `plan` on `domain` that are ambiguous at `delta`.
pub fn check(domain: &Domain, plan: &TeachingPlan, delta: f64) -> PlanAmbiguity {
    let mut shown: Vec<(EnvId, Vec<String>)> = Vec::new();
    let mut add = |e: EnvId, place: String| match shown.iter_mut().find(|(id, _)| *id == e) {
        Some((_, places)) => places.push(place),
        None => shown.push((e, vec![place])),
    };
    for c in &plan.conditions {
        for &e in &c.environment_ids {
            add(e, c.condition.name().to_string());
        }
    }
    for (k, q) in plan.questions.iter().enumerate() {
        add(q.env_id, format!("question {}", k + 1));
    }
    for (_, places) in shown.iter_mut() {
        places.dedup();
    }
    let mut ambiguous = Vec::new();
    for (e, places) in &shown {
        let Some(i) = domain.index_of(*e) else {
            continue;
        };
        let star = margins::margin(domain, i, HypIndex(plan.target));
        if let Some(m) = star.filter(|m| m.ambiguous(delta)) {
            let (rival, _) = m.rival.expect("an ambiguous margin has a rival");
            ambiguous.push(AmbiguousScene {
                env_id: *e,
                shown_in: places.clone(),
                why: Ambiguity::ThetaStar {
                    strategy: m.strategy,
                    rival,
                    margin: m.gap(),
                },
            });
        }
    }
    for (k, q) in plan.questions.iter().enumerate() {
        let Some(i) = domain.index_of(q.env_id) else {
            continue;
        };
        let options: Vec<HypIndex> = q.options.iter().map(|o| o.hypothesis).collect();
        for (h, margin) in option_margins(domain, i, &options) {
            if margin < delta {
                ambiguous.push(AmbiguousScene {
                    env_id: q.env_id,
                    shown_in: vec![format!("question {}", k + 1)],
                    why: Ambiguity::Option {
                        hypothesis: h,
                        margin,
                    },
                });
            }
        }
    }
    PlanAmbiguity {
        delta,
        scenes: shown.len(),
        ambiguous,
    }
}

/// For each option of a question in environment index `i` (the optimum of
/// its hypothesis), its reward under that hypothesis minus the best other
/// option's.
pub fn option_margins(domain: &Domain, i: EnvIndex, options: &[HypIndex]) -> Vec<(HypIndex, f64)> {
    let goal = Environment::from_id(domain.env_ids[i.0])
        .expect("a domain's ids are valid")
        .goal;
    let raws: Vec<_> = options.iter().map(|&h| domain.optimum(i, h).raw).collect();
    options
        .iter()
        .enumerate()
        .map(|(k, &h)| {
            let theta = &domain.hypotheses.thetas[h.0];
            let own = domain.reward(goal, theta, &raws[k]);
            let best_other = raws
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != k)
                .map(|(_, raw)| domain.reward(goal, theta, raw))
                .fold(f64::NEG_INFINITY, f64::max);
            (h, own - best_other)
        })
        .collect()
}
