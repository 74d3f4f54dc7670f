//! Physics of the overhead crane, the classic EMBOCON benchmark, shared by the crane
//! plugins: the model (`crane-model`), the plant (`crane-sim`), the extended Kalman
//! filter (`crane-ekf`) and the MPC (`crane-mpc`).
//!
//! A cart of mass `M` moves on a horizontal rail; a winch on the cart, with inertia
//! `J` reflected to the cable as the mass `m_w = J / r^2`, reels the cable; the
//! payload of mass `m` hangs at the cable's end and swings.
//!
//! # Coordinates
//!
//! | index | state | symbol | unit |
//! |---:|---|---|---|
//! | 0 | cart position | `s` | m |
//! | 1 | cart velocity | `s'` | m/s |
//! | 2 | cable length | `l` | m |
//! | 3 | cable rate | `l'` | m/s |
//! | 4 | swing angle from the vertical, positive towards `+s` | `th` | rad |
//! | 5 | swing rate | `th'` | rad/s |
//!
//! Inputs: `u_c` (cart drive command) and `u_w` (winch command), both dimensionless
//! in `[-1, 1]` ([`U_MIN`], [`U_MAX`]); commands outside are clipped, as a drive
//! saturates. The drives produce the forces `F_c = k_c u_c` on the cart and
//! `F_w = k_w u_w` along the cable (positive pays cable out, lowering the payload).
//! Outputs (measurements): `s`, `l`, `th`.
//!
//! # Equations (Lagrange)
//!
//! The payload is at `(s + l sin th, -l cos th)`. With `S = sin th`, `C = cos th`:
//!
//! ```text
//! T = 1/2 M s'^2 + 1/2 m_w l'^2
//!   + 1/2 m (s'^2 + l'^2 + l^2 th'^2 + 2 s' l' S + 2 s' l th' C)
//! V = -m g l C
//! ```
//!
//! Generalised forces: `F_c - d_c s'` on `s`, `F_w - d_w l'` on `l`, `-d_th th'` on
//! `th` (viscous cart friction, winch friction and swing damping). The Euler-Lagrange
//! equations `d/dt dL/dq' - dL/dq = Q` give `M(q) q'' = r`:
//!
//! ```text
//! | M + m     m S       m l C |   | s''  |   | F_c - d_c s' - 2 m l' th' C + m l th'^2 S |
//! | m S       m_w + m   0     | * | l''  | = | F_w - d_w l' + m l th'^2 + m g C          |
//! | m l C     0         m l^2 |   | th'' |   | -d_th th' - 2 m l l' th' - m g l S        |
//! ```
//!
//! Eliminating `l''` and `th''` (rows 2 and 3) from row 1:
//!
//! ```text
//! s''  = (r1 - m S r2 / (m_w + m) - C r3 / l) / (M + m S^2 m_w / (m_w + m))
//! l''  = (r2 - m S s'') / (m_w + m)
//! th'' = (r3 / (m l) - C s'') / l
//! ```
//!
//! The denominator is at least `M > 0`, so the system is regular for `l > 0`; the
//! equations use `max(l, L_MIN)` ([`L_MIN`] = 5 cm) so that a state estimate with a
//! too-short cable cannot divide by zero. At rest the winch must hold the payload:
//! `u_w = -m g / k_w` ([`CraneParams::holding_input`]).
//!
//! # Integration
//!
//! [`integrate`] applies classic fourth-order Runge-Kutta with `substeps` equal steps
//! over one sample period, inputs held constant (zero-order hold). It is a pure
//! function of fixed-size arrays: it allocates nothing.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use embocon_sdk::{Dims, ErrorCode, Model, SharedModel};

/// Gravitational acceleration, m/s^2.
pub const G: f64 = 9.81;
/// Shortest cable length used in the equations, m.
pub const L_MIN: f64 = 0.05;
/// Lower bound of both commands.
pub const U_MIN: f64 = -1.0;
/// Upper bound of both commands.
pub const U_MAX: f64 = 1.0;

/// Number of states.
pub const NX: usize = 6;
/// Number of inputs.
pub const NU: usize = 2;
/// Number of outputs.
pub const NY: usize = 3;
/// Number of parameters.
pub const NP: usize = 8;

/// A state vector.
pub type State = [f64; NX];
/// An input vector.
pub type Input = [f64; NU];
/// An output vector.
pub type Output = [f64; NY];

/// Index of the cart position in [`State`].
pub const CART_POS: usize = 0;
/// Index of the cart velocity.
pub const CART_VEL: usize = 1;
/// Index of the cable length.
pub const CABLE_LEN: usize = 2;
/// Index of the cable rate.
pub const CABLE_RATE: usize = 3;
/// Index of the swing angle.
pub const SWING: usize = 4;
/// Index of the swing rate.
pub const SWING_RATE: usize = 5;

/// State names, as the plugins report them.
pub const STATE_NAMES: [&str; NX] = [
    "cart_pos",
    "cart_vel",
    "cable_len",
    "cable_rate",
    "swing",
    "swing_rate",
];
/// Input names.
pub const INPUT_NAMES: [&str; NU] = ["u_cart", "u_winch"];
/// Output names (measurements).
pub const OUTPUT_NAMES: [&str; NY] = ["cart_pos_meas", "cable_len_meas", "swing_meas"];
/// Parameter names, in the order of [`CraneParams::to_array`].
pub const PARAMETER_NAMES: [&str; NP] = [
    "cart_mass",
    "payload_mass",
    "winch_mass",
    "cart_damping",
    "winch_damping",
    "swing_damping",
    "cart_gain",
    "winch_gain",
];

/// Which state each output measures.
pub const OUTPUT_STATES: [usize; NY] = [CART_POS, CABLE_LEN, SWING];

/// Physical parameters. `#[repr(C)]` plain data: the model handle is shared between
/// libraries (see `embocon_sdk::SharedModel`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CraneParams {
    /// `M`: cart mass including the reflected drive inertia, kg.
    pub cart_mass: f64,
    /// `m`: payload mass, kg.
    pub payload_mass: f64,
    /// `m_w = J / r^2`: winch inertia reflected to the cable, kg.
    pub winch_mass: f64,
    /// `d_c`: viscous cart friction, N s/m.
    pub cart_damping: f64,
    /// `d_w`: viscous winch friction, N s/m.
    pub winch_damping: f64,
    /// `d_th`: swing damping, N m s/rad.
    pub swing_damping: f64,
    /// `k_c`: cart drive force per unit command, N.
    pub cart_gain: f64,
    /// `k_w`: winch force per unit command, N.
    pub winch_gain: f64,
}

impl Default for CraneParams {
    fn default() -> Self {
        CraneParams {
            cart_mass: 2.0,
            payload_mass: 1.0,
            winch_mass: 1.0,
            cart_damping: 5.0,
            winch_damping: 10.0,
            swing_damping: 0.005,
            cart_gain: 10.0,
            winch_gain: 20.0,
        }
    }
}

impl CraneParams {
    /// The parameters in the order of [`PARAMETER_NAMES`].
    pub fn to_array(&self) -> [f64; NP] {
        [
            self.cart_mass,
            self.payload_mass,
            self.winch_mass,
            self.cart_damping,
            self.winch_damping,
            self.swing_damping,
            self.cart_gain,
            self.winch_gain,
        ]
    }

    /// Parameters from an array in the order of [`PARAMETER_NAMES`], validated:
    /// masses and gains positive (the winch mass may be 0), dampings non-negative,
    /// everything finite. The error is the index of the first bad value.
    pub fn from_slice(p: &[f64]) -> Result<Self, usize> {
        if p.len() != NP {
            return Err(p.len().min(NP));
        }
        let c = CraneParams {
            cart_mass: p[0],
            payload_mass: p[1],
            winch_mass: p[2],
            cart_damping: p[3],
            winch_damping: p[4],
            swing_damping: p[5],
            cart_gain: p[6],
            winch_gain: p[7],
        };
        c.validate().map(|()| c)
    }

    /// Like [`CraneParams::from_slice`], but a NaN entry keeps the value of `self`:
    /// hosts that set only some parameters by name pass NaN for the others.
    pub fn merged(&self, p: &[f64]) -> Result<Self, usize> {
        let base = self.to_array();
        let mut a = [0.0; NP];
        if p.len() != NP {
            return Err(p.len().min(NP));
        }
        for i in 0..NP {
            a[i] = if p[i].is_nan() { base[i] } else { p[i] };
        }
        Self::from_slice(&a)
    }

    /// Checks the ranges of [`CraneParams::from_slice`].
    pub fn validate(&self) -> Result<(), usize> {
        let a = self.to_array();
        let positive = [0, 1, 6, 7];
        for (i, &v) in a.iter().enumerate() {
            let ok = v.is_finite()
                && if positive.contains(&i) {
                    v > 0.0
                } else {
                    v >= 0.0
                };
            if !ok {
                return Err(i);
            }
        }
        Ok(())
    }

    /// The commands that hold the crane at rest: `[0, -m g / k_w]`.
    pub fn holding_input(&self) -> Input {
        [0.0, -self.payload_mass * G / self.winch_gain]
    }
}

/// Clips a command to `[U_MIN, U_MAX]`; NaN stays NaN.
pub fn saturate(u: &Input) -> Input {
    [u[0].clamp(U_MIN, U_MAX), u[1].clamp(U_MIN, U_MAX)]
}

/// The time derivative of the state (the equations of the crate docs), with the
/// commands clipped to their bounds.
///
/// # Real-time
/// Pure arithmetic on fixed-size arrays; no allocation.
pub fn derivatives(p: &CraneParams, x: &State, u: &Input) -> State {
    derivatives_unsaturated(p, x, &saturate(u))
}

/// [`derivatives`] without clipping the commands: the smooth model that a
/// linearisation needs (at a saturated input the clipped model has no input
/// sensitivity at all).
pub fn derivatives_unsaturated(p: &CraneParams, x: &State, u: &Input) -> State {
    let (m, mw, big_m) = (p.payload_mass, p.winch_mass, p.cart_mass);
    let (sv, l, lv, th, w) = (
        x[CART_VEL],
        x[CABLE_LEN].max(L_MIN),
        x[CABLE_RATE],
        x[SWING],
        x[SWING_RATE],
    );
    let (sn, cs) = th.sin_cos();
    let f_c = p.cart_gain * u[0];
    let f_w = p.winch_gain * u[1];
    let r1 = f_c - p.cart_damping * sv - 2.0 * m * lv * w * cs + m * l * w * w * sn;
    let r2 = f_w - p.winch_damping * lv + m * l * w * w + m * G * cs;
    let r3 = -p.swing_damping * w - 2.0 * m * l * lv * w - m * G * l * sn;
    let mwm = mw + m;
    let den = big_m + m * sn * sn * mw / mwm;
    let s_acc = (r1 - m * sn * r2 / mwm - cs * r3 / l) / den;
    let l_acc = (r2 - m * sn * s_acc) / mwm;
    let th_acc = (r3 / (m * l) - cs * s_acc) / l;
    [sv, s_acc, lv, l_acc, w, th_acc]
}

/// One classic Runge-Kutta step of length `dt` with constant input `u`.
///
/// # Real-time
/// Four evaluations of [`derivatives`]; no allocation.
pub fn rk4_step(p: &CraneParams, x: &State, u: &Input, dt: f64) -> State {
    rk4_step_of(derivatives, p, x, u, dt)
}

fn rk4_step_of(
    f: fn(&CraneParams, &State, &Input) -> State,
    p: &CraneParams,
    x: &State,
    u: &Input,
    dt: f64,
) -> State {
    let derivatives = f;
    let add = |a: &State, k: &State, h: f64| -> State {
        let mut r = *a;
        for i in 0..NX {
            r[i] += h * k[i];
        }
        r
    };
    let k1 = derivatives(p, x, u);
    let k2 = derivatives(p, &add(x, &k1, dt / 2.0), u);
    let k3 = derivatives(p, &add(x, &k2, dt / 2.0), u);
    let k4 = derivatives(p, &add(x, &k3, dt), u);
    let mut r = *x;
    for i in 0..NX {
        r[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    r
}

/// Integrates over `period` seconds with `substeps` RK4 steps (at least one), the
/// input held constant.
///
/// # Real-time
/// `4 * substeps` evaluations of [`derivatives`]; no allocation.
pub fn integrate(p: &CraneParams, x: &State, u: &Input, period: f64, substeps: u32) -> State {
    integrate_of(derivatives, p, x, u, period, substeps)
}

/// [`integrate`] of [`derivatives_unsaturated`]: the discrete map to linearise.
///
/// # Real-time
/// As [`integrate`].
pub fn integrate_unsaturated(
    p: &CraneParams,
    x: &State,
    u: &Input,
    period: f64,
    substeps: u32,
) -> State {
    integrate_of(derivatives_unsaturated, p, x, u, period, substeps)
}

fn integrate_of(
    f: fn(&CraneParams, &State, &Input) -> State,
    p: &CraneParams,
    x: &State,
    u: &Input,
    period: f64,
    substeps: u32,
) -> State {
    let n = substeps.max(1);
    let dt = period / f64::from(n);
    let mut x = *x;
    for _ in 0..n {
        x = rk4_step_of(f, p, &x, u, dt);
    }
    x
}

/// The outputs `[s, l, th]` of a state.
pub fn outputs(x: &State) -> Output {
    [x[CART_POS], x[CABLE_LEN], x[SWING]]
}

/// A state of rest with the cart at `cart_pos` and the cable at `cable_len`.
pub fn rest(cart_pos: f64, cable_len: f64) -> State {
    [cart_pos, 0.0, cable_len, 0.0, 0.0, 0.0]
}

/// Sample period the crane plugins use unless configured otherwise, s: the plant
/// (`sample_period_s` in its config file), the EKF and the MPC (their
/// `sample_period_s` parameters). All three must agree.
pub const DEFAULT_PERIOD_S: f64 = 0.02;

/// Default cable length of a crane at rest when nothing better is known, m.
pub const DEFAULT_CABLE_LEN: f64 = 0.5;

/// Copies a slice into a fixed-size array; `None` if the length differs.
pub fn array<const N: usize>(s: &[f64]) -> Option<[f64; N]> {
    s.try_into().ok()
}

/// The crane as an EMBOCON Model: 8 parameters, 6 states, 2 inputs, 3 outputs.
///
/// `setParameter` validates like [`CraneParams::from_slice`]; a NaN entry keeps the
/// current value.
/// `getInitialState(u, y)` returns the state of rest at the measured cart position,
/// cable length and swing angle (velocities 0); a cable length below [`L_MIN`] or
/// not finite, as from a host that passes zeros, is replaced by
/// [`DEFAULT_CABLE_LEN`]. `getInitialInputs` returns [`CraneParams::holding_input`].
/// The model states no optimization problem: its objective is 0.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CraneModel {
    /// The model's parameters.
    pub params: CraneParams,
}

impl CraneModel {
    /// The initial state for measurements `y` (see the type docs).
    pub fn initial_state_for(y: &[f64]) -> State {
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let l = y.get(1).copied().unwrap_or(f64::NAN);
        let l = if l.is_finite() && l >= L_MIN {
            l
        } else {
            DEFAULT_CABLE_LEN
        };
        let mut x = rest(finite(y.first().copied().unwrap_or(0.0)), l);
        x[SWING] = finite(y.get(2).copied().unwrap_or(0.0));
        x
    }
}

impl Model for CraneModel {
    fn create() -> Result<Self, ErrorCode> {
        Ok(CraneModel::default())
    }

    fn dims(&self) -> Dims {
        Dims {
            parameters: NP,
            states: NX,
            inputs: NU,
            outputs: NY,
        }
    }

    fn set_parameters(&mut self, p: &[f64]) -> Result<(), ErrorCode> {
        self.params = self
            .params
            .merged(p)
            .map_err(ErrorCode::invalid_parameter)?;
        Ok(())
    }

    fn initial_inputs(&self, u0: &mut [f64]) -> Result<(), ErrorCode> {
        u0.copy_from_slice(&self.params.holding_input());
        Ok(())
    }

    fn initial_state(&self, _u: &[f64], y: &[f64], x0: &mut [f64]) -> Result<(), ErrorCode> {
        x0.copy_from_slice(&Self::initial_state_for(y));
        Ok(())
    }

    fn derivatives(&self, x: &[f64], u: &[f64], d: &mut [f64]) -> Result<f64, ErrorCode> {
        let (Some(x), Some(u)) = (array::<NX>(x), array::<NU>(u)) else {
            return Err(ErrorCode::INVALID_ARGUMENT);
        };
        d.copy_from_slice(&derivatives(&self.params, &x, &u));
        Ok(0.0)
    }

    fn parameter_name(&self, i: usize) -> &str {
        PARAMETER_NAMES[i]
    }
    fn state_name(&self, i: usize) -> &str {
        STATE_NAMES[i]
    }
    fn input_name(&self, i: usize) -> &str {
        INPUT_NAMES[i]
    }
    fn output_name(&self, i: usize) -> &str {
        OUTPUT_NAMES[i]
    }
}

/// The crane's measurements are three of its states, `x[OUTPUT_STATES]`; `libcrane_model.so`
/// exports them as `getOutputs` (`EMBOCON_Extensions.h`) for observers that work on any
/// model.
impl embocon_sdk::ModelOutputs for CraneModel {
    fn outputs(&self, x: &[f64], _u: &[f64], y: &mut [f64]) -> Result<(), embocon_sdk::ErrorCode> {
        for (yj, &i) in y.iter_mut().zip(OUTPUT_STATES.iter()) {
            *yj = x[i];
        }
        Ok(())
    }
}

impl SharedModel for CraneModel {
    const ID: &'static str = concat!(
        "crane-physics ",
        env!("CARGO_PKG_VERSION"),
        " CraneModel v1"
    );
}

/// A small deterministic Gaussian noise source (SplitMix64 and Box-Muller), for the
/// simulation's optional measurement noise and for tests. Not cryptographic.
#[derive(Clone, Debug)]
pub struct NormalRng {
    state: u64,
    spare: Option<f64>,
}

impl NormalRng {
    /// A generator with this seed; equal seeds give equal sequences.
    pub fn new(seed: u64) -> Self {
        NormalRng {
            state: seed,
            spare: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1]`.
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// A standard normal sample.
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn energy(p: &CraneParams, x: &State) -> f64 {
        let (sv, l, lv, th, w) = (x[1], x[2], x[3], x[4], x[5]);
        let (sn, cs) = th.sin_cos();
        let (m, mw, big_m) = (p.payload_mass, p.winch_mass, p.cart_mass);
        0.5 * big_m * sv * sv
            + 0.5 * mw * lv * lv
            + 0.5
                * m
                * (sv * sv + lv * lv + l * l * w * w + 2.0 * sv * lv * sn + 2.0 * sv * l * w * cs)
            - m * G * l * cs
    }

    #[test]
    fn rest_under_the_holding_input_is_an_equilibrium() {
        let p = CraneParams::default();
        let x = rest(0.3, 1.2);
        let d = derivatives(&p, &x, &p.holding_input());
        assert!(d.iter().all(|v| v.abs() < 1e-12), "{d:?}");
    }

    #[test]
    fn without_friction_and_forces_energy_is_conserved() {
        // With zero damping the cart and winch forces do no work only if they are 0;
        // the winch then lets the payload fall, which converts potential energy.
        let p = CraneParams {
            cart_damping: 0.0,
            winch_damping: 0.0,
            swing_damping: 0.0,
            ..CraneParams::default()
        };
        let mut x = [0.0, 0.2, 1.0, 0.1, 0.3, -0.2];
        let e0 = energy(&p, &x);
        for _ in 0..500 {
            x = integrate(&p, &x, &[0.0, 0.0], 0.002, 2);
        }
        let e1 = energy(&p, &x);
        assert!((e1 - e0).abs() < 1e-7 * (1.0 + e0.abs()), "{e0} -> {e1}");
    }

    #[test]
    fn small_swings_have_the_pendulum_frequency_of_a_cart_pendulum() {
        // Cart free (no friction, no force), fixed cable: for small angles the swing
        // frequency is sqrt(g (M + m) / (M l)).
        let p = CraneParams {
            cart_damping: 0.0,
            swing_damping: 0.0,
            winch_mass: 1e12, // locks the cable
            ..CraneParams::default()
        };
        let l = 1.5;
        let mut x = [0.0, 0.0, l, 0.0, 0.01, 0.0];
        let u = p.holding_input();
        let dt = 0.001;
        let mut crossings = Vec::new();
        let mut prev = x[SWING];
        for k in 0..20_000 {
            x = integrate(&p, &x, &u, dt, 1);
            if prev > 0.0 && x[SWING] <= 0.0 {
                crossings.push(k as f64 * dt);
            }
            prev = x[SWING];
        }
        let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
        let (big_m, m) = (p.cart_mass, p.payload_mass);
        let expected = 2.0 * std::f64::consts::PI / (G * (big_m + m) / (big_m * l)).sqrt();
        assert!(
            (period - expected).abs() < 2e-3 * expected,
            "{period} vs {expected}"
        );
    }

    #[test]
    fn rk4_converges_with_fourth_order() {
        let p = CraneParams::default();
        let x0 = [0.0, 0.5, 0.8, -0.2, 0.2, 0.5];
        let u = [0.7, -0.3];
        let reference = integrate(&p, &x0, &u, 0.5, 4096);
        let err = |n| {
            let x = integrate(&p, &x0, &u, 0.5, n);
            x.iter()
                .zip(&reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let (e8, e16) = (err(8), err(16));
        assert!(e8 / e16 > 12.0, "order check: {e8} / {e16}");
    }

    #[test]
    fn parameters_round_trip_and_validate() {
        let p = CraneParams::default();
        assert_eq!(CraneParams::from_slice(&p.to_array()), Ok(p));
        let mut a = p.to_array();
        a[1] = 0.0;
        assert_eq!(CraneParams::from_slice(&a), Err(1));
        a[1] = 1.0;
        a[5] = f64::NAN;
        assert_eq!(CraneParams::from_slice(&a), Err(5));
        let mut keep = [f64::NAN; NP];
        keep[1] = 1.5;
        assert_eq!(
            p.merged(&keep).map(|q| q.payload_mass),
            Ok(1.5),
            "NaN keeps the rest"
        );
        a[5] = 0.0;
        a[2] = 0.0;
        assert!(
            CraneParams::from_slice(&a).is_ok(),
            "a massless winch is allowed"
        );
    }

    #[test]
    fn initial_state_uses_the_measurements_or_a_sane_cable() {
        assert_eq!(
            CraneModel::initial_state_for(&[0.2, 1.1, 0.01]),
            [0.2, 0.0, 1.1, 0.0, 0.01, 0.0]
        );
        assert_eq!(
            CraneModel::initial_state_for(&[0.0, 0.0, 0.0])[CABLE_LEN],
            DEFAULT_CABLE_LEN
        );
    }

    #[test]
    fn normal_rng_is_deterministic_and_roughly_standard() {
        let mut a = NormalRng::new(7);
        let mut b = NormalRng::new(7);
        let xs: Vec<f64> = (0..20_000).map(|_| a.standard_normal()).collect();
        assert!(xs.iter().all(|&x| x == b.standard_normal()));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }
}
