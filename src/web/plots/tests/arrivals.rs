//! Arrivals and completions over time: the axis unit and the steps.

use super::super::arrivals::{steps, utc};
use super::*;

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
