//! `libembocon_nmpc.so`: a nonlinear MPC for **any** model library the executive loads.
//!
//! The optimizer exports the `embocon_bind_model` extension (`include/EMBOCON_Extensions.h`,
//! outside the EMBOCON specification): right after `createOptimizer`, the executive hands
//! it the model library's function table and the model instance. At that moment it reads
//! the model's counts and names, checks the model (at least one state and one input, no
//! algebraic states, finite derivatives at the initial point) and builds every buffer.
//! Without a host that binds it, every call after `createOptimizer` fails, after one line
//! on stderr that names the extension.
//!
//! # Formulation
//!
//! Multiple shooting over `N = horizon` intervals of `T = sample_time_s`. Each interval is
//! integrated by RK4 with `substeps` steps through the model's `getDerivatives`:
//! `x_{k+1} = F(x_k, u_k)`; the model's objective `L` (the value `getDerivatives` returns)
//! is integrated alongside, `l(x_k, u_k) = ∫ L dt` over the interval. The problem solved at
//! each sample, with `x_0` the estimate and `u_{-1}` the previous input:
//!
//! ```text
//! min  Σ_{k=0}^{N-1} [ Σ_i q.i (x_k,i − xref.i)² + Σ_j r.j (u_k,j + d_j − uref.j)² + Σ_j rd.j (u_k,j − u_{k−1},j)² ]
//!      + Σ_i qf.i (x_N,i − xref.i)² + w_objective · Σ_{k=0}^{N-1} l(x_k, u_k + d)
//!      + w_soft · Σ_{k=1}^{N} Σ_i (s⁻_k,i + s⁺_k,i)
//! s.t. x_{k+1} = F(x_k, u_k + d),  umin.j ≤ u_k,j ≤ umax.j,
//!      xmin.i − s⁻_k,i ≤ x_k,i ≤ xmax.i + s⁺_k,i,  s ≥ 0
//! ```
//!
//! `qf.<state>` is NaN by default, which means "equal to `q.<state>`"; with `terminal = 1`
//! the terminal term is `(x_N − xref)ᵀ P (x_N − xref)` instead, `P` the Riccati solution of
//! [`terminal`]. A state bound that
//! is not finite (the defaults ±inf, or NaN) is absent. `d` is the input-disturbance
//! estimate of [`disturbance`], zero unless `dist_gain > 0`.
//!
//! # Solver
//!
//! A real-time iteration (one Gauss–Newton SQP step per sample, as ACADO's RTI): the
//! dynamics are linearised along the current trajectory, `A_k = ∂F/∂x`, `B_k = ∂F/∂u` by
//! finite differences of `F` (forward, or central with `fd = 1`), the QP in the input
//! increments is condensed (`δx_k = S_k δU + e_k`), and solved by the allocation-free
//! box-QP solver of the crane MPC; with a finite state bound, the soft bounds are linear
//! in `δU` and the QP is solved by the interior-point method of [`softqp`]. The least-squares terms enter with their Gauss–Newton
//! Hessian; the model's objective enters with its gradient only. The trajectory is updated
//! by the full step and shifted by one interval for the next sample (the last input is
//! repeated, the last state extended by `F`). `max_sqp_iter > 1` repeats the SQP step.
//!
//! # Parameters
//!
//! By name, derived from the model's names at binding (the intrinsic parameter count is
//! `9 + 5 nx + 5 nu`): `horizon`, `sample_time_s`, `substeps`, `max_sqp_iter`,
//! `w_objective`, `fd`, `w_soft`, `dist_gain`, `terminal`, then `q.<state>`, `qf.<state>`,
//! `xref.<state>`, `xmin.<state>`, `xmax.<state>`, `r.<input>`,
//! `rd.<input>`, `uref.<input>`, `umin.<input>`, `umax.<input>`. The library exports
//! `getOptParameterDefaults`, so a run file sets only what it changes. A bad value is
//! refused with one line naming the parameter and its value, and the code
//! `-(100 + index)`. A change of weights, references or bounds applies in place and
//! allocates nothing; a change of `horizon` rebuilds the buffers before the first step and
//! is refused (code `-100`) after it.
#![deny(missing_docs)]
#![deny(unsafe_code)]
// Numerical kernels read best with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod disturbance;
pub mod softqp;
pub mod terminal;

use disturbance::{model_input, Disturbance};
use embocon_baselines::boxqp::{BoxQp, Status};
use embocon_baselines::measurement::Measurement;
use embocon_baselines::Discretizer;
use embocon_sdk::{BoundModel, BoundOptimizer, BoundPlugin, ErrorCode, StepDetails};
use softqp::SoftQp;
use terminal::Riccati;

/// The largest `horizon`.
pub const MAX_HORIZON: usize = 200;
/// The largest `substeps`.
pub const MAX_SUBSTEPS: usize = 100;
/// The largest `max_sqp_iter`.
pub const MAX_SQP_ITER: usize = 20;
/// Active-set iterations of one QP solve, at most.
const QP_MAX_ITER: u32 = 500;

/// Interior-point iterations of one soft-constrained QP solve, at most.
const SOFT_QP_MAX_ITER: u32 = 60;
/// The default of `w_soft`.
pub const DEFAULT_W_SOFT: f64 = 1e4;

const FIXED: [&str; 9] = [
    "horizon",
    "sample_time_s",
    "substeps",
    "max_sqp_iter",
    "w_objective",
    "fd",
    "w_soft",
    "dist_gain",
    "terminal",
];
const FIXED_DEFAULTS: [f64; 9] = [20.0, 0.02, 2.0, 1.0, 0.0, 0.0, DEFAULT_W_SOFT, 0.0, 0.0];
/// Where `w_soft` and `dist_gain` are in the parameter vector.
const W_SOFT: usize = 6;
const DIST_GAIN: usize = 7;
/// Where `terminal` is: 0 the diagonal `qf`, 1 the Riccati solution ([`terminal`]).
const TERMINAL: usize = 8;

/// Where each group of parameters starts in the intrinsic parameter vector.
#[derive(Clone, Copy, Debug)]
struct Layout {
    nx: usize,
    nu: usize,
}

impl Layout {
    fn q(self) -> usize {
        FIXED.len()
    }
    fn qf(self) -> usize {
        self.q() + self.nx
    }
    fn xref(self) -> usize {
        self.qf() + self.nx
    }
    fn xmin(self) -> usize {
        self.xref() + self.nx
    }
    fn xmax(self) -> usize {
        self.xmin() + self.nx
    }
    fn r(self) -> usize {
        self.xmax() + self.nx
    }
    fn rd(self) -> usize {
        self.r() + self.nu
    }
    fn uref(self) -> usize {
        self.rd() + self.nu
    }
    fn umin(self) -> usize {
        self.uref() + self.nu
    }
    fn umax(self) -> usize {
        self.umin() + self.nu
    }
    fn len(self) -> usize {
        self.umax() + self.nu
    }
}

/// The optimizer, bound to its model.
pub struct Nmpc {
    model: BoundModel,
    layout: Layout,
    names: Vec<String>,
    defaults: Vec<f64>,
    measurement: Option<Measurement>,
}

/// Buffers for one horizon.
#[derive(Clone, Debug)]
struct Workspace {
    n: usize,
    /// Trajectory `x_0..x_N`, `(N+1) nx`.
    xs: Vec<f64>,
    /// Inputs `u_0..u_{N-1}`, `N nu`.
    us: Vec<f64>,
    /// The trajectory the last step predicted (before the shift).
    pred_x: Vec<f64>,
    pred_u: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    /// Defects `F(x_k, u_k) − x_{k+1}`.
    d: Vec<f64>,
    /// Gradients of `l` at the nodes, `N (nx + nu)`.
    gl: Vec<f64>,
    fk: Vec<f64>,
    /// Condensing: `S_k`, `(N+1) × nx × N nu`; `e_k`, `(N+1) nx`.
    s: Vec<f64>,
    e: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    z: Vec<f64>,
    qp: BoxQp,
    /// The soft state bounds of stages `1..=N`, relative to the trajectory: `N nx` each.
    cl: Vec<f64>,
    cu: Vec<f64>,
    soft: SoftQp,
    /// The model's input `u_k + d` and its upper bound `umax + d`.
    v: Vec<f64>,
    vmax: Vec<f64>,
    /// The terminal weight's products `P S_N` (`nx × N nu`) and `P r_N`.
    ps: Vec<f64>,
    prn: Vec<f64>,
    disc: Discretizer,
}

impl Workspace {
    fn new(n: usize, nx: usize, nu: usize) -> Self {
        let nz = n * nu;
        let mut eye = vec![0.0; nz * nz];
        for i in 0..nz {
            eye[i * nz + i] = 1.0;
        }
        Workspace {
            n,
            xs: vec![0.0; (n + 1) * nx],
            us: vec![0.0; nz],
            pred_x: vec![0.0; (n + 1) * nx],
            pred_u: vec![0.0; nz],
            a: vec![0.0; n * nx * nx],
            b: vec![0.0; n * nx * nu],
            d: vec![0.0; n * nx],
            gl: vec![0.0; n * (nx + nu)],
            fk: vec![0.0; nx],
            s: vec![0.0; (n + 1) * nx * nz],
            e: vec![0.0; (n + 1) * nx],
            h: vec![0.0; nz * nz],
            g: vec![0.0; nz],
            lo: vec![0.0; nz],
            hi: vec![0.0; nz],
            z: vec![0.0; nz],
            qp: BoxQp::new(&eye, nz).expect("the identity is positive definite"),
            cl: vec![0.0; n * nx],
            cu: vec![0.0; n * nx],
            soft: SoftQp::new(nz, n * nx),
            v: vec![0.0; nu],
            vmax: vec![0.0; nu],
            ps: vec![0.0; nx * nz],
            prn: vec![0.0; nx],
            disc: Discretizer::new(nx, nu),
        }
    }
}

/// The optimizer context: parameter values, the warm-start trajectory and the buffers.
#[derive(Clone, Debug)]
pub struct Context {
    p: Vec<f64>,
    /// Model parameters as last set (the model itself holds them).
    steps: u64,
    ws: Workspace,
    dist: Disturbance,
    riccati: Riccati,
}

/// The first element of `v` that is not an integer in `lo..=hi`.
fn integer(v: f64, lo: usize, hi: usize) -> Option<usize> {
    (v.fract() == 0.0 && v >= lo as f64 && v <= hi as f64).then_some(v as usize)
}

impl Nmpc {
    /// Checks `p` (the whole intrinsic vector); `Err((index, why))`.
    fn validate(&self, p: &[f64]) -> Result<(), (usize, String)> {
        let l = self.layout;
        let bad = |i: usize, why: &str| Err((i, why.to_string()));
        if integer(p[0], 1, MAX_HORIZON).is_none() {
            return bad(0, &format!("must be an integer in 1..={MAX_HORIZON}"));
        }
        if !(p[1] > 0.0 && p[1].is_finite()) {
            return bad(1, "must be positive and finite");
        }
        if integer(p[2], 1, MAX_SUBSTEPS).is_none() {
            return bad(2, &format!("must be an integer in 1..={MAX_SUBSTEPS}"));
        }
        if integer(p[3], 1, MAX_SQP_ITER).is_none() {
            return bad(3, &format!("must be an integer in 1..={MAX_SQP_ITER}"));
        }
        if !(p[4] >= 0.0 && p[4].is_finite()) {
            return bad(4, "must be a non-negative weight");
        }
        if p[5] != 0.0 && p[5] != 1.0 {
            return bad(5, "must be 0 (forward differences) or 1 (central)");
        }
        if !(p[W_SOFT] > 0.0 && p[W_SOFT].is_finite()) {
            return bad(W_SOFT, "must be a positive finite weight");
        }
        if !(0.0..=1.0).contains(&p[DIST_GAIN]) {
            return bad(DIST_GAIN, "must be in [0, 1]");
        }
        if p[TERMINAL] != 0.0 && p[TERMINAL] != 1.0 {
            return bad(
                TERMINAL,
                "must be 0 (the weights qf) or 1 (the Riccati solution)",
            );
        }
        for i in l.q()..l.xref() {
            let ok = (i >= l.qf() && p[i].is_nan()) || (p[i] >= 0.0 && p[i].is_finite());
            if !ok {
                return bad(i, "must be a non-negative weight");
            }
        }
        for i in (l.xref()..l.xmin()).chain(l.uref()..l.umin()) {
            if !p[i].is_finite() {
                return bad(i, "must be finite");
            }
        }
        for i in l.r()..l.uref() {
            if !(p[i] >= 0.0 && p[i].is_finite()) {
                return bad(i, "must be a non-negative weight");
            }
        }
        for i in 0..l.nx {
            // not finite: no bound
            let (lo, hi) = (p[l.xmin() + i], p[l.xmax() + i]);
            if lo.is_finite() && hi.is_finite() && lo > hi {
                return bad(
                    l.xmin() + i,
                    &format!("is above {} = {hi}", self.names[l.xmax() + i]),
                );
            }
        }
        for j in 0..l.nu {
            let (lo, hi) = (p[l.umin() + j], p[l.umax() + j]);
            if lo.is_nan() || lo == f64::INFINITY {
                return bad(l.umin() + j, "must be a number below +inf");
            }
            if hi.is_nan() || hi == f64::NEG_INFINITY {
                return bad(l.umax() + j, "must be a number above -inf");
            }
            if lo > hi {
                return bad(
                    l.umin() + j,
                    &format!("is above {} = {hi}", self.names[l.umax() + j]),
                );
            }
        }
        Ok(())
    }

    /// Sets `p` into `ctx` after checking it; prints the one-line reason on refusal.
    fn apply(&self, ctx: &mut Context, p: &[f64]) -> Result<(), ErrorCode> {
        if let Err((i, why)) = self.validate(p) {
            eprintln!(
                "libembocon_nmpc.so: setOptParameter: {} = {}: {why}",
                self.names[i], p[i]
            );
            return Err(ErrorCode::invalid_parameter(i));
        }
        let n = p[0] as usize;
        if n != ctx.ws.n {
            if ctx.steps > 0 {
                eprintln!(
                    "libembocon_nmpc.so: setOptParameter: horizon = {}: the horizon cannot change after the first step (it is {})",
                    p[0], ctx.ws.n
                );
                return Err(ErrorCode::invalid_parameter(0));
            }
            ctx.ws = Workspace::new(n, self.layout.nx, self.layout.nu);
        }
        ctx.p.copy_from_slice(p);
        ctx.riccati.invalidate();
        Ok(())
    }

    /// Forward simulation of the inputs in `ws.us` (plus the disturbance `d`) from `x0`
    /// into `ws.xs`.
    ///
    /// # Real-time
    /// No allocation; `N` RK4 integrations (the first step only).
    fn simulate(
        &self,
        p: &[f64],
        ws: &mut Workspace,
        x0: &[f64],
        d: &[f64],
    ) -> Result<(), ErrorCode> {
        let l = self.layout;
        let (nx, nu, n) = (l.nx, l.nu, ws.n);
        let (dt, m) = (p[1], p[2] as usize);
        ws.xs[..nx].copy_from_slice(x0);
        for k in 0..n {
            let (done, rest) = ws.xs.split_at_mut((k + 1) * nx);
            for j in 0..nu {
                ws.v[j] = model_input(ws.us[k * nu + j], d[j], p[l.umin() + j], p[l.umax() + j]);
            }
            ws.disc
                .step(&self.model, &done[k * nx..], &ws.v, dt, m, &mut rest[..nx])?;
        }
        Ok(())
    }

    /// One Gauss–Newton SQP step on `ws` for the estimate `x0`, the previous input and
    /// the input disturbance `d`; `terminal` is the full terminal weight `P` (`nx × nx`),
    /// or `None` for the diagonal `qf`.
    ///
    /// # Real-time
    /// No allocation: `N (nx + nu + 1)` (forward) or `N (2 (nx + nu) + 1)` (central)
    /// RK4 integrations, the condensing (`O(N² nx² nu)`), one box-QP solve, or, with a
    /// finite state bound, one interior-point solve ([`softqp`]).
    fn sqp_step(
        &self,
        p: &[f64],
        ws: &mut Workspace,
        x0: &[f64],
        uprev: &[f64],
        d: &[f64],
        terminal: Option<&[f64]>,
    ) -> Result<(), ErrorCode> {
        let l = self.layout;
        let (nx, nu, n) = (l.nx, l.nu, ws.n);
        let nz = n * nu;
        let (dt, m, central, w_obj) = (p[1], p[2] as usize, p[5] == 1.0, p[4]);
        for j in 0..nu {
            ws.vmax[j] = p[l.umax() + j];
        }
        // 1. linearise along the trajectory (the model's input is u + d)
        for k in 0..n {
            for j in 0..nu {
                ws.v[j] = model_input(ws.us[k * nu + j], d[j], p[l.umin() + j], p[l.umax() + j]);
            }
            let xk = &ws.xs[k * nx..(k + 1) * nx];
            ws.disc.linearize(
                &self.model,
                xk,
                &ws.v,
                dt,
                m,
                central,
                &ws.vmax,
                &mut ws.fk,
                &mut ws.a[k * nx * nx..(k + 1) * nx * nx],
                &mut ws.b[k * nx * nu..(k + 1) * nx * nu],
                &mut ws.gl[k * (nx + nu)..(k + 1) * (nx + nu)],
            )?;
            for i in 0..nx {
                ws.d[k * nx + i] = ws.fk[i] - ws.xs[(k + 1) * nx + i];
            }
        }
        // 2. condense: δx_k = S_k δU + e_k
        let sk = nx * nz;
        ws.s[..sk].fill(0.0);
        for i in 0..nx {
            ws.e[i] = x0[i] - ws.xs[i];
        }
        for k in 0..n {
            let a = &ws.a[k * nx * nx..(k + 1) * nx * nx];
            let b = &ws.b[k * nx * nu..(k + 1) * nx * nu];
            let (prev, next) = ws.s.split_at_mut((k + 1) * sk);
            let (sp, sn) = (&prev[k * sk..], &mut next[..sk]);
            let cols = k * nu;
            for i in 0..nx {
                for c in 0..cols {
                    let mut v = 0.0;
                    for r in 0..nx {
                        v += a[i * nx + r] * sp[r * nz + c];
                    }
                    sn[i * nz + c] = v;
                }
                for j in 0..nu {
                    sn[i * nz + cols + j] = b[i * nu + j];
                }
                for c in cols + nu..nz {
                    sn[i * nz + c] = 0.0;
                }
            }
            for i in 0..nx {
                let mut v = ws.d[k * nx + i];
                for r in 0..nx {
                    v += a[i * nx + r] * ws.e[k * nx + r];
                }
                ws.e[(k + 1) * nx + i] = v;
            }
        }
        // 3. the QP: ½ δU' H δU + g' δU
        ws.h.fill(0.0);
        ws.g.fill(0.0);
        for k in 1..=n {
            if k == n && terminal.is_some() {
                break;
            }
            let cols = k * nu;
            let sk_ = &ws.s[k * sk..(k + 1) * sk];
            for i in 0..nx {
                let mut w = p[l.q() + i];
                if k == n && !p[l.qf() + i].is_nan() {
                    w = p[l.qf() + i];
                }
                if w == 0.0 {
                    continue;
                }
                let row = &sk_[i * nz..i * nz + cols];
                let r0 = ws.xs[k * nx + i] + ws.e[k * nx + i] - p[l.xref() + i];
                for a in 0..cols {
                    let wa = w * row[a];
                    if wa == 0.0 {
                        continue;
                    }
                    for b in 0..cols {
                        ws.h[a * nz + b] += wa * row[b];
                    }
                    ws.g[a] += wa * r0;
                }
            }
        }
        if let Some(pt) = terminal {
            // ½ (S_N δU + r_N)ᵀ P (S_N δU + r_N), r_N = x̄_N + e_N − xref
            let sn = &ws.s[n * sk..(n + 1) * sk];
            for i in 0..nx {
                ws.prn[i] = 0.0;
                for c in 0..nz {
                    ws.ps[i * nz + c] = 0.0;
                }
                for r in 0..nx {
                    let w = pt[i * nx + r];
                    ws.prn[i] += w * (ws.xs[n * nx + r] + ws.e[n * nx + r] - p[l.xref() + r]);
                    for c in 0..nz {
                        ws.ps[i * nz + c] += w * sn[r * nz + c];
                    }
                }
            }
            for a in 0..nz {
                for i in 0..nx {
                    let sa = sn[i * nz + a];
                    if sa == 0.0 {
                        continue;
                    }
                    for b in 0..nz {
                        ws.h[a * nz + b] += sa * ws.ps[i * nz + b];
                    }
                    ws.g[a] += sa * ws.prn[i];
                }
            }
        }
        for k in 0..n {
            for j in 0..nu {
                let idx = k * nu + j;
                let (r, rd) = (p[l.r() + j], p[l.rd() + j]);
                ws.h[idx * nz + idx] += r + rd;
                ws.g[idx] += r * (ws.us[idx] + d[j] - p[l.uref() + j]);
                let prev = if k == 0 { uprev[j] } else { ws.us[idx - nu] };
                let diff = ws.us[idx] - prev;
                ws.g[idx] += rd * diff;
                if k > 0 {
                    let ip = idx - nu;
                    ws.h[ip * nz + ip] += rd;
                    ws.h[idx * nz + ip] -= rd;
                    ws.h[ip * nz + idx] -= rd;
                    ws.g[ip] -= rd * diff;
                }
            }
        }
        if w_obj > 0.0 {
            // the model's objective: its gradient only (½ of the cost's weight, as the
            // least-squares terms enter with ½)
            for k in 0..n {
                let gk = &ws.gl[k * (nx + nu)..(k + 1) * (nx + nu)];
                let sk_ = &ws.s[k * sk..(k + 1) * sk];
                for a in 0..k * nu {
                    let mut v = 0.0;
                    for i in 0..nx {
                        v += gk[i] * sk_[i * nz + a];
                    }
                    ws.g[a] += 0.5 * w_obj * v;
                }
                for j in 0..nu {
                    ws.g[k * nu + j] += 0.5 * w_obj * gk[nx + j];
                }
            }
        }
        for k in 0..n {
            for j in 0..nu {
                let idx = k * nu + j;
                ws.lo[idx] = p[l.umin() + j] - ws.us[idx];
                ws.hi[idx] = p[l.umax() + j] - ws.us[idx];
            }
        }
        ws.z.fill(0.0);
        let bounded = p[l.xmin()..l.r()].iter().any(|v| v.is_finite());
        if bounded {
            soft_solve(p, l, ws)?;
        } else {
            let big = 1e30;
            for i in 0..nz {
                ws.lo[i] = ws.lo[i].max(-big);
                ws.hi[i] = ws.hi[i].min(big);
            }
            if ws.qp.set_hessian(&ws.h).is_err() {
                return Err(ErrorCode::NUMERICAL);
            }
            let out = ws
                .qp
                .solve(&ws.g, &ws.lo, &ws.hi, &mut ws.z, QP_MAX_ITER, 1e-10);
            if out.status == Status::BadData {
                return Err(ErrorCode::NUMERICAL);
            }
        }
        // 4. the full step
        for i in 0..nz {
            ws.us[i] += ws.z[i];
        }
        for k in 0..=n {
            let sk_ = &ws.s[k * sk..(k + 1) * sk];
            for i in 0..nx {
                let mut v = ws.e[k * nx + i];
                for c in 0..k * nu {
                    v += sk_[i * nz + c] * ws.z[c];
                }
                ws.xs[k * nx + i] += v;
            }
        }
        Ok(())
    }
}

/// The QP with the soft state bounds of stages `1..=N`: `xmin ≤ x̄_k + S_k δU + e_k ≤ xmax`,
/// softened with `½ w_soft` per unit (the QP's objective is half the cost), by the
/// interior-point method of [`softqp`]; `ws.z` gets the solution, clipped into the input
/// bounds (an interior point is feasible up to the tolerance).
///
/// # Real-time
/// No allocation; one [`SoftQp::solve`].
fn soft_solve(p: &[f64], l: Layout, ws: &mut Workspace) -> Result<(), ErrorCode> {
    let (nx, n) = (l.nx, ws.n);
    let nz = n * l.nu;
    for k in 1..=n {
        for i in 0..nx {
            let r = (k - 1) * nx + i;
            let at = ws.xs[k * nx + i] + ws.e[k * nx + i];
            ws.cl[r] = p[l.xmin() + i] - at;
            ws.cu[r] = p[l.xmax() + i] - at;
        }
    }
    let problem = softqp::Problem {
        h: &ws.h,
        g: &ws.g,
        lo: &ws.lo,
        hi: &ws.hi,
        c: &ws.s[nx * nz..],
        cl: &ws.cl,
        cu: &ws.cu,
        w: 0.5 * p[W_SOFT],
    };
    let out = ws.soft.solve(&problem, &mut ws.z, SOFT_QP_MAX_ITER, 1e-10);
    match out.status {
        softqp::Status::Optimal | softqp::Status::MaxIterations => {}
        softqp::Status::BadData | softqp::Status::Numerical => return Err(ErrorCode::NUMERICAL),
    }
    for i in 0..nz {
        ws.z[i] = ws.z[i].clamp(ws.lo[i], ws.hi[i]);
    }
    Ok(())
}

impl BoundPlugin for Nmpc {
    type Context = Context;
    const NAME: &'static str = "libembocon_nmpc.so";

    fn bind(model: BoundModel) -> Result<Self, String> {
        let d = model.dims();
        if d.states == 0 || d.inputs == 0 {
            return Err(format!(
                "the model has nx = {} states and nu = {} inputs; the NMPC needs at least one of each",
                d.states, d.inputs
            ));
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
        let mut disc = Discretizer::new(d.states, d.inputs);
        disc.check(&model, &x0, &u0).map_err(|e| {
            format!("getDerivatives at the initial point (x0 = {x0:?}, u0 = {u0:?}) gives no finite derivatives: {e:?}")
        })?;
        let layout = Layout {
            nx: d.states,
            nu: d.inputs,
        };
        let mut names: Vec<String> = FIXED.iter().map(|s| s.to_string()).collect();
        let mut defaults = FIXED_DEFAULTS.to_vec();
        for (prefix, v) in [
            ("q", 1.0),
            ("qf", f64::NAN),
            ("xref", 0.0),
            ("xmin", f64::NEG_INFINITY),
            ("xmax", f64::INFINITY),
        ] {
            for s in model.state_names() {
                names.push(format!("{prefix}.{s}"));
                defaults.push(v);
            }
        }
        for (prefix, v) in [
            ("r", 1.0),
            ("rd", 0.0),
            ("uref", 0.0),
            ("umin", f64::NEG_INFINITY),
            ("umax", f64::INFINITY),
        ] {
            for s in model.input_names() {
                names.push(format!("{prefix}.{s}"));
                defaults.push(v);
            }
        }
        debug_assert_eq!(names.len(), layout.len());
        let measurement = Measurement::of(&model).ok();
        Ok(Nmpc {
            model,
            layout,
            names,
            defaults,
            measurement,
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
        let n = self.defaults[0] as usize;
        Ok(Context {
            p: self.defaults.clone(),
            steps: 0,
            ws: Workspace::new(n, self.layout.nx, self.layout.nu),
            dist: Disturbance::new(self.layout.nx, self.layout.nu),
            riccati: Riccati::new(self.layout.nx, self.layout.nu),
        })
    }

    fn clone_context(&mut self, source: &Context) -> Result<Context, ErrorCode> {
        Ok(source.clone())
    }

    fn set_model_parameters(&mut self, ctx: &mut Context, p: &[f64]) -> Result<(), ErrorCode> {
        ctx.riccati.invalidate();
        self.model.set_parameters(p)
    }

    fn set_parameters(&mut self, ctx: &mut Context, p: &[f64]) -> Result<(), ErrorCode> {
        self.apply(ctx, p)
    }

    fn step_details(&self, ctx: &Context, d: StepDetails<'_>) -> Result<usize, ErrorCode> {
        let l = self.layout;
        let (nx, nu, n) = (l.nx, l.nu, ctx.ws.n);
        let ny = self.model.dims().outputs;
        if ctx.steps == 0 {
            return Err(ErrorCode::NOT_AVAILABLE);
        }
        let rows = d.rows.min(n);
        let ws = &ctx.ws;
        if let Some(u) = d.u {
            u[..rows * nu].copy_from_slice(&ws.pred_u[..rows * nu]);
        }
        if let Some(x) = d.x {
            x[..rows * nx].copy_from_slice(&ws.pred_x[..rows * nx]);
        }
        if let Some(y) = d.y {
            for k in 0..rows {
                let yk = &mut y[k * ny..(k + 1) * ny];
                let (xk, uk) = (
                    &ws.pred_x[k * nx..(k + 1) * nx],
                    &ws.pred_u[k * nu..(k + 1) * nu],
                );
                match &self.measurement {
                    Some(m) if m.eval(&self.model, xk, uk, yk).is_ok() => {}
                    _ => yk.fill(f64::NAN),
                }
            }
        }
        Ok(n)
    }
}

impl BoundOptimizer for Nmpc {
    fn step(
        &mut self,
        ctx: &mut Context,
        x: &[f64],
        uprev: &[f64],
        u: &mut [f64],
    ) -> Result<(), ErrorCode> {
        let l = self.layout;
        let (nx, nu) = (l.nx, l.nu);
        let Context {
            p,
            steps,
            ws,
            dist,
            riccati,
        } = ctx;
        let n = ws.n;
        if x.iter().chain(uprev).any(|v| !v.is_finite()) {
            return Err(ErrorCode::NUMERICAL);
        }
        let (dt, m) = (p[1], p[2] as usize);
        dist.update(
            &self.model,
            &mut ws.disc,
            p[DIST_GAIN],
            dt,
            m,
            &ws.b[..nx * nu],
            x,
            uprev,
            (&p[l.umin()..l.umax()], &p[l.umax()..l.len()]),
        )?;
        let d = dist.value();
        let terminal = if p[TERMINAL] == 1.0 {
            riccati.ensure(
                &self.model,
                &mut ws.disc,
                dt,
                m,
                p[5] == 1.0,
                &p[l.xref()..l.xmin()],
                &p[l.uref()..l.umin()],
                &p[l.q()..l.qf()],
                &p[l.r()..l.rd()],
            )?;
            Some(riccati.p())
        } else {
            None
        };
        if *steps == 0 {
            // cold start: the previous input, clipped into the bounds, held over the horizon
            for k in 0..n {
                for j in 0..nu {
                    ws.us[k * nu + j] = uprev[j].clamp(p[l.umin() + j], p[l.umax() + j]);
                }
            }
            self.simulate(p, ws, x, d)?;
        }
        for _ in 0..p[3] as usize {
            self.sqp_step(p, ws, x, uprev, d, terminal)?;
        }
        u.copy_from_slice(&ws.us[..nu]);
        ws.pred_x.copy_from_slice(&ws.xs);
        ws.pred_u.copy_from_slice(&ws.us);
        // shift for the next sample
        ws.xs.copy_within(nx.., 0);
        ws.us.copy_within(nu.., 0);
        let (head, last) = ws.xs.split_at_mut(n * nx);
        let xprev = &head[(n - 1) * nx..];
        for j in 0..nu {
            ws.v[j] = model_input(
                ws.us[(n - 1) * nu + j],
                d[j],
                p[l.umin() + j],
                p[l.umax() + j],
            );
        }
        if ws
            .disc
            .step(&self.model, xprev, &ws.v, dt, m, last)
            .is_err()
        {
            last.copy_from_slice(&ws.pred_x[n * nx..]);
        }
        *steps += 1;
        Ok(())
    }
}

embocon_sdk::export_bound_optimizer!(Nmpc);
