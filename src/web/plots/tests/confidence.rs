//! The confidence plot (Figs. 3–4): labels, axis, missing and cut intervals,
//! no overlapping text.

use super::*;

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
fn labels_are_escaped() {
    let svg = confidence_by_condition(&[cp("<b>&\"x\"", 1.0, None, 1)], RANGE);
    let texts = check_plot("escaped", &svg);
    assert!(shows(&texts, "<b>&\"x\""), "{texts:?}");
    assert!(!svg.contains("<b>"));
}
