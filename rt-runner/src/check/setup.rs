//! The setup checks of a complete set: the counts of the models, the optimizer, the
//! observer and the simulation must agree.

use std::path::Path;

use rt_core::plugin::Role;
use rt_core::supervisor::{InitialMeasurement, Libraries, PluginPaths, Supervisor};

use super::estimator::load_error_text;
use super::verdict::Verdict::{Fail, Pass};
use super::verdict::{fmt_values, pass};
use super::worker::Worker;

/// The setup checks of a complete set.
pub(super) fn test_setup(w: &mut Worker, paths: &PluginPaths, sizes: Option<(usize, usize)>) {
    let mut libs = None;
    w.rule("setup: the libraries load for a run:", |w| {
        w.call("dlopen (all libraries)");
        match Libraries::load(paths) {
            Ok(l) => {
                libs = Some(l);
                pass()
            }
            Err(e) => Fail(load_error_text(&e)),
        }
    });
    let Some(libs) = libs else { return };
    let mut sup = None;
    w.rule("setup: the counts agree:", |w| {
        w.call("setup (create*, init*, the count and name functions)");
        match Supervisor::new(libs) {
            Ok(s) => {
                let c = s.counts;
                let t = format!(
                    "nx {}, nu {}, ny {}, np {}; {} optimizer and {} observer parameters",
                    c.states,
                    c.inputs,
                    c.outputs,
                    c.parameters,
                    s.optimizer_parameters,
                    s.observer_parameters
                );
                sup = Some(s);
                Pass(t)
            }
            Err(e) => Fail(e.to_string()),
        }
    });
    let Some(mut sup) = sup else { return };
    if let Some((nu, ny)) = sizes {
        w.rule("setup: NU NY match the model:", |_| {
            let c = sup.counts;
            if (nu, ny) == (c.inputs, c.outputs) {
                Pass(format!("nu {nu}, ny {ny}"))
            } else {
                Fail(format!(
                    "NU {nu} NY {ny} given, the model has {} inputs and {} outputs",
                    c.inputs, c.outputs
                ))
            }
        });
    }
    w.rule("setup: the initial state:", |w| {
        w.call("setup (getInitialInputs, makeSimStep, getInitialState)");
        match sup.initialize(InitialMeasurement::SimStep) {
            Ok(()) => Pass(format!(
                "u0 = {}, x0 = {}",
                fmt_values(&sup.buffers.u),
                fmt_values(&sup.buffers.x)
            )),
            Err(e) => Fail(e.to_string()),
        }
    });
    free_setup(w, sup);
}

/// Frees the setup's instances one call at a time, as dropping the supervisor does (the
/// optimizer, the observer, the simulation, then the libraries), with a call marker that
/// names the function and its library before each.
fn free_setup(w: &mut Worker, sup: Supervisor) {
    let Supervisor {
        optimizer,
        observer,
        simulation,
        optimizer_model,
        observer_model,
        libraries,
        ..
    } = sup;
    let paths = libraries.paths.clone();
    let mut call = |f: &str, role: Role, path: &Path| {
        w.call(&format!("{f} of {role} {}", path.display()));
    };
    optimizer.free_for_test(|f| call(f, Role::Optimizer, &paths.optimizer));
    observer.free_for_test(|f| call(f, Role::Observer, &paths.observer));
    call("freeSimApp", Role::Simulation, &paths.simulation);
    drop(simulation);
    // The optimizer and the observer freed the models they were given.
    drop((optimizer_model, observer_model));
    w.call("dlclose (the libraries' destructors)");
    drop(libraries);
}
