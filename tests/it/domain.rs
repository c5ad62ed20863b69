//! The precompute over the whole grid (all 21,216 environments × 2,401
//! hypotheses, about a minute on 2 cores): θ*'s optimum stays on the road
//! everywhere, avoids the other car wherever some trajectory does, every
//! strategy occurs, θ*'s merges finish, and the optimality gap on a small
//! sample is small.

use std::collections::BTreeSet;

use exemplar::driving::env::{Environment, Goal};
use exemplar::driving::features::Normalization;
use exemplar::driving::gap::{Pairs, check_gap};
use exemplar::driving::hypotheses::HypIndex;
use exemplar::driving::library::{
    EnvIndex, PrecomputeSettings, merge_completion, precompute, validate_theta_star,
};
use exemplar::driving::strategy::{EnvClass, Strategy};

#[test]
#[ignore = "slow: the whole grid's precompute, about a minute on 2 cores"]
fn theta_star_on_the_whole_grid_stays_on_the_road_avoids_the_other_car_and_takes_every_strategy() {
    let domain = precompute(&PrecomputeSettings::default());
    assert_eq!(domain.env_ids.len(), 21_216);
    let v = validate_theta_star(&domain);
    assert!(
        v.off_road.is_empty(),
        "θ* leaves the road in {:?}",
        v.off_road
    );
    assert!(
        v.avoidable_collisions.is_empty(),
        "θ* hits the other car although a trajectory avoids it in {:?}",
        v.avoidable_collisions
    );
    let star = domain.hypotheses.star;
    let seen: BTreeSet<Strategy> = (0..domain.env_ids.len())
        .map(|i| domain.optimum(EnvIndex(i), HypIndex(star)).strategy)
        .collect();
    for s in Strategy::ALL {
        assert!(seen.contains(&s), "no environment where θ* takes {s:?}");
    }

    // θ*'s optimum finishes its merge (ends in the right lane) in at least
    // 95 % of the merging environments, and every one that does not is
    // labelled as the abandoned merge it is.
    let m = merge_completion(&domain);
    assert!(m.merging_environments > 100, "{m:?}");
    let share = m.finished as f64 / m.merging_environments as f64;
    assert!(
        share >= 0.95,
        "θ* finishes {} of {} merges ({:.1} %); unfinished: {:?} {:?}",
        m.finished,
        m.merging_environments,
        100.0 * share,
        m.unfinished_but_feasible,
        m.unfinished_infeasible
    );
    let abandoned = (0..domain.env_ids.len())
        .filter(|&i| domain.libraries[i].class == EnvClass::Merging)
        .filter(|&i| {
            domain.optimum(EnvIndex(i), HypIndex(star)).strategy == Strategy::MergeAbandoned
        })
        .count();
    assert_eq!(abandoned, m.merging_environments - m.finished);

    // The normalisation is the min–max over the goal-only library and every
    // candidate of every environment, and no candidate lies outside it: the
    // ranges the main run optimized under are the final ones.
    let mut items: Vec<(Goal, [f64; 5])> = Vec::new();
    for goal in Goal::ALL {
        items.extend(
            domain.goal_only[goal.index()]
                .own
                .iter()
                .map(|f| (goal, *f)),
        );
    }
    for (i, lib) in domain.libraries.iter().enumerate() {
        let goal = Environment::from_id(domain.env_ids[i]).expect("valid").goal;
        for c in &lib.candidates {
            assert!(
                domain.normalization.contains(goal, &c.raw),
                "environment {}: a candidate's features {:?} outside the ranges",
                domain.env_ids[i],
                c.raw
            );
            items.push((goal, c.raw));
        }
    }
    assert_eq!(
        Normalization::from_features(items.iter().map(|(g, f)| (*g, f))),
        domain.normalization
    );

    // The study's plan on the whole grid: every scene framed with both cars
    // in view at every step (docs/server.md, "Scenes").
    let plan = exemplar::teaching::plan(&domain, &exemplar::teaching::TeachingConfig::default())
        .expect("the default plan");
    let (checked, zoomed) =
        crate::scenes::assert_every_scene_keeps_both_cars_in_view(domain.clone(), &plan);
    eprintln!("the default plan's scenes: {checked} framed, {zoomed} zoomed out");

    // A small sample of the optimality gap against the 32-start reference.
    let gap = check_gap(&domain, 40, 7, Pairs::Any);
    assert!(gap.median <= 1e-3, "median gap {}", gap.median);
    assert!(
        gap.goal_only_max <= 1e-2,
        "goal-only gap {}",
        gap.goal_only_max
    );
}
