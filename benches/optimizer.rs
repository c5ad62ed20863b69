//! Benchmarks of the driving domain: one optimizer solve, and the
//! precompute's inner loop (everything done for one interacting
//! environment: its specific candidates and the optimum of all 2,401
//! hypotheses).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use exemplar::driving::env::{Environment, Goal, Lane};
use exemplar::driving::library::{
    self, GoalOnlyTrajectories, GoalOnlyView, PrecomputeSettings, Refinement, Selection,
    SpecificContext, design_indices, specific_candidates,
};
use exemplar::driving::objective::Problem;
use exemplar::driving::optimize::{self, Lateral, SolverSettings};
use exemplar::driving::params::TURN_SMOOTHING;

fn braking_env() -> Environment {
    Environment::all()
        .find(|e| {
            e.goal == Goal::Forward
                && e.gap == 100.0
                && e.lane == Lane::Center
                && e.initial_speed == 20.0
                && e.accel_time == 0.0
        })
        .expect("in the grid")
}

fn benches(c: &mut Criterion) {
    let env = braking_env();
    // The normalisation and goal-only library of a one-environment precompute.
    let settings = PrecomputeSettings {
        environments: Some(vec![env.id]),
        ..PrecomputeSettings::default()
    };
    let domain = library::precompute(&settings);
    let hyps = &domain.hypotheses;
    let norm = &domain.normalization;
    let track = env.other_track();
    let problem = Problem {
        goal: env.goal,
        weights: norm.raw_weights(env.goal, hyps.theta_star()),
        other: Some(&track),
        keep_lane: false,
        turn_smoothing: TURN_SMOOTHING,
    };
    let solver = SolverSettings::default();
    let start = optimize::seed(Lateral::Keep, 0.0, 0);
    c.bench_function("solve_theta_star_braking_from_keep_lane", |b| {
        b.iter(|| optimize::solve(black_box(&problem), black_box(&start), &solver))
    });

    // One rollout with its cost: the line search's unit of work.
    let lane_change = optimize::seed(Lateral::Right, -6.0, 2);
    c.bench_function("rollout_and_cost", |b| {
        b.iter(|| black_box(&problem).cost(black_box(&lane_change)))
    });

    let goal_only = &domain.goal_only[env.goal.index()];
    let trajectories = GoalOnlyTrajectories::of(goal_only);
    let design = design_indices(hyps, &settings);
    let view = GoalOnlyView {
        library: goal_only,
        trajectories: &trajectories,
    };
    let ctx = SpecificContext {
        hyps,
        norm,
        design: &design,
        refine: Refinement::of(&settings),
        solver: &solver,
    };
    let selection = Selection {
        hyps,
        norm,
        coarse: &[],
    };
    let mut group = c.benchmark_group("precompute_inner_loop");
    group.sample_size(10);
    group.bench_function("one_interacting_environment", |b| {
        b.iter(|| {
            let found = specific_candidates(&env, view, &ctx);
            library::select_optima(
                &env,
                view,
                &found.candidates,
                found.solves as u32,
                &selection,
            )
        })
    });
    group.finish();
}

criterion_group!(driving, benches);
criterion_main!(driving);
