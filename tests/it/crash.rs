//! Crash safety: the real server (`exemplar serve`, a child process on a
//! reduced grid) serves simulated participants (`exemplar::simulate`, the
//! real HTTP journey) and is killed with SIGKILL mid-study, then restarted
//! on the same database, several times. Afterwards, and after every
//! restart: every answer the server acknowledged is stored, unchanged;
//! every participant resumed at their step and finished; no participant was
//! created twice; the conditions stay balanced.
//!
//! The quick tier runs a small version (12 participants, 2 kill–restart
//! cycles); the slow tier (`--include-ignored`, as in CI) the large one,
//! 200 participants and 5 cycles (`EXEMPLAR_CRASH_PARTICIPANTS`,
//! `EXEMPLAR_CRASH_CYCLES` change it; `scripts/crash-test.sh` runs it alone).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use exemplar::simulate::{Ack, AnswerModel, EntryMix, SimConfig};
use sqlx::SqlitePool;

const TOKEN: &str = "crash-test-admin-token-0123456789";

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name}={v:?} is not a count"))
        })
        .unwrap_or(default)
}

struct Server {
    dir: PathBuf,
    port: u16,
    child: Option<Child>,
    starts: usize,
}

impl Server {
    fn db(&self) -> PathBuf {
        self.dir.join("exemplar.db")
    }

    fn start(&mut self) {
        let log =
            std::fs::File::create(self.dir.join(format!("serve-{}.log", self.starts))).unwrap();
        self.starts += 1;
        let child = Command::new(env!("CARGO_BIN_EXE_exemplar"))
            .args(["serve", "--every", "150", "--bind"])
            .arg(format!("127.0.0.1:{}", self.port))
            .arg("--db")
            .arg(self.db())
            // The reduced grid's cache is shared by the runs of this test
            // (it is written atomically): its precompute is not the point.
            .arg("--cache-dir")
            .arg(Path::new(env!("CARGO_TARGET_TMPDIR")).join("crash-every150"))
            .arg("--config")
            .arg(self.dir.join("study.toml"))
            .env("EXEMPLAR_ADMIN_TOKEN", TOKEN)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        self.child = Some(child);
    }

    /// SIGKILL: no shutdown, no flush, no goodbye.
    fn kill(&mut self) {
        let mut child = self.child.take().expect("running");
        child.kill().unwrap();
        let status = child.wait().unwrap();
        assert!(!status.success(), "killed, not exited: {status:?}");
    }

    async fn wait_ready(&self, bound: Duration) -> Duration {
        let start = Instant::now();
        let client = reqwest::Client::new();
        let url = format!("http://127.0.0.1:{}/readyz", self.port);
        while start.elapsed() < bound {
            if let Ok(r) = client.get(&url).send().await
                && r.status() == reqwest::StatusCode::OK
            {
                return start.elapsed();
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let log = std::fs::read_to_string(self.dir.join(format!("serve-{}.log", self.starts - 1)))
            .unwrap_or_default();
        panic!("the server was not ready within {bound:?}; its log:\n{log}");
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The acknowledged answers recorded so far (JSON lines, written as they
/// arrive; a line being written at this moment is left for later).
pub fn recorded(path: &Path) -> Vec<Ack> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .filter(|l| l.ends_with('}'))
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// Checks that every acknowledged answer is stored as it was posted;
/// returns how many were checked.
pub async fn check_stored(pool: &SqlitePool, acks: &[Ack]) -> usize {
    for ack in acks {
        let (id, step): (i64, i64) =
            sqlx::query_as("SELECT id, step FROM participants WHERE token = ?")
                .bind(&ack.token)
                .fetch_optional(pool)
                .await
                .unwrap()
                .unwrap_or_else(|| {
                    panic!("the participant of an acknowledged answer is gone: {ack:?}")
                });
        let field = |k: &str| ack.fields.get(k).map(String::as_str).unwrap_or("");
        let missing = || format!("an acknowledged answer is not stored: {ack:?}");
        match ack.step.as_str() {
            "consent" | "instructions" => {
                let number = if ack.step == "consent" { 0 } else { 1 };
                assert!(step > number, "{} (participant at step {step})", missing());
            }
            "training" => {
                let (replays,): (i64,) = sqlx::query_as(
                    "SELECT replays FROM training_views WHERE participant_id = ? AND position = ?",
                )
                .bind(id)
                .bind(ack.index as i64)
                .fetch_optional(pool)
                .await
                .unwrap()
                .unwrap_or_else(|| panic!("{}", missing()));
                let posted: i64 = field("replays").parse().unwrap_or(0);
                assert_eq!(replays, posted, "changed: {ack:?}");
            }
            "test" => {
                let (choice, confidence): (i64, i64) = sqlx::query_as(
                    "SELECT choice_position, confidence FROM test_answers
                     WHERE participant_id = ? AND position = ?",
                )
                .bind(id)
                .bind(ack.index as i64)
                .fetch_optional(pool)
                .await
                .unwrap()
                .unwrap_or_else(|| panic!("{}", missing()));
                assert_eq!(choice.to_string(), field("choice"), "changed: {ack:?}");
                assert_eq!(
                    confidence.to_string(),
                    field("confidence"),
                    "changed: {ack:?}"
                );
            }
            "control" => {
                let (choice,): (String,) =
                    sqlx::query_as("SELECT choice FROM control_answers WHERE participant_id = ?")
                        .bind(id)
                        .fetch_optional(pool)
                        .await
                        .unwrap()
                        .unwrap_or_else(|| panic!("{}", missing()));
                assert_eq!(choice, field("choice"), "changed: {ack:?}");
            }
            "demographics" => {
                let (age, gender): (i64, String) =
                    sqlx::query_as("SELECT age, gender FROM demographics WHERE participant_id = ?")
                        .bind(id)
                        .fetch_optional(pool)
                        .await
                        .unwrap()
                        .unwrap_or_else(|| panic!("{}", missing()));
                assert_eq!(age.to_string(), field("age"), "changed: {ack:?}");
                assert_eq!(gender, field("gender"), "changed: {ack:?}");
            }
            other => panic!("unknown step {other:?} in {ack:?}"),
        }
    }
    acks.len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_mid_study_loses_no_acknowledged_answer_and_everyone_resumes() {
    crash_study(12, 2, 0.008).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "slow: 200 participants and 5 kills, a few minutes (scripts/crash-test.sh)"]
async fn sigkill_mid_study_at_scale_loses_no_acknowledged_answer_and_everyone_resumes() {
    crash_study(
        env_usize("EXEMPLAR_CRASH_PARTICIPANTS", 200),
        env_usize("EXEMPLAR_CRASH_CYCLES", 5),
        0.02,
    )
    .await;
}

/// `pace` scales the simulated people's pauses: the journeys must span the
/// kills, which come within the first seconds.
async fn crash_study(participants: usize, cycles: usize, pace: f64) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("study.toml"),
        format!(
            "[server]\narrivals_per_minute_per_address = 1000000\n\n[study]\ntarget_per_condition = {}\n",
            participants
        ),
    )
    .unwrap();
    let mut server = Server {
        dir: dir.path().to_path_buf(),
        // A port no other test can take while this server restarts.
        port: crate::one_server::restartable_port(),
        child: None,
        starts: 0,
    };
    server.start();
    let first = server.wait_ready(Duration::from_secs(600)).await;
    eprintln!(
        "first start (the reduced grid from its cache, or precomputed): ready after {first:.1?}"
    );

    let record = dir.path().join("acks.jsonl");
    let mut config = SimConfig::new(format!("http://127.0.0.1:{}", server.port).parse().unwrap());
    config.participants = participants;
    config.concurrency = participants;
    config.model = AnswerModel::Random;
    config.seed = 7;
    // MTurk-style links: a retried arrival whose answer was lost in a
    // crash resumes the same assignment instead of creating another.
    config.entry = EntryMix::Mturk;
    // Short human-like pauses: the journeys span the kills.
    config.pace = Some(pace);
    config.retry_budget = Duration::from_secs(120);
    config.max_duration = Duration::from_secs(900);
    config.record = Some(record.clone());
    let simulation = tokio::spawn(exemplar::simulate::run(config, None));

    let pool_of = |db: PathBuf| async move { exemplar::store::open_read_only(&db).await.unwrap() };
    let mut checked_at_restart = Vec::new();
    for cycle in 0..cycles {
        // Let some answers through, then kill mid-stream: first wait for
        // an answer acknowledged since the last start (on a loaded machine
        // 200 arrivals can take longer than the pause below), then a
        // while more.
        let acknowledged = recorded(&record).len();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
        while recorded(&record).len() == acknowledged && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let wait = Duration::from_millis(700 + 500 * (cycle as u64 % 3));
        tokio::time::sleep(wait).await;
        let before = recorded(&record);
        server.kill();
        // Everything acknowledged before the kill is on disk, as posted.
        let pool = pool_of(server.db()).await;
        checked_at_restart.push(check_stored(&pool, &before).await);
        pool.close().await;
        server.start();
        let ready = server.wait_ready(Duration::from_secs(120)).await;
        eprintln!(
            "cycle {}: killed after {} acknowledged answers; ready again after {ready:.1?}",
            cycle + 1,
            before.len()
        );
    }
    let summary = simulation.await.unwrap().unwrap();
    eprintln!(
        "{} participants: {} completed, {} refused, {} answers acknowledged, errors {:?}",
        summary.requested,
        summary.completed,
        summary.refused,
        summary.answers_acknowledged,
        summary.errors
    );
    assert!(
        checked_at_restart[0] > 0 && checked_at_restart.windows(2).all(|w| w[1] > w[0]),
        "a kill came before any new answer: {checked_at_restart:?}"
    );
    assert!(
        summary.answers_acknowledged > *checked_at_restart.last().unwrap(),
        "no answers after the last restart"
    );
    // Everyone resumed and finished.
    assert_eq!(
        summary.completed, participants,
        "{:?}",
        summary.participants
    );

    let pool = pool_of(server.db()).await;
    let checked = check_stored(&pool, &summary.acknowledged).await;
    assert_eq!(checked, summary.answers_acknowledged);
    // Each answer acknowledged once per step: no step was answered twice.
    let mut per_step: BTreeMap<(String, String, usize), usize> = BTreeMap::new();
    for a in &summary.acknowledged {
        *per_step
            .entry((a.token.clone(), a.step.clone(), a.index))
            .or_default() += 1;
    }
    assert!(
        per_step.values().all(|&n| n == 1),
        "a step acknowledged twice"
    );
    // One participant per simulated person, each finished, in balance.
    let rows: Vec<(String, String)> = sqlx::query_as("SELECT condition, status FROM participants")
        .fetch_all(&pool)
        .await
        .unwrap();
    assert_eq!(rows.len(), participants, "a participant was created twice");
    assert!(rows.iter().all(|(_, s)| s == "completed"), "{rows:?}");
    let mut per_condition: BTreeMap<String, usize> = exemplar::config::Config::default()
        .study
        .active_conditions
        .iter()
        .map(|c| (c.name().to_string(), 0))
        .collect();
    for (c, _) in &rows {
        *per_condition
            .get_mut(c)
            .unwrap_or_else(|| panic!("{c} is not an active condition")) += 1;
    }
    let (lo, hi) = (
        per_condition.values().min().unwrap(),
        per_condition.values().max().unwrap(),
    );
    eprintln!("per condition: {per_condition:?}");
    assert!(hi - lo <= 1, "conditions out of balance: {per_condition:?}");
    // The stored answers form a whole journey for everyone.
    let (tests, controls, demographics): (i64, i64, i64) = sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM test_answers), (SELECT COUNT(*) FROM control_answers),
                (SELECT COUNT(*) FROM demographics)",
    )
    .fetch_one(&pool)
    .await
    .unwrap();
    assert_eq!(controls as usize, participants);
    assert_eq!(demographics as usize, participants);
    assert_eq!(tests as usize % participants, 0);
    let integrity: (String,) = sqlx::query_as("PRAGMA integrity_check")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(integrity.0, "ok");
    pool.close().await;
}
