//! The study server's configuration: one struct, read from an optional TOML
//! file and then from `EXEMPLAR_*` environment variables (which win), with
//! defaults that let `exemplar serve` run with neither.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::study::Condition;

/// Everything `exemplar serve` needs to know.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Address to listen on.
    pub bind: String,
    /// SQLite database file (created, with its directory, on first run).
    pub db: PathBuf,
    /// Precompute cache directory.
    pub cache_dir: PathBuf,
    /// File holding the HMAC key for worker ids. Kept outside the database so
    /// that a copy of the database alone does not re-identify workers; created
    /// (random, mode 0600) on first run. Default: `worker-id.key` beside the
    /// database.
    pub worker_key_file: Option<PathBuf>,
    /// The experimenter's side: credentials and sessions.
    pub admin: AdminConfig,
    /// Connection and request limits.
    pub server: ServerConfig,
    /// Compute only every K-th environment (1 = the full grid).
    pub every: u32,
    pub study: StudyConfig,
}

/// How long the server waits for clients, and how much it takes at once.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// A connection must send a request's whole header within this long
    /// (also the idle keep-alive timeout: a connection that sends nothing
    /// for this long is closed).
    pub header_read_timeout_secs: u64,
    /// A request must be answered within this long (408 otherwise).
    pub request_timeout_secs: u64,
    /// Requests handled at once; more wait their turn.
    pub max_concurrent_requests: usize,
    /// New arrivals (`GET /` with study parameters) one address may make
    /// per minute (and at once); more get 429 with Retry-After.
    pub arrivals_per_minute_per_address: u32,
    /// Behind a reverse proxy on this machine, take the client's address
    /// from the last `X-Forwarded-For` entry (the proxy's own view) instead
    /// of the connection's, which would be the proxy's for everyone.
    pub trust_forwarded_for: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            header_read_timeout_secs: 10,
            request_timeout_secs: 30,
            max_concurrent_requests: 512,
            arrivals_per_minute_per_address: 30,
            trust_forwarded_for: false,
        }
    }
}

/// The admin pages' credentials and browser sessions.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdminConfig {
    /// The admin token (also `EXEMPLAR_ADMIN_TOKEN`, which wins). When
    /// neither is set, one is generated on first start, printed once in
    /// the log, and only its SHA-256 kept in `token_file`. Never printed
    /// back (`serve --check-config` shows whether one is set).
    #[serde(serialize_with = "redacted")]
    pub token: Option<String>,
    /// Where a generated token's hash is kept; default:
    /// `admin-token.sha256` beside the database.
    pub token_file: Option<PathBuf>,
    /// A browser session (the login cookie) expires this long after login.
    pub session_minutes: u64,
    /// Mark the session cookie `Secure` (set when the server is reached
    /// over HTTPS, e.g. behind a TLS reverse proxy).
    pub secure_cookie: bool,
}

impl Default for AdminConfig {
    fn default() -> Self {
        AdminConfig {
            token: None,
            token_file: None,
            session_minutes: 8 * 60,
            secure_cookie: false,
        }
    }
}

/// What the study itself is: which conditions run, how many participants
/// each needs, how long an unfinished participant holds a slot.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudyConfig {
    /// Identifies the study: a worker may take part once per study (and mode).
    pub id: String,
    /// Conditions participants are assigned to (DESIGN §5 names).
    pub active_conditions: Vec<Condition>,
    /// Valid participants wanted per condition.
    pub target_per_condition: u32,
    /// An in-progress participant stops counting for the balance this long
    /// after their last answer.
    pub in_progress_cutoff_minutes: u64,
    /// Seed of everything random (question and option orders are derived
    /// from it and the participant).
    pub seed: u64,
    /// Prolific's completion code for this study (shown and used in the redirect).
    pub prolific_completion_code: String,
    /// Whether `/?direct=1` starts a debug session. Handy to try the study;
    /// switch it off for a live study (`direct_links = false`, or
    /// `EXEMPLAR_DIRECT_LINKS=0`), since anyone who finds the server could
    /// otherwise create debug participants.
    pub direct_links: bool,
}

/// A yes/no environment variable: 1/true/yes or 0/false/no.
fn parse_flag(name: &str, v: &str) -> anyhow::Result<bool> {
    match v {
        "1" | "true" | "yes" => Ok(true),
        "0" | "false" | "no" => Ok(false),
        _ => anyhow::bail!("{name} must be 0 or 1, not {v:?}"),
    }
}

fn redacted<S: serde::Serializer>(token: &Option<String>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(if token.is_some() { "(set)" } else { "(none)" })
}

impl Default for Config {
    fn default() -> Self {
        Config {
            bind: "127.0.0.1:3000".into(),
            db: PathBuf::from("./data/exemplar.db"),
            cache_dir: PathBuf::from("./data/cache"),
            worker_key_file: None,
            admin: AdminConfig::default(),
            server: ServerConfig::default(),
            every: 1,
            study: StudyConfig::default(),
        }
    }
}

impl Default for StudyConfig {
    fn default() -> Self {
        StudyConfig {
            id: "exemplar-driving-1".into(),
            active_conditions: Condition::ALL.to_vec(),
            target_per_condition: 30,
            in_progress_cutoff_minutes: 30,
            seed: 2018,
            prolific_completion_code: "EXEMPLAR".into(),
            direct_links: true,
        }
    }
}

/// Command-line overrides (each already merged with its env variable by clap).
#[derive(Debug, Default, Clone)]
pub struct Overrides {
    pub config_file: Option<PathBuf>,
    pub bind: Option<String>,
    pub db: Option<PathBuf>,
    pub cache_dir: Option<PathBuf>,
    pub every: Option<u32>,
}

impl Config {
    /// Defaults, then the TOML file (if any), then the environment, then
    /// the command line.
    pub fn load(overrides: &Overrides) -> anyhow::Result<Config> {
        let file = overrides
            .config_file
            .clone()
            .or_else(|| std::env::var_os("EXEMPLAR_CONFIG").map(PathBuf::from));
        let mut config = match &file {
            Some(path) => Config::from_toml_file(path)?,
            None => Config::default(),
        };
        config.apply_env(|k| std::env::var(k).ok())?;
        if let Some(b) = &overrides.bind {
            config.bind = b.clone();
        }
        if let Some(d) = &overrides.db {
            config.db = d.clone();
        }
        if let Some(c) = &overrides.cache_dir {
            config.cache_dir = c.clone();
        }
        if let Some(e) = overrides.every {
            config.every = e;
        }
        config.validate()?;
        Ok(config)
    }

    pub fn from_toml_file(path: &Path) -> anyhow::Result<Config> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the configuration file {}", path.display()))?;
        Config::from_toml(&text).with_context(|| format!("in {}", path.display()))
    }

    pub fn from_toml(text: &str) -> anyhow::Result<Config> {
        Ok(toml::from_str(text)?)
    }

    /// Applies `EXEMPLAR_*` variables; `get` abstracts the environment for tests.
    pub fn apply_env(&mut self, get: impl Fn(&str) -> Option<String>) -> anyhow::Result<()> {
        if let Some(v) = get("EXEMPLAR_BIND") {
            self.bind = v;
        }
        if let Some(v) = get("EXEMPLAR_DB") {
            self.db = v.into();
        }
        if let Some(v) = get("EXEMPLAR_CACHE_DIR") {
            self.cache_dir = v.into();
        }
        if let Some(v) = get("EXEMPLAR_WORKER_KEY_FILE") {
            self.worker_key_file = Some(v.into());
        }
        if let Some(v) = get("EXEMPLAR_ADMIN_TOKEN").filter(|v| !v.is_empty()) {
            self.admin.token = Some(v);
        }
        if let Some(v) = get("EXEMPLAR_ADMIN_SECURE_COOKIE") {
            self.admin.secure_cookie = parse_flag("EXEMPLAR_ADMIN_SECURE_COOKIE", &v)?;
        }
        if let Some(v) = get("EXEMPLAR_STUDY_ID") {
            self.study.id = v;
        }
        if let Some(v) = get("EXEMPLAR_CONDITIONS") {
            self.study.active_conditions = v
                .split(',')
                .map(|s| s.trim().parse::<Condition>())
                .collect::<Result<_, _>>()
                .context("EXEMPLAR_CONDITIONS")?;
        }
        if let Some(v) = get("EXEMPLAR_TARGET_PER_CONDITION") {
            self.study.target_per_condition = v.parse().context("EXEMPLAR_TARGET_PER_CONDITION")?;
        }
        if let Some(v) = get("EXEMPLAR_IN_PROGRESS_CUTOFF_MINUTES") {
            self.study.in_progress_cutoff_minutes =
                v.parse().context("EXEMPLAR_IN_PROGRESS_CUTOFF_MINUTES")?;
        }
        if let Some(v) = get("EXEMPLAR_SEED") {
            self.study.seed = v.parse().context("EXEMPLAR_SEED")?;
        }
        if let Some(v) = get("EXEMPLAR_PROLIFIC_COMPLETION_CODE") {
            self.study.prolific_completion_code = v;
        }
        if let Some(v) = get("EXEMPLAR_TRUST_FORWARDED_FOR") {
            self.server.trust_forwarded_for = parse_flag("EXEMPLAR_TRUST_FORWARDED_FOR", &v)?;
        }
        if let Some(v) = get("EXEMPLAR_DIRECT_LINKS") {
            self.study.direct_links = parse_flag("EXEMPLAR_DIRECT_LINKS", &v)?;
        }
        Ok(())
    }

    /// The configuration as `serve --check-config` prints it (the admin
    /// token shown only as whether it is set).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("the configuration serialises")
    }

    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            !self.study.active_conditions.is_empty(),
            "at least one condition must be active"
        );
        anyhow::ensure!(self.every >= 1, "every must be at least 1");
        anyhow::ensure!(!self.study.id.is_empty(), "the study id must not be empty");
        if let Some(t) = &self.admin.token {
            anyhow::ensure!(
                t.len() >= 16,
                "the admin token must be at least 16 characters long (it guards every answer)"
            );
        }
        let s = &self.server;
        anyhow::ensure!(
            s.header_read_timeout_secs >= 1 && s.request_timeout_secs >= 1,
            "server.header_read_timeout_secs and server.request_timeout_secs must be at least 1"
        );
        anyhow::ensure!(
            s.max_concurrent_requests >= 1 && s.arrivals_per_minute_per_address >= 1,
            "server.max_concurrent_requests and server.arrivals_per_minute_per_address must be at least 1"
        );
        anyhow::ensure!(
            self.admin.session_minutes >= 1,
            "admin.session_minutes must be at least 1"
        );
        Ok(())
    }

    pub fn worker_key_path(&self) -> PathBuf {
        self.worker_key_file.clone().unwrap_or_else(|| {
            self.db
                .parent()
                .map(|p| p.join("worker-id.key"))
                .unwrap_or_else(|| PathBuf::from("worker-id.key"))
        })
    }

    pub fn admin_token_path(&self) -> PathBuf {
        self.admin.token_file.clone().unwrap_or_else(|| {
            self.db
                .parent()
                .map(|p| p.join("admin-token.sha256"))
                .unwrap_or_else(|| PathBuf::from("admin-token.sha256"))
        })
    }

    pub fn in_progress_cutoff(&self) -> Duration {
        Duration::from_secs(self.study.in_progress_cutoff_minutes * 60)
    }
}

/// Reads the worker-id HMAC key, creating a random one on first run.
pub fn load_or_create_key(path: &Path) -> anyhow::Result<Vec<u8>> {
    use rand::RngCore;
    match std::fs::read(path) {
        Ok(bytes) => {
            let key = hex::decode(String::from_utf8_lossy(&bytes).trim())
                .with_context(|| format!("the key file {} is not hex", path.display()))?;
            anyhow::ensure!(
                key.len() >= 16,
                "the key in {} is too short",
                path.display()
            );
            Ok(key)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
            }
            let mut key = vec![0u8; 32];
            rand::rng().fill_bytes(&mut key);
            write_private(path, hex::encode(&key).as_bytes())
                .with_context(|| format!("writing the key file {}", path.display()))?;
            tracing::info!("created the worker-id key {}", path.display());
            Ok(key)
        }
        Err(e) => Err(e).with_context(|| format!("reading the key file {}", path.display())),
    }
}

/// Writes a private file (mode 0600) atomically: a temporary file in the
/// same directory, synced, then renamed over `path`, so that a crash leaves
/// either no file or the whole one, never a truncated one.
pub fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let result = (|| {
        let mut f = options.open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the directory is synced.
        std::fs::File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_need_no_file_and_no_environment() {
        let c = Config::default();
        assert_eq!(c.bind, "127.0.0.1:3000");
        assert_eq!(c.db, PathBuf::from("./data/exemplar.db"));
        assert_eq!(c.cache_dir, PathBuf::from("./data/cache"));
        assert_eq!(c.study.active_conditions.len(), 9);
        assert_eq!(c.in_progress_cutoff(), Duration::from_secs(1800));
        assert_eq!(c.worker_key_path(), PathBuf::from("./data/worker-id.key"));
        c.validate().unwrap();
    }

    #[test]
    fn toml_then_environment_override_the_defaults() {
        let mut c = Config::from_toml(
            "bind = \"127.0.0.1:8080\"\n[study]\nactive_conditions = [\"exact\", \"random\"]\ntarget_per_condition = 5\n",
        )
        .unwrap();
        assert_eq!(c.bind, "127.0.0.1:8080");
        assert_eq!(
            c.study.active_conditions,
            vec![Condition::Exact, Condition::Random]
        );
        c.apply_env(|k| match k {
            "EXEMPLAR_BIND" => Some("127.0.0.1:9".into()),
            "EXEMPLAR_ADMIN_TOKEN" => Some("a-secret-of-some-length".into()),
            "EXEMPLAR_CONDITIONS" => Some("coverage-random, coverage-noise".into()),
            _ => None,
        })
        .unwrap();
        assert_eq!(c.bind, "127.0.0.1:9");
        assert_eq!(c.admin.token.as_deref(), Some("a-secret-of-some-length"));
        assert_eq!(
            c.study.active_conditions,
            vec![Condition::CoverageRandom, Condition::CoverageNoise]
        );
        assert_eq!(c.study.target_per_condition, 5);
    }

    #[test]
    fn the_documented_example_file_parses_to_the_defaults() {
        let c = Config::from_toml(include_str!("../docs/study.example.toml")).unwrap();
        let d = Config::default();
        assert_eq!((c.bind, c.db, c.cache_dir), (d.bind, d.db, d.cache_dir));
        assert_eq!(c.study.active_conditions, d.study.active_conditions);
        assert_eq!(c.study.seed, d.study.seed);
        assert_eq!(c.study.id, d.study.id);
    }

    #[test]
    fn unknown_keys_and_conditions_are_rejected() {
        assert!(Config::from_toml("bnd = \"x\"").is_err());
        assert!(Config::from_toml("[study]\nactive_conditions = [\"nope\"]").is_err());
        let mut c = Config::default();
        assert!(c.apply_env(|_| Some("nope".into())).is_err());
    }

    #[test]
    fn the_worker_key_is_created_once_and_then_reused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/worker.key");
        let a = load_or_create_key(&path).unwrap();
        let b = load_or_create_key(&path).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 32);
    }
}
