//! The configuration of every command: one struct, built from defaults,
//! then an optional TOML file, then `EXEMPLAR_*` environment variables, then
//! the command line (each later source wins; each variable is read once,
//! here). The defaults let `exemplar serve` run with no file and no
//! environment. Besides the server's own settings it carries the domain's
//! (the precompute's) and teaching's, so that `serve`, `select`,
//! `evaluate`, `pilot` and `precompute` compute the same thing from the
//! same settings.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::driving::hypotheses::Hypotheses;
use crate::driving::library::{PrecomputeSettings, PrecomputeTuning};
use crate::study::Condition;
use crate::teaching::{AmbiguousScenes, QuestionRule, TeachingConfig};

mod env;
mod keys;

use crate::driving::env::EnvId;
pub use env::merge_keys;
use env::{Env, section_env};
pub use keys::{create_key, load_or_create_key, read_key, write_private};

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
    /// The precompute's accuracy/speed settings (part of the cache key).
    pub precompute: PrecomputeTuning,
    /// Teaching's settings: how the training sequences and test questions
    /// are selected (the plan `serve` shows, `select` prints).
    pub teaching: TeachingSettings,
    pub study: StudyConfig,
    /// Fault injection for tests; never in a live configuration (`serve`
    /// warns at start-up, [`Config::test_only_settings`]). Shown by
    /// `serve --check-config` only when set.
    #[serde(skip_serializing_if = "TestingConfig::is_unset")]
    pub testing: TestingConfig,
}

/// `[testing]`: settings that make the server fail on purpose, for tests.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TestingConfig {
    /// Caps the database at this many pages (SQLite's `max_page_count`,
    /// applied to the writer's connection once the migrations have run):
    /// a write that needs a page beyond it fails as on a full disk.
    pub max_page_count: Option<u64>,
}

impl TestingConfig {
    pub fn is_unset(&self) -> bool {
        *self == TestingConfig::default()
    }
}

/// Checks a relative refinement gain (also the command line's parser).
pub fn check_min_gain(v: f64) -> Result<f64, String> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is out of range: a relative gain in [0, 1)"))
    }
}

/// Teaching's settings as a configuration file holds them; see
/// [`TeachingConfig`] for each one's meaning. Defaults: the study's
/// ([`TeachingConfig::default`]).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeachingSettings {
    /// Seed of teaching's random draws (random baselines, test questions);
    /// not the study's seed (`study.seed`: participants' orders).
    pub seed: u64,
    /// Coverage starts once the next example would raise P by less than
    /// this; in (0, 1).
    pub epsilon: f64,
    /// Least reward-based distance (under θ*) of a test question's wrong
    /// options from θ*'s trajectory.
    pub question_threshold: f64,
    /// The reward function to teach, a member of Θ (none: the domain's θ*).
    pub theta_star: Option<[f64; 5]>,
    pub max_examples: usize,
    /// Candidate values of τ and λ.
    pub parameter_grid: Vec<f64>,
    pub min_rise: f64,
    pub random_length: usize,
    pub random_sequences: usize,
    /// How the test questions are chosen: "paper" (§6.1, the default) or
    /// "discriminative" (the eligible questions that best tell the user
    /// models apart; docs/teaching.md).
    pub questions: QuestionRule,
    /// A fit file (`exemplar fit --json`) whose best model, at its fitted
    /// τ/λ, selects the `fitted` condition's sequence (none: no `fitted`
    /// condition).
    pub fitted: Option<PathBuf>,
    /// δ: an environment where θ*'s optimum beats every trajectory of
    /// another strategy by less than this reward is *ambiguous*; `precompute`
    /// counts them and `select` names the plan's scenes that are
    /// (driving::margins). > 0.
    pub margin: f64,
    /// "report" (select as the paper does, and list the plan's ambiguous
    /// scenes) or "avoid" (never show one).
    pub ambiguous: AmbiguousScenes,
}

impl Default for TeachingSettings {
    fn default() -> Self {
        let t = TeachingConfig::default();
        TeachingSettings {
            seed: t.seed,
            epsilon: t.epsilon,
            question_threshold: t.question_threshold,
            theta_star: None,
            max_examples: t.max_examples,
            parameter_grid: t.parameter_grid,
            min_rise: t.min_rise,
            random_length: t.random_length,
            random_sequences: t.random_sequences,
            questions: t.questions,
            fitted: None,
            margin: t.margin,
            ambiguous: t.ambiguous,
        }
    }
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
    /// The study's title on the landing page (what a worker previews).
    pub title: String,
    /// How long the study takes, as the landing page says it.
    pub time_estimate: String,
    /// A line about payment on the landing page (empty: none shown).
    pub payment: String,
    /// The consent text, a Markdown file (none: the built-in placeholder,
    /// which no ethics board approved). Also the instructions' opening and
    /// the completion page's message. Read and rendered at start-up
    /// (`web::texts`); relative paths are from the working directory.
    pub consent_file: Option<PathBuf>,
    pub instructions_file: Option<PathBuf>,
    pub completion_file: Option<PathBuf>,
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
            precompute: PrecomputeTuning::default(),
            teaching: TeachingSettings::default(),
            study: StudyConfig::default(),
            testing: TestingConfig::default(),
        }
    }
}

/// The Prolific completion code of the defaults: a placeholder, which a
/// real study replaces with its own (`exemplar preflight` checks).
pub const DEFAULT_PROLIFIC_CODE: &str = "EXEMPLAR";

impl Default for StudyConfig {
    fn default() -> Self {
        StudyConfig {
            id: "exemplar-driving-1".into(),
            active_conditions: Condition::ALL.to_vec(),
            target_per_condition: 30,
            in_progress_cutoff_minutes: 30,
            seed: 2018,
            prolific_completion_code: DEFAULT_PROLIFIC_CODE.into(),
            direct_links: true,
            title: "How does a self-driving car drive?".into(),
            time_estimate: "about 10 minutes".into(),
            payment: String::new(),
            consent_file: None,
            instructions_file: None,
            completion_file: None,
        }
    }
}

impl Config {
    /// Defaults, then the TOML file (`file`, else `EXEMPLAR_CONFIG`, else
    /// none), then the environment, then the command line (`command_line`
    /// sets what its options give); validated.
    pub fn load(
        file: Option<&Path>,
        command_line: impl FnOnce(&mut Config) -> anyhow::Result<()>,
    ) -> anyhow::Result<Config> {
        Config::load_from(file, |k| std::env::var(k).ok(), command_line)
    }

    /// [`Config::load`] with the environment abstracted (for tests).
    pub fn load_from(
        file: Option<&Path>,
        env: impl Fn(&str) -> Option<String>,
        command_line: impl FnOnce(&mut Config) -> anyhow::Result<()>,
    ) -> anyhow::Result<Config> {
        let file = file.map(Path::to_path_buf).or_else(|| {
            env("EXEMPLAR_CONFIG")
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        });
        let mut config = match &file {
            Some(path) => Config::from_toml_file(path)?,
            None => Config::default(),
        };
        config.apply_env(env)?;
        command_line(&mut config)?;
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

    /// Applies `EXEMPLAR_*` variables; `get` abstracts the environment for
    /// tests. (`EXEMPLAR_CONFIG` is read by [`Config::load`].)
    pub fn apply_env(&mut self, get: impl Fn(&str) -> Option<String>) -> anyhow::Result<()> {
        let env = Env(get);
        env.set("EXEMPLAR_BIND", &mut self.bind)?;
        env.set("EXEMPLAR_DB", &mut self.db)?;
        env.set("EXEMPLAR_CACHE_DIR", &mut self.cache_dir)?;
        if let Some(v) = (env.0)("EXEMPLAR_WORKER_KEY_FILE") {
            self.worker_key_file = Some(v.into());
        }
        env.set("EXEMPLAR_EVERY", &mut self.every)?;
        if let Some(v) = (env.0)("EXEMPLAR_ADMIN_TOKEN").filter(|v| !v.is_empty()) {
            self.admin.token = Some(v);
        }
        env.set_flag(
            "EXEMPLAR_ADMIN_SECURE_COOKIE",
            &mut self.admin.secure_cookie,
        )?;
        let study = &mut self.study;
        env.set("EXEMPLAR_STUDY_ID", &mut study.id)?;
        env.set_list("EXEMPLAR_CONDITIONS", &mut study.active_conditions)?;
        env.set(
            "EXEMPLAR_TARGET_PER_CONDITION",
            &mut study.target_per_condition,
        )?;
        env.set(
            "EXEMPLAR_IN_PROGRESS_CUTOFF_MINUTES",
            &mut study.in_progress_cutoff_minutes,
        )?;
        env.set("EXEMPLAR_SEED", &mut study.seed)?;
        env.set(
            "EXEMPLAR_PROLIFIC_COMPLETION_CODE",
            &mut study.prolific_completion_code,
        )?;
        env.set_flag("EXEMPLAR_DIRECT_LINKS", &mut study.direct_links)?;
        env.set("EXEMPLAR_STUDY_TITLE", &mut study.title)?;
        env.set("EXEMPLAR_TIME_ESTIMATE", &mut study.time_estimate)?;
        env.set("EXEMPLAR_PAYMENT", &mut study.payment)?;
        for (name, slot) in [
            ("EXEMPLAR_CONSENT_FILE", &mut study.consent_file),
            ("EXEMPLAR_INSTRUCTIONS_FILE", &mut study.instructions_file),
            ("EXEMPLAR_COMPLETION_FILE", &mut study.completion_file),
        ] {
            // Set to the empty string: back to the built-in text.
            if let Some(v) = (env.0)(name) {
                *slot = (!v.trim().is_empty()).then(|| PathBuf::from(v.trim()));
            }
        }
        env.set_flag(
            "EXEMPLAR_TRUST_FORWARDED_FOR",
            &mut self.server.trust_forwarded_for,
        )?;
        section_env("precompute", &mut self.precompute, &env.0)?;
        section_env("teaching", &mut self.teaching, &env.0)
    }

    /// The precompute the configuration describes.
    pub fn precompute_settings(&self) -> PrecomputeSettings {
        let mut s = PrecomputeSettings {
            tuning: self.precompute.clone(),
            ..PrecomputeSettings::default()
        };
        if self.every > 1 {
            s.environments = Some(EnvId::every(self.every as usize));
        }
        s
    }

    /// Teaching's configuration, its θ* resolved to an index of Θ and every
    /// value checked, before any expensive work.
    pub fn teaching_config(&self) -> anyhow::Result<TeachingConfig> {
        let t = &self.teaching;
        let hyps = Hypotheses::grid(PrecomputeSettings::default().theta_half_width);
        let target = t
            .theta_star
            .map(|theta| target_index(&hyps, &theta))
            .transpose()?;
        let config = TeachingConfig {
            seed: t.seed,
            epsilon: t.epsilon,
            question_threshold: t.question_threshold,
            target,
            max_examples: t.max_examples,
            parameter_grid: t.parameter_grid.clone(),
            min_rise: t.min_rise,
            random_length: t.random_length,
            random_sequences: t.random_sequences,
            questions: t.questions,
            margin: t.margin,
            ambiguous: t.ambiguous,
            fitted: t
                .fitted
                .as_deref()
                .map(|path| {
                    let ours = crate::study::fit::fitted::DomainIdentity {
                        key: hex::encode(crate::driving::cache::key(&self.precompute_settings())),
                        hypotheses: hyps.len(),
                        theta_star_index: hyps.star,
                        theta_star: hyps.thetas[hyps.star].to_vec(),
                    };
                    crate::study::fit::fitted::read(path, &ours)
                })
                .transpose()
                .map_err(|e| anyhow::anyhow!("teaching.fitted: {e}"))?,
        };
        config
            .validate(hyps.len())
            .map_err(|e| anyhow::anyhow!("teaching: {e}"))?;
        Ok(config)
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
        anyhow::ensure!(self.every >= 1, "every must be at least 1, not 0");
        anyhow::ensure!(
            self.teaching.fitted.is_some()
                || !self.study.active_conditions.contains(&Condition::Fitted),
            "the condition fitted is active but teaching.fitted names no fit file: set [teaching] fitted = \"FIT.json\" (from `exemplar fit --json`) or drop fitted from study.active_conditions"
        );
        check_min_gain(self.precompute.refine_min_gain)
            .map_err(|e| anyhow::anyhow!("precompute.refine_min_gain {e}"))?;
        crate::driving::margins::check_margin(self.teaching.margin)
            .map_err(|e| anyhow::anyhow!("teaching.margin {e}"))?;
        self.teaching_config()?;
        anyhow::ensure!(!self.study.id.is_empty(), "the study id must not be empty");
        anyhow::ensure!(
            !self.study.title.trim().is_empty() && !self.study.time_estimate.trim().is_empty(),
            "study.title and study.time_estimate must not be empty (the landing page shows them)"
        );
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

    /// The test-only settings present (`[testing]`), each as `name =
    /// value`: none in a live configuration.
    pub fn test_only_settings(&self) -> Vec<String> {
        let mut set = Vec::new();
        if let Some(n) = self.testing.max_page_count {
            set.push(format!("testing.max_page_count = {n}"));
        }
        set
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

/// The index in Θ of `theta` (compared to 1e-9, relative).
fn target_index(hyps: &Hypotheses, theta: &[f64; 5]) -> anyhow::Result<usize> {
    hyps.thetas
        .iter()
        .position(|t| {
            t.iter()
                .zip(theta)
                .all(|(a, b)| (a - b).abs() <= 1e-9 * a.abs().max(1.0))
        })
        .ok_or_else(|| {
            anyhow::anyhow!(
                "teaching.theta_star {theta:?} is not in Θ: Θ has {} hypotheses, the distance weight fixed at {} and the others θ*ₖ·2^j, j ∈ {:?}",
                hyps.len(),
                hyps.theta_star()[0],
                hyps.exponents
            )
        })
}

#[cfg(test)]
mod tests;
