//! Write EMBOCON plugins in safe Rust.
//!
//! The EMBOCON platform connects four kinds of plugins, each a shared library that
//! exports a fixed set of C functions (specification chapter 5): a **Model** (15
//! functions), an **Optimizer** (21), an **Observer** (21) and a
//! **SimulationApplication** (8). This crate turns a Rust type that implements one of
//! the traits [`Model`], [`Optimizer`], [`Observer`] or [`Simulation`] into exactly
//! those C symbols, with one macro call in a `cdylib` crate:
//!
//! | trait | macro | symbols |
//! |---|---|---|
//! | [`Model`] ([`ExportModel`]) | [`export_model!`] | `createModel`, `freeModel`, `get*Count`, `getStateType`, `setParameter`, `getInitialInputs`, `getInitialState`, `getDerivatives`, `get*Name` |
//! | [`Optimizer`] | [`export_optimizer!`] | `createOptimizer` ... `getOptParameterName` |
//! | [`Observer`] | [`export_observer!`] | `createObserver` ... `getObsParameterName` |
//! | [`Simulation`] | [`export_simulation!`] | `createSimApp` ... `getTrueParameters` |
//!
//! A plugin crate needs `crate-type = ["cdylib"]` (add `"rlib"` to test it from Rust)
//! and, since the generated functions are `#[no_mangle]`, it may `deny` but not
//! `forbid` the `unsafe_code` lint: the macros allow it on the items they generate.
//! All `unsafe` code of the SDK, the macros included, lives in one module, [`ffi`].
//!
//! # A minimal plugin
//!
//! A one-state model `x' = -a x + u` whose output is its state:
//!
//! ```
//! use embocon_sdk::{Dims, ErrorCode, Model, SharedModel};
//!
//! /// First-order lag with rate `a`.
//! #[derive(Clone, Copy)]
//! pub struct Lag {
//!     a: f64,
//! }
//!
//! impl Model for Lag {
//!     fn create() -> Result<Self, ErrorCode> {
//!         Ok(Lag { a: 1.0 })
//!     }
//!     fn dims(&self) -> Dims {
//!         Dims { parameters: 1, states: 1, inputs: 1, outputs: 1 }
//!     }
//!     fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> {
//!         if !(p[0] > 0.0) {
//!             return Err(ErrorCode::invalid_parameter(0));
//!         }
//!         self.a = p[0];
//!         Ok(())
//!     }
//!     fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> {
//!         u0[0] = 0.0;
//!         Ok(())
//!     }
//!     fn initial_state(&self, _u: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> {
//!         x0[0] = y[0];
//!         Ok(())
//!     }
//!     fn derivatives(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode> {
//!         dx[0] = -self.a * x[0] + u[0];
//!         Ok(0.0)
//!     }
//!     fn parameter_name(&self, _index: usize) -> &str {
//!         "rate"
//!     }
//! }
//!
//! // Names the type's layout, so that optimizer and observer libraries built from the
//! // same crate can adopt its handles.
//! impl SharedModel for Lag {
//!     const ID: &'static str = "lag-model 0.1.0 Lag";
//! }
//!
//! // In the plugin's lib.rs this one line generates the 15 C functions:
//! embocon_sdk::export_model!(Lag);
//!
//! # fn main() {
//! // The generated functions are ordinary `extern "C"` items, callable from Rust too.
//! let handle = createModel();
//! // SAFETY: `handle` came from `createModel` and is freed exactly once.
//! unsafe {
//!     assert_eq!(getStateCount(handle), 1);
//!     freeModel(handle);
//! }
//! # }
//! ```
//!
//! # Error codes
//!
//! Every `int` function returns 0 on success. The SDK's own codes are the constants of
//! [`ErrorCode`]:
//!
//! | code | constant | meaning |
//! |---:|---|---|
//! | 1 | [`ErrorCode::NOT_AVAILABLE`] | step details, true states or true parameters not available (specification 5.3-5.5) |
//! | -1 | [`ErrorCode::FAILED`] | generic failure reported by the plugin |
//! | -2 | [`ErrorCode::NULL_POINTER`] | a required array or output pointer is NULL |
//! | -3 | [`ErrorCode::INDEX_OUT_OF_RANGE`] | a name index outside `0..count` |
//! | -4 | [`ErrorCode::NULL_HANDLE`] | the handle is NULL: its create function failed |
//! | -5 | [`ErrorCode::INVALID_ARGUMENT`] | misaligned array, or two output arrays that overlap |
//! | -6 | [`ErrorCode::NUMERICAL`] | a numerical failure (NaN, singular matrix, solver breakdown) |
//! | -98 | [`ErrorCode::POISONED`] | an earlier call on this handle panicked |
//! | -99 | [`ErrorCode::PANIC`] | the plugin panicked in this call |
//! | -(100 + i) | [`ErrorCode::invalid_parameter`] | parameter `i` of the array has an invalid value |
//!
//! # Panics never unwind into C
//!
//! Every generated function runs the plugin's code inside
//! [`std::panic::catch_unwind`]. A panic becomes the return code -99 ([`ErrorCode::PANIC`])
//! and marks the handle as poisoned: from then on its step and setter functions return
//! -98 ([`ErrorCode::POISONED`]) without calling the plugin, since its state may be
//! half-updated. Functions that cannot return a code map a panic as follows: counts
//! return 0, `free*`, `initSimApp` do nothing more, and `create*`, `init*Context` and
//! `clone*Context` return NULL. The panic message itself is printed to stderr by the
//! standard panic hook. (This needs the default `panic = "unwind"`; with
//! `panic = "abort"` a panic aborts the process instead.)
//!
//! # NULL handles
//!
//! The C ABI allows NULL as a valid handle (the public GEMS crane model returns 0). An
//! SDK plugin never returns NULL on success, so for SDK plugins a NULL handle means
//! *creation failed*: `create*` prints one line naming the plugin and the reason to
//! stderr and returns NULL, every later call with that NULL handle returns -4
//! ([`ErrorCode::NULL_HANDLE`]) and every count returns 0. A host that checks that the
//! counts of its plugins agree (as the executive does) therefore fails at setup with a
//! count of 0, right after the plugin's own message.
//!
//! # How an optimizer or observer reaches its model
//!
//! `createOptimizer(emb_model)` and `createObserver(emb_model)` get nothing but an opaque
//! model handle, and the host loads every library `RTLD_LOCAL`, so a plugin cannot bind
//! to the model library's C functions. The SDK's choice: **the optimizer or observer
//! crate embeds the model crate**, and the handle it is given is a model object created
//! by the model library's copy of the same code, which it uses and frees itself.
//!
//! * [`export_model!`] allocates every model handle as an SDK *model box*: a `#[repr(C)]`
//!   header (a magic number with the SDK's layout version, a hash of
//!   [`SharedModel::ID`], and the size and alignment of the box), the cached counts, a
//!   scratch buffer, and the model value. The box and its scratch buffer are allocated
//!   and freed with [`std::alloc::System`] explicitly, never through a
//!   `#[global_allocator]`, so any library containing this SDK can free a box made by
//!   any other: `System` is the C library's `malloc`/`free`, one allocator per process.
//! * [`SharedModel`] requires [`Copy`]: the model value owns no heap memory and has no
//!   destructor, so nothing inside it depends on which library's allocator or code
//!   frees it. Make such a type plain data (`#[repr(C)]` numbers); the crane model is a
//!   struct of `f64` parameters.
//! * `createOptimizer`/`createObserver` check the header (non-NULL, magic, ID hash, size,
//!   alignment) and wrap the very handle they were given in an [`OwnedModel`]. The plugin
//!   reads and writes the model through it, and dropping it (in `freeOptimizer`,
//!   `freeObserver`) frees that handle: the handle passed in is the one used and freed,
//!   as specification 5.3 and 5.4 require. If the check fails, create prints why and
//!   returns NULL; the foreign handle is left alone (not freed), since this library
//!   cannot know how.
//!
//! The check is a guard against wiring mistakes, not a proof: the precondition of the
//! C ABI is that the handle comes from `createModel` of a library built from the same
//! version of the same model crate (the ID should name crate and version). A C model's
//! handle, or NULL, is rejected with a message. The alternatives were weaker: linking
//! the optimizer against the model library (DT_NEEDED) makes it call a library that may
//! be a different file from the one the host loaded, and loading the model library
//! `RTLD_GLOBAL` lets its symbols interpose on every library loaded later, which breaks
//! as soon as two models are loaded (every GEMS-era optimizer carries model symbols).
//!
//! # Allocation and real time
//!
//! The generated step functions (`getDerivatives`, `makeOptStep`, `makeObsStep`,
//! `makeSimStep`, `get*StepDetails`, the counts and the names) allocate nothing: they
//! build slices with `from_raw_parts` from the counts the plugin reported at create
//! time, which the handle caches. If an input array overlaps an output array (a host
//! that updates `u` in place, say), the input is first copied into a scratch buffer
//! allocated at create time, so the plugin always sees disjoint slices. Whether the
//! plugin's own code allocates is up to the plugin. Calls on one handle must not
//! overlap in time; handles of different instances are independent.
//!
//! # Names
//!
//! The `get*Name` functions follow specification 5.2: `name_idx` must be in
//! `0..count` (otherwise -3), `maxlen == 0` leaves the buffer untouched, a longer name
//! is truncated to `maxlen - 1` bytes plus the terminating NUL, and `*reqlen` receives
//! the full length plus one (it may be NULL). A trait's name method defaults to the
//! empty string, on which hosts fall back to `x_0`, `u_1`, ... as GEMS does.
#![deny(missing_docs)]
#![deny(unsafe_code)]

use std::fmt;
use std::num::NonZeroI32;

pub mod ffi;

pub use ffi::bound::{BindError, BoundModel, BoundObserver, BoundOptimizer, BoundPlugin};
pub use ffi::{ModelHandleError, OwnedModel};

/// A non-zero return code of an EMBOCON C function.
///
/// The constants are the SDK's own codes (see the [crate docs](crate#error-codes));
/// a plugin may use any other non-zero value through [`ErrorCode::new`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ErrorCode(NonZeroI32);

const fn nz(code: i32) -> NonZeroI32 {
    match NonZeroI32::new(code) {
        Some(c) => c,
        None => panic!("an error code must be non-zero"),
    }
}

impl ErrorCode {
    /// 1: the requested values are not available (the specification's code for
    /// `get*StepDetails`, `getTrueStates` and `getTrueParameters`).
    pub const NOT_AVAILABLE: Self = Self(nz(1));
    /// -1: generic failure.
    pub const FAILED: Self = Self(nz(-1));
    /// -2: a required pointer argument is NULL.
    pub const NULL_POINTER: Self = Self(nz(-2));
    /// -3: a name index outside `0..count`.
    pub const INDEX_OUT_OF_RANGE: Self = Self(nz(-3));
    /// -4: the handle is NULL, so its create function failed.
    pub const NULL_HANDLE: Self = Self(nz(-4));
    /// -5: a misaligned array, or two output arrays that overlap.
    pub const INVALID_ARGUMENT: Self = Self(nz(-5));
    /// -6: a numerical failure (NaN, singular matrix, solver breakdown).
    pub const NUMERICAL: Self = Self(nz(-6));
    /// -98: an earlier call on this handle panicked; the handle is unusable.
    pub const POISONED: Self = Self(nz(-98));
    /// -99: the plugin panicked during this call.
    pub const PANIC: Self = Self(nz(-99));

    /// A plugin-defined code; `None` for 0, which means success.
    pub const fn new(code: i32) -> Option<Self> {
        match NonZeroI32::new(code) {
            Some(c) => Some(Self(c)),
            None => None,
        }
    }

    /// `-(100 + index)`: element `index` of a parameter array has an invalid value.
    pub fn invalid_parameter(index: usize) -> Self {
        let index = i32::try_from(index).unwrap_or(i32::MAX - 100);
        Self(nz((-100_i32).saturating_sub(index)))
    }

    /// The code as the C functions return it.
    pub const fn get(self) -> i32 {
        self.0.get()
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match *self {
            Self::NOT_AVAILABLE => "not available",
            Self::FAILED => "failed",
            Self::NULL_POINTER => "NULL pointer argument",
            Self::INDEX_OUT_OF_RANGE => "index out of range",
            Self::NULL_HANDLE => "NULL handle (create failed)",
            Self::INVALID_ARGUMENT => "invalid argument",
            Self::NUMERICAL => "numerical failure",
            Self::POISONED => "handle poisoned by an earlier panic",
            Self::PANIC => "panic",
            c if c.get() <= -100 => return write!(f, "invalid parameter {}", -100 - c.get()),
            _ => "plugin-defined error",
        };
        write!(f, "{what} ({})", self.get())
    }
}

impl std::error::Error for ErrorCode {}

/// The counts of a model: parameters, states (differential and algebraic), inputs
/// and outputs (`np`, `nx`, `nu`, `ny` in the specification).
///
/// They are read once when a handle is created and must not change afterwards.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Dims {
    /// `np`: model parameters.
    pub parameters: usize,
    /// `nx`: differential and algebraic states.
    pub states: usize,
    /// `nu`: inputs (controls).
    pub inputs: usize,
    /// `ny`: outputs (measurements).
    pub outputs: usize,
}

/// The counts of a simulation or application.
///
/// The C interface exports only `parameters` and `states`; `inputs` and
/// `measurements` size the arrays of `makeSimStep` and must equal the model's `nu` and
/// `ny`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SimDims {
    /// Parameters written to `pcur` and `ptrue`.
    pub parameters: usize,
    /// States written by `getTrueStates`.
    pub states: usize,
    /// Controls read from `ucur`.
    pub inputs: usize,
    /// Measurements written to `meascur`.
    pub measurements: usize,
}

/// The equations of a system: the Model interface (specification 5.2).
///
/// The model does not store the state; it is passed to every call. All methods but
/// [`Model::create`] run with the counts of [`Model::dims`] as slice lengths.
pub trait Model: 'static {
    /// Creates an instance with default parameters (`createModel`).
    fn create() -> Result<Self, ErrorCode>
    where
        Self: Sized;

    /// The counts; called once at creation and cached.
    fn dims(&self) -> Dims;

    /// Writes 1 for algebraic and 0 for differential states (`getStateType`). The
    /// default marks every state differential.
    fn state_types(&self, is_algebraic: &mut [i32]) {
        is_algebraic.fill(0);
    }

    /// Replaces all parameters (`setParameter`).
    fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode>;

    /// Writes the initial inputs (`getInitialInputs`).
    fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode>;

    /// Writes an initial state that fits the inputs `u` and measurements `y` as far as
    /// the model can tell (`getInitialState`).
    fn initial_state(&self, u: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode>;

    /// Writes the derivatives (differential states) and residuals (algebraic states)
    /// and returns the objective (`getDerivatives`).
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn derivatives(&self, x: &[f64], u: &[f64], deriv_resid: &mut [f64]) -> Result<f64, ErrorCode>;

    /// Name of parameter `index` (`getParameterName`); empty by default.
    fn parameter_name(&self, index: usize) -> &str {
        let _ = index;
        ""
    }
    /// Name of state `index` (`getStateName`); empty by default.
    fn state_name(&self, index: usize) -> &str {
        let _ = index;
        ""
    }
    /// Name of input `index` (`getInputName`); empty by default.
    fn input_name(&self, index: usize) -> &str {
        let _ = index;
        ""
    }
    /// Name of output `index` (`getOutputName`); empty by default.
    fn output_name(&self, index: usize) -> &str {
        let _ = index;
        ""
    }
}

/// A model whose handles an optimizer or observer library built with the same crate
/// can adopt (see [the crate docs](crate#how-an-optimizer-or-observer-reaches-its-model)).
///
/// `Copy` guarantees the value owns no heap memory and has no destructor.
pub trait SharedModel: Model + Copy {
    /// Identifies the model type and its layout across libraries, for example
    /// `"crane-physics 0.1.0 CraneModel"`. Change it whenever the type's fields change.
    const ID: &'static str;
}

/// A model with a measurement function `y = h(x, u)`, exported as `getOutputs` by
/// [`export_outputs!`]: an extension outside the specification
/// (`include/EMBOCON_Extensions.h`) that lets an observer for any model compute the outputs.
pub trait ModelOutputs: ExportModel {
    /// Writes the outputs for the state `x` and the inputs `u`.
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn outputs(&self, x: &[f64], u: &[f64], y: &mut [f64]) -> Result<(), ErrorCode>;
}

/// An optimizer or observer that tells the host its intrinsic parameters' defaults,
/// exported as `getOptParameterDefaults` / `getObsParameterDefaults` by
/// [`export_optimizer_defaults!`] / [`export_observer_defaults!`]: an extension outside
/// the specification (`include/EMBOCON_Extensions.h`). A host that knows the defaults
/// lets a run file set only the parameters it changes.
pub trait ParameterDefaults {
    /// Writes the default of every intrinsic parameter (as many as the parameter count).
    fn parameter_defaults(&self, out: &mut [f64]);
}

/// A model that [`export_model!`] can export.
///
/// Every [`SharedModel`] is one, with the same ID. A model that owns resources, and so
/// cannot be `Copy` (a loaded library, an FMU instance, a temporary folder), implements
/// this trait instead of [`SharedModel`]: its handles are then freed only by its own
/// library's `freeModel`, which runs its destructor, and no optimizer or observer can
/// adopt them (adopters need a [`SharedModel`]; the handle's ID check refuses the rest).
pub trait ExportModel: Model {
    /// Identifies the model type in the handle's header and in `createModel`'s error
    /// messages, as [`SharedModel::ID`] does.
    const ID: &'static str;
}

impl<M: SharedModel> ExportModel for M {
    const ID: &'static str = <M as SharedModel>::ID;
}

/// Parameter uncertainty, as given to `set*ModelParameterUncertainty`.
#[derive(Clone, Copy, Debug)]
pub struct Uncertainty<'a> {
    /// Per parameter: 0 certain, 1 deterministically uncertain (bounds), 2 statistically
    /// uncertain (covariance).
    pub kinds: &'a [i32],
    /// Lower bounds of type-1 parameters; `None` if the host passed NULL.
    pub lower: Option<&'a [f64]>,
    /// Upper bounds of type-1 parameters; `None` if the host passed NULL.
    pub upper: Option<&'a [f64]>,
    /// Row-major `np x np` covariance of type-2 parameters; `None` if NULL.
    pub covariance: Option<&'a [f64]>,
}

/// Output arrays of `getOptStepDetails` / `getObsStepDetails`.
///
/// Each present slice holds `rows` rows of `nu`, `ny` or `nx` values (row-major). For an
/// optimizer row 0 is the current sample and rows go forward in time; for an observer
/// row 0 is the current sample and rows go back in time. Write at most
/// `min(rows, available)` rows and return `available`.
#[derive(Debug)]
pub struct StepDetails<'a> {
    /// Rows the host asked for (`predHor` / `pastHor`).
    pub rows: usize,
    /// Inputs, `rows x nu`, if asked for.
    pub u: Option<&'a mut [f64]>,
    /// Outputs, `rows x ny`, if asked for.
    pub y: Option<&'a mut [f64]>,
    /// States, `rows x nx`, if asked for.
    pub x: Option<&'a mut [f64]>,
}

/// An optimizer: the Optimizer interface (specification 5.3).
///
/// The model-related functions (`getOptModel*Count`, `getOptModelStateType`,
/// `getOptModel*Name`) pass through to [`Optimizer::model`].
pub trait Optimizer: Sized + 'static {
    /// The model type this optimizer embeds and whose handles it adopts.
    type Model: SharedModel;
    /// The optimizer context: everything a rerun needs (specification 5.3).
    type Context: 'static;

    /// Creates the optimizer (`createOptimizer`). It owns `model` and frees it when
    /// dropped.
    fn new(model: OwnedModel<Self::Model>) -> Result<Self, ErrorCode>;

    /// The model it was created with.
    fn model(&self) -> &Self::Model;

    /// `n_optp`: intrinsic optimizer parameters; called once and cached.
    fn parameter_count(&self) -> usize;

    /// A fresh context (`initOptContext`).
    fn init_context(&mut self) -> Result<Self::Context, ErrorCode>;

    /// An independent deep copy of `source` (`cloneOptContext`): replaying the same
    /// calls on the copy must give the same outputs.
    fn clone_context(&mut self, source: &Self::Context) -> Result<Self::Context, ErrorCode>;

    /// Sets all model parameters in `ctx` (`setOptModelParameter`); `p_flag` is `None`
    /// if the host passed NULL (0 fixed, 1 free).
    fn set_model_parameters(
        &mut self,
        ctx: &mut Self::Context,
        p: &[f64],
        p_flag: Option<&[i32]>,
    ) -> Result<(), ErrorCode>;

    /// Parameter uncertainty (`setOptModelParameterUncertainty`); the default accepts
    /// and ignores it, as the specification allows.
    fn set_model_parameter_uncertainty(
        &mut self,
        uncertainty: Uncertainty<'_>,
    ) -> Result<(), ErrorCode> {
        let _ = uncertainty;
        Ok(())
    }

    /// Sets all intrinsic parameters in `ctx` (`setOptParameter`).
    fn set_parameters(&mut self, ctx: &mut Self::Context, optp: &[f64]) -> Result<(), ErrorCode>;

    /// Computes `ucur` from the state `xcur` and the previous controls `uprev`
    /// (`makeOptStep`).
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn step(
        &mut self,
        ctx: &mut Self::Context,
        xcur: &[f64],
        uprev: &[f64],
        ucur: &mut [f64],
    ) -> Result<(), ErrorCode>;

    /// Predictions of the last step (`getOptStepDetails`); returns the horizon
    /// available. The default reports [`ErrorCode::NOT_AVAILABLE`].
    fn step_details(
        &self,
        ctx: &Self::Context,
        details: StepDetails<'_>,
    ) -> Result<usize, ErrorCode> {
        let _ = (ctx, details);
        Err(ErrorCode::NOT_AVAILABLE)
    }

    /// Name of intrinsic parameter `index` (`getOptParameterName`); empty by default.
    fn parameter_name(&self, index: usize) -> &str {
        let _ = index;
        ""
    }
}

/// An observer: the Observer interface (specification 5.4).
///
/// The model-related functions pass through to [`Observer::model`].
pub trait Observer: Sized + 'static {
    /// The model type this observer embeds and whose handles it adopts.
    type Model: SharedModel;
    /// The observer context: everything a rerun needs (specification 5.4).
    type Context: 'static;

    /// Creates the observer (`createObserver`). It owns `model` and frees it when
    /// dropped.
    fn new(model: OwnedModel<Self::Model>) -> Result<Self, ErrorCode>;

    /// The model it was created with.
    fn model(&self) -> &Self::Model;

    /// `n_obsp`: intrinsic observer parameters; called once and cached.
    fn parameter_count(&self) -> usize;

    /// A fresh context (`initObsContext`).
    fn init_context(&mut self) -> Result<Self::Context, ErrorCode>;

    /// An independent deep copy of `source` (`cloneObsContext`).
    fn clone_context(&mut self, source: &Self::Context) -> Result<Self::Context, ErrorCode>;

    /// Sets all model parameters in `ctx` (`setObsModelParameter`).
    fn set_model_parameters(
        &mut self,
        ctx: &mut Self::Context,
        p: &[f64],
        p_flag: Option<&[i32]>,
    ) -> Result<(), ErrorCode>;

    /// Parameter uncertainty (`setObsModelParameterUncertainty`); accepted and ignored
    /// by default.
    fn set_model_parameter_uncertainty(
        &mut self,
        uncertainty: Uncertainty<'_>,
    ) -> Result<(), ErrorCode> {
        let _ = uncertainty;
        Ok(())
    }

    /// Sets all intrinsic parameters in `ctx` (`setObsParameter`).
    fn set_parameters(&mut self, ctx: &mut Self::Context, obsp: &[f64]) -> Result<(), ErrorCode>;

    /// Estimates `xcur` from the controls `ucur` and measurements `ycur` of the current
    /// sample and the previous estimate `xprev` (`makeObsStep`).
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn step(
        &mut self,
        ctx: &mut Self::Context,
        ucur: &[f64],
        ycur: &[f64],
        xprev: &[f64],
        xcur: &mut [f64],
    ) -> Result<(), ErrorCode>;

    /// Estimates of the current and past samples (`getObsStepDetails`); returns the
    /// horizon available. The default reports [`ErrorCode::NOT_AVAILABLE`].
    fn step_details(
        &self,
        ctx: &Self::Context,
        details: StepDetails<'_>,
    ) -> Result<usize, ErrorCode> {
        let _ = (ctx, details);
        Err(ErrorCode::NOT_AVAILABLE)
    }

    /// Name of intrinsic parameter `index` (`getObsParameterName`); empty by default.
    fn parameter_name(&self, index: usize) -> &str {
        let _ = index;
        ""
    }
}

/// A simulation or application: the SimulationApplication interface (specification
/// 5.5).
///
/// `createSimApp()` takes no arguments, so a simulation reads its own settings, for
/// example from a file named by an environment variable (specification chapter 6
/// leaves configuration to the plugin).
pub trait Simulation: Sized + 'static {
    /// Creates the simulation (`createSimApp`). On error, print one line saying why to
    /// stderr: the C caller only sees a NULL handle.
    fn create() -> Result<Self, ErrorCode>;

    /// The counts; called once at creation and cached.
    fn dims(&self) -> SimDims;

    /// (Re)initialises the simulation (`initSimApp`).
    fn init(&mut self);

    /// Applies `ucur` over one sample period and writes the new measurements and
    /// parameters (`makeSimStep`).
    ///
    /// # Real-time
    /// Called inside the control cycle: it should not allocate, lock or do I/O.
    fn step(&mut self, ucur: &[f64], meas: &mut [f64], p: &mut [f64]) -> Result<(), ErrorCode>;

    /// The true states (`getTrueStates`); [`ErrorCode::NOT_AVAILABLE`] by default.
    fn true_states(&self, x: &mut [f64]) -> Result<(), ErrorCode> {
        let _ = x;
        Err(ErrorCode::NOT_AVAILABLE)
    }

    /// The true parameters (`getTrueParameters`); [`ErrorCode::NOT_AVAILABLE`] by
    /// default.
    fn true_parameters(&self, p: &mut [f64]) -> Result<(), ErrorCode> {
        let _ = p;
        Err(ErrorCode::NOT_AVAILABLE)
    }
}
