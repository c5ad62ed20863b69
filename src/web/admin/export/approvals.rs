//! The approval files: the decisions of `study::approvals` in the
//! platforms' own formats, for a person to check and send (the server sends
//! nothing to a platform).
//!
//! - `mturk-approvals.csv`: the requester site's batch-review columns
//!   (`AssignmentId`, `HITId`, `Approve` = `x`, `Reject` = the feedback the
//!   worker reads), then this study's (mode, participant, decision, note);
//! - `mturk-approvals.sh`: the same decisions as AWS CLI commands
//!   (`aws mturk approve-assignment` / `reject-assignment`);
//! - `prolific-approvals.csv`: every Prolific submission (= `SESSION_ID`)
//!   with its action (approve, request_return, review) and reason;
//! - `prolific-approve.json`: the body of Prolific's bulk approval,
//!   `POST /api/v1/submissions/bulk-approve/` (`{"submission_ids": [...]}`);
//! - `prolific-actions.sh`: that call and one `request-return` call per
//!   submission to return, with `curl`.
//!
//! Every participant of the export's mode is listed whatever the export's
//! `excluded` filter: paying people is not the analysis.

use std::fmt::Write as _;

use super::super::iso_time;
use super::columns::{MTURK_APPROVAL_COLUMNS, PROLIFIC_APPROVAL_COLUMNS};
use super::writer::neutralise;
use crate::store::{ApprovalRow, now_ms};
use crate::study::approvals::{
    MturkDecision, ProlificAction, Submission, mturk_decision, prolific_action,
};
use crate::study::{Mode, Platform, Status};

pub const MTURK_CSV: &str = "mturk-approvals.csv";
pub const MTURK_SCRIPT: &str = "mturk-approvals.sh";
pub const PROLIFIC_CSV: &str = "prolific-approvals.csv";
pub const PROLIFIC_APPROVE_JSON: &str = "prolific-approve.json";
pub const PROLIFIC_SCRIPT: &str = "prolific-actions.sh";

/// MTurk's requester API endpoints (it has one region).
const MTURK_LIVE: &str = "--region us-east-1";
const MTURK_SANDBOX: &str =
    "--region us-east-1 --endpoint-url https://mturk-requester-sandbox.us-east-1.amazonaws.com";
const PROLIFIC_API: &str = "https://api.prolific.com/api/v1";

/// What the files say about where they come from.
pub struct Provenance<'a> {
    pub study_id: &'a str,
    /// The export's mode (None: all).
    pub mode: Option<Mode>,
    /// Participants in progress last active before this are expired.
    pub expired_before_ms: i64,
}

fn submission(r: &ApprovalRow, expired_before_ms: i64) -> Submission {
    Submission {
        status: r.status,
        control_passed: r.control_passed,
        control_choice: r.control_choice.clone(),
        excluded_by_hand: r.exclusion_reason.is_some(),
        expired: r.status == Status::InProgress && r.last_active_at < expired_before_ms,
    }
}

/// A word for the shell, quoted.
fn sh(word: &str) -> String {
    format!("'{}'", word.replace('\'', r"'\''"))
}

fn csv_bytes(header: &[&str], rows: Vec<Vec<String>>) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)?;
    for row in rows {
        w.write_record(row)?;
    }
    Ok(w.into_inner()?)
}

/// The note for the experimenter of a decision left to them.
fn note(why: &str, r: &ApprovalRow) -> String {
    match &r.exclusion_reason {
        Some(reason) => neutralise(&format!("{why}; excluded because: {reason}")),
        None => why.to_string(),
    }
}

fn script_head(p: &Provenance, platform: &str, run: &str, rule: &str) -> String {
    let mut s = String::from("#!/bin/sh\n");
    let _ = writeln!(
        s,
        "# {platform} decisions of study {} ({}), written by exemplar {} at {}.",
        p.study_id,
        p.mode.map_or("all modes", |m| m.name()),
        env!("CARGO_PKG_VERSION"),
        iso_time(now_ms())
    );
    let _ = writeln!(
        s,
        "# Nothing has been sent to {platform}. Read this, change what you disagree"
    );
    let _ = writeln!(s, "# with, then run it: {run}");
    for line in rule.lines() {
        let _ = writeln!(s, "# {line}");
    }
    let _ = writeln!(
        s,
        "# Each command stands alone: one that fails (a submission already decided,\n# or never submitted) does not stop the others. The rule: docs/admin.md."
    );
    s
}

/// The MTurk files: the batch-review CSV and the AWS CLI script.
fn mturk(rows: &[ApprovalRow], p: &Provenance) -> anyhow::Result<[(&'static str, Vec<u8>); 2]> {
    let mut table = Vec::new();
    let mut script = script_head(
        p,
        "Mechanical Turk",
        "sh mturk-approvals.sh\n# with the requester account's AWS credentials (aws configure).",
        "Approved: completed and passed the control question. Rejected, with the\nfeedback the worker reads: failed it. Left to you (commented out):\nexcluded by hand; see mturk-approvals.csv for why.",
    );
    let _ = writeln!(script, "LIVE={}", sh(MTURK_LIVE));
    let _ = writeln!(script, "SANDBOX={}", sh(MTURK_SANDBOX));
    for r in rows.iter().filter(|r| r.platform == Platform::Mturk) {
        let (Some(assignment), Some(decision)) = (
            r.assignment_id.as_deref(),
            mturk_decision(&submission(r, p.expired_before_ms)),
        ) else {
            continue;
        };
        let hit = r.hit_id.clone().unwrap_or_default();
        let (approve, reject, why) = match &decision {
            MturkDecision::Approve => ("x".to_string(), String::new(), String::new()),
            MturkDecision::Reject { feedback } => (
                String::new(),
                feedback.clone(),
                "failed the control question".to_string(),
            ),
            MturkDecision::Review { why } => (String::new(), String::new(), note(why, r)),
        };
        table.push(vec![
            assignment.to_string(),
            hit,
            approve,
            reject.clone(),
            r.mode.to_string(),
            r.id.to_string(),
            decision.name().to_string(),
            why,
        ]);
        let endpoint = if r.mode == Mode::Sandbox {
            "$SANDBOX"
        } else {
            "$LIVE"
        };
        let id = sh(assignment);
        let _ = writeln!(script, "\n# participant {} ({})", r.id, r.mode);
        match &decision {
            MturkDecision::Approve => {
                let _ = writeln!(
                    script,
                    "aws mturk approve-assignment {endpoint} --assignment-id {id}"
                );
            }
            MturkDecision::Reject { feedback } => {
                let _ = writeln!(
                    script,
                    "aws mturk reject-assignment {endpoint} --assignment-id {id} --requester-feedback {}",
                    sh(feedback)
                );
            }
            MturkDecision::Review { .. } => {
                let _ = writeln!(
                    script,
                    "# yours to decide (mturk-approvals.csv says why):\n# aws mturk approve-assignment {endpoint} --assignment-id {id}\n# aws mturk reject-assignment {endpoint} --assignment-id {id} --requester-feedback '...'"
                );
            }
        }
    }
    let header: Vec<&str> = MTURK_APPROVAL_COLUMNS.iter().map(|c| c.name).collect();
    Ok([
        (MTURK_CSV, csv_bytes(&header, table)?),
        (MTURK_SCRIPT, script.into_bytes()),
    ])
}

/// The Prolific files: the CSV, the bulk approval's body and the script.
fn prolific(rows: &[ApprovalRow], p: &Provenance) -> anyhow::Result<[(&'static str, Vec<u8>); 3]> {
    let mut table = Vec::new();
    let mut approve = Vec::new();
    let mut returns = Vec::new();
    for r in rows.iter().filter(|r| r.platform == Platform::Prolific) {
        let Some(session) = r.prolific_session_id.as_deref() else {
            continue;
        };
        let action = prolific_action(&submission(r, p.expired_before_ms));
        let (reason, why) = match &action {
            ProlificAction::Approve => (String::new(), String::new()),
            ProlificAction::RequestReturn { reason } => (reason.clone(), String::new()),
            ProlificAction::Review { why } => (String::new(), note(why, r)),
        };
        match &action {
            ProlificAction::Approve => approve.push(session.to_string()),
            ProlificAction::RequestReturn { reason } => {
                returns.push((r.id, session.to_string(), reason.clone()))
            }
            ProlificAction::Review { .. } => {}
        }
        table.push(vec![
            session.to_string(),
            r.prolific_study_id.clone().unwrap_or_default(),
            action.name().to_string(),
            reason,
            r.id.to_string(),
            why,
        ]);
    }
    let body = serde_json::to_vec_pretty(&serde_json::json!({ "submission_ids": approve }))?;
    let mut script = script_head(
        p,
        "Prolific",
        "PROLIFIC_TOKEN=... sh prolific-actions.sh\n# with an API token of the researcher account (Prolific: Settings, API tokens).",
        "Approved: completed and passed the control question. Asked to return:\nfailed it (Prolific allows no rejection for a comprehension question), or\nstopped and stayed away past the in-progress cutoff. Left to you (not\nhere): excluded by hand, or still taking part; see prolific-approvals.csv.",
    );
    let _ = writeln!(
        script,
        ": \"${{PROLIFIC_TOKEN:?set PROLIFIC_TOKEN to an API token of the researcher account}}\""
    );
    let _ = writeln!(script, "API={PROLIFIC_API}");
    let _ = writeln!(script, "cd \"$(dirname \"$0\")\" || exit 1");
    if approve.is_empty() {
        let _ = writeln!(script, "\n# Nothing to approve.");
    } else {
        let _ = writeln!(
            script,
            "\n# Approve {} submissions at once (their ids: {PROLIFIC_APPROVE_JSON}).\ncurl -sS -X POST \"$API/submissions/bulk-approve/\" -H \"Authorization: Token $PROLIFIC_TOKEN\" -H 'Content-Type: application/json' --data @{PROLIFIC_APPROVE_JSON}\necho",
            approve.len()
        );
    }
    for (id, session, reason) in &returns {
        let request = serde_json::json!({ "request_return_reasons": [reason] }).to_string();
        let _ = writeln!(
            script,
            "\n# participant {id}: ask for a return\ncurl -sS -X POST \"$API/submissions/\"{}\"/request-return/\" -H \"Authorization: Token $PROLIFIC_TOKEN\" -H 'Content-Type: application/json' --data {}\necho",
            sh(session),
            sh(&request)
        );
    }
    let header: Vec<&str> = PROLIFIC_APPROVAL_COLUMNS.iter().map(|c| c.name).collect();
    Ok([
        (PROLIFIC_CSV, csv_bytes(&header, table)?),
        (PROLIFIC_APPROVE_JSON, body),
        (PROLIFIC_SCRIPT, script.into_bytes()),
    ])
}

/// Every approval file, (name, bytes), of these participants.
pub fn approval_files(
    rows: &[ApprovalRow],
    p: &Provenance,
) -> anyhow::Result<Vec<(&'static str, Vec<u8>)>> {
    let mut files = Vec::from(mturk(rows, p)?);
    files.extend(prolific(rows, p)?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_words_are_quoted_whatever_they_hold() {
        assert_eq!(sh("A1"), "'A1'");
        assert_eq!(sh("it's"), r"'it'\''s'");
        assert_eq!(sh("$(rm -rf /)"), "'$(rm -rf /)'");
    }
}
