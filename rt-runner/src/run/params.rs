//! The run file's parameter values handed to the plugins at setup: each vector completed
//! from the run file and the plugins' defaults, and every setup call's result named.

use super::*;

/// The result of a setup call that sets values from the run file: a code other than 0 is a
/// setup error (exit 2) naming the role, the library and the function.
pub(super) fn call_result(
    role: Role,
    path: &Path,
    function: &'static str,
    r: Result<i32, CallError>,
) -> Result<bool, Exit> {
    match r {
        Ok(0) => Ok(true),
        Ok(code) => Err(SetupError::Call {
            role,
            path: path.to_path_buf(),
            function,
            code,
        }
        .into()),
        Err(CallError::Unsupported(f)) => Err(Exit::new(
            ExitCode::Config,
            format!(
                "the run file sets values through {f}, which the {role} library does not export"
            ),
        )),
    }
}

pub(super) fn complete(
    file: &Path,
    section: &str,
    vals: Vec<Option<f64>>,
    names: &[String],
) -> Result<Vec<f64>, Exit> {
    let missing = config::unset(&vals, names);
    if !missing.is_empty() {
        return Err(Exit::new(
            ExitCode::Config,
            format!(
                "{}: {section}: no value for {} (the interfaces have no getter, so every value must be given unless the plugin exports its defaults)",
                file.display(),
                missing.join(", ")
            ),
        ));
    }
    Ok(vals.into_iter().map(|v| v.unwrap_or(0.0)).collect())
}

/// Sets an optimizer's or observer's parameters from the run file; returns the intrinsic
/// parameter values for the trace header.
pub(super) fn apply_params(
    sup: &mut Supervisor,
    cfg: &RunConfig,
    optimizer: bool,
) -> Result<Vec<ParamLine>, Exit> {
    let (p, role, section, names, prefix): (&EstimatorParams, Role, &str, Vec<String>, &str) =
        if optimizer {
            (
                &cfg.optimizer,
                Role::Optimizer,
                "optimizer",
                sup.names.optimizer_parameters.clone(),
                "opt_p",
            )
        } else {
            (
                &cfg.observer,
                Role::Observer,
                "observer",
                sup.names.observer_parameters.clone(),
                "obs_p",
            )
        };
    let file = &cfg.path;
    let lib_path = if optimizer {
        sup.libraries.paths.optimizer.clone()
    } else {
        sup.libraries.paths.observer.clone()
    };
    let pnames = sup.names.parameters.clone();
    let mut lines: Vec<ParamLine> = names
        .iter()
        .map(|n| ParamLine {
            name: n.clone(),
            value: None,
        })
        .collect();
    let set_param = |sup: &Supervisor, v: &[f64]| {
        let v = Guarded::from_slice(v);
        let v = &v;
        if optimizer {
            sup.optimizer.set_parameter(v)
        } else {
            sup.observer.set_parameter(v)
        }
    };
    let (setter, model_setter) = if optimizer {
        (Setter::OptimizerParameters, Setter::OptimizerModel)
    } else {
        (Setter::ObserverParameters, Setter::ObserverModel)
    };
    let own_defaults = defaults::of(sup, setter)?;
    for (l, v) in lines.iter_mut().zip(own_defaults.iter().flatten()) {
        l.value = Some(*v);
    }
    if !p.parameters.is_empty() {
        let mut vals = config::resolve_named(
            file,
            &format!("{section}.parameters"),
            &p.parameters,
            &names,
            prefix,
        )
        .map_err(config_exit)?;
        defaults::fill(&mut vals, own_defaults.as_deref());
        let full = complete(file, &format!("{section}.parameters"), vals, &names)?;
        let fname = if optimizer {
            "setOptParameter"
        } else {
            "setObsParameter"
        };
        call_result(role, &lib_path, fname, set_param(sup, &full))?;
        for (l, v) in lines.iter_mut().zip(&full) {
            l.value = Some(*v);
        }
    }
    let m = &p.model;
    if !m.values.is_empty() || !m.free.is_empty() {
        let sec = format!("{section}.model.parameters");
        let mut vals =
            config::resolve_named(file, &sec, &m.values, &pnames, "p").map_err(config_exit)?;
        defaults::fill(&mut vals, defaults::of(sup, model_setter)?.as_deref());
        let full = complete(file, &sec, vals, &pnames)?;
        let free = config::resolve_named(
            file,
            &format!("{section}.model.free"),
            &m.free,
            &pnames,
            "p",
        )
        .map_err(config_exit)?;
        let flags: Vec<i32> = free.iter().map(|f| i32::from(f.is_some())).collect();
        let (full, flags) = (Guarded::from_slice(&full), Guarded::from_slice(&flags));
        let r = if optimizer {
            sup.optimizer.set_model_parameter(&full, &flags)
        } else {
            sup.observer.set_model_parameter(&full, &flags)
        };
        let fname = if optimizer {
            "setOptModelParameter"
        } else {
            "setObsModelParameter"
        };
        call_result(role, &lib_path, fname, r)?;
    }
    if !m.lower.is_empty() || !m.upper.is_empty() || !m.variance.is_empty() {
        let np = pnames.len();
        let lo = config::resolve_named(
            file,
            &format!("{section}.model.lower"),
            &m.lower,
            &pnames,
            "p",
        )
        .map_err(config_exit)?;
        let hi = config::resolve_named(
            file,
            &format!("{section}.model.upper"),
            &m.upper,
            &pnames,
            "p",
        )
        .map_err(config_exit)?;
        let var = config::resolve_named(
            file,
            &format!("{section}.model.variance"),
            &m.variance,
            &pnames,
            "p",
        )
        .map_err(config_exit)?;
        let mut unc = vec![0i32; np];
        let (mut lower, mut upper, mut cov) = (Vec::new(), Vec::new(), Vec::new());
        if lo.iter().chain(&hi).any(Option::is_some) {
            lower = vec![0.0; np];
            upper = vec![0.0; np];
            for i in 0..np {
                if let (Some(l), Some(h)) = (lo[i], hi[i]) {
                    unc[i] = 1;
                    lower[i] = l;
                    upper[i] = h;
                } else if lo[i].is_some() != hi[i].is_some() {
                    return Err(Exit::new(
                        ExitCode::Config,
                        format!(
                            "{}: {section}.model: parameter {} needs both lower and upper",
                            file.display(),
                            pnames[i]
                        ),
                    ));
                }
            }
        }
        if var.iter().any(Option::is_some) {
            cov = vec![0.0; np * np];
            for i in 0..np {
                if let Some(v) = var[i] {
                    unc[i] = 2;
                    cov[i * np + i] = v;
                }
            }
        }
        // Empty bounds and covariance go as NULL, as the specification allows.
        let opt = |v: Vec<f64>| (!v.is_empty()).then(|| Guarded::from_slice(&v));
        let (unc, lower, upper, cov) =
            (Guarded::from_slice(&unc), opt(lower), opt(upper), opt(cov));
        let (lower, upper, cov) = (lower.as_ref(), upper.as_ref(), cov.as_ref());
        let r = if optimizer {
            sup.optimizer
                .set_model_parameter_uncertainty(&unc, lower, upper, cov)
        } else {
            sup.observer
                .set_model_parameter_uncertainty(&unc, lower, upper, cov)
        };
        let fname = if optimizer {
            "setOptModelParameterUncertainty"
        } else {
            "setObsModelParameterUncertainty"
        };
        call_result(role, &lib_path, fname, r)?;
    }
    Ok(lines)
}
