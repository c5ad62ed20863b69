//! The precompute cache: a valid file is used; a corrupt, truncated or
//! stale one is detected and rebuilt, never trusted.

use std::fs;

use exemplar::driving::cache::{self, CacheError, CacheUse};
use exemplar::driving::env::EnvId;
use exemplar::driving::library::PrecomputeSettings;

fn small() -> PrecomputeSettings {
    PrecomputeSettings {
        theta_half_width: 1,
        environments: Some(
            [0, 1, 500, 3000, 3001, 10000, 12000, 15000, 20000]
                .map(EnvId)
                .to_vec(),
        ),
        ..PrecomputeSettings::default()
    }
}

/// A new empty directory, removed (with the cache in it) when the guard drops.
fn tempdir(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let guard = tempfile::Builder::new()
        .prefix(&format!("exemplar-cache-test-{name}-"))
        .tempdir()
        .expect("a temporary directory");
    let path = guard.path().to_path_buf();
    (guard, path)
}

#[test]
fn second_load_uses_the_cache_and_returns_the_same_domain() {
    let (_guard, dir) = tempdir("roundtrip");
    let (a, first) = cache::load_or_compute(&dir, &small(), CacheUse::Reuse);
    assert!(!first.cache_used);
    let (b, second) = cache::load_or_compute(&dir, &small(), CacheUse::Reuse);
    assert!(second.cache_used);
    assert_eq!(a.libraries, b.libraries);
    assert_eq!(a.goal_only, b.goal_only);
    assert_eq!(a.normalization, b.normalization);
    assert_eq!(a.env_ids, b.env_ids);
}

#[test]
fn corrupt_truncated_and_stale_caches_are_detected_and_rebuilt() {
    let (_guard, dir) = tempdir("bad");
    let settings = small();
    let (good, _) = cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    let file = cache::path(&dir);
    let bytes = fs::read(&file).unwrap();

    // One flipped byte in the payload.
    let mut corrupt = bytes.clone();
    let k = corrupt.len() - 100;
    corrupt[k] ^= 0x55;
    fs::write(&file, &corrupt).unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::Corrupt)
    ));
    let (rebuilt, report) = cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    assert!(!report.cache_used);
    assert!(report.cache_problem.unwrap().contains("corrupt"));
    assert_eq!(rebuilt.libraries, good.libraries);
    assert!(
        cache::load(&dir, &settings).is_ok(),
        "the rebuilt cache is valid"
    );

    // A payload that neither matches its checksum nor decodes (the
    // checksum is computed while the payload is decoded): corrupt, not a
    // decoding error.
    let mut garbage = bytes.clone();
    garbage[cache::HEADER_LEN..].fill(0xff);
    fs::write(&file, &garbage).unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::Corrupt)
    ));
    fs::write(&file, &bytes).unwrap();

    // Truncated.
    fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::Truncated)
    ));

    // Garbage.
    fs::write(&file, b"not a cache").unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::BadMagic)
    ));

    // Stale: built from other inputs.
    fs::write(&file, &bytes).unwrap();
    let mut other = settings.clone();
    other.environments = Some(vec![EnvId(0), EnvId(1)]);
    assert!(matches!(cache::load(&dir, &other), Err(CacheError::Stale)));
    let (d, report) = cache::load_or_compute(&dir, &other, CacheUse::Reuse);
    assert!(!report.cache_used);
    assert_eq!(d.env_ids, vec![EnvId(0), EnvId(1)]);
}

#[test]
fn a_cache_of_the_old_format_is_reported_by_its_version_and_rebuilt() {
    let (_guard, dir) = tempdir("format");
    let settings = small();
    let (good, _) = cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    let file = cache::path(&dir);
    let mut bytes = fs::read(&file).unwrap();
    // Format version 1 (the hand-written codec), after the magic.
    bytes[8..12].copy_from_slice(&1u32.to_le_bytes());
    fs::write(&file, &bytes).unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::Format(1))
    ));
    let (rebuilt, report) = cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    assert!(!report.cache_used);
    let problem = report.cache_problem.unwrap();
    assert!(problem.contains("format version 1"), "{problem}");
    assert_eq!(rebuilt.libraries, good.libraries);
    assert!(
        cache::load(&dir, &settings).is_ok(),
        "rewritten in the new format"
    );
}

#[test]
fn a_well_formed_payload_with_inconsistent_contents_is_refused() {
    let (_guard, dir) = tempdir("sizes");
    let settings = small();
    let (mut domain, _) = cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    let n = domain.goal_only[0].controls.len();
    assert_eq!(n, domain.hypotheses.len());
    domain.goal_only[0].controls.pop();
    cache::store(&dir, &settings, &domain).unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::Malformed("goal-only library size"))
    ));
    domain.goal_only[0]
        .controls
        .push([0.0; exemplar::driving::params::N_VARS]);
    domain.env_ids.pop();
    cache::store(&dir, &settings, &domain).unwrap();
    assert!(matches!(
        cache::load(&dir, &settings),
        Err(CacheError::Malformed("number of environments"))
    ));
}

#[test]
fn a_payload_that_does_not_decode_is_refused_even_with_a_valid_checksum() {
    let (_guard, dir) = tempdir("decode");
    let settings = small();
    cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    let file = cache::path(&dir);
    let bytes = fs::read(&file).unwrap();
    let (header, payload) = bytes.split_at(cache::HEADER_LEN);
    // The payload cut short, with a header whose length and checksum match.
    let short = &payload[..payload.len() / 2];
    let mut forged = header.to_vec();
    forged[cache::LENGTH_OFFSET..cache::CHECKSUM_OFFSET]
        .copy_from_slice(&(short.len() as u64).to_le_bytes());
    forged[cache::CHECKSUM_OFFSET..].copy_from_slice(blake3::hash(short).as_bytes());
    forged.extend_from_slice(short);
    fs::write(&file, &forged).unwrap();
    let err = cache::load(&dir, &settings).unwrap_err();
    assert!(matches!(err, CacheError::Decode(_)), "{err}");
    let (_, report) = cache::load_or_compute(&dir, &settings, CacheUse::Reuse);
    assert!(!report.cache_used);
    assert!(report.cache_problem.unwrap().contains("does not decode"));
}
