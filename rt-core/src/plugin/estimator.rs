//! The Optimizer and Observer interfaces' instances, with their contexts: one macro for the
//! shape they share, and the step function of each.

use std::ffi::c_int;
use std::sync::Arc;

use super::ext;
use super::model::count;
use super::names::read_name;
use super::tables::CountFn;
use super::{
    CallError, EmbSize, Handle, Model, ModelApi, ModelCounts, NameFnRef, NameKind, ObserverApi,
    OptimizerApi,
};
use crate::guard::Guarded;

/// An optimizer or observer context that is not current, made by
/// [`Optimizer::clone_context`] or [`Observer::clone_context`] or returned by `swap_context`.
#[derive(Debug)]
pub struct Context {
    handle: Handle,
    owner: Handle,
}

impl Context {
    /// The raw context handle, for the connection test's check that a clone is not its
    /// source.
    pub fn handle(&self) -> Handle {
        self.handle
    }
}

/// Generates the safe wrapper of an optimizer or an observer: the two interfaces have the
/// same shape apart from the step functions.
macro_rules! estimator {
    ($(#[$meta:meta])* $name:ident, $api:ident, $param_kind:expr, $defaults:literal, $model_defaults:literal) => {
        $(#[$meta])*
        #[derive(Debug)]
        pub struct $name {
            api: Arc<$api>,
            handle: Handle,
            context: Handle,
            /// The result of `embocon_bind_model`, `None` when the library has none, and
            /// the bound model's library, kept alive beside the instance.
            bound: Option<(c_int, Arc<ModelApi>)>,
        }

        impl $name {
            /// Calls the create function with `model` (ownership of the model passes to the
            /// plugin: `model` stays usable while this instance lives, and is never freed by
            /// the executive), then initialises one context.
            pub fn create(api: &Arc<$api>, model: &mut Model) -> Self {
                model.freed = true;
                let call = api.library().calling(<$api>::SYMBOLS[0]);
                // SAFETY: the model handle was created by createModel and is handed over.
                let handle = unsafe { (api.create)(model.handle) };
                drop(call);
                let bound = ext::bind(api.library(), handle, &model.api, model.handle)
                    .map(|rc| (rc, model.api.clone()));
                let _call = api.library().calling(<$api>::SYMBOLS[2]);
                // SAFETY: init*Context takes the handle its own library created.
                let context = unsafe { (api.init_context)(handle) };
                $name { api: api.clone(), handle, context, bound }
            }

            /// The code `embocon_bind_model` returned at create (0 on success); `None`
            /// when the library does not export that extension.
            pub fn bind_code(&self) -> Option<c_int> {
                self.bound.as_ref().map(|b| b.0)
            }

            /// The intrinsic parameters' defaults from the library's
            /// `get*ParameterDefaults` extension; `None` when it has none, `Err(code)`
            /// when the call fails.
            pub fn parameter_defaults(&self) -> Option<Result<Vec<f64>, c_int>> {
                let n = self.parameter_count();
                ext::defaults(self.api.library(), $defaults, self.handle, n)
            }

            /// The model parameters' defaults from the library's
            /// `get*ModelParameterDefaults` extension; as [`Self::parameter_defaults`].
            pub fn model_parameter_defaults(&self) -> Option<Result<Vec<f64>, c_int>> {
                let n = self.model_counts().parameters;
                ext::defaults(self.api.library(), $model_defaults, self.handle, n)
            }

            /// For the connection test: like [`Self::create`], but `model` may be `None`
            /// (a NULL model handle, as GEMS's `-t 1` and `-t 2` pass), and `before(symbol)`
            /// is called before the create and the init-context calls, so that a crash can
            /// be attributed to the right function.
            pub fn create_for_test(
                api: &Arc<$api>,
                model: Option<&mut Model>,
                mut before: impl FnMut(&'static str),
            ) -> Self {
                let (model_handle, model_api) = match model {
                    Some(m) => {
                        m.freed = true;
                        (m.handle, Some(m.api.clone()))
                    }
                    None => (std::ptr::null_mut(), None),
                };
                before(<$api>::SYMBOLS[0]);
                // SAFETY: the model handle was created by createModel and is handed over, or
                // is NULL, which GEMS's connection test passes too.
                let handle = unsafe { (api.create)(model_handle) };
                // embocon_bind_model (an extension) runs as a part of the create step: a
                // crash in it is attributed to the create function
                let bound = model_api
                    .and_then(|m| ext::bind(api.library(), handle, &m, model_handle).map(|rc| (rc, m)));
                before(<$api>::SYMBOLS[2]);
                // SAFETY: init*Context takes the handle its own library created.
                let context = unsafe { (api.init_context)(handle) };
                $name { api: api.clone(), handle, context, bound }
            }

            /// For the connection test: frees the current context and then the instance, as
            /// dropping does, calling `before(symbol)` before each of the two calls.
            pub fn free_for_test(self, mut before: impl FnMut(&'static str)) {
                let this = std::mem::ManuallyDrop::new(self);
                before(<$api>::SYMBOLS[3]);
                // SAFETY: as in Drop: the context and the handle come from this library and are
                // freed once, context first; `this` is never dropped, so Drop does not free
                // them again.
                unsafe { (this.api.free_context)(this.handle, this.context) };
                before(<$api>::SYMBOLS[1]);
                // SAFETY: as above.
                unsafe { (this.api.free)(this.handle) };
                // SAFETY: the Arc is moved out of `this` exactly once, and `this` is never used
                // or dropped afterwards.
                drop(unsafe { std::ptr::read(&this.api) });
                // SAFETY: likewise for the bound model's library, moved out exactly once.
                drop(unsafe { std::ptr::read(&this.bound) });
            }

            /// The interface table.
            pub fn api(&self) -> &Arc<$api> {
                &self.api
            }

            /// The raw handle.
            pub fn handle(&self) -> Handle {
                self.handle
            }

            /// Calls one count function by its C name (the four `get*Model*Count` functions
            /// and `get*ParameterCount`), for the connection test, which reports every call on
            /// its own; `None` for any other name.
            pub fn count_of(&self, symbol: &str) -> Option<usize> {
                let s = <$api>::SYMBOLS;
                let (i, f) = if symbol == s[4] {
                    (4, self.api.model_parameter_count)
                } else if symbol == s[5] {
                    (5, self.api.model_state_count)
                } else if symbol == s[6] {
                    (6, self.api.model_input_count)
                } else if symbol == s[7] {
                    (7, self.api.model_output_count)
                } else if symbol == s[8] {
                    (8, self.api.parameter_count)
                } else {
                    return None;
                };
                Some(self.count(i, f))
            }

            /// The current context.
            pub fn context(&self) -> Handle {
                self.context
            }

            /// The model counts the plugin reports.
            pub fn model_counts(&self) -> ModelCounts {
                ModelCounts {
                    parameters: self.count(4, self.api.model_parameter_count),
                    states: self.count(5, self.api.model_state_count),
                    inputs: self.count(6, self.api.model_input_count),
                    outputs: self.count(7, self.api.model_output_count),
                }
            }

            /// Calls the count function `SYMBOLS[i]`.
            fn count(&self, i: usize, f: CountFn) -> usize {
                count(self.api.library(), <$api>::SYMBOLS[i], f, self.handle)
            }

            /// The count of intrinsic parameters.
            pub fn parameter_count(&self) -> usize {
                self.count(8, self.api.parameter_count)
            }

            /// The raw name function of `kind`, for the connection test.
            pub fn name_fn(&self, kind: NameKind) -> Option<NameFnRef> {
                match kind {
                    NameKind::Parameter => self.api.model_parameter_name,
                    NameKind::State => self.api.model_state_name,
                    NameKind::Input => self.api.model_input_name,
                    NameKind::Output => self.api.model_output_name,
                    k if k == $param_kind => self.api.parameter_name,
                    _ => None,
                }
                .map(NameFnRef)
            }

            /// One name as setup makes it ([`super::sanitize_name`]), GEMS's
            /// default when the plugin gives none.
            pub fn name(&self, kind: NameKind, idx: usize) -> String {
                super::names::name_or_default(kind, idx, self.name_bytes(kind, idx).as_deref())
            }

            /// One name's bytes as the plugin wrote them; `None` when its name function is
            /// absent or fails.
            pub fn name_bytes(&self, kind: NameKind, idx: usize) -> Option<Vec<u8>> {
                let f = self.name_fn(kind)?;
                let i = match kind {
                    NameKind::Parameter => 16,
                    NameKind::State => 17,
                    NameKind::Input => 18,
                    NameKind::Output => 19,
                    _ => 20,
                };
                let _call = self.api.library().calling(<$api>::SYMBOLS[i]);
                read_name(Some(f.0), self.handle, idx)
            }

            /// The model state types; `is_algebraic` holds nx values.
            pub fn model_state_type(&self, is_algebraic: &mut Guarded<c_int>) -> Result<c_int, CallError> {
                let f = self.api.model_state_type.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[11],
                ))?;
                let _call = self.api.library().calling(<$api>::SYMBOLS[11]);
                // SAFETY: the vector is sized by the state count and is a valid pointer with a
                // guard zone behind it, also when empty.
                Ok(unsafe { f(self.handle, is_algebraic.as_mut_ptr()) })
            }

            /// Sets the model parameters with their flags (0 fixed, 1 free) in the current
            /// context.
            ///
            /// # Real-time
            /// Calls the plugin's setter (a scenario event); no allocation, lock or I/O of
            /// its own. What the plugin does is its own cost, timed by the cycle.
            pub fn set_model_parameter(&self, p: &Guarded, flags: &Guarded<c_int>) -> Result<c_int, CallError> {
                let f = self.api.set_model_parameter.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[12],
                ))?;
                // SAFETY: both vectors are sized by the model's parameter count, each a valid
                // pointer with a guard zone behind it.
                Ok(unsafe { f(self.handle, self.context, p.as_ptr(), flags.as_ptr()) })
            }

            /// Sets the parameter uncertainty: `unc_type` per parameter (0 certain,
            /// 1 bounded, 2 statistical), `lower`/`upper` bounds and an np×np row-major `cov`;
            /// `None` is passed as NULL, as the specification allows.
            pub fn set_model_parameter_uncertainty(
                &self,
                unc_type: &Guarded<c_int>,
                lower: Option<&Guarded>,
                upper: Option<&Guarded>,
                cov: Option<&Guarded>,
            ) -> Result<c_int, CallError> {
                let f = self.api.set_model_parameter_uncertainty.ok_or(
                    CallError::Unsupported(<$api>::SYMBOLS[13]),
                )?;
                let _call = self.api.library().calling(<$api>::SYMBOLS[13]);
                let ptr = |s: Option<&Guarded>| s.map_or(std::ptr::null(), Guarded::as_ptr);
                // SAFETY: the vectors are sized by the parameter count (cov np*np), each with a
                // guard zone behind it, or NULL.
                Ok(unsafe { f(self.handle, unc_type.as_ptr(), ptr(lower), ptr(upper), ptr(cov)) })
            }

            /// Sets the intrinsic parameters in the current context.
            ///
            /// # Real-time
            /// Calls the plugin's setter (a scenario event); no allocation, lock or I/O of
            /// its own. What the plugin does is its own cost, timed by the cycle.
            pub fn set_parameter(&self, values: &Guarded) -> Result<c_int, CallError> {
                let f = self.api.set_parameter.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[14],
                ))?;
                // SAFETY: the vector is sized by the intrinsic parameter count, with a guard
                // zone behind it.
                Ok(unsafe { f(self.handle, self.context, values.as_ptr()) })
            }

            /// Queries step details of the current context for `horizon` rows. `u`, `y`, `x`
            /// hold horizon*nu, horizon*ny, horizon*nx values (a zero-length one is a valid
            /// pointer to its guard zone). Returns the code and the plugin's actual horizon.
            ///
            /// # Real-time
            /// Calls the plugin's details function; no allocation, lock or I/O of its own.
            pub fn step_details(
                &self,
                horizon: usize,
                u: &mut Guarded,
                y: &mut Guarded,
                x: &mut Guarded,
            ) -> Result<(c_int, usize), CallError> {
                let f = self.api.step_details.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[15],
                ))?;
                let mut actual: EmbSize = 0;
                // SAFETY: the vectors hold `horizon` rows of the model's counts, each with a
                // guard zone behind it; `actual` is a valid EmbSize.
                let rc = unsafe {
                    f(
                        self.handle,
                        self.context,
                        horizon as EmbSize,
                        &mut actual,
                        u.as_mut_ptr(),
                        y.as_mut_ptr(),
                        x.as_mut_ptr(),
                    )
                };
                Ok((rc, actual as usize))
            }

            /// Clones the current context (the specification's clone rule, 5.3 and 5.4).
            pub fn clone_context(&self) -> Result<Context, CallError> {
                let f = self.api.clone_context.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[10],
                ))?;
                // SAFETY: the current context belongs to this handle.
                let handle = unsafe { f(self.handle, self.context) };
                Ok(Context { handle, owner: self.handle })
            }

            /// Makes `context` current and returns the previous one. A context of another
            /// instance is refused and handed back.
            pub fn swap_context(&mut self, context: Context) -> Context {
                if context.owner != self.handle {
                    return context;
                }
                let old = std::mem::replace(&mut self.context, context.handle);
                Context { handle: old, owner: self.handle }
            }

            /// Frees a context that is not current. A context of another instance is leaked
            /// rather than passed to the wrong instance.
            pub fn free_context(&self, context: Context) {
                if context.owner == self.handle {
                    // SAFETY: the context was made by this instance and is not current (the
                    // current one is never wrapped in a Context), so it is freed once.
                    unsafe { (self.api.free_context)(self.handle, context.handle) };
                }
            }
        }

        impl Drop for $name {
            fn drop(&mut self) {
                // SAFETY: the context and the handle come from this library and are freed once,
                // context first. The plugin frees the model it was given.
                unsafe {
                    (self.api.free_context)(self.handle, self.context);
                    (self.api.free)(self.handle);
                }
            }
        }

        // SAFETY: the specification ties a handle to no thread; the executive moves the whole
        // plugin set to the RT thread and calls each handle from one thread at a time.
        unsafe impl Send for $name {}
    };
}

estimator!(
    /// An optimizer instance with its current context.
    Optimizer,
    OptimizerApi,
    NameKind::OptimizerParameter,
    "getOptParameterDefaults",
    "getOptModelParameterDefaults"
);
estimator!(
    /// An observer instance with its current context.
    Observer,
    ObserverApi,
    NameKind::ObserverParameter,
    "getObsParameterDefaults",
    "getObsModelParameterDefaults"
);

impl Optimizer {
    /// `makeOptStep(xcur, uprev) -> ucur`.
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn step(&mut self, xcur: &Guarded, uprev: &Guarded, ucur: &mut Guarded) -> c_int {
        // SAFETY: the vectors are preallocated from the agreed counts (nx, nu, nu), each a
        // valid pointer with a guard zone behind it, also when empty.
        unsafe {
            (self.api.step)(
                self.handle,
                self.context,
                xcur.as_ptr(),
                uprev.as_ptr(),
                ucur.as_mut_ptr(),
            )
        }
    }
}

impl Observer {
    /// `makeObsStep(ucur, ycur, xprev) -> xcur`.
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn step(
        &mut self,
        ucur: &Guarded,
        ycur: &Guarded,
        xprev: &Guarded,
        xcur: &mut Guarded,
    ) -> c_int {
        // SAFETY: the vectors are preallocated from the agreed counts (nu, ny, nx, nx), each a
        // valid pointer with a guard zone behind it, also when empty.
        unsafe {
            (self.api.step)(
                self.handle,
                self.context,
                ucur.as_ptr(),
                ycur.as_ptr(),
                xprev.as_ptr(),
                xcur.as_mut_ptr(),
            )
        }
    }
}
