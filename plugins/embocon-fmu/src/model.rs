//! The model role: an FMU's model-exchange equations behind the Model interface.

use std::cell::RefCell;

use embocon_sdk::{Dims, ErrorCode, ExportModel, Model, ModelOutputs};

use crate::api::Fail;
use crate::fmu::{event_iteration, fail_text, kept_fail_text, line, Fmu, Role};
use crate::settings::Settings;

/// The environment variable naming the model's FMU or settings file.
pub const MODEL_ENV: &str = "EMBOCON_FMU_MODEL";

struct Core {
    fmu: Fmu,
    failure: Option<Fail>,
}

/// An FMU as an EMBOCON model.
pub struct FmuModel {
    core: RefCell<Core>,
    dims: Dims,
    t0: f64,
    x0: Vec<f64>,
    u0: Vec<f64>,
    /// Names of p, x, u, y.
    names: [Vec<String>; 4],
}

impl FmuModel {
    /// Opens the model from its settings. The error is the line to print.
    pub fn open(settings: Settings, origin: &str) -> Result<FmuModel, String> {
        let name = settings.fmu.display().to_string();
        let mut fmu = Fmu::open(settings, Role::Model, origin).map_err(|e| line(&name, &e))?;
        let mut x0 = vec![0.0; fmu.nx];
        let mut u0 = vec![0.0; fmu.inputs.len()];
        let r = fmu
            .api
            .get_states(&mut x0)
            .and_then(|()| fmu.api.get_f64(&fmu.inputs.vrs, &mut u0))
            .and_then(|()| fmu.api.set_time(fmu.desc.start_time));
        if let Err(f) = r {
            return Err(line(&name, &fail_text(f, fmu.api.log())));
        }
        let dims = Dims {
            parameters: fmu.parameters.len(),
            states: fmu.nx,
            inputs: fmu.inputs.len(),
            outputs: fmu.outputs.len(),
        };
        let names = [
            fmu.parameters.names.clone(),
            fmu.states.names.clone(),
            fmu.inputs.names.clone(),
            fmu.outputs.names.clone(),
        ];
        Ok(FmuModel {
            names,
            t0: fmu.desc.start_time,
            core: RefCell::new(Core { fmu, failure: None }),
            dims,
            x0,
            u0,
        })
    }

    /// Records the first failure, with what the FMU logged during the failing call, for
    /// [`FmuModel::failure`].
    ///
    /// # Real-time
    /// A copy into buffers of setup ([`crate::log::Log::keep`]); no allocation, lock or I/O.
    fn fail(&self, f: Fail) -> ErrorCode {
        let mut c = self.core.borrow_mut();
        if c.failure.is_none() {
            c.fmu.api.log().keep();
            c.failure = Some(f);
        }
        ErrorCode::FAILED
    }

    /// The line printed at free for the first failed model call, if one failed: the call
    /// and what the FMU logged during it.
    pub fn failure(&mut self) -> Option<String> {
        let c = self.core.get_mut();
        let f = c.failure?;
        let why = kept_fail_text(f, c.fmu.api.log());
        Some(line(&c.fmu.name, &format!("a model call failed: {why}")))
    }

    fn name(&self, which: usize, index: usize) -> &str {
        self.names[which].get(index).map_or("", String::as_str)
    }
}

impl Model for FmuModel {
    fn create() -> Result<Self, ErrorCode> {
        crate::fmu::create_from_env(MODEL_ENV, FmuModel::open)
    }

    fn dims(&self) -> Dims {
        self.dims
    }

    fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> {
        let r = {
            let c = self.core.get_mut();
            let api = &mut *c.fmu.api;
            api.enter_event_mode()
                .and_then(|()| api.set_f64(&c.fmu.parameters.vrs, p))
                .and_then(|()| event_iteration(api).map(|_| ()))
                .and_then(|()| api.enter_continuous_time_mode())
        };
        r.map_err(|f| self.fail(f))
    }

    fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> {
        u0.copy_from_slice(&self.u0);
        Ok(())
    }

    fn initial_state(&self, _u: &[f64], _y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> {
        x0.copy_from_slice(&self.x0);
        Ok(())
    }

    /// # Real-time
    /// `fmi*SetTime`, `fmi*SetReal`/`SetFloat64` of the inputs, `SetContinuousStates`,
    /// `GetDerivatives`: no allocation of the adapter's own.
    fn derivatives(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode> {
        let r = {
            let mut c = self.core.borrow_mut();
            let c = &mut *c;
            let api = &mut *c.fmu.api;
            api.set_time(self.t0)
                .and_then(|()| api.set_f64(&c.fmu.inputs.vrs, u))
                .and_then(|()| api.set_states(x))
                .and_then(|()| api.get_derivatives(dx))
        };
        r.map(|()| 0.0).map_err(|f| self.fail(f))
    }

    fn parameter_name(&self, index: usize) -> &str {
        self.name(0, index)
    }
    fn state_name(&self, index: usize) -> &str {
        self.name(1, index)
    }
    fn input_name(&self, index: usize) -> &str {
        self.name(2, index)
    }
    fn output_name(&self, index: usize) -> &str {
        self.name(3, index)
    }
}

/// The measurement model for observers that work on any model (`getOutputs`,
/// `EMBOCON_Extensions.h`): the FMU's outputs at the state `x` and the inputs `u`.
impl ModelOutputs for FmuModel {
    /// # Real-time
    /// `fmi*SetTime`, `fmi*SetReal`/`SetFloat64` of the inputs, `SetContinuousStates`,
    /// `GetReal`/`GetFloat64` of the outputs: no allocation of the adapter's own.
    fn outputs(&self, x: &[f64], u: &[f64], y: &mut [f64]) -> Result<(), ErrorCode> {
        let r = {
            let mut c = self.core.borrow_mut();
            let c = &mut *c;
            let api = &mut *c.fmu.api;
            api.set_time(self.t0)
                .and_then(|()| api.set_f64(&c.fmu.inputs.vrs, u))
                .and_then(|()| api.set_states(x))
                .and_then(|()| api.get_f64(&c.fmu.outputs.vrs, y))
        };
        r.map_err(|f| self.fail(f))
    }
}

impl ExportModel for FmuModel {
    const ID: &'static str = "embocon-fmu 0.1.0 FmuModel";
}

impl Drop for FmuModel {
    fn drop(&mut self) {
        self.core.get_mut().fmu.api.log().set_printing(true);
        if let Some(failure) = self.failure() {
            eprintln!("{failure}");
        }
    }
}
