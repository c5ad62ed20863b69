//! What the server shows, written down once per plan: each condition's
//! training environments with θ*'s strategy in each, and the test questions
//! with their options' hypotheses and strategies. The store keeps every
//! snapshot a server has served (`plan_snapshots`) and each participant
//! points at theirs, so that the data (exports, the participant page, the
//! analysis) explains itself from the database alone, without the domain.

use serde::{Deserialize, Serialize};

use super::Condition;
use super::journey::Journey;
use super::plan::StudyPlan;
use super::scoring::{helpful_environments, opposite};
use crate::driving::env::{EnvId, Environment};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::Domain;
use crate::driving::strategy::Strategy;
use crate::teaching::{FittedModel, QuestionRule};

/// A served plan, self-describing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSnapshot {
    /// The server's version (`CARGO_PKG_VERSION`).
    pub software_version: String,
    /// The precompute cache key of the domain (BLAKE3 of every input), when
    /// known.
    pub domain_key: Option<String>,
    pub environments: usize,
    pub hypotheses: usize,
    /// Index of θ* in Θ, and its weights.
    pub theta_star_index: usize,
    pub theta_star: Vec<f64>,
    pub conditions: Vec<ConditionSnapshot>,
    /// The test questions in the plan's order (participants see them
    /// shuffled; `question_index` refers to this order).
    pub questions: Vec<QuestionSnapshot>,
    /// How the questions were chosen, when not by the paper's rule
    /// (absent: the paper's, so older snapshots read and hash as before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub question_rule: Option<QuestionRule>,
    /// The `fitted` condition's model and the fit file it came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fitted: Option<FittedModel>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionSnapshot {
    pub condition: Condition,
    pub examples: Vec<ExampleSnapshot>,
}

/// One training example: θ*'s optimal trajectory in an environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExampleSnapshot {
    pub environment_id: EnvId,
    pub goal: String,
    /// θ*'s strategy there (`Strategy::name`).
    pub strategy: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuestionSnapshot {
    pub environment_id: EnvId,
    pub goal: String,
    /// θ*'s strategy (the correct answer's) and the other strategy of its class.
    pub strategy: String,
    pub opposite_strategy: String,
    /// The four options in the plan's canonical order.
    pub options: Vec<OptionSnapshot>,
    /// Index into `options` of θ*'s trajectory.
    pub correct: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptionSnapshot {
    pub hypothesis: HypIndex,
    pub strategy: String,
}

fn goal_name(env_id: EnvId) -> String {
    Environment::from_id(env_id)
        .map(|e| e.goal.name().to_string())
        .unwrap_or_default()
}

impl PlanSnapshot {
    /// Describes `plan` on `domain` (the plan must have been validated
    /// against it).
    pub fn new(domain: &Domain, plan: &StudyPlan, domain_key: Option<String>) -> PlanSnapshot {
        let star = HypIndex(domain.hypotheses.star);
        let strategy = |env_id: EnvId, h: HypIndex| -> Strategy {
            let i = domain.index_of(env_id).expect("the plan was validated");
            domain.optimum(i, h).strategy
        };
        let conditions = plan
            .training
            .iter()
            .map(|(&condition, envs)| ConditionSnapshot {
                condition,
                examples: envs
                    .iter()
                    .map(|&e| ExampleSnapshot {
                        environment_id: e,
                        goal: goal_name(e),
                        strategy: strategy(e, star).name().to_string(),
                    })
                    .collect(),
            })
            .collect();
        let questions = plan
            .questions
            .iter()
            .map(|q| {
                let s = strategy(q.environment_id, star);
                QuestionSnapshot {
                    environment_id: q.environment_id,
                    goal: goal_name(q.environment_id),
                    strategy: s.name().to_string(),
                    opposite_strategy: opposite(s).name().to_string(),
                    options: q
                        .options
                        .iter()
                        .map(|&h| OptionSnapshot {
                            hypothesis: h,
                            strategy: strategy(q.environment_id, h).name().to_string(),
                        })
                        .collect(),
                    correct: q.correct,
                }
            })
            .collect();
        PlanSnapshot {
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            domain_key,
            environments: domain.env_ids.len(),
            hypotheses: domain.hypotheses.len(),
            theta_star_index: star.0,
            theta_star: domain.hypotheses.thetas[star.0].to_vec(),
            conditions,
            questions,
            question_rule: (plan.question_rule != QuestionRule::Paper)
                .then_some(plan.question_rule),
            fitted: plan.fitted.clone(),
        }
    }

    /// The canonical JSON (what is stored and hashed).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a snapshot serialises")
    }

    /// BLAKE3 of the canonical JSON, hex.
    pub fn hash(&self) -> String {
        blake3::hash(self.to_json().as_bytes()).to_hex().to_string()
    }

    pub fn condition(&self, c: Condition) -> Option<&ConditionSnapshot> {
        self.conditions.iter().find(|s| s.condition == c)
    }

    /// The steps a participant of condition `c` takes under this plan.
    pub fn journey(&self, c: Condition) -> Option<Journey> {
        Some(Journey {
            training: self.condition(c)?.examples.len(),
            questions: self.questions.len(),
        })
    }

    /// Helpful environments (paper §6.2) of the plan's question `question`
    /// for a participant of condition `c`: the number of their training
    /// examples in the answer's strategy, or minus the number in the
    /// opposite strategy if there are none. None if either is unknown.
    pub fn helpful_environments(&self, c: Condition, question: usize) -> Option<i64> {
        let q = self.questions.get(question)?;
        let shown = &self.condition(c)?.examples;
        let x = shown.iter().filter(|e| e.strategy == q.strategy).count();
        let y = shown
            .iter()
            .filter(|e| e.strategy == q.opposite_strategy)
            .count();
        Some(helpful_environments(x, y))
    }
}
