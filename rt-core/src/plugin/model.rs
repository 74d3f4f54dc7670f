//! The Model interface's instance.

use std::ffi::c_int;
use std::sync::Arc;

use super::names::read_name;
use super::tables::CountFn;
use super::{CallError, Handle, LoadedLibrary, ModelApi, NameFnRef, NameKind};
#[cfg(doc)]
use super::{Observer, Optimizer};
use crate::guard::Guarded;

/// A model instance created by `createModel`.
///
/// Dropping it calls `freeModel`, unless ownership was passed to an optimizer or observer
/// with [`Optimizer::create`] or [`Observer::create`]: the specification makes them free their model, so
/// the executive never frees a model it handed over (GEMS does, which double-frees).
#[derive(Debug)]
pub struct Model {
    pub(super) api: Arc<ModelApi>,
    pub(super) handle: Handle,
    pub(super) freed: bool,
}

/// The four counts of a model, as reported by a plugin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ModelCounts {
    /// Parameters, np.
    pub parameters: usize,
    /// States (differential and algebraic), nx.
    pub states: usize,
    /// Inputs, nu.
    pub inputs: usize,
    /// Outputs, ny.
    pub outputs: usize,
}

pub(super) fn count(
    lib: &LoadedLibrary,
    function: &'static str,
    f: CountFn,
    handle: Handle,
) -> usize {
    let _call = lib.calling(function);
    // SAFETY: `f` is a count function of the specification, called with the handle its own
    // library created.
    unsafe { f(handle) as usize }
}

impl Model {
    /// Calls `createModel`.
    pub fn create(api: &Arc<ModelApi>) -> Self {
        let _call = api.library().calling("createModel");
        // SAFETY: createModel takes no arguments; any returned value, NULL included, is a
        // valid handle.
        let handle = unsafe { (api.create)() };
        Model {
            api: api.clone(),
            handle,
            freed: false,
        }
    }

    /// The raw handle.
    pub fn handle(&self) -> Handle {
        self.handle
    }

    /// The interface table.
    pub fn api(&self) -> &Arc<ModelApi> {
        &self.api
    }

    /// `getParameterCount`, `getStateCount`, `getInputCount`, `getOutputCount`.
    pub fn counts(&self) -> ModelCounts {
        ModelCounts {
            parameters: self.count("getParameterCount", self.api.parameter_count),
            states: self.count("getStateCount", self.api.state_count),
            inputs: self.count("getInputCount", self.api.input_count),
            outputs: self.count("getOutputCount", self.api.output_count),
        }
    }

    /// Calls one count function by its C name (`getParameterCount`, `getStateCount`,
    /// `getInputCount`, `getOutputCount`), for the connection test, which reports every call
    /// on its own; `None` for any other name.
    pub fn count_of(&self, symbol: &str) -> Option<usize> {
        let (name, f) = match symbol {
            "getParameterCount" => ("getParameterCount", self.api.parameter_count),
            "getStateCount" => ("getStateCount", self.api.state_count),
            "getInputCount" => ("getInputCount", self.api.input_count),
            "getOutputCount" => ("getOutputCount", self.api.output_count),
            _ => return None,
        };
        Some(self.count(name, f))
    }

    fn count(&self, function: &'static str, f: CountFn) -> usize {
        count(self.api.library(), function, f, self.handle)
    }

    /// One name as setup makes it ([`super::sanitize_name`]), GEMS's default
    /// when the plugin gives none.
    pub fn name(&self, kind: NameKind, idx: usize) -> String {
        super::names::name_or_default(kind, idx, self.name_bytes(kind, idx).as_deref())
    }

    /// One name's bytes as the plugin wrote them; `None` when its name function is absent or
    /// fails (`OptimizerParameter`/`ObserverParameter` kinds do not exist on a model).
    pub fn name_bytes(&self, kind: NameKind, idx: usize) -> Option<Vec<u8>> {
        let (f, function) = match kind {
            NameKind::Parameter => (self.api.parameter_name, "getParameterName"),
            NameKind::State => (self.api.state_name, "getStateName"),
            NameKind::Input => (self.api.input_name, "getInputName"),
            NameKind::Output => (self.api.output_name, "getOutputName"),
            _ => return None,
        };
        let _call = self.api.library().calling(function);
        read_name(f, self.handle, idx)
    }

    /// The raw name function of `kind`, for the connection test.
    pub fn name_fn(&self, kind: NameKind) -> Option<NameFnRef> {
        match kind {
            NameKind::Parameter => self.api.parameter_name,
            NameKind::State => self.api.state_name,
            NameKind::Input => self.api.input_name,
            NameKind::Output => self.api.output_name,
            _ => None,
        }
        .map(NameFnRef)
    }

    /// `getInitialInputs`; `u0` must hold nu values.
    pub fn initial_inputs(&self, u0: &mut Guarded) -> c_int {
        // SAFETY: u0 is sized by the model's input count, with a guard zone behind it.
        unsafe { (self.api.initial_inputs)(self.handle, u0.as_mut_ptr()) }
    }

    /// `getInitialState`; `u` holds nu, `y` ny and `x0` nx values.
    pub fn initial_state(&self, u: &Guarded, y: &Guarded, x0: &mut Guarded) -> c_int {
        // SAFETY: the vectors are sized from the model's counts by the caller, each with a
        // guard zone behind it.
        unsafe { (self.api.initial_state)(self.handle, u.as_ptr(), y.as_ptr(), x0.as_mut_ptr()) }
    }

    /// `getStateType`; `is_algebraic` holds nx values.
    pub fn state_type(&self, is_algebraic: &mut Guarded<c_int>) -> Result<c_int, CallError> {
        let f = self
            .api
            .state_type
            .ok_or(CallError::Unsupported("getStateType"))?;
        let _call = self.api.library().calling("getStateType");
        // SAFETY: the vector is sized by the state count, with a guard zone behind it.
        Ok(unsafe { f(self.handle, is_algebraic.as_mut_ptr()) })
    }

    /// `setParameter`; `p` holds np values.
    pub fn set_parameter(&self, p: &Guarded) -> Result<c_int, CallError> {
        let f = self
            .api
            .set_parameter
            .ok_or(CallError::Unsupported("setParameter"))?;
        // SAFETY: the vector is sized by the parameter count, with a guard zone behind it.
        Ok(unsafe { f(self.handle, p.as_ptr()) })
    }

    /// `getDerivatives`; `x`, `deriv` hold nx values, `u` nu values.
    pub fn derivatives(
        &self,
        x: &Guarded,
        u: &Guarded,
        deriv: &mut Guarded,
        objective: &mut f64,
    ) -> Result<c_int, CallError> {
        let f = self
            .api
            .derivatives
            .ok_or(CallError::Unsupported("getDerivatives"))?;
        // SAFETY: the vectors are sized from the model's counts by the caller, each with a
        // guard zone behind it.
        Ok(unsafe {
            f(
                self.handle,
                x.as_ptr(),
                u.as_ptr(),
                deriv.as_mut_ptr(),
                objective,
            )
        })
    }

    /// Whether the model was handed to an optimizer or observer, which frees it
    /// (specification 5.3, 5.4); the executive then never calls `freeModel` on it.
    pub fn owned_by_plugin(&self) -> bool {
        self.freed
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        if !self.freed {
            // SAFETY: the handle came from this library's createModel and is freed once.
            unsafe { (self.api.free)(self.handle) };
        }
    }
}

// SAFETY: the specification ties a handle to no thread; the executive moves the whole plugin
// set to the RT thread and calls each handle from one thread at a time.
unsafe impl Send for Model {}
