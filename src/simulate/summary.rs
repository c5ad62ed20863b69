//! What a simulation run reports: per participant how far they got, every
//! acknowledged answer, request latencies, errors by kind; printed as a
//! table or as JSON.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::quantile::quantile;

/// An answer the server acknowledged: it answered the POST with a redirect
/// to the participant's next step. One JSON line of `--record`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ack {
    pub token: String,
    /// consent | instructions | training | test | control | demographics
    pub step: String,
    /// The position within training or test; 0 for the single steps.
    pub index: usize,
    /// The fields posted, without the nonce.
    pub fields: BTreeMap<String, String>,
}

/// How far one simulated participant got.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParticipantOutcome {
    /// 0-based number of the participant in this run.
    pub participant: usize,
    /// mturk | prolific | direct
    pub entry: &'static str,
    /// The session token (None if never admitted).
    pub token: Option<String>,
    /// The last step seen: one of [`Ack::step`]'s names, or done, refused,
    /// not entered, not started.
    pub final_step: String,
    /// The position of the last step within training or test.
    pub final_index: usize,
    pub completion_code: Option<String>,
    /// The refusal page's message, when turned away on entry.
    pub refusal: Option<String>,
    /// Why the participant stopped early, if it did.
    pub stopped: Option<String>,
    pub answers_acknowledged: usize,
}

impl ParticipantOutcome {
    pub fn new(participant: usize, entry: &'static str) -> ParticipantOutcome {
        ParticipantOutcome {
            participant,
            entry,
            token: None,
            final_step: "not started".into(),
            final_index: 0,
            completion_code: None,
            refusal: None,
            stopped: None,
            answers_acknowledged: 0,
        }
    }

    pub fn completed(&self) -> bool {
        self.final_step == "done"
    }

    pub fn refused(&self) -> bool {
        self.refusal.is_some()
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Latency {
    /// Requests that got a response (any status).
    pub requests: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Latency {
    /// The percentiles of `ms` ([`quantile`]: type 7, linear between
    /// order statistics).
    pub fn of(mut ms: Vec<f64>) -> Latency {
        if ms.is_empty() {
            return Latency::default();
        }
        ms.sort_by(f64::total_cmp);
        Latency {
            requests: ms.len(),
            p50_ms: quantile(&ms, 0.50),
            p99_ms: quantile(&ms, 0.99),
            max_ms: ms[ms.len() - 1],
        }
    }
}

/// For a model-based run: how the acknowledged test answers compare with
/// what the pilot predicts for exactly the questions answered.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LearnerCheck {
    pub test_answers: usize,
    pub correct: usize,
    /// Σ P(correct) over those answers, from the pilot.
    pub expected_correct: f64,
    /// Answers that took an option the pilot gives probability 0.
    pub impossible: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub url: String,
    pub run_id: String,
    /// random, or a user model's name.
    pub model: String,
    pub seed: u64,
    /// Participants asked for.
    pub requested: usize,
    pub completed: usize,
    /// Turned away on entry (a repeat worker, a full or paused study).
    pub refused: usize,
    /// Neither completed nor refused (stopped by --max-seconds, gave up
    /// after the retry budget, or never started).
    pub unfinished: usize,
    pub answers_acknowledged: usize,
    /// Answers posted whose response never arrived (they may or may not be
    /// stored; never counted as acknowledged).
    pub answers_unconfirmed: usize,
    pub latency: Latency,
    /// Requests that failed, by kind (never a 429: see below).
    pub errors: BTreeMap<String, u64>,
    /// 429s of the per-address arrival limit, each waited out as its
    /// Retry-After said (all simulated participants come from one address;
    /// not errors).
    pub rate_limit_waits: u64,
    /// Refusals by the page's message.
    pub refusals: BTreeMap<String, usize>,
    pub elapsed_seconds: f64,
    /// Whether --max-seconds stopped the run.
    pub deadline_reached: bool,
    pub learner: Option<LearnerCheck>,
    pub participants: Vec<ParticipantOutcome>,
    /// Every acknowledged answer (in `--record`, not in `--json`).
    #[serde(skip)]
    pub acknowledged: Vec<Ack>,
}

impl Summary {
    /// The human-readable table.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "simulated participants   {:>7}   ({} model, seed {}, run {}, {})",
            self.requested, self.model, self.seed, self.run_id, self.url
        );
        let _ = writeln!(s, "  completed              {:>7}", self.completed);
        let _ = writeln!(s, "  refused                {:>7}", self.refused);
        for (message, n) in &self.refusals {
            let _ = writeln!(s, "    {n:>5} × {message}");
        }
        let _ = writeln!(s, "  unfinished             {:>7}", self.unfinished);
        let _ = writeln!(
            s,
            "answers stored (acked)   {:>7}",
            self.answers_acknowledged
        );
        if self.answers_unconfirmed > 0 {
            let _ = writeln!(
                s,
                "answers unconfirmed      {:>7}   (posted, response lost)",
                self.answers_unconfirmed
            );
        }
        let l = &self.latency;
        let _ = writeln!(
            s,
            "requests                 {:>7}   latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
            l.requests, l.p50_ms, l.p99_ms, l.max_ms
        );
        if self.errors.is_empty() {
            let _ = writeln!(s, "errors                      none");
        } else {
            let _ = writeln!(s, "errors");
            for (kind, n) in &self.errors {
                let _ = writeln!(s, "  {kind:<22} {n:>7}");
            }
        }
        if self.rate_limit_waits > 0 {
            let _ = writeln!(
                s,
                "rate-limit waits         {:>7}   (429 from the arrival limit, waited out; not errors)",
                self.rate_limit_waits
            );
        }
        if let Some(c) = &self.learner {
            let _ = writeln!(
                s,
                "test answers correct     {:>7} of {} (pilot expects {:.1}; {} impossible)",
                c.correct, c.test_answers, c.expected_correct, c.impossible
            );
        }
        let _ = writeln!(
            s,
            "elapsed                  {:>7.1} s{}",
            self.elapsed_seconds,
            if self.deadline_reached {
                "   (stopped by --max-seconds)"
            } else {
                ""
            }
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate_between_order_statistics() {
        // numpy.quantile(range(1, 101), [0.5, 0.99]) = [50.5, 99.01].
        let l = Latency::of((1..=100).rev().map(f64::from).collect());
        assert_eq!((l.requests, l.max_ms), (100, 100.0));
        assert!((l.p50_ms - 50.5).abs() < 1e-12, "{l:?}");
        assert!((l.p99_ms - 99.01).abs() < 1e-12, "{l:?}");
        let one = Latency::of(vec![7.0]);
        assert_eq!((one.p50_ms, one.p99_ms), (7.0, 7.0));
        assert_eq!(Latency::of(vec![]), Latency::default());
    }
}
