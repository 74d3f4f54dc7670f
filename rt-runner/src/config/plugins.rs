//! `[plugins]`: the libraries of a run.

use std::path::PathBuf;

use rt_core::plugin::Role;
use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};
use super::parse::base_dir;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlugins {
    model: Option<Spanned<String>>,
    optimizer_model: Option<Spanned<String>>,
    observer_model: Option<Spanned<String>>,
    optimizer: Spanned<String>,
    observer: Spanned<String>,
    simulation: Spanned<String>,
}

/// `[plugins]`: one model or both model paths, each relative to the run file, and the line
/// of each role's key.
pub(super) fn plugins(
    cx: &Ctx<'_>,
    raw: &Spanned<RawPlugins>,
) -> Result<(rt_core::supervisor::PluginPaths, Vec<(Role, usize)>), ConfigError> {
    let base = base_dir(cx.path);
    let resolve = |s: &Spanned<String>| -> PathBuf {
        let p = PathBuf::from(s.get_ref());
        // A plant over the network (`udp://HOST:PORT`) is an address, not a path.
        if p.is_absolute() || rt_core::udp::udp_target(s.get_ref()).is_some() {
            p
        } else {
            base.join(p)
        }
    };
    let pl = raw.get_ref();
    let (om, bm) = match (&pl.model, &pl.optimizer_model, &pl.observer_model) {
        (Some(m), None, None) => (resolve(m), resolve(m)),
        (None, Some(a), Some(b)) => (resolve(a), resolve(b)),
        (Some(m), _, _) => {
            return cx.err(
                m.span(),
                "plugins.model",
                "give either model or both optimizer_model and observer_model",
            )
        }
        _ => {
            return cx.err(
                raw.span(),
                "plugins",
                "give either model or both optimizer_model and observer_model",
            )
        }
    };
    let mut lines = match (&pl.model, &pl.optimizer_model, &pl.observer_model) {
        (Some(m), _, _) => vec![(Role::Model, cx.line(m.span()))],
        (_, Some(a), Some(b)) => vec![
            (Role::OptimizerModel, cx.line(a.span())),
            (Role::ObserverModel, cx.line(b.span())),
        ],
        _ => vec![],
    };
    for (role, key) in [
        (Role::Optimizer, &pl.optimizer),
        (Role::Observer, &pl.observer),
        (Role::Simulation, &pl.simulation),
    ] {
        lines.push((role, cx.line(key.span())));
    }
    let paths = rt_core::supervisor::PluginPaths {
        optimizer_model: om,
        observer_model: bm,
        optimizer: resolve(&pl.optimizer),
        observer: resolve(&pl.observer),
        simulation: resolve(&pl.simulation),
    };
    Ok((paths, lines))
}
