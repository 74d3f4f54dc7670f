//! Issue 6's "At run time" rows, the flight-recorder rule and the safe-stop rule, through the
//! `rt-runner` binary (and, for ring overflow, through `rt_core` directly): plugins of the
//! double-integrator set crash, hang and overrun on purpose (their `EMB_FAULT` fault
//! injection), the run is interrupted or its disk fills up, and each test checks what the
//! process ended with, what it said, and that every step that completed is on disk.
//!
//! Call indices of the fault injection: in `run` mode `makeSimStep` call 0 is the executive's
//! setup sample, so cycle step k calls `makeSimStep` with index k + 1 and
//! `makeObsStep`/`makeOptStep` with index k; in the GEMS-compatible `-r` mode all three use k.
//!
//! Run files use `policy = "other"` without memory locking, so that they need no privileges;
//! the exceptions say why. The disk-full tests need root (they mount a tmpfs) and print
//! "skipped: needs root" otherwise. Build the binary first: `cargo build --workspace`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::{
    blocks_signal, di, is_root, needs_root, plugins_table, read, report, spawn, toml_str,
    write_file, Capture, JsonExt, Run, Running, TempDir,
};
use serde_json::Value;

/// Values per trace row of the double integrator: 2 states, 2 outputs, 1 input, 1 parameter.
const DI_VALUES: usize = 6;

/// Column of `u` (force) among a trace row's values: x (2), y (2), then u.
const U_COLUMN: usize = 4;

/// Fields per `timing.csv` line.
const TIMING_FIELDS: usize = 20;

/// Fields per `truth.csv` line: step, true pos, true vel, true mass.
const TRUTH_FIELDS: usize = 4;

/// Fields per `trace.csv` line: step, t_s, then the trace's values.
const TRACE_CSV_FIELDS: usize = 2 + DI_VALUES;

/// How long any single `rt-runner` run of these tests may take before it is killed.
const TIMEOUT: Duration = Duration::from_secs(30);

// ---------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------

/// A run file for the double integrator.
struct RunFile<'a> {
    /// `EMB_FAULT` for the `[env]` table (None: no `[env]` table).
    fault: Option<&'a str>,
    /// `[cycle] period_us`.
    period_us: u64,
    /// `[cycle] steps`.
    steps: u64,
    /// More `[cycle]` lines.
    cycle: &'a str,
    /// `[realtime] policy`.
    policy: &'a str,
    /// Tables after `[output]` (for example `[safety]`).
    extra: &'a str,
    /// The model library instead of the double integrator's.
    model: Option<PathBuf>,
}

impl Default for RunFile<'_> {
    fn default() -> Self {
        RunFile {
            fault: None,
            period_us: 1000,
            steps: 100,
            cycle: "",
            policy: "other",
            extra: "",
            model: None,
        }
    }
}

impl RunFile<'_> {
    /// Writes `dir/run.toml` with its output folder `out`; returns the run file's path.
    fn write(&self, dir: &Path, out: &Path) -> PathBuf {
        let mut text = String::new();
        if let Some(f) = self.fault {
            text.push_str(&format!("[env]\nEMB_FAULT = \"{f}\"\n\n"));
        }
        let mut libs = di();
        if let Some(m) = &self.model {
            libs[0] = m.clone();
        }
        text.push_str(&plugins_table(&libs));
        text.push('\n');
        text.push_str(&format!(
            "[cycle]\nperiod_us = {}\nsteps = {}\n{}\n",
            self.period_us, self.steps, self.cycle
        ));
        let priority = if self.policy == "other" { 0 } else { 80 };
        text.push_str(&format!(
            "[realtime]\npolicy = \"{}\"\npriority = {priority}\nlock_memory = false\ncpu_dma_latency = false\n\n",
            self.policy
        ));
        text.push_str(&format!("[output]\ndir = {}\n\n", toml_str(out)));
        text.push_str(self.extra);
        write_file(dir, "run.toml", &text)
    }
}

/// An `rt-runner` command in `cwd` (see [`common::command`]) that dumps no core.
fn command(cwd: &Path) -> Command {
    common::no_core_dumps();
    common::command(cwd)
}

/// Starts `rt-runner run FILE` in `cwd` directly (no shell), its output piped.
fn start_run_file(cwd: &Path, file: &Path) -> Running {
    spawn(command(cwd), &[Path::new("run"), file], Capture::Pipes)
}

/// Runs `rt-runner run FILE` in `cwd` directly (no shell), with the timeout.
fn run_file(cwd: &Path, file: &Path) -> Run {
    start_run_file(cwd, file).finish(TIMEOUT)
}

/// Checks a `GEMSTrace.log`: it ends with a newline, has its `#GEMS` line and `#step`
/// header, then complete rows (the header's field count: step, then DI_VALUES values each
/// followed by a tab) with strictly increasing step numbers from 0 (consecutive when
/// `consecutive`), then, when `trailer` (else optionally), a blank line and the
/// `# Arguments:` trailer as the last line. Returns (step, values) per row.
fn check_trace(trace: &str, trailer: bool, consecutive: bool) -> Vec<(u64, Vec<f64>)> {
    assert!(
        trace.ends_with('\n'),
        "the trace does not end with a newline"
    );
    let lines: Vec<&str> = trace.lines().collect();
    assert!(
        lines.first().is_some_and(|l| l.starts_with("#GEMS ")),
        "no #GEMS version line"
    );
    let header = lines
        .iter()
        .position(|l| l.starts_with("#step\t"))
        .expect("a #step header line");
    let fields = lines[header].split('\t').count();
    assert_eq!(
        fields,
        DI_VALUES + 2,
        "the header does not name step and {DI_VALUES} values: {:?}",
        lines[header]
    );
    let mut end = lines.len();
    let has_trailer = end >= header + 3
        && lines[end - 1].starts_with("# Arguments: ")
        && lines[end - 2].is_empty();
    if has_trailer {
        end -= 2;
    } else {
        assert!(
            !trailer,
            "no '# Arguments:' trailer at the end of the trace"
        );
    }
    let mut rows = Vec::new();
    for (i, row) in lines[header + 1..end].iter().enumerate() {
        let f: Vec<&str> = row.split('\t').collect();
        assert_eq!(f.len(), fields, "row {i} is incomplete: {row:?}");
        assert_eq!(
            f[fields - 1],
            "",
            "row {i} does not end with a tab: {row:?}"
        );
        let step: u64 = f[0]
            .parse()
            .unwrap_or_else(|_| panic!("row {i} has no step number: {row:?}"));
        match rows.last() {
            None => assert_eq!(step, 0, "the first row is step {step}"),
            Some(&(prev, _)) if consecutive => {
                assert_eq!(step, prev + 1, "row {i} is step {step} after {prev}")
            }
            Some(&(prev, _)) => assert!(step > prev, "row {i} is step {step} after {prev}"),
        }
        let values: Vec<f64> = f[1..fields - 1]
            .iter()
            .map(|v| {
                v.parse()
                    .unwrap_or_else(|_| panic!("row {i} has a bad value {v:?}: {row:?}"))
            })
            .collect();
        rows.push((step, values));
    }
    rows
}

/// Checks a CSV log (`timing.csv`, `truth.csv`): it ends with a newline, its header (after
/// the comment lines that may lead, like `timing.csv`'s layout line) and every line have
/// `fields` fields, and the first column counts steps strictly upwards from 0
/// (consecutively when `consecutive`). Returns the number of data lines.
fn check_csv(name: &str, text: &str, fields: usize, consecutive: bool) -> usize {
    assert!(text.ends_with('\n'), "{name} does not end with a newline");
    let mut lines = text.lines().skip_while(|l| l.starts_with('#'));
    let header = lines.next().unwrap_or_else(|| panic!("{name} is empty"));
    assert_eq!(
        header.split(',').count(),
        fields,
        "{name} header: {header:?}"
    );
    let mut n = 0;
    let mut prev: Option<u64> = None;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(
            f.len(),
            fields,
            "{name} line {} is incomplete: {line:?}",
            n + 2
        );
        let step: u64 = f[0]
            .parse()
            .unwrap_or_else(|_| panic!("{name}: no step in {line:?}"));
        match prev {
            None => assert_eq!(step, 0, "{name} starts at step {step}"),
            Some(p) if consecutive => assert_eq!(step, p + 1, "{name}: step {step} after {p}"),
            Some(p) => assert!(step > p, "{name}: step {step} after {p}"),
        }
        prev = Some(step);
        n += 1;
    }
    n
}

/// The CSV logs of a run with their fields per line.
const CSV_LOGS: [(&str, usize); 3] = [
    ("timing.csv", TIMING_FIELDS),
    ("truth.csv", TRUTH_FIELDS),
    ("trace.csv", TRACE_CSV_FIELDS),
];

/// [`check_csv`] on each of [`CSV_LOGS`] in `out`; returns their data lines.
fn check_csvs(out: &Path, consecutive: bool) -> [usize; 3] {
    CSV_LOGS.map(|(name, fields)| check_csv(name, &read(&out.join(name)), fields, consecutive))
}

/// Checks `MEAS.log`: a version line, then one complete line per call, three per step.
/// Returns the number of steps.
fn check_meas(text: &str) -> usize {
    assert!(text.ends_with('\n'), "MEAS.log does not end with a newline");
    let mut lines = text.lines();
    assert!(
        lines.next().is_some_and(|l| l.starts_with("#GEMS ")),
        "MEAS.log has no version line"
    );
    let mut n = 0;
    for line in lines {
        let f: Vec<&str> = line.split('\t').collect();
        assert!(
            f.len() == 4 && f[1] == "with measure CPU time:" && f[3] == "ns",
            "MEAS.log line {} is incomplete: {line:?}",
            n + 2
        );
        f[2].parse::<u64>()
            .unwrap_or_else(|_| panic!("MEAS.log: no duration in {line:?}"));
        n += 1;
    }
    assert_eq!(n % 3, 0, "MEAS.log holds {n} call lines, not 3 per step");
    n / 3
}

/// Asserts that the run folder `out` holds exactly steps 0..n-1 in every log, with the trace
/// trailer. Returns the trace rows.
fn expect_steps_on_disk(out: &Path, n: usize) -> Vec<(u64, Vec<f64>)> {
    let rows = check_trace(&read(&out.join("GEMSTrace.log")), true, true);
    assert_eq!(rows.len(), n, "trace rows");
    for ((name, _), lines) in CSV_LOGS.iter().zip(check_csvs(out, true)) {
        assert_eq!(lines, n, "{name} data lines");
    }
    assert_eq!(
        check_meas(&read(&out.join("MEAS.log"))),
        n,
        "MEAS.log steps"
    );
    rows
}

// ---------------------------------------------------------------------------------------
// A plugin crashes: the flight-recorder rule
// ---------------------------------------------------------------------------------------

/// Signal, its name, its `EMB_FAULT` kind.
const CRASHES: [(i32, &str, &str); 4] = [
    (libc::SIGSEGV, "SIGSEGV", "segv"),
    (libc::SIGBUS, "SIGBUS", "bus"),
    (libc::SIGFPE, "SIGFPE", "fpe"),
    (libc::SIGABRT, "SIGABRT", "abort"),
];

/// A periodic run whose `function` crashes with `kind` at cycle step 49 (its call index
/// `call`): the process ends by the signal, the last line of stderr names the signal, the
/// role, the function and step 49, steps 0..48 are on disk in every log, and report.json says
/// "crash" with last_step 48.
fn crash_in_run(function: &str, role: &str, call: u32, kind: &str, sig: i32, name: &str) {
    crash_in_run_with(function, role, call, kind, sig, name, "");
}

/// [`crash_in_run`] with more `[cycle]` lines.
fn crash_in_run_with(
    function: &str,
    role: &str,
    call: u32,
    kind: &str,
    sig: i32,
    name: &str,
    cycle: &str,
) {
    let dir = TempDir::new(&format!("crash-{kind}"));
    let out = dir.join("out");
    let fault = format!("{function}@{call}={kind}");
    let file = RunFile {
        fault: Some(&fault),
        cycle,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    run.expect_signal(sig).expect_no_panic();
    let last = run.last_stderr_line();
    let want = format!("rt-runner: crash: {name} in {role} {function} at step 49");
    assert!(
        last.starts_with(&want),
        "{fault}: the last line of stderr is {last:?}, not {want:?}...\n{}",
        run.show()
    );
    assert!(
        !last.contains("did not confirm"),
        "{fault}: the logger did not confirm the flush: {last:?}"
    );

    expect_steps_on_disk(&out, 49);
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "crash", "{fault}: {r:#}");
    assert_eq!(r["last_step"].as_u64(), Some(48), "{fault}: last_step");
    let detail = r.member("stop_detail").str();
    for part in [name, role, function, "step 49"] {
        assert!(
            detail.contains(part),
            "{fault}: stop_detail lacks {part:?}: {detail}"
        );
    }
}

#[test]
fn observer_segfault_at_step_49_keeps_steps_0_to_48() {
    let (sig, name, kind) = CRASHES[0];
    crash_in_run("makeObsStep", "observer", 49, kind, sig, name);
}

#[test]
fn observer_sigbus_at_step_49_keeps_steps_0_to_48() {
    let (sig, name, kind) = CRASHES[1];
    crash_in_run("makeObsStep", "observer", 49, kind, sig, name);
}

#[test]
fn observer_sigfpe_at_step_49_keeps_steps_0_to_48() {
    let (sig, name, kind) = CRASHES[2];
    crash_in_run("makeObsStep", "observer", 49, kind, sig, name);
}

#[test]
fn observer_abort_at_step_49_keeps_steps_0_to_48() {
    let (sig, name, kind) = CRASHES[3];
    crash_in_run("makeObsStep", "observer", 49, kind, sig, name);
}

#[test]
fn optimizer_segfault_and_abort_at_step_49_keep_steps_0_to_48() {
    for (sig, name, kind) in [CRASHES[0], CRASHES[3]] {
        crash_in_run("makeOptStep", "optimizer", 49, kind, sig, name);
    }
}

#[test]
fn simulation_segfault_and_sigbus_at_step_49_keep_steps_0_to_48() {
    // makeSimStep call 0 is the setup sample: step 49 is call 50.
    for (sig, name, kind) in [CRASHES[0], CRASHES[1]] {
        crash_in_run("makeSimStep", "simulation", 50, kind, sig, name);
    }
}

#[test]
fn crash_in_gems_mode_keeps_steps_0_to_48() {
    // -r: GEMS's order opt -> sim -> obs, no setup sample (all call indices are the step), the
    // logs in the current folder. A crash in the last call of step 49 and one in the first.
    for (function, role, (sig, name, kind)) in [
        ("makeObsStep", "observer", CRASHES[0]),
        ("makeOptStep", "optimizer", CRASHES[2]),
    ] {
        let dir = TempDir::new("crash-gems");
        let fault = format!("{function}@49={kind}");
        let mut c = command(dir.path());
        c.env("EMB_FAULT", &fault);
        let run = spawn(c, &common::gems_args(&di(), "100"), Capture::Pipes).finish(TIMEOUT);
        run.expect_signal(sig).expect_no_panic();
        let last = run.last_stderr_line();
        let want = format!("rt-runner: crash: {name} in {role} {function} at step 49");
        assert!(
            last.starts_with(&want),
            "{fault}: the last line of stderr is {last:?}, not {want:?}...\n{}",
            run.show()
        );
        let rows = check_trace(&read(&dir.join("GEMSTrace.log")), true, true);
        assert_eq!(rows.len(), 49, "{fault}: trace rows");
        assert_eq!(
            check_meas(&read(&dir.join("MEAS.log"))),
            49,
            "{fault}: MEAS.log steps"
        );
    }
}

// ---------------------------------------------------------------------------------------
// A plugin hangs: the watchdog
// ---------------------------------------------------------------------------------------

/// A 1 kHz run whose `role function` hangs at cycle step 49 (`fault`), with the watchdog at
/// `periods`: exit 1, the last line of stderr and the report name the watchdog, the function
/// and step 49, and steps 0..48 are on disk in every log. Returns how long the run took.
fn hang_in_run(fault: &str, role: &str, function: &str, periods: u32) -> Duration {
    let dir = TempDir::new("hang");
    let out = dir.join("out");
    let cycle = format!("watchdog_periods = {periods}\n");
    let file = RunFile {
        fault: Some(fault),
        period_us: 1000,
        cycle: &cycle,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    // `finish` kills the run and fails after TIMEOUT (30 s).
    let run = run_file(dir.path(), &file);
    run.expect_code(1).expect_no_panic();
    let last = run.last_stderr_line();
    for part in ["watchdog", &format!("{role} {function}"), "step 49"] {
        assert!(
            last.contains(part),
            "stderr's last line lacks {part:?}\n{}",
            run.show()
        );
    }
    expect_steps_on_disk(&out, 49);
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "watchdog", "{r:#}");
    assert_eq!(r["last_step"].as_u64(), Some(48), "last_step");
    let detail = r.member("stop_detail").str();
    assert!(
        detail.contains(function) && detail.contains("step 49"),
        "stop_detail does not name the hung call: {detail}"
    );
    run.elapsed
}

#[test]
fn hung_optimizer_is_stopped_by_the_watchdog_with_steps_0_to_48_on_disk() {
    let elapsed = hang_in_run("makeOptStep@49=hang", "optimizer", "makeOptStep", 200);
    // A generous lower bound: the watchdog waits 200 periods (0.2 s) without progress.
    assert!(
        elapsed >= Duration::from_millis(200),
        "the watchdog fired after {elapsed:?}, before 200 periods",
    );
}

// ---------------------------------------------------------------------------------------
// A plugin overruns 10x the period
// ---------------------------------------------------------------------------------------

/// `makeSimStep@%20` sleeps on every call i with i % 20 == 19, i.e. cycle step k = i - 1
/// with k % 20 == 18.
fn sleeping_steps(steps: u64) -> Vec<u64> {
    (0..steps).filter(|k| k % 20 == 18).collect()
}

#[test]
fn overrun_ten_periods_with_skip_completes_and_counts_misses_and_skips() {
    let dir = TempDir::new("overrun-skip");
    let out = dir.join("out");
    let steps = 100;
    let file = RunFile {
        fault: Some("makeSimStep@%20=sleep:10000"),
        period_us: 1000,
        steps,
        cycle: "overrun = \"skip\"\n",
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    run.expect_code(0).expect_no_panic();
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "steps", "{r:#}");
    assert_eq!(r.member("cycles").count(), steps, "cycles");
    let sleepers = sleeping_steps(steps).len() as u64;
    assert_eq!(sleepers, 5);
    // A sleeping cycle k is released at t_k = t0 + k T and ends at or after t_k + 10 T (the
    // plugin sleeps 10 ms = 10 T), later than its deadline t_k + T: each is a miss. The slots
    // t_{k+1} .. t_{k+9} all lie strictly before that end, so at least 9 periods pass
    // without a cycle and are skipped (the executive also counts t_{k+10}, which has come by
    // then too, giving 10; 9 does not depend on how that tie is counted). Other misses, on
    // a loaded machine, only add to both counts.
    let misses = r.member("deadline_misses").count();
    let skipped = r.member("skipped_periods").count();
    assert!(misses >= sleepers, "deadline_misses {misses} < {sleepers}");
    assert!(
        skipped >= 9 * sleepers,
        "skipped_periods {skipped} < 9 per sleeping cycle ({sleepers})"
    );
    assert_eq!(r.member("overrun").str(), "skip");
    let rows = check_trace(&read(&out.join("GEMSTrace.log")), true, false);
    assert_eq!(
        rows.len() as u64 + r.member("ring_dropped").count(),
        steps,
        "trace rows plus dropped records"
    );
}

#[test]
fn overrun_ten_periods_with_stop_after_1_stops_naming_makesimstep() {
    // Under SCHED_OTHER on a loaded machine an ordinary cycle may miss too (typically the
    // first), and stop-after 1 then stops there. As root the RT thread runs SCHED_FIFO,
    // where that does not happen; otherwise a run that stopped at a step that did not sleep
    // is repeated, up to 10 times.
    let policy = if is_root() { "fifo" } else { "other" };
    let first_sleeper = sleeping_steps(100)[0];
    for attempt in 1..=10 {
        let dir = TempDir::new("overrun-stop");
        let out = dir.join("out");
        let file = RunFile {
            fault: Some("makeSimStep@%20=sleep:10000"),
            period_us: 1000,
            steps: 100,
            cycle: "overrun = \"stop-after\"\nstop_after = 1\n",
            policy,
            ..RunFile::default()
        }
        .write(dir.path(), &out);
        let run = run_file(dir.path(), &file);
        run.expect_code(1).expect_no_panic();
        let r = report(&out);
        assert_eq!(r.member("stop_reason").str(), "overrun", "{r:#}");
        let last_step = r["last_step"].as_u64();
        if last_step != Some(first_sleeper) {
            eprintln!(
                "attempt {attempt}: an ordinary cycle missed first ({}); again",
                r.member("stop_detail").str()
            );
            continue;
        }
        let detail = r.member("stop_detail").str();
        assert!(
            detail.contains("makeSimStep") && detail.contains(&format!("step {first_sleeper}")),
            "stop_detail does not name makeSimStep at step {first_sleeper}: {detail}"
        );
        run.expect_stderr("makeSimStep");
        assert_eq!(r.member("cycles").count(), first_sleeper + 1, "cycles");
        // The overrunning cycle completed: it is logged.
        expect_steps_on_disk(&out, first_sleeper as usize + 1);
        return;
    }
    panic!("in 10 attempts an ordinary cycle always missed its deadline first");
}

// ---------------------------------------------------------------------------------------
// SIGINT mid-run
// ---------------------------------------------------------------------------------------

#[test]
fn sigint_mid_run_stops_cleanly_with_complete_logs() {
    let dir = TempDir::new("sigint");
    let out = dir.join("out");
    let steps = 100_000;
    let file = RunFile {
        steps,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let mut child = start_run_file(dir.path(), &file);
    child.wait_until(TIMEOUT, |pid| blocks_signal(pid, libc::SIGINT));
    std::thread::sleep(Duration::from_millis(500));
    child.signal(libc::SIGINT);
    let run = child.finish(TIMEOUT);
    run.expect_code(0).expect_no_panic();

    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "signal", "{r:#}");
    let dropped = r.member("ring_dropped").count();
    let rows = check_trace(&read(&out.join("GEMSTrace.log")), true, dropped == 0);
    assert!(!rows.is_empty(), "no rows before the signal");
    assert!((rows.len() as u64) < steps, "the run was not stopped");
    assert_eq!(
        r.member("cycles").count(),
        rows.len() as u64 + dropped,
        "cycles vs trace rows plus dropped records"
    );
    let n = rows.len();
    for ((name, _), lines) in CSV_LOGS.iter().zip(check_csvs(&out, dropped == 0)) {
        assert_eq!(lines, n, "{name} vs trace rows");
    }
    assert_eq!(
        check_meas(&read(&out.join("MEAS.log"))),
        n,
        "MEAS.log vs trace rows"
    );
    assert_eq!(
        r["last_step"].as_u64(),
        rows.last().map(|r| r.0),
        "last_step"
    );
    assert_eq!(
        r["safe_input"],
        Value::Null,
        "a safe input after a normal stop"
    );
}

// ---------------------------------------------------------------------------------------
// Disk full mid-run (root: a tiny tmpfs)
// ---------------------------------------------------------------------------------------

/// A tmpfs mounted on a folder, unmounted when dropped (also when the test fails).
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mounts a tmpfs of `size` (mount's syntax, for example `1m`) on `dir` (created).
    fn mount(dir: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).expect("create the mount point");
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o"])
            .arg(format!("size={size}"))
            .arg("tmpfs")
            .arg(dir)
            .status();
        match status {
            Ok(s) if s.success() => Some(Tmpfs(dir.to_path_buf())),
            other => {
                eprintln!(
                    "skipped: cannot mount a tmpfs on {}: {other:?}",
                    dir.display()
                );
                None
            }
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let ok = Command::new("umount")
            .arg(&self.0)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            let _ = Command::new("umount").arg("-l").arg(&self.0).status();
        }
    }
}

#[test]
fn disk_full_mid_run_stops_cleanly_with_valid_logs_and_counts_lost_records() {
    if !needs_root() {
        return;
    }
    let dir = TempDir::new("disk-full");
    // 1 MiB, not 256 KiB: report.json reserves 256 KiB when the run starts (so that it can be
    // written when the disk is full), which alone fills a 256 KiB tmpfs before the first step
    // (see `disk_full_before_the_first_step_leaves_no_half_written_folder`). 1 MiB leaves
    // 768 KiB for the logs, which a 100 us period fills within about a second.
    let Some(_mount) = Tmpfs::mount(&dir.join("tmpfs"), "1m") else {
        return;
    };
    let out = dir.join("tmpfs").join("out");
    let steps = 200_000;
    let file = RunFile {
        period_us: 100,
        steps,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    // --force: the free-space estimate would refuse this run before its first step (exit 2,
    // tested in record.rs); what is tested here is a disk that fills anyway.
    let run = spawn(
        command(dir.path()),
        &[Path::new("run"), &file, Path::new("--force")],
        Capture::Pipes,
    )
    .finish(TIMEOUT);
    run.expect_code(1)
        .expect_no_panic()
        .expect_stderr("No space left");

    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "write-error", "{r:#}");
    let lost = r.member("records_lost").count();
    assert!(lost > 0, "records_lost is 0: {r:#}");
    let reason = r.member("records_lost_reason").str();
    assert!(
        reason.contains("No space left"),
        "records_lost_reason: {reason}"
    );
    let cycles = r.member("cycles").count();
    assert!(cycles < steps, "the run was not stopped: {cycles} cycles");

    // Every file is valid up to its last complete line. Without ring drops the rows are
    // consecutive from 0.
    let dropped = r.member("ring_dropped").count();
    let rows = check_trace(&read(&out.join("GEMSTrace.log")), false, dropped == 0);
    assert!(!rows.is_empty(), "no trace rows at all");
    let [timing, truth, trace_csv] = check_csvs(&out, dropped == 0);
    let meas = check_meas(&read(&out.join("MEAS.log")));
    // The report's count is the largest loss of any file: every cycle's record reached the
    // logger or was dropped at the ring, and was then either written or lost.
    let on_disk = [rows.len(), timing, truth, trace_csv, meas];
    for n in on_disk {
        assert!(n as u64 <= cycles, "{n} records on disk of {cycles} cycles");
    }
    let fewest = *on_disk.iter().min().expect("five files") as u64;
    assert_eq!(
        lost,
        cycles - fewest,
        "records_lost vs cycles {cycles} and records on disk {on_disk:?}"
    );
}

#[test]
fn disk_full_before_the_first_step_leaves_no_half_written_folder() {
    if !needs_root() {
        return;
    }
    let dir = TempDir::new("disk-full-start");
    // Smaller than report.json's reservation (32 KiB): the disk is full before the first step.
    let Some(_mount) = Tmpfs::mount(&dir.join("tmpfs"), "16k") else {
        return;
    };
    let out = dir.join("tmpfs").join("out");
    let file = RunFile {
        period_us: 100,
        steps: 200_000,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    // The failure itself is clear: exit 2, one line naming the file and the reason.
    run.expect_code(2)
        .expect_no_panic()
        .expect_stderr("No space left");
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{}", run.show());
    // Nothing ran, so nothing may look like a run: no folder, or an empty one.
    let left: Vec<String> = std::fs::read_dir(&out)
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert!(
        left.is_empty(),
        "a run that failed before its first step left {left:?} in {}",
        out.display()
    );
}

// ---------------------------------------------------------------------------------------
// Ring overflow in periodic mode (rt_core directly)
// ---------------------------------------------------------------------------------------

mod ring {
    use std::sync::atomic::Ordering::Relaxed;

    use rt_core::cycle::{
        self, Backpressure, CycleScratch, LoopConfig, NanPolicy, Order, Overrun, Status, StopReason,
    };
    use rt_core::ring::{Ring, SlotLayout};
    use rt_core::supervisor::{InitialMeasurement, Libraries, PluginPaths, Supervisor};

    /// A set-up supervisor of the double-integrator libraries, in this process.
    fn supervisor() -> Supervisor {
        // The libraries read EMB_FAULT at their first step call: keep it out of this process.
        std::env::remove_var("EMB_FAULT");
        let [model, opt, obs, sim] = super::di();
        let libs = Libraries::load(&PluginPaths::single(&model, &opt, &obs, &sim))
            .expect("load the double integrator");
        let mut sup = Supervisor::new(libs).expect("set up the double integrator");
        sup.initialize(InitialMeasurement::SimStep)
            .expect("initialise the double integrator");
        sup
    }

    fn layout(sup: &Supervisor) -> SlotLayout {
        SlotLayout {
            nx: sup.counts.states,
            ny: sup.counts.outputs,
            nu: sup.counts.inputs,
            np: sup.counts.parameters,
            details_horizon: 0,
        }
    }

    fn config(backpressure: Backpressure) -> LoopConfig {
        LoopConfig {
            order: Order::Spec,
            period_ns: 200_000,
            steps: Some(100),
            duration_ns: None,
            overrun: Overrun::Skip,
            nan: NanPolicy::Stop,
            backpressure,
            cpu_time: false,
            details_horizon: 0,
            start_delay_ns: 1_000_000,
            true_values: true,
        }
    }

    #[test]
    fn overflow_with_drop_is_counted_and_the_run_continues() {
        let mut sup = supervisor();
        let mut ring = Ring::new(layout(&sup), 4);
        assert_eq!(ring.slots(), 4);
        let mut scratch = CycleScratch::new(&sup, 0);
        let status = Status::default();
        let (mut rt_end, log_end) = ring.split();
        // Nobody drains the logger end: the first 4 records take the 4 slots, the rest
        // find none.
        let summary = cycle::run(
            &mut sup,
            &mut scratch,
            &config(Backpressure::Drop),
            &mut rt_end,
            &status,
        );
        assert_eq!(summary.stop, StopReason::Steps, "{summary:?}");
        assert_eq!(summary.cycles, 100, "{summary:?}");
        assert_eq!(summary.dropped, 100 - 4, "{summary:?}");
        assert_eq!(
            status.dropped.load(Relaxed),
            summary.dropped,
            "status.dropped"
        );
        assert_eq!(status.cycles.load(Relaxed), 100, "status.cycles");
        assert_eq!(log_end.pending(), 4, "records waiting in the ring");
        let mut log_end = log_end;
        let steps: Vec<u64> = std::iter::from_fn(|| log_end.receive())
            .map(|e| e.record.step)
            .collect();
        assert_eq!(
            steps,
            vec![0, 1, 2, 3],
            "the records kept are the first ones"
        );
    }

    #[test]
    fn wait_with_a_draining_logger_drops_nothing() {
        let mut sup = supervisor();
        let mut ring = Ring::new(layout(&sup), 4);
        let mut scratch = CycleScratch::new(&sup, 0);
        let status = Status::default();
        let done = std::sync::atomic::AtomicBool::new(false);
        let (mut rt_end, mut log_end) = ring.split();
        let (summary, steps) = std::thread::scope(|s| {
            let logger = s.spawn(|| {
                let mut steps = Vec::new();
                loop {
                    let finished = done.load(std::sync::atomic::Ordering::Acquire);
                    while let Some(e) = log_end.receive() {
                        steps.push(e.record.step);
                        log_end.recycle(e.data);
                    }
                    if finished {
                        break steps;
                    }
                    std::thread::sleep(std::time::Duration::from_micros(100));
                }
            });
            let summary = cycle::run(
                &mut sup,
                &mut scratch,
                &config(Backpressure::Wait),
                &mut rt_end,
                &status,
            );
            done.store(true, std::sync::atomic::Ordering::Release);
            (summary, logger.join().expect("logger thread"))
        });
        assert_eq!(summary.stop, StopReason::Steps, "{summary:?}");
        assert_eq!(summary.cycles, 100, "{summary:?}");
        assert_eq!(summary.dropped, 0, "{summary:?}");
        assert_eq!(status.dropped.load(Relaxed), 0, "status.dropped");
        assert_eq!(
            steps,
            (0..100).collect::<Vec<u64>>(),
            "every record, in order"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Safe stop
// ---------------------------------------------------------------------------------------

/// Runs 100 steps with `fault` and `extra` tables; expects exit 1 with stop reason "error"
/// and the error line `returned 5 at step 20`; returns the run, the report and the trace
/// rows.
fn safe_stop_run(
    tag: &str,
    fault: &str,
    extra: &str,
) -> (Run, Value, Vec<(u64, Vec<f64>)>, TempDir) {
    let dir = TempDir::new(tag);
    let out = dir.join("out");
    let file = RunFile {
        fault: Some(fault),
        extra,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    run.expect_code(1)
        .expect_no_panic()
        .expect_stderr("returned 5 at step 20");
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "error", "{fault}: {r:#}");
    let rows = expect_steps_on_disk(&out, 20);
    (run, r, rows, dir)
}

/// The report's safe input, which must be a vector of one value.
fn safe_input(r: &Value) -> f64 {
    let v = r["safe_input"]
        .as_array()
        .unwrap_or_else(|| panic!("no safe_input in the report: {r:#}"));
    assert_eq!(v.len(), 1, "safe_input: {v:?}");
    v[0].as_f64().expect("a number")
}

/// Asserts that `safe` is the trace's u of the row `step` (printed rounded to 5 decimals).
fn expect_trace_u(safe: f64, rows: &[(u64, Vec<f64>)], step: usize) {
    let (s, values) = &rows[step];
    assert_eq!(*s, step as u64);
    let u = values[U_COLUMN];
    assert!(
        (safe - u).abs() <= 1e-5,
        "safe input {safe} is not the u of row {step} ({u}); rows 18-19: {:?}",
        &rows[18..20]
    );
}

/// The `ucur` that the plant printed for its makeSimStep call `call` (the fault injection's
/// `print`), parsed; fails if the plant never received that call.
fn plant_received(run: &Run, call: u32) -> f64 {
    let prefix = format!("EMB_FAULT: makeSimStep call {call}: ucur = ");
    let line = run
        .stderr
        .lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .unwrap_or_else(|| panic!("the plant never got call {call}: {}", run.show()));
    line.parse()
        .unwrap_or_else(|e| panic!("{line:?}: not one number: {e}"))
}

#[test]
fn safe_stop_applies_the_configured_safe_input() {
    // makeOptStep fails at step 20, so step 20 never reaches the plant: makeSimStep call 21
    // is the safe stop's.
    let (run, r, _rows, _dir) = safe_stop_run(
        "safe-configured",
        "makeOptStep@20=rc:5,makeSimStep@21=print",
        "[safety]\nsafe_input = [0.25]\n",
    );
    assert_eq!(plant_received(&run, 21), 0.25, "{}", run.show());
    assert_eq!(r["safe_input"], serde_json::json!([0.25]), "{r:#}");
}

#[test]
fn safe_stop_defaults_to_the_last_controls_the_plant_accepted() {
    // makeOptStep fails at step 20 without touching ucur: the plant last accepted step 19's u.
    let (run, r, rows, _dir) = safe_stop_run(
        "safe-default",
        "makeOptStep@20=rc:5,makeSimStep@20=print,makeSimStep@21=print",
        "",
    );
    let accepted = plant_received(&run, 20);
    assert_eq!(plant_received(&run, 21), accepted, "{}", run.show());
    assert_eq!(safe_input(&r), accepted, "{r:#}");
    expect_trace_u(accepted, &rows, 19);
}

#[test]
fn safe_stop_after_the_plant_refused_controls_applies_the_last_accepted_ones() {
    // makeSimStep call 21 is cycle step 20 (call 0 is the setup sample); it refuses step 20's
    // controls, so call 22, the safe stop's, gets those of call 20 (step 19).
    let (run, r, rows, _dir) = safe_stop_run(
        "safe-sim-refused",
        "makeSimStep@20=print,makeSimStep@21=print,makeSimStep@21=rc:5,makeSimStep@22=print",
        "",
    );
    let accepted = plant_received(&run, 20);
    let refused = plant_received(&run, 21);
    assert_ne!(
        refused, accepted,
        "step 20's controls equal step 19's: no test"
    );
    assert_eq!(plant_received(&run, 22), accepted, "{}", run.show());
    assert_eq!(safe_input(&r), accepted, "{r:#}");
    expect_trace_u(accepted, &rows, 19);
}

#[test]
fn safe_stop_says_when_the_plant_refuses_the_safe_input() {
    let (run, _r, _rows, _dir) = safe_stop_run(
        "safe-refused",
        "makeOptStep@20=rc:5,makeSimStep@21=rc:9",
        "[safety]\nsafe_input = [0.25]\n",
    );
    run.expect_stderr("rt-runner: safe stop: makeSimStep returned 9 for the safe input");
}

#[test]
fn safe_stop_in_gems_mode_applies_the_last_controls_the_plant_accepted() {
    // -r: all call indices are the step. makeOptStep fails at step 20, so makeSimStep call 20
    // is the safe stop's, with the controls of call 19.
    let dir = TempDir::new("safe-gems");
    let mut c = command(dir.path());
    c.env(
        "EMB_FAULT",
        "makeOptStep@20=rc:5,makeSimStep@19=print,makeSimStep@20=print",
    );
    let run = spawn(c, &common::gems_args(&di(), "100"), Capture::Pipes).finish(TIMEOUT);
    run.expect_code(1)
        .expect_no_panic()
        .expect_stderr("returned 5 at step 20");
    let accepted = plant_received(&run, 19);
    assert_eq!(plant_received(&run, 20), accepted, "{}", run.show());
    let rows = check_trace(&read(&dir.join("GEMSTrace.log")), true, true);
    assert_eq!(rows.len(), 20, "trace rows");
    expect_trace_u(accepted, &rows, 19);
    assert!(
        run.stdout
            .contains(&format!("safe input applied: [{accepted:?}]")),
        "the summary does not name the safe input: {}",
        run.show()
    );
}

// ---------------------------------------------------------------------------------------
// A plugin writes where it must not: guard zones and const inputs
// ---------------------------------------------------------------------------------------

/// Runs 100 steps with `fault`; expects exit 1, stop reason "overwrite" with `detail`, the
/// same sentence on stderr, and steps 0..`step`-1 in every log (the step that wrote is not
/// logged). Returns the trace rows.
fn overwrite_run(tag: &str, fault: &str, cycle: &str, detail: &str, step: usize) -> Vec<Vec<f64>> {
    let dir = TempDir::new(tag);
    let out = dir.join("out");
    let file = RunFile {
        fault: Some(fault),
        cycle,
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    run.expect_code(1).expect_no_panic().expect_stderr(detail);
    let r = report(&out);
    assert_eq!(r.member("stop_reason").str(), "overwrite", "{fault}: {r:#}");
    assert_eq!(r.member("stop_detail").str(), detail, "{fault}");
    expect_steps_on_disk(&out, step)
        .into_iter()
        .map(|(_, v)| v)
        .collect()
}

#[test]
fn an_optimizer_writing_past_ucur_stops_the_run_at_that_step_unlogged() {
    // The case: 8 doubles past ucur. Without guard zones they land in the
    // neighbouring vector and every row shows it; here the step stops the run.
    overwrite_run(
        "past-ucur-0",
        "makeOptStep@0=past:8",
        "",
        "optimizer makeOptStep wrote past the end of ucur (nu = 1) at step 0 (8 or more values)",
        0,
    );
    let rows = overwrite_run(
        "past-ucur-20",
        "makeOptStep@20=past:8",
        "",
        "optimizer makeOptStep wrote past the end of ucur (nu = 1) at step 20 (8 or more values)",
        20,
    );
    assert!(
        rows.iter().flatten().all(|v| *v != 7777.0),
        "a row holds the plugin's stray value: {rows:?}"
    );
}

#[test]
fn writes_past_the_plant_and_query_vectors_are_caught() {
    // makeSimStep call k + 1 is cycle step k; getTrueStates and getOptStepDetails call k is
    // step k.
    overwrite_run(
        "past-meascur",
        "makeSimStep@11=past:2",
        "",
        "simulation makeSimStep wrote past the end of meascur (ny = 2) at step 10 (2 values)",
        10,
    );
    overwrite_run(
        "past-xtrue",
        "getTrueStates@3=past:1",
        "",
        "simulation getTrueStates wrote past the end of xtrue (nx = 2) at step 3 (1 value)",
        3,
    );
    overwrite_run(
        "past-details",
        "getOptStepDetails@7=past:1",
        "details_horizon = 3\n",
        "optimizer getOptStepDetails wrote past the end of uPredict (predHor * nu = 3) at step 7 (1 value)",
        7,
    );
}

#[test]
fn an_observer_writing_into_its_const_ycur_stops_the_run() {
    overwrite_run(
        "const-ycur",
        "makeObsStep@5=input:0",
        "",
        "observer makeObsStep wrote to its const input ycur (ny = 2) at step 5, element 0",
        5,
    );
}

#[test]
fn a_write_past_the_end_during_setup_is_a_setup_error() {
    // makeSimStep call 0 is the setup's first sample.
    let dir = TempDir::new("past-setup");
    let out = dir.join("out");
    let file = RunFile {
        fault: Some("makeSimStep@0=past:3"),
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    // A setup error: the run never started (exit 2).
    run.expect_code(2)
        .expect_no_panic()
        .expect_stderr("makeSimStep wrote 3 values past the end of meascur (ny = 2)");
    assert!(run.stderr.lines().count() == 1, "{}", run.show());
}

// ---------------------------------------------------------------------------------------
// The optional queries are in flight like the step calls
// ---------------------------------------------------------------------------------------

#[test]
fn a_hang_in_get_true_states_is_stopped_by_the_watchdog_naming_it() {
    hang_in_run("getTrueStates@49=hang", "simulation", "getTrueStates", 50);
    hang_in_run(
        "getTrueParameters@49=hang",
        "simulation",
        "getTrueParameters",
        50,
    );
}

#[test]
fn a_segfault_in_get_true_states_or_get_opt_step_details_names_it() {
    let (sig, name, kind) = CRASHES[0];
    crash_in_run("getTrueStates", "simulation", 49, kind, sig, name);
    let details = "details_horizon = 2\n";
    crash_in_run_with(
        "getOptStepDetails",
        "optimizer",
        49,
        kind,
        sig,
        name,
        details,
    );
}

// ---------------------------------------------------------------------------------------
// Names with control characters, quotes, commas and invalid UTF-8
// ---------------------------------------------------------------------------------------

#[test]
fn odd_names_are_sanitized_once_and_used_everywhere() {
    let dir = TempDir::new("odd-names");
    let out = dir.join("out");
    // The parameter's sanitized name is the run-file key; its raw name has a tab.
    let file = RunFile {
        fault: None,
        steps: 5,
        cycle: "details_horizon = 1\n",
        model: Some(common::plugin("libodd_model.so")),
        extra: "[optimizer.model]\nparameters = { \"mass_(kg)\" = 1.0 }\n",
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let mut c = command(dir.path());
    c.env("ODD_MODEL", "names");
    let run = spawn(c, &[Path::new("run"), &file], Capture::Pipes).finish(TIMEOUT);
    run.expect_code(0).expect_no_panic();

    // One #step line: control characters became '_', invalid UTF-8 U+FFFD.
    let trace = read(&out.join("GEMSTrace.log"));
    let header = "#step\tpos_m\tvel_m/s\tpos \"meas\"\ty,1\tforce\u{fffd}\tmass_(kg)\t";
    assert!(
        trace.lines().any(|l| l == header),
        "no #step line {header:?} in\n{trace}"
    );
    assert_eq!(check_trace(&trace, true, true).len(), 5);
    // CSV headers quote per RFC 4180 where needed.
    let truth = read(&out.join("truth.csv"));
    assert_eq!(
        truth.lines().next(),
        Some("step,true_pos_m,true_vel_m/s,true_mass_(kg)")
    );
    let details = read(&out.join("opt_details.csv"));
    assert_eq!(
        details.lines().next(),
        Some("step,row,force\u{fffd},\"pos \"\"meas\"\"\",\"y,1\",pos_m,vel_m/s"),
        "{details}"
    );
    // report.json keeps the raw bytes of the changed names, and only of those.
    let r = report(&out);
    let changed: Vec<(String, u64, String, String)> = r["sanitized_names"]
        .as_array()
        .unwrap_or_else(|| panic!("no sanitized_names: {r:#}"))
        .iter()
        .map(|e| {
            (
                e.member("kind").str().to_string(),
                e["index"].as_u64().expect("an index"),
                e.member("name").str().to_string(),
                e.member("name_bytes_hex").str().to_string(),
            )
        })
        .collect();
    let want = [
        ("state", 0, "pos_m", "706f73096d"),
        ("state", 1, "vel_m/s", "76656c0a6d2f73"),
        ("input", 0, "force\u{fffd}", "666f726365ff"),
        ("parameter", 0, "mass_(kg)", "6d61737309286b6729"),
    ];
    let want: Vec<(String, u64, String, String)> = want
        .iter()
        .map(|(k, i, n, h)| (k.to_string(), *i, n.to_string(), h.to_string()))
        .collect();
    assert_eq!(changed, want);
    // The run's own report command reads the files back.
    let again = spawn(
        command(dir.path()),
        &[Path::new("report"), &out],
        Capture::Pipes,
    )
    .finish(TIMEOUT);
    again.expect_code(0).expect_no_panic();
}

// ---------------------------------------------------------------------------------------
// Non-finite values at setup and in the safe input
// ---------------------------------------------------------------------------------------

#[test]
fn a_non_finite_safe_input_in_the_run_file_is_refused_with_its_line() {
    for v in ["nan", "inf", "-inf"] {
        let dir = TempDir::new("safe-nan");
        let out = dir.join("out");
        let extra = format!("[safety]\nsafe_input = [{v}]\n");
        let file = RunFile {
            extra: &extra,
            ..RunFile::default()
        }
        .write(dir.path(), &out);
        let line = common::line_of(&read(&file), "safe_input");
        let run = run_file(dir.path(), &file);
        run.expect_code(2).expect_no_panic();
        let want = format!(":{line}: safety.safe_input: element 0 is ");
        assert!(run.one_line_error().contains(&want), "{v}: {}", run.show());
        assert!(
            run.one_line_error().contains("not a finite number"),
            "{}",
            run.show()
        );
    }
}

#[test]
fn non_finite_u0_x0_or_first_sample_fail_setup_naming_the_function_and_element() {
    for (odd, fault, want) in [
        (
            "nan_u0",
            None,
            "getInitialInputs gave u0[0] = NaN, not a finite number",
        ),
        (
            "inf_x0",
            None,
            "getInitialState gave x0[1] = inf, not a finite number",
        ),
        (
            "",
            Some("makeSimStep@0=nan:1"),
            "makeSimStep gave meascur[1] = NaN, not a finite number",
        ),
    ] {
        let dir = TempDir::new("setup-nan");
        let out = dir.join("out");
        let file = RunFile {
            fault,
            model: Some(common::plugin("libodd_model.so")),
            ..RunFile::default()
        }
        .write(dir.path(), &out);
        let mut c = command(dir.path());
        c.env("ODD_MODEL", odd);
        let run = spawn(c, &[Path::new("run"), &file], Capture::Pipes).finish(TIMEOUT);
        run.expect_code(2).expect_no_panic();
        assert!(run.one_line_error().contains(want), "{odd}: {}", run.show());
    }
}

#[test]
fn the_default_safe_input_is_never_non_finite() {
    // nan = "continue": step 19's controls are NaN and the plant accepts them; step 20's
    // optimizer fails. The default safe input is the last finite controls the plant
    // accepted, step 18's.
    let dir = TempDir::new("safe-finite");
    let out = dir.join("out");
    let file = RunFile {
        fault: Some("makeOptStep@19=nan:0,makeOptStep@20=rc:5"),
        cycle: "nan = \"continue\"\n",
        ..RunFile::default()
    }
    .write(dir.path(), &out);
    let run = run_file(dir.path(), &file);
    run.expect_code(1).expect_no_panic();
    let r = report(&out);
    let rows = expect_steps_on_disk(&out, 20);
    let safe = safe_input(&r);
    assert!(safe.is_finite(), "safe input {safe}: {r:#}");
    expect_trace_u(safe, &rows, 18);
}
