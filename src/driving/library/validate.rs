//! Checks of a precomputed domain: θ*'s optimum on the road and clear of
//! the other car, and the share of merges it finishes.

use rayon::prelude::*;
use serde::Serialize;

use crate::driving::env::{EnvId, Environment};
use crate::driving::params::{FEASIBILITY_TOLERANCE, STEPS};
use crate::driving::strategy::{self, EnvClass, Strategy};
use crate::driving::{dynamics, features};

use super::{Domain, EnvIndex};
use crate::driving::hypotheses::HypIndex;

/// Checks of θ*'s optimum over every environment of a domain.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Validation {
    pub environments: usize,
    /// Environments where θ*'s trajectory leaves the road or breaks a bound.
    pub off_road: Vec<EnvId>,
    /// Environments where θ*'s trajectory overlaps the other car although
    /// some trajectory of the environment's library does not.
    pub avoidable_collisions: Vec<EnvId>,
    /// Environments where every library trajectory overlaps the other car.
    pub unavoidable_collisions: Vec<EnvId>,
}

/// Validates θ*'s optimum in every environment of the domain.
pub fn validate_theta_star(domain: &Domain) -> Validation {
    let star = domain.hypotheses.star;
    let per_env: Vec<(EnvId, bool, Option<bool>)> = (0..domain.env_ids.len())
        .into_par_iter()
        .map(|i| {
            let id = domain.env_ids[i];
            let env = Environment::from_id(id).expect("valid");
            let track = env.other_track();
            let states = dynamics::rollout(&domain.optimum(EnvIndex(i), HypIndex(star)).controls);
            let off_road = features::constraint_violation(&states) > FEASIBILITY_TOLERANCE;
            let collision = strategy::collides(&states, &track).then(|| {
                let goal_only = &domain.goal_only[env.goal.index()].controls;
                let lib = &domain.libraries[i];
                lib.candidates
                    .iter()
                    .map(|c| domain.candidate_controls(env.goal, c))
                    .chain(goal_only.iter().copied())
                    .any(|u| !strategy::collides(&dynamics::rollout(&u), &track))
            });
            (id, off_road, collision)
        })
        .collect();
    let mut v = Validation {
        environments: per_env.len(),
        ..Validation::default()
    };
    for (id, off_road, collision) in per_env {
        if off_road {
            v.off_road.push(id);
        }
        match collision {
            Some(true) => v.avoidable_collisions.push(id),
            Some(false) => v.unavoidable_collisions.push(id),
            None => {}
        }
    }
    v
}

/// Whether θ*'s optimum finishes its merge, over the merging environments
/// (issue 13), and how its passes end.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MergeCompletion {
    pub merging_environments: usize,
    /// θ*'s optimum ends with its body centre in the right lane.
    pub finished: usize,
    /// Merging environments where θ*'s optimum does not finish although
    /// some trajectory of the library does, without touching the other car.
    pub unfinished_but_feasible: Vec<EnvId>,
    /// Merging environments where no library trajectory finishes cleanly.
    pub unfinished_infeasible: Vec<EnvId>,
    /// Braking environments whose θ*'s optimum passes (leaves the lane)...
    pub brake_pass: usize,
    /// ...and of those, the ones still behind the other car at the end.
    pub brake_pass_behind_at_end: Vec<EnvId>,
}

/// [`MergeCompletion`] of a domain.
pub fn merge_completion(domain: &Domain) -> MergeCompletion {
    let star = domain.hypotheses.star;
    let per_env: Vec<(EnvId, EnvClass, Strategy, bool, bool, bool)> = (0..domain.env_ids.len())
        .into_par_iter()
        .filter(|&i| {
            matches!(
                domain.libraries[i].class,
                EnvClass::Merging | EnvClass::Braking
            )
        })
        .map(|i| {
            let id = domain.env_ids[i];
            let env = Environment::from_id(id).expect("valid");
            let track = env.other_track();
            let lib = &domain.libraries[i];
            let o = domain.optimum(EnvIndex(i), HypIndex(star));
            let centres = features::body_centres(&dynamics::rollout(&o.controls));
            let finished = strategy::merge_finished(&centres);
            let behind = centres[STEPS].1 < track.y[STEPS];
            let feasible = lib.class == EnvClass::Merging
                && !finished
                && lib.candidates.iter().any(|c| {
                    let s = dynamics::rollout(&domain.candidate_controls(env.goal, c));
                    strategy::merge_finished(&features::body_centres(&s))
                        && !strategy::collides(&s, &track)
                });
            (id, lib.class, o.strategy, finished, feasible, behind)
        })
        .collect();
    let mut m = MergeCompletion::default();
    for (id, class, s, finished, feasible, behind) in per_env {
        match class {
            EnvClass::Merging => {
                m.merging_environments += 1;
                if finished {
                    m.finished += 1;
                } else if feasible {
                    m.unfinished_but_feasible.push(id);
                } else {
                    m.unfinished_infeasible.push(id);
                }
            }
            _ if s == Strategy::BrakePass => {
                m.brake_pass += 1;
                if behind {
                    m.brake_pass_behind_at_end.push(id);
                }
            }
            _ => {}
        }
    }
    m
}
