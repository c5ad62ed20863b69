//! The whole journey in headless Chromium, clicking as a person would, with
//! checks that the SVG animation plays (the yellow car moves, the trails
//! appear at the end) and that the replay control restarts it.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs
//! them). Set EXEMPLAR_SKIP_BROWSER=1 to skip on a machine without them.

#[path = "server/helpers.rs"]
#[allow(dead_code)]
mod helpers;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;

/// chromedriver on a free port of 127.0.0.1, ended when dropped.
struct Driver {
    child: Child,
    port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_driver() -> Option<Driver> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new("chromedriver")
        .arg(format!("--port={port}"))
        .arg("--allowed-ips=127.0.0.1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let driver = Driver { child, port };
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Some(driver);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    None
}

async fn browser(driver: &Driver, profile: &std::path::Path) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": "/usr/bin/chromium",
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--no-first-run", "--window-size=800,900",
                format!("--user-data-dir={}", profile.display()),
            ],
        }),
    );
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{}", driver.port))
        .await
        .expect("a WebDriver session")
}

/// What the first scene shows now: the ego car's animated position in scene
/// units, the trails' opacity, the camera's width, and the replays counted
/// in the form.
#[derive(Debug, Clone, PartialEq)]
struct SceneState {
    u: f64,
    v: f64,
    trails: f64,
    camera_width: f64,
    replays: String,
}

async fn scene_state(c: &Client) -> SceneState {
    let v = c
        .execute(
            r#"const scene = document.querySelector('svg.scene');
               const m = scene.querySelector('.car.ego').transform.animVal.getItem(0).matrix;
               const trails = getComputedStyle(scene.querySelector('.trails')).opacity;
               const camera = scene.querySelector('svg.camera').viewBox.animVal;
               const replays = document.querySelector('input[name=replays]').value;
               return [m.e, m.f, Number(trails), camera.width, replays];"#,
            vec![],
        )
        .await
        .unwrap();
    SceneState {
        u: v[0].as_f64().unwrap(),
        v: v[1].as_f64().unwrap(),
        trails: v[2].as_f64().unwrap(),
        camera_width: v[3].as_f64().unwrap(),
        replays: v[4].as_str().unwrap().to_string(),
    }
}

async fn click(c: &Client, css: &str) {
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("clicking {css}: {e}"));
}

#[tokio::test]
async fn a_person_takes_the_whole_journey_in_chromium_and_the_animation_plays_and_replays() {
    if std::env::var("EXEMPLAR_SKIP_BROWSER").is_ok_and(|v| v == "1") {
        eprintln!("skipped: EXEMPLAR_SKIP_BROWSER=1");
        return;
    }
    let driver = start_driver()
        .expect("chromedriver did not start: install chromium and chromium-driver, or set EXEMPLAR_SKIP_BROWSER=1");
    let app = helpers::spawn_app().await;
    let profile = tempfile::tempdir().unwrap();
    let c = browser(&driver, profile.path()).await;

    c.goto(&app.url("/?assignmentId=ASSIGNB&hitId=HITB&workerId=BROWSER1&turkSubmitTo=https%3A%2F%2Fworkersandbox.mturk.com"))
        .await
        .unwrap();
    click(&c, "input[name=agree]").await;
    click(&c, "button[type=submit]").await;
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::XPath("//h1[text()='Instructions']"))
        .await
        .unwrap();
    click(&c, "button[type=submit]").await;

    // The first example: the car moves, the trails appear at the end, and
    // the replay control restarts the motion.
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("svg.scene"))
        .await
        .unwrap();
    let early = scene_state(&c).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let later = scene_state(&c).await;
    assert!(
        later.u > early.u + 10.0,
        "the car does not move: {early:?} → {later:?}"
    );
    assert_eq!(later.trails, 0.0, "trails are hidden while the cars move");
    assert!(
        later.camera_width < 150.0,
        "the camera follows the car: {later:?}"
    );
    tokio::time::sleep(Duration::from_millis(5000)).await;
    let end = scene_state(&c).await;
    assert!(end.trails > 0.9, "the trails appear at the end: {end:?}");
    assert!(
        end.camera_width > later.camera_width,
        "the camera zooms out: {end:?}"
    );
    click(&c, "svg.scene .replay").await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let replayed = scene_state(&c).await;
    assert!(
        replayed.u < end.u - 10.0,
        "replay restarts the motion: {end:?} → {replayed:?}"
    );
    assert_eq!(
        replayed.trails, 0.0,
        "replay hides the trails again: {replayed:?}"
    );
    assert_eq!(replayed.replays, "1", "the replay is counted");
    tokio::time::sleep(Duration::from_millis(1200)).await;
    let moving = scene_state(&c).await;
    assert!(
        moving.u > replayed.u + 10.0,
        "the replay plays: {replayed:?} → {moving:?}"
    );

    // The rest of the journey, as a person clicks it.
    for _ in 0..40 {
        let h1 = c
            .find(Locator::Css("h1"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        if h1.starts_with("Example") {
            click(&c, "button[type=submit]").await;
        } else if h1.starts_with("Question") {
            if h1.starts_with("Question 1 ") {
                // Replaying an option does not choose it.
                click(&c, "#optionC_replay").await;
                let chosen = c
                    .execute(
                        "return document.querySelector('input[name=choice]:checked') !== null;",
                        vec![],
                    )
                    .await
                    .unwrap();
                assert_eq!(chosen, json!(false), "a replay chose an option");
            }
            click(&c, ".option label.choice").await;
            click(&c, "input[name=confidence][value='3']").await;
            click(&c, "button[type=submit]").await;
        } else if h1 == "One more question" {
            click(&c, "input[value='merge-or-forward']").await;
            click(&c, "button[type=submit]").await;
        } else if h1 == "About you" {
            c.find(Locator::Css("input[name=age]"))
                .await
                .unwrap()
                .send_keys("41")
                .await
                .unwrap();
            click(&c, "input[name=gender][value='male']").await;
            click(&c, "button[type=submit]").await;
        } else if h1 == "Thank you!" {
            break;
        } else {
            panic!("unexpected page {h1:?}");
        }
        // Wait for the next page (bounded).
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let now = match c.find(Locator::Css("h1")).await {
                Ok(e) => e.text().await.unwrap_or_default(),
                Err(_) => String::new(),
            };
            if !now.is_empty() && now != h1 {
                break;
            }
            assert!(Instant::now() < deadline, "stuck on {h1:?}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    let code = c
        .find(Locator::Css("#completion-code"))
        .await
        .expect("the completion page")
        .text()
        .await
        .unwrap();
    let form = c.find(Locator::Css("#mturk-submit")).await.unwrap();
    assert_eq!(
        form.attr("action").await.unwrap().as_deref(),
        Some("https://workersandbox.mturk.com/mturk/externalSubmit")
    );
    c.close().await.unwrap();

    let counts = app.counts().await;
    assert_eq!(counts.test_answers, 6);
    assert_eq!((counts.control_answers, counts.demographics), (1, 1));
    let (p,): (String,) = sqlx::query_as("SELECT completion_code FROM participants")
        .fetch_one(&app.state.pool)
        .await
        .unwrap();
    assert_eq!(p, code.trim());
    let (replays,): (i64,) =
        sqlx::query_as("SELECT replays FROM training_views WHERE position = 0")
            .fetch_one(&app.state.pool)
            .await
            .unwrap();
    assert_eq!(replays, 1, "the replay of the first example is stored");
    app.stop().await;
}
