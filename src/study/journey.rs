//! One participant's way through the study: the fixed order of steps, and
//! the per-participant orders of questions and options (derived from the
//! participant's seed, so a reload shows the same order and the data can be
//! re-derived).

use rand::seq::SliceRandom;

use crate::seeded::stream;

/// A step of the journey, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    Consent,
    Instructions,
    /// The k-th training example (0-based, selection order).
    Training(usize),
    /// The k-th test question as shown (0-based position, not the plan's index).
    Test(usize),
    Control,
    Demographics,
    Done,
}

impl Step {
    pub fn kind(self) -> StepKind {
        match self {
            Step::Consent => StepKind::Consent,
            Step::Instructions => StepKind::Instructions,
            Step::Training(_) => StepKind::Training,
            Step::Test(_) => StepKind::Test,
            Step::Control => StepKind::Control,
            Step::Demographics => StepKind::Demographics,
            Step::Done => StepKind::Done,
        }
    }
}

/// What a step is, without its position: the one table of the names stored
/// (`step_events.kind`) and reported (the admin API's `step`, serde under
/// the same names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StepKind {
    Consent,
    Instructions,
    Training,
    Test,
    Control,
    Demographics,
    Done,
}

impl StepKind {
    pub fn name(self) -> &'static str {
        match self {
            StepKind::Consent => "consent",
            StepKind::Instructions => "instructions",
            StepKind::Training => "training",
            StepKind::Test => "test",
            StepKind::Control => "control",
            StepKind::Demographics => "demographics",
            StepKind::Done => "done",
        }
    }
}

/// The shape of a journey: how many training examples and questions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Journey {
    pub training: usize,
    pub questions: usize,
}

impl Journey {
    /// The step with this number; numbers past the end are `Done`.
    pub fn step(&self, number: u32) -> Step {
        let n = number as usize;
        let t = self.training;
        let q = self.questions;
        match n {
            0 => Step::Consent,
            1 => Step::Instructions,
            n if n < 2 + t => Step::Training(n - 2),
            n if n < 2 + t + q => Step::Test(n - 2 - t),
            n if n == 2 + t + q => Step::Control,
            n if n == 3 + t + q => Step::Demographics,
            _ => Step::Done,
        }
    }

    /// The number of a step, None if the step does not exist in this journey.
    pub fn number(&self, step: Step) -> Option<u32> {
        let t = self.training;
        let q = self.questions;
        let n = match step {
            Step::Consent => 0,
            Step::Instructions => 1,
            Step::Training(k) if k < t => 2 + k,
            Step::Test(k) if k < q => 2 + t + k,
            Step::Control => 2 + t + q,
            Step::Demographics => 3 + t + q,
            Step::Done => 4 + t + q,
            _ => return None,
        };
        Some(n as u32)
    }

    pub fn done_number(&self) -> u32 {
        (4 + self.training + self.questions) as u32
    }

    /// The step with this number as a person reads it: "training 2 of 4",
    /// "test 6 of 6", "control", "done".
    pub fn describe(&self, number: u32) -> String {
        match self.step(number) {
            Step::Training(k) => format!("training {} of {}", k + 1, self.training),
            Step::Test(k) => format!("test {} of {}", k + 1, self.questions),
            step => step.kind().name().to_string(),
        }
    }
}

/// The control question's choices (key, label); paper §6.1 uses it to
/// filter out inattentive participants.
pub const CONTROL_CHOICES: [(&str, &str); 4] = [
    ("follow-or-overtake", "Follow the gray car, or overtake it"),
    (
        "merge-or-forward",
        "Merge into the right lane, or drive forward",
    ),
    (
        "left-or-stop",
        "Change to the left lane, or stop on the shoulder",
    ),
    (
        "fast-or-slow",
        "Drive as fast as possible, or as slowly as possible",
    ),
];
/// The key of the right answer to the control question.
pub const CONTROL_CORRECT: &str = "merge-or-forward";

/// Gender choices (key, label).
pub const GENDERS: [(&str, &str); 4] = [
    ("female", "Female"),
    ("male", "Male"),
    ("other", "Another gender"),
    ("undisclosed", "Prefer not to say"),
];

/// A participant's streams of their seed ([`crate::seeded`]): the question
/// order, and one per question for its options.
const QUESTION_ORDER_STREAM: u64 = 1;
const OPTION_ORDER_STREAMS: u64 = 100;

/// The order in which a participant sees the plan's questions.
pub fn question_order(seed: u64, questions: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..questions).collect();
    order.shuffle(&mut stream(seed, QUESTION_ORDER_STREAM));
    order
}

/// The order in which a participant sees the four options of the plan's
/// question `question`: `order[shown position] = canonical option index`.
pub fn option_order(seed: u64, question: usize) -> [usize; 4] {
    let mut order = [0, 1, 2, 3];
    order.shuffle(&mut stream(seed, OPTION_ORDER_STREAMS + question as u64));
    order
}

/// A participant's seed, derived from the study seed and their arrival
/// number, so that a study's every random choice is reproducible.
pub fn participant_seed(study_seed: u64, arrival: u64) -> u64 {
    let mut h = blake3::Hasher::new();
    h.update(b"exemplar participant seed");
    h.update(&study_seed.to_le_bytes());
    h.update(&arrival.to_le_bytes());
    let bytes = h.finalize();
    // 63 bits: fits SQLite's signed INTEGER.
    u64::from_le_bytes(bytes.as_bytes()[..8].try_into().expect("8 bytes")) >> 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_kind_is_serialized_and_read_back_as_its_name() {
        for kind in [
            StepKind::Consent,
            StepKind::Instructions,
            StepKind::Training,
            StepKind::Test,
            StepKind::Control,
            StepKind::Demographics,
            StepKind::Done,
        ] {
            let json = serde_json::to_string(&kind).unwrap();
            assert_eq!(json, format!("\"{}\"", kind.name()));
            assert_eq!(serde_json::from_str::<StepKind>(&json).unwrap(), kind);
        }
    }

    #[test]
    fn steps_run_consent_instructions_training_tests_control_demographics_done() {
        let j = Journey {
            training: 2,
            questions: 6,
        };
        let steps: Vec<Step> = (0..13).map(|n| j.step(n)).collect();
        assert_eq!(
            steps,
            vec![
                Step::Consent,
                Step::Instructions,
                Step::Training(0),
                Step::Training(1),
                Step::Test(0),
                Step::Test(1),
                Step::Test(2),
                Step::Test(3),
                Step::Test(4),
                Step::Test(5),
                Step::Control,
                Step::Demographics,
                Step::Done,
            ]
        );
        for n in 0..13 {
            assert_eq!(j.number(j.step(n)), Some(n));
        }
        assert_eq!(j.number(Step::Training(2)), None);
        assert_eq!(j.done_number(), 12);
        let names: Vec<String> = [0, 1, 3, 9, 10, 11, 12, 40].map(|n| j.describe(n)).into();
        assert_eq!(
            names,
            [
                "consent",
                "instructions",
                "training 2 of 2",
                "test 6 of 6",
                "control",
                "demographics",
                "done",
                "done"
            ]
        );
    }

    #[test]
    fn orders_are_permutations_fixed_by_the_seed() {
        let a = question_order(7, 6);
        assert_eq!(a, question_order(7, 6));
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, vec![0, 1, 2, 3, 4, 5]);
        let o = option_order(7, 3);
        assert_eq!(o, option_order(7, 3));
        let mut s = o;
        s.sort();
        assert_eq!(s, [0, 1, 2, 3]);
        // Different participants see different orders (over a few seeds).
        assert!((0..10).any(|s| question_order(s, 6) != a));
    }
}
