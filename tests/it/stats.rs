//! The live analysis' statistics against SciPy / statsmodels: the fixtures
//! of `tests/fixtures/stats/` (made by `make_fixtures.py` there).
//!
//! Tolerance: relative, |got − want| ≤ 1e-9 · |want|, for every statistic
//! and p-value however small (a reference value of exactly 0 would need
//! |got| ≤ 1e-12; none is). The one exception is the planner's noncentral t
//! itself, whose values below 1e-3 are checked to 1e-12 absolute: SciPy's
//! own values lose relative digits there (its upper tail is 1 − cdf), ours
//! do not. Degrees of freedom and counts must be equal. The planner's n is
//! checked to 1e-5 absolute against `solve_power`, where its own root
//! finder stops, and to 1e-10 relative against the exact roots of
//! statsmodels' t-test and F-test power functions.

use std::path::PathBuf;

use exemplar::study::stats::{self, NotComputable};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn fixture(name: &str) -> Vec<Value> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/stats")
        .join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let json: Value = serde_json::from_str(&text).expect("fixture is JSON");
    assert!(
        json["versions"]["scipy"].is_string(),
        "{name}: versions recorded"
    );
    let cases = json["cases"].as_array().expect("cases").clone();
    assert!(!cases.is_empty(), "{name}: no cases");
    cases
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

fn count(v: &Value, key: &str) -> usize {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key} missing in {v}")) as usize
}

/// Largest error seen, as a multiple of the tolerance, per statistic
/// family: printed so that `--nocapture` shows the margin.
struct Check {
    what: &'static str,
    worst: f64,
    compared: usize,
}

impl Check {
    fn new(what: &'static str) -> Self {
        Check {
            what,
            worst: 0.0,
            compared: 0,
        }
    }

    /// Relative 1e-9.
    fn close(&mut self, case: &str, key: &str, got: f64, want: f64) {
        let scale = if want == 0.0 { 1e-3 } else { want.abs() };
        self.within(case, key, got, want, scale);
    }

    /// Relative 1e-9 above 1e-3, absolute 1e-12 below.
    fn close_or_tiny(&mut self, case: &str, key: &str, got: f64, want: f64) {
        self.within(case, key, got, want, want.abs().max(1e-3));
    }

    fn within(&mut self, case: &str, key: &str, got: f64, want: f64, scale: f64) {
        assert!(got.is_finite(), "{}/{case}/{key}: got {got}", self.what);
        let err = (got - want).abs() / scale;
        assert!(
            err <= TOL,
            "{}/{case}/{key}: got {got:e}, want {want:e} (relative error {err:e})",
            self.what
        );
        self.worst = self.worst.max(err);
        self.compared += 1;
    }
}

impl Drop for Check {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            assert!(self.compared > 0, "{}: nothing compared", self.what);
            println!(
                "{}: {} values, worst scaled error {:.2e}",
                self.what, self.compared, self.worst
            );
        }
    }
}

fn name(case: &Value) -> &str {
    case["name"].as_str().expect("name")
}

fn refused(case: &Value) -> bool {
    case.get("not_computable").is_some()
}

#[test]
fn summary_matches_scipy_and_refuses_intervals_it_cannot_give() {
    let mut check = Check::new("summary");
    for case in fixture("summary") {
        let (n, x) = (name(&case), floats(&case["x"]));
        let want = &case["expected"];
        let s = stats::summary(&x).unwrap_or_else(|e| panic!("{n}: {e}"));
        assert_eq!(s.n, count(want, "n"), "{n}");
        check.close(n, "mean", s.mean, num(want, "mean"));
        if let Some(sd) = want.get("sd") {
            check.close(n, "sd", s.sd.clone().unwrap(), sd.as_f64().unwrap());
        } else {
            assert!(s.sd.is_err(), "{n}: sd of one value");
        }
        if refused(&case) {
            assert!(s.ci95.is_err(), "{n}: interval should be not computable");
        } else {
            let ci = s.ci95.unwrap();
            check.close(n, "ci_low", ci.lower, num(want, "ci_low"));
            check.close(n, "ci_high", ci.upper, num(want, "ci_high"));
        }
    }
}

#[test]
fn welch_matches_scipy_ttest_ind_unequal_var() {
    let mut check = Check::new("welch");
    for case in fixture("welch") {
        let n = name(&case);
        let (a, b) = (floats(&case["a"]), floats(&case["b"]));
        let got = stats::welch_t_test(&a, &b);
        if refused(&case) {
            assert!(got.is_err(), "{n}: should be not computable, got {got:?}");
            continue;
        }
        let w = got.unwrap_or_else(|e| panic!("{n}: {e}"));
        let want = &case["expected"];
        check.close(n, "t", w.t, num(want, "t"));
        check.close(n, "df", w.df, num(want, "df"));
        check.close(n, "p", w.p, num(want, "p"));
        check.close(
            n,
            "mean_difference",
            w.mean_difference,
            num(want, "mean_difference"),
        );
        check.close(n, "ci_low", w.ci95.lower, num(want, "ci_low"));
        check.close(n, "ci_high", w.ci95.upper, num(want, "ci_high"));
        check.close(n, "cohens_d", w.cohens_d, num(want, "cohens_d"));
    }
}

#[test]
fn holm_matches_statsmodels_multipletests() {
    let mut check = Check::new("holm");
    for case in fixture("holm") {
        let n = name(&case);
        let got = stats::holm(&floats(&case["p"])).unwrap();
        let want = floats(&case["expected"]["adjusted"]);
        assert_eq!(got.len(), want.len(), "{n}");
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            check.close(n, &format!("adjusted[{i}]"), *g, *w);
        }
    }
}

#[test]
fn one_way_anova_matches_scipy_f_oneway() {
    let mut check = Check::new("anova_oneway");
    for case in fixture("anova_oneway") {
        let n = name(&case);
        let groups: Vec<Vec<f64>> = case["groups"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        let got = stats::one_way_anova(&groups);
        if refused(&case) {
            assert!(got.is_err(), "{n}: should be not computable, got {got:?}");
            continue;
        }
        let a = got.unwrap_or_else(|e| panic!("{n}: {e}"));
        let want = &case["expected"];
        assert_eq!(a.df_between, count(want, "df_between"), "{n}");
        assert_eq!(a.df_within, count(want, "df_within"), "{n}");
        check.close(n, "f", a.f, num(want, "f"));
        check.close(n, "p", a.p, num(want, "p"));
    }
}

fn check_term(check: &mut Check, n: &str, term: &str, got: &stats::AnovaTerm, want: &Value) {
    assert_eq!(got.df, count(want, "df"), "{n}/{term}: df");
    check.close(
        n,
        &format!("{term}.sum_sq"),
        got.sum_sq,
        num(want, "sum_sq"),
    );
    match (&got.test, want.get("f")) {
        (Ok(t), Some(_)) => {
            check.close(n, &format!("{term}.f"), t.f, num(want, "f"));
            check.close(n, &format!("{term}.p"), t.p, num(want, "p"));
        }
        (Err(NotComputable::NoTermDf), None) => {}
        (got, want) => panic!("{n}/{term}: got {got:?}, want F {want:?}"),
    }
}

#[test]
fn two_way_anova_matches_statsmodels_type_ii() {
    let mut check = Check::new("anova_twoway");
    for case in fixture("anova_twoway") {
        let n = name(&case);
        let cells: Vec<Vec<Vec<f64>>> = case["cells"]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| row.as_array().unwrap().iter().map(floats).collect())
            .collect();
        let got = stats::two_way_anova(&cells);
        if refused(&case) {
            assert!(got.is_err(), "{n}: should be not computable, got {got:?}");
            continue;
        }
        let t = got.unwrap_or_else(|e| panic!("{n}: {e}"));
        let want = &case["expected"];
        check_term(&mut check, n, "a", &t.a, &want["a"]);
        check_term(&mut check, n, "b", &t.b, &want["b"]);
        check_term(
            &mut check,
            n,
            "interaction",
            &t.interaction,
            &want["interaction"],
        );
        if case.get("interaction_not_computable").is_some() {
            assert_eq!(t.interaction.test, Err(NotComputable::NoTermDf), "{n}");
        }
        assert_eq!(
            t.residual.df,
            count(&want["residual"], "df"),
            "{n}: residual df"
        );
        check.close(
            n,
            "residual.sum_sq",
            t.residual.sum_sq,
            num(&want["residual"], "sum_sq"),
        );
    }
}

#[test]
fn study_one_design_with_strategy_coded_deterministic_has_one_interaction_df() {
    // distance (reward, euclid, strategy) × determinism (det, prob) with the
    // strategy × prob cell empty: 5 cell means, so A 2, B 1, A×B 1 df.
    let case = fixture("anova_twoway")
        .into_iter()
        .find(|c| name(c) == "study1_empty_cell")
        .expect("study-1 case");
    let cells: Vec<Vec<Vec<f64>>> = case["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| row.as_array().unwrap().iter().map(floats).collect())
        .collect();
    assert!(cells[2][1].is_empty());
    let n: usize = cells.iter().flatten().map(Vec::len).sum();
    let t = stats::two_way_anova(&cells).unwrap();
    assert_eq!((t.a.df, t.b.df, t.interaction.df), (2, 1, 1));
    assert_eq!(t.residual.df, n - 5);
    assert!(t.a.test.is_ok() && t.b.test.is_ok() && t.interaction.test.is_ok());
}

#[test]
fn pearson_matches_scipy_pearsonr() {
    let mut check = Check::new("pearson");
    for case in fixture("pearson") {
        let n = name(&case);
        let got = stats::pearson(&floats(&case["x"]), &floats(&case["y"]));
        if refused(&case) {
            assert!(got.is_err(), "{n}: should be not computable, got {got:?}");
            continue;
        }
        let r = got.unwrap_or_else(|e| panic!("{n}: {e}"));
        check.close(n, "r", r.r, num(&case["expected"], "r"));
        check.close(n, "p", r.p, num(&case["expected"], "p"));
    }
}

/// The planner over d from 0.002 (about four million per group) to 3, at
/// several α and powers: n to 1e-5 of statsmodels' `solve_power` (the
/// tolerance at which its own root finder stops) and to 1e-10 relative of
/// the exact root of its power function, through the t test and through the
/// two-group F test (`FTestAnovaPower`); the same ⌈n⌉, and the power
/// reached there to 1e-9 of both. An effect whose n would pass ten
/// million per group is refused as too small, not searched for.
#[test]
fn planner_matches_statsmodels_solve_power() {
    let mut check = Check::new("planner");
    let (mut worst_vs_solve_power, mut worst_vs_root) = (0.0_f64, 0.0_f64);
    for case in fixture("planner") {
        let n = name(&case);
        let got = stats::sample_size(
            num(&case, "effect_size"),
            num(&case, "alpha"),
            num(&case, "power"),
        );
        if refused(&case) {
            assert!(got.is_err(), "{n}: should be not computable, got {got:?}");
            if case["not_computable"]
                .as_str()
                .unwrap()
                .starts_with("effect too small")
            {
                assert!(
                    matches!(got, Err(NotComputable::EffectTooSmall { .. })),
                    "{n}: {got:?}"
                );
            }
            continue;
        }
        let want = &case["expected"];
        let plan = got.unwrap_or_else(|e| panic!("{n}: {e}"));
        let solve_power = num(want, "n_exact");
        worst_vs_solve_power = worst_vs_solve_power.max((plan.n_exact - solve_power).abs());
        assert!(
            (plan.n_exact - solve_power).abs() <= 1e-5,
            "{n}: n {} vs solve_power {solve_power}",
            plan.n_exact
        );
        for root in ["root", "anova_root"] {
            let root_n = num(want, root);
            worst_vs_root = worst_vs_root.max((plan.n_exact / root_n - 1.0).abs());
            assert!(
                (plan.n_exact - root_n).abs() <= 1e-10 * root_n,
                "{n}: n {} vs {root} {root_n}",
                plan.n_exact,
            );
        }
        assert_eq!(plan.n_per_group, count(want, "n_per_group"), "{n}");
        assert!(
            plan.achieved_power >= num(&case, "power"),
            "{n}: {plan:?} falls short of the target"
        );
        for key in ["achieved_power", "anova_achieved_power"] {
            check.close(n, key, plan.achieved_power, num(want, key));
        }
    }
    println!(
        "planner: n within {worst_vs_solve_power:.2e} of solve_power, {worst_vs_root:.2e} relative of the exact roots"
    );
}

#[test]
fn power_matches_statsmodels_ttest_ind_power() {
    let mut check = Check::new("power");
    for case in fixture("power") {
        let n = name(&case);
        let got = stats::power(
            num(&case, "n"),
            num(&case, "effect_size"),
            num(&case, "alpha"),
        )
        .unwrap_or_else(|e| panic!("{n}: {e}"));
        check.close(n, "power", got, num(&case["expected"], "power"));
        check.close(n, "anova_power", got, num(&case["expected"], "anova_power"));
    }
}

#[test]
fn noncentral_t_matches_scipy_nct() {
    let mut check = Check::new("noncentral_t");
    for case in fixture("noncentral_t") {
        let n = name(&case);
        let (t, df, nc) = (num(&case, "t"), num(&case, "df"), num(&case, "nc"));
        let want = &case["expected"];
        let cdf = stats::noncentral_t_cdf(t, df, nc).unwrap();
        check.close_or_tiny(n, "cdf", cdf, num(want, "cdf"));
        let sf = stats::noncentral_t_sf(t, df, nc).unwrap();
        check.close_or_tiny(n, "sf", sf, num(want, "sf"));
    }
}
