//! The plots' tests: every SVG well formed, accessible and deterministic,
//! and each plot showing what it draws.
//!
//! Here the fixtures, the checks every plot passes and the shared
//! helpers; each plot's own tests are in `tests/` under its name.

mod arrivals;
mod confidence;
mod fit;
mod helpful;
mod strategy;

use super::draw::*;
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
