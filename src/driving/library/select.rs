//! Step 3 of the precompute: the optimum of every θ in every environment:
//! the best under θ of its goal-only optimum, the environment's candidates
//! and the coarse sub-grid's goal-only optima, wherever the goal-only
//! optimum meets the other car.

use std::collections::HashMap;

use crate::driving::env::Environment;
use crate::driving::features::{self, Features, Normalization};
use crate::driving::hypotheses::Hypotheses;
use crate::driving::strategy::{self, EnvClass};

use super::columns::Columns;
use super::goal_only::GoalOnlyView;
use super::specific::SpecificCandidate;
use super::{Candidate, EnvLibrary, OWN_GOAL_ONLY, PrecomputeSettings, Source, exponent_index};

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
    let all_own = dist.iter().all(|&d| d == 0.0);
    if all_own && class == EnvClass::Other {
        return EnvLibrary {
            class,
            candidates: Vec::new(),
            best: Vec::new(),
            strategy: Vec::new(),
            solves,
        };
    }
    let mut candidates: Vec<Candidate> = specific
        .iter()
        .map(|c| Candidate {
            source: Source::Specific(c.controls),
            raw: c.raw,
            strategy: strategy::strategy_of_centres(
                class,
                goal,
                &features::rollout_with_centres(&c.controls.map(|v| v as f64)).1,
                &track,
            ),
        })
        .collect();
    let goal_only_raw = |j: usize| {
        let mut f = goal_only.own[j];
        f[features::DISTANCE] = dist[j];
        f
    };
    // Each candidate normalised once; a reward is then a dot product (the
    // same arithmetic as `Normalization::reward`).
    let normed: Vec<Features> = candidates
        .iter()
        .map(|c| norm.normalize(goal, &c.raw))
        .collect();
    let coarse_normed: Vec<Features> = coarse
        .iter()
        .map(|&j| norm.normalize(goal, &goal_only_raw(j)))
        .collect();
    // The hypotheses whose goal-only optimum enters the other car's field
    // here take the best of it, the specific candidates and the coarse
    // sub-grid. Scanned candidate by candidate over all of them, θ held in
    // columns: the same comparisons, in the same order, per hypothesis as
    // scanning the candidates hypothesis by hypothesis, in a loop that
    // vectorises.
    let active: Vec<usize> = (0..hyps.len()).filter(|&h| dist[h] > 0.0).collect();
    let columns = Columns::of(active.iter().map(|&h| &hyps.thetas[h]));
    let mut rewards = Vec::with_capacity(active.len());
    let mut best_r: Vec<f64> = active
        .iter()
        .map(|&h| norm.reward(goal, &hyps.thetas[h], &goal_only_raw(h)))
        .collect();
    // Per active hypothesis: its own goal-only optimum (u32::MAX), a specific
    // candidate k, or coarse entry m (at normed.len() + m).
    let mut best_at: Vec<u32> = vec![u32::MAX; active.len()];
    // A coarse goal-only optimum that drives through the other car here is
    // no candidate (as in `specific_candidates`).
    let coarse_clear: Vec<bool> = if active.is_empty() {
        Vec::new()
    } else {
        coarse
            .iter()
            .map(|&j| {
                let centres = &trajectories.centres[j];
                !strategy::collides_with_centres(&goal_only_states[j], centres, &track)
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
    let mut next_active = 0;
    let mut index_of_goal_only: HashMap<usize, u16> = HashMap::new();
    let mut best = Vec::with_capacity(hyps.len());
    let mut strat = Vec::with_capacity(hyps.len());
    for (h, &dist_h) in dist.iter().enumerate().take(hyps.len()) {
        let mut pick: Option<(f64, usize)> = None; // (reward, goal-only index)
        if dist_h > 0.0 {
            let i = next_active;
            next_active += 1;
            let c = best_at[i] as usize;
            // Ok: specific, Err: goal-only.
            let best_c: Result<usize, usize> = if best_at[i] == u32::MAX {
                Err(h)
            } else if c < normed.len() {
                Ok(c)
            } else {
                Err(coarse[c - normed.len()])
            };
            let best_r = best_r[i];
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
        let s = strategy::strategy_of_centres(class, goal, &trajectories.centres[j], &track);
        if j == h && dist_h == 0.0 {
            best.push(OWN_GOAL_ONLY);
        } else {
            let idx = *index_of_goal_only.entry(j).or_insert_with(|| {
                candidates.push(Candidate {
                    source: Source::GoalOnly(j as u16),
                    raw: goal_only_raw(j),
                    strategy: s,
                });
                (candidates.len() - 1) as u16
            });
            best.push(idx);
        }
        strat.push(s.index() as u8);
    }
    EnvLibrary {
        class,
        candidates,
        best,
        strategy: strat,
        solves,
    }
}
