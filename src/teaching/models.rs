//! The user models of paper §3.2: how a person's belief over Θ changes
//! after seeing the target's optimal trajectory ξ_E^θ* in environment E.
//! Each gives an unnormalised likelihood P(ξ_E^θ* | θ) from the distance
//! d(ξ_E^θ, ξ_E^θ*) of [`super::distances`]:
//!
//! * exact-inference IRL: 1 if d_reward = 0 (ξ_E^θ* is optimal under θ),
//!   else 0 — deterministic reward-based with τ = 0;
//! * deterministic: 1 if d ≤ τ, else 0;
//! * probabilistic: exp(−λ·d);
//! * strategy-based: 1 if h(ξ_E^θ) = h(ξ_E^θ*), else 0 (d is 0 or ∞, so
//!   the deterministic and probabilistic versions coincide).
//!
//! With a uniform prior, eq. 3 is P(θ* | ξ_{E1..n}) = Πᵢ l_θ*(Eᵢ) /
//! Σ_θ Πᵢ l_θ(Eᵢ), where l_θ*(E) = 1 always (d(ξ^θ*, ξ^θ*) = 0).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::distances::DistanceTable;
use crate::driving::library::EnvIndex;

/// Which distance a noisy model measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    Reward,
    Euclidean,
}

/// A user model with its parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
pub enum UserModel {
    Exact,
    Deterministic { metric: Metric, tau: f64 },
    Probabilistic { metric: Metric, lambda: f64 },
    Strategy,
}

/// The five distinct models by name (without parameters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    Exact,
    DetReward,
    DetEuclid,
    Strategy,
    ProbReward,
    ProbEuclid,
}

impl ModelKind {
    /// Table 2's rows, in the paper's order (its two strategy rows are one).
    pub const ALL: [ModelKind; 6] = [
        ModelKind::Exact,
        ModelKind::DetReward,
        ModelKind::DetEuclid,
        ModelKind::Strategy,
        ModelKind::ProbReward,
        ModelKind::ProbEuclid,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Exact => "exact",
            ModelKind::DetReward => "det-reward",
            ModelKind::DetEuclid => "det-euclid",
            ModelKind::Strategy => "strategy",
            ModelKind::ProbReward => "prob-reward",
            ModelKind::ProbEuclid => "prob-euclid",
        }
    }

    /// Whether the model has a τ or λ to search.
    pub fn has_parameter(self) -> bool {
        !matches!(self, ModelKind::Exact | ModelKind::Strategy)
    }

    /// The model with parameter `value` (ignored by exact and strategy).
    pub fn with_parameter(self, value: f64) -> UserModel {
        match self {
            ModelKind::Exact => UserModel::Exact,
            ModelKind::Strategy => UserModel::Strategy,
            ModelKind::DetReward => UserModel::Deterministic {
                metric: Metric::Reward,
                tau: value,
            },
            ModelKind::DetEuclid => UserModel::Deterministic {
                metric: Metric::Euclidean,
                tau: value,
            },
            ModelKind::ProbReward => UserModel::Probabilistic {
                metric: Metric::Reward,
                lambda: value,
            },
            ModelKind::ProbEuclid => UserModel::Probabilistic {
                metric: Metric::Euclidean,
                lambda: value,
            },
        }
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown model {0:?}: expected one of exact, det-reward, det-euclid, strategy, prob-reward, prob-euclid"
)]
pub struct UnknownModel(pub String);

impl FromStr for ModelKind {
    type Err = UnknownModel;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        // The paper's prob-strategy is the same model as det-strategy.
        let s2 = match s {
            "det-strategy" | "prob-strategy" => "strategy",
            other => other,
        };
        ModelKind::ALL
            .into_iter()
            .find(|m| m.name() == s2)
            .ok_or_else(|| UnknownModel(s.to_string()))
    }
}

impl UserModel {
    pub fn kind(&self) -> ModelKind {
        match *self {
            UserModel::Exact => ModelKind::Exact,
            UserModel::Strategy => ModelKind::Strategy,
            UserModel::Deterministic {
                metric: Metric::Reward,
                ..
            } => ModelKind::DetReward,
            UserModel::Deterministic {
                metric: Metric::Euclidean,
                ..
            } => ModelKind::DetEuclid,
            UserModel::Probabilistic {
                metric: Metric::Reward,
                ..
            } => ModelKind::ProbReward,
            UserModel::Probabilistic {
                metric: Metric::Euclidean,
                ..
            } => ModelKind::ProbEuclid,
        }
    }

    /// τ or λ.
    pub fn parameter(&self) -> Option<f64> {
        match *self {
            UserModel::Deterministic { tau, .. } => Some(tau),
            UserModel::Probabilistic { lambda, .. } => Some(lambda),
            UserModel::Exact | UserModel::Strategy => None,
        }
    }

    /// Whether every likelihood is 0 or 1 (the model eliminates hypotheses).
    pub fn is_binary(&self) -> bool {
        !matches!(self, UserModel::Probabilistic { .. })
    }

    pub fn label(&self) -> String {
        match *self {
            UserModel::Deterministic { tau, .. } => format!("{} (τ = {tau:e})", self.kind()),
            UserModel::Probabilistic { lambda, .. } => {
                format!("{} (λ = {lambda:e})", self.kind())
            }
            _ => self.kind().to_string(),
        }
    }

    /// Unnormalised likelihood P(ξ^θ* | θ_h) for every h of profile `p`.
    pub fn likelihood_row(&self, table: &DistanceTable, p: usize, out: &mut [f64]) {
        let metric_row = |m: Metric| match m {
            Metric::Reward => table.reward_row(p),
            Metric::Euclidean => table.euclid_row(p),
        };
        match *self {
            UserModel::Exact => {
                for (o, &d) in out.iter_mut().zip(table.reward_row(p)) {
                    *o = if d == 0.0 { 1.0 } else { 0.0 };
                }
            }
            UserModel::Deterministic { metric, tau } => {
                for (o, &d) in out.iter_mut().zip(metric_row(metric)) {
                    *o = if f64::from(d) <= tau { 1.0 } else { 0.0 };
                }
            }
            UserModel::Probabilistic { metric, lambda } => {
                for (o, &d) in out.iter_mut().zip(metric_row(metric)) {
                    *o = (-lambda * f64::from(d)).exp();
                }
            }
            UserModel::Strategy => {
                for (h, o) in out.iter_mut().enumerate() {
                    *o = if table.same_strategy(p, h) { 1.0 } else { 0.0 };
                }
            }
        }
    }

    /// The binary likelihood of profile `p` as a bit set (bit h: θ_h is
    /// consistent with the example). Only for binary models.
    pub fn consistent_bits(&self, table: &DistanceTable, p: usize, out: &mut [u64]) {
        debug_assert!(self.is_binary());
        if let UserModel::Strategy = self {
            out.copy_from_slice(table.same_strategy_row(p));
            return;
        }
        let (row, tau) = match *self {
            UserModel::Exact => (table.reward_row(p), 0.0),
            UserModel::Deterministic {
                metric: Metric::Reward,
                tau,
            } => (table.reward_row(p), tau),
            UserModel::Deterministic {
                metric: Metric::Euclidean,
                tau,
            } => (table.euclid_row(p), tau),
            _ => unreachable!("binary models only"),
        };
        out.fill(0);
        for (h, &d) in row.iter().enumerate() {
            if f64::from(d) <= tau {
                out[h / 64] |= 1 << (h % 64);
            }
        }
    }
}

/// The unnormalised posterior weights Πᵢ l_θ(Eᵢ) of every hypothesis after
/// the examples shown in environments `envs` (indices into the table).
pub fn posterior_weights(table: &DistanceTable, model: &UserModel, envs: &[EnvIndex]) -> Vec<f64> {
    let mut w = vec![1.0; table.hypotheses()];
    let mut row = vec![0.0; table.hypotheses()];
    for &e in envs {
        model.likelihood_row(table, table.profile_of(e), &mut row);
        for (w, l) in w.iter_mut().zip(&row) {
            *w *= l;
        }
    }
    w
}

/// P_M(θ* | ξ_{E1..n}) by eq. 3 with a uniform prior.
pub fn posterior(table: &DistanceTable, model: &UserModel, envs: &[EnvIndex]) -> f64 {
    let w = posterior_weights(table, model, envs);
    posterior_of_weights(&w, table.target())
}

pub fn posterior_of_weights(w: &[f64], target: usize) -> f64 {
    let total: f64 = w.iter().sum();
    w[target] / total
}

/// P_M after each prefix E1, E1..2, …, E1..n.
pub fn posterior_trace(table: &DistanceTable, model: &UserModel, envs: &[EnvIndex]) -> Vec<f64> {
    let mut w = vec![1.0; table.hypotheses()];
    let mut row = vec![0.0; table.hypotheses()];
    envs.iter()
        .map(|&e| {
            model.likelihood_row(table, table.profile_of(e), &mut row);
            for (w, l) in w.iter_mut().zip(&row) {
                *w *= l;
            }
            posterior_of_weights(&w, table.target())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    //! A hand-built problem: Θ = {θ0 = θ*, θ1, θ2}, three environments.
    //!
    //! | env | d_reward (θ0, θ1, θ2) | d_euclid      | strategies  |
    //! |-----|-----------------------|---------------|-------------|
    //! | 10  | 0, 0,   2             | 0, 1, 3       | A, A, B     |
    //! | 20  | 0, 0.5, 0             | 0, 2, 0.5     | A, B, A     |
    //! | 30  | 0, 1,   0             | 0, 0, 4       | A, A, A     |
    //!
    //! Posteriors worked by hand below, with l_θ* = 1 always, so
    //! P = 1 / (1 + w1 + w2).
    use super::*;
    use crate::driving::env::EnvId;
    use crate::driving::strategy::{EnvClass, Strategy};
    use crate::teaching::distances::EnvDistances;

    fn table() -> DistanceTable {
        use Strategy::{MergeAhead as A, MergeBehind as B};
        let e = |id, r: [f64; 3], x: [f64; 3], s: [Strategy; 3]| EnvDistances {
            env_id: EnvId(id),
            class: EnvClass::Merging,
            reward: r.to_vec(),
            euclid: x.to_vec(),
            strategy: s.to_vec(),
        };
        DistanceTable::from_environments(
            3,
            0,
            vec![
                e(10, [0.0, 0.0, 2.0], [0.0, 1.0, 3.0], [A, A, B]),
                e(20, [0.0, 0.5, 0.0], [0.0, 2.0, 0.5], [A, B, A]),
                e(30, [0.0, 1.0, 0.0], [0.0, 0.0, 4.0], [A, A, A]),
            ],
        )
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn no_examples_leave_the_uniform_prior() {
        let t = table();
        assert!(close(posterior(&t, &UserModel::Exact, &[]), 1.0 / 3.0));
    }

    #[test]
    fn exact_irl_eliminates_every_theta_whose_optimum_differs() {
        let t = table();
        let m = UserModel::Exact;
        // Env 10 keeps θ1 (d = 0): 1/2. Env 20 then removes θ1: 1.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0])), 0.5));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0, 1])), 1.0));
        // Env 30 keeps θ2: 1/2; with env 10 nothing but θ* survives.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[2])), 0.5));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[2, 0])), 1.0));
        assert_eq!(
            posterior_trace(&t, &m, &EnvIndex::all(&[2, 0])),
            vec![0.5, 1.0]
        );
    }

    #[test]
    fn deterministic_reward_keeps_thetas_within_tau() {
        let t = table();
        let m = ModelKind::DetReward.with_parameter(0.75);
        // Env 20: θ1 (0.5) and θ2 (0) both kept: 1/3. Env 30: θ1 (1) out: 1/2.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[1])), 1.0 / 3.0));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[2])), 0.5));
        // Env 10 then removes θ2 (2 > 0.75): 1.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[2, 0])), 1.0));
        // A large τ keeps everything.
        let loose = ModelKind::DetReward.with_parameter(10.0);
        assert!(close(
            posterior(&t, &loose, &EnvIndex::all(&[0, 1, 2])),
            1.0 / 3.0
        ));
    }

    #[test]
    fn deterministic_euclidean_keeps_thetas_within_tau() {
        let t = table();
        let m = ModelKind::DetEuclid.with_parameter(1.0);
        // Env 10: θ1 at 1 kept, θ2 at 3 out: 1/2. Env 20: θ2 at 0.5 kept,
        // θ1 at 2 out: 1/2. Both: 1.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0])), 0.5));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[1])), 0.5));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0, 1])), 1.0));
        // Env 30 keeps θ1 (0): with env 10 still 1/2.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[2, 0])), 0.5));
    }

    #[test]
    fn probabilistic_reward_multiplies_exponential_likelihoods() {
        let t = table();
        let lambda: f64 = 2.0;
        let m = ModelKind::ProbReward.with_parameter(lambda);
        // Env 10: w = (1, 1, e^-4). Env 20: w = (1, e^-1, 1).
        let p10 = 1.0 / (2.0 + (-4.0f64).exp());
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0])), p10));
        let p10_20 = 1.0 / (1.0 + (-1.0f64).exp() + (-4.0f64).exp());
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0, 1])), p10_20));
        // Showing env 10 twice counts twice: w = (1, 1, e^-8).
        assert!(close(
            posterior(&t, &m, &EnvIndex::all(&[0, 0])),
            1.0 / (2.0 + (-8.0f64).exp())
        ));
    }

    #[test]
    fn probabilistic_euclidean_multiplies_exponential_likelihoods() {
        let t = table();
        let m = ModelKind::ProbEuclid.with_parameter(0.5);
        // Env 10: (1, e^-0.5, e^-1.5); env 30: (1, 1, e^-2).
        let w1 = (-0.5f64).exp();
        let w2 = (-1.5f64 - 2.0).exp();
        assert!(close(
            posterior(&t, &m, &EnvIndex::all(&[0, 2])),
            1.0 / (1.0 + w1 + w2)
        ));
    }

    #[test]
    fn strategy_model_eliminates_thetas_of_another_strategy() {
        let t = table();
        let m = UserModel::Strategy;
        // Env 10 removes θ2 (B); env 20 removes θ1 (B); env 30 removes none.
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0])), 0.5));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[2])), 1.0 / 3.0));
        assert!(close(posterior(&t, &m, &EnvIndex::all(&[0, 1])), 1.0));
    }

    #[test]
    fn bit_sets_agree_with_likelihood_rows() {
        let t = table();
        for m in [
            UserModel::Exact,
            UserModel::Strategy,
            ModelKind::DetReward.with_parameter(0.75),
            ModelKind::DetEuclid.with_parameter(1.0),
        ] {
            for p in 0..t.profiles() {
                let mut row = vec![0.0; 3];
                let mut bits = vec![0u64; t.words()];
                m.likelihood_row(&t, p, &mut row);
                m.consistent_bits(&t, p, &mut bits);
                for (h, &r) in row.iter().enumerate() {
                    assert_eq!(r == 1.0, bits[0] >> h & 1 == 1, "{m:?} profile {p} θ{h}");
                }
            }
        }
    }

    #[test]
    fn model_names_parse_and_the_two_strategy_names_are_one_model() {
        for k in ModelKind::ALL {
            assert_eq!(k.name().parse::<ModelKind>().unwrap(), k);
        }
        assert_eq!(
            "prob-strategy".parse::<ModelKind>().unwrap(),
            ModelKind::Strategy
        );
        let e = "det-cosine".parse::<ModelKind>().unwrap_err();
        assert!(e.to_string().contains("\"det-cosine\""));
    }
}
