//! `[optimizer]` and `[observer]`: intrinsic and model parameters, by name as written, and
//! their resolution against the plugins' names at setup.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEstimator {
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    model: RawModelParams,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawModelParams {
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    free: Vec<Spanned<String>>,
    #[serde(default)]
    lower: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    upper: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    variance: BTreeMap<String, Spanned<f64>>,
}

/// A value set by name (or by index) with where it was written, resolved against the
/// plugin's names at setup.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedValue {
    /// The name or index as written.
    pub key: String,
    /// The value.
    pub value: f64,
    /// The line in the run file.
    pub line: usize,
}

/// Model parameter settings for an optimizer or observer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelParams {
    /// `set*ModelParameter` values.
    pub values: Vec<NamedValue>,
    /// Parameters flagged free (`p_flag` 1); the others are fixed (0).
    pub free: Vec<NamedValue>,
    /// Lower bounds (uncertainty type 1).
    pub lower: Vec<NamedValue>,
    /// Upper bounds (uncertainty type 1).
    pub upper: Vec<NamedValue>,
    /// Variances (uncertainty type 2, a diagonal covariance).
    pub variance: Vec<NamedValue>,
}

/// Settings for an optimizer or an observer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimatorParams {
    /// Intrinsic parameters (`setOptParameter`/`setObsParameter`).
    pub parameters: Vec<NamedValue>,
    /// Model parameters.
    pub model: ModelParams,
}

/// `[optimizer]` or `[observer]`: names and values as written; they are resolved against
/// the plugins' names at setup.
pub(super) fn estimator(cx: &Ctx<'_>, e: &RawEstimator) -> EstimatorParams {
    EstimatorParams {
        parameters: cx.named(&e.parameters),
        model: ModelParams {
            values: cx.named(&e.model.parameters),
            free: cx.free(&e.model.free),
            lower: cx.named(&e.model.lower),
            upper: cx.named(&e.model.upper),
            variance: cx.named(&e.model.variance),
        },
    }
}

/// The names whose value `vals` (from [`resolve_named`]) leaves unset.
pub fn unset<'a>(vals: &[Option<f64>], names: &'a [String]) -> Vec<&'a str> {
    vals.iter()
        .zip(names)
        .filter(|(v, _)| v.is_none())
        .map(|(_, n)| n.as_str())
        .collect()
}

/// Resolves named values against `names` (by name, then by index `"3"`, then by GEMS's
/// default name such as `p_3`) into a full vector, erroring on unknown names.
pub fn resolve_named(
    file: &Path,
    section: &str,
    values: &[NamedValue],
    names: &[String],
    default_prefix: &str,
) -> Result<Vec<Option<f64>>, ConfigError> {
    let mut out = vec![None; names.len()];
    for v in values {
        let idx = names
            .iter()
            .position(|n| *n == v.key)
            .or_else(|| v.key.parse::<usize>().ok().filter(|&i| i < names.len()))
            .or_else(|| {
                v.key
                    .strip_prefix(default_prefix)
                    .and_then(|s| s.strip_prefix('_'))
                    .and_then(|s| s.parse::<usize>().ok())
                    .filter(|&i| i < names.len())
            });
        match idx {
            Some(i) => out[i] = Some(v.value),
            None => {
                return Err(ConfigError(format!(
                    "{}:{}: {section}.{}: no such name or index (known: {})",
                    file.display(),
                    v.line,
                    v.key,
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                )))
            }
        }
    }
    Ok(out)
}
