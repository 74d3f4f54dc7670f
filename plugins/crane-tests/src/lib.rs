//! A closed loop of the crane plugins in plain Rust, through their SDK traits and
//! without the executive: the test bench of `tests/` and `examples/solve_times.rs`.
//!
//! The cycle is the executive's (DESIGN.md, "The cycle"): at setup
//! `u0 = getInitialInputs`, `y0 = makeSimStep(u0)`, `x0 = getInitialState(u0, y0)`;
//! then every period `x = makeObsStep(u, y, x)`, `u = makeOptStep(x, u)`,
//! `y = makeSimStep(u)` plus optional seeded measurement noise added on the host's
//! side, as the executive's noise scenario does.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::time::{Duration, Instant};

use crane_ekf::{CraneEkf, EkfContext};
use crane_mpc::{CraneMpc, MpcConfig, MpcContext};
use crane_physics::{CraneModel, CraneParams, Input, NormalRng, State, NX, NY};
use crane_sim::{CraneSim, SimConfig};
use embocon_sdk::{ErrorCode, Model, Observer, Optimizer, OwnedModel, Simulation};

/// A closed-loop scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Steps to run.
    pub steps: usize,
    /// The plant (its parameters may differ from the model's).
    pub plant: SimConfig,
    /// The model's parameters, used by the EKF and the MPC.
    pub model: CraneParams,
    /// MPC settings.
    pub mpc: MpcConfig,
    /// Host-side measurement noise, standard deviation per output (0 = none).
    pub noise_std: [f64; NY],
    /// Seed of the host-side noise.
    pub seed: u64,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            steps: 600,
            plant: SimConfig::default(),
            model: CraneParams::default(),
            mpc: MpcConfig::default(),
            noise_std: [0.0; NY],
            seed: 1,
        }
    }
}

impl Scenario {
    /// The demo's noise: 2 mm on cart and cable, 5 mrad on the swing.
    pub const DEMO_NOISE: [f64; NY] = [0.002, 0.002, 0.005];

    /// The same scenario with the demo noise and a plant payload `factor` times the
    /// model's.
    pub fn with_noise_and_mismatch(mut self, factor: f64) -> Self {
        self.noise_std = Self::DEMO_NOISE;
        self.plant.params.payload_mass = self.model.payload_mass * factor;
        self
    }
}

/// What a run recorded, one entry per step.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Sample period, s.
    pub period_s: f64,
    /// True states after the step's plant move.
    pub x_true: Vec<State>,
    /// The observer's estimate used in the step.
    pub x_est: Vec<State>,
    /// The true state the estimate refers to (before the plant moved).
    pub x_true_at_est: Vec<State>,
    /// Controls applied.
    pub u: Vec<Input>,
    /// Duration of each call.
    pub opt_time: Vec<Duration>,
    /// Duration of each observer call.
    pub obs_time: Vec<Duration>,
    /// Duration of each plant call.
    pub sim_time: Vec<Duration>,
    /// MPC steps that fell back to LQR.
    pub fallbacks: u64,
}

impl Trace {
    /// Largest `|swing|` over the run, rad.
    pub fn max_swing(&self) -> f64 {
        self.x_true.iter().map(|x| x[4].abs()).fold(0.0, f64::max)
    }

    /// First time from which the cart and the cable stay within `tol` m of the
    /// setpoint and the swing within `swing_tol` rad until the end; `None` if never.
    pub fn settling_time(&self, setpoint: [f64; 2], tol: f64, swing_tol: f64) -> Option<f64> {
        let inside = |x: &State| {
            (x[0] - setpoint[0]).abs() <= tol
                && (x[2] - setpoint[1]).abs() <= tol
                && x[4].abs() <= swing_tol
        };
        let last_outside = self.x_true.iter().rposition(|x| !inside(x));
        match last_outside {
            None => Some(0.0),
            Some(k) if k + 1 < self.x_true.len() => Some((k + 1) as f64 * self.period_s),
            Some(_) => None,
        }
    }

    /// Largest absolute estimation error per state over steps `from..`.
    pub fn max_estimation_error(&self, from: usize) -> State {
        let mut e = [0.0; NX];
        for (xe, xt) in self.x_est.iter().zip(&self.x_true_at_est).skip(from) {
            for i in 0..NX {
                e[i] = f64::max(e[i], (xe[i] - xt[i]).abs());
            }
        }
        e
    }

    /// Root-mean-square estimation error per state over steps `from..`.
    pub fn rms_estimation_error(&self, from: usize) -> State {
        let mut e = [0.0; NX];
        let mut n = 0.0_f64;
        for (xe, xt) in self.x_est.iter().zip(&self.x_true_at_est).skip(from) {
            for i in 0..NX {
                e[i] += (xe[i] - xt[i]).powi(2);
            }
            n += 1.0;
        }
        e.map(|v| (v / n.max(1.0)).sqrt())
    }
}

/// The three plugins of a loop, created as the C ABI would create them.
pub struct Loop {
    /// The plant.
    pub sim: CraneSim,
    /// The observer.
    pub ekf: CraneEkf,
    /// Its context.
    pub ekf_ctx: EkfContext,
    /// The optimizer.
    pub mpc: CraneMpc,
    /// Its context.
    pub mpc_ctx: MpcContext,
    /// The model, for initial inputs and state.
    pub model: CraneModel,
}

impl Loop {
    /// Creates and configures the plugins of `s`.
    pub fn new(s: &Scenario) -> Result<Self, ErrorCode> {
        let model = CraneModel { params: s.model };
        let mut sim = CraneSim::new(s.plant.clone());
        sim.init();
        let mut ekf = CraneEkf::new(OwnedModel::new(model))?;
        let mut ekf_ctx = ekf.init_context()?;
        let obsp = crane_ekf::EkfConfig {
            sample_period_s: s.plant.sample_period_s,
            ..crane_ekf::EkfConfig::default()
        };
        ekf.set_parameters(&mut ekf_ctx, &obsp.to_array())?;
        let mut mpc = CraneMpc::new(OwnedModel::new(model))?;
        let mut mpc_ctx = mpc.init_context()?;
        let mut optp = s.mpc;
        optp.sample_period_s = s.plant.sample_period_s;
        mpc.set_parameters(&mut mpc_ctx, &optp.to_array())?;
        Ok(Loop {
            sim,
            ekf,
            ekf_ctx,
            mpc,
            mpc_ctx,
            model,
        })
    }
}

/// Runs a scenario and records it.
pub fn run(s: &Scenario) -> Result<Trace, ErrorCode> {
    let mut lp = Loop::new(s)?;
    let mut rng = NormalRng::new(s.seed);
    let noisy = |y: &mut [f64; NY], rng: &mut NormalRng| {
        for (v, sd) in y.iter_mut().zip(&s.noise_std) {
            if *sd > 0.0 {
                *v += sd * rng.standard_normal();
            }
        }
    };
    let (mut u, mut y, mut x, mut p) = ([0.0; 2], [0.0; NY], [0.0; NX], [0.0; 8]);
    lp.model.initial_inputs(&mut u)?;
    lp.sim.step(&u, &mut y, &mut p)?;
    noisy(&mut y, &mut rng);
    lp.model.initial_state(&u, &y, &mut x)?;
    let mut t = Trace {
        period_s: s.plant.sample_period_s,
        ..Trace::default()
    };
    for _ in 0..s.steps {
        let x_true_now = *lp.sim.state();
        let xprev = x;
        let t0 = Instant::now();
        lp.ekf.step(&mut lp.ekf_ctx, &u, &y, &xprev, &mut x)?;
        let t1 = Instant::now();
        let uprev = u;
        lp.mpc.step(&mut lp.mpc_ctx, &x, &uprev, &mut u)?;
        let t2 = Instant::now();
        lp.sim.step(&u, &mut y, &mut p)?;
        let t3 = Instant::now();
        noisy(&mut y, &mut rng);
        t.x_est.push(x);
        t.x_true_at_est.push(x_true_now);
        t.x_true.push(*lp.sim.state());
        t.u.push(u);
        t.obs_time.push(t1 - t0);
        t.opt_time.push(t2 - t1);
        t.sim_time.push(t3 - t2);
    }
    t.fallbacks = lp.mpc_ctx.fallbacks();
    Ok(t)
}

/// Median and 99th percentile of durations, in microseconds.
pub fn median_p99_us(d: &[Duration]) -> (f64, f64) {
    let mut v: Vec<f64> = d.iter().map(|d| d.as_secs_f64() * 1e6).collect();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}
