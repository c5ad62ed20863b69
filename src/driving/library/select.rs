//! Step 3 of the precompute: the optimum of every θ in every environment:
//! the best under θ of its goal-only optimum, the environment's candidates
//! and the coarse sub-grid's goal-only optima, wherever the goal-only
//! optimum meets the other car.

use std::collections::HashMap;

use crate::driving::env::{Environment, Goal, OtherTrack};
use crate::driving::features::{self, Features, Normalization};
use crate::driving::hypotheses::Hypotheses;
use crate::driving::strategy::{self, EnvClass};

use super::columns::Columns;
use super::goal_only::{GoalOnlyTrajectories, GoalOnlyView};
use super::specific::SpecificCandidate;
use super::{
    Candidate, EnvLibrary, GoalOnlyLibrary, OWN_GOAL_ONLY, PrecomputeSettings, Source,
    exponent_index,
};

/// What every environment's selection shares.
#[derive(Clone, Copy)]
pub struct Selection<'a> {
    pub hyps: &'a Hypotheses,
    /// The final normalisation.
    pub norm: &'a Normalization,
    /// Indices in Θ of the coarse sub-grid ([`coarse_indices`]).
    pub coarse: &'a [usize],
}

/// Indices in Θ of the coarse sub-grid: every combination of the settings'
/// coarse exponents.
pub fn coarse_indices(hyps: &Hypotheses, settings: &PrecomputeSettings) -> Vec<usize> {
    let ex = &settings.coarse_exponents;
    let mut v = Vec::new();
    for &a in ex {
        for &b in ex {
            for &c in ex {
                for &d in ex {
                    if let Some(i) = exponent_index(hyps, [a, b, c, d]) {
                        v.push(i);
                    }
                }
            }
        }
    }
    v
}

/// Step 3 for one environment: its library, from its specific candidates
/// (those of its physical twin) and the `solves` they took.
pub fn select_optima(
    env: &Environment,
    goal_only: GoalOnlyView<'_>,
    specific: &[SpecificCandidate],
    solves: u32,
    selection: &Selection<'_>,
) -> EnvLibrary {
    let here = EnvSelection::new(env, goal_only, selection);
    let class = here.class;
    let all_own = here.dist.iter().all(|&d| d == 0.0);
    if all_own && class == EnvClass::Other {
        return EnvLibrary {
            class,
            candidates: Vec::new(),
            best: Vec::new(),
            strategy: Vec::new(),
            solves,
        };
    }
    let mut candidates = here.specific_candidates(specific);
    let scan = here.scan(&candidates);
    let (best, strategy) = here.picks(&scan, &mut candidates);
    EnvLibrary {
        class,
        candidates,
        best,
        strategy,
        solves,
    }
}

/// What the steps of one environment's selection share.
struct EnvSelection<'a> {
    hyps: &'a Hypotheses,
    norm: &'a Normalization,
    coarse: &'a [usize],
    goal_only: &'a GoalOnlyLibrary,
    trajectories: &'a GoalOnlyTrajectories,
    goal: Goal,
    track: OtherTrack,
    class: EnvClass,
    /// Distance feature of each goal-only optimum in this environment.
    dist: Vec<f64>,
}

/// Per hypothesis whose goal-only optimum enters the other car's field
/// (active, in order), the best reward and where it is: its own goal-only
/// optimum (u32::MAX), a specific candidate k, or coarse entry m (at
/// `specific + m`).
struct Scan {
    /// The number of specific candidates.
    specific: usize,
    best_r: Vec<f64>,
    best_at: Vec<u32>,
}

impl<'a> EnvSelection<'a> {
    fn new(env: &Environment, goal_only: GoalOnlyView<'a>, selection: &Selection<'a>) -> Self {
        let Selection { hyps, norm, coarse } = *selection;
        let GoalOnlyView {
            library: goal_only,
            trajectories,
        } = goal_only;
        let star = hyps.star;
        let track = env.other_track();
        let goal = env.goal;
        let goal_only_states = &trajectories.states;
        let class = strategy::classify_environment(goal, &goal_only_states[star], &track);
        // Distance feature of each goal-only optimum in this environment, skipped
        // (exactly 0) when the other car stays outside the envelope of all of
        // them widened by the Gaussian's support.
        let dist: Vec<f64> = if trajectories.envelope.clear_of(&track) {
            vec![0.0; goal_only_states.len()]
        } else {
            trajectories
                .centres
                .iter()
                .map(|c| features::distance_of_centres(c, &track))
                .collect()
        };
        EnvSelection {
            hyps,
            norm,
            coarse,
            goal_only,
            trajectories,
            goal,
            track,
            class,
            dist,
        }
    }

    /// The specific candidates with their strategies here.
    fn specific_candidates(&self, specific: &[SpecificCandidate]) -> Vec<Candidate> {
        specific
            .iter()
            .map(|c| Candidate {
                source: Source::Specific(c.controls),
                raw: c.raw,
                strategy: strategy::strategy_of_centres(
                    self.class,
                    self.goal,
                    &features::rollout_with_centres(&c.controls.map(|v| v as f64)).1,
                    &self.track,
                ),
            })
            .collect()
    }

    /// Goal-only optimum `j`'s raw features here.
    fn goal_only_raw(&self, j: usize) -> Features {
        let mut f = self.goal_only.own[j];
        f[features::DISTANCE] = self.dist[j];
        f
    }

    /// The best of every active hypothesis over its own goal-only optimum,
    /// the specific `candidates` and the coarse sub-grid.
    fn scan(&self, candidates: &[Candidate]) -> Scan {
        let (hyps, norm, goal, coarse) = (self.hyps, self.norm, self.goal, self.coarse);
        // Each candidate normalised once; a reward is then a dot product (the
        // same arithmetic as `Normalization::reward`).
        let normed: Vec<Features> = candidates
            .iter()
            .map(|c| norm.normalize(goal, &c.raw))
            .collect();
        let coarse_normed: Vec<Features> = coarse
            .iter()
            .map(|&j| norm.normalize(goal, &self.goal_only_raw(j)))
            .collect();
        // The hypotheses whose goal-only optimum enters the other car's field
        // here take the best of it, the specific candidates and the coarse
        // sub-grid. Scanned candidate by candidate over all of them, θ held in
        // columns: the same comparisons, in the same order, per hypothesis as
        // scanning the candidates hypothesis by hypothesis, in a loop that
        // vectorises.
        let active: Vec<usize> = (0..hyps.len()).filter(|&h| self.dist[h] > 0.0).collect();
        let columns = Columns::of(active.iter().map(|&h| &hyps.thetas[h]));
        let mut rewards = Vec::with_capacity(active.len());
        let mut best_r: Vec<f64> = active
            .iter()
            .map(|&h| norm.reward(goal, &hyps.thetas[h], &self.goal_only_raw(h)))
            .collect();
        let mut best_at: Vec<u32> = vec![u32::MAX; active.len()];
        // A coarse goal-only optimum that drives through the other car here is
        // no candidate (as in `specific_candidates`).
        let coarse_clear: Vec<bool> = if active.is_empty() {
            Vec::new()
        } else {
            coarse
                .iter()
                .map(|&j| {
                    let centres = &self.trajectories.centres[j];
                    let states = &self.trajectories.states[j];
                    !strategy::collides_with_centres(states, centres, &self.track)
                })
                .collect()
        };
        for (c, nf) in normed.iter().chain(&coarse_normed).enumerate() {
            if c >= normed.len() && !coarse_clear[c - normed.len()] {
                continue;
            }
            columns.rewards_into(nf, &mut rewards);
            for ((b, at), &r) in best_r.iter_mut().zip(best_at.iter_mut()).zip(&rewards) {
                if r > *b {
                    *b = r;
                    *at = c as u32;
                }
            }
        }
        Scan {
            specific: normed.len(),
            best_r,
            best_at,
        }
    }

    /// Every hypothesis's optimum (an index into `candidates`, which gains
    /// the goal-only optima picked, or OWN_GOAL_ONLY) and its strategy.
    fn picks(&self, scan: &Scan, candidates: &mut Vec<Candidate>) -> (Vec<u16>, Vec<u8>) {
        let (hyps, coarse, specific) = (self.hyps, self.coarse, scan.specific);
        let mut next_active = 0;
        let mut index_of_goal_only: HashMap<usize, u16> = HashMap::new();
        let mut best = Vec::with_capacity(hyps.len());
        let mut strat = Vec::with_capacity(hyps.len());
        for (h, &dist_h) in self.dist.iter().enumerate().take(hyps.len()) {
            let mut pick: Option<(f64, usize)> = None; // (reward, goal-only index)
            if dist_h > 0.0 {
                let i = next_active;
                next_active += 1;
                let c = scan.best_at[i] as usize;
                // Ok: specific, Err: goal-only.
                let best_c: Result<usize, usize> = if scan.best_at[i] == u32::MAX {
                    Err(h)
                } else if c < specific {
                    Ok(c)
                } else {
                    Err(coarse[c - specific])
                };
                let best_r = scan.best_r[i];
                match best_c {
                    Ok(k) => {
                        best.push(k as u16);
                        strat.push(candidates[k].strategy.index() as u8);
                        continue;
                    }
                    Err(j) => pick = Some((best_r, j)),
                }
            }
            let j = pick.map(|p| p.1).unwrap_or(h);
            let s = strategy::strategy_of_centres(
                self.class,
                self.goal,
                &self.trajectories.centres[j],
                &self.track,
            );
            if j == h && dist_h == 0.0 {
                best.push(OWN_GOAL_ONLY);
            } else {
                let idx = *index_of_goal_only.entry(j).or_insert_with(|| {
                    candidates.push(Candidate {
                        source: Source::GoalOnly(j as u16),
                        raw: self.goal_only_raw(j),
                        strategy: s,
                    });
                    (candidates.len() - 1) as u16
                });
                best.push(idx);
            }
            strat.push(s.index() as u8);
        }
        (best, strat)
    }
}
