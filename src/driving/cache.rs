//! The precompute's disk cache: one file, `domain.bin`, whose header holds a
//! key (a BLAKE3 hash of every input: model constants, precompute settings,
//! format and algorithm versions) and a checksum of the payload. A file that
//! is truncated, corrupt, or built from other inputs is reported and never
//! trusted. Writes go to a temporary file that is renamed into place.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::features::{Features, Normalization};
use super::hypotheses::Hypotheses;
use super::library::{
    Candidate, Domain, EnvLibrary, GoalOnlyLibrary, PrecomputeSettings, PrecomputeStats, Source,
};
use super::params::{self, N_FEATURES, N_VARS};
use super::strategy::{EnvClass, Strategy};

const MAGIC: &[u8; 8] = b"EXEMPLAR";
const FORMAT_VERSION: u32 = 1;
/// Bump whenever the precompute's algorithm changes its results.
pub const ALGORITHM_VERSION: u32 = 12;
pub const FILE_NAME: &str = "domain.bin";

/// The cache key of a precompute.
pub fn key(settings: &PrecomputeSettings) -> [u8; 32] {
    let inputs = serde_json::json!({
        "format": FORMAT_VERSION,
        "algorithm": ALGORITHM_VERSION,
        "crate": env!("CARGO_PKG_VERSION"),
        "constants": params::constants(),
        "settings": settings,
    });
    *blake3::hash(inputs.to_string().as_bytes()).as_bytes()
}

pub fn path(dir: &Path) -> PathBuf {
    dir.join(FILE_NAME)
}

#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("no cache file")]
    Missing,
    #[error("cache file is not an Exemplar cache (bad magic)")]
    BadMagic,
    #[error("cache file has format version {0}, this build reads {FORMAT_VERSION}")]
    Format(u32),
    #[error("cache file was built from different inputs (stale)")]
    Stale,
    #[error("cache file is truncated")]
    Truncated,
    #[error("cache file is corrupt (checksum mismatch)")]
    Corrupt,
    #[error("cache file is malformed: {0}")]
    Malformed(&'static str),
    #[error("cache file could not be read: {0}")]
    Io(#[from] std::io::Error),
}

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn features(&mut self, f: &Features) {
        for v in f {
            self.f64(*v);
        }
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CacheError> {
        let end = self.pos.checked_add(n).ok_or(CacheError::Truncated)?;
        let s = self.buf.get(self.pos..end).ok_or(CacheError::Truncated)?;
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, CacheError> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, CacheError> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().expect("2 bytes"),
        ))
    }
    fn u32(&mut self) -> Result<u32, CacheError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> Result<u64, CacheError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn f32(&mut self) -> Result<f32, CacheError> {
        Ok(f32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, CacheError> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn features(&mut self) -> Result<Features, CacheError> {
        let mut f = [0.0; N_FEATURES];
        for v in f.iter_mut() {
            *v = self.f64()?;
        }
        Ok(f)
    }
    fn len(&mut self, max: usize) -> Result<usize, CacheError> {
        let n = self.u32()? as usize;
        if n > max {
            return Err(CacheError::Malformed("length out of range"));
        }
        Ok(n)
    }
    fn bytes(&mut self) -> Result<&'a [u8], CacheError> {
        let n = self.len(self.buf.len())?;
        self.take(n)
    }
}

fn encode(domain: &Domain) -> Vec<u8> {
    // Sized up front (an upper bound): growing by doubling would briefly
    // hold twice the payload, which is most of the precompute's peak.
    let per_env: usize = domain
        .libraries
        .iter()
        .map(|l| 16 + l.candidates.len() * (3 + 4 * N_VARS + 8 * N_FEATURES) + 3 * l.best.len())
        .sum();
    let mut w = Writer(Vec::with_capacity((64 << 20) + per_env));
    for g in 0..2 {
        for k in 0..N_FEATURES {
            w.f64(domain.normalization.min[g][k]);
            w.f64(domain.normalization.max[g][k]);
        }
    }
    for lib in &domain.goal_only {
        w.u32(lib.controls.len() as u32);
        for (u, f) in lib.controls.iter().zip(&lib.own) {
            for v in u {
                w.f32(*v as f32);
            }
            w.features(f);
        }
    }
    w.u32(domain.env_ids.len() as u32);
    for (&id, lib) in domain.env_ids.iter().zip(&domain.libraries) {
        w.u32(id as u32);
        w.u8(lib.class as u8);
        w.u32(lib.solves);
        w.u32(lib.candidates.len() as u32);
        for c in &lib.candidates {
            match c.source {
                Source::GoalOnly(j) => {
                    w.u8(0);
                    w.u16(j);
                }
                Source::Specific(u) => {
                    w.u8(1);
                    for v in u {
                        w.f32(v);
                    }
                }
            }
            w.features(&c.raw);
            w.u8(c.strategy as u8);
        }
        w.u32(lib.best.len() as u32);
        for &b in &lib.best {
            w.u16(b);
        }
        w.bytes(&lib.strategy);
    }
    w.bytes(
        serde_json::to_string(&domain.stats)
            .expect("stats serialise")
            .as_bytes(),
    );
    w.0
}

fn decode(payload: &[u8], settings: &PrecomputeSettings) -> Result<Domain, CacheError> {
    let mut r = Reader {
        buf: payload,
        pos: 0,
    };
    let hypotheses = Hypotheses::grid(settings.theta_half_width);
    let mut normalization = Normalization::identity();
    for g in 0..2 {
        for k in 0..N_FEATURES {
            normalization.min[g][k] = r.f64()?;
            normalization.max[g][k] = r.f64()?;
        }
    }
    let mut goal_only = Vec::new();
    for _ in 0..2 {
        let n = r.len(hypotheses.len())?;
        if n != hypotheses.len() {
            return Err(CacheError::Malformed("goal-only library size"));
        }
        let mut controls = Vec::with_capacity(n);
        let mut own = Vec::with_capacity(n);
        for _ in 0..n {
            let mut u = [0.0; N_VARS];
            for v in u.iter_mut() {
                *v = r.f32()? as f64;
            }
            controls.push(u);
            own.push(r.features()?);
        }
        goal_only.push(GoalOnlyLibrary { controls, own });
    }
    let n_env = r.len(super::env::N_ENVIRONMENTS)?;
    let mut env_ids = Vec::with_capacity(n_env);
    let mut libraries = Vec::with_capacity(n_env);
    for _ in 0..n_env {
        env_ids.push(r.u32()? as usize);
        let class = *EnvClass::ALL
            .get(r.u8()? as usize)
            .ok_or(CacheError::Malformed("class"))?;
        let solves = r.u32()?;
        let nc = r.len(u16::MAX as usize)?;
        let mut candidates = Vec::with_capacity(nc);
        for _ in 0..nc {
            let source = match r.u8()? {
                0 => Source::GoalOnly(r.u16()?),
                1 => {
                    let mut u = [0.0f32; N_VARS];
                    for v in u.iter_mut() {
                        *v = r.f32()?;
                    }
                    Source::Specific(u)
                }
                _ => return Err(CacheError::Malformed("candidate source")),
            };
            let raw = r.features()?;
            let strategy =
                Strategy::from_index(r.u8()? as usize).ok_or(CacheError::Malformed("strategy"))?;
            candidates.push(Candidate {
                source,
                raw,
                strategy,
            });
        }
        let nb = r.len(hypotheses.len())?;
        let mut best = Vec::with_capacity(nb);
        for _ in 0..nb {
            best.push(r.u16()?);
        }
        let strategy = r.bytes()?.to_vec();
        libraries.push(EnvLibrary {
            class,
            candidates,
            best,
            strategy,
            solves,
        });
    }
    let stats: PrecomputeStats =
        serde_json::from_slice(r.bytes()?).map_err(|_| CacheError::Malformed("statistics"))?;
    if r.pos != payload.len() {
        return Err(CacheError::Malformed("trailing bytes"));
    }
    Ok(Domain {
        hypotheses,
        normalization,
        goal_only: goal_only
            .try_into()
            .map_err(|_| CacheError::Malformed("goals"))?,
        env_ids,
        libraries,
        stats,
    })
}

/// Loads the cached domain for these settings.
pub fn load(dir: &Path, settings: &PrecomputeSettings) -> Result<Domain, CacheError> {
    let file = path(dir);
    let data = match fs::read(&file) {
        Ok(d) => d,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(CacheError::Missing),
        Err(e) => return Err(e.into()),
    };
    let mut r = Reader { buf: &data, pos: 0 };
    if r.take(8).map_err(|_| CacheError::BadMagic)? != MAGIC {
        return Err(CacheError::BadMagic);
    }
    let version = r.u32()?;
    if version != FORMAT_VERSION {
        return Err(CacheError::Format(version));
    }
    if r.take(32)? != key(settings) {
        return Err(CacheError::Stale);
    }
    let len = r.u64()? as usize;
    let checksum: [u8; 32] = r.take(32)?.try_into().expect("32 bytes");
    let payload = r.take(len)?;
    if r.pos != data.len() {
        return Err(CacheError::Malformed("trailing bytes after payload"));
    }
    if *blake3::hash(payload).as_bytes() != checksum {
        return Err(CacheError::Corrupt);
    }
    decode(payload, settings)
}

/// Writes the domain atomically.
pub fn store(dir: &Path, settings: &PrecomputeSettings, domain: &Domain) -> std::io::Result<()> {
    fs::create_dir_all(dir)?;
    let payload = encode(domain);
    let tmp = dir.join(format!("{FILE_NAME}.tmp{}", std::process::id()));
    {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(MAGIC)?;
        f.write_all(&FORMAT_VERSION.to_le_bytes())?;
        f.write_all(&key(settings))?;
        f.write_all(&(payload.len() as u64).to_le_bytes())?;
        f.write_all(blake3::hash(&payload).as_bytes())?;
        f.write_all(&payload)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path(dir))
}

/// How a domain was obtained.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoadReport {
    pub cache_used: bool,
    /// Why the cache was not used, when it was not.
    pub cache_problem: Option<String>,
    pub seconds: f64,
    pub cache_file: PathBuf,
}

/// The domain from the cache when valid, else computed (progress as log
/// lines) and cached.
pub fn load_or_compute(
    dir: &Path,
    settings: &PrecomputeSettings,
    use_cache: bool,
) -> (Domain, LoadReport) {
    load_or_compute_observed(
        dir,
        settings,
        use_cache,
        &super::progress::LogLines::default(),
    )
}

/// [`load_or_compute`], a computation reporting to `progress`.
pub fn load_or_compute_observed(
    dir: &Path,
    settings: &PrecomputeSettings,
    use_cache: bool,
    progress: &dyn super::progress::Progress,
) -> (Domain, LoadReport) {
    let t = std::time::Instant::now();
    let file = path(dir);
    let problem = if use_cache {
        match load(dir, settings) {
            Ok(d) => {
                tracing::info!("loaded the precomputed domain from {}", file.display());
                return (
                    d,
                    LoadReport {
                        cache_used: true,
                        cache_problem: None,
                        seconds: t.elapsed().as_secs_f64(),
                        cache_file: file,
                    },
                );
            }
            Err(CacheError::Missing) => {
                tracing::info!("no cache at {}: computing", file.display());
                Some(CacheError::Missing.to_string())
            }
            Err(e) => {
                tracing::warn!(
                    "ignoring the cache at {}: {e}; rebuilding it",
                    file.display()
                );
                Some(e.to_string())
            }
        }
    } else {
        Some("cache disabled".to_string())
    };
    let domain = super::library::precompute_observed(settings, progress);
    if let Err(e) = store(dir, settings, &domain) {
        tracing::warn!("could not write the cache to {}: {e}", file.display());
    }
    (
        domain,
        LoadReport {
            cache_used: false,
            cache_problem: problem,
            seconds: t.elapsed().as_secs_f64(),
            cache_file: file,
        },
    )
}
