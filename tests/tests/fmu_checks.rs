//! What the FMU adapter accepts and refuses at create, judged from the outside: every
//! optional attribute of the FMI schemas, the causality of the variables the settings name
//! (one line, exit 2, before anything runs), the line a failing create ends on, and the
//! unpacked FMU folders, which no run leaves behind.
//!
//! The test FMUs are written in this project (`tests/fmu/`) and zipped by `build.rs`.

mod common;

use std::path::{Path, PathBuf};

use common::{di, plugins_table, run_in, write_file, Run, TempDir, UNPRIVILEGED};

/// Folder with the test FMUs built by `build.rs`.
const FMUS: &str = env!("EMB_TEST_FMUS");

fn fmu(name: &str) -> PathBuf {
    Path::new(FMUS).join(format!("{name}.fmu"))
}

fn adapter() -> PathBuf {
    common::artifact("libembocon_fmu.so")
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// `rt-runner -t ...` in `dir` with `env`.
fn check(dir: &TempDir, args: &[&str], env: &[(&str, &str)]) -> Run {
    run_in(dir.path(), args, env)
}

/// `dir/<name>`: settings for the FMU `fmu_name` with `body` after `fmu = ...`.
fn settings(dir: &TempDir, name: &str, fmu_name: &str, body: &str) -> String {
    s(&write_file(
        dir.path(),
        name,
        &format!("fmu = '{}'\n{body}", s(&fmu(fmu_name))),
    ))
}

/// A 20-step `run` of the C double integrator's model, optimizer and observer with the FMU
/// plant of `sim` (an .fmu or a settings file), its output in `dir/out`; `env` adds to the
/// run's environment.
fn run_with_plant(dir: &TempDir, sim: &str, env: &[(&str, &str)]) -> Run {
    let [model, opt, obs, _] = di();
    let runfile = write_file(
        dir.path(),
        "run.toml",
        &format!(
            "[env]\nEMBOCON_FMU_SIM = '{sim}'\n{}[cycle]\nperiod_us = 1000\nsteps = 20\n\
             {UNPRIVILEGED}[output]\ndir = '{}'\n",
            plugins_table(&[model, opt, obs, adapter()]),
            s(&dir.join("out"))
        ),
    );
    let run = run_in(dir.path(), &["run".to_string(), s(&runfile)], env);
    run.expect_no_panic();
    run
}

/// As [`run_with_plant`] with the FMU model of `model` (an .fmu or a settings file) and the
/// C double integrator's optimizer, observer and plant.
fn run_with_model(dir: &TempDir, model: &str) -> Run {
    let [_, opt, obs, sim] = di();
    let runfile = write_file(
        dir.path(),
        "model-run.toml",
        &format!(
            "[env]\nEMBOCON_FMU_MODEL = '{model}'\n{}[cycle]\nperiod_us = 1000\nsteps = 20\n\
             {UNPRIVILEGED}[output]\ndir = '{}'\n",
            plugins_table(&[adapter(), opt, obs, sim]),
            s(&dir.join("out"))
        ),
    );
    let run = run_in(dir.path(), &["run".to_string(), s(&runfile)], &[]);
    run.expect_no_panic();
    run
}

/// The adapter's line on stderr (its FMU log lines left out).
#[track_caller]
fn adapter_line(run: &Run) -> &str {
    run.stderr
        .lines()
        .find(|l| l.starts_with("embocon-fmu: ") && !l.contains("FMU log ("))
        .unwrap_or_else(|| panic!("no adapter line: {}", run.show()))
}

/// No step ran: there is no trace under `dir/out`.
#[track_caller]
fn assert_nothing_ran(dir: &TempDir, run: &Run) {
    let mut stack = vec![dir.join("out")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            assert!(
                !(name == "trace.csv" || name == "GEMSTrace.log"),
                "{} exists: {}",
                p.display(),
                run.show()
            );
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Attributes
// ---------------------------------------------------------------------------------------

#[test]
fn every_optional_attribute_of_the_schemas_is_accepted_in_both_roles() {
    let dir = TempDir::new("fmu-attrs");
    let a = s(&adapter());
    for (name, plain) in [("lin3_attrs", "lin3"), ("di2_attrs", "di2")] {
        let run = check(
            &dir,
            &["-t", "0", &a],
            &[("EMBOCON_FMU_MODEL", &s(&fmu(name)))],
        );
        run.expect_code(0);
        // The same sizes as the FMU without the additions.
        let same = check(
            &dir,
            &["-t", "0", &a],
            &[("EMBOCON_FMU_MODEL", &s(&fmu(plain)))],
        );
        for want in ["(nx = ", "(np = ", "(nu = ", "(ny = "] {
            let size = |r: &Run| {
                r.stdout
                    .lines()
                    .find(|l| l.contains(want))
                    .map(|l| l.split(want).nth(1).unwrap_or("").to_string())
            };
            assert_eq!(size(&run), size(&same), "{name} {want}: {}", run.show());
        }
        let run = check(
            &dir,
            &["-t", "3", &a, "1", "2"],
            &[("EMBOCON_FMU_SIM", &s(&fmu(name)))],
        );
        run.expect_code(0);
        assert!(
            run.stdout.contains("8 passed, 0 failed"),
            "{name}: {}",
            run.show()
        );
    }
}

// ---------------------------------------------------------------------------------------
// Causality
// ---------------------------------------------------------------------------------------

/// Plant settings `body` for `fmu_name` make the run exit 2 before any step, with the
/// adapter's one line naming the FMU, the settings file and line, and `reason`.
#[track_caller]
fn assert_plant_refused(fmu_name: &str, body: &str, at_line: usize, reason: &str) {
    let dir = TempDir::new("fmu-causality");
    let sim = settings(&dir, "plant.toml", fmu_name, body);
    let run = run_with_plant(&dir, &sim, &[]);
    run.expect_code(2);
    let line = adapter_line(&run);
    let want = format!(
        "embocon-fmu: {}: {sim}:{at_line}: {reason}",
        s(&fmu(fmu_name))
    );
    assert_eq!(line, want, "{}", run.show());
    assert_nothing_ran(&dir, &run);
}

#[test]
fn fmi2_plant_variables_of_the_wrong_causality_are_one_line() {
    for (body, line, reason) in [
        (
            "inputs = [\"pos_meas\"]\n",
            2,
            "inputs: pos_meas is an output, not an input",
        ),
        (
            "outputs = [\"force\", \"mass\"]\n",
            2,
            "outputs: force is an input, not an output",
        ),
        (
            "outputs = [\"pos_meas\", \"mass\"]\n",
            2,
            "outputs: mass is a parameter, not an output",
        ),
        (
            "inputs = [\"force\"]\nstates = [\"der(pos)\", \"force\"]\n",
            3,
            "states: der(pos) is a derivative, not a state",
        ),
        (
            "states = [\"pos\", \"force\"]\n",
            2,
            "states: force is an input, not a state",
        ),
        (
            "parameters = [\"pos_meas\"]\n",
            2,
            "parameters: pos_meas is an output, not a parameter",
        ),
    ] {
        assert_plant_refused("di2", body, line, reason);
    }
}

#[test]
fn fmi3_plant_variables_of_the_wrong_causality_are_one_line() {
    for (body, line, reason) in [
        (
            "inputs = [\"y\"]\n",
            2,
            "inputs: y is an output, not an input",
        ),
        (
            "outputs = [\"u\"]\n",
            2,
            "outputs: u is an input, not an output",
        ),
        (
            "states = [\"der(x)\"]\n",
            2,
            "states: der(x) is a derivative, not a state",
        ),
        (
            "parameters = [\"n\"]\n",
            2,
            "parameters: n is a structural parameter, not a parameter",
        ),
        (
            "parameters = [\"time\"]\n",
            2,
            "parameters: time is the independent variable, not a parameter",
        ),
    ] {
        assert_plant_refused("lin3", body, line, reason);
    }
}

#[test]
fn a_variable_named_twice_is_one_line_naming_the_file_and_line() {
    for fmu_name in ["di2", "lin3"] {
        let dir = TempDir::new("fmu-twice");
        let p = if fmu_name == "di2" { "mass" } else { "gain" };
        let sim = settings(
            &dir,
            "plant.toml",
            fmu_name,
            &format!("parameters = [\"{p}\", \"{p}\"]\n"),
        );
        let run = run_with_plant(&dir, &sim, &[]);
        run.expect_code(2);
        assert_eq!(
            adapter_line(&run),
            format!("embocon-fmu: {sim}:2: parameters: {p} is named twice (entries 1 and 2)"),
            "{}",
            run.show()
        );
        assert_nothing_ran(&dir, &run);
    }
}

#[test]
fn model_variables_of_the_wrong_causality_are_one_line() {
    let a = s(&adapter());
    for (fmu_name, body, reason) in [
        (
            "di2",
            "inputs = [\"pos_meas\"]\n",
            "inputs: pos_meas is an output, not an input",
        ),
        (
            "di2",
            "outputs = [\"force\"]\n",
            "outputs: force is an input, not an output",
        ),
        (
            "lin3",
            "inputs = [\"y\"]\n",
            "inputs: y is an output, not an input",
        ),
        (
            "lin3",
            "parameters = [\"u\"]\n",
            "parameters: u is an input, not a parameter",
        ),
    ] {
        let dir = TempDir::new("fmu-model-causality");
        let model = settings(&dir, "model.toml", fmu_name, body);
        let run = check(&dir, &["-t", "0", &a], &[("EMBOCON_FMU_MODEL", &model)]);
        assert_ne!(run.code, Some(0), "{}", run.show());
        let want = format!("embocon-fmu: {}: {model}:2: {reason}", s(&fmu(fmu_name)));
        assert_eq!(adapter_line(&run), want, "{}", run.show());
        // A run stops at setup, exit 2, with the same line.
        let run = run_with_model(&dir, &model);
        run.expect_code(2);
        assert_eq!(adapter_line(&run), want, "{}", run.show());
        assert_nothing_ran(&dir, &run);
    }
}

// ---------------------------------------------------------------------------------------
// A failing create
// ---------------------------------------------------------------------------------------

#[test]
fn a_failing_structural_parameter_setter_ends_on_the_failed_create() {
    // lin3's fmi3SetUInt64 refuses n outside 1..16.
    let dir = TempDir::new("fmu-structural");
    let sim = settings(&dir, "plant.toml", "lin3", "[start]\nn = 17\n");
    let run = run_with_plant(&dir, &sim, &[]);
    run.expect_code(2);
    assert_eq!(
        adapter_line(&run),
        format!(
            "embocon-fmu: {}: fmi3SetUInt64 returned fmi3Error: n must be from 1 to 16",
            s(&fmu("lin3"))
        ),
        "{}",
        run.show()
    );
    assert!(
        run.last_stderr_line().contains("createSimApp failed"),
        "the last line must say the create failed: {}",
        run.show()
    );
    assert!(!run.stderr.contains("count mismatch"), "{}", run.show());
    assert_nothing_ran(&dir, &run);

    // The same FMU as the model.
    let model = settings(&dir, "model.toml", "lin3", "[start]\nn = 17\n");
    let run = run_with_model(&dir, &model);
    run.expect_code(2);
    assert!(
        adapter_line(&run).ends_with("fmi3SetUInt64 returned fmi3Error: n must be from 1 to 16"),
        "{}",
        run.show()
    );
    assert!(
        run.last_stderr_line().contains("createModel failed"),
        "{}",
        run.show()
    );
    assert_nothing_ran(&dir, &run);
}

// ---------------------------------------------------------------------------------------
// Temporary folders
// ---------------------------------------------------------------------------------------

/// The `embocon-fmu-*` entries of `dir`.
fn unpacked(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("embocon-fmu-"))
        .collect();
    v.sort();
    v
}

#[test]
fn no_run_leaves_an_unpacked_fmu_behind() {
    let dir = TempDir::new("fmu-unpacked");
    let tmp = dir.join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let env = [("TMPDIR", tmp.to_str().unwrap())];
    let a = s(&adapter());
    // A run that completes, one whose create fails, one whose create is refused after
    // unpacking, and the connection test in both roles.
    let ok = run_with_plant(&dir, &s(&fmu("di2")), &env);
    ok.expect_code(0);
    let bad = settings(&dir, "bad.toml", "lin3", "[start]\nn = 17\n");
    run_with_plant(&dir, &bad, &env).expect_code(2);
    let refused = settings(&dir, "refused.toml", "di2", "inputs = [\"pos_meas\"]\n");
    run_with_plant(&dir, &refused, &env).expect_code(2);
    let model = s(&fmu("lin3"));
    check(
        &dir,
        &["-t", "0", &a],
        &[env[0], ("EMBOCON_FMU_MODEL", &model)],
    )
    .expect_code(0);
    check(
        &dir,
        &["-t", "3", &a, "1", "2"],
        &[env[0], ("EMBOCON_FMU_SIM", &s(&fmu("di2")))],
    )
    .expect_code(0);
    // The FMU as the model too: the C optimizer and observer own the model instances and
    // never free them (they free only their own library's models).
    let [_, opt, obs, _] = di();
    for (name, sim, code) in [("both", "di2", 0), ("both-failed", "di2_nobinary", 2)] {
        let runfile = write_file(
            dir.path(),
            &format!("{name}.toml"),
            &format!(
                "[env]\nEMBOCON_FMU_MODEL = '{}'\nEMBOCON_FMU_SIM = '{}'\n{}[cycle]\n\
                 steps = 5\n{UNPRIVILEGED}[output]\ndir = '{}'\n",
                s(&fmu("di2")),
                s(&fmu(sim)),
                plugins_table(&[adapter(), opt.clone(), obs.clone(), adapter()]),
                s(&dir.join(name))
            ),
        );
        let run = run_in(dir.path(), &["run".to_string(), s(&runfile)], &env);
        run.expect_no_panic().expect_code(code);
    }
    assert_eq!(
        unpacked(&tmp),
        Vec::<String>::new(),
        "left in {}",
        tmp.display()
    );
}
