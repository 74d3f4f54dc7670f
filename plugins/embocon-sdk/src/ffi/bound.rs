//! Glue for optimizers and observers that work on *any* model: the model is bound after
//! the create function through the `embocon_bind_model` extension
//! (`include/EMBOCON_Extensions.h`, outside the EMBOCON specification).
//!
//! The host passes the model library's function table ([`EmbModelFns`]) and the model
//! instance; [`BoundModel`] wraps both, and the plugin ([`BoundPlugin`]) builds every
//! buffer from the model's counts and names in [`BoundPlugin::bind`]. Until then the
//! handle reports counts of 0 and every other call returns
//! [`ErrorCode::NULL_HANDLE`](crate::ErrorCode::NULL_HANDLE), after one line on stderr
//! that names the extension.

use super::*;

/// `getOutputs(model, x, u, y)`, the model's measurement extension.
pub type OutputsFn = unsafe extern "C" fn(EmbHandle, *const f64, *const f64, *mut f64) -> c_int;
type CountFn = unsafe extern "C" fn(EmbHandle) -> EmbSize;
type NameFn = unsafe extern "C" fn(EmbHandle, c_int, *mut c_char, usize, *mut usize) -> c_int;
type DerivFn = unsafe extern "C" fn(EmbHandle, *const f64, *const f64, *mut f64, *mut f64) -> c_int;

/// `EmbModelFns` of `EMBOCON_Extensions.h`, version 1.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_snake_case, missing_docs)]
pub struct EmbModelFns {
    pub version: c_uint,
    pub size: c_uint,
    pub freeModel: Option<unsafe extern "C" fn(EmbHandle)>,
    pub getParameterCount: Option<CountFn>,
    pub getStateCount: Option<CountFn>,
    pub getInputCount: Option<CountFn>,
    pub getOutputCount: Option<CountFn>,
    pub getStateType: Option<unsafe extern "C" fn(EmbHandle, *mut c_int) -> c_int>,
    pub setParameter: Option<unsafe extern "C" fn(EmbHandle, *const f64) -> c_int>,
    pub getInitialInputs: Option<unsafe extern "C" fn(EmbHandle, *mut f64) -> c_int>,
    pub getInitialState:
        Option<unsafe extern "C" fn(EmbHandle, *const f64, *const f64, *mut f64) -> c_int>,
    pub getDerivatives: Option<DerivFn>,
    pub getParameterName: Option<NameFn>,
    pub getStateName: Option<NameFn>,
    pub getInputName: Option<NameFn>,
    pub getOutputName: Option<NameFn>,
    pub getOutputs: Option<OutputsFn>,
}

/// Why a model cannot be bound.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BindError {
    /// The host passed a NULL table or one of an unknown version or size.
    Table,
    /// The model library does not export a function the plugin needs.
    Missing(&'static str),
}

impl fmt::Display for BindError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BindError::Table => write!(f, "the host passed no EmbModelFns table of version 1"),
            BindError::Missing(s) => write!(f, "the model library does not export {s}"),
        }
    }
}

/// A model of another library, reached through its function table. It owns the model
/// handle and frees it with the library's `freeModel` when dropped.
#[derive(Debug)]
pub struct BoundModel {
    fns: EmbModelFns,
    deriv: DerivFn,
    handle: EmbHandle,
    dims: Dims,
    names: [Vec<String>; 4],
}

// SAFETY: the specification ties a model handle to no thread; the plugin calls it from
// one thread at a time (calls on one optimizer or observer handle do not overlap).
unsafe impl Send for BoundModel {}

impl BoundModel {
    /// Wraps the table and handle the host passed to `embocon_bind_model`; reads the
    /// counts and the names once.
    ///
    /// # Safety
    /// `fns` must be NULL or point to a table whose non-NULL members are the functions of
    /// the library that created `handle`, with the signatures of the specification.
    pub unsafe fn from_raw(fns: *const EmbModelFns, handle: EmbHandle) -> Result<Self, BindError> {
        if fns.is_null() {
            return Err(BindError::Table);
        }
        // SAFETY: non-NULL and readable per the caller; the version is read first, and
        // only a version-1 table of at least our size is read in full.
        let head = unsafe { ptr::read(fns.cast::<[c_uint; 2]>()) };
        if head[0] != 1 || (head[1] as usize) < size_of::<EmbModelFns>() {
            return Err(BindError::Table);
        }
        // SAFETY: as above, a complete version-1 table.
        let fns = unsafe { ptr::read(fns) };
        let need = |f: Option<CountFn>, s| f.ok_or(BindError::Missing(s));
        let count = |f: CountFn| -> usize {
            // SAFETY: a count function of the model's library, on its own handle.
            unsafe { f(handle) as usize }
        };
        let dims = Dims {
            parameters: count(need(fns.getParameterCount, "getParameterCount")?),
            states: count(need(fns.getStateCount, "getStateCount")?),
            inputs: count(need(fns.getInputCount, "getInputCount")?),
            outputs: count(need(fns.getOutputCount, "getOutputCount")?),
        };
        let deriv = fns
            .getDerivatives
            .ok_or(BindError::Missing("getDerivatives"))?;
        let read = |f: Option<NameFn>, n: usize, prefix: &str| -> Vec<String> {
            (0..n)
                .map(|i| {
                    let mut buf = [0 as c_char; 256];
                    let mut req = 0usize;
                    let ok = f.is_some_and(|f| {
                        // SAFETY: a name function of the model's library; `buf` holds 256
                        // writable bytes and `req` is writable.
                        unsafe { f(handle, i as c_int, buf.as_mut_ptr(), buf.len(), &mut req) == 0 }
                    });
                    let bytes: Vec<u8> = buf
                        .iter()
                        .take_while(|&&c| c != 0)
                        .map(|&c| c as u8)
                        .collect();
                    match String::from_utf8(bytes) {
                        Ok(s) if ok && !s.trim().is_empty() => s.trim().to_string(),
                        _ => format!("{prefix}_{i}"),
                    }
                })
                .collect()
        };
        let names = [
            read(fns.getParameterName, dims.parameters, "p"),
            read(fns.getStateName, dims.states, "x"),
            read(fns.getInputName, dims.inputs, "u"),
            read(fns.getOutputName, dims.outputs, "y"),
        ];
        Ok(BoundModel {
            fns,
            deriv,
            handle,
            dims,
            names,
        })
    }

    /// The counts, read once at binding.
    pub fn dims(&self) -> Dims {
        self.dims
    }

    /// Parameter names (GEMS's `p_<i>` where the model gives none).
    pub fn parameter_names(&self) -> &[String] {
        &self.names[0]
    }
    /// State names (`x_<i>` where the model gives none).
    pub fn state_names(&self) -> &[String] {
        &self.names[1]
    }
    /// Input names (`u_<i>` where the model gives none).
    pub fn input_names(&self) -> &[String] {
        &self.names[2]
    }
    /// Output names (`y_<i>` where the model gives none).
    pub fn output_names(&self) -> &[String] {
        &self.names[3]
    }

    /// `getStateType`; every state differential when the model has no such function.
    pub fn state_types(&self, is_algebraic: &mut [i32]) -> Result<(), ErrorCode> {
        assert_eq!(is_algebraic.len(), self.dims.states);
        is_algebraic.fill(0);
        let Some(f) = self.fns.getStateType else {
            return Ok(());
        };
        // SAFETY: nx writable ints, the model's own handle.
        let rc = unsafe { f(self.handle, is_algebraic.as_mut_ptr()) };
        ErrorCode::new(rc).map_or(Ok(()), Err)
    }

    /// `setParameter`.
    pub fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> {
        assert_eq!(p.len(), self.dims.parameters);
        let f = self.fns.setParameter.ok_or(ErrorCode::FAILED)?;
        // SAFETY: np readable doubles, the model's own handle.
        let rc = unsafe { f(self.handle, p.as_ptr()) };
        ErrorCode::new(rc).map_or(Ok(()), Err)
    }

    /// `getDerivatives(x, u) -> (dx, objective)`. The model's return code is passed on.
    ///
    /// # Real-time
    /// One call into the model library; nothing of its own (no allocation, lock or I/O).
    #[inline]
    pub fn derivatives(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode> {
        debug_assert!(x.len() == self.dims.states && dx.len() == self.dims.states);
        debug_assert_eq!(u.len(), self.dims.inputs);
        let mut obj = 0.0;
        // SAFETY: nx, nu readable and nx writable doubles from three distinct slices, and a
        // writable objective; the model's own handle.
        let rc = unsafe {
            (self.deriv)(
                self.handle,
                x.as_ptr(),
                u.as_ptr(),
                dx.as_mut_ptr(),
                &mut obj,
            )
        };
        ErrorCode::new(rc).map_or(Ok(obj), Err)
    }

    /// Whether the model exports the `getOutputs` extension.
    pub fn has_outputs(&self) -> bool {
        self.fns.getOutputs.is_some()
    }

    /// `getOutputs(x, u) -> y`; [`ErrorCode::NOT_AVAILABLE`] without the extension.
    ///
    /// # Real-time
    /// One call into the model library; nothing of its own.
    #[inline]
    pub fn outputs(&self, x: &[f64], u: &[f64], y: &mut [f64]) -> Result<(), ErrorCode> {
        let f = self.fns.getOutputs.ok_or(ErrorCode::NOT_AVAILABLE)?;
        debug_assert_eq!(y.len(), self.dims.outputs);
        // SAFETY: nx, nu readable and ny writable doubles; the model's own handle.
        let rc = unsafe { f(self.handle, x.as_ptr(), u.as_ptr(), y.as_mut_ptr()) };
        ErrorCode::new(rc).map_or(Ok(()), Err)
    }

    /// `getInitialInputs`.
    pub fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> {
        assert_eq!(u0.len(), self.dims.inputs);
        let f = self.fns.getInitialInputs.ok_or(ErrorCode::FAILED)?;
        // SAFETY: nu writable doubles; the model's own handle.
        let rc = unsafe { f(self.handle, u0.as_mut_ptr()) };
        ErrorCode::new(rc).map_or(Ok(()), Err)
    }

    /// `getInitialState(u, y) -> x0`.
    pub fn initial_state(&self, u: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> {
        assert!(u.len() == self.dims.inputs && y.len() == self.dims.outputs);
        assert_eq!(x0.len(), self.dims.states);
        let f = self.fns.getInitialState.ok_or(ErrorCode::FAILED)?;
        // SAFETY: nu, ny readable and nx writable doubles; the model's own handle.
        let rc = unsafe { f(self.handle, u.as_ptr(), y.as_ptr(), x0.as_mut_ptr()) };
        ErrorCode::new(rc).map_or(Ok(()), Err)
    }
}

impl Drop for BoundModel {
    fn drop(&mut self) {
        if let Some(f) = self.fns.freeModel {
            // SAFETY: the handle was handed over with the binding and is freed once, by the
            // library that made it.
            unsafe { f(self.handle) };
        }
    }
}

/// What [`BoundOptimizer`] and [`BoundObserver`] share.
pub trait BoundPlugin: Sized + 'static {
    /// The context: everything a rerun needs.
    type Context: 'static;
    /// The plugin's name in messages, for example `"libembocon_nmpc.so"`.
    const NAME: &'static str;

    /// Builds the plugin for `model`: every buffer, from its counts and names. An error
    /// is printed on one line by the caller, so make it name the thing.
    fn bind(model: BoundModel) -> Result<Self, String>;
    /// The bound model.
    fn model(&self) -> &BoundModel;
    /// The intrinsic parameters' names; their count is fixed at binding.
    fn parameter_names(&self) -> &[String];
    /// Writes each intrinsic parameter's default (`get*ParameterDefaults`).
    fn parameter_defaults(&self, out: &mut [f64]);
    /// A fresh context with the defaults.
    fn init_context(&mut self) -> Result<Self::Context, ErrorCode>;
    /// An independent copy of `source`.
    fn clone_context(&mut self, source: &Self::Context) -> Result<Self::Context, ErrorCode>;
    /// Sets the model parameters (`set*ModelParameter`).
    fn set_model_parameters(&mut self, ctx: &mut Self::Context, p: &[f64])
        -> Result<(), ErrorCode>;
    /// Sets every intrinsic parameter (`set*Parameter`).
    ///
    /// # Real-time
    /// May be called inside the cycle (a scenario event); implementations should not
    /// allocate.
    fn set_parameters(&mut self, ctx: &mut Self::Context, p: &[f64]) -> Result<(), ErrorCode>;
    /// The last step's trajectories (`get*StepDetails`).
    fn step_details(&self, ctx: &Self::Context, d: StepDetails<'_>) -> Result<usize, ErrorCode>;
}

/// An optimizer for any model.
pub trait BoundOptimizer: BoundPlugin {
    /// `makeOptStep`.
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn step(
        &mut self,
        ctx: &mut Self::Context,
        x: &[f64],
        uprev: &[f64],
        u: &mut [f64],
    ) -> Result<(), ErrorCode>;
}

/// An observer for any model.
pub trait BoundObserver: BoundPlugin {
    /// `makeObsStep`.
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn step(
        &mut self,
        ctx: &mut Self::Context,
        u: &[f64],
        y: &[f64],
        xprev: &[f64],
        x: &mut [f64],
    ) -> Result<(), ErrorCode>;
}

/// The handle of a bound plugin.
#[doc(hidden)]
pub struct BoundBox<T> {
    poisoned: bool,
    told: bool,
    inner: Option<T>,
    dims: Dims,
    scratch: [Vec<f64>; 3],
}

/// `create*`: an unbound handle.
#[doc(hidden)]
pub fn create<T: BoundPlugin>(_model: EmbHandle) -> EmbHandle {
    guard(ptr::null_mut(), || {
        Box::into_raw(Box::new(BoundBox::<T> {
            poisoned: false,
            told: false,
            inner: None,
            dims: Dims::default(),
            scratch: [Vec::new(), Vec::new(), Vec::new()],
        }))
        .cast::<c_void>()
    })
}

/// `embocon_bind_model`.
///
/// # Safety
/// `h` NULL or a live handle of `T`; `fns` and `model` as [`BoundModel::from_raw`].
#[doc(hidden)]
pub unsafe fn bind<T: BoundPlugin>(
    h: EmbHandle,
    fns: *const EmbModelFns,
    model: EmbHandle,
) -> c_int {
    if h.is_null() {
        return ErrorCode::NULL_HANDLE.get();
    }
    // SAFETY: a live handle of this type; calls on one handle do not overlap.
    let b = unsafe { &mut *h.cast::<BoundBox<T>>() };
    guard(ErrorCode::PANIC.get(), || {
        // SAFETY: forwarded precondition.
        let m = match unsafe { BoundModel::from_raw(fns, model) } {
            Ok(m) => m,
            Err(e) => {
                eprintln!("{}: embocon_bind_model: {e}", T::NAME);
                return ErrorCode::FAILED.get();
            }
        };
        let dims = m.dims();
        match T::bind(m) {
            Ok(t) => {
                b.dims = dims;
                b.scratch = [
                    vec![0.0; dims.states],
                    vec![0.0; dims.inputs],
                    vec![0.0; dims.outputs],
                ];
                b.inner = Some(t);
                0
            }
            Err(e) => {
                eprintln!("{}: {e}", T::NAME);
                ErrorCode::FAILED.get()
            }
        }
    })
}

/// # Safety
/// `h`: NULL or a live handle of `T`.
unsafe fn with<T: BoundPlugin>(
    h: EmbHandle,
    f: impl FnOnce(&mut BoundBox<T>) -> Result<(), ErrorCode>,
) -> c_int {
    if h.is_null() {
        return ErrorCode::NULL_HANDLE.get();
    }
    let p = h.cast::<BoundBox<T>>();
    // SAFETY: a live handle of this type; calls on one handle do not overlap.
    let b = unsafe { &mut *p };
    if b.poisoned {
        return ErrorCode::POISONED.get();
    }
    if b.inner.is_none() {
        if !b.told {
            b.told = true;
            eprintln!(
                "{}: no model bound: it needs a host that calls embocon_bind_model (EMBOCON_Extensions.h) after the create function",
                T::NAME
            );
        }
        return ErrorCode::NULL_HANDLE.get();
    }
    match catch_unwind(AssertUnwindSafe(|| f(b))) {
        Ok(r) => code(r),
        Err(_) => {
            // SAFETY: the closure's borrow ended with the unwind.
            unsafe { (*p).poisoned = true };
            ErrorCode::PANIC.get()
        }
    }
}

/// # Safety
/// `c`: NULL or a live context of `T`.
unsafe fn ctx<'a, T: BoundPlugin>(c: EmbHandle) -> Result<&'a mut T::Context, ErrorCode> {
    if c.is_null() {
        return Err(ErrorCode::NULL_HANDLE);
    }
    // SAFETY: a live context of this type, not used elsewhere during the call.
    Ok(unsafe { &mut *c.cast::<T::Context>() })
}

/// `free*`.
///
/// # Safety
/// `h`: NULL or an unfreed handle of `T`.
#[doc(hidden)]
pub unsafe fn free<T: BoundPlugin>(h: EmbHandle) {
    if h.is_null() {
        return;
    }
    // SAFETY: made by `Box::into_raw` in `create`; freed once per the C contract.
    let b = unsafe { Box::from_raw(h.cast::<BoundBox<T>>()) };
    guard((), move || drop(b));
}

/// `init*Context`.
///
/// # Safety
/// `h`: NULL or a live handle of `T`.
#[doc(hidden)]
pub unsafe fn init_context<T: BoundPlugin>(h: EmbHandle) -> EmbHandle {
    let mut out = ptr::null_mut();
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let c = b
                .inner
                .as_mut()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .init_context()?;
            out = Box::into_raw(Box::new(c)).cast::<c_void>();
            Ok(())
        })
    };
    out
}

/// `clone*Context`.
///
/// # Safety
/// `h`, `c`: NULL or live handles of `T`.
#[doc(hidden)]
pub unsafe fn clone_context<T: BoundPlugin>(h: EmbHandle, c: EmbHandle) -> EmbHandle {
    let mut out = ptr::null_mut();
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let src = ctx::<T>(c)?;
            let c = b
                .inner
                .as_mut()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .clone_context(src)?;
            out = Box::into_raw(Box::new(c)).cast::<c_void>();
            Ok(())
        })
    };
    out
}

/// `free*Context`.
///
/// # Safety
/// `c`: NULL or an unfreed context of `T`.
#[doc(hidden)]
pub unsafe fn free_context<T: BoundPlugin>(c: EmbHandle) {
    if c.is_null() {
        return;
    }
    // SAFETY: made by `Box::into_raw` in `init_context`/`clone_context`.
    let c = unsafe { Box::from_raw(c.cast::<T::Context>()) };
    guard((), move || drop(c));
}

/// The model counts and the intrinsic parameter count (index 4); 0 before binding.
///
/// # Safety
/// `h`: NULL or a live handle of `T`.
#[doc(hidden)]
pub unsafe fn count<T: BoundPlugin>(h: EmbHandle, which: usize) -> EmbSize {
    if h.is_null() {
        return 0;
    }
    // SAFETY: a live handle of this type.
    let b = unsafe { &*h.cast::<BoundBox<T>>() };
    let Some(t) = &b.inner else { return 0 };
    let d = b.dims;
    to_size(match which {
        0 => d.parameters,
        1 => d.states,
        2 => d.inputs,
        3 => d.outputs,
        _ => t.parameter_names().len(),
    })
}

/// `get*ModelStateType`.
///
/// # Safety
/// C ABI contract.
#[doc(hidden)]
pub unsafe fn state_type<T: BoundPlugin>(h: EmbHandle, out: *mut c_int) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let out = output(out, b.dims.states)?;
            b.inner
                .as_ref()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .model()
                .state_types(out)
        })
    }
}

/// `set*ModelParameter`.
///
/// # Safety
/// C ABI contract.
#[doc(hidden)]
pub unsafe fn set_model_parameter<T: BoundPlugin>(
    h: EmbHandle,
    c: EmbHandle,
    p: *const f64,
) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let p = input(p, b.dims.parameters)?;
            let c = ctx::<T>(c)?;
            b.inner
                .as_mut()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .set_model_parameters(c, p)
        })
    }
}

/// `set*Parameter`.
///
/// # Safety
/// C ABI contract.
#[doc(hidden)]
pub unsafe fn set_parameter<T: BoundPlugin>(h: EmbHandle, c: EmbHandle, p: *const f64) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let t = b.inner.as_mut().ok_or(ErrorCode::NULL_HANDLE)?;
            let p = input(p, t.parameter_names().len())?;
            let c = ctx::<T>(c)?;
            t.set_parameters(c, p)
        })
    }
}

/// `get*ParameterDefaults`.
///
/// # Safety
/// C ABI contract of the extension.
#[doc(hidden)]
pub unsafe fn parameter_defaults<T: BoundPlugin>(h: EmbHandle, p: *mut f64) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let t = b.inner.as_ref().ok_or(ErrorCode::NULL_HANDLE)?;
            let p = output(p, t.parameter_names().len())?;
            t.parameter_defaults(p);
            Ok(())
        })
    }
}

/// `get*StepDetails`.
///
/// # Safety
/// C ABI contract.
#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub unsafe fn step_details<T: BoundPlugin>(
    h: EmbHandle,
    c: EmbHandle,
    rows: EmbSize,
    act: *mut EmbSize,
    u: *mut f64,
    y: *mut f64,
    x: *mut f64,
) -> c_int {
    if act.is_null() {
        return ErrorCode::NULL_POINTER.get();
    }
    let mut avail = 0;
    // SAFETY: forwarded precondition.
    let rc = unsafe {
        with::<T>(h, |b| {
            let rows = rows as usize;
            let d = b.dims;
            let len = |n: usize| rows.checked_mul(n).ok_or(ErrorCode::INVALID_ARGUMENT);
            let (nu, ny, nx) = (len(d.inputs)?, len(d.outputs)?, len(d.states)?);
            let parts = [
                (u.cast_const(), nu),
                (y.cast_const(), ny),
                (x.cast_const(), nx),
            ];
            for i in 0..3 {
                for j in i + 1..3 {
                    if overlaps(parts[i].0, parts[i].1, parts[j].0, parts[j].1) {
                        return Err(ErrorCode::INVALID_ARGUMENT);
                    }
                }
            }
            let opt = |p: *mut f64, n| -> Result<Option<&mut [f64]>, ErrorCode> {
                if p.is_null() {
                    Ok(None)
                } else {
                    output(p, n).map(Some)
                }
            };
            let details = StepDetails {
                rows,
                u: opt(u, nu)?,
                y: opt(y, ny)?,
                x: opt(x, nx)?,
            };
            let c = ctx::<T>(c)?;
            avail = b
                .inner
                .as_ref()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .step_details(c, details)?;
            Ok(())
        })
    };
    // SAFETY: checked non-NULL; writable per the C contract.
    unsafe { act.write(if rc == 0 { to_size(avail) } else { 0 }) };
    rc
}

/// Which name.
#[doc(hidden)]
#[derive(Clone, Copy)]
pub enum Which {
    /// Model parameter.
    Parameter,
    /// State.
    State,
    /// Input.
    Input,
    /// Output.
    Output,
    /// Intrinsic parameter.
    Intrinsic,
}

/// `get*Name`.
///
/// # Safety
/// C ABI contract.
#[doc(hidden)]
pub unsafe fn name<T: BoundPlugin>(
    h: EmbHandle,
    which: Which,
    i: c_int,
    buf: *mut c_char,
    maxlen: usize,
    reqlen: *mut usize,
) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let t = b.inner.as_ref().ok_or(ErrorCode::NULL_HANDLE)?;
            let m = t.model();
            let list = match which {
                Which::Parameter => m.parameter_names(),
                Which::State => m.state_names(),
                Which::Input => m.input_names(),
                Which::Output => m.output_names(),
                Which::Intrinsic => t.parameter_names(),
            };
            let n = &list[index(i, list.len())?];
            write_name(n, buf, maxlen, reqlen)
        })
    }
}

/// `makeOptStep`.
///
/// # Safety
/// C ABI contract: `x` (`nx`), `uprev` (`nu`) readable, `ucur` (`nu`) writable; they
/// may overlap.
#[doc(hidden)]
pub unsafe fn opt_step<T: BoundOptimizer>(
    h: EmbHandle,
    c: EmbHandle,
    x: *const f64,
    uprev: *const f64,
    ucur: *mut f64,
) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let d = b.dims;
            let outs = [(ucur.cast_const(), d.inputs)];
            let [sx, su, _] = &mut b.scratch;
            let x = input_apart(x, d.states, &outs, sx)?;
            let uprev = input_apart(uprev, d.inputs, &outs, su)?;
            let ucur = output(ucur, d.inputs)?;
            let c = ctx::<T>(c)?;
            b.inner
                .as_mut()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .step(c, x, uprev, ucur)
        })
    }
}

/// `makeObsStep`.
///
/// # Safety
/// C ABI contract: `u` (`nu`), `y` (`ny`), `xprev` (`nx`) readable, `xcur` (`nx`)
/// writable; they may overlap.
#[doc(hidden)]
pub unsafe fn obs_step<T: BoundObserver>(
    h: EmbHandle,
    c: EmbHandle,
    u: *const f64,
    y: *const f64,
    xprev: *const f64,
    xcur: *mut f64,
) -> c_int {
    // SAFETY: forwarded precondition.
    unsafe {
        with::<T>(h, |b| {
            let d = b.dims;
            let outs = [(xcur.cast_const(), d.states)];
            let [sx, su, sy] = &mut b.scratch;
            let u = input_apart(u, d.inputs, &outs, su)?;
            let y = input_apart(y, d.outputs, &outs, sy)?;
            let xprev = input_apart(xprev, d.states, &outs, sx)?;
            let xcur = output(xcur, d.states)?;
            let c = ctx::<T>(c)?;
            b.inner
                .as_mut()
                .ok_or(ErrorCode::NULL_HANDLE)?
                .step(c, u, y, xprev, xcur)
        })
    }
}

/// The functions a bound optimizer and a bound observer share, under their names.
#[doc(hidden)]
#[macro_export]
macro_rules! __export_bound {
    (
        $ty:ty,
        $create:ident, $free:ident, $init:ident, $clone:ident, $free_ctx:ident,
        $np:ident, $nx:ident, $nu:ident, $ny:ident, $state_type:ident,
        $set_model:ident, $set_unc:ident, $npar:ident, $set_par:ident, $details:ident,
        $pname:ident, $xname:ident, $uname:ident, $yname:ident, $parname:ident, $defaults:ident
    ) => {
        #[doc = concat!("`", stringify!($create), "`, generated by `embocon_sdk`: an unbound handle; the model comes with `embocon_bind_model`.")]
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub extern "C" fn $create(model: $crate::ffi::EmbHandle) -> $crate::ffi::EmbHandle {
            $crate::ffi::bound::create::<$ty>(model)
        }

        /// `embocon_bind_model` (`EMBOCON_Extensions.h`), generated by `embocon_sdk`.
        ///
        /// # Safety
        /// The handle must be NULL or live; `fns` NULL or a table of the model library
        /// that made `model`.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn embocon_bind_model(
            handle: $crate::ffi::EmbHandle,
            fns: *const $crate::ffi::bound::EmbModelFns,
            model: $crate::ffi::EmbHandle,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::bind::<$ty>(handle, fns, model) }
        }

        #[doc = concat!("`", stringify!($free), "`, generated by `embocon_sdk`; frees the bound model too.")]
        ///
        /// # Safety
        /// The handle must be NULL or unfreed.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $free(handle: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::free::<$ty>(handle) }
        }

        #[doc = concat!("`", stringify!($init), "`, generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $init(handle: $crate::ffi::EmbHandle) -> $crate::ffi::EmbHandle {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::init_context::<$ty>(handle) }
        }

        #[doc = concat!("`", stringify!($clone), "`, generated by `embocon_sdk`: a deep copy.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $clone(
            handle: $crate::ffi::EmbHandle,
            source: $crate::ffi::EmbHandle,
        ) -> $crate::ffi::EmbHandle {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::clone_context::<$ty>(handle, source) }
        }

        #[doc = concat!("`", stringify!($free_ctx), "`, generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// The context must be NULL or unfreed, from this plugin.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $free_ctx(_handle: $crate::ffi::EmbHandle, context: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::free_context::<$ty>(context) }
        }

        $crate::__export_bound!(@count $ty, $np, 0);
        $crate::__export_bound!(@count $ty, $nx, 1);
        $crate::__export_bound!(@count $ty, $nu, 2);
        $crate::__export_bound!(@count $ty, $ny, 3);
        $crate::__export_bound!(@count $ty, $npar, 4);

        #[doc = concat!("`", stringify!($state_type), "`, generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $state_type(
            handle: $crate::ffi::EmbHandle,
            is_algebraic: *mut ::std::ffi::c_int,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::state_type::<$ty>(handle, is_algebraic) }
        }

        #[doc = concat!("`", stringify!($set_model), "`, generated by `embocon_sdk` (the flags are not used).")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $set_model(
            handle: $crate::ffi::EmbHandle,
            context: $crate::ffi::EmbHandle,
            p: *const f64,
            _p_flag: *const ::std::ffi::c_int,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::set_model_parameter::<$ty>(handle, context, p) }
        }

        #[doc = concat!("`", stringify!($set_unc), "`, generated by `embocon_sdk`: accepted and not used.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $set_unc(
            handle: $crate::ffi::EmbHandle,
            _unc_type: *const ::std::ffi::c_int,
            _lower: *const f64,
            _upper: *const f64,
            _cov: *const f64,
        ) -> ::std::ffi::c_int {
            if handle.is_null() { -4 } else { 0 }
        }

        #[doc = concat!("`", stringify!($set_par), "`, generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $set_par(
            handle: $crate::ffi::EmbHandle,
            context: $crate::ffi::EmbHandle,
            p: *const f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::set_parameter::<$ty>(handle, context, p) }
        }

        #[doc = concat!("`", stringify!($defaults), "` (`EMBOCON_Extensions.h`), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// The handle must be NULL or live; `p` holds the intrinsic parameter count.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $defaults(
            handle: $crate::ffi::EmbHandle,
            p: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::parameter_defaults::<$ty>(handle, p) }
        }

        #[doc = concat!("`", stringify!($details), "`, generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $details(
            handle: $crate::ffi::EmbHandle,
            context: $crate::ffi::EmbHandle,
            horizon: $crate::ffi::EmbSize,
            act_hor: *mut $crate::ffi::EmbSize,
            u: *mut f64,
            y: *mut f64,
            x: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::step_details::<$ty>(handle, context, horizon, act_hor, u, y, x) }
        }

        $crate::__export_bound!(@name $ty, $pname, Parameter);
        $crate::__export_bound!(@name $ty, $xname, State);
        $crate::__export_bound!(@name $ty, $uname, Input);
        $crate::__export_bound!(@name $ty, $yname, Output);
        $crate::__export_bound!(@name $ty, $parname, Intrinsic);
    };
    (@count $ty:ty, $name:ident, $which:literal) => {
        #[doc = concat!("`", stringify!($name), "`, generated by `embocon_sdk`; 0 before a model is bound.")]
        ///
        /// # Safety
        /// The handle must be NULL or live.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $name(handle: $crate::ffi::EmbHandle) -> $crate::ffi::EmbSize {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::count::<$ty>(handle, $which) }
        }
    };
    (@name $ty:ty, $name:ident, $which:ident) => {
        #[doc = concat!("`", stringify!($name), "`, generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $name(
            handle: $crate::ffi::EmbHandle,
            name_idx: ::std::ffi::c_int,
            name: *mut ::std::ffi::c_char,
            maxlen: usize,
            reqlen: *mut usize,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe {
                $crate::ffi::bound::name::<$ty>(
                    handle,
                    $crate::ffi::bound::Which::$which,
                    name_idx,
                    name,
                    maxlen,
                    reqlen,
                )
            }
        }
    };
}

/// Exports the Optimizer interface, `embocon_bind_model` and `getOptParameterDefaults`
/// for a [`BoundOptimizer`] type. Use once at the root of a `cdylib` crate.
#[macro_export]
macro_rules! export_bound_optimizer {
    ($ty:ty) => {
        $crate::__export_bound!(
            $ty,
            createOptimizer,
            freeOptimizer,
            initOptContext,
            cloneOptContext,
            freeOptContext,
            getOptModelParameterCount,
            getOptModelStateCount,
            getOptModelInputCount,
            getOptModelOutputCount,
            getOptModelStateType,
            setOptModelParameter,
            setOptModelParameterUncertainty,
            getOptParameterCount,
            setOptParameter,
            getOptStepDetails,
            getOptModelParameterName,
            getOptModelStateName,
            getOptModelInputName,
            getOptModelOutputName,
            getOptParameterName,
            getOptParameterDefaults
        );

        /// `makeOptStep`, generated by `export_bound_optimizer!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Optimizer interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn makeOptStep(
            optim: $crate::ffi::EmbHandle,
            context: $crate::ffi::EmbHandle,
            xcur: *const f64,
            uprev: *const f64,
            ucur: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::opt_step::<$ty>(optim, context, xcur, uprev, ucur) }
        }
    };
}

/// Exports the Observer interface, `embocon_bind_model` and `getObsParameterDefaults`
/// for a [`BoundObserver`] type. Use once at the root of a `cdylib` crate.
#[macro_export]
macro_rules! export_bound_observer {
    ($ty:ty) => {
        $crate::__export_bound!(
            $ty,
            createObserver,
            freeObserver,
            initObsContext,
            cloneObsContext,
            freeObsContext,
            getObsModelParameterCount,
            getObsModelStateCount,
            getObsModelInputCount,
            getObsModelOutputCount,
            getObsModelStateType,
            setObsModelParameter,
            setObsModelParameterUncertainty,
            getObsParameterCount,
            setObsParameter,
            getObsStepDetails,
            getObsModelParameterName,
            getObsModelStateName,
            getObsModelInputName,
            getObsModelOutputName,
            getObsParameterName,
            getObsParameterDefaults
        );

        /// `makeObsStep`, generated by `export_bound_observer!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Observer interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn makeObsStep(
            obs: $crate::ffi::EmbHandle,
            context: $crate::ffi::EmbHandle,
            ucur: *const f64,
            ycur: *const f64,
            xprev: *const f64,
            xcur: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::bound::obs_step::<$ty>(obs, context, ucur, ycur, xprev, xcur) }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_the_layout_of_the_header() {
        // two unsigned ints, then 15 function pointers, as EMBOCON_Extensions.h declares
        assert_eq!(size_of::<EmbModelFns>(), 8 + 15 * 8);
        assert_eq!(std::mem::offset_of!(EmbModelFns, freeModel), 8);
        assert_eq!(std::mem::offset_of!(EmbModelFns, getOutputs), 8 + 14 * 8);
    }
}
