//! Opening an FMU for a role: unpack, read the description, check it, load and
//! instantiate the binary, set the start values, initialize, and map EMBOCON's vectors to
//! FMU variables.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::api::{status_name, Api, Fail};
use crate::describe::{Causality, Description, Dim, Type, Variability, Version};
use crate::log::Log;
use crate::settings::{Interface, Settings, Start};
use crate::unpacked::Unpacked;

/// The role an FMU plays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The Model interface (`EMBOCON_FMU_MODEL`).
    Model,
    /// The SimulationApplication interface (`EMBOCON_FMU_SIM`).
    Plant,
}

/// EMBOCON's vector mapped to FMU variables: whole variables (arrays flattened
/// row-major), in order.
#[derive(Clone, Debug, Default)]
pub struct Vector {
    /// Value references, one per variable.
    pub vrs: Vec<u32>,
    /// One name per element: the variable's, or `A[1,2]` for array elements.
    pub names: Vec<String>,
}

impl Vector {
    /// Elements.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// No elements.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// Why the model role refuses an FMU with events.
const EVENTS_IN_THE_PLANT: &str = "an FMU with events belongs in the plant role \
     (EMBOCON_FMU_SIM), the Model interface has no time and no events";

/// Tokens of live instances of FMUs that can be instantiated only once per process.
static ONCE: Mutex<Option<HashSet<String>>> = Mutex::new(None);

/// An FMU instance ready for a role, with its vectors.
pub struct Fmu {
    /// The FMU as the settings name it: the start of every line printed.
    pub name: String,
    /// The instance.
    pub api: Box<dyn Api>,
    /// Its description.
    pub desc: Description,
    /// The interface used.
    pub interface: Interface,
    /// Continuous states and event indicators.
    pub nx: usize,
    /// Event indicators.
    pub nz: usize,
    /// `u`.
    pub inputs: Vector,
    /// `y`.
    pub outputs: Vector,
    /// `p`.
    pub parameters: Vector,
    /// The true states (plant) / the state names (model: the continuous states).
    pub states: Vector,
    /// The next time event after initialization (model exchange).
    pub next_time: Option<f64>,
    /// The settings it was opened with.
    pub settings: Settings,
    /// The start values to set before each initialization, resolved.
    starts: Vec<(u32, Vec<f64>)>,
    /// The FMI 3 structural parameters of `[start]` (value references, values), set in
    /// configuration mode after instantiation and again after each reset.
    structural: (Vec<u32>, Vec<u64>),
    /// Its key in [`ONCE`], if it holds one.
    once: Option<String>,
    /// The unpacked FMU, removed when dropped (after `api`, declared before it).
    _dir: Unpacked,
}

/// A role's create: the settings named by `var`, opened by `open`; a failure is printed
/// (one line) and becomes the SDK's NULL handle.
pub fn create_from_env<T>(
    var: &str,
    open: impl FnOnce(Settings, &str) -> Result<T, String>,
) -> Result<T, embocon_sdk::ErrorCode> {
    let opened = Settings::from_env(var)
        .map_err(|e| format!("embocon-fmu: {e}"))
        .and_then(|s| open(s, var));
    opened.map_err(|e| {
        eprintln!("{e}");
        embocon_sdk::ErrorCode::INVALID_ARGUMENT
    })
}

/// Says what went wrong in one line: `embocon-fmu: <fmu>: <why>`.
pub fn line(name: &str, why: &str) -> String {
    format!("embocon-fmu: {name}: {why}")
}

/// A failed FMI call in words, just after it, with what the FMU logged during it.
pub fn fail_text(f: Fail, log: &Log) -> String {
    fail_text_quoting(f, &log.last())
}

/// A failed FMI call in words, reported after more calls, with what the FMU logged during
/// it (kept by [`Log::keep`] when it failed).
pub fn kept_fail_text(f: Fail, log: &Log) -> String {
    fail_text_quoting(f, &log.kept())
}

/// A failed FMI call in words, quoting `msg` (none if empty).
fn fail_text_quoting(f: Fail, msg: &str) -> String {
    let status = status_name(f.func, f.status);
    if f.status == Fail::ADAPTER {
        // No FMI call failed: whatever the FMU logged last is not about this.
        format!("{} failed", f.func)
    } else if f.status == -1 {
        format!("the FMU has no {}", f.func)
    } else if msg.is_empty() {
        format!("{} returned {status}", f.func)
    } else {
        format!("{} returned {status}: {msg}", f.func)
    }
}

fn platform_dir(v: Version) -> &'static str {
    match (v, cfg!(target_arch = "aarch64")) {
        (Version::Fmi2, false) => "linux64",
        (Version::Fmi2, true) => "aarch64-linux",
        (Version::Fmi3, false) => "x86_64-linux",
        (Version::Fmi3, true) => "aarch64-linux",
    }
}

fn unpack(fmu: &Path) -> Result<Unpacked, String> {
    let file = std::fs::File::open(fmu).map_err(|e| format!("cannot open: {e}"))?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| format!("not an FMU (a zip archive): {e}"))?;
    let dir = Unpacked::new().map_err(|e| format!("cannot create a temporary folder: {e}"))?;
    zip.extract(dir.path())
        .map_err(|e| format!("cannot unpack: {e}"))?;
    Ok(dir)
}

/// Expands a variable's dimensions: sizes from `Fixed` or from the `UInt64` variable named
/// by value reference (a `[start]` value overrides its start).
fn sizes(
    desc: &Description,
    dims: &[Dim],
    starts: &[(String, Start)],
) -> Result<Vec<usize>, String> {
    dims.iter()
        .map(|d| match *d {
            Dim::Fixed(n) => Ok(n as usize),
            Dim::Ref(vr) => {
                let i = desc.by_vr(vr).ok_or_else(|| {
                    format!("a Dimension names value reference {vr} that no variable has")
                })?;
                let v = &desc.vars[i];
                let set = starts
                    .iter()
                    .find(|(n, _)| *n == v.name)
                    .map(|(_, s)| match s {
                        Start::Scalar(x) => *x,
                        Start::Array(a) => a.first().copied().unwrap_or(0.0),
                    });
                let n = set
                    .or_else(|| v.start.first().copied())
                    .ok_or_else(|| format!("dimension {} has no start value", v.name))?;
                Ok(n as usize)
            }
        })
        .collect()
}

fn element_names(name: &str, sizes: &[usize]) -> Vec<String> {
    if sizes.is_empty() {
        return vec![name.to_string()];
    }
    let total: usize = sizes.iter().product();
    (0..total)
        .map(|mut flat| {
            let mut idx = vec![0; sizes.len()];
            for (k, &n) in sizes.iter().enumerate().rev() {
                idx[k] = flat % n + 1;
                flat /= n;
            }
            let parts: Vec<String> = idx.iter().map(usize::to_string).collect();
            format!("{name}[{}]", parts.join(","))
        })
        .collect()
}

impl Fmu {
    /// Opens the FMU of `settings` for `role`. The error is the reason, one line without
    /// the FMU's name (see [`line()`]).
    pub fn open(settings: Settings, role: Role, origin: &str) -> Result<Fmu, String> {
        let fmu = &settings.fmu;
        if !fmu.is_file() {
            return Err(format!("no such file (named by {origin})"));
        }
        let dir = unpack(fmu)?;
        let xml = std::fs::read_to_string(dir.path().join("modelDescription.xml"))
            .map_err(|_| "no modelDescription.xml in the archive".to_string())?;
        let desc = Description::parse(&xml)?;
        let interface = match (role, settings.interface) {
            (Role::Model, Some(Interface::CoSimulation)) => {
                return Err("the model role needs model exchange (getDerivatives): \
                            co-simulation has no derivatives"
                    .to_string())
            }
            (_, Some(i)) => i,
            (Role::Plant, None) if desc.co_simulation.is_some() => Interface::CoSimulation,
            _ => Interface::ModelExchange,
        };
        let iface = match interface {
            Interface::CoSimulation => desc.co_simulation.clone(),
            Interface::ModelExchange => desc.model_exchange.clone(),
        };
        let Some(iface) = iface else {
            let has = match (&desc.model_exchange, &desc.co_simulation) {
                (None, None) => {
                    return Err("the FMU has neither model exchange nor co-simulation".to_string())
                }
                (Some(_), _) => "model exchange",
                (_, Some(_)) => "co-simulation",
            };
            let want = match interface {
                Interface::CoSimulation => "co-simulation",
                Interface::ModelExchange => "model exchange",
            };
            return Err(format!("the FMU has no {want} (it has {has})"));
        };
        if role == Role::Model && desc.event_indicators > 0 {
            return Err(format!(
                "it has {} event indicators: {EVENTS_IN_THE_PLANT}",
                desc.event_indicators
            ));
        }
        if role == Role::Model && desc.needs_completed_step {
            // A model is evaluated, not integrated: no step to report, no step events.
            return Err(format!(
                "it needs fmi3CompletedIntegratorStep after every integrator step \
                 (needsCompletedIntegratorStep): {EVENTS_IN_THE_PLANT}"
            ));
        }
        let platform = platform_dir(desc.version);
        let rel = PathBuf::from("binaries")
            .join(platform)
            .join(format!("{}.so", iface.identifier));
        let binary = dir.path().join(&rel);
        if !binary.is_file() {
            let mut has: Vec<String> = std::fs::read_dir(dir.path().join("binaries"))
                .map(|d| {
                    d.filter_map(|e| e.ok())
                        .map(|e| e.file_name().to_string_lossy().into_owned())
                        .collect()
                })
                .unwrap_or_default();
            has.sort();
            let has = if has.is_empty() {
                "no binaries at all".to_string()
            } else {
                format!("binaries for {}", has.join(", "))
            };
            return Err(format!(
                "no Linux binary: {} is not in the FMU ({has})",
                rel.display()
            ));
        }
        let once = if iface.once_per_process {
            let mut live = ONCE.lock().unwrap_or_else(|e| e.into_inner());
            let set = live.get_or_insert_with(HashSet::new);
            if !set.insert(desc.token.clone()) {
                return Err(
                    "canBeInstantiatedOnlyOncePerProcess: an instance of this FMU already \
                     exists in this process, a second one is refused"
                        .to_string(),
                );
            }
            Some(desc.token.clone())
        } else {
            None
        };
        let release = |once: &Option<String>| {
            if let Some(t) = once {
                if let Some(set) = ONCE.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
                    set.remove(t);
                }
            }
        };
        let r = Self::instantiate(
            settings.clone(),
            role,
            desc,
            interface,
            &iface.identifier,
            binary,
            dir,
            once.clone(),
        );
        if r.is_err() {
            release(&once);
        }
        r
    }

    #[allow(clippy::too_many_arguments)]
    fn instantiate(
        settings: Settings,
        role: Role,
        desc: Description,
        interface: Interface,
        identifier: &str,
        binary: PathBuf,
        dir: Unpacked,
        once: Option<String>,
    ) -> Result<Fmu, String> {
        let name = settings.fmu.display().to_string();
        let log = Log::new(&name);
        let resources = dir.path().join("resources");
        let nx_desc = desc.states.len();
        let api: Box<dyn Api> = match (desc.version, interface) {
            (Version::Fmi2, i) => Box::new(crate::fmi2::Instance::new(
                &binary,
                match i {
                    Interface::CoSimulation => crate::fmi2::Kind::CoSimulation,
                    Interface::ModelExchange => crate::fmi2::Kind::ModelExchange,
                },
                identifier,
                &desc.token,
                &resources,
                nx_desc,
                desc.event_indicators,
                log,
            )?),
            (Version::Fmi3, i) => Box::new(crate::fmi3::Instance::new(
                &binary,
                match i {
                    Interface::CoSimulation => crate::fmi3::Kind::CoSimulation,
                    Interface::ModelExchange => crate::fmi3::Kind::ModelExchange,
                },
                identifier,
                &desc.token,
                &resources,
                log,
            )?),
        };
        let api: Box<dyn Api> = if role == Role::Plant && crate::timing::enabled() {
            Box::new(crate::timing::Timed::new(api))
        } else {
            api
        };
        let mut fmu = Fmu {
            name,
            api,
            desc,
            interface,
            nx: nx_desc,
            nz: 0,
            inputs: Vector::default(),
            outputs: Vector::default(),
            parameters: Vector::default(),
            states: Vector::default(),
            next_time: None,
            starts: Vec::new(),
            structural: (Vec::new(), Vec::new()),
            settings,
            once,
            _dir: dir,
        };
        fmu.configure(role)?;
        fmu.initialize()?;
        if role == Role::Model {
            if let Some(t) = fmu.next_time {
                return Err(format!(
                    "it has a time event at t = {t}: {EVENTS_IN_THE_PLANT}"
                ));
            }
        }
        Ok(fmu)
    }

    /// Resolves `[start]` (structural parameters first, in configuration mode) and the
    /// vectors.
    fn configure(&mut self, role: Role) -> Result<(), String> {
        let s = self.settings.clone();
        let mut structural: Vec<(u32, u64)> = Vec::new();
        let mut starts = Vec::new();
        for (name, value) in &s.start {
            let i = self
                .desc
                .var(name)
                .ok_or_else(|| format!("unknown variable `{name}` in [start]"))?;
            let v = self.desc.vars[i].clone();
            let values = match value {
                Start::Scalar(x) => vec![*x],
                Start::Array(a) => a.clone(),
            };
            match v.ty {
                Type::UInt64 => {
                    if values.len() != 1 || values[0] < 0.0 || values[0].fract() != 0.0 {
                        return Err(format!("[start] {name}: a UInt64 takes one integer >= 0"));
                    }
                    if v.causality == Causality::StructuralParameter {
                        structural.push((v.vr, values[0] as u64));
                    } else {
                        return Err(format!(
                            "[start] {name}: only UInt64 structural parameters can be set, \
                             it is not one"
                        ));
                    }
                }
                Type::Real => {
                    let sz = sizes(&self.desc, &v.dims, &s.start)?;
                    let want: usize = sz.iter().product();
                    if values.len() != want {
                        let shape = sz
                            .iter()
                            .map(usize::to_string)
                            .collect::<Vec<_>>()
                            .join("x");
                        return Err(if sz.is_empty() {
                            format!("[start] {name}: {} values for a scalar", values.len())
                        } else {
                            format!(
                                "[start] {name}: {} values for an array of {want} ({shape})",
                                values.len()
                            )
                        });
                    }
                    starts.push((v.vr, values));
                }
                Type::Other(t) => {
                    return Err(format!(
                        "[start] {name} is a {t} variable: only Real/Float64 values (and FMI 3 \
                         UInt64 structural parameters) can be set"
                    ))
                }
            }
        }
        self.structural = structural.into_iter().unzip();
        self.set_structural()
            .map_err(|f| fail_text(f, self.api.log()))?;
        self.starts = starts;
        let d = &self.desc;
        let real = |c: Causality, tunable: bool| -> Vec<String> {
            d.vars
                .iter()
                .filter(|v| {
                    v.ty == Type::Real
                        && v.causality == c
                        && (!tunable || v.variability == Variability::Tunable)
                })
                .map(|v| v.name.clone())
                .collect()
        };
        let state_names: Vec<String> = d.states.iter().map(|&i| d.vars[i].name.clone()).collect();
        let inputs = s
            .inputs
            .clone()
            .unwrap_or_else(|| real(Causality::Input, false));
        let outputs = s
            .outputs
            .clone()
            .unwrap_or_else(|| real(Causality::Output, false));
        let parameters = s
            .parameters
            .clone()
            .unwrap_or_else(|| real(Causality::Parameter, true));
        let states = match role {
            Role::Plant => s.states.clone().unwrap_or_else(|| state_names.clone()),
            Role::Model => state_names,
        };
        for (key, list) in [
            ("inputs", &s.inputs),
            ("outputs", &s.outputs),
            ("parameters", &s.parameters),
            ("states", &s.states),
        ] {
            if key == "states" && role == Role::Model {
                continue; // the model's states are the FMU's own
            }
            for name in list.iter().flatten() {
                if let Some(why) = self
                    .desc
                    .var(name)
                    .and_then(|i| self.wrong_causality(key, i))
                {
                    return Err(format!("{}: {why}", s.where_is(key)));
                }
            }
        }
        self.inputs = self.vector(&inputs, "inputs")?;
        self.outputs = self.vector(&outputs, "outputs")?;
        self.parameters = self.vector(&parameters, "parameters")?;
        if let Some(bad) = parameters.iter().filter(|_| role == Role::Model).find(|n| {
            self.desc
                .var(n)
                .is_some_and(|i| self.desc.vars[i].variability != Variability::Tunable)
        }) {
            return Err(format!(
                "parameters: `{bad}` is not tunable: setParameter would set it after \
                 initialization"
            ));
        }
        self.states = self.vector(&states, "states")?;
        Ok(())
    }

    /// Why variable `i` cannot be in the settings list `key`, if it cannot: `inputs` take
    /// inputs, `outputs` outputs and local variables, `parameters` parameters, `states`
    /// local variables and outputs that are not derivatives.
    fn wrong_causality(&self, key: &str, i: usize) -> Option<String> {
        let v = &self.desc.vars[i];
        let c = v.causality;
        let (ok, want) = match key {
            "inputs" => (c == Causality::Input, "an input"),
            "outputs" => (
                matches!(c, Causality::Output | Causality::Local),
                "an output",
            ),
            "parameters" => (c == Causality::Parameter, "a parameter"),
            _ => {
                if self.desc.derivatives.contains(&i) {
                    return Some(format!("{} is a derivative, not a state", v.name));
                }
                (matches!(c, Causality::Output | Causality::Local), "a state")
            }
        };
        (!ok).then(|| format!("{} is {}, not {want}", v.name, c.with_article()))
    }

    fn vector(&self, names: &[String], key: &str) -> Result<Vector, String> {
        let mut v = Vector::default();
        for n in names {
            let i = self
                .desc
                .var(n)
                .ok_or_else(|| format!("unknown variable `{n}` in {key}"))?;
            let var = &self.desc.vars[i];
            if var.ty != Type::Real {
                return Err(format!("{key}: `{n}` is not a Real/Float64 variable"));
            }
            let sz = sizes(&self.desc, &var.dims, &self.settings.start)?;
            v.vrs.push(var.vr);
            v.names.extend(element_names(n, &sz));
        }
        Ok(v)
    }

    /// Sets the start values, initializes, and (model exchange) runs the first event
    /// iteration into continuous-time mode. Also used by `initSimApp` after a reset.
    pub fn initialize(&mut self) -> Result<(), String> {
        let r = self.initialize_inner();
        self.api.log().set_printing(false);
        r.map_err(|f| fail_text(f, self.api.log()))
    }

    fn initialize_inner(&mut self) -> Result<(), Fail> {
        self.api.log().set_printing(true);
        for (vr, values) in &self.starts {
            self.api.set_f64(&[*vr], values)?;
        }
        let (t0, tol) = (self.desc.start_time, self.desc.tolerance);
        self.api.enter_initialization(t0, tol)?;
        self.api.exit_initialization()?;
        if self.interface == Interface::ModelExchange {
            self.next_time = event_iteration(&mut *self.api)?;
            self.api.enter_continuous_time_mode()?;
            if self.desc.version == Version::Fmi3 {
                let (nx, nz) = self.api.counts()?;
                self.nx = nx;
                self.nz = nz;
            } else {
                self.nz = self.desc.event_indicators;
            }
        }
        Ok(())
    }

    /// Sets the structural parameters in configuration mode (none: no call).
    fn set_structural(&mut self) -> Result<(), Fail> {
        if self.structural.0.is_empty() {
            return Ok(());
        }
        self.api.enter_configuration_mode()?;
        self.api.set_u64(&self.structural.0, &self.structural.1)?;
        self.api.exit_configuration_mode()
    }

    /// Resets the instance and initializes it again (`initSimApp` after steps). A reset
    /// gives structural parameters their defaults: they are set again first.
    pub fn reinitialize(&mut self) -> Result<(), String> {
        self.api.log().set_printing(true);
        let r = self.api.reset().and_then(|()| self.set_structural());
        if let Err(f) = r {
            return Err(fail_text(f, self.api.log()));
        }
        self.initialize()
    }
}

/// Event mode's discrete-state iteration; returns the next time event.
///
/// # Real-time
/// FMI calls only; no allocation. At most 1000 rounds.
pub fn event_iteration(api: &mut dyn Api) -> Result<Option<f64>, Fail> {
    for _ in 0..1000 {
        let info = api.update_discrete_states()?;
        if info.terminate {
            return Err(Fail {
                func: "terminateSimulation from the FMU's event update",
                status: 3,
            });
        }
        if !info.again {
            return Ok(info.next_time);
        }
    }
    Err(Fail::adapter(
        "the event iteration (1000 rounds without convergence)",
    ))
}

impl Drop for Fmu {
    fn drop(&mut self) {
        self.api.log().set_printing(true);
        let _ = self.api.terminate();
        if let Some(t) = &self.once {
            if let Some(set) = ONCE.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
                set.remove(t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_adapter_failure_quotes_no_message_of_an_earlier_call() {
        let mut log = Log::new("t.fmu");
        log.log_as_the_fmu(3, "the earlier call's trouble");
        let call = Fail {
            func: "fmi3DoStep",
            status: 3,
        };
        assert_eq!(
            fail_text(call, &log),
            "fmi3DoStep returned fmi3Error: the earlier call's trouble"
        );
        let own = Fail::adapter("the integrator (step size underflow)");
        assert_eq!(
            fail_text(own, &log),
            "the integrator (step size underflow) failed"
        );
        log.keep();
        assert_eq!(
            kept_fail_text(own, &log),
            "the integrator (step size underflow) failed"
        );
    }
}
