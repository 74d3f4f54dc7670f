//! The terminal weight `terminal = 1`: the solution `P` of the discrete algebraic Riccati
//! equation of the model linearised at the reference,
//!
//! ```text
//! P = Q + AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA,   A = ∂F/∂x, B = ∂F/∂u at (xref, uref),
//! Q = diag(q), R = diag(r)
//! ```
//!
//! so that the cost to go beyond the horizon is that of the unconstrained infinite-horizon
//! LQR of the linearisation (as the crane MPC's terminal cost). It is found by iterating
//! the Riccati recursion from `P = Q` until it changes by less than `1e-10` relative, and
//! computed again at the first step after any parameter change.

use embocon_baselines::boxqp::{cholesky_in_place, cholesky_solve};
use embocon_baselines::Discretizer;
use embocon_sdk::{BoundModel, ErrorCode};

/// Riccati iterations at most.
const MAX_ITER: usize = 20_000;

/// `P` and the buffers of its computation, all allocated by [`Riccati::new`].
#[derive(Clone, Debug)]
pub struct Riccati {
    nx: usize,
    nu: usize,
    valid: bool,
    p: Vec<f64>,
    pn: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    f: Vec<f64>,
    grad: Vec<f64>,
    pa: Vec<f64>,
    pb: Vec<f64>,
    s: Vec<f64>,
    m: Vec<f64>,
    col: Vec<f64>,
}

impl Riccati {
    /// Buffers for `nx` states and `nu` inputs; no `P` yet.
    pub fn new(nx: usize, nu: usize) -> Self {
        let z = |k: usize| vec![0.0; k];
        Riccati {
            nx,
            nu,
            valid: false,
            p: z(nx * nx),
            pn: z(nx * nx),
            a: z(nx * nx),
            b: z(nx * nu),
            f: z(nx),
            grad: z(nx + nu),
            pa: z(nx * nx),
            pb: z(nx * nu),
            s: z(nu * nu),
            m: z(nu * nx),
            col: z(nu),
        }
    }

    /// Marks `P` out of date (a parameter changed).
    ///
    /// # Real-time
    /// One store.
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// `P`, `nx × nx` row-major (valid after [`Riccati::ensure`]).
    ///
    /// # Real-time
    /// A slice only.
    pub fn p(&self) -> &[f64] {
        &self.p
    }

    /// Computes `P` unless it is up to date. `Err(NUMERICAL)` when the recursion does not
    /// converge (the linearisation is not stabilisable, or `R + BᵀPB` is singular).
    ///
    /// # Real-time
    /// No allocation. When `P` is out of date: one linearisation (`nx + nu + 1` RK4
    /// integrations, or `2 (nx + nu) + 1` central) and up to 20 000 Riccati iterations of
    /// `O(nx³ + nx² nu)` each; otherwise nothing.
    #[allow(clippy::too_many_arguments)]
    pub fn ensure(
        &mut self,
        model: &BoundModel,
        disc: &mut Discretizer,
        dt: f64,
        substeps: usize,
        central: bool,
        xref: &[f64],
        uref: &[f64],
        q: &[f64],
        r: &[f64],
    ) -> Result<(), ErrorCode> {
        if self.valid {
            return Ok(());
        }
        let (nx, nu) = (self.nx, self.nu);
        disc.linearize(
            model,
            xref,
            uref,
            dt,
            substeps,
            central,
            &[],
            &mut self.f,
            &mut self.a,
            &mut self.b,
            &mut self.grad,
        )?;
        self.p.fill(0.0);
        for i in 0..nx {
            self.p[i * nx + i] = q[i];
        }
        for _ in 0..MAX_ITER {
            let (a, b, p) = (&self.a, &self.b, &self.p);
            for i in 0..nx {
                for j in 0..nx {
                    self.pa[i * nx + j] = (0..nx).map(|k| p[i * nx + k] * a[k * nx + j]).sum();
                }
                for j in 0..nu {
                    self.pb[i * nu + j] = (0..nx).map(|k| p[i * nx + k] * b[k * nu + j]).sum();
                }
            }
            // S = R + BᵀPB, M = BᵀPA
            for i in 0..nu {
                for j in 0..nu {
                    self.s[i * nu + j] = (0..nx).map(|k| b[k * nu + i] * self.pb[k * nu + j]).sum();
                }
                self.s[i * nu + i] += r[i];
                for j in 0..nx {
                    self.m[i * nx + j] = (0..nx).map(|k| b[k * nu + i] * self.pa[k * nx + j]).sum();
                }
            }
            if cholesky_in_place(&mut self.s, nu).is_err() {
                return Err(ErrorCode::NUMERICAL);
            }
            // Pn = Q + AᵀPA − Mᵀ S⁻¹ M, column by column of S⁻¹ M
            for i in 0..nx {
                for j in 0..nx {
                    self.pn[i * nx + j] =
                        (0..nx).map(|k| a[k * nx + i] * self.pa[k * nx + j]).sum();
                }
                self.pn[i * nx + i] += q[i];
            }
            for j in 0..nx {
                for i in 0..nu {
                    self.col[i] = self.m[i * nx + j];
                }
                cholesky_solve(&self.s, nu, &mut self.col);
                for i in 0..nx {
                    let v: f64 = (0..nu).map(|k| self.m[k * nx + i] * self.col[k]).sum();
                    self.pn[i * nx + j] -= v;
                }
            }
            let mut change: f64 = 0.0;
            let mut size: f64 = 1.0;
            for i in 0..nx {
                for j in i..nx {
                    let v = 0.5 * (self.pn[i * nx + j] + self.pn[j * nx + i]);
                    change = change.max((v - self.p[i * nx + j]).abs());
                    size = size.max(v.abs());
                    self.pn[i * nx + j] = v;
                    self.pn[j * nx + i] = v;
                }
            }
            std::mem::swap(&mut self.p, &mut self.pn);
            if !change.is_finite() {
                return Err(ErrorCode::NUMERICAL);
            }
            if change <= 1e-10 * size {
                self.valid = true;
                return Ok(());
            }
        }
        Err(ErrorCode::NUMERICAL)
    }
}
