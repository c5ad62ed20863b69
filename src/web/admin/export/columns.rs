//! Each export's columns, as its header and the codebook describe them:
//! one list per file, so the two cannot drift apart.

use serde::Serialize;

/// One column of an export, as the codebook describes it.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Column {
    pub name: &'static str,
    /// integer, number, boolean (0/1), text, time (RFC 3339 UTC), list
    /// (values separated by `;`).
    pub kind: &'static str,
    pub unit: &'static str,
    pub meaning: &'static str,
    pub allowed: &'static str,
}

const fn col(
    name: &'static str,
    kind: &'static str,
    unit: &'static str,
    meaning: &'static str,
    allowed: &'static str,
) -> Column {
    Column {
        name,
        kind,
        unit,
        meaning,
        allowed,
    }
}

/// The conditions, each with the learner its training sequence was chosen
/// for (paper §3, §5, §7; docs/teaching.md, User models).
const CONDITIONS: &str = "exact (chosen for a learner who keeps only the reward functions under which every example shown is exactly optimal: exact inverse reinforcement learning); \
det-reward (for a learner who keeps the reward functions whose own optimal trajectory is within τ of the example's reward, the deterministic reward-based model); \
det-euclid (for a learner who keeps the reward functions whose own optimal trajectory passes within τ of the example's positions, the deterministic Euclidean model: the paper's noise*, the model that fit people best); \
strategy (for a learner who keeps the reward functions whose optimal trajectory takes the example's strategy); \
prob-reward (for a learner who weighs each reward function by exp(−λ × its reward-based distance)); \
prob-euclid (for a learner who weighs each reward function by exp(−λ × its Euclidean distance)); \
random (8 random environments: the median under exact inference of 1,000 random sequences); \
coverage-random (one random environment of each of the eight strategies; the paper's second study); \
coverage-noise (noise*'s sequence with coverage added: one example of each strategy it does not yet show; the paper's second study)";
const STRATEGIES: &str = "merge_ahead; merge_behind; brake_follow; brake_pass; tailgate_speed_up; tailgate_yield; other_merge; other_forward; merge_abandoned (a merge that does not end in the right lane; see docs/model.md)";

pub const PARTICIPANT_COLUMNS: &[Column] = &[
    col(
        "participant_id",
        "integer",
        "",
        "The participant's id in this database",
        "1, 2, …",
    ),
    col(
        "worker_id_hash",
        "text",
        "",
        "HMAC-SHA-256 of the platform's worker id (pseudonymous; the key is kept outside the database); empty for direct links",
        "64 hex digits or empty",
    ),
    col(
        "platform",
        "text",
        "",
        "Where the participant came from",
        "mturk; prolific; direct",
    ),
    col(
        "mode",
        "text",
        "",
        "Pool counted apart: MTurk sandbox, live, or debug (direct links)",
        "sandbox; live; debug",
    ),
    col(
        "condition",
        "text",
        "",
        "Assigned condition: whose training sequence they saw",
        CONDITIONS,
    ),
    col(
        "status",
        "text",
        "",
        "Where the participant is",
        "in_progress; completed",
    ),
    col(
        "excluded",
        "boolean",
        "",
        "Excluded from analysis: failed the control question or excluded by hand",
        "0; 1",
    ),
    col(
        "exclusion",
        "text",
        "",
        "Why excluded",
        "none; control_failed; by_hand; control_failed+by_hand",
    ),
    col(
        "exclusion_reason",
        "text",
        "",
        "The experimenter's reason for a hand exclusion",
        "free text or empty",
    ),
    col(
        "control_answer",
        "text",
        "",
        "Answer to the control question (the two possible driving goals)",
        "follow-or-overtake; merge-or-forward; left-or-stop; fast-or-slow; empty if not reached",
    ),
    col(
        "control_passed",
        "boolean",
        "",
        "Whether the control answer is right (merge-or-forward)",
        "0; 1; empty if not reached",
    ),
    col(
        "age",
        "integer",
        "years",
        "Self-reported age",
        "18–120 or empty",
    ),
    col(
        "gender",
        "text",
        "",
        "Self-reported gender",
        "female; male; other; undisclosed; empty",
    ),
    col(
        "answered",
        "integer",
        "questions",
        "Test questions answered",
        "0–6",
    ),
    col(
        "correct",
        "integer",
        "questions",
        "Test questions answered correctly (chose θ*'s trajectory)",
        "0–6",
    ),
    col(
        "total_score",
        "integer",
        "points",
        "Sum of the answers' confidence scores (+confidence if correct, −confidence if wrong)",
        "−30…30",
    ),
    col(
        "accuracy",
        "number",
        "share",
        "correct / answered",
        "0…1 or empty",
    ),
    col("created_at", "time", "UTC", "Arrival", "RFC 3339"),
    col("last_active_at", "time", "UTC", "Last answer", "RFC 3339"),
    col(
        "completed_at",
        "time",
        "UTC",
        "Completion (the last answer)",
        "RFC 3339 or empty",
    ),
    col(
        "consent_seconds",
        "number",
        "s",
        "Time on the consent page (shown to answered)",
        "≥ 0 or empty",
    ),
    col(
        "instructions_seconds",
        "number",
        "s",
        "Time on the instructions",
        "≥ 0 or empty",
    ),
    col(
        "training_seconds",
        "number",
        "s",
        "Total time on the training examples",
        "≥ 0 or empty",
    ),
    col(
        "test_seconds",
        "number",
        "s",
        "Total time on the six test questions",
        "≥ 0 or empty",
    ),
    col(
        "control_seconds",
        "number",
        "s",
        "Time on the control question",
        "≥ 0 or empty",
    ),
    col(
        "demographics_seconds",
        "number",
        "s",
        "Time on the age and gender page",
        "≥ 0 or empty",
    ),
    col(
        "training_examples_seen",
        "integer",
        "examples",
        "Training examples completed",
        "0–10",
    ),
    col(
        "replays",
        "integer",
        "replays",
        "Replays of training scenes (counted by the page's script; 0 without JavaScript)",
        "≥ 0",
    ),
    col(
        "plan_id",
        "integer",
        "",
        "The plan snapshot they were served (study.json: plans)",
        "id or empty",
    ),
    col(
        "assignment_id",
        "text",
        "",
        "MTurk assignment id (for approving and paying)",
        "text or empty",
    ),
    col("hit_id", "text", "", "MTurk HIT id", "text or empty"),
    col(
        "prolific_study_id",
        "text",
        "",
        "Prolific STUDY_ID",
        "text or empty",
    ),
    col(
        "prolific_session_id",
        "text",
        "",
        "Prolific SESSION_ID (Prolific's submission id: for approving and paying)",
        "text or empty",
    ),
    col(
        "valid",
        "boolean",
        "",
        "In the analysis: completed, passed the control question, not excluded by hand",
        "0; 1",
    ),
    col(
        "expired",
        "boolean",
        "",
        "In progress but inactive for longer than the in-progress cutoff at the time of the export (returned or abandoned; the dashboard's expired)",
        "0; 1",
    ),
    col(
        "completion_code",
        "text",
        "",
        "The code shown on the participant's completion page (MTurk also receives it with the assignment); empty for Prolific, whose participants are shown the study's completion code and are found by prolific_session_id",
        "10 characters (A–Z without I and O, 2–9) or empty",
    ),
];

/// The columns responses.csv and training.csv share: whose row it is.
const PARTICIPANT_ID: Column = col(
    "participant_id",
    "integer",
    "",
    "participants.csv participant_id",
    "1, 2, …",
);
const MODE: Column = col(
    "mode",
    "text",
    "",
    "The participant's mode",
    "sandbox; live; debug",
);
const CONDITION: Column = col(
    "condition",
    "text",
    "",
    "The participant's condition",
    CONDITIONS,
);
const GOAL: Column = col(
    "goal",
    "text",
    "",
    "The environment's goal",
    "merge_right; forward",
);

pub const RESPONSE_COLUMNS: &[Column] = &[
    PARTICIPANT_ID,
    MODE,
    CONDITION,
    col(
        "valid",
        "boolean",
        "",
        "The participant completed, passed the control question and is not excluded",
        "0; 1",
    ),
    col(
        "position",
        "integer",
        "",
        "Position of the question as shown to this participant",
        "1–6",
    ),
    col(
        "question_index",
        "integer",
        "",
        "Index of the question in the plan (the same question for every participant)",
        "0–5",
    ),
    col(
        "environment_id",
        "integer",
        "",
        "Test environment (docs/model.md: ids)",
        "0–21215",
    ),
    GOAL,
    col(
        "theta_star_strategy",
        "text",
        "",
        "Strategy of θ*'s trajectory there (the right answer's)",
        STRATEGIES,
    ),
    col(
        "option_hypotheses",
        "list",
        "",
        "Hypothesis index (in Θ) of options A;B;C;D as shown",
        "4 indices",
    ),
    col(
        "option_strategies",
        "list",
        "",
        "Strategy of options A;B;C;D as shown",
        "4 strategies",
    ),
    col(
        "choice",
        "text",
        "",
        "The option chosen, as shown",
        "A; B; C; D",
    ),
    col(
        "chosen_hypothesis",
        "integer",
        "",
        "Hypothesis index of the chosen option",
        "index in Θ",
    ),
    col(
        "chosen_strategy",
        "text",
        "",
        "Strategy of the chosen option",
        STRATEGIES,
    ),
    col(
        "correct",
        "boolean",
        "",
        "The chosen option is θ*'s trajectory",
        "0; 1",
    ),
    col(
        "confidence",
        "integer",
        "points",
        "Self-reported confidence",
        "1–5",
    ),
    col(
        "confidence_score",
        "integer",
        "points",
        "+confidence if correct, −confidence if wrong (paper §6.1)",
        "−5…5",
    ),
    col(
        "helpful_environments",
        "integer",
        "examples",
        "Paper §6.2: training examples in the answer's strategy, or minus those in the other strategy of its class if none",
        "−10…10 or empty",
    ),
    col(
        "shown_at",
        "time",
        "UTC",
        "When the question was first shown",
        "RFC 3339",
    ),
    col(
        "answered_at",
        "time",
        "UTC",
        "When it was answered",
        "RFC 3339",
    ),
    col(
        "seconds_to_answer",
        "number",
        "s",
        "answered_at − shown_at",
        "≥ 0",
    ),
    col(
        "option_replays",
        "list",
        "replays",
        "Replays of options A;B;C;D as shown (counted by the page's script; empty without JavaScript)",
        "4 counts ≥ 0 or empty",
    ),
    col(
        "options_played",
        "list",
        "",
        "Whether options A;B;C;D were each played to their end before the answer (the page's script; empty without JavaScript, when every scene plays at load)",
        "4 of 0; 1 or empty",
    ),
    col(
        "correct_option",
        "text",
        "",
        "The option that was θ*'s trajectory, as shown to this participant (correct = 1 when choice is this)",
        "A; B; C; D",
    ),
];

pub const TRAINING_COLUMNS: &[Column] = &[
    PARTICIPANT_ID,
    MODE,
    CONDITION,
    col(
        "position",
        "integer",
        "",
        "Position in the condition's training sequence",
        "1–10",
    ),
    col(
        "environment_id",
        "integer",
        "",
        "Training environment",
        "0–21215",
    ),
    GOAL,
    col(
        "strategy",
        "text",
        "",
        "Strategy of θ*'s trajectory shown",
        STRATEGIES,
    ),
    col(
        "shown_at",
        "time",
        "UTC",
        "When the example was first shown",
        "RFC 3339",
    ),
    col(
        "finished_at",
        "time",
        "UTC",
        "When the participant went on",
        "RFC 3339",
    ),
    col(
        "seconds_on_page",
        "number",
        "s",
        "finished_at − shown_at",
        "≥ 0",
    ),
    col(
        "replays",
        "integer",
        "replays",
        "Replays of the scene (0 without JavaScript)",
        "≥ 0",
    ),
];

pub const CODEBOOK_COLUMNS: &[Column] = &[
    col(
        "file",
        "text",
        "",
        "The export the column belongs to",
        "participants.csv; responses.csv; training.csv; mturk-approvals.csv; prolific-approvals.csv",
    ),
    col("column", "text", "", "Column name (the file's header)", ""),
    col(
        "type",
        "text",
        "",
        "integer; number; boolean (0/1); text; time (RFC 3339, UTC); list (values separated by ;)",
        "",
    ),
    col("unit", "text", "", "Unit of the values, if any", ""),
    col("meaning", "text", "", "What the column holds", ""),
    col("allowed_values", "text", "", "The values it can take", ""),
];

/// `mturk-approvals.csv`: the requester site's batch-review columns first
/// (their names are MTurk's), then this study's.
pub const MTURK_APPROVAL_COLUMNS: &[Column] = &[
    col(
        "AssignmentId",
        "text",
        "",
        "MTurk assignment id of a participant who reached the completion page (participants.csv assignment_id)",
        "MTurk's id",
    ),
    col("HITId", "text", "", "MTurk HIT id", "MTurk's id"),
    col(
        "Approve",
        "text",
        "",
        "x: approve (the requester site's batch upload reads an x here)",
        "x or empty",
    ),
    col(
        "Reject",
        "text",
        "",
        "The feedback the worker reads when the assignment is rejected (MTurk's RequesterFeedback, at most 1,024 characters); empty: not rejected",
        "text or empty",
    ),
    col(
        "mode",
        "text",
        "",
        "live (www.mturk.com) or sandbox (workersandbox.mturk.com): where to send the decision",
        "live; sandbox",
    ),
    PARTICIPANT_ID,
    col(
        "decision",
        "text",
        "",
        "The rule's decision (docs/admin.md): approve (completed, passed the control question); reject (failed it); review (excluded by hand: yours to decide)",
        "approve; reject; review",
    ),
    col(
        "note",
        "text",
        "",
        "Why, for the experimenter (never sent to the worker)",
        "text or empty",
    ),
];

/// `prolific-approvals.csv`.
pub const PROLIFIC_APPROVAL_COLUMNS: &[Column] = &[
    col(
        "submission_id",
        "text",
        "",
        "Prolific's submission id (the SESSION_ID of the study link; participants.csv prolific_session_id)",
        "Prolific's id",
    ),
    col("study_id", "text", "", "Prolific STUDY_ID", "Prolific's id"),
    col(
        "action",
        "text",
        "",
        "The rule's action (docs/admin.md): approve (completed, passed the control question); request_return (failed it, or stopped and stayed away past the in-progress cutoff); review (excluded by hand, or still taking part: yours to decide)",
        "approve; request_return; review",
    ),
    col(
        "reason",
        "text",
        "",
        "For request_return: the reason sent with the request (Prolific's request_return_reasons)",
        "text or empty",
    ),
    PARTICIPANT_ID,
    col(
        "note",
        "text",
        "",
        "Why, for the experimenter (never sent to the participant)",
        "text or empty",
    ),
];

/// The approval files with their columns (in the bundle and `exemplar
/// export`, not served alone).
pub const APPROVAL_FILES: [(&str, &[Column]); 2] = [
    ("mturk-approvals.csv", MTURK_APPROVAL_COLUMNS),
    ("prolific-approvals.csv", PROLIFIC_APPROVAL_COLUMNS),
];

/// The three data files with their columns.
pub const FILES: [(&str, &[Column]); 3] = [
    ("participants.csv", PARTICIPANT_COLUMNS),
    ("responses.csv", RESPONSE_COLUMNS),
    ("training.csv", TRAINING_COLUMNS),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_is_described_once_per_file() {
        for (file, columns) in FILES.into_iter().chain(APPROVAL_FILES) {
            let mut names: Vec<&str> = columns.iter().map(|c| c.name).collect();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), columns.len(), "{file} repeats a column");
            assert!(
                columns
                    .iter()
                    .all(|c| !c.meaning.is_empty() && !c.kind.is_empty())
            );
        }
    }
}
