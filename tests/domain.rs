//! The precompute on a reduced grid (every 13th environment, all 2,401
//! hypotheses): θ*'s optimum stays on the road everywhere, avoids the other
//! car wherever some candidate does, and every strategy occurs.

use std::collections::BTreeSet;

use exemplar::driving::dynamics::rollout;
use exemplar::driving::env::{Environment, N_ENVIRONMENTS};
use exemplar::driving::features::constraint_violation;
use exemplar::driving::library::{PrecomputeSettings, precompute};
use exemplar::driving::params::FEASIBILITY_TOLERANCE;
use exemplar::driving::strategy::{Strategy, collides};

#[test]
fn theta_star_stays_on_the_road_and_avoids_the_other_car_on_a_reduced_grid() {
    let settings = PrecomputeSettings {
        environments: Some((0..N_ENVIRONMENTS).step_by(13).collect()),
        ..PrecomputeSettings::default()
    };
    let domain = precompute(&settings);
    let star = domain.hypotheses.star;
    let mut seen = BTreeSet::new();
    let mut avoidable_collisions = Vec::new();
    for (i, &id) in domain.env_ids.iter().enumerate() {
        let env = Environment::from_id(id).unwrap();
        let track = env.other_track();
        let o = domain.optimum(i, star);
        let states = rollout(&o.controls);
        assert!(
            constraint_violation(&states) <= FEASIBILITY_TOLERANCE,
            "environment {id}: θ*'s trajectory leaves the road or breaks a bound"
        );
        seen.insert(o.strategy);
        if collides(&states, &track) {
            let lib = &domain.libraries[i];
            let avoidable = lib
                .candidates
                .iter()
                .any(|c| !collides(&rollout(&domain.candidate_controls(env.goal, c)), &track));
            if avoidable {
                avoidable_collisions.push(id);
            }
        }
    }
    assert!(
        avoidable_collisions.is_empty(),
        "θ* collides although a candidate avoids the other car in environments {avoidable_collisions:?}"
    );
    for s in Strategy::ALL {
        assert!(seen.contains(&s), "no environment where θ* takes {s:?}");
    }
}
