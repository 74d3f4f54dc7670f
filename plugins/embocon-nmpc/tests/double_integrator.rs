//! The NMPC on the double integrator `ẋ₀ = x₁, ẋ₁ = u`, driven through its C functions
//! exactly as the executive drives them: create, bind the model, context, parameters,
//! steps.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, c_int, c_uint, c_void};
use std::ptr;
use std::sync::atomic::Ordering;

use embocon_nmpc as nmpc;
use embocon_sdk::ffi::bound::EmbModelFns;

/// Counts allocations of the thread that sets `COUNTING`, per thread (tests run in
/// parallel, two of them counting).
struct Counting;
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}
// SAFETY: forwards to System; the counters are thread-local cells with const
// initialisers, which do not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: the caller's layout, forwarded.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `alloc` above with this layout.
        unsafe { System.dealloc(p, l) }
    }
}
#[global_allocator]
static A: Counting = Counting;

type H = *mut c_void;

extern "C" fn free_model(_: H) {}
extern "C" fn np(_: H) -> c_uint {
    0
}
extern "C" fn nx(_: H) -> c_uint {
    2
}
extern "C" fn nu(_: H) -> c_uint {
    1
}
extern "C" fn nu0(_: H) -> c_uint {
    0
}
extern "C" fn ny(_: H) -> c_uint {
    1
}
unsafe extern "C" fn u0(_: H, u: *mut f64) -> c_int {
    // SAFETY: nu = 1 writable value.
    unsafe { *u = 0.0 };
    0
}
unsafe extern "C" fn x0(_: H, _: *const f64, _: *const f64, x: *mut f64) -> c_int {
    // SAFETY: nx = 2 writable values.
    unsafe { ptr::write_bytes(x, 0, 2) };
    0
}
unsafe extern "C" fn deriv(
    _: H,
    x: *const f64,
    u: *const f64,
    dx: *mut f64,
    obj: *mut f64,
) -> c_int {
    // SAFETY: nx, nu readable and nx writable values, a writable objective.
    unsafe {
        *dx = *x.add(1);
        *dx.add(1) = *u;
        *obj = 0.0;
    }
    0
}
/// Fails with -7 while `FAIL` is set, else as `deriv`.
static FAIL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
unsafe extern "C" fn failing(
    h: H,
    x: *const f64,
    u: *const f64,
    dx: *mut f64,
    obj: *mut f64,
) -> c_int {
    if FAIL.load(Ordering::Relaxed) {
        return -7;
    }
    // SAFETY: forwarded.
    unsafe { deriv(h, x, u, dx, obj) }
}
/// Returns 0 and writes nothing, as the public GEMS crane model does.
unsafe extern "C" fn silent(_: H, _: *const f64, _: *const f64, _: *mut f64, _: *mut f64) -> c_int {
    0
}
unsafe extern "C" fn state_name(
    _: H,
    i: c_int,
    buf: *mut c_char,
    max: usize,
    req: *mut usize,
) -> c_int {
    let name: &[u8] = if i == 0 { b"pos\0" } else { b"vel\0" };
    // SAFETY: the buffer holds `max` bytes; `req` is writable.
    unsafe {
        ptr::copy_nonoverlapping(name.as_ptr().cast(), buf, name.len().min(max));
        *req = name.len();
    }
    0
}

fn fns() -> EmbModelFns {
    EmbModelFns {
        version: 1,
        size: std::mem::size_of::<EmbModelFns>() as c_uint,
        freeModel: Some(free_model),
        getParameterCount: Some(np),
        getStateCount: Some(nx),
        getInputCount: Some(nu),
        getOutputCount: Some(ny),
        getStateType: None,
        setParameter: None,
        getInitialInputs: Some(u0),
        getInitialState: Some(x0),
        getDerivatives: Some(deriv),
        getParameterName: None,
        getStateName: Some(state_name),
        getInputName: None,
        getOutputName: None,
        getOutputs: None,
    }
}

/// An NMPC bound to the model `fns`, with a context.
struct Opt {
    h: H,
    c: H,
}

impl Opt {
    fn bind(fns: &EmbModelFns) -> Result<Opt, c_int> {
        let h = nmpc::createOptimizer(ptr::null_mut());
        // SAFETY: a fresh handle, a complete table, a model handle the table accepts.
        let rc = unsafe { nmpc::embocon_bind_model(h, fns, ptr::null_mut()) };
        if rc != 0 {
            // SAFETY: the handle is freed once.
            unsafe { nmpc::freeOptimizer(h) };
            return Err(rc);
        }
        // SAFETY: a bound handle.
        let c = unsafe { nmpc::initOptContext(h) };
        assert!(!c.is_null());
        Ok(Opt { h, c })
    }
    fn names(&self) -> Vec<String> {
        // SAFETY: a live handle.
        let n = unsafe { nmpc::getOptParameterCount(self.h) } as usize;
        (0..n)
            .map(|i| {
                let mut buf = [0 as c_char; 64];
                let mut req = 0;
                // SAFETY: 64 writable bytes.
                unsafe {
                    nmpc::getOptParameterName(self.h, i as c_int, buf.as_mut_ptr(), 64, &mut req)
                };
                let bytes: Vec<u8> = buf
                    .iter()
                    .take_while(|&&c| c != 0)
                    .map(|&c| c as u8)
                    .collect();
                String::from_utf8(bytes).unwrap()
            })
            .collect()
    }
    /// The defaults with `set` applied by name; the code of `setOptParameter`.
    fn set(&self, set: &[(&str, f64)]) -> c_int {
        let names = self.names();
        let mut p = vec![0.0; names.len()];
        // SAFETY: `p` holds the parameter count.
        let rc = unsafe { nmpc::getOptParameterDefaults(self.h, p.as_mut_ptr()) };
        assert_eq!(rc, 0);
        for (n, v) in set {
            let i = names
                .iter()
                .position(|x| x == n)
                .unwrap_or_else(|| panic!("no {n}"));
            p[i] = *v;
        }
        // SAFETY: a live handle and context; `p` holds the parameter count.
        unsafe { nmpc::setOptParameter(self.h, self.c, p.as_ptr()) }
    }
    fn step(&self, x: &[f64; 2], uprev: f64) -> (c_int, f64) {
        let mut u = [0.0];
        // SAFETY: nx, nu readable, nu writable.
        let rc = unsafe {
            nmpc::makeOptStep(self.h, self.c, x.as_ptr(), [uprev].as_ptr(), u.as_mut_ptr())
        };
        (rc, u[0])
    }
}

impl Drop for Opt {
    fn drop(&mut self) {
        // SAFETY: freed once, context first.
        unsafe {
            nmpc::freeOptContext(self.h, self.c);
            nmpc::freeOptimizer(self.h);
        }
    }
}

/// The first move of the finite-horizon LQR `min Σ_{k<N} (x'Qx + r u²) + x_N' Qf x_N`
/// for `x⁺ = A x + B u`, by the backward Riccati recursion.
fn lqr_first_move(dt: f64, n: usize, q: [f64; 2], qf: [f64; 2], r: f64, x: [f64; 2]) -> f64 {
    let a = [[1.0, dt], [0.0, 1.0]];
    let b = [dt * dt / 2.0, dt];
    let mut p = [[qf[0], 0.0], [0.0, qf[1]]];
    let mut k0 = [0.0; 2];
    for _ in 0..n {
        // K = (r + B'PB)^-1 B'PA ; P = Q + A'P(A - BK)
        let pb = [
            p[0][0] * b[0] + p[0][1] * b[1],
            p[1][0] * b[0] + p[1][1] * b[1],
        ];
        let s = r + b[0] * pb[0] + b[1] * pb[1];
        let bpa = [
            pb[0] * a[0][0] + pb[1] * a[1][0],
            pb[0] * a[0][1] + pb[1] * a[1][1],
        ];
        let k = [bpa[0] / s, bpa[1] / s];
        let abk = [
            [a[0][0] - b[0] * k[0], a[0][1] - b[0] * k[1]],
            [a[1][0] - b[1] * k[0], a[1][1] - b[1] * k[1]],
        ];
        let mut np = [[q[0], 0.0], [0.0, q[1]]];
        for i in 0..2 {
            for j in 0..2 {
                for m in 0..2 {
                    for l in 0..2 {
                        np[i][j] += a[m][i] * p[m][l] * abk[l][j];
                    }
                }
            }
        }
        p = np;
        k0 = k;
    }
    -(k0[0] * x[0] + k0[1] * x[1])
}

#[test]
fn first_move_equals_the_finite_horizon_lqr() {
    let opt = Opt::bind(&fns()).unwrap();
    let (dt, n) = (0.1, 15);
    let set = [
        ("horizon", n as f64),
        ("sample_time_s", dt),
        ("substeps", 1.0),
        ("q.pos", 1.0),
        ("q.vel", 0.5),
        ("qf.pos", 5.0),
        ("qf.vel", 2.0),
        ("r.u_0", 0.1),
    ];
    assert_eq!(opt.set(&set), 0);
    for (x, uprev) in [([1.0, 0.0], 0.0), ([-0.4, 0.7], 0.3), ([2.0, -1.0], -1.0)] {
        // a fresh context each time: the first step, from a cold start
        let o = Opt::bind(&fns()).unwrap();
        assert_eq!(o.set(&set), 0);
        let (rc, u) = o.step(&x, uprev);
        assert_eq!(rc, 0);
        let lqr = lqr_first_move(dt, n, [1.0, 0.5], [5.0, 2.0], 0.1, x);
        assert!((u - lqr).abs() < 1e-6, "x = {x:?}: NMPC {u}, LQR {lqr}");
    }
    // the warm-started closed loop keeps matching the LQR (a linear model: one Gauss-Newton
    // step is exact from any trajectory, the shifted one included)
    let mut x = [1.0, 0.0];
    let mut u = 0.0;
    for step in 0..40 {
        let (rc, un) = opt.step(&x, u);
        assert_eq!(rc, 0);
        let lqr = lqr_first_move(dt, n, [1.0, 0.5], [5.0, 2.0], 0.1, x);
        assert!((un - lqr).abs() < 1e-6, "step {step}: NMPC {un}, LQR {lqr}");
        u = un;
        x = [x[0] + dt * x[1] + dt * dt / 2.0 * u, x[1] + dt * u];
    }
    assert!(x[0].abs() < 0.05, "{x:?}");
}

#[test]
fn input_bounds_hold_and_the_loop_settles() {
    let opt = Opt::bind(&fns()).unwrap();
    let set = [
        ("horizon", 20.0),
        ("sample_time_s", 0.1),
        ("umin.u_0", -0.5),
        ("umax.u_0", 0.5),
        ("rd.u_0", 0.1),
    ];
    assert_eq!(opt.set(&set), 0);
    let (mut x, mut u) = ([2.0, 0.0], 0.0);
    let mut saturated = false;
    for _ in 0..300 {
        let (rc, un) = opt.step(&x, u);
        assert_eq!(rc, 0);
        assert!((-0.5 - 1e-12..=0.5 + 1e-12).contains(&un), "{un}");
        saturated |= un <= -0.5 + 1e-9;
        u = un;
        x = [x[0] + 0.1 * x[1] + 0.005 * u, x[1] + 0.1 * u];
    }
    assert!(saturated, "the bound was never active");
    assert!(x[0].abs() < 1e-3 && x[1].abs() < 1e-3, "{x:?}");
}

#[test]
fn make_opt_step_allocates_nothing() {
    let opt = Opt::bind(&fns()).unwrap();
    assert_eq!(
        opt.set(&[
            ("horizon", 25.0),
            ("fd", 1.0),
            ("umax.u_0", 0.2),
            ("umin.u_0", -0.2)
        ]),
        0
    );
    opt.step(&[1.0, 0.0], 0.0);
    ALLOCS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    let mut u = 0.0;
    for i in 0..50 {
        let (rc, un) = opt.step(&[1.0 - 0.01 * i as f64, 0.1], u);
        assert_eq!(rc, 0);
        u = un;
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(ALLOCS.with(Cell::get), 0, "makeOptStep allocated");
}

#[test]
fn bad_values_are_refused_with_the_parameter_index() {
    let opt = Opt::bind(&fns()).unwrap();
    let names = opt.names();
    let idx = |n: &str| names.iter().position(|x| x == n).unwrap() as c_int;
    assert_eq!(opt.set(&[("horizon", 0.0)]), -100);
    assert_eq!(
        opt.set(&[("horizon", (nmpc::MAX_HORIZON + 1) as f64)]),
        -100
    );
    assert_eq!(
        opt.set(&[("umin.u_0", 2.0), ("umax.u_0", 1.0)]),
        -100 - idx("umin.u_0")
    );
    assert_eq!(opt.set(&[("q.vel", -1.0)]), -100 - idx("q.vel"));
    assert_eq!(opt.set(&[("r.u_0", f64::NAN)]), -100 - idx("r.u_0"));
    // a step runs with the defaults still in force, and the horizon is then fixed
    assert_eq!(opt.step(&[1.0, 0.0], 0.0).0, 0);
    assert_eq!(opt.set(&[("horizon", 30.0)]), -100);
    assert_eq!(opt.set(&[("q.pos", 3.0)]), 0);
}

#[test]
fn bad_models_are_refused_at_binding() {
    let mut f = fns();
    f.getInputCount = Some(nu0);
    assert!(Opt::bind(&f).is_err(), "nu = 0 accepted");
    let mut f = fns();
    f.getDerivatives = Some(silent);
    assert!(
        Opt::bind(&f).is_err(),
        "a model that writes no derivatives accepted"
    );
    let h = nmpc::createOptimizer(ptr::null_mut());
    // SAFETY: an unbound handle: counts 0, no context.
    unsafe {
        assert_eq!(nmpc::getOptModelStateCount(h), 0);
        assert!(nmpc::initOptContext(h).is_null());
        nmpc::freeOptimizer(h);
    }
}

#[test]
fn step_details_give_the_predicted_trajectory() {
    let opt = Opt::bind(&fns()).unwrap();
    assert_eq!(opt.set(&[("horizon", 10.0), ("sample_time_s", 0.1)]), 0);
    let (rc, u) = opt.step(&[1.0, 0.0], 0.0);
    assert_eq!(rc, 0);
    let (mut us, mut xs, mut ys) = ([0.0; 10], [0.0; 20], [0.0; 10]);
    let mut act = 0;
    // SAFETY: 10 rows of nu, nx, ny values.
    let rc = unsafe {
        nmpc::getOptStepDetails(
            opt.h,
            opt.c,
            10,
            &mut act,
            us.as_mut_ptr(),
            ys.as_mut_ptr(),
            xs.as_mut_ptr(),
        )
    };
    assert_eq!((rc, act), (0, 10));
    assert_eq!(us[0], u);
    assert_eq!(&xs[..2], &[1.0, 0.0]);
    // the prediction obeys the discretised dynamics
    for k in 0..9 {
        let (p, v) = (xs[2 * k], xs[2 * k + 1]);
        assert!((xs[2 * k + 2] - (p + 0.1 * v + 0.005 * us[k])).abs() < 1e-7);
        assert!((xs[2 * k + 3] - (v + 0.1 * us[k])).abs() < 1e-7);
    }
}

#[test]
fn a_failing_model_during_a_step_returns_its_code() {
    let mut f = fns();
    f.getDerivatives = Some(failing);
    let opt = Opt::bind(&f).unwrap();
    assert_eq!(opt.step(&[1.0, 0.0], 0.0).0, 0);
    FAIL.store(true, Ordering::Relaxed);
    let rc = opt.step(&[1.0, 0.0], 0.0).0;
    FAIL.store(false, Ordering::Relaxed);
    assert_eq!(rc, -7);
}

/// The closed loop on the exact plant from `x` for `steps` samples with the plant's input
/// offset `offset`; returns the largest velocity and the last state.
fn closed_loop(opt: &Opt, mut x: [f64; 2], offset: f64, steps: usize) -> (f64, [f64; 2]) {
    let (dt, mut u, mut vmax) = (0.1, 0.0, f64::MIN);
    for _ in 0..steps {
        let (rc, un) = opt.step(&x, u);
        assert_eq!(rc, 0);
        u = un;
        let a = u + offset;
        x = [x[0] + dt * x[1] + dt * dt / 2.0 * a, x[1] + dt * a];
        vmax = vmax.max(x[1]);
    }
    (vmax, x)
}

const TO_THE_ORIGIN: [(&str, f64); 6] = [
    ("horizon", 20.0),
    ("sample_time_s", 0.1),
    ("q.pos", 10.0),
    ("r.u_0", 0.1),
    ("umin.u_0", -1.0),
    ("umax.u_0", 1.0),
];

#[test]
fn a_soft_velocity_bound_holds_in_closed_loop() {
    let free = Opt::bind(&fns()).unwrap();
    assert_eq!(free.set(&TO_THE_ORIGIN), 0);
    let (v_free, x_free) = closed_loop(&free, [-2.0, 0.0], 0.0, 200);
    assert!(v_free > 0.8, "the bound would not be active: {v_free}");
    let bounded = Opt::bind(&fns()).unwrap();
    let mut set = TO_THE_ORIGIN.to_vec();
    set.extend([("xmax.vel", 0.5), ("w_soft", 1e6)]);
    assert_eq!(bounded.set(&set), 0);
    let (v, x) = closed_loop(&bounded, [-2.0, 0.0], 0.0, 200);
    assert!(v <= 0.5 + 1e-6, "the velocity reached {v}");
    assert!(v > 0.5 - 1e-3, "the bound was not reached: {v}");
    for x in [x, x_free] {
        assert!(x[0].abs() < 1e-3 && x[1].abs() < 1e-3, "{x:?}");
    }
    // a small weight lets the velocity through (the penalty is soft)
    let soft = Opt::bind(&fns()).unwrap();
    set.pop();
    set.push(("w_soft", 1e-2));
    assert_eq!(soft.set(&set), 0);
    let (v_soft, _) = closed_loop(&soft, [-2.0, 0.0], 0.0, 200);
    assert!(v_soft > 0.6, "{v_soft}");
    // NaN and inf mean no bound: the same loop as without
    for none in [f64::NAN, f64::INFINITY] {
        let o = Opt::bind(&fns()).unwrap();
        let mut set = TO_THE_ORIGIN.to_vec();
        set.push(("xmax.vel", none));
        assert_eq!(o.set(&set), 0);
        assert_eq!(closed_loop(&o, [-2.0, 0.0], 0.0, 50).0, v_free_50());
    }
}

fn v_free_50() -> f64 {
    let free = Opt::bind(&fns()).unwrap();
    assert_eq!(free.set(&TO_THE_ORIGIN), 0);
    closed_loop(&free, [-2.0, 0.0], 0.0, 50).0
}

#[test]
fn the_disturbance_estimate_removes_the_offset() {
    let (offset, steps) = (0.2, 300);
    let plain = Opt::bind(&fns()).unwrap();
    assert_eq!(plain.set(&TO_THE_ORIGIN), 0);
    let (_, x) = closed_loop(&plain, [0.5, 0.0], offset, steps);
    // the steady state of q pos² + r u² with the plant's u = −offset: pos = −r offset / (q dt…)
    assert!(x[0].abs() > 1e-2, "no offset without the estimate: {x:?}");
    let free = Opt::bind(&fns()).unwrap();
    let mut set = TO_THE_ORIGIN.to_vec();
    set.push(("dist_gain", 0.5));
    assert_eq!(free.set(&set), 0);
    let (_, x) = closed_loop(&free, [0.5, 0.0], offset, steps);
    assert!(x[0].abs() < 1e-6 && x[1].abs() < 1e-6, "offset left: {x:?}");
}

#[test]
fn bounded_steps_and_bound_changes_allocate_nothing() {
    let opt = Opt::bind(&fns()).unwrap();
    let mut set = TO_THE_ORIGIN.to_vec();
    // the Riccati terminal weight too: it is computed again after each change below
    set.extend([
        ("xmax.vel", 0.5),
        ("xmin.vel", -0.5),
        ("dist_gain", 0.3),
        ("terminal", 1.0),
    ]);
    assert_eq!(opt.set(&set), 0);
    let names = opt.names();
    let mut p = vec![0.0; names.len()];
    // SAFETY: `p` holds the parameter count.
    let rc = unsafe { nmpc::getOptParameterDefaults(opt.h, p.as_mut_ptr()) };
    assert_eq!(rc, 0);
    for (n, v) in &set {
        p[names.iter().position(|x| x == n).unwrap()] = *v;
    }
    let xmax = names.iter().position(|x| x == "xmax.vel").unwrap();
    opt.step(&[-2.0, 0.0], 0.0);
    ALLOCS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    let (mut x, mut u) = ([-2.0, 0.0], 0.0);
    for i in 0..60 {
        if i % 20 == 10 {
            // a live change of the bound, in place
            p[xmax] = if i == 10 { 0.3 } else { f64::INFINITY };
            // SAFETY: a live handle and context; `p` holds the parameter count.
            let rc = unsafe { nmpc::setOptParameter(opt.h, opt.c, p.as_ptr()) };
            assert_eq!(rc, 0);
        }
        let (rc, un) = opt.step(&x, u);
        assert_eq!(rc, 0);
        u = un;
        x = [
            x[0] + 0.1 * x[1] + 0.005 * (u + 0.1),
            x[1] + 0.1 * (u + 0.1),
        ];
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(ALLOCS.with(Cell::get), 0, "a bounded makeOptStep allocated");
}

#[test]
fn bad_state_bounds_and_gains_are_refused() {
    let opt = Opt::bind(&fns()).unwrap();
    let names = opt.names();
    let idx = |n: &str| names.iter().position(|x| x == n).unwrap() as c_int;
    assert_eq!(
        opt.set(&[("xmin.vel", 1.0), ("xmax.vel", 0.5)]),
        -100 - idx("xmin.vel")
    );
    assert_eq!(opt.set(&[("w_soft", 0.0)]), -100 - idx("w_soft"));
    assert_eq!(opt.set(&[("w_soft", f64::INFINITY)]), -100 - idx("w_soft"));
    assert_eq!(opt.set(&[("dist_gain", 1.5)]), -100 - idx("dist_gain"));
    assert_eq!(opt.set(&[("dist_gain", f64::NAN)]), -100 - idx("dist_gain"));
    // one side finite, the other NaN: a bound on one side
    assert_eq!(opt.set(&[("xmin.vel", f64::NAN), ("xmax.vel", 0.5)]), 0);
}

/// With `terminal = 1` the cost beyond the horizon is the infinite-horizon LQR's: on a
/// linear model with no bound active, a short horizon then moves as the infinite-horizon
/// LQR, here a finite-horizon Riccati recursion of 5000 stages (converged far below 1e-6).
#[test]
fn the_riccati_terminal_weight_gives_the_infinite_horizon_lqr() {
    let (dt, q, r) = (0.1, [1.0, 0.5], 0.1);
    let set = [
        ("horizon", 5.0),
        ("sample_time_s", dt),
        ("substeps", 1.0),
        ("q.pos", q[0]),
        ("q.vel", q[1]),
        ("r.u_0", r),
        ("terminal", 1.0),
    ];
    let opt = Opt::bind(&fns()).unwrap();
    assert_eq!(opt.set(&set), 0);
    let plain = Opt::bind(&fns()).unwrap();
    assert_eq!(plain.set(&set[..6]), 0);
    let (mut x, mut u) = ([1.0, 0.0], 0.0);
    let mut apart: f64 = 0.0;
    for step in 0..30 {
        let (rc, un) = opt.step(&x, u);
        assert_eq!(rc, 0);
        let lqr = lqr_first_move(dt, 5000, q, q, r, x);
        assert!((un - lqr).abs() < 1e-6, "step {step}: NMPC {un}, LQR {lqr}");
        apart = apart.max((plain.step(&x, u).1 - lqr).abs());
        u = un;
        x = [x[0] + dt * x[1] + dt * dt / 2.0 * u, x[1] + dt * u];
    }
    // the horizon of 5 alone, with qf = q, is far from it
    assert!(apart > 1e-2, "{apart}");
    assert_eq!(opt.set(&[("terminal", 2.0)]), -100 - 8);
}
