//! A plant for any EMBOCON Model library: `libembocon_model_sim.so`.
//!
//! A SimulationApplication that loads a Model library and integrates its
//! `getDerivatives` over each sample period with the inputs held, using the preallocated
//! Dormand–Prince 5(4) of `embocon-ode` (the specification's second item of future work:
//! "simulations that can simulate a model from an arbitrary library"). With it any model
//! library is also a plant, an FMU model through `libembocon_fmu.so` is a plant integrated
//! by our solver, and plant-model mismatch is the same library with other parameters.
//!
//! # Configuration
//!
//! The environment variable **`EMBOCON_MODEL_SIM`** names a TOML file:
//!
//! ```toml
//! model = "libdi_model.so"   # the Model library, relative to this file
//! step_s = 0.01              # the sample period
//! outputs = ["pos", "vel"]   # state names or indices, as many as the model's getOutputCount
//! rtol = 1e-8                # optional, the integrator's tolerances
//! atol = 1e-10
//! initial_state = [1.0, 0.0] # optional; default getInitialState(getInitialInputs, zeros)
//! [parameters]               # by name, every one of them (setParameter takes the whole vector)
//! mass = 1.2
//! ```
//!
//! The measurements are the named states; the true states are the integrated states, the
//! true parameters the ones set. A model with algebraic states (a semi-explicit DAE, from
//! `getStateType`) is refused in one line: this plant integrates ODEs. Every error is one
//! line on stderr naming the file; `createSimApp` then returns NULL and the counts are 0,
//! so the executive's setup stops.
#![deny(unsafe_code)]
#![deny(missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use embocon_ode::{Dopri5, Error, System};
use embocon_sdk::{ErrorCode, SimDims, Simulation};
use rt_core::guard::Guarded;
use rt_core::plugin::{Model, ModelApi, NameKind, Role};
use serde::Deserialize;

/// The environment variable naming the settings file.
pub const CONFIG_ENV: &str = "EMBOCON_MODEL_SIM";

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    model: PathBuf,
    step_s: f64,
    outputs: Vec<toml::Value>,
    parameters: BTreeMap<String, f64>,
    rtol: Option<f64>,
    atol: Option<f64>,
    initial_state: Option<Vec<f64>>,
}

/// The model's equations with the inputs held, for the integrator. The model gets its
/// vectors with guard zones (`rt_core::guard`), copied from and to the integrator's.
struct Held<'a> {
    model: &'a Model,
    u: &'a Guarded,
    x: &'a mut Guarded,
    dx: &'a mut Guarded,
}

impl System for Held<'_> {
    type Error = i32;

    fn derivatives(&mut self, _t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), i32> {
        let mut objective = 0.0;
        self.x.copy_from_slice(x);
        let r = self
            .model
            .derivatives(self.x, self.u, self.dx, &mut objective);
        dx.copy_from_slice(self.dx);
        match r {
            Ok(0) => Ok(()),
            Ok(rc) => Err(rc),
            Err(_) => Err(-1),
        }
    }

    fn indicators(&mut self, _t: f64, _x: &[f64], _z: &mut [f64]) -> Result<(), i32> {
        Ok(())
    }

    fn accepted(&mut self, _t: f64, _x: &[f64]) -> Result<bool, i32> {
        Ok(false)
    }
}

/// A Model library as a plant.
pub struct ModelSim {
    model: Model,
    ode: Dopri5,
    h: f64,
    k: u64,
    x0: Vec<f64>,
    x: Vec<f64>,
    p: Vec<f64>,
    outputs: Vec<usize>,
    nu: usize,
    /// The vectors handed to `getDerivatives`.
    gu: Guarded,
    gx: Guarded,
    gdx: Guarded,
}

fn err(path: &Path, why: impl std::fmt::Display) -> String {
    format!("embocon-model-sim: {}: {why}", path.display())
}

impl ModelSim {
    /// Reads the settings file at `path` and sets up the plant. The error is the line to
    /// print.
    pub fn open(path: &Path) -> Result<ModelSim, String> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            err(
                path,
                format!("cannot read the file named by {CONFIG_ENV}: {e}"),
            )
        })?;
        let f: File = toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map(|r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
            match line {
                Some(l) => format!("embocon-model-sim: {}:{l}: {msg}", path.display()),
                None => err(path, msg),
            }
        })?;
        if !(f.step_s > 0.0 && f.step_s.is_finite()) {
            return Err(err(path, format!("step_s = {}: must be > 0", f.step_s)));
        }
        let lib = path.parent().unwrap_or(Path::new(".")).join(&f.model);
        let api: Arc<ModelApi> = ModelApi::load(Role::Model, &lib).map_err(|e| err(path, e))?;
        let model = Model::create(&api);
        let c = model.counts();
        let mut algebraic = Guarded::zeros(c.states);
        if let Ok(0) = model.state_type(&mut algebraic) {
            let names: Vec<String> = (0..c.states)
                .filter(|&i| algebraic[i] != 0)
                .map(|i| model.name(NameKind::State, i))
                .collect();
            if !names.is_empty() {
                return Err(err(
                    path,
                    format!(
                        "{} is a semi-explicit DAE (algebraic states {} by getStateType): \
                         this plant integrates ODEs only",
                        lib.display(),
                        names.join(", ")
                    ),
                ));
            }
        }
        let pnames: Vec<String> = (0..c.parameters)
            .map(|i| model.name(NameKind::Parameter, i))
            .collect();
        if let Some(bad) = f.parameters.keys().find(|k| !pnames.contains(k)) {
            return Err(err(
                path,
                format!(
                    "[parameters] {bad}: the model has no such parameter (it has {})",
                    pnames.join(", ")
                ),
            ));
        }
        let missing: Vec<&str> = pnames
            .iter()
            .filter(|n| !f.parameters.contains_key(*n))
            .map(String::as_str)
            .collect();
        if !missing.is_empty() {
            return Err(err(
                path,
                format!(
                    "[parameters] lacks {}: setParameter takes the whole vector, give every one",
                    missing.join(", ")
                ),
            ));
        }
        let p: Vec<f64> = pnames.iter().map(|n| f.parameters[n]).collect();
        if c.parameters > 0 {
            match model.set_parameter(&Guarded::from_slice(&p)) {
                Ok(0) => {}
                Ok(rc) => return Err(err(path, format!("setParameter returned {rc}"))),
                Err(e) => return Err(err(path, format!("{e:?}"))),
            }
        }
        let xnames: Vec<String> = (0..c.states)
            .map(|i| model.name(NameKind::State, i))
            .collect();
        if f.outputs.len() != c.outputs {
            return Err(err(
                path,
                format!(
                    "outputs names {} states, the model has {} outputs (getOutputCount): the \
                     executive sizes the measurement by it",
                    f.outputs.len(),
                    c.outputs
                ),
            ));
        }
        let mut outputs = Vec::new();
        for o in &f.outputs {
            let i = match o {
                toml::Value::String(s) => xnames.iter().position(|n| n == s).ok_or_else(|| {
                    err(
                        path,
                        format!("outputs: no state `{s}` (states: {})", xnames.join(", ")),
                    )
                })?,
                toml::Value::Integer(i) if (*i as usize) < c.states && *i >= 0 => *i as usize,
                other => {
                    return Err(err(
                        path,
                        format!(
                            "outputs: {other} is neither a state name nor an index below {}",
                            c.states
                        ),
                    ))
                }
            };
            outputs.push(i);
        }
        let x0 = match f.initial_state {
            Some(v) if v.len() == c.states => v,
            Some(v) => {
                return Err(err(
                    path,
                    format!(
                        "initial_state has {} values, the model has {} states",
                        v.len(),
                        c.states
                    ),
                ))
            }
            None => {
                let mut u0 = Guarded::zeros(c.inputs);
                let mut x0 = Guarded::zeros(c.states);
                let y0 = Guarded::zeros(c.outputs);
                let rc = model.initial_inputs(&mut u0);
                let rc = if rc == 0 {
                    model.initial_state(&u0, &y0, &mut x0)
                } else {
                    rc
                };
                if rc != 0 {
                    return Err(err(
                        path,
                        format!("getInitialInputs/getInitialState returned {rc}"),
                    ));
                }
                x0.to_vec()
            }
        };
        let mut dx = Guarded::zeros(c.states);
        let mut objective = 0.0;
        let u0 = {
            let mut u0 = Guarded::zeros(c.inputs);
            model.initial_inputs(&mut u0);
            u0
        };
        match model.derivatives(&Guarded::from_slice(&x0), &u0, &mut dx, &mut objective) {
            Ok(0) => {}
            Ok(rc) => {
                return Err(err(
                    path,
                    format!("getDerivatives returned {rc} at the initial state"),
                ))
            }
            Err(_) => {
                return Err(err(
                    path,
                    format!("{} has no getDerivatives", lib.display()),
                ))
            }
        }
        let ode = Dopri5::new(c.states, 0, f.rtol.unwrap_or(1e-8), f.atol.unwrap_or(1e-10));
        Ok(ModelSim {
            x: x0.clone(),
            x0,
            model,
            ode,
            h: f.step_s,
            k: 0,
            p,
            outputs,
            nu: c.inputs,
            gu: Guarded::zeros(c.inputs),
            gx: Guarded::zeros(c.states),
            gdx: Guarded::zeros(c.states),
        })
    }

    /// Integrates one sample period with `u` held.
    ///
    /// # Real-time
    /// No allocation: the integrator's buffers come from setup; calls into the model
    /// library's `getDerivatives` only.
    pub fn advance(&mut self, u: &[f64]) -> Result<(), ErrorCode> {
        let mut t = self.k as f64 * self.h;
        let t1 = (self.k + 1) as f64 * self.h;
        let n = u.len().min(self.gu.len());
        self.gu[..n].copy_from_slice(&u[..n]);
        let mut sys = Held {
            model: &self.model,
            u: &self.gu,
            x: &mut self.gx,
            dx: &mut self.gdx,
        };
        match self.ode.advance(&mut sys, &mut t, &mut self.x, t1) {
            Ok(_) => {
                self.k += 1;
                Ok(())
            }
            Err(Error::System(rc)) => Err(ErrorCode::new(rc).unwrap_or(ErrorCode::FAILED)),
            Err(Error::StepSizeUnderflow) => Err(ErrorCode::NUMERICAL),
        }
    }

    /// The integrated state.
    pub fn state(&self) -> &[f64] {
        &self.x
    }
}

impl Simulation for ModelSim {
    fn create() -> Result<Self, ErrorCode> {
        let opened = match std::env::var_os(CONFIG_ENV).filter(|v| !v.is_empty()) {
            Some(p) => ModelSim::open(Path::new(&p)),
            None => Err(format!(
                "embocon-model-sim: {CONFIG_ENV} is not set: it names the plant's settings file"
            )),
        };
        opened.map_err(|e| {
            eprintln!("{e}");
            ErrorCode::INVALID_ARGUMENT
        })
    }

    fn dims(&self) -> SimDims {
        SimDims {
            parameters: self.p.len(),
            states: self.x.len(),
            inputs: self.nu,
            measurements: self.outputs.len(),
        }
    }

    fn init(&mut self) {
        self.x.copy_from_slice(&self.x0);
        self.k = 0;
        self.ode.restart();
    }

    fn step(&mut self, ucur: &[f64], meas: &mut [f64], p: &mut [f64]) -> Result<(), ErrorCode> {
        self.advance(ucur)?;
        for (m, &i) in meas.iter_mut().zip(&self.outputs) {
            *m = self.x[i];
        }
        p.copy_from_slice(&self.p);
        Ok(())
    }

    fn true_states(&self, x: &mut [f64]) -> Result<(), ErrorCode> {
        x.copy_from_slice(&self.x);
        Ok(())
    }

    fn true_parameters(&self, p: &mut [f64]) -> Result<(), ErrorCode> {
        p.copy_from_slice(&self.p);
        Ok(())
    }
}

embocon_sdk::export_simulation!(ModelSim);
