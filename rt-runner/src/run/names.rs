//! `rt-runner --check-names RUN_FILE` (a campaign's child process, not for users): whether
//! every parameter name the run file gives, in `[optimizer]`, `[observer]`, their model
//! parameters, `[scenario] noise_std` and `[[events]]`, is a name of its plugins.
//!
//! A campaign runs it once per set and scenario before its first run, so that an event that
//! names a parameter one set's plugin does not have stops the campaign at once, not after
//! the runs before it. Loading the plugins runs their constructors and create functions,
//! which is why it is a child process: a plugin that crashes there takes only the check with
//! it. A run file whose plugins cannot be loaded or created is not checked here (exit 0,
//! the reason on stdout): its run fails with the error it has always had.

use std::path::Path;

use rt_core::supervisor::{Libraries, Supervisor};

use crate::config::{self, EstimatorParams, Overrides};
use crate::shell::exit::{Exit, ExitCode};

/// The first argument that selects the check.
pub const NAMES_ARG: &str = "--check-names";

/// The line that starts the output of a run file the check could not check.
pub const NOT_CHECKED: &str = "names not checked: ";

/// The check's entry point: `args` is `[RUN_FILE]`. `Err` (exit 2) is the run file's
/// `FILE:LINE: key: message` line.
pub fn main(args: &[String]) -> Result<String, Exit> {
    let [file] = args else {
        return Err(Exit::new(
            ExitCode::Usage,
            format!("{NAMES_ARG}: takes one run file"),
        ));
    };
    let cfg = config::load(Path::new(file), &Overrides::default())
        .map_err(|e| Exit::new(ExitCode::Config, e.0))?;
    let sim = cfg.plugins.simulation.to_string_lossy();
    if rt_core::udp::udp_target(&sim).is_some() {
        return Ok(format!("{NOT_CHECKED}the plant is over UDP ({sim})"));
    }
    for (k, v) in &cfg.env {
        // As a run sets them: before any library is loaded.
        std::env::set_var(k, v);
    }
    let libs = match Libraries::load(&cfg.plugins) {
        Ok(l) => l,
        Err(e) => return Ok(format!("{NOT_CHECKED}{}", cfg.load_error(&e))),
    };
    let sup = match Supervisor::with_io(libs, cfg.io) {
        Ok(s) => s,
        Err(e) => return Ok(format!("{NOT_CHECKED}{}", Exit::from(e).message)),
    };
    check(&sup, &cfg)?;
    Ok(String::new())
}

/// Resolves every name of `cfg` against the plugins of `sup`, as setup does.
fn check(sup: &Supervisor, cfg: &config::RunConfig) -> Result<(), Exit> {
    let n = &sup.names;
    let file = &cfg.path;
    let resolve = |section: &str, values, names: &[String], prefix| {
        config::resolve_named(file, section, values, names, prefix)
            .map(|_| ())
            .map_err(|e| Exit::new(ExitCode::Config, e.0))
    };
    let roles: [(&str, &EstimatorParams, &[String], &str); 2] = [
        (
            "optimizer",
            &cfg.optimizer,
            &n.optimizer_parameters,
            "opt_p",
        ),
        ("observer", &cfg.observer, &n.observer_parameters, "obs_p"),
    ];
    for (section, p, names, prefix) in roles {
        resolve(
            &format!("{section}.parameters"),
            &p.parameters,
            names,
            prefix,
        )?;
        let m = &p.model;
        resolve(
            &format!("{section}.model.parameters"),
            &m.values,
            &n.parameters,
            "p",
        )?;
        resolve(
            &format!("{section}.model.free"),
            &m.free,
            &n.parameters,
            "p",
        )?;
    }
    resolve(
        "scenario.noise_std",
        &cfg.scenario.noise_std,
        &n.outputs,
        "y",
    )?;
    super::events::build(sup, cfg).map(|_| ())
}
