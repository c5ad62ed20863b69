//! The distance of every hypothesis's optimal trajectory ξ_E^θ to the
//! target's ξ_E^θ* in every environment, for the three metrics of paper
//! §3.2, and nothing else: this table is all the user models need.
//!
//! * reward-based: `θᵀ(φ(ξ^θ) − φ(ξ^θ*))` on the normalised features, ≥ 0
//!   because ξ^θ is optimal under θ (clamped at 0 where the library's
//!   optimum is not quite optimal; values within a rounding tolerance of 0
//!   are stored as exactly 0, so exact-inference IRL is `d = 0`);
//! * Euclidean: the mean over t = 1..T of the distance between the two
//!   cars' positions (x, y) at step t (heading, speed and steering are left
//!   out: they are not positions, and their units would dominate or vanish);
//! * strategy-based: whether h(ξ^θ) = h(ξ^θ*).
//!
//! Environments whose distance vectors (and target strategy) are identical
//! share one *profile*; the ~18,000 environments in which every hypothesis
//! drives its goal-only optimum collapse into one profile per goal. Profiles
//! are numbered in the order of their lowest environment id, which is the
//! representative the greedy search shows.

use std::collections::HashMap;

use rayon::prelude::*;
use serde::Serialize;

use super::{AmbiguousScenes, TeachingConfig};
use crate::driving::dynamics::{self, Controls, States};
use crate::driving::env::{EnvId, Environment, Goal};
use crate::driving::features::{self, Features};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::{Domain, EnvIndex, EnvLibrary, OWN_GOAL_ONLY};
use crate::driving::margins;
use crate::driving::params::STEPS;
use crate::driving::strategy::{EnvClass, Strategy};

/// Relative tolerance below which a reward-based distance counts as 0.
pub const REWARD_TOLERANCE: f64 = 1e-12;

/// One environment's distances, as a caller builds them by hand (tests,
/// other domains).
#[derive(Debug, Clone)]
pub struct EnvDistances {
    pub env_id: EnvId,
    pub class: EnvClass,
    /// Per hypothesis, reward-based distance (≥ 0; 0 for the target).
    pub reward: Vec<f64>,
    /// Per hypothesis, Euclidean distance (≥ 0; 0 for the target).
    pub euclid: Vec<f64>,
    /// Per hypothesis, the strategy of its optimum.
    pub strategy: Vec<Strategy>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct TableStats {
    /// Environments in which every hypothesis drives its goal-only optimum.
    pub goal_only_environments: usize,
    /// (environment, hypothesis) pairs whose reward-based distance came out
    /// negative beyond the tolerance (a library optimum beaten by θ*'s
    /// under θ) and was clamped to 0.
    pub clamped_negative_rewards: usize,
    /// Of those, the pairs in goal-only environments (every hypothesis
    /// drives its own goal-only optimum there, so a clamp repeats in every
    /// goal-only environment of the goal).
    pub goal_only_clamped_pairs: usize,
    /// The most negative of the clamped distances (0 when none was).
    pub most_negative_reward: f64,
}

/// Per-environment distances, grouped into profiles.
#[derive(Debug, Clone)]
pub struct DistanceTable {
    hypotheses: usize,
    target: usize,
    words: usize,
    /// `profiles × hypotheses`, row-major.
    reward: Vec<f32>,
    euclid: Vec<f32>,
    /// `profiles × words`: bit h set when h's optimum has θ*'s strategy.
    same_strategy: Vec<u64>,
    profile_strategy: Vec<Strategy>,
    /// Environment index of each profile's lowest-id member.
    representative: Vec<usize>,
    members: Vec<u32>,
    env_ids: Vec<EnvId>,
    env_class: Vec<EnvClass>,
    env_profile: Vec<u32>,
    /// Per environment: ambiguous and so never shown
    /// ([`DistanceTable::avoiding`]); all false unless avoiding.
    avoided: Vec<bool>,
    /// Per profile: some member is not avoided (its representative is then
    /// the lowest such).
    showable: Vec<bool>,
    /// δ, when the ambiguous environments are avoided.
    avoided_margin: Option<f64>,
    pub stats: TableStats,
}

/// One profile's rows before deduplication.
struct Rows {
    reward: Vec<f32>,
    euclid: Vec<f32>,
    same_strategy: Vec<u64>,
    strategy: Strategy,
}

impl Rows {
    fn key(&self) -> [u8; 32] {
        let mut h = blake3::Hasher::new();
        h.update(&[self.strategy.index() as u8]);
        for v in self.reward.iter().chain(&self.euclid) {
            h.update(&v.to_bits().to_le_bytes());
        }
        for w in &self.same_strategy {
            h.update(&w.to_le_bytes());
        }
        *h.finalize().as_bytes()
    }
}

pub fn words_for(hypotheses: usize) -> usize {
    hypotheses.div_ceil(64)
}

fn bits_of(n: usize, f: impl Fn(usize) -> bool) -> Vec<u64> {
    let mut bits = vec![0u64; words_for(n)];
    for h in 0..n {
        if f(h) {
            bits[h / 64] |= 1 << (h % 64);
        }
    }
    bits
}

/// Positions (x, y) of a trajectory at steps 1..=T.
pub type Path = [[f64; 2]; STEPS];

fn path_of(states: &States) -> Path {
    let mut p = [[0.0; 2]; STEPS];
    for t in 0..STEPS {
        p[t] = [states[t + 1][dynamics::X], states[t + 1][dynamics::Y]];
    }
    p
}

pub fn path_of_controls(u: &Controls) -> Path {
    path_of(&dynamics::rollout(u))
}

/// The paper's Euclidean-based distance on positions: mean over t = 1..T.
pub fn mean_position_distance(a: &Path, b: &Path) -> f64 {
    let total: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
        .sum();
    total / STEPS as f64
}

/// Reward-based distance `θᵀφ(ξ^θ) − θᵀφ(ξ^θ*)`, with the tolerance and
/// clamping of the module doc; the second value is the unclamped one.
fn reward_distance(own: f64, of_target: f64) -> (f64, f64) {
    let d = own - of_target;
    if d <= REWARD_TOLERANCE * (1.0 + own.abs()) {
        (0.0, d)
    } else {
        (d, d)
    }
}

impl DistanceTable {
    pub fn hypotheses(&self) -> usize {
        self.hypotheses
    }
    pub fn target(&self) -> usize {
        self.target
    }
    pub fn words(&self) -> usize {
        self.words
    }
    pub fn profiles(&self) -> usize {
        self.representative.len()
    }
    /// Every environment's position, in order (a table built from a
    /// domain numbers them as the domain does).
    pub fn indices(&self) -> impl Iterator<Item = EnvIndex> + use<> {
        (0..self.env_ids.len()).map(EnvIndex)
    }
    pub fn environments(&self) -> usize {
        self.env_ids.len()
    }
    pub fn env_id(&self, i: EnvIndex) -> EnvId {
        self.env_ids[i.0]
    }
    pub fn env_class(&self, i: EnvIndex) -> EnvClass {
        self.env_class[i.0]
    }
    pub fn profile_of(&self, i: EnvIndex) -> usize {
        self.env_profile[i.0] as usize
    }
    /// The strategy of the target's optimum in environment `i`.
    pub fn env_strategy(&self, i: EnvIndex) -> Strategy {
        self.profile_strategy[self.profile_of(i)]
    }
    pub fn profile_strategy(&self, p: usize) -> Strategy {
        self.profile_strategy[p]
    }
    /// The environment index the greedy search shows for profile `p`.
    pub fn representative(&self, p: usize) -> EnvIndex {
        EnvIndex(self.representative[p])
    }
    /// Number of environments sharing profile `p`.
    pub fn members(&self, p: usize) -> usize {
        self.members[p] as usize
    }
    pub fn reward_row(&self, p: usize) -> &[f32] {
        &self.reward[p * self.hypotheses..(p + 1) * self.hypotheses]
    }
    pub fn euclid_row(&self, p: usize) -> &[f32] {
        &self.euclid[p * self.hypotheses..(p + 1) * self.hypotheses]
    }
    pub fn same_strategy_row(&self, p: usize) -> &[u64] {
        &self.same_strategy[p * self.words..(p + 1) * self.words]
    }
    pub fn same_strategy(&self, p: usize, h: usize) -> bool {
        self.same_strategy_row(p)[h / 64] >> (h % 64) & 1 == 1
    }
    /// Environment index of an environment id, if present.
    pub fn index_of(&self, env_id: EnvId) -> Option<EnvIndex> {
        self.env_ids.binary_search(&env_id).ok().map(EnvIndex)
    }

    /// A table from hand-built distances (environments in any order).
    pub fn from_environments(
        hypotheses: usize,
        target: usize,
        mut envs: Vec<EnvDistances>,
    ) -> DistanceTable {
        assert!(target < hypotheses, "target {target} outside Θ");
        envs.sort_by_key(|e| e.env_id);
        let rows = envs
            .iter()
            .map(|e| {
                assert_eq!(e.reward.len(), hypotheses);
                assert_eq!(e.euclid.len(), hypotheses);
                assert_eq!(e.strategy.len(), hypotheses);
                let s = e.strategy[target];
                Some(Rows {
                    reward: e.reward.iter().map(|&v| v as f32).collect(),
                    euclid: e.euclid.iter().map(|&v| v as f32).collect(),
                    same_strategy: bits_of(hypotheses, |h| e.strategy[h] == s),
                    strategy: s,
                })
            })
            .collect();
        Self::assemble(
            hypotheses,
            target,
            envs.iter().map(|e| e.env_id).collect(),
            envs.iter().map(|e| e.class).collect(),
            rows,
            |_| unreachable!("every row is given"),
            TableStats::default(),
        )
    }

    /// The table of a precomputed domain, teaching hypothesis `target`.
    pub fn from_domain(domain: &Domain, target: usize) -> DistanceTable {
        let n = domain.hypotheses.len();
        assert!(target < n, "target {target} outside Θ");
        let shared = GoalOnlyParts::of(domain, target);
        let envs: Vec<Environment> = domain
            .env_ids
            .iter()
            .map(|&id| Environment::from_id(id).expect("valid id"))
            .collect();
        let per_env: Vec<Option<(Rows, usize, f64)>> = (0..envs.len())
            .into_par_iter()
            .map(|i| shared.env_rows(&envs[i], &domain.libraries[i]))
            .collect();
        let mut stats = TableStats::default();
        let mut rows = Vec::with_capacity(per_env.len());
        for r in per_env {
            match r {
                Some((rows_i, clamped, most_negative)) => {
                    stats.clamped_negative_rewards += clamped;
                    stats.most_negative_reward = stats.most_negative_reward.min(most_negative);
                    rows.push(Some(rows_i));
                }
                None => {
                    stats.goal_only_environments += 1;
                    rows.push(None);
                }
            }
        }
        let goal_only_reward = shared.goal_only_rewards();
        for (i, r) in rows.iter().enumerate() {
            if r.is_none() {
                let (_, clamped, most_negative) = &goal_only_reward[envs[i].goal.index()];
                stats.clamped_negative_rewards += clamped;
                stats.goal_only_clamped_pairs += clamped;
                stats.most_negative_reward = stats.most_negative_reward.min(*most_negative);
            }
        }
        Self::assemble(
            n,
            target,
            domain.env_ids.clone(),
            domain.libraries.iter().map(|l| l.class).collect(),
            rows,
            |i| shared.goal_only_rows(envs[i].goal, &goal_only_reward),
            stats,
        )
    }

    /// Deduplicates rows into profiles. `rows[i]` None: environment i is a
    /// goal-only environment whose rows `fill(i)` gives (called once per
    /// distinct goal-only key).
    fn assemble(
        hypotheses: usize,
        target: usize,
        env_ids: Vec<EnvId>,
        env_class: Vec<EnvClass>,
        rows: Vec<Option<Rows>>,
        fill: impl Fn(usize) -> Rows,
        stats: TableStats,
    ) -> DistanceTable {
        let words = words_for(hypotheses);
        let mut table = DistanceTable {
            hypotheses,
            target,
            words,
            reward: Vec::new(),
            euclid: Vec::new(),
            same_strategy: Vec::new(),
            profile_strategy: Vec::new(),
            representative: Vec::new(),
            members: Vec::new(),
            env_profile: Vec::with_capacity(env_ids.len()),
            avoided: vec![false; env_ids.len()],
            showable: Vec::new(),
            avoided_margin: None,
            env_ids,
            env_class,
            stats,
        };
        let mut by_key: HashMap<[u8; 32], u32> = HashMap::new();
        // All goal-only environments of a goal have the same rows: computed
        // once, at the first one.
        let mut goal_only_profile: HashMap<crate::driving::env::Goal, u32> = HashMap::new();
        for (i, r) in rows.into_iter().enumerate() {
            let goal_only_goal = match &r {
                Some(_) => None,
                None => Some(
                    Environment::from_id(table.env_ids[i])
                        .map(|e| e.goal)
                        .expect("valid id"),
                ),
            };
            if let Some(goal) = goal_only_goal
                && let Some(&p) = goal_only_profile.get(&goal)
            {
                table.env_profile.push(p);
                table.members[p as usize] += 1;
                continue;
            }
            let r = r.unwrap_or_else(|| fill(i));
            let p = match by_key.get(&r.key()) {
                Some(&p) => {
                    table.members[p as usize] += 1;
                    p
                }
                None => {
                    let p = table.representative.len() as u32;
                    by_key.insert(r.key(), p);
                    table.reward.extend_from_slice(&r.reward);
                    table.euclid.extend_from_slice(&r.euclid);
                    table.same_strategy.extend_from_slice(&r.same_strategy);
                    table.profile_strategy.push(r.strategy);
                    table.representative.push(i);
                    table.members.push(1);
                    p
                }
            };
            if let Some(goal) = goal_only_goal {
                goal_only_profile.insert(goal, p);
            }
            table.env_profile.push(p);
        }
        table.showable = vec![true; table.representative.len()];
        table
    }

    /// The table teaching selects on: [`Self::from_domain`], avoiding the
    /// ambiguous environments when `config` says so.
    pub fn for_teaching(domain: &Domain, target: usize, config: &TeachingConfig) -> DistanceTable {
        let table = DistanceTable::from_domain(domain, target);
        match config.ambiguous {
            AmbiguousScenes::Report => table,
            AmbiguousScenes::Avoid => {
                let avoided = margins::margins(domain, HypIndex(target))
                    .iter()
                    .map(|m| m.is_some_and(|m| m.ambiguous(config.margin)))
                    .collect();
                table.avoiding(avoided, config.margin)
            }
        }
    }

    /// Marks these environments (by index) ambiguous at δ `margin`, never
    /// to be shown: a profile's representative becomes its lowest member
    /// that is not, and a profile with none is never shown.
    pub fn avoiding(mut self, avoided: Vec<bool>, margin: f64) -> Self {
        assert_eq!(avoided.len(), self.env_ids.len());
        let mut found = vec![false; self.representative.len()];
        for (i, &a) in avoided.iter().enumerate() {
            let p = self.profile_of(EnvIndex(i));
            if !a && !found[p] {
                found[p] = true;
                self.representative[p] = i;
            }
        }
        self.avoided = avoided;
        self.showable = found;
        self.avoided_margin = Some(margin);
        self
    }

    /// Whether environment `i` is ambiguous and avoided.
    pub fn is_avoided(&self, i: EnvIndex) -> bool {
        self.avoided[i.0]
    }

    /// Whether profile `p` may be shown (some member is not avoided).
    pub fn showable(&self, p: usize) -> bool {
        self.showable[p]
    }

    /// δ, when the table avoids the ambiguous environments.
    pub fn avoided_margin(&self) -> Option<f64> {
        self.avoided_margin
    }
}

/// What every environment's rows in [`DistanceTable::from_domain`] share,
/// per goal: the goal-only optima's paths, each hypothesis's reward of its
/// own goal-only optimum (distance feature 0) and the Euclidean distance of
/// every goal-only optimum to the target's.
struct GoalOnlyParts<'a> {
    domain: &'a Domain,
    target: usize,
    paths: Vec<Vec<Path>>,
    own_reward: Vec<Vec<f64>>,
    euclid: Vec<Vec<f64>>,
}

impl<'a> GoalOnlyParts<'a> {
    fn of(domain: &'a Domain, target: usize) -> Self {
        let hyps = &domain.hypotheses;
        let n = hyps.len();
        let norm = &domain.normalization;
        let paths: Vec<Vec<Path>> = domain
            .goal_only
            .par_iter()
            .map(|l| l.controls.iter().map(path_of_controls).collect())
            .collect();
        let own_reward: Vec<Vec<f64>> = Goal::ALL
            .iter()
            .map(|&goal| {
                (0..n)
                    .map(|h| {
                        norm.reward(
                            goal,
                            &hyps.thetas[h],
                            &goal_only_raw(domain, goal.index(), h),
                        )
                    })
                    .collect()
            })
            .collect();
        let euclid: Vec<Vec<f64>> = (0..2)
            .map(|g| {
                let t = &paths[g][target];
                paths[g]
                    .iter()
                    .map(|p| mean_position_distance(p, t))
                    .collect()
            })
            .collect();
        GoalOnlyParts {
            domain,
            target,
            paths,
            own_reward,
            euclid,
        }
    }

    /// The rows of one environment with the number of its clamped reward
    /// distances and the most negative of them; None for a goal-only
    /// environment (every hypothesis drives its goal-only optimum).
    fn env_rows(&self, env: &Environment, lib: &EnvLibrary) -> Option<(Rows, usize, f64)> {
        if lib.best.is_empty() {
            return None;
        }
        let (domain, target) = (self.domain, self.target);
        let hyps = &domain.hypotheses;
        let n = hyps.len();
        let norm = &domain.normalization;
        let g = env.goal.index();
        let track_free = |c: u16| c == OWN_GOAL_ONLY;
        let raw_of = |h: usize| -> Features {
            match lib.best[h] {
                OWN_GOAL_ONLY => goal_only_raw(domain, g, h),
                c => lib.candidates[c as usize].raw,
            }
        };
        let target_pick = lib.best[target];
        let target_raw = raw_of(target);
        let target_path = match target_pick {
            OWN_GOAL_ONLY => self.paths[g][target],
            c => {
                path_of_controls(&domain.candidate_controls(env.goal, &lib.candidates[c as usize]))
            }
        };
        let mut candidate_euclid: Vec<Option<f64>> = vec![None; lib.candidates.len()];
        let mut reward = Vec::with_capacity(n);
        let mut euclid = Vec::with_capacity(n);
        let mut clamped = 0;
        let mut most_negative: f64 = 0.0;
        for h in 0..n {
            let theta = &hyps.thetas[h];
            let pick = lib.best[h];
            let own = if track_free(pick) {
                self.own_reward[g][h]
            } else {
                norm.reward(env.goal, theta, &raw_of(h))
            };
            let (d, raw_d) = if pick == target_pick && !track_free(pick) {
                (0.0, 0.0)
            } else {
                reward_distance(own, norm.reward(env.goal, theta, &target_raw))
            };
            if raw_d < -REWARD_TOLERANCE * (1.0 + own.abs()) {
                clamped += 1;
                most_negative = most_negative.min(raw_d);
            }
            reward.push(d.max(0.0) as f32);
            let e = match (pick, target_pick) {
                (OWN_GOAL_ONLY, OWN_GOAL_ONLY) => self.euclid[g][h],
                (OWN_GOAL_ONLY, _) => mean_position_distance(&self.paths[g][h], &target_path),
                (c, t) if c == t => 0.0,
                (c, _) => *candidate_euclid[c as usize].get_or_insert_with(|| {
                    let u = domain.candidate_controls(env.goal, &lib.candidates[c as usize]);
                    mean_position_distance(&path_of_controls(&u), &target_path)
                }),
            };
            euclid.push(e as f32);
        }
        let s = lib.strategy[target];
        let rows = Rows {
            reward,
            euclid,
            same_strategy: bits_of(n, |h| lib.strategy[h] == s),
            strategy: Strategy::from_index(s as usize).expect("stored strategy"),
        };
        Some((rows, clamped, most_negative))
    }

    /// The goal-only profile of a goal: every hypothesis drives c0(θ).
    /// Its reward distances, per goal, with the hypotheses clamped: a
    /// hypothesis whose own goal-only optimum θ*'s beats under θ (by
    /// solver noise) is clamped in every goal-only environment of that
    /// goal, and counted once per such environment.
    fn goal_only_rewards(&self) -> Vec<(Vec<f32>, usize, f64)> {
        let (domain, target) = (self.domain, self.target);
        let hyps = &domain.hypotheses;
        let norm = &domain.normalization;
        Goal::ALL
            .iter()
            .map(|&goal| {
                let g = goal.index();
                let target_raw = goal_only_raw(domain, g, target);
                let mut clamped = 0;
                let mut most_negative: f64 = 0.0;
                let reward = (0..hyps.len())
                    .map(|h| {
                        let own = self.own_reward[g][h];
                        let (d, raw_d) =
                            reward_distance(own, norm.reward(goal, &hyps.thetas[h], &target_raw));
                        if raw_d < -REWARD_TOLERANCE * (1.0 + own.abs()) {
                            clamped += 1;
                            most_negative = most_negative.min(raw_d);
                        }
                        d.max(0.0) as f32
                    })
                    .collect();
                (reward, clamped, most_negative)
            })
            .collect()
    }

    /// The rows of a goal-only environment of `goal`, from its reward
    /// distances ([`GoalOnlyParts::goal_only_rewards`]).
    fn goal_only_rows(&self, goal: Goal, goal_only_reward: &[(Vec<f32>, usize, f64)]) -> Rows {
        let g = goal.index();
        let reward = goal_only_reward[g].0.clone();
        let strategy = match goal {
            Goal::MergeRight => Strategy::OtherMerge,
            Goal::Forward => Strategy::OtherForward,
        };
        Rows {
            reward,
            euclid: self.euclid[g].iter().map(|&v| v as f32).collect(),
            same_strategy: bits_of(self.domain.hypotheses.len(), |_| true),
            strategy,
        }
    }
}

/// Goal `g`'s goal-only optimum of hypothesis `h`, with the distance
/// feature 0 (no other car in its field).
fn goal_only_raw(domain: &Domain, g: usize, h: usize) -> Features {
    let mut f = domain.goal_only[g].own[h];
    f[features::DISTANCE] = 0.0;
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(id: usize, reward: &[f64], euclid: &[f64], strategy: &[Strategy]) -> EnvDistances {
        EnvDistances {
            env_id: EnvId(id),
            class: EnvClass::Merging,
            reward: reward.to_vec(),
            euclid: euclid.to_vec(),
            strategy: strategy.to_vec(),
        }
    }

    #[test]
    fn identical_environments_share_a_profile_represented_by_the_lowest_id() {
        use Strategy::{MergeAhead as A, MergeBehind as B};
        let t = DistanceTable::from_environments(
            3,
            0,
            vec![
                env(9, &[0.0, 1.0, 2.0], &[0.0, 3.0, 4.0], &[A, B, A]),
                env(4, &[0.0, 1.0, 2.0], &[0.0, 3.0, 4.0], &[A, B, A]),
                env(5, &[0.0, 1.0, 2.5], &[0.0, 3.0, 4.0], &[A, B, A]),
            ],
        );
        assert_eq!(t.environments(), 3);
        assert_eq!(t.profiles(), 2);
        // Sorted by id: 4, 5, 9; 4 and 9 share profile 0.
        assert_eq!(t.env_id(EnvIndex(0)), EnvId(4));
        assert_eq!(t.profile_of(EnvIndex(0)), t.profile_of(EnvIndex(2)));
        assert_eq!(t.representative(t.profile_of(EnvIndex(2))), EnvIndex(0));
        assert_eq!(t.members(0), 2);
        assert!(t.same_strategy(0, 2) && !t.same_strategy(0, 1));
    }

    #[test]
    fn mean_position_distance_averages_over_the_steps() {
        let a = [[0.0, 0.0]; STEPS];
        let mut b = [[3.0, 4.0]; STEPS];
        assert_eq!(mean_position_distance(&a, &b), 5.0);
        for p in b.iter_mut().take(STEPS / 2) {
            *p = [0.0, 0.0];
        }
        assert_eq!(mean_position_distance(&a, &b), 2.5);
    }

    #[test]
    fn reward_distance_within_rounding_is_zero_and_negative_is_reported() {
        assert_eq!(reward_distance(-3.0, -3.0 - 1e-15).0, 0.0);
        assert!(reward_distance(-3.0, -3.1).0 > 0.09);
        let (d, raw) = reward_distance(-3.0, -2.0);
        assert_eq!(d, 0.0);
        assert_eq!(raw, -1.0);
    }
}
