//! Linear model predictive control of the overhead crane as an EMBOCON **Optimizer**
//! plugin: `libcrane_mpc.so`.
//!
//! # Method
//!
//! The crane equations of `crane-physics` are linearised at the setpoint: the state
//! of rest `x_ref` with the cart at `setpoint_cart_pos` and the cable at
//! `setpoint_cable_len`, and the holding input `u_eq` (`u_w = -m g / k_w`). The
//! discrete model `dx+ = A dx + B du` is the Jacobian of the same RK4 map over one
//! sample period that the plant and the EKF use (central finite differences, the
//! commands not clipped, so that a saturated equilibrium keeps its input sensitivity). Each
//! `makeOptStep(x, uprev)` solves the quadratic program
//!
//! ```text
//! min  sum_{k=0}^{N-1} ( dx_k' Q dx_k + du_k' R du_k ) + dx_N' P dx_N
//! s.t. dx_0 = x - x_ref,   dx_{k+1} = A dx_k + B du_k,
//!      u_min <= u_ss + du_k <= u_max
//! ```
//!
//! as a condensed QP: the predicted states are eliminated, so the `2 N` inputs
//! `du_k` are the only variables and the input bounds the only constraints,
//! `min 1/2 U' H U + (F dx_0)' U, lo <= U <= hi` (see [`boxqp`]). `H` and `F` depend on
//! the linearisation and the weights only, and are built with it. The QP is solved by
//! the dense primal active-set method of [`boxqp`], warm-started from the last solution
//! shifted by one stage; the controller applies `u = u_ss + du_0`. `P` solves the
//! discrete algebraic Riccati equation, so the horizon only needs to cover the time
//! in which the input bounds are active. `Q = diag(q_*)`, `R = diag(r_*)`.
//!
//! Offset-free control: a payload heavier than the model's needs another holding
//! force. The optimizer estimates an input disturbance `d` from the one-step
//! prediction error, `d += gain * pinv(B) (x - A x_prev - B (uprev + d - u_eq))`
//! (all in deviations from `x_ref`), and shifts the steady input to
//! `u_ss = u_eq - d`. `disturbance_gain = 0` turns this off.
//!
//! # Real-time
//!
//! Every matrix is built when a context is created or its parameters change
//! (`initOptContext`, `cloneOptContext`, `setOptParameter`, `setOptModelParameter`;
//! these allocate), except for a `setOptParameter` that changes `setpoint_cart_pos` alone:
//! the crane's equations do not depend on the cart's position, so the model is linearised
//! with the cart at 0 and a new cart setpoint only moves the reference, in place, without
//! allocating (a scenario event on the RT thread; a test in `crane-tests` counts it). `makeOptStep` computes the linear term and the bounds in place and
//! runs the active-set solver on preallocated buffers: it allocates nothing (a test in
//! `crane-tests` counts every `malloc`). The iterations are bounded by `max_iter`; the
//! iterate is always feasible, and is used if the limit is reached. Only data that is not
//! finite falls back to the Riccati (LQR) feedback, clipped to the bounds.
//!
//! Reruns are exact: the context holds the parameters, the warm start and the
//! disturbance estimate, and a solve is a function of the problem data and the warm start
//! alone, so a cloned context replays the same controls bit for bit.
//!
//! # Optimizer parameters (`setOptParameter`, in this order)
//!
//! | # | name | default | meaning |
//! |---:|---|---:|---|
//! | 0 | `horizon` | 25 | prediction horizon `N`, samples (integer 1 to 500) |
//! | 1 | `sample_period_s` | 0.02 | sample period, s; must match the plant's |
//! | 2 | `substeps` | 4 | RK4 steps of the discretisation (integer 1 to 1000) |
//! | 3 | `setpoint_cart_pos` | 1.0 | m |
//! | 4 | `setpoint_cable_len` | 1.5 | m (at least 0.05) |
//! | 5 | `q_cart_pos` | 20 | state weights (>= 0) |
//! | 6 | `q_cart_vel` | 1 | |
//! | 7 | `q_cable_len` | 20 | |
//! | 8 | `q_cable_rate` | 1 | |
//! | 9 | `q_swing` | 100 | |
//! | 10 | `q_swing_rate` | 10 | |
//! | 11 | `r_cart` | 1 | input weights (> 0) |
//! | 12 | `r_winch` | 1 | |
//! | 13 | `u_cart_min` | -1 | input bounds, within `[-1, 1]` |
//! | 14 | `u_cart_max` | 1 | |
//! | 15 | `u_winch_min` | -1 | |
//! | 16 | `u_winch_max` | 1 | |
//! | 17 | `disturbance_gain` | 0.1 | offset-free estimator gain, `[0, 1]` |
//! | 18 | `max_iter` | 200 | active-set iteration limit (integer 1 to 100000) |
//! | 19 | `eps` | 1e-9 | multiplier tolerance of the active-set method, relative to `1 + |g|_inf` (> 0) |
//!
//! A NaN entry keeps the current value, so a host may set some parameters by name and
//! pass NaN for the rest (this holds for `setOptModelParameter` too). The model
//! parameters (`setOptModelParameter`) live in the context; `p_flag` is
//! ignored (no parameter is estimated). `getOptStepDetails` returns up to `N` rows:
//! the planned inputs `u_k`, and the predicted states `x_k` and outputs `y_k`, row 0
//! being the current sample (`u_0` is the applied control, `x_0` the given state).
#![deny(unsafe_code)]
#![deny(missing_docs)]

use crane_physics::{
    array, integrate_unsaturated, rest, CraneModel, CraneParams, Input, State, CART_POS, L_MIN, NU,
    NX, NY, U_MAX, U_MIN,
};
use embocon_sdk::{ErrorCode, Optimizer, OwnedModel, StepDetails};
use nalgebra::{SMatrix, SVector};

pub mod boxqp;
use boxqp::{BoxQp, Status};

type Mat6 = SMatrix<f64, NX, NX>;
type Mat62 = SMatrix<f64, NX, NU>;
type Mat26 = SMatrix<f64, NU, NX>;
type Mat2 = SMatrix<f64, NU, NU>;
type Vec6 = SVector<f64, NX>;
type Vec2 = SVector<f64, NU>;

/// Number of optimizer parameters.
pub const N_OPT_PARAMS: usize = 20;

/// Optimizer parameter names, in order.
pub const PARAMETER_NAMES: [&str; N_OPT_PARAMS] = [
    "horizon",
    "sample_period_s",
    "substeps",
    "setpoint_cart_pos",
    "setpoint_cable_len",
    "q_cart_pos",
    "q_cart_vel",
    "q_cable_len",
    "q_cable_rate",
    "q_swing",
    "q_swing_rate",
    "r_cart",
    "r_winch",
    "u_cart_min",
    "u_cart_max",
    "u_winch_min",
    "u_winch_max",
    "disturbance_gain",
    "max_iter",
    "eps",
];

/// Largest accepted horizon.
pub const MAX_HORIZON: usize = 500;

/// The controller's settings (the optimizer parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcConfig {
    /// Prediction horizon, samples.
    pub horizon: usize,
    /// Sample period, s.
    pub sample_period_s: f64,
    /// RK4 steps of the discretisation.
    pub substeps: u32,
    /// Setpoint: cart position and cable length, m.
    pub setpoint: [f64; 2],
    /// State weights.
    pub q: [f64; NX],
    /// Input weights.
    pub r: [f64; NU],
    /// Lower input bounds.
    pub u_min: Input,
    /// Upper input bounds.
    pub u_max: Input,
    /// Gain of the input-disturbance estimator.
    pub disturbance_gain: f64,
    /// Active-set iteration limit.
    pub max_iter: u32,
    /// Tolerance of the active-set method's multiplier test.
    pub eps: f64,
}

impl Default for MpcConfig {
    fn default() -> Self {
        MpcConfig {
            horizon: 25,
            sample_period_s: crane_physics::DEFAULT_PERIOD_S,
            substeps: 4,
            setpoint: [1.0, 1.5],
            q: [20.0, 1.0, 20.0, 1.0, 100.0, 10.0],
            r: [1.0, 1.0],
            u_min: [U_MIN; NU],
            u_max: [U_MAX; NU],
            disturbance_gain: 0.1,
            max_iter: 200,
            eps: 1e-9,
        }
    }
}

impl MpcConfig {
    /// The parameters in the order of [`PARAMETER_NAMES`].
    pub fn to_array(&self) -> [f64; N_OPT_PARAMS] {
        let mut a = [0.0; N_OPT_PARAMS];
        a[0] = self.horizon as f64;
        a[1] = self.sample_period_s;
        a[2] = f64::from(self.substeps);
        a[3..5].copy_from_slice(&self.setpoint);
        a[5..11].copy_from_slice(&self.q);
        a[11..13].copy_from_slice(&self.r);
        a[13] = self.u_min[0];
        a[14] = self.u_max[0];
        a[15] = self.u_min[1];
        a[16] = self.u_max[1];
        a[17] = self.disturbance_gain;
        a[18] = f64::from(self.max_iter);
        a[19] = self.eps;
        a
    }

    /// Like [`MpcConfig::from_slice`], but a NaN entry keeps the value of `self`.
    pub fn merged(&self, p: &[f64]) -> Result<Self, usize> {
        if p.len() != N_OPT_PARAMS {
            return Err(p.len().min(N_OPT_PARAMS));
        }
        let base = self.to_array();
        let mut a = [0.0; N_OPT_PARAMS];
        for i in 0..N_OPT_PARAMS {
            a[i] = if p[i].is_nan() { base[i] } else { p[i] };
        }
        Self::from_slice(&a)
    }

    /// Validated parameters; the error is the index of the first bad value.
    pub fn from_slice(p: &[f64]) -> Result<Self, usize> {
        if p.len() != N_OPT_PARAMS {
            return Err(p.len().min(N_OPT_PARAMS));
        }
        if let Some(i) = p.iter().position(|v| !v.is_finite()) {
            return Err(i);
        }
        let int = |i: usize, lo: f64, hi: f64| -> Result<f64, usize> {
            if p[i].fract() == 0.0 && p[i] >= lo && p[i] <= hi {
                Ok(p[i])
            } else {
                Err(i)
            }
        };
        let horizon = int(0, 1.0, MAX_HORIZON as f64)? as usize;
        if !(p[1] > 0.0 && p[1] <= 10.0) {
            return Err(1);
        }
        let substeps = int(2, 1.0, 1000.0)? as u32;
        if p[4] < L_MIN {
            return Err(4);
        }
        if let Some(i) = (5..11).find(|&i| p[i] < 0.0) {
            return Err(i);
        }
        if let Some(i) = (11..13).find(|&i| p[i] <= 0.0) {
            return Err(i);
        }
        for (lo, hi) in [(13, 14), (15, 16)] {
            if p[lo] < U_MIN || p[lo] > U_MAX {
                return Err(lo);
            }
            if p[hi] < p[lo] || p[hi] > U_MAX {
                return Err(hi);
            }
        }
        if !(0.0..=1.0).contains(&p[17]) {
            return Err(17);
        }
        let max_iter = int(18, 1.0, 100_000.0)? as u32;
        if p[19] <= 0.0 {
            return Err(19);
        }
        let mut c = MpcConfig {
            horizon,
            sample_period_s: p[1],
            substeps,
            setpoint: [p[3], p[4]],
            u_min: [p[13], p[15]],
            u_max: [p[14], p[16]],
            disturbance_gain: p[17],
            max_iter,
            eps: p[19],
            ..MpcConfig::default()
        };
        c.q.copy_from_slice(&p[5..11]);
        c.r.copy_from_slice(&p[11..13]);
        Ok(c)
    }

    /// The setpoint as a state of rest.
    pub fn reference(&self) -> State {
        rest(self.setpoint[0], self.setpoint[1])
    }
}

/// The discrete linear model at the setpoint and what is derived from it.
#[derive(Clone, Debug)]
struct Linearisation {
    x_ref: State,
    u_eq: Input,
    a: Mat6,
    b: Mat62,
    /// Terminal cost: the Riccati solution.
    p: Mat6,
    /// LQR gain `u = u_ss - K dx`, the fallback.
    k: Mat26,
    /// `pinv(B)`, for the disturbance estimate.
    b_pinv: Mat26,
}

/// Central-difference Jacobians of the RK4 map at `(x, u)`.
fn discretise(p: &CraneParams, x: &State, u: &Input, c: &MpcConfig) -> (Mat6, Mat62) {
    let phi = |x: &State, u: &Input| integrate_unsaturated(p, x, u, c.sample_period_s, c.substeps);
    let mut a = Mat6::zeros();
    let mut b = Mat62::zeros();
    for j in 0..NX {
        let h = 1e-6 * x[j].abs().max(1.0);
        let (mut xp, mut xm) = (*x, *x);
        xp[j] += h;
        xm[j] -= h;
        let (fp, fm) = (phi(&xp, u), phi(&xm, u));
        for i in 0..NX {
            a[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    for j in 0..NU {
        let h = 1e-6;
        let (mut up, mut um) = (*u, *u);
        up[j] += h;
        um[j] -= h;
        let (fp, fm) = (phi(x, &up), phi(x, &um));
        for i in 0..NX {
            b[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    (a, b)
}

/// Solves the discrete algebraic Riccati equation by fixed-point iteration; returns
/// `(P, K)`.
fn dare(a: &Mat6, b: &Mat62, q: &Mat6, r: &Mat2) -> Option<(Mat6, Mat26)> {
    let mut p = *q;
    for _ in 0..200_000 {
        let bt_p = b.transpose() * p;
        let k = (r + bt_p * b).try_inverse()? * bt_p * a;
        let next = q + a.transpose() * p * (a - b * k);
        let next = (next + next.transpose()) * 0.5;
        let diff = (next - p).abs().max();
        p = next;
        if !diff.is_finite() {
            return None;
        }
        if diff <= 1e-10 * p.abs().max().max(1.0) {
            let bt_p = b.transpose() * p;
            let k = (r + bt_p * b).try_inverse()? * bt_p * a;
            return Some((p, k));
        }
    }
    None
}

impl Linearisation {
    fn new(params: &CraneParams, c: &MpcConfig) -> Result<Self, ErrorCode> {
        let x_ref = c.reference();
        let u_eq = params.holding_input();
        // The equations do not depend on the cart's position: linearised with the cart at 0,
        // the model is the same for every `setpoint_cart_pos`, bit for bit, so that a new
        // cart setpoint moves `x_ref` alone (`MpcContext::set_config`).
        let mut at = x_ref;
        at[CART_POS] = 0.0;
        let (a, b) = discretise(params, &at, &u_eq, c);
        let q = Mat6::from_diagonal(&Vec6::from_row_slice(&c.q));
        let r = Mat2::from_diagonal(&Vec2::from_row_slice(&c.r));
        let (p, k) = dare(&a, &b, &q, &r).ok_or(ErrorCode::NUMERICAL)?;
        let b_pinv = (b.transpose() * b)
            .try_inverse()
            .ok_or(ErrorCode::NUMERICAL)?
            * b.transpose();
        Ok(Linearisation {
            x_ref,
            u_eq,
            a,
            b,
            p,
            k,
            b_pinv,
        })
    }
}

/// The condensed QP of one context: the inputs `du_0..du_{N-1}` are the variables, the
/// predicted states are eliminated (`dx_{k+1} = A^{k+1} dx_0 + sum_j A^{k-j} B du_j`), and
/// only the input bounds remain. Built once per linearisation; solved in place.
struct Qp {
    solver: BoxQp,
    horizon: usize,
    /// `g = F dx_0`: `F` is `(N NU) x NX`, row-major.
    f: Vec<f64>,
    /// The linear term, the bounds and the warm start / solution of the last solve.
    g: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    z: Vec<f64>,
    solution: Vec<f64>,
}

impl Qp {
    fn new(lin: &Linearisation, c: &MpcConfig) -> Result<Self, ErrorCode> {
        let n_h = c.horizon;
        let n = n_h * NU;
        // powers A^k B (k = 0..N-1) and A^k (k = 1..N)
        let mut a_pow_b = Vec::with_capacity(n_h);
        let mut a_pow = Vec::with_capacity(n_h);
        let (mut ab, mut ak) = (lin.b, lin.a);
        for _ in 0..n_h {
            a_pow_b.push(ab);
            a_pow.push(ak);
            ab = lin.a * ab;
            ak = lin.a * ak;
        }
        let q = Mat6::from_diagonal(&Vec6::from_row_slice(&c.q));
        // the weight of dx_{k+1}: Q, and the Riccati P on the last one
        let weight = |k: usize| if k + 1 == n_h { lin.p } else { q };
        // H = R_bar + Gamma' Q_bar Gamma; block (i, j) = sum_{k >= max(i,j)}
        // (A^{k-i} B)' W_k (A^{k-j} B)
        let mut h = vec![0.0; n * n];
        let mut f = vec![0.0; n * NX];
        for i in 0..n_h {
            for j in 0..=i {
                let mut blk = Mat2::zeros();
                for k in i..n_h {
                    blk += a_pow_b[k - i].transpose() * weight(k) * a_pow_b[k - j];
                }
                if i == j {
                    blk += Mat2::from_diagonal(&Vec2::from_row_slice(&c.r));
                }
                for r in 0..NU {
                    for s in 0..NU {
                        h[(i * NU + r) * n + j * NU + s] = blk[(r, s)];
                        h[(j * NU + s) * n + i * NU + r] = blk[(r, s)];
                    }
                }
            }
            // F block i = sum_{k >= i} (A^{k-i} B)' W_k A^{k+1}
            let mut blk = Mat26::zeros();
            for k in i..n_h {
                blk += a_pow_b[k - i].transpose() * weight(k) * a_pow[k];
            }
            for r in 0..NU {
                for s in 0..NX {
                    f[(i * NU + r) * NX + s] = blk[(r, s)];
                }
            }
        }
        let solver = BoxQp::new(&h, n).map_err(|_| ErrorCode::NUMERICAL)?;
        Ok(Qp {
            solver,
            horizon: n_h,
            f,
            g: vec![0.0; n],
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            z: vec![0.0; n],
            solution: vec![0.0; n],
        })
    }
}

/// One recorded QP of a step: `min 1/2 z' H z + g' z, lower <= z <= upper`, and the
/// solution the controller applied (its first stage is `du_0`).
#[derive(Clone, Copy, Debug)]
pub struct QpView<'a> {
    /// The number of variables, `N NU`.
    pub n: usize,
    /// `H`, row-major, `n x n`.
    pub hessian: &'a [f64],
    /// `g`.
    pub linear: &'a [f64],
    /// The lower bounds.
    pub lower: &'a [f64],
    /// The upper bounds.
    pub upper: &'a [f64],
    /// The solution.
    pub solution: &'a [f64],
}

/// The optimizer context: parameters, the linearisation, the QP and the state of the
/// controller between steps.
pub struct MpcContext {
    params: CraneParams,
    config: MpcConfig,
    lin: Linearisation,
    qp: Qp,
    d_hat: Input,
    prev_x: Option<State>,
    /// Planned inputs, `N x NU`, and predicted states, `N x NX` (row 0 = now).
    plan_u: Vec<f64>,
    plan_x: Vec<f64>,
    have_plan: bool,
    /// Steps, fallbacks to LQR, active-set iterations of the last step.
    steps: u64,
    fallbacks: u64,
    last_iter: u32,
}

impl MpcContext {
    /// A context for these model parameters and settings (allocates the QP).
    pub fn new(params: CraneParams, config: MpcConfig) -> Result<Self, ErrorCode> {
        let lin = Linearisation::new(&params, &config)?;
        let qp = Qp::new(&lin, &config)?;
        let n = config.horizon;
        Ok(MpcContext {
            params,
            config,
            lin,
            qp,
            d_hat: [0.0; NU],
            prev_x: None,
            plan_u: vec![0.0; n * NU],
            plan_x: vec![0.0; n * NX],
            have_plan: false,
            steps: 0,
            fallbacks: 0,
            last_iter: 0,
        })
    }

    /// An independent copy that replays identically (allocates a new QP).
    pub fn try_clone(&self) -> Result<Self, ErrorCode> {
        let mut c = MpcContext::new(self.params, self.config)?;
        c.qp.g.copy_from_slice(&self.qp.g);
        c.qp.lower.copy_from_slice(&self.qp.lower);
        c.qp.upper.copy_from_slice(&self.qp.upper);
        c.qp.z.copy_from_slice(&self.qp.z);
        c.qp.solution.copy_from_slice(&self.qp.solution);
        c.d_hat = self.d_hat;
        c.prev_x = self.prev_x;
        c.plan_u.copy_from_slice(&self.plan_u);
        c.plan_x.copy_from_slice(&self.plan_x);
        c.have_plan = self.have_plan;
        c.steps = self.steps;
        c.fallbacks = self.fallbacks;
        c.last_iter = self.last_iter;
        Ok(c)
    }

    /// The settings.
    pub fn config(&self) -> &MpcConfig {
        &self.config
    }

    /// The model parameters.
    pub fn params(&self) -> &CraneParams {
        &self.params
    }

    /// The input-disturbance estimate.
    pub fn disturbance(&self) -> Input {
        self.d_hat
    }

    /// Steps in which the QP gave no usable solution and the LQR law was applied.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Active-set iterations of the last step.
    pub fn last_iterations(&self) -> u32 {
        self.last_iter
    }

    /// The QP of the last step and its solution (all zeros before the first step).
    pub fn last_qp(&self) -> QpView<'_> {
        QpView {
            n: self.qp.g.len(),
            hessian: self.qp.solver.hessian(),
            linear: &self.qp.g,
            lower: &self.qp.lower,
            upper: &self.qp.upper,
            solution: &self.qp.solution,
        }
    }

    /// Applies new settings. A new cart setpoint alone moves the reference in place: the
    /// linearisation, the QP's matrices and the warm start stay, and nothing is allocated.
    /// Any other change rebuilds the linearisation and the QP (allocating), keeping the
    /// disturbance estimate.
    ///
    /// # Real-time
    /// For a new `setpoint_cart_pos` only: a comparison and one store; no allocation, no I/O.
    pub fn set_config(&mut self, config: MpcConfig) -> Result<(), ErrorCode> {
        let mut moved = self.config;
        moved.setpoint[0] = config.setpoint[0];
        if moved == config {
            self.config = config;
            self.lin.x_ref[CART_POS] = config.setpoint[0];
            return Ok(());
        }
        self.reconfigure(self.params, config)
    }

    /// Applies new settings, keeping the disturbance estimate.
    fn reconfigure(&mut self, params: CraneParams, config: MpcConfig) -> Result<(), ErrorCode> {
        let mut c = MpcContext::new(params, config)?;
        c.d_hat = self.d_hat;
        c.steps = self.steps;
        c.fallbacks = self.fallbacks;
        *self = c;
        Ok(())
    }

    /// One MPC step: the control for state `x`, given the previous control `uprev`.
    ///
    /// # Real-time
    /// Updates the QP bounds and warm start in place and runs at most `max_iter`
    /// active-set iterations of [`boxqp::BoxQp::solve`]; no allocation, no I/O.
    pub fn step(&mut self, x: &State, uprev: &Input) -> Result<Input, ErrorCode> {
        if x.iter().chain(uprev).any(|v| !v.is_finite()) {
            return Err(ErrorCode::NUMERICAL);
        }
        let lin = &self.lin;
        let c = &self.config;
        let n_h = self.qp.horizon;
        let dx = Vec6::from_fn(|i, _| x[i] - lin.x_ref[i]);

        // Offset-free: input disturbance from the one-step prediction error.
        if let Some(xp) = self.prev_x {
            if c.disturbance_gain > 0.0 {
                let dxp = Vec6::from_fn(|i, _| xp[i] - lin.x_ref[i]);
                let du = Vec2::from_fn(|j, _| uprev[j] + self.d_hat[j] - lin.u_eq[j]);
                let e = dx - (lin.a * dxp + lin.b * du);
                let step = lin.b_pinv * e;
                for j in 0..NU {
                    self.d_hat[j] = (self.d_hat[j] + c.disturbance_gain * step[j]).clamp(-0.5, 0.5);
                }
            }
        }
        self.prev_x = Some(*x);
        let u_ss: Input = [lin.u_eq[0] - self.d_hat[0], lin.u_eq[1] - self.d_hat[1]];

        let qp = &mut self.qp;
        let n = n_h * NU;
        for (row, g) in qp.f.chunks_exact(NX).zip(qp.g.iter_mut()) {
            *g = row.iter().zip(dx.iter()).map(|(a, b)| a * b).sum();
        }
        let lo = [c.u_min[0] - u_ss[0], c.u_min[1] - u_ss[1]];
        let hi = [c.u_max[0] - u_ss[0], c.u_max[1] - u_ss[1]];
        for (l, u) in qp
            .lower
            .chunks_exact_mut(NU)
            .zip(qp.upper.chunks_exact_mut(NU))
        {
            l.copy_from_slice(&lo);
            u.copy_from_slice(&hi);
        }
        // warm start: the last solution shifted by one stage (already in qp.z)
        let out = qp
            .solver
            .solve(&qp.g, &qp.lower, &qp.upper, &mut qp.z, c.max_iter, c.eps);
        self.last_iter = out.iterations;
        let du0 = if out.status != Status::BadData && qp.z.iter().all(|v| v.is_finite()) {
            let z = &qp.z;
            let mut dxk = dx;
            for k in 0..n_h {
                let du = Vec2::new(z[k * NU], z[k * NU + 1]);
                for j in 0..NU {
                    // feasible up to rounding
                    self.plan_u[k * NU + j] = (u_ss[j] + du[j]).clamp(c.u_min[j], c.u_max[j]);
                }
                let row = &mut self.plan_x[k * NX..(k + 1) * NX];
                if k == 0 {
                    row.copy_from_slice(x);
                } else {
                    for i in 0..NX {
                        row[i] = lin.x_ref[i] + dxk[i];
                    }
                }
                dxk = lin.a * dxk + lin.b * du;
            }
            let du0 = [z[0], z[1]];
            qp.solution.copy_from_slice(z);
            // warm start for the next step: shift by one stage, repeat the last
            qp.z.copy_within(NU..n, 0);
            self.have_plan = true;
            du0
        } else {
            self.fallbacks += 1;
            self.have_plan = false;
            qp.z.fill(0.0);
            let du = -(lin.k * dx);
            [du[0], du[1]]
        };
        self.steps += 1;
        let u = [
            (u_ss[0] + du0[0]).clamp(c.u_min[0], c.u_max[0]),
            (u_ss[1] + du0[1]).clamp(c.u_min[1], c.u_max[1]),
        ];
        if self.have_plan {
            self.plan_u[..NU].copy_from_slice(&u);
        }
        Ok(u)
    }

    /// Writes the plan of the last step (see [`embocon_sdk::StepDetails`]); returns the
    /// horizon.
    pub fn details(&self, d: StepDetails<'_>) -> Result<usize, ErrorCode> {
        if !self.have_plan {
            return Err(ErrorCode::NOT_AVAILABLE);
        }
        let n = self.qp.horizon;
        let rows = d.rows.min(n);
        if let Some(u) = d.u {
            u[..rows * NU].copy_from_slice(&self.plan_u[..rows * NU]);
        }
        if let Some(x) = d.x {
            x[..rows * NX].copy_from_slice(&self.plan_x[..rows * NX]);
        }
        if let Some(y) = d.y {
            for k in 0..rows {
                let xs = array::<NX>(&self.plan_x[k * NX..(k + 1) * NX]).expect("row of NX");
                y[k * NY..(k + 1) * NY].copy_from_slice(&crane_physics::outputs(&xs));
            }
        }
        Ok(n)
    }
}

/// The optimizer: the adopted model handle (counts, names, initial parameters).
pub struct CraneMpc {
    model: OwnedModel<CraneModel>,
}

impl CraneMpc {
    /// An optimizer around an adopted (or freshly boxed) crane model.
    pub fn with_model(model: OwnedModel<CraneModel>) -> Self {
        CraneMpc { model }
    }
}

impl Optimizer for CraneMpc {
    type Model = CraneModel;
    type Context = MpcContext;

    fn new(model: OwnedModel<CraneModel>) -> Result<Self, ErrorCode> {
        Ok(Self::with_model(model))
    }

    fn model(&self) -> &CraneModel {
        &self.model
    }

    fn parameter_count(&self) -> usize {
        N_OPT_PARAMS
    }

    fn init_context(&mut self) -> Result<MpcContext, ErrorCode> {
        MpcContext::new(self.model.params, MpcConfig::default())
    }

    fn clone_context(&mut self, source: &MpcContext) -> Result<MpcContext, ErrorCode> {
        source.try_clone()
    }

    fn set_model_parameters(
        &mut self,
        ctx: &mut MpcContext,
        p: &[f64],
        _p_flag: Option<&[i32]>,
    ) -> Result<(), ErrorCode> {
        let params = ctx.params.merged(p).map_err(ErrorCode::invalid_parameter)?;
        ctx.reconfigure(params, ctx.config)
    }

    fn set_parameters(&mut self, ctx: &mut MpcContext, optp: &[f64]) -> Result<(), ErrorCode> {
        let config = ctx
            .config
            .merged(optp)
            .map_err(ErrorCode::invalid_parameter)?;
        ctx.set_config(config)
    }

    fn step(
        &mut self,
        ctx: &mut MpcContext,
        xcur: &[f64],
        uprev: &[f64],
        ucur: &mut [f64],
    ) -> Result<(), ErrorCode> {
        let (Some(x), Some(u)) = (array::<NX>(xcur), array::<NU>(uprev)) else {
            return Err(ErrorCode::INVALID_ARGUMENT);
        };
        ucur.copy_from_slice(&ctx.step(&x, &u)?);
        Ok(())
    }

    fn step_details(&self, ctx: &MpcContext, d: StepDetails<'_>) -> Result<usize, ErrorCode> {
        ctx.details(d)
    }

    fn parameter_name(&self, index: usize) -> &str {
        PARAMETER_NAMES[index]
    }
}

impl embocon_sdk::ParameterDefaults for CraneMpc {
    fn parameter_defaults(&self, out: &mut [f64]) {
        out.copy_from_slice(&MpcConfig::default().to_array());
    }
}

embocon_sdk::export_optimizer!(CraneMpc);
// `getOptParameterDefaults` (EMBOCON_Extensions.h): a run file sets only what it changes.
embocon_sdk::export_optimizer_defaults!(CraneMpc);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_round_trip_and_reject_bad_values() {
        let c = MpcConfig::default();
        assert_eq!(MpcConfig::from_slice(&c.to_array()), Ok(c));
        for (i, bad) in [
            (0, 0.0),
            (0, 2.5),
            (4, 0.0),
            (11, 0.0),
            (14, -2.0),
            (17, 2.0),
            (19, 0.0),
        ] {
            let mut a = c.to_array();
            a[i] = bad;
            assert_eq!(MpcConfig::from_slice(&a), Err(i), "parameter {i} = {bad}");
        }
    }

    #[test]
    fn at_the_setpoint_it_holds_the_payload() {
        let params = CraneParams::default();
        let mut ctx = MpcContext::new(params, MpcConfig::default()).unwrap();
        let x = ctx.config().reference();
        let u = ctx.step(&x, &params.holding_input()).unwrap();
        let hold = params.holding_input();
        assert!(
            (u[0] - hold[0]).abs() < 1e-3 && (u[1] - hold[1]).abs() < 1e-3,
            "{u:?}"
        );
    }

    #[test]
    fn far_from_the_setpoint_the_inputs_saturate_within_bounds() {
        let params = CraneParams::default();
        let mut ctx = MpcContext::new(params, MpcConfig::default()).unwrap();
        let u = ctx.step(&rest(-3.0, 0.5), &params.holding_input()).unwrap();
        assert!((u[0] - U_MAX).abs() < 1e-6, "{u:?}");
        assert!(u[1] >= U_MIN && u[1] <= U_MAX);
        assert_eq!(ctx.fallbacks(), 0);
    }

    #[test]
    fn a_payload_the_winch_cannot_hold_is_still_accepted() {
        // m g / k_w = 9.81 > 1: the holding input is outside the bounds; the model is
        // linearised without saturation, so the controller is defined (and saturates).
        let params = CraneParams::from_slice(&[1.0; 8]).unwrap();
        let mut ctx = MpcContext::new(params, MpcConfig::default()).unwrap();
        let u = ctx.step(&rest(0.0, 1.0), &[0.0, 0.0]).unwrap();
        assert_eq!(u[1], U_MIN);
    }

    #[test]
    fn a_new_cart_setpoint_moves_the_reference_in_place_as_a_rebuild_would() {
        let params = CraneParams::default();
        let mut moved = MpcContext::new(params, MpcConfig::default()).unwrap();
        let h0 = moved.qp.solver.hessian().as_ptr();
        let mut c = MpcConfig::default();
        c.setpoint[0] = 0.5;
        moved.set_config(c).unwrap();
        let built = MpcContext::new(params, c).unwrap();
        assert_eq!(moved.config, built.config);
        let bits = |m: &[f64]| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let (l, r) = (&moved.lin, &built.lin);
        assert_eq!(bits(l.x_ref.as_slice()), bits(r.x_ref.as_slice()));
        for (a, b) in [
            (l.a.as_slice(), r.a.as_slice()),
            (l.p.as_slice(), r.p.as_slice()),
        ] {
            assert_eq!(bits(a), bits(b));
        }
        assert_eq!(bits(l.b.as_slice()), bits(r.b.as_slice()));
        assert_eq!(bits(l.k.as_slice()), bits(r.k.as_slice()));
        assert_eq!(bits(&moved.qp.f), bits(&built.qp.f));
        assert_eq!(
            bits(moved.qp.solver.hessian()),
            bits(built.qp.solver.hessian())
        );
        assert_eq!(moved.qp.solver.hessian().as_ptr(), h0, "the QP was kept");
        // Any other change rebuilds.
        c.setpoint[1] = 1.2;
        moved.set_config(c).unwrap();
        assert_eq!(moved.lin.x_ref[2], 1.2);
        let built = MpcContext::new(params, c).unwrap();
        assert_eq!(bits(moved.lin.a.as_slice()), bits(built.lin.a.as_slice()));
    }

    #[test]
    fn the_riccati_solution_is_stabilising() {
        let params = CraneParams::default();
        let lin = Linearisation::new(&params, &MpcConfig::default()).unwrap();
        let closed = lin.a - lin.b * lin.k;
        let eig = closed.complex_eigenvalues();
        assert!(eig.iter().all(|e| e.norm() < 1.0), "{eig:?}");
    }
}
