//! A dense, box-constrained convex QP solver that allocates nothing per solve.
//!
//! ```text
//! min  1/2 z' H z + g' z     s.t.  lo <= z <= hi
//! ```
//!
//! with `H` symmetric positive definite (fixed at construction) and `g`, `lo`, `hi`
//! given per solve. This is the shape of a condensed linear MPC problem with input
//! bounds only.
//!
//! # Method
//!
//! A primal active-set method (Nocedal and Wright, *Numerical Optimization*, 2nd ed.,
//! algorithm 16.3, specialised to bounds). The iterate stays feasible. Each iteration
//! solves the equality-constrained problem on the free variables, with the bound
//! variables fixed, by a Cholesky factorisation of `H_FF`:
//! - if its solution is feasible, the iterate moves there, and the bound with the most
//!   negative multiplier (`λ_i = (H z + g)_i` at a lower bound, `-(H z + g)_i` at an upper
//!   one) is released; when none is below `-tol (1 + |g|_inf)`, the iterate is optimal;
//! - otherwise the iterate moves along the step as far as feasibility allows, and the
//!   bound that stopped it joins the active set.
//!
//! Warm start: the caller's `z` (for MPC, the last solution shifted by one stage) is
//! clipped into the box, and the bounds it touches form the first active set, so a
//! solve whose active set did not change takes one iteration. The solver terminates in
//! finitely many iterations (the cost decreases strictly between active sets); `max_iter`
//! bounds it anyway, and the last iterate is then returned: feasible, and never worse
//! than the warm start.
//!
//! # Real-time
//!
//! [`BoxQp::new`] allocates every buffer from `n` (and factorises `H` once); [`BoxQp::solve`]
//! allocates nothing, takes no lock and makes no system call. One iteration costs one
//! Cholesky factorisation of the free block, `n_F^3 / 6` multiply-adds (none when every
//! variable is free: `H`'s factor is kept), plus `O(n^2)`.
#![forbid(unsafe_code)]

/// Where a variable is in the current active set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Free,
    Lower,
    Upper,
}

/// Why [`BoxQp::new`] refused a Hessian.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HessianError {
    /// `h` does not hold `n * n` values.
    Size {
        /// The length of `h`.
        len: usize,
        /// `n`.
        n: usize,
    },
    /// `H` is not symmetric positive definite (or not finite): the Cholesky
    /// factorisation met a non-positive pivot at this row.
    NotPositiveDefinite {
        /// The row.
        row: usize,
    },
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The KKT conditions hold to the tolerance.
    Optimal,
    /// `max_iter` iterations ran; the iterate is feasible but perhaps not optimal.
    MaxIterations,
    /// The data held a NaN or an infinity, or `lo > hi` somewhere; `z` is unchanged.
    BadData,
}

/// The outcome of [`BoxQp::solve`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outcome {
    /// How it ended.
    pub status: Status,
    /// Active-set iterations (subproblem solves).
    pub iterations: u32,
    /// Variables at a bound at the end.
    pub active: usize,
}

/// A box-constrained QP with a fixed Hessian and every buffer preallocated.
#[derive(Clone, Debug)]
pub struct BoxQp {
    n: usize,
    /// `H`, row-major.
    h: Vec<f64>,
    /// The lower Cholesky factor of the whole `H`, row-major (used when every variable
    /// is free).
    chol_full: Vec<f64>,
    /// Factor of the free block, row-major with stride `n_F`.
    chol: Vec<f64>,
    side: Vec<Side>,
    free: Vec<usize>,
    rhs: Vec<f64>,
    grad: Vec<f64>,
}

/// Factorises the `m x m` row-major matrix in `a` in place into its lower Cholesky factor
/// (the upper triangle is left as it was); `Err(row)` at a non-positive pivot.
///
/// # Real-time
/// No allocation; `m^3 / 6` multiply-adds.
pub fn cholesky_in_place(a: &mut [f64], m: usize) -> Result<(), usize> {
    for j in 0..m {
        let mut d = a[j * m + j];
        for k in 0..j {
            d -= a[j * m + k] * a[j * m + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(j);
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= a[i * m + k] * a[j * m + k];
            }
            a[i * m + j] = s / d;
        }
    }
    Ok(())
}

/// Solves `L L' x = b` in place (`b` becomes `x`) with the lower factor `l` (`m x m`,
/// row-major).
///
/// # Real-time
/// No allocation; `m^2` multiply-adds.
pub fn cholesky_solve(l: &[f64], m: usize, b: &mut [f64]) {
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * m + k] * b[k];
        }
        b[i] = s / l[i * m + i];
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in i + 1..m {
            s -= l[k * m + i] * b[k];
        }
        b[i] = s / l[i * m + i];
    }
}

impl BoxQp {
    /// A solver for `n` variables and the Hessian `h` (`n * n` values, row-major,
    /// symmetric positive definite). Allocates every buffer.
    pub fn new(h: &[f64], n: usize) -> Result<Self, HessianError> {
        if h.len() != n * n {
            return Err(HessianError::Size { len: h.len(), n });
        }
        let mut chol_full = h.to_vec();
        cholesky_in_place(&mut chol_full, n)
            .map_err(|row| HessianError::NotPositiveDefinite { row })?;
        Ok(BoxQp {
            n,
            h: h.to_vec(),
            chol_full,
            chol: vec![0.0; n * n],
            side: vec![Side::Free; n],
            free: Vec::with_capacity(n),
            rhs: vec![0.0; n],
            grad: vec![0.0; n],
        })
    }

    /// Replaces the Hessian in place (for a QP whose `H` changes from solve to solve, as in
    /// a real-time iteration). On error the previous Hessian stays in force.
    ///
    /// # Real-time
    /// No allocation; one Cholesky factorisation, `n^3 / 6` multiply-adds.
    pub fn set_hessian(&mut self, h: &[f64]) -> Result<(), HessianError> {
        let n = self.n;
        if h.len() != n * n {
            return Err(HessianError::Size { len: h.len(), n });
        }
        self.chol_full.copy_from_slice(h);
        if let Err(row) = cholesky_in_place(&mut self.chol_full, n) {
            self.chol_full.copy_from_slice(&self.h);
            // the previous Hessian factorised before, so it does again
            let _ = cholesky_in_place(&mut self.chol_full, n);
            return Err(HessianError::NotPositiveDefinite { row });
        }
        self.h.copy_from_slice(h);
        Ok(())
    }

    /// The number of variables.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no variables.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The Hessian, row-major.
    pub fn hessian(&self) -> &[f64] {
        &self.h
    }

    /// Solves the QP for `g`, `lo`, `hi` (each of length `n`). `z` holds the warm start on
    /// entry and the solution on return. `tol` scales the multiplier test (see the module
    /// documentation); `max_iter` bounds the iterations.
    ///
    /// # Panics
    /// If a slice is not of length `n` (a programming error of the caller).
    ///
    /// # Real-time
    /// No allocation, no lock, no system call; see the module documentation for the cost.
    pub fn solve(
        &mut self,
        g: &[f64],
        lo: &[f64],
        hi: &[f64],
        z: &mut [f64],
        max_iter: u32,
        tol: f64,
    ) -> Outcome {
        let n = self.n;
        assert!(g.len() == n && lo.len() == n && hi.len() == n && z.len() == n);
        let bad = (0..n).any(|i| {
            !(g[i].is_finite() && lo[i].is_finite() && hi[i].is_finite()) || lo[i] > hi[i]
        });
        if bad {
            return Outcome {
                status: Status::BadData,
                iterations: 0,
                active: 0,
            };
        }
        let g_inf = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tol = tol * (1.0 + g_inf);
        // the warm start, clipped; the bounds it touches are the first active set
        for i in 0..n {
            let v = if z[i].is_finite() { z[i] } else { 0.0 };
            (z[i], self.side[i]) = if v <= lo[i] {
                (lo[i], Side::Lower)
            } else if v >= hi[i] {
                (hi[i], Side::Upper)
            } else {
                (v, Side::Free)
            };
        }
        let mut iterations = 0;
        while iterations < max_iter {
            iterations += 1;
            self.solve_free_subproblem(g, z);
            // self.rhs[..n_F] holds the subproblem's solution on the free variables
            let m = self.free.len();
            let mut alpha = 1.0;
            let mut blocking = None;
            for (a, &i) in self.free.iter().enumerate() {
                let p = self.rhs[a] - z[i];
                let (limit, side) = if p < 0.0 {
                    ((lo[i] - z[i]) / p, Side::Lower)
                } else if p > 0.0 {
                    ((hi[i] - z[i]) / p, Side::Upper)
                } else {
                    continue;
                };
                if limit < alpha {
                    alpha = limit.max(0.0);
                    blocking = Some((i, side));
                }
            }
            for a in 0..m {
                let i = self.free[a];
                z[i] += alpha * (self.rhs[a] - z[i]);
            }
            if let Some((i, side)) = blocking {
                z[i] = if side == Side::Lower { lo[i] } else { hi[i] };
                self.side[i] = side;
                continue;
            }
            // a stationary point of the current active set: test the multipliers
            self.gradient(g, z);
            let mut worst = (-tol, None);
            for i in 0..n {
                let lambda = match self.side[i] {
                    Side::Free => continue,
                    // a fixed variable (lo == hi) keeps its bound whatever the sign
                    _ if lo[i] == hi[i] => continue,
                    Side::Lower => self.grad[i],
                    Side::Upper => -self.grad[i],
                };
                if lambda < worst.0 {
                    worst = (lambda, Some(i));
                }
            }
            match worst.1 {
                Some(i) => self.side[i] = Side::Free,
                None => {
                    return Outcome {
                        status: Status::Optimal,
                        iterations,
                        active: self.active(),
                    }
                }
            }
        }
        Outcome {
            status: Status::MaxIterations,
            iterations,
            active: self.active(),
        }
    }

    /// Variables at a bound.
    fn active(&self) -> usize {
        self.side.iter().filter(|s| **s != Side::Free).count()
    }

    /// `grad = H z + g`.
    ///
    /// # Real-time
    /// No allocation; `n^2` multiply-adds.
    fn gradient(&mut self, g: &[f64], z: &[f64]) {
        let rows = self.h.chunks_exact(self.n);
        for ((out, row), gi) in self.grad.iter_mut().zip(rows).zip(g) {
            *out = gi + row.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
        }
    }

    /// Lists the free variables in `self.free` and leaves in `self.rhs[..n_F]` the
    /// minimiser over them with the others fixed at `z`: `H_FF z_F = -(g_F + H_FB z_B)`.
    ///
    /// # Real-time
    /// No allocation (`free` has capacity `n`); one Cholesky factorisation of `H_FF`
    /// unless every variable is free.
    fn solve_free_subproblem(&mut self, g: &[f64], z: &[f64]) {
        let n = self.n;
        self.free.clear();
        self.free
            .extend((0..n).filter(|&i| self.side[i] == Side::Free));
        let m = self.free.len();
        for (a, &i) in self.free.iter().enumerate() {
            let row = &self.h[i * n..(i + 1) * n];
            let mut s = g[i];
            for j in 0..n {
                if self.side[j] != Side::Free {
                    s += row[j] * z[j];
                }
            }
            self.rhs[a] = -s;
        }
        if m == n {
            cholesky_solve(&self.chol_full, n, &mut self.rhs[..n]);
            return;
        }
        for (a, &i) in self.free.iter().enumerate() {
            for (b, &j) in self.free.iter().enumerate().take(a + 1) {
                self.chol[a * m + b] = self.h[i * n + j];
            }
        }
        // a principal block of a positive definite matrix is positive definite
        if cholesky_in_place(&mut self.chol[..m * m], m).is_ok() {
            cholesky_solve(&self.chol[..m * m], m, &mut self.rhs[..m]);
        } else {
            // rounding broke definiteness: stay where we are on the free variables
            for (a, &i) in self.free.iter().enumerate() {
                self.rhs[a] = z[i];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random generator for test data.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// `H = M M' + n I` for a random `M`.
    fn random_spd(rng: &mut Lcg, n: usize) -> Vec<f64> {
        let m: Vec<f64> = (0..n * n).map(|_| rng.next()).collect();
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                h[i * n + j] = (0..n).map(|k| m[i * n + k] * m[j * n + k]).sum::<f64>();
            }
            h[i * n + i] += 0.1;
        }
        h
    }

    fn cost(h: &[f64], g: &[f64], z: &[f64]) -> f64 {
        let n = g.len();
        let mut c = 0.0;
        for i in 0..n {
            c += g[i] * z[i];
            for j in 0..n {
                c += 0.5 * z[i] * h[i * n + j] * z[j];
            }
        }
        c
    }

    /// The exact minimiser by enumerating every active set (3^n of them): an independent
    /// reference for small `n`.
    fn brute_force(h: &[f64], g: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
        let n = g.len();
        let mut best: Option<(f64, Vec<f64>)> = None;
        for code in 0..3usize.pow(n as u32) {
            let mut c = code;
            let sides: Vec<usize> = (0..n)
                .map(|_| {
                    let s = c % 3;
                    c /= 3;
                    s
                })
                .collect();
            let mut z = vec![0.0; n];
            let free: Vec<usize> = (0..n).filter(|&i| sides[i] == 0).collect();
            for i in 0..n {
                z[i] = match sides[i] {
                    1 => lo[i],
                    2 => hi[i],
                    _ => 0.0,
                };
            }
            let m = free.len();
            let mut a = vec![0.0; m * m];
            let mut b = vec![0.0; m];
            for (p, &i) in free.iter().enumerate() {
                b[p] = -g[i]
                    - (0..n)
                        .filter(|j| sides[*j] != 0)
                        .map(|j| h[i * n + j] * z[j])
                        .sum::<f64>();
                for (q, &j) in free.iter().enumerate() {
                    a[p * m + q] = h[i * n + j];
                }
            }
            cholesky_in_place(&mut a, m).unwrap();
            cholesky_solve(&a, m, &mut b);
            for (p, &i) in free.iter().enumerate() {
                z[i] = b[p];
            }
            if (0..n).any(|i| z[i] < lo[i] - 1e-12 || z[i] > hi[i] + 1e-12) {
                continue;
            }
            let c = cost(h, g, &z);
            if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                best = Some((c, z));
            }
        }
        best.expect("a feasible point").1
    }

    #[test]
    fn agrees_with_exhaustive_enumeration_on_random_problems() {
        let mut rng = Lcg(42);
        for trial in 0..300 {
            let n = 1 + trial % 6;
            let h = random_spd(&mut rng, n);
            let g: Vec<f64> = (0..n).map(|_| 3.0 * rng.next()).collect();
            let lo: Vec<f64> = (0..n).map(|_| -rng.next().abs()).collect();
            let hi: Vec<f64> = (0..n).map(|i| lo[i] + 2.0 * rng.next().abs()).collect();
            let expect = brute_force(&h, &g, &lo, &hi);
            let mut qp = BoxQp::new(&h, n).unwrap();
            // cold, and warm from a random point
            for start in [vec![0.0; n], (0..n).map(|_| 5.0 * rng.next()).collect()] {
                let mut z = start;
                let out = qp.solve(&g, &lo, &hi, &mut z, 100, 1e-12);
                assert_eq!(out.status, Status::Optimal, "trial {trial}");
                for i in 0..n {
                    assert!(
                        (z[i] - expect[i]).abs() < 1e-9,
                        "trial {trial}: {z:?} vs {expect:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn an_unchanged_active_set_takes_one_iteration() {
        let mut rng = Lcg(7);
        let n = 10;
        let h = random_spd(&mut rng, n);
        let g: Vec<f64> = (0..n).map(|_| 20.0 * rng.next()).collect();
        let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
        let mut qp = BoxQp::new(&h, n).unwrap();
        let mut z = vec![0.0; n];
        let first = qp.solve(&g, &lo, &hi, &mut z, 100, 1e-12);
        assert!(first.active > 0 && first.iterations > 1, "{first:?}");
        let again = qp.solve(&g, &lo, &hi, &mut z, 100, 1e-12);
        assert_eq!(again.iterations, 1, "{again:?}");
        assert_eq!(again.active, first.active);
    }

    #[test]
    fn max_iter_returns_a_feasible_point_and_bad_data_changes_nothing() {
        let mut rng = Lcg(3);
        let n = 8;
        let h = random_spd(&mut rng, n);
        let g: Vec<f64> = (0..n).map(|_| 50.0 * rng.next()).collect();
        let (lo, hi) = (vec![-0.5; n], vec![0.5; n]);
        let mut qp = BoxQp::new(&h, n).unwrap();
        let mut z = vec![0.0; n];
        let out = qp.solve(&g, &lo, &hi, &mut z, 1, 1e-12);
        assert_eq!(out.status, Status::MaxIterations);
        assert!(z.iter().all(|v| (-0.5..=0.5).contains(v)), "{z:?}");
        let before = z.clone();
        let mut g_nan = g.clone();
        g_nan[3] = f64::NAN;
        assert_eq!(
            qp.solve(&g_nan, &lo, &hi, &mut z, 100, 1e-12).status,
            Status::BadData
        );
        assert_eq!(
            qp.solve(&g, &hi, &lo, &mut z, 100, 1e-12).status,
            Status::BadData
        );
        assert_eq!(z, before);
    }

    #[test]
    fn an_indefinite_hessian_is_refused_with_its_row() {
        assert_eq!(
            BoxQp::new(&[1.0, 2.0, 2.0, 1.0], 2).unwrap_err(),
            HessianError::NotPositiveDefinite { row: 1 }
        );
        assert_eq!(
            BoxQp::new(&[1.0; 3], 2).unwrap_err(),
            HessianError::Size { len: 3, n: 2 }
        );
    }
}
