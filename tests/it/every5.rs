//! The reduced grid that teaching's tests share: every 5th environment
//! (4,244 of 21,216) with the full Θ, precomputed once (about 40 s on 2
//! cores) into Cargo's test scratch directory. The CLI's `--every 5` has the
//! same cache key, so `cli_teaching` reads the same file.
//!
//! Computed once however the tests run: a `OnceLock` within this process,
//! and a lock file across processes (cargo-nextest runs each test in its
//! own), so two tests never precompute the same grid at the same time.

use std::path::PathBuf;
use std::sync::OnceLock;

use exemplar::driving::cache;
use exemplar::driving::env::EnvId;
use exemplar::driving::library::{Domain, PrecomputeSettings};

pub fn settings() -> PrecomputeSettings {
    PrecomputeSettings {
        environments: Some(EnvId::every(5)),
        ..PrecomputeSettings::default()
    }
}

/// The cache directory, holding a valid cache of [`settings`] on return.
pub fn cache_dir() -> PathBuf {
    domain();
    dir()
}

/// The every-5th domain (loaded from the cache, or computed and cached).
pub fn domain() -> &'static Domain {
    static DOMAIN: OnceLock<Domain> = OnceLock::new();
    DOMAIN.get_or_init(|| {
        let dir = dir();
        std::fs::create_dir_all(&dir).expect("the test scratch directory");
        let lock = std::fs::File::create(dir.join(".lock")).expect("the lock file");
        lock.lock().expect("the lock on the every-5th cache");
        let (domain, _) = cache::load_or_compute(&dir, &settings(), cache::CacheUse::Reuse);
        drop(lock);
        domain
    })
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("teaching-every5")
}
