//! Stages 3 to 5 of an environment's [`SpecificSearch`]: the refinement
//! over the served hypotheses (those whose goal-only optimum enters the
//! other car's field), the blends and the exact polish; and the columnar
//! reward scan they (and the selection) share.

use crate::driving::dynamics::round_controls;
use crate::driving::features::{self, Features};
use crate::driving::hypotheses::Hypotheses;
use crate::driving::objective::Problem;
use crate::driving::optimize::{self, SolverSettings};
use crate::driving::params::{EXACT_CONTINUATION, N_VARS, TURN_SMOOTHING, WARM_TURN_SMOOTHING};
use crate::driving::strategy;

use super::super::columns::{Columns, dot};
use super::{Kept, SpecificSearch};

/// Hypothesis indices as coordinates on the exponent grid of Θ.
pub(super) struct Grid {
    /// Exponents per axis.
    n: usize,
    coords: Vec<[i64; 4]>,
}

impl Grid {
    pub(super) fn of(hyps: &Hypotheses) -> Self {
        let n = hyps.exponents.len();
        let coords = (0..hyps.len())
            .map(|h| {
                [
                    (h / (n * n * n)) as i64,
                    ((h / (n * n)) % n) as i64,
                    ((h / n) % n) as i64,
                    (h % n) as i64,
                ]
            })
            .collect();
        Grid { n, coords }
    }

    /// Exponent L1 distance between two hypotheses.
    fn distance(&self, a: usize, b: usize) -> i64 {
        let (x, y) = (&self.coords[a], &self.coords[b]);
        (0..4).map(|k| (x[k] - y[k]).abs()).sum()
    }
}

/// A served hypothesis: one whose goal-only optimum enters the other car's
/// field, with the best candidate of each strategy slot so far
/// (refinement solves from each, so a strategy that only some hypotheses
/// prefer is not lost).
struct Entry {
    h: usize,
    /// Per slot: (reward, candidate index).
    best: [Option<(f64, usize)>; 2],
    /// Its goal-only optimum's reward here, and that optimum's slot.
    own_reward: f64,
    own_slot: usize,
    /// Exponent distance to the nearest hypothesis some candidate was
    /// optimized for (0 once solved itself).
    far: i64,
    /// The gain observed at the nearest hypothesis solved so far (1
    /// before any): where solving paid, the sampling is denser.
    near_gain: f64,
}

impl Entry {
    /// Its best candidate so far over both slots: (reward, index).
    fn top(&self) -> Option<(f64, usize)> {
        self.best
            .iter()
            .flatten()
            .copied()
            .max_by(|x, y| x.0.total_cmp(&y.0))
    }

    /// Candidate `k` of slot `sl`, with reward `r` under this hypothesis,
    /// becomes the slot's best if it beats it.
    fn offer(&mut self, r: f64, k: usize, sl: usize) {
        if self.best[sl].is_none_or(|(br, _)| r > br) {
            self.best[sl] = Some((r, k));
        }
    }

    /// Whether reward `r` beats every best of this hypothesis.
    fn beaten_by(&self, r: f64) -> bool {
        self.best.iter().flatten().all(|&(br, _)| r > br)
    }
}

/// The served hypotheses, their θ in columns, and the rewards of the
/// candidate last scored under each.
pub(super) struct Served {
    entries: Vec<Entry>,
    columns: Columns,
    rewards: Vec<f64>,
}

impl Served {
    /// The candidates that are some served hypothesis's best.
    pub(super) fn bests(&self) -> impl Iterator<Item = usize> + '_ {
        self.entries.iter().filter_map(|e| e.top().map(|(_, k)| k))
    }

    /// Scores normalised features `nf` under every served hypothesis.
    fn score(&mut self, nf: &Features) {
        self.columns.rewards_into(nf, &mut self.rewards);
    }

    /// Whether the candidate last scored beats every best of some hypothesis.
    fn scored_wins(&self) -> bool {
        self.entries
            .iter()
            .zip(&self.rewards)
            .any(|(e, &r)| e.beaten_by(r))
    }

    /// Offers the candidate last scored (index `k`, slot `sl`) to every
    /// served hypothesis.
    fn offer_scored(&mut self, k: usize, sl: usize) {
        for (e, &r) in self.entries.iter_mut().zip(&self.rewards) {
            e.offer(r, k, sl);
        }
    }

    /// Scores candidate `k` (normalised features `nf`, slot `sl`) and
    /// offers it to every served hypothesis.
    fn offer(&mut self, nf: &Features, k: usize, sl: usize) {
        self.score(nf);
        self.offer_scored(k, sl);
    }
}

impl SpecificSearch<'_> {
    /// The hypotheses whose goal-only optimum enters the other car's field,
    /// each with its best candidates so far. Rewards are dot products with
    /// normalised features (as `Normalization::reward` computes them), each
    /// candidate normalised once.
    pub(super) fn served(&self) -> Served {
        let (goal, track) = (self.env.goal, self.track);
        let centres = &self.goal_only.trajectories.centres;
        let normed: Vec<Features> = self
            .out
            .iter()
            .map(|c| self.norm.normalize(goal, &c.raw))
            .collect();
        let entries: Vec<Entry> = (0..self.hyps.len())
            .filter(|&h| strategy::first_interaction_of(&centres[h], track).is_some())
            .map(|h| {
                let theta = &self.hyps.thetas[h];
                // Its goal-only optimum's features here, from what is kept of it.
                let mut own = self.goal_only.library.own[h];
                own[features::DISTANCE] = features::distance_of_centres(&centres[h], track);
                let mut e = Entry {
                    h,
                    best: [None, None],
                    own_reward: self.norm.reward(goal, theta, &own),
                    own_slot: self.slot_of_centres(&centres[h]),
                    far: self
                        .origin
                        .iter()
                        .map(|&o| self.grid.distance(h, o))
                        .min()
                        .unwrap_or(i64::MAX),
                    near_gain: 1.0,
                };
                for (k, (c, nf)) in self.out.iter().zip(&normed).enumerate() {
                    e.offer(dot(theta, nf), k, c.slot);
                }
                e
            })
            .collect();
        let columns = Columns::of(entries.iter().map(|e| &self.hyps.thetas[e.h]));
        let rewards = Vec::with_capacity(entries.len());
        Served {
            entries,
            columns,
            rewards,
        }
    }

    /// Stage 3: repeatedly solve the served hypothesis farthest (exponent
    /// L1 distance, weighted by the gain near it) from every hypothesis
    /// some candidate was optimized for, warm-started from its best
    /// candidate of each slot; stop after `patience` consecutive solves
    /// that each gained less than `min_gain`.
    pub(super) fn refine(&mut self, served: &mut Served) {
        let refine = self.refine;
        let refine_warm = SolverSettings {
            max_iterations: refine.iterations,
            tolerance: 1e-8,
            target: None,
        };
        let mut quiet = 0;
        for _ in 0..refine.max_hypotheses {
            if quiet >= refine.patience {
                break;
            }
            let Some(pick) = served
                .entries
                .iter()
                .enumerate()
                .filter(|(_, e)| e.far > 0)
                .max_by(|(i, a), (j, b)| {
                    let score = |e: &Entry| e.far as f64 * (e.near_gain + refine.min_gain);
                    score(a).total_cmp(&score(b)).then(j.cmp(i))
                })
                .map(|(i, _)| i)
            else {
                break;
            };
            let h = served.entries[pick].h;
            let p = self.problem(h, WARM_TURN_SMOOTHING);
            // Solved: this hypothesis is not picked again whatever the outcome.
            served.entries[pick].far = 0;
            let (own_reward, own_slot) = (
                served.entries[pick].own_reward,
                served.entries[pick].own_slot,
            );
            let best_of = |e: &Entry| e.top().map_or(f64::NEG_INFINITY, |b| b.0);
            let before = best_of(&served.entries[pick]);
            for sl in 0..2 {
                let start = match served.entries[pick].best[sl] {
                    Some((r, k)) if own_slot != sl || r >= own_reward => self.out[k].controls,
                    _ if own_slot == sl => self.goal_only.library.controls[h],
                    _ => continue,
                };
                // A start that is not the hypothesis's best so far is solved
                // to beat that best, and abandoned when it cannot.
                let target = match served.entries[pick].top() {
                    Some((_, k)) if self.out[k].controls != start => {
                        Some(p.cost(&self.out[k].controls))
                    }
                    _ => None,
                };
                let p_slot = Problem {
                    keep_lane: self.in_lane_class && sl == 0,
                    ..p.clone()
                };
                let sol = optimize::solve(
                    &p_slot,
                    &start,
                    &SolverSettings {
                        target,
                        ..refine_warm
                    },
                );
                self.solves += 1;
                if sol.abandoned {
                    continue;
                }
                if !self.keep(round_controls(&sol.controls), h) {
                    continue;
                }
                let k = self.out.len() - 1;
                // The solve may have changed strategy: file it under its own.
                let nf = self.norm.normalize(self.env.goal, &self.out[k].raw);
                served.offer(&nf, k, self.out[k].slot);
            }
            let after = best_of(&served.entries[pick]);
            let gain = if before.is_finite() {
                ((after - before) / after.abs().max(1e-12)).max(0.0)
            } else {
                1.0
            };
            for e in served.entries.iter_mut() {
                let d = self.grid.distance(e.h, h);
                if d < e.far {
                    e.far = d;
                    e.near_gain = gain;
                } else if d == e.far {
                    e.near_gain = e.near_gain.max(gain);
                }
            }
            if gain < refine.min_gain {
                quiet += 1;
            } else {
                quiet = 0;
            }
        }
    }

    /// Stage 4: where neighbouring hypotheses (one exponent step apart)
    /// take different candidates of the same strategy, the optimum of the
    /// hypotheses between them lies between those trajectories. The
    /// midpoint of their controls is a candidate too, kept where some
    /// hypothesis prefers it to every other candidate: a rollout instead of
    /// a solve.
    pub(super) fn blend(&mut self, served: &mut Served) {
        self.solved = self.out.len();
        let n = self.grid.n;
        let mut index = vec![usize::MAX; self.hyps.len()];
        for (j, e) in served.entries.iter().enumerate() {
            index[e.h] = j;
        }
        for _ in 0..self.refine.blend_rounds {
            // (candidate a, candidate b, the entries that proposed them).
            let mut pairs: Vec<(usize, usize, usize, usize)> = Vec::new();
            for (i, e) in served.entries.iter().enumerate() {
                let c = self.grid.coords[e.h];
                for k in 0..4 {
                    if c[k] + 1 >= n as i64 {
                        continue;
                    }
                    let mut nc = c;
                    nc[k] += 1;
                    let hn = nc.iter().fold(0, |acc, &x| acc * n + x as usize);
                    let j = index[hn];
                    let Some(other) = served.entries.get(j) else {
                        continue;
                    };
                    for sl in 0..2 {
                        if let (Some((_, a)), Some((_, b))) = (e.best[sl], other.best[sl])
                            && a != b
                        {
                            pairs.push((a.min(b), a.max(b), i, j));
                        }
                    }
                }
            }
            pairs.sort_unstable();
            pairs.dedup_by_key(|p| (p.0, p.1));
            let mut added = 0;
            for (a, b, i, j) in pairs {
                let mut u = [0.0; N_VARS];
                for (k, v) in u.iter_mut().enumerate() {
                    *v = 0.5 * (self.out[a].controls[k] + self.out[b].controls[k]);
                }
                let u = round_controls(&u);
                let (states, centres) = features::rollout_with_centres(&u);
                let Ok(f) = self.features_of(&states, &centres) else {
                    continue;
                };
                let nf = self.norm.normalize(self.env.goal, &f);
                // The two hypotheses that proposed it first (cheap); it rarely
                // wins elsewhere when it wins for neither.
                let beats = |e: usize| {
                    let entry = &served.entries[e];
                    entry.beaten_by(dot(&self.hyps.thetas[entry.h], &nf))
                };
                if !(beats(i) || beats(j)) {
                    continue;
                }
                served.score(&nf);
                if !served.scored_wins() {
                    continue;
                }
                let sl = self.slot_of_centres(&centres);
                served.offer_scored(self.out.len(), sl);
                self.out.push(Kept {
                    controls: u,
                    raw: f,
                    slot: sl,
                });
                added += 1;
            }
            if added == 0 {
                break;
            }
        }
    }

    /// Stage 5: the candidates that are some hypothesis's best so far were
    /// optimized with a smoothed turning term (or are blends). The
    /// `exact_polish_candidates` of them that serve the most hypotheses are
    /// continued through the ε of the exact continuation, each under the
    /// first hypothesis it serves, and kept where that raises some
    /// hypothesis's exact reward.
    pub(super) fn polish(&mut self, served: &mut Served) {
        if self.refine.exact_polish_iterations == 0 {
            return;
        }
        // (hypotheses served, candidate, first entry served).
        let mut serves: Vec<(usize, usize, usize)> = Vec::new();
        for (j, e) in served.entries.iter().enumerate() {
            if let Some((_, k)) = e.top() {
                match serves.iter_mut().find(|s| s.1 == k) {
                    Some(s) => s.0 += 1,
                    None => serves.push((1, k, j)),
                }
            }
        }
        serves.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        serves.truncate(self.refine.exact_polish_candidates);
        let polish = SolverSettings {
            max_iterations: self.refine.exact_polish_iterations,
            tolerance: 1e-8,
            target: None,
        };
        for (_, k, j) in serves {
            let h = served.entries[j].h;
            let p = Problem {
                keep_lane: self.in_lane_class && self.out[k].slot == 0,
                ..self.problem(h, TURN_SMOOTHING)
            };
            let mut u = self.out[k].controls;
            for eps in EXACT_CONTINUATION {
                u = round_controls(&optimize::solve(&p.with_smoothing(eps), &u, &polish).controls);
                self.solves += 1;
            }
            let (states, centres) = features::rollout_with_centres(&u);
            let Ok(f) = self.features_of(&states, &centres) else {
                continue;
            };
            let nf = self.norm.normalize(self.env.goal, &f);
            let sl = self.slot_of_centres(&centres);
            served.offer(&nf, self.out.len(), sl);
            self.out.push(Kept {
                controls: u,
                raw: f,
                slot: sl,
            });
        }
    }
}
