//! Benchmarks of fitting the user models (issue 25's figures): the fit of
//! 10,000 participants × 6 answers (every model, pooled and per condition,
//! with a 200-resample bootstrap), and `exemplar fit --recovery 100`'s
//! computation (100 simulated participants per condition, 50 studies per
//! model and lapse rate, three lapse rates), on the default plan.
//!
//! The domain is the full grid loaded from the cache in
//! `EXEMPLAR_CACHE_DIR` (default `./data/cache`; computed there first if
//! missing). `EXEMPLAR_BENCH_EVERY=K` uses every K-th environment instead.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use exemplar::study::fit::recovery::{self, RecoverySettings};
use exemplar::study::fit::report::report;
use exemplar::study::fit::{Design, Fitter};
use exemplar::teaching::{self, ModelKind, TeachingConfig};

#[path = "support/domain.rs"]
mod domain;
use domain::bench_domain;

fn benches(c: &mut Criterion) {
    let domain = bench_domain();
    let table = teaching::DistanceTable::from_domain(&domain, domain.hypotheses.star);
    let plan =
        teaching::plan_with_table(&domain, &table, &TeachingConfig::default()).expect("a plan");
    let design = Design::of_plan(&domain, &table, &plan, |_| true).expect("the plan's design");
    let generating = *plan.model(ModelKind::ProbEuclid);
    // 10,008 participants: 1,112 per condition.
    let people = recovery::simulate(&design, &generating, 0.1, 1112, 1);
    eprintln!(
        "{} environments, {} participants, {} conditions",
        domain.env_ids.len(),
        people.len(),
        design.groups.len()
    );

    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    group.bench_function("fit_10000_participants_bootstrap_200", |b| {
        b.iter(|| report(black_box(&design), &people, 200, 1).expect("a fit"))
    });
    let settings = RecoverySettings {
        participants_per_condition: 100,
        studies: recovery::DEFAULT_STUDIES,
        lapses: recovery::DEFAULT_LAPSES.to_vec(),
        seed: 1,
    };
    group.bench_function("recovery_100_per_condition", |b| {
        b.iter(|| {
            let fitter = Fitter::new(black_box(&design));
            recovery::recovery(&fitter, &plan.models, &settings)
        })
    });
    group.finish();
}

criterion_group!(fit_benches, benches);
criterion_main!(fit_benches);
