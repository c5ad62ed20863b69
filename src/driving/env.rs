//! The environment grid of paper Table 1: 21,216 highway scenes, each a goal
//! and the motion of one other car. Ids are the position in a fixed nested
//! enumeration (documented in `docs/model.md`) and are part of the interface.

use serde::{Deserialize, Serialize};

use super::params::{DT, LANE_WIDTH, STEPS};

/// An environment's id: its place in the full grid's enumeration
/// ([`Environment::from_id`]), the same in every reduced grid, the cache,
/// plans, URLs and the database. Not an index into a domain's arrays: that
/// is [`super::library::Domain::index_of`]'s answer. Serialised as its
/// number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct EnvId(pub usize);

impl EnvId {
    /// Every `step`-th id of the full grid, from 0 (a reduced grid).
    pub fn every(step: usize) -> Vec<EnvId> {
        (0..N_ENVIRONMENTS)
            .step_by(step.max(1))
            .map(EnvId)
            .collect()
    }

    /// The id of a row the database stores (the store writes only ids of
    /// the grid, which [`Environment::from_id`] checks again).
    pub fn from_stored(id: i64) -> EnvId {
        EnvId(usize::try_from(id).unwrap_or(usize::MAX))
    }

    /// The id as the database stores it.
    pub fn as_i64(self) -> i64 {
        self.0 as i64
    }
}

impl std::fmt::Display for EnvId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::str::FromStr for EnvId {
    type Err = std::num::ParseIntError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        s.parse().map(EnvId)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Goal {
    MergeRight,
    Forward,
}

impl Goal {
    pub const ALL: [Goal; 2] = [Goal::MergeRight, Goal::Forward];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            Goal::MergeRight => "merge_right",
            Goal::Forward => "forward",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Lane {
    Left,
    Center,
    Right,
}

impl Lane {
    pub const ALL: [Lane; 3] = [Lane::Left, Lane::Center, Lane::Right];
    /// Lateral position of the lane centre (+x is right).
    pub fn x(self) -> f64 {
        match self {
            Lane::Left => -LANE_WIDTH,
            Lane::Center => 0.0,
            Lane::Right => LANE_WIDTH,
        }
    }
}

/// Gaps (other car's y minus ours at t = 0): −240…−100 and 100…240 by 20.
pub const GAPS: [f64; 16] = [
    -240.0, -220.0, -200.0, -180.0, -160.0, -140.0, -120.0, -100.0, 100.0, 120.0, 140.0, 160.0,
    180.0, 200.0, 220.0, 240.0,
];
/// Initial speeds of the other car: 20, 25, …, 80.
pub const INITIAL_SPEEDS: [f64; 13] = [
    20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0, 75.0, 80.0,
];
/// Acceleration times (s); 0 means constant speed.
pub const ACCEL_TIMES: [f64; 5] = [0.0, 0.5, 1.0, 1.5, 2.0];
/// Final speeds, used when the acceleration time is not 0.
pub const FINAL_SPEEDS: [f64; 4] = [20.0, 30.0, 70.0, 80.0];
/// Speed profiles per (goal, gap, lane, initial speed): constant, then
/// 4 acceleration times × 4 final speeds.
pub const PROFILES: usize = 1 + 4 * 4;
pub const N_ENVIRONMENTS: usize = 2 * GAPS.len() * 3 * INITIAL_SPEEDS.len() * PROFILES;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Environment {
    pub id: EnvId,
    pub goal: Goal,
    pub gap: f64,
    pub lane: Lane,
    pub initial_speed: f64,
    pub accel_time: f64,
    pub final_speed: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error("unknown environment id {0}: ids run from 0 to {max}", max = N_ENVIRONMENTS - 1)]
pub struct UnknownEnvironment(pub EnvId);

/// The other car's motion of an environment, as exact integers (speeds and
/// times in tenths): see [`Environment::motion_key`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MotionKey {
    gap: i64,
    lane: usize,
    initial_speed_tenths: i64,
    accel_time_tenths: i64,
    final_speed_tenths: i64,
}

/// An environment's goal and the other car's motion: see
/// [`Environment::physical_key`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PhysicalKey {
    pub goal: Goal,
    pub motion: MotionKey,
}

impl Environment {
    /// The environment with this id. Enumeration order, outermost first:
    /// goal, gap, lane, initial speed, profile (profile 0 is constant speed;
    /// profile 1 + 4i + j has acceleration time ACCEL_TIMES[1 + i] and final
    /// speed FINAL_SPEEDS[j]).
    pub fn from_id(id: EnvId) -> Result<Self, UnknownEnvironment> {
        if id.0 >= N_ENVIRONMENTS {
            return Err(UnknownEnvironment(id));
        }
        let mut r = id.0;
        let profile = r % PROFILES;
        r /= PROFILES;
        let speed = r % INITIAL_SPEEDS.len();
        r /= INITIAL_SPEEDS.len();
        let lane = r % 3;
        r /= 3;
        let gap = r % GAPS.len();
        r /= GAPS.len();
        let goal = Goal::ALL[r];
        let initial_speed = INITIAL_SPEEDS[speed];
        let (accel_time, final_speed) = if profile == 0 {
            (0.0, initial_speed)
        } else {
            let p = profile - 1;
            (ACCEL_TIMES[1 + p / 4], FINAL_SPEEDS[p % 4])
        };
        Ok(Environment {
            id,
            goal,
            gap: GAPS[gap],
            lane: Lane::ALL[lane],
            initial_speed,
            accel_time,
            final_speed,
        })
    }

    pub fn all() -> impl Iterator<Item = Environment> {
        (0..N_ENVIRONMENTS).map(|id| Environment::from_id(EnvId(id)).expect("id in range"))
    }

    /// The id of the environment with the same other car and the other goal.
    pub fn other_goal_id(&self) -> EnvId {
        let half = N_ENVIRONMENTS / 2;
        EnvId(if self.id.0 < half {
            self.id.0 + half
        } else {
            self.id.0 - half
        })
    }

    /// An identifier of the other car's motion: environments with equal keys
    /// are physically identical (the 1,536 "twins" whose final speed equals
    /// the initial one share the key of the constant-speed environment).
    pub fn motion_key(&self) -> MotionKey {
        let constant = self.accel_time == 0.0 || self.final_speed == self.initial_speed;
        let (ta, vf) = if constant {
            (0.0, self.initial_speed)
        } else {
            (self.accel_time, self.final_speed)
        };
        MotionKey {
            gap: self.gap as i64,
            lane: self.lane as usize,
            initial_speed_tenths: (self.initial_speed * 10.0) as i64,
            accel_time_tenths: (ta * 10.0) as i64,
            final_speed_tenths: (vf * 10.0) as i64,
        }
    }

    /// The goal and the other car's motion: environments with equal keys
    /// pose the same driving problem.
    pub fn physical_key(&self) -> PhysicalKey {
        PhysicalKey {
            goal: self.goal,
            motion: self.motion_key(),
        }
    }

    /// Speed of the other car at time t.
    pub fn other_speed(&self, t: f64) -> f64 {
        if self.accel_time == 0.0 || t >= self.accel_time {
            self.final_speed
        } else {
            self.initial_speed + (self.final_speed - self.initial_speed) * t / self.accel_time
        }
    }

    /// Reference position (rear axle, like ours) of the other car at time t.
    pub fn other_position(&self, t: f64) -> (f64, f64) {
        let v0 = self.initial_speed;
        let vf = self.final_speed;
        let y = if self.accel_time == 0.0 {
            v0 * t
        } else if t <= self.accel_time {
            v0 * t + 0.5 * (vf - v0) / self.accel_time * t * t
        } else {
            0.5 * (v0 + vf) * self.accel_time + vf * (t - self.accel_time)
        };
        (self.lane.x(), self.gap + y)
    }

    /// The other car's body centre at every step 0..=STEPS (heading +y).
    pub fn other_track(&self) -> OtherTrack {
        let mut x = [0.0; STEPS + 1];
        let mut y = [0.0; STEPS + 1];
        for t in 0..=STEPS {
            let (px, py) = self.other_position(t as f64 * DT);
            x[t] = px;
            y[t] = py + body_offset();
        }
        OtherTrack { x, y }
    }
}

/// Distance from the rear-axle reference point to the body centre.
pub fn body_offset() -> f64 {
    super::params::WHEELBASE / 2.0
}

/// Body-centre positions of the other car at each step.
#[derive(Debug, Clone)]
pub struct OtherTrack {
    pub x: [f64; STEPS + 1],
    pub y: [f64; STEPS + 1],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_has_21216_environments_with_round_trip_ids() {
        assert_eq!(N_ENVIRONMENTS, 21_216);
        let all: Vec<_> = Environment::all().collect();
        assert_eq!(all.len(), 21_216);
        for (i, e) in all.iter().enumerate() {
            assert_eq!(e.id, EnvId(i));
        }
        assert_eq!(
            Environment::from_id(EnvId(21_216)),
            Err(UnknownEnvironment(EnvId(21_216)))
        );
    }

    #[test]
    fn first_and_last_ids_are_the_documented_corners() {
        let first = Environment::from_id(EnvId(0)).unwrap();
        assert_eq!(first.goal, Goal::MergeRight);
        assert_eq!(first.gap, -240.0);
        assert_eq!(first.lane, Lane::Left);
        assert_eq!(first.initial_speed, 20.0);
        assert_eq!(first.accel_time, 0.0);
        let last = Environment::from_id(EnvId(21_215)).unwrap();
        assert_eq!(last.goal, Goal::Forward);
        assert_eq!(last.gap, 240.0);
        assert_eq!(last.lane, Lane::Right);
        assert_eq!(last.initial_speed, 80.0);
        assert_eq!((last.accel_time, last.final_speed), (2.0, 80.0));
    }

    #[test]
    fn twins_number_1536_and_share_a_motion_key() {
        let twins = Environment::all()
            .filter(|e| e.accel_time != 0.0 && e.final_speed == e.initial_speed)
            .count();
        assert_eq!(twins, 1536);
        let keys: std::collections::HashSet<_> =
            Environment::all().map(|e| e.physical_key()).collect();
        assert_eq!(keys.len(), 21_216 - 1536);
    }

    #[test]
    fn other_car_changes_speed_linearly_then_holds() {
        let e = Environment::all()
            .find(|e| e.initial_speed == 20.0 && e.accel_time == 2.0 && e.final_speed == 80.0)
            .unwrap();
        assert_eq!(e.other_speed(1.0), 50.0);
        assert_eq!(e.other_speed(3.0), 80.0);
        // Position is the integral of speed.
        let (_, y2) = e.other_position(2.0);
        assert!((y2 - e.gap - 100.0).abs() < 1e-9);
        let (_, y3) = e.other_position(3.0);
        assert!((y3 - y2 - 80.0).abs() < 1e-9);
    }
}
