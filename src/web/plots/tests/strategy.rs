//! The strategy grid (Fig. 2).

use super::*;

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
