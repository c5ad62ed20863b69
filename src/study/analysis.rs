//! The live analysis of the valid participants (paper §6.1–6.2, §7.2), for
//! one mode at a time. Pure: the web layer gathers the outcomes from the
//! store, this module computes, the page shows. Every statistic comes from
//! `study::stats`; a statistic that cannot be computed on the data so far
//! carries the reason instead of a number.
//!
//! Units: a participant's confidence score is the sum over their six
//! answers of ±confidence (points, −30…30); accuracy is their share of
//! correct answers (0…1); helpful environments are counts of training
//! examples (§6.2), signed.

use std::collections::BTreeMap;

use serde::Serialize;

use super::Condition;
use super::scoring::ParticipantScore;
use super::stats::{self, NotComputable};

/// One valid participant's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticipantOutcome {
    pub participant_id: i64,
    pub condition: Condition,
    pub score: ParticipantScore,
}

/// One answer of a valid participant.
#[derive(Debug, Clone, PartialEq)]
pub struct AnswerOutcome {
    pub condition: Condition,
    /// The question's index in the plan.
    pub question_index: usize,
    /// +confidence or −confidence (points, −5…5).
    pub confidence_score: i32,
    /// Paper §6.2 (None when the plan snapshot is unknown).
    pub helpful_environments: Option<i64>,
}

/// A statistic, or why it cannot be computed yet. In JSON the value
/// itself, or `{"not_computable": "<sentence>", "reason": "<name>", …}`
/// (the one form of [`NotComputable`], also inside the statistics).
#[derive(Debug, Clone, PartialEq)]
pub enum Computed<T> {
    Value(T),
    NotComputable { not_computable: NotComputable },
}

impl<T: Serialize> Serialize for Computed<T> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Computed::Value(v) => v.serialize(serializer),
            Computed::NotComputable { not_computable } => not_computable.serialize(serializer),
        }
    }
}

impl<T> Computed<T> {
    pub fn value(&self) -> Option<&T> {
        match self {
            Computed::Value(v) => Some(v),
            Computed::NotComputable { .. } => None,
        }
    }
    /// The sentence saying why it is not computable (None if it is).
    pub fn reason(&self) -> Option<String> {
        match self {
            Computed::Value(_) => None,
            Computed::NotComputable { not_computable } => Some(not_computable.to_string()),
        }
    }
}

impl<T> From<stats::Result<T>> for Computed<T> {
    fn from(r: stats::Result<T>) -> Self {
        match r {
            Ok(v) => Computed::Value(v),
            Err(not_computable) => Computed::NotComputable { not_computable },
        }
    }
}

/// A mean with its 95 % confidence interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeanWithInterval {
    pub mean: Computed<f64>,
    pub sd: Computed<f64>,
    pub ci95: Computed<stats::Interval>,
}

fn mean_with_interval(x: &[f64]) -> MeanWithInterval {
    match stats::summary(x) {
        Ok(s) => MeanWithInterval {
            mean: Computed::Value(s.mean),
            sd: s.sd.into(),
            ci95: s.ci95.into(),
        },
        Err(e) => MeanWithInterval {
            mean: Err(e.clone()).into(),
            sd: Err(e.clone()).into(),
            ci95: Err(e).into(),
        },
    }
}

/// A condition's valid participants summarised.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ConditionSummary {
    pub condition: Condition,
    pub n: usize,
    /// Confidence score (points, −30…30).
    pub score: MeanWithInterval,
    /// Accuracy (share correct, 0…1).
    pub accuracy: MeanWithInterval,
}

/// A two-way ANOVA with how its factors were coded.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TwoWay {
    pub factor_a: &'static str,
    pub levels_a: Vec<&'static str>,
    pub factor_b: &'static str,
    pub levels_b: Vec<&'static str>,
    /// `cells[i][j]`: the condition at level i of A and level j of B.
    pub cells: Vec<Vec<Option<Condition>>>,
    pub coding: &'static str,
    pub anova: Computed<stats::TwoWayAnova>,
}

/// One of the paper's pairwise comparisons.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PairComparison {
    pub a: Condition,
    pub b: Condition,
    /// Welch's t on the participants' confidence scores (difference a − b,
    /// points; Cohen's d with the pooled SD).
    pub welch: Computed<stats::WelchTest>,
    /// Holm-adjusted p over the comparisons that could be computed.
    pub p_holm: Option<f64>,
}

/// Pearson's r between helpful environments and confidence score.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HelpfulCorrelation {
    /// Over answers: (helpful environments, ±confidence).
    pub per_answer: Computed<stats::Pearson>,
    /// Over (condition, question) cells: their mean helpful environments
    /// (constant within a cell) and mean answer score.
    pub per_cell: Computed<stats::Pearson>,
    pub cells: Vec<HelpfulCell>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HelpfulCell {
    pub condition: Condition,
    pub question_index: usize,
    pub n: usize,
    pub helpful_environments: f64,
    /// Mean ±confidence of the cell's answers (points, −5…5).
    pub mean_score: f64,
}

/// The planner's inputs.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PlannerInput {
    /// Cohen's d to detect.
    pub effect_size: f64,
    pub alpha: f64,
    pub power: f64,
}

impl Default for PlannerInput {
    fn default() -> Self {
        PlannerInput {
            effect_size: 0.5,
            alpha: 0.05,
            power: 0.8,
        }
    }
}

/// n per condition for a two-sided two-sample t-test.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Planner {
    pub input: PlannerInput,
    pub sample_size: Computed<stats::SampleSize>,
    /// For each comparison: the effect observed so far (signed d, a − b)
    /// and the n per condition it would need at the same α and power.
    pub observed: Vec<ObservedEffect>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ObservedEffect {
    pub a: Condition,
    pub b: Condition,
    pub cohens_d: f64,
    pub sample_size: Computed<stats::SampleSize>,
}

/// The analysis of one mode's valid participants.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Analysis {
    pub participants: usize,
    pub answers: usize,
    pub conditions: Vec<ConditionSummary>,
    /// Study 1: distance × determinism over the noise conditions.
    pub study1_two_way: TwoWay,
    /// Study 1: one-way ANOVA on the confidence score over its seven conditions.
    pub study1_one_way: Computed<stats::OneWayAnova>,
    /// Study 2: coverage × model over random, det-euclid (noise*),
    /// coverage-random and coverage-noise.
    pub study2_two_way: TwoWay,
    pub comparisons: Vec<PairComparison>,
    pub helpful: HelpfulCorrelation,
    pub planner: Planner,
    pub caution: &'static str,
}

/// The note shown beside every p-value.
pub const PEEKING_CAUTION: &str = "These tests are recomputed as participants arrive. Looking at p-values while recruiting, and stopping when one is small, inflates the false-positive rate well above α: decide the sample size in advance (the planner below) and test once it is reached.";

/// The paper's pairwise comparisons (§7.2).
pub const COMPARISONS: [(Condition, Condition); 4] = [
    (Condition::DetEuclid, Condition::Exact),
    (Condition::DetEuclid, Condition::Random),
    (Condition::CoverageNoise, Condition::Random),
    (Condition::CoverageRandom, Condition::Random),
];

fn two_way(
    scores: &BTreeMap<Condition, Vec<f64>>,
    factor_a: &'static str,
    levels_a: Vec<&'static str>,
    factor_b: &'static str,
    levels_b: Vec<&'static str>,
    cells: Vec<Vec<Option<Condition>>>,
    coding: &'static str,
) -> TwoWay {
    let data: Vec<Vec<Vec<f64>>> = cells
        .iter()
        .map(|row| {
            row.iter()
                .map(|c| c.and_then(|c| scores.get(&c).cloned()).unwrap_or_default())
                .collect()
        })
        .collect();
    TwoWay {
        anova: stats::two_way_anova(&data).into(),
        factor_a,
        levels_a,
        factor_b,
        levels_b,
        cells,
        coding,
    }
}

/// Analyses the outcomes; `conditions` are listed in this order (the
/// active ones), others that have data after them.
pub fn analyse(
    conditions: &[Condition],
    participants: &[ParticipantOutcome],
    answers: &[AnswerOutcome],
    planner: PlannerInput,
) -> Analysis {
    let mut scores: BTreeMap<Condition, Vec<f64>> = BTreeMap::new();
    let mut accuracies: BTreeMap<Condition, Vec<f64>> = BTreeMap::new();
    for p in participants {
        scores
            .entry(p.condition)
            .or_default()
            .push(f64::from(p.score.total));
        if let Some(a) = p.score.accuracy() {
            accuracies.entry(p.condition).or_default().push(a);
        }
    }
    let mut order: Vec<Condition> = conditions.to_vec();
    for c in scores.keys() {
        if !order.contains(c) {
            order.push(*c);
        }
    }
    let empty = Vec::new();
    let summaries = order
        .iter()
        .map(|c| ConditionSummary {
            condition: *c,
            n: scores.get(c).map_or(0, Vec::len),
            score: mean_with_interval(scores.get(c).unwrap_or(&empty)),
            accuracy: mean_with_interval(accuracies.get(c).unwrap_or(&empty)),
        })
        .collect();

    use Condition::*;
    let study1_two_way = two_way(
        &scores,
        "distance",
        vec!["reward", "euclid", "strategy"],
        "determinism",
        vec!["deterministic", "probabilistic"],
        vec![
            vec![Some(DetReward), Some(ProbReward)],
            vec![Some(DetEuclid), Some(ProbEuclid)],
            vec![Some(Strategy), None],
        ],
        "The strategy-based models coincide for both effects, so the strategy condition is coded deterministic and the strategy × probabilistic cell is empty: the interaction then has 1 degree of freedom (reward/euclid × det/prob).",
    );
    let first: Vec<Vec<f64>> = Condition::ALL
        .iter()
        .filter(|c| c.in_first_study())
        .filter_map(|c| scores.get(c).cloned())
        .collect();
    let study1_one_way = if first.len() < 2 {
        Err(NotComputable::TooFewGroups { got: first.len() }).into()
    } else {
        stats::one_way_anova(&first).into()
    };
    let study2_two_way = two_way(
        &scores,
        "coverage",
        vec!["without", "with"],
        "model",
        vec!["random", "noise* (det-euclid)"],
        vec![
            vec![Some(Random), Some(DetEuclid)],
            vec![Some(CoverageRandom), Some(CoverageNoise)],
        ],
        "random and det-euclid (noise*) are the study's conditions without coverage; coverage-random and coverage-noise add coverage to each (paper §7).",
    );

    let welch: Vec<Computed<stats::WelchTest>> = COMPARISONS
        .iter()
        .map(|(a, b)| {
            stats::welch_t_test(
                scores.get(a).unwrap_or(&empty),
                scores.get(b).unwrap_or(&empty),
            )
            .into()
        })
        .collect();
    let raw_p: Vec<f64> = welch
        .iter()
        .filter_map(|w| w.value().map(|w| w.p))
        .collect();
    let mut holm = stats::holm(&raw_p).unwrap_or_default().into_iter();
    let comparisons: Vec<PairComparison> = COMPARISONS
        .iter()
        .zip(welch)
        .map(|(&(a, b), welch)| PairComparison {
            p_holm: welch.value().and_then(|_| holm.next()),
            a,
            b,
            welch,
        })
        .collect();

    let with_helpful: Vec<(f64, f64)> = answers
        .iter()
        .filter_map(|a| {
            a.helpful_environments
                .map(|h| (h as f64, f64::from(a.confidence_score)))
        })
        .collect();
    let (hx, hy): (Vec<f64>, Vec<f64>) = with_helpful.iter().copied().unzip();
    let mut cell_sums: BTreeMap<(Condition, usize), (usize, f64, f64)> = BTreeMap::new();
    for a in answers {
        if let Some(h) = a.helpful_environments {
            let e = cell_sums
                .entry((a.condition, a.question_index))
                .or_insert((0, 0.0, 0.0));
            e.0 += 1;
            e.1 += h as f64;
            e.2 += f64::from(a.confidence_score);
        }
    }
    let cells: Vec<HelpfulCell> = cell_sums
        .into_iter()
        .map(|((condition, question_index), (n, h, s))| HelpfulCell {
            condition,
            question_index,
            n,
            helpful_environments: h / n as f64,
            mean_score: s / n as f64,
        })
        .collect();
    let cx: Vec<f64> = cells.iter().map(|c| c.helpful_environments).collect();
    let cy: Vec<f64> = cells.iter().map(|c| c.mean_score).collect();
    let helpful = HelpfulCorrelation {
        per_answer: stats::pearson(&hx, &hy).into(),
        per_cell: stats::pearson(&cx, &cy).into(),
        cells,
    };

    let observed = comparisons
        .iter()
        .filter_map(|c| {
            let d = c.welch.value()?.cohens_d;
            Some(ObservedEffect {
                a: c.a,
                b: c.b,
                cohens_d: d,
                // The two-sided test's n does not depend on the sign.
                sample_size: stats::sample_size(d, planner.alpha, planner.power).into(),
            })
        })
        .collect();
    let planner = Planner {
        sample_size: stats::sample_size(planner.effect_size, planner.alpha, planner.power).into(),
        input: planner,
        observed,
    };
    Analysis {
        participants: participants.len(),
        answers: answers.len(),
        conditions: summaries,
        study1_two_way,
        study1_one_way,
        study2_two_way,
        comparisons,
        helpful,
        planner,
        caution: PEEKING_CAUTION,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(id: i64, condition: Condition, scores: &[(bool, u8)]) -> ParticipantOutcome {
        ParticipantOutcome {
            participant_id: id,
            condition,
            score: ParticipantScore::of(scores.iter().copied()),
        }
    }

    #[test]
    fn conditions_are_summarised_and_empty_ones_say_why_not() {
        let ps = [
            outcome(1, Condition::Exact, &[(true, 5), (false, 1)]),
            outcome(2, Condition::Exact, &[(true, 3), (true, 3)]),
            outcome(3, Condition::Random, &[(false, 2), (false, 2)]),
        ];
        let a = analyse(
            &[Condition::Exact, Condition::Random, Condition::Strategy],
            &ps,
            &[],
            PlannerInput::default(),
        );
        let exact = &a.conditions[0];
        assert_eq!(exact.n, 2);
        assert_eq!(exact.score.mean.value(), Some(&5.0));
        assert!(exact.score.ci95.value().is_some());
        let random = &a.conditions[1];
        assert_eq!(random.n, 1);
        assert!(
            random.score.ci95.reason().is_some(),
            "n = 1 has no interval"
        );
        let strategy = &a.conditions[2];
        assert_eq!(strategy.n, 0);
        assert!(strategy.score.mean.reason().is_some());
        // Two groups of the first study, three participants: F(1, 1).
        let one_way = a.study1_one_way.value().unwrap();
        assert_eq!((one_way.df_between, one_way.df_within), (1, 1));
        // Too little data for the comparisons: reasons, not numbers.
        assert!(
            a.comparisons
                .iter()
                .all(|c| c.welch.reason().is_some() && c.p_holm.is_none())
        );
        assert!(a.planner.sample_size.value().is_some());
    }

    #[test]
    fn holm_adjusts_the_computable_comparisons_together() {
        let mut ps = Vec::new();
        let mut id = 0;
        for (c, base) in [
            (Condition::DetEuclid, 4),
            (Condition::Exact, 1),
            (Condition::Random, 0),
            (Condition::CoverageNoise, 3),
        ] {
            for k in 0..5u8 {
                id += 1;
                let conf = 1 + (k + base) % 5;
                ps.push(outcome(id, c, &[(true, conf), (k % 2 == 0, 2)]));
            }
        }
        let a = analyse(&Condition::ALL, &ps, &[], PlannerInput::default());
        let computed: Vec<&PairComparison> = a
            .comparisons
            .iter()
            .filter(|c| c.welch.value().is_some())
            .collect();
        assert_eq!(computed.len(), 3, "coverage-random has no participants");
        let raw: Vec<f64> = computed
            .iter()
            .map(|c| c.welch.value().unwrap().p)
            .collect();
        let holm = stats::holm(&raw).unwrap();
        for (c, h) in computed.iter().zip(holm) {
            assert_eq!(c.p_holm, Some(h));
            assert!(c.p_holm.unwrap() >= c.welch.value().unwrap().p);
        }
        assert_eq!(a.planner.observed.len(), 3);
    }

    /// Six answers whose confidence scores add up to `total` (one of the
    /// totals below).
    fn answers_totalling(total: i32) -> Vec<(bool, u8)> {
        let base = match total.abs() {
            30 => vec![(true, 5); 6],
            10 => vec![
                (true, 5),
                (true, 5),
                (true, 1),
                (false, 1),
                (true, 1),
                (false, 1),
            ],
            1 => vec![
                (true, 2),
                (false, 1),
                (true, 1),
                (false, 1),
                (true, 1),
                (false, 1),
            ],
            0 => vec![
                (true, 1),
                (false, 1),
                (true, 1),
                (false, 1),
                (true, 1),
                (false, 1),
            ],
            other => panic!("no answers for {other}"),
        };
        if total < 0 {
            base.into_iter().map(|(c, k)| (!c, k)).collect()
        } else {
            base
        }
    }

    /// The case: 13 valid participants whose condition means are
    /// 1/6 and 1/7. Their observed d is tiny; the planner sizes it when a
    /// study could reach it and says it is too small when not, at once
    /// either way (it used to search for minutes).
    #[test]
    fn observed_effects_of_nearly_equal_means_are_sized_or_reported_too_small() {
        for (spread, too_small) in [(10, false), (30, true)] {
            let det_euclid = [spread, -spread, spread, -spread, 1, 0];
            let exact = [spread, -spread, spread, -spread, 1, 0, 0];
            let mut ps = Vec::new();
            for (c, totals) in [
                (Condition::DetEuclid, &det_euclid[..]),
                (Condition::Exact, &exact[..]),
            ] {
                for &t in totals {
                    ps.push(outcome(ps.len() as i64, c, &answers_totalling(t)));
                }
            }
            let a = analyse(&Condition::ALL, &ps, &[], PlannerInput::default());
            let mean = |c: Condition| {
                let s = a.conditions.iter().find(|s| s.condition == c).unwrap();
                *s.score.mean.value().unwrap()
            };
            assert!((mean(Condition::Exact) - 1.0 / 7.0).abs() < 1e-15);
            assert!((mean(Condition::DetEuclid) - 1.0 / 6.0).abs() < 1e-15);
            let observed = &a.planner.observed[0];
            assert_eq!(
                (observed.a, observed.b),
                (Condition::DetEuclid, Condition::Exact)
            );
            // Signed: det-euclid's mean is the larger.
            assert!(
                observed.cohens_d > 0.0 && observed.cohens_d < 0.01,
                "{observed:?}"
            );
            match &observed.sample_size {
                Computed::Value(s) => {
                    assert!(!too_small, "{s:?}");
                    assert!(
                        s.n_per_group > 1_000_000 && s.achieved_power >= 0.8,
                        "{s:?}"
                    );
                }
                Computed::NotComputable { not_computable } => {
                    assert!(too_small, "{not_computable}");
                    assert!(
                        matches!(not_computable, NotComputable::EffectTooSmall { .. }),
                        "{not_computable:?}"
                    );
                }
            }
        }
    }

    /// Every statistic that cannot be computed, wherever it sits in the
    /// analysis (a summary's interval, an ANOVA term's test, a whole test),
    /// serialises as `{"not_computable": sentence, "reason": name, …}`;
    /// nothing as serde's `Ok`/`Err`.
    #[test]
    fn a_statistic_that_cannot_be_computed_has_one_json_form() {
        fn walk(v: &serde_json::Value, path: &str, seen: &mut usize) {
            match v {
                serde_json::Value::Object(m) => {
                    assert!(
                        !m.contains_key("Ok") && !m.contains_key("Err"),
                        "{path}: {v}"
                    );
                    if let Some(sentence) = m.get("not_computable") {
                        *seen += 1;
                        assert!(sentence.as_str().is_some_and(|s| !s.is_empty()), "{path}");
                        let reason = m["reason"].as_str().unwrap_or_else(|| panic!("{path}"));
                        assert!(
                            reason.chars().all(|c| c.is_ascii_lowercase() || c == '_'),
                            "{path}: {reason}"
                        );
                    } else {
                        assert!(!m.contains_key("reason"), "{path}: {v}");
                    }
                    for (k, v) in m {
                        walk(v, &format!("{path}.{k}"), seen);
                    }
                }
                serde_json::Value::Array(a) => {
                    for (i, v) in a.iter().enumerate() {
                        walk(v, &format!("{path}[{i}]"), seen);
                    }
                }
                _ => {}
            }
        }
        // One participant per cell but for the strategy condition: the
        // ANOVAs have terms without tests, means without intervals.
        let ps: Vec<ParticipantOutcome> = [
            (Condition::DetReward, 10),
            (Condition::ProbReward, -10),
            (Condition::DetEuclid, 30),
            (Condition::DetEuclid, 10),
            (Condition::ProbEuclid, 0),
            (Condition::Random, 1),
        ]
        .iter()
        .enumerate()
        .map(|(i, &(c, t))| outcome(i as i64, c, &answers_totalling(t)))
        .collect();
        let a = analyse(&Condition::ALL, &ps, &[], PlannerInput::default());
        let json = serde_json::to_value(&a).unwrap();
        let mut seen = 0;
        walk(&json, "analysis", &mut seen);
        assert!(seen >= 10, "only {seen} not computable");
        let det_reward = json["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["condition"] == "det-reward")
            .unwrap();
        let one = &det_reward["score"]["ci95"];
        assert_eq!(one["reason"], "too_few_observations", "{one}");
        assert_eq!(
            (one["needed"].as_u64(), one["got"].as_u64()),
            (Some(2), Some(1))
        );
    }

    #[test]
    fn helpful_environments_correlate_per_answer_and_per_cell() {
        let answers: Vec<AnswerOutcome> = (0..12)
            .map(|i| AnswerOutcome {
                condition: if i % 2 == 0 {
                    Condition::Exact
                } else {
                    Condition::Random
                },
                question_index: i % 3,
                confidence_score: (i as i32 % 5) - 2,
                helpful_environments: Some((i % 3) as i64 - 1),
            })
            .collect();
        let a = analyse(&Condition::ALL, &[], &answers, PlannerInput::default());
        assert_eq!(a.helpful.cells.len(), 6);
        let x: Vec<f64> = answers
            .iter()
            .map(|a| a.helpful_environments.unwrap() as f64)
            .collect();
        let y: Vec<f64> = answers
            .iter()
            .map(|a| f64::from(a.confidence_score))
            .collect();
        assert_eq!(
            a.helpful.per_answer.value(),
            stats::pearson(&x, &y).ok().as_ref()
        );
        assert!(a.helpful.per_cell.value().is_some());
    }
}
