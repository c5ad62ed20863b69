//! A fit file (`exemplar fit --json`'s output) read back as the model a
//! `fitted` condition teaches with: the pooled fit's best model by AIC at
//! its estimated τ or λ. Refused, naming the mismatch, when the fit was
//! made on another domain or Θ, when it has no fit, or when chance fitted
//! best (then no user model explains the answers better than guessing, and
//! there is nothing to teach with).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::FitModel;
use crate::teaching::{FitSource, FittedModel, ModelKind};

/// What a fit was made on: the precompute cache key of the domain and its
/// Θ, and the θ* the fitted plan taught. Written into every fit file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DomainIdentity {
    pub key: String,
    pub hypotheses: usize,
    pub theta_star_index: usize,
    pub theta_star: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitFileError {
    #[error("cannot read the fit file {file}: {reason}")]
    Read { file: String, reason: String },
    #[error("the fit file {file} is not the JSON of `exemplar fit --json`: {reason}")]
    Format { file: String, reason: String },
    #[error("the fit file {file} has no fit: {reason}")]
    NoFit { file: String, reason: String },
    #[error(
        "the fit file {file} was fitted on a Θ of {theirs} hypotheses; this configuration's Θ has {ours}"
    )]
    OtherTheta {
        file: String,
        theirs: usize,
        ours: usize,
    },
    #[error(
        "the fit file {file} was fitted on the domain {theirs}; this configuration's domain is {ours} (use the precompute settings and --every the fitted study ran with)"
    )]
    OtherDomain {
        file: String,
        theirs: String,
        ours: String,
    },
    #[error(
        "the fit file {file}: chance fits the answers best, so no user model explains them better than guessing and there is no model to teach with"
    )]
    ChanceBest { file: String },
}

/// The parts of a fit file read back.
#[derive(Deserialize)]
struct FitFile {
    study_id: String,
    mode: String,
    plan_id: Option<i64>,
    domain: Option<DomainIdentity>,
    pooled: Option<serde_json::Value>,
    not_computable: Option<String>,
}

#[derive(Deserialize)]
struct Pooled {
    participants: usize,
    best: String,
    models: Vec<PooledModel>,
}

#[derive(Deserialize)]
struct PooledModel {
    model: String,
    parameter: Option<f64>,
    lapse: f64,
    log_likelihood: f64,
    aic: f64,
}

/// The fitted model of the fit file at `path`, checked against the domain
/// `ours` (its cache key and Θ).
pub fn read(path: &Path, ours: &DomainIdentity) -> Result<FittedModel, FitFileError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| FitFileError::Read {
        file: file.clone(),
        reason: e.to_string(),
    })?;
    parse(&file, &bytes, ours)
}

/// [`read`] on the file's bytes (`file` names it in errors and the source).
pub fn parse(file: &str, bytes: &[u8], ours: &DomainIdentity) -> Result<FittedModel, FitFileError> {
    let format = |reason: String| FitFileError::Format {
        file: file.to_string(),
        reason,
    };
    let f: FitFile = serde_json::from_slice(bytes).map_err(|e| format(e.to_string()))?;
    if let Some(reason) = f.not_computable {
        return Err(FitFileError::NoFit {
            file: file.to_string(),
            reason,
        });
    }
    let domain = f
        .domain
        .ok_or_else(|| format("it names no domain (made by an older version?)".into()))?;
    if domain.hypotheses != ours.hypotheses {
        return Err(FitFileError::OtherTheta {
            file: file.to_string(),
            theirs: domain.hypotheses,
            ours: ours.hypotheses,
        });
    }
    if domain.key != ours.key {
        return Err(FitFileError::OtherDomain {
            file: file.to_string(),
            theirs: domain.key,
            ours: ours.key.clone(),
        });
    }
    let pooled = f
        .pooled
        .ok_or_else(|| format("it has no pooled fit".into()))?;
    if let Some(reason) = pooled.get("not_computable").and_then(|v| v.as_str()) {
        return Err(FitFileError::NoFit {
            file: file.to_string(),
            reason: reason.to_string(),
        });
    }
    let pooled: Pooled = serde_json::from_value(pooled).map_err(|e| format(e.to_string()))?;
    let best: FitModel = pooled
        .best
        .parse()
        .map_err(|e: super::UnknownFitModel| format(e.to_string()))?;
    let kind: ModelKind = match best {
        FitModel::Chance => {
            return Err(FitFileError::ChanceBest {
                file: file.to_string(),
            });
        }
        FitModel::User(k) => k,
    };
    let m = pooled
        .models
        .iter()
        .find(|m| m.model == pooled.best)
        .ok_or_else(|| format(format!("the best model {} has no fit", pooled.best)))?;
    let model = match (kind.has_parameter(), m.parameter) {
        (false, _) => kind.with_parameter(0.0),
        (true, Some(v)) if v.is_finite() && v > 0.0 => kind.with_parameter(v),
        (true, v) => {
            return Err(format(format!(
                "the best model {kind} has no usable parameter ({v:?})"
            )));
        }
    };
    Ok(FittedModel {
        model,
        source: FitSource {
            file: file.to_string(),
            file_blake3: blake3::hash(bytes).to_hex().to_string(),
            study_id: f.study_id,
            mode: f.mode,
            plan_id: f.plan_id,
            participants: pooled.participants,
            criterion: "aic".to_string(),
            log_likelihood: m.log_likelihood,
            aic: m.aic,
            lapse: m.lapse,
            domain_key: domain.key,
        },
    })
}
