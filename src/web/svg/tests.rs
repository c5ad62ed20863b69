use super::*;
use crate::driving::dynamics::{controls_from_fn, rollout};

/// Steering right for the first five steps, then straight on.
fn right_turn() -> States {
    rollout(&controls_from_fn(|k| {
        if k < 5 { (-0.2, 0.0) } else { (0.0, 0.0) }
    }))
}

fn env(goal: Goal) -> Environment {
    Environment::all()
        .find(|e| e.goal == goal && e.gap == 100.0 && e.lane == Lane::Right)
        .unwrap()
}

fn scene(goal: Goal) -> String {
    let env = env(goal);
    let states = right_turn();
    let frame = Frame::fit(&env.other_track(), &[&states]).unwrap();
    trajectory_svg("q0", &env, &states, &frame, "option A")
}

#[test]
fn the_scene_animates_both_cars_marks_them_and_replays_on_the_buttons_click() {
    let s = scene(Goal::MergeRight);
    assert!(s.starts_with("<svg") && s.ends_with("</svg>"));
    // The robot's translation and rotation, the other car's translation
    // (it keeps its heading).
    assert_eq!(s.matches("<animateTransform").count(), 3);
    assert!(s.contains(r#"id="q0_play""#));
    assert!(s.contains(r#"begin="0s;q0_replay.click""#));
    assert!(s.contains(r#"data-car="robot""#) && s.contains(r#"data-car="other""#));
    // Nothing interactive inside the image: the Replay is the page's.
    assert!(!s.contains("tabindex") && !s.contains(r#"role="button""#));
    assert!(
        s.contains(r#"<animate class="camera" attributeName="viewBox" begin="0s;q0_replay.click""#)
    );
    // One SVG, one timeline: no nested <svg> with a clock of its own.
    assert_eq!(s.matches("<svg").count(), 1);
    // One scale all through: no zoom at the end.
    assert_eq!(s.matches(r#"attributeName="viewBox""#).count(), 1);
    // 51 keyframes per car animation, evenly spaced.
    let values = s
        .split("type=\"translate\"")
        .nth(1)
        .unwrap()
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
fn each_car_drops_an_outline_every_second_and_the_paths_appear_at_the_end() {
    let s = scene(Goal::Forward);
    for at in ["1s", "2s", "3s", "4s"] {
        assert!(
            s.contains(&format!(r#"begin="q0_play.begin+{at}""#)),
            "{at}"
        );
    }
    assert_eq!(s.matches(r#"class="outlines""#).count(), 4);
    assert_eq!(s.matches("<polyline").count(), 2);
    let paths = s.split(r#"<g class="paths""#).nth(1).unwrap();
    assert!(paths.contains(r#"begin="q0_play.end""#));
    // The other car's are dashed, the robot's solid.
    assert!(paths.contains(&format!(
        r#"stroke="{OTHER_TRAIL}" stroke-width="0.8" stroke-dasharray"#
    )));
}

#[test]
fn a_right_turn_moves_the_car_down_the_screen_and_rotates_it_clockwise() {
    let states = right_turn();
    let poses = ego_poses(&View { origin: 0.0 }, &states);
    assert!(poses[STEPS].v > poses[0].v + 1.0);
    assert!(poses[10].angle > 0.0);
    assert!(poses[0].angle.abs() < 1e-9);
}

/// Every car's body centre inside the window, `EDGE` from its edges.
fn all_in_view(frame: &Frame, track: &OtherTrack, robots: &[&States]) -> bool {
    let cars = positions(track, robots);
    (0..=STEPS).all(|t| {
        let (a, b) = frame.window(t);
        cars.iter()
            .all(|c| c[t] >= a + EDGE - 1e-9 && c[t] <= b - EDGE + 1e-9)
    })
}

#[test]
fn the_frame_keeps_both_cars_in_view_at_every_step_on_a_spread_of_the_grid() {
    let states = right_turn();
    let mut levels = [0usize; 3];
    let mut steady = 0;
    let envs: Vec<Environment> = Environment::all().step_by(97).collect();
    for env in &envs {
        let track = env.other_track();
        let frame = Frame::fit(&track, &[&states]).unwrap();
        assert!(all_in_view(&frame, &track, &[&states]), "env {}", env.id);
        assert_eq!(frame.width, BASE_WIDTH * f64::from(frame.zoom_factor()));
        levels[frame.level as usize] += 1;
        steady += usize::from(frame.steady);
    }
    // (A robot at a constant 50 is far from the other car in many
    // environments: every zoom level occurs.)
    assert!(levels.iter().all(|&n| n > 0), "{levels:?}");
    assert!(steady > envs.len() / 2, "{steady} of {}", envs.len());
}

#[test]
fn four_options_share_one_frame_that_holds_all_of_them() {
    let env = env(Goal::MergeRight);
    let track = env.other_track();
    let plans: Vec<States> = [0.0, -0.1, 0.1, -0.25]
        .iter()
        .map(|&steer| {
            rollout(&controls_from_fn(|k| {
                if k < 5 { (steer, 5.0) } else { (0.0, -3.0) }
            }))
        })
        .collect();
    let refs: Vec<&States> = plans.iter().collect();
    let frame = Frame::fit(&track, &refs).unwrap();
    assert!(all_in_view(&frame, &track, &refs));
    // The same frame for each option: the same viewBox animation.
    let camera = |s: &String| {
        let after = s.split("<animate ").nth(1).unwrap();
        after[..after.find("/>").unwrap()].to_string()
    };
    let svgs: Vec<String> = plans
        .iter()
        .map(|p| trajectory_svg("optionA", &env, p, &frame, "option A"))
        .collect();
    assert!(svgs.windows(2).all(|w| camera(&w[0]) == camera(&w[1])));
}

#[test]
fn cars_too_far_apart_for_the_widest_window_are_an_error_naming_the_spread() {
    // The other car drives away ahead while the robot brakes to a stop:
    // about 580 units apart at the end, framed zoomed out.
    let env = Environment::all()
        .find(|e| e.gap == 240.0 && e.initial_speed == 80.0 && e.accel_time == 0.0)
        .unwrap();
    let track = env.other_track();
    let stopped = rollout(&controls_from_fn(|_| (0.0, -20.0)));
    let frame = Frame::fit(&track, &[&stopped]).unwrap();
    assert_eq!(frame.level, 2, "{frame:?}");
    assert!(all_in_view(&frame, &track, &[&stopped]));
    // A trajectory 800 units further back cannot be framed with it.
    let mut behind = stopped;
    for state in behind.iter_mut() {
        state[crate::driving::dynamics::Y] -= 800.0;
    }
    let e = Frame::fit(&track, &[&behind]).unwrap_err();
    assert!(e.spread > e.widest && e.widest == 960.0, "{e}");
    assert!(
        e.to_string().contains("no window of at most 960 units"),
        "{e}"
    );
}

#[test]
fn the_text_alternative_names_the_goal_and_the_cars_but_not_the_robots_choice() {
    let env = env(Goal::MergeRight);
    let text = describe(&env, "Option A");
    assert!(text.contains("yellow self-driving car") && text.contains("gray car"));
    assert!(text.contains("Goal: merge into the right lane"));
    assert!(text.contains("ahead of it in the right lane"));
    for giveaway in [
        "merges",
        "brakes",
        "passes",
        "behind the gray",
        "ahead of the gray",
    ] {
        assert!(!text.contains(giveaway), "{text}");
    }
}
