//! A dense convex QP with bounds on the variables and general inequalities softened by an
//! exact L1 penalty, solved by a primal–dual interior-point method that allocates nothing
//! per solve.
//!
//! ```text
//! min  ½ zᵀ H z + gᵀ z + w Σ_r (s⁺_r + s⁻_r)
//! s.t. lo ≤ z ≤ hi,
//!      cl_r − s⁻_r ≤ c_rᵀ z ≤ cu_r + s⁺_r,   s⁺_r ≥ 0,  s⁻_r ≥ 0,   r = 0 … m−1
//! ```
//!
//! `H` is symmetric positive definite, `w > 0`; a bound that is not finite (±inf or NaN) is
//! absent. This is the condensed NMPC's QP with soft state bounds: `z = δU`, and
//! `c_rᵀ z` a predicted state deviation `S_k δU`.
//!
//! # Method
//!
//! Mehrotra's predictor–corrector method (Nocedal and Wright, *Numerical Optimization*,
//! 2nd ed., algorithm 16.4, for `min ½ xᵀQx + cᵀx s.t. G x + t = h, t ≥ 0`) on
//! `x = (z, s)`, started from the least-squares point of CVXOPT's `coneqp` (the solution
//! of `(Q + GᵀG) x = −c + Gᵀh`, its slacks shifted to be positive). With multipliers `λ`
//! and `D = diag(λ / t)`, each Newton system is `(Q + Gᵀ D G) Δx = r`. Each slack `s_r`
//! appears in two inequalities only (its soft row and `s_r ≥ 0`), and `Q` has no `s`
//! block, so the slacks are eliminated in closed form and the system left is `n × n`:
//!
//! ```text
//! (H + D_box + Σ_r (d₁ d₂ / (d₁ + d₂)) c_r c_rᵀ) Δz = r_z + Σ_r ±d₁ / (d₁ + d₂) r_s c_r
//! ```
//!
//! solved by one Cholesky factorisation per iteration, used by the predictor and the
//! corrector. The iterations stop when the primal residual, the dual residual and the
//! mean complementarity product are below `tol`, each relative to the data's scale.
//!
//! At the solution the multiplier `λ⁺_r` of a soft row lies in `[0, w]`: the penalty is
//! exact (the soft solution is the hard-constrained one whenever the hard problem is
//! feasible) once `w` exceeds the largest multiplier of the hard problem.
//!
//! # Real-time
//!
//! [`SoftQp::new`] allocates every buffer from `n` and the largest row count; [`SoftQp::solve`]
//! allocates nothing, takes no lock and makes no system call. One iteration costs the
//! Cholesky factorisation, `n³ / 6` multiply-adds, plus `Σ_r len_r² / 2` for the rows
//! (`len_r`: the row's last nonzero column, found per solve, so that the condensed rows of
//! the first stages are cheap) and `O(n² + m n)`.

use embocon_baselines::boxqp::{cholesky_in_place, cholesky_solve};

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The residuals and the complementarity are below the tolerance.
    Optimal,
    /// `max_iter` iterations ran; the last iterate is returned.
    MaxIterations,
    /// A NaN or an infinity in `H`, `g` or `C`, `lo > hi`, `cl > cu`, or `w` not positive
    /// and finite; nothing was computed.
    BadData,
    /// The Newton matrix lost positive definiteness (`H` not positive definite).
    Numerical,
}

/// The outcome of [`SoftQp::solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outcome {
    /// How it ended.
    pub status: Status,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// The data of one solve. Slices are row-major; `c` holds `rows × n` values, with
/// `rows = cl.len() = cu.len()`.
#[derive(Clone, Copy, Debug)]
pub struct Problem<'a> {
    /// `H`, `n × n` (only its lower triangle is read).
    pub h: &'a [f64],
    /// `g`, `n`.
    pub g: &'a [f64],
    /// Lower bounds of `z`; not finite: none.
    pub lo: &'a [f64],
    /// Upper bounds of `z`; not finite: none.
    pub hi: &'a [f64],
    /// The rows `c_r`.
    pub c: &'a [f64],
    /// Lower bounds of `c_rᵀ z`, softened; not finite: none.
    pub cl: &'a [f64],
    /// Upper bounds of `c_rᵀ z`, softened; not finite: none.
    pub cu: &'a [f64],
    /// The L1 weight `w` (> 0).
    pub w: f64,
}

/// The multipliers and slacks of the last solve (each `≥ 0`; zero for an absent bound).
#[derive(Clone, Copy, Debug)]
pub struct Multipliers<'a> {
    /// Of `z ≥ lo`.
    pub lower: &'a [f64],
    /// Of `z ≤ hi`.
    pub upper: &'a [f64],
    /// Of `c_rᵀ z ≥ cl_r − s⁻_r`.
    pub soft_lower: &'a [f64],
    /// Of `c_rᵀ z ≤ cu_r + s⁺_r`.
    pub soft_upper: &'a [f64],
    /// `s⁻`.
    pub slack_lower: &'a [f64],
    /// `s⁺`.
    pub slack_upper: &'a [f64],
}

/// The solver, with every buffer for `n` variables and up to `m` soft rows.
///
/// Inequality `i` of `G x + t = h`: `0..n` the lower bounds, `n..2n` the upper bounds,
/// `2n + j` the soft sides (`j < m` upper of row `j`, else lower of row `j − m`), and
/// `2n + 2m + j` the sign constraint `s_j ≥ 0` of side `j`.
#[derive(Clone, Debug)]
pub struct SoftQp {
    n: usize,
    m: usize,
    rows: usize,
    on: Vec<bool>,
    hv: Vec<f64>,
    t: Vec<f64>,
    lam: Vec<f64>,
    dt: Vec<f64>,
    dlam: Vec<f64>,
    aff: Vec<f64>,
    rp: Vec<f64>,
    v: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    s: Vec<f64>,
    dz: Vec<f64>,
    ds: Vec<f64>,
    rdz: Vec<f64>,
    rds: Vec<f64>,
    rhs_s: Vec<f64>,
    cz: Vec<f64>,
    k: Vec<f64>,
    len: Vec<usize>,
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl SoftQp {
    /// Buffers for `n` variables and up to `m` soft rows.
    pub fn new(n: usize, m: usize) -> Self {
        let ni = 2 * n + 4 * m;
        let zeros = |k: usize| vec![0.0; k];
        SoftQp {
            n,
            m,
            rows: 0,
            on: vec![false; ni],
            hv: zeros(ni),
            t: zeros(ni),
            lam: zeros(ni),
            dt: zeros(ni),
            dlam: zeros(ni),
            aff: zeros(ni),
            rp: zeros(ni),
            v: zeros(ni),
            d: zeros(ni),
            z: zeros(n),
            s: zeros(2 * m),
            dz: zeros(n),
            ds: zeros(2 * m),
            rdz: zeros(n),
            rds: zeros(2 * m),
            rhs_s: zeros(2 * m),
            cz: zeros(m),
            k: zeros(n * n),
            len: vec![0; m],
        }
    }

    /// The multipliers and slacks of the last solve, for its rows.
    ///
    /// # Real-time
    /// Slices only.
    pub fn multipliers(&self) -> Multipliers<'_> {
        let (n, m, r) = (self.n, self.m, self.rows);
        Multipliers {
            lower: &self.lam[..n],
            upper: &self.lam[n..2 * n],
            soft_upper: &self.lam[2 * n..2 * n + r],
            soft_lower: &self.lam[2 * n + m..2 * n + m + r],
            slack_upper: &self.s[..r],
            slack_lower: &self.s[m..m + r],
        }
    }

    /// Row `r` of `C` up to its last nonzero column.
    ///
    /// # Real-time
    /// Slicing only.
    fn row<'a>(&self, c: &'a [f64], r: usize) -> &'a [f64] {
        &c[r * self.n..r * self.n + self.len[r]]
    }

    /// `(side sign, row)` of soft side `j`.
    ///
    /// # Real-time
    /// Arithmetic only.
    fn side(&self, j: usize) -> (f64, usize) {
        if j < self.m {
            (1.0, j)
        } else {
            (-1.0, j - self.m)
        }
    }

    /// `G x` for inequality `i`, with `cz = C z` (or `C Δz`) and `(z, s)` (or `(Δz, Δs)`).
    ///
    /// # Real-time
    /// No allocation; `O(1)`.
    fn gx(&self, i: usize, z: &[f64], s: &[f64], cz: &[f64]) -> f64 {
        let (n, m) = (self.n, self.m);
        if i < n {
            -z[i]
        } else if i < 2 * n {
            z[i - n]
        } else if i < 2 * n + 2 * m {
            let j = i - 2 * n;
            let (sg, r) = self.side(j);
            sg * cz[r] - s[j]
        } else {
            -s[i - 2 * n - 2 * m]
        }
    }

    /// `out_z += (Gᵀ y)_z`, `out_s += (Gᵀ y)_s`.
    ///
    /// # Real-time
    /// No allocation; `O(n + Σ_r len_r)`.
    fn add_gt(&self, c: &[f64], y: &[f64], out_z: &mut [f64], out_s: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        for i in 0..n {
            if self.on[i] {
                out_z[i] -= y[i];
            }
            if self.on[n + i] {
                out_z[i] += y[n + i];
            }
        }
        for j in 0..2 * m {
            let (sg, r) = self.side(j);
            let i = 2 * n + j;
            if self.on[i] {
                for (o, a) in out_z.iter_mut().zip(self.row(c, r)) {
                    *o += sg * y[i] * a;
                }
                out_s[j] -= y[i];
            }
            if self.on[i + 2 * m] {
                out_s[j] -= y[i + 2 * m];
            }
        }
    }

    /// `cz = C z` over the used rows.
    ///
    /// # Real-time
    /// No allocation; `Σ_r len_r` multiply-adds.
    fn mul_c(&mut self, c: &[f64], z_is_step: bool) {
        for r in 0..self.rows {
            let zz = if z_is_step { &self.dz } else { &self.z };
            let v = dot(self.row(c, r), &zz[..self.len[r]]);
            self.cz[r] = v;
        }
    }

    /// The Newton step for `v = T⁻¹ (r_c + Λ r_p)`, with `K` factorised: `(dz, ds)`, then
    /// `dt = −r_p − G Δx` and `dlam = v + D G Δx`.
    ///
    /// # Real-time
    /// No allocation; two triangular solves and `O(n + Σ_r len_r)`.
    fn newton(&mut self, c: &[f64]) {
        let (n, m) = (self.n, self.m);
        // rhs = −r_d − Gᵀ v (the vectors are moved out and back: no allocation)
        let (mut dz, mut rhs_s) = (
            std::mem::take(&mut self.dz),
            std::mem::take(&mut self.rhs_s),
        );
        dz.copy_from_slice(&self.rdz);
        rhs_s.copy_from_slice(&self.rds);
        self.add_gt(c, &self.v, &mut dz, &mut rhs_s);
        dz.iter_mut().chain(rhs_s.iter_mut()).for_each(|x| *x = -*x);
        // eliminate the slacks
        for j in 0..2 * m {
            let i = 2 * n + j;
            if !self.on[i] {
                continue;
            }
            let (sg, r) = self.side(j);
            let (d1, d2) = (self.d[i], self.d[i + 2 * m]);
            let f = sg * d1 / (d1 + d2) * rhs_s[j];
            for (o, a) in dz.iter_mut().zip(self.row(c, r)) {
                *o += f * a;
            }
        }
        cholesky_solve(&self.k, n, &mut dz);
        self.dz = dz;
        self.mul_c(c, true);
        for j in 0..2 * m {
            let i = 2 * n + j;
            self.ds[j] = if self.on[i] {
                let (sg, r) = self.side(j);
                let (d1, d2) = (self.d[i], self.d[i + 2 * m]);
                (rhs_s[j] + sg * d1 * self.cz[r]) / (d1 + d2)
            } else {
                0.0
            };
        }
        self.rhs_s = rhs_s;
        for i in 0..self.on.len() {
            if self.on[i] {
                let gdx = self.gx(i, &self.dz, &self.ds, &self.cz);
                self.dt[i] = -self.rp[i] - gdx;
                self.dlam[i] = self.v[i] + self.d[i] * gdx;
            } else {
                self.dt[i] = 0.0;
                self.dlam[i] = 0.0;
            }
        }
    }

    /// `K = H + D_box + Σ_r (coefficients) c_r c_rᵀ` (lower triangle), factorised.
    ///
    /// # Real-time
    /// No allocation; `n³ / 6 + Σ_r len_r² / 2` multiply-adds.
    fn factor(&mut self, h: &[f64], c: &[f64]) -> Result<(), usize> {
        let (n, m) = (self.n, self.m);
        for i in 0..n {
            self.k[i * n..i * n + i + 1].copy_from_slice(&h[i * n..i * n + i + 1]);
            self.k[i * n + i] += self.d[i] + self.d[n + i];
        }
        for r in 0..self.rows {
            let mut w = 0.0;
            for j in [r, r + m] {
                let i = 2 * n + j;
                if self.on[i] {
                    let (d1, d2) = (self.d[i], self.d[i + 2 * m]);
                    w += d1 * d2 / (d1 + d2);
                }
            }
            if w == 0.0 {
                continue;
            }
            let row = self.row(c, r);
            for a in 0..row.len() {
                let wa = w * row[a];
                if wa == 0.0 {
                    continue;
                }
                let ka = &mut self.k[a * n..a * n + a + 1];
                for (kb, rb) in ka.iter_mut().zip(row) {
                    *kb += wa * rb;
                }
            }
        }
        cholesky_in_place(&mut self.k, n)
    }

    /// The largest step in `(0, 1]` that keeps `t` and `λ` non-negative.
    ///
    /// # Real-time
    /// No allocation; `O(n + m)`.
    fn max_step(&self) -> f64 {
        let mut a: f64 = 1.0;
        for i in 0..self.on.len() {
            if self.on[i] {
                if self.dt[i] < 0.0 {
                    a = a.min(-self.t[i] / self.dt[i]);
                }
                if self.dlam[i] < 0.0 {
                    a = a.min(-self.lam[i] / self.dlam[i]);
                }
            }
        }
        a
    }

    /// Solves `p`; the solution is written to `z` (left unchanged on `BadData` and
    /// `Numerical`), the multipliers are then in [`SoftQp::multipliers`]. `tol` is the
    /// relative tolerance of the residuals and of the complementarity; `max_iter` bounds
    /// the iterations.
    ///
    /// # Panics
    /// If a slice does not match `n` and the rows (at most `m`), a programming error of
    /// the caller.
    ///
    /// # Real-time
    /// No allocation, no lock, no system call; see the module documentation for the cost.
    pub fn solve(&mut self, p: &Problem<'_>, z: &mut [f64], max_iter: u32, tol: f64) -> Outcome {
        let (n, m) = (self.n, self.m);
        let rows = p.cl.len();
        assert!(p.h.len() == n * n && p.g.len() == n && p.lo.len() == n && p.hi.len() == n);
        assert!(rows <= m && p.cu.len() == rows && p.c.len() >= rows * n && z.len() == n);
        let mut out = Outcome {
            status: Status::BadData,
            iterations: 0,
        };
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let data_ok =
            p.w > 0.0 && p.w.is_finite() && finite(p.h) && finite(p.g) && finite(&p.c[..rows * n]);
        if !data_ok || (0..n).any(|i| p.lo[i] > p.hi[i]) || (0..rows).any(|r| p.cl[r] > p.cu[r]) {
            return out;
        }
        self.rows = rows;
        // which inequalities exist, and their right-hand sides
        self.on.fill(false);
        self.lam.fill(0.0);
        self.t.fill(0.0);
        self.s.fill(0.0);
        self.d.fill(0.0);
        for i in 0..n {
            (self.on[i], self.hv[i]) = (p.lo[i].is_finite(), -p.lo[i]);
            (self.on[n + i], self.hv[n + i]) = (p.hi[i].is_finite(), p.hi[i]);
        }
        for r in 0..rows {
            for (j, b) in [(r, p.cu[r]), (r + m, -p.cl[r])] {
                let on = b.is_finite();
                (self.on[2 * n + j], self.hv[2 * n + j]) = (on, b);
                (self.on[2 * n + 2 * m + j], self.hv[2 * n + 2 * m + j]) = (on, 0.0);
            }
            let row = &p.c[r * n..(r + 1) * n];
            self.len[r] = row.iter().rposition(|&a| a != 0.0).map_or(0, |k| k + 1);
        }
        let n_on = self.on.iter().filter(|&&o| o).count();
        let scale_p = 1.0
            + (0..self.on.len())
                .filter(|&i| self.on[i])
                .fold(0.0f64, |a, i| a.max(self.hv[i].abs()));
        let scale_d = 1.0 + inf_norm(p.g).max(p.w);
        // the least-squares starting point: (Q + GᵀG) x = −c + Gᵀh
        for i in 0..self.on.len() {
            if self.on[i] {
                self.d[i] = 1.0;
                self.v[i] = -self.hv[i];
            }
            self.rp[i] = 0.0;
        }
        self.rdz.copy_from_slice(p.g);
        for j in 0..2 * m {
            self.rds[j] = if self.on[2 * n + j] { p.w } else { 0.0 };
        }
        if self.factor(p.h, p.c).is_err() {
            out.status = Status::Numerical;
            return out;
        }
        self.newton(p.c);
        self.z.copy_from_slice(&self.dz);
        self.s.copy_from_slice(&self.ds);
        self.mul_c(p.c, false);
        let mut tmin = f64::INFINITY;
        for i in 0..self.on.len() {
            if self.on[i] {
                self.t[i] = self.hv[i] - self.gx(i, &self.z, &self.s, &self.cz);
                tmin = tmin.min(self.t[i]);
            }
        }
        // t̃ and λ̃ = −t̃, each shifted into the positive orthant (CVXOPT's rule)
        let tmax = -(0..self.on.len())
            .filter(|&i| self.on[i])
            .fold(f64::INFINITY, |a, i| a.min(-self.t[i]));
        for i in 0..self.on.len() {
            if self.on[i] {
                let tt = self.t[i];
                self.t[i] = if tmin > 0.0 { tt } else { tt + 1.0 - tmin };
                self.lam[i] = if tmax < 0.0 { -tt } else { -tt + 1.0 + tmax };
            }
        }
        loop {
            // residuals
            self.mul_c(p.c, false);
            for i in 0..self.on.len() {
                self.rp[i] = if self.on[i] {
                    self.gx(i, &self.z, &self.s, &self.cz) + self.t[i] - self.hv[i]
                } else {
                    0.0
                };
            }
            for i in 0..n {
                self.rdz[i] = dot(&p.h[i * n..(i + 1) * n], &self.z) + p.g[i];
            }
            for j in 0..2 * m {
                self.rds[j] = if self.on[2 * n + j] { p.w } else { 0.0 };
            }
            let (mut rdz, mut rds) = (std::mem::take(&mut self.rdz), std::mem::take(&mut self.rds));
            let lam = std::mem::take(&mut self.lam);
            self.add_gt(p.c, &lam, &mut rdz, &mut rds);
            self.lam = lam;
            (self.rdz, self.rds) = (rdz, rds);
            let gap: f64 = (0..self.on.len())
                .filter(|&i| self.on[i])
                .map(|i| self.t[i] * self.lam[i])
                .sum();
            let mu = if n_on > 0 { gap / n_on as f64 } else { 0.0 };
            let res_p = inf_norm(&self.rp);
            let res_d = inf_norm(&self.rdz).max(inf_norm(&self.rds));
            if res_p <= tol * scale_p && res_d <= tol * scale_d && mu <= tol * scale_d {
                out.status = Status::Optimal;
                break;
            }
            if out.iterations >= max_iter {
                out.status = Status::MaxIterations;
                break;
            }
            out.iterations += 1;
            for i in 0..self.on.len() {
                self.d[i] = if self.on[i] {
                    self.lam[i] / self.t[i]
                } else {
                    0.0
                };
            }
            if self.factor(p.h, p.c).is_err() {
                out.status = Status::Numerical;
                return out;
            }
            // predictor: r_c = −λ∘t
            for i in 0..self.on.len() {
                self.v[i] = if self.on[i] {
                    self.lam[i] * (self.rp[i] - self.t[i]) / self.t[i]
                } else {
                    0.0
                };
            }
            self.newton(p.c);
            let a_aff = self.max_step();
            let mut gap_aff = 0.0;
            for i in 0..self.on.len() {
                if self.on[i] {
                    gap_aff +=
                        (self.t[i] + a_aff * self.dt[i]) * (self.lam[i] + a_aff * self.dlam[i]);
                    self.aff[i] = self.dt[i] * self.dlam[i];
                }
            }
            let sigma = if mu > 0.0 {
                (gap_aff / n_on as f64 / mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // corrector: r_c = −λ∘t − Δλ_aff∘Δt_aff + σμ
            for i in 0..self.on.len() {
                self.v[i] = if self.on[i] {
                    let rc = -self.lam[i] * self.t[i] - self.aff[i] + sigma * mu;
                    (rc + self.lam[i] * self.rp[i]) / self.t[i]
                } else {
                    0.0
                };
            }
            self.newton(p.c);
            let a = (0.995 * self.max_step()).min(1.0);
            for i in 0..n {
                self.z[i] += a * self.dz[i];
            }
            for j in 0..2 * m {
                self.s[j] += a * self.ds[j];
            }
            for i in 0..self.on.len() {
                if self.on[i] {
                    self.t[i] += a * self.dt[i];
                    self.lam[i] += a * self.dlam[i];
                }
            }
        }
        z.copy_from_slice(&self.z);
        out
    }
}
