//! Offset-free control: an input-disturbance estimate from the one-step prediction error.
//!
//! The prediction model takes `u + d` as its input, with `d` (one value per input) held
//! constant over the horizon. At each sample, with `x` the new estimate, `x_prev` the
//! previous one, `u_prev` the input applied since, and `B_0 = ∂F/∂u` of the first interval
//! of the previous step,
//!
//! ```text
//! d ← d + dist_gain · pinv(B_0) (x − F(x_prev, u_prev + d)),   pinv(B) = (BᵀB)⁻¹ Bᵀ
//! ```
//!
//! as the crane MPC does with its linear model. A constant input disturbance of the plant
//! is then estimated exactly in the limit, and the controller, whose input cost is taken on
//! the model's input `u + d`, removes the offset it would leave. `dist_gain = 0` keeps
//! `d = 0`: the prediction model is then the model itself.
//!
//! The model's input `u + d` is clipped into `[umin, umax]` ([`model_input`]): a model
//! that saturates its inputs at the plant's bounds (the crane does, at ±1) would otherwise
//! see no effect of an input at its bound, and the QP would then leave it there. For the
//! same reason (the estimate winds up while the input is saturated), `d` is kept within
//! `±(umax − umin)` where both bounds are finite.

use embocon_baselines::boxqp::{cholesky_in_place, cholesky_solve};
use embocon_baselines::Discretizer;
use embocon_sdk::{BoundModel, ErrorCode};

/// The model's input for the plant's input `u` and the estimate `d`: `u + d` clipped into
/// `[lo, hi]`, or `u` itself when `d = 0`.
///
/// # Real-time
/// Arithmetic only.
pub fn model_input(u: f64, d: f64, lo: f64, hi: f64) -> f64 {
    if d == 0.0 {
        u
    } else {
        (u + d).clamp(lo, hi)
    }
}

/// The estimate and its buffers, all allocated by [`Disturbance::new`].
#[derive(Clone, Debug)]
pub struct Disturbance {
    nx: usize,
    nu: usize,
    /// `d`.
    d: Vec<f64>,
    x_prev: Vec<f64>,
    have_prev: bool,
    v: Vec<f64>,
    f: Vec<f64>,
    btb: Vec<f64>,
    bte: Vec<f64>,
}

impl Disturbance {
    /// A zero estimate for `nx` states and `nu` inputs.
    pub fn new(nx: usize, nu: usize) -> Self {
        Disturbance {
            nx,
            nu,
            d: vec![0.0; nu],
            x_prev: vec![0.0; nx],
            have_prev: false,
            v: vec![0.0; nu],
            f: vec![0.0; nx],
            btb: vec![0.0; nu * nu],
            bte: vec![0.0; nu],
        }
    }

    /// The estimate `d`.
    ///
    /// # Real-time
    /// A slice only.
    pub fn value(&self) -> &[f64] {
        &self.d
    }

    /// One update with the new estimate `x` and the input `u_prev` applied since the last
    /// update; `b0` is `∂F/∂u` (`nx × nu`, row-major) of the previous step's first
    /// interval, `(umin, umax)` the input bounds. With `gain = 0` the estimate is reset to
    /// zero. A `pinv` that does not
    /// exist (`BᵀB` singular) or a prediction that is not finite leaves `d` as it was.
    ///
    /// # Real-time
    /// No allocation: one RK4 integration through the model (`substeps` × 4 calls of
    /// `getDerivatives`) and an `nu × nu` Cholesky solve.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        model: &BoundModel,
        disc: &mut Discretizer,
        gain: f64,
        dt: f64,
        substeps: usize,
        b0: &[f64],
        x: &[f64],
        u_prev: &[f64],
        (umin, umax): (&[f64], &[f64]),
    ) -> Result<(), ErrorCode> {
        let (nx, nu) = (self.nx, self.nu);
        if gain == 0.0 {
            self.d.fill(0.0);
            self.have_prev = false;
            return Ok(());
        }
        if self.have_prev {
            for j in 0..nu {
                self.v[j] = model_input(u_prev[j], self.d[j], umin[j], umax[j]);
            }
            disc.step(model, &self.x_prev, &self.v, dt, substeps, &mut self.f)?;
            // BᵀB and Bᵀ e
            for a in 0..nu {
                let mut s = 0.0;
                for i in 0..nx {
                    s += b0[i * nu + a] * (x[i] - self.f[i]);
                }
                self.bte[a] = s;
                for c in 0..nu {
                    let mut t = 0.0;
                    for i in 0..nx {
                        t += b0[i * nu + a] * b0[i * nu + c];
                    }
                    self.btb[a * nu + c] = t;
                }
            }
            if cholesky_in_place(&mut self.btb, nu).is_ok() {
                cholesky_solve(&self.btb, nu, &mut self.bte);
                if self.bte.iter().all(|v| v.is_finite()) {
                    for j in 0..nu {
                        let span = umax[j] - umin[j];
                        self.d[j] += gain * self.bte[j];
                        if span.is_finite() {
                            self.d[j] = self.d[j].clamp(-span, span);
                        }
                    }
                }
            }
        }
        self.x_prev.copy_from_slice(x);
        self.have_prev = true;
        Ok(())
    }
}
