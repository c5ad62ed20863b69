//! Relative evaluation (paper §5): every condition's sequence scored by
//! every user model — Table 2, with rows the evaluating model and columns
//! the condition whose sequence is scored — and Fig. 2, the number of
//! examples per strategy of θ*'s optimum in each condition's sequence.

use serde::Serialize;

use super::distances::DistanceTable;
use super::models::{ModelKind, UserModel, posterior};
use super::select::ConditionSelection;
use super::{Condition, strategy_counts};
use crate::driving::strategy::Strategy;

#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Rows: the evaluating models (with their chosen τ/λ).
    pub models: Vec<UserModel>,
    /// Columns: the conditions whose sequences are evaluated.
    pub conditions: Vec<Condition>,
    /// `p[row][column]` = P_row(θ* | the column's sequence).
    pub p: Vec<Vec<f64>>,
    /// Fig. 2: per condition, examples per strategy (in `strategies` order:
    /// the paper's eight, then abandoned merges).
    pub strategy_counts: Vec<[usize; 9]>,
    pub strategies: [Strategy; 9],
    /// Number of examples in each condition's sequence.
    pub lengths: Vec<usize>,
}

impl Evaluation {
    pub fn get(&self, model: ModelKind, condition: Condition) -> Option<f64> {
        let r = self.models.iter().position(|m| m.kind() == model)?;
        let c = self.conditions.iter().position(|&x| x == condition)?;
        Some(self.p[r][c])
    }
}

/// Table 2 and Fig. 2 for the given models and condition sequences.
pub fn evaluate(
    table: &DistanceTable,
    models: &[UserModel],
    conditions: &[&ConditionSelection],
) -> Evaluation {
    let p = models
        .iter()
        .map(|m| {
            conditions
                .iter()
                .map(|c| posterior(table, m, &c.environment_indices))
                .collect()
        })
        .collect();
    Evaluation {
        models: models.to_vec(),
        conditions: conditions.iter().map(|c| c.condition).collect(),
        p,
        strategy_counts: conditions
            .iter()
            .map(|c| strategy_counts(table, &c.environment_indices))
            .collect(),
        strategies: Strategy::LABELS,
        lengths: conditions
            .iter()
            .map(|c| c.environment_indices.len())
            .collect(),
    }
}
