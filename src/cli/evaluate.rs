//! `exemplar evaluate`: Table 2 (every condition's sequence under every
//! user model) and Fig. 2 (examples per strategy per condition).

use clap::Args;

use super::select::{TeachingArgs, print_header};
use crate::teaching::{self, ModelKind, strategy_names};

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    #[command(flatten)]
    pub teaching: TeachingArgs,
    /// Evaluate under only these models (repeatable; default: all six).
    #[arg(long = "model", value_name = "NAME")]
    pub models: Vec<ModelKind>,
}

pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    let a = &args.teaching;
    let (domain, table, plan) = a.plan()?;
    let models: Vec<_> = plan
        .models
        .iter()
        .filter(|m| args.models.is_empty() || args.models.contains(&m.kind()))
        .copied()
        .collect();
    let conditions: Vec<_> = plan
        .conditions
        .iter()
        .filter(|c| a.wanted(c.condition))
        .collect();
    let eval = teaching::evaluate(&table, &models, &conditions);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&eval)?);
        return Ok(());
    }
    print_header(&domain, &plan);
    println!(
        "\nTable 2: P_row(θ* | the column's sequence); rows evaluate, columns were selected by"
    );
    print!("{:<28}", "");
    for c in &eval.conditions {
        print!(" {:>15}", c.name());
    }
    println!();
    for (m, row) in eval.models.iter().zip(&eval.p) {
        print!("{:<28}", m.label());
        for v in row {
            print!(" {v:>15.3}");
        }
        println!();
    }
    print!("{:<28}", "examples");
    for n in &eval.lengths {
        print!(" {n:>15}");
    }
    println!();
    println!("\nFig. 2: examples per strategy of θ*'s optimum");
    print!("{:<16}", "");
    for s in strategy_names() {
        print!(" {:>17}", s);
    }
    println!();
    for (c, counts) in eval.conditions.iter().zip(&eval.strategy_counts) {
        print!("{:<16}", c.name());
        for n in counts {
            print!(" {n:>17}");
        }
        println!();
    }
    Ok(())
}
