//! The study (DESIGN §5): its conditions, the plan of what each condition
//! shows, the journey of one participant through the steps, and scoring.
//! Pure: no HTTP, no SQL.

pub mod journey;
pub mod plan;
pub mod scoring;

use serde::{Deserialize, Serialize};

/// The nine conditions of DESIGN §5 (seven of the paper's first study, two
/// of its second).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Condition {
    #[serde(rename = "exact")]
    Exact,
    #[serde(rename = "random")]
    Random,
    #[serde(rename = "det-reward")]
    DetReward,
    #[serde(rename = "det-euclid")]
    DetEuclid,
    #[serde(rename = "prob-reward")]
    ProbReward,
    #[serde(rename = "prob-euclid")]
    ProbEuclid,
    #[serde(rename = "strategy")]
    Strategy,
    #[serde(rename = "coverage-random")]
    CoverageRandom,
    #[serde(rename = "coverage-noise")]
    CoverageNoise,
}

impl Condition {
    pub const ALL: [Condition; 9] = [
        Condition::Exact,
        Condition::Random,
        Condition::DetReward,
        Condition::DetEuclid,
        Condition::ProbReward,
        Condition::ProbEuclid,
        Condition::Strategy,
        Condition::CoverageRandom,
        Condition::CoverageNoise,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Condition::Exact => "exact",
            Condition::Random => "random",
            Condition::DetReward => "det-reward",
            Condition::DetEuclid => "det-euclid",
            Condition::ProbReward => "prob-reward",
            Condition::ProbEuclid => "prob-euclid",
            Condition::Strategy => "strategy",
            Condition::CoverageRandom => "coverage-random",
            Condition::CoverageNoise => "coverage-noise",
        }
    }
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
#[error(
    "unknown condition {0:?}: the conditions are exact, random, det-reward, det-euclid, prob-reward, prob-euclid, strategy, coverage-random, coverage-noise"
)]
pub struct UnknownCondition(pub String);

impl std::str::FromStr for Condition {
    type Err = UnknownCondition;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Condition::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| UnknownCondition(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condition_names_round_trip() {
        for c in Condition::ALL {
            assert_eq!(c.name().parse::<Condition>(), Ok(c));
        }
        assert!("noise".parse::<Condition>().is_err());
    }
}
