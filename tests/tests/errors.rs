//! Issue 6's error matrix, through the `rt-runner` binary: every failure gives its exit code
//! and a one-line message that names the thing (file, role, path, symbol, count, key and
//! line, function, step, code), never a panic or a backtrace; everything that completed is
//! on disk.
//!
//! Run-file runs use `policy = "other"` without memory locking, so that they need no
//! privileges.

mod common;

use std::collections::BTreeSet;
use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::{
    blocks_signal, check_complete_trace, command, data_rows, di, di_gems_trajectory, gems_args,
    gems_row, line_of, output_ok, plugin, plugins_table, read, run_in, run_with_bad_stdout, spawn,
    toml_str, write_file, BadStdout, Capture, JsonExt, Run, TempDir, MINIMAL_OBS_MISSING,
    UNPRIVILEGED,
};

/// The values per trace row of the double integrator: 2 states, 2 outputs, 1 input, 1 parameter.
const DI_VALUES: usize = 6;

/// The four roles of a single-model run, in the order of `-r`'s arguments.
const ROLES: [&str; 4] = ["model", "optimizer", "observer", "simulation"];

/// The double-integrator set with `lib` in role `role` (an index into [`ROLES`]).
fn di_with(role: usize, lib: &Path) -> [PathBuf; 4] {
    let mut libs = di();
    libs[role] = lib.to_path_buf();
    libs
}

/// Runs `-r libs steps` in a fresh folder with the environment `env`.
fn gems(libs: &[PathBuf], steps: &str, env: &[(&str, &str)], tag: &str) -> (TempDir, Run) {
    let dir = TempDir::new(tag);
    let run = run_in(dir.path(), &gems_args(libs, steps), env);
    (dir, run)
}

/// A run file in `dir` for `libs` with `extra` after the `[plugins]` table.
fn run_file(dir: &Path, libs: &[PathBuf; 4], extra: &str) -> (PathBuf, String) {
    let text = format!("{}{extra}", plugins_table(libs));
    (write_file(dir, "run.toml", &text), text)
}

/// Runs `rt-runner run FILE --out DIR/out extra_args...` in `dir`; returns the output folder
/// and the result.
fn run_cmd(
    dir: &TempDir,
    file: &Path,
    extra_args: &[&str],
    env: &[(&str, &str)],
) -> (PathBuf, Run) {
    let out = dir.join("out");
    let mut args: Vec<OsString> = vec!["run".into(), file.into(), "--out".into(), (&out).into()];
    args.extend(extra_args.iter().map(OsString::from));
    (out.clone(), run_in(dir.path(), &args, env))
}

/// `[cycle]` with a 1 ms period and `steps`, plus the unprivileged real-time settings.
fn periodic(steps: u64, cycle_extra: &str) -> String {
    format!("[cycle]\nperiod_us = 1000\nsteps = {steps}\n{cycle_extra}{UNPRIVILEGED}")
}

/// Bad library files made in `dir`: (case, path, a part of dlopen's reason).
fn bad_libraries(dir: &TempDir) -> Vec<(&'static str, PathBuf, &'static str)> {
    let missing = dir.join("no-such-library.so");
    let folder = dir.join("a-folder.so");
    fs::create_dir(&folder).expect("create a folder");
    let text = write_file(
        dir.path(),
        "x.so",
        &"This is a text file, not a shared library.\n".repeat(8),
    );
    let empty = write_file(dir.path(), "empty.so", "");
    let archive = static_archive(dir);
    vec![
        ("missing path", missing, "No such file or directory"),
        ("a directory", folder, "directory"),
        ("a text file named .so", text, "invalid ELF header"),
        ("an empty file", empty, "file too short"),
        ("a static archive", archive, "invalid ELF header"),
        (
            "an unresolved dependency",
            plugin("libunresolved_dep.so"),
            "libgone_dep.so",
        ),
    ]
}

/// Builds `libstatic.a` in `dir` with `cc -c` and `ar rcs`.
fn static_archive(dir: &TempDir) -> PathBuf {
    let src = write_file(
        dir.path(),
        "static_model.c",
        "unsigned int getStateCount(void *m) { (void)m; return 2; }\n",
    );
    let obj = dir.join("static_model.o");
    let lib = dir.join("libstatic.a");
    output_ok(
        Command::new("cc").arg("-c").arg(&src).arg("-o").arg(&obj),
        "cc -c",
    );
    output_ok(Command::new("ar").arg("rcs").arg(&lib).arg(&obj), "ar rcs");
    lib
}

fn assert_load_error(run: &Run, case: &str, role: &str, path: &Path, reason: &str) {
    run.expect_code(2);
    let msg = run.one_line_error();
    let head = format!("cannot load {role} library {}: ", path.display());
    let at = msg
        .find(&head)
        .unwrap_or_else(|| panic!("{case} as {role}: {head:?} not in {msg:?}"));
    let why = &msg[at + head.len()..];
    assert!(
        why.to_lowercase().contains(&reason.to_lowercase()),
        "{case} as {role}: reason {why:?} lacks {reason:?}"
    );
}

#[test]
fn load_errors_in_gems_mode() {
    let dir = TempDir::new("load-gems");
    for (case, path, reason) in bad_libraries(&dir) {
        for (i, role) in ROLES.iter().enumerate() {
            let (cwd, run) = gems(&di_with(i, &path), "3", &[], "load-gems-run");
            assert_load_error(&run, case, role, &path, reason);
            assert!(
                !cwd.join("GEMSTrace.log").exists(),
                "{case} as {role}: a trace was written"
            );
        }
    }
}

#[test]
fn load_errors_in_gems_two_model_mode_name_the_model_role() {
    let dir = TempDir::new("load-gems2");
    let [model, opt, obs, sim] = di();
    let missing = dir.join("no-such-model.so");
    let (_, run) = gems(
        &[
            missing.clone(),
            model.clone(),
            opt.clone(),
            obs.clone(),
            sim.clone(),
        ],
        "3",
        &[],
        "load-gems2-a",
    );
    assert_load_error(&run, "missing", "optimizer model", &missing, "No such file");
    let (_, run) = gems(
        &[model, missing.clone(), opt, obs, sim],
        "3",
        &[],
        "load-gems2-b",
    );
    assert_load_error(&run, "missing", "observer model", &missing, "No such file");
}

#[test]
fn load_errors_in_run_mode_leave_no_run_folder() {
    let dir = TempDir::new("load-run");
    for (case, path, reason) in bad_libraries(&dir) {
        for (i, role) in ROLES.iter().enumerate() {
            let cwd = TempDir::new("load-run-case");
            let (file, _) = run_file(cwd.path(), &di_with(i, &path), &periodic(10, ""));
            let (out, run) = run_cmd(&cwd, &file, &[], &[]);
            assert_load_error(&run, case, role, &path, reason);
            assert!(
                !out.exists(),
                "{case} as {role}: the run folder {} was left behind",
                out.display()
            );
        }
    }
}

#[test]
fn missing_required_symbol_names_symbol_and_library() {
    let obs = plugin("libmissing_required_obs.so");
    let check = |run: &Run| {
        run.expect_code(2);
        let msg = run.one_line_error();
        assert!(msg.contains("makeObsStep"), "{msg}");
        assert!(msg.contains(&obs.display().to_string()), "{msg}");
        assert!(msg.contains("observer"), "{msg}");
    };
    let (_, run) = gems(&di_with(2, &obs), "3", &[], "missing-req-gems");
    check(&run);
    let dir = TempDir::new("missing-req-run");
    let (file, _) = run_file(dir.path(), &di_with(2, &obs), &periodic(10, ""));
    let (out, run) = run_cmd(&dir, &file, &[], &[]);
    check(&run);
    assert!(!out.exists(), "the run folder was left behind");
}

/// A load error names the absolute path of the file, with symbolic links resolved, for a
/// relative path given on the command line; a path that does not exist is made absolute.
#[test]
fn load_errors_name_the_resolved_absolute_path() {
    let dir = TempDir::new("load-abs");
    fs::create_dir(dir.join("sub")).expect("create sub/");
    let model = plugin("libdi_model.so");
    std::os::unix::fs::symlink(&model, dir.join("sub/link.so")).expect("symlink");
    let real = fs::canonicalize(&model).expect("the model library");
    let cwd = dir.path();
    let mut libs = di().to_vec();
    libs[1] = PathBuf::from("sub/link.so");
    let run = run_in(cwd, &gems_args(&libs, "3"), &[]);
    run.expect_code(2).expect_no_panic();
    assert_eq!(
        run.one_line_error(),
        format!(
            "rt-runner: cannot load optimizer library {}: required function createOptimizer is \
             missing; it exports the Model interface instead",
            real.display()
        )
    );
    let mut libs = di().to_vec();
    libs[3] = PathBuf::from("sub/../nowhere/libsim.so");
    let run = run_in(cwd, &gems_args(&libs, "3"), &[]);
    run.expect_code(2).expect_no_panic();
    let want = format!(
        "rt-runner: cannot load simulation library {}: ",
        cwd.join("sub/../nowhere/libsim.so").display()
    );
    let err = run.one_line_error();
    assert!(
        err.starts_with(&want),
        "{err:?} does not start with {want:?}"
    );
    assert!(err.contains("No such file or directory"), "{err}");
}

/// In a run file, a load error starts with the file, the line and the key that named the
/// library, then names the library's absolute path (relative paths are the run file's).
#[test]
fn load_errors_in_a_run_file_name_the_key_and_its_line() {
    let dir = TempDir::new("load-key");
    for sub in ["conf", "lib"] {
        fs::create_dir(dir.join(sub)).expect("create a folder");
    }
    let [model, opt, obs, sim] = di();
    std::os::unix::fs::symlink(&opt, dir.join("lib/link.so")).expect("symlink");
    let conf = dir.join("conf");
    let two_model = |observer_model: &str, simulation: &str| {
        format!(
            "# Two models, and a blank line before the simulation.\n[plugins]\n\
             optimizer_model = {}\nobserver_model = '{observer_model}'\noptimizer = {}\n\
             observer = {}\n\nsimulation = '{simulation}'\n{}",
            toml_str(&model),
            toml_str(&opt),
            toml_str(&obs),
            periodic(10, "")
        )
    };
    let sim_path = sim.display().to_string();
    let cases =
        [
            (
                two_model("nowhere/libmodel.so", &sim_path),
                "observer_model = ",
                "observer_model",
                format!(
                    "cannot load observer model library {}: ",
                    conf.join("nowhere/libmodel.so").display()
                ),
            ),
            (
                two_model(&model.display().to_string(), "../lib/link.so"),
                "simulation = ",
                "simulation",
                format!(
                "cannot load simulation library {}: required function createSimApp is missing; \
                 it exports the Model and Optimizer interfaces instead",
                fs::canonicalize(&opt).expect("the optimizer library").display()
            ),
            ),
            (
                format!(
                    "\n{}{}",
                    plugins_table(&[sim.clone(), opt.clone(), obs, sim]),
                    periodic(10, "")
                ),
                "model = ",
                "model",
                "cannot load model library ".to_string(),
            ),
        ];
    for (text, line_start, key, head) in cases {
        let file = write_file(&conf, "run.toml", &text);
        let (out, run) = run_cmd(&dir, &file, &[], &[]);
        run.expect_code(2).expect_no_panic();
        let want = format!(
            "rt-runner: {}:{}: plugins.{key}: {head}",
            file.display(),
            line_of(&text, line_start)
        );
        let err = run.one_line_error();
        assert!(
            err.starts_with(&want),
            "{err:?}\ndoes not start with\n{want:?}"
        );
        assert!(!out.exists(), "a run folder was left behind");
    }
}

/// A library given in the wrong role says which EMBOCON interfaces it does export; one that
/// exports none completely says only what is missing.
#[test]
fn a_library_in_the_wrong_role_names_the_interfaces_it_exports() {
    let [model, opt, obs, sim] = di();
    // libdi_opt.so and libdi_obs.so carry their own copy of the model functions.
    let cases = [
        (
            0,
            &sim,
            "createModel",
            Some("the SimulationApplication interface"),
        ),
        (1, &model, "createOptimizer", Some("the Model interface")),
        (
            2,
            &opt,
            "createObserver",
            Some("the Model and Optimizer interfaces"),
        ),
        (
            3,
            &obs,
            "createSimApp",
            Some("the Model and Observer interfaces"),
        ),
        (
            2,
            &plugin("libmissing_required_obs.so"),
            "makeObsStep",
            None,
        ),
    ];
    for (role, lib, symbol, exports) in cases {
        let (_, run) = gems(&di_with(role, lib), "3", &[], "wrong-role");
        run.expect_code(2).expect_no_panic();
        let mut want = format!(
            "rt-runner: cannot load {} library {}: required function {symbol} is missing",
            ROLES[role],
            fs::canonicalize(lib).expect("the library").display()
        );
        if let Some(exports) = exports {
            want += &format!("; it exports {exports} instead");
        }
        assert_eq!(
            run.one_line_error(),
            want,
            "{} as {}",
            lib.display(),
            ROLES[role]
        );
    }
}

#[test]
fn missing_optional_symbols_are_listed_in_the_report() {
    let dir = TempDir::new("missing-opt");
    let (file, _) = run_file(
        dir.path(),
        &di_with(2, &plugin("libminimal_obs.so")),
        &periodic(20, ""),
    );
    let (out, run) = run_cmd(&dir, &file, &[], &[]);
    run.expect_code(0).expect_no_panic();
    let report = common::report(&out);
    assert_eq!(report.member("stop_reason").str(), "steps");
    let observer = report.member("plugins").member("observer");
    assert_eq!(
        observer.member("path").str(),
        plugin("libminimal_obs.so").display().to_string()
    );
    let missing: BTreeSet<&str> = observer
        .member("missing")
        .arr()
        .iter()
        .map(|v| v.str())
        .collect();
    let expected: BTreeSet<&str> = MINIMAL_OBS_MISSING.into();
    assert_eq!(missing, expected, "plugins.observer.missing");
    // The complete plugins list nothing.
    for role in ["model", "optimizer", "simulation"] {
        let m = report
            .member("plugins")
            .member(role)
            .member("missing")
            .arr();
        assert!(m.is_empty(), "plugins.{role}.missing = {m:?}");
    }
    assert_eq!(
        check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
        20
    );
}

/// The numbers in `msg` (maximal digit runs).
fn numbers(msg: &str) -> Vec<u64> {
    msg.split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .filter_map(|s| s.parse().ok())
        .collect()
}

/// Asserts a count-mismatch message: both roles, both paths, both numbers.
fn assert_mismatch(run: &Run, a: (&str, &Path, u64), b: (&str, &Path, u64)) {
    run.expect_code(2);
    let msg = run.one_line_error();
    for (role, path, n) in [a, b] {
        assert!(msg.contains(role), "{role} not named: {msg}");
        assert!(
            msg.contains(&path.display().to_string()),
            "{} not named: {msg}",
            path.display()
        );
        // The number, not just a digit inside a path.
        let stripped = msg
            .replace(&a.1.display().to_string(), "")
            .replace(&b.1.display().to_string(), "");
        assert!(numbers(&stripped).contains(&n), "{n} not named: {msg}");
    }
}

#[test]
fn observer_state_count_mismatch_names_both_plugins_and_numbers() {
    let bad = plugin("libbadcount_obs.so");
    let (dir, run) = gems(&di_with(2, &bad), "3", &[], "badcount-obs");
    assert_mismatch(&run, ("optimizer", &di()[1], 2), ("observer", &bad, 3));
    assert!(!dir.join("GEMSTrace.log").exists(), "a trace was written");
}

#[test]
fn simulation_state_count_mismatch_names_both_plugins_and_numbers() {
    let bad = plugin("libbadcount_sim.so");
    let (dir, run) = gems(&di_with(3, &bad), "3", &[], "badcount-sim");
    assert_mismatch(&run, ("optimizer", &di()[1], 2), ("simulation", &bad, 3));
    assert!(!dir.join("GEMSTrace.log").exists(), "a trace was written");
    // The same through a run file.
    let dir = TempDir::new("badcount-sim-run");
    let (file, _) = run_file(dir.path(), &di_with(3, &bad), &periodic(10, ""));
    let (out, run) = run_cmd(&dir, &file, &[], &[]);
    assert_mismatch(&run, ("optimizer", &di()[1], 2), ("simulation", &bad, 3));
    assert!(!out.exists(), "the run folder was left behind");
}

#[test]
fn absurd_counts_are_refused() {
    let huge = plugin("libhuge_model.so");
    let (dir, run) = gems(&di_with(0, &huge), "3", &[], "huge");
    run.expect_code(2);
    let msg = run.one_line_error();
    assert!(msg.contains("2000000"), "{msg}");
    assert!(msg.contains(&huge.display().to_string()), "{msg}");
    assert!(msg.contains("getStateCount"), "{msg}");
    assert!(!dir.join("GEMSTrace.log").exists(), "a trace was written");
}

#[test]
fn zero_outputs_are_allowed() {
    // supervisor.rs allows a model without outputs (the observer predicts open loop):
    // the run completes and the trace has no y columns.
    let z = plugin("libzero_io.so");
    let libs = [z.clone(), z.clone(), z.clone(), z];
    let (dir, run) = gems(&libs, "200", &[], "zero-out");
    run.expect_code(0).expect_no_panic();
    let trace = read(&dir.join("GEMSTrace.log"));
    assert!(trace.contains("# number of outputs: 0\n"), "{trace}");
    assert!(
        trace.contains("\n#step\tpos\tvel\tforce\tmass\t\n"),
        "{trace}"
    );
    assert_eq!(check_complete_trace(&trace, 4), 200);
    // The open-loop observer with a perfect model follows the plant exactly: the rows are
    // the double integrator's without y.
    let expected: Vec<String> = di_gems_trajectory(200)
        .iter()
        .enumerate()
        .map(|(k, s)| gems_row(k, &[s.x[0], s.x[1], s.u, s.p]))
        .collect();
    assert_eq!(data_rows(&trace), expected);
}

/// A plugin for every role whose model has zero inputs (nx 1, nu 0, ny 1, np 0), with
/// only the required functions.
const ZERO_INPUTS_C: &str = r#"
typedef unsigned int emb_size_type;
typedef void *emb_handle;
#define UNUSED(a) (void)(a)
#define COUNT(name, n) emb_size_type name(emb_handle h) { UNUSED(h); return n; }
emb_handle createModel(void) { return 0; }
void freeModel(emb_handle m) { UNUSED(m); }
COUNT(getParameterCount, 0) COUNT(getStateCount, 1) COUNT(getInputCount, 0) COUNT(getOutputCount, 1)
int getInitialInputs(emb_handle m, double u0[]) { UNUSED(m); UNUSED(u0); return 0; }
int getInitialState(emb_handle m, const double u[], const double y[], double x0[])
{ UNUSED(m); UNUSED(u); UNUSED(y); x0[0] = 1.0; return 0; }
emb_handle createOptimizer(emb_handle m) { UNUSED(m); return 0; }
void freeOptimizer(emb_handle o) { UNUSED(o); }
emb_handle initOptContext(emb_handle o) { UNUSED(o); return 0; }
void freeOptContext(emb_handle o, emb_handle c) { UNUSED(o); UNUSED(c); }
COUNT(getOptModelParameterCount, 0) COUNT(getOptModelStateCount, 1)
COUNT(getOptModelInputCount, 0) COUNT(getOptModelOutputCount, 1) COUNT(getOptParameterCount, 0)
int makeOptStep(emb_handle o, emb_handle c, const double x[], const double up[], double u[])
{ UNUSED(o); UNUSED(c); UNUSED(x); UNUSED(up); UNUSED(u); return 0; }
emb_handle createObserver(emb_handle m) { UNUSED(m); return 0; }
void freeObserver(emb_handle o) { UNUSED(o); }
emb_handle initObsContext(emb_handle o) { UNUSED(o); return 0; }
void freeObsContext(emb_handle o, emb_handle c) { UNUSED(o); UNUSED(c); }
COUNT(getObsModelParameterCount, 0) COUNT(getObsModelStateCount, 1)
COUNT(getObsModelInputCount, 0) COUNT(getObsModelOutputCount, 1) COUNT(getObsParameterCount, 0)
int makeObsStep(emb_handle o, emb_handle c, const double u[], const double y[],
                const double xp[], double x[])
{ UNUSED(o); UNUSED(c); UNUSED(u); UNUSED(xp); x[0] = y[0]; return 0; }
emb_handle createSimApp(void) { return 0; }
void freeSimApp(emb_handle s) { UNUSED(s); }
void initSimApp(emb_handle s) { UNUSED(s); }
int makeSimStep(emb_handle s, const double u[], double y[], double p[])
{ UNUSED(s); UNUSED(u); UNUSED(p); y[0] = 1.0; return 0; }
COUNT(getSimParameterCount, 0) COUNT(getSimStateCount, 1)
"#;

#[test]
fn zero_inputs_are_refused() {
    // supervisor.rs refuses a model without inputs: the optimizer would have nothing to
    // compute.
    let dir = TempDir::new("zero-in-lib");
    let src = write_file(dir.path(), "zero_inputs.c", ZERO_INPUTS_C);
    let lib = dir.join("libzero_inputs.so");
    output_ok(
        Command::new("cc")
            .args(["-std=c99", "-Wall", "-Werror", "-shared", "-fPIC", "-o"])
            .arg(&lib)
            .arg(&src),
        "building the zero-inputs plugin",
    );
    let libs = [lib.clone(), lib.clone(), lib.clone(), lib.clone()];
    let (cwd, run) = gems(&libs, "3", &[], "zero-in");
    run.expect_code(2);
    let msg = run.one_line_error();
    assert!(msg.contains(&lib.display().to_string()), "{msg}");
    assert!(
        msg.contains("getInputCount") && msg.contains("input"),
        "{msg}"
    );
    assert!(!cwd.join("GEMSTrace.log").exists(), "a trace was written");
}

#[test]
fn step_error_in_gems_mode_stops_cleanly_with_steps_0_to_48_on_disk() {
    let (dir, run) = gems(
        &di(),
        "100",
        &[("EMB_FAULT", "makeOptStep@49=rc:7")],
        "rc7-gems",
    );
    run.expect_code(1);
    let line = run.one_line_error();
    assert!(line.contains("makeOptStep"), "{line}");
    assert!(line.contains("step 49"), "{line}");
    assert!(numbers(line).contains(&7), "code 7 not named: {line}");
    let trace = read(&dir.join("GEMSTrace.log"));
    assert_eq!(check_complete_trace(&trace, DI_VALUES), 49);
    let expected: Vec<String> = di_gems_trajectory(49)
        .iter()
        .enumerate()
        .map(|(k, s)| gems_row(k, &s.values()))
        .collect();
    assert_eq!(data_rows(&trace), expected);
    // MEAS.log has the three calls of every completed step.
    assert_eq!(read(&dir.join("MEAS.log")).lines().count(), 1 + 3 * 49);
}

#[test]
fn step_error_in_run_mode_stops_cleanly_with_steps_0_to_48_on_disk() {
    let dir = TempDir::new("rc7-run");
    let (file, _) = run_file(dir.path(), &di(), &periodic(100, ""));
    let (out, run) = run_cmd(&dir, &file, &[], &[("EMB_FAULT", "makeOptStep@49=rc:7")]);
    run.expect_code(1);
    let line = error_line(&run);
    assert!(line.contains("makeOptStep"), "{line}");
    assert!(line.contains("step 49"), "{line}");
    assert!(numbers(line).contains(&7), "code 7 not named: {line}");
    assert_eq!(
        check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
        49
    );
    let report = common::report(&out);
    assert_eq!(report.member("stop_reason").str(), "error");
    assert_eq!(report.member("cycles").num(), 49.0);
    assert_eq!(report.member("last_step").num(), 48.0);
    let detail = report.member("stop_detail").str();
    assert!(
        detail.contains("makeOptStep") && detail.contains("49") && detail.contains('7'),
        "{detail}"
    );
    // The layout line, the column names, 49 records.
    assert_eq!(read(&out.join("timing.csv")).lines().count(), 2 + 49);
}

#[test]
fn nan_in_gems_mode_stops_naming_function_step_and_element() {
    let (dir, run) = gems(
        &di(),
        "100",
        &[("EMB_FAULT", "makeOptStep@10=nan:0")],
        "nan-gems",
    );
    run.expect_code(1);
    let line = run.one_line_error();
    assert!(line.contains("makeOptStep"), "{line}");
    assert!(line.contains("step 10"), "{line}");
    assert!(line.contains("element 0"), "{line}");
    let trace = read(&dir.join("GEMSTrace.log"));
    assert_eq!(check_complete_trace(&trace, DI_VALUES), 10);
    assert!(
        !trace.contains("nan"),
        "a non-finite value reached the trace"
    );
}

#[test]
fn nan_in_run_mode_stops_by_default() {
    let dir = TempDir::new("nan-run");
    let (file, _) = run_file(dir.path(), &di(), &periodic(100, ""));
    let (out, run) = run_cmd(&dir, &file, &[], &[("EMB_FAULT", "makeOptStep@10=nan:0")]);
    run.expect_code(1);
    let line = error_line(&run);
    for what in ["makeOptStep", "step 10", "element 0"] {
        assert!(line.contains(what), "{what} not in {line}");
    }
    let report = common::report(&out);
    assert_eq!(report.member("stop_reason").str(), "nan");
    assert_eq!(
        check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
        10
    );
}

/// The one error line of a `run` that stopped abnormally: stderr holds no panic, and
/// besides `rt-runner: warning:` lines (real-time settings not in effect) and the safe-stop
/// note, exactly one line.
fn error_line(run: &Run) -> &str {
    run.expect_no_panic();
    let lines: Vec<&str> = run
        .stderr
        .lines()
        .filter(|l| {
            !l.starts_with("rt-runner: warning:") && !l.starts_with("rt-runner: safe stop:")
        })
        .collect();
    assert_eq!(lines.len(), 1, "not one error line:\n{}", run.stderr);
    lines[0]
}

/// A run with `nan = "continue"` and a NaN at step 10; returns the output folder and result.
fn nan_continue_run(dir: &TempDir) -> (PathBuf, Run) {
    let (file, _) = run_file(dir.path(), &di(), &periodic(100, "nan = \"continue\"\n"));
    run_cmd(dir, &file, &[], &[("EMB_FAULT", "makeOptStep@10=nan:0")])
}

#[test]
fn nan_continue_completes_the_run() {
    let dir = TempDir::new("nan-continue");
    let (out, run) = nan_continue_run(&dir);
    run.expect_code(0).expect_no_panic();
    let report = common::report(&out);
    assert_eq!(report.member("stop_reason").str(), "steps");
    assert_eq!(report.member("cycles").num(), 100.0);
    assert_eq!(
        check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
        100
    );
}

#[test]
fn nan_continue_counts_the_events_in_the_report() {
    let dir = TempDir::new("nan-continue-count");
    let (out, run) = nan_continue_run(&dir);
    run.expect_code(0).expect_no_panic();
    let report = common::report(&out);
    // An event is a call whose output is not finite. The NaN in step 10's controls reaches
    // the plant, whose state stays NaN: step 10 has two events (makeOptStep's ucur, then
    // makeSimStep's meascur), and each of steps 11 to 99 three (the observer passes the
    // measurement through, the feedback of a NaN state is NaN, and so is the plant's).
    let events = report.member("nan_events").num();
    assert_eq!(events, (2 + 3 * 89) as f64, "report.json nan_events");
    // timing.csv's flag 16 (NaN seen) marks exactly the steps 10 to 99.
    let timing = read(&out.join("timing.csv"));
    // After the layout line (`# rt-runner timing.csv layout N`), the column names.
    let mut lines = timing.lines().skip_while(|l| l.starts_with('#'));
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let flags = header
        .iter()
        .position(|h| *h == "flags")
        .expect("a flags column");
    let nan_steps: Vec<u64> = lines
        .map(|l| l.split(',').collect::<Vec<&str>>())
        .filter(|f| f[flags].parse::<u64>().expect("flags") & 16 != 0)
        .map(|f| f[0].parse().expect("step"))
        .collect();
    assert_eq!(
        nan_steps,
        (10..100).collect::<Vec<u64>>(),
        "steps with flag 16"
    );
}

#[test]
fn config_errors_name_file_line_and_key() {
    // (case, the text after [plugins], the line prefix that is wrong, the key named)
    let cases = [
        (
            "unknown key",
            "[cycle]\nperiod_us = 1000\nbogus = 3\n",
            "bogus",
            "bogus",
        ),
        (
            "wrong type",
            "[cycle]\nperiod_us = \"fast\"\n",
            "period_us",
            "period_us",
        ),
        (
            "negative period",
            "[cycle]\nperiod_us = -5\n",
            "period_us",
            "period_us",
        ),
        (
            "priority 0 with fifo",
            "[realtime]\npolicy = \"fifo\"\npriority = 0\n",
            "priority",
            "priority",
        ),
        (
            "priority 100 with fifo",
            "[realtime]\npolicy = \"fifo\"\npriority = 100\n",
            "priority",
            "priority",
        ),
        (
            "a CPU that does not exist",
            "[realtime]\ncpu = 4096\n",
            "cpu",
            "cpu",
        ),
        ("steps 0", "[cycle]\nsteps = 0\n", "steps", "steps"),
        (
            "unknown key in another table",
            "[cycle]\nsteps = 10\n[output]\ntrace = true\nbogus_output = 1\n",
            "bogus_output",
            "bogus_output",
        ),
    ];
    for (case, extra, at, key) in cases {
        let dir = TempDir::new("config");
        let (file, text) = run_file(dir.path(), &di(), extra);
        let line = line_of(&text, at);
        let (out, run) = run_cmd(&dir, &file, &[], &[]);
        run.expect_code(2);
        let msg = run.one_line_error();
        let file_line = format!("{}:{line}", file.display());
        assert!(
            msg.contains(&file_line),
            "{case}: {file_line:?} not in {msg:?}"
        );
        assert!(msg.contains(key), "{case}: key {key:?} not in {msg:?}");
        assert!(!out.exists(), "{case}: an output folder was made");
    }
}

/// The di run file of a `steps`-step run at 1 ms with the optimizer's gains set and `extra`
/// after it.
fn gains_run(steps: u64, extra: &str) -> String {
    format!(
        "{}[optimizer]\nparameters = {{ kp = 2.0, kd = 3.0 }}\n[output]\nplots = false\n{extra}",
        periodic(steps, "")
    )
}

/// An `[[events]]` table at `at` setting the optimizer's `kp`.
fn kp_event(at: &str) -> String {
    format!("[[events]]\n{at}\noptimizer.parameters = {{ kp = 1.0 }}\n")
}

/// Runs each case (name, the text after `[plugins]`, command-line options, the start of the
/// wrong line, the message after `FILE:LINE: `) and asserts exit 2, that one line, and no
/// output folder; reports every case that does not hold, not only the first.
fn assert_refused_before_running(cases: &[(&str, String, &[&str], &str, &str)]) {
    let mut wrong = Vec::new();
    for (case, extra, args, at, want) in cases {
        let dir = TempDir::new("past-the-end");
        let (file, text) = run_file(dir.path(), &di(), extra);
        let want = format!(
            "rt-runner: {}:{}: {want}",
            file.display(),
            line_of(&text, at)
        );
        let (out, run) = run_cmd(&dir, &file, args, &[]);
        if run.code != Some(2) || run.stderr.trim_end() != want || out.exists() {
            wrong.push(format!(
                "{case}: wanted exit 2, no {}, and\n{want}\n{}",
                out.display(),
                run.show()
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n\n"));
}

#[test]
fn an_event_after_the_last_step_is_an_error_naming_the_key_its_line_and_the_length() {
    assert_refused_before_running(&[
        (
            "a step after the last",
            gains_run(2000, &kp_event("step = 999999")),
            &[],
            "step = 999999",
            "events[0].step: step 999999 is after the end of the run (2000 steps from cycle.steps, 0 to 1999): the event would never apply",
        ),
        (
            "the step after the last",
            gains_run(2000, &(kp_event("step = 1999") + &kp_event("step = 2000"))),
            &[],
            "step = 2000",
            "events[1].step: step 2000 is after the end of the run (2000 steps from cycle.steps, 0 to 1999): the event would never apply",
        ),
        (
            "a time after the last step's",
            gains_run(2000, &kp_event("t_s = 1e300")),
            &[],
            "t_s = 1e300",
            "events[0].t_s: t_s = 1e300 falls after the end of the run (2000 steps of 0.001 s from cycle.steps, 0 to 1999): the event would never apply",
        ),
    ]);
}

#[test]
fn a_rate_slower_than_the_run_is_an_error_naming_the_key_its_line_and_the_length() {
    assert_refused_before_running(&[
        (
            "an optimizer that would run once",
            gains_run(2000, "[rates]\noptimizer = 1000000\n"),
            &[],
            "optimizer = 1000000",
            "rates.optimizer: 1000000 base periods is not less than the run (2000 steps from cycle.steps): the optimizer would run at step 0 only, and its result, due at step 1000000, would never be applied",
        ),
        (
            "an observer whose first result is due after the last step",
            gains_run(2000, "[rates]\nobserver = 2000\n"),
            &[],
            "observer = 2000",
            "rates.observer: 2000 base periods is not less than the run (2000 steps from cycle.steps): the observer would run at step 0 only, and its result, due at step 2000, would never be applied",
        ),
    ]);
}

#[test]
fn the_run_length_that_counts_is_the_one_steps_leaves() {
    assert_refused_before_running(&[
        (
            "an event after the steps --steps leaves",
            gains_run(100_000, &kp_event("step = 5000")),
            &["--steps", "2000"],
            "step = 5000",
            "events[0].step: step 5000 is after the end of the run (2000 steps from --steps, 0 to 1999): the event would never apply",
        ),
        (
            "a rate slower than the steps --steps leaves",
            gains_run(100_000, "[rates]\noptimizer = 5000\n"),
            &["--steps", "2000"],
            "optimizer = 5000",
            "rates.optimizer: 5000 base periods is not less than the run (2000 steps from --steps): the optimizer would run at step 0 only, and its result, due at step 5000, would never be applied",
        ),
    ]);
    // Also when it lengthens the run: the file's 10 steps would end before the event and
    // before the optimizer's first result, the 20 that run do not.
    let dir = TempDir::new("past-the-end-ok");
    let extra = gains_run(10, &(kp_event("step = 15") + "[rates]\noptimizer = 12\n"));
    let (file, _) = run_file(dir.path(), &di(), &extra);
    let (out, run) = run_cmd(&dir, &file, &["--steps", "20"], &[]);
    run.expect_code(0);
    assert!(out.join("report.json").is_file(), "{}", run.show());
}

#[test]
fn unwritable_output_folder_fails_before_any_plugin_is_created() {
    let dir = TempDir::new("unwritable");
    let afile = write_file(dir.path(), "afile", "a regular file\n");
    let bad_out = afile.join("sub");
    let (file, _) = run_file(dir.path(), &di(), &periodic(10, ""));
    let args: Vec<OsString> = vec![
        "run".into(),
        (&file).into(),
        "--out".into(),
        (&bad_out).into(),
    ];
    let run = run_in(dir.path(), &args, &[]);
    run.expect_code(2);
    let msg = run.one_line_error();
    assert!(
        msg.contains(&bad_out.display().to_string()),
        "the folder is not named: {msg}"
    );
    // With a library that cannot even be loaded, the folder error still comes first: the
    // folder is checked before any plugin is loaded or created.
    let (file, _) = run_file(
        dir.path(),
        &di_with(0, &dir.join("no-such-model.so")),
        &periodic(10, ""),
    );
    let args: Vec<OsString> = vec![
        "run".into(),
        (&file).into(),
        "--out".into(),
        (&bad_out).into(),
    ];
    let run = run_in(dir.path(), &args, &[]);
    run.expect_code(2);
    let msg = run.one_line_error();
    assert!(
        msg.contains(&bad_out.display().to_string()) && !msg.contains("cannot load"),
        "the folder error does not come first: {msg}"
    );
}

#[test]
fn sigterm_mid_run_stops_cleanly_with_complete_logs() {
    stop_signal_mid_run(libc::SIGTERM, "sigterm", (0, "signal"));
}

#[test]
fn sigint_mid_run_stops_cleanly_with_complete_logs() {
    stop_signal_mid_run(libc::SIGINT, "sigint", (0, "signal"));
}

#[test]
fn sighup_mid_run_stops_cleanly_with_complete_logs() {
    // The terminal went away: not a stop the user asked for (docs/src/faults.md, the stop_reason table).
    stop_signal_mid_run(libc::SIGHUP, "sighup", (1, "hangup"));
}

#[test]
fn a_second_stop_signal_abandons_a_run_stuck_in_a_plugin() {
    // makeOptStep hangs at step 30 and the watchdog is off: the first SIGINT cannot stop the
    // run at a cycle boundary; the second abandons it, with steps 0-29 on disk.
    let dir = TempDir::new("second-signal");
    let (file, _) = run_file(
        dir.path(),
        &di(),
        &periodic(100_000, "watchdog_periods = 0\n"),
    );
    let (out, child) = start_long_run(&dir, &file, &[("EMB_FAULT", "makeOptStep@30=hang")]);
    // Step 30 comes 30 ms after the start; the run is stuck in it well before this.
    std::thread::sleep(Duration::from_millis(500));
    child.signal(libc::SIGINT);
    std::thread::sleep(Duration::from_millis(300));
    child.signal(libc::SIGINT);
    let run = child.finish(Duration::from_secs(20));
    run.expect_code(1).expect_no_panic().expect_stderr(
        "a second stop signal before a cycle boundary: abandoned the RT thread in optimizer makeOptStep",
    );
    let report = common::report(&out);
    assert_eq!(report.member("stop_reason").str(), "forced", "{report:#}");
    assert_eq!(
        check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
        30
    );
}

/// Starts `rt-runner run FILE --out DIR/out` with the extra environment `env` and waits
/// until the run has started (SIGTERM blocked, so that the executive receives a stop signal
/// at a cycle boundary instead of dying of it); returns the output folder and the child.
fn start_long_run(dir: &TempDir, file: &Path, env: &[(&str, &str)]) -> (PathBuf, common::Running) {
    let out = dir.join("out");
    let mut c = command(dir.path());
    c.envs(env.iter().copied());
    let mut child = spawn(
        c,
        &[Path::new("run"), file, Path::new("--out"), out.as_path()],
        Capture::Pipes,
    );
    child.wait_until(Duration::from_secs(20), |pid| {
        blocks_signal(pid, libc::SIGTERM)
    });
    (out, child)
}

/// Sends `sig` to a long periodic run after about half a second: the exit status and stop
/// reason `(code, reason)`, a complete trace with its trailer, and as many timing lines as
/// trace rows.
fn stop_signal_mid_run(sig: libc::c_int, tag: &str, (code, reason): (i32, &str)) {
    let dir = TempDir::new(tag);
    let (file, _) = run_file(dir.path(), &di(), &periodic(100_000, ""));
    let (out, child) = start_long_run(&dir, &file, &[]);
    // Let it run for about half a second.
    std::thread::sleep(Duration::from_millis(500));
    child.signal(sig);
    let run = child.finish(Duration::from_secs(20));
    run.expect_code(code).expect_no_panic();

    let report = common::report(&out);
    assert_eq!(report.member("stop_reason").str(), reason);
    let trace = read(&out.join("GEMSTrace.log"));
    let rows = check_complete_trace(&trace, DI_VALUES);
    assert!(rows > 0, "no rows before the signal");
    assert!(rows < 100_000, "the run was not stopped");
    assert_eq!(
        report.member("cycles").num(),
        (rows as f64) + report.member("ring_dropped").num(),
        "cycles vs trace rows plus dropped records"
    );
    let timing = read(&out.join("timing.csv"));
    assert!(timing.ends_with('\n'), "timing.csv ends mid-line");
    assert_eq!(
        timing.lines().count(),
        2 + rows,
        "timing.csv lines (layout line, column names, records) vs trace rows"
    );
}

/// Asserts what a command whose stdout failed must give: exit 1, no panic, and as its last
/// line on stderr the one line that names the failed write.
#[track_caller]
fn expect_failed_stdout(run: &Run, bad: BadStdout) {
    run.expect_code(1).expect_no_panic();
    assert_eq!(run.last_stderr_line(), bad.error_line(), "{}", run.show());
}

#[test]
fn a_failed_write_to_stdout_exits_1_with_one_line_and_leaves_the_run_complete() {
    for bad in [BadStdout::DevFull, BadStdout::ClosedPipe] {
        let dir = TempDir::new("bad-stdout");
        let (file, _) = run_file(dir.path(), &di(), &periodic(50, ""));
        let out = dir.join("out");
        let run = run_with_bad_stdout(
            dir.path(),
            &[Path::new("run"), &file, Path::new("--out"), &out],
            bad,
        );
        expect_failed_stdout(&run, bad);
        let report = common::report(&out);
        assert_eq!(report.member("stop_reason").str(), "steps", "{bad:?}");
        assert_eq!(
            check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
            50,
            "{bad:?}"
        );
        // The layout line, the column names, 50 records.
        assert_eq!(
            read(&out.join("timing.csv")).lines().count(),
            2 + 50,
            "{bad:?}"
        );
        assert!(out.join("report.html").is_file(), "{bad:?}: no report.html");

        // `rt-runner report` rebuilds everything, then fails the same way.
        fs::remove_file(out.join("report.html")).expect("remove report.html");
        let run = run_with_bad_stdout(dir.path(), &[Path::new("report"), &out], bad);
        expect_failed_stdout(&run, bad);
        assert_eq!(common::report(&out).member("cycles").num(), 50.0, "{bad:?}");
        assert!(out.join("report.html").is_file(), "{bad:?}: not rebuilt");

        // And GEMS's -r, which writes its logs in the current folder.
        let run = run_with_bad_stdout(dir.path(), &gems_args(&di(), "20"), bad);
        expect_failed_stdout(&run, bad);
        assert_eq!(
            check_complete_trace(&read(&dir.join("GEMSTrace.log")), DI_VALUES),
            20,
            "{bad:?}"
        );
    }
}

/// The connection test (GEMS's `-t` and `check`) whose stdout fails: exit 1, one line.
#[test]
fn a_failed_write_to_stdout_in_the_connection_test_exits_1_with_one_line() {
    let dir = TempDir::new("bad-stdout-check");
    let [model, opt, ..] = di();
    let t0: [&Path; 3] = [Path::new("-t"), Path::new("0"), &model];
    let check: [&Path; 5] = [
        Path::new("check"),
        Path::new("--model"),
        &model,
        Path::new("--optimizer"),
        &opt,
    ];
    for bad in [BadStdout::DevFull, BadStdout::ClosedPipe] {
        expect_failed_stdout(&run_with_bad_stdout(dir.path(), &t0, bad), bad);
        expect_failed_stdout(&run_with_bad_stdout(dir.path(), &check, bad), bad);
    }
}

#[test]
fn a_setup_call_that_fails_exits_2_naming_the_library_and_the_function() {
    let libs = di();
    // (case, run file after [plugins], EMB_FAULT, the library named, what the line says)
    let cases = [
        (
            "setOptModelParameter refuses mass 0",
            format!(
                "{}[optimizer.model]\nparameters = {{ mass = 0.0 }}\n",
                periodic(10, "")
            ),
            "",
            &libs[1],
            "setOptModelParameter returned 4",
        ),
        (
            "the plant refuses the first sample",
            periodic(10, ""),
            "makeSimStep@0=rc:9",
            &libs[3],
            "makeSimStep returned 9",
        ),
    ];
    for (case, extra, fault, lib, what) in cases {
        let dir = TempDir::new("setup-call");
        let (file, _) = run_file(dir.path(), &libs, &extra);
        let (_, run) = run_cmd(&dir, &file, &[], &[("EMB_FAULT", fault)]);
        run.expect_code(2);
        let line = run.one_line_error();
        assert!(line.starts_with("rt-runner: setup: "), "{case}: {line}");
        assert!(line.contains(what), "{case}: {what:?} not in {line}");
        assert!(
            line.contains(&lib.display().to_string()),
            "{case}: {} not named in {line}",
            lib.display()
        );
    }
}

/// A negative override gets the run file's kind of error (naming the option and the value),
/// not clap's tip to pass it after `--`.
#[test]
fn negative_overrides_name_the_option() {
    let dir = TempDir::new("errors");
    for (flag, value) in [("--period-us", "-5"), ("--steps", "-1"), ("--cpu", "-2")] {
        let r = run_in(dir.path(), &["run", "no-such.toml", flag, value], &[]);
        assert_eq!(r.code, Some(2), "{}", r.show());
        assert_eq!(
            r.stderr,
            format!("rt-runner: {flag}: must not be negative, got {value}\n")
        );
    }
}

/// `rt-runner --help` lists every subcommand and GEMS's forms, and the help it points at
/// exists: `rt-runner help COMMAND` and `rt-runner COMMAND --help` for each.
#[test]
fn the_help_lists_every_command_and_the_gems_forms() {
    let dir = TempDir::new("errors");
    let r = run_in(dir.path(), &["--help"], &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    let commands = ["run", "report", "check", "bench", "doctor"];
    for c in commands {
        assert!(
            r.stdout
                .lines()
                .any(|l| l.trim_start().starts_with(&format!("{c} "))),
            "{c} not listed:\n{}",
            r.stdout
        );
        for args in [vec!["help", c], vec![c, "--help"]] {
            let h = run_in(dir.path(), &args, &[]);
            assert_eq!(h.code, Some(0), "{args:?}: {}", h.show());
            assert!(
                h.stdout.contains(&format!("Usage: rt-runner {c}")),
                "{}",
                h.stdout
            );
        }
    }
    for form in [
        "rt-runner -r model opt obs sim steps",
        "rt-runner -r optmodel obsmodel opt obs sim steps",
        "rt-runner -t model opt obs sim [nu ny]",
        "rt-runner -t optmodel obsmodel opt obs sim [nu ny]",
        "-t 0 model | -t 1 opt | -t 2 obs | -t 3 sim nu ny",
    ] {
        assert!(r.stdout.contains(form), "{form} not in:\n{}", r.stdout);
    }
    let gems = run_in(dir.path(), &["-h"], &[]);
    assert_eq!(gems.code, Some(0), "the -h it points at: {}", gems.show());
}
