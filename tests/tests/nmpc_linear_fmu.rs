//! The generic NMPC on an FMU with linear equations: the double integrator of the test FMUs
//! (`tests/fmu/di2`, `pos' = vel`, `vel' = force / mass`, mass 1, from (1, 0)) is the model,
//! through the FMU adapter's model role, and the plant. With no bound active, the NMPC's
//! first move must equal the unconstrained finite-horizon LQR's, which this test computes
//! by its own Riccati recursion on the exact discretisation (RK4 is exact here: for a
//! constant force the state is a quadratic polynomial of time).

mod common;

use std::ffi::OsString;
use std::fs;
use std::path::Path;

use common::{artifact, run_in, toml_str, write_file, TempDir, UNPRIVILEGED};

const FMUS: &str = env!("EMB_TEST_FMUS");

const DT: f64 = 0.1;
const N: usize = 10;
const Q: [f64; 2] = [1.0, 0.5];
const QF: [f64; 2] = [5.0, 2.0];
const R: f64 = 0.2;

/// `u_0 = −K_0 x_0` of `min Σ_{k<N} (xᵀ Q x + R u²) + x_Nᵀ Qf x_N` for
/// `x⁺ = A x + B u`, `A = [[1, dt], [0, 1]]`, `B = [dt²/2, dt]`.
fn lqr_first_move(x0: [f64; 2]) -> f64 {
    let a = [[1.0, DT], [0.0, 1.0]];
    let b = [DT * DT / 2.0, DT];
    let mut p = [[QF[0], 0.0], [0.0, QF[1]]];
    let mut k = [0.0; 2];
    for _ in 0..N {
        // K = (R + Bᵀ P B)⁻¹ Bᵀ P A; P = Q + Aᵀ P (A − B K)
        let pb = [
            p[0][0] * b[0] + p[0][1] * b[1],
            p[1][0] * b[0] + p[1][1] * b[1],
        ];
        let s = R + b[0] * pb[0] + b[1] * pb[1];
        for j in 0..2 {
            k[j] = (pb[0] * a[0][j] + pb[1] * a[1][j]) / s;
        }
        let abk = [
            [a[0][0] - b[0] * k[0], a[0][1] - b[0] * k[1]],
            [a[1][0] - b[1] * k[0], a[1][1] - b[1] * k[1]],
        ];
        let mut next = [[Q[0], 0.0], [0.0, Q[1]]];
        for (i, row) in next.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                for m in 0..2 {
                    for n in 0..2 {
                        *v += a[m][i] * p[m][n] * abk[n][j];
                    }
                }
            }
        }
        p = next;
    }
    -(k[0] * x0[0] + k[1] * x0[1])
}

#[test]
fn the_first_move_on_a_linear_fmu_equals_the_finite_horizon_lqr() {
    let dir = TempDir::new("nmpc-linear-fmu");
    let fmu = toml_str(&Path::new(FMUS).join("di2.fmu"));
    let lib = |name: &str| toml_str(&artifact(name));
    let text = format!(
        "[env]\nEMBOCON_FMU_MODEL = {fmu}\nEMBOCON_FMU_SIM = {fmu}\n\
         [plugins]\nmodel = {fmu_lib}\noptimizer = {nmpc}\nobserver = {ekf}\nsimulation = {fmu_lib}\n\
         [cycle]\nperiod_us = 0\nsample_time_s = {DT}\nsteps = 3\n\
         [optimizer]\nparameters = {{ horizon = {N}, sample_time_s = {DT}, substeps = 1, \
         \"q.pos\" = {q0}, \"q.vel\" = {q1}, \"qf.pos\" = {qf0}, \"qf.vel\" = {qf1}, \
         \"r.force\" = {R}, \"rd.force\" = 0.0, \"umin.force\" = -1e3, \"umax.force\" = 1e3 }}\n\
         [observer]\nparameters = {{ sample_time_s = {DT}, substeps = 1 }}\n\
         [output]\nplots = false\n{UNPRIVILEGED}",
        fmu_lib = lib("libembocon_fmu.so"),
        nmpc = lib("libembocon_nmpc.so"),
        ekf = lib("libembocon_ekf.so"),
        q0 = Q[0],
        q1 = Q[1],
        qf0 = QF[0],
        qf1 = QF[1],
    );
    let file = write_file(dir.path(), "run.toml", &text);
    let out = dir.join("out");
    let args: Vec<OsString> = vec!["run".into(), file.into(), "--out".into(), (&out).into()];
    run_in(dir.path(), &args, &[]).expect_code(0);

    let trace = fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    let row: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // Step 0 in the specification's order: the estimate from the first measurement, which
    // the initial state predicts exactly (no force yet), so the estimate is x0 = (1, 0).
    let x = [row[col("x.pos")], row[col("x.vel")]];
    assert!(
        (x[0] - 1.0).abs() < 1e-9 && x[1].abs() < 1e-9,
        "estimate {x:?}"
    );
    let u = row[col("u.force")];
    let lqr = lqr_first_move(x);
    assert!(
        (u - lqr).abs() <= 1e-6 * lqr.abs().max(1.0),
        "NMPC first move {u} against the LQR's {lqr}"
    );
    // Not a vacuous check: the move is far from zero and from the bounds.
    assert!(lqr.abs() > 0.1 && lqr.abs() < 100.0, "LQR move {lqr}");
}
