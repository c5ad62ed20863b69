//! The browser tests' tools: chromedriver and a Chromium session, screen
//! sizes, and the page checks run inside the page (overflow, axe-core,
//! touch targets, the scenes' framing).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::Value;

/// chromedriver on a free port of 127.0.0.1, ended when dropped.
pub struct Driver {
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

pub fn driver() -> Driver {
    start_driver().expect(
        "chromedriver did not start: install Debian's chromium and chromium-driver, or set EXEMPLAR_SKIP_BROWSER=1",
    )
}

/// A headless Chromium session (its own empty profile), 1280×800 to start.
/// Scrollbars hidden: on a phone they overlay the page, and the width
/// checks compare the page with the viewport.
pub struct Browser {
    pub c: Client,
    _profile: tempfile::TempDir,
}

pub async fn browser(driver: &Driver) -> Browser {
    let profile = tempfile::tempdir().unwrap();
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        serde_json::json!({
            "binary": "/usr/bin/chromium",
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--no-first-run", "--window-size=1280,800",
                format!("--user-data-dir={}", profile.path().display()),
            ],
        }),
    );
    let c = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{}", driver.port))
        .await
        .expect("a WebDriver session");
    Browser {
        c,
        _profile: profile,
    }
}

/// The screens every page must fit (CSS px): phones from 320 up, a laptop.
pub const SCREENS: [(u32, u32); 5] = [(320, 640), (360, 740), (390, 844), (414, 896), (1280, 800)];
/// The screens axe-core runs at (the "Must reach").
pub const AXE_SCREENS: [(u32, u32); 3] = [(320, 640), (390, 844), (1280, 800)];
pub const PHONE: (u32, u32) = (390, 844);
pub const LAPTOP: (u32, u32) = (1280, 800);

/// Resizes the window so that the page's viewport is `w`×`h` CSS px.
pub async fn set_viewport(c: &Client, (w, h): (u32, u32)) {
    c.set_window_size(w, h).await.unwrap();
    // Whatever the window adds around the page, take it off.
    let inner = c
        .execute("return [window.innerWidth, window.innerHeight];", vec![])
        .await
        .unwrap();
    let (iw, ih) = (
        inner[0].as_u64().unwrap() as u32,
        inner[1].as_u64().unwrap() as u32,
    );
    if (iw, ih) != (w, h) {
        c.set_window_size(w + (w - iw.min(w)), h + (h - ih.min(h)))
            .await
            .unwrap();
    }
    let inner = c
        .execute("return window.innerWidth;", vec![])
        .await
        .unwrap();
    assert_eq!(
        inner.as_u64(),
        Some(u64::from(w)),
        "the viewport is {w} wide"
    );
}

pub async fn js(c: &Client, script: &str) -> Value {
    c.execute(script, vec![])
        .await
        .unwrap_or_else(|e| panic!("{e}: {script}"))
}

pub async fn h1(c: &Client) -> String {
    match c.find(Locator::Css("h1")).await {
        Ok(e) => e.text().await.unwrap_or_default(),
        Err(_) => String::new(),
    }
}

pub async fn click(c: &Client, css: &str) {
    c.wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{css}: {e}"))
        .click()
        .await
        .unwrap_or_else(|e| panic!("clicking {css}: {e}"));
}

/// Waits (bounded) until the page's heading is no longer `from`.
pub async fn wait_for_next_page(c: &Client, from: &str) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let now = h1(c).await;
        if !now.is_empty() && now != from {
            return;
        }
        assert!(Instant::now() < deadline, "stuck on {from:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The page wider than its viewport, if it is: "scroll width > viewport".
pub async fn overflow(c: &Client) -> Option<String> {
    let v = js(
        c,
        "const d = document.documentElement;
         const wide = Array.from(document.querySelectorAll('body *'))
             .filter(e => e.getBoundingClientRect().right > d.clientWidth + 0.5)
             .slice(0, 3).map(e => e.tagName + '.' + e.className.baseVal + e.className);
         return [d.scrollWidth, d.clientWidth, wide.join(' ')];",
    )
    .await;
    let (scroll, client) = (v[0].as_u64().unwrap(), v[1].as_u64().unwrap());
    (scroll > client).then(|| format!("{scroll} px wide in {client} (widest: {})", v[2]))
}

/// axe-core 4.14.1 (tests/fixtures/axe/), with WCAG 2.2's target-size on.
const AXE: &str = include_str!("../fixtures/axe/axe.min.js");

/// The violations of impact serious or critical on the page, one line each.
pub async fn axe_serious(c: &Client) -> Vec<String> {
    js(c, AXE).await;
    let v = c
        .execute_async(
            "const done = arguments[arguments.length - 1];
             axe.run(document, {resultTypes: ['violations'], rules: {'target-size': {enabled: true}}})
                .then(r => done(r.violations
                    .filter(v => v.impact === 'serious' || v.impact === 'critical')
                    .map(v => v.id + ' (' + v.impact + '): ' + v.nodes.slice(0, 3)
                        .map(n => n.html.slice(0, 120)).join(' | '))))
                .catch(e => done(['axe failed: ' + e]));",
            vec![],
        )
        .await
        .expect("axe ran");
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

/// Controls smaller than a touch target: every button, link outside a
/// sentence, form field and label at least 24×24 CSS px (WCAG 2.2 AA), and
/// on a phone the Replay buttons and the answers' labels 44 px tall.
pub async fn small_targets(c: &Client, phone: bool) -> Vec<String> {
    let v = js(
        c,
        &format!(
            "const phone = {phone};
             const out = [];
             const all = document.querySelectorAll(
                 'button, a[href], input:not([type=hidden]), select, textarea, label');
             for (const el of all) {{
                 const r = el.getBoundingClientRect();
                 if (r.width === 0 && r.height === 0) continue;
                 // Links inside a sentence are exempt (WCAG 2.5.8, inline).
                 if (el.tagName === 'A' && getComputedStyle(el).display === 'inline') continue;
                 const tall = phone && (el.matches('button.replay')
                     || el.matches('label:has(> input[type=radio])'));
                 const minH = tall ? 44 : 24;
                 if (r.height + 0.5 < minH || r.width + 0.5 < 24)
                     out.push(el.tagName + (el.className ? '.' + el.className : '')
                         + ' ' + (el.textContent || el.name || '').trim().slice(0, 30)
                         + ': ' + r.width.toFixed(1) + '×' + r.height.toFixed(1));
             }}
             return out;"
        ),
    )
    .await;
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

/// What the page's scenes show at 9 equally spaced moments of their 5 s
/// (each scene paused and seeked): for every scene and moment where a car
/// is not wholly inside the scene's box, a line; and the robot car's
/// on-screen size in each scene at t = 0.
pub struct SceneCheck {
    pub scenes: usize,
    pub out_of_view: Vec<String>,
    pub robot_sizes: Vec<(f64, f64)>,
    /// How far the robot car moved along the road (scene units) between the
    /// first and last moment, per scene: that the seeking took effect.
    pub robot_moves: Vec<f64>,
}

pub async fn check_scenes(c: &Client) -> SceneCheck {
    // Seeking a paused scene takes effect at the next animation frame:
    // each moment is measured after two.
    let v = c
        .execute_async(
            "const done = arguments[arguments.length - 1];
             const frame = () => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
             (async () => {
               const out = [], sizes = [], moves = [];
               const scenes = Array.from(document.querySelectorAll('svg.scene'));
               for (const svg of scenes) svg.pauseAnimations();
               const firsts = [], lasts = [];
               for (let k = 0; k <= 8; k++) {
                 const t = 5 * k / 8;
                 for (const svg of scenes) svg.setCurrentTime(t);
                 await frame();
                 scenes.forEach((svg, i) => {
                   const box = svg.getBoundingClientRect();
                   for (const which of ['robot', 'other']) {
                     const car = svg.querySelector('[data-car=' + which + ']');
                     if (!car) { if (k === 0) out.push(svg.id + ': no ' + which + ' car'); continue; }
                     const r = car.getBoundingClientRect();
                     if (which === 'robot') {
                       const u = car.transform.animVal.getItem(0).matrix.e;
                       if (k === 0) { sizes.push([Math.max(r.width, r.height), Math.min(r.width, r.height)]); firsts[i] = u; }
                       if (k === 8) lasts[i] = u;
                     }
                     const inside = r.left >= box.left - 1 && r.right <= box.right + 1
                       && r.top >= box.top - 1 && r.bottom <= box.bottom + 1;
                     if (!inside) out.push(svg.id + ' at ' + t.toFixed(3) + ' s: the ' + which
                       + ' car [' + r.left.toFixed(0) + ', ' + r.right.toFixed(0) + '] outside ['
                       + box.left.toFixed(0) + ', ' + box.right.toFixed(0) + ']');
                   }
                 });
               }
               scenes.forEach((svg, i) => {
                 moves.push(Math.abs(lasts[i] - firsts[i]));
                 svg.setCurrentTime(0);
                 svg.unpauseAnimations();
               });
               done([scenes.length, out, sizes, moves]);
             })().catch(e => done([0, ['the check failed: ' + e], [], []]));",
            vec![],
        )
        .await
        .expect("the scenes' check ran");
    let strings = |v: &Value| -> Vec<String> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap().to_string())
            .collect()
    };
    SceneCheck {
        scenes: v[0].as_u64().unwrap() as usize,
        out_of_view: strings(&v[1]),
        robot_sizes: v[2]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
            .collect(),
        robot_moves: v[3]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m.as_f64().unwrap())
            .collect(),
    }
}

/// The largest relative difference between the robot car's on-screen sizes
/// in the scenes (length and width), 0 when they are equal.
pub fn size_spread(sizes: &[(f64, f64)]) -> f64 {
    let spread = |xs: Vec<f64>| {
        let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        (hi - lo) / hi
    };
    spread(sizes.iter().map(|s| s.0).collect()).max(spread(sizes.iter().map(|s| s.1).collect()))
}
