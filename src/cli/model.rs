//! `exemplar model`: every constant of the model.

use clap::Args;

use super::DomainArgs;
use crate::driving::describe::ModelDescription;

#[derive(Args, Debug)]
pub struct ModelArgs {
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub domain: DomainArgs,
}

pub fn run(args: ModelArgs) -> anyhow::Result<()> {
    let config = args.domain.load_config()?;
    let (domain, _) = super::precompute::load_domain(&config, args.domain.cache_use());
    let out = ModelDescription::of(&domain);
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
