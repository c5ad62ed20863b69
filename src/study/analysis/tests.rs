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
