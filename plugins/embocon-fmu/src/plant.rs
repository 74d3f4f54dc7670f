//! The plant role: an FMU behind the SimulationApplication interface.

use embocon_sdk::{ErrorCode, SimDims, Simulation};

use crate::api::{Api, Fail};
use crate::fmu::{event_iteration, fail_text, kept_fail_text, line, Fmu, Role};
use crate::settings::{Interface, Settings};
use embocon_ode::{Dopri5, Error, Stop, System};

/// The environment variable naming the plant's FMU or settings file.
pub const SIM_ENV: &str = "EMBOCON_FMU_SIM";

/// The model-exchange part of a plant: the integrator and the state.
struct Me {
    ode: Dopri5,
    x: Vec<f64>,
    next_time: Option<f64>,
}

/// An FMU's model-exchange equations as an ODE for [`Dopri5`].
struct Equations<'a> {
    api: &'a mut dyn Api,
}

impl System for Equations<'_> {
    type Error = Fail;

    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), Fail> {
        self.api.set_time(t)?;
        self.api.set_states(x)?;
        self.api.get_derivatives(dx)
    }

    fn indicators(&mut self, t: f64, x: &[f64], z: &mut [f64]) -> Result<(), Fail> {
        self.api.set_time(t)?;
        self.api.set_states(x)?;
        self.api.get_event_indicators(z)
    }

    fn accepted(&mut self, t: f64, x: &[f64]) -> Result<bool, Fail> {
        self.api.set_time(t)?;
        self.api.set_states(x)?;
        let (event, stop) = self.api.completed_integrator_step()?;
        if stop {
            return Err(Fail {
                func: "terminateSimulation from fmi*CompletedIntegratorStep",
                status: 3,
            });
        }
        Ok(event)
    }
}

/// The first failure during steps, printed at free.
#[derive(Clone, Copy, Debug)]
struct StepFailure {
    fail: Fail,
    t: f64,
}

/// An FMU as the plant.
pub struct FmuPlant {
    fmu: Fmu,
    h: f64,
    t0: f64,
    k: u64,
    me: Option<Me>,
    failure: Option<StepFailure>,
    stepped: bool,
    /// With `EMBOCON_FMU_TIMING`: each step's time, in `makeSimStep` and inside the FMU.
    timing: Option<crate::timing::StepTimes>,
    /// The true states and parameters after the last step (the trait's getters take
    /// `&self`, reading the FMU needs it mutably).
    xtrue: Vec<f64>,
    ptrue: Vec<f64>,
}

impl FmuPlant {
    /// Opens the plant from its settings. The error is the line to print.
    pub fn open(settings: Settings, origin: &str) -> Result<FmuPlant, String> {
        let name = settings.fmu.display().to_string();
        let fmu = Fmu::open(settings.clone(), Role::Plant, origin).map_err(|e| line(&name, &e))?;
        let h = settings.step_s.or(fmu.desc.step_size).ok_or_else(|| {
            line(
                &name,
                "no step_s in the settings and no DefaultExperiment stepSize in the FMU: \
                     the plant's sample period is unknown",
            )
        })?;
        let mut fmu = fmu;
        let me = if fmu.interface == Interface::ModelExchange {
            let mut x = vec![0.0; fmu.nx];
            if let Err(e) = fmu.api.get_states(&mut x) {
                return Err(line(&name, &fail_text(e, fmu.api.log())));
            }
            Some(Me {
                ode: Dopri5::new(fmu.nx, fmu.nz, settings.rtol, settings.atol),
                x,
                next_time: fmu.next_time,
            })
        } else {
            None
        };
        FmuPlant {
            t0: fmu.desc.start_time,
            fmu,
            h,
            k: 0,
            me,
            failure: None,
            stepped: false,
            timing: None,
            xtrue: Vec::new(),
            ptrue: Vec::new(),
        }
        .with_truth()
        .map(|mut p| {
            if p.fmu.api.timing().is_some() {
                p.timing = Some(crate::timing::StepTimes::new());
            }
            p
        })
    }

    /// Sizes the true-value buffers and reads them once.
    fn with_truth(mut self) -> Result<FmuPlant, String> {
        self.xtrue = vec![0.0; self.fmu.states.len()];
        self.ptrue = vec![0.0; self.fmu.parameters.len()];
        match self.read_truth() {
            Ok(()) => Ok(self),
            Err(f) => Err(line(&self.fmu.name, &fail_text(f, self.fmu.api.log()))),
        }
    }

    /// Reads the true states and parameters into their buffers.
    ///
    /// # Real-time
    /// Two FMI get calls into preallocated buffers.
    fn read_truth(&mut self) -> Result<(), Fail> {
        let api = &mut *self.fmu.api;
        api.get_f64(&self.fmu.states.vrs, &mut self.xtrue)?;
        api.get_f64(&self.fmu.parameters.vrs, &mut self.ptrue)
    }

    /// The names of `u`, `y`, `p` and the true states.
    pub fn names(&self) -> [&[String]; 4] {
        [
            &self.fmu.inputs.names,
            &self.fmu.outputs.names,
            &self.fmu.parameters.names,
            &self.fmu.states.names,
        ]
    }

    /// The integrator's statistics (accepted, rejected steps, evaluations), in model exchange.
    pub fn integrator_stats(&self) -> Option<(u64, u64, u64)> {
        self.me.as_ref().map(|m| {
            (
                m.ode.accepted_steps,
                m.ode.rejected_steps,
                m.ode.evaluations,
            )
        })
    }

    /// Advances one sample period with `u` held, then reads `y` and `p`.
    ///
    /// # Real-time
    /// No allocation, no lock, no I/O of the adapter's own: FMI calls with the buffers of
    /// setup. Co-simulation: `set`, `doStep`, two `get`s. Model exchange: the
    /// [`Dopri5::advance`] integration with event iterations (at most 1000 rounds each).
    pub fn advance(&mut self, u: &[f64], y: &mut [f64], p: &mut [f64]) -> Result<(), Fail> {
        let t = self.t0 + self.k as f64 * self.h;
        let t1 = self.t0 + (self.k + 1) as f64 * self.h;
        let api = &mut *self.fmu.api;
        api.set_f64(&self.fmu.inputs.vrs, u)?;
        match &mut self.me {
            None => api.do_step(t, t1 - t)?,
            Some(me) => {
                let mut now = t;
                let mut guard = 0;
                while now < t1 {
                    guard += 1;
                    if guard > 100_000 {
                        return Err(Fail::adapter(
                            "the integrator (more than 100000 events in one period)",
                        ));
                    }
                    let end = match me.next_time {
                        Some(te) if te < t1 => te.max(now),
                        _ => t1,
                    };
                    let stop =
                        me.ode
                            .advance(&mut Equations { api: &mut *api }, &mut now, &mut me.x, end);
                    let stop = stop.map_err(|e| match e {
                        Error::System(f) => f,
                        Error::StepSizeUnderflow => {
                            Fail::adapter("the integrator (step size underflow)")
                        }
                    })?;
                    let time_event = stop == Stop::End && me.next_time.is_some_and(|te| now >= te);
                    if stop != Stop::End || time_event {
                        api.set_time(now)?;
                        api.set_states(&me.x)?;
                        api.enter_event_mode()?;
                        me.next_time = event_iteration(&mut *api)?;
                        api.enter_continuous_time_mode()?;
                        api.get_states(&mut me.x)?;
                        me.ode.restart();
                    }
                }
                api.set_time(t1)?;
                api.set_states(&me.x)?;
            }
        }
        api.get_f64(&self.fmu.outputs.vrs, y)?;
        api.get_f64(&self.fmu.parameters.vrs, p)?;
        self.k += 1;
        self.read_truth()
    }

    /// Records the first failure of a step, with what the FMU logged during the failing
    /// call, for [`FmuPlant::failure`].
    ///
    /// # Real-time
    /// A copy into buffers of setup ([`crate::log::Log::keep`]); no allocation, lock or I/O.
    fn record(&mut self, fail: Fail) -> ErrorCode {
        if self.failure.is_none() {
            self.fmu.api.log().keep();
            self.failure = Some(StepFailure {
                fail,
                t: self.t0 + self.k as f64 * self.h,
            });
        }
        ErrorCode::FAILED
    }
}

impl Simulation for FmuPlant {
    fn create() -> Result<Self, ErrorCode> {
        crate::fmu::create_from_env(SIM_ENV, FmuPlant::open)
    }

    fn dims(&self) -> SimDims {
        SimDims {
            parameters: self.fmu.parameters.len(),
            states: self.fmu.states.len(),
            inputs: self.fmu.inputs.len(),
            measurements: self.fmu.outputs.len(),
        }
    }

    fn init(&mut self) {
        if !self.stepped {
            return;
        }
        self.k = 0;
        self.stepped = false;
        match self.fmu.reinitialize() {
            Ok(()) => {
                if let Some(me) = &mut self.me {
                    me.next_time = self.fmu.next_time;
                    me.ode.restart();
                    if let Err(f) = self.fmu.api.get_states(&mut me.x) {
                        eprintln!(
                            "{}",
                            line(&self.fmu.name, &fail_text(f, self.fmu.api.log()))
                        );
                    }
                }
                if let Err(f) = self.read_truth() {
                    eprintln!(
                        "{}",
                        line(&self.fmu.name, &fail_text(f, self.fmu.api.log()))
                    );
                }
            }
            Err(e) => eprintln!("{}", line(&self.fmu.name, &e)),
        }
    }

    fn step(&mut self, ucur: &[f64], meas: &mut [f64], p: &mut [f64]) -> Result<(), ErrorCode> {
        self.stepped = true;
        if self.failure.is_some() {
            return Err(ErrorCode::FAILED);
        }
        let Some((ns0, calls0)) = self.fmu.api.timing() else {
            return self.advance(ucur, meas, p).map_err(|f| self.record(f));
        };
        let t = std::time::Instant::now();
        let r = self.advance(ucur, meas, p);
        let step_ns = t.elapsed().as_nanos() as u64;
        if let (Some((ns1, calls1)), Some(times)) = (self.fmu.api.timing(), &mut self.timing) {
            times.record(step_ns, ns1 - ns0, calls1 - calls0);
        }
        r.map_err(|f| self.record(f))
    }

    fn true_states(&self, x: &mut [f64]) -> Result<(), ErrorCode> {
        x.copy_from_slice(&self.xtrue);
        Ok(())
    }

    fn true_parameters(&self, p: &mut [f64]) -> Result<(), ErrorCode> {
        p.copy_from_slice(&self.ptrue);
        Ok(())
    }
}

impl FmuPlant {
    /// The line printed at free for the first failure of a step, if one failed: the call,
    /// the time and what the FMU logged during that call.
    pub fn failure(&mut self) -> Option<String> {
        let f = self.failure?;
        let why = kept_fail_text(f.fail, self.fmu.api.log());
        Some(line(
            &self.fmu.name,
            &format!("makeSimStep failed at t = {}: {why}", f.t),
        ))
    }
}

impl Drop for FmuPlant {
    fn drop(&mut self) {
        if let Some(summary) = self.timing.as_ref().and_then(|t| t.summary()) {
            eprintln!("{}", line(&self.fmu.name, &summary));
        }
        self.fmu.api.log().set_printing(true);
        if let Some(failure) = self.failure() {
            eprintln!("{failure}");
        }
    }
}
