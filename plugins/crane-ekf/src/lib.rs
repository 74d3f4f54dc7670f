//! An extended Kalman filter for the overhead crane as an EMBOCON **Observer** plugin:
//! `libcrane_ekf.so`.
//!
//! The filter estimates the 6 crane states and, internally, a constant input
//! disturbance `d` (2 values in command units, the plant acting as if it received
//! `u + d`). `d` absorbs what the model gets wrong at rest, above all a payload of
//! another mass than the model's (the winch then needs another holding command), so
//! the state estimate stays unbiased; it is not part of the exported state.
//!
//! `makeObsStep(ucur, ycur, xprev)` predicts `z = (xprev, d)` over one sample period
//! with the controls `ucur` (the RK4 discretisation of `crane-physics`, `substeps`
//! steps), propagates the covariance with the Jacobian of that discrete map (central
//! finite differences), and corrects with the measurements `ycur = (s, l, th)`:
//!
//! ```text
//! z- = (Phi(xprev, u + d), d)   F = dz-/dz                 P- = F P F^T + Q
//! S  = H P- H^T + R             K = P- H^T S^-1
//! z  = z- + K (y - H z-)        P  = (I - K H) P- (I - K H)^T + K R K^T   (Joseph form)
//! ```
//!
//! `Q = diag(q_i^2)` and `R = diag(r_j^2)` come from the observer parameters below;
//! `P` starts as `p0^2 I` for the states and `q_disturbance^2 * 100 I` for `d`.
//! Everything is on fixed-size `nalgebra` matrices: a step allocates nothing.
//!
//! # Observer parameters (`setObsParameter`, in this order)
//!
//! | # | name | default | meaning |
//! |---:|---|---:|---|
//! | 0 | `sample_period_s` | 0.02 | sample period, s; must match the plant's |
//! | 1 | `substeps` | 4 | RK4 steps per period (integer 1 to 1000) |
//! | 2 | `q_cart_pos` | 1e-4 | process noise standard deviation per step, m |
//! | 3 | `q_cart_vel` | 2e-3 | m/s |
//! | 4 | `q_cable_len` | 1e-4 | m |
//! | 5 | `q_cable_rate` | 2e-3 | m/s |
//! | 6 | `q_swing` | 1e-4 | rad |
//! | 7 | `q_swing_rate` | 5e-3 | rad/s |
//! | 8 | `r_cart_pos` | 2e-3 | measurement noise standard deviation, m |
//! | 9 | `r_cable_len` | 2e-3 | m |
//! | 10 | `r_swing` | 5e-3 | rad |
//! | 11 | `p0` | 0.1 | initial standard deviation of every state |
//! | 12 | `q_disturbance` | 2e-3 | random-walk standard deviation per step of `d` (0 disables `d`) |
//!
//! Standard deviations must be > 0 (`q_disturbance` >= 0). A NaN entry keeps the
//! current value, so a host may set some parameters by name and pass NaN for the rest
//! (this holds for `setObsModelParameter` too). Setting the parameters before the first step also
//! resets `P` to `p0^2 I`. The model parameters (`setObsModelParameter`) live in the
//! context, as specification 5.4 asks for reruns; `p_flag` is ignored (the filter
//! estimates no parameters).
//!
//! `getObsStepDetails` returns one sample (`actHor = 1`): the current estimate, its
//! noise-free outputs `H x` and the controls of the last step.
#![deny(unsafe_code)]
#![deny(missing_docs)]

use crane_physics::{
    array, integrate, CraneModel, CraneParams, Input, State, NU, NX, NY, OUTPUT_STATES,
};
use embocon_sdk::{ErrorCode, Observer, OwnedModel, StepDetails};
use nalgebra::{SMatrix, SVector};

/// Filter state: the crane states and the input disturbance.
const NZ: usize = NX + NU;
type MatZ = SMatrix<f64, NZ, NZ>;
type Mat3 = SMatrix<f64, NY, NY>;
type MatZ3 = SMatrix<f64, NZ, NY>;
type VecZ = SVector<f64, NZ>;

/// Number of observer parameters.
pub const N_OBS_PARAMS: usize = 13;

/// Observer parameter names, in order.
pub const PARAMETER_NAMES: [&str; N_OBS_PARAMS] = [
    "sample_period_s",
    "substeps",
    "q_cart_pos",
    "q_cart_vel",
    "q_cable_len",
    "q_cable_rate",
    "q_swing",
    "q_swing_rate",
    "r_cart_pos",
    "r_cable_len",
    "r_swing",
    "p0",
    "q_disturbance",
];

/// The filter's tuning (the observer parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EkfConfig {
    /// Sample period, s.
    pub sample_period_s: f64,
    /// RK4 steps per period.
    pub substeps: u32,
    /// Process noise standard deviations per step.
    pub q_std: [f64; NX],
    /// Measurement noise standard deviations.
    pub r_std: [f64; NY],
    /// Initial standard deviation of every state.
    pub p0_std: f64,
    /// Random-walk standard deviation per step of the input disturbance.
    pub q_dist_std: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        EkfConfig {
            sample_period_s: crane_physics::DEFAULT_PERIOD_S,
            substeps: 4,
            q_std: [1e-4, 2e-3, 1e-4, 2e-3, 1e-4, 5e-3],
            r_std: [2e-3, 2e-3, 5e-3],
            p0_std: 0.1,
            q_dist_std: 2e-3,
        }
    }
}

impl EkfConfig {
    /// The parameters in the order of [`PARAMETER_NAMES`].
    pub fn to_array(&self) -> [f64; N_OBS_PARAMS] {
        let mut a = [0.0; N_OBS_PARAMS];
        a[0] = self.sample_period_s;
        a[1] = f64::from(self.substeps);
        a[2..8].copy_from_slice(&self.q_std);
        a[8..11].copy_from_slice(&self.r_std);
        a[11] = self.p0_std;
        a[12] = self.q_dist_std;
        a
    }

    /// Like [`EkfConfig::from_slice`], but a NaN entry keeps the value of `self`.
    pub fn merged(&self, p: &[f64]) -> Result<Self, usize> {
        if p.len() != N_OBS_PARAMS {
            return Err(p.len().min(N_OBS_PARAMS));
        }
        let base = self.to_array();
        let mut a = [0.0; N_OBS_PARAMS];
        for i in 0..N_OBS_PARAMS {
            a[i] = if p[i].is_nan() { base[i] } else { p[i] };
        }
        Self::from_slice(&a)
    }

    /// Validated parameters; the error is the index of the first bad value.
    pub fn from_slice(p: &[f64]) -> Result<Self, usize> {
        if p.len() != N_OBS_PARAMS {
            return Err(p.len().min(N_OBS_PARAMS));
        }
        if let Some(i) = p[..12].iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(i);
        }
        if !(p[12].is_finite() && p[12] >= 0.0) {
            return Err(12);
        }
        if p[0] > 10.0 {
            return Err(0);
        }
        if p[1].fract() != 0.0 || p[1] > 1000.0 {
            return Err(1);
        }
        let mut c = EkfConfig {
            sample_period_s: p[0],
            substeps: p[1] as u32,
            p0_std: p[11],
            q_dist_std: p[12],
            ..EkfConfig::default()
        };
        c.q_std.copy_from_slice(&p[2..8]);
        c.r_std.copy_from_slice(&p[8..11]);
        Ok(c)
    }
}

/// The filter: the adopted model handle, used for counts, names and the initial
/// parameters of each context.
pub struct CraneEkf {
    model: OwnedModel<CraneModel>,
}

/// Everything a rerun needs: parameters, tuning, the covariance and the last step.
#[derive(Clone, Debug)]
pub struct EkfContext {
    /// Model parameters used for prediction.
    pub params: CraneParams,
    /// Tuning.
    pub config: EkfConfig,
    /// Covariance of the estimate (states and disturbance).
    p: MatZ,
    /// The last estimate.
    pub x: State,
    /// The input-disturbance estimate.
    pub d: Input,
    /// The controls of the last step.
    pub u: Input,
    /// Steps taken.
    pub steps: u64,
}

impl EkfContext {
    /// A fresh context.
    pub fn new(params: CraneParams, config: EkfConfig) -> Self {
        let mut p = MatZ::identity() * config.p0_std * config.p0_std;
        for j in NX..NZ {
            p[(j, j)] = 100.0 * config.q_dist_std * config.q_dist_std;
        }
        EkfContext {
            params,
            config,
            p,
            x: [0.0; NX],
            d: [0.0; NU],
            u: [0.0; NU],
            steps: 0,
        }
    }

    /// The standard deviation of each state estimate.
    pub fn std_dev(&self) -> State {
        let mut s = [0.0; NX];
        for (i, v) in s.iter_mut().enumerate() {
            *v = self.p[(i, i)].max(0.0).sqrt();
        }
        s
    }

    /// One filter step (see the crate docs); returns the new estimate.
    ///
    /// # Real-time
    /// `2 NX + 1` integrations over one period and small fixed-size matrix algebra;
    /// no allocation.
    pub fn step(&mut self, u: &Input, y: &[f64; NY], xprev: &State) -> Result<State, ErrorCode> {
        let c = self.config;
        let params = self.params;
        let phi = |z: &[f64; NZ]| -> [f64; NZ] {
            let x: State = array(&z[..NX]).expect("NX states");
            let ud = [u[0] + z[NX], u[1] + z[NX + 1]];
            let xn = integrate(&params, &x, &ud, c.sample_period_s, c.substeps);
            let mut out = *z;
            out[..NX].copy_from_slice(&xn);
            out
        };
        let mut z0 = [0.0; NZ];
        z0[..NX].copy_from_slice(xprev);
        z0[NX..].copy_from_slice(&self.d);
        let z_pred = phi(&z0);
        let mut f = MatZ::zeros();
        for j in 0..NZ {
            let h = 1e-6 * z0[j].abs().max(1.0);
            let (mut zp, mut zm) = (z0, z0);
            zp[j] += h;
            zm[j] -= h;
            let (fp, fm) = (phi(&zp), phi(&zm));
            for i in 0..NZ {
                f[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
            }
        }
        let q = MatZ::from_diagonal(&VecZ::from_fn(|i, _| {
            let sd = if i < NX { c.q_std[i] } else { c.q_dist_std };
            sd * sd
        }));
        let r = Mat3::from_diagonal(&SVector::<f64, NY>::from_fn(|i, _| c.r_std[i] * c.r_std[i]));
        let mut h = SMatrix::<f64, NY, NZ>::zeros();
        for (row, &col) in OUTPUT_STATES.iter().enumerate() {
            h[(row, col)] = 1.0;
        }
        let p_pred = f * self.p * f.transpose() + q;
        let s = h * p_pred * h.transpose() + r;
        let s_inv = s.try_inverse().ok_or(ErrorCode::NUMERICAL)?;
        let k: MatZ3 = p_pred * h.transpose() * s_inv;
        let zv = VecZ::from_row_slice(&z_pred);
        let innovation = SVector::<f64, NY>::from_row_slice(y) - h * zv;
        let z_new = zv + k * innovation;
        let ikh = MatZ::identity() - k * h;
        let p_new = ikh * p_pred * ikh.transpose() + k * r * k.transpose();
        let p_new = (p_new + p_new.transpose()) * 0.5;
        if z_new.iter().chain(p_new.iter()).any(|v| !v.is_finite()) {
            return Err(ErrorCode::NUMERICAL);
        }
        self.p = p_new;
        self.x.copy_from_slice(&z_new.as_slice()[..NX]);
        self.d.copy_from_slice(&z_new.as_slice()[NX..]);
        self.u = *u;
        self.steps += 1;
        Ok(self.x)
    }
}

impl CraneEkf {
    /// A filter around an adopted (or freshly boxed) crane model.
    pub fn with_model(model: OwnedModel<CraneModel>) -> Self {
        CraneEkf { model }
    }
}

impl Observer for CraneEkf {
    type Model = CraneModel;
    type Context = EkfContext;

    fn new(model: OwnedModel<CraneModel>) -> Result<Self, ErrorCode> {
        Ok(Self::with_model(model))
    }

    fn model(&self) -> &CraneModel {
        &self.model
    }

    fn parameter_count(&self) -> usize {
        N_OBS_PARAMS
    }

    fn init_context(&mut self) -> Result<EkfContext, ErrorCode> {
        Ok(EkfContext::new(self.model.params, EkfConfig::default()))
    }

    fn clone_context(&mut self, source: &EkfContext) -> Result<EkfContext, ErrorCode> {
        Ok(source.clone())
    }

    fn set_model_parameters(
        &mut self,
        ctx: &mut EkfContext,
        p: &[f64],
        _p_flag: Option<&[i32]>,
    ) -> Result<(), ErrorCode> {
        ctx.params = ctx.params.merged(p).map_err(ErrorCode::invalid_parameter)?;
        Ok(())
    }

    fn set_parameters(&mut self, ctx: &mut EkfContext, obsp: &[f64]) -> Result<(), ErrorCode> {
        let c = ctx
            .config
            .merged(obsp)
            .map_err(ErrorCode::invalid_parameter)?;
        ctx.config = c;
        if ctx.steps == 0 {
            *ctx = EkfContext::new(ctx.params, c);
        }
        Ok(())
    }

    fn step(
        &mut self,
        ctx: &mut EkfContext,
        ucur: &[f64],
        ycur: &[f64],
        xprev: &[f64],
        xcur: &mut [f64],
    ) -> Result<(), ErrorCode> {
        let (Some(u), Some(y), Some(x)) =
            (array::<NU>(ucur), array::<NY>(ycur), array::<NX>(xprev))
        else {
            return Err(ErrorCode::INVALID_ARGUMENT);
        };
        if u.iter().chain(&y).chain(&x).any(|v| !v.is_finite()) {
            return Err(ErrorCode::NUMERICAL);
        }
        xcur.copy_from_slice(&ctx.step(&u, &y, &x)?);
        Ok(())
    }

    fn step_details(&self, ctx: &EkfContext, d: StepDetails<'_>) -> Result<usize, ErrorCode> {
        if ctx.steps == 0 {
            return Err(ErrorCode::NOT_AVAILABLE);
        }
        if d.rows > 0 {
            if let Some(u) = d.u {
                u[..NU].copy_from_slice(&ctx.u);
            }
            if let Some(y) = d.y {
                y[..NY].copy_from_slice(&crane_physics::outputs(&ctx.x));
            }
            if let Some(x) = d.x {
                x[..NX].copy_from_slice(&ctx.x);
            }
        }
        Ok(1)
    }

    fn parameter_name(&self, index: usize) -> &str {
        PARAMETER_NAMES[index]
    }
}

embocon_sdk::export_observer!(CraneEkf);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_round_trip_and_reject_bad_values() {
        let c = EkfConfig::default();
        assert_eq!(EkfConfig::from_slice(&c.to_array()), Ok(c));
        let mut a = c.to_array();
        a[9] = 0.0;
        assert_eq!(EkfConfig::from_slice(&a), Err(9));
        a[9] = 1e-3;
        a[1] = 2.5;
        assert_eq!(EkfConfig::from_slice(&a), Err(1));
        a[1] = 4.0;
        a[12] = 0.0;
        assert!(
            EkfConfig::from_slice(&a).is_ok(),
            "the disturbance may be off"
        );
    }

    #[test]
    fn a_perfect_measurement_of_a_resting_crane_stays_put() {
        let params = CraneParams::default();
        let mut ctx = EkfContext::new(params, EkfConfig::default());
        let x0 = crane_physics::rest(0.2, 0.9);
        let mut x = x0;
        for _ in 0..50 {
            x = ctx
                .step(&params.holding_input(), &crane_physics::outputs(&x0), &x)
                .unwrap();
        }
        assert!(
            x.iter().zip(&x0).all(|(a, b)| (a - b).abs() < 1e-9),
            "{x:?}"
        );
        // the covariance converged to something below p0
        assert!(ctx.std_dev().iter().all(|&s| s < 0.1));
    }
}
