//! The optimum of every θ in every environment: the best under θ of its
//! goal-only optimum, the environment's candidates and the coarse sub-grid's
//! goal-only optima, wherever the goal-only optimum meets the other car.

use super::*;

/// Per step, the bounding box of the body centres of a set of trajectories.
pub struct Envelope {
    lo: Vec<(f64, f64)>,
    hi: Vec<(f64, f64)>,
}

impl Envelope {
    pub fn of(centres: &[Centres]) -> Self {
        let n = crate::driving::params::STEPS + 1;
        let mut lo = vec![(f64::INFINITY, f64::INFINITY); n];
        let mut hi = vec![(f64::NEG_INFINITY, f64::NEG_INFINITY); n];
        for c in centres {
            for t in 0..n {
                let (x, y) = c[t];
                lo[t] = (lo[t].0.min(x), lo[t].1.min(y));
                hi[t] = (hi[t].0.max(x), hi[t].1.max(y));
            }
        }
        Envelope { lo, hi }
    }

    /// True when the other car is, at every step, farther from the box
    /// than the Gaussian's support along one axis.
    pub fn clear_of(&self, other: &crate::driving::env::OtherTrack) -> bool {
        use crate::driving::params::{DISTANCE_CUTOFF, SIGMA_ACROSS, SIGMA_ALONG};
        let reach_x = SIGMA_ACROSS * (2.0 * DISTANCE_CUTOFF).sqrt();
        let reach_y = SIGMA_ALONG * (2.0 * DISTANCE_CUTOFF).sqrt();
        (1..self.lo.len()).all(|t| {
            let (x, y) = (other.x[t], other.y[t]);
            x < self.lo[t].0 - reach_x
                || x > self.hi[t].0 + reach_x
                || y < self.lo[t].1 - reach_y
                || y > self.hi[t].1 + reach_y
        })
    }
}

/// A goal's goal-only optima rolled out once: their states, body centres
/// and the envelope of those, shared by every environment of the goal.
pub struct GoalOnlyTrajectories {
    pub states: Vec<States>,
    pub centres: Vec<Centres>,
    pub envelope: Envelope,
}

impl GoalOnlyTrajectories {
    pub fn of(library: &GoalOnlyLibrary) -> Self {
        let states: Vec<States> = library.controls.iter().map(dynamics::rollout).collect();
        let centres: Vec<Centres> = states.iter().map(features::body_centres).collect();
        let envelope = Envelope::of(&centres);
        GoalOnlyTrajectories {
            states,
            centres,
            envelope,
        }
    }

    /// Whether some goal-only optimum enters the other car's field
    /// (the environment is then "interacting").
    pub fn any_interacts(&self, track: &crate::driving::env::OtherTrack) -> bool {
        !self.envelope.clear_of(track)
            && self
                .centres
                .iter()
                .any(|c| strategy::first_interaction_of(c, track).is_some())
    }
}

/// Step 3 for one environment.
pub fn select_optima(
    env: &Environment,
    hyps: &Hypotheses,
    norm: &Normalization,
    goal_only: &GoalOnlyLibrary,
    trajectories: &GoalOnlyTrajectories,
    specific: &[SpecificCandidate],
    coarse: &[usize],
    star: usize,
    solves: u32,
) -> EnvLibrary {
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
        .map(|(u, f)| Candidate {
            source: Source::Specific(*u),
            raw: *f,
            strategy: strategy::strategy_of(
                class,
                goal,
                &dynamics::rollout(&u.map(|v| v as f64)),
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
    let columns = ThetaColumns::of(active.iter().map(|&h| &hyps.thetas[h]));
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
            .map(|&j| !strategy::collides(&goal_only_states[j], &track))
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
    for h in 0..hyps.len() {
        let mut pick: Option<(f64, usize)> = None; // (reward, goal-only index)
        if dist[h] > 0.0 {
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
        if j == h && dist[h] == 0.0 {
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
