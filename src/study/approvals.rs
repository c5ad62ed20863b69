//! Who is paid: the rule that turns what a participant did into what the
//! experimenter tells their platform (docs/admin.md, "Approving and
//! rejecting"). The server never tells a platform anything itself; the
//! export writes the decisions into the platforms' own file formats
//! (`web::admin::export::approvals`) for a person to check and send.
//!
//! - Completed, passed the control question, not excluded by hand: approve.
//! - Completed, failed the control question: on MTurk, reject, with a
//!   reason the worker can read; on Prolific, ask for a return, since
//!   Prolific's policy allows no rejection for a failed comprehension
//!   question.
//! - Excluded by hand: left for a person (the hand exclusion's reason is
//!   written for the experimenter, not the worker, and may be a fault of
//!   the study's rather than the worker's).
//! - Not completed: on MTurk not listed (only the completion page submits
//!   an assignment); on Prolific, ask for a return once the participant has
//!   been inactive past the in-progress cutoff, left for a person before.

use super::Status;
use super::journey::{CONTROL_CHOICES, CONTROL_CORRECT};

/// What the rule needs to know of a participant.
#[derive(Debug, Clone, PartialEq)]
pub struct Submission {
    pub status: Status,
    /// None before the control question was answered.
    pub control_passed: Option<bool>,
    /// The control answer's key (`CONTROL_CHOICES`).
    pub control_choice: Option<String>,
    pub excluded_by_hand: bool,
    /// In progress and inactive past the in-progress cutoff.
    pub expired: bool,
}

/// What to do with an MTurk assignment.
#[derive(Debug, Clone, PartialEq)]
pub enum MturkDecision {
    Approve,
    /// With the feedback the worker reads (MTurk's `RequesterFeedback`, at
    /// most 1,024 characters).
    Reject {
        feedback: String,
    },
    /// A person decides; `why` is for them.
    Review {
        why: String,
    },
}

impl MturkDecision {
    pub fn name(&self) -> &'static str {
        match self {
            MturkDecision::Approve => "approve",
            MturkDecision::Reject { .. } => "reject",
            MturkDecision::Review { .. } => "review",
        }
    }
}

/// What to do with a Prolific submission.
#[derive(Debug, Clone, PartialEq)]
pub enum ProlificAction {
    Approve,
    /// Ask the participant to return the submission, for this reason (the
    /// `request_return_reasons` of Prolific's API; Prolific writes the
    /// message around it).
    RequestReturn {
        reason: String,
    },
    Review {
        why: String,
    },
}

impl ProlificAction {
    pub fn name(&self) -> &'static str {
        match self {
            ProlificAction::Approve => "approve",
            ProlificAction::RequestReturn { .. } => "request_return",
            ProlificAction::Review { .. } => "review",
        }
    }
}

/// Prolific's own wording for an unfinished study (one of the reasons its
/// app offers).
pub const DID_NOT_FINISH: &str = "Didn't finish the study";

/// A completed participant without a control answer cannot happen through
/// the pages (the control question comes before the last step); should a
/// database hold one, a person looks.
const NO_CONTROL_ANSWER: &str =
    "completed without a recorded control answer: check the participant's page";

/// The label a participant saw for a control answer.
fn control_label(key: &str) -> &'static str {
    CONTROL_CHOICES
        .iter()
        .find(|(k, _)| *k == key)
        .map_or("(an answer this version no longer offers)", |(_, label)| {
            label
        })
}

fn correct_label() -> &'static str {
    control_label(CONTROL_CORRECT)
}

/// What a worker reads when the control question failed.
fn control_feedback(choice: Option<&str>) -> String {
    let chosen = choice.map_or("(no answer)", control_label);
    format!(
        "The question at the end asked for the self-driving car's two possible driving goals. You answered \"{chosen}\"; the instructions gave them as \"{}\". The study can only use the answers of participants who followed its instructions, so this assignment is rejected. If you think this is a mistake, please contact the requester.",
        correct_label()
    )
}

/// The MTurk decision for an assignment; None for one that was never
/// submitted (the participant did not reach the completion page, whose
/// form is the only way to submit).
pub fn mturk_decision(s: &Submission) -> Option<MturkDecision> {
    if s.status != Status::Completed {
        return None;
    }
    Some(if s.excluded_by_hand {
        MturkDecision::Review {
            why: "excluded by hand: approve or reject as the exclusion's reason warrants".into(),
        }
    } else {
        match s.control_passed {
            Some(true) => MturkDecision::Approve,
            Some(false) => MturkDecision::Reject {
                feedback: control_feedback(s.control_choice.as_deref()),
            },
            None => MturkDecision::Review {
                why: NO_CONTROL_ANSWER.into(),
            },
        }
    })
}

/// The Prolific action for a submission.
pub fn prolific_action(s: &Submission) -> ProlificAction {
    if s.excluded_by_hand {
        return ProlificAction::Review {
            why:
                "excluded by hand: approve, or ask for a return, as the exclusion's reason warrants"
                    .into(),
        };
    }
    match s.status {
        Status::Completed if s.control_passed == Some(true) => ProlificAction::Approve,
        Status::Completed if s.control_passed.is_none() => ProlificAction::Review {
            why: NO_CONTROL_ANSWER.into(),
        },
        Status::Completed => ProlificAction::RequestReturn {
            reason: format!(
                "The answer to the question about the car's two possible driving goals (\"{}\") was not the one the instructions gave, so the answers cannot be used",
                s.control_choice.as_deref().map_or("(no answer)", control_label)
            ),
        },
        Status::InProgress if s.expired => ProlificAction::RequestReturn {
            reason: DID_NOT_FINISH.into(),
        },
        Status::InProgress => ProlificAction::Review {
            why: "still taking part (active within the in-progress cutoff): decide once they finish or stop".into(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn done(passed: Option<bool>, choice: &str) -> Submission {
        Submission {
            status: Status::Completed,
            control_passed: passed,
            control_choice: Some(choice.into()),
            excluded_by_hand: false,
            expired: false,
        }
    }

    #[test]
    fn the_valid_are_approved_and_a_failed_control_is_rejected_on_mturk_returned_on_prolific() {
        let ok = done(Some(true), CONTROL_CORRECT);
        assert_eq!(mturk_decision(&ok), Some(MturkDecision::Approve));
        assert_eq!(prolific_action(&ok), ProlificAction::Approve);
        let failed = done(Some(false), "fast-or-slow");
        let Some(MturkDecision::Reject { feedback }) = mturk_decision(&failed) else {
            panic!("a failed control question is rejected on MTurk");
        };
        // The worker reads what they answered and what was right, within
        // MTurk's limit.
        assert!(feedback.contains("Drive as fast as possible, or as slowly as possible"));
        assert!(feedback.contains("Merge into the right lane, or drive forward"));
        assert!(feedback.chars().count() <= 1024);
        assert!(matches!(
            prolific_action(&failed),
            ProlificAction::RequestReturn { reason } if reason.contains("as fast as possible")
        ));
    }

    #[test]
    fn hand_exclusions_and_unfinished_participants_are_left_to_a_person_or_returned() {
        let mut excluded = done(Some(true), CONTROL_CORRECT);
        excluded.excluded_by_hand = true;
        assert_eq!(mturk_decision(&excluded).map(|d| d.name()), Some("review"));
        assert_eq!(prolific_action(&excluded).name(), "review");
        let mut active = Submission {
            status: Status::InProgress,
            control_passed: None,
            control_choice: None,
            excluded_by_hand: false,
            expired: false,
        };
        assert_eq!(mturk_decision(&active), None, "never submitted on MTurk");
        assert_eq!(prolific_action(&active).name(), "review");
        active.expired = true;
        assert_eq!(
            prolific_action(&active),
            ProlificAction::RequestReturn {
                reason: DID_NOT_FINISH.into()
            }
        );
    }
}
