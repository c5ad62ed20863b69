//! The precompute over the whole grid (all 21,216 environments × 2,401
//! hypotheses, about a minute on 2 cores): θ*'s optimum stays on the road
//! everywhere, avoids the other car wherever some trajectory does, every
//! strategy occurs, and the optimality gap on a small sample is small.

use std::collections::BTreeSet;

use exemplar::driving::gap::check_gap;
use exemplar::driving::library::{PrecomputeSettings, precompute, validate_theta_star};
use exemplar::driving::strategy::Strategy;

#[test]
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
        .map(|i| domain.optimum(i, star).strategy)
        .collect();
    for s in Strategy::ALL {
        assert!(seen.contains(&s), "no environment where θ* takes {s:?}");
    }

    // A small sample of the optimality gap against the 32-start reference.
    let gap = check_gap(&domain, 40, 7, false);
    assert!(gap.median <= 1e-3, "median gap {}", gap.median);
    assert!(
        gap.goal_only_max <= 1e-2,
        "goal-only gap {}",
        gap.goal_only_max
    );
}
