//! The domain the teaching and fit benches run on: the full grid loaded
//! from the cache in `EXEMPLAR_CACHE_DIR` (default `./data/cache`; computed
//! there first if missing), or every K-th environment with
//! `EXEMPLAR_BENCH_EVERY=K`.

use std::path::PathBuf;

use exemplar::driving::cache;
use exemplar::driving::env::EnvId;
use exemplar::driving::library::{Domain, PrecomputeSettings};

pub fn bench_domain() -> Domain {
    let dir = std::env::var_os("EXEMPLAR_CACHE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("./data/cache"));
    let every: usize = std::env::var("EXEMPLAR_BENCH_EVERY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let settings = PrecomputeSettings {
        environments: (every > 1).then(|| EnvId::every(every)),
        ..PrecomputeSettings::default()
    };
    cache::load_or_compute(&dir, &settings, cache::CacheUse::Reuse).0
}
