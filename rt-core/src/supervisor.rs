//! Setup (specification chapter 6): load the libraries, create the instances, check that the
//! counts agree, read the names, allocate every buffer once from the counts, and compute the
//! initial inputs and state. The cycle itself is in [`crate::cycle`].

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::guard::{self, Arg, Guarded, Violation};
pub use crate::plant::Plant;
pub use crate::plugin::{name_or_default, sanitize_name};
use crate::udp::{self, IoSettings, IoSetupError, IoStep, UdpPlant};

use crate::plugin::{
    ChangedName, LoadError, Model, ModelApi, ModelCounts, NameKind, Names, Observer, ObserverApi,
    Optimizer, OptimizerApi, Role, Simulation, SimulationApi,
};

/// Counts above this are refused as absurd (a plugin returning garbage or -1 as unsigned).
pub const MAX_COUNT: usize = 1_000_000;

/// The library paths of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PluginPaths {
    /// The optimizer's model.
    pub optimizer_model: PathBuf,
    /// The observer's model (the same path as `optimizer_model` in single-model mode).
    pub observer_model: PathBuf,
    /// The optimizer.
    pub optimizer: PathBuf,
    /// The observer.
    pub observer: PathBuf,
    /// The simulation or application.
    pub simulation: PathBuf,
}

impl PluginPaths {
    /// Single-model mode: one model library for both.
    pub fn single(model: &Path, optimizer: &Path, observer: &Path, simulation: &Path) -> Self {
        PluginPaths {
            optimizer_model: model.into(),
            observer_model: model.into(),
            optimizer: optimizer.into(),
            observer: observer.into(),
            simulation: simulation.into(),
        }
    }

    /// Whether both models come from one library.
    pub fn single_model(&self) -> bool {
        self.optimizer_model == self.observer_model
    }
}

/// The loaded libraries, each resolved into its function table.
#[derive(Debug, Clone)]
pub struct Libraries {
    /// The paths as given.
    pub paths: PluginPaths,
    /// The optimizer's model library.
    pub optimizer_model: Arc<ModelApi>,
    /// The observer's model library (the same `Arc` in single-model mode).
    pub observer_model: Arc<ModelApi>,
    /// The optimizer library.
    pub optimizer: Arc<OptimizerApi>,
    /// The observer library.
    pub observer: Arc<ObserverApi>,
    /// The simulation library; `None` for a plant over UDP (`udp://HOST:PORT`).
    pub simulation: Option<Arc<SimulationApi>>,
}

impl Libraries {
    /// Loads all libraries (running their constructors) and resolves their symbols. The same
    /// model path for both models loads one library, from which two instances are created.
    pub fn load(paths: &PluginPaths) -> Result<Self, LoadError> {
        let (optimizer_model, observer_model) = if paths.single_model() {
            let m = ModelApi::load(Role::Model, &paths.optimizer_model)?;
            (m.clone(), m)
        } else {
            (
                ModelApi::load(Role::OptimizerModel, &paths.optimizer_model)?,
                ModelApi::load(Role::ObserverModel, &paths.observer_model)?,
            )
        };
        Ok(Libraries {
            paths: paths.clone(),
            optimizer_model,
            observer_model,
            optimizer: OptimizerApi::load(Role::Optimizer, &paths.optimizer)?,
            observer: ObserverApi::load(Role::Observer, &paths.observer)?,
            simulation: match udp::udp_target(&paths.simulation.to_string_lossy()) {
                Some(_) => None,
                None => Some(SimulationApi::load(Role::Simulation, &paths.simulation)?),
            },
        })
    }

    /// The missing optional functions of each library, by role.
    pub fn missing(&self) -> Vec<(Role, &[&'static str])> {
        let mut v = Vec::new();
        if self.paths.single_model() {
            v.push((Role::Model, self.optimizer_model.missing()));
        } else {
            v.push((Role::OptimizerModel, self.optimizer_model.missing()));
            v.push((Role::ObserverModel, self.observer_model.missing()));
        }
        v.push((Role::Optimizer, self.optimizer.missing()));
        v.push((Role::Observer, self.observer.missing()));
        if let Some(s) = &self.simulation {
            v.push((Role::Simulation, s.missing()));
        }
        v
    }
}

/// Why setup failed before the first step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SetupError {
    /// Two plugins disagree on a count.
    CountMismatch {
        /// `states`, `inputs`, `outputs` or `parameters`.
        what: &'static str,
        /// The first plugin: role, path, its number.
        a: (Role, PathBuf, usize),
        /// The second plugin: role, path, its number.
        b: (Role, PathBuf, usize),
    },
    /// A create function returned NULL and the instance reports no counts: its create
    /// failed (a plugin built with the SDK says why on stderr before).
    CreateFailed {
        /// The plugin.
        role: Role,
        /// Its library.
        path: PathBuf,
        /// The C function.
        function: &'static str,
    },
    /// A count above [`MAX_COUNT`].
    AbsurdCount {
        /// The plugin.
        role: Role,
        /// Its path.
        path: PathBuf,
        /// The C function that returned it.
        function: &'static str,
        /// The number.
        count: usize,
    },
    /// A setup function returned non-zero.
    Call {
        /// The plugin.
        role: Role,
        /// Its library.
        path: PathBuf,
        /// The C function.
        function: &'static str,
        /// The return code.
        code: i32,
    },
    /// The run needs a model with at least one input: the optimizer has nothing to compute
    /// otherwise.
    NoInputs {
        /// The model's path.
        path: PathBuf,
    },
    /// A setup function wrote past the end of a vector or into a const input.
    Overwrite {
        /// The plugin.
        role: Role,
        /// Its library.
        path: PathBuf,
        /// The C function.
        function: &'static str,
        /// What it did.
        violation: Violation,
    },
    /// The plant over UDP could not be set up.
    Io {
        /// `udp://HOST:PORT`.
        target: PathBuf,
        /// Why.
        error: IoSetupError,
    },
    /// A setup function gave a NaN or an infinity (u0, the first sample, x0).
    NonFinite {
        /// The plugin.
        role: Role,
        /// Its library.
        path: PathBuf,
        /// The C function.
        function: &'static str,
        /// The C parameter it wrote.
        vector: &'static str,
        /// The element.
        index: usize,
        /// The value, as text (`NaN`, `inf`).
        value: String,
    },
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::CountMismatch { what, a, b } => write!(
                f,
                "{what} count mismatch: {} {} reports {}, {} {} reports {}",
                a.0,
                a.1.display(),
                a.2,
                b.0,
                b.1.display(),
                b.2
            ),
            SetupError::CreateFailed {
                role,
                path,
                function,
            } => write!(
                f,
                "setup: {role} {}: {function} failed (it returned NULL and reports no counts)",
                path.display()
            ),
            SetupError::AbsurdCount {
                role,
                path,
                function,
                count,
            } => write!(
                f,
                "{role} {}: {function} returned {count}, more than the limit of {MAX_COUNT}",
                path.display()
            ),
            SetupError::Call {
                role,
                path,
                function,
                code,
            } => write!(
                f,
                "setup: {role} {}: {function} returned {code}",
                path.display()
            ),
            SetupError::Io { target, error } => {
                write!(f, "setup: simulation {}: {error}", target.display())
            }
            SetupError::NoInputs { path } => write!(
                f,
                "model {}: getInputCount returned 0; a run needs at least one input",
                path.display()
            ),
            SetupError::Overwrite {
                role,
                path,
                function,
                violation,
            } => write!(
                f,
                "setup: {role} {}: {function} {violation}",
                path.display()
            ),
            SetupError::NonFinite {
                role,
                path,
                function,
                vector,
                index,
                value,
            } => write!(
                f,
                "setup: {role} {}: {function} gave {vector}[{index}] = {value}, not a finite number",
                path.display()
            ),
        }
    }
}

impl std::error::Error for SetupError {}

/// How the initial state is computed before the first cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitialMeasurement {
    /// The plant's first sample: `y0, p0 = makeSimStep(u0)`, then `getInitialState(u0, y0)`.
    SimStep,
    /// GEMS's setup: no simulation step, `getInitialState(u0, zeros)`.
    Zeros,
}

/// The working vectors of the cycle, allocated once from the counts, each with its guard
/// zone ([`crate::guard`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Buffers {
    /// The current state estimate.
    pub x: Guarded,
    /// The previous state estimate.
    pub x_prev: Guarded,
    /// The current controls.
    pub u: Guarded,
    /// The previous controls.
    pub u_prev: Guarded,
    /// The latest measurement.
    pub y: Guarded,
    /// The latest parameters from the plant.
    pub p: Guarded,
    /// The simulation's true states.
    pub x_true: Guarded,
    /// The simulation's true parameters.
    pub p_true: Guarded,
    /// The controls of a safe stop, copied in by [`Supervisor::apply_safe_input`].
    pub safe_u: Guarded,
}

impl Buffers {
    fn new(c: ModelCounts) -> Self {
        Buffers {
            x: Guarded::zeros(c.states),
            x_prev: Guarded::zeros(c.states),
            u: Guarded::zeros(c.inputs),
            u_prev: Guarded::zeros(c.inputs),
            y: Guarded::zeros(c.outputs),
            p: Guarded::zeros(c.parameters),
            x_true: Guarded::zeros(c.states),
            p_true: Guarded::zeros(c.parameters),
            safe_u: Guarded::zeros(c.inputs),
        }
    }
}

/// The C parameters of the step and query functions, for the guard-zone messages.
pub mod args {
    use crate::guard::Arg;

    /// `makeObsStep`'s `ucur`.
    pub const OBS_U: Arg = Arg::new("ucur", "nu");
    /// `makeObsStep`'s `ycur`.
    pub const OBS_Y: Arg = Arg::new("ycur", "ny");
    /// `makeObsStep`'s `xprev`.
    pub const OBS_XPREV: Arg = Arg::new("xprev", "nx");
    /// `makeObsStep`'s `xcur`.
    pub const OBS_X: Arg = Arg::new("xcur", "nx");
    /// `makeOptStep`'s `xcur`.
    pub const OPT_X: Arg = Arg::new("xcur", "nx");
    /// `makeOptStep`'s `uprev`.
    pub const OPT_UPREV: Arg = Arg::new("uprev", "nu");
    /// `makeOptStep`'s `ucur`.
    pub const OPT_U: Arg = Arg::new("ucur", "nu");
    /// `makeSimStep`'s `ucur`.
    pub const SIM_U: Arg = Arg::new("ucur", "nu");
    /// `makeSimStep`'s `meascur`.
    pub const SIM_Y: Arg = Arg::new("meascur", "ny");
    /// `makeSimStep`'s `pcur`.
    pub const SIM_P: Arg = Arg::new("pcur", "np");
    /// `getTrueStates`'s `xtrue`.
    pub const TRUE_X: Arg = Arg::new("xtrue", "nx");
    /// `getTrueParameters`'s `ptrue`.
    pub const TRUE_P: Arg = Arg::new("ptrue", "np");
    /// `getOptStepDetails`'s `uPredict`.
    pub const OPT_DETAILS_U: Arg = Arg::new("uPredict", "predHor * nu");
    /// `getOptStepDetails`'s `yPredict`.
    pub const OPT_DETAILS_Y: Arg = Arg::new("yPredict", "predHor * ny");
    /// `getOptStepDetails`'s `xPredict`.
    pub const OPT_DETAILS_X: Arg = Arg::new("xPredict", "predHor * nx");
    /// `getInitialInputs`'s `u0`.
    pub const INIT_U0: Arg = Arg::new("u0", "nu");
    /// `getInitialState`'s `u`.
    pub const INIT_U: Arg = Arg::new("u", "nu");
    /// `getInitialState`'s `y`.
    pub const INIT_Y: Arg = Arg::new("y", "ny");
    /// `getInitialState`'s `x0`.
    pub const INIT_X0: Arg = Arg::new("x0", "nx");
}

/// What the base cycle works on: the simulation, the cycle's vectors, and the optimizer and
/// the observer unless they run on a thread of their own (a slower rate in `preemptive`
/// mode, [`crate::rates`]).
#[derive(Debug)]
pub struct Parts<'a> {
    /// The optimizer, `None` when it runs on its own thread.
    pub optimizer: Option<&'a mut Optimizer>,
    /// The observer, `None` when it runs on its own thread.
    pub observer: Option<&'a mut Observer>,
    /// The simulation or application.
    pub simulation: &'a mut Plant,
    /// The cycle's vectors.
    pub buffers: &'a mut Buffers,
}

/// Every plugin instance of a run, its counts and names, and the cycle's buffers.
///
/// Dropping it frees in order: optimizer (context first; it frees its model), observer, then
/// the simulation.
#[derive(Debug)]
pub struct Supervisor {
    /// The optimizer (declared first: dropped first).
    pub optimizer: Optimizer,
    /// The observer.
    pub observer: Observer,
    /// The simulation or application.
    pub simulation: Plant,
    /// The optimizer's model; owned by the optimizer, never freed here.
    pub optimizer_model: Model,
    /// The observer's model; owned by the observer, never freed here.
    pub observer_model: Model,
    /// The agreed counts.
    pub counts: ModelCounts,
    /// Intrinsic optimizer parameter count.
    pub optimizer_parameters: usize,
    /// Intrinsic observer parameter count.
    pub observer_parameters: usize,
    /// Column names (plugin names, or GEMS's defaults).
    pub names: Names,
    /// The cycle's vectors.
    pub buffers: Buffers,
    /// The libraries, kept alive as long as the instances.
    pub libraries: Libraries,
}

fn check_absurd(
    role: Role,
    path: &Path,
    function: &'static str,
    n: usize,
) -> Result<(), SetupError> {
    if n > MAX_COUNT {
        Err(SetupError::AbsurdCount {
            role,
            path: path.into(),
            function,
            count: n,
        })
    } else {
        Ok(())
    }
}

fn check_counts(
    a: (Role, &Path, ModelCounts),
    b: (Role, &Path, ModelCounts),
) -> Result<(), SetupError> {
    let pairs = [
        ("states", a.2.states, b.2.states),
        ("inputs", a.2.inputs, b.2.inputs),
        ("outputs", a.2.outputs, b.2.outputs),
        ("parameters", a.2.parameters, b.2.parameters),
    ];
    for (what, na, nb) in pairs {
        if na != nb {
            return Err(SetupError::CountMismatch {
                what,
                a: (a.0, a.1.into(), na),
                b: (b.0, b.1.into(), nb),
            });
        }
    }
    Ok(())
}

fn check_model_absurd(
    role: Role,
    path: &Path,
    c: ModelCounts,
    fns: [&'static str; 4],
) -> Result<(), SetupError> {
    check_absurd(role, path, fns[0], c.parameters)?;
    check_absurd(role, path, fns[1], c.states)?;
    check_absurd(role, path, fns[2], c.inputs)?;
    check_absurd(role, path, fns[3], c.outputs)
}

impl Supervisor {
    /// Creates every instance from `libraries`, checks the counts, reads names and allocates
    /// the buffers. Nothing is stepped yet; call [`Supervisor::initialize`] after setting
    /// parameters.
    pub fn new(libraries: Libraries) -> Result<Self, SetupError> {
        Self::with_io(libraries, IoSettings::default())
    }

    /// [`Supervisor::new`] with the settings of a plant over UDP: with a simulation of the
    /// form `udp://HOST:PORT`, the hello exchange runs here and the plant's counts are checked
    /// like a library's.
    pub fn with_io(libraries: Libraries, io: IoSettings) -> Result<Self, SetupError> {
        let p = libraries.paths.clone();
        let model_role = |opt: bool| match (p.single_model(), opt) {
            (true, _) => Role::Model,
            (false, true) => Role::OptimizerModel,
            (false, false) => Role::ObserverModel,
        };
        const MODEL_FNS: [&str; 4] = [
            "getParameterCount",
            "getStateCount",
            "getInputCount",
            "getOutputCount",
        ];
        // A NULL model without counts cannot run (no inputs): its create failed.
        let created = |m: &Model, c: ModelCounts, role, path: &Path| {
            if m.handle().is_null() && c == ModelCounts::default() {
                let (path, function) = (path.into(), "createModel");
                return Err(SetupError::CreateFailed {
                    role,
                    path,
                    function,
                });
            }
            Ok(())
        };
        let mut optimizer_model = Model::create(&libraries.optimizer_model);
        let om_counts = optimizer_model.counts();
        created(
            &optimizer_model,
            om_counts,
            model_role(true),
            &p.optimizer_model,
        )?;
        check_model_absurd(model_role(true), &p.optimizer_model, om_counts, MODEL_FNS)?;
        let mut observer_model = Model::create(&libraries.observer_model);
        let bm_counts = observer_model.counts();
        created(
            &observer_model,
            bm_counts,
            model_role(false),
            &p.observer_model,
        )?;
        check_model_absurd(model_role(false), &p.observer_model, bm_counts, MODEL_FNS)?;

        let mut names = Names::default();
        let mut changed = Vec::new();
        let mut read = |kind, n, bytes: &dyn Fn(usize) -> Option<Vec<u8>>| -> Vec<String> {
            (0..n)
                .map(|i| sanitize_into(kind, i, bytes(i), &mut changed))
                .collect()
        };
        names.states = read(NameKind::State, om_counts.states, &|i| {
            optimizer_model.name_bytes(NameKind::State, i)
        });
        names.outputs = read(NameKind::Output, om_counts.outputs, &|i| {
            optimizer_model.name_bytes(NameKind::Output, i)
        });
        names.inputs = read(NameKind::Input, om_counts.inputs, &|i| {
            optimizer_model.name_bytes(NameKind::Input, i)
        });
        names.parameters = read(NameKind::Parameter, om_counts.parameters, &|i| {
            optimizer_model.name_bytes(NameKind::Parameter, i)
        });

        let optimizer = Optimizer::create(&libraries.optimizer, &mut optimizer_model);
        let observer = Observer::create(&libraries.observer, &mut observer_model);
        for (role, path, code) in [
            (Role::Optimizer, &p.optimizer, optimizer.bind_code()),
            (Role::Observer, &p.observer, observer.bind_code()),
        ] {
            if let Some(code) = code.filter(|&c| c != 0) {
                return Err(SetupError::Call {
                    role,
                    path: path.clone(),
                    function: crate::plugin::ext::BIND_MODEL,
                    code,
                });
            }
        }
        let mut simulation = libraries.simulation.as_ref().map(|api| {
            let mut s = Simulation::create(api);
            s.init();
            s
        });

        let oc = optimizer.model_counts();
        check_model_absurd(
            Role::Optimizer,
            &p.optimizer,
            oc,
            [
                "getOptModelParameterCount",
                "getOptModelStateCount",
                "getOptModelInputCount",
                "getOptModelOutputCount",
            ],
        )?;
        let bc = observer.model_counts();
        check_model_absurd(
            Role::Observer,
            &p.observer,
            bc,
            [
                "getObsModelParameterCount",
                "getObsModelStateCount",
                "getObsModelInputCount",
                "getObsModelOutputCount",
            ],
        )?;
        check_counts(
            (model_role(true), &p.optimizer_model, om_counts),
            (model_role(false), &p.observer_model, bm_counts),
        )?;
        check_counts(
            (model_role(true), &p.optimizer_model, om_counts),
            (Role::Optimizer, &p.optimizer, oc),
        )?;
        check_counts(
            (Role::Optimizer, &p.optimizer, oc),
            (Role::Observer, &p.observer, bc),
        )?;
        let (simulation, ns, np) = match simulation.take() {
            Some(s) => {
                let (ns, np) = (s.state_count(), s.parameter_count());
                let null = s.handle().is_null();
                if (ns, np) != (oc.states, oc.parameters) && null && ns + np == 0 {
                    return Err(SetupError::CreateFailed {
                        role: Role::Simulation,
                        path: p.simulation.clone(),
                        function: "createSimApp",
                    });
                }
                (Plant::Library(s), ns, np)
            }
            None => {
                let target = udp::udp_target(&p.simulation.to_string_lossy())
                    .unwrap_or_default()
                    .to_string();
                let io_err = |error| SetupError::Io {
                    target: p.simulation.clone(),
                    error,
                };
                let ours = embocon_udp::Counts {
                    nu: oc.inputs as u32,
                    ny: oc.outputs as u32,
                    nx: oc.states as u32,
                    np: oc.parameters as u32,
                };
                let (plant, reply) =
                    UdpPlant::connect(&target, ours, (&names.inputs, &names.outputs), io)
                        .map_err(io_err)?;
                let theirs = reply.counts;
                for (what, a, b) in [
                    ("inputs", oc.inputs, theirs.nu as usize),
                    ("outputs", oc.outputs, theirs.ny as usize),
                ] {
                    if a != b {
                        return Err(SetupError::CountMismatch {
                            what,
                            a: (Role::Optimizer, p.optimizer.clone(), a),
                            b: (Role::Simulation, p.simulation.clone(), b),
                        });
                    }
                }
                (
                    Plant::Udp(Box::new(plant)),
                    theirs.nx as usize,
                    theirs.np as usize,
                )
            }
        };
        check_absurd(Role::Simulation, &p.simulation, "getSimStateCount", ns)?;
        check_absurd(Role::Simulation, &p.simulation, "getSimParameterCount", np)?;
        if ns != oc.states {
            return Err(SetupError::CountMismatch {
                what: "states",
                a: (Role::Optimizer, p.optimizer.clone(), oc.states),
                b: (Role::Simulation, p.simulation.clone(), ns),
            });
        }
        if np != oc.parameters {
            return Err(SetupError::CountMismatch {
                what: "parameters",
                a: (Role::Optimizer, p.optimizer.clone(), oc.parameters),
                b: (Role::Simulation, p.simulation.clone(), np),
            });
        }
        if oc.inputs == 0 {
            return Err(SetupError::NoInputs {
                path: p.optimizer_model.clone(),
            });
        }
        let optimizer_parameters = optimizer.parameter_count();
        check_absurd(
            Role::Optimizer,
            &p.optimizer,
            "getOptParameterCount",
            optimizer_parameters,
        )?;
        let observer_parameters = observer.parameter_count();
        check_absurd(
            Role::Observer,
            &p.observer,
            "getObsParameterCount",
            observer_parameters,
        )?;
        let kind = NameKind::OptimizerParameter;
        names.optimizer_parameters = (0..optimizer_parameters)
            .map(|i| sanitize_into(kind, i, optimizer.name_bytes(kind, i), &mut changed))
            .collect();
        let kind = NameKind::ObserverParameter;
        names.observer_parameters = (0..observer_parameters)
            .map(|i| sanitize_into(kind, i, observer.name_bytes(kind, i), &mut changed))
            .collect();
        names.changed = changed;

        Ok(Supervisor {
            optimizer,
            observer,
            simulation,
            optimizer_model,
            observer_model,
            counts: oc,
            optimizer_parameters,
            observer_parameters,
            names,
            buffers: Buffers::new(oc),
            libraries,
        })
    }

    /// Every part of the base cycle, the optimizer and the observer included.
    pub fn parts(&mut self) -> Parts<'_> {
        Parts {
            optimizer: Some(&mut self.optimizer),
            observer: Some(&mut self.observer),
            simulation: &mut self.simulation,
            buffers: &mut self.buffers,
        }
    }

    /// The parts of the base cycle without the calls in `away` (they run on threads of their
    /// own), and those calls' plugins: the optimizer, the observer.
    pub fn split(
        &mut self,
        away: &[crate::ring::Call],
    ) -> (Parts<'_>, Option<&mut Optimizer>, Option<&mut Observer>) {
        use crate::ring::Call;
        let opt_away = away.contains(&Call::Opt);
        let obs_away = away.contains(&Call::Obs);
        let (o, b) = (&mut self.optimizer, &mut self.observer);
        let (opt_here, opt_there) = if opt_away {
            (None, Some(o))
        } else {
            (Some(o), None)
        };
        let (obs_here, obs_there) = if obs_away {
            (None, Some(b))
        } else {
            (Some(b), None)
        };
        (
            Parts {
                optimizer: opt_here,
                observer: obs_here,
                simulation: &mut self.simulation,
                buffers: &mut self.buffers,
            },
            opt_there,
            obs_there,
        )
    }

    /// The role of the optimizer's model library: `model` in single-model mode.
    fn optimizer_model_role(&self) -> Role {
        if self.libraries.paths.single_model() {
            Role::Model
        } else {
            Role::OptimizerModel
        }
    }

    /// Computes the initial inputs and state: `u0 = getInitialInputs`, then either the
    /// plant's first sample `y0, p0 = makeSimStep(u0)` or GEMS's zero measurement, then
    /// `x0 = getInitialState(u0, y0)`. Leaves `u = u_prev = u0`, `x = x_prev = x0`.
    pub fn initialize(&mut self, how: InitialMeasurement) -> Result<(), SetupError> {
        self.initialize_with_noise(how, None)
    }

    /// [`Supervisor::initialize`], adding the scenario's measurement noise to the plant's first
    /// sample too, so that the observer never sees an exact measurement.
    pub fn initialize_with_noise(
        &mut self,
        how: InitialMeasurement,
        noise: Option<&mut crate::noise::Noise>,
    ) -> Result<(), SetupError> {
        let model = (
            self.optimizer_model_role(),
            self.libraries.paths.optimizer_model.clone(),
        );
        let sim = (Role::Simulation, self.libraries.paths.simulation.clone());
        let b = &mut self.buffers;
        let libs = &self.libraries;
        let call = libs.optimizer_model.library().calling("getInitialInputs");
        let rc = self.optimizer_model.initial_inputs(&mut b.u);
        drop(call);
        let u0 = [(args::INIT_U0, &b.u)];
        setup_call(&model, "getInitialInputs", rc, &u0, &u0)?;
        b.u_prev.copy_from_slice(&b.u);
        match how {
            InitialMeasurement::SimStep => {
                let mut shadow = guard::InputShadow::new(b.u.len());
                shadow.save(&[&b.u]);
                let rc = match (&mut self.simulation, libs.simulation.as_ref()) {
                    (Plant::Library(s), Some(api)) => {
                        let _call = api.library().calling("makeSimStep");
                        s.step(&b.u, &mut b.y, &mut b.p)
                    }
                    (Plant::Udp(n), _) => {
                        n.initial_step(&b.u, &mut b.y, &mut b.p).map_err(|error| {
                            SetupError::Io {
                                target: sim.1.clone(),
                                error,
                            }
                        })?
                    }
                    (Plant::Library(s), None) => s.step(&b.u, &mut b.y, &mut b.p),
                };
                let written = shadow.compare(&[args::SIM_U], &[&b.u]);
                let out = [
                    (args::SIM_U, &b.u),
                    (args::SIM_Y, &b.y),
                    (args::SIM_P, &b.p),
                ];
                written.map_err(|v| overwrite(&sim, "makeSimStep", v))?;
                // The cycle checks meascur for NaN, not pcur: so does setup.
                setup_call(&sim, "makeSimStep", rc, &out, &out[1..2])?;
            }
            InitialMeasurement::Zeros => b.y.fill(0.0),
        }
        if let (InitialMeasurement::SimStep, Some(noise)) = (how, noise) {
            noise.apply(&mut b.y);
        }
        let mut shadow = guard::InputShadow::new(b.u.len() + b.y.len());
        shadow.save(&[&b.u, &b.y]);
        let call = libs.optimizer_model.library().calling("getInitialState");
        let rc = self.optimizer_model.initial_state(&b.u, &b.y, &mut b.x);
        drop(call);
        let written = shadow.compare(&[args::INIT_U, args::INIT_Y], &[&b.u, &b.y]);
        written.map_err(|v| overwrite(&model, "getInitialState", v))?;
        let x0 = [
            (args::INIT_U, &b.u),
            (args::INIT_Y, &b.y),
            (args::INIT_X0, &b.x),
        ];
        setup_call(&model, "getInitialState", rc, &x0, &x0[2..])?;
        b.x_prev.copy_from_slice(&b.x);
        Ok(())
    }

    /// Applies `u` to the plant through one final `makeSimStep`, for a safe stop after an
    /// abnormal end (the caller passes the run file's safe input, or the controls the plant
    /// last accepted). Returns the code.
    pub fn apply_safe_input(&mut self, u: &[f64]) -> i32 {
        let b = &mut self.buffers;
        let n = u.len().min(b.safe_u.len());
        b.safe_u[..n].copy_from_slice(&u[..n]);
        match self
            .simulation
            .step(embocon_udp::SETUP_STEP - 1, &b.safe_u, &mut b.y, &mut b.p)
        {
            IoStep::Reply(code) => code,
            // No reply: the plant may not have applied it.
            IoStep::Held | IoStep::Stop(_) => -1,
        }
    }
}

/// [`name_or_default`], recording in `changed` a name that differs from the plugin's bytes.
fn sanitize_into(
    kind: NameKind,
    index: usize,
    raw: Option<Vec<u8>>,
    changed: &mut Vec<ChangedName>,
) -> String {
    let Some(raw) = raw else {
        return kind.default_name(index);
    };
    let name = name_or_default(kind, index, Some(&raw));
    if name.as_bytes() != raw.as_slice() && !raw.is_empty() {
        changed.push(ChangedName { kind, index, raw });
    }
    name
}

fn overwrite(who: &(Role, PathBuf), function: &'static str, violation: Violation) -> SetupError {
    SetupError::Overwrite {
        role: who.0,
        path: who.1.clone(),
        function,
        violation,
    }
}

/// The checks after a setup call: the guard zones of every vector of the call, its return
/// code, then the values of the outputs in `finite` (NaN or an infinity names the element).
fn setup_call(
    who: &(Role, PathBuf),
    function: &'static str,
    rc: i32,
    vectors: &[(Arg, &Guarded)],
    finite: &[(Arg, &Guarded)],
) -> Result<(), SetupError> {
    for (arg, v) in vectors {
        guard::check(*arg, v).map_err(|e| overwrite(who, function, e))?;
    }
    if rc != 0 {
        return Err(SetupError::Call {
            role: who.0,
            path: who.1.clone(),
            function,
            code: rc,
        });
    }
    for (arg, v) in finite {
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Err(SetupError::NonFinite {
                role: who.0,
                path: who.1.clone(),
                function,
                vector: arg.name,
                index,
                value: v[index].to_string(),
            });
        }
    }
    Ok(())
}
