//! The precompute's disk cache: one file, `domain.bin`, whose header holds a
//! key (a BLAKE3 hash of every input: model constants, precompute settings,
//! format and algorithm versions), the payload's length and its BLAKE3
//! checksum; the payload is the domain in postcard (below). A file that is
//! truncated, corrupt, of another format version, built from other inputs,
//! or whose payload does not decode into a consistent domain is reported and
//! never trusted. Writes go to a temporary file that is renamed into place.
//!
//! Header: `EXEMPLAR`, the format version (u32 LE), the key (32 bytes), the
//! payload's length (u64 LE), its checksum (32 bytes); then the payload.

use std::fs;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::dynamics::Controls;
use super::env::EnvId;
use super::features::{Features, Normalization};
use super::hypotheses::Hypotheses;
use super::library::{
    Candidate, Domain, EnvLibrary, GoalOnlyLibrary, PrecomputeSettings, PrecomputeStats, Source,
};
use super::params::{self, N_VARS};
use super::strategy::{EnvClass, Strategy};

const MAGIC: &[u8; 8] = b"EXEMPLAR";
/// 1: a codec written by hand field by field; 2: postcard (below).
const FORMAT_VERSION: u32 = 2;
/// Bump whenever the precompute's algorithm changes its results.
pub const ALGORITHM_VERSION: u32 = 12;
pub const FILE_NAME: &str = "domain.bin";

/// The cache key of a precompute.
pub fn key(settings: &PrecomputeSettings) -> [u8; 32] {
    let mut settings = serde_json::to_value(settings).expect("settings serialise");
    // `[precompute] refine` keeps the name the key has always given it, so
    // that the caches, and the plan snapshots of running studies that name
    // their domain by this key, stay valid (a test pins the key).
    if let Some(map) = settings.as_object_mut()
        && let Some(refine) = map.remove("refine")
    {
        map.insert("refine_per_environment".into(), refine);
    }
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
    #[error("cache file's payload does not decode: {0}")]
    Decode(#[from] postcard::Error),
    #[error("cache file could not be read: {0}")]
    Io(#[from] std::io::Error),
}

// The payload: everything of a [`Domain`] but Θ, which the settings give,
// in postcard (serde's compact binary format with a specified, stable wire
// format: fields in order without names, integers as varints, floats as
// their little-endian bytes). The library's types carry no serde
// attributes: their shape on disk is declared here (serde's remote
// definitions, which the compiler checks field by field against the types),
// so a change to a stored type fails to compile until this file follows it
// (and FORMAT_VERSION with it).

/// The payload as written: borrowed from the domain.
#[derive(Serialize)]
struct PayloadOut<'a> {
    normalization: &'a Normalization,
    #[serde(serialize_with = "goal_only::serialize")]
    goal_only: &'a [GoalOnlyLibrary],
    env_ids: &'a [EnvId],
    #[serde(serialize_with = "libraries::serialize")]
    libraries: &'a [EnvLibrary],
    stats: &'a PrecomputeStats,
}

/// The payload as read: [`PayloadOut`]'s fields, owned.
#[derive(Deserialize)]
struct PayloadIn {
    normalization: Normalization,
    #[serde(deserialize_with = "goal_only::deserialize")]
    goal_only: Vec<GoalOnlyLibrary>,
    env_ids: Vec<EnvId>,
    #[serde(deserialize_with = "libraries::deserialize")]
    libraries: Vec<EnvLibrary>,
    stats: PrecomputeStats,
}

#[derive(Serialize, Deserialize)]
#[serde(remote = "GoalOnlyLibrary")]
struct GoalOnlyDef {
    #[serde(with = "controls")]
    controls: Vec<Controls>,
    own: Vec<Features>,
}

#[derive(Serialize, Deserialize)]
#[serde(remote = "EnvLibrary")]
struct EnvLibraryDef {
    class: EnvClass,
    #[serde(with = "candidates")]
    candidates: Vec<Candidate>,
    best: Vec<u16>,
    strategy: Vec<u8>,
    solves: u32,
}

#[derive(Serialize, Deserialize)]
#[serde(remote = "Candidate")]
struct CandidateDef {
    #[serde(with = "SourceDef")]
    source: Source,
    raw: Features,
    strategy: Strategy,
}

#[derive(Serialize, Deserialize)]
#[serde(remote = "Source")]
#[allow(clippy::large_enum_variant)] // as `Source`
enum SourceDef {
    GoalOnly(u16),
    Specific(#[serde(with = "array")] [f32; N_VARS]),
}

/// A module (de)serialising a `Vec` of `$ty` element by element through
/// `$with` (a remote definition or a module with `serialize` and
/// `deserialize`), for `#[serde(with = "...")]`.
macro_rules! seq_with {
    ($name:ident, $ty:ty, $with:ident) => {
        mod $name {
            use super::*;

            struct Out<'a>(&'a $ty);

            impl Serialize for Out<'_> {
                fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                    $with::serialize(self.0, s)
                }
            }

            struct In($ty);

            impl<'de> Deserialize<'de> for In {
                fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                    $with::deserialize(d).map(In)
                }
            }

            pub fn serialize<S: Serializer>(v: &[$ty], s: S) -> Result<S::Ok, S::Error> {
                s.collect_seq(v.iter().map(Out))
            }

            pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<$ty>, D::Error> {
                Ok(Vec::<In>::deserialize(d)?
                    .into_iter()
                    .map(|x| x.0)
                    .collect())
            }
        }
    };
}

seq_with!(goal_only, GoalOnlyLibrary, GoalOnlyDef);
seq_with!(libraries, EnvLibrary, EnvLibraryDef);
seq_with!(candidates, Candidate, CandidateDef);
seq_with!(controls, Controls, array);

/// Fixed-size arrays of any length, as tuples (serde's own impls stop at 32).
mod array {
    use std::fmt;
    use std::marker::PhantomData;

    use serde::de::{self, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer, T: Serialize, const N: usize>(
        a: &[T; N],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for x in a {
            t.serialize_element(x)?;
        }
        t.end()
    }

    pub fn deserialize<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de> + Copy + Default,
    {
        struct Array<T, const N: usize>(PhantomData<T>);

        impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for Array<T, N> {
            type Value = [T; N];

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "an array of {N} elements")
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
                let mut a = [T::default(); N];
                for (i, x) in a.iter_mut().enumerate() {
                    *x = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(a)
            }
        }

        d.deserialize_tuple(N, Array(PhantomData))
    }
}

fn decode(payload: &[u8], settings: &PrecomputeSettings) -> Result<Domain, CacheError> {
    let (p, rest): (PayloadIn, _) = postcard::take_from_bytes(payload)?;
    if !rest.is_empty() {
        return Err(CacheError::Malformed("trailing bytes"));
    }
    let hypotheses = Hypotheses::grid(settings.theta_half_width);
    let goal_only: [GoalOnlyLibrary; 2] = p
        .goal_only
        .try_into()
        .map_err(|_| CacheError::Malformed("goals"))?;
    if goal_only
        .iter()
        .any(|l| l.controls.len() != hypotheses.len() || l.own.len() != hypotheses.len())
    {
        return Err(CacheError::Malformed("goal-only library size"));
    }
    if p.env_ids.len() > super::env::N_ENVIRONMENTS || p.env_ids.len() != p.libraries.len() {
        return Err(CacheError::Malformed("number of environments"));
    }
    for lib in &p.libraries {
        if lib.candidates.len() > u16::MAX as usize
            || lib.best.len() > hypotheses.len()
            || lib.strategy.len() > hypotheses.len()
        {
            return Err(CacheError::Malformed("environment library size"));
        }
    }
    Ok(Domain {
        hypotheses,
        normalization: p.normalization,
        goal_only,
        env_ids: p.env_ids,
        libraries: p.libraries,
        stats: p.stats,
    })
}

/// Offset of the payload's length (u64) in the header, after the magic (8
/// bytes), the format version (4) and the key (32); the checksum (32)
/// follows it, then the payload.
pub const LENGTH_OFFSET: usize = 8 + 4 + 32;
/// Offset of the checksum in the header.
pub const CHECKSUM_OFFSET: usize = LENGTH_OFFSET + 8;
/// The header's length: where the payload starts.
pub const HEADER_LEN: usize = CHECKSUM_OFFSET + 32;

/// Checks the cache file's header without reading its payload: that it is
/// this build's format, was built from these settings, and is as long as
/// its header says (a preflight's question, which `load` answers fully).
/// Returns the payload's length in bytes.
pub fn peek(dir: &Path, settings: &PrecomputeSettings) -> Result<u64, CacheError> {
    use std::io::Read;
    let file = path(dir);
    let mut f = match fs::File::open(&file) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(CacheError::Missing),
        Err(e) => return Err(e.into()),
    };
    let size = f.metadata()?.len();
    let mut header = Vec::with_capacity(HEADER_LEN);
    Read::by_ref(&mut f)
        .take(HEADER_LEN as u64)
        .read_to_end(&mut header)?;
    check_header(&header, size.saturating_sub(HEADER_LEN as u64), settings)
}

/// Checks a cache file's header (its first [`HEADER_LEN`] bytes, or all of
/// a shorter file) against this build and these settings, and that the
/// payload after it is `payload_len` bytes as the header says. Returns
/// the payload's length.
fn check_header(
    header: &[u8],
    payload_len: u64,
    settings: &PrecomputeSettings,
) -> Result<u64, CacheError> {
    if header.get(..8) != Some(MAGIC) {
        return Err(CacheError::BadMagic);
    }
    if header.len() < HEADER_LEN {
        return Err(CacheError::Truncated);
    }
    let version = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(CacheError::Format(version));
    }
    if header[12..LENGTH_OFFSET] != key(settings) {
        return Err(CacheError::Stale);
    }
    let len = u64::from_le_bytes(
        header[LENGTH_OFFSET..CHECKSUM_OFFSET]
            .try_into()
            .expect("8 bytes"),
    );
    match payload_len.cmp(&len) {
        std::cmp::Ordering::Less => Err(CacheError::Truncated),
        std::cmp::Ordering::Greater => Err(CacheError::Malformed("trailing bytes after payload")),
        std::cmp::Ordering::Equal => Ok(len),
    }
}

/// Loads the cached domain for these settings.
pub fn load(dir: &Path, settings: &PrecomputeSettings) -> Result<Domain, CacheError> {
    let file = path(dir);
    let data = match fs::read(&file) {
        Ok(d) => d,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(CacheError::Missing),
        Err(e) => return Err(e.into()),
    };
    let header = &data[..data.len().min(HEADER_LEN)];
    check_header(
        header,
        data.len().saturating_sub(HEADER_LEN) as u64,
        settings,
    )?;
    let checksum = &header[CHECKSUM_OFFSET..];
    let payload = &data[HEADER_LEN..];
    // The checksum is computed on a second thread while the payload is
    // decoded (a warm start's two largest pieces of work after the read);
    // a payload whose checksum does not match is corrupt whatever its
    // decoding gave.
    let (sum_matches, decoded) = std::thread::scope(|scope| {
        let sum = scope.spawn(|| blake3::hash(payload).as_bytes() == checksum);
        let decoded = decode(payload, settings);
        (sum.join().expect("hashing does not panic"), decoded)
    });
    if !sum_matches {
        return Err(CacheError::Corrupt);
    }
    decoded
}

/// A writer that also counts and hashes what passes through it.
struct Hashing<W> {
    inner: W,
    hasher: blake3::Hasher,
    len: u64,
}

impl<W: Write> Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes the domain atomically. The payload is streamed to the file (no
/// copy of it in memory), hashed on the way; its length and checksum are
/// then written into the header.
pub fn store(dir: &Path, settings: &PrecomputeSettings, domain: &Domain) -> std::io::Result<()> {
    fs::create_dir_all(dir)?;
    let tmp = dir.join(format!("{FILE_NAME}.tmp{}", std::process::id()));
    let written = write_to(&tmp, settings, domain).and_then(|()| fs::rename(&tmp, path(dir)));
    if written.is_err() {
        // A half-written file on a full disk would hold on to the space.
        let _ = fs::remove_file(&tmp);
    }
    written
}

fn write_to(tmp: &Path, settings: &PrecomputeSettings, domain: &Domain) -> std::io::Result<()> {
    {
        let mut f = fs::File::create(tmp)?;
        f.write_all(MAGIC)?;
        f.write_all(&FORMAT_VERSION.to_le_bytes())?;
        f.write_all(&key(settings))?;
        f.write_all(&[0; HEADER_LEN - LENGTH_OFFSET])?;
        let payload = PayloadOut {
            normalization: &domain.normalization,
            goal_only: &domain.goal_only,
            env_ids: &domain.env_ids,
            libraries: &domain.libraries,
            stats: &domain.stats,
        };
        let out = BufWriter::with_capacity(
            1 << 20,
            Hashing {
                inner: f,
                hasher: blake3::Hasher::new(),
                len: 0,
            },
        );
        let out = postcard::to_io(&payload, out).map_err(std::io::Error::other)?;
        let Hashing {
            inner: mut f,
            hasher,
            len,
        } = out.into_inner().map_err(|e| e.into_error())?;
        f.seek(SeekFrom::Start(LENGTH_OFFSET as u64))?;
        f.write_all(&len.to_le_bytes())?;
        f.write_all(hasher.finalize().as_bytes())?;
        f.sync_all()?;
    }
    Ok(())
}

/// Whether the cache can be written in `dir`: it exists or can be
/// created, and takes a new file. The message names the directory.
pub fn check_dir_writable(dir: &Path) -> Result<(), String> {
    fs::create_dir_all(dir)
        .and_then(|()| crate::writable::probe(dir))
        .map_err(|e| {
            format!(
                "the cache directory {} is not writable ({e})",
                dir.display()
            )
        })
}

/// How a domain was obtained.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoadReport {
    pub cache_used: bool,
    /// Why the cache was not used, when it was not.
    pub cache_problem: Option<String>,
    /// Why a computed domain could not be cached (it is then served from
    /// memory, and the next start computes it again).
    pub cache_write_problem: Option<String>,
    pub seconds: f64,
    pub cache_file: PathBuf,
}

/// Whether a load may take the domain from a valid cache.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheUse {
    /// A valid cache is loaded; a missing or stale one is rebuilt.
    Reuse,
    /// Computed whatever the cache holds, and the cache rewritten
    /// (`--no-cache`).
    Recompute,
}

/// The domain from the cache when valid (and `cache` allows), else
/// computed (progress as log lines) and cached.
pub fn load_or_compute(
    dir: &Path,
    settings: &PrecomputeSettings,
    cache: CacheUse,
) -> (Domain, LoadReport) {
    load_or_compute_observed(dir, settings, cache, &super::progress::LogLines::default())
}

/// [`load_or_compute`], a computation reporting to `progress`.
pub fn load_or_compute_observed(
    dir: &Path,
    settings: &PrecomputeSettings,
    cache: CacheUse,
    progress: &dyn super::progress::Progress,
) -> (Domain, LoadReport) {
    let t = std::time::Instant::now();
    let file = path(dir);
    let problem = if cache == CacheUse::Reuse {
        match load(dir, settings) {
            Ok(d) => {
                tracing::info!("loaded the precomputed domain from {}", file.display());
                return (
                    d,
                    LoadReport {
                        cache_used: true,
                        cache_problem: None,
                        cache_write_problem: None,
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
    // Said before the long computation, so that whoever watches the start
    // can fix it for the next one.
    if let Err(e) = check_dir_writable(dir) {
        tracing::warn!(
            "{e}: the domain will be computed and served from memory, and the next start will compute it again; make the directory writable or give --cache-dir (EXEMPLAR_CACHE_DIR) a writable one"
        );
    }
    let domain = super::library::precompute_observed(settings, progress);
    let cache_write_problem = store(dir, settings, &domain).err().map(|e| {
        let problem = format!("could not write the cache to {}: {e}", file.display());
        tracing::warn!(
            "{problem}; the domain is served from memory, and the next start will compute it again"
        );
        problem
    });
    (
        domain,
        LoadReport {
            cache_used: false,
            cache_problem: problem,
            cache_write_problem,
            seconds: t.elapsed().as_secs_f64(),
            cache_file: file,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The full grid's key under the default settings. A change of the key
    /// rebuilds every cache once, and a running study then stores its plan
    /// again under a new snapshot (the snapshot names its domain by this
    /// key): intended with a new [`ALGORITHM_VERSION`], and then this
    /// value is updated with it; never as a side effect of renaming code.
    #[test]
    fn the_default_key_changes_only_with_the_algorithm() {
        assert_eq!(ALGORITHM_VERSION, 12);
        assert_eq!(
            hex::encode(key(&PrecomputeSettings::default())),
            "00745d49d2fea6b9344e3a6006e9d0cfdd753da48fa052eebfdacc4d110e8267"
        );
    }
}
