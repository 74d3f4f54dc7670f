//! Hostile plugins and hostile input (issue 10): runs that must never mix or vanish, plugins
//! that end the process or signal it, and inputs no ordinary run file holds. Each test checks
//! what the process ended with, what it said, which party it blamed, and what it left on
//! disk.
//!
//! Run files use `policy = "other"` without memory locking, so that they need no privileges.
//! Call indices of the fault injection (`EMB_FAULT`, see
//! `plugins/c-double-integrator/di_fault.h`): in `run` mode `makeSimStep` call 0 is the
//! executive's setup sample, so cycle step k calls `makeSimStep` with index k + 1 and
//! `makeObsStep`/`makeOptStep` with index k. Build the binary first: `cargo build --workspace`.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::{
    check_complete_trace, data_rows, di, needs_root, plugins_table, read, report, spawn, toml_str,
    write_file, Capture, JsonExt, Run, TempDir, UNPRIVILEGED,
};

/// Values per trace row of the double integrator: 2 states, 2 outputs, 1 input, 1 parameter.
const DI_VALUES: usize = 6;

/// How long any single `rt-runner` run of these tests may take before it is killed.
const TIMEOUT: Duration = Duration::from_secs(30);

/// Writes `dir/run.toml`: the double integrator for `steps` steps at 1 kHz, the `[env]`
/// lines `env` (may be empty), `[output] dir = out` and the `extra` tables; returns its path.
fn di_run_file(dir: &Path, env: &str, steps: u64, out: &Path, extra: &str) -> PathBuf {
    let text = format!(
        "[env]\n{env}\n{}\n[cycle]\nperiod_us = 1000\nsteps = {steps}\n\n{UNPRIVILEGED}\n[output]\ndir = {}\n\n{extra}",
        plugins_table(&di()),
        toml_str(out)
    );
    write_file(dir, "run.toml", &text)
}

/// `rt-runner run FILE` in `cwd`, no core dumps, to its end (killed after [`TIMEOUT`]).
fn run_file(cwd: &Path, file: &Path) -> Run {
    spawn(
        common::command(cwd),
        &[Path::new("run"), file],
        Capture::Pipes,
    )
    .finish(TIMEOUT)
}

/// The folder a run printed as `run folder DIR`.
fn run_folder_of(run: &Run) -> PathBuf {
    run.stdout
        .lines()
        .find_map(|l| l.strip_prefix("run folder "))
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("no 'run folder' line: {}", run.show()))
}

// ---------------------------------------------------------------------------------------
// Runs never mix or vanish (items 1-3)
// ---------------------------------------------------------------------------------------

/// Eight `rt-runner run` processes started at once with the same output folder, twenty
/// times: each gets a folder of its own, and each folder holds one complete run (its trace
/// has exactly the requested rows, MEAS.log three lines per step).
#[test]
fn eight_simultaneous_runs_get_eight_folders_twenty_times() {
    const PROCESSES: usize = 8;
    const ROUNDS: usize = 20;
    const STEPS: u64 = 5;
    let dir = TempDir::new("race");
    for round in 0..ROUNDS {
        let out = dir.join(&format!("round{round}/out"));
        let file = di_run_file(dir.path(), "", STEPS, &out, "");
        let running: Vec<_> = (0..PROCESSES)
            .map(|_| {
                spawn(
                    common::command(dir.path()),
                    &[Path::new("run"), &file],
                    Capture::Pipes,
                )
            })
            .collect();
        let runs: Vec<Run> = running.into_iter().map(|r| r.finish(TIMEOUT)).collect();
        let mut folders = Vec::new();
        for run in &runs {
            run.expect_code(0).expect_no_panic();
            let folder = run_folder_of(run);
            let trace = read(&folder.join("GEMSTrace.log"));
            assert_eq!(
                check_complete_trace(&trace, DI_VALUES),
                STEPS as usize,
                "round {round}: {}",
                folder.display()
            );
            let meas = read(&folder.join("MEAS.log"));
            assert_eq!(
                meas.lines().count(),
                1 + 3 * STEPS as usize,
                "round {round}: MEAS.log of {} is mixed:\n{meas}",
                folder.display()
            );
            folders.push(folder);
        }
        folders.sort();
        folders.dedup();
        assert_eq!(
            folders.len(),
            PROCESSES,
            "round {round}: {PROCESSES} runs shared folders: {folders:?}"
        );
    }
}

/// `[output] dir = ""` is a run-file error naming the line, and nothing is written into the
/// current folder.
#[test]
fn empty_output_dir_is_refused() {
    let dir = TempDir::new("empty-out");
    let text = format!(
        "{}\n{UNPRIVILEGED}\n[output]\ndir = \"\"\n",
        plugins_table(&di())
    );
    let file = write_file(dir.path(), "run.toml", &text);
    let run = run_file(dir.path(), &file);
    run.expect_code(2);
    let line = common::line_of(&text, "dir = ");
    let err = run.one_line_error();
    assert!(
        err.contains(&format!("run.toml:{line}: output.dir: must not be empty")),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("run.toml")]);
}

/// A run killed with SIGKILL mid-run leaves a `report.json` that is a valid report saying
/// "incomplete", with the run file and the start time; `rt-runner report` then fills in the
/// figures from the files and keeps the stop reason.
#[test]
fn sigkill_leaves_an_incomplete_report_that_report_fills_in() {
    let dir = TempDir::new("kill9");
    let out = dir.join("out");
    let file = di_run_file(dir.path(), "", 100_000, &out, "");
    let mut running = spawn(
        common::command(dir.path()),
        &[Path::new("run"), &file],
        Capture::Pipes,
    );
    let trace = out.join("GEMSTrace.log");
    running.wait_until(TIMEOUT, |_| {
        std::fs::read_to_string(&trace).is_ok_and(|t| data_rows(&t).len() > 50)
    });
    running.signal(libc::SIGKILL);
    running.finish(TIMEOUT).expect_signal(libc::SIGKILL);

    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "incomplete", "{r:#}");
    assert_eq!(
        r.member("run_file").str(),
        file.display().to_string(),
        "{r:#}"
    );
    let start = r.member("start_time").str();
    assert!(
        start.len() == 20 && start.ends_with('Z') && start.as_bytes()[10] == b'T',
        "start_time {start:?}"
    );
    assert_eq!(r.member("cycles").count(), 0, "{r:#}");

    let rebuilt = common::output_of(common::command(dir.path()), &[Path::new("report"), &out]);
    rebuilt.expect_code(0).expect_no_panic();
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "incomplete", "{r:#}");
    assert_eq!(r.member("start_time").str(), start);
    assert!(r.member("cycles").count() > 50, "{r:#}");
    assert!(r.member("last_step").count() > 49, "{r:#}");
}

// ---------------------------------------------------------------------------------------
// Plugins that end the process (items 9, 10)
// ---------------------------------------------------------------------------------------

/// `[env]` lines for a fault.
fn fault(spec: &str) -> String {
    format!("EMB_FAULT = \"{spec}\"\n")
}

/// A run whose optimizer calls `exit(code)` at step 100 of 300: exit status 1 (never the
/// plugin's status), the last line names the function, the step and the status, steps 0-99
/// are in every log, and report.json says `plugin_exit` with the culprit.
fn plugin_exit_at_step_100(code: i32) {
    let dir = TempDir::new("plugin-exit");
    let out = dir.join("out");
    let file = di_run_file(
        dir.path(),
        &fault(&format!("makeOptStep@100=exit:{code}")),
        300,
        &out,
        "",
    );
    let run = run_file(dir.path(), &file);
    run.expect_code(1).expect_no_panic();
    assert_eq!(
        run.last_stderr_line(),
        format!(
            "rt-runner: plugin_exit: optimizer makeOptStep called exit({code}) at step 100; steps 0-99 are on disk"
        ),
        "{}",
        run.show()
    );
    assert_eq!(
        check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES),
        100
    );
    // The layout line, the column names, 100 records.
    assert_eq!(read(&out.join("timing.csv")).lines().count(), 2 + 100);
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "plugin_exit", "{r:#}");
    assert_eq!(r.member("last_step").count(), 99, "{r:#}");
    let c = r.member("culprit");
    assert_eq!(c.member("function").str(), "makeOptStep", "{r:#}");
    assert_eq!(c.member("step").count(), 100, "{r:#}");
    assert_eq!(c.member("exit_status").num() as i32, code, "{r:#}");
}

#[test]
fn plugin_exit_0_at_step_100_is_a_failed_run_with_steps_0_to_99() {
    plugin_exit_at_step_100(0);
}

#[test]
fn plugin_exit_3_at_step_100_is_a_failed_run_with_steps_0_to_99() {
    plugin_exit_at_step_100(3);
}

/// A setup run with `env` that ends by the plugin: `status` (exit code) or `signal`, and
/// the last line of stderr equals `last`. Returns the run folder's report, if any.
fn setup_failure(
    env: &str,
    library: Option<(usize, &Path)>,
    code: Option<i32>,
    signal: Option<i32>,
    last: &str,
) -> Option<serde_json::Value> {
    let dir = TempDir::new("setup-fault");
    let out = dir.join("out");
    let mut file = di_run_file(dir.path(), env, 10, &out, "");
    if let Some((i, m)) = library {
        let text = read(&file).replacen(&toml_str(&di()[i]), &toml_str(m), 1);
        file = write_file(dir.path(), "run.toml", &text);
    }
    let run = run_file(dir.path(), &file);
    if let Some(c) = code {
        run.expect_code(c);
    }
    if let Some(s) = signal {
        run.expect_signal(s);
    }
    run.expect_no_panic();
    let sim = di()[3].display().to_string();
    let lib = library.map_or(sim, |(_, m)| m.display().to_string());
    assert_eq!(
        run.last_stderr_line(),
        last.replace("LIB", &lib),
        "{}",
        run.show()
    );
    out.join("report.json").is_file().then(|| report(&out))
}

#[test]
fn plugin_exit_during_setup_ends_with_2_naming_the_phase_and_function() {
    for (spec, function) in [
        ("makeSimStep@0=exit:3", "makeSimStep"),
        ("initSimApp@0=exit:0", "initSimApp"),
    ] {
        let status = spec.rsplit(':').next().unwrap();
        let r = setup_failure(
            &fault(spec),
            None,
            Some(2),
            None,
            &format!(
                "rt-runner: plugin_exit: called exit({status}) in simulation {function} during setup (LIB)"
            ),
        )
        .expect("a report");
        assert_eq!(r.member("stop_reason").str(), "plugin_exit", "{r:#}");
        let c = r.member("culprit");
        assert_eq!(c.member("phase").str(), "setup");
        assert_eq!(c.member("function").str(), function);
        assert_eq!(c.member("library").str(), di()[3].display().to_string());
    }
}

#[test]
fn a_library_constructor_that_exits_or_crashes_is_named() {
    let bad = common::plugin("libbad_ctor.so");
    let r = setup_failure(
        "EMB_CTOR_FAULT = \"exit:4\"\n",
        Some((0, &bad)),
        Some(2),
        None,
        "rt-runner: plugin_exit: called exit(4) while loading model library LIB (its constructor)",
    )
    .expect("a report");
    assert_eq!(r.member("culprit").member("phase").str(), "loading");
    let r = setup_failure(
        "EMB_CTOR_FAULT = \"segv\"\n",
        Some((0, &bad)),
        None,
        Some(libc::SIGSEGV),
        "rt-runner: crash: SIGSEGV while loading model library LIB (its constructor)",
    )
    .expect("the reserved report");
    assert_eq!(r.member("stop_reason").str(), "incomplete", "{r:#}");
}

#[test]
fn a_crash_in_setup_names_the_function_and_the_library() {
    for (spec, sig, name, function) in [
        ("initSimApp@0=segv", libc::SIGSEGV, "SIGSEGV", "initSimApp"),
        (
            "makeSimStep@0=abort",
            libc::SIGABRT,
            "SIGABRT",
            "makeSimStep",
        ),
    ] {
        setup_failure(
            &fault(spec),
            None,
            None,
            Some(sig),
            &format!("rt-runner: crash: {name} in simulation {function} during setup (LIB)"),
        );
    }
}

#[test]
fn a_crash_or_exit_in_an_estimators_setup_call_names_the_function() {
    let opt = common::plugin("libfaulty_opt.so");
    let obs = common::plugin("libfaulty_obs.so");
    let r = setup_failure(
        "FAULTY_OPT = \"createOptimizer=segv\"\n",
        Some((1, &opt)),
        None,
        Some(libc::SIGSEGV),
        "rt-runner: crash: SIGSEGV in optimizer createOptimizer during setup (LIB)",
    )
    .expect("the reserved report");
    assert_eq!(r.member("stop_reason").str(), "incomplete", "{r:#}");
    setup_failure(
        "FAULTY_OPT = \"initOptContext=exit:3\"\n",
        Some((1, &opt)),
        Some(2),
        None,
        "rt-runner: plugin_exit: called exit(3) in optimizer initOptContext during setup (LIB)",
    );
    // Every setup call is marked, not only the create and init calls: a name function too.
    setup_failure(
        "FAULTY_OPT = \"getOptParameterName=segv\"\n",
        Some((1, &opt)),
        None,
        Some(libc::SIGSEGV),
        "rt-runner: crash: SIGSEGV in optimizer getOptParameterName during setup (LIB)",
    );
    for (fault, function) in [
        ("createObserver=segv", "createObserver"),
        ("initObsContext=segv", "initObsContext"),
    ] {
        setup_failure(
            &format!("FAULTY_OBS = \"{fault}\"\n"),
            Some((2, &obs)),
            None,
            Some(libc::SIGSEGV),
            &format!("rt-runner: crash: SIGSEGV in observer {function} during setup (LIB)"),
        );
    }
    let r = setup_failure(
        "FAULTY_OBS = \"initObsContext=exit:3\"\n",
        Some((2, &obs)),
        Some(2),
        None,
        "rt-runner: plugin_exit: called exit(3) in observer initObsContext during setup (LIB)",
    )
    .expect("a report");
    assert_eq!(r.member("stop_reason").str(), "plugin_exit", "{r:#}");
    let c = r.member("culprit");
    assert_eq!(c.member("phase").str(), "setup");
    assert_eq!(c.member("role").str(), "observer");
    assert_eq!(c.member("function").str(), "initObsContext");
    assert_eq!(c.member("library").str(), obs.display().to_string());
}

// ---------------------------------------------------------------------------------------
// A plugin that changes the RT thread's scheduling or memory locking (item 12)
// ---------------------------------------------------------------------------------------

/// One entry of `rt.changed_during_run`: what, from, to, step.
type RtChange = (String, String, String, u64);

/// A SCHED_FIFO 80 run of 4000 steps at 1 kHz with locked memory and the fault `spec`
/// (needs root); returns the report's `rt.changed_during_run` as (what, from, to, step) and
/// the summary's line about it.
fn rt_drift_run(spec: &str) -> (Vec<RtChange>, Option<String>) {
    let dir = TempDir::new("rt-drift");
    let out = dir.join("out");
    let text = format!(
        "[env]\n{}\n{}\n[cycle]\nperiod_us = 1000\nsteps = 4000\n\n\
         [realtime]\npolicy = \"fifo\"\npriority = 80\nlock_memory = true\n\
         cpu_dma_latency = false\n\n[output]\ndir = {}\n",
        fault(spec),
        plugins_table(&di()),
        toml_str(&out)
    );
    let file = write_file(dir.path(), "run.toml", &text);
    let run = run_file(dir.path(), &file);
    run.expect_code(0).expect_no_panic();
    let r = report(&out);
    let rt = r.member("rt");
    assert_eq!(rt.member("policy").str(), "fifo", "{r:#}");
    assert!(
        rt.member("memory_locked").as_bool().expect("a bool"),
        "{r:#}"
    );
    let changes = rt
        .get("changed_during_run")
        .and_then(|c| c.as_array())
        .map_or_else(Vec::new, |c| {
            c.iter()
                .map(|c| {
                    (
                        c.member("what").str().to_string(),
                        c.member("from").str().to_string(),
                        c.member("to").str().to_string(),
                        c.member("step").count(),
                    )
                })
                .collect()
        });
    let line = run
        .stdout
        .lines()
        .find(|l| l.starts_with("rt changed during the run: "))
        .map(str::to_string);
    (changes, line)
}

/// Asserts one change per `(what, from, to)` of `want`, each first seen at a step after the
/// fault's step 200 and before the end, and the summary's line naming each.
fn assert_rt_changes(spec: &str, want: &[(&str, &str, &str)]) {
    let (changes, line) = rt_drift_run(spec);
    let got: Vec<(&str, &str, &str)> = changes
        .iter()
        .map(|(w, f, t, _)| (w.as_str(), f.as_str(), t.as_str()))
        .collect();
    assert_eq!(got, want, "{changes:?}");
    let line = line.unwrap_or_else(|| panic!("no 'rt changed' line in the summary"));
    for (what, from, to, step) in &changes {
        assert!((200..4000).contains(step), "{changes:?}");
        let text = format!("{what} {from} -> {to} (first seen at step {step})");
        assert!(line.contains(&text), "{line:?} lacks {text:?}");
    }
}

/// A plugin that switches the RT thread to SCHED_OTHER mid-run: the report and the summary
/// say that the policy and the priority changed, and at which step that was first seen.
#[test]
fn a_plugin_that_switches_the_rt_thread_to_sched_other_is_named() {
    if !needs_root() {
        return;
    }
    assert_rt_changes(
        "makeOptStep@200=sched_other",
        &[("policy", "fifo", "other"), ("priority", "80", "0")],
    );
}

/// A plugin that calls `munlockall()` mid-run: the report and the summary say that memory
/// is no longer locked, and at which step that was first seen.
#[test]
fn a_plugin_that_unlocks_memory_is_named() {
    if !needs_root() {
        return;
    }
    assert_rt_changes(
        "makeObsStep@200=munlockall",
        &[("memory", "locked", "not locked (VmLck 0 kB)")],
    );
}

/// Without such a plugin nothing changed, and neither the report nor the summary says so.
#[test]
fn a_run_whose_plugins_leave_the_rt_thread_alone_reports_no_change() {
    if !needs_root() {
        return;
    }
    let (changes, line) = rt_drift_run("");
    assert!(changes.is_empty(), "{changes:?}");
    assert_eq!(line, None);
}

// ---------------------------------------------------------------------------------------
// Signals that plugins raise (item 13) and stop reasons (item 5)
// ---------------------------------------------------------------------------------------

/// `raise(SIGTERM)` inside makeOptStep goes to the RT thread, which blocks it: the run
/// completes, and the report names the signal left pending there.
#[test]
fn sigterm_raised_on_the_rt_thread_is_named_in_the_report() {
    let dir = TempDir::new("raise-term");
    let out = dir.join("out");
    let file = di_run_file(
        dir.path(),
        &fault("makeOptStep@20=raise:term"),
        50,
        &out,
        "",
    );
    let run = run_file(dir.path(), &file);
    run.expect_code(0).expect_no_panic();
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "steps", "{r:#}");
    let pending: Vec<&str> = r
        .member("rt")
        .member("pending_signals")
        .arr()
        .iter()
        .map(JsonExt::str)
        .collect();
    assert_eq!(pending, ["SIGTERM"], "{r:#}");
    assert!(run.stdout.contains("SIGTERM"), "{}", run.show());
}

/// `kill(getpid(), SIGTERM)` inside makeOptStep at step 20 is not a user's stop: it blames
/// the plugin, exit status 1, with every completed step on disk.
#[test]
fn sigterm_a_plugin_sends_its_own_process_blames_the_plugin() {
    let dir = TempDir::new("kill-term");
    let out = dir.join("out");
    // The call goes on for 200 ms after the kill, so that the signal arrives while it runs.
    let file = di_run_file(
        dir.path(),
        &fault("makeOptStep@20=kill:term,makeOptStep@20=sleep:200000"),
        1000,
        &out,
        "",
    );
    let run = run_file(dir.path(), &file);
    run.expect_code(1).expect_no_panic();
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "plugin_signal", "{r:#}");
    let c = r.member("culprit");
    assert_eq!(c.member("function").str(), "makeOptStep", "{r:#}");
    assert_eq!(c.member("step").count(), 20, "{r:#}");
    assert_eq!(c.member("signal").str(), "SIGTERM", "{r:#}");
    assert!(
        run.last_stderr_line()
            .contains("optimizer makeOptStep at step 20 sent SIGTERM to its own process"),
        "{}",
        run.show()
    );
    let rows = check_complete_trace(&read(&out.join("GEMSTrace.log")), DI_VALUES);
    assert!((21..1000).contains(&rows), "{rows} rows");
}

// ---------------------------------------------------------------------------------------
// Bad input is one line, never a panic or a hang (items 14, 17, 18, 19)
// ---------------------------------------------------------------------------------------

/// `[env]` with an empty key, a key with `=` or a value with NUL is a run-file error with
/// the line (it panicked in `set_var`), before any folder is made.
#[test]
fn bad_env_entries_are_run_file_errors() {
    for (entry, want) in [
        ("\"\" = \"x\"", "env: a variable name must not be empty"),
        (
            "\"A=B\" = \"x\"",
            "env.'A=B': a variable name must not contain '='",
        ),
        (
            "A = \"x\\u0000y\"",
            "env.'A': the value must not contain a NUL byte",
        ),
    ] {
        let dir = TempDir::new("bad-env");
        let out = dir.join("out");
        let file = di_run_file(dir.path(), entry, 10, &out, "");
        let run = run_file(dir.path(), &file);
        run.expect_code(2);
        let err = run.one_line_error();
        assert!(
            err.contains(&format!("run.toml:2: {want}")),
            "{entry}: {err}"
        );
        assert!(!out.exists(), "{entry}: a folder was made");
    }
}

/// A library path that is a FIFO, a character device, a socket or a directory is refused
/// at once, naming what it is (a FIFO hung in `dlopen`); a bare name still goes to
/// dlopen's own search.
#[test]
fn library_paths_that_are_not_regular_files_are_refused() {
    let dir = TempDir::new("not-regular");
    let fifo = dir.join("fifo.so");
    let c = std::ffi::CString::new(fifo.display().to_string()).unwrap();
    // SAFETY: `c` is a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let sock = dir.join("sock.so");
    let _listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
    let folder = dir.join("folder.so");
    std::fs::create_dir(&folder).unwrap();
    for (path, what) in [
        (fifo, "a FIFO"),
        (PathBuf::from("/dev/zero"), "a character device"),
        (sock, "a socket"),
        (folder, "a directory"),
    ] {
        let out = dir.join("out");
        let text = read(&di_run_file(dir.path(), "", 10, &out, "")).replacen(
            &toml_str(&di()[3]),
            &toml_str(&path),
            1,
        );
        let file = write_file(dir.path(), "run.toml", &text);
        let run = run_file(dir.path(), &file);
        run.expect_code(2);
        let err = run.one_line_error();
        assert!(
            err.contains(&format!(
                "cannot load simulation library {}: is {what}, not a regular file",
                path.display()
            )),
            "{err}"
        );
        assert!(run.elapsed < TIMEOUT, "{}", run.show());
    }
    // A bare name that is no file here is looked up by dlopen, as GEMS does: libm.so.6 is
    // a system library (it loads, then lacks the model functions).
    let bare: Vec<std::ffi::OsString> = [
        "-r",
        "libm.so.6",
        "libm.so.6",
        "libm.so.6",
        "libm.so.6",
        "1",
    ]
    .iter()
    .map(Into::into)
    .collect();
    let run = common::run_in(dir.path(), &bare, &[]);
    run.expect_code(2);
    // The message names the file the loader's search found, then the name as given.
    let err = run.one_line_error();
    let found = err
        .strip_prefix("rt-runner: cannot load model library ")
        .and_then(|r| {
            r.strip_suffix(
                " (libm.so.6, from the dynamic loader's search): \
                 required function createModel is missing",
            )
        })
        .unwrap_or_else(|| panic!("{err}"));
    let found = Path::new(found);
    assert!(found.is_absolute() && found.is_file(), "{err}");
    assert!(found.file_name().is_some_and(|n| n == "libm.so.6"), "{err}");
}

/// `-t 3 LIB NU NY` with an absurd NU is a usage error whose first line names the bound (the
/// executive allocated 800 GB and blamed the plugin), and STEPS of `-r` has one wording for
/// `-1` and `0`; `check --nu` is one line.
#[test]
fn absurd_sizes_and_steps_are_one_line_with_one_wording() {
    let dir = TempDir::new("absurd-sizes");
    let sim = di()[3].clone().into_os_string();
    let run = common::run_in(
        dir.path(),
        &[
            "-t".into(),
            "3".into(),
            sim.clone(),
            "99999999999".into(),
            "2".into(),
        ],
        &[],
    );
    run.expect_code(2).expect_no_panic();
    assert_eq!(
        run.stderr.lines().next().unwrap_or(""),
        "rt-runner: NU must be a whole number from 0 to 1000000, got '99999999999'",
        "{}",
        run.show()
    );
    assert!(!run.stdout.contains("crashed"), "{}", run.show());
    let run = common::run_in(
        dir.path(),
        &[
            "check".into(),
            "--simulation".into(),
            sim,
            "--nu".into(),
            "99999999999".into(),
            "--ny".into(),
            "2".into(),
        ],
        &[],
    );
    run.expect_code(2);
    assert!(run
        .one_line_error()
        .contains("--nu must be a whole number from 0 to 1000000"));
    let [m, o, b, s] = di();
    for steps in ["-1", "0", "x\r"] {
        let args = [
            "-r".into(),
            m.clone().into_os_string(),
            o.clone().into_os_string(),
            b.clone().into_os_string(),
            s.clone().into_os_string(),
            steps.into(),
        ];
        let run = common::run_in(dir.path(), &args, &[]);
        run.expect_code(2).expect_no_panic();
        let err = run.stderr.lines().next().unwrap_or("");
        let shown = steps.replace('\r', "\\r");
        assert!(
            err.starts_with("rt-runner: STEPS must be a whole number from 1 to")
                && err.ends_with(&format!("got '{shown}'")),
            "{steps:?}: {err:?}"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Durability (item 4)
// ---------------------------------------------------------------------------------------

/// Before the flight recorder's last line says "steps 0-48 are on disk", every log was
/// `fdatasync`ed and the run folder and its parent `fsync`ed: seen with strace, in order.
#[test]
fn logs_are_synced_before_the_last_line_says_they_are_on_disk() {
    let Ok(strace) = which("strace") else {
        eprintln!("skipped: needs strace");
        return;
    };
    let dir = TempDir::new("durable");
    let out = dir.join("out");
    let file = di_run_file(dir.path(), &fault("makeObsStep@49=segv"), 100, &out, "");
    let log = dir.join("strace.txt");
    let mut c = std::process::Command::new(strace);
    c.current_dir(dir.path())
        .args([
            "-f",
            "-qq",
            "-s",
            "300",
            "-e",
            "trace=fdatasync,fsync,write",
            "-o",
        ])
        .arg(&log)
        .arg(common::rt_runner())
        .arg("run")
        .arg(&file)
        .env_remove("EMB_FAULT");
    let out_run = c.output().expect("strace runs");
    assert!(!out_run.status.success());
    let text = read(&log);
    let lines: Vec<&str> = text.lines().collect();
    let last = lines
        .iter()
        .position(|l| l.contains("write(2, \"rt-runner: crash: SIGSEGV in observer makeObsStep at step 49; steps 0-48 are on disk"))
        .unwrap_or_else(|| panic!("no last line in the trace:\n{text}"));
    let before = &lines[..last];
    let datasyncs = before.iter().filter(|l| l.contains("fdatasync(")).count();
    let fsyncs = before.iter().filter(|l| l.contains(" fsync(")).count();
    assert!(
        datasyncs >= 4,
        "{datasyncs} fdatasync calls before the last line:\n{text}"
    );
    assert!(
        fsyncs >= 2,
        "{fsyncs} fsync calls before the last line:\n{text}"
    );
}

/// The first `name` on `PATH`.
fn which(name: &str) -> Result<PathBuf, ()> {
    std::env::var_os("PATH")
        .and_then(|p| {
            std::env::split_paths(&p)
                .map(|d| d.join(name))
                .find(|f| f.is_file())
        })
        .ok_or(())
}
