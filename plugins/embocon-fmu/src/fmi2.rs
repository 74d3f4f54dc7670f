//! FMI 2.0: the C functions the adapter calls, declared from the standard (FMI 2.0.4,
//! `fmi2FunctionTypes.h`), loaded from the FMU's binary, and the instance behind [`Api`].
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_uint, c_void, CString};
use std::path::Path;

use crate::api::{Api, EventInfo, Fail, Res};
use crate::call::{fmi_call, instantiate_failed, sym, Symbols};
use crate::log::Log;

type Component = *mut c_void;
type Status = c_int;
type Boolean = c_int;
type Vr = c_uint;

/// `fmi2CallbackFunctions`. The logger is C-variadic, so it is kept as an untyped pointer.
#[repr(C)]
struct CallbackFunctions {
    logger: *const c_void,
    allocate_memory: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    free_memory: unsafe extern "C" fn(*mut c_void),
    step_finished: *const c_void,
    component_environment: *mut c_void,
}

/// `fmi2EventInfo`.
#[repr(C)]
#[derive(Default)]
struct RawEventInfo {
    new_discrete_states_needed: Boolean,
    terminate_simulation: Boolean,
    nominals_of_continuous_states_changed: Boolean,
    values_of_continuous_states_changed: Boolean,
    next_event_time_defined: Boolean,
    next_event_time: f64,
}

extern "C" {
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

type Instantiate = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const CallbackFunctions,
    Boolean,
    Boolean,
) -> Component;
type FreeInstance = unsafe extern "C" fn(Component);
type SetupExperiment = unsafe extern "C" fn(Component, Boolean, f64, f64, Boolean, f64) -> Status;
type Plain = unsafe extern "C" fn(Component) -> Status;
type SetReal = unsafe extern "C" fn(Component, *const Vr, usize, *const f64) -> Status;
type GetReal = unsafe extern "C" fn(Component, *const Vr, usize, *mut f64) -> Status;
type DoStep = unsafe extern "C" fn(Component, f64, f64, Boolean) -> Status;
type NewDiscreteStates = unsafe extern "C" fn(Component, *mut RawEventInfo) -> Status;
type CompletedIntegratorStep =
    unsafe extern "C" fn(Component, Boolean, *mut Boolean, *mut Boolean) -> Status;
type SetTime = unsafe extern "C" fn(Component, f64) -> Status;
type SetStates = unsafe extern "C" fn(Component, *const f64, usize) -> Status;
type GetArray = unsafe extern "C" fn(Component, *mut f64, usize) -> Status;

/// The interface an instance is made for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `fmi2ModelExchange`.
    ModelExchange,
    /// `fmi2CoSimulation`.
    CoSimulation,
}

struct Functions {
    free_instance: FreeInstance,
    setup_experiment: SetupExperiment,
    enter_initialization_mode: Plain,
    exit_initialization_mode: Plain,
    terminate: Plain,
    reset: Plain,
    set_real: SetReal,
    get_real: GetReal,
    do_step: Option<DoStep>,
    enter_event_mode: Option<Plain>,
    new_discrete_states: Option<NewDiscreteStates>,
    enter_continuous_time_mode: Option<Plain>,
    completed_integrator_step: Option<CompletedIntegratorStep>,
    set_time: Option<SetTime>,
    set_continuous_states: Option<SetStates>,
    get_continuous_states: Option<GetArray>,
    get_derivatives: Option<GetArray>,
    get_event_indicators: Option<GetArray>,
}

/// An FMI 2.0 instance with its library.
pub struct Instance {
    f: Functions,
    c: Component,
    kind: Kind,
    nx: usize,
    nz: usize,
    /// Kept alive for the FMU: it holds the pointer.
    _callbacks: Box<CallbackFunctions>,
    log: Log,
    _lib: libloading::os::unix::Library,
}

fn flag(b: bool) -> Boolean {
    Boolean::from(b)
}

impl Instance {
    /// Loads `binary`, resolves every function `kind` needs and instantiates it.
    ///
    /// Errors are one line without the FMU's name (the caller adds it).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        binary: &Path,
        kind: Kind,
        instance_name: &str,
        guid: &str,
        resources: &Path,
        nx: usize,
        nz: usize,
        log: Log,
    ) -> Result<Instance, String> {
        let lib = crate::call::load(binary)?;
        let mut syms = Symbols::new(&lib);
        let me = kind == Kind::ModelExchange;
        let cs = kind == Kind::CoSimulation;
        let instantiate: Option<Instantiate> = sym!(syms, true, "fmi2Instantiate");
        let free_instance: Option<FreeInstance> = sym!(syms, true, "fmi2FreeInstance");
        let setup_experiment: Option<SetupExperiment> = sym!(syms, true, "fmi2SetupExperiment");
        let enter_init: Option<Plain> = sym!(syms, true, "fmi2EnterInitializationMode");
        let exit_init: Option<Plain> = sym!(syms, true, "fmi2ExitInitializationMode");
        let terminate: Option<Plain> = sym!(syms, true, "fmi2Terminate");
        let reset: Option<Plain> = sym!(syms, true, "fmi2Reset");
        let set_real: Option<SetReal> = sym!(syms, true, "fmi2SetReal");
        let get_real: Option<GetReal> = sym!(syms, true, "fmi2GetReal");
        let do_step: Option<DoStep> = sym!(syms, cs, "fmi2DoStep");
        let enter_event_mode: Option<Plain> = sym!(syms, me, "fmi2EnterEventMode");
        let new_discrete_states: Option<NewDiscreteStates> =
            sym!(syms, me, "fmi2NewDiscreteStates");
        let enter_ct: Option<Plain> = sym!(syms, me, "fmi2EnterContinuousTimeMode");
        let completed: Option<CompletedIntegratorStep> =
            sym!(syms, me, "fmi2CompletedIntegratorStep");
        let set_time: Option<SetTime> = sym!(syms, me, "fmi2SetTime");
        let set_states: Option<SetStates> = sym!(syms, me, "fmi2SetContinuousStates");
        let get_states: Option<GetArray> = sym!(syms, me, "fmi2GetContinuousStates");
        let get_derivatives: Option<GetArray> = sym!(syms, me, "fmi2GetDerivatives");
        let get_indicators: Option<GetArray> = sym!(syms, me, "fmi2GetEventIndicators");
        let role = if me {
            "model exchange"
        } else {
            "co-simulation"
        };
        let (
            Some(instantiate),
            Some(free_instance),
            Some(setup_experiment),
            Some(enter_initialization_mode),
            Some(exit_initialization_mode),
            Some(terminate),
            Some(reset),
            Some(set_real),
            Some(get_real),
        ) = (
            instantiate,
            free_instance,
            setup_experiment,
            enter_init,
            exit_init,
            terminate,
            reset,
            set_real,
            get_real,
        )
        else {
            return Err(syms.lacks("2.0", role));
        };
        syms.complete("2.0", role)?;
        let f = Functions {
            free_instance,
            setup_experiment,
            enter_initialization_mode,
            exit_initialization_mode,
            terminate,
            reset,
            set_real,
            get_real,
            do_step,
            enter_event_mode,
            new_discrete_states,
            enter_continuous_time_mode: enter_ct,
            completed_integrator_step: completed,
            set_time,
            set_continuous_states: set_states,
            get_continuous_states: get_states,
            get_derivatives,
            get_event_indicators: get_indicators,
        };
        let callbacks = Box::new(CallbackFunctions {
            logger: Log::fmi2_logger(),
            allocate_memory: calloc,
            free_memory: free,
            step_finished: std::ptr::null(),
            component_environment: log.env(),
        });
        let name = CString::new(instance_name).map_err(|_| "instance name with NUL".to_string())?;
        let guid_c = CString::new(guid).map_err(|_| "guid with a NUL byte".to_string())?;
        let uri = CString::new(format!("file://{}", resources.display()))
            .map_err(|_| "resource path with a NUL byte".to_string())?;
        let fmu_type = match kind {
            Kind::ModelExchange => 0,
            Kind::CoSimulation => 1,
        };
        // SAFETY: every pointer is a NUL-terminated string or the boxed callbacks, all of
        // which outlive the instance (the instance is freed in `Drop` before them).
        let c = unsafe {
            instantiate(
                name.as_ptr(),
                fmu_type,
                guid_c.as_ptr(),
                uri.as_ptr(),
                &*callbacks,
                0,
                0,
            )
        };
        if c.is_null() {
            return Err(instantiate_failed("fmi2Instantiate", &log));
        }
        Ok(Instance {
            f,
            c,
            kind,
            nx,
            nz,
            _callbacks: callbacks,
            log,
            _lib: lib,
        })
    }
}

impl Api for Instance {
    fn log(&mut self) -> &mut Log {
        &mut self.log
    }

    fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Res {
        debug_assert_eq!(vrs.len(), values.len());
        let n = vrs.len();
        fmi_call!(
            self.f.set_real,
            "fmi2SetReal"(self.c, vrs.as_ptr(), n, values.as_ptr())
        )
    }

    fn get_f64(&mut self, vrs: &[u32], values: &mut [f64]) -> Res {
        debug_assert_eq!(vrs.len(), values.len());
        let n = vrs.len();
        fmi_call!(
            self.f.get_real,
            "fmi2GetReal"(self.c, vrs.as_ptr(), n, values.as_mut_ptr())
        )
    }

    fn set_u64(&mut self, _vrs: &[u32], _values: &[u64]) -> Res {
        Err(Fail {
            func: "fmi2SetUInt64 (not in FMI 2.0)",
            status: -1,
        })
    }

    fn get_u64(&mut self, _vrs: &[u32], _values: &mut [u64]) -> Res {
        Err(Fail {
            func: "fmi2GetUInt64 (not in FMI 2.0)",
            status: -1,
        })
    }

    fn enter_configuration_mode(&mut self) -> Res {
        Ok(())
    }

    fn exit_configuration_mode(&mut self) -> Res {
        Ok(())
    }

    fn enter_initialization(&mut self, start: f64, tolerance: Option<f64>) -> Res {
        let (defined, tol) = (flag(tolerance.is_some()), tolerance.unwrap_or(0.0));
        fmi_call!(
            self.f.setup_experiment,
            "fmi2SetupExperiment"(self.c, defined, tol, start, 0, 0.0)
        )?;
        fmi_call!(
            self.f.enter_initialization_mode,
            "fmi2EnterInitializationMode"(self.c)
        )
    }

    fn do_step(&mut self, t: f64, h: f64) -> Res {
        fmi_call!(optional self.f.do_step, "fmi2DoStep"(self.c, t, h, 1))
    }

    fn update_discrete_states(&mut self) -> Res<EventInfo> {
        let mut raw = RawEventInfo::default();
        fmi_call!(optional self.f.new_discrete_states, "fmi2NewDiscreteStates"(self.c, &mut raw))?;
        Ok(EventInfo {
            again: raw.new_discrete_states_needed != 0,
            terminate: raw.terminate_simulation != 0,
            states_changed: raw.values_of_continuous_states_changed != 0,
            next_time: (raw.next_event_time_defined != 0).then_some(raw.next_event_time),
        })
    }

    fn completed_integrator_step(&mut self) -> Res<(bool, bool)> {
        let (mut event, mut stop) = (0, 0);
        fmi_call!(
            optional self.f.completed_integrator_step,
            "fmi2CompletedIntegratorStep"(self.c, 1, &mut event, &mut stop)
        )?;
        Ok((event != 0, stop != 0))
    }

    crate::call::shared_calls!(
        self.c,
        "fmi2ExitInitializationMode",
        "fmi2Reset",
        "fmi2Terminate",
        "fmi2EnterEventMode",
        "fmi2EnterContinuousTimeMode",
        "fmi2SetTime",
        "fmi2SetContinuousStates",
        "fmi2GetContinuousStates",
        "fmi2GetDerivatives",
        "fmi2GetEventIndicators"
    );

    fn counts(&mut self) -> Res<(usize, usize)> {
        let _ = self.kind;
        Ok((self.nx, self.nz))
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: `c` came from fmi2Instantiate and is freed once; the callbacks and the
        // log it points to are dropped after this (fields drop after `drop`).
        unsafe { (self.f.free_instance)(self.c) };
    }
}
