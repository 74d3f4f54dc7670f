//! `config/crane-fmu-generic.toml`: `crane.fmu` (built by `scripts/build-fmu.sh`) as the
//! model, through the FMU adapter's model role and the FMU's model-exchange interface, and
//! as the plant, through co-simulation; the generic NMPC and EKF move it to the setpoint,
//! with KPIs and `report.html`.

mod common;

use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{artifact, run_in, toml_str, write_file, TempDir, UNPRIVILEGED};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Runs `scripts/build-fmu.sh` and returns `target/release/crane.fmu`.
fn build_fmu() -> PathBuf {
    let out = Command::new(root().join("scripts/build-fmu.sh"))
        .output()
        .expect("run scripts/build-fmu.sh");
    assert!(
        out.status.success(),
        "scripts/build-fmu.sh failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    root().join("target/release/crane.fmu")
}

#[test]
fn the_generic_plugins_move_crane_fmu_to_the_setpoint() {
    let fmu = toml_str(&build_fmu());
    let dir = TempDir::new("crane-fmu-generic");
    let mut text = fs::read_to_string(root().join("config/crane-fmu-generic.toml")).unwrap();
    let edits = [
        (
            "\"${CONFIG_DIR}/../target/release/crane.fmu\"".to_string(),
            fmu,
        ),
        (
            "\"../target/release/libembocon_fmu.so\"".to_string(),
            toml_str(&artifact("libembocon_fmu.so")),
        ),
        (
            "\"../target/release/libembocon_nmpc.so\"".to_string(),
            toml_str(&artifact("libembocon_nmpc.so")),
        ),
        (
            "\"../target/release/libembocon_ekf.so\"".to_string(),
            toml_str(&artifact("libembocon_ekf.so")),
        ),
        ("period_us = 20000".to_string(), "period_us = 0".to_string()),
    ];
    for (from, to) in edits {
        assert!(
            text.contains(&from),
            "config/crane-fmu-generic.toml has no {from}"
        );
        text = text.replace(&from, &to);
    }
    text.push_str(UNPRIVILEGED);
    let file = write_file(dir.path(), "run.toml", &text);
    let out = dir.join("out");
    let args: Vec<OsString> = vec!["run".into(), file.into(), "--out".into(), (&out).into()];
    run_in(dir.path(), &args, &[]).expect_code(0);
    assert!(out.join("report.html").is_file(), "no report.html");
    let report: serde_json::Value =
        serde_json::from_slice(&fs::read(out.join("report.json")).unwrap()).unwrap();
    let kpi = &report["kpi"];
    for signal in ["cart_pos", "cable_len"] {
        let settled = kpi[format!("track.{signal}.settling_time_s")].as_f64();
        assert!(
            settled.is_some_and(|t| t < 9.0),
            "{signal} did not settle within 9 s: {kpi}"
        );
    }
    // the true state at the end: at the setpoint, the payload at rest below the cart
    let truth = fs::read_to_string(out.join("truth.csv")).unwrap();
    let header: Vec<&str> = truth.lines().next().unwrap().split(',').collect();
    let last: Vec<f64> = truth
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let at = |n: &str| {
        last[header
            .iter()
            .position(|h| *h == n)
            .unwrap_or_else(|| panic!("{n}"))]
    };
    assert!(
        (at("true_cart_pos") - 1.0).abs() < 0.01,
        "cart at {}",
        at("true_cart_pos")
    );
    assert!(
        (at("true_cable_len") - 1.5).abs() < 0.01,
        "cable at {}",
        at("true_cable_len")
    );
    assert!(at("true_swing").abs() < 0.01, "swing {}", at("true_swing"));
}
