//! Environment classes and trajectory strategies (paper Fig. 1), with the
//! rules of docs/model.md:
//!
//! * An environment *interacts* when the goal-only optimum of θ* (the
//!   trajectory the car would drive if the other car were absent) enters the
//!   other car's distance field (the tapered Gaussian is nonzero at some
//!   step). A non-interacting environment is of class *other*.
//! * Interacting with the merge goal: *merging*. With the forward goal: the
//!   other car is ahead at the first step of interaction: *braking*; behind:
//!   *tailgating*.
//! * Strategies: merging — *abandoned* if the car's body centre does not
//!   end in the right lane (more than [`MERGE_FINISH_TOLERANCE`] from its
//!   centre line), else *ahead* if it ends ahead of the other car's body
//!   centre, else *behind*; braking — *pass* if the car ever leaves
//!   the centre lane (|x| ≥ w/2), else *follow*; tailgating — *yield* if it
//!   ever leaves the centre lane, else *speed up*; other — the goal.

use serde::{Deserialize, Serialize};

use super::dynamics::States;
use super::env::{Goal, OtherTrack};
use super::features::{self, Centres, body_centre, gaussian};
use super::params::{LANE_WIDTH, STEPS};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum EnvClass {
    Merging,
    Braking,
    Tailgating,
    Other,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    MergeAhead,
    MergeBehind,
    BrakeFollow,
    BrakePass,
    TailgateSpeedUp,
    TailgateYield,
    OtherMerge,
    OtherForward,
    /// A merge that does not end in the right lane: not one of the paper's
    /// eight strategies, but what such a trajectory is. It is kept apart so
    /// that it is never shown or scored as a merge ahead or behind.
    MergeAbandoned,
}

/// A merge is finished when the body centre ends within this distance of
/// the right lane's centre line (|x_c − w| ≤ 2; the lane is 12 wide).
pub const MERGE_FINISH_TOLERANCE: f64 = 2.0;

/// Whether a trajectory's final body centre is in the right lane.
pub fn merge_finished(centres: &Centres) -> bool {
    (centres[STEPS].0 - LANE_WIDTH).abs() <= MERGE_FINISH_TOLERANCE
}

impl EnvClass {
    pub const ALL: [EnvClass; 4] = [
        EnvClass::Merging,
        EnvClass::Braking,
        EnvClass::Tailgating,
        EnvClass::Other,
    ];
    pub fn strategies(self) -> [Strategy; 2] {
        match self {
            EnvClass::Merging => [Strategy::MergeAhead, Strategy::MergeBehind],
            EnvClass::Braking => [Strategy::BrakeFollow, Strategy::BrakePass],
            EnvClass::Tailgating => [Strategy::TailgateSpeedUp, Strategy::TailgateYield],
            EnvClass::Other => [Strategy::OtherMerge, Strategy::OtherForward],
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            EnvClass::Merging => "merging",
            EnvClass::Braking => "braking",
            EnvClass::Tailgating => "tailgating",
            EnvClass::Other => "other",
        }
    }
}

impl Strategy {
    /// The paper's eight strategies (Fig. 1, Fig. 2), two per class.
    /// (The first eight of [`Strategy::LABELS`].)
    pub const ALL: [Strategy; 8] = {
        let mut all = [Strategy::MergeAhead; 8];
        let mut i = 0;
        while i < all.len() {
            all[i] = Strategy::LABELS[i];
            i += 1;
        }
        all
    };
    /// Every label a trajectory can get: the eight strategies, then the
    /// abandoned merge. `index()` is the position here.
    pub const LABELS: [Strategy; 9] = [
        Strategy::MergeAhead,
        Strategy::MergeBehind,
        Strategy::BrakeFollow,
        Strategy::BrakePass,
        Strategy::TailgateSpeedUp,
        Strategy::TailgateYield,
        Strategy::OtherMerge,
        Strategy::OtherForward,
        Strategy::MergeAbandoned,
    ];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn from_index(i: usize) -> Option<Strategy> {
        Strategy::LABELS.get(i).copied()
    }
    pub fn class(self) -> EnvClass {
        match self {
            Strategy::MergeAbandoned => EnvClass::Merging,
            s => EnvClass::ALL[s.index() / 2],
        }
    }
    /// One of the paper's eight (not the abandoned merge).
    pub fn is_paper_strategy(self) -> bool {
        self != Strategy::MergeAbandoned
    }
    pub fn name(self) -> &'static str {
        match self {
            Strategy::MergeAhead => "merge_ahead",
            Strategy::MergeBehind => "merge_behind",
            Strategy::BrakeFollow => "brake_follow",
            Strategy::BrakePass => "brake_pass",
            Strategy::TailgateSpeedUp => "tailgate_speed_up",
            Strategy::TailgateYield => "tailgate_yield",
            Strategy::OtherMerge => "other_merge",
            Strategy::OtherForward => "other_forward",
            Strategy::MergeAbandoned => "merge_abandoned",
        }
    }
}

/// The first step at which the trajectory enters the other car's distance
/// field, if any.
pub fn first_interaction(states: &States, other: &OtherTrack) -> Option<usize> {
    first_interaction_of(&features::body_centres(states), other)
}

/// [`first_interaction`] from the trajectory's body centres.
pub fn first_interaction_of(centres: &Centres, other: &OtherTrack) -> Option<usize> {
    (1..=STEPS).find(|&t| {
        let (cx, cy) = centres[t];
        gaussian(cx - other.x[t], cy - other.y[t]) > 0.0
    })
}

/// The class of an environment, from the goal-only trajectory of θ*.
pub fn classify_environment(goal: Goal, goal_only: &States, other: &OtherTrack) -> EnvClass {
    match first_interaction(goal_only, other) {
        None => EnvClass::Other,
        Some(t) => match goal {
            Goal::MergeRight => EnvClass::Merging,
            Goal::Forward => {
                let (_, cy) = body_centre(&goal_only[t]);
                if other.y[t] > cy {
                    EnvClass::Braking
                } else {
                    EnvClass::Tailgating
                }
            }
        },
    }
}

/// h(ξ): the strategy of a trajectory in an environment of the given class.
pub fn strategy_of(class: EnvClass, goal: Goal, states: &States, other: &OtherTrack) -> Strategy {
    strategy_of_centres(class, goal, &features::body_centres(states), other)
}

/// [`strategy_of`] from the trajectory's body centres.
pub fn strategy_of_centres(
    class: EnvClass,
    goal: Goal,
    centres: &Centres,
    other: &OtherTrack,
) -> Strategy {
    let left_lane = || centres.iter().any(|c| c.0.abs() >= LANE_WIDTH / 2.0);
    match class {
        EnvClass::Merging => {
            let (_, cy) = centres[STEPS];
            if !merge_finished(centres) {
                Strategy::MergeAbandoned
            } else if cy > other.y[STEPS] {
                Strategy::MergeAhead
            } else {
                Strategy::MergeBehind
            }
        }
        EnvClass::Braking => {
            if left_lane() {
                Strategy::BrakePass
            } else {
                Strategy::BrakeFollow
            }
        }
        EnvClass::Tailgating => {
            if left_lane() {
                Strategy::TailgateYield
            } else {
                Strategy::TailgateSpeedUp
            }
        }
        EnvClass::Other => match goal {
            Goal::MergeRight => Strategy::OtherMerge,
            Goal::Forward => Strategy::OtherForward,
        },
    }
}

/// Whether the two cars' footprints (rectangles CAR_LENGTH × CAR_WIDTH
/// around the body centres; ours turned by its heading, the other's along
/// +y) overlap at some step or half-step.
pub fn collides(states: &States, other: &OtherTrack) -> bool {
    collides_with_centres(states, &features::body_centres(states), other)
}

/// [`collides`] for a trajectory whose body centres are known.
pub fn collides_with_centres(states: &States, centres: &Centres, other: &OtherTrack) -> bool {
    use super::params::{CAR_LENGTH, CAR_WIDTH};
    let overlap = |cx: f64, cy: f64, h: f64, ox: f64, oy: f64| {
        // Separating-axis test of two rectangles.
        let (s, c) = h.sin_cos();
        let axes = [(c, s), (-s, c), (1.0, 0.0), (0.0, 1.0)];
        let ours = [(c, s, CAR_LENGTH / 2.0), (-s, c, CAR_WIDTH / 2.0)];
        let theirs = [(0.0, 1.0, CAR_LENGTH / 2.0), (1.0, 0.0, CAR_WIDTH / 2.0)];
        let (dx, dy) = (ox - cx, oy - cy);
        axes.iter().all(|&(ax, ay)| {
            let r = |v: &[(f64, f64, f64); 2]| -> f64 {
                v.iter()
                    .map(|&(ux, uy, half)| half * (ux * ax + uy * ay).abs())
                    .sum()
            };
            (dx * ax + dy * ay).abs() < r(&ours) + r(&theirs)
        })
    };
    // Two 14 × 6 rectangles overlap only if their centres are closer than
    // the sum of their half-diagonals; the half-step between two steps is
    // within half a step's relative motion (≤ 10: speeds are ≤ 100) of them.
    // (Squared distances: the test is a margin of 10 beyond where an
    // overlap is possible, so rounding at its edge decides nothing.)
    let reach = (CAR_LENGTH * CAR_LENGTH + CAR_WIDTH * CAR_WIDTH).sqrt();
    let far_enough = (reach + 10.0) * (reach + 10.0);
    let far = |cx: f64, cy: f64, ox: f64, oy: f64| {
        (cx - ox) * (cx - ox) + (cy - oy) * (cy - oy) > far_enough
    };
    (1..=STEPS).any(|t| {
        let (cx, cy) = centres[t];
        let (px, py) = centres[t - 1];
        if far(cx, cy, other.x[t], other.y[t]) && far(px, py, other.x[t - 1], other.y[t - 1]) {
            return false;
        }
        let h = states[t][super::dynamics::H];
        let hp = states[t - 1][super::dynamics::H];
        overlap(cx, cy, h, other.x[t], other.y[t])
            || overlap(
                0.5 * (cx + px),
                0.5 * (cy + py),
                0.5 * (h + hp),
                0.5 * (other.x[t] + other.x[t - 1]),
                0.5 * (other.y[t] + other.y[t - 1]),
            )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::dynamics::{Controls, rollout};
    use crate::driving::env::{Environment, Lane};
    use crate::driving::optimize::{Lateral, seed};

    fn env(goal: Goal, gap: f64, lane: Lane, speed: f64) -> Environment {
        Environment::all()
            .find(|e| {
                e.goal == goal
                    && e.gap == gap
                    && e.lane == lane
                    && e.initial_speed == speed
                    && e.accel_time == 0.0
            })
            .expect("in the grid")
    }

    fn straight() -> States {
        rollout(&seed(Lateral::Keep, 0.0, 0))
    }

    #[test]
    fn slow_car_ahead_in_our_lane_is_braking_with_follow_and_pass() {
        let e = env(Goal::Forward, 100.0, Lane::Center, 20.0);
        let track = e.other_track();
        let class = classify_environment(e.goal, &straight(), &track);
        assert_eq!(class, EnvClass::Braking);
        let follow = rollout(&seed(Lateral::Keep, -15.0, 0));
        assert_eq!(
            strategy_of(class, e.goal, &follow, &track),
            Strategy::BrakeFollow
        );
        let pass = rollout(&seed(Lateral::Left, 0.0, 0));
        assert_eq!(
            strategy_of(class, e.goal, &pass, &track),
            Strategy::BrakePass
        );
        assert!(collides(&straight(), &track), "driving on would hit it");
        assert!(!collides(&pass, &track));
    }

    #[test]
    fn fast_car_behind_in_our_lane_is_tailgating_with_speed_up_and_yield() {
        let e = env(Goal::Forward, -100.0, Lane::Center, 80.0);
        let track = e.other_track();
        let class = classify_environment(e.goal, &straight(), &track);
        assert_eq!(class, EnvClass::Tailgating);
        let speed_up = rollout(&seed(Lateral::Keep, 15.0, 0));
        assert_eq!(
            strategy_of(class, e.goal, &speed_up, &track),
            Strategy::TailgateSpeedUp
        );
        let yield_ = rollout(&seed(Lateral::Right, 0.0, 0));
        assert_eq!(
            strategy_of(class, e.goal, &yield_, &track),
            Strategy::TailgateYield
        );
    }

    #[test]
    fn car_in_the_target_lane_makes_merging_ahead_or_behind() {
        // The other car is beside us in the right lane (gap 100 at speed 30:
        // we close 20 units/s and meet it while merging).
        let e = env(Goal::MergeRight, 100.0, Lane::Right, 30.0);
        let track = e.other_track();
        let merge = rollout(&seed(Lateral::Right, 0.0, 0));
        let class = classify_environment(e.goal, &merge, &track);
        assert_eq!(class, EnvClass::Merging);
        let ahead = merge_into_the_right_lane(10.0);
        assert_eq!(
            strategy_of(class, e.goal, &ahead, &track),
            Strategy::MergeAhead
        );
        let behind = merge_into_the_right_lane(-15.0);
        assert_eq!(
            strategy_of(class, e.goal, &behind, &track),
            Strategy::MergeBehind
        );
    }

    /// A right lane change in the first 2 s at constant speed, then a
    /// constant acceleration (so the lateral travel is the seed's, which
    /// grows with the speed).
    fn merge_into_the_right_lane(accel: f64) -> States {
        let mut u = seed(Lateral::Right, 0.0, 0);
        for t in 20..STEPS {
            u[2 * t + 1] = accel;
        }
        let states = rollout(&u);
        let x = features::body_centres(&states)[STEPS].0;
        assert!(
            merge_finished(&features::body_centres(&states)),
            "ends at {x}"
        );
        states
    }

    #[test]
    fn a_merge_that_returns_to_the_centre_lane_or_never_leaves_it_is_abandoned() {
        // The merging environment above; into the right lane and back out
        // while the other car is alongside.
        let e = env(Goal::MergeRight, 100.0, Lane::Right, 30.0);
        let track = e.other_track();
        let class = classify_environment(e.goal, &rollout(&seed(Lateral::Right, 0.0, 0)), &track);
        assert_eq!(class, EnvClass::Merging);
        let right = seed(Lateral::Right, 0.0, 0);
        let back = seed(Lateral::Left, 0.0, 5);
        let there_and_back: Controls = std::array::from_fn(|i| right[i] + back[i]);
        let states = rollout(&there_and_back);
        let centres = features::body_centres(&states);
        assert!(
            centres.iter().any(|c| c.0 > LANE_WIDTH / 2.0),
            "the trajectory must enter the right lane"
        );
        assert!(!merge_finished(&centres), "and leave it again");
        assert_eq!(
            strategy_of(class, e.goal, &states, &track),
            Strategy::MergeAbandoned
        );
        let stay = rollout(&seed(Lateral::Keep, -15.0, 0));
        assert_eq!(
            strategy_of(class, e.goal, &stay, &track),
            Strategy::MergeAbandoned
        );
        // A completed merge keeps its paper label.
        let done = merge_into_the_right_lane(10.0);
        assert_eq!(
            strategy_of(class, e.goal, &done, &track),
            Strategy::MergeAhead
        );
        assert_eq!(Strategy::MergeAbandoned.class(), EnvClass::Merging);
        assert!(!Strategy::ALL.contains(&Strategy::MergeAbandoned));
        assert_eq!(
            Strategy::from_index(Strategy::MergeAbandoned.index()),
            Some(Strategy::MergeAbandoned)
        );
    }

    #[test]
    fn a_far_car_in_another_lane_is_other_with_the_goal_as_strategy() {
        for (goal, want) in [
            (Goal::Forward, Strategy::OtherForward),
            (Goal::MergeRight, Strategy::OtherMerge),
        ] {
            let e = env(goal, 240.0, Lane::Left, 80.0);
            let track = e.other_track();
            let traj = match goal {
                Goal::Forward => straight(),
                Goal::MergeRight => rollout(&seed(Lateral::Right, 0.0, 0)),
            };
            let class = classify_environment(goal, &traj, &track);
            assert_eq!(class, EnvClass::Other);
            assert_eq!(strategy_of(class, goal, &traj, &track), want);
        }
    }

    #[test]
    fn strategies_belong_to_their_classes() {
        for c in EnvClass::ALL {
            for s in c.strategies() {
                assert_eq!(s.class(), c);
            }
        }
    }
}
