//! The animated SVG of one trajectory (paper Fig. 1), rendered from the
//! domain's states: a three-lane road seen from above with forward to the
//! right, the self-driving ("robot") car yellow, the other car gray, the
//! goal blue. Both cars move with their true positions and headings in real
//! time by SMIL (no JavaScript needed). Each car drops an outline of itself
//! every second as it goes; when the motion ends both cars stay where they
//! finished and their paths are drawn.
//!
//! **The frame** ([`Frame`]): a window of fixed width that moves along the
//! road and keeps both cars in view at every moment. Its width is
//! [`BASE_WIDTH`] units, or twice or four times that when the cars are
//! farther apart than it holds (the page says "zoomed out" then); it moves
//! at constant speed wherever a constant speed keeps both cars inside it,
//! which keeps the road's motion steady so that braking and speeding up
//! look as they are. The four options of a test question share one frame
//! (fitted to all four robot trajectories and the other car): the same
//! scale and the same visible region at every moment, so a distance on
//! screen means the same distance in every option. The scale never changes
//! within a scene: the view does not zoom out at the end (a still of the
//! whole drive was too small to read on a phone: docs/server.md, "Scenes").
//!
//! **The contract** other tools rely on (DESIGN §6): the robot car's
//! element carries `data-car="robot"`, the other car's `data-car="other"`;
//! the scene restarts when the HTML element with id `{id}_replay` is
//! clicked (SMIL `begin="….click"`, so without scripts too); it can be
//! paused and seeked (`pauseAnimations`, `setCurrentTime`).

use std::fmt::Write;

use crate::driving::dynamics::{H, States};
use crate::driving::env::{Environment, Goal, Lane, OtherTrack};
use crate::driving::features::body_centre;
use crate::driving::params::{CAR_LENGTH, CAR_WIDTH, DT, LANE_WIDTH, ROAD_HALF_WIDTH, STEPS};

/// Width of the moving window at zoom level 0 (units): about 17 car
/// lengths, so that on a 360 px phone a car is still about 20 px long. Every
/// test question of the default plan fits it (docs/server.md, "Scenes").
pub const BASE_WIDTH: f64 = 240.0;
/// The widest window is `BASE_WIDTH · 2^MAX_ZOOM_LEVEL` (960 units).
pub const MAX_ZOOM_LEVEL: u32 = 2;
/// Margin above and below the road (units).
const MARGIN: f64 = 2.0;
/// Room kept between a car's body centre and the window's edge: half a car
/// and a little road ahead of it.
const EDGE: f64 = CAR_LENGTH / 2.0 + 4.0;
/// Road drawn beyond the outermost window on both sides.
const BEYOND: f64 = 40.0;
/// Steps between two outlines a car drops (1 s).
const OUTLINE_EVERY: usize = 10;
/// Spacing of the forward goal's chevrons along the road edges (units).
const CHEVRON_EVERY: f64 = 40.0;

const EGO_FILL: &str = "#f5c400";
const OTHER_FILL: &str = "#9b9b9b";
/// The other car's outlines and path: lighter than its body, dashed, so
/// that they read apart from the robot's solid yellow ones on the road.
const OTHER_TRAIL: &str = "#e4e4e4";
const GOAL_FILL: &str = "#2f6fde";
const ROAD_FILL: &str = "#4a4a4a";

/// Height of a scene in units: the road and its margins.
pub const SCENE_HEIGHT: f64 = 2.0 * (ROAD_HALF_WIDTH + MARGIN);

/// A scene that cannot be framed: the cars are farther apart at some moment
/// than the widest window holds. Does not happen on the grid's plans (the
/// largest spread of the default plan is 417 units); an error at plan
/// installation rather than a page with a car missing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "the cars are up to {spread:.0} units apart (with room for their bodies): no window of at most {widest:.0} units keeps both in view"
)]
pub struct FrameError {
    pub spread: f64,
    pub widest: f64,
}

/// Where the camera looks at every step: a window `width` units wide along
/// the road, its left edge at world `y = left[t]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// 0: [`BASE_WIDTH`]; k: `BASE_WIDTH · 2^k` ("zoomed out ×2^k").
    pub level: u32,
    pub width: f64,
    left: Vec<f64>,
    /// Whether the window moves at constant speed (else it follows the
    /// cars' midpoint).
    pub steady: bool,
}

/// The along-road position (world y) of every car's body centre at every
/// step: the other car's, then each robot trajectory's.
fn positions(track: &OtherTrack, robots: &[&States]) -> Vec<Vec<f64>> {
    let mut cars = vec![track.y.to_vec()];
    for states in robots {
        cars.push(states.iter().map(|s| body_centre(s).1).collect());
    }
    cars
}

impl Frame {
    /// The frame that keeps the other car and every one of `robots` (one
    /// trajectory, or a test question's four) in view at every step.
    pub fn fit(track: &OtherTrack, robots: &[&States]) -> Result<Frame, FrameError> {
        let cars = positions(track, robots);
        let steps = STEPS + 1;
        let lo: Vec<f64> = (0..steps)
            .map(|t| cars.iter().map(|c| c[t]).fold(f64::INFINITY, f64::min))
            .collect();
        let hi: Vec<f64> = (0..steps)
            .map(|t| cars.iter().map(|c| c[t]).fold(f64::NEG_INFINITY, f64::max))
            .collect();
        let spread = (0..steps)
            .map(|t| hi[t] - lo[t] + 2.0 * EDGE)
            .fold(0.0, f64::max);
        let widest = BASE_WIDTH * f64::from(1u32 << MAX_ZOOM_LEVEL);
        let level = (0..=MAX_ZOOM_LEVEL)
            .find(|&k| BASE_WIDTH * f64::from(1u32 << k) >= spread)
            .ok_or(FrameError { spread, widest })?;
        let width = BASE_WIDTH * f64::from(1u32 << level);
        // The window's left edge at t must lie in [a(t), b(t)]: the last car
        // inside the right edge, the first inside the left one.
        let a: Vec<f64> = hi.iter().map(|h| h + EDGE - width).collect();
        let b: Vec<f64> = lo.iter().map(|l| l - EDGE).collect();
        let (left, steady) = match steady_window(&a, &b) {
            Some(left) => (left, true),
            None => (
                (0..steps)
                    .map(|t| (0.5 * (lo[t] + hi[t]) - 0.5 * width).clamp(a[t], b[t]))
                    .collect(),
                false,
            ),
        };
        Ok(Frame {
            level,
            width,
            left,
            steady,
        })
    }

    /// 1, 2 or 4: how much farther out than the base scale this frame is.
    pub fn zoom_factor(&self) -> u32 {
        1 << self.level
    }

    /// The window's extent along the road (world y) at step `t`.
    pub fn window(&self, t: usize) -> (f64, f64) {
        (self.left[t], self.left[t] + self.width)
    }

    /// The along-road extent (world y) the window sweeps over the scene.
    pub fn sweep(&self) -> (f64, f64) {
        let lo = self.left.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        let hi = self.left.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
        (lo, hi + self.width)
    }
}

/// A window moving at constant speed with its left edge inside [a(t), b(t)]
/// at every step, as far from both bounds as possible (the largest least
/// slack over speeds from −40 to 140 units/s in steps of 0.25), if any.
fn steady_window(a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    let mut best: Option<(f64, f64, f64)> = None; // (slack, speed, start)
    for k in 0..=720 {
        let v = -40.0 + 0.25 * k as f64;
        let mut lower = f64::NEG_INFINITY;
        let mut upper = f64::INFINITY;
        for t in 0..a.len() {
            let s = v * t as f64 * DT;
            lower = lower.max(a[t] - s);
            upper = upper.min(b[t] - s);
        }
        let slack = 0.5 * (upper - lower);
        if slack >= 0.0 && best.is_none_or(|(s, _, _)| slack > s) {
            best = Some((slack, v, 0.5 * (lower + upper)));
        }
    }
    let (_, v, start) = best?;
    Some((0..a.len()).map(|t| start + v * t as f64 * DT).collect())
}

/// Maps world coordinates (x right, y forward) to the scene's (u right =
/// forward, v down = the car's right), with u = 0 where the window starts
/// sweeping.
struct View {
    origin: f64,
}

impl View {
    fn u(&self, y: f64) -> f64 {
        y - self.origin
    }
    fn v(&self, x: f64) -> f64 {
        x + ROAD_HALF_WIDTH + MARGIN
    }
}

/// A pose in scene coordinates: centre and rotation in degrees (clockwise).
#[derive(Clone, Copy)]
struct Pose {
    u: f64,
    v: f64,
    angle: f64,
}

fn ego_poses(view: &View, states: &States) -> Vec<Pose> {
    states
        .iter()
        .map(|s| {
            let (x, y) = body_centre(s);
            Pose {
                u: view.u(y),
                v: view.v(x),
                // World direction (cos h, sin h) is (dv, du) on screen.
                angle: s[H].cos().atan2(s[H].sin()).to_degrees(),
            }
        })
        .collect()
}

fn other_poses(view: &View, track: &OtherTrack) -> Vec<Pose> {
    (0..=STEPS)
        .map(|t| Pose {
            u: view.u(track.y[t]),
            v: view.v(track.x[t]),
            angle: 0.0,
        })
        .collect()
}

/// `begin` list of everything that (re)starts with the motion. Ids use no
/// '-' or '.', which SMIL's syncbase syntax would need escaped.
fn motion_begin(id: &str) -> String {
    format!("0s;{id}_replay.click")
}

/// The SVG of `states` (the robot car's trajectory) in `env`, seen through
/// `frame` (fitted to these states, or to a test question's four). `id`
/// must be unique on the page and made of letters, digits and '_' (it
/// prefixes the element ids that SMIL uses); the page's Replay button has
/// id `{id}_replay`. `label` is the text alternative.
pub fn trajectory_svg(
    id: &str,
    env: &Environment,
    states: &States,
    frame: &Frame,
    label: &str,
) -> String {
    debug_assert!(id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'));
    let view = View {
        origin: frame.sweep().0,
    };
    let track = env.other_track();
    let ego = ego_poses(&view, states);
    let other = other_poses(&view, &track);
    let dur = DT * STEPS as f64;
    let mut s = String::with_capacity(12 * 1024);
    // The scene's own viewBox is the camera: one SVG, one timeline (a
    // nested <svg> keeps a clock of its own in Chromium, which the scene's
    // pauseAnimations and setCurrentTime would not reach).
    let _ = write!(
        s,
        r#"<svg class="scene" id="{id}" viewBox="{first}" preserveAspectRatio="xMidYMid meet" role="img" aria-label="{label}" data-zoom="{zoom}" xmlns="http://www.w3.org/2000/svg">"#,
        first = camera_window(&view, frame, 0),
        zoom = frame.zoom_factor()
    );
    camera(&mut s, id, &view, frame, dur);
    let extent = road_extent(&view, frame);
    road(&mut s, extent, view.origin);
    goal(&mut s, &view, env.goal, extent);
    // The paths: hidden while the cars move, drawn when the motion ends.
    let _ = write!(
        s,
        r#"<g class="paths" opacity="0"><set attributeName="opacity" to="0" begin="{id}_play.begin" fill="freeze"/><set attributeName="opacity" to="1" begin="{id}_play.end" fill="freeze"/>"#
    );
    path(&mut s, &other, OTHER_TRAIL, 0.8, Some("2 2"));
    path(&mut s, &ego, EGO_FILL, 1.0, None);
    s.push_str("</g>");
    // Every second each car drops an outline of itself where it is.
    for t in (OUTLINE_EVERY..STEPS).step_by(OUTLINE_EVERY) {
        let at = t as f64 * DT;
        let _ = write!(
            s,
            r#"<g class="outlines" opacity="0"><set attributeName="opacity" to="0" begin="{id}_play.begin" fill="freeze"/><set attributeName="opacity" to="1" begin="{id}_play.begin+{at}s" fill="freeze"/>"#
        );
        outline(&mut s, other[t], OTHER_TRAIL, Some("1.5 1"));
        outline(&mut s, ego[t], EGO_FILL, None);
        s.push_str("</g>");
    }
    animated_car(&mut s, id, "other", &other, OTHER_FILL, dur, false);
    animated_car(&mut s, id, "robot", &ego, EGO_FILL, dur, true);
    s.push_str("</svg>");
    s
}

/// The along-road extent (scene u) that the road must cover: every window,
/// with some road beyond.
fn road_extent(view: &View, frame: &Frame) -> (f64, f64) {
    let (lo, hi) = frame.sweep();
    (view.u(lo) - BEYOND, view.u(hi) + BEYOND)
}

/// The viewBox of the window at step `t`.
fn camera_window(view: &View, frame: &Frame, t: usize) -> String {
    format!(
        "{:.2} 0 {} {SCENE_HEIGHT}",
        view.u(frame.left[t]),
        frame.width
    )
}

/// The animation of the scene's viewBox: the camera.
fn camera(s: &mut String, id: &str, view: &View, frame: &Frame, dur: f64) {
    let window = |t: usize| camera_window(view, frame, t);
    // A steady window needs only its two ends; else one key per step
    // (evenly spaced in time, SMIL's default: no keyTimes).
    let keys: Vec<usize> = if frame.steady {
        vec![0, STEPS]
    } else {
        (0..=STEPS).collect()
    };
    let values: Vec<String> = keys.iter().map(|&t| window(t)).collect();
    let _ = write!(
        s,
        r#"<animate class="camera" attributeName="viewBox" begin="{begin}" dur="{dur}s" fill="freeze" values="{vals}"/>"#,
        begin = motion_begin(id),
        vals = values.join(";"),
    );
}

fn road(s: &mut String, (x0, x1): (f64, f64), origin: f64) {
    let w = x1 - x0;
    let view = View { origin };
    let top = view.v(-ROAD_HALF_WIDTH);
    let bottom = view.v(ROAD_HALF_WIDTH);
    let _ = write!(
        s,
        r##"<rect x="{x0:.1}" y="0" width="{w:.1}" height="{SCENE_HEIGHT}" fill="#6d9b58"/><rect x="{x0:.1}" y="{top:.1}" width="{w:.1}" height="{rh:.1}" fill="{ROAD_FILL}"/>"##,
        rh = bottom - top
    );
    for edge in [top, bottom] {
        let _ = write!(
            s,
            r##"<line x1="{x0:.1}" y1="{edge:.2}" x2="{x1:.1}" y2="{edge:.2}" stroke="#ffffff" stroke-width="0.6"/>"##,
        );
    }
    // Lane markings dashed in world coordinates, so they scroll with the road.
    for x in [-LANE_WIDTH / 2.0, LANE_WIDTH / 2.0] {
        let v = view.v(x);
        let _ = write!(
            s,
            r##"<line x1="{x0:.1}" y1="{v:.2}" x2="{x1:.1}" y2="{v:.2}" stroke="#ffffff" stroke-width="0.5" stroke-dasharray="6 6" stroke-dashoffset="{off:.1}"/>"##,
            off = (origin + x0).rem_euclid(12.0)
        );
    }
}

fn goal(s: &mut String, view: &View, goal: Goal, (x0, x1): (f64, f64)) {
    match goal {
        Goal::MergeRight => {
            // The right lane, all along.
            let v0 = view.v(LANE_WIDTH / 2.0);
            let _ = write!(
                s,
                r#"<rect class="goal" x="{x0:.1}" y="{v0:.2}" width="{w:.1}" height="{LANE_WIDTH}" fill="{GOAL_FILL}" fill-opacity="0.35"/>"#,
                w = x1 - x0
            );
        }
        Goal::Forward => {
            // Chevrons pointing ahead along both road edges, all along: the
            // goal is progress, in whichever lane.
            let _ = write!(s, r#"<g class="goal" fill="{GOAL_FILL}">"#);
            let mut u = (x0 / CHEVRON_EVERY).ceil() * CHEVRON_EVERY;
            while u < x1 {
                for edge in [view.v(-ROAD_HALF_WIDTH), view.v(ROAD_HALF_WIDTH)] {
                    let _ = write!(
                        s,
                        r#"<polygon points="{a:.1},{t:.1} {b:.1},{edge:.1} {a:.1},{d:.1}"/>"#,
                        a = u - 3.0,
                        b = u + 3.0,
                        t = edge - 1.8,
                        d = edge + 1.8,
                    );
                }
                u += CHEVRON_EVERY;
            }
            s.push_str("</g>");
        }
    }
}

/// A car's path through its body centres.
fn path(s: &mut String, poses: &[Pose], stroke: &str, width: f64, dash: Option<&str>) {
    let points: Vec<String> = poses
        .iter()
        .map(|p| format!("{:.1},{:.1}", p.u, p.v))
        .collect();
    let dash = dash
        .map(|d| format!(r#" stroke-dasharray="{d}""#))
        .unwrap_or_default();
    let _ = write!(
        s,
        r#"<polyline points="{}" fill="none" stroke="{stroke}" stroke-width="{width}"{dash}/>"#,
        points.join(" ")
    );
}

/// The outline of a car's body at a pose.
fn outline(s: &mut String, p: Pose, stroke: &str, dash: Option<&str>) {
    let dash = dash
        .map(|d| format!(r#" stroke-dasharray="{d}""#))
        .unwrap_or_default();
    let _ = write!(
        s,
        r#"<rect x="{x:.2}" y="{y:.2}" width="{CAR_LENGTH}" height="{CAR_WIDTH}" rx="1.5" fill="none" stroke="{stroke}" stroke-width="0.7"{dash} transform="rotate({a:.1} {u:.2} {v:.2})"/>"#,
        x = p.u - CAR_LENGTH / 2.0,
        y = p.v - CAR_WIDTH / 2.0,
        a = p.angle,
        u = p.u,
        v = p.v
    );
}

fn animated_car(
    s: &mut String,
    id: &str,
    which: &str,
    poses: &[Pose],
    fill: &str,
    dur: f64,
    leader: bool,
) {
    // Keyframes are evenly spaced in time, SMIL's default: no keyTimes.
    let mut translate = String::new();
    let mut rotate = String::new();
    for (t, p) in poses.iter().enumerate() {
        let sep = if t == 0 { "" } else { ";" };
        let _ = write!(translate, "{sep}{:.1},{:.1}", p.u, p.v);
        let _ = write!(rotate, "{sep}{:.1}", p.angle);
    }
    let first = poses[0];
    let begin = motion_begin(id);
    // The leader's animation carries the id that the outlines and the
    // paths synchronise to.
    let play_id = if leader {
        format!(r#"id="{id}_play" "#)
    } else {
        String::new()
    };
    // The other car keeps its lane and heading: it only moves.
    let turns = poses.iter().any(|p| p.angle != first.angle);
    let rotation = if turns {
        format!(
            r#"<animateTransform attributeName="transform" type="rotate" additive="sum" begin="{begin}" dur="{dur}s" fill="freeze" values="{rotate}"/>"#
        )
    } else {
        String::new()
    };
    let _ = write!(
        s,
        r##"<g class="car {which}" data-car="{which}" transform="translate({u:.1},{v:.1}) rotate({a:.1})"><animateTransform {play_id}attributeName="transform" type="translate" begin="{begin}" dur="{dur}s" fill="freeze" values="{translate}"/>{rotation}"##,
        u = first.u,
        v = first.v,
        a = first.angle,
    );
    car_body(s, fill);
    s.push_str("</g>");
}

/// A car's body centred on the origin, facing +u: its paint and a
/// windshield towards the front, which shows the heading.
fn car_body(s: &mut String, fill: &str) {
    let _ = write!(
        s,
        r##"<rect x="{x:.1}" y="{y:.1}" width="{CAR_LENGTH}" height="{CAR_WIDTH}" rx="1.5" fill="{fill}" stroke="#222" stroke-width="0.4"/><rect x="{wx:.1}" y="{wy:.1}" width="2.2" height="{ww:.1}" rx="0.6" fill="#333" opacity="0.8"/>"##,
        x = -CAR_LENGTH / 2.0,
        y = -CAR_WIDTH / 2.0,
        wx = CAR_LENGTH / 2.0 - 5.0,
        wy = -CAR_WIDTH / 2.0 + 0.8,
        ww = CAR_WIDTH - 1.6
    );
}

/// The instructions' figure: one labelled still drawn as the scenes are
/// (the same road, cars, outlines and paths, from the dynamics): the
/// yellow car driving straight on at speed 50 in the centre lane with a
/// faster gray car passing in the right lane, seen 4 s into the drive, with
/// the goal "merge right" shown in blue. It is not a study example: neither
/// car avoids or follows the other (nothing to learn from it).
pub fn legend_figure() -> String {
    use crate::driving::dynamics::{controls_from_fn, rollout};
    // Merge right; the gray car 100 behind in the right lane at 80.
    let env = Environment::all()
        .find(|e| {
            e.goal == Goal::MergeRight
                && e.lane == Lane::Right
                && e.gap == -100.0
                && e.initial_speed == 80.0
                && e.accel_time == 0.0
        })
        .expect("in the grid");
    let states = rollout(&controls_from_fn(|_| (0.0, 0.0)));
    let track = env.other_track();
    let at = 40; // 4 s
    // Two rows of labels above the road and two below.
    let row = 7.0;
    let band = 2.0 * row + 2.0;
    let width = 170.0;
    let ahead = body_centre(&states[at]).1.max(track.y[at]);
    let view = View {
        origin: ahead + 12.0 - width,
    };
    let shift = |v: f64| v + band;
    let ego: Vec<Pose> = ego_poses(&view, &states)
        .into_iter()
        .map(|p| Pose { v: shift(p.v), ..p })
        .collect();
    let other: Vec<Pose> = other_poses(&view, &track)
        .into_iter()
        .map(|p| Pose { v: shift(p.v), ..p })
        .collect();
    let height = SCENE_HEIGHT + 2.0 * band;
    let mut s = String::with_capacity(6 * 1024);
    let _ = write!(
        s,
        r##"<svg class="legend-figure" viewBox="0 0 {width} {height}" role="img" aria-label="A labelled example: the yellow self-driving car and the gray car on the road, each with its outlines of earlier seconds and its path; the blue right lane is the goal." xmlns="http://www.w3.org/2000/svg"><rect width="{width}" height="{height}" fill="#ffffff"/><g transform="translate(0 {band})">"##
    );
    road(&mut s, (-BEYOND, width + BEYOND), view.origin);
    goal(&mut s, &view, env.goal, (-BEYOND, width + BEYOND));
    s.push_str("</g>");
    path(&mut s, &other[..=at], OTHER_TRAIL, 0.8, Some("2 2"));
    path(&mut s, &ego[..=at], EGO_FILL, 1.0, None);
    for t in (OUTLINE_EVERY..at).step_by(OUTLINE_EVERY) {
        outline(&mut s, other[t], OTHER_TRAIL, Some("1.5 1"));
        outline(&mut s, ego[t], EGO_FILL, None);
    }
    still_car(&mut s, other[at], OTHER_FILL);
    still_car(&mut s, ego[at], EGO_FILL);
    // (what it points at, the row: −1/−2 above the road, 1/2 below, the
    // text and its anchor): each with a line from the row to what it names.
    let e1 = ego[at - OUTLINE_EVERY];
    let g1 = other[at - OUTLINE_EVERY];
    let top = ego[at].v - CAR_WIDTH / 2.0;
    let bottom = other[at].v + CAR_WIDTH / 2.0;
    let path_u = 0.5 * (ego[at - 3 * OUTLINE_EVERY].u + ego[at - 2 * OUTLINE_EVERY].u);
    let callouts: [(f64, f64, i32, &str, &str); 6] = [
        (ego[at].u, top, -2, "self-driving car (yellow)", "end"),
        (e1.u, e1.v - CAR_WIDTH / 2.0, -1, "1 s earlier", "middle"),
        (path_u, ego[at].v - 0.6, -1, "its path", "middle"),
        (other[at].u, bottom, 1, "gray car", "end"),
        (g1.u, g1.v + CAR_WIDTH / 2.0, 1, "1 s earlier", "middle"),
        (
            8.0,
            shift(view.v(LANE_WIDTH)) + LANE_WIDTH / 2.0 - 1.0,
            2,
            "goal: the right lane (blue)",
            "start",
        ),
    ];
    for (u, v, r, text, anchor) in callouts {
        // Text baselines: rows 1 and 2 from the road's edge outwards.
        let (ty, end) = if r < 0 {
            let ty = band - 2.5 - row * f64::from(-r - 1);
            (ty - 1.2, ty + 0.3)
        } else {
            let ty = band + SCENE_HEIGHT + row * f64::from(r) - 0.5;
            (ty, ty - 4.5)
        };
        let _ = write!(
            s,
            r##"<line x1="{u:.1}" y1="{v:.1}" x2="{u:.1}" y2="{end:.1}" stroke="#1d1d1d" stroke-width="0.4"/><text x="{tx:.1}" y="{ty:.1}" font-size="5" font-family="sans-serif" text-anchor="{anchor}" fill="#1d1d1d">{text}</text>"##,
            tx = match anchor {
                "end" => u + 1.0,
                "start" => u - 1.0,
                _ => u,
            }
        );
    }
    s.push_str("</svg>");
    s
}

/// A car standing at a pose (the figure's still).
fn still_car(s: &mut String, p: Pose, fill: &str) {
    let _ = write!(
        s,
        r#"<g transform="translate({u:.2},{v:.2}) rotate({a:.2})">"#,
        u = p.u,
        v = p.v,
        a = p.angle,
    );
    car_body(s, fill);
    s.push_str("</g>");
}

/// The scene's text alternative: what the animation shows, the goal and
/// where the other car starts, without what the robot car does (that is
/// the question).
pub fn describe(env: &Environment, what: &str) -> String {
    let lane = match env.lane {
        Lane::Left => "left",
        Lane::Center => "centre",
        Lane::Right => "right",
    };
    let lengths = (env.gap.abs() / CAR_LENGTH).round();
    let place = if env.gap > 0.0 { "ahead of" } else { "behind" };
    let speed = if env.accel_time > 0.0 && env.final_speed != env.initial_speed {
        let change = if env.final_speed > env.initial_speed {
            "speeding up"
        } else {
            "slowing down"
        };
        format!("{change} from {} to {}", env.initial_speed, env.final_speed)
    } else {
        format!("at a steady {}", env.initial_speed)
    };
    let goal = match env.goal {
        Goal::MergeRight => "merge into the right lane",
        Goal::Forward => "drive forward",
    };
    format!(
        "{what}: a 5-second animation seen from above. The yellow self-driving car starts in the centre lane at speed 50; the gray car starts about {lengths} car lengths {place} it in the {lane} lane, {speed}. Goal: {goal}."
    )
}

#[cfg(test)]
mod tests;
