//! `x⁺ = F(x, u)`: RK4 with `substeps` equal steps over one sample period, and the
//! integral of the model's objective over the period, `l(x, u) = ∫ L dt`, by the same
//! stages (an extra quadrature state). [`Discretizer::linearize`] adds the Jacobians
//! `A = ∂F/∂x`, `B = ∂F/∂u` and the gradient of `l` by finite differences of `F`:
//! forward, `(F(z + h eᵢ) − F(z)) / h` with `h = √ε · max(1, |zᵢ|)`, or central,
//! `(F(z + h eᵢ) − F(z − h eᵢ)) / 2h` with `h = ∛ε · max(1, |zᵢ|)`.
//!
//! Every derivative the model writes is checked: the buffer is filled with NaN before
//! each call, so a model that returns 0 and writes nothing (or writes NaN) is caught, as
//! is a non-zero return code.

use embocon_sdk::{BoundModel, ErrorCode};

/// A right-hand side `ẋ = f(x, u)` with an objective integrand `L(x, u)`.
pub trait Ode {
    /// Writes `f(x, u)` into `dx` and returns `L(x, u)`.
    ///
    /// # Real-time
    /// Called inside the control cycle.
    fn rhs(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode>;
}

impl Ode for BoundModel {
    fn rhs(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode> {
        self.derivatives(x, u, dx)
    }
}

/// What went wrong in a model evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalError {
    /// `getDerivatives` returned this non-zero code.
    Code(ErrorCode),
    /// `getDerivatives` returned 0 but left a NaN or an infinity (or wrote nothing).
    NotFinite,
}

impl From<EvalError> for ErrorCode {
    fn from(e: EvalError) -> Self {
        match e {
            EvalError::Code(c) => c,
            EvalError::NotFinite => ErrorCode::NUMERICAL,
        }
    }
}

/// The buffers of one discretisation; [`Discretizer::new`] allocates them all.
#[derive(Clone, Debug)]
pub struct Discretizer {
    nx: usize,
    nu: usize,
    k: [Vec<f64>; 4],
    xt: Vec<f64>,
    xs: Vec<f64>,
    zp: Vec<f64>,
    fp: Vec<f64>,
    fm: Vec<f64>,
    f0: Vec<f64>,
}

/// One call of the right-hand side, checked.
///
/// # Real-time
/// No allocation; one call of the model.
fn eval<O: Ode + ?Sized>(m: &O, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, EvalError> {
    dx.fill(f64::NAN);
    let l = m.rhs(x, u, dx).map_err(EvalError::Code)?;
    if dx.iter().all(|v| v.is_finite()) && l.is_finite() {
        Ok(l)
    } else {
        Err(EvalError::NotFinite)
    }
}

impl Discretizer {
    /// Buffers for `nx` states and `nu` inputs.
    pub fn new(nx: usize, nu: usize) -> Self {
        Discretizer {
            nx,
            nu,
            k: [vec![0.0; nx], vec![0.0; nx], vec![0.0; nx], vec![0.0; nx]],
            xt: vec![0.0; nx],
            xs: vec![0.0; nx],
            zp: vec![0.0; nx + nu],
            fp: vec![0.0; nx],
            fm: vec![0.0; nx],
            f0: vec![0.0; nx],
        }
    }

    /// Checks `f(x, u)` once (setup).
    pub fn check<O: Ode + ?Sized>(&mut self, m: &O, x: &[f64], u: &[f64]) -> Result<(), EvalError> {
        eval(m, x, u, &mut self.k[0]).map(|_| ())
    }

    /// `out = F(x, u)` over `dt` in `substeps` RK4 steps; returns `l(x, u)`.
    ///
    /// # Real-time
    /// No allocation; `4 · substeps` calls of the right-hand side.
    pub fn step<O: Ode + ?Sized>(
        &mut self,
        m: &O,
        x: &[f64],
        u: &[f64],
        dt: f64,
        substeps: usize,
        out: &mut [f64],
    ) -> Result<f64, EvalError> {
        let n = self.nx;
        let h = dt / substeps as f64;
        self.xs.copy_from_slice(x);
        let mut l = 0.0;
        for _ in 0..substeps {
            let [k1, k2, k3, k4] = &mut self.k;
            let l1 = eval(m, &self.xs, u, k1)?;
            for i in 0..n {
                self.xt[i] = self.xs[i] + 0.5 * h * k1[i];
            }
            let l2 = eval(m, &self.xt, u, k2)?;
            for i in 0..n {
                self.xt[i] = self.xs[i] + 0.5 * h * k2[i];
            }
            let l3 = eval(m, &self.xt, u, k3)?;
            for i in 0..n {
                self.xt[i] = self.xs[i] + h * k3[i];
            }
            let l4 = eval(m, &self.xt, u, k4)?;
            for i in 0..n {
                self.xs[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            l += h / 6.0 * (l1 + 2.0 * l2 + 2.0 * l3 + l4);
        }
        out.copy_from_slice(&self.xs);
        Ok(l)
    }

    /// `F(x, u)` into `f`, `A = ∂F/∂x` (`nx × nx`, row-major) into `a`, `B = ∂F/∂u`
    /// (`nx × nu`) into `b`, and `∇l` (`nx + nu`: x first) into `grad`; returns `l(x, u)`.
    ///
    /// With forward differences, an input within one step of its upper bound `u_max[j]`
    /// (empty: none) is perturbed downwards instead: a model that saturates its inputs
    /// (as the crane does, at ±1) has a one-sided derivative there, and the side that
    /// matters is the one inside the bounds.
    ///
    /// # Real-time
    /// No allocation; `(nx + nu + 1) · 4 · substeps` calls of the right-hand side
    /// (forward differences) or `(2 (nx + nu) + 1) · 4 · substeps` (central).
    #[allow(clippy::too_many_arguments)]
    pub fn linearize<O: Ode + ?Sized>(
        &mut self,
        m: &O,
        x: &[f64],
        u: &[f64],
        dt: f64,
        substeps: usize,
        central: bool,
        u_max: &[f64],
        f: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        grad: &mut [f64],
    ) -> Result<f64, EvalError> {
        let (nx, nu) = (self.nx, self.nu);
        let mut f0 = std::mem::take(&mut self.f0);
        let mut fp = std::mem::take(&mut self.fp);
        let mut fm = std::mem::take(&mut self.fm);
        let mut zp = std::mem::take(&mut self.zp);
        let r = (|| {
            let l0 = self.step(m, x, u, dt, substeps, &mut f0)?;
            zp[..nx].copy_from_slice(x);
            zp[nx..].copy_from_slice(u);
            for j in 0..nx + nu {
                let z = zp[j];
                let mut h = if central {
                    f64::EPSILON.cbrt()
                } else {
                    f64::EPSILON.sqrt()
                } * z.abs().max(1.0);
                if !central && j >= nx && u_max.get(j - nx).is_some_and(|&hi| z + h > hi) {
                    h = -h;
                }
                zp[j] = z + h;
                let h_up = zp[j] - z;
                let (xp, up) = zp.split_at(nx);
                let lp = self.step(m, xp, up, dt, substeps, &mut fp)?;
                let (lm, span) = if central {
                    zp[j] = z - h;
                    let h_dn = z - zp[j];
                    let (xm, um) = zp.split_at(nx);
                    (self.step(m, xm, um, dt, substeps, &mut fm)?, h_up + h_dn)
                } else {
                    fm.copy_from_slice(&f0);
                    (l0, h_up)
                };
                zp[j] = z;
                for i in 0..nx {
                    let d = (fp[i] - fm[i]) / span;
                    if j < nx {
                        a[i * nx + j] = d;
                    } else {
                        b[i * nu + (j - nx)] = d;
                    }
                }
                grad[j] = (lp - lm) / span;
            }
            f.copy_from_slice(&f0);
            Ok(l0)
        })();
        self.f0 = f0;
        self.fp = fp;
        self.fm = fm;
        self.zp = zp;
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẋ₀ = x₁, ẋ₁ = u, L = x₀²: the double integrator.
    struct Di;
    impl Ode for Di {
        fn rhs(&self, x: &[f64], u: &[f64], dx: &mut [f64]) -> Result<f64, ErrorCode> {
            dx[0] = x[1];
            dx[1] = u[0];
            Ok(x[0] * x[0])
        }
    }

    /// Writes nothing, returns 0: the public GEMS crane model's stub.
    struct Silent;
    impl Ode for Silent {
        fn rhs(&self, _: &[f64], _: &[f64], _: &mut [f64]) -> Result<f64, ErrorCode> {
            Ok(0.0)
        }
    }

    #[test]
    fn rk4_is_exact_on_the_double_integrator_and_jacobians_match() {
        let mut d = Discretizer::new(2, 1);
        let (x, u, dt) = ([0.3, -0.2], [0.7], 0.1);
        for central in [false, true] {
            let (mut f, mut a, mut b, mut g) = ([0.0; 2], [0.0; 4], [0.0; 2], [0.0; 3]);
            d.linearize(
                &Di,
                &x,
                &u,
                dt,
                3,
                central,
                &[],
                &mut f,
                &mut a,
                &mut b,
                &mut g,
            )
            .unwrap();
            let exact = [x[0] + dt * x[1] + dt * dt / 2.0 * u[0], x[1] + dt * u[0]];
            for i in 0..2 {
                assert!((f[i] - exact[i]).abs() < 1e-14, "{f:?} {exact:?}");
            }
            let (ea, eb) = ([1.0, dt, 0.0, 1.0], [dt * dt / 2.0, dt]);
            for i in 0..4 {
                assert!((a[i] - ea[i]).abs() < 1e-7, "A {a:?}");
            }
            for i in 0..2 {
                assert!((b[i] - eb[i]).abs() < 1e-7, "B {b:?}");
            }
            // l = ∫ (x0 + x1 t + u t²/2)² dt over [0, dt]: its x0-derivative is
            // 2 ∫ (x0 + x1 t + u t²/2) dt
            let dl = 2.0 * (x[0] * dt + x[1] * dt * dt / 2.0 + u[0] * dt.powi(3) / 6.0);
            assert!((g[0] - dl).abs() < 1e-6, "{g:?} {dl}");
        }
    }

    #[test]
    fn a_model_that_writes_nothing_is_caught() {
        let mut d = Discretizer::new(2, 1);
        let mut out = [0.0; 2];
        assert_eq!(
            d.step(&Silent, &[0.0, 0.0], &[0.0], 0.1, 1, &mut out),
            Err(EvalError::NotFinite)
        );
    }
}
