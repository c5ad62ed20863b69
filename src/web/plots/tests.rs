//! The plots' tests: every SVG well formed, accessible and deterministic,
//! and each plot showing what it draws.

use super::arrivals::{steps, utc};
use super::draw::*;
use super::helpful::{MAX_DOTS_PER_VALUE, jitter};
use super::*;

fn cp(label: &str, mean: f64, ci: Option<(f64, f64)>, n: usize) -> ConditionPoint {
    ConditionPoint {
        label: label.to_string(),
        mean,
        ci,
        n,
    }
}

const STRATEGIES: [&str; 8] = [
    "merge_ahead",
    "merge_behind",
    "brake_follow",
    "brake_pass",
    "tailgate_speed_up",
    "tailgate_yield",
    "other_merge",
    "other_forward",
];

fn conditions() -> Vec<ConditionPoint> {
    vec![
        cp("det-euclid", 14.3, Some((10.9, 17.7)), 25),
        cp("coverage-random", 8.9, Some((5.0, 12.8)), 29),
        cp("exact", -2.5, Some((-7.5, 2.5)), 24),
        cp("random", 6.0, None, 1),
        cp("prob-reward", 8.0, Some((3.9, 12.1)), 24),
        cp("prob-euclid", 12.2, Some((8.0, 16.4)), 22),
        cp("strategy", 11.0, Some((7.0, 15.0)), 23),
    ]
}

fn rows() -> Vec<StrategyRow> {
    vec![
        StrategyRow {
            label: "exact".to_string(),
            counts: vec![4, 0, 0, 0, 0, 0, 1, 1],
        },
        StrategyRow {
            label: "det-euclid".to_string(),
            counts: vec![1, 1, 1, 1, 1, 1, 0, 0],
        },
    ]
}

/// A participant's total over six questions.
const RANGE: (f64, f64) = (-30.0, 30.0);

const T0: i64 = 1_797_340_000_000;

/// Every plot with data, and every plot with none.
fn all_plots() -> Vec<(&'static str, String)> {
    let answers: Vec<(i64, i64)> = (0..60).map(|i| (i % 7 - 2, i % 11 - 5)).collect();
    vec![
        ("confidence", confidence_by_condition(&conditions(), RANGE)),
        ("strategy", strategy_grid(&rows(), &STRATEGIES)),
        (
            "helpful",
            helpful_vs_score(&answers, &[(1.5, 2.0), (-0.5, -1.25)]),
        ),
        (
            "arrivals",
            arrivals_over_time(&[T0, T0 + 60_000, T0 + 600_000], &[T0 + 900_000]),
        ),
        ("confidence empty", confidence_by_condition(&[], RANGE)),
        ("strategy empty", strategy_grid(&[], &STRATEGIES)),
        ("strategy no columns", strategy_grid(&rows(), &[])),
        ("helpful empty", helpful_vs_score(&[], &[])),
        ("arrivals empty", arrivals_over_time(&[], &[])),
        ("fit", model_fit(&deltas(), 200, "All conditions pooled.")),
        ("recovery", recovery_matrix(&matrix())),
        ("fit empty", model_fit(&[], 0, "")),
        (
            "recovery empty",
            recovery_matrix(&RecoveryMatrix::default()),
        ),
    ]
}

const FITTED: [&str; 7] = [
    "exact",
    "det-reward",
    "det-euclid",
    "strategy",
    "prob-reward",
    "prob-euclid",
    "chance",
];

fn deltas() -> Vec<ModelDelta> {
    let values = [
        (34.2, Some((20.5, 51.0))),
        (3.1, Some((0.0, 9.8))),
        (0.0, Some((0.0, 2.4))),
        (12.0, None),
        (1.5, Some((0.0, 6.2))),
        (2.2, Some((0.4, 7.0))),
        (512.7, Some((430.1, 611.9))),
    ];
    FITTED
        .iter()
        .zip(values)
        .map(|(l, (d, ci))| ModelDelta {
            label: l.to_string(),
            delta_aic: d,
            ci95: ci,
            best: d == 0.0,
        })
        .collect()
}

fn matrix() -> RecoveryMatrix {
    RecoveryMatrix {
        generating: FITTED[..6].iter().map(|s| s.to_string()).collect(),
        winning: FITTED.iter().map(|s| s.to_string()).collect(),
        shares: (0..6)
            .map(|i| {
                let mut row = vec![0.0; 7];
                row[i] = 0.82;
                row[(i + 1) % 7] = 0.18;
                row
            })
            .collect(),
        participants_per_condition: 25,
        lapse: 0.1,
        studies: 50,
    }
}

/// Parses `svg` and checks what every plot must be: one `<svg>` root
/// usable inline and standalone, scalable, accessible, with no
/// non-finite number written anywhere.
fn check_plot(name: &str, svg: &str) -> Vec<String> {
    assert!(
        svg.starts_with("<svg "),
        "{name}: no XML prolog, <svg first"
    );
    assert!(!svg.contains("<?xml"), "{name}");
    assert!(!svg.contains("NaN"), "{name}: NaN in the output");
    let doc = roxmltree::Document::parse(svg)
        .unwrap_or_else(|e| panic!("{name}: not well-formed XML: {e}"));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg", "{name}");
    assert_eq!(
        root.tag_name().namespace(),
        Some("http://www.w3.org/2000/svg"),
        "{name}"
    );
    let view_box: Vec<f64> = root
        .attribute("viewBox")
        .unwrap_or_else(|| panic!("{name}: no viewBox"))
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(view_box.len(), 4, "{name}");
    assert!(view_box[2] > 0.0 && view_box[3] > 0.0, "{name}");
    assert_eq!(root.attribute("width"), None, "{name}: fixed width");
    assert_eq!(root.attribute("height"), None, "{name}: fixed height");
    assert_eq!(root.attribute("role"), Some("img"), "{name}");
    let label = root.attribute("aria-label").unwrap_or_default();
    assert!(!label.is_empty(), "{name}: no aria-label");
    let first = root.first_element_child().unwrap();
    assert_eq!(first.tag_name().name(), "title", "{name}");
    assert_eq!(first.text(), Some(label), "{name}");
    // Every number written is finite and of a sensible size.
    for node in doc.descendants().filter(|n| n.is_element()) {
        for attr in node.attributes() {
            assert!(!attr.value().contains("inf"), "{name}: {attr:?}");
        }
        for attr in ["x", "y", "cx", "cy", "x1", "x2", "y1", "y2"] {
            if let Some(v) = node.attribute(attr) {
                let v: f64 = v.parse().unwrap();
                assert!(v.is_finite() && v.abs() < 1e5, "{name}: {attr}={v}");
            }
        }
        if let Some(size) = node.attribute("font-size") {
            assert!(size.parse::<u32>().is_ok(), "{name}: font-size {size}");
        }
    }
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or_default().trim().to_string())
        .collect()
}

/// Whether some run of consecutive text lines reads `label` (long
/// labels are wrapped over lines).
fn shows(texts: &[String], label: &str) -> bool {
    (0..texts.len()).any(|i| {
        let mut joined = String::new();
        texts[i..].iter().any(|t| {
            joined.push_str(t);
            joined == label
        })
    })
}

#[test]
fn every_plot_is_one_well_formed_scalable_accessible_svg() {
    for (name, svg) in all_plots() {
        let texts = check_plot(name, &svg);
        assert!(!texts.is_empty(), "{name}: no text");
    }
}

#[test]
fn empty_input_gives_a_no_data_panel_with_the_title() {
    for (name, svg) in all_plots() {
        let texts = check_plot(name, &svg);
        let empty = name.contains("empty") || name.contains("no columns");
        assert_eq!(
            texts.iter().any(|t| t == "No data yet"),
            empty,
            "{name}: {texts:?}"
        );
        let title = match name.split(' ').next() {
            Some("confidence") => "Confidence score by condition",
            Some("strategy") => "Training examples per strategy",
            Some("helpful") => "Helpful environments and confidence score",
            Some("fit") => "User models fitted to the choices: ΔAIC",
            Some("recovery") if empty => "Model recovery",
            Some("recovery") => "Model recovery: 25 participants per condition, ε = 0.1",
            _ => "Arrivals and completions over time",
        };
        assert_eq!(texts.first().map(String::as_str), Some(title), "{name}");
    }
    let none = confidence_by_condition(&[cp("a", f64::NAN, None, 0)], RANGE);
    assert!(check_plot("only NaN", &none).contains(&"No data yet".to_string()));
}

#[test]
fn same_input_gives_identical_output() {
    for ((name, a), (_, b)) in all_plots().into_iter().zip(all_plots()) {
        assert!(a == b, "{name} differs between two renders");
    }
}

#[test]
fn confidence_plot_shows_every_label_its_n_and_its_mean() {
    let svg = confidence_by_condition(&conditions(), RANGE);
    let texts = check_plot("confidence", &svg);
    for p in conditions() {
        assert!(shows(&texts, &p.label), "{} missing in {texts:?}", p.label);
        assert!(texts.contains(&format!("n = {}", p.n)), "n of {}", p.label);
    }
    // A long label is wrapped, not cut.
    assert!(texts.contains(&"coverage-".to_string()), "{texts:?}");
    assert!(texts.contains(&"14.3".to_string()));
    assert!(texts.contains(&"\u{2212}2.5".to_string()), "{texts:?}");
    for t in [
        "Confidence score by condition",
        "Mean confidence score (points)",
        "Condition",
    ] {
        assert!(texts.contains(&t.to_string()), "{t}");
    }
    assert!(svg.contains("coverage-random: mean 8.9 points, 95 % CI 5 to 12.8, n = 29."));
}

#[test]
fn confidence_axis_fits_the_data_and_includes_zero() {
    let ticks = |points: &[ConditionPoint]| {
        check_plot("axis", &confidence_by_condition(points, RANGE))
            .into_iter()
            .filter_map(|t| t.replace('\u{2212}', "-").parse::<f64>().ok())
            .collect::<Vec<f64>>()
    };
    // Far from zero, small scale: zero is still on the axis.
    let high = ticks(&[cp("a", 20.0, Some((19.0, 21.0)), 5)]);
    assert!(high.contains(&0.0), "{high:?}");
    assert!(high.iter().all(|&t| (0.0..=25.0).contains(&t)), "{high:?}");
    // The axis follows the data, not the −30…30 of a total.
    let low = ticks(&[cp("a", -2.0, Some((-3.0, -1.0)), 5)]);
    assert!(low.contains(&0.0) && low.contains(&-3.0), "{low:?}");
    assert!(low.iter().all(|&t| (-4.0..=0.0).contains(&t)), "{low:?}");
}

#[test]
fn a_mean_without_interval_is_drawn_and_marked() {
    let svg = confidence_by_condition(
        &[
            cp("one", 3.0, None, 1),
            cp("open", 2.0, Some((f64::NEG_INFINITY, 4.0)), 9),
            cp("both", 1.0, Some((0.0, 2.0)), 9),
        ],
        RANGE,
    );
    let texts = check_plot("no ci", &svg);
    assert!(texts.contains(&"3.0".to_string()), "{texts:?}");
    assert!(texts.contains(&"2.0".to_string()), "{texts:?}");
    assert_eq!(
        texts.iter().filter(|t| *t == "CI n/a").count(),
        2,
        "{texts:?}"
    );
    assert!(texts.contains(&"1.0".to_string()), "{texts:?}");
    // Two grey bars and one blue, each still drawn.
    assert_eq!(svg.matches("fill=\"#9B9B9B\"").count(), 2);
    assert_eq!(svg.matches("fill=\"#2F6FDE\"").count(), 1);
    assert!(svg.contains("one: mean 3 points, CI not computable, n = 1."));
}

#[test]
fn an_interval_past_the_possible_scores_is_drawn_to_them_and_marked() {
    let svg = confidence_by_condition(
        &[
            cp("wide", 26.0, Some((19.5, 32.5)), 2),
            cp("low", -27.0, Some((-41.0, -13.0)), 2),
            cp("inside", 3.0, Some((1.0, 5.0)), 9),
        ],
        RANGE,
    );
    let texts = check_plot("clipped", &svg);
    // The axis goes no further than the labels need: nothing past the
    // possible scores is drawn as data.
    let ticks: Vec<f64> = texts
        .iter()
        .filter_map(|t| t.replace('\u{2212}', "-").parse::<f64>().ok())
        .collect();
    assert!(ticks.iter().all(|t| t.abs() <= 40.0), "{ticks:?}");
    // Two cut ends, each a triangle, and the note says so.
    assert_eq!(svg.matches("<polygon").count(), 2, "{svg}");
    assert!(
        texts
            .iter()
            .any(|t| t.contains("drawn within the possible scores, −30 to 30")),
        "{texts:?}"
    );
    assert!(svg.contains(
        "wide: mean 26 points, 95 % CI 19.5 to 32.5 (drawn to 30, the highest possible)"
    ));
    assert!(svg.contains(
        "low: mean −27 points, 95 % CI −41 to −13 (drawn from −30, the lowest possible)"
    ));
    assert!(svg.contains("inside: mean 3 points, 95 % CI 1 to 5, n = 9."));
    let unclipped = confidence_by_condition(&conditions(), RANGE);
    assert!(!unclipped.contains("<polygon") && !unclipped.contains("possible scores"));
}

/// The box a `<text>` of the SVG covers (x0, y0, x1, y1), from its
/// anchor, its font size and its length (`CHAR_EM` per character).
fn text_box(node: roxmltree::Node) -> Option<(f64, f64, f64, f64)> {
    if node.attribute("transform").is_some() {
        return None; // the rotated axis title, alone at the left edge
    }
    let text = node.text()?.trim();
    let x: f64 = node.attribute("x")?.parse().ok()?;
    let y: f64 = node.attribute("y")?.parse().ok()?;
    let size: f64 = node.attribute("font-size")?.parse().ok()?;
    let width = text.chars().count() as f64 * size * CHAR_EM;
    let x0 = match node.attribute("text-anchor") {
        Some("middle") => x - width / 2.0,
        Some("end") => x - width,
        _ => x,
    };
    let y0 = match node.attribute("dy") {
        Some("0.76em") => y,
        Some("0.5ex") => y - size / 2.0,
        _ => y - size,
    };
    Some((x0, y0, x0 + width, y0 + size))
}

/// Pairs of texts of `svg` whose boxes overlap (by more than a pixel).
fn overlapping_texts(svg: &str) -> Vec<(String, String)> {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let boxes: Vec<(String, (f64, f64, f64, f64))> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| Some((n.text()?.trim().to_string(), text_box(n)?)))
        .filter(|(t, _)| !t.is_empty())
        .collect();
    let mut out = Vec::new();
    for (i, (a, ba)) in boxes.iter().enumerate() {
        for (b, bb) in &boxes[i + 1..] {
            let w = ba.2.min(bb.2) - ba.0.max(bb.0);
            let h = ba.3.min(bb.3) - ba.1.max(bb.1);
            if w > 1.0 && h > 1.0 {
                out.push((a.clone(), b.clone()));
            }
        }
    }
    out
}

#[test]
fn no_two_labels_of_the_confidence_plot_overlap() {
    let all = [
        "exact",
        "det-reward",
        "det-euclid",
        "strategy",
        "prob-reward",
        "prob-euclid",
        "random",
        "coverage-random",
        "coverage-noise",
    ];
    // The nine conditions with the widest labels: long names, means at
    // both ends (next to the condition names and the title), intervals
    // missing and cut, in every mix of neighbours.
    let cases: Vec<Vec<ConditionPoint>> = vec![
        all.iter()
            .enumerate()
            .map(|(i, c)| {
                let mean = if i % 2 == 0 { -29.5 } else { 29.5 };
                cp(
                    c,
                    mean,
                    (i % 3 != 0).then_some((mean - 9.0, mean + 9.0)),
                    100 + i,
                )
            })
            .collect(),
        all.iter().map(|c| cp(c, -12.35, None, 1)).collect(),
        all.iter()
            .enumerate()
            .map(|(i, c)| {
                cp(
                    c,
                    i as f64 - 4.0,
                    Some((i as f64 - 40.0, i as f64 + 30.0)),
                    2,
                )
            })
            .collect(),
        conditions(),
    ];
    for points in cases {
        let svg = confidence_by_condition(&points, RANGE);
        check_plot("labels", &svg);
        assert_eq!(
            overlapping_texts(&svg),
            Vec::<(String, String)>::new(),
            "{svg}"
        );
        // And every text is inside the picture.
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let height: f64 = doc
            .root_element()
            .attribute("viewBox")
            .unwrap()
            .split(' ')
            .nth(3)
            .unwrap()
            .parse()
            .unwrap();
        for n in doc.descendants().filter(|n| n.has_tag_name("text")) {
            if let Some((x0, y0, x1, y1)) = text_box(n) {
                assert!(
                    x0 >= 0.0 && x1 <= WIDTH as f64 && y0 >= 0.0 && y1 <= height,
                    "{:?} outside",
                    n.text()
                );
            }
        }
    }
}

#[test]
fn non_finite_values_are_skipped_and_never_written() {
    let svg = confidence_by_condition(
        &[
            cp("fine", 4.0, Some((2.0, 6.0)), 10),
            cp("nan", f64::NAN, Some((f64::NAN, 1.0)), 3),
            cp("huge", 1e300, None, 3),
        ],
        RANGE,
    );
    let texts = check_plot("nan confidence", &svg);
    assert!(texts.contains(&"no mean".to_string()));
    assert_eq!(texts.iter().filter(|t| *t == "no mean").count(), 2);
    assert!(shows(&texts, "nan") && shows(&texts, "huge"));
    let svg = helpful_vs_score(
        &[(1, 2)],
        &[(f64::NAN, 1.0), (2.0, f64::INFINITY), (1.0, 1.0)],
    );
    check_plot("nan helpful", &svg);
    assert_eq!(
        svg.matches("<polygon").count(),
        1 + 1,
        "one cell mean + legend"
    );
    let extreme = helpful_vs_score(&[(i64::MIN, 0), (i64::MAX, 5), (0, 1)], &[]);
    check_plot("extreme helpful", &extreme);
    let extreme = arrivals_over_time(&[i64::MIN, 0, i64::MAX], &[i64::MAX]);
    check_plot("extreme arrivals", &extreme);
}

#[test]
fn labels_are_escaped() {
    let svg = confidence_by_condition(&[cp("<b>&\"x\"", 1.0, None, 1)], RANGE);
    let texts = check_plot("escaped", &svg);
    assert!(shows(&texts, "<b>&\"x\""), "{texts:?}");
    assert!(!svg.contains("<b>"));
}

#[test]
fn strategy_grid_shows_every_label_and_count() {
    let svg = strategy_grid(&rows(), &STRATEGIES);
    let texts = check_plot("strategy", &svg);
    for s in STRATEGIES {
        assert!(shows(&texts, s), "{s} missing in {texts:?}");
    }
    for r in rows() {
        assert!(texts.contains(&r.label), "{}", r.label);
    }
    assert!(svg.contains("exact: merge_ahead 4, merge_behind 0,"));
    // 16 cells + the scale's 5 swatches: 0 ×(7 + 1), 1 ×(8 + 1), 4 ×(1 + 1).
    let count = |s: &str| texts.iter().filter(|t| *t == s).count();
    assert_eq!((count("0"), count("1"), count("4")), (8, 9, 2), "{texts:?}");
    // The darkest cell is the largest count.
    assert!(svg.contains("fill=\"#1D4FA8\""));
}

#[test]
fn strategy_grid_marks_missing_counts_and_ignores_extra_ones() {
    let rows = [
        StrategyRow {
            label: "short".to_string(),
            counts: vec![2],
        },
        StrategyRow {
            label: "long".to_string(),
            counts: vec![1, 0, 9],
        },
    ];
    let svg = strategy_grid(&rows, &["a", "b"]);
    let texts = check_plot("mismatch", &svg);
    assert_eq!(texts.iter().filter(|t| *t == "\u{2013}").count(), 1);
    assert!(!texts.contains(&"9".to_string()), "{texts:?}");
    assert!(svg.contains("short: a 2, b missing."));
}

#[test]
fn jitter_separates_identical_points_and_stays_near_them() {
    let svg = helpful_vs_score(&[(1, 2); 20], &[]);
    check_plot("jitter", &svg);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let centres: Vec<(String, String)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle") && n.attribute("r") == Some("3"))
        .map(|n| {
            (
                n.attribute("cx").unwrap().to_string(),
                n.attribute("cy").unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(centres.len(), 20);
    let mut distinct = centres.clone();
    distinct.sort();
    distinct.dedup();
    assert!(distinct.len() >= 18, "{centres:?}");
    let offsets: Vec<f64> = (0..10_000).map(|i| jitter(i, 0)).collect();
    assert!(offsets.iter().all(|o| (-1.0..1.0).contains(o)));
    let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
    assert!(mean.abs() < 0.05, "centred: {mean}");
    assert!(offsets.iter().any(|&o| o < -0.9) && offsets.iter().any(|&o| o > 0.9));
    assert_ne!(jitter(3, 0), jitter(3, 1), "x and y jitter differ");
}

#[test]
fn many_answers_at_one_value_are_capped_but_counted() {
    let mut answers = vec![(1, 2); MAX_DOTS_PER_VALUE + 50];
    answers.push((0, -1));
    let svg = helpful_vs_score(&answers, &[]);
    let texts = check_plot("capped", &svg);
    assert_eq!(
        svg.matches("<circle").count(),
        MAX_DOTS_PER_VALUE + 1 + 1,
        "capped value + the other + legend"
    );
    let legend = format!(
        "answer (n = {}, jittered, \u{2264} {MAX_DOTS_PER_VALUE} shown per value)",
        MAX_DOTS_PER_VALUE + 51
    );
    assert!(texts.contains(&legend), "{texts:?}");
}

#[test]
fn helpful_plot_has_both_markers_and_its_axes() {
    let svg = helpful_vs_score(&[(0, 3), (2, -4), (2, -4)], &[(1.0, 0.5)]);
    let texts = check_plot("helpful", &svg);
    assert_eq!(svg.matches("<circle").count(), 3 + 1, "answers + legend");
    assert_eq!(svg.matches("<polygon").count(), 1 + 1, "mean + legend");
    for t in [
        "Helpful environments of the answer (count)",
        "Confidence score of the answer (points)",
        "answer (n = 3, jittered)",
        "mean per condition × question (n = 1)",
    ] {
        assert!(texts.contains(&t.to_string()), "{t} in {texts:?}");
    }
    // The score axis is −5…5 whatever the data.
    assert!(texts.contains(&"5".to_string()) && texts.contains(&"\u{2212}5".to_string()));
}

#[test]
fn arrivals_axis_unit_follows_the_span() {
    let axis = |span_ms: i64| {
        check_plot("unit", &arrivals_over_time(&[T0, T0 + span_ms], &[]))
            .into_iter()
            .find(|t| t.starts_with("Time since"))
            .unwrap()
    };
    assert!(axis(30 * 60_000).ends_with("(minutes)"));
    assert!(axis(5 * 3_600_000).ends_with("(hours)"));
    assert!(axis(5 * 86_400_000).ends_with("(days)"));
    assert!(axis(0).ends_with("(minutes)"));
    assert_eq!(
        axis(1000),
        "Time since the first arrival, 2026-12-15 13:06 UTC (minutes)"
    );
    assert_eq!(utc(0), "1970-01-01 00:00");
    assert_eq!(utc(-60_000), "1969-12-31 23:59");
}

#[test]
fn arrivals_plot_counts_both_lines() {
    let svg = arrivals_over_time(&[T0 + 5, T0, T0 + 9], &[T0 + 50]);
    let texts = check_plot("arrivals", &svg);
    assert!(texts.contains(&"arrived (n = 3)".to_string()), "{texts:?}");
    assert!(texts.contains(&"completed (n = 1)".to_string()));
    assert!(texts.contains(&"Participants (cumulative count)".to_string()));
    // Each line: from the origin, a rise per event, on to the end.
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let lines: Vec<usize> = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .filter_map(|n| n.attribute("points"))
        .map(|p| p.split_whitespace().count())
        .filter(|&n| n > 2)
        .collect();
    assert_eq!(lines, [1 + 2 * 3 + 1, 1 + 2 + 1], "arrivals, completions");
}

#[test]
fn cumulative_steps_rise_to_the_total_and_stay_small() {
    let times: Vec<i64> = (0..10_000)
        .rev()
        .map(|i| T0 + i * 7_919 % 86_400_000)
        .collect();
    let span = 86_400_000i128;
    let line = steps(&times, T0, span, 3_600_000.0, 24.0);
    assert_eq!(line.last(), Some(&(24.0, 10_000.0)));
    assert!(
        line.windows(2)
            .all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1)
    );
    assert!(line.len() <= 2 * 2001 + 2, "{}", line.len());
    // Few events: one step each, at its time.
    let line = steps(&[T0 + 60_000, T0], T0, 60_000, 60_000.0, 1.0);
    assert_eq!(
        line,
        vec![
            (0.0, 0.0),
            (0.0, 0.0),
            (0.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (1.0, 2.0)
        ]
    );
}

#[test]
fn wrapped_lines_read_as_the_label() {
    assert_eq!(wrap("coverage-random", 10), ["coverage-", "random"]);
    assert_eq!(wrap("tailgate_speed_up", 10), ["tailgate_", "speed_up"]);
    assert_eq!(wrap("noise*", 10), ["noise*"]);
    for label in ["a b c d e f", "det-euclid", "x__y", "", "—long—label—"] {
        let lines = wrap(label, 4);
        assert_eq!(lines.concat().replace(' ', ""), label.replace(' ', ""));
    }
}

#[test]
fn tick_numbers_are_short_with_a_true_minus() {
    assert_eq!(number(0.0), "0");
    assert_eq!(number(-0.0001), "0");
    assert_eq!(number(-2.5), "\u{2212}2.5");
    assert_eq!(number(10.0), "10");
    assert_eq!(number(0.125), "0.13");
    assert_eq!(
        integer_ticks(-3, 9, 12),
        (-3..=9).map(f64::from).collect::<Vec<_>>()
    );
    assert_eq!(
        integer_ticks(0, 100, 12),
        (0..=100).step_by(10).map(f64::from).collect::<Vec<_>>()
    );
    assert!(integer_ticks(i64::MIN, i64::MAX, 12).len() <= 14);
}

#[test]
fn fit_plot_shows_every_model_its_delta_aic_and_interval() {
    let svg = model_fit(
        &deltas(),
        200,
        "All conditions pooled: 18 valid participants.",
    );
    let texts = check_plot("fit", &svg);
    for m in deltas() {
        assert!(texts.contains(&m.label), "{} missing in {texts:?}", m.label);
    }
    // The values' column: the point, then the interval.
    for t in [
        "0.0 [0.0, 2.4]",
        "512.7 [430.1, 611.9]",
        "12.0 no interval",
        "ΔAIC [95 % interval]",
        "95 % bootstrap interval (200 resamples)",
        "All conditions pooled: 18 valid participants.",
    ] {
        assert!(texts.contains(&t.to_string()), "{t} in {texts:?}");
    }
    assert!(svg.contains("det-euclid: ΔAIC 0.0, interval 0.0 to 2.4, best by AIC."));
    assert!(svg.contains("strategy: ΔAIC 12.0, no interval."));
    // One diamond for the best (and the legend's), a dot for each other
    // model (and the legend's); one bar with two caps per interval.
    assert_eq!(svg.matches("<polygon").count(), 1 + 1);
    assert_eq!(svg.matches("<circle").count(), 6 + 1);
    assert_eq!(overlapping_texts(&svg), Vec::<(String, String)>::new());
}

#[test]
fn fit_plot_axis_is_log_of_one_plus_delta_and_keeps_small_differences_apart() {
    let svg = model_fit(&deltas(), 200, "");
    let doc = roxmltree::Document::parse(&svg).unwrap();
    // The dots' x (dots are drawn in the models' order, best a diamond).
    let xs: Vec<f64> = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle") && n.attribute("r") == Some("5"))
        .map(|n| n.attribute("cx").unwrap().parse().unwrap())
        .collect();
    assert_eq!(xs.len(), 6, "{xs:?}");
    // exact 34.2, det-reward 3.1, strategy 12.0, prob-reward 1.5,
    // prob-euclid 2.2, chance 512.7: in log(1 + Δ), 1.5 and 3.1 lie far
    // apart although chance's 512.7 sets the axis.
    let (exact, det_reward, strategy, prob_reward, chance) = (xs[0], xs[1], xs[2], xs[3], xs[5]);
    assert!(
        prob_reward < det_reward && det_reward < strategy && strategy < exact && exact < chance
    );
    let span = chance - prob_reward;
    assert!((det_reward - prob_reward) / span > 0.08, "{xs:?}");
    let ticks: Vec<String> = check_plot("fit", &svg)
        .into_iter()
        .filter(|t| t.parse::<f64>().is_ok())
        .collect();
    assert!(
        ticks.starts_with(&[
            "0".to_string(),
            "1".to_string(),
            "2".to_string(),
            "5".to_string()
        ]),
        "{ticks:?}"
    );
    assert!(ticks.contains(&"500".to_string()), "{ticks:?}");
}

#[test]
fn fit_plot_skips_non_finite_values_and_clips_below_zero() {
    let mut d = deltas();
    d[0].delta_aic = f64::NAN;
    d[1].ci95 = Some((f64::NEG_INFINITY, 3.0));
    d[4].ci95 = Some((-1e-12, 2.0));
    let svg = model_fit(&d, 200, "");
    let texts = check_plot("fit nan", &svg);
    assert!(
        !texts.contains(&"exact".to_string()),
        "a NaN model is not drawn"
    );
    assert!(texts.contains(&"3.1 no interval".to_string()), "{texts:?}");
    assert!(texts.contains(&"1.5 [0.0, 2.0]".to_string()), "{texts:?}");
    let only_nan = model_fit(
        &[ModelDelta {
            label: "x".into(),
            delta_aic: f64::NAN,
            ci95: None,
            best: true,
        }],
        0,
        "",
    );
    assert!(check_plot("only nan", &only_nan).contains(&"No data yet".to_string()));
}

#[test]
fn recovery_matrix_writes_every_share_and_outlines_the_recovered_cells() {
    let svg = recovery_matrix(&matrix());
    let texts = check_plot("recovery", &svg);
    for m in FITTED {
        assert!(shows(&texts, m), "{m} missing in {texts:?}");
    }
    // 42 cells: 6 of 82 %, 6 of 18 %, 30 of 0 %; the scale's five swatches.
    let count = |s: &str| texts.iter().filter(|t| *t == s).count();
    assert_eq!(
        (count("82 %"), count("18 %"), count("0 %")),
        (6, 6, 30 + 1),
        "{texts:?}"
    );
    for t in ["25 %", "50 %", "75 %", "100 %"] {
        assert_eq!(count(t), 1, "{t}");
    }
    for t in [
        "Generating model",
        "Model winning by AIC",
        "Share of 50 simulated studies per row won by each model (smallest AIC)",
        "recovered",
    ] {
        assert!(texts.contains(&t.to_string()), "{t} in {texts:?}");
    }
    assert!(svg.contains(
        "Data from det-euclid: exact 0 %, det-reward 0 %, det-euclid 82 %, strategy 18 %,"
    ));
    assert!(svg.contains("50 simulated studies per generating model (rows), each with 25 participants per condition answering with lapse rate 0.1"));
    // The diagonal (generating = winning) outlined in gold, and the legend's.
    assert_eq!(svg.matches("stroke=\"#A88600\"").count(), 6 + 1, "{svg}");
    assert_eq!(overlapping_texts(&svg), Vec::<(String, String)>::new());
}

#[test]
fn recovery_matrix_marks_missing_and_non_finite_shares() {
    let m = RecoveryMatrix {
        generating: vec!["a".into(), "b".into()],
        winning: vec!["a".into(), "b".into()],
        shares: vec![vec![1.0], vec![f64::NAN, 0.5]],
        participants_per_condition: 3,
        lapse: 0.0,
        studies: 2,
    };
    let svg = recovery_matrix(&m);
    let texts = check_plot("recovery missing", &svg);
    assert_eq!(
        texts.iter().filter(|t| *t == "\u{2013}").count(),
        2,
        "{texts:?}"
    );
    assert!(svg.contains("Data from a: a 100 %, b missing. Data from b: a missing, b 50 %."));
    assert!(texts.contains(&"Model recovery: 3 participants per condition, ε = 0".to_string()));
}
