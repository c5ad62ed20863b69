use exemplar::driving::{env::*, features::*, optimize::*};
fn main() {
    let hyps = exemplar::driving::hypotheses::Hypotheses::default_space();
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
    let p = Problem {
        goal: Goal::MergeRight,
        weights: n.raw_weights(Goal::MergeRight, hyps.theta_star()),
        other: None,
    };
    let t = std::time::Instant::now();
    let mut it = 0;
    let mut ro = 0;
    for s in standard_seeds() {
        let so = solve(
            &p,
            &s,
            &SolverSettings {
                max_iterations: 100,
                ..Default::default()
            },
        );
        it += so.iterations;
        ro += so.rollouts;
        println!("{:.7} it {} ro {}", so.cost, so.iterations, so.rollouts);
    }
    let el = t.elapsed().as_secs_f64();
    println!(
        "{:.1} us per iteration, {:.1} us per solve",
        el * 1e6 / it as f64,
        el * 1e6 / 20.0
    );
    let _ = ro;
}
