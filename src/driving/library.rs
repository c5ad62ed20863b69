//! The precompute: for every environment and every hypothesis θ ∈ Θ, the
//! optimal trajectory, as the best member of a per-environment library of
//! locally optimal candidates.
//!
//! The construction (docs/model.md §"Optimal trajectories"):
//!
//! 1. *Goal-only library.* For each goal and each θ, the optimum c0(θ) with
//!    no other car. The distance Gaussian is tapered to exactly zero, so in
//!    any environment where c0(θ) never enters the other car's field, c0(θ)
//!    is exactly optimal (every trajectory's reward is at most its goal-only
//!    reward, which c0(θ) maximises).
//! 2. *Specific candidates.* In every environment where some c0(θ) does
//!    enter the field, the optimizer is run from every strategy seed under
//!    θ*, and each distinct local optimum is continued to every hypothesis
//!    of a design set (warm starts).
//! 3. *Optimum of θ in E.* c0(θ) when it stays out of the field; otherwise
//!    the best under θ of c0(θ), E's specific candidates, and the goal-only
//!    optima of a coarse sub-grid of Θ.
//! 4. *Normalisation.* Min–max over every candidate (the goal-only library
//!    and all specific candidates). The goal-only library is re-solved until
//!    the normalisation is a fixed point, so c0(θ) is exact under the final
//!    normalisation.

use std::collections::HashMap;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::dynamics::{self, Controls, States, round_controls};
use super::env::{Environment, Goal, N_ENVIRONMENTS};
use super::features::{self, Features, Normalization, Problem};
use super::hypotheses::Hypotheses;
use super::optimize::{self, SolverSettings};
use super::params::{FEASIBILITY_TOLERANCE, N_FEATURES, N_VARS};
use super::strategy::{self, EnvClass, Strategy};

/// Settings of the precompute. Every field is part of the cache key.
#[derive(Debug, Clone, Serialize)]
pub struct PrecomputeSettings {
    /// Exponent half-width of Θ (3 → 2,401 hypotheses).
    pub theta_half_width: i32,
    /// Environment ids to compute; None = all 21,216.
    pub environments: Option<Vec<usize>>,
    pub max_iterations: usize,
    /// Design hypotheses (exponent offsets from θ*) to which every local
    /// optimum found under θ* is continued.
    pub design: Vec<[i32; 4]>,
    /// Exponents of the coarse sub-grid of goal-only optima added to every
    /// interacting environment's library.
    pub coarse_exponents: Vec<i32>,
}

impl Default for PrecomputeSettings {
    fn default() -> Self {
        let mut design = Vec::new();
        for k in 0..4 {
            for s in [-3, 3] {
                let mut e = [0; 4];
                e[k] = s;
                design.push(e);
            }
        }
        PrecomputeSettings {
            theta_half_width: 3,
            environments: None,
            max_iterations: 60,
            design,
            coarse_exponents: vec![-3, 0, 3],
        }
    }
}

/// Where a candidate comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Source {
    /// The goal-only optimum of hypothesis i.
    GoalOnly(u16),
    /// Optimized in this environment; controls stored at f32 precision.
    Specific([f32; N_VARS]),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub source: Source,
    pub raw: Features,
    pub strategy: Strategy,
}

/// Marks "the optimum is θ's own goal-only optimum c0(θ)".
pub const OWN_GOAL_ONLY: u16 = u16::MAX;

/// The per-environment result.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvLibrary {
    pub class: EnvClass,
    /// Candidates referenced by `best` (and all specific ones).
    pub candidates: Vec<Candidate>,
    /// Per hypothesis: index into `candidates`, or OWN_GOAL_ONLY. Empty
    /// when every hypothesis's optimum is its own goal-only optimum and the
    /// class is *other*.
    pub best: Vec<u16>,
    /// Per hypothesis: the strategy of its optimum (empty like `best`).
    pub strategy: Vec<u8>,
    /// Number of optimizer solves spent on this environment.
    pub solves: u32,
}

/// The goal-only library of one goal, indexed by hypothesis.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalOnlyLibrary {
    pub controls: Vec<Controls>,
    pub own: Vec<Features>,
}

/// Everything the precompute produces.
#[derive(Debug, Clone)]
pub struct Domain {
    pub hypotheses: Hypotheses,
    pub normalization: Normalization,
    pub goal_only: [GoalOnlyLibrary; 2],
    /// Environment ids, in order; `libraries[i]` belongs to `env_ids[i]`.
    pub env_ids: Vec<usize>,
    pub libraries: Vec<EnvLibrary>,
    pub stats: PrecomputeStats,
}

#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct PrecomputeStats {
    pub environments: usize,
    pub hypotheses: usize,
    pub interacting_environments: usize,
    pub goal_only_solves: usize,
    pub pilot_solves: usize,
    pub specific_solves: usize,
    pub specific_candidates: usize,
    pub discarded_infeasible: usize,
    pub normalization_rounds: usize,
    pub seconds_goal_only: f64,
    pub seconds_specific: f64,
    pub seconds_selection: f64,
}

/// A resolved optimum: everything about ξ_E^θ.
#[derive(Debug, Clone)]
pub struct Optimum {
    pub controls: Controls,
    pub raw: Features,
    pub strategy: Strategy,
}

impl Domain {
    pub fn index_of(&self, env_id: usize) -> Option<usize> {
        if self.env_ids.len() == N_ENVIRONMENTS {
            return Some(env_id).filter(|&i| i < N_ENVIRONMENTS);
        }
        self.env_ids.binary_search(&env_id).ok()
    }

    pub fn reward(&self, goal: Goal, theta: &Features, raw: &Features) -> f64 {
        self.normalization.reward(goal, theta, raw)
    }

    /// The optimal trajectory of hypothesis `h` in the environment at index `i`.
    pub fn optimum(&self, i: usize, h: usize) -> Optimum {
        let env = Environment::from_id(self.env_ids[i]).expect("valid id");
        let lib = &self.libraries[i];
        let goal_only = &self.goal_only[env.goal.index()];
        let pick = lib.best.get(h).copied().unwrap_or(OWN_GOAL_ONLY);
        if pick == OWN_GOAL_ONLY {
            let strategy = match lib.strategy.get(h) {
                Some(&s) => Strategy::from_index(s as usize).expect("stored strategy"),
                None => strategy::strategy_of(
                    EnvClass::Other,
                    env.goal,
                    &dynamics::rollout(&goal_only.controls[h]),
                    &env.other_track(),
                ),
            };
            let mut raw = goal_only.own[h];
            raw[features::DISTANCE] = 0.0;
            Optimum {
                controls: goal_only.controls[h],
                raw,
                strategy,
            }
        } else {
            let c = &lib.candidates[pick as usize];
            Optimum {
                controls: self.candidate_controls(env.goal, c),
                raw: c.raw,
                strategy: c.strategy,
            }
        }
    }

    pub fn candidate_controls(&self, goal: Goal, c: &Candidate) -> Controls {
        match c.source {
            Source::GoalOnly(j) => self.goal_only[goal.index()].controls[j as usize],
            Source::Specific(u) => u.map(|v| v as f64),
        }
    }
}

fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        let pb = indicatif::ProgressBar::new(len);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg:>22} [{bar:40}] {pos}/{len} ({eta} left)",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        pb
    } else {
        indicatif::ProgressBar::hidden()
    }
}

/// Logs a plain line every tenth of the way when there is no terminal.
struct PlainProgress {
    what: &'static str,
    total: usize,
    done: std::sync::atomic::AtomicUsize,
}

impl PlainProgress {
    fn tick(&self) {
        let d = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let step = (self.total / 10).max(1);
        if d % step == 0 || d == self.total {
            tracing::info!("{}: {d}/{}", self.what, self.total);
        }
    }
}

fn solve_from(p: &Problem, starts: &[Controls], settings: &SolverSettings) -> (Controls, usize) {
    let mut best: Option<(f64, Controls)> = None;
    for s in starts {
        let sol = optimize::solve(p, s, settings);
        let u = round_controls(&sol.controls);
        let c = p.cost(&u);
        if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
            best = Some((c, u));
        }
    }
    (best.expect("at least one start").1, starts.len())
}

/// Normalisation from the seed rollouts, used only to start the fixed point.
fn seed_normalization() -> Normalization {
    let mut items = Vec::new();
    for s in optimize::standard_seeds() {
        let states = dynamics::rollout(&s);
        for goal in Goal::ALL {
            items.push((goal, features::own_features(goal, &states)));
        }
    }
    Normalization::from_features(items.iter().map(|(g, f)| (*g, f)))
}

fn goal_only_library(
    goal: Goal,
    hyps: &Hypotheses,
    norm: &Normalization,
    previous: Option<&GoalOnlyLibrary>,
    settings: &SolverSettings,
) -> (GoalOnlyLibrary, usize) {
    let seeds: Vec<Controls> = match goal {
        Goal::MergeRight => {
            let mut v = vec![optimize::seed(optimize::Lateral::Keep, 0.0, 0)];
            for a in [-6.0, 0.0, 8.0] {
                for start in [0, 1] {
                    v.push(optimize::seed(optimize::Lateral::Right, a, start));
                }
            }
            v
        }
        Goal::Forward => [-6.0, 0.0, 8.0]
            .iter()
            .map(|&a| optimize::seed(optimize::Lateral::Keep, a, 0))
            .collect(),
    };
    let thorough = SolverSettings {
        max_iterations: 100,
        ..*settings
    };
    let results: Vec<(Controls, usize)> = hyps
        .thetas
        .par_iter()
        .enumerate()
        .map(|(h, theta)| {
            let p = Problem {
                goal,
                weights: norm.raw_weights(goal, theta),
                other: None,
            };
            match previous {
                Some(prev) => solve_from(
                    &p,
                    &[prev.controls[h]],
                    &SolverSettings {
                        max_iterations: 40,
                        ..*settings
                    },
                ),
                None => solve_from(&p, &seeds, &thorough),
            }
        })
        .collect();
    let solves = results.iter().map(|r| r.1).sum();
    let controls: Vec<Controls> = results.into_iter().map(|r| r.0).collect();
    let own = controls
        .iter()
        .map(|u| features::own_features(goal, &dynamics::rollout(u)))
        .collect();
    (GoalOnlyLibrary { controls, own }, solves)
}

fn max_relative_change(a: &Normalization, b: &Normalization) -> f64 {
    let mut worst: f64 = 0.0;
    for g in 0..2 {
        for k in 1..N_FEATURES {
            let scale = (a.max[g][k] - a.min[g][k]).abs().max(1e-12);
            worst = worst
                .max((a.min[g][k] - b.min[g][k]).abs() / scale)
                .max((a.max[g][k] - b.max[g][k]).abs() / scale);
        }
    }
    worst
}

fn exponent_index(hyps: &Hypotheses, e: [i32; 4]) -> Option<usize> {
    let n = hyps.exponents.len();
    let pos = |x: i32| hyps.exponents.iter().position(|&v| v == x);
    let mut idx = 0;
    for v in e {
        idx = idx * n + pos(v)?;
    }
    Some(idx)
}

/// Specific candidates of one interacting environment: raw features and
/// controls of every feasible local optimum.
fn specific_candidates(
    env: &Environment,
    hyps: &Hypotheses,
    norm: &Normalization,
    design: &[usize],
    settings: &SolverSettings,
) -> (Vec<(Controls, Features)>, usize, usize) {
    let track = env.other_track();
    let star = hyps.theta_star();
    let p_star = Problem {
        goal: env.goal,
        weights: norm.raw_weights(env.goal, star),
        other: Some(&track),
    };
    let mut solves = 0;
    let mut locals: Vec<Controls> = Vec::new();
    for s in optimize::standard_seeds() {
        let sol = optimize::solve(&p_star, &s, settings);
        solves += 1;
        let u = round_controls(&sol.controls);
        let duplicate = locals.iter().any(|l| {
            l.iter().zip(&u).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) < 0.05
        });
        if !duplicate {
            locals.push(u);
        }
    }
    let mut out = Vec::new();
    let mut discarded = 0;
    let mut keep = |u: Controls, out: &mut Vec<(Controls, Features)>| {
        let states = dynamics::rollout(&u);
        if features::constraint_violation(&states) > FEASIBILITY_TOLERANCE {
            discarded += 1;
            return;
        }
        out.push((u, features::raw_features(env.goal, &states, &track)));
    };
    for &u in &locals {
        keep(u, &mut out);
    }
    let warm = SolverSettings {
        max_iterations: 10,
        ..*settings
    };
    for &h in design {
        if h == hyps.star {
            continue;
        }
        let p = Problem {
            goal: env.goal,
            weights: norm.raw_weights(env.goal, &hyps.thetas[h]),
            other: Some(&track),
        };
        for &l in &locals {
            let sol = optimize::solve(&p, &l, &warm);
            solves += 1;
            keep(round_controls(&sol.controls), &mut out);
        }
    }
    (out, solves, discarded)
}

/// Runs the whole precompute.
pub fn precompute(settings: &PrecomputeSettings) -> Domain {
    let hyps = Hypotheses::grid(settings.theta_half_width);
    let solver = SolverSettings {
        max_iterations: settings.max_iterations,
        ..SolverSettings::default()
    };
    let env_ids: Vec<usize> = match &settings.environments {
        Some(ids) => {
            let mut ids = ids.clone();
            ids.sort_unstable();
            ids.dedup();
            ids
        }
        None => (0..N_ENVIRONMENTS).collect(),
    };
    let envs: Vec<Environment> = env_ids
        .iter()
        .map(|&id| Environment::from_id(id).expect("valid id"))
        .collect();
    let mut stats = PrecomputeStats {
        environments: envs.len(),
        hypotheses: hyps.len(),
        ..Default::default()
    };

    // 1. Goal-only library under a normalisation that is its own fixed point.
    let t0 = Instant::now();
    let mut norm = seed_normalization();
    let mut goal_only: Vec<GoalOnlyLibrary> = Vec::new();
    for goal in Goal::ALL {
        let (lib, n) = goal_only_library(goal, &hyps, &norm, None, &solver);
        stats.goal_only_solves += n;
        goal_only.push(lib);
    }
    let refit = |goal_only: &mut Vec<GoalOnlyLibrary>,
                 extra: &[(Goal, Features)],
                 norm: &mut Normalization,
                 stats: &mut PrecomputeStats| {
        for _ in 0..6 {
            let items = goal_only
                .iter()
                .zip(Goal::ALL)
                .flat_map(|(l, g)| l.own.iter().map(move |f| (g, f)))
                .chain(extra.iter().map(|(g, f)| (*g, f)));
            let next = Normalization::from_features(items);
            let change = max_relative_change(norm, &next);
            tracing::debug!("normalisation round: max relative change {change:.3e}");
            *norm = next;
            stats.normalization_rounds += 1;
            if change < 1e-6 {
                break;
            }
            for (g, goal) in Goal::ALL.iter().enumerate() {
                let (lib, n) = goal_only_library(*goal, &hyps, norm, Some(&goal_only[g]), &solver);
                stats.goal_only_solves += n;
                goal_only[g] = lib;
            }
        }
    };
    refit(&mut goal_only, &[], &mut norm, &mut stats);
    stats.seconds_goal_only = t0.elapsed().as_secs_f64();

    // 2. Specific candidates where some goal-only optimum interacts.
    let t1 = Instant::now();
    let goal_only_states: Vec<Vec<States>> = goal_only
        .iter()
        .map(|l| l.controls.iter().map(dynamics::rollout).collect())
        .collect();
    let interacting: Vec<bool> = envs
        .par_iter()
        .map(|e| {
            let track = e.other_track();
            goal_only_states[e.goal.index()]
                .iter()
                .any(|s| strategy::first_interaction(s, &track).is_some())
        })
        .collect();
    stats.interacting_environments = interacting.iter().filter(|&&b| b).count();
    let design: Vec<usize> = settings
        .design
        .iter()
        .filter_map(|&e| exponent_index(&hyps, e))
        .collect();
    // Physically identical environments (twins) share their candidates.
    let mut first_of_motion: HashMap<(Goal, (i64, usize, i64, i64, i64)), usize> = HashMap::new();
    let mut todo = Vec::new();
    for (i, e) in envs.iter().enumerate() {
        if interacting[i] {
            let key = (e.goal, e.motion_key());
            if let std::collections::hash_map::Entry::Vacant(v) = first_of_motion.entry(key) {
                v.insert(i);
                todo.push(i);
            }
        }
    }
    // A pilot on every 8th environment first: its candidates widen the
    // normalisation to (nearly) its final extent, so the full run optimizes
    // under (nearly) the final normalisation.
    let pilot: Vec<usize> = todo.iter().copied().step_by(8).collect();
    let run_specific = |ids: &[usize], norm: &Normalization, what: &'static str| {
        let pb = progress_bar(ids.len() as u64, what);
        let plain = PlainProgress {
            what,
            total: ids.len(),
            done: 0.into(),
        };
        let out: Vec<(usize, Vec<(Controls, Features)>, usize, usize)> = ids
            .par_iter()
            .map(|&i| {
                let (c, solves, discarded) =
                    specific_candidates(&envs[i], &hyps, norm, &design, &solver);
                pb.inc(1);
                if pb.is_hidden() {
                    plain.tick();
                }
                (i, c, solves, discarded)
            })
            .collect();
        pb.finish_and_clear();
        out
    };
    let pilot_out = run_specific(&pilot, &norm, "pilot candidates");
    stats.pilot_solves = pilot_out.iter().map(|p| p.2).sum();
    let pilot_extra: Vec<(Goal, Features)> = pilot_out
        .iter()
        .flat_map(|(i, c, _, _)| c.iter().map(|(_, f)| (envs[*i].goal, *f)))
        .collect();
    refit(&mut goal_only, &pilot_extra, &mut norm, &mut stats);
    let computed = run_specific(&todo, &norm, "specific candidates");
    let mut specific: HashMap<usize, (Vec<(Controls, Features)>, usize)> = HashMap::new();
    for (i, c, solves, discarded) in computed {
        stats.specific_solves += solves;
        stats.discarded_infeasible += discarded;
        specific.insert(i, (c, solves));
    }
    stats.seconds_specific = t1.elapsed().as_secs_f64();

    // 3. Final normalisation over every candidate; goal-only re-solved.
    let t2 = Instant::now();
    let envs_ref = &envs;
    let extra: Vec<(Goal, Features)> = specific
        .iter()
        .flat_map(|(&i, (c, _))| c.iter().map(move |(_, f)| (envs_ref[i].goal, *f)))
        .collect();
    stats.specific_candidates = specific.values().map(|(c, _)| c.len()).sum();
    let t_refit = Instant::now();
    refit(&mut goal_only, &extra, &mut norm, &mut stats);
    stats.seconds_goal_only += t_refit.elapsed().as_secs_f64();
    let goal_only_states: Vec<Vec<States>> = goal_only
        .iter()
        .map(|l| l.controls.iter().map(dynamics::rollout).collect())
        .collect();
    let envelopes: Vec<Envelope> = goal_only_states.iter().map(|s| Envelope::of(s)).collect();
    let coarse: Vec<usize> = {
        let ex = &settings.coarse_exponents;
        let mut v = Vec::new();
        for &a in ex {
            for &b in ex {
                for &c in ex {
                    for &d in ex {
                        if let Some(i) = exponent_index(&hyps, [a, b, c, d]) {
                            v.push(i);
                        }
                    }
                }
            }
        }
        v
    };
    let star = hyps.star;
    let libraries: Vec<EnvLibrary> = envs
        .par_iter()
        .map(|env| {
            let key = (env.goal, env.motion_key());
            let spec = first_of_motion.get(&key).and_then(|j| specific.get(j));
            select_optima(
                env,
                &hyps,
                &norm,
                &goal_only[env.goal.index()],
                &goal_only_states[env.goal.index()],
                &envelopes[env.goal.index()],
                spec.map(|(c, _)| c.as_slice()).unwrap_or(&[]),
                &coarse,
                star,
                spec.map(|(_, s)| *s as u32).unwrap_or(0),
            )
        })
        .collect();
    stats.seconds_selection = t2.elapsed().as_secs_f64();

    let goal_only: [GoalOnlyLibrary; 2] = goal_only.try_into().expect("two goals");
    Domain {
        hypotheses: hyps,
        normalization: norm,
        goal_only,
        env_ids,
        libraries,
        stats,
    }
}

/// Per step, the bounding box of the body centres of a set of trajectories.
pub struct Envelope {
    lo: Vec<(f64, f64)>,
    hi: Vec<(f64, f64)>,
}

impl Envelope {
    pub fn of(trajectories: &[States]) -> Self {
        let n = super::params::STEPS + 1;
        let mut lo = vec![(f64::INFINITY, f64::INFINITY); n];
        let mut hi = vec![(f64::NEG_INFINITY, f64::NEG_INFINITY); n];
        for s in trajectories {
            for t in 0..n {
                let (x, y) = features::body_centre(&s[t]);
                lo[t] = (lo[t].0.min(x), lo[t].1.min(y));
                hi[t] = (hi[t].0.max(x), hi[t].1.max(y));
            }
        }
        Envelope { lo, hi }
    }

    /// True when the other car is, at every step, farther from the box
    /// than the Gaussian's support along one axis.
    pub fn clear_of(&self, other: &super::env::OtherTrack) -> bool {
        use super::params::{DISTANCE_CUTOFF, SIGMA_ACROSS, SIGMA_ALONG};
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

/// Step 3 for one environment.
fn select_optima(
    env: &Environment,
    hyps: &Hypotheses,
    norm: &Normalization,
    goal_only: &GoalOnlyLibrary,
    goal_only_states: &[States],
    envelope: &Envelope,
    specific: &[(Controls, Features)],
    coarse: &[usize],
    star: usize,
    solves: u32,
) -> EnvLibrary {
    let track = env.other_track();
    let goal = env.goal;
    let class = strategy::classify_environment(goal, &goal_only_states[star], &track);
    // Distance feature of each goal-only optimum in this environment, skipped
    // (exactly 0) when the other car stays outside the envelope of all of
    // them widened by the Gaussian's support.
    let dist: Vec<f64> = if envelope.clear_of(&track) {
        vec![0.0; goal_only_states.len()]
    } else {
        goal_only_states
            .iter()
            .map(|s| features::distance_feature(s, &track))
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
            source: Source::Specific(u.map(|v| v as f32)),
            raw: *f,
            strategy: strategy::strategy_of(class, goal, &dynamics::rollout(u), &track),
        })
        .collect();
    let goal_only_raw = |j: usize| {
        let mut f = goal_only.own[j];
        f[features::DISTANCE] = dist[j];
        f
    };
    let mut index_of_goal_only: HashMap<usize, u16> = HashMap::new();
    let n_specific = candidates.len();
    let mut best = Vec::with_capacity(hyps.len());
    let mut strat = Vec::with_capacity(hyps.len());
    for (h, theta) in hyps.thetas.iter().enumerate() {
        let mut pick: Option<(f64, usize)> = None; // (reward, goal-only index)
        let own_reward = norm.reward(goal, theta, &goal_only_raw(h));
        if dist[h] > 0.0 {
            let mut best_r = own_reward;
            let mut best_c: Result<usize, usize> = Err(h); // Ok: specific, Err: goal-only
            for (k, c) in candidates[..n_specific].iter().enumerate() {
                let r = norm.reward(goal, theta, &c.raw);
                if r > best_r {
                    best_r = r;
                    best_c = Ok(k);
                }
            }
            for &j in coarse {
                let r = norm.reward(goal, theta, &goal_only_raw(j));
                if r > best_r {
                    best_r = r;
                    best_c = Err(j);
                }
            }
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
        let s = strategy::strategy_of(class, goal, &goal_only_states[j], &track);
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

/// Features and reward of the optimum, normalised.
pub fn describe(domain: &Domain, i: usize, h: usize) -> (Optimum, Features, f64) {
    let env = Environment::from_id(domain.env_ids[i]).expect("valid");
    let o = domain.optimum(i, h);
    let n = domain.normalization.normalize(env.goal, &o.raw);
    let r = domain.reward(env.goal, &domain.hypotheses.thetas[h], &o.raw);
    (o, n, r)
}

pub fn rollout_of(o: &Optimum) -> States {
    dynamics::rollout(&o.controls)
}
