//! Benchmarks of teaching once the domain is precomputed: the distance
//! table, and the selection of all nine conditions (every greedy run with
//! the τ/λ searches, coverage, the 1,000-sequence random baseline and the
//! test questions).
//!
//! The domain is the full grid loaded from the cache in
//! `EXEMPLAR_CACHE_DIR` (default `./data/cache`; computed there first if
//! missing, about 3–4 minutes on 2 cores). `EXEMPLAR_BENCH_EVERY=K` uses
//! every K-th environment instead.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use exemplar::teaching::{self, DistanceTable, TeachingConfig};

#[path = "support/domain.rs"]
mod domain;
use domain::bench_domain;

fn benches(c: &mut Criterion) {
    let domain = bench_domain();
    let star = domain.hypotheses.star;
    let config = TeachingConfig::default();
    let table = DistanceTable::from_domain(&domain, star);
    eprintln!(
        "{} environments, {} profiles, {} hypotheses",
        table.environments(),
        table.profiles(),
        table.hypotheses()
    );

    let mut group = c.benchmark_group("teaching");
    group.sample_size(10);
    group.bench_function("distance_table", |b| {
        b.iter(|| DistanceTable::from_domain(black_box(&domain), star))
    });
    group.bench_function("select_all_nine_conditions", |b| {
        b.iter(|| teaching::plan_with_table(black_box(&domain), &table, &config).expect("a plan"))
    });
    group.bench_function("distances_and_selection", |b| {
        b.iter(|| teaching::plan(black_box(&domain), &config).expect("a plan"))
    });
    group.finish();
}

criterion_group!(teaching_benches, benches);
criterion_main!(teaching_benches);
