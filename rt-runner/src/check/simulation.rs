//! The SimulationApplication interface's test.

use std::path::Path;
use std::sync::Arc;

use rt_core::guard::Arg;
use rt_core::plugin::{CallError, Role, Simulation, SimulationApi};

use super::verdict::Verdict::{Pass, Skip};
use super::verdict::{count_verdict, fmt_values, need, output_verdict, pass, Counts, In, Out};
use super::worker::Worker;
use super::GENEROUS_LEN;

/// The SimulationApplication interface in call order.
pub(super) const SIMULATION_ORDER: [&str; 8] = [
    "createSimApp",
    "initSimApp",
    "getSimStateCount",
    "getSimParameterCount",
    "makeSimStep",
    "getTrueStates",
    "getTrueParameters",
    "freeSimApp",
];

/// The simulation test. `sizes` are `NU NY`, given or from the model (`from` says which).
pub(super) fn test_simulation(
    w: &mut Worker,
    path: &Path,
    sizes: Option<(usize, usize)>,
    from: &str,
) {
    let Some(lib) = w.open(Role::Simulation, path) else {
        return;
    };
    let api = Arc::new(SimulationApi::resolve_lenient(lib));
    let has = |s: &str| api.has(s);
    let mut sim = None;
    w.run("createSimApp", has("createSimApp"), Ok(()), |_, ()| {
        sim = Some(Simulation::create(&api));
        pass()
    });
    let Some(mut sim) = sim else {
        w.skip_all(&SIMULATION_ORDER[1..], has, "createSimApp is absent");
        return;
    };
    w.run("initSimApp", has("initSimApp"), Ok(()), |_, ()| {
        sim.init();
        pass()
    });
    let mut c = Counts::default();
    w.run(
        "getSimStateCount",
        has("getSimStateCount"),
        Ok(()),
        |_, ()| count_verdict(sim.state_count(), "nx", &mut c.nx),
    );
    w.run(
        "getSimParameterCount",
        has("getSimParameterCount"),
        Ok(()),
        |_, ()| count_verdict(sim.parameter_count(), "np", &mut c.np),
    );
    let (nu, ny, exact) = match sizes {
        Some((nu, ny)) => {
            w.info(&format!(
                "makeSimStep: nu = {nu}, ny = {ny} ({})",
                if from.is_empty() { "given" } else { from }
            ));
            (nu, ny, true)
        }
        None => {
            w.info(&format!(
                "makeSimStep: nu and ny not given (the interface has no such counts): ucur and \
                 meascur hold {GENEROUS_LEN} values each"
            ));
            (GENEROUS_LEN, GENEROUS_LEN, false)
        }
    };
    let np = (c.np, "getSimParameterCount");
    let nx = (c.nx, "getSimStateCount");
    w.run("makeSimStep", has("makeSimStep"), need(&[np]), |_, n| {
        let u = In::new(&vec![0.0; nu]);
        let mut meas = Out::new(ny);
        let mut p = Out::new(n[0]);
        let rc = sim.step(&u.v, meas.all(), p.all());
        let (ua, ma, pa) = (ARG_SIM_U, Arg::new("meascur", "ny"), Arg::new("pcur", "np"));
        if exact {
            output_verdict(rc, &[(ua, &u)], &[(ma, &meas), (pa, &p)])
        } else {
            match output_verdict(rc, &[(ua, &u)], &[(pa, &p)]) {
                Pass(_) => Pass(format!("ucur = 0, pcur = {}", fmt_values(p.values()))),
                other => other,
            }
        }
    });
    for (sym, n, name) in [
        ("getTrueStates", nx, Arg::new("xtrue", "nx")),
        ("getTrueParameters", np, Arg::new("ptrue", "np")),
    ] {
        w.run(sym, has(sym), need(&[n]), |_, n| {
            let mut o = Out::new(n[0]);
            let r = if sym == "getTrueStates" {
                sim.true_states(o.all())
            } else {
                sim.true_parameters(o.all())
            };
            match r {
                Ok(1) => Pass("not available, code 1".into()),
                Ok(rc) => output_verdict(rc, &[], &[(name, &o)]),
                Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
            }
        });
    }
    w.run("freeSimApp", has("freeSimApp"), Ok(()), |_, ()| {
        drop(sim);
        pass()
    });
}

/// `makeSimStep`'s `ucur`.
const ARG_SIM_U: Arg = Arg::new("ucur", "nu");
