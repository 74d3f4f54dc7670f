//! `[scenario]`: the noise seed and the measurement noise.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};
use super::params::NamedValue;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    name: Option<String>,
    seed: Option<Spanned<i64>>,
    #[serde(default)]
    noise_std: BTreeMap<String, Spanned<f64>>,
}

/// Measurement noise added between the simulation and the observer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scenario {
    /// A name for the report.
    pub name: Option<String>,
    /// The noise seed.
    pub seed: u64,
    /// Per-output standard deviation, by output name or index.
    pub noise_std: Vec<NamedValue>,
}

/// `[scenario]`: the seed (default 1) and the noise, each standard deviation finite and
/// not negative.
pub(super) fn scenario(cx: &Ctx<'_>, sc: &RawScenario) -> Result<Scenario, ConfigError> {
    let seed = match &sc.seed {
        Some(s) => cx.non_negative(s, "scenario.seed")?,
        None => 1,
    };
    for (k, v) in &sc.noise_std {
        if !(*v.get_ref() >= 0.0 && v.get_ref().is_finite()) {
            return cx.err(
                v.span(),
                &format!("scenario.noise_std.{k}"),
                "must be a finite value >= 0",
            );
        }
    }
    Ok(Scenario {
        name: sc.name.clone(),
        seed,
        noise_std: cx.named(&sc.noise_std),
    })
}
