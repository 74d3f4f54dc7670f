//! The EKF on a pendulum `θ' = ω, ω' = −sin θ − 0.1 ω + u` that measures `θ` (output
//! `theta_meas`, mapped by name): the covariance stays symmetric positive definite over
//! 10⁵ steps, with and without the input disturbance, and the estimate follows the true
//! state; a constant offset on the plant's input biases the plain filter, and the one with
//! the input disturbance finds the offset and the true state.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, c_int, c_uint, c_void};
use std::ptr;
use std::sync::atomic::{AtomicUsize, Ordering};

use embocon_ekf::{cholesky, Ekf};
use embocon_sdk::ffi::bound::EmbModelFns;
use embocon_sdk::{BoundModel, BoundObserver, BoundPlugin};

/// Counts allocations of the thread that sets `COUNTING` (tests run in parallel).
struct Counting;
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
// SAFETY: forwards to System; the counter is atomic.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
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
extern "C" fn zero(_: H) -> c_uint {
    0
}
extern "C" fn two(_: H) -> c_uint {
    2
}
extern "C" fn one(_: H) -> c_uint {
    1
}
unsafe extern "C" fn u0(_: H, u: *mut f64) -> c_int {
    // SAFETY: one writable value.
    unsafe { *u = 0.0 };
    0
}
unsafe extern "C" fn x0(_: H, _: *const f64, _: *const f64, x: *mut f64) -> c_int {
    // SAFETY: two writable values.
    unsafe { ptr::write_bytes(x, 0, 2) };
    0
}
fn pendulum(x: &[f64], u: f64) -> [f64; 2] {
    [x[1], -x[0].sin() - 0.1 * x[1] + u]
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
        let d = pendulum(std::slice::from_raw_parts(x, 2), *u);
        *dx = d[0];
        *dx.add(1) = d[1];
        *obj = 0.0;
    }
    0
}
fn write(name: &[u8], buf: *mut c_char, max: usize, req: *mut usize) -> c_int {
    // SAFETY: the caller's buffer holds `max` bytes; `req` is writable.
    unsafe {
        ptr::copy_nonoverlapping(name.as_ptr().cast(), buf, name.len().min(max));
        *req = name.len();
    }
    0
}
unsafe extern "C" fn state_name(
    _: H,
    i: c_int,
    buf: *mut c_char,
    max: usize,
    req: *mut usize,
) -> c_int {
    write(if i == 0 { b"theta\0" } else { b"omega\0" }, buf, max, req)
}
unsafe extern "C" fn output_name(
    _: H,
    _: c_int,
    buf: *mut c_char,
    max: usize,
    req: *mut usize,
) -> c_int {
    write(b"theta_meas\0", buf, max, req)
}
unsafe extern "C" fn odd_output_name(
    _: H,
    _: c_int,
    buf: *mut c_char,
    max: usize,
    req: *mut usize,
) -> c_int {
    write(b"angle_sensor\0", buf, max, req)
}

fn fns() -> EmbModelFns {
    EmbModelFns {
        version: 1,
        size: std::mem::size_of::<EmbModelFns>() as c_uint,
        freeModel: Some(free_model),
        getParameterCount: Some(zero),
        getStateCount: Some(two),
        getInputCount: Some(one),
        getOutputCount: Some(one),
        getStateType: None,
        setParameter: None,
        getInitialInputs: Some(u0),
        getInitialState: Some(x0),
        getDerivatives: Some(deriv),
        getParameterName: None,
        getStateName: Some(state_name),
        getInputName: None,
        getOutputName: Some(output_name),
        getOutputs: None,
    }
}

fn bound(f: &EmbModelFns) -> BoundModel {
    // SAFETY: a complete version-1 table whose functions accept any handle.
    unsafe { BoundModel::from_raw(f, ptr::null_mut()) }.unwrap()
}

/// A deterministic N(0, 1) stream (LCG and Box-Muller).
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// One sample (0.05 s) of the plant: RK4 with fine steps.
fn plant(truth: &mut [f64; 2], u: f64) {
    for _ in 0..10 {
        let h = 0.005;
        let k1 = pendulum(truth, u);
        let k2 = pendulum(&[truth[0] + h / 2.0 * k1[0], truth[1] + h / 2.0 * k1[1]], u);
        let k3 = pendulum(&[truth[0] + h / 2.0 * k2[0], truth[1] + h / 2.0 * k2[1]], u);
        let k4 = pendulum(&[truth[0] + h * k3[0], truth[1] + h * k3[1]], u);
        for i in 0..2 {
            truth[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/// sample_time_s, substeps, fd, q.theta, q.omega, r.theta_meas, p0.theta, p0.omega,
/// qd.u_0, p0d.u_0: the plain filter (qd = 0).
const PLAIN: [f64; 10] = [0.05, 2.0, 0.0, 1e-4, 1e-3, 0.02, 1.0, 1.0, 0.0, f64::NAN];

/// [`PLAIN`] with the input disturbance: qd = 1e-3 per sample, p0d = 1.
fn with_disturbance() -> [f64; 10] {
    let mut p = PLAIN;
    p[8] = 1e-3;
    p[9] = 1.0;
    p
}

/// `P` symmetric (bit for bit) and positive definite (a Cholesky factor exists).
fn check_covariance(k: usize, c: &[f64], n: usize) {
    for i in 0..n {
        for j in 0..i {
            assert_eq!(
                c[i * n + j],
                c[j * n + i],
                "step {k}: P is not symmetric: {c:?}"
            );
        }
    }
    let mut l = c.to_vec();
    assert!(
        cholesky(&mut l, n),
        "step {k}: P is not positive definite: {c:?}"
    );
}

#[test]
fn covariance_stays_symmetric_positive_definite_over_100000_steps() {
    for (p, n) in [(PLAIN, 2), (with_disturbance(), 3)] {
        covariance_run(&p, n);
    }
}

fn covariance_run(p: &[f64], n: usize) {
    let mut ekf = Ekf::bind(bound(&fns())).unwrap();
    let mut ctx = ekf.init_context().unwrap();
    ekf.set_parameters(&mut ctx, p).unwrap();
    assert_eq!(ctx.dimension(), n);
    let mut noise = Noise(7);
    let (mut truth, mut xhat) = ([1.0f64, 0.0f64], [0.0, 0.0]);
    let mut sq_err = 0.0;
    let mut counted = 0;
    for k in 0..100_000 {
        let u = (k as f64 * 0.01).sin();
        plant(&mut truth, u);
        truth[1] += 1e-3 * noise.normal();
        let y = [truth[0] + 0.02 * noise.normal()];
        let mut x = [0.0; 2];
        ekf.step(&mut ctx, &[u], &y, &xhat, &mut x).unwrap();
        xhat = x;
        check_covariance(k, ctx.covariance(), n);
        if k >= 1000 {
            sq_err += (xhat[0] - truth[0]).powi(2) + (xhat[1] - truth[1]).powi(2);
            counted += 1;
        }
    }
    let rms = (sq_err / counted as f64).sqrt();
    // the measurement noise alone is 0.02 rad; the filter must do better than not filtering
    assert!(rms < 0.02, "n = {n}: estimation RMS {rms}");
}

/// The RMS of the estimation error of θ and ω over the last 2000 of 6000 samples of the
/// pendulum whose input is `u + offset`, and the filter's `d` at the end.
fn offset_run(p: &[f64], offset: f64) -> ([f64; 2], f64) {
    let mut ekf = Ekf::bind(bound(&fns())).unwrap();
    let mut ctx = ekf.init_context().unwrap();
    ekf.set_parameters(&mut ctx, p).unwrap();
    let mut noise = Noise(11);
    let (mut truth, mut xhat) = ([0.5f64, 0.0f64], [0.0, 0.0]);
    let mut sq = [0.0; 2];
    for k in 0..6000 {
        let u = 0.5 * (k as f64 * 0.01).sin();
        plant(&mut truth, u + offset);
        let y = [truth[0] + 0.02 * noise.normal()];
        let mut x = [0.0; 2];
        ekf.step(&mut ctx, &[u], &y, &xhat, &mut x).unwrap();
        xhat = x;
        if k >= 4000 {
            for i in 0..2 {
                sq[i] += (xhat[i] - truth[i]).powi(2);
            }
        }
    }
    (sq.map(|s| (s / 2000.0).sqrt()), ctx.disturbance()[0])
}

#[test]
fn a_constant_input_offset_biases_the_plain_filter_and_the_disturbance_finds_it() {
    let offset = 0.3;
    let (plain, d0) = offset_run(&PLAIN, offset);
    let (aug, d) = offset_run(&with_disturbance(), offset);
    assert_eq!(d0, 0.0, "the plain filter has no d");
    // the plain filter explains the missing 0.3 rad/s² by wrong states: a bias (0.22 and
    // 0.19 when written)
    assert!(
        plain[0] > 0.1 && plain[1] > 0.1,
        "plain filter's RMS errors {plain:?}"
    );
    // with d: the true state within the noise (0.005 and 0.004), and d within 5 % of the
    // offset (0.293)
    assert!(aug[0] < 0.01 && aug[1] < 0.01, "RMS errors with d {aug:?}");
    assert!((d - offset).abs() < 0.015, "d = {d}, offset {offset}");
}

#[test]
fn outputs_that_name_no_state_fail_the_binding_naming_them() {
    let mut f = fns();
    f.getOutputName = Some(odd_output_name);
    let e = Ekf::bind(bound(&f))
        .err()
        .expect("bound a model without a measurement model");
    assert!(e.contains("angle_sensor"), "{e}");
    // and through the C functions, as the executive calls them
    let h = embocon_ekf::createObserver(ptr::null_mut());
    // SAFETY: a fresh handle, a complete table.
    let rc = unsafe { embocon_ekf::embocon_bind_model(h, &f, ptr::null_mut()) };
    assert_ne!(rc, 0);
    // SAFETY: freed once.
    unsafe { embocon_ekf::freeObserver(h) };
}

#[test]
fn bad_values_are_refused_with_the_parameter_index() {
    let mut ekf = Ekf::bind(bound(&fns())).unwrap();
    let mut ctx = ekf.init_context().unwrap();
    let good = PLAIN;
    for (i, v) in [
        (0, 0.0),
        (1, 0.5),
        (2, 2.0),
        (3, -1.0),
        (5, 0.0),
        (7, f64::NAN),
        (8, -1e-3),
        (8, f64::NAN),
        (9, -1.0),
        (9, f64::INFINITY),
    ] {
        let mut p = good;
        p[i] = v;
        let e = ekf.set_parameters(&mut ctx, &p).unwrap_err();
        assert_eq!(e.get(), -100 - i as i32, "index {i} = {v}");
    }
    ekf.set_parameters(&mut ctx, &good).unwrap();
}

#[test]
fn make_obs_step_allocates_nothing() {
    let h = embocon_ekf::createObserver(ptr::null_mut());
    // SAFETY: a fresh handle and a complete table; then a bound handle, its context, and
    // arrays of nu, ny, nx values; everything freed once at the end.
    unsafe {
        assert_eq!(
            embocon_ekf::embocon_bind_model(h, &fns(), ptr::null_mut()),
            0
        );
        let c = embocon_ekf::initObsContext(h);
        let mut x = [0.1, 0.0];
        ALLOCS.store(0, Ordering::Relaxed);
        COUNTING.with(|c| c.set(true));
        for k in 0..200 {
            if k == 100 {
                // the input disturbance switched on after the first steps
                COUNTING.with(|c| c.set(false));
                assert_eq!(
                    embocon_ekf::setObsParameter(h, c, with_disturbance().as_ptr()),
                    0
                );
                COUNTING.with(|c| c.set(true));
            }
            let (u, y) = ([0.1], [0.1 + 0.001 * k as f64]);
            let xprev = x;
            let rc = embocon_ekf::makeObsStep(
                h,
                c,
                u.as_ptr(),
                y.as_ptr(),
                xprev.as_ptr(),
                x.as_mut_ptr(),
            );
            assert_eq!(rc, 0);
        }
        COUNTING.with(|c| c.set(false));
        assert_eq!(ALLOCS.load(Ordering::Relaxed), 0, "makeObsStep allocated");
        embocon_ekf::freeObsContext(h, c);
        embocon_ekf::freeObserver(h);
    }
}
