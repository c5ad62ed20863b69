//! What the study shows: per condition, the ordered training environments,
//! and the test questions with their four candidate trajectories. This is the
//! interface between teaching (which builds the plan) and the server (which
//! shows it); the server checks a plan against the domain before serving.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use super::Condition;
use crate::driving::env::EnvId;
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::{Domain, EnvIndex};
use crate::teaching::pilot::{Pilot, PilotCondition, PilotError};
use crate::teaching::{DistanceTable, FittedModel, QuestionRule, TeachingConfig, UserModel};

pub use crate::teaching::TestQuestion;

/// Everything the participants of every condition will be shown.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyPlan {
    /// Training environment ids of each condition, in selection order.
    pub training: BTreeMap<Condition, Vec<EnvId>>,
    pub questions: Vec<TestQuestion>,
    /// How teaching selected it (each condition's P after every example,
    /// the τ/λ search, why selection stopped; the user models), as
    /// `exemplar select --json` prints it. None for the stand-in plan.
    pub selection: Option<serde_json::Value>,
    /// The six user models with the τ/λ teaching chose (what the pilot
    /// predicts with); empty for the stand-in plan.
    #[serde(skip)]
    pub models: Vec<UserModel>,
    /// How the questions were chosen.
    pub question_rule: QuestionRule,
    /// The model of the `fitted` condition and the fit it came from (None:
    /// no `fitted` condition).
    pub fitted: Option<FittedModel>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("condition {0} has no training sequence in the plan")]
    MissingCondition(Condition),
    #[error("condition {0} has an empty training sequence")]
    EmptyTraining(Condition),
    #[error("environment {0} is not in the precomputed domain")]
    UnknownEnvironment(EnvId),
    #[error("hypothesis {0} is out of range (the domain has {1})")]
    UnknownHypothesis(usize, usize),
    #[error("the plan has no test questions")]
    NoQuestions,
    #[error("test question {0}: option {1} is not θ*'s trajectory")]
    WrongCorrectOption(usize, usize),
    #[error("test environment {0} is also a training environment")]
    TestUsedForTraining(EnvId),
}

impl StudyPlan {
    /// The training sequence of a condition.
    pub fn training_of(&self, c: Condition) -> &[EnvId] {
        self.training.get(&c).map(Vec::as_slice).unwrap_or(&[])
    }

    /// Checks the plan against the domain and the conditions that will run.
    pub fn validate(&self, domain: &Domain, active: &[Condition]) -> Result<(), PlanError> {
        for &c in active {
            match self.training.get(&c) {
                None => return Err(PlanError::MissingCondition(c)),
                Some(v) if v.is_empty() => return Err(PlanError::EmptyTraining(c)),
                Some(_) => {}
            }
        }
        let training: BTreeSet<EnvId> = self.training.values().flatten().copied().collect();
        for &e in &training {
            domain.index_of(e).ok_or(PlanError::UnknownEnvironment(e))?;
        }
        if self.questions.is_empty() {
            return Err(PlanError::NoQuestions);
        }
        let n = domain.hypotheses.len();
        for (q, question) in self.questions.iter().enumerate() {
            let e = question.environment_id;
            domain.index_of(e).ok_or(PlanError::UnknownEnvironment(e))?;
            if training.contains(&e) {
                return Err(PlanError::TestUsedForTraining(e));
            }
            for &h in &question.options {
                if h.0 >= n {
                    return Err(PlanError::UnknownHypothesis(h.0, n));
                }
            }
            if question.options.get(question.correct) != Some(&HypIndex(domain.hypotheses.star)) {
                return Err(PlanError::WrongCorrectOption(q, question.correct));
            }
        }
        Ok(())
    }

    /// The plan of teaching's selection: every condition's training
    /// sequence and the six test questions (paper §5–7).
    pub fn from_teaching(plan: &crate::teaching::TeachingPlan) -> StudyPlan {
        let training = plan
            .conditions
            .iter()
            .map(|c| (c.condition, c.environment_ids.clone()))
            .collect();
        let questions = plan.questions.iter().map(|q| q.question()).collect();
        StudyPlan {
            training,
            questions,
            selection: Some(serde_json::json!({
                "config": plan.config,
                "target": plan.target,
                "models": plan.models,
                "conditions": plan.conditions,
                "discrimination": plan.discrimination,
            })),
            models: plan.models.clone(),
            question_rule: plan.config.questions,
            fitted: plan.config.fitted.clone(),
        }
    }

    /// The options of the plan's question `q` in the order a participant
    /// of seed `seed` sees them (hypothesis per displayed position).
    pub fn shown_options(&self, seed: u64, q: usize) -> [HypIndex; 4] {
        let question = &self.questions[q];
        super::journey::option_order(seed, q).map(|canonical| question.options[canonical])
    }

    /// The in-silico pilot of this plan ([`crate::teaching::pilot`]): every
    /// condition's training sequence under each user model, on the plan's
    /// questions, teaching θ\* (the hypothesis of every correct option).
    /// The models are teaching's (with their τ/λ); for the stand-in plan,
    /// which has none, the models teaching's τ/λ search chooses on this
    /// domain with `teaching` (the configuration's settings).
    pub fn pilot(&self, domain: &Domain, teaching: &TeachingConfig) -> Result<Pilot, PilotError> {
        let table = DistanceTable::from_domain(domain, domain.hypotheses.star);
        let models = if self.models.is_empty() {
            crate::teaching::select::select_models(&table, teaching)
        } else {
            self.models.clone()
        };
        let conditions: Vec<PilotCondition> = self
            .training
            .iter()
            .map(|(&condition, training)| PilotCondition {
                condition,
                training: training.clone(),
            })
            .collect();
        crate::teaching::pilot::pilot(domain, &table, &models, &conditions, &self.questions)
    }

    /// A deterministic stand-in plan for tests and demos, built from real
    /// domain data but NOT the teaching selection: condition k trains on
    /// `2 + k % 3` environments taken in id order with a stride, and six test
    /// questions take the next unused environments, each with θ* and the
    /// first three hypotheses whose optimal trajectories differ from θ*'s and
    /// from each other.
    pub fn for_tests(domain: &Domain) -> StudyPlan {
        let ids = &domain.env_ids;
        assert!(
            ids.len() >= 12,
            "the test plan needs at least 12 environments"
        );
        let mut training = BTreeMap::new();
        let mut used = BTreeSet::new();
        for (k, c) in Condition::ALL.into_iter().enumerate() {
            let len = 2 + k % 3;
            let seq: Vec<EnvId> = (0..len)
                .map(|j| ids[(k + 3 * j) % (ids.len() / 2)])
                .collect();
            used.extend(seq.iter().copied());
            training.insert(c, seq);
        }
        let star = domain.hypotheses.star;
        let mut questions = Vec::new();
        for (i, &e) in ids.iter().enumerate().rev() {
            if questions.len() == 6 {
                break;
            }
            if used.contains(&e) {
                continue;
            }
            let mut chosen = vec![star];
            let mut seen = vec![domain.optimum(EnvIndex(i), HypIndex(star)).controls];
            for h in 0..domain.hypotheses.len() {
                if chosen.len() == 4 {
                    break;
                }
                let c = domain.optimum(EnvIndex(i), HypIndex(h)).controls;
                if !seen.contains(&c) {
                    seen.push(c);
                    chosen.push(h);
                }
            }
            if chosen.len() < 4 {
                continue;
            }
            // θ*'s place among the options depends on the question, so the
            // canonical order is no hint.
            let correct = questions.len() % 4;
            chosen.swap(0, correct);
            questions.push(TestQuestion {
                environment_id: e,
                options: [chosen[0], chosen[1], chosen[2], chosen[3]].map(HypIndex),
                correct,
            });
        }
        StudyPlan {
            training,
            questions,
            selection: None,
            models: Vec::new(),
            question_rule: QuestionRule::Paper,
            fitted: None,
        }
    }
}
