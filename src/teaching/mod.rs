//! Teaching (paper §3, §5, §6.1, §7): the user models of how people infer a
//! reward function from examples, greedy selection of the training sequence
//! of every study condition (with the τ/λ search and coverage), the random
//! baselines, the test questions, the relative evaluation of Table 2, and
//! the in-silico pilot (each model's predicted test performance).
//!
//! Pure: plain data in ([`crate::driving::library::Domain`], a
//! [`TeachingConfig`]), plain data out ([`TeachingPlan`]); every random draw
//! comes from the configuration's seed. The choices the paper leaves open
//! are documented in `docs/teaching.md`.
//!
//! Layout: [`distances`] reduces the domain to, per environment, the
//! distance of every hypothesis's optimum to the target's (θ*'s);
//! [`models`] turns distances into likelihoods and posteriors; [`engine`]
//! holds a model's belief and runs the greedy search on it; [`baselines`]
//! draws the random sequences; [`select`] builds the nine conditions'
//! sequences (with the τ/λ search); [`questions`] the six test questions;
//! [`evaluate`] Table 2 and Fig. 2; [`pilot`] the predicted test
//! performance of every (condition, model); [`ambiguity`] which scenes of
//! a plan the solver's rounding could decide.

pub mod ambiguity;
pub mod baselines;
pub mod discriminate;
pub mod distances;
pub mod engine;
pub mod evaluate;
pub mod models;
pub mod pilot;
pub mod questions;
pub mod select;

use std::fmt;
use std::str::FromStr;
use std::time::Instant;

use serde::Serialize;

use crate::driving::library::{Domain, EnvIndex};
use crate::driving::strategy::Strategy;
use crate::text_enum::text_enum;

pub use discriminate::Discrimination;
pub use distances::DistanceTable;
pub use engine::StopReason;
pub use evaluate::{Evaluation, evaluate};
pub use models::{Metric, ModelKind, UserModel};
pub use pilot::Pilot;
pub use questions::{SelectedQuestion, TestQuestion};
pub use select::ConditionSelection;

/// The nine conditions of the study (DESIGN §5), in the order of the
/// paper's Table 2 followed by its second study.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    Exact,
    DetReward,
    DetEuclid,
    Strategy,
    ProbReward,
    ProbEuclid,
    Random,
    CoverageRandom,
    CoverageNoise,
    /// Beyond the paper: greedy under the model (and τ/λ) that best fitted
    /// an earlier study's answers ([`TeachingConfig::fitted`]). Only in a
    /// plan made with a fit, so not one of [`Condition::ALL`].
    Fitted,
}

impl Condition {
    /// The paper's nine: [`Condition::EVERY`] but `fitted`.
    pub const ALL: [Condition; 9] = {
        let mut all = [Condition::Exact; 9];
        let mut i = 0;
        while i < 9 {
            all[i] = Condition::EVERY[i];
            i += 1;
        }
        all
    };

    /// Every condition a plan can hold: the nine, and `fitted`.
    pub const EVERY: [Condition; 10] = [
        Condition::Exact,
        Condition::DetReward,
        Condition::DetEuclid,
        Condition::Strategy,
        Condition::ProbReward,
        Condition::ProbEuclid,
        Condition::Random,
        Condition::CoverageRandom,
        Condition::CoverageNoise,
        Condition::Fitted,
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
            Condition::Fitted => "fitted",
        }
    }

    /// The user model whose posterior this condition's sequence maximises
    /// (None for the random baselines, and for `fitted`, whose model is
    /// the fit's: [`TeachingConfig::fitted`]).
    pub fn optimized_model(self) -> Option<ModelKind> {
        match self {
            Condition::Exact => Some(ModelKind::Exact),
            Condition::DetReward => Some(ModelKind::DetReward),
            Condition::DetEuclid | Condition::CoverageNoise => Some(ModelKind::DetEuclid),
            Condition::ProbReward => Some(ModelKind::ProbReward),
            Condition::ProbEuclid => Some(ModelKind::ProbEuclid),
            Condition::Strategy => Some(ModelKind::Strategy),
            Condition::Random | Condition::CoverageRandom | Condition::Fitted => None,
        }
    }

    /// The conditions of the paper's first study (Table 2's columns).
    pub fn in_first_study(self) -> bool {
        !matches!(
            self,
            Condition::CoverageRandom | Condition::CoverageNoise | Condition::Fitted
        )
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown condition {0:?}: expected one of exact, random, det-reward, det-euclid, prob-reward, prob-euclid, strategy, coverage-random, coverage-noise, fitted"
)]
pub struct UnknownCondition(pub String);

impl FromStr for Condition {
    type Err = UnknownCondition;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Condition::EVERY
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| UnknownCondition(s.to_string()))
    }
}

/// Every setting of the teaching computation. `Default` is the study's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeachingConfig {
    /// Seed of every random draw (random baselines, test questions).
    pub seed: u64,
    /// Coverage augmentation starts once the posterior's gain from the next
    /// greedy example would fall below ε (eq. 6). In (0, 1).
    pub epsilon: f64,
    /// A test question's wrong options are at least this reward-based
    /// distance below θ*'s trajectory, under θ*. Finite, ≥ 0.
    pub question_threshold: f64,
    /// Index in Θ of the reward function to teach; None = the domain's θ*.
    pub target: Option<usize>,
    /// Greedy selection stops after this many examples (paper: 10).
    pub max_examples: usize,
    /// Candidate values of τ and λ (paper: 10⁻⁵, …, 10⁵).
    pub parameter_grid: Vec<f64>,
    /// Least rise of P from the first example to the last for a τ or λ to
    /// qualify (paper: 0.1).
    pub min_rise: f64,
    /// Length of each random sequence (paper: 8).
    pub random_length: usize,
    /// Random sequences drawn for the random baseline (paper: 1,000).
    pub random_sequences: usize,
    /// How the six test questions are chosen (paper: at random).
    pub questions: QuestionRule,
    /// The model of the `fitted` condition, from a fit of an earlier
    /// study's answers (None: the plan has no `fitted` condition).
    pub fitted: Option<FittedModel>,
    /// δ of the margins ([`crate::driving::margins`]): a scene where the
    /// target's optimum beats every trajectory of another strategy by less,
    /// or a question with an option that is not its own hypothesis's best
    /// of the four by this, is ambiguous. Finite, > 0.
    pub margin: f64,
    /// Whether the selection avoids ambiguous scenes or only reports them.
    pub ambiguous: AmbiguousScenes,
}

text_enum! {
    /// What the selection does with ambiguous scenes ([`ambiguity`]).
    #[derive(Default)]
    AmbiguousScenes {
        /// Select as the paper does; `select` lists the plan's ambiguous
        /// scenes.
        #[default]
        Report = "report",
        /// Never a training example, coverage pick, random-baseline draw or
        /// test question in an ambiguous environment, and only questions
        /// whose every option is its own hypothesis's best by δ.
        Avoid = "avoid",
    }
}

/// The best-fitting user model of an earlier study, and where it came from
/// (recorded in the plan and its snapshot).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct FittedModel {
    pub model: UserModel,
    pub source: FitSource,
}

/// Where a fitted model came from: the fit file and what it fitted.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct FitSource {
    /// The file as given, and the BLAKE3 of its bytes (hex).
    pub file: String,
    pub file_blake3: String,
    pub study_id: String,
    pub mode: String,
    pub plan_id: Option<i64>,
    pub participants: usize,
    /// The model chosen is the pooled fit's best by this criterion.
    pub criterion: String,
    pub log_likelihood: f64,
    pub aic: f64,
    /// The lapse rate fitted with it (not used for teaching: the sequence
    /// is chosen for the learner, not the lapses).
    pub lapse: f64,
    /// The domain the fit was made on (the precompute cache key).
    pub domain_key: String,
}

text_enum! {
    /// How the test questions are chosen.
    #[derive(Default)]
    QuestionRule {
        /// Paper §6.1: a random eligible environment per strategy, random
        /// options ([`questions`]).
        #[default]
        Paper = "paper",
        /// The eligible questions that best tell the user models apart
        /// ([`discriminate`]).
        Discriminative = "discriminative",
    }
}

impl Default for TeachingConfig {
    fn default() -> Self {
        TeachingConfig {
            seed: 1,
            epsilon: 0.001,
            question_threshold: 0.01,
            target: None,
            max_examples: 10,
            parameter_grid: (-5..=5).map(|k| 10f64.powi(k)).collect(),
            min_rise: 0.1,
            random_length: 8,
            random_sequences: 1000,
            questions: QuestionRule::Paper,
            fitted: None,
            margin: crate::driving::margins::DEFAULT_MARGIN,
            ambiguous: AmbiguousScenes::Report,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("epsilon {0} is out of range: it must lie strictly between 0 and 1")]
    Epsilon(f64),
    #[error("question threshold {0} is invalid: it must be a finite number ≥ 0")]
    QuestionThreshold(f64),
    #[error("target hypothesis {index} is not in Θ, which has {len} hypotheses (0..{last})", last = len.saturating_sub(1))]
    TargetOutOfRange { index: usize, len: usize },
    #[error("max_examples must be at least 1")]
    MaxExamples,
    #[error("the τ/λ grid must hold at least one finite positive value, got {0:?}")]
    ParameterGrid(Vec<f64>),
    #[error("min_rise {0} is out of range: it must lie in [0, 1]")]
    MinRise(f64),
    #[error("the random baseline needs at least one sequence of at least one example")]
    RandomBaseline,
    #[error("the fitted model's parameter {0} is not a finite positive number")]
    FittedParameter(f64),
    #[error("the margin δ {0} is invalid: it must be a finite reward difference > 0")]
    Margin(f64),
}

impl TeachingConfig {
    /// Checks every field against a hypothesis space of `hypotheses` members.
    pub fn validate(&self, hypotheses: usize) -> Result<(), ConfigError> {
        if !(self.epsilon > 0.0 && self.epsilon < 1.0) {
            return Err(ConfigError::Epsilon(self.epsilon));
        }
        if !(self.question_threshold.is_finite() && self.question_threshold >= 0.0) {
            return Err(ConfigError::QuestionThreshold(self.question_threshold));
        }
        crate::driving::margins::check_margin(self.margin)
            .map_err(|_| ConfigError::Margin(self.margin))?;
        if let Some(index) = self.target
            && index >= hypotheses
        {
            return Err(ConfigError::TargetOutOfRange {
                index,
                len: hypotheses,
            });
        }
        if self.max_examples == 0 {
            return Err(ConfigError::MaxExamples);
        }
        if self.parameter_grid.is_empty()
            || self
                .parameter_grid
                .iter()
                .any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(ConfigError::ParameterGrid(self.parameter_grid.clone()));
        }
        if !(0.0..=1.0).contains(&self.min_rise) {
            return Err(ConfigError::MinRise(self.min_rise));
        }
        if self.random_length == 0 || self.random_sequences == 0 {
            return Err(ConfigError::RandomBaseline);
        }
        if let Some(v) = self.fitted.as_ref().and_then(|f| f.model.parameter())
            && !(v.is_finite() && v > 0.0)
        {
            return Err(ConfigError::FittedParameter(v));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeachingError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("the domain has no environments")]
    EmptyDomain,
    #[error(
        "no test environment for strategy {strategy}: every environment where the target takes it is used for training or lacks options at reward distance ≥ {threshold}"
    )]
    NoTestEnvironment {
        strategy: &'static str,
        threshold: f64,
    },
}

/// Wall-clock seconds of each phase (for reports; never asserted).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    pub distances: f64,
    pub selection: f64,
    pub questions: f64,
}

/// Everything teaching produces for a study.
#[derive(Debug, Clone, Serialize)]
pub struct TeachingPlan {
    pub config: TeachingConfig,
    /// Index in Θ of the taught reward function.
    pub target: usize,
    pub hypotheses: usize,
    pub environments: usize,
    /// Distinct distance profiles (environments grouped by identical
    /// distance vectors): the greedy search's real width.
    pub profiles: usize,
    /// The six user models with the τ/λ chosen by their conditions' searches.
    pub models: Vec<UserModel>,
    pub conditions: Vec<ConditionSelection>,
    pub questions: Vec<SelectedQuestion>,
    /// How well the questions tell the user models apart
    /// ([`discriminate::discrimination`]), whichever rule chose them.
    pub discrimination: discriminate::Discrimination,
    pub timings: Timings,
}

impl TeachingPlan {
    pub fn condition(&self, c: Condition) -> &ConditionSelection {
        self.conditions
            .iter()
            .find(|s| s.condition == c)
            .expect("every condition is selected")
    }

    pub fn model(&self, kind: ModelKind) -> &UserModel {
        self.models
            .iter()
            .find(|m| m.kind() == kind)
            .expect("every model is present")
    }
}

/// Selects every condition's sequence and the test questions.
pub fn plan(domain: &Domain, config: &TeachingConfig) -> Result<TeachingPlan, TeachingError> {
    config.validate(domain.hypotheses.len())?;
    if domain.env_ids.is_empty() {
        return Err(TeachingError::EmptyDomain);
    }
    let target = config.target.unwrap_or(domain.hypotheses.star);
    let t0 = Instant::now();
    let table = DistanceTable::for_teaching(domain, target, config);
    let distances = t0.elapsed().as_secs_f64();
    let mut plan = plan_with_table(domain, &table, config)?;
    plan.timings.distances = distances;
    Ok(plan)
}

/// [`plan`] on an already built distance table (whose target is the one
/// taught).
pub fn plan_with_table(
    domain: &Domain,
    table: &DistanceTable,
    config: &TeachingConfig,
) -> Result<TeachingPlan, TeachingError> {
    config.validate(table.hypotheses())?;
    if table.environments() == 0 {
        return Err(TeachingError::EmptyDomain);
    }
    let t1 = Instant::now();
    let (conditions, models) = select::select_all(table, config);
    let selection = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let training: Vec<EnvIndex> = conditions
        .iter()
        .flat_map(|c| c.environment_indices.iter().copied())
        .collect();
    let (questions, discrimination) = match config.questions {
        QuestionRule::Paper => {
            let questions = questions::select_questions(domain, table, &training, config)?;
            let d = discriminate::discrimination(domain, table, &conditions, &models, &questions);
            (questions, d)
        }
        QuestionRule::Discriminative => {
            discriminate::select_discriminative(domain, table, &conditions, &models, config)?
        }
    };
    let questions_s = t2.elapsed().as_secs_f64();
    Ok(TeachingPlan {
        config: config.clone(),
        target: table.target(),
        hypotheses: table.hypotheses(),
        environments: table.environments(),
        profiles: table.profiles(),
        models,
        conditions,
        questions,
        discrimination,
        timings: Timings {
            distances: 0.0,
            selection,
            questions: questions_s,
        },
    })
}

/// Teaching's streams of its seed ([`crate::seeded`]), one per use.
pub(crate) mod streams {
    pub const RANDOM_BASELINE: u64 = 1;
    pub const COVERAGE_RANDOM: u64 = 2;
    pub const QUESTIONS: u64 = 3;
    pub const DISCRIMINATIVE_QUESTIONS: u64 = 4;
}

/// The strategies an example sequence covers, as Fig. 2 counts them, in
/// [`Strategy::LABELS`] order (the eight strategies, then abandoned merges).
pub fn strategy_counts(table: &DistanceTable, environment_indices: &[EnvIndex]) -> [usize; 9] {
    let mut counts = [0; 9];
    for &i in environment_indices {
        counts[table.env_strategy(i).index()] += 1;
    }
    counts
}

/// Every label of [`strategy_counts`], for reports.
pub fn strategy_names() -> [&'static str; 9] {
    Strategy::LABELS.map(|s| s.name())
}

/// The small table the unit tests of teaching's modules share.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::distances::{DistanceTable, EnvDistances};
    use crate::driving::env::EnvId;
    use crate::driving::strategy::Strategy;

    /// Four hypotheses (θ0 = θ*), four environments: env 1 rules out θ1,
    /// env 2 rules out θ1 and θ2, env 3 rules out θ3, env 4 nothing.
    pub fn four_environments() -> DistanceTable {
        use Strategy::*;
        let e = |id, r: [f64; 4], s: Strategy| EnvDistances {
            env_id: EnvId(id),
            class: s.class(),
            reward: r.to_vec(),
            euclid: r.map(|v| 10.0 * v).to_vec(),
            strategy: vec![s; 4],
        };
        DistanceTable::from_environments(
            4,
            0,
            vec![
                e(1, [0.0, 1.0, 0.0, 0.0], MergeAhead),
                e(2, [0.0, 1.0, 1.0, 0.0], MergeBehind),
                e(3, [0.0, 0.0, 0.0, 1.0], BrakeFollow),
                e(4, [0.0, 0.0, 0.0, 0.0], OtherMerge),
            ],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condition_names_round_trip_and_unknown_names_are_named_in_the_error() {
        for c in Condition::EVERY {
            assert_eq!(c.name().parse::<Condition>().unwrap(), c);
        }
        // The paper's nine are every condition but the fitted one.
        assert_eq!(Condition::ALL[..], Condition::EVERY[..9]);
        assert_eq!(Condition::EVERY[9], Condition::Fitted);
        let e = "noise-star".parse::<Condition>().unwrap_err();
        assert!(e.to_string().contains("\"noise-star\""), "{e}");
    }

    #[test]
    fn config_validation_names_the_bad_value() {
        let ok = TeachingConfig::default();
        assert_eq!(ok.validate(81), Ok(()));
        let bad = TeachingConfig {
            epsilon: 1.5,
            ..ok.clone()
        };
        assert_eq!(bad.validate(81), Err(ConfigError::Epsilon(1.5)));
        let bad = TeachingConfig {
            epsilon: 0.0,
            ..ok.clone()
        };
        assert!(
            bad.validate(81)
                .unwrap_err()
                .to_string()
                .contains("epsilon 0")
        );
        let bad = TeachingConfig {
            target: Some(81),
            ..ok.clone()
        };
        assert_eq!(
            bad.validate(81).unwrap_err().to_string(),
            "target hypothesis 81 is not in Θ, which has 81 hypotheses (0..80)"
        );
        let bad = TeachingConfig {
            question_threshold: f64::NAN,
            ..ok.clone()
        };
        assert!(matches!(
            bad.validate(81),
            Err(ConfigError::QuestionThreshold(_))
        ));
        let bad = TeachingConfig {
            parameter_grid: vec![1.0, -1.0],
            ..ok
        };
        assert!(matches!(
            bad.validate(81),
            Err(ConfigError::ParameterGrid(_))
        ));
    }
}
