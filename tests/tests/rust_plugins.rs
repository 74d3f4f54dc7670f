//! Rust plugins under the executive, judged from the outside through the `rt-runner` binary:
//!
//! * a Rust plugin that panics (`librust_panic_plugin.so`, crate `tests/rust-panic-plugin`):
//!   the SDK turns the panic into its code -99, and the executive stops cleanly on it (issue 6,
//!   row "a Rust plugin panics"), in `run` and in GEMS's `-r` mode;
//! * the crane plugins (`libcrane_*.so`) pass the connection test (`rt-runner check`);
//! * the crane closed loop through the executive reaches the setpoint with bounded swing, and
//!   the EKF tracks the true state, with and without measurement noise, with and without a
//!   payload mismatch (issue 5, items 9 and 12);
//! * the same seed gives the same trace and `truth.csv`, bit for bit; another seed does not;
//! * `opt_details.csv` holds `details_horizon` rows for every step.
//!
//! The binary and the plugin libraries are not dependencies of this test crate: build them
//! first with `cargo build --workspace` (same profile and target folder as the tests). Every
//! run uses `[realtime] policy = "other"` without memory locking or `cpu_dma_latency`, so no
//! privileges are needed.

mod common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{
    artifact, check_complete_finite_trace, data_rows, output_of, output_ok, plugins_table, read,
    report, rt_runner_command, write_file, Run, TempDir, UNPRIVILEGED,
};

// ---------------------------------------------------------------------------------------
// Where things are, and running the binary.
// ---------------------------------------------------------------------------------------

/// The test plugin set of `tests/rust-panic-plugin`: one library for all four roles.
fn panic_plugin() -> [PathBuf; 4] {
    let lib = artifact("librust_panic_plugin.so");
    [lib.clone(), lib.clone(), lib.clone(), lib]
}

/// The crane plugins: model, optimizer, observer, simulation.
fn crane() -> [PathBuf; 4] {
    [
        artifact("libcrane_model.so"),
        artifact("libcrane_mpc.so"),
        artifact("libcrane_ekf.so"),
        artifact("libcrane_sim.so"),
    ]
}

/// Runs `rt-runner args...` in `cwd` with `env` added to an environment cleared of the
/// variables that would change the plugins' or the panic hook's behaviour.
fn rt_runner_in(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Run {
    let mut c = rt_runner_command();
    c.current_dir(cwd)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_PANIC_AT")
        .env_remove("RUST_PANIC_IN")
        .env_remove("CRANE_SIM_CONFIG")
        .envs(env.iter().copied());
    output_of(c, args)
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// `rt-runner run <dir>/<name>.toml --out <dir>/<name>`; returns the output folder.
fn run_file(dir: &TempDir, name: &str, text: &str) -> (PathBuf, Run) {
    let file = write_file(dir.path(), &format!("{name}.toml"), text);
    let out = dir.join(name);
    let run = rt_runner_in(
        dir.path(),
        &["run", path_str(&file), "--out", path_str(&out)],
        &[],
    );
    (out, run)
}

// ---------------------------------------------------------------------------------------
// The files a run writes.
// ---------------------------------------------------------------------------------------

/// The values of a trace row (without the step number).
fn row_values(row: &str) -> Vec<f64> {
    row.split('\t')
        .skip(1)
        .filter(|f| !f.is_empty())
        .map(|f| f.parse().unwrap_or_else(|_| panic!("{f:?} in {row:?}")))
        .collect()
}

/// A CSV file of numbers: its header and rows (the first column, the step, included).
fn read_csv(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = read(path);
    let mut lines = text.lines();
    let header = lines.next().expect("a header line").to_string();
    let width = header.split(',').count();
    let rows = lines
        .map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|f| {
                    f.parse()
                        .unwrap_or_else(|_| panic!("{}: {f:?} in {l:?}", path.display()))
                })
                .collect();
            assert_eq!(
                v.len(),
                width,
                "{}: {l:?} has not {width} fields",
                path.display()
            );
            v
        })
        .collect();
    (header, rows)
}

// ---------------------------------------------------------------------------------------
// A Rust plugin panics.
// ---------------------------------------------------------------------------------------

/// Values per row of the panic plugin's trace: x, y, u, p (one each).
const PANIC_PLUGIN_VALUES: usize = 4;

/// The SDK's code for a panic (`embocon_sdk::ErrorCode::PANIC`, plugins/README.md).
const SDK_PANIC_CODE: &str = "-99";

/// A 100-step run of the panic plugin at a 1 ms period with `env` in its `[env]` table.
fn panic_plugin_run(dir: &TempDir, name: &str, env: &str, extra: &str) -> (PathBuf, Run) {
    let text = format!(
        "[env]\n{env}{}[cycle]\nperiod_us = 1000\nsteps = 100\n{UNPRIVILEGED}{extra}",
        plugins_table(&panic_plugin())
    );
    run_file(dir, name, &text)
}

/// The run's error line on stderr (`rt-runner: ...`), besides the panic hook's lines.
fn runner_error_line(run: &Run) -> &str {
    let lines: Vec<&str> = run
        .stderr
        .lines()
        .filter(|l| {
            l.starts_with("rt-runner:")
                && !l.starts_with("rt-runner: warning:")
                && !l.starts_with("rt-runner: safe stop:")
        })
        .collect();
    assert_eq!(
        lines.len(),
        1,
        "not one rt-runner error line:\n{}",
        run.stderr
    );
    lines[0]
}

/// The panic reaches the user as the SDK's code, named with function and step; steps
/// 0-48 are on disk exactly as in a run without the panic.
fn a_panic_in(function: &str, role: &str) {
    let dir = TempDir::new(&format!("panic-{function}"));
    let (ref_out, reference) = panic_plugin_run(&dir, "reference", "", "");
    reference.expect_code(0);
    let ref_trace = read(&ref_out.join("GEMSTrace.log"));
    assert_eq!(
        check_complete_finite_trace(&ref_trace, PANIC_PLUGIN_VALUES),
        100
    );

    // The plant prints the controls of its calls from 49 (step 48; call 0 is the setup
    // sample) on.
    let env = format!(
        "RUST_PANIC_AT = \"49\"\nRUST_PANIC_IN = \"{function}\"\nRUST_PLANT_PRINT_FROM = \"49\"\n"
    );
    let (out, run) = panic_plugin_run(&dir, "panic", &env, "");
    run.expect_code(1);
    let line = runner_error_line(&run);
    for what in [function, "step 49", SDK_PANIC_CODE, role] {
        assert!(line.contains(what), "{what:?} not named: {line}");
    }
    // The standard panic hook of the plugin's own std printed the panic message, without a
    // backtrace (RUST_BACKTRACE is unset).
    assert!(
        run.stderr
            .contains(&format!("rust-panic-plugin: {function} panics on call 49")),
        "no panic message on stderr:\n{}",
        run.stderr
    );
    assert!(
        !run.stderr.contains("stack backtrace"),
        "a backtrace reached the user:\n{}",
        run.stderr
    );

    let trace = read(&out.join("GEMSTrace.log"));
    assert_eq!(check_complete_finite_trace(&trace, PANIC_PLUGIN_VALUES), 49);
    assert_eq!(data_rows(&trace), data_rows(&ref_trace)[..49].to_vec());
    let (_, truth) = read_csv(&out.join("truth.csv"));
    assert_eq!(truth.len(), 49, "truth.csv rows");

    let rep = report(&out);
    assert_eq!(rep["stop_reason"], "error", "{rep:#}");
    assert_eq!(rep["cycles"], 49);
    assert_eq!(rep["last_step"], 48);
    let detail = rep["stop_detail"].as_str().expect("stop_detail");
    for what in [function, "step 49", SDK_PANIC_CODE] {
        assert!(
            detail.contains(what),
            "{what:?} not in stop_detail {detail:?}"
        );
    }
    // Safe stop: by default the controls the plant last accepted, those of step 48 (its
    // call 49), applied by one more call, 50, and reported.
    let u48 = row_values(data_rows(&trace)[48])[2];
    let received: Vec<&str> = run
        .stderr
        .lines()
        .filter_map(|l| l.strip_prefix("rust-panic-plugin: makeSimStep call "))
        .collect();
    let drive = |call: &str| -> f64 {
        received
            .iter()
            .find_map(|l| l.strip_prefix(&format!("{call}: drive = ")))
            .unwrap_or_else(|| panic!("the plant never got call {call}:\n{}", run.stderr))
            .parse()
            .expect("a number")
    };
    assert_eq!(received.len(), 2, "plant calls from 49 on: {received:?}");
    let accepted = drive("49");
    assert!(
        (accepted - u48).abs() <= 1e-5,
        "the plant's call 49 got {accepted}, the trace's u at step 48 is {u48}"
    );
    assert_eq!(drive("50"), accepted, "the safe stop's call");
    let safe = rep["safe_input"]
        .as_array()
        .unwrap_or_else(|| panic!("no safe_input in {rep:#}"));
    assert_eq!(safe.len(), 1);
    assert_eq!(safe[0].as_f64(), Some(accepted), "{rep:#}");
}

#[test]
fn a_rust_observer_that_panics_at_step_49_stops_the_run_with_the_sdk_code() {
    a_panic_in("makeObsStep", "observer");
}

#[test]
fn a_rust_optimizer_that_panics_at_step_49_stops_the_run_with_the_sdk_code() {
    a_panic_in("makeOptStep", "optimizer");
}

#[test]
fn a_rust_panic_in_gems_mode_stops_with_steps_0_to_48_on_disk() {
    let dir = TempDir::new("panic-gems");
    let lib = panic_plugin()[0].clone();
    let lib = path_str(&lib);
    let args = ["-r", lib, lib, lib, lib, "100"];
    let ref_dir = dir.join("reference");
    let panic_dir = dir.join("panic");
    for d in [&ref_dir, &panic_dir] {
        fs::create_dir(d).expect("create a run folder");
    }
    rt_runner_in(&ref_dir, &args, &[]).expect_code(0);
    let ref_trace = read(&ref_dir.join("GEMSTrace.log"));
    assert_eq!(
        check_complete_finite_trace(&ref_trace, PANIC_PLUGIN_VALUES),
        100
    );

    let run = rt_runner_in(&panic_dir, &args, &[("RUST_PANIC_AT", "49")]);
    run.expect_code(1);
    let line = runner_error_line(&run);
    for what in ["makeObsStep", "step 49", SDK_PANIC_CODE] {
        assert!(line.contains(what), "{what:?} not named: {line}");
    }
    let trace = read(&panic_dir.join("GEMSTrace.log"));
    assert_eq!(check_complete_finite_trace(&trace, PANIC_PLUGIN_VALUES), 49);
    assert_eq!(data_rows(&trace), data_rows(&ref_trace)[..49].to_vec());
}

#[test]
fn a_bad_panic_setting_fails_at_setup_with_the_plugins_message() {
    let dir = TempDir::new("panic-bad-env");
    let (out, run) = panic_plugin_run(&dir, "bad", "RUST_PANIC_AT = \"soon\"\n", "");
    run.expect_code(2);
    assert!(
        run.stderr
            .contains("rust-panic-plugin: RUST_PANIC_AT=\"soon\": not a call index"),
        "{}",
        run.stderr
    );
    assert!(
        !out.exists(),
        "a run that failed at setup left {}",
        out.display()
    );
}

// ---------------------------------------------------------------------------------------
// The connection test.
// ---------------------------------------------------------------------------------------

fn check(libs: &[PathBuf; 4], env: &[(&str, &str)]) -> Run {
    let dir = TempDir::new("rust-check");
    rt_runner_in(
        dir.path(),
        &[
            "check",
            "--model",
            path_str(&libs[0]),
            "--optimizer",
            path_str(&libs[1]),
            "--observer",
            path_str(&libs[2]),
            "--simulation",
            path_str(&libs[3]),
        ],
        env,
    )
}

fn no_missing_function(run: &Run) {
    for line in run.stdout.lines().chain(run.stderr.lines()) {
        assert!(
            !line.contains("missing"),
            "a function is missing: {line}\n--- stdout\n{}",
            run.stdout
        );
    }
}

#[test]
fn the_crane_plugins_pass_the_connection_test_with_no_missing_function() {
    let run = check(&crane(), &[]);
    run.expect_code(0);
    no_missing_function(&run);
    assert!(
        run.stdout.contains("connection test passed"),
        "{}",
        run.stdout
    );
}

#[test]
fn the_panic_plugin_is_a_complete_set_and_its_panic_fails_the_connection_test() {
    let libs = panic_plugin();
    let run = check(&libs, &[]);
    run.expect_code(0);
    no_missing_function(&run);

    // The first makeObsStep of the test panics: the SDK's code is reported and the
    // connection test fails, since makeObsStep is required.
    let run = check(&libs, &[("RUST_PANIC_AT", "0")]);
    run.expect_code(1);
    let line = run
        .stdout
        .lines()
        .find(|l| l.contains("- makeObsStep():"))
        .unwrap_or_else(|| panic!("no makeObsStep line:\n{}", run.stdout));
    assert!(
        line.contains("failed") && line.contains(SDK_PANIC_CODE),
        "{line}"
    );
    assert!(run.stderr.contains("makeObsStep failed"), "{}", run.stderr);
}

// ---------------------------------------------------------------------------------------
// The crane closed loop through the executive.
// ---------------------------------------------------------------------------------------

/// The crane's sample period (plant, MPC and EKF defaults), s.
const DT: f64 = 0.02;
/// The MPC's default setpoint: cart 1 m, cable 1.5 m.
const SETPOINT: [f64; 2] = [1.0, 1.5];
/// The demo's measurement noise (config/crane.toml), per output.
const NOISE: [f64; 3] = [0.002, 0.002, 0.005];
/// Values per trace row: x (6), y (3), u (2), p (8).
const CRANE_VALUES: usize = 19;

/// Settling: from this time on the true cart position, cable length and swing stay within
/// the tolerances below. plugins/README.md measured 5.1 s (1 cm) and 4.2 s (2 cm, noise and
/// mismatch); under the executive 5.2 s and 3.6 s.
const SETTLE_S: f64 = 6.0;
/// Settling tolerance without noise: 1 cm and 0.01 rad (README: 1 cm / 0.01 rad).
const SETTLE_TOL: f64 = 0.01;
/// Settling tolerance with noise: 2 cm and 0.02 rad (README: 2 cm / 0.02 rad).
const SETTLE_TOL_NOISY: f64 = 0.02;
/// Mean error over the last 2 s without noise (README: < 1 mm; measured 0.3 mm).
const FINAL_MEAN_TOL: f64 = 1e-3;
/// Mean error over the last 2 s with noise (README: < 3 mm; measured 0.2 mm).
const FINAL_MEAN_TOL_NOISY: f64 = 3e-3;
/// Largest swing, rad (README: < 0.2 rad; measured 0.17).
const MAX_SWING: f64 = 0.25;
/// The EKF's largest error after the first second per state (cart m, m/s, cable m, m/s,
/// swing rad, rad/s): README's figures (6 mm, 0.04, 6 mm, 0.03, 12 mrad, 0.05) with 50 %
/// margin; measured under the executive 2.6 mm, 0.016, 2.5 mm, 0.012, 6 mrad, 0.022 with
/// noise and mismatch.
const MAX_EST_ERROR: [f64; 6] = [0.009, 0.06, 0.009, 0.045, 0.018, 0.075];
/// The EKF's largest error with plant = model and no noise: exact up to the trace's
/// 5-decimal rounding (measured 5e-6).
const MAX_EST_ERROR_EXACT: f64 = 2e-5;

/// One crane run's settings.
#[derive(Clone, Copy, Debug)]
struct Crane {
    /// The plant's payload (the model's is 1 kg).
    payload_mass: f64,
    /// The demo's measurement noise on.
    noise: bool,
    seed: u64,
    steps: usize,
    period_us: u64,
    details_horizon: usize,
    /// The plant: `crane.fmu` through `libembocon_fmu.so` instead of `libcrane_sim.so`.
    fmu: bool,
}

impl Crane {
    const NOMINAL: Crane = Crane {
        payload_mass: 1.0,
        noise: false,
        seed: 7,
        steps: 500,
        period_us: 20_000,
        details_horizon: 0,
        fmu: false,
    };

    fn noisy(self) -> Crane {
        Crane {
            noise: true,
            ..self
        }
    }

    /// The plant is `crane.fmu` (built by `scripts/build-fmu.sh`) through the FMU adapter.
    fn fmu(self) -> Crane {
        Crane { fmu: true, ..self }
    }

    fn payload(self, payload_mass: f64) -> Crane {
        Crane {
            payload_mass,
            ..self
        }
    }
}

/// What a crane run left.
struct CraneRun {
    out: PathBuf,
    trace: String,
    /// Per step: x (6), y (3), u (2), p (8).
    rows: Vec<Vec<f64>>,
    /// `truth.csv` rows: step, 6 true states, 8 true parameters.
    truth: Vec<Vec<f64>>,
}

impl CraneRun {
    fn x(&self, k: usize) -> &[f64] {
        &self.rows[k][0..6]
    }
    fn y(&self, k: usize) -> &[f64] {
        &self.rows[k][6..9]
    }
    fn u(&self, k: usize) -> &[f64] {
        &self.rows[k][9..11]
    }
    /// The true state after step `k`'s `makeSimStep`, at time `(k + 1) * DT`.
    fn x_true(&self, k: usize) -> &[f64] {
        &self.truth[k][1..7]
    }
}

/// Runs the crane with `c` in `dir` under `name`, expecting a normal end.
fn run_crane(dir: &TempDir, name: &str, c: Crane) -> CraneRun {
    let (plant, env_key) = if c.fmu {
        let names = "\"cart_mass\", \"payload_mass\", \"winch_mass\", \"cart_damping\", \
                     \"winch_damping\", \"swing_damping\", \"cart_gain\", \"winch_gain\"";
        // A co-simulation FMU without derivatives in its ModelStructure: name the states.
        let states = "\"cart_pos\", \"cart_vel\", \"cable_len\", \"cable_rate\", \"swing\", \
                      \"swing_rate\"";
        let file = write_file(
            dir.path(),
            &format!("{name}-plant.conf"),
            &format!(
                "# the crane plant as an FMU: from rest at cart 0 m, cable 0.5 m\n\
                 fmu = '{}'\nstep_s = 0.02\nparameters = [{names}]\nstates = [{states}]\n[start]\n\
                 payload_mass = {:?}\ncart_pos = 0.0\ncable_len = 0.5\n",
                path_str(&crane_fmu()),
                c.payload_mass
            ),
        );
        (file, "EMBOCON_FMU_SIM")
    } else {
        let file = write_file(
            dir.path(),
            &format!("{name}-plant.conf"),
            &format!(
                "# the crane plant of rust_plugins.rs: from rest at cart 0 m, cable 0.5 m\n\
                 sample_period_s = 0.02\nsubsteps = 10\npayload_mass = {:?}\n\
                 init_cart_pos = 0.0\ninit_cable_len = 0.5\n",
                c.payload_mass
            ),
        );
        (file, "CRANE_SIM_CONFIG")
    };
    let mut libs = crane();
    if c.fmu {
        libs[3] = artifact("libembocon_fmu.so");
    }
    let noise = if c.noise {
        format!(
            "noise_std = {{ cart_pos_meas = {:?}, cable_len_meas = {:?}, swing_meas = {:?} }}\n",
            NOISE[0], NOISE[1], NOISE[2]
        )
    } else {
        String::new()
    };
    let details = if c.details_horizon > 0 {
        format!("details_horizon = {}\n", c.details_horizon)
    } else {
        String::new()
    };
    let text = format!(
        "[env]\n{env_key} = \"${{CONFIG_DIR}}/{name}-plant.conf\"\n{}\
         [cycle]\nperiod_us = {}\nsteps = {}\n{details}{UNPRIVILEGED}\
         [scenario]\nname = \"rust_plugins.rs {name}\"\nseed = {}\n{noise}",
        plugins_table(&libs),
        c.period_us,
        c.steps,
        c.seed
    );
    let (out, run) = run_file(dir, name, &text);
    run.expect_code(0);
    let rep = report(&out);
    assert_eq!(rep["stop_reason"], "steps", "{rep:#}");
    assert_eq!(rep["cycles"], c.steps as u64);
    assert_eq!(
        rep["scenario"]["env"][env_key].as_str(),
        Some(path_str(&plant)),
        "the plant file reached the plant: {rep:#}"
    );
    let trace = read(&out.join("GEMSTrace.log"));
    assert_eq!(check_complete_finite_trace(&trace, CRANE_VALUES), c.steps);
    let rows: Vec<Vec<f64>> = data_rows(&trace).iter().map(|r| row_values(r)).collect();
    let (header, truth) = read_csv(&out.join("truth.csv"));
    assert!(
        header.starts_with("step,true_cart_pos,true_cart_vel,true_cable_len"),
        "{header}"
    );
    assert_eq!(truth.len(), c.steps, "truth.csv rows");
    for (k, t) in truth.iter().enumerate() {
        assert_eq!(t[0], k as f64, "truth.csv row {k} is numbered {}", t[0]);
        assert_eq!(t.len(), 1 + 6 + 8);
        // The plant reports the payload of its file.
        assert_eq!(
            t[1 + 6 + 1],
            c.payload_mass,
            "true payload_mass at step {k}"
        );
    }
    CraneRun {
        out,
        trace,
        rows,
        truth,
    }
}

/// The assertions of a closed-loop run from rest to the setpoint.
fn check_closed_loop(r: &CraneRun, noisy: bool, exact_model: bool) {
    let n = r.rows.len();
    let (tol, mean_tol) = if noisy {
        (SETTLE_TOL_NOISY, FINAL_MEAN_TOL_NOISY)
    } else {
        (SETTLE_TOL, FINAL_MEAN_TOL)
    };
    // Inputs within their bounds.
    for k in 0..n {
        assert!(
            r.u(k).iter().all(|v| v.abs() <= 1.0),
            "input out of [-1, 1] at step {k}: {:?}",
            r.u(k)
        );
    }
    // Settles: every true state at t >= SETTLE_S within the tolerance.
    let outside = |x: &[f64]| {
        (x[0] - SETPOINT[0]).abs() > tol || (x[2] - SETPOINT[1]).abs() > tol || x[4].abs() > tol
    };
    let last_outside = (0..n).rev().find(|&k| outside(r.x_true(k)));
    let settled_at = last_outside.map_or(0.0, |k| (k + 2) as f64 * DT);
    assert!(
        settled_at <= SETTLE_S,
        "the crane stays within {tol} of the setpoint only from {settled_at:.2} s on \
         (limit {SETTLE_S} s)"
    );
    // No offset: the mean error over the last 2 s.
    let tail = &r.truth[n - 100..];
    let mean = |f: &dyn Fn(&[f64]) -> f64| tail.iter().map(|t| f(&t[1..7])).sum::<f64>() / 100.0;
    let e = [
        mean(&|x| x[0] - SETPOINT[0]),
        mean(&|x| x[2] - SETPOINT[1]),
        mean(&|x| x[4]),
    ];
    assert!(
        e.iter().all(|v| v.abs() < mean_tol),
        "mean error over the last 2 s {e:?} (limit {mean_tol})"
    );
    // Bounded swing.
    let max_swing = r.truth.iter().map(|t| t[5].abs()).fold(0.0, f64::max);
    assert!(max_swing < MAX_SWING, "largest swing {max_swing} rad");

    // The EKF: the estimate of step k is for time k * DT, the truth of step k - 1.
    let limit = |i: usize| {
        if exact_model && !noisy {
            MAX_EST_ERROR_EXACT
        } else {
            MAX_EST_ERROR[i]
        }
    };
    let mut max_err = [0.0_f64; 6];
    for k in 50..n {
        for (i, m) in max_err.iter_mut().enumerate() {
            *m = m.max((r.x(k)[i] - r.x_true(k - 1)[i]).abs());
        }
    }
    for (i, m) in max_err.iter().enumerate() {
        assert!(
            *m < limit(i),
            "state {i}: the EKF's largest error after 1 s is {m} (limit {}); all: {max_err:?}",
            limit(i)
        );
    }

    // The measurements: what the observer saw (y of step k, after step k's makeSimStep)
    // against the true cart position, cable length and swing of the same instant.
    for (j, &i) in [0usize, 2, 4].iter().enumerate() {
        let res: Vec<f64> = (0..n).map(|k| r.y(k)[j] - r.x_true(k)[i]).collect();
        let m = res.iter().sum::<f64>() / n as f64;
        let sd = (res.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64).sqrt();
        if noisy {
            assert!(
                (sd / NOISE[j] - 1.0).abs() < 0.15 && m.abs() < 0.2 * NOISE[j],
                "output {j}: measurement noise mean {m}, std {sd}, asked for std {}",
                NOISE[j]
            );
            // The filter filters: its position error RMS is below the measurement noise.
            let rms = ((50..n)
                .map(|k| (r.x(k)[i] - r.x_true(k - 1)[i]).powi(2))
                .sum::<f64>()
                / (n - 50) as f64)
                .sqrt();
            assert!(
                rms < NOISE[j],
                "state {i}: estimate RMS error {rms} >= noise {}",
                NOISE[j]
            );
        } else {
            let worst = res.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            assert!(
                worst < 1e-5,
                "output {j}: measurement off the truth by {worst} without noise"
            );
        }
    }
}

/// `target/release/crane.fmu`, built by `scripts/build-fmu.sh` (Cargo has no post-build
/// step, so the test calls the script).
fn crane_fmu() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
            output_ok(
                &mut Command::new(root.join("scripts/build-fmu.sh")),
                "scripts/build-fmu.sh",
            );
            root.join("target/release/crane.fmu")
        })
        .clone()
}

#[test]
fn crane_closed_loop_against_crane_fmu_with_noise_and_a_heavier_payload() {
    let dir = TempDir::new("crane-fmu");
    let r = run_crane(&dir, "fmu", Crane::NOMINAL.noisy().payload(1.1).fmu());
    check_closed_loop(&r, true, false);
}

#[test]
fn crane_closed_loop_reaches_the_setpoint_without_noise() {
    let dir = TempDir::new("crane-nominal");
    let r = run_crane(&dir, "nominal", Crane::NOMINAL);
    check_closed_loop(&r, false, true);
}

#[test]
fn crane_closed_loop_reaches_the_setpoint_with_noise_and_a_heavier_payload() {
    let dir = TempDir::new("crane-noisy");
    let r = run_crane(&dir, "noisy", Crane::NOMINAL.noisy().payload(1.1));
    check_closed_loop(&r, true, false);
    assert_eq!(
        report(&r.out)["scenario"]["name"],
        "rust_plugins.rs noisy",
        "the scenario's name is recorded"
    );
}

#[test]
fn crane_closed_loop_reaches_the_setpoint_with_a_heavier_payload_without_noise() {
    let dir = TempDir::new("crane-mismatch");
    let r = run_crane(&dir, "mismatch", Crane::NOMINAL.payload(1.1));
    check_closed_loop(&r, false, false);
}

// ---------------------------------------------------------------------------------------
// Reproducibility and the step details.
// ---------------------------------------------------------------------------------------

#[test]
fn the_same_seed_gives_the_same_trace_bit_for_bit_and_another_seed_does_not() {
    let dir = TempDir::new("seed");
    let c = Crane {
        steps: 300,
        period_us: 0,
        ..Crane::NOMINAL.noisy().payload(1.1)
    };
    let a = run_crane(&dir, "seed7-a", c);
    let b = run_crane(&dir, "seed7-b", c);
    let other = run_crane(&dir, "seed8", Crane { seed: 8, ..c });

    // The data rows (the header has the date, the trailer the output folder).
    let rows = |r: &CraneRun| -> Vec<String> {
        data_rows(&r.trace).iter().map(|s| s.to_string()).collect()
    };
    assert_eq!(rows(&a).len(), 300);
    assert!(rows(&a) == rows(&b), "seed 7 twice: the traces differ");
    let truth = |r: &CraneRun| fs::read(r.out.join("truth.csv")).expect("truth.csv");
    assert!(truth(&a) == truth(&b), "seed 7 twice: truth.csv differs");
    assert!(
        rows(&a) != rows(&other),
        "seeds 7 and 8 give the same trace"
    );
    assert!(
        truth(&a) != truth(&other),
        "seeds 7 and 8 give the same truth.csv"
    );

    for (r, seed) in [(&a, 7), (&other, 8)] {
        let rep = report(&r.out);
        let s = &rep["scenario"];
        assert_eq!(s["seed"], seed, "{s:#}");
        assert_eq!(
            s["noise_std"],
            serde_json::json!({
                "cart_pos_meas": NOISE[0],
                "cable_len_meas": NOISE[1],
                "swing_meas": NOISE[2],
            }),
            "{s:#}"
        );
    }
}

#[test]
fn opt_details_has_a_header_and_details_horizon_rows_for_every_step() {
    const HORIZON: usize = 5;
    let dir = TempDir::new("details");
    let r = run_crane(
        &dir,
        "details",
        Crane {
            steps: 100,
            period_us: 0,
            details_horizon: HORIZON,
            ..Crane::NOMINAL
        },
    );
    let (header, rows) = read_csv(&r.out.join("opt_details.csv"));
    assert_eq!(
        header,
        "step,row,u_cart,u_winch,cart_pos_meas,cable_len_meas,swing_meas,\
         cart_pos,cart_vel,cable_len,cable_rate,swing,swing_rate"
    );
    let steps = r.rows.len();
    assert_eq!(rows.len(), HORIZON * steps, "rows of opt_details.csv");
    for (i, row) in rows.iter().enumerate() {
        let (k, j) = (i / HORIZON, i % HORIZON);
        assert_eq!((row[0], row[1]), (k as f64, j as f64), "line {}", i + 2);
        assert!(row.iter().all(|v| v.is_finite()), "line {}: {row:?}", i + 2);
        // The plan respects the input bounds.
        assert!(
            row[2..4].iter().all(|u| u.abs() <= 1.0),
            "line {}: {row:?}",
            i + 2
        );
        if j == 0 {
            // Row 0 is the current sample: the controls applied and the estimate of this
            // step, as the trace has them (rounded to 5 decimals there).
            for (a, b) in row[2..4].iter().zip(r.u(k)) {
                assert!(
                    (a - b).abs() <= 1e-5,
                    "step {k}: planned u {a} vs applied {b}"
                );
            }
            for (a, b) in row[7..13].iter().zip(r.x(k)) {
                assert!(
                    (a - b).abs() <= 1e-5,
                    "step {k}: predicted x {a} vs estimate {b}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Measurement noise and the setup sample.
// ---------------------------------------------------------------------------------------

/// The observer's first measurement is the setup sample `y0` (`makeSimStep(u0)` before the
/// first cycle, docs/src/cycle.md): `getInitialState(u0, y0)` and step 0's
/// `makeObsStep(u0, y0, x0)` see it. The scenario's noise is added "between the simulation
/// and the observer", so y0 should be noisy like every later sample.
///
/// With the panic plugin's plant starting at level 0 and `u0 = 0`, the noise-free y0 is
/// exactly 0; the observer's estimate of step 0 is `x0 (1 + phi) / 2` with `x0 = y0`, so
/// it is exactly 0 too if y0 carries no noise, and about 0.1 in size with a noise of
/// standard deviation 0.1.
#[test]
fn measurement_noise_reaches_the_observers_first_measurement_too() {
    let dir = TempDir::new("noise-y0");
    let (out, run) = panic_plugin_run(
        &dir,
        "noise",
        "",
        "[scenario]\nseed = 7\nnoise_std = { level_meas = 0.1 }\n",
    );
    run.expect_code(0);
    let trace = read(&out.join("GEMSTrace.log"));
    let rows = data_rows(&trace);
    let (_, truth) = read_csv(&out.join("truth.csv"));
    // Later samples are noisy: y of step 0 differs from the plant's level after step 0.
    let row0 = row_values(rows[0]);
    let noise_on_y1 = row0[1] - truth[0][1];
    assert!(
        noise_on_y1.abs() > 1e-4,
        "the measurement of step 0 carries no noise either ({noise_on_y1})"
    );
    // The first measurement: the estimate of step 0 is y0 (1 + phi) / 2.
    let x0_estimate = row0[0];
    assert!(
        x0_estimate.abs() > 1e-4,
        "the observer's estimate of step 0 is {x0_estimate}: its first measurement y0 \
         (the setup sample) had no noise"
    );
}

// ---------------------------------------------------------------------------------------
// trace.csv of the demo, read by Python's csv module.
// ---------------------------------------------------------------------------------------

/// Reads a CSV file with Python's `csv.DictReader` (no arguments) and gives back its field
/// names and rows, each value as Python's `repr(float(v))` (`""` for an empty field).
fn python_dict_reader(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    const SCRIPT: &str = "import csv, json, sys\n\
        with open(sys.argv[1], newline='') as f:\n\
        \x20   r = csv.DictReader(f)\n\
        \x20   rows = [[repr(float(row[k])) if row[k] != '' else '' for k in r.fieldnames] for row in r]\n\
        print(json.dumps([r.fieldnames, rows]))\n";
    let out = std::process::Command::new("python3")
        .args(["-c", SCRIPT, path_str(path)])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "python3 csv.DictReader on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

#[test]
fn the_demos_trace_csv_reads_with_pythons_csv_module_and_equals_the_gems_trace() {
    // config/crane.toml as it is, with the plugins of this build and without privileges.
    let dir = TempDir::new("trace-csv");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut text = read(&root.join("config/crane.toml"));
    for (from, to) in [
        (
            "../target/release/",
            format!("{}/", path_str(&common::profile_dir())),
        ),
        ("policy = \"fifo\"", "policy = \"other\"".into()),
        ("priority = 80", "priority = 0".into()),
        (
            "lock_memory = true",
            "lock_memory = false\ncpu_dma_latency = false".into(),
        ),
    ] {
        assert!(text.contains(from), "config/crane.toml has no {from:?}");
        text = text.replace(from, &to);
    }
    fs::copy(
        root.join("config/crane-plant.conf"),
        dir.join("crane-plant.conf"),
    )
    .expect("copy the plant file");
    const STEPS: usize = 150;
    let file = write_file(dir.path(), "crane.toml", &text);
    let out = dir.join("out");
    // A faster wall-clock period: the plugins' sample time (and t_s) stays 20 ms.
    let run = rt_runner_in(
        dir.path(),
        &[
            "run",
            path_str(&file),
            "--steps",
            &STEPS.to_string(),
            "--period-us",
            "2000",
            "--out",
            path_str(&out),
        ],
        &[],
    );
    run.expect_code(0);
    assert_eq!(report(&out)["sample_time_s"], 0.02);

    let (names, rows) = python_dict_reader(&out.join("trace.csv"));
    // The names of GEMSTrace.log's #step line, by group: 6 states, 3 outputs, 2 inputs, 8
    // parameters.
    let trace = read(&out.join("GEMSTrace.log"));
    let step_line = trace
        .lines()
        .find_map(|l| l.strip_prefix("#step\t"))
        .expect("a #step line");
    let mut gems_names = step_line.split('\t').filter(|n| !n.is_empty());
    let mut expected = vec!["step".to_string(), "t_s".to_string()];
    for (prefix, count) in [("x", 6), ("y", 3), ("u", 2), ("p", 8)] {
        expected.extend(
            gems_names
                .by_ref()
                .take(count)
                .map(|n| format!("{prefix}.{n}")),
        );
    }
    assert_eq!(expected.len(), 2 + CRANE_VALUES);
    assert_eq!(expected[2], "x.cart_pos");
    assert_eq!(names, expected);
    assert_eq!(rows.len(), STEPS, "trace.csv rows");

    let gems = data_rows(&trace);
    assert_eq!(gems.len(), STEPS);
    let mut beyond_5_decimals = 0;
    for (k, (row, gems_row)) in rows.iter().zip(&gems).enumerate() {
        let v: Vec<f64> = row
            .iter()
            .map(|s| s.parse().unwrap_or_else(|_| panic!("row {k}: {s:?}")))
            .collect();
        assert_eq!(v[0], k as f64, "step of row {k}");
        assert_eq!(v[1], k as f64 / 50.0, "t_s of row {k}");
        let fields: Vec<&str> = gems_row.split('\t').collect();
        assert_eq!(fields[0], k.to_string());
        assert_eq!(fields.len(), 1 + CRANE_VALUES + 1, "{gems_row:?}");
        for (j, x) in v[2..].iter().enumerate() {
            assert_eq!(
                common::gems_value(*x),
                fields[1 + j],
                "row {k}, {}: {x} rounded as GEMSTrace.log rounds",
                names[2 + j]
            );
            beyond_5_decimals += usize::from(((x * 1e5).round() / 1e5) != *x);
        }
    }
    // The plots draw the run file's time, references and bounds, and the estimate's error.
    let svg = read(&out.join("trajectories.svg"));
    for text in [
        "time [s]",
        "measurement y",
        "reference ± band",
        "input bounds",
        "estimate − true state",
    ] {
        assert!(svg.contains(text), "trajectories.svg has no {text:?}");
    }
    // Full precision: most values are not the 5-decimal ones of GEMSTrace.log.
    assert!(
        beyond_5_decimals > STEPS * 10,
        "only {beyond_5_decimals} values have more than 5 decimals"
    );
}
