//! The Model interface's test.

use std::ffi::c_int;
use std::path::Path;
use std::sync::Arc;

use rt_core::guard::{Arg, Guarded};
use rt_core::plugin::{CallError, Model, ModelApi, NameKind, Role};

use super::names::test_names;
use super::render::plural;
use super::verdict::Verdict::{Fail, Pass, Skip};
use super::verdict::{
    count_verdict, need, output_verdict, pass, setter_verdict, state_type_call, Counts, In, Out,
    Verdict,
};
use super::worker::Worker;

/// The Model interface in call order.
pub(super) const MODEL_ORDER: [&str; 15] = [
    "createModel",
    "getParameterCount",
    "getStateCount",
    "getInputCount",
    "getOutputCount",
    "getStateType",
    "setParameter",
    "getInitialInputs",
    "getInitialState",
    "getDerivatives",
    "getParameterName",
    "getStateName",
    "getInputName",
    "getOutputName",
    "freeModel",
];

/// The model test.
pub(super) fn test_model(w: &mut Worker, role: Role, path: &Path) {
    let Some(lib) = w.open(role, path) else {
        return;
    };
    let api = Arc::new(ModelApi::resolve_lenient(lib));
    let has = |s: &str| api.has(s);
    let mut model = None;
    w.run("createModel", has("createModel"), Ok(()), |_, ()| {
        model = Some(Model::create(&api));
        pass()
    });
    let Some(model) = model else {
        w.skip_all(&MODEL_ORDER[1..], has, "createModel is absent");
        return;
    };
    let mut c = Counts::default();
    for (sym, what, slot) in [
        ("getParameterCount", "np", &mut c.np),
        ("getStateCount", "nx", &mut c.nx),
        ("getInputCount", "nu", &mut c.nu),
        ("getOutputCount", "ny", &mut c.ny),
    ] {
        w.run(sym, has(sym), Ok(()), |_, ()| {
            count_verdict(model.count_of(sym).unwrap_or(0), what, slot)
        });
    }
    w.counts(&c);
    let nx = (c.nx, "getStateCount");
    let nu = (c.nu, "getInputCount");
    let ny = (c.ny, "getOutputCount");
    let np = (c.np, "getParameterCount");

    w.run("getStateType", has("getStateType"), need(&[nx]), |_, n| {
        let mut t = Guarded::<c_int>::filled(n[0], -1);
        let r = model.state_type(&mut t);
        state_type_call(r, &t)
    });
    if let Some(n) = c.np.filter(|&n| n > 0 && has("setParameter")) {
        w.info(&format!(
            "setParameter gets p = 1.0 for each of the {} (the interface has no getter)",
            plural(n, "parameter", "parameters")
        ));
    }
    w.run("setParameter", has("setParameter"), need(&[np]), |_, n| {
        let p = In::new(&vec![1.0; n[0]]);
        let r = model.set_parameter(&p.v);
        setter_verdict(r, &[(Arg::new("p", "np"), &p)])
    });
    let mut u0 = None;
    w.run(
        "getInitialInputs",
        has("getInitialInputs"),
        need(&[nu]),
        |_, n| {
            let mut o = Out::new(n[0]);
            let rc = model.initial_inputs(o.all());
            let v = output_verdict(rc, &[], &[(Arg::new("u0", "nu"), &o)]);
            if matches!(v, Pass(_)) {
                u0 = Some(o.values().to_vec());
            }
            v
        },
    );
    let mut x0 = None;
    w.run(
        "getInitialState",
        has("getInitialState"),
        need(&[nu, ny, nx]),
        |_, n| {
            let u = In::new(&u0.clone().unwrap_or_else(|| vec![0.0; n[0]]));
            let y = In::new(&vec![0.0; n[1]]);
            let mut o = Out::new(n[2]);
            let rc = model.initial_state(&u.v, &y.v, o.all());
            let ins = [(Arg::new("u", "nu"), &u), (Arg::new("y", "ny"), &y)];
            let v = output_verdict(rc, &ins, &[(Arg::new("x0", "nx"), &o)]);
            if matches!(v, Pass(_)) {
                x0 = Some(o.values().to_vec());
            }
            v
        },
    );
    w.run(
        "getDerivatives",
        has("getDerivatives"),
        need(&[nx, nu]),
        |_, n| {
            let x = In::new(&x0.clone().unwrap_or_else(|| vec![0.0; n[0]]));
            let u = In::new(&u0.clone().unwrap_or_else(|| vec![0.0; n[1]]));
            let mut d = Out::new(n[0]);
            let mut objective = 0.0;
            let ins = [(Arg::new("x", "nx"), &x), (Arg::new("u", "nu"), &u)];
            match model.derivatives(&x.v, &u.v, d.all(), &mut objective) {
                Ok(rc) => match output_verdict(rc, &ins, &[(Arg::new("deriv_resid", "nx"), &d)]) {
                    Pass(t) => Pass(format!("{t}, objective = {objective:?}")),
                    other => other,
                },
                Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
            }
        },
    );
    for (sym, kind, n) in [
        ("getParameterName", NameKind::Parameter, np),
        ("getStateName", NameKind::State, nx),
        ("getInputName", NameKind::Input, nu),
        ("getOutputName", NameKind::Output, ny),
    ] {
        test_names(w, sym, model.name_fn(kind), model.handle(), n);
    }
    w.run("freeModel", has("freeModel"), Ok(()), |_, ()| {
        drop(model);
        pass()
    });
}

pub(super) fn state_type_verdict(t: &[c_int]) -> Verdict {
    if let Some((i, v)) = t.iter().enumerate().find(|(_, v)| **v != 0 && **v != 1) {
        return Fail(format!("is_algebraic[{i}] = {v}, not 0 or 1"));
    }
    let algebraic = t.iter().filter(|v| **v == 1).count();
    Pass(format!("{algebraic} of {} states algebraic", t.len()))
}
