//! Optional functions outside the EMBOCON specification (`include/EMBOCON_Extensions.h`):
//! binding a model to an optimizer or observer, a model's measurement function, and
//! parameter defaults. A library without them works as the specification says; they are
//! looked up by name at setup and never enter the interface tables' symbol lists.

use std::ffi::{c_int, c_uint};

use super::tables::{
    CountFn, DerivativesFn, FreeFn, GetVecFn, InitialStateFn, NameFn, SetVecFn, StateTypeFn,
};
use super::{Handle, LoadedLibrary, ModelApi};

/// `embocon_bind_model(handle, fns, model)`.
pub const BIND_MODEL: &str = "embocon_bind_model";
/// A model's `getOutputs(model, x, u, y)`.
pub const GET_OUTPUTS: &str = "getOutputs";

/// `getOutputs(model, x, u, y)`.
pub type OutputsFn = unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64) -> c_int;
/// `embocon_bind_model(handle, fns, model)`.
pub type BindModelFn = unsafe extern "C" fn(Handle, *const EmbModelFns, Handle) -> c_int;

/// The version of [`EmbModelFns`] this host passes (`EMB_MODEL_FNS_VERSION`).
pub const MODEL_FNS_VERSION: c_uint = 1;

/// `EmbModelFns` of `EMBOCON_Extensions.h`: a model library's functions, NULL (`None`)
/// where the library does not export one.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
#[allow(non_snake_case, missing_docs)]
pub struct EmbModelFns {
    pub version: c_uint,
    pub size: c_uint,
    pub freeModel: Option<FreeFn>,
    pub getParameterCount: Option<CountFn>,
    pub getStateCount: Option<CountFn>,
    pub getInputCount: Option<CountFn>,
    pub getOutputCount: Option<CountFn>,
    pub getStateType: Option<StateTypeFn>,
    pub setParameter: Option<SetVecFn>,
    pub getInitialInputs: Option<GetVecFn>,
    pub getInitialState: Option<InitialStateFn>,
    pub getDerivatives: Option<DerivativesFn>,
    pub getParameterName: Option<NameFn>,
    pub getStateName: Option<NameFn>,
    pub getInputName: Option<NameFn>,
    pub getOutputName: Option<NameFn>,
    pub getOutputs: Option<OutputsFn>,
}

impl EmbModelFns {
    /// The table of a loaded model library.
    pub fn of(api: &ModelApi) -> Self {
        EmbModelFns {
            version: MODEL_FNS_VERSION,
            size: std::mem::size_of::<EmbModelFns>() as c_uint,
            freeModel: Some(api.free),
            getParameterCount: Some(api.parameter_count),
            getStateCount: Some(api.state_count),
            getInputCount: Some(api.input_count),
            getOutputCount: Some(api.output_count),
            getStateType: api.state_type,
            setParameter: api.set_parameter,
            getInitialInputs: Some(api.initial_inputs),
            getInitialState: Some(api.initial_state),
            getDerivatives: api.derivatives,
            getParameterName: api.parameter_name,
            getStateName: api.state_name,
            getInputName: api.input_name,
            getOutputName: api.output_name,
            getOutputs: api.library().symbol::<OutputsFn>(GET_OUTPUTS),
        }
    }
}

/// Whether a model library exports `getOutputs`.
pub fn has_outputs(api: &ModelApi) -> bool {
    api.library().symbol::<OutputsFn>(GET_OUTPUTS).is_some()
}

/// Calls `embocon_bind_model` of `lib` on `handle` with `model`'s library and instance;
/// `None` when `lib` does not export it.
pub(super) fn bind(
    lib: &LoadedLibrary,
    handle: Handle,
    model: &ModelApi,
    model_handle: Handle,
) -> Option<c_int> {
    let f = lib.symbol::<BindModelFn>(BIND_MODEL)?;
    let fns = EmbModelFns::of(model);
    let _call = lib.calling(BIND_MODEL);
    // SAFETY: `f` has the signature the extension header gives; `fns` lives across the call
    // (the plugin copies it), and `handle` and `model_handle` are the instances the create
    // function returned and was given.
    Some(unsafe { f(handle, &fns, model_handle) })
}

/// Calls a `get*ParameterDefaults` function `symbol` of `lib` on `handle`, writing `n`
/// values; `None` when `lib` does not export it, `Err(code)` when it fails.
pub(super) fn defaults(
    lib: &LoadedLibrary,
    symbol: &'static str,
    handle: Handle,
    n: usize,
) -> Option<Result<Vec<f64>, c_int>> {
    let f = lib.symbol::<GetVecFn>(symbol)?;
    // One spare value behind the end, so that a plugin writing one too many is seen.
    let mut v = vec![f64::NAN; n + 1];
    let _call = lib.calling(symbol);
    // SAFETY: `f` has the signature of the extension header; `v` holds `n` writable values
    // (plus one spare), as many as the matching count function reported.
    let rc = unsafe { f(handle, v.as_mut_ptr()) };
    v.truncate(n);
    Some(if rc == 0 { Ok(v) } else { Err(rc) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_the_layout_of_the_header() {
        // two unsigned ints, then 15 function pointers, as EMBOCON_Extensions.h declares
        assert_eq!(std::mem::size_of::<EmbModelFns>(), 8 + 15 * 8);
        assert_eq!(std::mem::offset_of!(EmbModelFns, freeModel), 8);
        assert_eq!(std::mem::offset_of!(EmbModelFns, getOutputs), 8 + 14 * 8);
    }
}
