//! The typed function tables of the four interfaces, resolved from a library's own handle.

use std::ffi::{c_char, c_int};
use std::path::Path;
use std::sync::Arc;

use super::{EmbSize, Handle, LoadError, LoadedLibrary, Role};

/// Declares a function-pointer table: required entries fail the load, optional entries are
/// `Option`s whose absence is recorded in `missing`.
macro_rules! api_table {
    (
        $(#[$meta:meta])*
        $name:ident {
            required { $($rf:ident : $rsym:literal => $rty:ty,)* }
            optional { $($of:ident : $osym:literal => $oty:ty,)* }
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug)]
        pub struct $name {
            lib: Arc<LoadedLibrary>,
            $(pub(crate) $rf: $rty,)*
            $(pub(crate) $of: Option<$oty>,)*
            missing: Vec<&'static str>,
        }

        impl $name {
            /// Every C symbol of this interface, required ones first.
            pub const SYMBOLS: &'static [&'static str] = &[$($rsym,)* $($osym,)*];
            /// The symbols the cycle needs; a library without one of them fails to load.
            pub const REQUIRED: &'static [&'static str] = &[$($rsym,)*];

            /// Resolves the interface from `lib`'s own handle.
            pub fn resolve(lib: Arc<LoadedLibrary>) -> Result<Self, LoadError> {
                let mut missing = Vec::new();
                $(
                    let $rf = lib.symbol::<$rty>($rsym).ok_or_else(|| LoadError::MissingSymbol {
                        role: lib.role(),
                        path: lib.path().to_path_buf(),
                        located: lib.located().clone(),
                        symbol: $rsym,
                        exports: lib.interfaces(),
                    })?;
                )*
                $(
                    let $of = lib.symbol::<$oty>($osym);
                    if $of.is_none() {
                        missing.push($osym);
                    }
                )*
                Ok($name { lib, $($rf,)* $($of,)* missing })
            }

            /// Resolves the interface leniently, for the connection test only: an absent
            /// required function is recorded in `missing` like an optional one and replaced by
            /// a stub that does nothing and returns NULL, 0 or -1. The connection test asks
            /// [`Self::has`] before every call; a run never uses a table made this way.
            pub fn resolve_lenient(lib: Arc<LoadedLibrary>) -> Self {
                let mut missing = Vec::new();
                $(
                    let $rf = lib.symbol::<$rty>($rsym).unwrap_or_else(|| {
                        missing.push($rsym);
                        <$rty as Absent>::STUB
                    });
                )*
                $(
                    let $of = lib.symbol::<$oty>($osym);
                    if $of.is_none() {
                        missing.push($osym);
                    }
                )*
                $name { lib, $($rf,)* $($of,)* missing }
            }

            /// Opens `path` and resolves the interface.
            pub fn load(role: Role, path: &Path) -> Result<Arc<Self>, LoadError> {
                Ok(Arc::new(Self::resolve(Arc::new(LoadedLibrary::open(role, path)?))?))
            }

            /// The optional functions the library does not export (with
            /// [`Self::resolve_lenient`], the absent required ones too).
            pub fn missing(&self) -> &[&'static str] {
                &self.missing
            }

            /// Whether `symbol` is exported by the library.
            pub fn has(&self, symbol: &str) -> bool {
                Self::SYMBOLS.contains(&symbol) && !self.missing.contains(&symbol)
            }

            /// The library.
            pub fn library(&self) -> &LoadedLibrary {
                &self.lib
            }
        }
    };
}

pub(super) type CreateFn = unsafe extern "C" fn() -> Handle;
pub(super) type CreateFromModelFn = unsafe extern "C" fn(Handle) -> Handle;
pub(super) type FreeFn = unsafe extern "C" fn(Handle);
pub(super) type CountFn = unsafe extern "C" fn(Handle) -> EmbSize;
pub(super) type StateTypeFn = unsafe extern "C" fn(Handle, *mut c_int) -> c_int;
pub(super) type SetVecFn = unsafe extern "C" fn(Handle, *const f64) -> c_int;
pub(super) type GetVecFn = unsafe extern "C" fn(Handle, *mut f64) -> c_int;
pub(super) type InitialStateFn =
    unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64) -> c_int;
pub(super) type DerivativesFn =
    unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64, *mut f64) -> c_int;
pub(super) type NameFn =
    unsafe extern "C" fn(Handle, c_int, *mut c_char, usize, *mut usize) -> c_int;
pub(super) type InitContextFn = unsafe extern "C" fn(Handle) -> Handle;
pub(super) type CloneContextFn = unsafe extern "C" fn(Handle, Handle) -> Handle;
pub(super) type FreeContextFn = unsafe extern "C" fn(Handle, Handle);
pub(super) type SetModelParamFn =
    unsafe extern "C" fn(Handle, Handle, *const f64, *const c_int) -> c_int;
pub(super) type SetUncertaintyFn =
    unsafe extern "C" fn(Handle, *const c_int, *const f64, *const f64, *const f64) -> c_int;
pub(super) type SetCtxVecFn = unsafe extern "C" fn(Handle, Handle, *const f64) -> c_int;
pub(super) type OptStepFn =
    unsafe extern "C" fn(Handle, Handle, *const f64, *const f64, *mut f64) -> c_int;
pub(super) type ObsStepFn =
    unsafe extern "C" fn(Handle, Handle, *const f64, *const f64, *const f64, *mut f64) -> c_int;
pub(super) type DetailsFn = unsafe extern "C" fn(
    Handle,
    Handle,
    EmbSize,
    *mut EmbSize,
    *mut f64,
    *mut f64,
    *mut f64,
) -> c_int;
pub(super) type InitSimFn = unsafe extern "C" fn(Handle);
pub(super) type SimStepFn = unsafe extern "C" fn(Handle, *const f64, *mut f64, *mut f64) -> c_int;

/// A stand-in for an absent required function in a table made by `resolve_lenient` (the
/// connection test): it touches nothing and returns NULL, 0 or -1, never success.
trait Absent: Copy {
    const STUB: Self;
}

macro_rules! absent_stub {
    ($($ty:ty => fn($($at:ty),*) -> $rt:ty { $ret:expr })*) => {
        $(
            impl Absent for $ty {
                const STUB: Self = {
                    extern "C" fn stub($(_: $at),*) -> $rt {
                        $ret
                    }
                    stub
                };
            }
        )*
    };
}

absent_stub! {
    CreateFn => fn() -> Handle { std::ptr::null_mut() }
    CreateFromModelFn => fn(Handle) -> Handle { std::ptr::null_mut() } // = InitContextFn
    FreeFn => fn(Handle) -> () { () } // = InitSimFn
    CountFn => fn(Handle) -> EmbSize { 0 }
    GetVecFn => fn(Handle, *mut f64) -> c_int { -1 }
    InitialStateFn => fn(Handle, *const f64, *const f64, *mut f64) -> c_int { -1 }
    FreeContextFn => fn(Handle, Handle) -> () { () }
    OptStepFn => fn(Handle, Handle, *const f64, *const f64, *mut f64) -> c_int { -1 }
    ObsStepFn => fn(Handle, Handle, *const f64, *const f64, *const f64, *mut f64) -> c_int { -1 }
    SimStepFn => fn(Handle, *const f64, *mut f64, *mut f64) -> c_int { -1 }
}

api_table! {
    /// The Model interface (specification 5.2), 15 functions.
    ModelApi {
        required {
            create: "createModel" => CreateFn,
            free: "freeModel" => FreeFn,
            parameter_count: "getParameterCount" => CountFn,
            state_count: "getStateCount" => CountFn,
            input_count: "getInputCount" => CountFn,
            output_count: "getOutputCount" => CountFn,
            initial_inputs: "getInitialInputs" => GetVecFn,
            initial_state: "getInitialState" => InitialStateFn,
        }
        optional {
            state_type: "getStateType" => StateTypeFn,
            set_parameter: "setParameter" => SetVecFn,
            derivatives: "getDerivatives" => DerivativesFn,
            parameter_name: "getParameterName" => NameFn,
            state_name: "getStateName" => NameFn,
            input_name: "getInputName" => NameFn,
            output_name: "getOutputName" => NameFn,
        }
    }
}

api_table! {
    /// The Optimizer interface (specification 5.3), 21 functions.
    OptimizerApi {
        required {
            create: "createOptimizer" => CreateFromModelFn,
            free: "freeOptimizer" => FreeFn,
            init_context: "initOptContext" => InitContextFn,
            free_context: "freeOptContext" => FreeContextFn,
            model_parameter_count: "getOptModelParameterCount" => CountFn,
            model_state_count: "getOptModelStateCount" => CountFn,
            model_input_count: "getOptModelInputCount" => CountFn,
            model_output_count: "getOptModelOutputCount" => CountFn,
            parameter_count: "getOptParameterCount" => CountFn,
            step: "makeOptStep" => OptStepFn,
        }
        optional {
            clone_context: "cloneOptContext" => CloneContextFn,
            model_state_type: "getOptModelStateType" => StateTypeFn,
            set_model_parameter: "setOptModelParameter" => SetModelParamFn,
            set_model_parameter_uncertainty: "setOptModelParameterUncertainty" => SetUncertaintyFn,
            set_parameter: "setOptParameter" => SetCtxVecFn,
            step_details: "getOptStepDetails" => DetailsFn,
            model_parameter_name: "getOptModelParameterName" => NameFn,
            model_state_name: "getOptModelStateName" => NameFn,
            model_input_name: "getOptModelInputName" => NameFn,
            model_output_name: "getOptModelOutputName" => NameFn,
            parameter_name: "getOptParameterName" => NameFn,
        }
    }
}

api_table! {
    /// The Observer interface (specification 5.4), 21 functions.
    ObserverApi {
        required {
            create: "createObserver" => CreateFromModelFn,
            free: "freeObserver" => FreeFn,
            init_context: "initObsContext" => InitContextFn,
            free_context: "freeObsContext" => FreeContextFn,
            model_parameter_count: "getObsModelParameterCount" => CountFn,
            model_state_count: "getObsModelStateCount" => CountFn,
            model_input_count: "getObsModelInputCount" => CountFn,
            model_output_count: "getObsModelOutputCount" => CountFn,
            parameter_count: "getObsParameterCount" => CountFn,
            step: "makeObsStep" => ObsStepFn,
        }
        optional {
            clone_context: "cloneObsContext" => CloneContextFn,
            model_state_type: "getObsModelStateType" => StateTypeFn,
            set_model_parameter: "setObsModelParameter" => SetModelParamFn,
            set_model_parameter_uncertainty: "setObsModelParameterUncertainty" => SetUncertaintyFn,
            set_parameter: "setObsParameter" => SetCtxVecFn,
            step_details: "getObsStepDetails" => DetailsFn,
            model_parameter_name: "getObsModelParameterName" => NameFn,
            model_state_name: "getObsModelStateName" => NameFn,
            model_input_name: "getObsModelInputName" => NameFn,
            model_output_name: "getObsModelOutputName" => NameFn,
            parameter_name: "getObsParameterName" => NameFn,
        }
    }
}

api_table! {
    /// The SimulationApplication interface (specification 5.5), 8 functions.
    SimulationApi {
        required {
            create: "createSimApp" => CreateFn,
            free: "freeSimApp" => FreeFn,
            init: "initSimApp" => InitSimFn,
            step: "makeSimStep" => SimStepFn,
            parameter_count: "getSimParameterCount" => CountFn,
            state_count: "getSimStateCount" => CountFn,
        }
        optional {
            true_states: "getTrueStates" => GetVecFn,
            true_parameters: "getTrueParameters" => GetVecFn,
        }
    }
}
