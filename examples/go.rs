use exemplar::driving::{dynamics, env::*, features::*, optimize::*};
fn main() {
    let h: usize = std::env::args().nth(1).unwrap().parse().unwrap();
    let hyps = exemplar::driving::hypotheses::Hypotheses::default_space();
    struct D {
        normalization: Normalization,
    }
    let mut n = Normalization::identity();
    n.min[0] = [
        0.0,
        3.4745066514098063e-8,
        1.7268697823555844e-6,
        3.568239170209356e-14,
        538.7180559937864,
    ];
    n.max[0] = [
        1.0,
        153.38707309379024,
        60985.958955784714,
        14.477736588839365,
        17674.0772748338,
    ];
    let d = D { normalization: n };
    let goal = Goal::MergeRight;
    let theta = hyps.thetas[h];
    let p = Problem {
        goal,
        weights: d.normalization.raw_weights(goal, &theta),
        other: None,
    };
    let lib = [0.0; 100];
    let score = |u: &[f64; 100]| {
        let st = dynamics::rollout(u);
        let f = own_features(goal, &st);
        (d.normalization.reward(goal, &theta, &f), f, st[50][0])
    };
    println!("library: cost {:.6} reward {:?}", p.cost(&lib), score(&lib));
    for (i, sd) in standard_seeds().iter().enumerate() {
        for m in [10, 20, 40, 100] {
            let so = solve(
                &p,
                sd,
                &SolverSettings {
                    max_iterations: m,
                    ..Default::default()
                },
            );
            let u = dynamics::round_controls(&so.controls);
            let (r, _, x) = score(&u);
            print!(
                "{i} ({m}): {:.6} {:.6} it {} ro {} | ",
                so.cost, r, so.iterations, so.rollouts
            );
            let _ = x;
        }
        println!();
        if i == 7 {
            let so = solve(
                &p,
                sd,
                &SolverSettings {
                    max_iterations: 300,
                    ..Default::default()
                },
            );
            println!("cost {}", so.cost);
            show(&so.controls);
        }
    }
}
#[allow(dead_code)]
fn show(u: &[f64; 100]) {
    let st = dynamics::rollout(u);
    for t in (0..=50).step_by(5) {
        let s = st[t];
        println!(
            "t {:.1} x {:.2} y {:.1} h {:.4} v {:.2} steer {:.4} | u {:?}",
            t as f64 * 0.1,
            s[0],
            s[1],
            s[2],
            s[3],
            s[4],
            if t < 50 {
                [u[2 * t], u[2 * t + 1]]
            } else {
                [0.0, 0.0]
            }
        );
    }
}
