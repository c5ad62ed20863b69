//! Teaching on a reduced grid: every 5th environment (4,244 of 21,216)
//! with the full Θ (2,401 hypotheses). The precompute (about 40 s on 2
//! cores) is cached in Cargo's test scratch directory and shared with
//! `cli_teaching`, which uses the same settings (`--every 5`): `every5`.
//! (Sparser grids hold too few tailgating environments: on algorithm
//! version 12 the every K-th grids for K = 6–12 each leave no environment
//! for the tailgate-yield question, having at most two where θ\* yields,
//! taken for training.)
//!
//! The structure of the paper's Table 2 is checked on this grid; where our
//! domain differs from the paper's (the random baseline under exact IRL,
//! see docs/teaching.md) the test states what holds instead.

use std::collections::HashSet;
use std::sync::OnceLock;

use exemplar::driving::dynamics::rollout;
use exemplar::driving::env::{EnvId, Environment};
use exemplar::driving::hypotheses::HypIndex;
use exemplar::driving::library::{Domain, EnvIndex};
use exemplar::driving::strategy::{EnvClass, Strategy};
use exemplar::teaching::distances::mean_position_distance;
use exemplar::teaching::{
    self, Condition, DistanceTable, Evaluation, ModelKind, QuestionRule, TeachingConfig,
    TeachingPlan,
};

pub struct Fixture {
    pub domain: &'static Domain,
    pub table: DistanceTable,
    pub plan: TeachingPlan,
    eval: Evaluation,
}

pub fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let domain = crate::every5::domain();
        let table = DistanceTable::from_domain(domain, domain.hypotheses.star);
        let plan = teaching::plan_with_table(domain, &table, &TeachingConfig::default())
            .expect("a plan on the reduced grid");
        let conditions: Vec<_> = plan.conditions.iter().collect();
        let eval = teaching::evaluate(&table, &plan.models, &conditions);
        Fixture {
            domain,
            table,
            plan,
            eval,
        }
    })
}

fn first_study() -> Vec<Condition> {
    Condition::ALL
        .into_iter()
        .filter(|c| c.in_first_study())
        .collect()
}

fn p(f: &Fixture, m: ModelKind, c: Condition) -> f64 {
    f.eval.get(m, c).expect("in the table")
}

#[test]
fn table_distances_match_the_optima_they_summarise() {
    let f = fixture();
    let (d, t) = (f.domain, &f.table);
    let star = t.target();
    // Every environment of one class of the reduced grid, a spread of
    // hypotheses: the compressed table equals the distances recomputed
    // from the domain's optima.
    for i in t.indices().step_by(37) {
        let env = Environment::from_id(t.env_id(i)).unwrap();
        let o_star = d.optimum(i, HypIndex(star));
        let path = |u: &[f64; 100]| -> [[f64; 2]; 50] {
            let s = rollout(u);
            let mut p = [[0.0; 2]; 50];
            for k in 0..50 {
                p[k] = [s[k + 1][0], s[k + 1][1]];
            }
            p
        };
        let star_path = path(&o_star.controls);
        for h in (0..t.hypotheses()).step_by(97) {
            let o = d.optimum(i, HypIndex(h));
            let theta = &d.hypotheses.thetas[h];
            let reward = (d.reward(env.goal, theta, &o.raw)
                - d.reward(env.goal, theta, &o_star.raw))
            .max(0.0);
            let profile = t.profile_of(i);
            let got = f64::from(t.reward_row(profile)[h]);
            assert!(
                (got - reward).abs() <= 1e-6 * (1.0 + reward),
                "env {} θ{h}: reward distance {got} vs {reward}",
                env.id
            );
            let euclid = mean_position_distance(&path(&o.controls), &star_path);
            let got = f64::from(t.euclid_row(profile)[h]);
            assert!(
                (got - euclid).abs() <= 1e-5 * (1.0 + euclid),
                "env {} θ{h}: Euclidean distance {got} vs {euclid}",
                env.id
            );
            assert_eq!(
                t.same_strategy(profile, h),
                o.strategy == o_star.strategy,
                "env {} θ{h}",
                env.id
            );
        }
        assert_eq!(t.env_strategy(i), o_star.strategy);
        assert_eq!(t.reward_row(t.profile_of(i))[star], 0.0);
        assert_eq!(t.euclid_row(t.profile_of(i))[star], 0.0);
    }
}

#[test]
fn goal_only_environments_cannot_tell_theta_star_from_its_rescalings_of_the_last_four_weights() {
    // Without the other car the distance feature is 0, so θ = (−64, c·θ*₁..₄)
    // has θ*'s optimum for every c > 0: exact IRL keeps all seven in a
    // merge environment of class *other* (others may tie with θ* too).
    let f = fixture();
    let t = &f.table;
    let i = t
        .indices()
        .find(|&i| {
            f.domain.libraries[i.0].best.is_empty()
                && Environment::from_id(t.env_id(i)).unwrap().goal.index() == 0
        })
        .expect("a goal-only merge environment");
    let kept: Vec<usize> = (0..t.hypotheses())
        .filter(|&h| t.reward_row(t.profile_of(i))[h] == 0.0)
        .collect();
    let star = f.domain.hypotheses.theta_star();
    let diagonal: Vec<usize> = (0..t.hypotheses())
        .filter(|&h| {
            let th = f.domain.hypotheses.thetas[h];
            let c = th[1] / star[1];
            (1..5).all(|k| (th[k] - c * star[k]).abs() < 1e-12)
        })
        .collect();
    assert_eq!(diagonal.len(), 7);
    for h in &diagonal {
        assert!(
            kept.contains(h),
            "rescaling θ{h} of θ* eliminated; kept {kept:?}"
        );
    }
    assert!(kept.len() < t.hypotheses() / 10, "kept {}", kept.len());
}

#[test]
fn exact_irl_row_is_one_for_every_sequence_but_the_mostly_goal_only_random_one() {
    let f = fixture();
    for c in Condition::ALL {
        let v = p(f, ModelKind::Exact, c);
        if c == Condition::Random {
            // Most random environments are goal-only ones, which cannot
            // tell θ* from its rescalings (test above): the median draw is
            // certain only if most draws are.
            let draws = f.plan.condition(c).random_draws.clone().unwrap();
            assert_eq!(v, draws.median_p);
            assert_eq!(
                v == 1.0,
                draws.fraction_certain > 0.5,
                "random: {v}, {draws:?}"
            );
        } else {
            assert_eq!(v, 1.0, "exact IRL after the {c} sequence");
        }
    }
}

/// Why the random column of the exact row is not 1: every hypothesis that
/// exact IRL still keeps after the random sequence differs from θ* only in
/// how much it weighs the distance to the other car against the rest
/// (exponents (c, c, c, c): the same as θ = (−64·2^−c, θ*₁..₄) up to
/// scale). The random draws are mostly *other* environments, where no
/// trajectory comes near the other car, so nothing tells those apart.
#[test]
fn exact_irl_keeps_only_distance_rescalings_of_theta_star_after_the_random_sequence() {
    let f = fixture();
    let t = &f.table;
    let ids = &f.plan.condition(Condition::Random).environment_ids;
    let kept: Vec<usize> = (0..t.hypotheses())
        .filter(|&h| {
            ids.iter().all(|&id| {
                let i = t.index_of(id).expect("a grid environment");
                t.reward_row(t.profile_of(i))[h] == 0.0
            })
        })
        .collect();
    let exponents = &f.domain.hypotheses.exponents;
    let n = exponents.len();
    let coords = |h: usize| [h / (n * n * n), (h / (n * n)) % n, (h / n) % n, h % n];
    for &h in &kept {
        let c = coords(h);
        assert!(
            c.iter().all(|&x| x == c[0]),
            "θ{h} (exponents {:?}) is kept but is not a distance rescaling",
            c.map(|x| exponents[x])
        );
    }
    assert!(kept.contains(&f.domain.hypotheses.star));
    let p = p(f, ModelKind::Exact, Condition::Random);
    assert_eq!(p, 1.0 / kept.len() as f64, "P = 1/|kept| under exact IRL");
}

#[test]
fn each_models_own_sequence_scores_highest_or_tied_in_its_row() {
    let f = fixture();
    for m in ModelKind::ALL {
        let own = Condition::ALL
            .into_iter()
            .find(|c| c.optimized_model() == Some(m) && c.in_first_study())
            .unwrap();
        let mine = p(f, m, own);
        for c in first_study() {
            let other = p(f, m, c);
            assert!(
                mine >= other - 1e-12,
                "{m}: own sequence {mine} < {c}'s {other}"
            );
        }
    }
}

/// The paper's Table 2 has the random sequence among the lowest of every
/// noisy row (tied with exact IRL's one-example sequence in most). Here
/// "among the lowest" is checked as: in every noisy row, random scores
/// below the row model's own sequence and no higher than the median of the
/// first study's seven sequences. (It is the lowest or second lowest in
/// each row on this grid; on the full grid it is third lowest in two rows,
/// behind exact's and one other short sequence: docs/teaching.md.)
#[test]
fn random_sequence_is_in_the_lower_half_of_every_noisy_row_and_below_its_own() {
    let f = fixture();
    for m in ModelKind::ALL
        .into_iter()
        .filter(|&m| m != ModelKind::Exact)
    {
        let random = p(f, m, Condition::Random);
        let own_condition = Condition::ALL
            .into_iter()
            .find(|c| c.optimized_model() == Some(m) && c.in_first_study())
            .unwrap();
        let own = p(f, m, own_condition);
        assert!(
            random < own,
            "{m}: random {random} is not below its own sequence {own}"
        );
        let mut row: Vec<f64> = first_study().into_iter().map(|c| p(f, m, c)).collect();
        assert_eq!(row.len(), 7);
        row.sort_by(f64::total_cmp);
        assert!(
            random <= row[3],
            "{m}: random {random} is above the row's median {} ({row:?})",
            row[3]
        );
    }
}

#[test]
fn coverage_noise_covers_all_eight_strategies_after_its_noise_star_prefix() {
    let f = fixture();
    let c = f.plan.condition(Condition::CoverageNoise);
    let seen: HashSet<Strategy> = c.strategies.iter().copied().collect();
    assert_eq!(seen.len(), 8, "{:?}", c.strategies);
    assert!(c.uncovered.is_empty());
    // Its greedy part is noise*'s sequence, cut where the gain falls below ε.
    let noise = f.plan.condition(Condition::DetEuclid);
    let prefix = c.environment_ids.len() - c.coverage_examples;
    assert_eq!(c.environment_ids[..prefix], noise.environment_ids[..prefix]);
    assert_eq!(c.model, noise.model);
}

#[test]
fn coverage_random_has_exactly_one_environment_per_strategy() {
    let f = fixture();
    let c = f.plan.condition(Condition::CoverageRandom);
    assert_eq!(c.environment_ids.len(), 8);
    let mut s = c.strategies.clone();
    s.sort();
    assert_eq!(s, Strategy::ALL.to_vec());
}

#[test]
fn random_baseline_has_eight_distinct_environments_of_median_exact_informativeness() {
    let f = fixture();
    let c = f.plan.condition(Condition::Random);
    let ids: HashSet<EnvId> = c.environment_ids.iter().copied().collect();
    assert_eq!(ids.len(), 8);
    let d = c.random_draws.as_ref().unwrap();
    assert_eq!(d.sequences, 1000);
    assert!(d.min_p <= d.median_p && d.median_p <= d.max_p);
}

#[test]
fn exact_irl_needs_few_examples() {
    let f = fixture();
    let c = f.plan.condition(Condition::Exact);
    assert!(
        (1..=3).contains(&c.environment_ids.len()),
        "{:?}",
        c.environment_ids
    );
    assert_eq!(*c.p_after.last().unwrap(), 1.0);
    // Fewer than any noisy model except possibly ties.
    for cond in [
        Condition::ProbReward,
        Condition::ProbEuclid,
        Condition::Strategy,
    ] {
        assert!(c.environment_ids.len() <= f.plan.condition(cond).environment_ids.len());
    }
}

#[test]
fn greedy_sequences_raise_p_at_every_example_and_stay_within_ten() {
    let f = fixture();
    for c in Condition::ALL
        .into_iter()
        .filter(|c| c.optimized_model().is_some() && *c != Condition::CoverageNoise)
    {
        let s = f.plan.condition(c);
        assert!(
            !s.environment_ids.is_empty() && s.environment_ids.len() <= 10,
            "{c}"
        );
        assert!(
            s.p_after.windows(2).all(|w| w[1] > w[0]),
            "{c}: {:?}",
            s.p_after
        );
        assert!(s.picks.len() <= 10);
    }
}

/// The paper's rule on the real search rows: among the values whose shown
/// sequence raises P by at least 0.1, the one with the most unique
/// environments (ties: higher final P, then the smaller value); when none
/// does — which the data decide, and happens for det-reward on the full
/// grid — the largest rise, flagged as unqualified. Every value's row is
/// recomputed from its own greedy run.
#[test]
fn chosen_tau_and_lambda_follow_the_rise_rule_or_are_flagged() {
    let f = fixture();
    let mut qualified_somewhere = 0;
    for c in [
        Condition::DetReward,
        Condition::DetEuclid,
        Condition::ProbReward,
        Condition::ProbEuclid,
    ] {
        let s = f.plan.condition(c);
        assert_eq!(s.search.len(), 11, "{c}: the grid 1e-5..1e5");
        for r in &s.search {
            assert_eq!(
                r.qualified,
                r.unique_environments > 0 && r.rise >= 0.1 - 1e-12,
                "{c}: row {r:?}"
            );
        }
        let chosen = s.model.unwrap().parameter().unwrap();
        let row = s.search.iter().find(|r| r.value == chosen).unwrap();
        assert_eq!(row.unique_environments, s.environment_ids.len(), "{c}");
        let any = s.search.iter().any(|r| r.qualified);
        assert_eq!(s.parameter_qualified, Some(any), "{c}");
        if any {
            qualified_somewhere += 1;
            assert!(row.qualified, "{c}");
            let most = s
                .search
                .iter()
                .filter(|r| r.qualified)
                .map(|r| r.unique_environments)
                .max()
                .unwrap();
            assert_eq!(row.unique_environments, most, "{c}");
            for r in s
                .search
                .iter()
                .filter(|r| r.qualified && r.unique_environments == most)
            {
                assert!(
                    row.final_p >= r.final_p,
                    "{c}: a tie at {most} environments goes to the higher P"
                );
            }
        } else {
            let largest = s
                .search
                .iter()
                .map(|r| r.rise)
                .fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(
                row.rise, largest,
                "{c}: the fallback takes the largest rise"
            );
        }
    }
    assert!(
        qualified_somewhere >= 2,
        "the rule must be exercised, not only its fallback"
    );
}

#[test]
fn fig2_counts_add_up_to_each_sequence() {
    let f = fixture();
    for (k, c) in f.eval.conditions.iter().enumerate() {
        let total: usize = f.eval.strategy_counts[k].iter().sum();
        assert_eq!(total, f.plan.condition(*c).environment_ids.len());
    }
}

#[test]
fn test_questions_cover_the_six_interacting_strategies_with_valid_options() {
    let f = fixture();
    assert_valid_questions(f, &f.plan);
}

/// The paper's constraints on a plan's questions (§6.1), whichever rule
/// chose them.
fn assert_valid_questions(f: &Fixture, plan: &TeachingPlan) {
    let training: HashSet<(usize, _)> = plan
        .conditions
        .iter()
        .flat_map(|c| c.environment_ids.iter())
        .map(|&id| {
            let e = Environment::from_id(id).unwrap();
            (e.goal.index(), e.motion_key())
        })
        .collect();
    let strategies: Vec<Strategy> = plan.questions.iter().map(|q| q.strategy).collect();
    assert_eq!(strategies, Strategy::ALL[..6].to_vec());
    let star = plan.target;
    for q in &plan.questions {
        let e = Environment::from_id(q.env_id).unwrap();
        assert!(
            !training.contains(&(e.goal.index(), e.motion_key())),
            "{}",
            q.env_id
        );
        assert_ne!(q.class, EnvClass::Other);
        let i = f.table.index_of(q.env_id).unwrap();
        assert_eq!(f.domain.optimum(i, HypIndex(star)).strategy, q.strategy);
        assert_eq!(q.options.len(), 4);
        assert!(q.options[q.correct_option].correct);
        assert_eq!(q.options.iter().filter(|o| o.correct).count(), 1);
        for s in q.class.strategies() {
            assert_eq!(q.options.iter().filter(|o| o.strategy == s).count(), 2);
        }
        for o in &q.options {
            assert_eq!(f.domain.optimum(i, o.hypothesis).strategy, o.strategy);
            if o.correct {
                assert_eq!(o.hypothesis.0, star);
            } else {
                assert_ne!(o.hypothesis.0, star);
                assert!(o.reward_gap >= plan.config.question_threshold);
            }
        }
        let paths: Vec<_> = q
            .options
            .iter()
            .map(|o| {
                teaching::distances::path_of_controls(&f.domain.optimum(i, o.hypothesis).controls)
            })
            .collect();
        for a in 0..4 {
            for b in a + 1..4 {
                assert!(
                    mean_position_distance(&paths[a], &paths[b])
                        >= teaching::questions::MIN_OPTION_SEPARATION,
                    "env {}: options {a} and {b} too close",
                    q.env_id
                );
            }
        }
    }
}

/// The plan of the fixture's grid with the discriminative question rule.
fn discriminative() -> &'static TeachingPlan {
    static P: OnceLock<TeachingPlan> = OnceLock::new();
    P.get_or_init(|| {
        let f = fixture();
        let config = TeachingConfig {
            questions: QuestionRule::Discriminative,
            ..TeachingConfig::default()
        };
        teaching::plan_with_table(f.domain, &f.table, &config).expect("a discriminative plan")
    })
}

#[test]
fn discriminative_questions_keep_the_papers_constraints_and_the_training_sequences() {
    let f = fixture();
    let d = discriminative();
    assert_valid_questions(f, d);
    for (a, b) in f.plan.conditions.iter().zip(&d.conditions) {
        assert_eq!(a.environment_ids, b.environment_ids, "{}", a.condition);
    }
    assert!(d.discrimination.candidates >= 6);
    assert!(
        d.discrimination.objective >= f.plan.discrimination.objective,
        "the search's {} is below the paper's {}",
        d.discrimination.objective,
        f.plan.discrimination.objective
    );
    let again = teaching::plan_with_table(
        f.domain,
        &f.table,
        &TeachingConfig {
            questions: QuestionRule::Discriminative,
            ..TeachingConfig::default()
        },
    )
    .unwrap();
    let ids = |p: &TeachingPlan| -> Vec<_> { p.questions.iter().map(|q| q.question()).collect() };
    assert_eq!(ids(d), ids(&again));
}

/// D(g, f) recomputed from the pilot's predicted choices: for every model f
/// on the search's grid of its parameter and every lapse rate, the summed
/// KL(p_g ‖ (1 − ε)·p_f + ε/4) over conditions and questions; D is the
/// least of them.
#[test]
fn discrimination_of_a_pair_is_the_least_divergence_of_the_pilots_predictions() {
    use exemplar::teaching::discriminate::{ALTERNATIVE_STEP, LAPSES};
    use exemplar::teaching::pilot;
    let f = fixture();
    let plan = discriminative();
    let conditions: Vec<pilot::PilotCondition> = plan
        .conditions
        .iter()
        .map(|c| pilot::PilotCondition {
            condition: c.condition,
            training: c.environment_ids.clone(),
        })
        .collect();
    let questions: Vec<_> = plan.questions.iter().map(|q| q.question()).collect();
    let choices = |m: &teaching::UserModel| -> Vec<[f64; 4]> {
        let p = pilot::pilot(f.domain, &f.table, &[*m], &conditions, &questions).unwrap();
        p.conditions
            .iter()
            .flat_map(|c| c.by_model[0].questions.iter().map(|q| q.choice))
            .collect()
    };
    for (generating, fitted) in [
        (ModelKind::DetReward, ModelKind::ProbReward),
        (ModelKind::ProbReward, ModelKind::DetReward),
        (ModelKind::Strategy, ModelKind::DetEuclid),
    ] {
        let pg = choices(plan.model(generating));
        let steps = (10.0 / ALTERNATIVE_STEP).round() as i32;
        let mut least = f64::INFINITY;
        for k in 0..=steps {
            let x = -5.0 + f64::from(k) * ALTERNATIVE_STEP;
            let pf = choices(&fitted.with_parameter(10f64.powf(x)));
            for eps in LAPSES {
                let kl: f64 = pg
                    .iter()
                    .zip(&pf)
                    .flat_map(|(a, b)| (0..4).map(move |j| (a[j], b[j])))
                    .filter(|&(a, _)| a > 0.0)
                    .map(|(a, b)| a * (a / ((1.0 - eps) * b + eps / 4.0)).ln())
                    .sum();
                least = least.min(kl);
            }
        }
        let reported = plan
            .discrimination
            .pairs
            .iter()
            .find(|p| p.generating == generating && p.fitted == fitted)
            .unwrap()
            .nats_per_participant;
        assert!(
            (reported - least).abs() <= 1e-9 * (1.0 + least),
            "{generating} -> {fitted}: reported {reported}, recomputed {least}"
        );
    }
}

#[test]
fn selection_is_reproducible_to_the_bit_and_the_seed_moves_the_random_draws() {
    let f = fixture();
    let again = teaching::plan_with_table(f.domain, &f.table, &TeachingConfig::default()).unwrap();
    for (a, b) in f.plan.conditions.iter().zip(&again.conditions) {
        assert_eq!(a.environment_ids, b.environment_ids);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.p_after), bits(&b.p_after));
    }
    let ids = |p: &TeachingPlan| -> Vec<EnvId> { p.questions.iter().map(|q| q.env_id).collect() };
    assert_eq!(ids(&f.plan), ids(&again));
    let other = teaching::plan_with_table(
        f.domain,
        &f.table,
        &TeachingConfig {
            seed: 2,
            ..TeachingConfig::default()
        },
    )
    .unwrap();
    assert_ne!(
        f.plan.condition(Condition::CoverageRandom).environment_ids,
        other.condition(Condition::CoverageRandom).environment_ids
    );
    // The model-selected sequences do not depend on the seed.
    assert_eq!(
        f.plan.condition(Condition::DetEuclid).environment_ids,
        other.condition(Condition::DetEuclid).environment_ids
    );
}

#[test]
fn teachings_plan_becomes_a_study_plan_that_validates_against_the_domain() {
    use exemplar::study::Condition as StudyCondition;
    use exemplar::study::plan::StudyPlan;
    let f = fixture();
    let plan = StudyPlan::from_teaching(&f.plan);
    plan.validate(f.domain, &StudyCondition::ALL)
        .expect("teaching's selection is a valid study plan");
    for c in &f.plan.conditions {
        assert_eq!(plan.training_of(c.condition), c.environment_ids.as_slice());
    }
    assert_eq!(plan.questions.len(), 6);
    for (q, tq) in plan.questions.iter().zip(&f.plan.questions) {
        assert_eq!(q.environment_id, tq.env_id);
        assert_eq!(q.options[q.correct].0, f.domain.hypotheses.star);
    }
}

#[test]
fn pilot_option_of_each_hypothesis_is_best_under_it_and_choices_sum_to_one() {
    use exemplar::teaching::pilot::{best_shares, option_rewards};
    let f = fixture();
    for q in &f.plan.questions {
        let i = f.table.index_of(q.env_id).unwrap();
        let options: [HypIndex; 4] = std::array::from_fn(|k| q.options[k].hypothesis);
        let rewards = option_rewards(f.domain, i, &options);
        assert_eq!(rewards.len(), f.domain.hypotheses.len());
        // Each option is its hypothesis's optimum: best (or tied) under it.
        for (j, &h) in options.iter().enumerate() {
            let shares = best_shares(&rewards[h.0]);
            assert!(
                shares[j] > 0.0,
                "env {} option {j} (θ{h}): {:?}",
                q.env_id,
                rewards[h.0]
            );
        }
        // Under θ* the correct option wins alone: the others are at least
        // the question threshold below it.
        assert_eq!(
            best_shares(&rewards[f.plan.target]),
            std::array::from_fn(|j| if j == q.correct_option { 1.0 } else { 0.0 })
        );
    }
    let pilot = teaching::pilot::of_plan(f.domain, &f.table, &f.plan).unwrap();
    assert_eq!(pilot.conditions.len(), 9);
    for c in &pilot.conditions {
        assert_eq!(c.by_model.len(), 6);
        for m in &c.by_model {
            for q in &m.questions {
                assert!((q.choice.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{q:?}");
            }
            assert!((0.0..=1.0 + 1e-12).contains(&m.expected_accuracy));
            assert!(m.expected_score.abs() <= 30.0 + 1e-9);
        }
    }
}

#[test]
fn pilot_learner_certain_of_theta_star_answers_every_question_right_with_confidence_five() {
    let f = fixture();
    let pilot = teaching::pilot::of_plan(f.domain, &f.table, &f.plan).unwrap();
    // Exact IRL is certain after the exact sequence (Table 2: P = 1).
    assert_eq!(p(f, ModelKind::Exact, Condition::Exact), 1.0);
    let m = pilot.get(Condition::Exact, ModelKind::Exact).unwrap();
    assert_eq!(m.expected_accuracy, 1.0);
    assert_eq!(m.expected_score, 30.0);
    for q in &m.questions {
        assert_eq!(q.choice[q.correct], 1.0);
        assert_eq!(q.confidence[q.correct], 5);
    }
}

#[test]
fn pilot_of_the_study_plan_equals_the_pilot_of_teachings_plan() {
    use exemplar::study::plan::StudyPlan;
    let f = fixture();
    let direct = teaching::pilot::of_plan(f.domain, &f.table, &f.plan).unwrap();
    let served = StudyPlan::from_teaching(&f.plan)
        .pilot(f.domain, &f.plan.config)
        .unwrap();
    assert_eq!(direct, served);
}

#[test]
fn every_scene_of_the_plan_is_framed_with_both_cars_in_view_at_every_step() {
    let f = fixture();
    let (checked, zoomed) =
        crate::scenes::assert_every_scene_keeps_both_cars_in_view(f.domain.clone(), &f.plan);
    // Every condition's examples and the 24 options.
    let training: usize = f
        .plan
        .conditions
        .iter()
        .map(|c| c.environment_ids.len())
        .sum();
    assert_eq!(checked, training + 24);
    assert!(zoomed < checked / 2, "{zoomed} of {checked} zoomed out");
}

/// θ*'s margins on the reduced grid: every optimum is the best of its
/// library (a margin is never negative), a rival always takes another
/// strategy, exactly the environments below δ are listed, and the counts
/// add up; the plan's check lists only scenes below δ, and a larger δ only
/// adds to it.
#[test]
fn margins_are_never_negative_and_exactly_those_below_delta_are_ambiguous() {
    use exemplar::driving::margins::{MarginReport, margins};
    use exemplar::teaching::ambiguity::{self, Ambiguity};
    let f = fixture();
    let star = f.domain.hypotheses.star;
    let all = margins(f.domain, HypIndex(star));
    let delta = 1e-3;
    let mut below = Vec::new();
    for (i, m) in all.iter().enumerate() {
        let class = f.domain.libraries[i].class;
        let Some(m) = m else {
            assert_eq!(class, EnvClass::Other, "env index {i}");
            continue;
        };
        assert_eq!(
            m.strategy,
            f.domain.optimum(EnvIndex(i), HypIndex(star)).strategy
        );
        if let Some((rival, r)) = m.rival {
            assert_ne!(rival, m.strategy);
            assert!(m.gap() >= 0.0, "env index {i}: {} over {r}", m.reward);
            if m.gap() < delta {
                below.push(f.domain.env_ids[i]);
            }
        }
    }
    let report = MarginReport::of(f.domain, HypIndex(star), delta);
    let listed: Vec<EnvId> = report.environments.iter().map(|e| e.env_id).collect();
    assert_eq!(listed, below);
    assert_eq!(report.ambiguous, below.len());
    let total: usize = report.by_strategy.iter().map(|s| s.1).sum();
    let ambiguous: usize = report.by_strategy.iter().map(|s| s.2).sum();
    assert_eq!(ambiguous, below.len());
    assert!(total >= report.with_rival && report.with_rival > 0);
    let q = report.quantiles;
    assert!(q.min <= q.p1 && q.p1 <= q.p5 && q.p5 <= q.median, "{q:?}");

    let small = ambiguity::check(f.domain, &f.plan, delta);
    let large = ambiguity::check(f.domain, &f.plan, 1.0);
    for s in &small.ambiguous {
        let margin = match s.why {
            Ambiguity::ThetaStar { margin, .. } | Ambiguity::Option { margin, .. } => margin,
        };
        assert!(margin < delta, "{s:?}");
        assert!(large.ambiguous.contains(s) || margin >= 1.0, "{s:?}");
    }
    assert!(large.ambiguous.len() >= small.ambiguous.len());
    // At δ = 1 every shown scene where θ* has a rival is listed.
    let with_rival = large
        .ambiguous
        .iter()
        .filter(|s| matches!(s.why, Ambiguity::ThetaStar { .. }))
        .count();
    let shown_interacting: HashSet<EnvId> = f
        .plan
        .conditions
        .iter()
        .flat_map(|c| c.environment_ids.iter().copied())
        .chain(f.plan.questions.iter().map(|q| q.env_id))
        .filter(|&e| {
            let i = f.domain.index_of(e).unwrap();
            all[i.0].and_then(|m| m.rival).is_some()
        })
        .collect();
    assert_eq!(with_rival, shown_interacting.len());
}

/// With `ambiguous = "avoid"` no scene of the plan is ambiguous at δ, where
/// the paper's selection (the default, which only reports them) shows some
/// on this grid; the unambiguous environments still give all six
/// questions.
#[test]
fn avoiding_ambiguous_scenes_leaves_none_in_the_plan() {
    use exemplar::teaching::AmbiguousScenes;
    use exemplar::teaching::ambiguity::check;
    let f = fixture();
    let reported = check(f.domain, &f.plan, f.plan.config.margin);
    assert!(!reported.ambiguous.is_empty(), "{reported:?}");
    let config = TeachingConfig {
        ambiguous: AmbiguousScenes::Avoid,
        ..TeachingConfig::default()
    };
    let plan = teaching::plan(f.domain, &config).expect("a plan avoiding ambiguity");
    let avoided = check(f.domain, &plan, config.margin);
    assert!(avoided.ambiguous.is_empty(), "{avoided:?}");
    assert_eq!(plan.questions.len(), 6);
    for c in &plan.conditions {
        assert!(!c.environment_ids.is_empty(), "{}", c.condition);
    }
}
