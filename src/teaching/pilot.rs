//! The in-silico pilot (beyond the paper, which evaluated only P(θ*)): for
//! every condition and every user model, the test performance predicted for
//! a learner of that model who saw exactly that condition's training
//! sequence, on the study's own test questions.
//!
//! * **Belief.** The learner holds P_M(θ | shown examples) over Θ: the
//!   model's posterior weights ([`posterior_weights`], uniform prior),
//!   normalised.
//! * **Choice.** A question offers four trajectories, the optima ξ^{h_j} of
//!   hypotheses h_1..h_4 in the test environment. Under θ the best option
//!   is the one of highest reward θᵀφ(ξ^{h_j}), with φ the normalised
//!   features of the option's trajectory — [`Domain::reward`] of
//!   [`Domain::optimum`], the definition `questions.rs` uses for the reward
//!   gap. Options whose rewards are within [`TIE_TOLERANCE`] of the best
//!   (relative: `r_j ≥ max − 1e-12·(1 + |max|)`, the tolerance under which
//!   `distances.rs` stores a reward-based distance as exactly 0, i.e. treats
//!   two optima as equal) are all best and share θ's weight equally. The
//!   learner picks option j with probability
//!   p_j = Σ_θ P_M(θ) · share_θ(j).
//! * **Confidence.** Having picked option j, whose probability under its
//!   belief is q = p_j, the learner states c(q) = 1 + round(4·(q − ¼)/¾),
//!   clamped to 1..5 (halves round up): a guess among four (q = ¼) or worse
//!   is 1, certainty (q = 1) is 5, linear between. See [`confidence`].
//! * **Scores.** Per question, the expected confidence score (the study's
//!   +c when correct, −c when wrong: [`confidence_score`]) is
//!   Σ_j p_j · (±c(p_j)); per (condition, model), the expected accuracy is
//!   the mean over questions of p_correct and the expected score the sum
//!   over questions (points, −5·n … 5·n; −30 … 30 for six questions).
//!
//! Pure and deterministic (fixed summation orders; rayon only over
//! independent (condition, model) pairs and questions). The cost is
//! O(questions · |Θ| · 4) reward evaluations plus, per (condition, model),
//! O(examples · |Θ|) for the belief and O(questions · |Θ|) for the choices:
//! milliseconds on the full grid, against seconds for the plan it scores.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::distances::{DistanceTable, REWARD_TOLERANCE};
use super::models::{ModelKind, UserModel, posterior_weights};
use super::{Condition, TeachingPlan, TestQuestion};
use crate::driving::env::{EnvId, Environment};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::{Domain, EnvIndex};

/// The confidence score of one answer (paper §6.1): +confidence when
/// correct, −confidence when wrong. The study scores its participants with
/// it (`study::scoring`), the pilot its learners.
pub fn confidence_score(correct: bool, confidence: u8) -> i32 {
    if correct {
        i32::from(confidence)
    } else {
        -i32::from(confidence)
    }
}

/// Relative tolerance under which two options' rewards tie (the one of
/// [`REWARD_TOLERANCE`]: how the distance table treats equal optima).
pub const TIE_TOLERANCE: f64 = REWARD_TOLERANCE;

/// The confidence (1..5) of a learner who picks an option it believes best
/// with probability `q`: 1 + round(4·(q − ¼)/¾), clamped to [1, 5].
pub fn confidence(q: f64) -> u8 {
    let c = 1.0 + (4.0 * (q - 0.25) / 0.75).round();
    c.clamp(1.0, 5.0) as u8
}

/// Under one θ, the share of each option in being best: 1 for the unique
/// best, 1/k each for k options tied within [`TIE_TOLERANCE`], 0 otherwise.
pub fn best_shares(rewards: &[f64; 4]) -> [f64; 4] {
    let max = rewards.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let floor = max - TIE_TOLERANCE * (1.0 + max.abs());
    let best = rewards.map(|r| r >= floor);
    let k = best.iter().filter(|&&b| b).count() as f64;
    best.map(|b| if b { 1.0 / k } else { 0.0 })
}

/// The learner's belief P_M(θ | examples shown in `envs`), normalised.
pub fn belief(table: &DistanceTable, model: &UserModel, envs: &[EnvIndex]) -> Vec<f64> {
    let mut w = posterior_weights(table, model, envs);
    let total: f64 = w.iter().sum();
    // The target's likelihood is 1 in every environment (its distance to
    // itself is 0), so the total is at least 1.
    assert!(
        total > 0.0,
        "a posterior without mass: {model:?} on {envs:?}"
    );
    for v in &mut w {
        *v /= total;
    }
    w
}

/// What a learner does on one question.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuestionPilot {
    pub environment_id: EnvId,
    /// Hypothesis of each option, in the plan's canonical order.
    pub options: [HypIndex; 4],
    /// Index into `options` of θ*'s trajectory.
    pub correct: usize,
    /// Probability of choosing each option.
    pub choice: [f64; 4],
    /// The confidence (1..5) stated when choosing each option.
    pub confidence: [u8; 4],
    /// Σ_j choice[j] · (±confidence[j]) (points, −5 … 5).
    pub expected_score: f64,
}

/// Choice, confidence and expected score on one question, from the belief
/// and, per θ, each option's share of being best (`shares[θ]`).
pub fn predict_question(
    belief: &[f64],
    shares: &[[f64; 4]],
    correct: usize,
) -> ([f64; 4], [u8; 4], f64) {
    assert_eq!(belief.len(), shares.len(), "one share row per θ");
    let mut choice = [0.0; 4];
    for (b, s) in belief.iter().zip(shares) {
        for j in 0..4 {
            choice[j] += b * s[j];
        }
    }
    let conf = choice.map(confidence);
    let expected = (0..4)
        .map(|j| choice[j] * f64::from(confidence_score(j == correct, conf[j])))
        .sum();
    (choice, conf, expected)
}

/// Per θ, the reward of each of a question's four options in environment
/// index `i`: θᵀφ(ξ^{h_j}) on the normalised features, as the domain
/// defines it.
pub fn option_rewards(domain: &Domain, i: EnvIndex, options: &[HypIndex; 4]) -> Vec<[f64; 4]> {
    let goal = Environment::from_id(domain.env_ids[i.0])
        .expect("valid id")
        .goal;
    let raws = options.map(|h| domain.optimum(i, h).raw);
    domain
        .hypotheses
        .thetas
        .iter()
        .map(|theta| std::array::from_fn(|j| domain.reward(goal, theta, &raws[j])))
        .collect()
}

/// A condition's training sequence (environment ids, in order).
#[derive(Debug, Clone, PartialEq)]
pub struct PilotCondition {
    pub condition: Condition,
    pub training: Vec<EnvId>,
}

/// A user model as the pilot reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelEntry {
    pub kind: ModelKind,
    pub label: String,
    /// τ or λ (null for exact and strategy).
    pub parameter: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelPilot {
    pub model: ModelKind,
    /// Mean over questions of P(correct) (share, 0 … 1).
    pub expected_accuracy: f64,
    /// Sum over questions of the expected confidence score (points).
    pub expected_score: f64,
    pub questions: Vec<QuestionPilot>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionPilot {
    pub condition: Condition,
    /// Training environment ids, in order.
    pub training: Vec<EnvId>,
    /// One entry per model, in the order of [`Pilot::models`].
    pub by_model: Vec<ModelPilot>,
}

/// The pilot of every (condition, model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pilot {
    pub models: Vec<ModelEntry>,
    pub conditions: Vec<ConditionPilot>,
}

impl Pilot {
    pub fn get(&self, condition: Condition, model: ModelKind) -> Option<&ModelPilot> {
        self.conditions
            .iter()
            .find(|c| c.condition == condition)?
            .by_model
            .iter()
            .find(|m| m.model == model)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PilotError {
    #[error("environment {0} is not in the domain's distance table")]
    UnknownEnvironment(EnvId),
    #[error("hypothesis {0} is out of range: Θ has {1} hypotheses")]
    UnknownHypothesis(usize, usize),
    #[error(
        "test question in environment {environment_id}: correct option {correct} is not one of 0..3"
    )]
    CorrectOutOfRange {
        environment_id: EnvId,
        correct: usize,
    },
    #[error("the distance table has {table} hypotheses but the domain {domain}")]
    Mismatch { table: usize, domain: usize },
}

/// Per question, per θ, each option's share of being best ([`best_shares`]
/// of [`option_rewards`]), after checking the questions against the domain
/// and the table (what the pilot and the fit of the answers both need).
pub fn question_shares(
    domain: &Domain,
    table: &DistanceTable,
    questions: &[TestQuestion],
) -> Result<Vec<Vec<[f64; 4]>>, PilotError> {
    let n = domain.hypotheses.len();
    if table.hypotheses() != n {
        return Err(PilotError::Mismatch {
            table: table.hypotheses(),
            domain: n,
        });
    }
    let mut at = Vec::with_capacity(questions.len());
    for q in questions {
        let i = table
            .index_of(q.environment_id)
            .filter(|&i| domain.env_ids.get(i.0) == Some(&q.environment_id))
            .ok_or(PilotError::UnknownEnvironment(q.environment_id))?;
        if let Some(&h) = q.options.iter().find(|&&h| h.0 >= n) {
            return Err(PilotError::UnknownHypothesis(h.0, n));
        }
        at.push(i);
    }
    let shares: Vec<Vec<[f64; 4]>> = questions
        .par_iter()
        .zip(&at)
        .map(|(q, &i)| {
            option_rewards(domain, i, &q.options)
                .iter()
                .map(best_shares)
                .collect()
        })
        .collect();
    Ok(shares)
}

/// The pilot of `conditions` under `models` on `questions`.
pub fn pilot(
    domain: &Domain,
    table: &DistanceTable,
    models: &[UserModel],
    conditions: &[PilotCondition],
    questions: &[TestQuestion],
) -> Result<Pilot, PilotError> {
    let shares = question_shares(domain, table, questions)?;
    pilot_with_shares(table, models, conditions, questions, &shares)
}

/// [`pilot`] with each question's per-θ option shares given
/// (`shares[question][θ]`): all of the pilot but the rewards.
pub fn pilot_with_shares(
    table: &DistanceTable,
    models: &[UserModel],
    conditions: &[PilotCondition],
    questions: &[TestQuestion],
    shares: &[Vec<[f64; 4]>],
) -> Result<Pilot, PilotError> {
    assert_eq!(
        questions.len(),
        shares.len(),
        "one share table per question"
    );
    for q in questions {
        if q.correct >= 4 {
            return Err(PilotError::CorrectOutOfRange {
                environment_id: q.environment_id,
                correct: q.correct,
            });
        }
    }
    let mut envs = Vec::with_capacity(conditions.len());
    for c in conditions {
        let indices = c
            .training
            .iter()
            .map(|&e| table.index_of(e).ok_or(PilotError::UnknownEnvironment(e)))
            .collect::<Result<Vec<EnvIndex>, _>>()?;
        envs.push(indices);
    }
    let jobs: Vec<(usize, usize)> = (0..conditions.len())
        .flat_map(|c| (0..models.len()).map(move |m| (c, m)))
        .collect();
    let results: Vec<ModelPilot> = jobs
        .par_iter()
        .map(|&(c, m)| {
            let b = belief(table, &models[m], &envs[c]);
            let per_question: Vec<QuestionPilot> = questions
                .iter()
                .zip(shares)
                .map(|(q, s)| {
                    let (choice, confidence, expected_score) = predict_question(&b, s, q.correct);
                    QuestionPilot {
                        environment_id: q.environment_id,
                        options: q.options,
                        correct: q.correct,
                        choice,
                        confidence,
                        expected_score,
                    }
                })
                .collect();
            let count = per_question.len().max(1) as f64;
            ModelPilot {
                model: models[m].kind(),
                expected_accuracy: per_question
                    .iter()
                    .map(|q| q.choice[q.correct])
                    .sum::<f64>()
                    / count,
                expected_score: per_question.iter().map(|q| q.expected_score).sum(),
                questions: per_question,
            }
        })
        .collect();
    let mut results = results.into_iter();
    let conditions = conditions
        .iter()
        .map(|c| ConditionPilot {
            condition: c.condition,
            training: c.training.clone(),
            by_model: results.by_ref().take(models.len()).collect(),
        })
        .collect();
    Ok(Pilot {
        models: models
            .iter()
            .map(|m| ModelEntry {
                kind: m.kind(),
                label: m.label(),
                parameter: m.parameter(),
            })
            .collect(),
        conditions,
    })
}

/// The pilot of teaching's plan: every condition (in the plan's order)
/// under the plan's six models, on its test questions.
pub fn of_plan(
    domain: &Domain,
    table: &DistanceTable,
    plan: &TeachingPlan,
) -> Result<Pilot, PilotError> {
    let conditions: Vec<PilotCondition> = plan
        .conditions
        .iter()
        .map(|c| PilotCondition {
            condition: c.condition,
            training: c.environment_ids.clone(),
        })
        .collect();
    let questions: Vec<TestQuestion> = plan.questions.iter().map(|q| q.question()).collect();
    pilot(domain, table, &plan.models, &conditions, &questions)
}

#[cfg(test)]
mod tests {
    //! A hand-built problem: Θ = {θ0 = θ*, θ1, θ2}, two environments.
    //!
    //! | env | d_reward (θ0, θ1, θ2) |
    //! |-----|-----------------------|
    //! | 10  | 0, 0,   2             |
    //! | 20  | 0, 0.5, 0             |
    //!
    //! Beliefs after env 10 alone:
    //! * exact IRL keeps θ0 and θ1 (d = 0) and drops θ2: (1/2, 1/2, 0);
    //! * prob-reward with λ = ln 2 / 2 weighs θ2 by e^{−λ·2} = 1/2:
    //!   w = (1, 1, 1/2), normalised (2/5, 2/5, 1/5).
    //!
    //! Question A (θ*'s trajectory is option 2). Rewards of options 0..3:
    //! * θ0: (0, 0.5, 1, 0.2) → option 2 best: shares (0, 0, 1, 0);
    //! * θ1: (1, 0, 0.3, 1)   → options 0 and 3 tie: (1/2, 0, 0, 1/2);
    //! * θ2: (0.2, 0.9, 0.1, 0) → option 1: (0, 1, 0, 0).
    //!
    //! Exact: p = ½·(0,0,1,0) + ½·(½,0,0,½) = (1/4, 0, 1/2, 1/4).
    //! Confidence c(q) = 1 + round(4(q − ¼)/¾): c(¼) = 1; c(0) = 1 + round(−4/3)
    //! = 0 → clamped 1; c(½) = 1 + round(4/3) = 2. So (1, 1, 2, 1).
    //! Expected score = ¼·(−1) + 0·(−1) + ½·(+2) + ¼·(−1) = ½.
    //!
    //! prob-reward: p = ⅖·(0,0,1,0) + ⅖·(½,0,0,½) + ⅕·(0,1,0,0)
    //! = (1/5, 1/5, 2/5, 1/5). c(⅕) = 1 + round(−4/15) = 1;
    //! c(⅖) = 1 + round(0.8) = 2. Score = 3·⅕·(−1) + ⅖·2 = ⅕.
    //!
    //! Question B (θ* is option 0): every θ prefers option 0, so every
    //! learner picks it surely: p = (1, 0, 0, 0), c = (5, 1, 1, 1), score 5.
    //!
    //! Over both questions: exact accuracy (½ + 1)/2 = ¾, score ½ + 5 = 5½;
    //! prob-reward accuracy (⅖ + 1)/2 = 7/10, score ⅕ + 5 = 5⅕.
    use super::*;
    use crate::driving::strategy::{EnvClass, Strategy};
    use crate::teaching::distances::EnvDistances;

    fn table() -> DistanceTable {
        let e = |id, r: [f64; 3]| EnvDistances {
            env_id: EnvId(id),
            class: EnvClass::Merging,
            reward: r.to_vec(),
            euclid: r.to_vec(),
            strategy: vec![Strategy::MergeAhead; 3],
        };
        DistanceTable::from_environments(3, 0, vec![e(10, [0.0, 0.0, 2.0]), e(20, [0.0, 0.5, 0.0])])
    }

    fn question_a() -> Vec<[f64; 4]> {
        [
            [0.0, 0.5, 1.0, 0.2],
            [1.0, 0.0, 0.3, 1.0],
            [0.2, 0.9, 0.1, 0.0],
        ]
        .iter()
        .map(best_shares)
        .collect()
    }

    fn question_b() -> Vec<[f64; 4]> {
        [
            [3.0, 1.0, 1.0, 0.0],
            [2.0, 1.5, -1.0, 0.0],
            [0.0, -0.5, -1.0, -2.0],
        ]
        .iter()
        .map(best_shares)
        .collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn close4(a: [f64; 4], b: [f64; 4]) -> bool {
        a.iter().zip(&b).all(|(x, y)| close(*x, *y))
    }

    fn prob_reward() -> UserModel {
        ModelKind::ProbReward.with_parameter(std::f64::consts::LN_2 / 2.0)
    }

    #[test]
    fn beliefs_are_the_normalised_posteriors_worked_by_hand() {
        let t = table();
        let exact = belief(&t, &UserModel::Exact, &EnvIndex::all(&[0]));
        assert_eq!(exact, vec![0.5, 0.5, 0.0]);
        let prob = belief(&t, &prob_reward(), &EnvIndex::all(&[0]));
        assert!(close(prob[0], 0.4) && close(prob[1], 0.4) && close(prob[2], 0.2));
    }

    #[test]
    fn choice_confidence_and_expected_score_match_the_hand_derivation() {
        let t = table();
        let (choice, conf, score) = predict_question(
            &belief(&t, &UserModel::Exact, &EnvIndex::all(&[0])),
            &question_a(),
            2,
        );
        assert!(close4(choice, [0.25, 0.0, 0.5, 0.25]), "{choice:?}");
        assert_eq!(conf, [1, 1, 2, 1]);
        assert!(close(score, 0.5), "{score}");

        let (choice, conf, score) = predict_question(
            &belief(&t, &prob_reward(), &EnvIndex::all(&[0])),
            &question_a(),
            2,
        );
        assert!(close4(choice, [0.2, 0.2, 0.4, 0.2]), "{choice:?}");
        assert_eq!(conf, [1, 1, 2, 1]);
        assert!(close(score, 0.2), "{score}");
    }

    #[test]
    fn the_pilot_averages_accuracy_and_sums_scores_over_questions() {
        let t = table();
        let questions = [
            TestQuestion {
                environment_id: EnvId(100),
                options: [5, 6, 0, 7].map(HypIndex),
                correct: 2,
            },
            TestQuestion {
                environment_id: EnvId(200),
                options: [0, 1, 2, 3].map(HypIndex),
                correct: 0,
            },
        ];
        let conditions = [PilotCondition {
            condition: Condition::Exact,
            training: vec![EnvId(10)],
        }];
        let p = pilot_with_shares(
            &t,
            &[UserModel::Exact, prob_reward()],
            &conditions,
            &questions,
            &[question_a(), question_b()],
        )
        .unwrap();
        assert_eq!(p.models[0].kind, ModelKind::Exact);
        assert_eq!(p.models[1].parameter, Some(std::f64::consts::LN_2 / 2.0));
        let c = &p.conditions[0];
        assert_eq!(c.training, vec![EnvId(10)]);
        let exact = p.get(Condition::Exact, ModelKind::Exact).unwrap();
        assert!(close(exact.expected_accuracy, 0.75));
        assert!(close(exact.expected_score, 5.5));
        let b = &exact.questions[1];
        assert_eq!(
            (b.choice, b.confidence),
            ([1.0, 0.0, 0.0, 0.0], [5, 1, 1, 1])
        );
        assert!(close(b.expected_score, 5.0));
        assert_eq!(exact.questions[0].options, [5, 6, 0, 7].map(HypIndex));
        let prob = p.get(Condition::Exact, ModelKind::ProbReward).unwrap();
        assert!(close(prob.expected_accuracy, 0.7));
        assert!(close(prob.expected_score, 5.2));
        // Without examples exact IRL keeps all three: p_A = ⅓(0,0,1,0) +
        // ⅓(½,0,0,½) + ⅓(0,1,0,0) = (1/6, 1/3, 1/3, 1/6).
        let none = pilot_with_shares(
            &t,
            &[UserModel::Exact],
            &[PilotCondition {
                condition: Condition::Random,
                training: vec![],
            }],
            &questions[..1],
            &[question_a()],
        )
        .unwrap();
        let q = &none.conditions[0].by_model[0].questions[0];
        assert!(close4(
            q.choice,
            [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0]
        ));
    }

    #[test]
    fn tied_best_options_share_the_weight_equally() {
        assert_eq!(best_shares(&[1.0, 1.0, 1.0, 1.0]), [0.25; 4]);
        assert_eq!(
            best_shares(&[2.0, 0.0, 2.0, 2.0]),
            [1.0 / 3.0, 0.0, 1.0 / 3.0, 1.0 / 3.0]
        );
        // Within the rounding tolerance is a tie; beyond it is not.
        assert_eq!(
            best_shares(&[-3.0, -3.0 - 1e-15, -4.0, -5.0]),
            [0.5, 0.5, 0.0, 0.0]
        );
        assert_eq!(
            best_shares(&[-3.0, -3.0 - 1e-6, -4.0, -5.0]),
            [1.0, 0.0, 0.0, 0.0]
        );
        // A belief split over two θ that each tie differently.
        let shares = [
            best_shares(&[1.0, 1.0, 0.0, 0.0]),
            best_shares(&[0.0, 1.0, 1.0, 1.0]),
        ];
        let (choice, _, _) = predict_question(&[0.5, 0.5], &shares, 1);
        assert!(close4(
            choice,
            [0.25, 0.25 + 1.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0]
        ));
        assert!(close(choice.iter().sum(), 1.0));
    }

    #[test]
    fn confidence_runs_from_one_when_guessing_to_five_when_certain() {
        assert_eq!(confidence(0.25), 1);
        assert_eq!(confidence(1.0), 5);
        assert_eq!(confidence(0.0), 1);
        // Linear between: ½ → 1 + round(4/3) = 2, ⅝ → 1 + 2 = 3, ¾ → 1 + round(8/3) = 4.
        assert_eq!(confidence(0.5), 2);
        assert_eq!(confidence(0.625), 3);
        assert_eq!(confidence(0.75), 4);
        // Halves round up: q = 11/32 gives 4(q − ¼)/¾ = ½ exactly.
        assert_eq!(confidence(11.0 / 32.0), 2);
        let mut last = 0;
        for k in 0..=100 {
            let c = confidence(k as f64 / 100.0);
            assert!((1..=5).contains(&c) && c >= last);
            last = c;
        }
    }

    #[test]
    fn unknown_environments_and_bad_correct_indices_are_refused() {
        let t = table();
        let q = |correct| TestQuestion {
            environment_id: EnvId(100),
            options: [0, 1, 2, 0].map(HypIndex),
            correct,
        };
        let e = pilot_with_shares(
            &t,
            &[UserModel::Exact],
            &[PilotCondition {
                condition: Condition::Exact,
                training: vec![EnvId(10), EnvId(30)],
            }],
            &[q(0)],
            &[question_a()],
        )
        .unwrap_err();
        assert_eq!(e, PilotError::UnknownEnvironment(EnvId(30)));
        let e =
            pilot_with_shares(&t, &[UserModel::Exact], &[], &[q(4)], &[question_a()]).unwrap_err();
        assert!(e.to_string().contains("correct option 4"), "{e}");
    }
}
