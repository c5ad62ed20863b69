use exemplar::driving::{dynamics, env::*, features::*, optimize::*};
fn main() {
    let hyps = exemplar::driving::hypotheses::Hypotheses::default_space();
    let mut n = Normalization::identity();
    n.min[0] = [0.0, 3.4745066514098063e-8, 1.7268697823555844e-6, 3.568239170209356e-14, 538.7180559937864];
    n.max[0] = [1.0, 153.38707309379024, 60985.958955784714, 14.477736588839365, 17674.0772748338];
    let theta = hyps.thetas[446];
    let p = Problem { goal: Goal::MergeRight, weights: n.raw_weights(Goal::MergeRight, &theta), other: None };
    let so = solve(&p, &standard_seeds()[1], &SolverSettings { max_iterations: 30, ..Default::default() });
    println!("{:?}", so.controls);
    let _ = dynamics::rollout(&so.controls);
}
