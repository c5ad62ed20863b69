//! The random baselines (paper §6.1 and the second study), whose draws all
//! come from the configuration's seed (one stream each):
//!
//! * **Random**: `random_sequences` draws of `random_length` distinct
//!   environments; sorted by exact-IRL P (ties by draw order), the one at
//!   position ⌊(n−1)/2⌋.
//! * **Coverage-random**: one uniformly drawn environment per strategy, in
//!   shuffled order.

use rand::Rng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::Serialize;

use super::distances::DistanceTable;
use super::engine::Engine;
use super::models::UserModel;
use super::{TeachingConfig, streams};
use crate::driving::library::EnvIndex;
use crate::driving::strategy::Strategy;
use crate::seeded;

/// The exact-IRL posteriors of the random baseline's draws.
#[derive(Debug, Clone, Serialize)]
pub struct RandomDraws {
    pub sequences: usize,
    pub min_p: f64,
    pub median_p: f64,
    pub max_p: f64,
    /// Fraction of the draws with P_exact(θ*) = 1.
    pub fraction_certain: f64,
}

/// The random baseline: the median-informative of many random sequences,
/// with the spread of all draws.
pub fn random_baseline(
    table: &DistanceTable,
    config: &TeachingConfig,
) -> (Vec<EnvIndex>, RandomDraws) {
    // Drawn among the environments not avoided (all of them unless the
    // table avoids some: then `pool[k] == k`, and the draws are the same).
    let pool: Vec<EnvIndex> = table.indices().filter(|&i| !table.is_avoided(i)).collect();
    let len = config.random_length.min(pool.len());
    let mut rng = seeded::stream(config.seed, streams::RANDOM_BASELINE);
    let sequences: Vec<Vec<EnvIndex>> = (0..config.random_sequences)
        .map(|_| {
            rand::seq::index::sample(&mut rng, pool.len(), len)
                .into_iter()
                .map(|k| pool[k])
                .collect()
        })
        .collect();
    let engine = Engine::build(table, &UserModel::Exact);
    let prior = engine.prior(table.hypotheses());
    let target = table.target();
    let p: Vec<f64> = sequences
        .par_iter()
        .map(|s| {
            let mut b = prior.clone();
            for &e in s {
                b = b.updated(&engine, table, &UserModel::Exact, table.profile_of(e));
            }
            let (total, t) = b.total_and_target(target);
            t / total
        })
        .collect();
    let mut order: Vec<usize> = (0..sequences.len()).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]).then(a.cmp(&b)));
    let median = order[(order.len() - 1) / 2];
    let draws = RandomDraws {
        sequences: sequences.len(),
        min_p: p[order[0]],
        median_p: p[median],
        max_p: p[order[order.len() - 1]],
        fraction_certain: p.iter().filter(|&&v| v >= 1.0).count() as f64 / p.len() as f64,
    };
    (sequences[median].clone(), draws)
}

/// Coverage-random: one random environment per strategy, shuffled; the
/// strategies with no environment are returned too.
pub fn coverage_random(
    table: &DistanceTable,
    config: &TeachingConfig,
) -> (Vec<EnvIndex>, Vec<Strategy>) {
    let mut rng = seeded::stream(config.seed, streams::COVERAGE_RANDOM);
    let mut by_strategy: Vec<Vec<EnvIndex>> = vec![Vec::new(); Strategy::LABELS.len()];
    for i in table.indices().filter(|&i| !table.is_avoided(i)) {
        by_strategy[table.env_strategy(i).index()].push(i);
    }
    let mut picks = Vec::new();
    let mut uncovered = Vec::new();
    for s in Strategy::ALL {
        let members = &by_strategy[s.index()];
        if members.is_empty() {
            uncovered.push(s);
        } else {
            picks.push(members[rng.random_range(0..members.len())]);
        }
    }
    picks.shuffle(&mut rng);
    (picks, uncovered)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teaching::fixtures::four_environments as table;

    #[test]
    fn baselines_are_reproducible_from_the_seed_and_differ_across_seeds() {
        let t = table();
        let cfg = TeachingConfig {
            random_length: 2,
            random_sequences: 11,
            ..TeachingConfig::default()
        };
        assert_eq!(random_baseline(&t, &cfg).0, random_baseline(&t, &cfg).0);
        let (a, missing) = coverage_random(&t, &cfg);
        assert_eq!(a.len(), 4);
        assert_eq!(missing.len(), 4);
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, EnvIndex::all(&[0, 1, 2, 3]));
        let differs = (2..20).any(|seed| {
            coverage_random(
                &t,
                &TeachingConfig {
                    seed,
                    ..cfg.clone()
                },
            )
            .0 != a
        });
        assert!(differs);
    }
}
