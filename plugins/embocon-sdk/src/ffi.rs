//! The C ABI: every `unsafe` of the SDK lives in this module.
//!
//! The public items are [`OwnedModel`] (an adopted model handle), [`ModelHandleError`]
//! and the C type aliases. The `#[doc(hidden)]` modules `model`, `optimizer`,
//! `observer` and `simulation` hold the generic glue that the `export_*!` macros
//! (defined at the end of this file) instantiate; they are not a stable API.
//!
//! Every glue function checks its handle (NULL gives [`ErrorCode::NULL_HANDLE`]),
//! builds slices from the counts cached in the handle, and calls the plugin inside
//! `catch_unwind`. See the [crate docs](crate) for the error codes and the ownership
//! rules.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::any::type_name;
use std::ffi::{c_char, c_int, c_uint, c_void};
use std::fmt;
use std::marker::PhantomData;
use std::mem::{align_of, size_of};
use std::ops::{Deref, DerefMut};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr::{self, NonNull};
use std::slice;

use crate::{
    Dims, ErrorCode, ExportModel, Model, Observer, Optimizer, SharedModel, SimDims, Simulation,
    StepDetails, Uncertainty,
};

/// `emb_size_type` of the C headers.
pub type EmbSize = c_uint;
/// `emb_handle` (and every handle typedef) of the C headers.
pub type EmbHandle = *mut c_void;

// ---------------------------------------------------------------------------------
// Model boxes: the shared, #[repr(C)] layout of an SDK model handle.
// ---------------------------------------------------------------------------------

/// "EMBSDK" plus the layout version of [`ModelBox`] (01).
const MAGIC: u64 = u64::from_le_bytes(*b"EMBSDK01");

/// FNV-1a, 64 bit: the hash of an [`ExportModel::ID`].
const fn fnv1a(s: &str) -> u64 {
    let bytes = s.as_bytes();
    let mut hash = 0xcbf2_9ce4_8422_2325_u64;
    let mut i = 0;
    while i < bytes.len() {
        hash ^= bytes[i] as u64;
        hash = hash.wrapping_mul(0x0100_0000_01b3);
        i += 1;
    }
    hash
}

#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq)]
struct ModelHeader {
    magic: u64,
    id_hash: u64,
    box_size: u64,
    box_align: u64,
}

impl ModelHeader {
    fn of<M: ExportModel>() -> Self {
        ModelHeader {
            magic: MAGIC,
            id_hash: fnv1a(<M as ExportModel>::ID),
            box_size: size_of::<ModelBox<M>>() as u64,
            box_align: align_of::<ModelBox<M>>() as u64,
        }
    }
}

#[repr(C)]
struct ModelBox<M> {
    header: ModelHeader,
    dims: Dims,
    /// `nx + nu + ny` doubles from `System`, or NULL if that is 0.
    scratch: *mut f64,
    scratch_len: usize,
    poisoned: bool,
    model: M,
}

/// Why a model handle cannot be adopted by this library.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelHandleError {
    /// The handle is NULL (a C model's valid handle, or a failed `createModel`).
    Null,
    /// The handle is not aligned as an SDK model box.
    Misaligned,
    /// The handle does not start with the SDK's magic number: not an SDK model of this
    /// layout version.
    NotAnSdkModel,
    /// An SDK model, but of another model type or version (its ID hash differs).
    OtherModel,
    /// Same ID, but the box size or alignment differs: built from other sources.
    LayoutMismatch,
}

impl fmt::Display for ModelHandleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Null => "the model handle is NULL",
            Self::Misaligned => "the model handle is misaligned",
            Self::NotAnSdkModel => "the model handle was not created by an embocon-sdk model",
            Self::OtherModel => "the model handle is an embocon-sdk model of another type",
            Self::LayoutMismatch => "the model handle's layout differs (built from other sources)",
        })
    }
}

impl std::error::Error for ModelHandleError {}

/// An owned SDK model handle: what `createModel` returns and what an optimizer or
/// observer adopts in `createOptimizer`/`createObserver`.
///
/// Dereferences to the model. Dropping it frees the handle (with
/// [`std::alloc::System`], whichever library allocated it).
///
/// ```
/// # use embocon_sdk::{Dims, ErrorCode, Model, OwnedModel, SharedModel};
/// # #[derive(Clone, Copy)] struct Lag { a: f64 }
/// # impl Model for Lag {
/// #     fn create() -> Result<Self, ErrorCode> { Ok(Lag { a: 1.0 }) }
/// #     fn dims(&self) -> Dims { Dims { parameters: 1, states: 1, inputs: 1, outputs: 1 } }
/// #     fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> { self.a = p[0]; Ok(()) }
/// #     fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> { u0[0] = 0.0; Ok(()) }
/// #     fn initial_state(&self, _: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> { x0[0] = y[0]; Ok(()) }
/// #     fn derivatives(&self, x: &[f64], u: &[f64], d: &mut [f64]) -> Result<f64, ErrorCode> { d[0] = -self.a * x[0] + u[0]; Ok(0.0) }
/// # }
/// impl SharedModel for Lag {
///     const ID: &'static str = "doc 0.1.0 Lag";
/// }
/// let mut model = OwnedModel::new(Lag { a: 2.0 });
/// model.a = 3.0;
/// assert_eq!(model.dims().states, 1);
/// ```
pub struct OwnedModel<M: ExportModel> {
    ptr: NonNull<ModelBox<M>>,
    _owns: PhantomData<M>,
}

// SAFETY: an `OwnedModel` is the unique owner of its box, like a `Box<M>`; the raw
// scratch pointer inside is only reached through `&mut self`. Sending it is sending
// an `M` (plain `Copy` data when `M: Send`).
unsafe impl<M: ExportModel + Send> Send for OwnedModel<M> {}
// SAFETY: `&OwnedModel` only hands out `&M`; the scratch buffer needs `&mut self`.
unsafe impl<M: ExportModel + Sync> Sync for OwnedModel<M> {}

impl<M: ExportModel> OwnedModel<M> {
    /// Boxes `model` as an SDK model handle. Allocates (once); aborts if the allocator
    /// fails, as `Box::new` does.
    pub fn new(model: M) -> Self {
        let dims = model.dims();
        let scratch_len = dims.states + dims.inputs + dims.outputs;
        let scratch = if scratch_len == 0 {
            ptr::null_mut()
        } else {
            let layout = Layout::array::<f64>(scratch_len).expect("scratch size overflows");
            // SAFETY: the layout has a non-zero size.
            let p = unsafe { System.alloc(layout) }.cast::<f64>();
            if p.is_null() {
                std::alloc::handle_alloc_error(layout);
            }
            p
        };
        let layout = Layout::new::<ModelBox<M>>();
        // SAFETY: `ModelBox` has a non-zero size (its header).
        let raw = unsafe { System.alloc(layout) }.cast::<ModelBox<M>>();
        let Some(ptr) = NonNull::new(raw) else {
            std::alloc::handle_alloc_error(layout);
        };
        // SAFETY: `ptr` is freshly allocated with the layout of `ModelBox<M>`.
        unsafe {
            ptr.as_ptr().write(ModelBox {
                header: ModelHeader::of::<M>(),
                dims,
                scratch,
                scratch_len,
                poisoned: false,
                model,
            });
        }
        OwnedModel {
            ptr,
            _owns: PhantomData,
        }
    }

    /// The counts cached when the handle was created.
    pub fn dims(&self) -> Dims {
        self.boxed().dims
    }

    /// Gives up ownership: the pointer to hand to C as `emb_model`.
    pub fn into_raw(self) -> EmbHandle {
        let p = self.ptr.as_ptr().cast::<c_void>();
        std::mem::forget(self);
        p
    }

    /// Checks that `handle` looks like a model box of `M` made by any library built
    /// from the same SDK and model sources.
    ///
    /// # Safety
    /// `handle` must be NULL or point to at least `size_of::<ModelHeader>()` readable
    /// bytes. If it passes the check, the caller must own it (no one else frees it).
    unsafe fn check(handle: EmbHandle) -> Result<NonNull<ModelBox<M>>, ModelHandleError> {
        let Some(ptr) = NonNull::new(handle.cast::<ModelBox<M>>()) else {
            return Err(ModelHandleError::Null);
        };
        if (ptr.as_ptr() as usize) % align_of::<ModelBox<M>>() != 0 {
            return Err(ModelHandleError::Misaligned);
        }
        // SAFETY: non-NULL, aligned, and the caller promises the header is readable.
        let header = unsafe { ptr.as_ptr().cast::<ModelHeader>().read() };
        let want = ModelHeader::of::<M>();
        if header.magic != want.magic {
            Err(ModelHandleError::NotAnSdkModel)
        } else if header.id_hash != want.id_hash {
            Err(ModelHandleError::OtherModel)
        } else if header != want {
            Err(ModelHandleError::LayoutMismatch)
        } else {
            Ok(ptr)
        }
    }

    /// Adopts a handle made by `createModel` of any library built from the same model
    /// crate (this one's `export_model!` or another copy).
    ///
    /// # Safety
    /// `handle` must be NULL or a pointer to at least 32 readable bytes; if it passes
    /// the check it must be a live model handle that nobody else frees or uses.
    pub unsafe fn from_raw(handle: EmbHandle) -> Result<Self, ModelHandleError> {
        // SAFETY: forwarded precondition.
        let ptr = unsafe { Self::check(handle) }?;
        Ok(OwnedModel {
            ptr,
            _owns: PhantomData,
        })
    }

    fn boxed(&self) -> &ModelBox<M> {
        // SAFETY: `ptr` is a live, uniquely owned box for the lifetime of `self`.
        unsafe { self.ptr.as_ref() }
    }
}

impl<M: ExportModel> Deref for OwnedModel<M> {
    type Target = M;
    fn deref(&self) -> &M {
        &self.boxed().model
    }
}

impl<M: ExportModel> DerefMut for OwnedModel<M> {
    fn deref_mut(&mut self) -> &mut M {
        // SAFETY: unique owner, and `&mut self` excludes other borrows.
        unsafe { &mut self.ptr.as_mut().model }
    }
}

impl<M: ExportModel> Drop for OwnedModel<M> {
    fn drop(&mut self) {
        let p = self.ptr.as_ptr();
        // SAFETY: we own the box; its scratch buffer and the box itself were allocated
        // by `System` with exactly these layouts (in `new`, possibly in another library
        // whose header matched ours). The model's destructor runs once, here: a
        // `SharedModel` (`Copy`) has none, and any other `ExportModel` is only ever freed
        // by its own library, which adoption cannot bypass (adopters need `SharedModel`).
        unsafe {
            ptr::drop_in_place(&raw mut (*p).model);
            let b = &*p;
            if !b.scratch.is_null() {
                let layout = Layout::array::<f64>(b.scratch_len).expect("checked in new");
                System.dealloc(b.scratch.cast::<u8>(), layout);
            }
            System.dealloc(p.cast::<u8>(), Layout::new::<ModelBox<M>>());
        }
    }
}

impl<M: ExportModel + fmt::Debug> fmt::Debug for OwnedModel<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("OwnedModel").field(&**self).finish()
    }
}

// ---------------------------------------------------------------------------------
// Helpers shared by all interfaces.
// ---------------------------------------------------------------------------------

fn code(r: Result<(), ErrorCode>) -> c_int {
    match r {
        Ok(()) => 0,
        Err(e) => e.get(),
    }
}

fn to_size(n: usize) -> EmbSize {
    EmbSize::try_from(n).unwrap_or(EmbSize::MAX)
}

/// Runs `f`, mapping a panic to `on_panic`.
fn guard<R>(on_panic: R, f: impl FnOnce() -> R) -> R {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(on_panic)
}

/// An input array of `len` values.
///
/// # Safety
/// If `len > 0` and `p` is non-NULL and aligned, it must point to `len` readable
/// values that nobody writes during `'a`.
unsafe fn input<'a, T>(p: *const T, len: usize) -> Result<&'a [T], ErrorCode> {
    if len == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(ErrorCode::NULL_POINTER);
    }
    if (p as usize) % align_of::<T>() != 0 {
        return Err(ErrorCode::INVALID_ARGUMENT);
    }
    // SAFETY: non-NULL, aligned, and `len` values readable per the caller.
    Ok(unsafe { slice::from_raw_parts(p, len) })
}

/// An optional input array: `None` for NULL.
///
/// # Safety
/// As [`input`].
unsafe fn input_opt<'a, T>(p: *const T, len: usize) -> Result<Option<&'a [T]>, ErrorCode> {
    if p.is_null() {
        Ok(None)
    } else {
        // SAFETY: forwarded precondition.
        unsafe { input(p, len) }.map(Some)
    }
}

/// An output array of `len` values.
///
/// # Safety
/// If `len > 0` and `p` is non-NULL and aligned, it must point to `len` writable
/// values that nobody else accesses during `'a`.
unsafe fn output<'a, T>(p: *mut T, len: usize) -> Result<&'a mut [T], ErrorCode> {
    if len == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(ErrorCode::NULL_POINTER);
    }
    if (p as usize) % align_of::<T>() != 0 {
        return Err(ErrorCode::INVALID_ARGUMENT);
    }
    // SAFETY: non-NULL, aligned, and `len` values writable per the caller.
    Ok(unsafe { slice::from_raw_parts_mut(p, len) })
}

/// Whether `[a, a+na)` and `[b, b+nb)` (in units of `f64`) share memory.
fn overlaps<T>(a: *const T, na: usize, b: *const T, nb: usize) -> bool {
    if na == 0 || nb == 0 || a.is_null() || b.is_null() {
        return false;
    }
    let (a, b) = (a as usize, b as usize);
    let (ea, eb) = (a + na * size_of::<T>(), b + nb * size_of::<T>());
    a < eb && b < ea
}

/// An input array that may overlap the output arrays `outs`: if it does, it is copied
/// into `scratch` (at least `len` long) first, so that the plugin sees disjoint slices.
///
/// # Safety
/// As [`input`]; `p` must not be written during `'a` unless it overlaps one of `outs`.
unsafe fn input_apart<'a>(
    p: *const f64,
    len: usize,
    outs: &[(*const f64, usize)],
    scratch: &'a mut [f64],
) -> Result<&'a [f64], ErrorCode> {
    if !outs.iter().any(|&(o, n)| overlaps(p, len, o, n)) {
        // SAFETY: forwarded precondition; no output overlaps it.
        return unsafe { input(p, len) };
    }
    if (p as usize) % align_of::<f64>() != 0 {
        return Err(ErrorCode::INVALID_ARGUMENT);
    }
    let scratch = &mut scratch[..len];
    // SAFETY: `p` is non-NULL (it overlaps something), aligned and readable for `len`
    // values; `scratch` is our own buffer, disjoint from host memory.
    unsafe { ptr::copy_nonoverlapping(p, scratch.as_mut_ptr(), len) };
    Ok(scratch)
}

/// Writes `name` following specification 5.2.
///
/// # Safety
/// `buf` must be NULL or hold `maxlen` writable bytes; `reqlen` NULL or writable.
unsafe fn write_name(
    name: &str,
    buf: *mut c_char,
    maxlen: usize,
    reqlen: *mut usize,
) -> Result<(), ErrorCode> {
    if maxlen > 0 {
        if buf.is_null() {
            return Err(ErrorCode::NULL_POINTER);
        }
        let n = name.len().min(maxlen - 1);
        // SAFETY: `buf` holds `maxlen >= n + 1` writable bytes, disjoint from `name`.
        unsafe {
            ptr::copy_nonoverlapping(name.as_ptr().cast::<c_char>(), buf, n);
            *buf.add(n) = 0;
        }
    }
    if !reqlen.is_null() {
        // SAFETY: non-NULL and writable per the caller.
        unsafe { reqlen.write(name.len() + 1) };
    }
    Ok(())
}

fn index(name_idx: c_int, count: usize) -> Result<usize, ErrorCode> {
    usize::try_from(name_idx)
        .ok()
        .filter(|&i| i < count)
        .ok_or(ErrorCode::INDEX_OUT_OF_RANGE)
}

// ---------------------------------------------------------------------------------
// Model glue.
// ---------------------------------------------------------------------------------

#[doc(hidden)]
pub mod model {
    use super::*;

    /// Our own handle, checked.
    ///
    /// # Safety
    /// `h` must be NULL or a handle from `createModel` of a model of the same crate.
    unsafe fn boxed<'a, M: ExportModel>(h: EmbHandle) -> Result<&'a mut ModelBox<M>, ErrorCode> {
        if h.is_null() {
            return Err(ErrorCode::NULL_HANDLE);
        }
        // SAFETY: a non-NULL handle from `createModel` has a readable header.
        let ptr = unsafe { OwnedModel::<M>::check(h) }.map_err(|_| ErrorCode::INVALID_ARGUMENT)?;
        // SAFETY: checked to be a live box of `M`; calls on a handle do not overlap.
        Ok(unsafe { &mut *ptr.as_ptr() })
    }

    /// Runs `f` on the model unless poisoned; poisons on panic.
    ///
    /// # Safety
    /// As [`boxed`].
    unsafe fn run<M: ExportModel>(
        h: EmbHandle,
        f: impl FnOnce(&mut ModelBox<M>) -> Result<(), ErrorCode>,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        let b = match unsafe { boxed::<M>(h) } {
            Ok(b) => b,
            Err(e) => return e.get(),
        };
        if b.poisoned {
            return ErrorCode::POISONED.get();
        }
        let p: *mut ModelBox<M> = b;
        // SAFETY: `p` is the live box; the reference ends before we touch it again.
        match catch_unwind(AssertUnwindSafe(|| f(unsafe { &mut *p }))) {
            Ok(r) => code(r),
            Err(_) => {
                // SAFETY: the closure's borrow ended with the unwind.
                unsafe { (*p).poisoned = true };
                ErrorCode::PANIC.get()
            }
        }
    }

    /// `createModel`.
    pub fn create<M: ExportModel>() -> EmbHandle {
        guard(ptr::null_mut(), || match M::create() {
            Ok(m) => OwnedModel::new(m).into_raw(),
            Err(e) => {
                eprintln!("{}: createModel failed: {e}", <M as ExportModel>::ID);
                ptr::null_mut()
            }
        })
    }

    /// `freeModel`.
    ///
    /// # Safety
    /// `h` must be NULL or an unfreed handle from `createModel` of this model crate.
    pub unsafe fn free<M: ExportModel>(h: EmbHandle) {
        if h.is_null() {
            return;
        }
        // SAFETY: forwarded precondition; ownership passes to `OwnedModel`.
        match unsafe { OwnedModel::<M>::from_raw(h) } {
            Ok(m) => guard((), move || drop(m)),
            Err(e) => eprintln!("{}: freeModel: {e}; not freed", <M as ExportModel>::ID),
        }
    }

    /// `get*Count`.
    ///
    /// # Safety
    /// As [`free`], but the handle stays owned by the caller.
    pub unsafe fn count<M: ExportModel>(h: EmbHandle, which: fn(&Dims) -> usize) -> EmbSize {
        // SAFETY: forwarded precondition.
        match unsafe { boxed::<M>(h) } {
            Ok(b) => to_size(which(&b.dims)),
            Err(_) => 0,
        }
    }

    /// `getStateType`.
    ///
    /// # Safety
    /// C ABI contract: `is_algebraic` holds `nx` writable ints.
    pub unsafe fn state_type<M: ExportModel>(h: EmbHandle, is_algebraic: *mut c_int) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let out = output(is_algebraic, b.dims.states)?;
                b.model.state_types(out);
                Ok(())
            })
        }
    }

    /// `setParameter`.
    ///
    /// # Safety
    /// C ABI contract: `p` holds `np` readable doubles.
    pub unsafe fn set_parameter<M: ExportModel>(h: EmbHandle, p: *const f64) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let p = input(p, b.dims.parameters)?;
                b.model.set_parameters(p)
            })
        }
    }

    /// `getInitialInputs`.
    ///
    /// # Safety
    /// C ABI contract: `u0` holds `nu` writable doubles.
    pub unsafe fn initial_inputs<M: ExportModel>(h: EmbHandle, u0: *mut f64) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let u0 = output(u0, b.dims.inputs)?;
                b.model.initial_inputs(u0)
            })
        }
    }

    /// `getInitialState`.
    ///
    /// # Safety
    /// C ABI contract: `u` (`nu`), `y` (`ny`) readable, `x0` (`nx`) writable.
    pub unsafe fn initial_state<M: ExportModel>(
        h: EmbHandle,
        u: *const f64,
        y: *const f64,
        x0: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let d = b.dims;
                let outs = [(x0.cast_const(), d.states)];
                let scratch = scratch(b);
                let (su, sy) = scratch.split_at_mut(d.inputs);
                let u = input_apart(u, d.inputs, &outs, su)?;
                let y = input_apart(y, d.outputs, &outs, sy)?;
                let x0 = output(x0, d.states)?;
                b.model.initial_state(u, y, x0)
            })
        }
    }

    /// `getDerivatives`.
    ///
    /// # Safety
    /// C ABI contract: `x` (`nx`), `u` (`nu`) readable, `deriv` (`nx`) writable,
    /// `objective` NULL or writable.
    pub unsafe fn derivatives<M: ExportModel>(
        h: EmbHandle,
        x: *const f64,
        u: *const f64,
        deriv: *mut f64,
        objective: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let d = b.dims;
                let outs = [(deriv.cast_const(), d.states)];
                let scratch = scratch(b);
                let (sx, su) = scratch.split_at_mut(d.states);
                let x = input_apart(x, d.states, &outs, sx)?;
                let u = input_apart(u, d.inputs, &outs, su)?;
                let out = output(deriv, d.states)?;
                let obj = b.model.derivatives(x, u, out)?;
                if !objective.is_null() {
                    objective.write(obj);
                }
                Ok(())
            })
        }
    }

    /// `getOutputs` (the extension of `EMBOCON_Extensions.h`).
    ///
    /// # Safety
    /// C ABI contract: `x` (`nx`), `u` (`nu`) readable, `y` (`ny`) writable.
    pub unsafe fn outputs<M: crate::ModelOutputs>(
        h: EmbHandle,
        x: *const f64,
        u: *const f64,
        y: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let d = b.dims;
                let outs = [(y.cast_const(), d.outputs)];
                let scratch = scratch(b);
                let (sx, su) = scratch.split_at_mut(d.states);
                let x = input_apart(x, d.states, &outs, sx)?;
                let u = input_apart(u, d.inputs, &outs, su)?;
                let y = output(y, d.outputs)?;
                b.model.outputs(x, u, y)
            })
        }
    }

    /// The box's scratch buffer, detached from the borrow of `b` (it is a separate
    /// allocation that only this handle's calls use, one at a time).
    fn scratch<'a, M>(b: &ModelBox<M>) -> &'a mut [f64] {
        if b.scratch.is_null() {
            return &mut [];
        }
        // SAFETY: `scratch_len` doubles allocated in `OwnedModel::new`, used only by
        // the current call on this handle.
        unsafe { slice::from_raw_parts_mut(b.scratch, b.scratch_len) }
    }

    /// Which name `get*Name` asks for.
    #[derive(Clone, Copy)]
    pub enum Name {
        /// `getParameterName`.
        Parameter,
        /// `getStateName`.
        State,
        /// `getInputName`.
        Input,
        /// `getOutputName`.
        Output,
    }

    pub(crate) fn pick<'a, M: Model>(
        m: &'a M,
        dims: &Dims,
        which: Name,
        i: c_int,
    ) -> Result<&'a str, ErrorCode> {
        Ok(match which {
            Name::Parameter => m.parameter_name(index(i, dims.parameters)?),
            Name::State => m.state_name(index(i, dims.states)?),
            Name::Input => m.input_name(index(i, dims.inputs)?),
            Name::Output => m.output_name(index(i, dims.outputs)?),
        })
    }

    /// `get*Name`.
    ///
    /// # Safety
    /// C ABI contract: `buf` holds `maxlen` writable bytes, `reqlen` NULL or writable.
    pub unsafe fn name<M: ExportModel>(
        h: EmbHandle,
        which: Name,
        i: c_int,
        buf: *mut c_char,
        maxlen: usize,
        reqlen: *mut usize,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<M>(h, |b| {
                let name = pick(&b.model, &b.dims, which, i)?;
                write_name(name, buf, maxlen, reqlen)
            })
        }
    }
}

// ---------------------------------------------------------------------------------
// Optimizer and observer glue: one generic implementation over `Adopter`.
// ---------------------------------------------------------------------------------

/// What optimizers and observers have in common.
trait Adopter: Sized + 'static {
    type Model: SharedModel;
    type Context: 'static;
    const CREATE: &'static str;
    fn new(model: OwnedModel<Self::Model>) -> Result<Self, ErrorCode>;
    fn model(&self) -> &Self::Model;
    fn parameter_count(&self) -> usize;
    fn init_context(&mut self) -> Result<Self::Context, ErrorCode>;
    fn clone_context(&mut self, c: &Self::Context) -> Result<Self::Context, ErrorCode>;
    fn set_model_parameters(
        &mut self,
        c: &mut Self::Context,
        p: &[f64],
        f: Option<&[i32]>,
    ) -> Result<(), ErrorCode>;
    fn set_uncertainty(&mut self, u: Uncertainty<'_>) -> Result<(), ErrorCode>;
    fn set_parameters(&mut self, c: &mut Self::Context, p: &[f64]) -> Result<(), ErrorCode>;
    fn step_details(&self, c: &Self::Context, d: StepDetails<'_>) -> Result<usize, ErrorCode>;
    fn parameter_name(&self, i: usize) -> &str;
}

macro_rules! adopter {
    ($wrapper:ident, $trait:ident, $create:literal) => {
        /// The SDK's view of a plugin; `#[repr(transparent)]` over it.
        #[doc(hidden)]
        #[repr(transparent)]
        pub struct $wrapper<T>(T);

        impl<T: $trait> Adopter for $wrapper<T> {
            type Model = T::Model;
            type Context = T::Context;
            const CREATE: &'static str = $create;
            fn new(model: OwnedModel<T::Model>) -> Result<Self, ErrorCode> {
                T::new(model).map($wrapper)
            }
            fn model(&self) -> &T::Model {
                self.0.model()
            }
            fn parameter_count(&self) -> usize {
                self.0.parameter_count()
            }
            fn init_context(&mut self) -> Result<T::Context, ErrorCode> {
                self.0.init_context()
            }
            fn clone_context(&mut self, c: &T::Context) -> Result<T::Context, ErrorCode> {
                self.0.clone_context(c)
            }
            fn set_model_parameters(
                &mut self,
                c: &mut T::Context,
                p: &[f64],
                f: Option<&[i32]>,
            ) -> Result<(), ErrorCode> {
                self.0.set_model_parameters(c, p, f)
            }
            fn set_uncertainty(&mut self, u: Uncertainty<'_>) -> Result<(), ErrorCode> {
                self.0.set_model_parameter_uncertainty(u)
            }
            fn set_parameters(&mut self, c: &mut T::Context, p: &[f64]) -> Result<(), ErrorCode> {
                self.0.set_parameters(c, p)
            }
            fn step_details(&self, c: &T::Context, d: StepDetails<'_>) -> Result<usize, ErrorCode> {
                self.0.step_details(c, d)
            }
            fn parameter_name(&self, i: usize) -> &str {
                self.0.parameter_name(i)
            }
        }
    };
}

adopter!(AsOptimizer, Optimizer, "createOptimizer");
adopter!(AsObserver, Observer, "createObserver");

/// The handle of an optimizer or observer.
struct PluginBox<A> {
    poisoned: bool,
    dims: Dims,
    n_par: usize,
    /// Copies of inputs that overlap outputs: `nu`, `ny`, `nx` doubles.
    scratch_u: Vec<f64>,
    scratch_y: Vec<f64>,
    scratch_x: Vec<f64>,
    inner: A,
}

mod adopter {
    use super::*;

    /// # Safety
    /// `h` must be NULL or a live handle of this plugin type.
    unsafe fn boxed<'a, A>(h: EmbHandle) -> Result<&'a mut PluginBox<A>, ErrorCode> {
        if h.is_null() {
            return Err(ErrorCode::NULL_HANDLE);
        }
        // SAFETY: a live handle of this type; calls on one handle do not overlap.
        Ok(unsafe { &mut *h.cast::<PluginBox<A>>() })
    }

    /// # Safety
    /// `c` must be NULL or a live context of this plugin type.
    unsafe fn context<'a, C>(c: EmbHandle) -> Result<&'a mut C, ErrorCode> {
        if c.is_null() {
            return Err(ErrorCode::NULL_HANDLE);
        }
        // SAFETY: a live context of this type, not used elsewhere during the call.
        Ok(unsafe { &mut *c.cast::<C>() })
    }

    /// Runs `f` on the plugin unless poisoned; poisons on panic.
    ///
    /// # Safety
    /// `h` must be NULL or a live handle of this plugin type.
    pub(super) unsafe fn run<A>(
        h: EmbHandle,
        f: impl FnOnce(&mut PluginBox<A>) -> Result<(), ErrorCode>,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        let b = match unsafe { boxed::<A>(h) } {
            Ok(b) => b,
            Err(e) => return e.get(),
        };
        if b.poisoned {
            return ErrorCode::POISONED.get();
        }
        let p: *mut PluginBox<A> = b;
        // SAFETY: `p` is the live box; the reference ends before we touch it again.
        match catch_unwind(AssertUnwindSafe(|| f(unsafe { &mut *p }))) {
            Ok(r) => code(r),
            Err(_) => {
                // SAFETY: the closure's borrow ended with the unwind.
                unsafe { (*p).poisoned = true };
                ErrorCode::PANIC.get()
            }
        }
    }

    /// Like [`run`] with a context as well.
    ///
    /// # Safety
    /// `h`, `c`: NULL or live handles of this plugin type.
    pub(super) unsafe fn run_ctx<A: Adopter>(
        h: EmbHandle,
        c: EmbHandle,
        f: impl FnOnce(&mut PluginBox<A>, &mut A::Context) -> Result<(), ErrorCode>,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<A>(h, |b| {
                let ctx = context::<A::Context>(c)?;
                f(b, ctx)
            })
        }
    }

    pub(super) fn create<A: Adopter>(model: EmbHandle) -> EmbHandle {
        guard(ptr::null_mut(), || {
            // SAFETY: the C ABI hands us a model handle that is ours from now on;
            // `check` rejects NULL and foreign handles before anything else is read.
            let owned = match unsafe { OwnedModel::<A::Model>::from_raw(model) } {
                Ok(m) => m,
                Err(e) => {
                    eprintln!(
                        "{} ({}): {e}; it needs a handle from createModel of `{}`",
                        A::CREATE,
                        type_name::<A>(),
                        <A::Model as SharedModel>::ID
                    );
                    return ptr::null_mut();
                }
            };
            let dims = owned.dims();
            match A::new(owned) {
                Ok(inner) => {
                    let n_par = inner.parameter_count();
                    Box::into_raw(Box::new(PluginBox {
                        poisoned: false,
                        dims,
                        n_par,
                        scratch_u: vec![0.0; dims.inputs],
                        scratch_y: vec![0.0; dims.outputs],
                        scratch_x: vec![0.0; dims.states],
                        inner,
                    }))
                    .cast::<c_void>()
                }
                Err(e) => {
                    eprintln!("{} ({}) failed: {e}", A::CREATE, type_name::<A>());
                    ptr::null_mut()
                }
            }
        })
    }

    /// # Safety
    /// `h`: NULL or an unfreed handle of this plugin type.
    pub(super) unsafe fn free<A>(h: EmbHandle) {
        if h.is_null() {
            return;
        }
        // SAFETY: made by `Box::into_raw` in `create`; freed once per the C contract.
        let b = unsafe { Box::from_raw(h.cast::<PluginBox<A>>()) };
        guard((), move || drop(b));
    }

    /// # Safety
    /// `h`: NULL or a live handle of this plugin type.
    pub(super) unsafe fn init_context<A: Adopter>(h: EmbHandle) -> EmbHandle {
        let mut out = ptr::null_mut();
        // SAFETY: forwarded precondition.
        unsafe {
            run::<A>(h, |b| {
                let c = b.inner.init_context()?;
                out = Box::into_raw(Box::new(c)).cast::<c_void>();
                Ok(())
            })
        };
        out
    }

    /// # Safety
    /// `h`, `src`: NULL or live handles of this plugin type.
    pub(super) unsafe fn clone_context<A: Adopter>(h: EmbHandle, src: EmbHandle) -> EmbHandle {
        let mut out = ptr::null_mut();
        // SAFETY: forwarded precondition.
        unsafe {
            run_ctx::<A>(h, src, |b, c| {
                let c = b.inner.clone_context(c)?;
                out = Box::into_raw(Box::new(c)).cast::<c_void>();
                Ok(())
            })
        };
        out
    }

    /// # Safety
    /// `c`: NULL or an unfreed context of this plugin type.
    pub(super) unsafe fn free_context<A: Adopter>(c: EmbHandle) {
        if c.is_null() {
            return;
        }
        // SAFETY: made by `Box::into_raw` in `init_context`/`clone_context`.
        let c = unsafe { Box::from_raw(c.cast::<A::Context>()) };
        guard((), move || drop(c));
    }

    /// # Safety
    /// `h`: NULL or a live handle of this plugin type.
    pub(super) unsafe fn count<A>(h: EmbHandle, which: impl Fn(&PluginBox<A>) -> usize) -> EmbSize {
        // SAFETY: forwarded precondition.
        match unsafe { boxed::<A>(h) } {
            Ok(b) => to_size(which(b)),
            Err(_) => 0,
        }
    }

    /// # Safety
    /// C ABI contract.
    pub(super) unsafe fn state_type<A: Adopter>(h: EmbHandle, out: *mut c_int) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<A>(h, |b| {
                let out = output(out, b.dims.states)?;
                b.inner.model().state_types(out);
                Ok(())
            })
        }
    }

    /// # Safety
    /// C ABI contract: `p` (`np`) readable, `p_flag` NULL or `np` readable.
    pub(super) unsafe fn set_model_parameter<A: Adopter>(
        h: EmbHandle,
        c: EmbHandle,
        p: *const f64,
        p_flag: *const c_int,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run_ctx::<A>(h, c, |b, ctx| {
                let p = input(p, b.dims.parameters)?;
                let f = input_opt(p_flag, b.dims.parameters)?;
                b.inner.set_model_parameters(ctx, p, f)
            })
        }
    }

    /// # Safety
    /// C ABI contract: `unc` (`np`) readable; `lower`, `upper` (`np`) and `cov`
    /// (`np*np`) NULL or readable.
    pub(super) unsafe fn set_uncertainty<A: Adopter>(
        h: EmbHandle,
        unc: *const c_int,
        lower: *const f64,
        upper: *const f64,
        cov: *const f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<A>(h, |b| {
                let np = b.dims.parameters;
                let ncov = np.checked_mul(np).ok_or(ErrorCode::INVALID_ARGUMENT)?;
                let u = Uncertainty {
                    kinds: input(unc, np)?,
                    lower: input_opt(lower, np)?,
                    upper: input_opt(upper, np)?,
                    covariance: input_opt(cov, ncov)?,
                };
                b.inner.set_uncertainty(u)
            })
        }
    }

    /// # Safety
    /// C ABI contract: `p` holds the intrinsic parameter count of readable doubles.
    pub(super) unsafe fn set_parameter<A: Adopter>(
        h: EmbHandle,
        c: EmbHandle,
        p: *const f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run_ctx::<A>(h, c, |b, ctx| {
                let p = input(p, b.n_par)?;
                b.inner.set_parameters(ctx, p)
            })
        }
    }

    /// # Safety
    /// C ABI contract: `act` writable; `u`, `y`, `x` NULL or `rows*n` writable.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn step_details<A: Adopter>(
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
            run_ctx::<A>(h, c, |b, ctx| {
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
                avail = b.inner.step_details(ctx, details)?;
                Ok(())
            })
        };
        // SAFETY: checked non-NULL; writable per the C contract; the slices are gone.
        unsafe { act.write(if rc == 0 { to_size(avail) } else { 0 }) };
        rc
    }

    /// Which name `get*Name` asks for.
    #[derive(Clone, Copy)]
    pub enum Name {
        /// A model name.
        Model(model::Name),
        /// `get*ParameterName` of the intrinsic parameters.
        Parameter,
    }

    /// # Safety
    /// C ABI contract: `buf` holds `maxlen` writable bytes, `reqlen` NULL or writable.
    pub(super) unsafe fn name<A: Adopter>(
        h: EmbHandle,
        which: Name,
        i: c_int,
        buf: *mut c_char,
        maxlen: usize,
        reqlen: *mut usize,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<A>(h, |b| {
                let name = match which {
                    Name::Model(w) => model::pick(b.inner.model(), &b.dims, w, i)?,
                    Name::Parameter => b.inner.parameter_name(index(i, b.n_par)?),
                };
                write_name(name, buf, maxlen, reqlen)
            })
        }
    }
}

macro_rules! adopter_glue {
    ($module:ident, $trait:ident, $wrapper:ident, $($extra:item),* $(,)?) => {
        #[doc(hidden)]
        pub mod $module {
            use super::adopter::{self, Name};
            use super::*;

            type W<T> = $wrapper<T>;

            /// `create*`.
            pub fn create<T: $trait>(model: EmbHandle) -> EmbHandle {
                adopter::create::<W<T>>(model)
            }
            /// `free*`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn free<T: $trait>(h: EmbHandle) {
                // SAFETY: forwarded precondition.
                unsafe { adopter::free::<W<T>>(h) }
            }
            /// `init*Context`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn init_context<T: $trait>(h: EmbHandle) -> EmbHandle {
                // SAFETY: forwarded precondition.
                unsafe { adopter::init_context::<W<T>>(h) }
            }
            /// `clone*Context`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn clone_context<T: $trait>(h: EmbHandle, c: EmbHandle) -> EmbHandle {
                // SAFETY: forwarded precondition.
                unsafe { adopter::clone_context::<W<T>>(h, c) }
            }
            /// `free*Context`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn free_context<T: $trait>(_h: EmbHandle, c: EmbHandle) {
                // SAFETY: forwarded precondition.
                unsafe { adopter::free_context::<W<T>>(c) }
            }
            /// `get*Model*Count`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn model_count<T: $trait>(h: EmbHandle, which: fn(&Dims) -> usize) -> EmbSize {
                // SAFETY: forwarded precondition.
                unsafe { adopter::count::<W<T>>(h, |b| which(&b.dims)) }
            }
            /// `get*ParameterCount`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn parameter_count<T: $trait>(h: EmbHandle) -> EmbSize {
                // SAFETY: forwarded precondition.
                unsafe { adopter::count::<W<T>>(h, |b| b.n_par) }
            }
            /// `get*ModelStateType`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn state_type<T: $trait>(h: EmbHandle, out: *mut c_int) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::state_type::<W<T>>(h, out) }
            }
            /// `set*ModelParameter`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn set_model_parameter<T: $trait>(
                h: EmbHandle,
                c: EmbHandle,
                p: *const f64,
                f: *const c_int,
            ) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::set_model_parameter::<W<T>>(h, c, p, f) }
            }
            /// `set*ModelParameterUncertainty`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn set_uncertainty<T: $trait>(
                h: EmbHandle,
                unc: *const c_int,
                lower: *const f64,
                upper: *const f64,
                cov: *const f64,
            ) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::set_uncertainty::<W<T>>(h, unc, lower, upper, cov) }
            }
            /// `set*Parameter`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn set_parameter<T: $trait>(h: EmbHandle, c: EmbHandle, p: *const f64) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::set_parameter::<W<T>>(h, c, p) }
            }
            /// `get*StepDetails`.
            ///
            /// # Safety
            /// C ABI contract.
            #[allow(clippy::too_many_arguments)]
            pub unsafe fn step_details<T: $trait>(
                h: EmbHandle,
                c: EmbHandle,
                rows: EmbSize,
                act: *mut EmbSize,
                u: *mut f64,
                y: *mut f64,
                x: *mut f64,
            ) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::step_details::<W<T>>(h, c, rows, act, u, y, x) }
            }
            /// `get*Model*Name`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn model_name<T: $trait>(
                h: EmbHandle,
                which: model::Name,
                i: c_int,
                buf: *mut c_char,
                maxlen: usize,
                reqlen: *mut usize,
            ) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::name::<W<T>>(h, Name::Model(which), i, buf, maxlen, reqlen) }
            }
            /// `get*ParameterName`.
            ///
            /// # Safety
            /// C ABI contract.
            pub unsafe fn parameter_name<T: $trait>(
                h: EmbHandle,
                i: c_int,
                buf: *mut c_char,
                maxlen: usize,
                reqlen: *mut usize,
            ) -> c_int {
                // SAFETY: forwarded precondition.
                unsafe { adopter::name::<W<T>>(h, Name::Parameter, i, buf, maxlen, reqlen) }
            }

            $($extra)*
        }
    };
}

adopter_glue!(
    optimizer,
    Optimizer,
    AsOptimizer,
    /// `getOptParameterDefaults` (`EMBOCON_Extensions.h`).
    ///
    /// # Safety
    /// C ABI contract: `p` holds the intrinsic parameter count of writable doubles.
    pub unsafe fn parameter_defaults<T: Optimizer + crate::ParameterDefaults>(
        h: EmbHandle,
        p: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            adopter::run::<W<T>>(h, |b| {
                let p = output(p, b.n_par)?;
                b.inner.0.parameter_defaults(p);
                Ok(())
            })
        }
    },
    /// `makeOptStep`.
    ///
    /// # Safety
    /// C ABI contract: `x` (`nx`), `uprev` (`nu`) readable, `ucur` (`nu`) writable; they
    /// may overlap.
    pub unsafe fn step<T: Optimizer>(
        h: EmbHandle,
        c: EmbHandle,
        x: *const f64,
        uprev: *const f64,
        ucur: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            adopter::run_ctx::<W<T>>(h, c, |b, ctx| {
                let d = b.dims;
                let outs = [(ucur.cast_const(), d.inputs)];
                let x = input_apart(x, d.states, &outs, &mut b.scratch_x)?;
                let uprev = input_apart(uprev, d.inputs, &outs, &mut b.scratch_u)?;
                let ucur = output(ucur, d.inputs)?;
                b.inner.0.step(ctx, x, uprev, ucur)
            })
        }
    }
);
adopter_glue!(
    observer,
    Observer,
    AsObserver,
    /// `getObsParameterDefaults` (`EMBOCON_Extensions.h`).
    ///
    /// # Safety
    /// C ABI contract: `p` holds the intrinsic parameter count of writable doubles.
    pub unsafe fn parameter_defaults<T: Observer + crate::ParameterDefaults>(
        h: EmbHandle,
        p: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            adopter::run::<W<T>>(h, |b| {
                let p = output(p, b.n_par)?;
                b.inner.0.parameter_defaults(p);
                Ok(())
            })
        }
    },
    /// `makeObsStep`.
    ///
    /// # Safety
    /// C ABI contract: `u` (`nu`), `y` (`ny`), `xprev` (`nx`) readable, `xcur` (`nx`)
    /// writable; they may overlap.
    pub unsafe fn step<T: Observer>(
        h: EmbHandle,
        c: EmbHandle,
        u: *const f64,
        y: *const f64,
        xprev: *const f64,
        xcur: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            adopter::run_ctx::<W<T>>(h, c, |b, ctx| {
                let d = b.dims;
                let outs = [(xcur.cast_const(), d.states)];
                let u = input_apart(u, d.inputs, &outs, &mut b.scratch_u)?;
                let y = input_apart(y, d.outputs, &outs, &mut b.scratch_y)?;
                let xprev = input_apart(xprev, d.states, &outs, &mut b.scratch_x)?;
                let xcur = output(xcur, d.states)?;
                b.inner.0.step(ctx, u, y, xprev, xcur)
            })
        }
    }
);

// ---------------------------------------------------------------------------------
// Simulation glue.
// ---------------------------------------------------------------------------------

struct SimBox<S> {
    poisoned: bool,
    dims: SimDims,
    scratch_u: Vec<f64>,
    inner: S,
}

#[doc(hidden)]
pub mod simulation {
    use super::*;

    /// # Safety
    /// `h`: NULL or a live handle of this simulation type.
    unsafe fn run<S: Simulation>(
        h: EmbHandle,
        f: impl FnOnce(&mut SimBox<S>) -> Result<(), ErrorCode>,
    ) -> c_int {
        if h.is_null() {
            return ErrorCode::NULL_HANDLE.get();
        }
        let p = h.cast::<SimBox<S>>();
        // SAFETY: a live handle of this type; calls on one handle do not overlap.
        if unsafe { (*p).poisoned } {
            return ErrorCode::POISONED.get();
        }
        // SAFETY: as above; the reference ends before we touch `p` again.
        match catch_unwind(AssertUnwindSafe(|| f(unsafe { &mut *p }))) {
            Ok(r) => code(r),
            Err(_) => {
                // SAFETY: the closure's borrow ended with the unwind.
                unsafe { (*p).poisoned = true };
                ErrorCode::PANIC.get()
            }
        }
    }

    /// `createSimApp`: NULL if the simulation's `create` failed (it prints why) or
    /// panicked.
    pub fn create<S: Simulation>() -> EmbHandle {
        guard(ptr::null_mut(), || match S::create() {
            Ok(inner) => {
                let dims = inner.dims();
                Box::into_raw(Box::new(SimBox {
                    poisoned: false,
                    dims,
                    scratch_u: vec![0.0; dims.inputs],
                    inner,
                }))
                .cast::<c_void>()
            }
            Err(_) => ptr::null_mut(),
        })
    }

    /// `freeSimApp`.
    ///
    /// # Safety
    /// C ABI contract.
    pub unsafe fn free<S: Simulation>(h: EmbHandle) {
        if h.is_null() {
            return;
        }
        // SAFETY: made by `Box::into_raw` in `create`; freed once per the C contract.
        let b = unsafe { Box::from_raw(h.cast::<SimBox<S>>()) };
        guard((), move || drop(b));
    }

    /// `initSimApp`.
    ///
    /// # Safety
    /// C ABI contract.
    pub unsafe fn init<S: Simulation>(h: EmbHandle) {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<S>(h, |b| {
                b.inner.init();
                Ok(())
            })
        };
    }

    /// `makeSimStep`.
    ///
    /// # Safety
    /// C ABI contract: `u` (`nu`) readable, `meas` (`ny`) and `p` (`np`) writable.
    pub unsafe fn step<S: Simulation>(
        h: EmbHandle,
        u: *const f64,
        meas: *mut f64,
        p: *mut f64,
    ) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<S>(h, |b| {
                let d = b.dims;
                if overlaps(meas, d.measurements, p, d.parameters) {
                    return Err(ErrorCode::INVALID_ARGUMENT);
                }
                let outs = [
                    (meas.cast_const(), d.measurements),
                    (p.cast_const(), d.parameters),
                ];
                let u = input_apart(u, d.inputs, &outs, &mut b.scratch_u)?;
                let meas = output(meas, d.measurements)?;
                let p = output(p, d.parameters)?;
                b.inner.step(u, meas, p)
            })
        }
    }

    /// `getSimParameterCount` / `getSimStateCount`.
    ///
    /// # Safety
    /// C ABI contract.
    pub unsafe fn count<S: Simulation>(h: EmbHandle, which: fn(&SimDims) -> usize) -> EmbSize {
        if h.is_null() {
            return 0;
        }
        // SAFETY: a live handle of this type.
        let b = unsafe { &*h.cast::<SimBox<S>>() };
        to_size(which(&b.dims))
    }

    /// `getTrueStates`.
    ///
    /// # Safety
    /// C ABI contract: `x` holds `getSimStateCount` writable doubles.
    pub unsafe fn true_states<S: Simulation>(h: EmbHandle, x: *mut f64) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe { run::<S>(h, |b| b.inner.true_states(output(x, b.dims.states)?)) }
    }

    /// `getTrueParameters`.
    ///
    /// # Safety
    /// C ABI contract: `p` holds `getSimParameterCount` writable doubles.
    pub unsafe fn true_parameters<S: Simulation>(h: EmbHandle, p: *mut f64) -> c_int {
        // SAFETY: forwarded precondition.
        unsafe {
            run::<S>(h, |b| {
                b.inner.true_parameters(output(p, b.dims.parameters)?)
            })
        }
    }
}

// ---------------------------------------------------------------------------------
// The export macros.
// ---------------------------------------------------------------------------------

/// Exports the 15 C functions of the Model interface for an [`ExportModel`] type (every
/// [`SharedModel`] is one).
///
/// Use it once, at the root of a `cdylib` crate: `embocon_sdk::export_model!(MyModel);`.
/// The functions are `#[no_mangle] pub unsafe extern "C"` items named exactly as in the
/// specification (`createModel`, `freeModel`, `getParameterCount`, ...).
///
/// [`ExportModel`]: crate::ExportModel
/// [`SharedModel`]: crate::SharedModel
#[macro_export]
macro_rules! export_model {
    ($ty:ty) => {
        $crate::__export_model_count!($ty, getParameterCount, parameters);
        $crate::__export_model_count!($ty, getStateCount, states);
        $crate::__export_model_count!($ty, getInputCount, inputs);
        $crate::__export_model_count!($ty, getOutputCount, outputs);
        $crate::__export_name!(model, $ty, getParameterName, Parameter);
        $crate::__export_name!(model, $ty, getStateName, State);
        $crate::__export_name!(model, $ty, getInputName, Input);
        $crate::__export_name!(model, $ty, getOutputName, Output);

        /// `createModel` (EMBOCON Model interface), generated by `export_model!`.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub extern "C" fn createModel() -> $crate::ffi::EmbHandle {
            $crate::ffi::model::create::<$ty>()
        }

        /// `freeModel` (EMBOCON Model interface), generated by `export_model!`.
        ///
        /// # Safety
        /// `model` must be NULL or an unfreed handle from `createModel`.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn freeModel(model: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::free::<$ty>(model) }
        }

        /// `getStateType` (EMBOCON Model interface), generated by `export_model!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Model interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getStateType(
            model: $crate::ffi::EmbHandle,
            is_algebraic: *mut ::std::ffi::c_int,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::state_type::<$ty>(model, is_algebraic) }
        }

        /// `setParameter` (EMBOCON Model interface), generated by `export_model!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Model interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn setParameter(
            model: $crate::ffi::EmbHandle,
            p: *const f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::set_parameter::<$ty>(model, p) }
        }

        /// `getInitialInputs` (EMBOCON Model interface), generated by `export_model!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Model interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getInitialInputs(
            model: $crate::ffi::EmbHandle,
            u0: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::initial_inputs::<$ty>(model, u0) }
        }

        /// `getInitialState` (EMBOCON Model interface), generated by `export_model!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Model interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getInitialState(
            model: $crate::ffi::EmbHandle,
            u: *const f64,
            y: *const f64,
            x0: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::initial_state::<$ty>(model, u, y, x0) }
        }

        /// `getDerivatives` (EMBOCON Model interface), generated by `export_model!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON Model interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getDerivatives(
            model: $crate::ffi::EmbHandle,
            x: *const f64,
            u: *const f64,
            deriv_resid: *mut f64,
            objective: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::derivatives::<$ty>(model, x, u, deriv_resid, objective) }
        }
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __export_model_count {
    ($ty:ty, $name:ident, $field:ident) => {
        #[doc = concat!("`", stringify!($name), "` (EMBOCON Model interface), generated by `export_model!`.")]
        ///
        /// # Safety
        /// `model` must be NULL or a live handle from `createModel`.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $name(model: $crate::ffi::EmbHandle) -> $crate::ffi::EmbSize {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::count::<$ty>(model, |d| d.$field) }
        }
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __export_name {
    (model, $ty:ty, $name:ident, $which:ident) => {
        #[doc = concat!("`", stringify!($name), "` (EMBOCON Model interface), generated by `export_model!`.")]
        ///
        /// # Safety
        /// C ABI contract: `name` holds `maxlen` writable bytes, `reqlen` is NULL or writable.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $name(
            model: $crate::ffi::EmbHandle,
            name_idx: ::std::ffi::c_int,
            name: *mut ::std::ffi::c_char,
            maxlen: usize,
            reqlen: *mut usize,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe {
                $crate::ffi::model::name::<$ty>(
                    model,
                    $crate::ffi::model::Name::$which,
                    name_idx,
                    name,
                    maxlen,
                    reqlen,
                )
            }
        }
    };
    ($module:ident, $ty:ty, $name:ident, Model $which:ident) => {
        #[doc = concat!("`", stringify!($name), "` (EMBOCON interface), generated by `embocon_sdk`; passes through to the model.")]
        ///
        /// # Safety
        /// C ABI contract: `name` holds `maxlen` writable bytes, `reqlen` is NULL or writable.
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
                $crate::ffi::$module::model_name::<$ty>(
                    handle,
                    $crate::ffi::model::Name::$which,
                    name_idx,
                    name,
                    maxlen,
                    reqlen,
                )
            }
        }
    };
    ($module:ident, $ty:ty, $name:ident, Intrinsic) => {
        #[doc = concat!("`", stringify!($name), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract: `name` holds `maxlen` writable bytes, `reqlen` is NULL or writable.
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
            unsafe { $crate::ffi::$module::parameter_name::<$ty>(handle, name_idx, name, maxlen, reqlen) }
        }
    };
}

/// The 19 functions optimizers and observers share, under their interface's names.
#[doc(hidden)]
#[macro_export]
macro_rules! __export_adopter {
    (
        $module:ident, $ty:ty,
        $create:ident, $free:ident, $init:ident, $clone:ident, $free_ctx:ident,
        $np:ident, $nx:ident, $nu:ident, $ny:ident, $state_type:ident,
        $set_model:ident, $set_unc:ident, $npar:ident, $set_par:ident, $details:ident,
        $pname:ident, $xname:ident, $uname:ident, $yname:ident, $parname:ident
    ) => {
        #[doc = concat!("`", stringify!($create), "` (EMBOCON interface), generated by `embocon_sdk`. Takes ownership of `model`.")]
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub extern "C" fn $create(model: $crate::ffi::EmbHandle) -> $crate::ffi::EmbHandle {
            $crate::ffi::$module::create::<$ty>(model)
        }

        #[doc = concat!("`", stringify!($free), "` (EMBOCON interface), generated by `embocon_sdk`; frees its model too.")]
        ///
        /// # Safety
        /// The handle must be NULL or unfreed, from the matching create function.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $free(handle: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::free::<$ty>(handle) }
        }

        #[doc = concat!("`", stringify!($init), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $init(handle: $crate::ffi::EmbHandle) -> $crate::ffi::EmbHandle {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::init_context::<$ty>(handle) }
        }

        #[doc = concat!("`", stringify!($clone), "` (EMBOCON interface), generated by `embocon_sdk`: a deep copy.")]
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
            unsafe { $crate::ffi::$module::clone_context::<$ty>(handle, source) }
        }

        #[doc = concat!("`", stringify!($free_ctx), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// The context must be NULL or unfreed, from this plugin.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $free_ctx(handle: $crate::ffi::EmbHandle, context: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::free_context::<$ty>(handle, context) }
        }

        $crate::__export_adopter!(@count $module, $ty, $np, parameters);
        $crate::__export_adopter!(@count $module, $ty, $nx, states);
        $crate::__export_adopter!(@count $module, $ty, $nu, inputs);
        $crate::__export_adopter!(@count $module, $ty, $ny, outputs);

        #[doc = concat!("`", stringify!($state_type), "` (EMBOCON interface), generated by `embocon_sdk`.")]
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
            unsafe { $crate::ffi::$module::state_type::<$ty>(handle, is_algebraic) }
        }

        #[doc = concat!("`", stringify!($set_model), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $set_model(
            handle: $crate::ffi::EmbHandle,
            context: $crate::ffi::EmbHandle,
            p: *const f64,
            p_flag: *const ::std::ffi::c_int,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::set_model_parameter::<$ty>(handle, context, p, p_flag) }
        }

        #[doc = concat!("`", stringify!($set_unc), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $set_unc(
            handle: $crate::ffi::EmbHandle,
            unc_type: *const ::std::ffi::c_int,
            lower: *const f64,
            upper: *const f64,
            cov: *const f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::set_uncertainty::<$ty>(handle, unc_type, lower, upper, cov) }
        }

        #[doc = concat!("`", stringify!($npar), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// The handle must be NULL or live.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $npar(handle: $crate::ffi::EmbHandle) -> $crate::ffi::EmbSize {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::parameter_count::<$ty>(handle) }
        }

        #[doc = concat!("`", stringify!($set_par), "` (EMBOCON interface), generated by `embocon_sdk`.")]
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
            unsafe { $crate::ffi::$module::set_parameter::<$ty>(handle, context, p) }
        }

        #[doc = concat!("`", stringify!($details), "` (EMBOCON interface), generated by `embocon_sdk`.")]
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
            unsafe { $crate::ffi::$module::step_details::<$ty>(handle, context, horizon, act_hor, u, y, x) }
        }

        $crate::__export_name!($module, $ty, $pname, Model Parameter);
        $crate::__export_name!($module, $ty, $xname, Model State);
        $crate::__export_name!($module, $ty, $uname, Model Input);
        $crate::__export_name!($module, $ty, $yname, Model Output);
        $crate::__export_name!($module, $ty, $parname, Intrinsic);
    };
    (@count $module:ident, $ty:ty, $name:ident, $field:ident) => {
        #[doc = concat!("`", stringify!($name), "` (EMBOCON interface), generated by `embocon_sdk`.")]
        ///
        /// # Safety
        /// The handle must be NULL or live.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn $name(handle: $crate::ffi::EmbHandle) -> $crate::ffi::EmbSize {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::$module::model_count::<$ty>(handle, |d| d.$field) }
        }
    };
}

/// Exports `getOptParameterDefaults(opt, p)` (`EMBOCON_Extensions.h`, outside the
/// specification) for an [`Optimizer`] that is also [`ParameterDefaults`], beside
/// [`export_optimizer!`](crate::export_optimizer) in the same library.
///
/// [`Optimizer`]: crate::Optimizer
/// [`ParameterDefaults`]: crate::ParameterDefaults
#[macro_export]
macro_rules! export_optimizer_defaults {
    ($ty:ty) => {
        /// `getOptParameterDefaults` (`EMBOCON_Extensions.h`), generated by
        /// `export_optimizer_defaults!`.
        ///
        /// # Safety
        /// The handle must be NULL or live; `p` holds the intrinsic parameter count.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getOptParameterDefaults(
            handle: $crate::ffi::EmbHandle,
            p: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::optimizer::parameter_defaults::<$ty>(handle, p) }
        }
    };
}

/// Exports `getObsParameterDefaults(obs, p)` (`EMBOCON_Extensions.h`) for an
/// [`Observer`] that is also [`ParameterDefaults`], beside
/// [`export_observer!`](crate::export_observer).
///
/// [`Observer`]: crate::Observer
/// [`ParameterDefaults`]: crate::ParameterDefaults
#[macro_export]
macro_rules! export_observer_defaults {
    ($ty:ty) => {
        /// `getObsParameterDefaults` (`EMBOCON_Extensions.h`), generated by
        /// `export_observer_defaults!`.
        ///
        /// # Safety
        /// The handle must be NULL or live; `p` holds the intrinsic parameter count.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getObsParameterDefaults(
            handle: $crate::ffi::EmbHandle,
            p: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::observer::parameter_defaults::<$ty>(handle, p) }
        }
    };
}

/// Exports `getOutputs(model, x, u, y)`, the measurement extension of
/// `EMBOCON_Extensions.h` (outside the specification), for a [`ModelOutputs`] type whose
/// Model functions [`export_model!`](crate::export_model) exports in the same library.
///
/// [`ModelOutputs`]: crate::ModelOutputs
#[macro_export]
macro_rules! export_outputs {
    ($ty:ty) => {
        /// `getOutputs` (`EMBOCON_Extensions.h`), generated by `export_outputs!`.
        ///
        /// # Safety
        /// `model` from this library's `createModel`; `x` (`nx`), `u` (`nu`) readable,
        /// `y` (`ny`) writable.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getOutputs(
            model: $crate::ffi::EmbHandle,
            x: *const f64,
            u: *const f64,
            y: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::model::outputs::<$ty>(model, x, u, y) }
        }
    };
}

/// Exports the 21 C functions of the Optimizer interface for an [`Optimizer`] type.
///
/// `createOptimizer(model)` adopts `model` (see [`OwnedModel`]); `freeOptimizer` frees
/// it. Use once at the root of a `cdylib` crate.
///
/// [`Optimizer`]: crate::Optimizer
#[macro_export]
macro_rules! export_optimizer {
    ($ty:ty) => {
        $crate::__export_adopter!(
            optimizer,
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
            getOptParameterName
        );

        /// `makeOptStep` (EMBOCON Optimizer interface), generated by `export_optimizer!`.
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
            unsafe { $crate::ffi::optimizer::step::<$ty>(optim, context, xcur, uprev, ucur) }
        }
    };
}

/// Exports the 21 C functions of the Observer interface for an [`Observer`] type.
///
/// `createObserver(model)` adopts `model` (see [`OwnedModel`]); `freeObserver` frees
/// it. Use once at the root of a `cdylib` crate.
///
/// [`Observer`]: crate::Observer
#[macro_export]
macro_rules! export_observer {
    ($ty:ty) => {
        $crate::__export_adopter!(
            observer,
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
            getObsParameterName
        );

        /// `makeObsStep` (EMBOCON Observer interface), generated by `export_observer!`.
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
            unsafe { $crate::ffi::observer::step::<$ty>(obs, context, ucur, ycur, xprev, xcur) }
        }
    };
}

/// Exports the 8 C functions of the SimulationApplication interface for a
/// [`Simulation`] type. Use once at the root of a `cdylib` crate.
///
/// [`Simulation`]: crate::Simulation
#[macro_export]
macro_rules! export_simulation {
    ($ty:ty) => {
        /// `createSimApp` (EMBOCON SimulationApplication interface), generated by
        /// `export_simulation!`. NULL if the simulation could not be created (it printed
        /// why to stderr).
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub extern "C" fn createSimApp() -> $crate::ffi::EmbHandle {
            $crate::ffi::simulation::create::<$ty>()
        }

        /// `freeSimApp`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// The handle must be NULL or unfreed, from `createSimApp`.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn freeSimApp(simapp: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::free::<$ty>(simapp) }
        }

        /// `initSimApp`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// The handle must be NULL or live.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn initSimApp(simapp: $crate::ffi::EmbHandle) {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::init::<$ty>(simapp) }
        }

        /// `makeSimStep`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON SimulationApplication interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn makeSimStep(
            simapp: $crate::ffi::EmbHandle,
            ucur: *const f64,
            meascur: *mut f64,
            pcur: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::step::<$ty>(simapp, ucur, meascur, pcur) }
        }

        /// `getSimParameterCount`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// The handle must be NULL or live.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getSimParameterCount(
            simapp: $crate::ffi::EmbHandle,
        ) -> $crate::ffi::EmbSize {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::count::<$ty>(simapp, |d| d.parameters) }
        }

        /// `getSimStateCount`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// The handle must be NULL or live.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getSimStateCount(
            simapp: $crate::ffi::EmbHandle,
        ) -> $crate::ffi::EmbSize {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::count::<$ty>(simapp, |d| d.states) }
        }

        /// `getTrueStates`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON SimulationApplication interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getTrueStates(
            simapp: $crate::ffi::EmbHandle,
            xtrue: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::true_states::<$ty>(simapp, xtrue) }
        }

        /// `getTrueParameters`, generated by `export_simulation!`.
        ///
        /// # Safety
        /// C ABI contract of the EMBOCON SimulationApplication interface.
        #[no_mangle]
        #[allow(non_snake_case, unsafe_code)]
        pub unsafe extern "C" fn getTrueParameters(
            simapp: $crate::ffi::EmbHandle,
            ptrue: *mut f64,
        ) -> ::std::ffi::c_int {
            // SAFETY: the C caller's contract, forwarded unchanged.
            unsafe { $crate::ffi::simulation::true_parameters::<$ty>(simapp, ptrue) }
        }
    };
}

pub mod bound;

#[cfg(test)]
mod tests;
