//! Tests of the C glue through the generated functions: panics, NULL handles, names,
//! model adoption, overlapping arrays and allocation.
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, c_int, CStr};
use std::ptr::null_mut;

use crate::ffi::EmbHandle;
use crate::{
    Dims, ErrorCode, Model, Observer, Optimizer, OwnedModel, SharedModel, SimDims, Simulation,
    StepDetails,
};

// --- allocation counting (this test binary only) ---------------------------------

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: forwards to `System`; the counter is a thread-local `Cell` without destructor.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded contract.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.with(Cell::get);
    f();
    ALLOCS.with(Cell::get) - before
}

// --- a toy plugin set --------------------------------------------------------------

/// Oscillator `x0' = x1, x1' = gain*u - x0`; `u = NaN` makes it panic.
#[derive(Clone, Copy, Debug)]
pub struct Toy {
    gain: f64,
}

impl Model for Toy {
    fn create() -> Result<Self, ErrorCode> {
        Ok(Toy { gain: 1.0 })
    }
    fn dims(&self) -> Dims {
        Dims {
            parameters: 1,
            states: 2,
            inputs: 1,
            outputs: 1,
        }
    }
    fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> {
        if p[0].is_nan() {
            panic!("toy: NaN parameter");
        }
        self.gain = p[0];
        Ok(())
    }
    fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> {
        u0[0] = 0.5;
        Ok(())
    }
    fn initial_state(&self, u: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> {
        x0[0] = y[0];
        x0[1] = u[0];
        Ok(())
    }
    fn derivatives(&self, x: &[f64], u: &[f64], d: &mut [f64]) -> Result<f64, ErrorCode> {
        assert!(!u[0].is_nan(), "toy: NaN input");
        d[0] = x[1];
        d[1] = self.gain * u[0] - x[0];
        Ok(x[0] * x[0])
    }
    fn parameter_name(&self, _: usize) -> &str {
        "gain"
    }
    fn state_name(&self, i: usize) -> &str {
        ["position", "a_rather_long_state_name"][i]
    }
    fn output_name(&self, _: usize) -> &str {
        "pos"
    }
}

impl SharedModel for Toy {
    const ID: &'static str = "embocon-sdk tests Toy";
}

/// Another model type, to check that its handles are refused.
#[derive(Clone, Copy)]
pub struct Other;

impl Model for Other {
    fn create() -> Result<Self, ErrorCode> {
        Ok(Other)
    }
    fn dims(&self) -> Dims {
        Dims::default()
    }
    fn set_parameters(&mut self, _: &[f64]) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn initial_inputs(&self, _: &mut [f64]) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn initial_state(&self, _: &[f64], _: &[f64], _: &mut [f64]) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn derivatives(&self, _: &[f64], _: &[f64], _: &mut [f64]) -> Result<f64, ErrorCode> {
        Ok(0.0)
    }
}

impl SharedModel for Other {
    const ID: &'static str = "embocon-sdk tests Other";
}

/// `u = -k x0 + uprev`; a NaN state panics; the context counts steps.
pub struct ToyOpt {
    model: OwnedModel<Toy>,
}

impl Optimizer for ToyOpt {
    type Model = Toy;
    type Context = (f64, u32);
    fn new(model: OwnedModel<Toy>) -> Result<Self, ErrorCode> {
        Ok(ToyOpt { model })
    }
    fn model(&self) -> &Toy {
        &self.model
    }
    fn parameter_count(&self) -> usize {
        1
    }
    fn init_context(&mut self) -> Result<(f64, u32), ErrorCode> {
        Ok((2.0, 0))
    }
    fn clone_context(&mut self, c: &(f64, u32)) -> Result<(f64, u32), ErrorCode> {
        Ok(*c)
    }
    fn set_model_parameters(
        &mut self,
        _: &mut (f64, u32),
        p: &[f64],
        _: Option<&[i32]>,
    ) -> Result<(), ErrorCode> {
        self.model.set_parameters(p)
    }
    fn set_parameters(&mut self, c: &mut (f64, u32), p: &[f64]) -> Result<(), ErrorCode> {
        c.0 = p[0];
        Ok(())
    }
    fn step(
        &mut self,
        c: &mut (f64, u32),
        x: &[f64],
        uprev: &[f64],
        u: &mut [f64],
    ) -> Result<(), ErrorCode> {
        assert!(!x[0].is_nan(), "toy: NaN state");
        u[0] = -c.0 * x[0] + uprev[0];
        c.1 += 1;
        Ok(())
    }
    fn parameter_name(&self, _: usize) -> &str {
        "k"
    }
}

/// `xcur = (y0, xprev1)`; uses the default step details (not available).
pub struct ToyObs {
    model: OwnedModel<Toy>,
}

impl Observer for ToyObs {
    type Model = Toy;
    type Context = ();
    fn new(model: OwnedModel<Toy>) -> Result<Self, ErrorCode> {
        Ok(ToyObs { model })
    }
    fn model(&self) -> &Toy {
        &self.model
    }
    fn parameter_count(&self) -> usize {
        0
    }
    fn init_context(&mut self) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn clone_context(&mut self, _: &()) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn set_model_parameters(
        &mut self,
        _: &mut (),
        _: &[f64],
        _: Option<&[i32]>,
    ) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn set_parameters(&mut self, _: &mut (), _: &[f64]) -> Result<(), ErrorCode> {
        Ok(())
    }
    fn step(
        &mut self,
        _: &mut (),
        _u: &[f64],
        y: &[f64],
        xprev: &[f64],
        x: &mut [f64],
    ) -> Result<(), ErrorCode> {
        x[0] = y[0];
        x[1] = xprev[1];
        Ok(())
    }
    fn step_details(&self, _: &(), d: StepDetails<'_>) -> Result<usize, ErrorCode> {
        if let Some(x) = d.x {
            x.fill(7.0);
        }
        Err(ErrorCode::NOT_AVAILABLE)
    }
}

/// Integrator plant `x += u`, measurement `x`, parameter 3.0; NaN input panics.
pub struct ToySim {
    x: f64,
}

impl Simulation for ToySim {
    fn create() -> Result<Self, ErrorCode> {
        Ok(ToySim { x: 0.0 })
    }
    fn dims(&self) -> SimDims {
        SimDims {
            parameters: 1,
            states: 2,
            inputs: 1,
            measurements: 1,
        }
    }
    fn init(&mut self) {
        self.x = 1.0;
    }
    fn step(&mut self, u: &[f64], meas: &mut [f64], p: &mut [f64]) -> Result<(), ErrorCode> {
        assert!(!u[0].is_nan(), "toy sim: NaN input");
        self.x += u[0];
        meas[0] = self.x;
        p[0] = 3.0;
        Ok(())
    }
    fn true_states(&self, x: &mut [f64]) -> Result<(), ErrorCode> {
        x[0] = self.x;
        x[1] = 0.0;
        Ok(())
    }
}

crate::export_model!(Toy);
crate::export_optimizer!(ToyOpt);
crate::export_observer!(ToyObs);
crate::export_simulation!(ToySim);

fn other_model() -> EmbHandle {
    OwnedModel::new(Other).into_raw()
}

type NameFn = unsafe extern "C" fn(EmbHandle, c_int, *mut c_char, usize, *mut usize) -> c_int;

/// Calls a name function; returns (code, string, reqlen).
fn name_of(f: NameFn, h: EmbHandle, i: c_int, maxlen: usize) -> (c_int, String, usize) {
    let mut buf = [b'#' as c_char; 32];
    let mut req = 999_usize;
    // SAFETY: `buf` holds 32 >= maxlen bytes; `req` is writable.
    let rc = unsafe { f(h, i, buf.as_mut_ptr(), maxlen, &mut req) };
    let s = if maxlen == 0 {
        // untouched: still all '#'
        assert!(
            buf.iter().all(|&c| c == b'#' as c_char),
            "maxlen 0 must not touch the buffer"
        );
        String::new()
    } else {
        // SAFETY: the function NUL-terminates within `maxlen` on success.
        unsafe { CStr::from_ptr(buf.as_ptr()) }
            .to_string_lossy()
            .into_owned()
    };
    (rc, s, req)
}

// --- tests -------------------------------------------------------------------------

#[test]
fn names_follow_the_specification() {
    let m = createModel();
    assert_eq!(name_of(getParameterName, m, 0, 32), (0, "gain".into(), 5));
    assert_eq!(
        name_of(getStateName, m, 1, 32),
        (0, "a_rather_long_state_name".into(), 25)
    );
    // truncation keeps maxlen - 1 bytes and a NUL; reqlen is the full length + 1
    assert_eq!(name_of(getStateName, m, 1, 5), (0, "a_ra".into(), 25));
    assert_eq!(name_of(getStateName, m, 1, 1), (0, String::new(), 25));
    // maxlen 0: buffer untouched, reqlen still written
    assert_eq!(name_of(getStateName, m, 0, 0), (0, String::new(), 9));
    // default names are empty
    assert_eq!(name_of(getInputName, m, 0, 32), (0, String::new(), 1));
    // out of range
    let oor = ErrorCode::INDEX_OUT_OF_RANGE.get();
    assert_eq!(name_of(getStateName, m, 2, 32).0, oor);
    assert_eq!(name_of(getStateName, m, -1, 32).0, oor);
    assert_eq!(name_of(getParameterName, m, 1, 32).0, oor);
    // NULL reqlen is fine; NULL buffer with maxlen > 0 is not
    // SAFETY: valid handle; the NULL pointers are what is tested.
    unsafe {
        let mut b = [0 as c_char; 8];
        assert_eq!(getOutputName(m, 0, b.as_mut_ptr(), 8, null_mut()), 0);
        assert_eq!(CStr::from_ptr(b.as_ptr()).to_str(), Ok("pos"));
        assert_eq!(
            getOutputName(m, 0, null_mut(), 8, null_mut()),
            ErrorCode::NULL_POINTER.get()
        );
        assert_eq!(getOutputName(m, 0, null_mut(), 0, null_mut()), 0);
    }
    // the optimizer passes model names through and has its own
    let o = createOptimizer(m);
    assert_eq!(
        name_of(getOptModelStateName, o, 0, 32),
        (0, "position".into(), 9)
    );
    assert_eq!(name_of(getOptParameterName, o, 0, 32), (0, "k".into(), 2));
    assert_eq!(name_of(getOptParameterName, o, 1, 32).0, oor);
    // SAFETY: `o` is live and freed once (it frees `m`).
    unsafe { freeOptimizer(o) };
}

#[test]
fn a_panic_becomes_minus_99_then_the_handle_is_poisoned() {
    let m = createModel();
    let (x, mut d, mut obj) = ([1.0, 2.0], [0.0; 2], 0.0);
    // SAFETY: valid handle and arrays of the model's sizes.
    unsafe {
        assert_eq!(
            getDerivatives(m, x.as_ptr(), [1.0].as_ptr(), d.as_mut_ptr(), &mut obj),
            0
        );
        assert_eq!((d, obj), ([2.0, 0.0], 1.0));
        let nan = [f64::NAN];
        assert_eq!(
            getDerivatives(m, x.as_ptr(), nan.as_ptr(), d.as_mut_ptr(), &mut obj),
            -99
        );
        assert_eq!(ErrorCode::PANIC.get(), -99);
        // poisoned: even a good call fails now, and so do the setters
        assert_eq!(
            getDerivatives(m, x.as_ptr(), [1.0].as_ptr(), d.as_mut_ptr(), &mut obj),
            -98
        );
        assert_eq!(setParameter(m, [1.0].as_ptr()), -98);
        // counts still work and freeing is fine
        assert_eq!(getStateCount(m), 2);
        freeModel(m);
    }

    let o = createOptimizer(createModel());
    // SAFETY: valid handles and arrays.
    unsafe {
        let c = initOptContext(o);
        let mut u = [0.0];
        assert_eq!(
            makeOptStep(
                o,
                c,
                [f64::NAN, 0.0].as_ptr(),
                [0.0].as_ptr(),
                u.as_mut_ptr()
            ),
            -99
        );
        assert_eq!(
            makeOptStep(o, c, [1.0, 0.0].as_ptr(), [0.0].as_ptr(), u.as_mut_ptr()),
            -98
        );
        // a context cannot be made from a poisoned optimizer
        assert!(initOptContext(o).is_null());
        freeOptContext(o, c);
        freeOptimizer(o);
    }

    let s = createSimApp();
    // SAFETY: valid handle and arrays.
    unsafe {
        let (mut y, mut p) = ([0.0], [0.0]);
        assert_eq!(
            makeSimStep(s, [f64::NAN].as_ptr(), y.as_mut_ptr(), p.as_mut_ptr()),
            -99
        );
        assert_eq!(
            makeSimStep(s, [1.0].as_ptr(), y.as_mut_ptr(), p.as_mut_ptr()),
            -98
        );
        let mut x = [0.0; 2];
        assert_eq!(getTrueStates(s, x.as_mut_ptr()), -98);
        freeSimApp(s);
    }

    // a panic inside a setter with a context poisons the same way
    let o = createOptimizer(createModel());
    // SAFETY: valid handles and arrays.
    unsafe {
        let c = initOptContext(o);
        assert_eq!(
            setOptModelParameter(o, c, [f64::NAN].as_ptr(), null_mut()),
            -99
        );
        assert_eq!(setOptParameter(o, c, [1.0].as_ptr()), -98);
        freeOptContext(o, c);
        freeOptimizer(o);
    }
}

#[test]
fn null_handles_give_minus_4_and_zero_counts() {
    let n = null_mut();
    let nh = ErrorCode::NULL_HANDLE.get();
    // SAFETY: NULL handles are explicitly allowed by the glue.
    unsafe {
        assert_eq!(getStateCount(n), 0);
        assert_eq!(setParameter(n, [1.0].as_ptr()), nh);
        assert_eq!(getOptModelStateCount(n), 0);
        assert_eq!(getOptParameterCount(n), 0);
        assert_eq!(
            makeOptStep(n, n, [0.0; 2].as_ptr(), [0.0].as_ptr(), [0.0].as_mut_ptr()),
            nh
        );
        assert_eq!(
            makeObsStep(
                n,
                n,
                [0.0].as_ptr(),
                [0.0].as_ptr(),
                [0.0; 2].as_ptr(),
                [0.0; 2].as_mut_ptr()
            ),
            nh
        );
        assert_eq!(getSimStateCount(n), 0);
        assert_eq!(
            makeSimStep(n, [0.0].as_ptr(), [0.0].as_mut_ptr(), [0.0].as_mut_ptr()),
            nh
        );
        initSimApp(n);
        freeModel(n);
        freeOptimizer(n);
        freeObsContext(n, n);
        freeSimApp(n);
        // a NULL context with a live optimizer
        let o = createOptimizer(createModel());
        assert_eq!(
            makeOptStep(o, n, [0.0; 2].as_ptr(), [0.0].as_ptr(), [0.0].as_mut_ptr()),
            nh
        );
        assert!(cloneOptContext(o, n).is_null());
        freeOptimizer(o);
    }
}

#[test]
fn only_handles_of_the_same_model_type_are_adopted() {
    // NULL (a C model's valid handle) cannot be adopted
    assert!(createOptimizer(null_mut()).is_null());
    // another SDK model type is refused and left to its owner
    let other = other_model();
    assert!(createObserver(other).is_null());
    // SAFETY: `other` is still ours: the refused create did not free it.
    drop(unsafe { OwnedModel::<Other>::from_raw(other) }.expect("still a live Other"));
    // a handle from createModel is adopted: it is the model the optimizer uses
    let m = createModel();
    // SAFETY: valid handle.
    assert_eq!(unsafe { setParameter(m, [4.0].as_ptr()) }, 0);
    let o = createOptimizer(m);
    assert!(!o.is_null());
    // SAFETY: valid handle.
    unsafe {
        assert_eq!(getOptModelStateCount(o), 2);
        assert_eq!(getOptModelParameterCount(o), 1);
        let b = &*o.cast::<super::PluginBox<super::AsOptimizer<ToyOpt>>>();
        assert_eq!(
            b.inner.0.model.gain, 4.0,
            "the adopted handle keeps its parameters"
        );
        assert_eq!(
            std::ptr::addr_of!(*b.inner.0.model).cast::<u8>(),
            (m as *const u8).add(std::mem::offset_of!(super::ModelBox<Toy>, model))
        );
        freeOptimizer(o);
    }
}

#[test]
fn overlapping_inputs_and_outputs_are_handled() {
    let o = createOptimizer(createModel());
    // SAFETY: valid handles and arrays; the aliasing is what is tested.
    unsafe {
        let c = initOptContext(o);
        let x = [0.5, 0.0];
        let mut u_sep = [0.0];
        assert_eq!(
            makeOptStep(o, c, x.as_ptr(), [1.0].as_ptr(), u_sep.as_mut_ptr()),
            0
        );
        let mut u = [1.0];
        let up = u.as_mut_ptr();
        assert_eq!(
            makeOptStep(o, c, x.as_ptr(), up, up),
            0,
            "uprev and ucur in one buffer"
        );
        assert_eq!(u, u_sep);
        freeOptContext(o, c);
        freeOptimizer(o);

        let m = createModel();
        let mut xd = [1.0, 2.0];
        let p = xd.as_mut_ptr();
        assert_eq!(
            getDerivatives(m, p, [1.0].as_ptr(), p, null_mut()),
            0,
            "in place"
        );
        assert_eq!(xd, [2.0, 0.0]);
        freeModel(m);

        let s = createSimApp();
        let mut both = [0.0];
        let b = both.as_mut_ptr();
        assert_eq!(
            makeSimStep(s, [1.0].as_ptr(), b, b),
            ErrorCode::INVALID_ARGUMENT.get()
        );
        freeSimApp(s);
    }
}

#[test]
fn step_details_and_contexts() {
    let ob = createObserver(createModel());
    // SAFETY: valid handles and arrays.
    unsafe {
        let c = initObsContext(ob);
        let mut act = 99;
        let mut x = [0.0; 4];
        assert_eq!(
            getObsStepDetails(ob, c, 2, null_mut(), null_mut(), null_mut(), null_mut()),
            -2
        );
        assert_eq!(
            getObsStepDetails(ob, c, 2, &mut act, null_mut(), null_mut(), x.as_mut_ptr()),
            1
        );
        assert_eq!(act, 0, "actHor is always written");
        let mut xc = [0.0; 2];
        assert_eq!(
            makeObsStep(
                ob,
                c,
                [0.0].as_ptr(),
                [3.0].as_ptr(),
                [1.0, 2.0].as_ptr(),
                xc.as_mut_ptr()
            ),
            0
        );
        assert_eq!(xc, [3.0, 2.0]);
        freeObsContext(ob, c);
        freeObserver(ob);
    }
    let o = createOptimizer(createModel());
    // SAFETY: valid handles and arrays.
    unsafe {
        let a = initOptContext(o);
        assert_eq!(setOptParameter(o, a, [3.0].as_ptr()), 0);
        let b = cloneOptContext(o, a);
        assert!(!b.is_null() && b != a);
        let (mut ua, mut ub) = ([0.0], [0.0]);
        makeOptStep(o, a, [1.0, 0.0].as_ptr(), [0.0].as_ptr(), ua.as_mut_ptr());
        makeOptStep(o, b, [1.0, 0.0].as_ptr(), [0.0].as_ptr(), ub.as_mut_ptr());
        assert_eq!(
            (ua, ub),
            ([-3.0], [-3.0]),
            "the clone carries the parameter"
        );
        assert_eq!(*a.cast::<(f64, u32)>(), (3.0, 1));
        freeOptContext(o, a);
        freeOptContext(o, b);
        // default: not available, actHor 0
        let c = initOptContext(o);
        let mut act = 5;
        assert_eq!(
            getOptStepDetails(o, c, 3, &mut act, null_mut(), null_mut(), null_mut()),
            1
        );
        assert_eq!(act, 0);
        freeOptContext(o, c);
        freeOptimizer(o);
    }
}

#[test]
fn the_glue_allocates_nothing_in_step_functions() {
    let m = createModel();
    let o = createOptimizer(createModel());
    let ob = createObserver(createModel());
    let s = createSimApp();
    // SAFETY: valid handles and arrays.
    unsafe {
        let oc = initOptContext(o);
        let bc = initObsContext(ob);
        initSimApp(s);
        let mut u = [0.0];
        let mut x = [0.0, 0.0];
        let (mut y, mut p, mut d) = ([0.0], [0.0], [0.0; 2]);
        let mut buf = [0 as c_char; 4];
        let mut req = 0;
        let mut act = 0;
        let n = allocations_in(|| {
            for _ in 0..100 {
                getDerivatives(m, x.as_ptr(), u.as_ptr(), d.as_mut_ptr(), null_mut());
                let up = u.as_mut_ptr();
                makeOptStep(o, oc, x.as_ptr(), up, up);
                makeSimStep(s, u.as_ptr(), y.as_mut_ptr(), p.as_mut_ptr());
                let xp = x.as_mut_ptr();
                makeObsStep(ob, bc, u.as_ptr(), y.as_ptr(), xp, xp);
                getObsStepDetails(ob, bc, 1, &mut act, null_mut(), null_mut(), d.as_mut_ptr());
                getStateName(m, 1, buf.as_mut_ptr(), 4, &mut req);
                getOptModelStateCount(o);
            }
        });
        assert_eq!(n, 0, "allocations in the step glue");
        freeOptContext(o, oc);
        freeObsContext(ob, bc);
        freeOptimizer(o);
        freeObserver(ob);
        freeSimApp(s);
        freeModel(m);
    }
}

#[test]
fn error_codes_are_distinct_and_documented() {
    let all = [
        ErrorCode::NOT_AVAILABLE,
        ErrorCode::FAILED,
        ErrorCode::NULL_POINTER,
        ErrorCode::INDEX_OUT_OF_RANGE,
        ErrorCode::NULL_HANDLE,
        ErrorCode::INVALID_ARGUMENT,
        ErrorCode::NUMERICAL,
        ErrorCode::POISONED,
        ErrorCode::PANIC,
    ];
    let codes: Vec<i32> = all.iter().map(|c| c.get()).collect();
    assert_eq!(codes, [1, -1, -2, -3, -4, -5, -6, -98, -99]);
    assert_eq!(ErrorCode::invalid_parameter(3).get(), -103);
    assert_eq!(
        ErrorCode::invalid_parameter(3).to_string(),
        "invalid parameter 3"
    );
    assert_eq!(ErrorCode::new(0), None);
}
