//! `crane.fmu` checked by an FMU importer this project did not write: FMPy (from PyPI,
//! installed by `.ci/run`) simulates it with `fmpy.simulate_fmu`, and its trajectory is
//! compared with `libcrane_sim.so`'s plant (`crane-sim`) for the same inputs. Without FMPy
//! the test says "skipped: no fmpy".

use std::path::{Path, PathBuf};
use std::process::Command;

use crane_physics::{NU, NX};
use crane_sim::{CraneSim, SimConfig};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the repository root")
}

/// Runs `scripts/build-fmu.sh` and returns `target/release/crane.fmu`.
fn build_fmu() -> PathBuf {
    let out = Command::new(root().join("scripts/build-fmu.sh"))
        .output()
        .expect("run scripts/build-fmu.sh");
    assert!(
        out.status.success(),
        "scripts/build-fmu.sh failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let fmu = root().join("target/release/crane.fmu");
    assert!(fmu.is_file(), "no {}", fmu.display());
    fmu
}

/// The test inputs at step `k` (sampled on the 20 ms grid, so that FMPy's linear
/// interpolation gives exactly these values at the communication points).
fn input(k: usize) -> [f64; NU] {
    let t = 0.02 * k as f64;
    [0.8 * (1.5 * t).sin(), 0.5 * (2.0 * t).cos() - 0.2]
}

const STEPS: usize = 250;

const SCRIPT: &str = r#"
import sys
import numpy as np
from fmpy import simulate_fmu
fmu, steps = sys.argv[1], int(sys.argv[2])
t = np.arange(steps + 1) * 0.02
inp = np.array([tuple(r) for r in zip(t, 0.8 * np.sin(1.5 * t), 0.5 * np.cos(2.0 * t) - 0.2)],
               dtype=[('time', np.float64), ('u_cart', np.float64), ('u_winch', np.float64)])
names = ['cart_pos', 'cart_vel', 'cable_len', 'cable_rate', 'swing', 'swing_rate']
res = simulate_fmu(fmu, fmi_type='CoSimulation', start_time=0.0, stop_time=steps * 0.02,
                   step_size=0.02, output_interval=0.02, input=inp, output=names,
                   validate=True)
for row in res:
    print(' '.join(repr(float(row[n])) for n in ['time'] + names))
"#;

#[test]
fn fmpy_simulates_crane_fmu_like_the_crane_plant() {
    let fmu = build_fmu();
    let has_fmpy = Command::new("python3")
        .args(["-c", "import fmpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_fmpy {
        eprintln!("skipped: no fmpy");
        return;
    }
    let out = Command::new("python3")
        .args(["-c", SCRIPT])
        .arg(&fmu)
        .arg(STEPS.to_string())
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "fmpy failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split(' ').map(|v| v.parse().expect("a number")).collect())
        .collect();
    assert_eq!(
        rows.len(),
        STEPS + 1,
        "one row per communication point:\n{text}"
    );
    let mut plant = CraneSim::new(SimConfig::default());
    let mut worst = 0.0_f64;
    for (k, row) in rows.iter().enumerate() {
        assert!(
            (row[0] - 0.02 * k as f64).abs() < 1e-9,
            "time of row {k}: {}",
            row[0]
        );
        let x = plant.state();
        for i in 0..NX {
            let d = (row[1 + i] - x[i]).abs();
            worst = worst.max(d);
            assert!(
                d < 1e-12,
                "step {k}, state {i}: FMPy {} vs libcrane_sim {}",
                row[1 + i],
                x[i]
            );
        }
        plant.advance(&input(k));
    }
    eprintln!("FMPy vs libcrane_sim over {STEPS} steps: largest difference {worst:e}");
    // The trajectory moves: the comparison is not of two resting cranes.
    assert!(
        rows[STEPS][1].abs() > 0.05,
        "the cart moved: {:?}",
        rows[STEPS]
    );
}

/// FMPy's model-exchange simulation (its own CVode integrator on `fmi2GetDerivatives`),
/// with inputs held constant from their start values.
const SCRIPT_ME: &str = r#"
import sys
from fmpy import simulate_fmu
fmu, steps = sys.argv[1], int(sys.argv[2])
names = ['cart_pos', 'cart_vel', 'cable_len', 'cable_rate', 'swing', 'swing_rate']
res = simulate_fmu(fmu, fmi_type='ModelExchange', solver='CVode', relative_tolerance=1e-10,
                   start_time=0.0, stop_time=steps * 0.02, output_interval=0.02,
                   start_values={'u_cart': 0.6, 'u_winch': -0.3}, output=names, validate=True)
for row in res:
    print(' '.join(repr(float(row[n])) for n in ['time'] + names))
"#;

#[test]
fn fmpy_integrates_crane_fmu_in_model_exchange_like_the_crane_plant() {
    let fmu = build_fmu();
    let has_fmpy = Command::new("python3")
        .args(["-c", "import fmpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_fmpy {
        eprintln!("skipped: no fmpy");
        return;
    }
    let steps = 100;
    let out = Command::new("python3")
        .args(["-c", SCRIPT_ME])
        .arg(&fmu)
        .arg(steps.to_string())
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "fmpy failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split(' ').map(|v| v.parse().expect("a number")).collect())
        .collect();
    assert!(rows.len() > steps, "one row per output point:\n{text}");
    let mut plant = CraneSim::new(SimConfig::default());
    let mut worst = 0.0_f64;
    for (k, row) in rows.iter().take(steps + 1).enumerate() {
        assert!((row[0] - 0.02 * k as f64).abs() < 1e-9, "time of row {k}");
        let x = plant.state();
        for i in 0..NX {
            let d = (row[1 + i] - x[i]).abs();
            worst = worst.max(d);
            // CVode at a relative tolerance of 1e-10 against RK4 with 2 ms steps
            assert!(
                d < 1e-6,
                "step {k}, state {i}: FMPy {} vs libcrane_sim {}",
                row[1 + i],
                x[i]
            );
        }
        plant.advance(&[0.6, -0.3]);
    }
    eprintln!(
        "FMPy (model exchange) vs libcrane_sim over {steps} steps: largest difference {worst:e}"
    );
    assert!(rows[steps][1] > 0.05, "the cart moved: {:?}", rows[steps]);
}
