//! The Van der Pol FMU of the test FMUs (`tests/fmu/vdp2`, zipped as `vanderpol.fmu`):
//! the FMU adapter's model role computes its outputs (`getOutputs`, the measurement
//! extension), and `config/vanderpol-fmu.toml` (the FMU as model and plant, the generic
//! NMPC and EKF) regulates it to the origin from (2, 0) with |u| <= 1. The plant's
//! trajectory is checked against FMPy's `simulate_fmu` fed the same inputs, when FMPy is
//! installed.

mod common;

use std::ffi::OsString;
use std::fs;
use std::path::Path;
use std::process::Command;

use common::{artifact, run_in, toml_str, write_file, TempDir, UNPRIVILEGED};
use embocon_fmu::settings::Settings;
use embocon_fmu::FmuModel;
use embocon_sdk::{Model, ModelOutputs};

const FMUS: &str = env!("EMB_TEST_FMUS");

fn model(text: &str) -> FmuModel {
    let s = Settings::parse(text, &Path::new(FMUS).join("settings.toml")).expect("settings");
    FmuModel::open(s, "the test").expect("open the model")
}

#[test]
fn the_model_role_sets_states_and_inputs_and_reads_the_outputs() {
    // FMI 2.0: y = x1, whatever the input.
    let m = model("fmu = \"vanderpol.fmu\"\n");
    assert_eq!(m.output_name(0), "x1_meas");
    let mut y = [f64::NAN];
    m.outputs(&[0.3, -0.7], &[0.5], &mut y).unwrap();
    assert_eq!(y, [0.3]);
    m.outputs(&[-1.25, 4.0], &[-1.0], &mut y).unwrap();
    assert_eq!(y, [-1.25], "the outputs follow the states set last");
    // FMI 3.0 with arrays: lin3's y = x (its origin is zero outside events).
    let m = model(
        "fmu = \"lin3.fmu\"\n[start]\nn = 3\nx = [1.0, 2.0, 3.0]\n\
         A = [-1.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, -3.0]\nb = [1.0, 1.0, 1.0]\n",
    );
    let mut y = [f64::NAN; 3];
    m.outputs(&[0.5, -1.5, 2.5], &[1.0], &mut y).unwrap();
    assert_eq!(y, [0.5, -1.5, 2.5]);
}

/// One trace.csv as named columns.
struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Csv {
    fn read(path: &Path) -> Csv {
        let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        Csv { header, rows }
    }
    fn col(&self, name: &str) -> Vec<f64> {
        let i = self
            .header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header));
        self.rows.iter().map(|r| r[i]).collect()
    }
}

/// `config/vanderpol-fmu.toml` with this build's libraries and test FMU, as fast as it
/// goes and unprivileged; returns the run folder.
fn run_config(dir: &TempDir) -> std::path::PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut text = fs::read_to_string(root.join("config/vanderpol-fmu.toml")).unwrap();
    let fmu = toml_str(&Path::new(FMUS).join("vanderpol.fmu"));
    let edits = [
        (
            "\"${CONFIG_DIR}/../target/release/vanderpol.fmu\"".to_string(),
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
        ("period_us = 50000".to_string(), "period_us = 0".to_string()),
    ];
    for (from, to) in edits {
        assert!(
            text.contains(&from),
            "config/vanderpol-fmu.toml has no {from}"
        );
        text = text.replace(&from, &to);
    }
    text.push_str(UNPRIVILEGED);
    let file = write_file(dir.path(), "run.toml", &text);
    let out = dir.join("out");
    let args: Vec<OsString> = vec!["run".into(), file.into(), "--out".into(), (&out).into()];
    run_in(dir.path(), &args, &[]).expect_code(0);
    out
}

#[test]
fn the_generic_plugins_regulate_the_fmu_to_the_origin_and_fmpy_agrees() {
    let dir = TempDir::new("vanderpol-fmu");
    let out = run_config(&dir);
    // The plant's first sample is taken at setup with the initial input (the FMU's start
    // value of u, 0); then cycle k applies trace.csv's u of row k, and truth.csv's row k is
    // the state after it. So the plant's states at t = 2 dt, 3 dt, ... are truth.csv's rows
    // and its inputs from t = 0 are 0 and then trace.csv's.
    let truth = Csv::read(&out.join("truth.csv"));
    let mut u = vec![0.0];
    u.extend(Csv::read(&out.join("trace.csv")).col("u.u"));
    let (x1, x2) = (truth.col("true_x1"), truth.col("true_x2"));
    assert_eq!(x1.len() + 1, u.len(), "one plant state per step");
    assert!(u.iter().all(|v| v.abs() <= 1.0 + 1e-12), "|u| <= 1");
    assert!(
        u.iter().any(|v| (v.abs() - 1.0).abs() < 1e-9),
        "the input bound was never active"
    );
    let norm: Vec<f64> = x1.iter().zip(&x2).map(|(a, b)| a.hypot(*b)).collect();
    let first = norm
        .iter()
        .position(|n| *n < 0.01)
        .unwrap_or_else(|| panic!("|x| never below 0.01; at the end {}", norm.last().unwrap()));
    assert!(
        first < norm.len() / 2,
        "reached |x| < 0.01 only at step {first}"
    );
    let stray = norm[first..].iter().position(|n| *n >= 0.01);
    assert_eq!(stray.map(|k| k + first), None, "|x| left the 0.01 ball");

    fmpy_agrees(&dir, &x1, &x2, &u);
}

/// The first 200 steps of the plant against FMPy's co-simulation of the same FMU, fed the
/// inputs of the run step by step (`u[k]` held from t = k dt; `x1`, `x2` from t = 2 dt).
fn fmpy_agrees(dir: &TempDir, x1: &[f64], x2: &[f64], u: &[f64]) {
    let has = Command::new("python3")
        .args(["-c", "import fmpy"])
        .status()
        .is_ok_and(|s| s.success());
    if !has {
        eprintln!("skipped: no fmpy");
        return;
    }
    const STEPS: usize = 200;
    let inputs: Vec<String> = u[..STEPS].iter().map(|v| format!("{v:e}")).collect();
    let script = format!(
        r#"import sys
import numpy as np
from fmpy import simulate_fmu
dt = 0.05
u = [{}]
rows = []
for k, v in enumerate(u):
    if k > 0:
        rows.append((k * dt, u[k - 1]))
    rows.append((k * dt, v))
signal = np.array(rows, dtype=[("time", np.float64), ("u", np.float64)])
r = simulate_fmu(sys.argv[1], fmi_type="CoSimulation", start_time=0.0, stop_time={STEPS} * dt,
                 step_size=dt, output_interval=dt, input=signal, output=["x1", "x2"])
for row in r:
    print("%.17g,%.17g,%.17g" % (row["time"], row["x1"], row["x2"]))
"#,
        inputs.join(", ")
    );
    let py = write_file(dir.path(), "fmpy_loop.py", &script);
    let o = Command::new("python3")
        .arg(&py)
        .arg(Path::new(FMUS).join("vanderpol.fmu"))
        .output()
        .expect("python3");
    assert!(
        o.status.success(),
        "FMPy failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rows: Vec<Vec<f64>> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() > STEPS, "FMPy gave {} rows", rows.len());
    // 200 steps: FMPy's rows 0 to 200, the plant's states from row 2 (truth.csv's 0 to 198)
    assert_eq!((rows[0][1], rows[0][2]), (2.0, 0.0), "FMPy's x0");
    for k in 0..STEPS - 1 {
        let (t, a, b) = (rows[k + 2][0], rows[k + 2][1], rows[k + 2][2]);
        assert!(
            (t - (k + 2) as f64 * 0.05).abs() < 1e-9,
            "FMPy row {} at t = {t}",
            k + 2
        );
        assert!(
            (a - x1[k]).abs() <= 1e-6 && (b - x2[k]).abs() <= 1e-6,
            "step {k}: rt-runner ({}, {}), FMPy ({a}, {b})",
            x1[k],
            x2[k]
        );
    }
}
