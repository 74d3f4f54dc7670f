//! A test-only EMBOCON plugin set written with `embocon-sdk`, whose `makeObsStep` (or
//! `makeOptStep`) panics on a chosen call: `librust_panic_plugin.so`.
//!
//! The executive's tests (`tests/tests/rust_plugins.rs`) use it to prove the row "a Rust
//! plugin panics" of issue 6's fault matrix: the SDK turns the panic into the error code
//! -99 ([`ErrorCode::PANIC`]), and the executive stops cleanly on that code like on any
//! other, naming the function, the step and the code.
//!
//! # One library, four interfaces
//!
//! The SDK's export macros generate disjoint symbol sets (`createModel` ...,
//! `createOptimizer` ..., `createObserver` ..., `createSimApp` ...), so this one crate
//! exports a complete plugin set: a run file names the same library as model, optimizer,
//! observer and simulation. The optimizer and the observer embed the model type
//! [`Lag`] and adopt the handles that this library's `createModel` returns (the SDK's
//! [`SharedModel`] rule: an adopter accepts only handles of its own model type).
//!
//! # The system
//!
//! A first-order lag with sample period [`DT`] = 0.01 s:
//!
//! | count | value | names |
//! |---|---:|---|
//! | parameters | 1 | `rate` (default 1, must be > 0) |
//! | states | 1 | `level` |
//! | inputs | 1 | `drive` |
//! | outputs | 1 | `level_meas` |
//!
//! * **Model** [`Lag`]: `level' = -rate * level + drive`; `getInitialInputs` gives 0,
//!   `getInitialState` takes the measured level.
//! * **Simulation** [`LagPlant`]: the exact discretisation of the model over [`DT`],
//!   `level+ = phi level + (1 - phi) / rate * drive` with `phi = exp(-rate DT)`, starting
//!   at level 0 with rate 1 (no configuration, no noise). It measures the level exactly,
//!   reports `pcur = [rate]`, and provides true states and parameters.
//! * **Optimizer** [`Controller`]: `drive = rate * setpoint + gain * (setpoint - level)`;
//!   parameters `gain` (default 5) and `setpoint` (default 1).
//! * **Observer** [`Filter`]: predicts `level` over one period with the model and the
//!   controls, then blends in the measurement: `x = xp + blend (y - xp)`; parameter
//!   `blend` (default 0.5, in `[0, 1]`).
//!
//! Every function is a pure function of its inputs and the call history: two runs with
//! the same settings give the same numbers, bit for bit. The optional step details are
//! not provided (the SDK's default: code 1, not available).
//!
//! # Making it panic
//!
//! Two environment variables, read when the observer and the optimizer are created
//! (`createObserver`, `createOptimizer`; a run file's `[env]` table can set them):
//!
//! | variable | meaning |
//! |---|---|
//! | `RUST_PANIC_AT` | the 0-based index of the call that panics, counted per observer or optimizer handle; unset or empty: never panic |
//! | `RUST_PANIC_IN` | `makeObsStep` (the default) or `makeOptStep`: the function that panics |
//!
//! `RUST_PANIC_AT=49` makes the 50th call panic, which under the executive is step 49
//! (neither step function is called during setup). The panic message is
//! `rust-panic-plugin: <function> panics on call <n> (RUST_PANIC_AT)`; the standard panic
//! hook prints it to stderr. After the panic the SDK has poisoned the handle: every later
//! step or setter call on it returns -98 ([`ErrorCode::POISONED`]) without calling the
//! plugin. A value that is not a number, or an unknown function name, makes the create
//! function print one line saying why and return NULL.
//!
//! # Watching the plant
//!
//! With `RUST_PLANT_PRINT_FROM=N` (read by `createSimApp`), every `makeSimStep` call from
//! index N on prints the control it received: `rust-panic-plugin: makeSimStep call 50:
//! drive = 0.8`. Under the executive call 0 is the setup sample, so step k is call k + 1.
#![deny(unsafe_code)]
#![deny(missing_docs)]

use embocon_sdk::{
    Dims, ErrorCode, Model, Observer, Optimizer, OwnedModel, SharedModel, SimDims, Simulation,
};

/// The sample period of the plant and of the observer's prediction, in seconds.
pub const DT: f64 = 0.01;

/// The environment variable with the index of the call that panics.
pub const PANIC_AT_ENV: &str = "RUST_PANIC_AT";

/// The environment variable naming the function that panics.
pub const PANIC_IN_ENV: &str = "RUST_PANIC_IN";

/// The environment variable with the first `makeSimStep` call whose control the plant prints.
pub const PLANT_PRINT_FROM_ENV: &str = "RUST_PLANT_PRINT_FROM";

/// Which step function panics, and on which call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PanicPlan {
    /// The function: `"makeObsStep"` or `"makeOptStep"`.
    pub function: &'static str,
    /// The 0-based call index; `None` for never.
    pub at: Option<u64>,
}

impl PanicPlan {
    /// Parses the values of [`PANIC_AT_ENV`] and [`PANIC_IN_ENV`].
    pub fn parse(at: Option<&str>, function: Option<&str>) -> Result<Self, String> {
        let function = match function.map(str::trim) {
            None | Some("") | Some("makeObsStep") => "makeObsStep",
            Some("makeOptStep") => "makeOptStep",
            Some(other) => {
                return Err(format!(
                    "{PANIC_IN_ENV}={other:?}: must be makeObsStep or makeOptStep"
                ))
            }
        };
        let at = match at.map(str::trim) {
            None | Some("") => None,
            Some(s) => Some(s.parse::<u64>().map_err(|e| {
                format!("{PANIC_AT_ENV}={s:?}: not a call index (0, 1, 2, ...): {e}")
            })?),
        };
        Ok(PanicPlan { function, at })
    }

    /// The plan the environment asks for.
    pub fn from_env() -> Result<Self, String> {
        let var = |name| std::env::var(name).ok();
        Self::parse(var(PANIC_AT_ENV).as_deref(), var(PANIC_IN_ENV).as_deref())
    }

    /// The call index at which `function` must panic, if any.
    fn for_function(self, function: &str) -> Option<u64> {
        if self.function == function {
            self.at
        } else {
            None
        }
    }
}

/// Reads the plan for `function` at create time; prints why and fails on a bad value.
fn plan_for(function: &str) -> Result<Option<u64>, ErrorCode> {
    match PanicPlan::from_env() {
        Ok(plan) => Ok(plan.for_function(function)),
        Err(why) => {
            eprintln!("rust-panic-plugin: {why}");
            Err(ErrorCode::FAILED)
        }
    }
}

/// Counts the calls of one step function and panics on the planned one.
#[derive(Clone, Copy, Debug)]
struct CallCounter {
    function: &'static str,
    calls: u64,
    panic_at: Option<u64>,
}

impl CallCounter {
    fn new(function: &'static str) -> Result<Self, ErrorCode> {
        Ok(CallCounter {
            function,
            calls: 0,
            panic_at: plan_for(function)?,
        })
    }

    /// Counts one call; panics if it is the planned one.
    fn tick(&mut self) {
        let n = self.calls;
        self.calls += 1;
        if self.panic_at == Some(n) {
            panic!(
                "rust-panic-plugin: {} panics on call {n} ({PANIC_AT_ENV})",
                self.function
            );
        }
    }
}

/// `exp(-rate DT)` and `(1 - exp(-rate DT)) / rate`: the exact discretisation.
fn discretise(rate: f64) -> (f64, f64) {
    let phi = (-rate * DT).exp();
    (phi, (1.0 - phi) / rate)
}

fn check_rate(rate: f64) -> Result<(), ErrorCode> {
    if rate > 0.0 && rate.is_finite() {
        Ok(())
    } else {
        Err(ErrorCode::invalid_parameter(0))
    }
}

const DIMS: Dims = Dims {
    parameters: 1,
    states: 1,
    inputs: 1,
    outputs: 1,
};

/// The model: a first-order lag `level' = -rate * level + drive`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lag {
    /// The decay rate, 1/s.
    pub rate: f64,
}

impl Model for Lag {
    fn create() -> Result<Self, ErrorCode> {
        Ok(Lag { rate: 1.0 })
    }
    fn dims(&self) -> Dims {
        DIMS
    }
    fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> {
        check_rate(p[0])?;
        self.rate = p[0];
        Ok(())
    }
    fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> {
        u0[0] = 0.0;
        Ok(())
    }
    fn initial_state(&self, _u: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> {
        x0[0] = y[0];
        Ok(())
    }
    fn derivatives(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode> {
        dx[0] = -self.rate * x[0] + u[0];
        Ok(0.0)
    }
    fn parameter_name(&self, _index: usize) -> &str {
        "rate"
    }
    fn state_name(&self, _index: usize) -> &str {
        "level"
    }
    fn input_name(&self, _index: usize) -> &str {
        "drive"
    }
    fn output_name(&self, _index: usize) -> &str {
        "level_meas"
    }
}

impl SharedModel for Lag {
    const ID: &'static str = "rust-panic-plugin 0.1.0 Lag";
}

/// The optimizer's context: its parameters and model parameters.
#[derive(Clone, Copy, Debug)]
pub struct ControllerContext {
    gain: f64,
    setpoint: f64,
    model: Lag,
}

/// The optimizer: proportional control with a steady-state feed-forward.
#[derive(Debug)]
pub struct Controller {
    model: OwnedModel<Lag>,
    counter: CallCounter,
}

impl Optimizer for Controller {
    type Model = Lag;
    type Context = ControllerContext;

    fn new(model: OwnedModel<Lag>) -> Result<Self, ErrorCode> {
        Ok(Controller {
            model,
            counter: CallCounter::new("makeOptStep")?,
        })
    }
    fn model(&self) -> &Lag {
        &self.model
    }
    fn parameter_count(&self) -> usize {
        2
    }
    fn init_context(&mut self) -> Result<ControllerContext, ErrorCode> {
        Ok(ControllerContext {
            gain: 5.0,
            setpoint: 1.0,
            model: *self.model,
        })
    }
    fn clone_context(
        &mut self,
        source: &ControllerContext,
    ) -> Result<ControllerContext, ErrorCode> {
        Ok(*source)
    }
    fn set_model_parameters(
        &mut self,
        ctx: &mut ControllerContext,
        p: &[f64],
        _p_flag: Option<&[i32]>,
    ) -> Result<(), ErrorCode> {
        ctx.model.set_parameters(p)
    }
    fn set_parameters(
        &mut self,
        ctx: &mut ControllerContext,
        optp: &[f64],
    ) -> Result<(), ErrorCode> {
        for (i, v) in optp.iter().enumerate() {
            if !v.is_finite() {
                return Err(ErrorCode::invalid_parameter(i));
            }
        }
        ctx.gain = optp[0];
        ctx.setpoint = optp[1];
        Ok(())
    }
    fn step(
        &mut self,
        ctx: &mut ControllerContext,
        xcur: &[f64],
        _uprev: &[f64],
        ucur: &mut [f64],
    ) -> Result<(), ErrorCode> {
        self.counter.tick();
        ucur[0] = ctx.model.rate * ctx.setpoint + ctx.gain * (ctx.setpoint - xcur[0]);
        Ok(())
    }
    fn parameter_name(&self, index: usize) -> &str {
        ["gain", "setpoint"][index]
    }
}

/// The observer's context: its parameter and model parameters.
#[derive(Clone, Copy, Debug)]
pub struct FilterContext {
    blend: f64,
    model: Lag,
}

/// The observer: one-period prediction with the model, blended with the measurement.
#[derive(Debug)]
pub struct Filter {
    model: OwnedModel<Lag>,
    counter: CallCounter,
}

impl Observer for Filter {
    type Model = Lag;
    type Context = FilterContext;

    fn new(model: OwnedModel<Lag>) -> Result<Self, ErrorCode> {
        Ok(Filter {
            model,
            counter: CallCounter::new("makeObsStep")?,
        })
    }
    fn model(&self) -> &Lag {
        &self.model
    }
    fn parameter_count(&self) -> usize {
        1
    }
    fn init_context(&mut self) -> Result<FilterContext, ErrorCode> {
        Ok(FilterContext {
            blend: 0.5,
            model: *self.model,
        })
    }
    fn clone_context(&mut self, source: &FilterContext) -> Result<FilterContext, ErrorCode> {
        Ok(*source)
    }
    fn set_model_parameters(
        &mut self,
        ctx: &mut FilterContext,
        p: &[f64],
        _p_flag: Option<&[i32]>,
    ) -> Result<(), ErrorCode> {
        ctx.model.set_parameters(p)
    }
    fn set_parameters(&mut self, ctx: &mut FilterContext, obsp: &[f64]) -> Result<(), ErrorCode> {
        if !(0.0..=1.0).contains(&obsp[0]) {
            return Err(ErrorCode::invalid_parameter(0));
        }
        ctx.blend = obsp[0];
        Ok(())
    }
    fn step(
        &mut self,
        ctx: &mut FilterContext,
        ucur: &[f64],
        ycur: &[f64],
        xprev: &[f64],
        xcur: &mut [f64],
    ) -> Result<(), ErrorCode> {
        self.counter.tick();
        let (phi, gamma) = discretise(ctx.model.rate);
        let predicted = phi * xprev[0] + gamma * ucur[0];
        xcur[0] = predicted + ctx.blend * (ycur[0] - predicted);
        Ok(())
    }
    fn parameter_name(&self, _index: usize) -> &str {
        "blend"
    }
}

/// The plant: the lag integrated exactly over [`DT`], from level 0 with rate 1.
#[derive(Clone, Copy, Debug)]
pub struct LagPlant {
    level: f64,
    rate: f64,
    /// `makeSimStep` calls so far.
    calls: u64,
    /// From [`PLANT_PRINT_FROM_ENV`]: the first call whose control is printed.
    print_from: Option<u64>,
}

impl LagPlant {
    const START: LagPlant = LagPlant {
        level: 0.0,
        rate: 1.0,
        calls: 0,
        print_from: None,
    };
}

impl Simulation for LagPlant {
    /// Reads [`PLANT_PRINT_FROM_ENV`]: with a call index N, every `makeSimStep` call from N
    /// on prints `rust-panic-plugin: makeSimStep call <i>: drive = <ucur[0]>` to stderr
    /// (the shortest text that reads back as the same double), so that a test sees what the
    /// plant received. A value that is not a number makes it print why and fail.
    fn create() -> Result<Self, ErrorCode> {
        let print_from = match std::env::var(PLANT_PRINT_FROM_ENV) {
            Err(_) => None,
            Ok(v) => Some(v.trim().parse::<u64>().map_err(|e| {
                eprintln!("rust-panic-plugin: {PLANT_PRINT_FROM_ENV}={v:?}: not a call index: {e}");
                ErrorCode::FAILED
            })?),
        };
        Ok(LagPlant {
            print_from,
            ..Self::START
        })
    }
    fn dims(&self) -> SimDims {
        SimDims {
            parameters: 1,
            states: 1,
            inputs: 1,
            measurements: 1,
        }
    }
    fn init(&mut self) {
        *self = LagPlant {
            print_from: self.print_from,
            ..Self::START
        };
    }
    fn step(&mut self, ucur: &[f64], meas: &mut [f64], p: &mut [f64]) -> Result<(), ErrorCode> {
        if self.print_from.is_some_and(|n| self.calls >= n) {
            eprintln!(
                "rust-panic-plugin: makeSimStep call {}: drive = {:?}",
                self.calls, ucur[0]
            );
        }
        self.calls += 1;
        let (phi, gamma) = discretise(self.rate);
        self.level = phi * self.level + gamma * ucur[0];
        meas[0] = self.level;
        p[0] = self.rate;
        Ok(())
    }
    fn true_states(&self, x: &mut [f64]) -> Result<(), ErrorCode> {
        x[0] = self.level;
        Ok(())
    }
    fn true_parameters(&self, p: &mut [f64]) -> Result<(), ErrorCode> {
        p[0] = self.rate;
        Ok(())
    }
}

embocon_sdk::export_model!(Lag);
embocon_sdk::export_optimizer!(Controller);
embocon_sdk::export_observer!(Filter);
embocon_sdk::export_simulation!(LagPlant);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_parses_and_refuses_bad_values() {
        assert_eq!(
            PanicPlan::parse(None, None),
            Ok(PanicPlan {
                function: "makeObsStep",
                at: None
            })
        );
        assert_eq!(
            PanicPlan::parse(Some("49"), Some("makeOptStep")),
            Ok(PanicPlan {
                function: "makeOptStep",
                at: Some(49)
            })
        );
        assert_eq!(PanicPlan::parse(Some(" "), None).unwrap().at, None);
        assert!(PanicPlan::parse(Some("x"), None).is_err());
        assert!(PanicPlan::parse(Some("-1"), None).is_err());
        assert!(PanicPlan::parse(None, Some("makeSimStep")).is_err());
        let plan = PanicPlan::parse(Some("3"), None).unwrap();
        assert_eq!(plan.for_function("makeObsStep"), Some(3));
        assert_eq!(plan.for_function("makeOptStep"), None);
    }

    /// The only test that touches the environment (tests run in parallel threads).
    #[test]
    #[allow(unsafe_code)]
    fn the_planned_call_returns_the_panic_code_and_poisons_the_handle() {
        std::env::set_var(PANIC_AT_ENV, "2");
        std::env::remove_var(PANIC_IN_ENV);
        let model = createModel();
        let obs = createObserver(model);
        std::env::remove_var(PANIC_AT_ENV);
        assert!(!obs.is_null());
        // SAFETY: `obs` is a live observer of this library; the arrays have the counts
        // (1 input, 1 output, 1 state); the context and the observer are freed once, and
        // the observer frees the model it adopted.
        unsafe {
            let ctx = initObsContext(obs);
            assert!(!ctx.is_null());
            let (u, y, xprev, mut x) = ([0.5], [0.25], [0.0], [0.0]);
            let mut step = || {
                makeObsStep(
                    obs,
                    ctx,
                    u.as_ptr(),
                    y.as_ptr(),
                    xprev.as_ptr(),
                    x.as_mut_ptr(),
                )
            };
            assert_eq!(step(), 0);
            assert_eq!(step(), 0);
            assert_eq!(step(), ErrorCode::PANIC.get());
            assert_eq!(step(), ErrorCode::POISONED.get());
            freeObsContext(obs, ctx);
            freeObserver(obs);
        }
    }
}
