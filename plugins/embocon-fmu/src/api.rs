//! What the adapter needs from an FMU instance, whatever its FMI version: the calls of
//! FMI 2.0 and FMI 3.0 behind one trait ([`Api`]), implemented by [`crate::fmi2`] and
//! [`crate::fmi3`].

use crate::log::Log;

/// A failed FMI call: the function and the status it returned (2 discard, 3 error, 4
/// fatal; -1 for a function the FMU does not have; [`Fail::ADAPTER`] for a failure of the
/// adapter's own, such as its integrator's, where no FMI call failed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fail {
    /// The FMI function, for example `fmi2DoStep`.
    pub func: &'static str,
    /// Its status.
    pub status: i32,
}

impl Fail {
    /// The status of a failure where no FMI call failed: its text quotes no FMU message.
    pub const ADAPTER: i32 = -2;

    /// A failure of the adapter's own, `what` (no FMI call failed).
    ///
    /// # Real-time
    /// Two stores.
    pub const fn adapter(what: &'static str) -> Fail {
        Fail {
            func: what,
            status: Fail::ADAPTER,
        }
    }
}

/// The result of an FMI call.
pub type Res<T = ()> = Result<T, Fail>;

/// The name of an FMI status, with the version's prefix (`fmi2Error`, `fmi3Discard`).
pub fn status_name(func: &str, status: i32) -> String {
    let prefix = if func.starts_with("fmi3") {
        "fmi3"
    } else {
        "fmi2"
    };
    let name = match status {
        0 => "OK",
        1 => "Warning",
        2 => "Discard",
        3 => "Error",
        4 => "Fatal",
        5 => "Pending",
        -1 => return "missing".to_string(),
        _ => return format!("status {status}"),
    };
    format!("{prefix}{name}")
}

/// The outcome of a discrete-state update (`fmi2NewDiscreteStates`,
/// `fmi3UpdateDiscreteStates`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EventInfo {
    /// Another update round is needed.
    pub again: bool,
    /// The FMU asks to stop.
    pub terminate: bool,
    /// The continuous states jumped: read them again.
    pub states_changed: bool,
    /// The next time event, if any.
    pub next_time: Option<f64>,
}

/// The calls of an FMU instance. Every method maps to one FMI function (or, for FMI 2,
/// `enter_initialization` to `fmi2SetupExperiment` plus `fmi2EnterInitializationMode`).
///
/// # Real-time
/// The step-time methods (`set_f64`, `get_f64`, `do_step`, `set_time`, `set_states`,
/// `get_states`, `get_derivatives`, `get_event_indicators`, `completed_integrator_step`,
/// `enter_event_mode`, `update_discrete_states`, `enter_continuous_time_mode`) are one
/// indirect call into the FMU each, with arrays the caller preallocated; the adapter adds
/// no allocation, lock or I/O. What the FMU does inside is the FMU's.
pub trait Api {
    /// The instance's log.
    fn log(&mut self) -> &mut Log;
    /// Nanoseconds spent inside the FMU's functions and the calls made, when the calls
    /// are timed ([`crate::timing::Timed`]); `None` otherwise.
    fn timing(&mut self) -> Option<(u64, u64)> {
        None
    }
    /// Sets real (`Float64`) variables: `values` holds every element of every `vrs`.
    fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Res;
    /// Gets real (`Float64`) variables.
    fn get_f64(&mut self, vrs: &[u32], values: &mut [f64]) -> Res;
    /// Sets `UInt64` variables (FMI 3 only: structural parameters).
    fn set_u64(&mut self, vrs: &[u32], values: &[u64]) -> Res;
    /// Gets `UInt64` variables (FMI 3 only).
    fn get_u64(&mut self, vrs: &[u32], values: &mut [u64]) -> Res;
    /// Enters configuration mode (FMI 3 only).
    fn enter_configuration_mode(&mut self) -> Res;
    /// Leaves configuration mode (FMI 3 only).
    fn exit_configuration_mode(&mut self) -> Res;
    /// Enters initialization mode at `start` with an optional tolerance.
    fn enter_initialization(&mut self, start: f64, tolerance: Option<f64>) -> Res;
    /// Leaves initialization mode.
    fn exit_initialization(&mut self) -> Res;
    /// Back to the instantiated state (`fmi2Reset` / `fmi3Reset`).
    fn reset(&mut self) -> Res;
    /// Ends the simulation (`fmi2Terminate` / `fmi3Terminate`).
    fn terminate(&mut self) -> Res;
    /// One co-simulation step from `t` over `h`.
    fn do_step(&mut self, t: f64, h: f64) -> Res;
    /// Enters event mode (model exchange).
    fn enter_event_mode(&mut self) -> Res;
    /// One discrete-state update in event mode.
    fn update_discrete_states(&mut self) -> Res<EventInfo>;
    /// Enters continuous-time mode.
    fn enter_continuous_time_mode(&mut self) -> Res;
    /// Reports an accepted integrator step; `Ok(true)` asks for event mode (a step
    /// event), `Err` with status 0 never happens.
    fn completed_integrator_step(&mut self) -> Res<(bool, bool)>;
    /// Sets the time (model exchange).
    fn set_time(&mut self, t: f64) -> Res;
    /// Sets the continuous states.
    fn set_states(&mut self, x: &[f64]) -> Res;
    /// Gets the continuous states.
    fn get_states(&mut self, x: &mut [f64]) -> Res;
    /// Gets the state derivatives.
    fn get_derivatives(&mut self, dx: &mut [f64]) -> Res;
    /// Gets the event indicators.
    fn get_event_indicators(&mut self, z: &mut [f64]) -> Res;
    /// The number of continuous states and event indicators, as the instance reports them
    /// (FMI 3; for FMI 2 the modelDescription's).
    fn counts(&mut self) -> Res<(usize, usize)>;
}
