//! Parameter defaults from the plugins' `get*ParameterDefaults` extension
//! (`include/EMBOCON_Extensions.h`, outside the specification).
//!
//! The interfaces have no getter, so without the extension the executive knows a vector
//! only when the run file gives every value. A plugin that exports it tells the executive
//! each default: the run file, an event or a campaign set then gives only the names it
//! changes, and the executive fills in the rest from the defaults.

use std::collections::BTreeMap;

use rt_core::events::Setter;
use rt_core::supervisor::{SetupError, Supervisor};

use crate::shell::exit::Exit;

/// The defaults of the vector `setter` sets; `None` when its library has no defaults
/// extension. A failing defaults call is a setup error naming the function.
pub fn of(sup: &Supervisor, setter: Setter) -> Result<Option<Vec<f64>>, Exit> {
    let (r, function, role, path) = match setter {
        Setter::OptimizerParameters => (
            sup.optimizer.parameter_defaults(),
            "getOptParameterDefaults",
            rt_core::plugin::Role::Optimizer,
            &sup.libraries.paths.optimizer,
        ),
        Setter::OptimizerModel => (
            sup.optimizer.model_parameter_defaults(),
            "getOptModelParameterDefaults",
            rt_core::plugin::Role::Optimizer,
            &sup.libraries.paths.optimizer,
        ),
        Setter::ObserverParameters => (
            sup.observer.parameter_defaults(),
            "getObsParameterDefaults",
            rt_core::plugin::Role::Observer,
            &sup.libraries.paths.observer,
        ),
        Setter::ObserverModel => (
            sup.observer.model_parameter_defaults(),
            "getObsModelParameterDefaults",
            rt_core::plugin::Role::Observer,
            &sup.libraries.paths.observer,
        ),
    };
    match r {
        None => Ok(None),
        Some(Ok(v)) => Ok(Some(v)),
        Some(Err(code)) => Err(SetupError::Call {
            role,
            path: path.clone(),
            function,
            code,
        }
        .into()),
    }
}

/// Fills every unset value of `given` from `defaults`, when there are defaults.
pub fn fill(given: &mut [Option<f64>], defaults: Option<&[f64]>) {
    if let Some(d) = defaults {
        for (g, d) in given.iter_mut().zip(d) {
            g.get_or_insert(*d);
        }
    }
}

/// The defaults of the intrinsic parameters by role and name, for `report.json`.
pub fn report(sup: &Supervisor) -> Result<BTreeMap<String, BTreeMap<String, Option<f64>>>, Exit> {
    let mut out = BTreeMap::new();
    for (role, setter, names) in [
        (
            "optimizer",
            Setter::OptimizerParameters,
            &sup.names.optimizer_parameters,
        ),
        (
            "observer",
            Setter::ObserverParameters,
            &sup.names.observer_parameters,
        ),
    ] {
        if let Some(d) = of(sup, setter)? {
            let m = names
                .iter()
                .zip(d)
                .map(|(n, v)| (n.clone(), v.is_finite().then_some(v)))
                .collect();
            out.insert(role.to_string(), m);
        }
    }
    Ok(out)
}
