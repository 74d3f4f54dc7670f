//! The real-time executive from the outside (issue 3, item 8): `rt-runner run FILE.toml` with
//! the double-integrator plugins, judged by its `timing.csv`, `report.json`, `GEMSTrace.log`,
//! exit status, stderr and, while it runs, `/proc`.
//!
//! This machine is a noisy 2-vCPU VM on a stock kernel (about 20 µs median wake-up latency,
//! but about 20 ms at p99.9, and host preemption steals whole periods), so nothing here
//! asserts on a single latency: only exact arithmetic of the schedule, means, counts and
//! lower bounds that host noise can only push further up.
//!
//! Every run pins its RT thread to the same CPU (under SCHED_FIFO when root), so all runs in
//! this binary are serialised by [`RUN_LOCK`], whatever `--test-threads` says. Keep the tests
//! that start SCHED_FIFO threads in this one binary.
//!
//! The binary is not a dependency of this package: build it first (`cargo build --workspace`).

mod common;

use std::fs;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

use common::{
    di, is_root, needs_root, plugins_table, read, report, rt_runner_command, spawn, stat_field,
    status_value, toml_str, wait_for_thread, write_file, Capture, JsonExt, PublicCopies, Run,
    Running, TempDir, STAT_POLICY, STAT_PROCESSOR, STAT_RT_PRIORITY,
};

/// One run at a time: every run pins its RT thread to the same CPU.
static RUN_LOCK: Mutex<()> = Mutex::new(());

/// The fault of the overrun tests: every 10th `makeSimStep` call sleeps 3 ms (3 periods of
/// 1 ms). Call 0 is the executive's setup sample, so cycle step k makes call k + 1, and the
/// sleeping steps are k = 8, 18, 28, ... (calls 9, 19, 29, ...).
const SLEEP_EVERY_10TH: &str = "makeSimStep@%10=sleep:3000";
const SLEEP_NS: u64 = 3_000_000;
const PERIOD_NS: u64 = 1_000_000;

/// The `[output]` folder of a run, below its temporary folder.
const OUT: &str = "out";

fn lock() -> MutexGuard<'static, ()> {
    // A failed test must not fail all the others through a poisoned lock.
    RUN_LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The CPU for the RT thread: the last one this process may run on.
fn rt_cpu() -> usize {
    *rt_core::os::allowed_cpus()
        .last()
        .expect("at least one allowed CPU")
}

/// An allowed CPU other than [`rt_cpu`] (the first one), if there is one.
fn other_cpu() -> Option<usize> {
    rt_core::os::allowed_cpus()
        .first()
        .copied()
        .filter(|&c| c != rt_cpu())
}

/// The `[realtime]` section: SCHED_FIFO at `priority` when root, else SCHED_OTHER (which
/// needs no privilege); always pinned to [`rt_cpu`].
fn realtime_section(priority: i32) -> String {
    if is_root() {
        format!(
            "policy = \"fifo\"\npriority = {priority}\ncpu = {}\n",
            rt_cpu()
        )
    } else {
        format!("policy = \"other\"\ncpu = {}\n", rt_cpu())
    }
}

/// Writes `run.toml` into `dir` with the double-integrator plugins, the given `[cycle]` and
/// `[realtime]` bodies, and `[output] dir = <dir>/out`.
fn write_run(dir: &Path, cycle: &str, realtime: &str) -> PathBuf {
    write_run_with(dir, &di(), cycle, realtime)
}

/// [`write_run`] with the plugins `libs`.
fn write_run_with(dir: &Path, libs: &[PathBuf; 4], cycle: &str, realtime: &str) -> PathBuf {
    let text = format!(
        "{}\n[cycle]\n{cycle}\n[realtime]\n{realtime}\n[output]\ndir = {}\n",
        plugins_table(libs),
        toml_str(&dir.join(OUT)),
    );
    write_file(dir, "run.toml", &text)
}

/// Starts `rt-runner run <toml> <args>` in `dir` with stdout and stderr going to files of
/// `dir`, so that a long run can neither block on a full pipe nor escape a timeout.
fn spawn_run(dir: &Path, toml: &Path, args: &[&str], env: &[(&str, &str)]) -> Running {
    spawn_run_with(dir, toml, args, env, |_| {})
}

fn spawn_run_with(
    dir: &Path,
    toml: &Path,
    args: &[&str],
    env: &[(&str, &str)],
    adjust: impl FnOnce(&mut Command),
) -> Running {
    let mut cmd = rt_runner_command();
    cmd.envs(env.iter().copied()).current_dir(dir);
    adjust(&mut cmd);
    let mut argv = vec![Path::new("run"), toml];
    argv.extend(args.iter().map(Path::new));
    spawn(cmd, &argv, Capture::Files(dir.to_path_buf()))
}

/// Runs to the end (at most 60 s).
fn run(dir: &Path, toml: &Path, args: &[&str], env: &[(&str, &str)]) -> Run {
    spawn_run(dir, toml, args, env).finish(Duration::from_secs(60))
}

/// One line of `timing.csv`, the columns these tests use.
#[derive(Debug, Clone, Copy)]
struct Row {
    step: u64,
    release_ns: u64,
    wake_ns: u64,
    done_ns: u64,
    sim_ns: u64,
    skipped_before: u64,
    flags: u64,
}

impl Row {
    fn missed(&self) -> bool {
        self.flags & 1 != 0
    }

    fn sleeping(&self) -> bool {
        self.sim_ns >= SLEEP_NS
    }
}

/// Reads `timing.csv`, looking columns up by the names of its header line.
fn timing(out: &Path) -> Vec<Row> {
    let text = read(&out.join("timing.csv"));
    // After the layout line, `# rt-runner timing.csv layout N`.
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines
        .next()
        .expect("timing.csv header")
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("timing.csv has no column {name}: {header:?}"))
    };
    let idx = [
        col("step"),
        col("release_ns"),
        col("wake_ns"),
        col("done_ns"),
        col("sim_ns"),
        col("skipped_before"),
        col("flags"),
    ];
    lines
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<u64> = l
                .split(',')
                .map(|v| {
                    v.parse()
                        .unwrap_or_else(|e| panic!("line {}: {v:?}: {e}", i + 2))
                })
                .collect();
            assert_eq!(f.len(), header.len(), "timing.csv line {}: {l}", i + 2);
            Row {
                step: f[idx[0]],
                release_ns: f[idx[1]],
                wake_ns: f[idx[2]],
                done_ns: f[idx[3]],
                sim_ns: f[idx[4]],
                skipped_before: f[idx[5]],
                flags: f[idx[6]],
            }
        })
        .collect()
}

/// The step rows of `GEMSTrace.log`, checked complete: each has the header's number of
/// tab-separated fields, ends with a TAB, and the file ends with the `# Arguments:` line.
fn trace_rows(out: &Path) -> Vec<Vec<String>> {
    let text = read(&out.join("GEMSTrace.log"));
    let header = text
        .lines()
        .find(|l| l.starts_with("#step"))
        .expect("GEMSTrace.log has a #step header");
    let nfields = header.trim_end_matches('\r').split('\t').count();
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            assert!(l.ends_with('\t'), "incomplete trace row {l:?}");
            let f: Vec<String> = l.split('\t').map(str::to_string).collect();
            assert_eq!(f.len(), nfields, "trace row {l:?} vs header {header:?}");
            f
        })
        .collect();
    let last = text.lines().rfind(|l| !l.is_empty()).unwrap_or("");
    assert!(
        last.starts_with("# Arguments:"),
        "GEMSTrace.log does not end with its '# Arguments:' line: {last:?}"
    );
    rows
}

/// The signals the manual's chapter "The cycle and real time" (`docs/src/cycle.md`) says the
/// RT and logger threads block, from its sentence "The RT
/// and logger threads block SIGINT, SIGTERM, ... and SIGALRM;" (`SIGUSR1/2` is two).
fn readme_blocked_signals() -> Vec<(String, i32)> {
    let readme = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/src/cycle.md"));
    let text = readme.split_whitespace().collect::<Vec<_>>().join(" ");
    let start = "The RT and logger threads block ";
    let list = text
        .split_once(start)
        .and_then(|(_, rest)| rest.split_once(';'))
        .map(|(list, _)| list)
        .unwrap_or_else(|| panic!("docs/src/cycle.md lacks the sentence {start:?}...;"));
    let number = |name: &str| match name {
        "SIGINT" => libc::SIGINT,
        "SIGTERM" => libc::SIGTERM,
        "SIGHUP" => libc::SIGHUP,
        "SIGUSR1" => libc::SIGUSR1,
        "SIGUSR2" => libc::SIGUSR2,
        "SIGCHLD" => libc::SIGCHLD,
        "SIGPIPE" => libc::SIGPIPE,
        "SIGALRM" => libc::SIGALRM,
        "SIGQUIT" => libc::SIGQUIT,
        "SIGWINCH" => libc::SIGWINCH,
        other => panic!("docs/src/cycle.md names a signal this test does not know: {other:?}"),
    };
    let names: Vec<String> = list
        .replace(" and ", ", ")
        .split(", ")
        .flat_map(|n| match n.strip_suffix("1/2") {
            Some(base) => vec![format!("{base}1"), format!("{base}2")],
            None => vec![n.trim().to_string()],
        })
        .collect();
    names
        .into_iter()
        .map(|n| {
            let sig = number(&n);
            (n, sig)
        })
        .collect()
}

/// Checks the signal mask (`SigBlk`, bit n-1 for signal n) of thread `tid` of `pid`: every
/// signal of the manual's list blocked, no fault signal blocked. Returns the mask's text.
fn check_signal_mask(pid: u32, tid: u32, who: &str) -> Result<String, String> {
    let blk = status_value(&format!("/proc/{pid}/task/{tid}/status"), "SigBlk")
        .ok_or("no SigBlk line")?;
    let mask = u64::from_str_radix(&blk, 16).map_err(|e| format!("SigBlk {blk:?}: {e}"))?;
    let bit = |s: i32| mask & (1u64 << (s - 1)) != 0;
    let listed = readme_blocked_signals();
    if listed.len() != 8 {
        return Err(format!(
            "docs/src/cycle.md lists {listed:?}, not eight signals"
        ));
    }
    for (name, s) in listed {
        if !bit(s) {
            return Err(format!("{who} does not block {name} (SigBlk {blk})"));
        }
    }
    for (name, s) in [
        ("SIGSEGV", libc::SIGSEGV),
        ("SIGBUS", libc::SIGBUS),
        ("SIGFPE", libc::SIGFPE),
        ("SIGILL", libc::SIGILL),
        ("SIGABRT", libc::SIGABRT),
    ] {
        if bit(s) {
            return Err(format!(
                "{who} blocks the fault signal {name} (SigBlk {blk})"
            ));
        }
    }
    Ok(blk)
}

const SCHED_OTHER: u64 = 0;
const SCHED_FIFO: u64 = 1;

// ---------------------------------------------------------------------------------------
// The period.
// ---------------------------------------------------------------------------------------

/// 2000 cycles at 1 ms: the releases are exactly the absolute schedule `t0 + k*T`, and the
/// wake-ups follow it on average.
#[test]
fn mean_period_matches_the_configured_period() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 2000\n",
        &realtime_section(80),
    );
    let r = run(dir.path(), &toml, &[], &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    let out = dir.path().join(OUT);
    let rep = report(&out);
    assert_eq!(rep.member("cycles").count(), 2000);
    assert_eq!(rep.member("period_ns").count(), PERIOD_NS);
    assert_eq!(rep.member("ring_dropped").count(), 0);
    let rows = timing(&out);
    assert_eq!(rows.len(), 2000, "timing.csv lines");
    let t = PERIOD_NS;

    // Releases are absolute: t_k = t0 + k*T, so consecutive releases are exactly
    // (1 + skipped periods) * T apart, and exactly T apart where nothing was skipped.
    for w in rows.windows(2) {
        let (a, b) = (w[0], w[1]);
        assert_eq!(b.step, a.step + 1, "steps are consecutive");
        assert_eq!(
            b.release_ns - a.release_ns,
            (1 + b.skipped_before) * t,
            "release of step {} is not on the absolute schedule",
            b.step
        );
    }

    // Wake-ups: the mean difference of consecutive wake-ups over clean pairs (no skip
    // between them, neither cycle late) is within ±10 % of T. Within a run of clean pairs the
    // latencies telescope; each run leaves at most one latency (< T, as neither cycle missed)
    // uncancelled at each end, so a few host hiccups cannot move the mean much, whereas a
    // drifting (relative) sleep would add the cycle's own time to every period.
    let clean: Vec<u64> = rows
        .windows(2)
        .filter(|w| w[1].skipped_before == 0 && !w[0].missed() && !w[1].missed())
        .map(|w| w[1].wake_ns - w[0].wake_ns)
        .collect();
    assert!(
        clean.len() >= 1000,
        "only {} clean pairs in 2000 cycles",
        clean.len()
    );
    let mean = clean.iter().sum::<u64>() as f64 / clean.len() as f64;
    eprintln!(
        "mean wake-up period over {} clean pairs: {mean:.0} ns",
        clean.len()
    );
    assert!(
        (mean - t as f64).abs() <= 0.1 * t as f64,
        "mean wake-up period {mean:.0} ns, expected {t} ns ±10 %"
    );
    // Over the whole run (skips included), wake-ups advance as the releases do.
    let (first, last) = (rows[0], rows[rows.len() - 1]);
    let elapsed_periods = (last.release_ns - first.release_ns) / t;
    let mean_all = (last.wake_ns - first.wake_ns) as f64 / elapsed_periods as f64;
    assert!(
        (mean_all - t as f64).abs() <= 0.1 * t as f64,
        "mean wake-up advance per period {mean_all:.0} ns, expected {t} ns ±10 %"
    );
    // At least half the cycles wake within T/4 of their release (a count, not a latency).
    let prompt = rows
        .iter()
        .filter(|r| r.wake_ns - r.release_ns < t / 4)
        .count();
    assert!(
        prompt >= rows.len() / 2,
        "only {prompt} of {} cycles woke within {} ns of their release",
        rows.len(),
        t / 4
    );
    // The report's counters agree with the records.
    let missed = rows.iter().filter(|r| r.missed()).count() as u64;
    assert_eq!(rep.member("deadline_misses").count(), missed);
}

// ---------------------------------------------------------------------------------------
// Deadline-miss accounting for a deterministic overrun: 3 ms sleeps in a 1 ms period.
// ---------------------------------------------------------------------------------------

/// The steps (of `steps` cycles) whose `makeSimStep` sleeps under [`SLEEP_EVERY_10TH`].
fn sleeping_steps(steps: u64) -> Vec<u64> {
    (0..steps).filter(|k| (k + 1) % 10 == 9).collect()
}

/// Runs 200 cycles at 1 ms with [`SLEEP_EVERY_10TH`] and the given overrun policy.
fn run_sleeping(dir: &Path, overrun: &str) -> (Run, PathBuf) {
    let toml = write_run(
        dir,
        &format!("period_us = 1000\nsteps = 200\n{overrun}\n"),
        &realtime_section(80),
    );
    let r = run(dir, &toml, &[], &[("EMB_FAULT", SLEEP_EVERY_10TH)]);
    (r, dir.join(OUT))
}

/// The records show each expected sleeping step as sleeping (a `makeSimStep` of >= 3 ms):
/// this pins down the call index of the fault (the setup sample is call 0). The converse is
/// not asserted: a host preemption inside another `makeSimStep` can make it as long.
fn check_sleepers(rows: &[Row], expected: &[u64]) {
    for &k in expected {
        let r = rows[k as usize];
        assert!(
            r.sleeping(),
            "step {k}: makeSimStep took {} ns; the fault grammar says call {} (step {k}) sleeps 3 ms",
            r.sim_ns,
            k + 1
        );
    }
}

/// `skip`: `steps` counts executed cycles, and every skipped period is counted.
///
/// Lower bound, per sleeping cycle released at `t_k`: it wakes at `w >= t_k`, and its
/// `makeSimStep` sleeps at least 3 ms (nanosleep never returns early on CLOCK_MONOTONIC), so
/// it ends at `now > t_k + 3T`: a miss (deadline `t_k + T`). The skip then computes, with
/// `next = t_{k+1} = t_k + T`, `behind = (now - next) / T + 1`, and `now - next > 2T`, so
/// `behind >= 3`: at least 3 periods skipped per sleeping cycle (not just 2). With 20
/// sleeping steps (8, 18, ..., 198) in 200: misses >= 20, skipped >= 60. Host preemption can
/// only add misses and skips, so these are bounds, not equalities.
#[test]
fn skip_policy_counts_every_skipped_period() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let (r, out) = run_sleeping(dir.path(), "overrun = \"skip\"");
    assert_eq!(r.code, Some(0), "{}", r.show());
    let rep = report(&out);
    let rows = timing(&out);
    let sleepers = sleeping_steps(200);
    assert_eq!(sleepers.len(), 20);

    // steps counts executed cycles, not elapsed periods.
    assert_eq!(rep.member("cycles").count(), 200);
    assert_eq!(rep.member("ring_dropped").count(), 0);
    assert_eq!(
        rows.len(),
        200,
        "timing.csv has one line per executed cycle"
    );
    assert!(rows.iter().enumerate().all(|(i, r)| r.step == i as u64));
    check_sleepers(&rows, &sleepers);

    let misses = rep.member("deadline_misses").count();
    let skipped = rep.member("skipped_periods").count();
    eprintln!("skip: {misses} misses, {skipped} skipped periods");
    assert!(
        misses >= 20,
        "deadline_misses {misses} < 20 sleeping cycles"
    );
    assert!(
        skipped >= 3 * 20,
        "skipped_periods {skipped} < 3 per sleeping cycle"
    );
    for &k in &sleepers {
        let (s, next) = (rows[k as usize], rows[k as usize + 1]);
        assert!(s.missed(), "sleeping step {k} not flagged as a miss");
        assert!(
            next.skipped_before >= 3,
            "after sleeping step {k}: skipped_before {} < 3",
            next.skipped_before
        );
        assert_eq!(
            next.release_ns - s.release_ns,
            (1 + next.skipped_before) * PERIOD_NS,
            "the release after a skip is the next future slot of the absolute schedule"
        );
        assert!(
            next.release_ns > s.done_ns,
            "step {} released at {} in the past (previous cycle done at {})",
            k + 1,
            next.release_ns,
            s.done_ns
        );
    }
    // The report agrees with the records: each flagged row is one miss.
    assert_eq!(
        misses,
        rows.iter().filter(|r| r.missed()).count() as u64,
        "deadline_misses vs flagged records"
    );
}

/// `catch-up`: late cycles run at once, each late one is a miss, nothing is skipped.
///
/// Lower bound: the sleeping cycle k (released `t_k`) ends after `t_k + 3T` (see the skip
/// test). Cycle k+1, released `t_k + T` in the past, runs at once and ends later still, after
/// `t_k + 3T` > its deadline `t_k + 2T`: a miss. Cycle k+2 (deadline `t_k + 3T`) also ends
/// after `t_k + 3T`: a miss. Cycle k+3 (deadline `t_k + 4T`) may well make it, since the
/// late cycles take microseconds each. So each sleeping cycle gives at least 3 misses (itself
/// and the next two), counting only cycles that exist: sleeping steps 8..188 give 3 each, the
/// last one, 198, only 2 (step 199 is the last): at least 19*3 + 2 = 59.
#[test]
fn catch_up_policy_counts_each_late_cycle_as_a_miss() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let (r, out) = run_sleeping(dir.path(), "overrun = \"catch-up\"");
    assert_eq!(r.code, Some(0), "{}", r.show());
    let rep = report(&out);
    let rows = timing(&out);
    let steps = 200u64;
    let sleepers = sleeping_steps(steps);
    assert_eq!(rep.member("cycles").count(), steps);
    assert_eq!(rows.len(), steps as usize);
    check_sleepers(&rows, &sleepers);

    let misses = rep.member("deadline_misses").count();
    let skipped = rep.member("skipped_periods").count();
    eprintln!("catch-up: {misses} misses, {skipped} skipped periods");
    let bound: u64 = sleepers.iter().map(|&k| 3.min(steps - k)).sum();
    assert_eq!(bound, 59);
    assert!(misses >= bound, "deadline_misses {misses} < {bound}");
    assert_eq!(skipped, 0, "catch-up never skips");
    assert!(rows.iter().all(|r| r.skipped_before == 0));
    for &k in &sleepers {
        for j in k..(k + 3).min(steps) {
            assert!(
                rows[j as usize].missed(),
                "step {j} (sleeping step {k} + {}) not flagged as a miss",
                j - k
            );
        }
    }
    // No slot is skipped: every release is the next one of the schedule.
    for w in rows.windows(2) {
        assert_eq!(w[1].release_ns - w[0].release_ns, PERIOD_NS);
    }
    assert_eq!(
        misses,
        rows.iter().filter(|r| r.missed()).count() as u64,
        "deadline_misses vs flagged records"
    );
}

/// `stop-after = 1`: the run stops at the first miss, which (host noise aside) is the first
/// sleeping step, 8; exit 1, `stop_reason` "overrun", stderr names the step and the call.
///
/// A host preemption of more than a period before step 8 is also a miss and stops the run
/// earlier (about 1 % of 1 ms periods here). The run can never get past step 8, so that is
/// asserted every time; an earlier stop must still be a genuine miss (the only one, flagged
/// in the last record), and the run is repeated (up to 5 times) until it stops at step 8.
#[test]
fn stop_after_one_stops_at_the_first_sleeping_step() {
    let _g = lock();
    for attempt in 1..=5 {
        let dir = TempDir::new("realtime");
        let (r, out) = run_sleeping(dir.path(), "overrun = \"stop-after\"\nstop_after = 1");
        assert_eq!(r.code, Some(1), "{}", r.show());
        let rep = report(&out);
        assert_eq!(rep["stop_reason"], "overrun", "{}", r.show());
        let rows = timing(&out);
        let cycles = rep.member("cycles").count();
        assert!(
            (1..=9).contains(&cycles),
            "stop-after 1 ran {cycles} cycles past the first sleeping step 8"
        );
        // The stopping cycle is logged and is the only miss.
        assert_eq!(rows.len() as u64, cycles, "timing.csv lines");
        let last = rows[rows.len() - 1];
        assert_eq!(last.step, cycles - 1);
        assert!(last.missed(), "the stopping cycle is not flagged as a miss");
        assert!(rows[..rows.len() - 1].iter().all(|r| !r.missed()));
        assert_eq!(rep.member("deadline_misses").count(), 1);
        if last.step != 8 {
            eprintln!(
                "attempt {attempt}: a host preemption made step {} miss first; retrying",
                last.step
            );
            continue;
        }
        assert!(last.sleeping(), "step 8's makeSimStep did not sleep");
        let msg = r.stderr.to_lowercase();
        assert!(
            r.stderr.contains("step 8") && r.stderr.contains("makeSimStep"),
            "stderr must name step 8 and makeSimStep:\n{}",
            r.stderr
        );
        assert!(
            msg.contains("miss") || msg.contains("overrun"),
            "{}",
            r.stderr
        );
        let detail = rep["stop_detail"].as_str().unwrap_or("");
        assert!(
            detail.contains("step 8") && detail.contains("makeSimStep"),
            "stop_detail {detail:?}"
        );
        return;
    }
    panic!("5 attempts all stopped early on host preemption misses");
}

/// `skipped_periods` counts the periods skipped before executed cycles: the report equals
/// the sum of the records' `skipped_before`, so the report can be rebuilt
/// from `timing.csv`. Here the only sleeping step, 8, is the last of 9: no period is skipped
/// before any executed cycle.
#[test]
fn skipped_periods_are_those_before_executed_cycles() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 9\noverrun = \"skip\"\n",
        &realtime_section(80),
    );
    let r = run(dir.path(), &toml, &[], &[("EMB_FAULT", SLEEP_EVERY_10TH)]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    let out = dir.path().join(OUT);
    let rep = report(&out);
    let rows = timing(&out);
    assert_eq!(rows.len(), 9);
    assert!(rows[8].sleeping() && rows[8].missed());
    let from_records: u64 = rows.iter().map(|r| r.skipped_before).sum();
    assert_eq!(
        rep.member("skipped_periods").count(),
        from_records,
        "report.json skipped_periods vs the sum of timing.csv skipped_before"
    );
}

// ---------------------------------------------------------------------------------------
// Signals.
// ---------------------------------------------------------------------------------------

/// SIGTERM mid-run stops at a cycle boundary: exit 0, `stop_reason` "signal", the trace rows
/// are complete and consecutive, and `timing.csv` has one line per trace row.
#[test]
fn sigterm_mid_run_leaves_complete_logs_and_a_report() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 100000\n",
        &realtime_section(80),
    );
    let child = spawn_run(dir.path(), &toml, &[], &[]);
    let pid = child.pid();
    // The RT thread exists only after the signals are blocked for the main thread to wait
    // for them; give it some cycles.
    let found = wait_for_thread(pid, "rt-cycle", Duration::from_secs(10));
    assert!(found.is_some(), "no rt-cycle thread appeared");
    thread::sleep(Duration::from_millis(500));
    child.signal(libc::SIGTERM);
    let r = child.finish(Duration::from_secs(20));
    assert_eq!(r.code, Some(0), "{}", r.show());

    let out = dir.path().join(OUT);
    let rep = report(&out);
    assert_eq!(rep["stop_reason"], "signal");
    let cycles = rep.member("cycles").count();
    assert!(
        cycles > 0 && cycles < 100_000,
        "cycles {cycles}: stopped mid-run"
    );
    let rows = trace_rows(&out);
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row[0], i.to_string(), "trace rows are consecutive from 0");
    }
    let timing_rows = timing(&out);
    assert_eq!(
        timing_rows.len(),
        rows.len(),
        "timing.csv lines vs trace rows"
    );
    assert_eq!(
        rows.len() as u64 + rep.member("ring_dropped").count(),
        cycles,
        "trace rows + dropped records vs cycles"
    );
    assert_eq!(rep.member("ring_dropped").count(), 0);
    eprintln!("stopped by SIGTERM after {cycles} cycles");
}

// ---------------------------------------------------------------------------------------
// Scheduling, affinity and locked memory, from /proc while the run goes on.
// ---------------------------------------------------------------------------------------

/// Root only. The thread named `rt-cycle` runs SCHED_FIFO at the configured priority,
/// pinned to the configured CPU, with the asynchronous signals blocked and the fault signals
/// not; the process has locked memory; the `logger` thread is not SCHED_FIFO and runs on
/// another CPU.
#[test]
fn rt_thread_policy_affinity_and_locked_memory_from_proc() {
    if !needs_root() {
        return;
    }
    let _g = lock();
    let dir = TempDir::new("realtime");
    let priority = 42; // not the default 80: the configured value must arrive
    let cpu = rt_cpu();
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 4000\n",
        &format!("policy = \"fifo\"\npriority = {priority}\ncpu = {cpu}\nlock_memory = true\n"),
    );
    let mut child = spawn_run(dir.path(), &toml, &[], &[]);
    let pid = child.pid();
    let checked = (|| -> Result<(), String> {
        let rt = wait_for_thread(pid, "rt-cycle", Duration::from_secs(10))
            .ok_or("no rt-cycle thread")?;
        let logger =
            wait_for_thread(pid, "logger", Duration::from_secs(10)).ok_or("no logger thread")?;
        // The RT thread sets its own policy and affinity right after it starts: poll.
        let start = Instant::now();
        while stat_field(pid, rt, STAT_POLICY) != Some(SCHED_FIFO)
            && start.elapsed() < Duration::from_secs(5)
        {
            thread::sleep(Duration::from_millis(5));
        }
        thread::sleep(Duration::from_millis(200)); // the logger pins itself too
        let policy = stat_field(pid, rt, STAT_POLICY);
        if policy != Some(SCHED_FIFO) {
            return Err(format!(
                "rt-cycle policy {policy:?}, expected SCHED_FIFO (1)"
            ));
        }
        let prio = stat_field(pid, rt, STAT_RT_PRIORITY);
        if prio != Some(priority) {
            return Err(format!(
                "rt-cycle rt_priority {prio:?}, expected {priority}"
            ));
        }
        let task = |tid: u32| format!("/proc/{pid}/task/{tid}/status");
        let allowed = status_value(&task(rt), "Cpus_allowed_list");
        if allowed.as_deref() != Some(cpu.to_string().as_str()) {
            return Err(format!(
                "rt-cycle Cpus_allowed_list {allowed:?}, expected {cpu}"
            ));
        }
        let on = stat_field(pid, rt, STAT_PROCESSOR);
        if on != Some(cpu as u64) {
            return Err(format!("rt-cycle last ran on CPU {on:?}, expected {cpu}"));
        }
        let vmlck = status_value(&format!("/proc/{pid}/status"), "VmLck").ok_or("no VmLck line")?;
        let kb: u64 = vmlck
            .trim_end_matches("kB")
            .trim()
            .parse()
            .map_err(|e| format!("VmLck {vmlck:?}: {e}"))?;
        if kb == 0 {
            return Err("VmLck is 0 kB: memory not locked".into());
        }
        let blk = check_signal_mask(pid, rt, "rt-cycle")?;
        let lpolicy = stat_field(pid, logger, STAT_POLICY);
        if lpolicy != Some(SCHED_OTHER) {
            return Err(format!(
                "logger policy {lpolicy:?}, expected SCHED_OTHER (0)"
            ));
        }
        if rt_core::os::allowed_cpus().len() > 1 {
            let l = status_value(&task(logger), "Cpus_allowed_list");
            if l.as_deref() == Some(cpu.to_string().as_str()) {
                return Err(format!("the logger is pinned to the RT CPU {cpu}"));
            }
        }
        eprintln!(
            "rt-cycle tid {rt}: SCHED_FIFO prio {priority} on CPU {cpu}, SigBlk {blk}; VmLck {kb} kB; logger tid {logger}: SCHED_OTHER"
        );
        Ok(())
    })();
    if checked.is_err() {
        let _ = child.child.kill();
    }
    let r = child.finish(Duration::from_secs(30));
    if let Err(e) = checked {
        panic!("{e}\n{}", r.show());
    }
    assert_eq!(r.code, Some(0), "{}", r.show());
    let rep = report(&dir.path().join(OUT));
    assert_eq!(rep["rt"]["policy"], "fifo");
    assert_eq!(rep["rt"]["priority"], priority);
    assert_eq!(rep["rt"]["cpu"], cpu);
}

/// The RT and the logger thread block exactly what the manual says, also without
/// privileges (SCHED_OTHER).
#[test]
fn rt_and_logger_threads_block_the_readmes_signals() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 20000\n",
        &format!(
            "policy = \"other\"\ncpu = {}\nlock_memory = false\ncpu_dma_latency = false\n",
            rt_cpu()
        ),
    );
    let child = spawn_run(dir.path(), &toml, &[], &[]);
    let pid = child.pid();
    let checked = (|| -> Result<(), String> {
        for who in ["rt-cycle", "logger"] {
            let tid = wait_for_thread(pid, who, Duration::from_secs(10))
                .ok_or(format!("no {who} thread"))?;
            check_signal_mask(pid, tid, who)?;
        }
        Ok(())
    })();
    // SIGTERM ends the run at a cycle boundary (the main thread waits for it).
    child.signal(libc::SIGTERM);
    let r = child.finish(Duration::from_secs(30));
    if let Err(e) = checked {
        panic!("{e}\n{}", r.show());
    }
    assert_eq!(r.code, Some(0), "{}", r.show());
}

// ---------------------------------------------------------------------------------------
// --require-rt.
// ---------------------------------------------------------------------------------------

/// The unprivileged user of the `--require-rt` tests when they run as root.
const NOBODY: u32 = 65534;

/// Runs as an unprivileged user: as is when not root; as root, as `nobody` (uid/gid 65534),
/// with copies of the binary and the plugins in a folder that `nobody` can reach (wherever
/// the checkout lies), the run file and its output in `dir` inside it.
fn run_unprivileged(cycle: &str, args: &[&str]) -> (Run, PathBuf, PublicCopies) {
    use std::os::unix::fs::PermissionsExt;
    let copies = PublicCopies::new("realtime-nobody");
    let dir = copies.dir.join("run");
    fs::create_dir(&dir).expect("create the run folder");
    fs::set_permissions(&dir, fs::Permissions::from_mode(0o777)).expect("chmod");
    let toml = write_run_with(
        &dir,
        &copies.di,
        cycle,
        &format!("policy = \"fifo\"\npriority = 80\ncpu = {}\n", rt_cpu()),
    );
    let mut cmd = copies.command();
    cmd.current_dir(&dir);
    if is_root() {
        cmd.uid(NOBODY).gid(NOBODY);
    }
    let mut argv = vec![Path::new("run"), toml.as_path()];
    argv.extend(args.iter().map(Path::new));
    let r = spawn(cmd, &argv, Capture::Files(dir.clone())).finish(Duration::from_secs(60));
    (r, dir.join(OUT), copies)
}

/// The failures of an unprivileged run, each with its remedy: what the summary and the
/// `--require-rt` error must both say.
const UNPRIVILEGED_FAILURES: [&str; 10] = [
    "SCHED_FIFO priority 80 refused",
    "the rtprio limit is 0",
    "CAP_SYS_NICE",
    "mlockall refused",
    "the memlock limit is ",
    "`ulimit -l unlimited`",
    "/etc/security/limits.conf",
    "sudo setcap cap_sys_nice,cap_ipc_lock+ep ",
    "/dev/cpu_dma_latency not held at 0",
    "CAP_IPC_LOCK",
];

/// Without the privilege for SCHED_FIFO, `--require-rt` is an error: exit 2, naming the
/// option and every failure, each with its fix, and never "running with" what it does not
/// run with. (As root, the run is made as user `nobody`.)
#[test]
fn require_rt_without_privileges_fails_with_status_2() {
    let _g = lock();
    let (r, _, _copies) = run_unprivileged("period_us = 1000\nsteps = 20\n", &["--require-rt"]);
    assert_eq!(r.code, Some(2), "{}", r.show());
    assert!(
        r.stderr.starts_with(
            "rt-runner: --require-rt: NOT REAL-TIME: SCHED_OTHER, memory not locked\n"
        ),
        "stderr should say that --require-rt made this an error, and what failed:\n{}",
        r.stderr
    );
    for want in UNPRIVILEGED_FAILURES {
        assert!(r.stderr.contains(want), "no {want:?} in:\n{}", r.stderr);
    }
    assert_eq!(r.stderr.matches("    fix: ").count(), 3, "{}", r.stderr);
    assert!(!r.stderr.contains("running "), "{}", r.stderr);
}

/// Without `--require-rt` the same unprivileged run warns once on stderr and goes on; the
/// summary starts with the banner naming what failed, then every failure with its fix; the
/// report says that RT was not in effect and records RT throttling, which stderr leaves out
/// (the cycle never ran long enough for it to matter).
#[test]
fn without_privileges_the_run_degrades_and_says_so() {
    let _g = lock();
    let (r, out, _copies) = run_unprivileged("period_us = 1000\nsteps = 20\n", &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    assert_eq!(
        r.stderr,
        "rt-runner: warning: NOT REAL-TIME: SCHED_OTHER, memory not locked (the summary and report.json list each failure with its fix)\n"
    );
    assert_eq!(
        r.stdout.lines().next(),
        Some("NOT REAL-TIME: SCHED_OTHER, memory not locked"),
        "{}",
        r.stdout
    );
    for want in UNPRIVILEGED_FAILURES {
        assert!(r.stdout.contains(want), "no {want:?} in:\n{}", r.stdout);
    }
    let rep = report(&out);
    assert_eq!(rep.member("cycles").count(), 20);
    assert_eq!(rep["rt"]["active"], false, "{}", rep["rt"]);
    assert_ne!(rep["rt"]["policy"], "fifo", "{}", rep["rt"]);
    let kinds: Vec<&str> = rep["rt"]
        .member("failures")
        .arr()
        .iter()
        .map(|f| f.member("kind").str())
        .collect();
    assert_eq!(
        kinds,
        ["policy", "memory", "cpu_dma_latency"],
        "{}",
        rep["rt"]
    );
    assert_eq!(
        rep["rt"].member("warnings").arr().len(),
        3,
        "report.json rt.warnings: {}",
        rep["rt"]
    );
    if let Ok(runtime) = fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us") {
        assert_eq!(
            rep["rt"]["throttling"]["sched_rt_runtime_us"]
                .as_i64()
                .map(|v| v.to_string()),
            Some(runtime.trim().to_string()),
            "{}",
            rep["rt"]
        );
    }
    assert_eq!(rep["rt"]["throttling_mattered"], false, "{}", rep["rt"]);
}

/// RT throttling goes to stderr only when the RT thread ran long enough for it to matter:
/// a free-running SCHED_FIFO cycle never sleeps, so 1.5 s of it outlasts the RT runtime;
/// a periodic 1 ms cycle with no-op plugins sleeps most of each period and stays silent.
/// Root only (an RT policy), and only where throttling is on.
#[test]
fn rt_throttling_warns_only_when_the_rt_thread_ran_long_enough() {
    if !needs_root() {
        return;
    }
    let runtime: i64 = read(Path::new("/proc/sys/kernel/sched_rt_runtime_us"))
        .trim()
        .parse()
        .expect("sched_rt_runtime_us");
    if runtime < 0 {
        eprintln!("skipped: RT throttling is off here (sched_rt_runtime_us -1)");
        return;
    }
    let _g = lock();
    let quiet = "[output]\ntrace = false\nmeas = false\ntiming = false\ntruth = false\n";
    let cases = [
        ("period_us = 0\nduration_s = 1.5\n", true),
        ("period_us = 1000\nsteps = 300\n", false),
    ];
    for (cycle, mattered) in cases {
        let dir = TempDir::new("realtime");
        let toml = write_run(dir.path(), cycle, &realtime_section(10));
        let text = read(&toml).replace("[output]\n", quiet);
        fs::write(&toml, text).expect("write run file");
        let r = run(dir.path(), &toml, &[], &[]);
        assert_eq!(r.code, Some(0), "{}", r.show());
        let rep = report(&dir.path().join(OUT));
        assert_eq!(
            rep["rt"]["throttling_mattered"], mattered,
            "{cycle}: {}",
            rep["rt"]
        );
        assert_eq!(
            r.stderr
                .contains("rt-runner: warning: RT throttling: the RT thread was busy"),
            mattered,
            "{cycle}: {}",
            r.show()
        );
        assert_eq!(
            rep["rt"]["throttling"]["sched_rt_runtime_us"].as_i64(),
            Some(runtime)
        );
    }
}

/// A run that fails before its first step leaves no half-written folder behind (run.rs says
/// so), so a retry after fixing the privileges gets the configured folder.
#[test]
fn a_failed_require_rt_run_leaves_no_folder() {
    let _g = lock();
    let (r, out, _copies) = run_unprivileged("period_us = 1000\nsteps = 20\n", &["--require-rt"]);
    assert_eq!(r.code, Some(2), "{}", r.show());
    let left: Vec<String> = fs::read_dir(&out)
        .map(|d| {
            d.filter_map(|e| Some(e.ok()?.file_name().to_string_lossy().into_owned()))
                .collect()
        })
        .unwrap_or_default();
    assert!(!out.exists(), "{} left behind with {left:?}", out.display());
}

/// Root only: with `--require-rt` and policy fifo the run succeeds without a warning and
/// the report says RT was in effect with locked memory.
#[test]
fn require_rt_as_root_reports_rt_active_and_memory_locked() {
    if !needs_root() {
        return;
    }
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 50\n",
        &format!(
            "policy = \"fifo\"\npriority = 80\ncpu = {}\nlock_memory = true\n",
            rt_cpu()
        ),
    );
    let r = run(dir.path(), &toml, &["--require-rt"], &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    // With everything granted a periodic run warns about nothing: no line on stderr, and
    // no banner in the summary.
    assert_eq!(r.stderr, "", "{}", r.show());
    assert!(r.stdout.starts_with("run folder "), "{}", r.show());
    assert!(!r.stdout.contains("NOT REAL-TIME"), "{}", r.show());
    let rep = report(&dir.path().join(OUT));
    assert_eq!(rep.member("cycles").count(), 50);
    assert_eq!(rep["rt"]["active"], true, "{}", rep["rt"]);
    assert_eq!(rep["rt"]["memory_locked"], true, "{}", rep["rt"]);
    assert_eq!(rep["rt"]["policy"], "fifo", "{}", rep["rt"]);
}

// ---------------------------------------------------------------------------------------
// Command-line overrides.
// ---------------------------------------------------------------------------------------

/// `--steps`, `--period-us`, `--out`, `--cpu` and `--priority` beat the run file.
#[test]
fn cli_overrides_beat_the_run_file() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 2000\n",
        &realtime_section(80),
    );
    let cli_out = dir.path().join("from-cli");
    // The run file names rt_cpu(), the last allowed CPU; --cpu another one where there is one.
    let cli_cpu = other_cpu().unwrap_or_else(rt_cpu);
    let cpu = cli_cpu.to_string();
    let out_arg = cli_out.display().to_string();
    let mut args = vec![
        "--steps",
        "50",
        "--period-us",
        "500",
        "--out",
        out_arg.as_str(),
        "--cpu",
        cpu.as_str(),
    ];
    if is_root() {
        args.extend(["--priority", "33"]);
    }
    let r = run(dir.path(), &toml, &args, &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    assert!(
        !dir.path().join(OUT).exists(),
        "the run file's output folder was used despite --out"
    );
    let rep = report(&cli_out);
    assert_eq!(rep.member("cycles").count(), 50, "--steps 50");
    assert_eq!(rep.member("period_ns").count(), 500_000, "--period-us 500");
    let rows = timing(&cli_out);
    assert_eq!(rows.len(), 50);
    for w in rows.windows(2) {
        assert_eq!(
            w[1].release_ns - w[0].release_ns,
            (1 + w[1].skipped_before) * 500_000,
            "releases follow the overridden period"
        );
    }
    assert_eq!(rep["rt"]["cpu"], cli_cpu, "--cpu {cli_cpu}: {}", rep["rt"]);
    if is_root() {
        assert_eq!(rep["rt"]["priority"], 33, "--priority 33: {}", rep["rt"]);
    }

    // --cpu, seen from /proc: the RT thread's affinity is the command line's CPU.
    match other_cpu() {
        None => eprintln!("skipped: --cpu against the run file's CPU needs two allowed CPUs"),
        Some(cpu) => {
            let dir = TempDir::new("realtime");
            let toml = write_run(
                dir.path(),
                "period_us = 1000\nsteps = 20000\n",
                &realtime_section(80),
            );
            let arg = cpu.to_string();
            let child = spawn_run(dir.path(), &toml, &["--cpu", &arg], &[]);
            let pid = child.pid();
            let allowed = wait_for_thread(pid, "rt-cycle", Duration::from_secs(10)).map(|tid| {
                // The RT thread pins itself right after it starts: poll until it has.
                let task = format!("/proc/{pid}/task/{tid}/status");
                let start = Instant::now();
                loop {
                    let l = status_value(&task, "Cpus_allowed_list");
                    let pinned = l.as_deref().is_some_and(|v| v.parse::<usize>().is_ok());
                    if pinned || start.elapsed() > Duration::from_secs(5) {
                        break l;
                    }
                    thread::sleep(Duration::from_millis(5));
                }
            });
            child.signal(libc::SIGTERM);
            let r = child.finish(Duration::from_secs(30));
            assert_eq!(
                allowed,
                Some(Some(arg.clone())),
                "rt-cycle's Cpus_allowed_list with --cpu {cpu} (the run file says {})\n{}",
                rt_cpu(),
                r.show()
            );
            assert_eq!(r.code, Some(0), "{}", r.show());
        }
    }

    // Each override alone, too.
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 2000\n",
        &realtime_section(80),
    );
    let r = run(dir.path(), &toml, &["--steps", "50"], &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    let rep = report(&dir.path().join(OUT));
    assert_eq!(rep.member("cycles").count(), 50);
    assert_eq!(rep.member("period_ns").count(), 1_000_000);
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 30\n",
        &realtime_section(80),
    );
    let r = run(dir.path(), &toml, &["--period-us", "500"], &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    let rep = report(&dir.path().join(OUT));
    assert_eq!(rep.member("cycles").count(), 30);
    assert_eq!(rep.member("period_ns").count(), 500_000);
}

/// The summary names report.html, the sample count, the steal time in ms (with its 10 ms
/// ticks) and the scenario; report.html names the run file, the start, the host, the kernel
/// and the rt-runner version.
#[test]
fn the_summary_and_report_html_say_what_and_where() {
    let _g = lock();
    let dir = TempDir::new("realtime");
    let toml = write_run(
        dir.path(),
        "period_us = 1000\nsteps = 20\n",
        &realtime_section(80),
    );
    let text = read(&toml) + "[scenario]\nname = \"step test\"\nseed = 7\n";
    fs::write(&toml, text).expect("write run file");
    let r = run(dir.path(), &toml, &[], &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    let out = dir.path().join(OUT);
    let html_path = out.join("report.html");
    assert!(
        r.stdout.contains(&format!(
            "run folder {}\nreport {}\n",
            out.display(),
            html_path.display()
        )),
        "{}",
        r.stdout
    );
    assert!(r.stdout.contains("   (us, 20 samples)\n"), "{}", r.stdout);
    let steal = r
        .stdout
        .lines()
        .find(|l| l.starts_with("host steal time during the run: "))
        .unwrap_or_else(|| panic!("no steal line:\n{}", r.stdout));
    assert!(
        steal.ends_with(" ms (/proc/stat counts it in 10 ms ticks)"),
        "{steal}"
    );
    assert!(
        r.stdout.contains("scenario: step test (seed 7)\n"),
        "{}",
        r.stdout
    );
    let html = read(&html_path);
    let host = read(Path::new("/proc/sys/kernel/hostname"));
    let kernel = read(Path::new("/proc/sys/kernel/osrelease"));
    for want in [
        format!("Run file <code>{}</code>", toml.display()),
        format!("on host <code>{}</code>", host.trim()),
        format!("kernel {}", kernel.trim()),
        format!("rt-runner {}", env!("CARGO_PKG_VERSION")),
        " started 20".to_string(),
    ] {
        assert!(html.contains(&want), "{want:?} not in report.html");
    }
}
