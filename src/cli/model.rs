//! `exemplar model`: every constant of the model.

use clap::Args;
use serde::Serialize;

use super::DomainArgs;
use crate::driving::env::N_ENVIRONMENTS;
use crate::driving::features::Normalization;
use crate::driving::params::{self, ModelConstants};

#[derive(Args, Debug)]
pub struct ModelArgs {
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub domain: DomainArgs,
}

#[derive(Serialize)]
struct Output {
    constants: ModelConstants,
    environments: usize,
    hypotheses: Vec<[f64; 5]>,
    theta_star_index: usize,
    /// `min`/`max` per goal (merge_right, forward) and feature; the distance
    /// feature is not normalised (0, 1).
    normalization: Normalization,
}

pub fn run(args: ModelArgs) -> anyhow::Result<()> {
    let (domain, _) = super::precompute::load_domain(&args.domain);
    let out = Output {
        constants: params::constants(),
        environments: N_ENVIRONMENTS,
        hypotheses: domain.hypotheses.thetas.clone(),
        theta_star_index: domain.hypotheses.star,
        normalization: domain.normalization,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{}", serde_json::to_string_pretty(&out.constants)?);
        println!("normalization: {:?}", out.normalization);
        println!(
            "{} hypotheses, theta* = #{}",
            out.hypotheses.len(),
            out.theta_star_index
        );
    }
    Ok(())
}
