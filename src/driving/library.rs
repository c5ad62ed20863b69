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
//!    normalisation. Its ranges are set by the goal-only library and a
//!    pilot's candidates before the main run, which discards any candidate
//!    outside them: every specific candidate is solved under the final
//!    normalisation.
//!
//! This file holds the precompute's types and [`precompute`] itself, which
//! runs the steps in order; each step has its file: 1 and 4's fixed point
//! `goal_only.rs`, 2 `specific.rs` (with `specific/refine.rs`), 3
//! `select.rs`; the checks of a finished domain are `validate.rs`.

use std::collections::HashMap;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::dynamics::{self, Controls};
use super::env::{EnvId, Environment, Goal, N_ENVIRONMENTS, PhysicalKey};
use super::features::{self, Features, Normalization};
use super::hypotheses::{HypIndex, Hypotheses};
use super::optimize::SolverSettings;
use super::params::N_VARS;
use super::progress::Progress;
use super::strategy::{self, EnvClass, Strategy};

mod columns;
mod goal_only;
mod select;
mod specific;
mod validate;

pub use goal_only::*;
pub use select::*;
pub use specific::*;
pub use validate::*;

/// The precompute's settings a user may change: `[precompute]` of the
/// configuration, `EXEMPLAR_PRECOMPUTE_<KEY>` and the command line's
/// flags, all by these names (docs/study.example.toml); the rest of
/// [`PrecomputeSettings`] is the model's. Part of the cache key.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrecomputeTuning {
    /// At most this many interacting hypotheses per environment solved
    /// individually (chosen by farthest-point sampling in exponent space):
    /// the main accuracy/speed trade-off.
    pub refine: usize,
    /// iLQR iterations of each refinement solve (warm-started).
    pub refine_iterations: usize,
    /// The refinement of an environment stops early once this many
    /// consecutive solves have each raised their hypothesis's reward by
    /// less than `refine_min_gain` (relative, in [0, 1)) over its best
    /// candidate: the library already serves that environment's hypotheses.
    pub refine_patience: usize,
    pub refine_min_gain: f64,
    /// Rounds of midpoint blends between the candidates of neighbouring
    /// hypotheses (see [`specific_candidates`]); 0 = none.
    pub blend_rounds: usize,
    /// iLQR iterations per ε of the exact polish of an interacting
    /// environment's candidates (see [`specific_candidates`]); 0 = none.
    pub exact_polish_iterations: usize,
    /// At most this many candidates polished per interacting environment.
    pub exact_polish_candidates: usize,
}

impl Default for PrecomputeTuning {
    fn default() -> Self {
        PrecomputeTuning {
            refine: 128,
            refine_iterations: 20,
            refine_patience: 16,
            refine_min_gain: 3e-3,
            blend_rounds: 2,
            exact_polish_iterations: 10,
            exact_polish_candidates: 16,
        }
    }
}

/// Settings of the precompute. Every field is part of the cache key.
#[derive(Debug, Clone, Serialize)]
pub struct PrecomputeSettings {
    /// Exponent half-width of Θ (3 → 2,401 hypotheses).
    pub theta_half_width: i32,
    /// Environment ids to compute; None = all 21,216.
    pub environments: Option<Vec<EnvId>>,
    pub max_iterations: usize,
    /// Design hypotheses (exponent offsets from θ*) to which every local
    /// optimum found under θ* is continued.
    pub design: Vec<[i32; 4]>,
    /// Exponents of the coarse sub-grid of goal-only optima added to every
    /// interacting environment's library.
    pub coarse_exponents: Vec<i32>,
    /// What a user may change, flattened into the key by its own names.
    #[serde(flatten)]
    pub tuning: PrecomputeTuning,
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
            tuning: PrecomputeTuning::default(),
        }
    }
}

/// Where a candidate comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // most candidates are specific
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
    pub env_ids: Vec<EnvId>,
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
    /// Candidates of the main run discarded for features outside the
    /// normalisation's ranges (see [`Refinement::within_ranges`]).
    #[serde(default)]
    pub discarded_outside_ranges: usize,
    pub normalization_rounds: usize,
    pub seconds_goal_only: f64,
    pub seconds_specific: f64,
    pub seconds_selection: f64,
}

/// An environment's position in a domain's arrays (`env_ids`,
/// `libraries`): what [`Domain::index_of`] finds for an [`EnvId`], and
/// what a distance table built from the domain numbers it by. Not an id:
/// a reduced grid numbers its environments 0, 1, … whatever their ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EnvIndex(pub usize);

impl EnvIndex {
    /// These positions as indices (tests, tools).
    pub fn all(positions: &[usize]) -> Vec<EnvIndex> {
        positions.iter().copied().map(EnvIndex).collect()
    }
}

/// A resolved optimum: everything about ξ_E^θ.
#[derive(Debug, Clone)]
pub struct Optimum {
    pub controls: Controls,
    pub raw: Features,
    pub strategy: Strategy,
}

impl Domain {
    /// The index of environment `env_id` in this domain's arrays, if the
    /// domain's grid has it.
    pub fn index_of(&self, env_id: EnvId) -> Option<EnvIndex> {
        if self.env_ids.len() == N_ENVIRONMENTS {
            return Some(EnvIndex(env_id.0)).filter(|i| i.0 < N_ENVIRONMENTS);
        }
        self.env_ids.binary_search(&env_id).ok().map(EnvIndex)
    }

    pub fn reward(&self, goal: Goal, theta: &Features, raw: &Features) -> f64 {
        self.normalization.reward(goal, theta, raw)
    }

    /// The optimal trajectory of hypothesis `h` in the environment at index `i`.
    pub fn optimum(&self, at: EnvIndex, h: HypIndex) -> Optimum {
        let (i, h) = (at.0, h.0);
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

/// Index in Θ of the hypothesis with these exponents, if Θ has it.
fn exponent_index(hyps: &Hypotheses, e: [i32; 4]) -> Option<usize> {
    let n = hyps.exponents.len();
    let pos = |x: i32| hyps.exponents.iter().position(|&v| v == x);
    let mut idx = 0;
    for v in e {
        idx = idx * n + pos(v)?;
    }
    Some(idx)
}

/// Runs the whole precompute.
pub fn precompute(settings: &PrecomputeSettings) -> Domain {
    precompute_observed(settings, &super::progress::LogLines::default())
}

/// [`precompute`], reporting each stage's progress to `progress`.
pub fn precompute_observed(settings: &PrecomputeSettings, progress: &dyn Progress) -> Domain {
    let mut run = Precompute::new(settings, progress);
    run.goal_only_fixed_point();
    let specific = run.find_specific_candidates();
    let libraries = run.select_every_optimum(&specific);
    run.into_domain(libraries)
}

/// Each interacting environment's specific candidates with the solves they
/// took, by its index in the precompute's environments; physically
/// identical environments (twins) share the first one's.
struct SpecificByMotion {
    /// The index of the first environment of each motion (the one searched).
    first_of_motion: HashMap<PhysicalKey, usize>,
    found: HashMap<usize, (Vec<SpecificCandidate>, usize)>,
}

impl SpecificByMotion {
    /// The candidates of `env` (its twin's) and their solves; none for an
    /// environment that does not interact.
    fn of(&self, env: &Environment) -> (&[SpecificCandidate], u32) {
        let key = env.physical_key();
        let spec = self
            .first_of_motion
            .get(&key)
            .and_then(|j| self.found.get(j));
        (
            spec.map(|(c, _)| c.as_slice()).unwrap_or(&[]),
            spec.map(|(_, s)| *s as u32).unwrap_or(0),
        )
    }
}

/// One run of the precompute: its inputs, the goal-only library and the
/// normalisation as the stages of the module doc leave them, and the
/// statistics. [`precompute_observed`] calls one method per stage, in order.
struct Precompute<'a> {
    settings: &'a PrecomputeSettings,
    progress: &'a dyn Progress,
    hyps: Hypotheses,
    solver: SolverSettings,
    /// The environments' ids (sorted, distinct) and the environments.
    env_ids: Vec<EnvId>,
    envs: Vec<Environment>,
    norm: Normalization,
    /// Indexed by goal.
    goal_only: Vec<GoalOnlyLibrary>,
    stats: PrecomputeStats,
}

impl<'a> Precompute<'a> {
    /// Θ, the solver's settings and the environments of `settings`; no
    /// goal-only library yet, and the seed rollouts' normalisation.
    fn new(settings: &'a PrecomputeSettings, progress: &'a dyn Progress) -> Self {
        let hyps = Hypotheses::grid(settings.theta_half_width);
        let solver = SolverSettings {
            max_iterations: settings.max_iterations,
            ..SolverSettings::default()
        };
        let env_ids: Vec<EnvId> = match &settings.environments {
            Some(ids) => {
                let mut ids = ids.clone();
                ids.sort_unstable();
                ids.dedup();
                ids
            }
            None => (0..N_ENVIRONMENTS).map(EnvId).collect(),
        };
        let envs: Vec<Environment> = env_ids
            .iter()
            .map(|&id| Environment::from_id(id).expect("valid id"))
            .collect();
        let stats = PrecomputeStats {
            environments: envs.len(),
            hypotheses: hyps.len(),
            ..Default::default()
        };
        Precompute {
            settings,
            progress,
            hyps,
            solver,
            env_ids,
            envs,
            norm: seed_normalization(),
            goal_only: Vec::new(),
            stats,
        }
    }

    /// Step 1: the goal-only library under a normalisation that is its own
    /// fixed point.
    fn goal_only_fixed_point(&mut self) {
        let t0 = Instant::now();
        for goal in Goal::ALL {
            let (lib, n) = goal_only_library(goal, &self.hyps, &self.norm, None, &self.solver);
            self.stats.goal_only_solves += n;
            self.goal_only.push(lib);
        }
        self.refit(&[]);
        self.stats.seconds_goal_only = t0.elapsed().as_secs_f64();
    }

    /// The normalisation over the goal-only library and `extra`, with the
    /// goal-only library re-solved under it until it is a fixed point (at
    /// most 6 rounds).
    fn refit(&mut self, extra: &[(Goal, Features)]) {
        for _ in 0..6 {
            let items = self
                .goal_only
                .iter()
                .zip(Goal::ALL)
                .flat_map(|(l, g)| l.own.iter().map(move |f| (g, f)))
                .chain(extra.iter().map(|(g, f)| (*g, f)));
            let next = Normalization::from_features(items);
            let change = max_relative_change(&self.norm, &next);
            tracing::debug!("normalisation round: max relative change {change:.3e}");
            self.norm = next;
            self.stats.normalization_rounds += 1;
            if change < 1e-6 {
                break;
            }
            for (g, goal) in Goal::ALL.iter().enumerate() {
                let (lib, n) = goal_only_library(
                    *goal,
                    &self.hyps,
                    &self.norm,
                    Some(&self.goal_only[g]),
                    &self.solver,
                );
                self.stats.goal_only_solves += n;
                self.goal_only[g] = lib;
            }
        }
    }

    /// The rollouts of the goal-only library as it is now, per goal.
    fn trajectories(&self) -> Vec<GoalOnlyTrajectories> {
        self.goal_only
            .iter()
            .map(GoalOnlyTrajectories::of)
            .collect()
    }

    /// Step 2: specific candidates where some goal-only optimum interacts:
    /// a pilot, the normalisation refitted to it, then the main run.
    fn find_specific_candidates(&mut self) -> SpecificByMotion {
        let t1 = Instant::now();
        let trajectories = self.trajectories();
        let (first_of_motion, todo) = self.interacting_motions(&trajectories);
        let design = design_indices(&self.hyps, self.settings);
        // A pilot on every 8th environment first: its candidates and the
        // goal-only library set the normalisation's ranges, which are final: the
        // main run discards any candidate outside them and the pilot's
        // candidates join their environments' libraries, so the main run
        // optimizes under exactly the final normalisation.
        let pilot: Vec<usize> = todo.iter().copied().step_by(8).collect();
        // The pilot skips the refinement: the extremes that set the
        // normalisation come from the strategy seeds and the axis hypotheses.
        let pilot_out = self.run_specific(
            &pilot,
            &design,
            &trajectories,
            Refinement::none(),
            "pilot candidates",
        );
        self.stats.pilot_solves = pilot_out.iter().map(|(_, p)| p.solves).sum();
        let pilot_extra: Vec<(Goal, Features)> = pilot_out
            .iter()
            .flat_map(|(i, p)| p.candidates.iter().map(|c| (self.envs[*i].goal, c.raw)))
            .collect();
        self.refit(&pilot_extra);
        drop(pilot_extra);
        let trajectories = self.trajectories();
        let computed = self.run_specific(
            &todo,
            &design,
            &trajectories,
            Refinement::of(self.settings),
            "specific candidates",
        );
        let found = self.gather_specific(computed, pilot_out);
        self.stats.seconds_specific = t1.elapsed().as_secs_f64();
        SpecificByMotion {
            first_of_motion,
            found,
        }
    }

    /// The interacting environments to search, by index, one per motion
    /// (physically identical environments, twins, share their candidates),
    /// with the index of each motion's first environment.
    fn interacting_motions(
        &mut self,
        trajectories: &[GoalOnlyTrajectories],
    ) -> (HashMap<PhysicalKey, usize>, Vec<usize>) {
        let interacting: Vec<bool> = self
            .envs
            .par_iter()
            .map(|e| trajectories[e.goal.index()].any_interacts(&e.other_track()))
            .collect();
        self.stats.interacting_environments = interacting.iter().filter(|&&b| b).count();
        let mut first_of_motion: HashMap<PhysicalKey, usize> = HashMap::new();
        let mut todo = Vec::new();
        for (i, e) in self.envs.iter().enumerate() {
            if interacting[i] {
                let key = e.physical_key();
                if let std::collections::hash_map::Entry::Vacant(v) = first_of_motion.entry(key) {
                    v.insert(i);
                    todo.push(i);
                }
            }
        }
        (first_of_motion, todo)
    }

    /// Each environment's candidates, by its index in `envs`, under the
    /// current normalisation and goal-only library.
    fn run_specific(
        &self,
        ids: &[usize],
        design: &[usize],
        trajectories: &[GoalOnlyTrajectories],
        refine: Refinement,
        what: &'static str,
    ) -> Vec<(usize, SpecificCandidates)> {
        let ctx = SpecificContext {
            hyps: &self.hyps,
            norm: &self.norm,
            design,
            refine,
            solver: &self.solver,
        };
        let (envs, goal_only, progress) = (&self.envs, &self.goal_only, self.progress);
        progress.begin(what, ids.len());
        // One environment per job: a search takes about 30 ms, and rayon
        // otherwise runs the last few dozen of a thread's share as one
        // job that cannot be stolen, while the other core waits (about
        // 1.5 s at the main run's end).
        let out: Vec<(usize, SpecificCandidates)> = ids
            .par_iter()
            .with_max_len(1)
            .map(|&i| {
                let g = envs[i].goal.index();
                let view = GoalOnlyView {
                    library: &goal_only[g],
                    trajectories: &trajectories[g],
                };
                let found = specific_candidates(&envs[i], view, &ctx);
                progress.advance();
                (i, found)
            })
            .collect();
        progress.end();
        out
    }

    /// The main run's candidates by environment, counted into the
    /// statistics, with the pilot's added to their environments'.
    fn gather_specific(
        &mut self,
        computed: Vec<(usize, SpecificCandidates)>,
        pilot_out: Vec<(usize, SpecificCandidates)>,
    ) -> HashMap<usize, (Vec<SpecificCandidate>, usize)> {
        let mut specific: HashMap<usize, (Vec<SpecificCandidate>, usize)> = HashMap::new();
        for (i, found) in computed {
            self.stats.specific_solves += found.solves;
            self.stats.discarded_infeasible += found.discarded;
            self.stats.discarded_outside_ranges += found.outside_ranges;
            specific.insert(i, (found.candidates, found.solves));
        }
        // The pilot's candidates stay in their environments' libraries: they
        // set (with the goal-only library) the normalisation's ranges, which
        // every later candidate keeps to, so the final normalisation over every
        // candidate is the one the main run optimized under.
        for (i, p) in pilot_out {
            specific
                .get_mut(&i)
                .expect("a pilot environment is computed")
                .0
                .extend(p.candidates);
        }
        specific
    }

    /// Step 3: the final normalisation over every candidate (the pilot's
    /// ranges, so nothing moves and the goal-only library is not re-solved),
    /// then every environment's optimum of every θ.
    fn select_every_optimum(&mut self, specific: &SpecificByMotion) -> Vec<EnvLibrary> {
        let t2 = Instant::now();
        let envs_ref = &self.envs;
        let extra: Vec<(Goal, Features)> = specific
            .found
            .iter()
            .flat_map(|(&i, (c, _))| c.iter().map(move |c| (envs_ref[i].goal, c.raw)))
            .collect();
        self.stats.specific_candidates = specific.found.values().map(|(c, _)| c.len()).sum();
        let t_refit = Instant::now();
        self.refit(&extra);
        self.stats.seconds_goal_only += t_refit.elapsed().as_secs_f64();
        let trajectories = self.trajectories();
        let coarse = coarse_indices(&self.hyps, self.settings);
        let selection = Selection {
            hyps: &self.hyps,
            norm: &self.norm,
            coarse: &coarse,
        };
        let goal_only = &self.goal_only;
        let libraries: Vec<EnvLibrary> = self
            .envs
            .par_iter()
            .map(|env| {
                let (candidates, solves) = specific.of(env);
                let g = env.goal.index();
                let view = GoalOnlyView {
                    library: &goal_only[g],
                    trajectories: &trajectories[g],
                };
                select_optima(env, view, candidates, solves, &selection)
            })
            .collect();
        self.stats.seconds_selection = t2.elapsed().as_secs_f64();
        libraries
    }

    /// The finished domain: the final normalisation and goal-only library,
    /// with every environment's `libraries`.
    fn into_domain(self, libraries: Vec<EnvLibrary>) -> Domain {
        let goal_only: [GoalOnlyLibrary; 2] = self.goal_only.try_into().expect("two goals");
        Domain {
            hypotheses: self.hyps,
            normalization: self.norm,
            goal_only,
            env_ids: self.env_ids,
            libraries,
            stats: self.stats,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::progress::Progress;
    use std::sync::Mutex;

    /// Counts what it is told, to check the precompute's progress calls.
    #[derive(Default)]
    pub struct Counting(pub Mutex<Vec<(&'static str, usize, usize)>>);

    impl Progress for Counting {
        fn begin(&self, stage: &'static str, total: usize) {
            self.0.lock().unwrap().push((stage, total, 0));
        }
        fn advance(&self) {
            self.0.lock().unwrap().last_mut().expect("begun").2 += 1;
        }
        fn end(&self) {}
    }

    #[test]
    fn every_stage_of_a_small_precompute_is_reported_to_its_end() {
        use crate::driving::env::N_ENVIRONMENTS;
        let settings = PrecomputeSettings {
            theta_half_width: 1,
            environments: Some(EnvId::every(N_ENVIRONMENTS / 12 + 1)),
            ..Default::default()
        };
        let seen = Counting::default();
        let _ = precompute_observed(&settings, &seen);
        let stages = seen.0.into_inner().unwrap();
        assert!(!stages.is_empty(), "no stage was reported");
        for (stage, total, done) in stages {
            assert_eq!(done, total, "{stage}: {done} of {total}");
        }
    }
}
