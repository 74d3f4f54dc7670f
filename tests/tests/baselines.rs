//! The generic baselines through the executive (chapter "Baselines"): the C double
//! integrator's model bound to `libembocon_nmpc.so` and `libembocon_ekf.so` with the
//! `embocon_bind_model` extension, a run file that sets only what it changes (the rest comes
//! from `get*ParameterDefaults`), the defaults in `report.json` and in the trace's comment
//! lines, and a bad value refused at setup in one line.

mod common;

use std::ffi::OsString;
use std::fs;

use common::{artifact, plugin, plugins_table, run_in, write_file, TempDir, UNPRIVILEGED};

fn libs() -> [std::path::PathBuf; 4] {
    [
        plugin("libdi_model.so"),
        artifact("libembocon_nmpc.so"),
        artifact("libembocon_ekf.so"),
        plugin("libdi_sim.so"),
    ]
}

fn run(dir: &TempDir, optimizer: &str) -> (std::path::PathBuf, common::Run) {
    let text = format!(
        "{}[cycle]\nperiod_us = 0\nsteps = 600\nsample_time_s = 0.01\n{UNPRIVILEGED}\
         [optimizer]\nparameters = {{ {optimizer} }}\n\
         [observer]\nparameters = {{ sample_time_s = 0.01, \"r.pos_meas\" = 1e-3 }}\n",
        plugins_table(&libs())
    );
    let file = write_file(dir.path(), "run.toml", &text);
    let out = dir.join("out");
    let args: Vec<OsString> = vec!["run".into(), file.into(), "--out".into(), (&out).into()];
    (out.clone(), run_in(dir.path(), &args, &[]))
}

#[test]
fn a_run_file_sets_only_what_it_changes_and_the_loop_settles() {
    let dir = TempDir::new("baselines-di");
    let (out, r) = run(
        &dir,
        "horizon = 30, sample_time_s = 0.01, substeps = 1, \"q.pos\" = 100.0, \"qf.pos\" = 3000.0, \"qf.vel\" = 300.0, \"umin.force\" = -0.5, \"umax.force\" = 0.5",
    );
    r.expect_code(0);
    let report: serde_json::Value =
        serde_json::from_slice(&fs::read(out.join("report.json")).unwrap()).unwrap();
    let d = &report["parameter_defaults"];
    assert_eq!(d["optimizer"]["horizon"], 20.0, "{d}");
    assert_eq!(d["optimizer"]["qf.pos"], serde_json::Value::Null, "{d}");
    assert_eq!(d["observer"]["r.pos_meas"], 1e-2, "{d}");
    let trace = fs::read_to_string(out.join("GEMSTrace.log")).unwrap();
    for line in [
        "# optimizer parameter horizon=30",
        "# optimizer parameter max_sqp_iter=1",
        "# optimizer parameter r.force=1",
        "# observer parameter r.pos_meas=0.001",
        "# observer parameter p0.vel=1",
    ] {
        assert!(
            trace.lines().any(|l| l == line),
            "no line {line:?} in the trace header"
        );
    }
    // the double integrator from (1, 0) to the origin, the force within its bounds
    let csv = fs::read_to_string(out.join("trace.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    let (pos, force) = (col("x.pos"), col("u.force"));
    assert!(rows.iter().all(|r| r[force].abs() <= 0.5 + 1e-12));
    assert!(
        rows.iter().any(|r| (r[force].abs() - 0.5).abs() < 1e-9),
        "the bound was never active"
    );
    let last = rows.last().unwrap();
    assert!(last[pos].abs() < 0.01, "pos at the end: {}", last[pos]);
}

#[test]
fn a_bad_value_is_refused_at_setup_naming_it() {
    let dir = TempDir::new("baselines-bad");
    let (_, r) = run(&dir, "\"umin.force\" = 3.0, \"umax.force\" = 1.0");
    r.expect_code(2);
    assert!(
        r.stderr.contains("umin.force = 3: is above umax.force = 1"),
        "{}",
        r.stderr
    );
}
