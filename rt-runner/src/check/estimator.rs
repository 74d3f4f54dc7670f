//! The Optimizer and Observer interfaces' test: one generic test over the [`Estimator`]
//! trait, which both wrappers implement.

use std::ffi::c_int;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rt_core::guard::{self, Arg, Guarded};
use rt_core::plugin::{
    exports_instead, CallError, Context, Handle, LoadError, LoadedLibrary, Model, ModelApi,
    NameFnRef, NameKind, Observer, ObserverApi, Optimizer, OptimizerApi, Role,
};
use rt_core::supervisor::MAX_COUNT;

use super::clone_rule::test_clone_and_rule;
use super::names::test_names;
use super::render::order_of;
use super::verdict::Verdict::{Fail, Pass, Skip};
use super::verdict::{
    code, count_verdict, need, output_verdict, pass, setter_verdict, state_type_call, Counts, In,
    Out,
};
use super::worker::Worker;

/// Indexes into an estimator's `SYMBOLS` (the tables of rt_core::plugin list the required
/// functions first, then the optional ones, in the same order for the optimizer and the
/// observer).
pub(super) mod est {
    pub const CREATE: usize = 0;
    pub const FREE: usize = 1;
    pub const INIT: usize = 2;
    pub const FREE_CONTEXT: usize = 3;
    pub const MODEL_COUNTS: [usize; 4] = [4, 5, 6, 7];
    pub const PARAMETER_COUNT: usize = 8;
    pub const STEP: usize = 9;
    pub const CLONE: usize = 10;
    pub const STATE_TYPE: usize = 11;
    pub const SET_MODEL_PARAMETER: usize = 12;
    pub const SET_UNCERTAINTY: usize = 13;
    pub const SET_PARAMETER: usize = 14;
    pub const DETAILS: usize = 15;
    pub const NAMES: [usize; 5] = [16, 17, 18, 19, 20];
    /// Call order.
    pub const ORDER: [usize; 21] = [
        CREATE,
        INIT,
        4,
        5,
        6,
        7,
        PARAMETER_COUNT,
        STATE_TYPE,
        SET_MODEL_PARAMETER,
        SET_UNCERTAINTY,
        SET_PARAMETER,
        STEP,
        DETAILS,
        CLONE,
        16,
        17,
        18,
        19,
        20,
        FREE_CONTEXT,
        FREE,
    ];
}

const fn estimator_order(s: &'static [&'static str]) -> [&'static str; 21] {
    let mut out = [""; 21];
    let mut i = 0;
    while i < 21 {
        out[i] = s[est::ORDER[i]];
        i += 1;
    }
    out
}

pub(super) const OPTIMIZER_ORDER: [&str; 21] = estimator_order(OptimizerApi::SYMBOLS);
pub(super) const OBSERVER_ORDER: [&str; 21] = estimator_order(ObserverApi::SYMBOLS);

/// What the test needs of an optimizer or an observer; implemented by both wrappers.
pub(super) trait Estimator: Sized {
    type Api;
    const SYMBOLS: &'static [&'static str];
    /// The name kind of the intrinsic parameters.
    const OWN: NameKind;
    /// The step's output, for messages.
    const OUT: Arg;
    /// The step's const inputs as [`Estimator::step`] takes them: x, u, y.
    const INS: [Arg; 3];
    fn resolve(lib: Arc<LoadedLibrary>) -> Arc<Self::Api>;
    fn has(api: &Self::Api, symbol: &str) -> bool;
    fn create(
        api: &Arc<Self::Api>,
        model: Option<&mut Model>,
        before: &mut dyn FnMut(&'static str),
    ) -> Self;
    fn count_of(&self, symbol: &str) -> Option<usize>;
    fn handle(&self) -> Handle;
    fn context(&self) -> Handle;
    fn name_fn(&self, kind: NameKind) -> Option<NameFnRef>;
    fn state_type(&self, t: &mut Guarded<c_int>) -> Result<c_int, CallError>;
    fn set_model_parameter(&self, p: &Guarded, flags: &Guarded<c_int>) -> Result<c_int, CallError>;
    fn set_uncertainty(&self, unc: &Guarded<c_int>) -> Result<c_int, CallError>;
    fn set_parameter(&self, v: &Guarded) -> Result<c_int, CallError>;
    /// The length of the step's output.
    fn out_len(nx: usize, nu: usize) -> usize;
    fn step(&mut self, x: &Guarded, u: &Guarded, y: &Guarded, out: &mut Guarded) -> c_int;
    fn details(
        &self,
        horizon: usize,
        u: &mut Guarded,
        y: &mut Guarded,
        x: &mut Guarded,
    ) -> Result<(c_int, usize), CallError>;
    fn clone_context(&self) -> Result<Context, CallError>;
    fn swap_context(&mut self, c: Context) -> Context;
    fn free_context(&self, c: Context);
    fn free(self, before: &mut dyn FnMut(&'static str));
}

macro_rules! estimator_impl {
    ($ty:ty, $api:ty, $own:expr, $out:expr, $ins:expr, $out_len:expr,
     |$s:ident, $x:ident, $u:ident, $y:ident, $o:ident| $step:expr) => {
        impl Estimator for $ty {
            type Api = $api;
            const SYMBOLS: &'static [&'static str] = <$api>::SYMBOLS;
            const OWN: NameKind = $own;
            const OUT: Arg = $out;
            const INS: [Arg; 3] = $ins;
            fn resolve(lib: Arc<LoadedLibrary>) -> Arc<$api> {
                Arc::new(<$api>::resolve_lenient(lib))
            }
            fn has(api: &$api, symbol: &str) -> bool {
                api.has(symbol)
            }
            fn create(
                api: &Arc<$api>,
                model: Option<&mut Model>,
                before: &mut dyn FnMut(&'static str),
            ) -> Self {
                <$ty>::create_for_test(api, model, before)
            }
            fn count_of(&self, symbol: &str) -> Option<usize> {
                <$ty>::count_of(self, symbol)
            }
            fn handle(&self) -> Handle {
                <$ty>::handle(self)
            }
            fn context(&self) -> Handle {
                <$ty>::context(self)
            }
            fn name_fn(&self, kind: NameKind) -> Option<NameFnRef> {
                <$ty>::name_fn(self, kind)
            }
            fn state_type(&self, t: &mut Guarded<c_int>) -> Result<c_int, CallError> {
                self.model_state_type(t)
            }
            fn set_model_parameter(
                &self,
                p: &Guarded,
                flags: &Guarded<c_int>,
            ) -> Result<c_int, CallError> {
                <$ty>::set_model_parameter(self, p, flags)
            }
            fn set_uncertainty(&self, unc: &Guarded<c_int>) -> Result<c_int, CallError> {
                self.set_model_parameter_uncertainty(unc, None, None, None)
            }
            fn set_parameter(&self, v: &Guarded) -> Result<c_int, CallError> {
                <$ty>::set_parameter(self, v)
            }
            fn out_len(nx: usize, nu: usize) -> usize {
                let f: fn(usize, usize) -> usize = $out_len;
                f(nx, nu)
            }
            fn step(&mut self, $x: &Guarded, $u: &Guarded, $y: &Guarded, $o: &mut Guarded) -> c_int {
                let $s = self;
                $step
            }
            fn details(
                &self,
                horizon: usize,
                u: &mut Guarded,
                y: &mut Guarded,
                x: &mut Guarded,
            ) -> Result<(c_int, usize), CallError> {
                self.step_details(horizon, u, y, x)
            }
            fn clone_context(&self) -> Result<Context, CallError> {
                <$ty>::clone_context(self)
            }
            fn swap_context(&mut self, c: Context) -> Context {
                <$ty>::swap_context(self, c)
            }
            fn free_context(&self, c: Context) {
                <$ty>::free_context(self, c)
            }
            fn free(self, before: &mut dyn FnMut(&'static str)) {
                self.free_for_test(before)
            }
        }
    };
}

estimator_impl!(
    Optimizer,
    OptimizerApi,
    NameKind::OptimizerParameter,
    Arg::new("ucur", "nu"),
    [
        Arg::new("xcur", "nx"),
        Arg::new("uprev", "nu"),
        Arg::new("(none)", "ny")
    ],
    |_nx, nu| nu,
    |s, x, u, _y, o| s.step(x, u, o)
);
estimator_impl!(
    Observer,
    ObserverApi,
    NameKind::ObserverParameter,
    Arg::new("xcur", "nx"),
    [
        Arg::new("xprev", "nx"),
        Arg::new("ucur", "nu"),
        Arg::new("ycur", "ny")
    ],
    |nx, _nu| nx,
    |s, x, u, y, o| s.step(u, y, x, o)
);

/// The step inputs: state, controls, measurements.
#[derive(Debug, Clone)]
pub(super) struct Inputs {
    pub(super) x: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) y: Vec<f64>,
}

impl Inputs {
    /// The `k`-th input of the clone rule's sequence: the base values, moved a little.
    pub(super) fn nth(&self, k: usize) -> Inputs {
        let nudge = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .enumerate()
                .map(|(i, b)| b + 0.01 * (k + 1) as f64 * (i + 1) as f64)
                .collect()
        };
        Inputs {
            x: nudge(&self.x),
            u: nudge(&self.u),
            y: nudge(&self.y),
        }
    }
}

/// A model instance for an optimizer or observer, with its initial inputs and state.
struct GivenModel {
    model: Model,
    u0: Option<Vec<f64>>,
    x0: Option<Vec<f64>>,
}

/// Creates the model handed to create*, reading u0 and x0 first. Any failure is reported as a
/// note and leaves the NULL model.
fn prepare_model(w: &mut Worker, role: Role, path: &Path, user: &str) -> Option<GivenModel> {
    w.call("dlopen (the model library's constructors)");
    let api = match ModelApi::load(role, path) {
        Ok(a) => a,
        Err(e) => {
            w.info(&format!(
                "the {role} cannot be used ({}); {user} gets a NULL model",
                load_error_text(&e)
            ));
            return None;
        }
    };
    w.call("createModel");
    let model = Model::create(&api);
    let mut counts = [0usize; 3];
    for (i, sym) in ["getInputCount", "getOutputCount", "getStateCount"]
        .iter()
        .enumerate()
    {
        w.call(sym);
        counts[i] = model.count_of(sym).unwrap_or(0);
    }
    let [nu, ny, nx] = counts;
    let (mut u0, mut x0) = (None, None);
    if counts.iter().all(|&n| n <= MAX_COUNT) {
        let mut u = Guarded::zeros(nu);
        w.call("getInitialInputs");
        if model.initial_inputs(&mut u) == 0 {
            let mut x = Guarded::zeros(nx);
            w.call("getInitialState");
            if model.initial_state(&u, &Guarded::zeros(ny), &mut x) == 0 {
                x0 = Some(x.to_vec());
            }
            u0 = Some(u.to_vec());
        }
    }
    w.info(&format!(
        "{user} gets an instance of {role} {}; the step inputs start from its {}",
        path.display(),
        match (&u0, &x0) {
            (Some(_), Some(_)) => "u0 and x0 = getInitialState(u0, 0)",
            (Some(_), None) => "u0 (getInitialState failed: x0 = 0)",
            _ => "... nothing: its getInitialInputs failed, inputs are 0",
        }
    ));
    Some(GivenModel { model, u0, x0 })
}

/// A load error in words without the word the absent-function lines own.
pub(super) fn load_error_text(e: &LoadError) -> String {
    match e {
        LoadError::MissingSymbol {
            symbol, exports, ..
        } => {
            let hint = exports_instead(exports).map_or(String::new(), |h| format!("; {h}"));
            format!(
                "{}: the required function {symbol} is absent{hint}",
                e.library()
            )
        }
        other => other.to_string(),
    }
}

/// The optimizer and observer test: the 21 functions in `est::ORDER`, then the clone rule and
/// the name rules. Each step below reports its functions in that order.
pub(super) fn test_estimator<E: Estimator>(
    w: &mut Worker,
    role: Role,
    path: &Path,
    model: Option<(Role, PathBuf)>,
) {
    let Some(lib) = w.open(role, path) else {
        return;
    };
    let api = E::resolve(lib);
    let has = |x: &str| E::has(&api, x);
    let create = sym::<E>(est::CREATE);
    if !has(create) {
        w.absent(create);
        w.skip_all(&order_of(role)[1..], has, &format!("{create} is absent"));
        return;
    }
    let mut given = given_model(w, model.as_ref(), create);
    let (mut e, ctx) = create_and_init::<E>(w, &api, given.as_mut(), &has);
    let n = test_counts(w, &e, role, &has);
    test_state_type_and_setters(w, &e, &n, &ctx, &has);
    let step = test_step_and_details(w, &mut e, &n, &ctx, given.as_ref(), &has);
    test_clone_and_rule(w, &mut e, &api, &step, &ctx, &has);
    test_estimator_names(w, &e, &n);
    free_estimator(w, e, &has);
    drop(given);
}

/// The estimator's C symbol number `i` (an `est::` index).
pub(super) fn sym<E: Estimator>(i: usize) -> &'static str {
    E::SYMBOLS[i]
}

/// The model handed to create*: an instance of the given model library, or (GEMS's one-library
/// forms) none, said in a note.
fn given_model(
    w: &mut Worker,
    model: Option<&(Role, PathBuf)>,
    create: &'static str,
) -> Option<GivenModel> {
    match model {
        Some((r, p)) => prepare_model(w, *r, p, create),
        None => {
            w.info(&format!(
                "no model library given: {create} gets a NULL model, as in GEMS's -t 1 and -t 2; \
                 the step inputs start from 0"
            ));
            None
        }
    }
}

/// 01 create, 02 init: one call of the wrapper, reported as two functions. Returns the
/// instance and whether it has a context (`Err` says why not).
fn create_and_init<E: Estimator>(
    w: &mut Worker,
    api: &Arc<E::Api>,
    given: Option<&mut GivenModel>,
    has: &dyn Fn(&str) -> bool,
) -> (E, Result<(), String>) {
    let (create, init) = (sym::<E>(est::CREATE), sym::<E>(est::INIT));
    let init_present = has(init);
    let e = {
        let w = &mut *w;
        let mut before = |f: &'static str| {
            if f == create {
                w.item(create);
                w.call(create);
            } else {
                w.done(&pass());
                if init_present {
                    w.item(init);
                    w.call(init);
                } else {
                    w.absent(init);
                }
            }
        };
        E::create(api, given.map(|g| &mut g.model), &mut before)
    };
    if init_present {
        w.done(&if e.context().is_null() {
            Pass("a NULL context".into())
        } else {
            pass()
        });
    }
    let ctx = if init_present {
        Ok(())
    } else {
        Err(format!("{init} is absent"))
    };
    (e, ctx)
}

/// The counts an optimizer or observer reported, each with the function that gave it (for
/// the skips of what needs it).
struct EstCounts {
    np: (Option<usize>, &'static str),
    nx: (Option<usize>, &'static str),
    nu: (Option<usize>, &'static str),
    ny: (Option<usize>, &'static str),
    /// The intrinsic parameters (noptp or nobsp).
    own: (Option<usize>, &'static str),
    /// `noptp` or `nobsp`.
    own_what: &'static str,
}

/// 03-07: the model's four counts and the intrinsic parameter count.
fn test_counts<E: Estimator>(
    w: &mut Worker,
    e: &E,
    role: Role,
    has: &dyn Fn(&str) -> bool,
) -> EstCounts {
    let mut c = Counts::default();
    let count_syms = est::MODEL_COUNTS.map(sym::<E>);
    for (i, (what, slot)) in [
        ("np", &mut c.np),
        ("nx", &mut c.nx),
        ("nu", &mut c.nu),
        ("ny", &mut c.ny),
    ]
    .into_iter()
    .enumerate()
    {
        let f = count_syms[i];
        w.run(f, has(f), Ok(()), |_, ()| {
            count_verdict(e.count_of(f).unwrap_or(0), what, slot)
        });
    }
    let own_sym = sym::<E>(est::PARAMETER_COUNT);
    let own_what = if role == Role::Optimizer {
        "noptp"
    } else {
        "nobsp"
    };
    w.run(own_sym, has(own_sym), Ok(()), |_, ()| {
        count_verdict(e.count_of(own_sym).unwrap_or(0), own_what, &mut c.own)
    });
    w.counts(&c);
    EstCounts {
        np: (c.np, count_syms[0]),
        nx: (c.nx, count_syms[1]),
        nu: (c.nu, count_syms[2]),
        ny: (c.ny, count_syms[3]),
        own: (c.own, own_sym),
        own_what,
    }
}

/// 08-11: the state type and the three setters (each value 1.0: the interface has no
/// getters).
fn test_state_type_and_setters<E: Estimator>(
    w: &mut Worker,
    e: &E,
    n: &EstCounts,
    ctx: &Result<(), String>,
    has: &dyn Fn(&str) -> bool,
) {
    let with_ctx = |need: Result<Vec<usize>, String>| ctx.clone().and(need);
    let f = sym::<E>(est::STATE_TYPE);
    w.run(f, has(f), need(&[n.nx]), |_, n| {
        let mut t = Guarded::<c_int>::filled(n[0], -1);
        let r = e.state_type(&mut t);
        state_type_call(r, &t)
    });
    let setters = [
        sym::<E>(est::SET_MODEL_PARAMETER),
        sym::<E>(est::SET_PARAMETER),
    ];
    let wanted = [n.np.0, n.own.0].map(|n| n.is_some_and(|n| n > 0));
    let set: Vec<&str> = (0..2)
        .filter(|&i| has(setters[i]) && wanted[i])
        .map(|i| setters[i])
        .collect();
    if !set.is_empty() {
        w.info(&format!(
            "{} get{} 1.0 for every value{} (the interface has no getters)",
            set.join(" and "),
            if set.len() == 1 { "s" } else { "" },
            if has(setters[0]) && wanted[0] {
                ", with flags 0 (fixed)"
            } else {
                ""
            }
        ));
    }
    let f = sym::<E>(est::SET_MODEL_PARAMETER);
    w.run(f, has(f), with_ctx(need(&[n.np])), |_, n| {
        let p = In::new(&vec![1.0; n[0]]);
        let flags = Guarded::<c_int>::zeros(n[0]);
        let r = e.set_model_parameter(&p.v, &flags);
        match guard::check(Arg::new("p_flag", "np"), &flags) {
            Err(v) => Fail(v.to_string()),
            Ok(()) => setter_verdict(r, &[(Arg::new("p", "np"), &p)]),
        }
    });
    let f = sym::<E>(est::SET_UNCERTAINTY);
    w.run(f, has(f), need(&[n.np]), |_, n| {
        let unc = Guarded::<c_int>::zeros(n[0]);
        let r = e.set_uncertainty(&unc);
        if let Err(v) = guard::check(Arg::new("uncType", "np"), &unc) {
            return Fail(v.to_string());
        }
        match r {
            Ok(0) => Pass("all certain; lower, upper and cov NULL".into()),
            Ok(rc) => code(rc),
            Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
        }
    });
    let f = sym::<E>(est::SET_PARAMETER);
    let own_what = n.own_what;
    w.run(f, has(f), with_ctx(need(&[n.own])), |_, n| {
        let v = In::new(&vec![1.0; n[0]]);
        let r = e.set_parameter(&v.v);
        setter_verdict(r, &[(Arg::new("optp", own_what), &v)])
    });
}

/// What the step test found, for the clone rule.
pub(super) struct StepOutcome {
    /// Whether the step passed.
    pub(super) ok: bool,
    /// nx, nu, ny, or why they are not known.
    pub(super) sizes: Result<Vec<usize>, String>,
    /// The step's inputs (the given model's x0 and u0, else zeros), when the sizes are known.
    pub(super) base: Option<Inputs>,
}

/// 12 the step, from the given model's x0 and u0 (else zeros); 13 its details.
fn test_step_and_details<E: Estimator>(
    w: &mut Worker,
    e: &mut E,
    n: &EstCounts,
    ctx: &Result<(), String>,
    given: Option<&GivenModel>,
    has: &dyn Fn(&str) -> bool,
) -> StepOutcome {
    let with_ctx = |need: Result<Vec<usize>, String>| ctx.clone().and(need);
    let step = sym::<E>(est::STEP);
    let sizes = need(&[n.nx, n.nu, n.ny]);
    let base = sizes.as_ref().ok().map(|n| {
        let fit = |v: &Option<Vec<f64>>, len: usize| {
            v.clone()
                .filter(|v| v.len() == len)
                .unwrap_or_else(|| vec![0.0; len])
        };
        Inputs {
            x: fit(&given.and_then(|g| g.x0.clone()), n[0]),
            u: fit(&given.and_then(|g| g.u0.clone()), n[1]),
            y: vec![0.0; n[2]],
        }
    });
    let ok = w.run(step, has(step), with_ctx(sizes.clone()), |_, n| {
        let inp = base.as_ref().expect("sizes known");
        let (x, u, y) = (In::new(&inp.x), In::new(&inp.u), In::new(&inp.y));
        let mut o = Out::new(E::out_len(n[0], n[1]));
        let rc = e.step(&x.v, &u.v, &y.v, o.all());
        let ins = [(E::INS[0], &x), (E::INS[1], &u), (E::INS[2], &y)];
        output_verdict(rc, &ins, &[(E::OUT, &o)])
    });
    let details = sym::<E>(est::DETAILS);
    const HORIZON: usize = 5;
    w.run(details, has(details), with_ctx(sizes.clone()), |_, n| {
        let (mut x, mut u, mut y) = (
            Out::new(HORIZON * n[0]),
            Out::new(HORIZON * n[1]),
            Out::new(HORIZON * n[2]),
        );
        match e.details(HORIZON, u.all(), y.all(), x.all()) {
            Ok((0, act)) => {
                let rows = act.min(HORIZON);
                for (name, o, width) in [("u", &u, n[1]), ("y", &y, n[2]), ("x", &x, n[0])] {
                    let arg = Arg::new(name, "rows * count");
                    if let Some(p) = o.overrun(arg) {
                        return Fail(format!("{p}, {HORIZON} rows asked"));
                    }
                    if let Some(i) = o.values()[..rows * width]
                        .iter()
                        .position(|v| !v.is_finite())
                    {
                        return Fail(format!("{name}[{i}] = {}", o.values()[i]));
                    }
                }
                Pass(format!("horizon {HORIZON} asked, actHor = {act}"))
            }
            Ok((1, _)) => Pass("not available, code 1".into()),
            Ok((rc, _)) => code(rc),
            Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
        }
    });
    StepOutcome { ok, sizes, base }
}

/// 15-19: the five name functions and their rules.
fn test_estimator_names<E: Estimator>(w: &mut Worker, e: &E, n: &EstCounts) {
    let kinds = [
        NameKind::Parameter,
        NameKind::State,
        NameKind::Input,
        NameKind::Output,
        E::OWN,
    ];
    let counts = [n.np, n.nx, n.nu, n.ny, n.own];
    for (i, kind) in kinds.into_iter().enumerate() {
        let f = sym::<E>(est::NAMES[i]);
        test_names(w, f, e.name_fn(kind), e.handle(), counts[i]);
    }
}

/// 20 free context, 21 free: one call of the wrapper, reported as two functions.
fn free_estimator<E: Estimator>(w: &mut Worker, e: E, has: &dyn Fn(&str) -> bool) {
    let (free, free_ctx) = (sym::<E>(est::FREE), sym::<E>(est::FREE_CONTEXT));
    let free_present = has(free);
    let free_ctx_present = has(free_ctx);
    {
        let w = &mut *w;
        let mut before = |f: &'static str| {
            if f == free_ctx {
                if free_ctx_present {
                    w.item(free_ctx);
                    w.call(free_ctx);
                } else {
                    w.absent(free_ctx);
                }
            } else {
                if free_ctx_present {
                    w.done(&pass());
                }
                if free_present {
                    w.item(free);
                    w.call(free);
                } else {
                    w.absent(free);
                }
            }
        };
        e.free(&mut before);
    }
    if free_present {
        w.done(&pass());
    }
}

/// Frees a cloned context, unless it is the current one (a clone that returned its source):
/// that would free one context twice.
pub(super) fn free_clone<E: Estimator>(w: &mut Worker, e: &E, c: Context, free_ctx: &'static str) {
    if c.handle().is_null() || c.handle() != e.context() {
        w.call(free_ctx);
        e.free_context(c);
    }
}
