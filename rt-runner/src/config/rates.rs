//! `[rates]`: the divisors of the slower rates and their mode.

use rt_core::rates::{RateMode, Rates};
use serde::Deserialize;
use toml::Spanned;

use super::cycle::RunLength;
use super::error::{ConfigError, Ctx};

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRates {
    optimizer: Option<Spanned<i64>>,
    observer: Option<Spanned<i64>>,
    mode: Option<Spanned<String>>,
}

/// Longest accepted divisor of a rate.
pub(super) const MAX_DIVISOR: u64 = 1_000_000;

/// Validates `[rates]`: each divisor a whole number from 1 to [`MAX_DIVISOR`] and, when the
/// run's `length` is known, below it (else the slower call's first result would be due after
/// the last step); the mode one of the two; no optimizer step details with a slower optimizer.
pub(super) fn rates(
    cx: &Ctx<'_>,
    raw: Option<&RawRates>,
    details_horizon: usize,
    details_key: &Option<Spanned<i64>>,
    length: Option<RunLength>,
) -> Result<Rates, ConfigError> {
    let Some(r) = raw else {
        return Ok(Rates::default());
    };
    let divisor = |v: &Option<Spanned<i64>>, key: &str| -> Result<u32, ConfigError> {
        let Some(v) = v else { return Ok(1) };
        let n = *v.get_ref();
        if n < 1 || n as u64 > MAX_DIVISOR {
            return cx.err(
                v.span(),
                key,
                format!("must be a whole number of base periods from 1 to {MAX_DIVISOR}, got {n}"),
            );
        }
        // The call at slow tick 0 hands its result to tick n: with n or fewer steps it runs
        // once and nothing it computes is ever applied.
        if let Some(len) = length.filter(|len| n > 1 && n as u64 >= len.steps) {
            let call = key.trim_start_matches("rates.");
            return cx.err(
                v.span(),
                key,
                format!(
                    "{n} base periods is not less than the run ({}): the {call} would run at step 0 only, and its result, due at step {n}, would never be applied",
                    len.describe("")
                ),
            );
        }
        Ok(n as u32)
    };
    let rates = Rates {
        optimizer: divisor(&r.optimizer, "rates.optimizer")?,
        observer: divisor(&r.observer, "rates.observer")?,
        mode: cx.enum_value(
            &r.mode,
            "rates.mode",
            &[
                ("preemptive", RateMode::Preemptive),
                ("inline", RateMode::Inline),
            ],
            RateMode::Preemptive,
        )?,
    };
    if let (true, Some(h)) = (rates.optimizer > 1 && details_horizon > 0, details_key) {
        return cx.err(
            h.span(),
            "cycle.details_horizon",
            format!(
                "not available with a slower optimizer (rates.optimizer = {})",
                rates.optimizer
            ),
        );
    }
    Ok(rates)
}
