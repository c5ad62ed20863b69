//! The six test questions (paper §6.1): for each strategy of the merging,
//! braking and tailgating classes, one environment where θ*'s optimum takes
//! that strategy, drawn at random among those not used for training (nor
//! physically identical to one that is), with four options: θ*'s own
//! trajectory, one more of the same strategy and two of the class's other
//! strategy. The three wrong options are optima of other hypotheses, each
//! at least `question_threshold` below θ*'s trajectory in reward under θ*,
//! and no two options lie within [`MIN_OPTION_SEPARATION`] of each other
//! (mean position distance), so that none looks like another. Options are
//! listed in a seeded random order.

use std::collections::{BTreeMap, HashSet};

use rand::seq::SliceRandom;
use serde::Serialize;

use super::distances::{DistanceTable, Path, mean_position_distance, path_of_controls as path};
use super::{TeachingConfig, TeachingError, streams};
use crate::driving::env::{EnvId, Environment};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::{Domain, EnvIndex, OWN_GOAL_ONLY};
use crate::driving::strategy::{EnvClass, Strategy};

/// Least mean position distance (units) between any two options.
pub const MIN_OPTION_SEPARATION: f64 = 1.0;

#[derive(Debug, Clone, Serialize)]
pub struct QuestionOption {
    /// A hypothesis whose optimum this trajectory is (the target for the
    /// correct option, else the lowest such index).
    pub hypothesis: HypIndex,
    pub strategy: Strategy,
    /// θ*ᵀφ(ξ^θ*) − θ*ᵀφ(this): 0 for the correct option.
    pub reward_gap: f64,
    pub correct: bool,
}

/// A test question as the study asks it, from teaching's selection to the
/// served plan, the pilot and the database: an environment and four
/// trajectories, each the optimal trajectory of a hypothesis there.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TestQuestion {
    pub environment_id: EnvId,
    /// Hypothesis index (into `domain.hypotheses`) of each option, in the
    /// canonical order (participants see them shuffled).
    pub options: [HypIndex; 4],
    /// Index into `options` of the taught hypothesis's own trajectory.
    pub correct: usize,
}

/// A test question as teaching selected it: the question and why each
/// option is there (what `exemplar select` reports).
#[derive(Debug, Clone, Serialize)]
pub struct SelectedQuestion {
    /// The strategy θ*'s optimum takes here.
    pub strategy: Strategy,
    pub class: EnvClass,
    pub env_id: EnvId,
    #[serde(skip)]
    pub env_index: EnvIndex,
    pub options: Vec<QuestionOption>,
    /// Position of the correct option in `options`.
    pub correct_option: usize,
}

impl SelectedQuestion {
    /// The question asked.
    pub fn question(&self) -> TestQuestion {
        TestQuestion {
            environment_id: self.env_id,
            options: std::array::from_fn(|k| self.options[k].hypothesis),
            correct: self.correct_option,
        }
    }
}

/// A trajectory of environment i: which library entry it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
enum Entry {
    Candidate(u16),
    OwnGoalOnly(usize),
}

pub(super) fn physical_key(env_id: EnvId) -> crate::driving::env::PhysicalKey {
    Environment::from_id(env_id)
        .expect("valid id")
        .physical_key()
}

/// The environments where θ* takes `strategy` and whose physical situation
/// no training example shows (`used`), in `rng`'s shuffled order: where a
/// test question of that strategy may come from.
pub(super) fn eligible_shuffled(
    table: &DistanceTable,
    strategy: Strategy,
    used: &HashSet<crate::driving::env::PhysicalKey>,
    rng: &mut impl rand::Rng,
) -> Vec<EnvIndex> {
    let mut eligible: Vec<EnvIndex> = table
        .indices()
        .filter(|&i| table.env_strategy(i) == strategy && !table.is_avoided(i))
        .filter(|&i| !used.contains(&physical_key(table.env_id(i))))
        .collect();
    eligible.shuffle(rng);
    eligible
}

pub fn select_questions(
    domain: &Domain,
    table: &DistanceTable,
    training: &[EnvIndex],
    config: &TeachingConfig,
) -> Result<Vec<SelectedQuestion>, TeachingError> {
    let mut rng = crate::seeded::stream(config.seed, streams::QUESTIONS);
    let used: HashSet<_> = training
        .iter()
        .map(|&i| physical_key(table.env_id(i)))
        .collect();
    let mut questions = Vec::new();
    for strategy in Strategy::ALL
        .into_iter()
        .filter(|s| s.class() != EnvClass::Other)
    {
        let eligible = eligible_shuffled(table, strategy, &used, &mut rng);
        let question = eligible
            .iter()
            .find_map(|&i| question_in(domain, table, i, config.question_threshold, &mut rng));
        match question {
            Some(q) => questions.push(q),
            None => {
                return Err(TeachingError::NoTestEnvironment {
                    strategy: strategy.name(),
                    threshold: config.question_threshold,
                });
            }
        }
    }
    Ok(questions)
}

/// The question of environment `i`, if its library has enough options.
fn question_in(
    domain: &Domain,
    table: &DistanceTable,
    i: EnvIndex,
    threshold: f64,
    rng: &mut crate::seeded::ChaCha8Rng,
) -> Option<SelectedQuestion> {
    let pools = OptionPools::of(domain, table, i, threshold)?;
    pools.draw(rng).filter(|q| decisive(domain, table, q))
}

/// Whether every option of `q` is its own hypothesis's best of the four by
/// the δ the table avoids ambiguity at (always, when it does not).
pub(super) fn decisive(domain: &Domain, table: &DistanceTable, q: &SelectedQuestion) -> bool {
    let Some(delta) = table.avoided_margin() else {
        return true;
    };
    let options: Vec<HypIndex> = q.options.iter().map(|o| o.hypothesis).collect();
    super::ambiguity::option_margins(domain, q.env_index, &options)
        .iter()
        .all(|&(_, margin)| margin >= delta)
}

/// The options environment `i` can offer: θ*'s trajectory, and every other
/// distinct optimum far enough below it, split into θ*'s strategy and the
/// class's other one.
pub(super) struct OptionPools {
    strategy: Strategy,
    class: EnvClass,
    env_id: EnvId,
    env_index: EnvIndex,
    star: (QuestionOption, Path),
    same: Vec<(QuestionOption, Path)>,
    opposite: Vec<(QuestionOption, Path)>,
}

impl OptionPools {
    pub(super) fn of(
        domain: &Domain,
        table: &DistanceTable,
        i: EnvIndex,
        threshold: f64,
    ) -> Option<OptionPools> {
        let lib = &domain.libraries[i.0];
        if lib.best.is_empty() {
            return None;
        }
        let env = Environment::from_id(table.env_id(i)).expect("valid id");
        let target = table.target();
        let theta = &domain.hypotheses.thetas[target];
        let entry = |h: usize| match lib.best[h] {
            OWN_GOAL_ONLY => Entry::OwnGoalOnly(h),
            c => Entry::Candidate(c),
        };
        let target_entry = entry(target);
        let star = domain.optimum(i, HypIndex(target));
        let star_reward = domain.reward(env.goal, theta, &star.raw);
        let strategy = star.strategy;
        let other = lib
            .class
            .strategies()
            .into_iter()
            .find(|&s| s != strategy)
            .expect("two strategies per class");
        // The lowest hypothesis of every distinct trajectory but θ*'s.
        let mut distinct: BTreeMap<Entry, usize> = BTreeMap::new();
        for h in 0..table.hypotheses() {
            let e = entry(h);
            if e != target_entry {
                distinct.entry(e).or_insert(h);
            }
        }
        let mut by_hypothesis: Vec<usize> = distinct.into_values().collect();
        by_hypothesis.sort_unstable();
        let mut same = Vec::new();
        let mut opposite = Vec::new();
        for h in by_hypothesis {
            let o = domain.optimum(i, HypIndex(h));
            let gap = star_reward - domain.reward(env.goal, theta, &o.raw);
            if !(gap > 0.0 && gap >= threshold) {
                continue;
            }
            let option = QuestionOption {
                hypothesis: HypIndex(h),
                strategy: o.strategy,
                reward_gap: gap,
                correct: false,
            };
            if o.strategy == strategy {
                same.push((option, path(&o.controls)));
            } else if o.strategy == other {
                opposite.push((option, path(&o.controls)));
            }
        }
        let star = (
            QuestionOption {
                hypothesis: HypIndex(target),
                strategy,
                reward_gap: 0.0,
                correct: true,
            },
            path(&star.controls),
        );
        Some(OptionPools {
            strategy,
            class: lib.class,
            env_id: env.id,
            env_index: i,
            star,
            same,
            opposite,
        })
    }

    /// One question: the pools in a random order, the first same-strategy
    /// option and the first two opposite ones that keep
    /// [`MIN_OPTION_SEPARATION`] from every option taken, in a random
    /// order. None if the pools cannot fill it.
    pub(super) fn draw(&self, rng: &mut crate::seeded::ChaCha8Rng) -> Option<SelectedQuestion> {
        let mut same = self.same.clone();
        let mut opposite = self.opposite.clone();
        same.shuffle(rng);
        opposite.shuffle(rng);
        let mut chosen = vec![self.star.clone()];
        let mut take = |pool: Vec<(QuestionOption, Path)>, k: usize| {
            let mut taken = 0;
            for candidate in pool {
                if taken == k {
                    break;
                }
                if chosen
                    .iter()
                    .all(|(_, p)| mean_position_distance(p, &candidate.1) >= MIN_OPTION_SEPARATION)
                {
                    chosen.push(candidate);
                    taken += 1;
                }
            }
            taken == k
        };
        if !take(same, 1) || !take(opposite, 2) {
            return None;
        }
        let mut options: Vec<QuestionOption> = chosen.into_iter().map(|c| c.0).collect();
        options.shuffle(rng);
        let correct_option = options
            .iter()
            .position(|o| o.correct)
            .expect("θ* is an option");
        Some(SelectedQuestion {
            strategy: self.strategy,
            class: self.class,
            env_id: self.env_id,
            env_index: self.env_index,
            options,
            correct_option,
        })
    }
}
