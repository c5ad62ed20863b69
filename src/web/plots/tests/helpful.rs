//! The helpful environments against the scores: jitter, the cap per value,
//! markers and axes.

use super::super::helpful::{MAX_DOTS_PER_VALUE, jitter};
use super::*;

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
