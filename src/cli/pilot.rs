//! `exemplar pilot`: the in-silico pilot — every condition's predicted test
//! performance under every user model (expected accuracy and expected total
//! confidence score, laid out like Table 2), and with `--json` the choice
//! distribution of every question.

use std::time::Instant;

use clap::Args;

use super::UsageError;
use super::select::{TeachingArgs, print_header};
use crate::teaching::pilot::{self, Pilot};
use crate::teaching::{Condition, ModelKind};

#[derive(Args, Debug)]
pub struct PilotArgs {
    #[command(flatten)]
    pub teaching: TeachingArgs,
    /// Predict for only these models (repeatable; default: all six).
    #[arg(long = "model", value_name = "NAME")]
    pub models: Vec<ModelKind>,
}

pub fn run(args: PilotArgs) -> anyhow::Result<()> {
    let a = &args.teaching;
    let (domain, table, mut plan) = a.plan()?;
    plan.models
        .retain(|m| args.models.is_empty() || args.models.contains(&m.kind()));
    plan.conditions.retain(|c| a.wanted(c.condition));
    let t = Instant::now();
    let result = pilot::of_plan(&domain, &table, &plan).map_err(|e| UsageError(e.to_string()))?;
    let seconds = t.elapsed().as_secs_f64();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
        return Ok(());
    }
    print_header(&domain, &plan);
    println!("pilot {seconds:.3} s");
    let conditions: Vec<Condition> = result.conditions.iter().map(|c| c.condition).collect();
    print_table(
        &result,
        &conditions,
        &format!(
            "Pilot: expected accuracy over the {} test questions (share correct, 0..1); rows learn, columns were shown",
            plan.questions.len()
        ),
        |m| format!("{:.3}", m.expected_accuracy),
    );
    print_table(
        &result,
        &conditions,
        &format!(
            "Pilot: expected total confidence score (points, -{0}..{0}); rows learn, columns were shown",
            5 * plan.questions.len()
        ),
        |m| format!("{:.2}", m.expected_score),
    );
    println!(
        "\nA learner of the row's model picks an option with the share of its belief under which the option is best; confidence 1 + round(4(q - 1/4)/(3/4)) in 1..5 (docs/teaching.md, Pilot). --json: every question's choice distribution."
    );
    Ok(())
}

fn print_table(
    result: &Pilot,
    conditions: &[Condition],
    title: &str,
    cell: impl Fn(&pilot::ModelPilot) -> String,
) {
    println!("\n{title}");
    print!("{:<28}", "");
    for c in conditions {
        print!(" {:>15}", c.name());
    }
    println!();
    for m in &result.models {
        print!("{:<28}", m.label);
        for &c in conditions {
            let v = result.get(c, m.kind).map(&cell).unwrap_or_default();
            print!(" {v:>15}");
        }
        println!();
    }
}
