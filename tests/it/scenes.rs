//! The scenes of teaching's real plan (not the server tests' stand-in):
//! `Ready` frames every one of them, and in each frame both cars are wholly
//! in view at every step. Used on the every-5th grid (`teaching`) and on
//! the whole grid (`domain`, slow tier).

use std::sync::Arc;

use exemplar::driving::dynamics::rollout;
use exemplar::driving::env::Environment;
use exemplar::driving::features::body_centre;
use exemplar::driving::hypotheses::HypIndex;
use exemplar::driving::library::Domain;
use exemplar::driving::params::CAR_LENGTH;
use exemplar::study::plan::StudyPlan;
use exemplar::teaching::TeachingPlan;
use exemplar::web::Ready;
use exemplar::web::svg::BASE_WIDTH;

/// Renders the plan's scenes as the server does (an error would leave it
/// unready) and checks each frame against the trajectories: every car's
/// body within the window at all 51 steps. Returns how many scenes were
/// checked and how many are zoomed out.
pub fn assert_every_scene_keeps_both_cars_in_view(
    domain: Domain,
    plan: &TeachingPlan,
) -> (usize, usize) {
    let study = StudyPlan::from_teaching(plan);
    let ready =
        Ready::new(Arc::new(domain), study.clone()).expect("every scene framed and rendered");
    let domain = &ready.domain;
    let star = HypIndex(domain.hypotheses.star);
    let mut scenes: Vec<(exemplar::driving::env::EnvId, Vec<HypIndex>)> = study
        .training
        .values()
        .flatten()
        .map(|&e| (e, vec![star]))
        .collect();
    scenes.extend(
        study
            .questions
            .iter()
            .map(|q| (q.environment_id, q.options.to_vec())),
    );
    let (mut checked, mut zoomed) = (0, 0);
    for (e, hypotheses) in scenes {
        let i = domain.index_of(e).unwrap();
        let track = Environment::from_id(e).unwrap().other_track();
        let frame = ready.frame(e, hypotheses[0]).unwrap();
        zoomed += usize::from(frame.level > 0);
        assert!(frame.width >= BASE_WIDTH);
        for &h in &hypotheses {
            let states = rollout(&domain.optimum(i, h).controls);
            for (t, state) in states.iter().enumerate() {
                let (a, b) = frame.window(t);
                let robot = body_centre(state).1;
                for (which, y) in [("robot", robot), ("other", track.y[t])] {
                    assert!(
                        y - CAR_LENGTH / 2.0 >= a && y + CAR_LENGTH / 2.0 <= b,
                        "environment {e}, hypothesis {h}, step {t}: the {which} car at {y:.1} outside [{a:.1}, {b:.1}]"
                    );
                }
            }
            checked += 1;
        }
    }
    (checked, zoomed)
}
