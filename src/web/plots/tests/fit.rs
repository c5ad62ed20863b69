//! The user models' fit (ΔAIC) and the recovery matrix.

use super::*;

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
