//! What start-up makes available: the domain, the plan, and every scene
//! rendered once from them (`Ready`).

use super::{gzip, svg};
use crate::driving::dynamics::rollout;
use crate::driving::env::{EnvId, Environment};
use crate::driving::hypotheses::HypIndex;
use crate::driving::library::Domain;
use crate::study::plan::StudyPlan;
use crate::study::snapshot::PlanSnapshot;
use anyhow::Context;
use std::collections::HashMap;
use std::sync::Arc;

/// What becomes available once start-up work is done.
pub struct Ready {
    pub domain: Arc<Domain>,
    pub plan: StudyPlan,
    /// The plan written down for the data (stored at installation).
    pub snapshot: PlanSnapshot,
    /// Its id in `plan_snapshots` (set when installed).
    pub plan_id: i64,
    /// Every scene the plan can show, rendered and compressed once:
    /// (element id, environment id, hypothesis) → SVG.
    scenes: HashMap<(String, EnvId, HypIndex), Arc<gzip::Piece>>,
    /// The frame of each test question's environment (fitted to its four
    /// options, shared by them) and of each training example's (fitted to
    /// θ*'s trajectory): environment id → frame.
    frames: HashMap<EnvId, svg::Frame>,
}

impl Ready {
    /// Renders every scene of the plan: each training example (θ*'s
    /// trajectory), and each test option under each of the four letters.
    /// The plan is checked against the domain first (its environments and
    /// hypotheses; which conditions run is checked at installation), and a
    /// scene that cannot be rendered, or framed with both cars in view, is
    /// an error naming the environment and hypothesis: the plan cannot be
    /// served.
    pub fn new(domain: Arc<Domain>, plan: StudyPlan) -> anyhow::Result<Ready> {
        Ready::with_domain_key(domain, plan, None)
    }

    /// As [`Ready::new`], recording the domain's cache key in the snapshot.
    pub fn with_domain_key(
        domain: Arc<Domain>,
        plan: StudyPlan,
        domain_key: Option<String>,
    ) -> anyhow::Result<Ready> {
        plan.validate(&domain, &[])
            .context("the plan does not fit the domain")?;
        let snapshot = PlanSnapshot::new(&domain, &plan, domain_key);
        let mut ready = Ready {
            domain,
            plan,
            snapshot,
            plan_id: 0,
            scenes: HashMap::new(),
            frames: HashMap::new(),
        };
        let star = HypIndex(ready.domain.hypotheses.star);
        let mut frames = HashMap::new();
        for q in &ready.plan.questions {
            let e = q.environment_id;
            let frame = ready.fit_frame(e, &q.options).with_context(|| {
                format!(
                    "framing test question of environment {e} with hypotheses {:?}",
                    q.options
                )
            })?;
            frames.insert(e, frame);
        }
        for &e in ready.plan.training.values().flatten() {
            if let std::collections::hash_map::Entry::Vacant(slot) = frames.entry(e) {
                let frame = ready.fit_frame(e, &[star]).with_context(|| {
                    format!("framing the training example of environment {e}, hypothesis {star}")
                })?;
                slot.insert(frame);
            }
        }
        ready.frames = frames;
        let mut wanted: Vec<(String, EnvId, HypIndex)> = Vec::new();
        for &e in ready.plan.training.values().flatten() {
            wanted.push((TRAINING_SCENE.to_string(), e, star));
        }
        for q in &ready.plan.questions {
            for &h in &q.options {
                for letter in OPTION_LETTERS {
                    wanted.push((option_scene_id(letter), q.environment_id, h));
                }
            }
        }
        let mut scenes = HashMap::new();
        for key in wanted {
            let svg = ready.render_scene(&key.0, key.1, key.2).with_context(|| {
                format!(
                    "rendering the plan's scene {} of environment {}, hypothesis {}",
                    key.0, key.1, key.2
                )
            })?;
            scenes.insert(key, Arc::new(gzip::Piece::new(svg)));
        }
        ready.scenes = scenes;
        Ok(ready)
    }

    /// The frame that keeps the other car and every one of `hypotheses`'
    /// optima in environment `env_id` in view.
    fn fit_frame(&self, env_id: EnvId, hypotheses: &[HypIndex]) -> anyhow::Result<svg::Frame> {
        let i = self
            .domain
            .index_of(env_id)
            .ok_or_else(|| anyhow::anyhow!("environment {env_id} is not in the domain"))?;
        let env = Environment::from_id(env_id)?;
        let states: Vec<_> = hypotheses
            .iter()
            .map(|&h| rollout(&self.domain.optimum(i, h).controls))
            .collect();
        let refs: Vec<_> = states.iter().collect();
        Ok(svg::Frame::fit(&env.other_track(), &refs)?)
    }

    /// The frame scenes of environment `env_id` are shown in: the plan's
    /// (a test question's, shared by its options, or a training
    /// example's), else one fitted to hypothesis `h`'s optimum alone.
    pub fn frame(&self, env_id: EnvId, h: HypIndex) -> anyhow::Result<svg::Frame> {
        match self.frames.get(&env_id) {
            Some(frame) => Ok(frame.clone()),
            None => self.fit_frame(env_id, &[h]),
        }
    }

    /// The SVG of hypothesis `h`'s optimal trajectory in environment
    /// `env_id`, with its compressed blocks (rendered now if the plan does
    /// not show it).
    pub fn scene(&self, id: &str, env_id: EnvId, h: HypIndex) -> anyhow::Result<Arc<gzip::Piece>> {
        match self.scenes.get(&(id.to_string(), env_id, h)) {
            Some(scene) => Ok(scene.clone()),
            None => Ok(Arc::new(gzip::Piece::new(
                self.render_scene(id, env_id, h)?,
            ))),
        }
    }

    /// Renders hypothesis `h`'s optimum in environment `env_id` afresh, as
    /// element `id` (ids must be unique on a page: the replay refers to
    /// them), in the environment's frame ([`Ready::frame`]).
    pub fn render_scene(&self, id: &str, env_id: EnvId, h: HypIndex) -> anyhow::Result<String> {
        let i = self
            .domain
            .index_of(env_id)
            .ok_or_else(|| anyhow::anyhow!("environment {env_id} is not in the domain"))?;
        let env = Environment::from_id(env_id)?;
        let states = rollout(&self.domain.optimum(i, h).controls);
        let frame = self.frame(env_id, h)?;
        // Options are "option{letter}" on the participant's pages and
        // "q{k}{letter}" on the admin's replay.
        let letter = id.chars().last().filter(|c| OPTION_LETTERS.contains(c));
        let what = match letter {
            Some(letter) if id.starts_with("option") || id.starts_with('q') => {
                format!("Option {letter}")
            }
            _ => "The self-driving car's drive".to_string(),
        };
        Ok(svg::trajectory_svg(
            id,
            &env,
            &states,
            &frame,
            &svg::describe(&env, &what),
        ))
    }
}

/// Element id of the training scene.
pub const TRAINING_SCENE: &str = "example";
/// Letters of the four options, in the order shown.
pub const OPTION_LETTERS: [char; 4] = ['A', 'B', 'C', 'D'];

pub fn option_scene_id(letter: char) -> String {
    format!("option{letter}")
}
