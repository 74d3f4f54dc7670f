//! The soft-constrained QP solver on the condensed double integrator with a bound on the
//! velocity, checked against the KKT conditions of the soft problem and against the
//! hard-constrained problem solved by an exhaustive active-set enumeration written here.

// Numerical kernels read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use embocon_nmpc::softqp::{Problem, SoftQp, Status};

/// The condensed QP of `x⁺ = A x + B u` (`dt`, `n` stages) from `x0` to `pos = 1`:
/// `½ zᵀHz + gᵀz` with `H`, `g` of `Σ_{k=1..n} q (pos_k − 1)² + rv vel_k² + r u_k²`,
/// and the rows `vel_k = c_kᵀ z + e_k`, `k = 1..n`. Returns `(H, g, C, e)`.
fn condensed(dt: f64, n: usize, x0: [f64; 2]) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (q, rv, r) = (10.0, 0.1, 0.01);
    // pos_k = p0 + k dt v0 + Σ_{j<k} ((k−j−1) dt² + dt²/2) u_j, vel_k = v0 + Σ_{j<k} dt u_j
    let mut h = vec![0.0; n * n];
    let mut g = vec![0.0; n];
    let mut c = vec![0.0; n * n];
    let mut e = vec![0.0; n];
    for k in 1..=n {
        let pk: Vec<f64> = (0..n)
            .map(|j| {
                if j < k {
                    ((k - j - 1) as f64 + 0.5) * dt * dt
                } else {
                    0.0
                }
            })
            .collect();
        let vk: Vec<f64> = (0..n).map(|j| if j < k { dt } else { 0.0 }).collect();
        let p0 = x0[0] + k as f64 * dt * x0[1] - 1.0;
        let v0 = x0[1];
        for a in 0..n {
            for b in 0..n {
                h[a * n + b] += 2.0 * (q * pk[a] * pk[b] + rv * vk[a] * vk[b]);
            }
            g[a] += 2.0 * (q * pk[a] * p0 + rv * vk[a] * v0);
        }
        c[(k - 1) * n..k * n].copy_from_slice(&vk);
        e[k - 1] = v0;
    }
    for a in 0..n {
        h[a * n + a] += 2.0 * r;
    }
    (h, g, c, e)
}

/// Solves the square system `m x = b` (Gaussian elimination, partial pivoting).
fn lin_solve(mut m: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let k = b.len();
    for col in 0..k {
        let piv = (col..k).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[piv][col].abs() < 1e-12 {
            return None;
        }
        m.swap(col, piv);
        b.swap(col, piv);
        for i in col + 1..k {
            let f = m[i][col] / m[col][col];
            for j in col..k {
                m[i][j] -= f * m[col][j];
            }
            b[i] -= f * b[col];
        }
    }
    let mut x = vec![0.0; k];
    for i in (0..k).rev() {
        let s: f64 = (i + 1..k).map(|j| m[i][j] * x[j]).sum();
        x[i] = (b[i] - s) / m[i][i];
    }
    Some(x)
}

/// The hard problem `min ½ zᵀHz + gᵀz s.t. A z ≤ b` by trying every active set: the one
/// whose equality-constrained solution is feasible with non-negative multipliers.
/// Returns `(z, multipliers)`.
fn hard_by_enumeration(h: &[f64], g: &[f64], a: &[Vec<f64>], b: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = g.len();
    let rows = a.len();
    let mut best: Option<(Vec<f64>, Vec<f64>)> = None;
    for mask in 0u32..(1 << rows) {
        let act: Vec<usize> = (0..rows).filter(|&i| mask & (1 << i) != 0).collect();
        if act.len() > n {
            continue;
        }
        let k = n + act.len();
        let mut m = vec![vec![0.0; k]; k];
        let mut rhs = vec![0.0; k];
        for i in 0..n {
            for j in 0..n {
                m[i][j] = h[i * n + j];
            }
            rhs[i] = -g[i];
        }
        for (t, &r) in act.iter().enumerate() {
            for j in 0..n {
                m[i_of(n, t)][j] = a[r][j];
                m[j][i_of(n, t)] = a[r][j];
            }
            rhs[i_of(n, t)] = b[r];
        }
        let Some(sol) = lin_solve(m, rhs) else {
            continue;
        };
        let z = sol[..n].to_vec();
        let feasible = (0..rows).all(|r| dotv(&a[r], &z) <= b[r] + 1e-10);
        let dual_ok = sol[n..].iter().all(|&l| l >= -1e-10);
        if feasible && dual_ok {
            let mut lam = vec![0.0; rows];
            for (t, &r) in act.iter().enumerate() {
                lam[r] = sol[n + t];
            }
            assert!(best.is_none() || close(&best.as_ref().unwrap().0, &z, 1e-8));
            best = Some((z, lam));
        }
    }
    best.expect("the hard problem has a KKT point")
}

fn i_of(n: usize, t: usize) -> usize {
    n + t
}

fn dotv(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

const DT: f64 = 0.1;
const N: usize = 5;
const X0: [f64; 2] = [0.0, 0.3];
const VMAX: f64 = 0.4;
const UMAX: f64 = 2.0;

/// The data of the soft problem and the solver that solved it.
struct Solved {
    z: Vec<f64>,
    qp: SoftQp,
    h: Vec<f64>,
    g: Vec<f64>,
    c: Vec<f64>,
    cu: Vec<f64>,
    lo: Vec<f64>,
}

/// The solver's answer for the velocity bound `VMAX` with weight `w`.
fn solve_soft(w: f64) -> Solved {
    let (h, g, c, e) = condensed(DT, N, X0);
    let lo = vec![-UMAX; N];
    let hi = vec![UMAX; N];
    let cl = vec![f64::NEG_INFINITY; N];
    let cu: Vec<f64> = e.iter().map(|e| VMAX - e).collect();
    let mut qp = SoftQp::new(N, N);
    let mut z = vec![0.0; N];
    let out = qp.solve(
        &Problem {
            h: &h,
            g: &g,
            lo: &lo,
            hi: &hi,
            c: &c,
            cl: &cl,
            cu: &cu,
            w,
        },
        &mut z,
        100,
        1e-12,
    );
    assert_eq!(out.status, Status::Optimal, "{out:?}");
    Solved {
        z,
        qp,
        h,
        g,
        c,
        cu,
        lo,
    }
}

/// Stationarity, primal and dual feasibility and complementarity of the soft problem, from
/// the returned solution, slacks and multipliers.
fn check_kkt(w: f64) -> Vec<f64> {
    let Solved {
        z,
        qp,
        h,
        g,
        c,
        cu,
        lo,
    } = solve_soft(w);
    let hi: Vec<f64> = lo.iter().map(|l| -l).collect();
    let m = qp.multipliers();
    let tol = 1e-8;
    for i in 0..N {
        // ∇_z: H z + g − ν_lo + ν_hi + Cᵀ (λ⁺ − λ⁻) = 0
        let mut r = dotv(&h[i * N..(i + 1) * N], &z) + g[i] - m.lower[i] + m.upper[i];
        for k in 0..N {
            r += c[k * N + i] * (m.soft_upper[k] - m.soft_lower[k]);
        }
        assert!(r.abs() < tol, "stationarity in z_{i}: {r}");
        assert!(
            z[i] >= lo[i] - tol && z[i] <= hi[i] + tol,
            "z_{i} = {}",
            z[i]
        );
        assert!(m.lower[i] >= 0.0 && m.upper[i] >= 0.0);
        assert!((m.lower[i] * (z[i] - lo[i])).abs() < tol);
        assert!((m.upper[i] * (hi[i] - z[i])).abs() < tol);
    }
    for k in 0..N {
        let (lam, s) = (m.soft_upper[k], m.slack_upper[k]);
        let viol = dotv(&c[k * N..(k + 1) * N], &z) - cu[k];
        // ∇_s: w − λ⁺ − μ = 0 with μ ≥ 0 the multiplier of s ≥ 0, so 0 ≤ λ⁺ ≤ w
        assert!(lam >= 0.0 && lam <= w + tol * w, "λ⁺_{k} = {lam}, w = {w}");
        assert!(
            s >= -tol && viol - s <= tol,
            "row {k}: slack {s}, violation {viol}"
        );
        assert!(
            (lam * (s - viol)).abs() < tol,
            "row {k}: λ (s − viol) = {}",
            lam * (s - viol)
        );
        assert!(
            ((w - lam) * s).abs() < tol,
            "row {k}: (w − λ) s = {}",
            (w - lam) * s
        );
        // an unbounded side carries no multiplier and no slack
        assert_eq!((m.soft_lower[k], m.slack_lower[k]), (0.0, 0.0));
    }
    z
}

#[test]
fn the_solution_satisfies_the_kkt_conditions_of_the_soft_problem() {
    // a weight below the hard multipliers: the bound is violated, the slacks carry it
    let z = check_kkt(0.01);
    let (_, _, c, e) = condensed(DT, N, X0);
    let vmax = (0..N)
        .map(|k| dotv(&c[k * N..(k + 1) * N], &z) + e[k])
        .fold(f64::MIN, f64::max);
    assert!(vmax > VMAX + 0.01, "the bound was not violated: {vmax}");
    // and above them
    check_kkt(100.0);
}

#[test]
fn above_the_dual_threshold_the_penalty_is_exact() {
    let (h, g, c, e) = condensed(DT, N, X0);
    // the hard problem: velocity rows, then the input bounds
    let mut a: Vec<Vec<f64>> = (0..N).map(|k| c[k * N..(k + 1) * N].to_vec()).collect();
    let mut b: Vec<f64> = e.iter().map(|e| VMAX - e).collect();
    for i in 0..N {
        let mut up = vec![0.0; N];
        up[i] = 1.0;
        a.push(up.clone());
        b.push(UMAX);
        up[i] = -1.0;
        a.push(up);
        b.push(UMAX);
    }
    let (z_hard, lam) = hard_by_enumeration(&h, &g, &a, &b);
    let lam_max = lam[..N].iter().fold(0.0f64, |m, v| m.max(*v));
    assert!(lam_max > 1e-3, "the velocity bound is not active: {lam:?}");
    let Solved { z, qp, .. } = solve_soft(1.5 * lam_max);
    assert!(close(&z, &z_hard, 1e-8), "soft {z:?}, hard {z_hard:?}");
    assert!(qp.multipliers().slack_upper.iter().all(|&s| s.abs() < 1e-9));
    for k in 0..N {
        assert!((qp.multipliers().soft_upper[k] - lam[k]).abs() < 1e-7);
    }
    // below the threshold the solution is not the hard one
    let z = solve_soft(0.5 * lam_max).z;
    assert!(!close(&z, &z_hard, 1e-4), "{z:?}");
}

#[test]
fn without_rows_it_is_the_box_qp() {
    let (h, g, ..) = condensed(DT, N, X0);
    let lo = vec![-0.5; N];
    let hi = vec![0.5; N];
    let mut qp = SoftQp::new(N, 0);
    let mut z = vec![0.0; N];
    let p = Problem {
        h: &h,
        g: &g,
        lo: &lo,
        hi: &hi,
        c: &[],
        cl: &[],
        cu: &[],
        w: 1.0,
    };
    assert_eq!(qp.solve(&p, &mut z, 100, 1e-12).status, Status::Optimal);
    let mut a = Vec::new();
    let mut b = Vec::new();
    for i in 0..N {
        let mut up = vec![0.0; N];
        up[i] = 1.0;
        a.push(up.clone());
        b.push(0.5);
        up[i] = -1.0;
        a.push(up);
        b.push(0.5);
    }
    let (z_hard, _) = hard_by_enumeration(&h, &g, &a, &b);
    assert!(close(&z, &z_hard, 1e-8), "{z:?} {z_hard:?}");
    // bad data is refused
    let bad = Problem { w: 0.0, ..p };
    assert_eq!(qp.solve(&bad, &mut z, 100, 1e-12).status, Status::BadData);
}
