//! `libembocon_ekf.so`: an extended Kalman filter for **any** model library the executive
//! loads.
//!
//! Like `libembocon_nmpc.so`, it exports the `embocon_bind_model` extension
//! (`include/EMBOCON_Extensions.h`, outside the EMBOCON specification): right after
//! `createObserver` the executive hands it the model library's function table and the model
//! instance, and it builds everything from the model's counts and names then.
//!
//! # The filter
//!
//! `makeObsStep(u, y, xprev)` predicts over one sample period with the discretisation of the
//! NMPC (RK4 with `substeps` steps through `getDerivatives`, `F`), linearised by finite
//! differences, and corrects with the measurements:
//!
//! ```text
//! x⁻ = F(xprev, u)          A = ∂F/∂x (at xprev, u)       P⁻ = A P Aᵀ + Q
//! H = ∂h/∂x (at x⁻, u)      S = H P⁻ Hᵀ + R               K = P⁻ Hᵀ S⁻¹
//! x = x⁻ + K (y − h(x⁻, u)) P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ   (Joseph form)
//! ```
//!
//! with `Q = diag(q.<state>²)`, `R = diag(r.<output>²)` and `P` starting as
//! `diag(p0.<state>²)`: the parameters are standard deviations, per sample for `q`.
//!
//! # The input disturbance
//!
//! With a `qd.<input>` above 0 the filter state becomes `z = (x, d)`, one `d` per input: the
//! plant acts as if it received `u + d`, and `d` is a random walk with standard deviation
//! `qd.<input>` per sample, as `libcrane_ekf.so` estimates it. Then
//!
//! ```text
//! z⁻ = (F(xprev, u + d), d)      Φ = [[A, B], [0, I]]  (A, B = ∂F/∂x, ∂F/∂u at xprev, u + d)
//! P⁻ = Φ P Φᵀ + diag(q², qd²)    h = h(x⁻, u + d),  H = [∂h/∂x, ∂h/∂u]
//! ```
//!
//! and the correction above on `z`. `d` starts at 0 with the standard deviation
//! `p0d.<input>` (default NaN: `10 · qd.<input>`, the crane EKF's choice). `d` is internal:
//! `makeObsStep` returns the `nx` states, and the next step predicts from the executive's
//! `xprev` and the filter's own `d`. With every `qd` at 0 (the default) the filter is the
//! plain one above, operation for operation.
//!
//! # The measurement model
//!
//! `h(x, u)` is the model's `getOutputs` extension when it has one; otherwise each output
//! must name the state it measures, exactly or as `<state>_meas` (`cart_pos_meas` measures
//! `cart_pos`). A model with neither fails the binding, and so the setup, with one line naming
//! the outputs it cannot map.
//!
//! # Parameters
//!
//! `sample_time_s` (0.02), `substeps` (2), `fd` (0 forward differences, 1 central), then
//! `q.<state>` (1e-3), `r.<output>` (1e-2), `p0.<state>` (1), `qd.<input>` (0) and
//! `p0d.<input>` (NaN): `3 + 2 nx + ny + 2 nu` values, with defaults through
//! `getObsParameterDefaults`. A bad value is refused with one line naming
//! it and the code `-(100 + index)`. Setting the parameters before the first step resets
//! `P` (and `d`); afterwards the new `Q` and `R` apply from the next step, and switching the
//! disturbance on (a `qd` from all 0 to above 0) adds `d = 0` with `P`'s `d` block at
//! `p0d²`, switching it off drops `d`.
//!
//! `getObsStepDetails` gives one row: the estimate, `h` of it and the last input.
#![deny(missing_docs)]
#![deny(unsafe_code)]
// Numerical kernels read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use embocon_baselines::discrete::EvalError;
use embocon_baselines::measurement::Measurement;
use embocon_baselines::Discretizer;
use embocon_sdk::{BoundModel, BoundObserver, BoundPlugin, ErrorCode, StepDetails};

/// The largest `substeps`.
pub const MAX_SUBSTEPS: usize = 100;

/// The filter, bound to its model.
pub struct Ekf {
    model: BoundModel,
    measurement: Measurement,
    nx: usize,
    nu: usize,
    ny: usize,
    names: Vec<String>,
    defaults: Vec<f64>,
}

/// The observer context: parameters, estimate, covariance and buffers.
///
/// The filter state `z` has `n` values: the `nx` states, then with the input disturbance
/// the `nu` values of `d`. Every buffer is allocated for `nx + nu` at creation.
#[derive(Clone, Debug)]
pub struct Context {
    p: Vec<f64>,
    steps: u64,
    /// `nx`, or `nx + nu` with the input disturbance.
    n: usize,
    x: Vec<f64>,
    d: Vec<f64>,
    u: Vec<f64>,
    ud: Vec<f64>,
    cov: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    fz: Vec<f64>,
    grad: Vec<f64>,
    pp: Vec<f64>,
    tmp: Vec<f64>,
    hm: Vec<f64>,
    hx: Vec<f64>,
    hp: Vec<f64>,
    xh: Vec<f64>,
    s: Vec<f64>,
    kt: Vec<f64>,
    ikh: Vec<f64>,
    xp: Vec<f64>,
    disc: Discretizer,
}

impl Context {
    /// The covariance `P` after the last step, `n × n` row-major (see [`Context::dimension`]).
    pub fn covariance(&self) -> &[f64] {
        &self.cov[..self.n * self.n]
    }

    /// `n`: the filter's states, `nx`, or `nx + nu` with the input disturbance.
    pub fn dimension(&self) -> usize {
        self.n
    }

    /// The input-disturbance estimate `d` (`nu` values; zeros without the disturbance).
    pub fn disturbance(&self) -> &[f64] {
        &self.d
    }
}

/// `out = a b` for row-major `a` (m × k) and `b` (k × n).
///
/// # Real-time
/// Arithmetic on the slices given; no allocation, lock or I/O.
fn mul(a: &[f64], b: &[f64], out: &mut [f64], m: usize, k: usize, n: usize) {
    for i in 0..m {
        for j in 0..n {
            let mut v = 0.0;
            for l in 0..k {
                v += a[i * k + l] * b[l * n + j];
            }
            out[i * n + j] = v;
        }
    }
}

/// `out = a bᵀ` for row-major `a` (m × k) and `b` (n × k).
///
/// # Real-time
/// Arithmetic on the slices given; no allocation, lock or I/O.
fn mul_bt(a: &[f64], b: &[f64], out: &mut [f64], m: usize, k: usize, n: usize) {
    for i in 0..m {
        for j in 0..n {
            let mut v = 0.0;
            for l in 0..k {
                v += a[i * k + l] * b[j * k + l];
            }
            out[i * n + j] = v;
        }
    }
}

/// `S = L Lᵀ` in place (lower triangle); `false` at a non-positive pivot.
///
/// # Real-time
/// No allocation.
pub fn cholesky(s: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let mut d = s[j * m + j];
        for k in 0..j {
            d -= s[j * m + k] * s[j * m + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        s[j * m + j] = d;
        for i in j + 1..m {
            let mut v = s[i * m + j];
            for k in 0..j {
                v -= s[i * m + k] * s[j * m + k];
            }
            s[i * m + j] = v / d;
        }
    }
    true
}

impl Ekf {
    fn layout_q(&self) -> usize {
        3
    }
    fn layout_r(&self) -> usize {
        3 + self.nx
    }
    fn layout_p0(&self) -> usize {
        3 + self.nx + self.ny
    }
    fn layout_qd(&self) -> usize {
        3 + 2 * self.nx + self.ny
    }
    fn layout_p0d(&self) -> usize {
        self.layout_qd() + self.nu
    }

    /// The filter dimension the parameters `p` ask for: `nx + nu` when a `qd` is above 0.
    fn dimension(&self, p: &[f64]) -> usize {
        let qd = &p[self.layout_qd()..self.layout_p0d()];
        if qd.iter().any(|&v| v > 0.0) {
            self.nx + self.nu
        } else {
            self.nx
        }
    }

    fn validate(&self, p: &[f64]) -> Result<(), (usize, &'static str)> {
        if !(p[0] > 0.0 && p[0].is_finite()) {
            return Err((0, "must be positive and finite"));
        }
        if !(p[1].fract() == 0.0 && p[1] >= 1.0 && p[1] <= MAX_SUBSTEPS as f64) {
            return Err((1, "must be an integer in 1..=100"));
        }
        if p[2] != 0.0 && p[2] != 1.0 {
            return Err((2, "must be 0 (forward differences) or 1 (central)"));
        }
        for i in self.layout_q()..self.layout_r() {
            if !(p[i] >= 0.0 && p[i].is_finite()) {
                return Err((i, "must be a non-negative standard deviation"));
            }
        }
        for i in self.layout_r()..self.layout_qd() {
            if !(p[i] > 0.0 && p[i].is_finite()) {
                return Err((i, "must be a positive standard deviation"));
            }
        }
        for i in self.layout_qd()..self.layout_p0d() {
            if !(p[i] >= 0.0 && p[i].is_finite()) {
                return Err((
                    i,
                    "must be a non-negative standard deviation (0: no disturbance)",
                ));
            }
        }
        for i in self.layout_p0d()..p.len() {
            if !(p[i].is_nan() || (p[i] >= 0.0 && p[i].is_finite())) {
                return Err((
                    i,
                    "must be a non-negative standard deviation, or NaN for 10 · qd",
                ));
            }
        }
        Ok(())
    }

    /// The initial variance of `d_j`: `p0d²`, or `(10 qd)²` when `p0d` is NaN.
    fn disturbance_variance(&self, p: &[f64], j: usize) -> f64 {
        let sd = p[self.layout_p0d() + j];
        let sd = if sd.is_nan() {
            10.0 * p[self.layout_qd() + j]
        } else {
            sd
        };
        sd * sd
    }

    fn reset_covariance(&self, ctx: &mut Context) {
        let (nx, n) = (self.nx, ctx.n);
        ctx.cov.fill(0.0);
        ctx.d.fill(0.0);
        for i in 0..nx {
            let sd = ctx.p[self.layout_p0() + i];
            ctx.cov[i * n + i] = sd * sd;
        }
        for j in 0..n - nx {
            ctx.cov[(nx + j) * n + nx + j] = self.disturbance_variance(&ctx.p, j);
        }
    }

    /// A change of dimension after the first step: the states' block of `P` stays, `d`
    /// starts at 0 with its initial variance, or is dropped.
    fn change_dimension(&self, ctx: &mut Context, n: usize) {
        let (nx, was) = (self.nx, ctx.n);
        for i in 0..nx {
            for j in 0..nx {
                ctx.tmp[i * nx + j] = ctx.cov[i * was + j];
            }
        }
        ctx.n = n;
        ctx.cov.fill(0.0);
        ctx.d.fill(0.0);
        for i in 0..nx {
            for j in 0..nx {
                ctx.cov[i * n + j] = ctx.tmp[i * nx + j];
            }
        }
        for j in 0..n - nx {
            ctx.cov[(nx + j) * n + nx + j] = self.disturbance_variance(&ctx.p, j);
        }
    }

    /// `H = ∂h/∂z` (`ny × n`) at `(x⁻, u + d)` into `ctx.hm`, `h(x⁻, u + d)` into `ctx.hx`.
    ///
    /// # Real-time
    /// No allocation; `n + 1` calls of `getOutputs`, or none with outputs named after states.
    fn output_jacobian(&self, ctx: &mut Context) -> Result<(), ErrorCode> {
        let (nx, ny, n) = (self.nx, self.ny, ctx.n);
        let Context {
            xp, ud, hm, hx, xh, ..
        } = ctx;
        let xp = &mut xp[..nx];
        self.measurement.eval(&self.model, xp, ud, hx)?;
        match &self.measurement {
            Measurement::States(map) => {
                hm[..ny * n].fill(0.0);
                for (j, &i) in map.iter().enumerate() {
                    hm[j * n + i] = 1.0;
                }
            }
            Measurement::Function => {
                for c in 0..n {
                    // the states' columns, then (with d) the inputs'
                    let v = if c < nx { &mut xp[c] } else { &mut ud[c - nx] };
                    let z = *v;
                    let h = f64::EPSILON.sqrt() * z.abs().max(1.0);
                    *v = z + h;
                    let span = *v - z;
                    // xh holds ny values of h at the perturbed point
                    let r = self.measurement.eval(&self.model, xp, ud, &mut xh[..ny]);
                    if c < nx {
                        xp[c] = z;
                    } else {
                        ud[c - nx] = z;
                    }
                    r?;
                    for j in 0..ny {
                        hm[j * n + c] = (xh[j] - hx[j]) / span;
                    }
                }
            }
        }
        Ok(())
    }

    /// One predict–correct step on `z = (x, d)` (`d` only with the input disturbance).
    ///
    /// # Real-time
    /// No allocation: `nx + nu + 1` (or `2 (nx + nu) + 1`) RK4 integrations and
    /// `O(n³ + n² ny)`.
    fn filter(&self, ctx: &mut Context, y: &[f64], xprev: &[f64]) -> Result<(), ErrorCode> {
        let (nx, nu, ny, n) = (self.nx, self.nu, self.ny, ctx.n);
        let (dt, m, central) = (ctx.p[0], ctx.p[1] as usize, ctx.p[2] == 1.0);
        let with_d = n > nx;
        for j in 0..nu {
            ctx.ud[j] = if with_d {
                ctx.u[j] + ctx.d[j]
            } else {
                ctx.u[j]
            };
        }
        {
            let Context {
                disc,
                xp,
                ud,
                a,
                b,
                grad,
                ..
            } = ctx;
            disc.linearize(
                &self.model,
                xprev,
                ud,
                dt,
                m,
                central,
                &[],
                &mut xp[..nx],
                a,
                b,
                grad,
            )
            .map_err(ErrorCode::from)?;
        }
        // z⁻ = (F(xprev, u + d), d); Φ = [[A, B], [0, I]]
        ctx.xp[nx..n].copy_from_slice(&ctx.d[..n - nx]);
        if with_d {
            ctx.fz[..n * n].fill(0.0);
            for i in 0..nx {
                ctx.fz[i * n..i * n + nx].copy_from_slice(&ctx.a[i * nx..(i + 1) * nx]);
                ctx.fz[i * n + nx..(i + 1) * n].copy_from_slice(&ctx.b[i * nu..(i + 1) * nu]);
            }
            for j in nx..n {
                ctx.fz[j * n + j] = 1.0;
            }
        } else {
            ctx.fz[..n * n].copy_from_slice(&ctx.a);
        }
        // P⁻ = Φ P Φᵀ + Q
        mul(&ctx.fz, &ctx.cov, &mut ctx.tmp, n, n, n);
        mul_bt(&ctx.tmp, &ctx.fz, &mut ctx.pp, n, n, n);
        for i in 0..nx {
            let q = ctx.p[self.layout_q() + i];
            ctx.pp[i * n + i] += q * q;
        }
        for j in 0..n - nx {
            let q = ctx.p[self.layout_qd() + j];
            ctx.pp[(nx + j) * n + nx + j] += q * q;
        }
        self.output_jacobian(ctx)?;
        // HP = H P⁻ (ny × n); S = HP Hᵀ + R
        mul(&ctx.hm, &ctx.pp, &mut ctx.hp, ny, n, n);
        mul_bt(&ctx.hp, &ctx.hm, &mut ctx.s, ny, n, ny);
        for i in 0..ny {
            let r = ctx.p[self.layout_r() + i];
            ctx.s[i * ny + i] += r * r;
        }
        if !cholesky(&mut ctx.s, ny) {
            return Err(ErrorCode::NUMERICAL);
        }
        // Kᵀ = S⁻¹ H P⁻, column by column of HP
        ctx.kt[..ny * n].copy_from_slice(&ctx.hp[..ny * n]);
        for c in 0..n {
            for i in 0..ny {
                let mut v = ctx.kt[i * n + c];
                for k in 0..i {
                    v -= ctx.s[i * ny + k] * ctx.kt[k * n + c];
                }
                ctx.kt[i * n + c] = v / ctx.s[i * ny + i];
            }
            for i in (0..ny).rev() {
                let mut v = ctx.kt[i * n + c];
                for k in i + 1..ny {
                    v -= ctx.s[k * ny + i] * ctx.kt[k * n + c];
                }
                ctx.kt[i * n + c] = v / ctx.s[i * ny + i];
            }
        }
        // z = z⁻ + K (y − h)
        for i in 0..n {
            let mut v = ctx.xp[i];
            for j in 0..ny {
                v += ctx.kt[j * n + i] * (y[j] - ctx.hx[j]);
            }
            if i < nx {
                ctx.x[i] = v;
            } else {
                ctx.d[i - nx] = v;
            }
        }
        // Joseph form: P = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ
        for i in 0..n {
            for j in 0..n {
                let mut v = if i == j { 1.0 } else { 0.0 };
                for k in 0..ny {
                    v -= ctx.kt[k * n + i] * ctx.hm[k * n + j];
                }
                ctx.ikh[i * n + j] = v;
            }
        }
        mul(&ctx.ikh, &ctx.pp, &mut ctx.tmp, n, n, n);
        for i in 0..n {
            for j in 0..=i {
                let mut v = 0.0;
                for k in 0..n {
                    v += ctx.tmp[i * n + k] * ctx.ikh[j * n + k];
                }
                for k in 0..ny {
                    let r = ctx.p[self.layout_r() + k];
                    v += ctx.kt[k * n + i] * r * r * ctx.kt[k * n + j];
                }
                ctx.cov[i * n + j] = v;
                ctx.cov[j * n + i] = v;
            }
        }
        if ctx
            .x
            .iter()
            .chain(&ctx.d)
            .chain(&ctx.cov[..n * n])
            .any(|v| !v.is_finite())
        {
            return Err(ErrorCode::NUMERICAL);
        }
        Ok(())
    }
}

impl BoundPlugin for Ekf {
    type Context = Context;
    const NAME: &'static str = "libembocon_ekf.so";

    fn bind(model: BoundModel) -> Result<Self, String> {
        let d = model.dims();
        if d.states == 0 {
            return Err("the model has nx = 0 states; the EKF needs at least one".into());
        }
        if d.outputs == 0 {
            return Err("the model has ny = 0 outputs; the EKF needs at least one".into());
        }
        let mut alg = vec![0; d.states];
        model
            .state_types(&mut alg)
            .map_err(|e| format!("getStateType failed: {e}"))?;
        let algebraic: Vec<&str> = alg
            .iter()
            .zip(model.state_names())
            .filter(|(a, _)| **a != 0)
            .map(|(_, n)| n.as_str())
            .collect();
        if !algebraic.is_empty() {
            return Err(format!(
                "algebraic states are not supported: {}",
                algebraic.join(", ")
            ));
        }
        let measurement = Measurement::of(&model)?;
        let mut u0 = vec![0.0; d.inputs];
        if model.initial_inputs(&mut u0).is_err() || u0.iter().any(|v| !v.is_finite()) {
            u0.fill(0.0);
        }
        let mut x0 = vec![0.0; d.states];
        if model
            .initial_state(&u0, &vec![0.0; d.outputs], &mut x0)
            .is_err()
            || x0.iter().any(|v| !v.is_finite())
        {
            x0.fill(0.0);
        }
        Discretizer::new(d.states, d.inputs)
            .check(&model, &x0, &u0)
            .map_err(|e: EvalError| {
                format!("getDerivatives at the initial point (x0 = {x0:?}, u0 = {u0:?}) gives no finite derivatives: {e:?}")
            })?;
        let mut names = vec!["sample_time_s".to_string(), "substeps".into(), "fd".into()];
        let mut defaults = vec![0.02, 2.0, 0.0];
        for s in model.state_names() {
            names.push(format!("q.{s}"));
            defaults.push(1e-3);
        }
        for s in model.output_names() {
            names.push(format!("r.{s}"));
            defaults.push(1e-2);
        }
        for s in model.state_names() {
            names.push(format!("p0.{s}"));
            defaults.push(1.0);
        }
        for s in model.input_names() {
            names.push(format!("qd.{s}"));
            defaults.push(0.0);
        }
        for s in model.input_names() {
            names.push(format!("p0d.{s}"));
            defaults.push(f64::NAN);
        }
        Ok(Ekf {
            nx: d.states,
            nu: d.inputs,
            ny: d.outputs,
            model,
            measurement,
            names,
            defaults,
        })
    }

    fn model(&self) -> &BoundModel {
        &self.model
    }

    fn parameter_names(&self) -> &[String] {
        &self.names
    }

    fn parameter_defaults(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.defaults);
    }

    fn init_context(&mut self) -> Result<Context, ErrorCode> {
        let (nx, nu, ny) = (self.nx, self.nu, self.ny);
        let nz = nx + nu;
        let mut c = Context {
            n: self.dimension(&self.defaults),
            p: self.defaults.clone(),
            steps: 0,
            x: vec![0.0; nx],
            d: vec![0.0; nu],
            u: vec![0.0; nu],
            ud: vec![0.0; nu],
            cov: vec![0.0; nz * nz],
            a: vec![0.0; nx * nx],
            b: vec![0.0; nx * nu],
            fz: vec![0.0; nz * nz],
            grad: vec![0.0; nx + nu],
            pp: vec![0.0; nz * nz],
            tmp: vec![0.0; nz * nz],
            hm: vec![0.0; ny * nz],
            hx: vec![0.0; ny],
            hp: vec![0.0; ny * nz],
            xh: vec![0.0; ny.max(nx)],
            s: vec![0.0; ny * ny],
            kt: vec![0.0; ny * nz],
            ikh: vec![0.0; nz * nz],
            xp: vec![0.0; nz],
            disc: Discretizer::new(nx, nu),
        };
        self.reset_covariance(&mut c);
        Ok(c)
    }

    fn clone_context(&mut self, source: &Context) -> Result<Context, ErrorCode> {
        Ok(source.clone())
    }

    fn set_model_parameters(&mut self, _ctx: &mut Context, p: &[f64]) -> Result<(), ErrorCode> {
        self.model.set_parameters(p)
    }

    fn set_parameters(&mut self, ctx: &mut Context, p: &[f64]) -> Result<(), ErrorCode> {
        if let Err((i, why)) = self.validate(p) {
            eprintln!(
                "libembocon_ekf.so: setObsParameter: {} = {}: {why}",
                self.names[i], p[i]
            );
            return Err(ErrorCode::invalid_parameter(i));
        }
        ctx.p.copy_from_slice(p);
        let n = self.dimension(p);
        if ctx.steps == 0 {
            ctx.n = n;
            self.reset_covariance(ctx);
        } else if n != ctx.n {
            self.change_dimension(ctx, n);
        }
        Ok(())
    }

    fn step_details(&self, ctx: &Context, d: StepDetails<'_>) -> Result<usize, ErrorCode> {
        if ctx.steps == 0 {
            return Err(ErrorCode::NOT_AVAILABLE);
        }
        if d.rows > 0 {
            if let Some(u) = d.u {
                u[..self.nu].copy_from_slice(&ctx.u);
            }
            if let Some(x) = d.x {
                x[..self.nx].copy_from_slice(&ctx.x);
            }
            if let Some(y) = d.y {
                self.measurement
                    .eval(&self.model, &ctx.x, &ctx.u, &mut y[..self.ny])?;
            }
        }
        Ok(1)
    }
}

impl BoundObserver for Ekf {
    fn step(
        &mut self,
        ctx: &mut Context,
        u: &[f64],
        y: &[f64],
        xprev: &[f64],
        x: &mut [f64],
    ) -> Result<(), ErrorCode> {
        if u.iter().chain(y).chain(xprev).any(|v| !v.is_finite()) {
            return Err(ErrorCode::NUMERICAL);
        }
        ctx.u.copy_from_slice(u);
        self.filter(ctx, y, xprev)?;
        x.copy_from_slice(&ctx.x);
        ctx.steps += 1;
        Ok(())
    }
}

embocon_sdk::export_bound_observer!(Ekf);
