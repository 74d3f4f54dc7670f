//! `libembocon_model_sim.so`, a plant for any EMBOCON Model library, judged from the
//! outside: the C double integrator's optimizer and observer against its own model library
//! integrated as the plant, and against an FMU model (`libembocon_fmu.so` in the model role)
//! integrated by our solver, both compared with the independent trajectory; plant-model
//! mismatch by parameters; the error lines.

mod common;

use std::path::{Path, PathBuf};

use common::{
    artifact, data_rows, di, di_gems_trajectory, gems_args, plugin, read, run_in, write_file, Run,
    TempDir,
};

const FMUS: &str = env!("EMB_TEST_FMUS");

fn model_sim() -> PathBuf {
    artifact("libembocon_model_sim.so")
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// `-r` with the DI optimizer and observer and `libembocon_model_sim.so` configured by
/// `settings`, with `env` in addition.
fn gems_run(dir: &TempDir, settings: &str, steps: usize, env: &[(&str, &str)]) -> Run {
    let [model, opt, obs, _] = di();
    let file = write_file(dir.path(), "plant.toml", settings);
    let args = gems_args(&[model, opt, obs, model_sim()], &steps.to_string());
    let f = s(&file);
    let mut e = vec![("EMBOCON_MODEL_SIM", f.as_str())];
    e.extend_from_slice(env);
    run_in(dir.path(), &args, &e)
}

fn values(row: &str) -> Vec<f64> {
    row.split('\t')
        .filter(|f| !f.is_empty())
        .map(|f| f.parse().expect("a number"))
        .collect()
}

/// The rows are the independent trajectory within half a unit of the trace's 5th decimal.
#[track_caller]
fn assert_near_the_trajectory(run: &Run, dir: &TempDir, steps: usize) {
    run.expect_code(0);
    let trace = read(&dir.join("GEMSTrace.log"));
    let rows = data_rows(&trace);
    let want = di_gems_trajectory(steps);
    assert_eq!(rows.len(), steps, "{}", run.show());
    for (k, (row, w)) in rows.iter().zip(&want).enumerate() {
        for (g, e) in values(row)[1..].iter().zip(w.values()) {
            assert!((g - e).abs() <= 5.1e-6, "row {k}: {g} vs {e}: {row}");
        }
    }
}

const DI_PLANT: &str = "step_s = 0.01\noutputs = [\"pos\", \"vel\"]\n[parameters]\nmass = 1.0\n";

#[test]
fn a_model_library_integrated_as_the_plant_gives_the_independent_trajectory() {
    let dir = TempDir::new("msim-di");
    let [model, ..] = di();
    let text = format!("model = '{}'\n{DI_PLANT}", s(&model));
    let run = gems_run(&dir, &text, 300, &[]);
    assert_near_the_trajectory(&run, &dir, 300);
    // Outputs by index give the same.
    let dir2 = TempDir::new("msim-di-idx");
    let text = text.replace("[\"pos\", \"vel\"]", "[0, 1]");
    assert_near_the_trajectory(&gems_run(&dir2, &text, 50, &[]), &dir2, 50);
}

#[test]
fn an_fmu_model_integrated_by_our_solver_gives_the_independent_trajectory() {
    let dir = TempDir::new("msim-fmu");
    let fmu = Path::new(FMUS).join("di2.fmu");
    let text = format!(
        "model = '{}'\n{DI_PLANT}",
        s(&artifact("libembocon_fmu.so"))
    );
    let run = gems_run(&dir, &text, 300, &[("EMBOCON_FMU_MODEL", &s(&fmu))]);
    assert_near_the_trajectory(&run, &dir, 300);
}

#[test]
fn plant_model_mismatch_is_the_same_library_with_other_parameters() {
    let dir = TempDir::new("msim-mass");
    let [model, ..] = di();
    let text = format!(
        "model = '{}'\n{}",
        s(&model),
        DI_PLANT.replace("1.0", "2.0")
    );
    let run = gems_run(&dir, &text, 100, &[]);
    run.expect_code(0);
    let trace = read(&dir.join("GEMSTrace.log"));
    let rows = data_rows(&trace);
    let first = values(rows[0]);
    // Step 0: u = -2 on the 2 kg plant: vel = -2 / 2 * 0.01, the mass column says 2.
    assert!((first[2] + 0.01).abs() < 1e-9, "{:?}", first);
    assert_eq!(first[6], 2.0, "the plant's true parameter");
    let nominal = di_gems_trajectory(100);
    let last = values(rows[99]);
    assert!(
        (last[1] - nominal[99].x[0]).abs() > 1e-3,
        "a heavier plant moves otherwise"
    );
}

fn error_line(settings: &str) -> (Run, String) {
    error_line_with(settings, &[])
}

/// The run with `settings` and `env`, and its first `embocon-model-sim: ` line.
fn error_line_with(settings: &str, env: &[(&str, &str)]) -> (Run, String) {
    let dir = TempDir::new("msim-err");
    let run = gems_run(&dir, settings, 5, env);
    run.expect_no_panic();
    let line = run
        .stderr
        .lines()
        .find(|l| l.starts_with("embocon-model-sim: "))
        .unwrap_or_else(|| panic!("no line: {}", run.show()))
        .to_string();
    (run, line)
}

#[test]
fn errors_are_one_line_naming_the_file() {
    let [model, ..] = di();
    let m = format!("model = '{}'\n", s(&model));
    let cases = [
        (
            format!("{m}step_s = 0.01\noutputs = [\"pos\", \"vel\"]\n[parameters]\n"),
            "[parameters] lacks mass: setParameter takes the whole vector, give every one",
        ),
        (
            format!(
                "{m}{}",
                DI_PLANT.replace("mass = 1.0", "mass = 1.0\nmas = 2.0")
            ),
            "[parameters] mas: the model has no such parameter (it has mass)",
        ),
        (
            format!("{m}{}", DI_PLANT.replace("[\"pos\", \"vel\"]", "[\"pos\"]")),
            "outputs names 1 states, the model has 2 outputs (getOutputCount)",
        ),
        (
            format!("{m}{}", DI_PLANT.replace("\"vel\"", "\"speed\"")),
            "outputs: no state `speed` (states: pos, vel)",
        ),
        (
            format!("{m}{}", DI_PLANT.replace("mass = 1.0", "mass = -1.0")),
            "setParameter returned 4",
        ),
        (
            format!("{m}{}", DI_PLANT.replace("step_s = 0.01", "step_s = 0")),
            "step_s = 0: must be > 0",
        ),
        (format!("model = 'absent.so'\n{DI_PLANT}"), "absent.so"),
    ];
    for (text, want) in cases {
        let (run, line) = error_line(&text);
        run.expect_code(2);
        assert!(line.contains("plant.toml"), "names the file: {line}");
        assert!(line.contains(want), "{line:?} lacks {want:?}");
    }
}

#[test]
fn a_semi_explicit_dae_is_refused_in_one_line() {
    // libodd_model.so is the double integrator's shape; with ODD_MODEL=dae its
    // getStateType marks vel algebraic.
    let odd = plugin("libodd_model.so");
    let text = format!("model = '{}'\n{DI_PLANT}", s(&odd));
    let (run, line) = error_line_with(&text, &[("ODD_MODEL", "dae")]);
    run.expect_code(2);
    assert!(line.contains("plant.toml"), "names the file: {line}");
    let want = format!(
        "{} is a semi-explicit DAE (algebraic states vel by getStateType): this plant \
         integrates ODEs only",
        s(&odd)
    );
    assert!(line.ends_with(&want), "{line:?} lacks {want:?}");
    // Without the algebraic state the same settings pass the check (whatever else stops it).
    let dir = TempDir::new("msim-ode");
    let run = gems_run(&dir, &text, 5, &[]);
    assert!(!run.stderr.contains("DAE"), "{}", run.show());
}
