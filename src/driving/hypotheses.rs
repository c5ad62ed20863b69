//! The hypothesis space Θ of reward weights. Default (DESIGN §3): the
//! distance weight fixed at θ*₀ = −64 and each other weight at θ*ₖ × 2^j,
//! j ∈ {−3, …, 3}: 7⁴ = 2,401 hypotheses with θ* among them. Because the
//! distance weight is fixed and nonzero, no two members are positive
//! multiples of each other.

use serde::{Deserialize, Serialize};

use super::features::Features;
use super::params::{N_FEATURES, THETA_STAR};

/// A hypothesis's index in Θ ([`Hypotheses::thetas`]): what a test
/// question's options, a participant's option order and choice, the plan,
/// the pilot and the exports name a reward function by. Not a position
/// (an option's place on the page is a plain index). Serialised as its
/// number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct HypIndex(pub usize);

impl HypIndex {
    /// The index as the database stores it.
    pub fn as_i64(self) -> i64 {
        self.0 as i64
    }
}

impl std::fmt::Display for HypIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Hypotheses {
    pub thetas: Vec<Features>,
    /// Index of θ* in `thetas`.
    pub star: usize,
    /// The multipliers' exponents: weight k of hypothesis i is θ*ₖ·2^{e}.
    pub exponents: Vec<i32>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HypothesisError {
    #[error("hypothesis index {index} is out of range: Θ has {len} hypotheses (0..{last})", last = len - 1)]
    OutOfRange { index: usize, len: usize },
    #[error("θ must have {N_FEATURES} weights, got {0}")]
    WrongLength(usize),
    #[error("θ weight {index} is not a finite number: {value}")]
    NotFinite { index: usize, value: f64 },
    #[error("θ's distance weight must be negative (the car avoids the other car), got {0}")]
    DistanceNotNegative(f64),
    #[error("two hypotheses are positive multiples of each other: {0} and {1}")]
    Multiples(usize, usize),
}

impl Hypotheses {
    /// The grid around θ*: exponents −k..=k for weights 1..5 (k = 3 gives
    /// the default 2,401).
    pub fn grid(half_width: i32) -> Self {
        let exponents: Vec<i32> = (-half_width..=half_width).collect();
        let n = exponents.len();
        let mut thetas = Vec::with_capacity(n.pow(4));
        let mut star = 0;
        for a in 0..n {
            for b in 0..n {
                for c in 0..n {
                    for d in 0..n {
                        let e = [exponents[a], exponents[b], exponents[c], exponents[d]];
                        if e == [0, 0, 0, 0] {
                            star = thetas.len();
                        }
                        let mut t = THETA_STAR;
                        for k in 0..4 {
                            t[k + 1] *= 2f64.powi(e[k]);
                        }
                        thetas.push(t);
                    }
                }
            }
        }
        Hypotheses {
            thetas,
            star,
            exponents,
        }
    }

    pub fn default_space() -> Self {
        Self::grid(3)
    }

    pub fn len(&self) -> usize {
        self.thetas.len()
    }

    pub fn is_empty(&self) -> bool {
        self.thetas.is_empty()
    }

    pub fn theta_star(&self) -> &Features {
        &self.thetas[self.star]
    }

    pub fn get(&self, index: usize) -> Result<&Features, HypothesisError> {
        self.thetas.get(index).ok_or(HypothesisError::OutOfRange {
            index,
            len: self.thetas.len(),
        })
    }

    /// Checks that no two hypotheses are positive multiples of each other.
    pub fn check_distinct_directions(&self) -> Result<(), HypothesisError> {
        let mut seen = std::collections::HashMap::new();
        for (i, t) in self.thetas.iter().enumerate() {
            let norm = t.iter().map(|v| v * v).sum::<f64>().sqrt();
            let key: Vec<i64> = t.iter().map(|v| (v / norm * 1e9).round() as i64).collect();
            if let Some(j) = seen.insert(key, i) {
                return Err(HypothesisError::Multiples(j, i));
            }
        }
        Ok(())
    }
}

/// Parses a θ given on the command line as `a,b,c,d,e`.
pub fn parse_theta(text: &str) -> Result<Features, HypothesisError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N_FEATURES {
        return Err(HypothesisError::WrongLength(parts.len()));
    }
    let mut t = [0.0; N_FEATURES];
    for (i, p) in parts.iter().enumerate() {
        let v: f64 = p.parse().map_err(|_| HypothesisError::NotFinite {
            index: i,
            value: f64::NAN,
        })?;
        if !v.is_finite() {
            return Err(HypothesisError::NotFinite { index: i, value: v });
        }
        t[i] = v;
    }
    if t[0] >= 0.0 {
        return Err(HypothesisError::DistanceNotNegative(t[0]));
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_space_has_2401_distinct_directions_with_theta_star() {
        let h = Hypotheses::default_space();
        assert_eq!(h.len(), 2401);
        assert_eq!(*h.theta_star(), THETA_STAR);
        h.check_distinct_directions().unwrap();
    }

    #[test]
    fn parse_theta_rejects_bad_input() {
        assert_eq!(parse_theta("-64,-0.1,-1,-0.1,-0.5").unwrap(), THETA_STAR);
        assert_eq!(parse_theta("1,2"), Err(HypothesisError::WrongLength(2)));
        assert!(matches!(
            parse_theta("-1,2,3,inf,5"),
            Err(HypothesisError::NotFinite { index: 3, .. })
        ));
        assert!(matches!(
            parse_theta("-1,2,x,4,5"),
            Err(HypothesisError::NotFinite { index: 2, .. })
        ));
        assert!(matches!(
            parse_theta("1,2,3,4,5"),
            Err(HypothesisError::DistanceNotNegative(_))
        ));
    }

    #[test]
    fn out_of_range_index_names_the_bound() {
        let h = Hypotheses::grid(1);
        let e = h.get(81).unwrap_err();
        assert_eq!(
            e.to_string(),
            "hypothesis index 81 is out of range: Θ has 81 hypotheses (0..80)"
        );
    }
}
