//! The FMI 2.0 C functions of the crane FMU, co-simulation and model exchange, declared from
//! the standard (FMI 2.0.4, `fmi2Functions.h`). Every function an importer may look up is
//! exported; the model-exchange functions have no events to report. What the FMU does not
//! support (FMU state, directional derivatives, input derivatives, asynchronous
//! steps, Integer/Boolean/String variables) returns `fmi2Error` with a log message.
// The functions are the standard's, documented there; their safety contract is the C caller's.
#![allow(unsafe_code, non_snake_case, missing_docs, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::ptr;

use crate::{Crane, GUID};

type Component = *mut c_void;
type Status = c_int;
const OK: Status = 0;
const ERROR: Status = 3;

type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: *const c_void,
    component_environment: *mut c_void,
}

struct Instance {
    cb: CallbackFunctions,
    name: CString,
    crane: Crane,
}

impl Instance {
    fn log(&self, status: Status, msg: &str) {
        if let Some(logger) = self.cb.logger {
            let msg = CString::new(msg.replace('%', "%%")).unwrap_or_default();
            // SAFETY: the importer's logger, called with its environment and NUL-terminated
            // strings; the message has no conversion specifications left ('%' doubled).
            unsafe {
                logger(
                    self.cb.component_environment,
                    self.name.as_ptr(),
                    status,
                    c"crane".as_ptr(),
                    msg.as_ptr(),
                )
            };
        }
    }
}

/// The instance behind a component.
///
/// # Safety
/// `c` must be NULL or a live component from `fmi2Instantiate`.
unsafe fn inst<'a>(c: Component) -> Option<&'a mut Instance> {
    // SAFETY: per the caller, NULL or a live `Box<Instance>` made by `fmi2Instantiate`.
    unsafe { c.cast::<Instance>().as_mut() }
}

fn status(r: Result<(), String>, i: &Instance) -> Status {
    match r {
        Ok(()) => OK,
        Err(e) => {
            i.log(ERROR, &e);
            ERROR
        }
    }
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    _resources: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    _logging_on: c_int,
) -> Component {
    // SAFETY: the importer passes its callbacks (or NULL) and NUL-terminated strings.
    let Some(cb) = (unsafe { functions.as_ref() }).copied() else {
        return ptr::null_mut();
    };
    let name = if name.is_null() {
        CString::default()
    } else {
        // SAFETY: NUL-terminated per the standard.
        unsafe { CStr::from_ptr(name) }.to_owned()
    };
    let i = Instance {
        cb,
        name,
        crane: Crane::default(),
    };
    if fmu_type != 0 && fmu_type != 1 {
        i.log(ERROR, &format!("unknown fmi2Type {fmu_type}"));
        return ptr::null_mut();
    }
    let g = (!guid.is_null()).then(|| {
        // SAFETY: non-NULL, and NUL-terminated per the standard.
        unsafe { CStr::from_ptr(guid) }
            .to_string_lossy()
            .into_owned()
    });
    if g.as_deref() != Some(GUID) {
        i.log(
            ERROR,
            &format!("wrong GUID {:?}, expected {GUID}", g.unwrap_or_default()),
        );
        return ptr::null_mut();
    }
    Box::into_raw(Box::new(i)).cast()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
    if !c.is_null() {
        // SAFETY: made by `Box::into_raw` in fmi2Instantiate, freed once.
        drop(unsafe { Box::from_raw(c.cast::<Instance>()) });
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    _c: Component,
    _on: c_int,
    _n: usize,
    _cats: *const *const c_char,
) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    _c: Component,
    _tol_defined: c_int,
    _tol: f64,
    _start: f64,
    _stop_defined: c_int,
    _stop: f64,
) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(_c: Component) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    let r = i.crane.initialize();
    status(r, i)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(_c: Component) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Component) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    i.crane = Crane::default();
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Component,
    vr: *const c_uint,
    n: usize,
    value: *mut f64,
) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    for k in 0..n {
        // SAFETY: `vr` and `value` hold `n` elements per the standard.
        let r = unsafe { *vr.add(k) };
        match i.crane.get(r) {
            // SAFETY: as above.
            Some(v) => unsafe { *value.add(k) = v },
            None => return status(Err(format!("no variable has value reference {r}")), i),
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Component,
    vr: *const c_uint,
    n: usize,
    value: *const f64,
) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    for k in 0..n {
        // SAFETY: `vr` and `value` hold `n` elements per the standard.
        let (r, v) = unsafe { (*vr.add(k), *value.add(k)) };
        if let Err(e) = i.crane.set(r, v) {
            return status(Err(format!("value reference {r}: {e}")), i);
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: Component, _t: f64, h: f64, _no_set_prior: c_int) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    let r = i.crane.step(h).map_err(str::to_string);
    status(r, i)
}

/// `fmi2EventInfo`.
#[repr(C)]
pub struct EventInfo {
    new_discrete_states_needed: c_int,
    terminate_simulation: c_int,
    nominals_of_continuous_states_changed: c_int,
    values_of_continuous_states_changed: c_int,
    next_event_time_defined: c_int,
    next_event_time: f64,
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterEventMode(_c: Component) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(_c: Component) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2NewDiscreteStates(c: Component, info: *mut EventInfo) -> Status {
    // SAFETY: the importer's component, and its event info (or NULL).
    let (Some(_), Some(info)) = (unsafe { inst(c) }, unsafe { info.as_mut() }) else {
        return ERROR;
    };
    *info = EventInfo {
        new_discrete_states_needed: 0,
        terminate_simulation: 0,
        nominals_of_continuous_states_changed: 0,
        values_of_continuous_states_changed: 0,
        next_event_time_defined: 0,
        next_event_time: 0.0,
    };
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    _c: Component,
    _no_set_prior: c_int,
    enter_event_mode: *mut c_int,
    terminate: *mut c_int,
) -> Status {
    // SAFETY: the importer's out-arguments (or NULL).
    unsafe {
        if let Some(e) = enter_event_mode.as_mut() {
            *e = 0;
        }
        if let Some(t) = terminate.as_mut() {
            *t = 0;
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetTime(_c: Component, _t: f64) -> Status {
    OK
}

/// The slice of `n` values at `p`, or `None` for NULL with `n > 0`.
///
/// # Safety
/// `p` must be NULL or point to `n` values.
unsafe fn values<'a>(p: *const f64, n: usize) -> Option<&'a [f64]> {
    if n == 0 {
        return Some(&[]);
    }
    // SAFETY: per the caller, `n` readable values, or NULL.
    (!p.is_null()).then(|| unsafe { std::slice::from_raw_parts(p, n) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetContinuousStates(c: Component, x: *const f64, n: usize) -> Status {
    // SAFETY: the importer's component and `n` states.
    let (Some(i), Some(x)) = (unsafe { inst(c) }, unsafe { values(x, n) }) else {
        return ERROR;
    };
    let r = i.crane.set_states(x).map_err(str::to_string);
    status(r, i)
}

/// Copies `from` to the importer's `n` values at `to`.
///
/// # Safety
/// `to` must be NULL or point to `n` writable values.
unsafe fn copy_out(i: &Instance, from: &[f64], to: *mut f64, n: usize) -> Status {
    if n != from.len() || (n > 0 && to.is_null()) {
        return status(
            Err(format!(
                "{n} values asked for, the crane has {}",
                from.len()
            )),
            i,
        );
    }
    // SAFETY: per the caller, `n` writable values, `n == from.len()`.
    unsafe { ptr::copy_nonoverlapping(from.as_ptr(), to, n) };
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetContinuousStates(c: Component, x: *mut f64, n: usize) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    // SAFETY: `n` writable values per the standard.
    unsafe { copy_out(i, i.crane.states(), x, n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDerivatives(c: Component, dx: *mut f64, n: usize) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    // SAFETY: `n` writable values per the standard.
    unsafe { copy_out(i, i.crane.derivatives(), dx, n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
    c: Component,
    x: *mut f64,
    n: usize,
) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    // SAFETY: `n` writable values per the standard.
    unsafe { copy_out(i, &[1.0; crane_physics::NX], x, n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetEventIndicators(c: Component, _z: *mut f64, n: usize) -> Status {
    // SAFETY: the importer's component.
    let Some(i) = (unsafe { inst(c) }) else {
        return ERROR;
    };
    if n == 0 {
        OK
    } else {
        status(
            Err(format!(
                "{n} event indicators asked for, the crane has none"
            )),
            i,
        )
    }
}

/// Functions the crane FMU does not support: they log why and return `fmi2Error`.
macro_rules! unsupported {
    ($($name:ident($($arg:ty),*);)*) => {
        $(
            #[no_mangle]
            pub unsafe extern "C" fn $name(c: Component $(, _: $arg)*) -> Status {
                // SAFETY: the importer's component (or NULL).
                if let Some(i) = unsafe { inst(c) } {
                    i.log(ERROR, concat!(stringify!($name), " is not supported by the crane FMU"));
                }
                ERROR
            }
        )*
    };
}

unsupported! {
    fmi2GetInteger(*const c_uint, usize, *mut c_int);
    fmi2GetBoolean(*const c_uint, usize, *mut c_int);
    fmi2GetString(*const c_uint, usize, *mut *const c_char);
    fmi2SetInteger(*const c_uint, usize, *const c_int);
    fmi2SetBoolean(*const c_uint, usize, *const c_int);
    fmi2SetString(*const c_uint, usize, *const *const c_char);
    fmi2GetFMUstate(*mut *mut c_void);
    fmi2SetFMUstate(*mut c_void);
    fmi2FreeFMUstate(*mut *mut c_void);
    fmi2SerializedFMUstateSize(*mut c_void, *mut usize);
    fmi2SerializeFMUstate(*mut c_void, *mut c_char, usize);
    fmi2DeSerializeFMUstate(*const c_char, usize, *mut *mut c_void);
    fmi2GetDirectionalDerivative(*const c_uint, usize, *const c_uint, usize, *const f64, *mut f64);
    fmi2SetRealInputDerivatives(*const c_uint, usize, *const c_int, *const f64);
    fmi2GetRealOutputDerivatives(*const c_uint, usize, *const c_int, *mut f64);
    fmi2CancelStep();
    fmi2GetStatus(c_int, *mut c_int);
    fmi2GetRealStatus(c_int, *mut f64);
    fmi2GetIntegerStatus(c_int, *mut c_int);
    fmi2GetBooleanStatus(c_int, *mut c_int);
    fmi2GetStringStatus(c_int, *mut *const c_char);
}
