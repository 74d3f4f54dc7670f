//! `[safety]`: the safe input applied after an abnormal stop.

use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSafety {
    safe_input: Option<Spanned<Vec<f64>>>,
}

/// `[safety] safe_input`: every element finite; with its line, for the count check at setup.
pub(super) fn safety(
    cx: &Ctx<'_>,
    raw: &RawSafety,
) -> Result<(Option<Vec<f64>>, usize), ConfigError> {
    let Some(s) = &raw.safe_input else {
        return Ok((None, 0));
    };
    if let Some((i, v)) = s.get_ref().iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return cx.err(
            s.span(),
            "safety.safe_input",
            format!("element {i} is {v}, not a finite number: the plant would get it"),
        );
    }
    Ok((Some(s.get_ref().clone()), cx.line(s.span())))
}
