//! The MPC's own QP solver against a well-kept one: the QPs of a closed loop (noise, a
//! heavier payload, setpoint steps, so that the input bounds are active in many of them)
//! are recorded and solved again by Clarabel, an interior-point solver; the solutions
//! agree: the solutions the controller applied (warm-started, as in the loop), and the
//! solutions of the same QPs from a cold start and from every variable at its upper bound
//! (so that bounds must be released as well as added).
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use crane_mpc::boxqp::{BoxQp, Status};
use crane_tests::{Loop, Scenario};
use embocon_sdk::{Model, Observer, Optimizer, Simulation};

/// A recorded QP: `min 1/2 z'Hz + g'z, lo <= z <= hi`, and the MPC's solution.
struct Recorded {
    n: usize,
    h: Vec<f64>,
    g: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    ours: Vec<f64>,
}

fn record(steps: usize) -> Vec<Recorded> {
    let s = Scenario::default().with_noise_and_mismatch(1.1);
    let mut lp = Loop::new(&s).expect("plugins");
    let mut rng = crane_physics::NormalRng::new(11);
    let (mut u, mut y, mut x, mut p) = ([0.0; 2], [0.0; 3], [0.0; 6], [0.0; 8]);
    lp.model.initial_inputs(&mut u).unwrap();
    lp.sim.step(&u, &mut y, &mut p).unwrap();
    lp.model.initial_state(&u, &y, &mut x).unwrap();
    let mut out = Vec::new();
    for k in 0..steps {
        if k % 150 == 0 {
            let mut c = *lp.mpc_ctx.config();
            c.setpoint = [[1.0, 1.5], [-0.5, 0.6], [0.8, 2.0]][(k / 150) % 3];
            lp.mpc
                .set_parameters(&mut lp.mpc_ctx, &c.to_array())
                .unwrap();
        }
        let xp = x;
        lp.ekf.step(&mut lp.ekf_ctx, &u, &y, &xp, &mut x).unwrap();
        let up = u;
        lp.mpc.step(&mut lp.mpc_ctx, &x, &up, &mut u).unwrap();
        let q = lp.mpc_ctx.last_qp();
        out.push(Recorded {
            n: q.n,
            h: q.hessian.to_vec(),
            g: q.linear.to_vec(),
            lo: q.lower.to_vec(),
            hi: q.upper.to_vec(),
            ours: q.solution.to_vec(),
        });
        lp.sim.step(&u, &mut y, &mut p).unwrap();
        for (v, sd) in y.iter_mut().zip(Scenario::DEMO_NOISE) {
            *v += sd * rng.standard_normal();
        }
    }
    out
}

/// Clarabel's solution of a recorded QP (`z + s = hi`, `-z + s = -lo`, `s >= 0`).
fn clarabel_solve(q: &Recorded) -> Vec<f64> {
    let n = q.n;
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(q.h[i * n + j]);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let a = CscMatrix::new(
        2 * n,
        n,
        (0..=n).map(|j| 2 * j).collect(),
        (0..n).flat_map(|j| [j, n + j]).collect(),
        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let b: Vec<f64> =
        q.hi.iter()
            .copied()
            .chain(q.lo.iter().map(|v| -v))
            .collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .unwrap();
    let mut solver =
        DefaultSolver::new(&p, &q.g, &a, &b, &[NonnegativeConeT(2 * n)], settings).unwrap();
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    solver.solution.x.clone()
}

fn cost(q: &Recorded, z: &[f64]) -> f64 {
    let n = q.n;
    (0..n)
        .map(|i| q.g[i] * z[i] + 0.5 * z[i] * (0..n).map(|j| q.h[i * n + j] * z[j]).sum::<f64>())
        .sum()
}

#[test]
fn the_active_set_solutions_agree_with_clarabel_on_600_closed_loop_qps_from_three_starts() {
    let qps = record(600);
    let mut with_active_bounds = 0;
    let mut worst = 0.0f64;
    for (k, q) in qps.iter().enumerate() {
        let reference = clarabel_solve(q);
        let tol = 1e-5 * (1.0 + q.hi.iter().chain(&q.lo).fold(0.0f64, |m, v| m.max(v.abs())));
        let active = (0..q.n)
            .filter(|&i| q.ours[i] <= q.lo[i] || q.ours[i] >= q.hi[i])
            .count();
        with_active_bounds += usize::from(active > 0);
        let mut solver = BoxQp::new(&q.h, q.n).expect("positive definite");
        let mut cold = vec![0.0; q.n];
        let mut from_upper = q.hi.clone();
        for z in [&mut cold, &mut from_upper] {
            let out = solver.solve(&q.g, &q.lo, &q.hi, z, 1000, 1e-9);
            assert_eq!(out.status, Status::Optimal, "step {k}");
        }
        for (start, z) in [("warm", &q.ours), ("cold", &cold), ("upper", &from_upper)] {
            for i in 0..q.n {
                assert!(
                    z[i] >= q.lo[i] && z[i] <= q.hi[i],
                    "step {k} ({start}): z[{i}] = {} outside [{}, {}]",
                    z[i],
                    q.lo[i],
                    q.hi[i]
                );
                let d = (z[i] - reference[i]).abs();
                worst = worst.max(d);
                assert!(
                    d <= tol,
                    "step {k} ({start}): z[{i}] = {} vs Clarabel's {}",
                    z[i],
                    reference[i]
                );
            }
            // never worse than the interior-point solution (which is feasible to 1e-10)
            let (c_ours, c_ref) = (cost(q, z), cost(q, &reference));
            assert!(
                c_ours <= c_ref + 1e-8 * (1.0 + c_ref.abs()),
                "step {k} ({start}): cost {c_ours} vs {c_ref}"
            );
        }
    }
    // the comparison covers the hard cases: QPs whose solution has active bounds
    assert!(
        with_active_bounds >= 60,
        "{with_active_bounds} QPs with active bounds"
    );
    eprintln!(
        "600 QPs, {with_active_bounds} with active bounds, max |z - z_clarabel| = {worst:.2e}"
    );
}
