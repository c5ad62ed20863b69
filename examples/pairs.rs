use exemplar::driving::{cache, dynamics, env::*, features, library::*, strategy::EnvClass};
use rayon::prelude::*;
fn main() {
    let s = PrecomputeSettings::default();
    let d = cache::load(std::path::Path::new("/tmp/cfull"), &s).unwrap();
    let states: Vec<Vec<_>> = d
        .goal_only
        .iter()
        .map(|l| l.controls.iter().map(dynamics::rollout).collect())
        .collect();
    let res: Vec<(usize, EnvClass)> = d
        .env_ids
        .par_iter()
        .enumerate()
        .map(|(i, &id)| {
            let e = Environment::from_id(id).unwrap();
            let tr = e.other_track();
            let n = states[e.goal.index()]
                .iter()
                .filter(|s| features::distance_feature(s, &tr) > 0.0)
                .count();
            (n, d.libraries[i].class)
        })
        .collect();
    let mut tot = [0usize; 4];
    let mut envs = [0usize; 4];
    for (n, c) in &res {
        if *n > 0 {
            tot[*c as usize] += n;
            envs[*c as usize] += 1;
        }
    }
    println!(
        "interacting pairs per class (merging, braking, tailgating, other): {:?} in envs {:?}",
        tot, envs
    );
    let mut hist = vec![0; 11];
    for (n, _) in &res {
        if *n > 0 {
            hist[(*n * 10 / 2401).min(10)] += 1;
        }
    }
    println!(
        "histogram of fraction of interacting θ per env (deciles): {:?}",
        hist
    );
}
