//! Plain descriptions of the model and of one optimal trajectory, for the
//! CLI's `--json` and the admin API (one definition for both).

use serde::Serialize;

use super::dynamics::{self, Controls, State};
use super::env::{Environment, N_ENVIRONMENTS};
use super::features::{self, Features, Normalization};
use super::hypotheses::HypIndex;
use super::library::{Domain, EnvIndex};
use super::params::{self, DT, FEATURE_NAMES, ModelConstants};

/// Every constant of the model, Θ, θ*, the features and their normalisation.
#[derive(Debug, Clone, Serialize)]
pub struct ModelDescription {
    pub constants: ModelConstants,
    /// Environments of the full grid (Table 1).
    pub environments: usize,
    /// Environments precomputed in this domain (fewer on a reduced grid).
    pub environments_in_domain: usize,
    pub feature_names: [&'static str; 5],
    pub hypotheses: Vec<Features>,
    pub theta_star_index: usize,
    pub theta_star: Features,
    /// `min`/`max` per goal (merge_right, forward) and feature; the distance
    /// feature is not normalised (0, 1).
    pub normalization: Normalization,
}

impl ModelDescription {
    pub fn of(domain: &Domain) -> ModelDescription {
        let star = domain.hypotheses.star;
        ModelDescription {
            constants: params::constants(),
            environments: N_ENVIRONMENTS,
            environments_in_domain: domain.env_ids.len(),
            feature_names: FEATURE_NAMES,
            hypotheses: domain.hypotheses.thetas.clone(),
            theta_star_index: star,
            theta_star: domain.hypotheses.thetas[star],
            normalization: domain.normalization,
        }
    }
}

/// One optimal trajectory: controls, states, the other car, features,
/// reward and strategy.
#[derive(Debug, Clone, Serialize)]
pub struct TrajectoryDescription {
    pub environment: Environment,
    pub class: &'static str,
    pub hypothesis: Option<usize>,
    pub theta: Features,
    /// `[steering rate, acceleration]` per step.
    pub controls: Vec<[f64; 2]>,
    pub dt: f64,
    /// `[x, y, heading, speed, steering angle]` at every step.
    pub states: Vec<State>,
    pub other_car: Vec<[f64; 2]>,
    pub raw_features: Features,
    pub normalized_features: Features,
    pub feature_names: [&'static str; 5],
    pub reward: f64,
    pub strategy: &'static str,
    pub source: &'static str,
}

impl TrajectoryDescription {
    /// Hypothesis `h`'s optimum (from the library) in the domain's
    /// environment number `i`.
    pub fn of_library(domain: &Domain, i: usize, h: usize) -> TrajectoryDescription {
        let env = Environment::from_id(domain.env_ids[i]).expect("a domain's ids are valid");
        let o = domain.optimum(EnvIndex(i), HypIndex(h));
        TrajectoryDescription::new(
            domain,
            &env,
            Some(h),
            domain.hypotheses.thetas[h],
            &o.controls,
            o.strategy.name(),
            "library",
        )
    }

    pub fn new(
        domain: &Domain,
        env: &Environment,
        hypothesis: Option<usize>,
        theta: Features,
        controls: &Controls,
        strategy: &'static str,
        source: &'static str,
    ) -> TrajectoryDescription {
        let i = domain.index_of(env.id);
        let track = env.other_track();
        let states = dynamics::rollout(controls);
        let raw = features::raw_features(env.goal, &states, &track);
        TrajectoryDescription {
            environment: *env,
            class: i.map_or("unknown", |i| domain.libraries[i.0].class.name()),
            hypothesis,
            theta,
            controls: controls.chunks(2).map(|c| [c[0], c[1]]).collect(),
            dt: DT,
            states: states.to_vec(),
            other_car: track
                .x
                .iter()
                .zip(&track.y)
                .map(|(x, y)| [*x, *y])
                .collect(),
            raw_features: raw,
            normalized_features: domain.normalization.normalize(env.goal, &raw),
            feature_names: FEATURE_NAMES,
            reward: domain.reward(env.goal, &theta, &raw),
            strategy,
            source,
        }
    }
}
