//! The overhead crane plant as an EMBOCON **SimulationApplication** plugin:
//! `libcrane_sim.so`.
//!
//! Each `makeSimStep(ucur)` holds `ucur` (clipped to `[-1, 1]`) over one sample period
//! and integrates the crane equations of `crane-physics` with fixed-step RK4 and
//! `substeps` steps, then measures cart position, cable length and swing angle
//! (optionally with seeded Gaussian noise). `pcur`, `getTrueParameters` return the
//! plant's 8 parameters, in the model's order; `getTrueStates` the 6 true states. The
//! plant's parameters may differ from the model's: that is the plant-model mismatch of
//! the specification's scenarios.
//!
//! # Configuration
//!
//! `createSimApp()` takes no arguments, so the plant reads its settings from the file
//! named by the environment variable **`CRANE_SIM_CONFIG`** ([`CONFIG_ENV`]). Without
//! the variable every key has its default. The file is a TOML subset: one
//! `key = number` per line, `#` starts a comment, no sections. Every key is optional:
//!
//! | key | default | meaning |
//! |---|---:|---|
//! | `sample_period_s` | 0.02 | sample period, s (> 0, at most 10) |
//! | `substeps` | 10 | RK4 steps per period (integer, 1 to 10000) |
//! | `cart_mass` | 2.0 | `M`, kg (> 0) |
//! | `payload_mass` | 1.0 | `m`, kg (> 0) |
//! | `winch_mass` | 1.0 | `m_w`, kg (>= 0) |
//! | `cart_damping` | 5.0 | N s/m (>= 0) |
//! | `winch_damping` | 10.0 | N s/m (>= 0) |
//! | `swing_damping` | 0.005 | N m s/rad (>= 0) |
//! | `cart_gain` | 10.0 | N per unit command (> 0) |
//! | `winch_gain` | 20.0 | N per unit command (> 0) |
//! | `init_cart_pos` | 0.0 | initial state, m |
//! | `init_cart_vel` | 0.0 | m/s |
//! | `init_cable_len` | 0.5 | m (>= 0.05) |
//! | `init_cable_rate` | 0.0 | m/s |
//! | `init_swing` | 0.0 | rad |
//! | `init_swing_rate` | 0.0 | rad/s |
//! | `noise_cart_pos` | 0.0 | standard deviation of the measurement noise, m |
//! | `noise_cable_len` | 0.0 | m |
//! | `noise_swing` | 0.0 | rad |
//! | `noise_seed` | 1 | seed of the noise (integer >= 0); `initSimApp` restarts it |
//!
//! The executive can also add noise on its side; the plant's own noise is for hosts
//! that cannot (GEMS). A file that cannot be read, a line that is not `key = number`,
//! an unknown key, a repeated key or a value out of range makes `createSimApp` print
//! one line to stderr naming the file, the line and the key, and return NULL (see the
//! `embocon-sdk` docs: every later call on that handle returns -4 and the counts are
//! 0, so the host's setup fails).
//!
//! ```toml
//! # crane plant with a 10 % heavier payload than the model's
//! sample_period_s = 0.02
//! substeps = 10
//! payload_mass = 1.1
//! init_cable_len = 0.5
//! ```
#![deny(unsafe_code)]
#![deny(missing_docs)]

use std::fmt;
use std::path::Path;

use crane_physics::{
    integrate, outputs, saturate, CraneParams, Input, NormalRng, State, CABLE_LEN, L_MIN, NP, NU,
    NX, NY, PARAMETER_NAMES,
};
use embocon_sdk::{ErrorCode, SimDims, Simulation};

/// The environment variable naming the plant's config file.
pub const CONFIG_ENV: &str = "CRANE_SIM_CONFIG";

/// The plant's settings (see the crate docs for the keys).
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Sample period, s.
    pub sample_period_s: f64,
    /// RK4 steps per period.
    pub substeps: u32,
    /// The plant's physical parameters.
    pub params: CraneParams,
    /// Initial state.
    pub initial_state: State,
    /// Standard deviation of the measurement noise per output.
    pub noise_std: [f64; NY],
    /// Seed of the measurement noise.
    pub noise_seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            sample_period_s: crane_physics::DEFAULT_PERIOD_S,
            substeps: 10,
            params: CraneParams::default(),
            initial_state: crane_physics::rest(0.0, crane_physics::DEFAULT_CABLE_LEN),
            noise_std: [0.0; NY],
            noise_seed: 1,
        }
    }
}

/// Why a config could not be used. Its `Display` is the one line printed to stderr.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// The file (or other origin) of the text.
    pub origin: String,
    /// 1-based line, if the error is on one.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "crane-sim: {}:{l}: {}", self.origin, self.message),
            None => write!(f, "crane-sim: {}: {}", self.origin, self.message),
        }
    }
}

impl std::error::Error for ConfigError {}

const STATE_KEYS: [&str; NX] = [
    "init_cart_pos",
    "init_cart_vel",
    "init_cable_len",
    "init_cable_rate",
    "init_swing",
    "init_swing_rate",
];
const NOISE_KEYS: [&str; NY] = ["noise_cart_pos", "noise_cable_len", "noise_swing"];

impl SimConfig {
    /// Every key the file may contain.
    pub fn keys() -> Vec<&'static str> {
        let mut k = vec!["sample_period_s", "substeps"];
        k.extend(PARAMETER_NAMES);
        k.extend(STATE_KEYS);
        k.extend(NOISE_KEYS);
        k.push("noise_seed");
        k
    }

    /// Parses a config text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let err = |line: Option<usize>, message: String| ConfigError {
            origin: origin.to_string(),
            line,
            message,
        };
        let mut cfg = SimConfig::default();
        let mut params = cfg.params.to_array();
        let mut seen: Vec<&str> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let n = Some(i + 1);
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let Some((key, value)) = line.split_once('=') else {
                return Err(err(n, format!("expected `key = number`, found `{line}`")));
            };
            let (key, value) = (key.trim(), value.trim());
            let Some(&known) = Self::keys().iter().find(|&&k| k == key) else {
                return Err(err(
                    n,
                    format!("unknown key `{key}` (known: {})", Self::keys().join(", ")),
                ));
            };
            if seen.contains(&known) {
                return Err(err(n, format!("key `{key}` given twice")));
            }
            seen.push(known);
            let v: f64 = value
                .replace('_', "")
                .parse()
                .map_err(|_| err(n, format!("key `{key}`: `{value}` is not a number")))?;
            let bad = |why: &str| err(n, format!("key `{key}`: {value} {why}"));
            if !v.is_finite() {
                return Err(bad("is not finite"));
            }
            let integer = |lo: f64, hi: f64| -> Result<f64, ConfigError> {
                if v.fract() != 0.0 || v < lo || v > hi {
                    Err(bad(&format!("must be an integer from {lo} to {hi}")))
                } else {
                    Ok(v)
                }
            };
            match key {
                "sample_period_s" => {
                    if !(v > 0.0 && v <= 10.0) {
                        return Err(bad("must be > 0 and at most 10"));
                    }
                    cfg.sample_period_s = v;
                }
                "substeps" => cfg.substeps = integer(1.0, 10_000.0)? as u32,
                "noise_seed" => cfg.noise_seed = integer(0.0, 2f64.powi(53))? as u64,
                _ => {
                    if let Some(j) = PARAMETER_NAMES.iter().position(|&k| k == key) {
                        params[j] = v;
                        let mut probe = CraneParams::default().to_array();
                        probe[j] = v;
                        if CraneParams::from_slice(&probe).is_err() {
                            return Err(bad(if [0, 1, 6, 7].contains(&j) {
                                "must be > 0"
                            } else {
                                "must be >= 0"
                            }));
                        }
                    } else if let Some(j) = STATE_KEYS.iter().position(|&k| k == key) {
                        if j == CABLE_LEN && v < L_MIN {
                            return Err(bad(&format!("must be at least {L_MIN}")));
                        }
                        cfg.initial_state[j] = v;
                    } else if let Some(j) = NOISE_KEYS.iter().position(|&k| k == key) {
                        if v < 0.0 {
                            return Err(bad("must be >= 0"));
                        }
                        cfg.noise_std[j] = v;
                    }
                }
            }
        }
        cfg.params = CraneParams::from_slice(&params)
            .map_err(|j| err(None, format!("key `{}` out of range", PARAMETER_NAMES[j])))?;
        Ok(cfg)
    }

    /// Reads and parses a config file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            origin: origin.clone(),
            line: None,
            message: format!("cannot read the file named by {CONFIG_ENV}: {e}"),
        })?;
        Self::parse(&text, &origin)
    }

    /// The config named by `CRANE_SIM_CONFIG`, or the defaults if it is unset or empty.
    pub fn from_env() -> Result<Self, ConfigError> {
        match std::env::var_os(CONFIG_ENV) {
            Some(p) if !p.is_empty() => Self::from_file(Path::new(&p)),
            _ => Ok(Self::default()),
        }
    }
}

/// The crane plant.
#[derive(Clone, Debug)]
pub struct CraneSim {
    config: SimConfig,
    x: State,
    rng: NormalRng,
}

impl CraneSim {
    /// A plant with these settings, at its initial state.
    pub fn new(config: SimConfig) -> Self {
        let rng = NormalRng::new(config.noise_seed);
        CraneSim {
            x: config.initial_state,
            config,
            rng,
        }
    }

    /// Its settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The true state.
    pub fn state(&self) -> &State {
        &self.x
    }

    /// Applies `u` for one period and returns the (noisy) measurements.
    ///
    /// # Real-time
    /// `4 * substeps` evaluations of the crane equations and 3 noise samples; no
    /// allocation, no I/O.
    pub fn advance(&mut self, u: &Input) -> [f64; NY] {
        let c = &self.config;
        self.x = integrate(
            &c.params,
            &self.x,
            &saturate(u),
            c.sample_period_s,
            c.substeps,
        );
        let mut y = outputs(&self.x);
        for (yi, &sd) in y.iter_mut().zip(&c.noise_std) {
            if sd > 0.0 {
                *yi += sd * self.rng.standard_normal();
            }
        }
        y
    }
}

impl Simulation for CraneSim {
    fn create() -> Result<Self, ErrorCode> {
        match SimConfig::from_env() {
            Ok(c) => Ok(CraneSim::new(c)),
            Err(e) => {
                eprintln!("{e}");
                Err(ErrorCode::INVALID_ARGUMENT)
            }
        }
    }

    fn dims(&self) -> SimDims {
        SimDims {
            parameters: NP,
            states: NX,
            inputs: NU,
            measurements: NY,
        }
    }

    fn init(&mut self) {
        *self = CraneSim::new(self.config.clone());
    }

    fn step(&mut self, ucur: &[f64], meas: &mut [f64], p: &mut [f64]) -> Result<(), ErrorCode> {
        let u = crane_physics::array::<NU>(ucur).ok_or(ErrorCode::INVALID_ARGUMENT)?;
        if u.iter().any(|v| v.is_nan()) {
            return Err(ErrorCode::NUMERICAL);
        }
        meas.copy_from_slice(&self.advance(&u));
        p.copy_from_slice(&self.config.params.to_array());
        Ok(())
    }

    fn true_states(&self, x: &mut [f64]) -> Result<(), ErrorCode> {
        x.copy_from_slice(&self.x);
        Ok(())
    }

    fn true_parameters(&self, p: &mut [f64]) -> Result<(), ErrorCode> {
        p.copy_from_slice(&self.config.params.to_array());
        Ok(())
    }
}

embocon_sdk::export_simulation!(CraneSim);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_a_full_file() {
        assert_eq!(SimConfig::parse("", "x").unwrap(), SimConfig::default());
        let text = "# plant\nsample_period_s = 0.01\nsubsteps = 5 # fewer\npayload_mass = 1.1\n\
                    init_cable_len = 0.8\nnoise_swing = 0.005\nnoise_seed = 42\n";
        let c = SimConfig::parse(text, "plant.toml").unwrap();
        assert_eq!(c.sample_period_s, 0.01);
        assert_eq!(c.substeps, 5);
        assert_eq!(c.params.payload_mass, 1.1);
        assert_eq!(c.initial_state[CABLE_LEN], 0.8);
        assert_eq!(c.noise_std, [0.0, 0.0, 0.005]);
        assert_eq!(c.noise_seed, 42);
    }

    #[test]
    fn errors_name_the_file_line_and_key_on_one_line() {
        let cases = [
            ("payload_mas = 1", "plant.toml:1: unknown key `payload_mas`"),
            (
                "\nsubsteps = 2.5",
                "plant.toml:2: key `substeps`: 2.5 must be an integer",
            ),
            (
                "payload_mass = -1",
                "plant.toml:1: key `payload_mass`: -1 must be > 0",
            ),
            (
                "init_cable_len = 0",
                "plant.toml:1: key `init_cable_len`: 0 must be at least 0.05",
            ),
            (
                "sample_period_s = fast",
                "plant.toml:1: key `sample_period_s`: `fast` is not a number",
            ),
            (
                "[crane]",
                "plant.toml:1: expected `key = number`, found `[crane]`",
            ),
            (
                "substeps = 2\nsubsteps = 3",
                "plant.toml:2: key `substeps` given twice",
            ),
        ];
        for (text, want) in cases {
            let e = SimConfig::parse(text, "plant.toml")
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(&format!("crane-sim: {want}")), "{e}");
            assert!(!e.contains('\n'), "one line: {e}");
        }
        let e = SimConfig::from_file(Path::new("/nonexistent/plant.toml")).unwrap_err();
        assert!(e
            .to_string()
            .contains("cannot read the file named by CRANE_SIM_CONFIG"));
    }

    #[test]
    fn the_plant_rests_under_the_holding_input_and_measures_with_noise() {
        let mut sim = CraneSim::new(SimConfig::default());
        let u = sim.config().params.holding_input();
        for _ in 0..100 {
            sim.advance(&u);
        }
        assert!((sim.state()[CABLE_LEN] - 0.5).abs() < 1e-12);
        let noisy = SimConfig {
            noise_std: [0.01, 0.01, 0.01],
            ..SimConfig::default()
        };
        let (mut a, mut b) = (CraneSim::new(noisy.clone()), CraneSim::new(noisy));
        let ya: Vec<_> = (0..10).map(|_| a.advance(&u)).collect();
        let yb: Vec<_> = (0..10).map(|_| b.advance(&u)).collect();
        assert_eq!(ya, yb, "same seed, same noise");
        assert!(ya.iter().any(|y| (y[1] - 0.5).abs() > 1e-4));
    }
}
