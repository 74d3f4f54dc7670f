//! `[kpi]`: the references and bounds the run should keep.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawKpi {
    #[serde(default)]
    track: Vec<Spanned<RawTrack>>,
    #[serde(default)]
    input_bounds: BTreeMap<String, Spanned<Vec<f64>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTrack {
    signal: Spanned<String>,
    reference: Spanned<RawReference>,
    band: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub(super) enum RawReference {
    Value(f64),
    Name(String),
}

/// What a tracked signal should follow: `reference` of a `[[kpi.track]]` table.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// A constant (`reference = 1.0`).
    Value(f64),
    /// The value of an optimizer parameter that the run file sets in `[optimizer]
    /// parameters` (`reference = "optimizer.setpoint_cart_pos"`): the interfaces have no
    /// getter, so only a value the run file sets is known.
    OptimizerParameter(String),
}

/// One `[[kpi.track]]` table: a signal that should follow a reference, within a band.
/// Resolved against the plugins' names at setup by [`crate::report::kpi::resolve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// A state, output or input name as the optimizer's model gives it, or a `trace.csv`
    /// column (`x.cart_pos`, `y.cart_pos_meas`, `u.u_cart`).
    pub signal: String,
    /// What the signal should follow.
    pub reference: Reference,
    /// The tolerance: the signal is within the band when `|signal - reference| <= band`.
    pub band: Option<f64>,
    /// The line of the table in the run file, for messages.
    pub line: usize,
}

/// One entry of `[kpi] input_bounds`: the range an input should stay in.
#[derive(Debug, Clone, PartialEq)]
pub struct InputBound {
    /// The input's name (or its `trace.csv` column, `u.<name>`).
    pub input: String,
    /// The lower bound.
    pub lower: f64,
    /// The upper bound (`>= lower`).
    pub upper: f64,
    /// The line in the run file.
    pub line: usize,
}

/// The `[kpi]` section: what the run should achieve. The plots draw it; KPIs are computed
/// from it and `trace.csv`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Kpi {
    /// `[[kpi.track]]` tables, in file order.
    pub tracks: Vec<Track>,
    /// `input_bounds`, by input name.
    pub input_bounds: Vec<InputBound>,
}

/// Validates `[kpi]`: every number finite, bands positive, bounds ordered, references a
/// number or `"optimizer.<name>"`. Names are checked against the plugins at setup.
pub(super) fn kpi(cx: &Ctx<'_>, raw: &RawKpi) -> Result<Kpi, ConfigError> {
    let mut tracks = Vec::new();
    for (i, t) in raw.track.iter().enumerate() {
        let table = t.get_ref();
        let key = |k: &str| format!("kpi.track[{i}].{k}");
        let reference = match table.reference.get_ref() {
            RawReference::Value(v) if !v.is_finite() => {
                return cx.err(table.reference.span(), &key("reference"), "must be finite")
            }
            RawReference::Value(v) => Reference::Value(*v),
            RawReference::Name(s) => match s.strip_prefix("optimizer.") {
                Some(name) if !name.is_empty() => Reference::OptimizerParameter(name.into()),
                _ => {
                    return cx.err(
                        table.reference.span(),
                        &key("reference"),
                        format!("'{s}' is neither a number nor \"optimizer.<parameter name>\""),
                    )
                }
            },
        };
        let band = match &table.band {
            Some(b) if !(*b.get_ref() > 0.0 && b.get_ref().is_finite()) => {
                return cx.err(
                    b.span(),
                    &key("band"),
                    format!("must be a positive number, got {}", b.get_ref()),
                )
            }
            b => b.as_ref().map(|b| *b.get_ref()),
        };
        tracks.push(Track {
            signal: table.signal.get_ref().clone(),
            reference,
            band,
            line: cx.line(t.span()),
        });
    }
    let mut input_bounds = Vec::new();
    for (name, b) in &raw.input_bounds {
        let key = format!("kpi.input_bounds.{name}");
        match b.get_ref()[..] {
            [lo, hi] if lo.is_finite() && hi.is_finite() && lo <= hi => {
                input_bounds.push(InputBound {
                    input: name.clone(),
                    lower: lo,
                    upper: hi,
                    line: cx.line(b.span()),
                })
            }
            [lo, hi] if lo.is_finite() && hi.is_finite() => {
                return cx.err(
                    b.span(),
                    &key,
                    format!("lower bound {lo} is above upper bound {hi}"),
                )
            }
            _ => {
                return cx.err(
                    b.span(),
                    &key,
                    format!(
                        "must be [lower, upper], two finite numbers; got {:?}",
                        b.get_ref()
                    ),
                )
            }
        }
    }
    Ok(Kpi {
        tracks,
        input_bounds,
    })
}
