//! One fit of a study's answers, as the command line, the admin API and the
//! export bundle report it: every model pooled over the conditions and per
//! condition, each with its participant bootstrap.

use std::time::Instant;

use serde::Serialize;

use super::bootstrap::{Bootstrap, bootstrap};
use super::{
    Design, FitError, Fitter, GRID_PER_DECADE, LOG10_MAX, LOG10_MIN, Responses, ScopeFit, Search,
};
use crate::driving::env::EnvId;
use crate::study::Condition;
use crate::study::stats::{NotComputable, serialize_computed};

/// The searched range of τ and λ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GridInfo {
    pub log10_min: f64,
    pub log10_max: f64,
    pub points_per_decade: usize,
}

/// A group as the report lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupInfo {
    pub condition: Condition,
    /// Training environment ids, in the order shown.
    pub training: Vec<EnvId>,
    pub participants: usize,
}

/// One condition's fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConditionFit {
    pub condition: Condition,
    #[serde(serialize_with = "serialize_computed")]
    pub fit: Result<ScopeFit, NotComputable>,
    pub bootstrap: Option<Bootstrap>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    pub participants: usize,
    pub answers: usize,
    pub grid: GridInfo,
    pub groups: Vec<GroupInfo>,
    /// Every model over all conditions at once (one τ/λ and ε for all).
    #[serde(serialize_with = "serialize_computed")]
    pub pooled: Result<ScopeFit, NotComputable>,
    pub pooled_bootstrap: Option<Bootstrap>,
    pub conditions: Vec<ConditionFit>,
    /// Bootstrap resamples asked for (0: none) and their seed.
    pub resamples: usize,
    pub seed: u64,
    /// Wall-clock seconds of the fit and its bootstrap.
    pub seconds: f64,
}

/// The fit of `participants` to `design`, with `resamples` bootstrap
/// resamples (0 for none) drawn from `seed`.
pub fn report(
    design: &Design,
    participants: &[Responses],
    resamples: usize,
    seed: u64,
) -> Result<FitReport, FitError> {
    let start = Instant::now();
    let counts = design.counts(participants)?;
    let fitter = Fitter::new(design);
    let all = fitter.all_groups();
    let mut scopes = vec![all.clone()];
    scopes.extend(all.iter().map(|&g| vec![g]));
    let fits: Vec<Result<ScopeFit, NotComputable>> = scopes
        .iter()
        .map(|scope| fitter.fit_scope(&counts, scope, Search::Refined))
        .collect();
    let mut boots = if resamples == 0 {
        vec![None; scopes.len()]
    } else {
        bootstrap(&fitter, participants, &scopes, resamples, seed)
    };
    let mut fits = fits.into_iter();
    let pooled = fits.next().expect("the pooled scope");
    let pooled_bootstrap = boots.remove(0);
    let conditions = design
        .groups
        .iter()
        .zip(fits.zip(boots))
        .map(|(g, (fit, bootstrap))| ConditionFit {
            condition: g.condition,
            fit,
            bootstrap,
        })
        .collect();
    let n = counts.participants();
    Ok(FitReport {
        participants: n,
        answers: n * design.questions.len(),
        grid: GridInfo {
            log10_min: LOG10_MIN,
            log10_max: LOG10_MAX,
            points_per_decade: GRID_PER_DECADE,
        },
        groups: design
            .groups
            .iter()
            .zip(&counts.per_group)
            .map(|(g, &participants)| GroupInfo {
                condition: g.condition,
                training: g.training.clone(),
                participants,
            })
            .collect(),
        pooled,
        pooled_bootstrap,
        conditions,
        resamples,
        seed,
        seconds: start.elapsed().as_secs_f64(),
    })
}
