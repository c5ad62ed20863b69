//! `exemplar fit`: the user models fitted to the answers in a study's
//! database (read-only, safe while the server runs), or with `--recovery N`
//! the identifiability of the planned study: N simulated participants per
//! condition from each model, every model fitted to each simulated study.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use serde::Serialize;

use super::UsageError;
use super::select::TeachingArgs;
use crate::store;
use crate::study::Mode;
use crate::study::fit::fitted::DomainIdentity;
use crate::study::fit::recovery::{self, Recovery, RecoverySettings};
use crate::study::fit::report::{FitReport, report};
use crate::study::fit::{Choice, Design, Fitter, ScopeFit};
use crate::teaching::DistanceTable;

#[derive(Args, Debug)]
pub struct FitArgs {
    #[command(flatten)]
    pub teaching: TeachingArgs,
    /// The study's SQLite database (read-only).
    #[arg(long, env = "EXEMPLAR_DB", default_value = "./data/exemplar.db")]
    pub db: PathBuf,
    /// Whose answers: sandbox, live or debug.
    #[arg(long, default_value = "live")]
    pub mode: Mode,
    /// The study id (default: the only one in the database).
    #[arg(long)]
    pub study_id: Option<String>,
    /// The stored plan whose participants to fit (default: the plan most
    /// valid participants answered under).
    #[arg(long)]
    pub plan: Option<i64>,
    /// Bootstrap resamples of the participants (0: none).
    #[arg(long, default_value_t = crate::study::fit::bootstrap::DEFAULT_RESAMPLES)]
    pub bootstrap: usize,
    /// Seed of the bootstrap's resamples and of the recovery's draws.
    #[arg(long, default_value_t = 1)]
    pub fit_seed: u64,
    /// Instead of the database: simulate this many participants per
    /// condition of the plan from each user model and report which model
    /// wins (a whole number ≥ 1).
    #[arg(long, value_parser = positive)]
    pub recovery: Option<usize>,
    /// Simulated studies per model and lapse rate (with --recovery).
    #[arg(long, default_value_t = recovery::DEFAULT_STUDIES, value_parser = positive)]
    pub studies: usize,
    /// Lapse rates to simulate, comma separated, each in [0, 1] (with
    /// --recovery).
    #[arg(long, value_delimiter = ',', value_parser = lapse, default_values_t = recovery::DEFAULT_LAPSES)]
    pub lapse: Vec<f64>,
}

fn positive(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("{s:?} is not a whole number")),
    }
}

fn lapse(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!("{v} is outside [0, 1]")),
        Err(_) => Err(format!("{s:?} is not a number")),
    }
}

pub fn run(args: FitArgs) -> anyhow::Result<()> {
    match args.recovery {
        Some(n) => run_recovery(&args, n),
        None => run_fit(&args),
    }
}

#[derive(Serialize)]
struct RecoveryOutput<'a> {
    recovery: &'a Recovery,
    seconds: f64,
}

fn run_recovery(args: &FitArgs, participants: usize) -> anyhow::Result<()> {
    let (domain, table, plan) = args.teaching.plan()?;
    let design = Design::of_plan(&domain, &table, &plan, |c| args.teaching.wanted(c))
        .map_err(|e| UsageError(e.to_string()))?;
    let start = Instant::now();
    let fitter = Fitter::new(&design);
    let settings = RecoverySettings {
        participants_per_condition: participants,
        studies: args.studies,
        lapses: args.lapse.clone(),
        seed: args.fit_seed,
    };
    let result = recovery::recovery(&fitter, &plan.models, &settings);
    let seconds = start.elapsed().as_secs_f64();
    if args.teaching.json {
        let out = RecoveryOutput {
            recovery: &result,
            seconds,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "recovery: {participants} simulated participants per condition ({} conditions), {} studies per model and lapse rate, seed {}; {seconds:.2} s",
        design.groups.len(),
        args.studies,
        args.fit_seed
    );
    for &l in &result.settings.lapses {
        println!(
            "\nlapse rate {l}: share of studies each model wins by AIC (rows: simulated from; columns: won)"
        );
        print!("{:<26}", "");
        for m in &result.models {
            print!(" {:>11}", m.name());
        }
        println!();
        for row in result.rows.iter().filter(|r| r.lapse == l) {
            let label = match row.parameter {
                Some(p) => format!("{} ({p:e})", row.generating),
                None => row.generating.to_string(),
            };
            print!("{label:<26}");
            for w in &row.wins {
                print!(" {:>10.0}%", 100.0 * w);
            }
            println!("   (BIC: {:.0}%)", 100.0 * row.recovered_bic);
        }
    }
    let twins: Vec<String> = result
        .divergences
        .iter()
        .filter(|d| d.indistinguishable)
        .map(|d| format!("{} by {}", d.generating, d.fitted))
        .collect();
    if !twins.is_empty() {
        println!(
            "\nPredicted choices reproduced exactly (no sample size tells them apart): {}",
            twins.join(", ")
        );
    }
    Ok(())
}

#[derive(Serialize)]
struct FitOutput {
    study_id: String,
    mode: Mode,
    plan_id: Option<i64>,
    /// The domain the fit was made on (what `select --fit` checks).
    #[serde(skip_serializing_if = "Option::is_none")]
    domain: Option<DomainIdentity>,
    /// Valid participants not fitted, by why.
    left_out: LeftOut,
    #[serde(flatten)]
    fit: Option<FitReport>,
    /// Why there is no fit (no plan stored, no valid participants).
    #[serde(skip_serializing_if = "Option::is_none")]
    not_computable: Option<String>,
}

#[derive(Serialize, Default)]
struct LeftOut {
    /// Answered under another stored plan (fit them with --plan).
    other_plans: BTreeMap<i64, usize>,
    /// Answered before plans were stored.
    without_plan: usize,
    /// Without exactly one answer to every question of the plan.
    incomplete: usize,
}

fn run_fit(args: &FitArgs) -> anyhow::Result<()> {
    let (config, _) = args.teaching.config()?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let (study_id, rows, plans) = runtime.block_on(async {
        let pool = store::open_read_only(&args.db)
            .await
            .map_err(|e| UsageError(format!("{e:#}")))?;
        let study_id = super::export::study_id(&pool, args.study_id.clone()).await?;
        let rows = store::valid_answers(&pool, &study_id, args.mode).await?;
        let plans = store::plan_snapshots(&mut *pool.acquire().await?).await?;
        pool.close().await;
        anyhow::Ok((study_id, rows, plans))
    })?;
    let mut per_plan: BTreeMap<Option<i64>, std::collections::BTreeSet<i64>> = BTreeMap::new();
    for r in &rows {
        per_plan
            .entry(r.plan_id)
            .or_default()
            .insert(r.participant_id);
    }
    let plan_id = chosen_plan(args.plan, &per_plan, &plans)?;
    let mut left_out = LeftOut {
        without_plan: per_plan.get(&None).map_or(0, |p| p.len()),
        ..LeftOut::default()
    };
    for (id, people) in &per_plan {
        if let Some(id) = id
            && Some(*id) != plan_id
        {
            left_out.other_plans.insert(*id, people.len());
        }
    }
    let mut out = FitOutput {
        study_id,
        mode: args.mode,
        plan_id,
        domain: None,
        left_out,
        fit: None,
        not_computable: None,
    };
    match plan_id {
        None => {
            out.not_computable =
                Some("no plan is stored in the database yet: no participant has been served".into())
        }
        Some(id) => {
            let snapshot = &plans[&id];
            let (domain, _) =
                super::precompute::load_domain(&config, args.teaching.domain.cache_use());
            let key = hex::encode(crate::driving::cache::key(&config.precompute_settings()));
            if snapshot.theta_star_index >= domain.hypotheses.len() {
                return Err(UsageError(format!(
                    "plan {id} teaches hypothesis {}, but this domain's Θ has {}",
                    snapshot.theta_star_index,
                    domain.hypotheses.len()
                ))
                .into());
            }
            let table = DistanceTable::from_domain(&domain, snapshot.theta_star_index);
            let design = Design::of_snapshot(&domain, Some(&key), &table, snapshot)
                .map_err(|e| UsageError(format!("plan {id}: {e}")))?;
            out.domain = Some(DomainIdentity {
                key,
                hypotheses: domain.hypotheses.len(),
                theta_star_index: snapshot.theta_star_index,
                theta_star: snapshot.theta_star.clone(),
            });
            let choices: Vec<Choice> = rows
                .iter()
                .filter(|r| r.plan_id == Some(id))
                .map(store::ValidAnswer::choice)
                .collect();
            let (responses, incomplete) = design.responses(&choices);
            out.left_out.incomplete = incomplete;
            let fit = report(&design, &responses, args.bootstrap, args.fit_seed)
                .map_err(|e| UsageError(e.to_string()))?;
            out.fit = Some(fit);
        }
    }
    if args.teaching.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print_fit(&out);
    }
    Ok(())
}

/// The stored plan to fit: the one asked for (which must exist), else the
/// one most valid participants answered under, else the latest.
fn chosen_plan(
    asked: Option<i64>,
    per_plan: &BTreeMap<Option<i64>, std::collections::BTreeSet<i64>>,
    plans: &BTreeMap<i64, crate::study::snapshot::PlanSnapshot>,
) -> Result<Option<i64>, UsageError> {
    Ok(match asked {
        Some(id) if plans.contains_key(&id) => Some(id),
        Some(id) => {
            return Err(UsageError(format!(
                "--plan {id}: the database has no such plan (it has {})",
                plans
                    .keys()
                    .map(i64::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        None => per_plan
            .iter()
            .filter_map(|(id, people)| Some((id.filter(|i| plans.contains_key(i))?, people.len())))
            .max_by_key(|&(id, n)| (n, id))
            .map(|(id, _)| id)
            .or_else(|| plans.keys().next_back().copied()),
    })
}

fn print_fit(out: &FitOutput) {
    println!(
        "study {}, mode {}, plan {}",
        out.study_id,
        out.mode.name(),
        out.plan_id.map_or("none".to_string(), |i| i.to_string())
    );
    let Some(fit) = &out.fit else {
        println!(
            "not computable: {}",
            out.not_computable.as_deref().unwrap_or_default()
        );
        return;
    };
    println!(
        "{} valid participants, {} answers; left out: {} under other plans, {} without a plan, {} incomplete; {:.2} s",
        fit.participants,
        fit.answers,
        out.left_out.other_plans.values().sum::<usize>(),
        out.left_out.without_plan,
        out.left_out.incomplete,
        fit.seconds
    );
    match &fit.pooled {
        Err(e) => println!("pooled: not computable: {e}"),
        Ok(s) => {
            println!("\npooled over the conditions (one τ/λ and ε for all):");
            print_scope(s, fit.pooled_bootstrap.as_ref());
        }
    }
    println!("\nper condition (best by AIC; its τ/λ and ε):");
    for c in &fit.conditions {
        match &c.fit {
            Err(e) => println!("  {:<16} not computable: {e}", c.condition.name()),
            Ok(s) => {
                let b = s.get(s.best);
                println!(
                    "  {:<16} n = {:>5}  {:<12} {:>12}  ε = {:.3}  (BIC: {})",
                    c.condition.name(),
                    s.participants,
                    s.best.name(),
                    b.parameter.map_or("-".to_string(), |p| format!("{p:.4e}")),
                    b.lapse,
                    s.best_bic
                );
            }
        }
    }
    println!(
        "\nln L: log-likelihood of the choices; k: free parameters (ε and τ/λ); weight: Akaike weight; docs/statistics.md states every formula."
    );
}

fn print_scope(s: &ScopeFit, boot: Option<&crate::study::fit::bootstrap::Bootstrap>) {
    println!(
        "  {:<12} {:>2} {:>12} {:>7} {:>11} {:>10} {:>8} {:>7} {:>10} {:>8}",
        "model", "k", "τ or λ", "ε", "ln L", "AIC", "ΔAIC", "weight", "p vs chance", "boot wins"
    );
    for m in &s.models {
        let wins = boot
            .and_then(|b| b.models.iter().find(|x| x.model == m.model))
            .map_or("-".to_string(), |x| format!("{:.0}%", 100.0 * x.wins));
        println!(
            "  {:<12} {:>2} {:>12} {:>7.3} {:>11.3} {:>10.3} {:>8.3} {:>7.3} {:>10} {:>8}",
            m.model.name(),
            m.free_parameters,
            m.parameter.map_or("-".to_string(), |p| format!("{p:.4e}")),
            m.lapse,
            m.log_likelihood,
            m.aic,
            m.delta_aic,
            m.akaike_weight,
            m.vs_chance
                .map_or("-".to_string(), |lr| format!("{:.2e}", lr.p_value)),
            wins
        );
    }
    println!("  best by AIC: {}; by BIC: {}", s.best, s.best_bic);
}
