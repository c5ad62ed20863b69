//! The animated SVG of one trajectory (paper Fig. 1), rendered from the
//! domain's states: a three-lane road seen from above with forward to the
//! right, the autonomous car yellow, the other car gray, the goal blue.
//! Both cars move with their true positions and headings in real time by
//! SMIL (no JavaScript); at the end each car leaves a trail of poses, more
//! opaque later in time. The replay control is an SVG element whose click
//! restarts the animation (SMIL `begin="….click"`).

use std::fmt::Write;

use crate::driving::dynamics::{H, States};
use crate::driving::env::{Environment, Goal};
use crate::driving::features::body_centre;
use crate::driving::params::{CAR_LENGTH, CAR_WIDTH, DT, LANE_WIDTH, ROAD_HALF_WIDTH, STEPS};

/// Margin above and below the road (units).
const MARGIN: f64 = 2.0;
/// Height of the strip under the road that holds the replay control.
const CONTROLS: f64 = 8.0;
/// Space kept ahead of and behind the autonomous car's path.
const AHEAD: f64 = 16.0;
/// Width of the camera window that follows the car while it moves (units):
/// about 8 car lengths, so that on a phone a car is still ~40 px long.
const CAMERA: f64 = 120.0;
/// Where in the window the car sits (fraction from the left): it sees ahead.
const CAMERA_AT: f64 = 0.35;
/// Duration of the zoom-out to the whole scene at the end (s).
const ZOOM_OUT: f64 = 0.8;
/// Road drawn beyond the scene on both sides, for the camera's margins.
const BEYOND: f64 = CAMERA;
/// Steps between two poses of a trail (0.5 s).
const TRAIL_EVERY: usize = 5;

const EGO_FILL: &str = "#f5c400";
const OTHER_FILL: &str = "#9b9b9b";
const GOAL_FILL: &str = "#2f6fde";

/// Maps world coordinates (x right, y forward) to the scene's (u right =
/// forward, v down = the car's right).
struct View {
    y_min: f64,
    width: f64,
}

impl View {
    fn of(states: &States) -> View {
        let ys = states.iter().map(|s| body_centre(s).1);
        let lo = ys.clone().fold(f64::INFINITY, f64::min);
        let hi = ys.fold(f64::NEG_INFINITY, f64::max);
        let y_min = lo - CAR_LENGTH / 2.0 - AHEAD / 2.0;
        View {
            y_min,
            width: (hi + CAR_LENGTH / 2.0 + AHEAD) - y_min,
        }
    }
    fn u(&self, y: f64) -> f64 {
        y - self.y_min
    }
    fn v(&self, x: f64) -> f64 {
        x + ROAD_HALF_WIDTH + MARGIN
    }
    fn road_height(&self) -> f64 {
        2.0 * (ROAD_HALF_WIDTH + MARGIN)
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

fn other_poses(view: &View, env: &Environment) -> Vec<Pose> {
    let track = env.other_track();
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

/// The SVG of `states` (the autonomous car's trajectory) in `env`. `id`
/// must be unique on the page and made of letters, digits and '_' (it
/// prefixes the element ids that SMIL uses).
///
/// Layout: an outer SVG of fixed size holds the replay control and a nested
/// SVG, the camera, whose viewBox follows the autonomous car while it moves
/// and then zooms out to the whole scene, where the trails appear.
pub fn trajectory_svg(id: &str, env: &Environment, states: &States, label: &str) -> String {
    debug_assert!(id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_'));
    let view = View::of(states);
    let road_h = view.road_height();
    let outer_h = road_h + CONTROLS;
    let ego = ego_poses(&view, states);
    let other = other_poses(&view, env);
    let dur = DT * STEPS as f64;
    let mut s = String::with_capacity(24 * 1024);
    let _ = write!(
        s,
        r#"<svg class="scene" id="{id}" viewBox="0 0 {CAMERA} {outer_h:.1}" preserveAspectRatio="xMidYMid meet" role="img" aria-label="{label}" xmlns="http://www.w3.org/2000/svg">"#
    );
    let _ = write!(s, "<title>{label}</title>");
    camera(&mut s, id, &view, &ego, dur);
    road(&mut s, &view);
    goal(&mut s, &view, env.goal);
    // Trails: hidden while the cars move, shown when the motion ends.
    let _ = write!(
        s,
        r#"<g class="trails" opacity="0"><set attributeName="opacity" to="0" begin="{id}_play.begin" fill="freeze"/><set attributeName="opacity" to="1" begin="{id}_play.end" fill="freeze"/>"#
    );
    for t in (0..=STEPS).step_by(TRAIL_EVERY) {
        let alpha = 0.12 + 0.7 * t as f64 / STEPS as f64;
        car_body(&mut s, other[t], OTHER_FILL, alpha);
        car_body(&mut s, ego[t], EGO_FILL, alpha);
    }
    s.push_str("</g>");
    animated_car(&mut s, id, "other", &other, OTHER_FILL, dur, false);
    animated_car(&mut s, id, "ego", &ego, EGO_FILL, dur, true);
    s.push_str("</svg>");
    controls(&mut s, id, road_h, env.goal);
    s.push_str("</svg>");
    s
}

/// The nested SVG whose viewBox is the camera.
fn camera(s: &mut String, id: &str, view: &View, ego: &[Pose], dur: f64) {
    let road_h = view.road_height();
    let window = |p: &Pose| format!("{:.2} 0 {CAMERA} {road_h:.1}", p.u - CAMERA_AT * CAMERA);
    let n = ego.len() - 1;
    let key_times: Vec<String> = (0..=n)
        .map(|t| format!("{:.4}", t as f64 / n as f64))
        .collect();
    let follow: Vec<String> = ego.iter().map(window).collect();
    let whole = format!("0 0 {:.1} {road_h:.1}", view.width);
    let _ = write!(
        s,
        r#"<svg class="camera" x="0" y="0" width="{CAMERA}" height="{road_h:.1}" viewBox="{first}" preserveAspectRatio="xMidYMid meet"><animate attributeName="viewBox" begin="{begin}" dur="{dur}s" fill="freeze" calcMode="linear" keyTimes="{kt}" values="{vals}"/><animate class="zoom" attributeName="viewBox" begin="{id}_play.end" dur="{ZOOM_OUT}s" fill="freeze" values="{last};{whole}"/>"#,
        first = follow[0],
        begin = motion_begin(id),
        kt = key_times.join(";"),
        vals = follow.join(";"),
        last = follow[n],
    );
}

fn road(s: &mut String, view: &View) {
    let (x0, w) = (-BEYOND, view.width + 2.0 * BEYOND);
    let top = view.v(-ROAD_HALF_WIDTH);
    let bottom = view.v(ROAD_HALF_WIDTH);
    let _ = write!(
        s,
        r##"<rect x="{x0:.1}" y="0" width="{w:.1}" height="{h:.1}" fill="#6d9b58"/><rect x="{x0:.1}" y="{top:.1}" width="{w:.1}" height="{rh:.1}" fill="#4a4a4a"/>"##,
        h = bottom + MARGIN,
        rh = bottom - top
    );
    for edge in [top, bottom] {
        let _ = write!(
            s,
            r##"<line x1="{x0:.1}" y1="{edge:.2}" x2="{x1:.1}" y2="{edge:.2}" stroke="#ffffff" stroke-width="0.6"/>"##,
            x1 = x0 + w
        );
    }
    for x in [-LANE_WIDTH / 2.0, LANE_WIDTH / 2.0] {
        let v = view.v(x);
        let _ = write!(
            s,
            r##"<line x1="{x0:.1}" y1="{v:.2}" x2="{x1:.1}" y2="{v:.2}" stroke="#ffffff" stroke-width="0.5" stroke-dasharray="6 6" stroke-dashoffset="{off:.1}"/>"##,
            x1 = x0 + w,
            off = (view.y_min - BEYOND).rem_euclid(12.0)
        );
    }
}

fn goal(s: &mut String, view: &View, goal: Goal) {
    match goal {
        Goal::MergeRight => {
            // The right lane, all along.
            let v0 = view.v(LANE_WIDTH / 2.0);
            let _ = write!(
                s,
                r#"<rect class="goal" x="{x0:.1}" y="{v0:.2}" width="{w:.1}" height="{LANE_WIDTH}" fill="{GOAL_FILL}" fill-opacity="0.35"/>"#,
                x0 = -BEYOND,
                w = view.width + 2.0 * BEYOND
            );
        }
        Goal::Forward => {
            // Ahead: an arrow across the centre lane at the far end.
            let w = view.width;
            let u = w - 7.0;
            let (a, b) = (view.v(-LANE_WIDTH / 2.0), view.v(LANE_WIDTH / 2.0));
            let _ = write!(
                s,
                r#"<polygon class="goal" points="{u:.1},{a:.1} {tip:.1},{mid:.1} {u:.1},{b:.1}" fill="{GOAL_FILL}" fill-opacity="0.8"/>"#,
                tip = w - 1.0,
                mid = view.v(0.0)
            );
        }
    }
}

fn car_body(s: &mut String, p: Pose, fill: &str, opacity: f64) {
    let _ = write!(
        s,
        r##"<rect x="{x:.2}" y="{y:.2}" width="{CAR_LENGTH}" height="{CAR_WIDTH}" rx="1.5" fill="{fill}" stroke="#222" stroke-width="0.3" opacity="{opacity:.2}" transform="rotate({a:.2} {u:.2} {v:.2})"/>"##,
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
    let n = poses.len() - 1;
    let mut key_times = String::new();
    let mut translate = String::new();
    let mut rotate = String::new();
    for (t, p) in poses.iter().enumerate() {
        let sep = if t == 0 { "" } else { ";" };
        let _ = write!(key_times, "{sep}{:.4}", t as f64 / n as f64);
        let _ = write!(translate, "{sep}{:.2},{:.2}", p.u, p.v);
        let _ = write!(rotate, "{sep}{:.2}", p.angle);
    }
    let first = poses[0];
    let begin = motion_begin(id);
    // The leader's animation carries the id that the trails and the zoom
    // synchronise to.
    let play_id = if leader {
        format!(r#"id="{id}_play" "#)
    } else {
        String::new()
    };
    let _ = write!(
        s,
        r##"<g class="car {which}" transform="translate({u:.2},{v:.2}) rotate({a:.2})"><animateTransform {play_id}attributeName="transform" type="translate" begin="{begin}" dur="{dur}s" fill="freeze" calcMode="linear" keyTimes="{key_times}" values="{translate}"/><animateTransform attributeName="transform" type="rotate" additive="sum" begin="{begin}" dur="{dur}s" fill="freeze" calcMode="linear" keyTimes="{key_times}" values="{rotate}"/><rect x="{x:.1}" y="{y:.1}" width="{CAR_LENGTH}" height="{CAR_WIDTH}" rx="1.5" fill="{fill}" stroke="#222" stroke-width="0.4"/><rect x="{wx:.1}" y="{wy:.1}" width="2.2" height="{ww:.1}" rx="0.6" fill="#333" opacity="0.8"/></g>"##,
        u = first.u,
        v = first.v,
        a = first.angle,
        x = -CAR_LENGTH / 2.0,
        y = -CAR_WIDTH / 2.0,
        // A windshield towards the front shows the heading.
        wx = CAR_LENGTH / 2.0 - 5.0,
        wy = -CAR_WIDTH / 2.0 + 0.8,
        ww = CAR_WIDTH - 1.6
    );
}

/// The strip under the road: the replay control and the goal in words.
fn controls(s: &mut String, id: &str, road_h: f64, goal: Goal) {
    let y = road_h + 1.2;
    let _ = write!(
        s,
        r##"<g id="{id}_replay" class="replay" data-replay="{id}" role="button" tabindex="0" aria-label="Replay"><rect x="1" y="{y:.1}" width="18" height="5.8" rx="1.5" fill="#ffffff" stroke="#555" stroke-width="0.3"/><text x="10" y="{ty:.1}" font-size="3.4" text-anchor="middle" font-family="sans-serif" fill="#222">&#x21bb; Replay</text></g>"##,
        ty = y + 4.1
    );
    let text = match goal {
        Goal::MergeRight => "goal: merge into the right lane (blue)",
        Goal::Forward => "goal: drive forward (blue arrow)",
    };
    let _ = write!(
        s,
        r##"<text x="{x}" y="{ty:.1}" font-size="3.4" text-anchor="end" font-family="sans-serif" fill="{GOAL_FILL}">{text}</text>"##,
        x = CAMERA - 1.0,
        ty = y + 4.1
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driving::dynamics::{controls_from_fn, rollout};

    /// Steering right for the first five steps, then straight on.
    fn right_turn() -> States {
        rollout(&controls_from_fn(|k| {
            if k < 5 { (-0.2, 0.0) } else { (0.0, 0.0) }
        }))
    }

    fn scene(goal: Goal) -> String {
        let env = Environment::all()
            .find(|e| {
                e.goal == goal && e.gap == 100.0 && e.lane == crate::driving::env::Lane::Right
            })
            .unwrap();
        trajectory_svg("q0", &env, &right_turn(), "option A")
    }

    #[test]
    fn the_scene_animates_both_cars_with_keyframes_and_replays_on_click() {
        let s = scene(Goal::MergeRight);
        assert!(s.starts_with("<svg") && s.ends_with("</svg>"));
        assert_eq!(s.matches("<animateTransform").count(), 4);
        assert!(s.contains(r#"id="q0_play""#));
        assert!(s.contains(r#"begin="0s;q0_replay.click""#));
        assert!(s.contains(r#"id="q0_replay""#));
        // The camera follows the car, then zooms out when it stops.
        assert!(s.contains(r#"<animate attributeName="viewBox" begin="0s;q0_replay.click""#));
        assert!(s.contains(r#"attributeName="viewBox" begin="q0_play.end""#));
        // 51 keyframes per animation.
        let values = s
            .split("values=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        assert_eq!(values.split(';').count(), STEPS + 1);
        assert!(s.contains(EGO_FILL) && s.contains(OTHER_FILL) && s.contains(GOAL_FILL));
    }

    #[test]
    fn trails_appear_at_the_end_more_opaque_later() {
        let s = scene(Goal::Forward);
        let trails = s.split(r#"<g class="trails""#).nth(1).unwrap();
        assert!(trails.contains(r#"begin="q0_play.end""#));
        let opacities: Vec<f64> = trails
            .split("opacity=\"")
            .skip(2) // the text before, and the group itself
            .filter_map(|p| p.split('"').next()?.parse().ok())
            .take(2 * (STEPS / TRAIL_EVERY + 1))
            .collect();
        assert_eq!(opacities.len(), 22);
        assert!(opacities.windows(3).step_by(2).all(|w| w[0] <= w[2]));
        assert!(opacities[0] < opacities[opacities.len() - 1]);
    }

    #[test]
    fn a_right_turn_moves_the_car_down_the_screen_and_rotates_it_clockwise() {
        let states = right_turn();
        let view = View::of(&states);
        let poses = ego_poses(&view, &states);
        assert!(poses[STEPS].v > poses[0].v + 1.0);
        assert!(poses[10].angle > 0.0);
        assert!(poses[0].angle.abs() < 1e-9);
    }
}
