//! The overhead crane of `crane-physics` as an FMI 2.0 FMU for co-simulation and model
//! exchange, so that the crane plant runs in other tools too, and the crane's equations
//! serve as a model (the FMU adapter's model role needs model exchange): `scripts/build-fmu.sh` builds this library and
//! packs it with [`MODEL_DESCRIPTION`] into `target/release/crane.fmu`
//! (`binaries/linux64/crane.so`).
//!
//! `fmi2DoStep(t, h)` holds the inputs (clipped to `[-1, 1]`) and integrates with
//! `round(h / 2 ms)` classical Runge–Kutta steps (at least one): for the crane plant's
//! period of 20 ms that is `libcrane_sim.so`'s 10 substeps, the same computation. The
//! variables are the 6 states, the 2 inputs, the 3 measurements, the 8 parameters
//! (fixed, settable before initialization), named as in `crane-physics`, and the 6 state
//! derivatives `der(<state>)`. In model exchange the states are set by
//! `fmi2SetContinuousStates` and the derivatives are `crane_physics::derivatives` (the
//! inputs clipped, as in `fmi2DoStep`); the FMU has no events.
#![deny(missing_docs)]

use crane_physics::{
    derivatives, integrate, outputs, saturate, CraneParams, State, NP, NU, NX, NY,
};

pub mod fmi2;

/// The FMU's `modelDescription.xml`.
pub const MODEL_DESCRIPTION: &str = include_str!("../modelDescription.xml");
/// Its GUID, checked by `fmi2Instantiate`.
pub const GUID: &str = "{8c4f1e2a-crane-physics-0.1.0}";
/// The RK4 step the FMU aims at, s.
pub const RK4_STEP_S: f64 = 0.002;

/// Value references: states 0..6, inputs 6..8, outputs 8..11, parameters 11..19,
/// derivatives 19..25.
const VR_U: usize = NX;
const VR_Y: usize = NX + NU;
const VR_P: usize = NX + NU + NY;
const VR_DX: usize = VR_P + NP;
/// Number of variables.
pub const NVR: usize = VR_DX + NX;

/// One instance: every variable's value.
#[derive(Clone, Debug)]
pub struct Crane {
    v: [f64; NVR],
    /// Set once initialization ended: parameters are fixed from then on.
    pub initialized: bool,
}

impl Default for Crane {
    fn default() -> Self {
        let mut v = [0.0; NVR];
        v[..NX].copy_from_slice(&crane_physics::rest(0.0, crane_physics::DEFAULT_CABLE_LEN));
        v[VR_P..VR_DX].copy_from_slice(&CraneParams::default().to_array());
        let mut c = Crane {
            v,
            initialized: false,
        };
        c.measure();
        c
    }
}

impl Crane {
    fn state(&self) -> State {
        crane_physics::array::<NX>(&self.v[..NX]).expect("NX values")
    }

    /// Computes the outputs and the derivatives from the states, inputs and parameters.
    fn measure(&mut self) {
        let x = self.state();
        let y = outputs(&x);
        self.v[VR_Y..VR_Y + NY].copy_from_slice(&y);
        let u = crane_physics::array::<NU>(&self.v[VR_U..VR_U + NU]).expect("NU values");
        // Before initialization the parameters may be out of range: derivatives then wait.
        if let Ok(p) = CraneParams::from_slice(&self.v[VR_P..VR_DX]) {
            self.v[VR_DX..].copy_from_slice(&derivatives(&p, &x, &u));
        }
    }

    /// The continuous states.
    pub fn states(&self) -> &[f64] {
        &self.v[..NX]
    }

    /// Sets the continuous states (model exchange); `Err` for a wrong count.
    pub fn set_states(&mut self, x: &[f64]) -> Result<(), &'static str> {
        if x.len() != NX {
            return Err("the crane has 6 continuous states");
        }
        self.v[..NX].copy_from_slice(x);
        self.measure();
        Ok(())
    }

    /// The state derivatives at the current states and inputs (model exchange).
    pub fn derivatives(&self) -> &[f64] {
        &self.v[VR_DX..]
    }

    /// The value of variable `vr`.
    pub fn get(&self, vr: u32) -> Option<f64> {
        self.v.get(vr as usize).copied()
    }

    /// Sets variable `vr`; `Err` with the reason for a variable that cannot be set now.
    pub fn set(&mut self, vr: u32, value: f64) -> Result<(), &'static str> {
        let i = vr as usize;
        if i >= NVR {
            return Err("no variable has this value reference");
        }
        if (VR_Y..VR_P).contains(&i) {
            return Err("outputs cannot be set");
        }
        if i >= VR_DX {
            return Err("derivatives cannot be set");
        }
        if self.initialized && i != VR_U && i != VR_U + 1 {
            return Err("only the inputs can be set after initialization");
        }
        self.v[i] = value;
        self.measure();
        Ok(())
    }

    /// Leaves initialization: checks the parameters.
    pub fn initialize(&mut self) -> Result<(), String> {
        let p = CraneParams::from_slice(&self.v[VR_P..VR_DX]).map_err(|j| {
            format!(
                "parameter {} is out of range",
                crane_physics::PARAMETER_NAMES[j]
            )
        })?;
        let _ = p;
        self.initialized = true;
        self.measure();
        Ok(())
    }

    /// One communication step of `h` seconds with the inputs held.
    pub fn step(&mut self, h: f64) -> Result<(), &'static str> {
        if !(h > 0.0 && h.is_finite()) {
            return Err("the step size must be > 0");
        }
        let p =
            CraneParams::from_slice(&self.v[VR_P..VR_DX]).map_err(|_| "parameters out of range")?;
        let u = crane_physics::array::<NU>(&self.v[VR_U..VR_U + NU]).expect("NU values");
        let n = ((h / RK4_STEP_S).round() as u32).max(1);
        let x = integrate(&p, &self.state(), &saturate(&u), h, n);
        self.v[..NX].copy_from_slice(&x);
        self.measure();
        Ok(())
    }
}
