//! Multi-rate cycles (issue 14): the rate-transition data semantics in every order, the
//! determinism of preemptive free-run and inline (and of preemptive periodic up to its first
//! late slow result, which a noisy machine may cause), a busy optimizer in both modes, and
//! the threads' policy, priority and CPU read from /proc.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::{
    di, is_root, needs_root, plugins_table, read, report, rt_runner_command, run_in, spawn,
    stat_field, status_value, wait_for_thread, write_file, Capture, JsonExt, TempDir, STAT_POLICY,
    STAT_RT_PRIORITY, UNPRIVILEGED,
};

/// The three orders as the run file spells them, with their calls.
const ORDERS: [(&str, [char; 3]); 3] = [
    ("spec", ['b', 'o', 's']),
    ("io-first", ['s', 'b', 'o']),
    ("gems", ['o', 's', 'b']),
];

/// The tests of this file run one at a time: as root they all run SCHED_FIFO threads on CPU
/// 0, and the busy optimizer's spinning thread would delay the others' slower rates.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// Real-time settings: SCHED_FIFO on CPU 0 as root, none otherwise.
fn realtime() -> String {
    if is_root() {
        "[realtime]\npolicy = \"fifo\"\npriority = 80\ncpu = 0\ncpu_dma_latency = false\n".into()
    } else {
        UNPRIVILEGED.into()
    }
}

/// A run file for the double-integrator plugins.
fn run_file(dir: &Path, name: &str, cycle: &str, rates: &str, env: &str) -> (PathBuf, PathBuf) {
    let out = dir.join(format!("out-{name}"));
    let text = format!(
        "[env]\n{env}\n{}[cycle]\n{cycle}\nsample_time_s = 0.01\n{}[rates]\n{rates}\n[output]\ndir = {}\nplots = false\n",
        plugins_table(&di()),
        realtime(),
        common::toml_str(&out),
    );
    (write_file(dir, &format!("{name}.toml"), &text), out)
}

/// Runs `rt-runner run FILE` and returns its output folder, panicking with its output on a
/// non-zero exit.
fn run(dir: &Path, file: &Path, out: PathBuf) -> PathBuf {
    let r = run_in(dir, &["run".as_ref(), file.as_os_str()], &[]);
    assert_eq!(r.code, Some(0), "{}\n{}", r.stdout, r.stderr);
    out
}

#[test]
fn a_multirate_runs_plots_equal_those_report_draws_from_its_files() {
    // The base rate's timing plots come from the logger's figures in a single-rate run;
    // those also count the slower rates' calls, which timing.csv has not, so a multi-rate run
    // draws them from the file, as `rt-runner report` does.
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-plots");
    let (f, out) = run_file(
        dir.path(),
        "plots",
        "period_us = 0\nsteps = 200",
        "optimizer = 10\nobserver = 2\nmode = \"preemptive\"",
        "",
    );
    let text = std::fs::read_to_string(&f)
        .unwrap()
        .replace("plots = false\n", "");
    std::fs::write(&f, text).unwrap();
    let out = run(dir.path(), &f, out);
    let svgs = ["latency.svg", "timeline.svg", "calls.svg"];
    let drawn: Vec<String> = svgs.iter().map(|n| read(&out.join(n))).collect();
    let r = run_in(dir.path(), &["report".as_ref(), out.as_os_str()], &[]);
    assert_eq!(r.code, Some(0), "{}\n{}", r.stdout, r.stderr);
    for (name, before) in svgs.iter().zip(&drawn) {
        assert!(
            read(&out.join(name)) == *before,
            "{name} differs from the run's"
        );
    }
}

/// The x, y and u columns of `trace.csv`, row by row.
fn trace_rows(out: &Path) -> Vec<[f64; 5]> {
    read(&out.join("trace.csv"))
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').skip(2).map(|f| f.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3], v[4]]
        })
        .collect()
}

/// What the double-integrator plugins (mass 1, kp 2, kd 3, dt 0.01, a pass-through observer,
/// x0 = y0 = (1, 0), u0 = 0) give under Simulink's deterministic rate transition, computed
/// here from the rules, not from the executive: a call at divisor D > 1 runs at
/// ticks k with k mod D = 0 and its result is visible from tick k+D until the next one;
/// divisor 1 is visible at once. Row t: the x visible at the end of tick t, the latest y,
/// and the u the simulation applied at tick t.
fn reference(order: [char; 3], n_opt: usize, n_obs: usize, steps: usize) -> Vec<[f64; 5]> {
    reference_with_kp(order, n_opt, n_obs, steps, (usize::MAX, 2.0))
}

/// [`reference`] with the gain kp changed to `kp.1` for the optimizer calls at ticks from
/// `kp.0` on.
fn reference_with_kp(
    order: [char; 3],
    n_opt: usize,
    n_obs: usize,
    steps: usize,
    kp: (usize, f64),
) -> Vec<[f64; 5]> {
    let (mut pos, mut vel) = (1.0f64, 0.0f64);
    let sim = |pos: &mut f64, vel: &mut f64, u: f64| {
        let a = u / 1.0;
        *pos += *vel * 0.01 + 0.5 * a * 0.01 * 0.01;
        *vel += a * 0.01;
    };
    sim(&mut pos, &mut vel, 0.0); // setup: the plant's first sample with u0
    let mut y = [pos, vel];
    let (mut opt_results, mut obs_results): (Vec<f64>, Vec<[f64; 2]>) = (vec![], vec![]);
    let visible = |results: &[f64], d: usize, t: usize, initial: f64| -> f64 {
        if t >= d {
            results[t / d - 1]
        } else {
            initial
        }
    };
    let x_at = |obs: &[[f64; 2]], t: usize, ran_this_tick: bool| -> [f64; 2] {
        if n_obs == 1 {
            // Visible at once: this tick's if the observer ran already, else the last one.
            match (ran_this_tick, obs.len()) {
                (_, 0) => [1.0, 0.0],
                _ => obs[obs.len() - 1],
            }
        } else if t >= n_obs {
            obs[t / n_obs - 1]
        } else {
            [1.0, 0.0]
        }
    };
    let mut rows = Vec::new();
    for t in 0..steps {
        let mut obs_ran = false;
        let mut u_applied = 0.0;
        for c in order {
            match c {
                's' => {
                    u_applied = visible(&opt_results, n_opt, t, 0.0);
                    sim(&mut pos, &mut vel, u_applied);
                    y = [pos, vel];
                }
                'o' => {
                    if t % n_opt == 0 {
                        let x = x_at(&obs_results, t, obs_ran);
                        let gain = if t >= kp.0 { kp.1 } else { 2.0 };
                        opt_results.push(-(gain * x[0] + 3.0 * x[1]));
                    }
                }
                _ => {
                    if t % n_obs == 0 {
                        obs_results.push(y);
                        obs_ran = true;
                    }
                }
            }
        }
        let x = x_at(&obs_results, t, obs_ran);
        rows.push([x[0], x[1], y[0], y[1], u_applied]);
    }
    rows
}

#[test]
fn slower_rates_follow_the_rate_transition_semantics_in_every_order() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-semantics");
    for (order, calls) in ORDERS {
        for (n_opt, n_obs) in [(10, 1), (10, 3), (4, 6)] {
            let name = format!("{order}-{n_opt}-{n_obs}");
            let (file, out) = run_file(
                dir.path(),
                &name,
                &format!("period_us = 0\nsteps = 120\norder = \"{order}\""),
                &format!("optimizer = {n_opt}\nobserver = {n_obs}\nmode = \"inline\""),
                "",
            );
            let out = run(dir.path(), &file, out);
            let got = trace_rows(&out);
            let want = reference(calls, n_opt, n_obs, 120);
            assert_eq!(got.len(), 120, "{name}");
            for (t, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g, w, "{name}: row {t} (x, y, u)");
            }
            // The zero-order hold is visible: u0 until tick N, then constant per slow period.
            assert!(
                got[..n_opt].iter().all(|r| r[4] == 0.0),
                "{name}: u0 until N"
            );
            assert_ne!(got[n_opt][4], 0.0, "{name}: the first result at tick N");
        }
    }
}

/// The data rows of `GEMSTrace.log`.
fn gems_rows(out: &Path) -> Vec<String> {
    common::data_rows(&read(&out.join("GEMSTrace.log")))
        .into_iter()
        .map(str::to_string)
        .collect()
}

/// The `rates` entry of divisor `d` in the report of `out`.
fn rate(out: &Path, d: u64) -> serde_json::Value {
    let rep = report(out);
    rep.get("rates")
        .and_then(|r| r.as_array())
        .and_then(|r| {
            r.iter()
                .find(|e| e.get("divisor").and_then(|v| v.as_u64()) == Some(d))
        })
        .cloned()
        .unwrap_or_else(|| panic!("no rate {d} in {}", out.display()))
}

/// How many leading base ticks of the run `out` no late slow result can have touched (a
/// periodic preemptive run's; inline and free-run have none): a call of the rate with divisor `d` at slow tick k changes the data from tick
/// k+d on, so the data are those of the rate-transition semantics before the first tick
/// k+d whose call at k has no line with `ready` 1 in `timing_rate<d>.csv` (it missed, or
/// never ran: a skipped period, or a call still running when the run ended). `steps` when
/// every result was in time.
fn ticks_before_first_late_result(out: &Path, divisors: &[u64], steps: u64) -> u64 {
    divisors
        .iter()
        .map(|&d| {
            let path = out.join(format!("timing_rate{d}.csv"));
            let ready: Vec<u64> = csv_column(&path, "tick")
                .into_iter()
                .zip(csv_column(&path, "ready"))
                .filter(|&(_, r)| r == 1)
                .map(|(tick, _)| tick)
                .collect();
            (0..steps)
                .step_by(d as usize)
                .find(|k| !ready.contains(k))
                .map_or(steps, |k| (k + d).min(steps))
        })
        .min()
        .unwrap_or(steps)
}

/// The ticks of the lines of `timing_rate<d>.csv` in `out`, each a `function` call, with
/// one `MEAS.log` line each.
fn logged_slow_ticks(out: &Path, d: u64, function: &str) -> Vec<u64> {
    let lines = rate_calls(out, d);
    let name = out.display();
    assert!(lines.iter().all(|l| l.1 == function), "{name}: {lines:?}");
    let meas = read(&out.join("MEAS.log"));
    let logged = meas.lines().filter(|l| l.contains(function)).count();
    assert_eq!(
        logged,
        lines.len(),
        "{name}: one MEAS.log line per slow call"
    );
    lines.into_iter().map(|l| l.0).collect()
}

#[test]
fn preemptive_free_run_and_inline_runs_give_identical_data_rows() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-determinism");
    for (order, _) in ORDERS {
        let rates = "optimizer = 10\nobserver = 2";
        // The optimizer takes 2 ms a call: in free-run the result is not there 10 fast
        // ticks later unless the base thread waits for it.
        let slow = "EMB_FAULT = \"makeOptStep@%1=spin:2000\"";
        let cycle = |period: u32| format!("period_us = {period}\nsteps = 300\norder = \"{order}\"");
        let go = |name: &str, period: u32, mode: &str| {
            let (f, o) = run_file(
                dir.path(),
                &format!("{order}-{name}"),
                &cycle(period),
                &format!("{rates}\nmode = \"{mode}\""),
                slow,
            );
            run(dir.path(), &f, o)
        };
        let free = go("free", 0, "preemptive");
        let inline = go("inline", 1000, "inline");
        let periodic = go("periodic", 1000, "preemptive");
        let want = gems_rows(&inline);
        assert_eq!(want.len(), 300, "{order}");
        // Free-run: the base thread waits at k+N for each slow result, however late the slow
        // thread is, so no rate misses and the data are the inline run's, row for row.
        assert_eq!(gems_rows(&free), want, "{order}: free-run vs inline");
        for (d, ticks) in [(2, 150), (10, 30)] {
            let e = rate(&free, d);
            assert_eq!(e.member("ticks").count(), ticks, "{order}: rate {d}: {e:#}");
            assert_eq!(
                e.member("deadline_misses").count(),
                0,
                "{order}: rate {d}: {e:#}"
            );
            assert_eq!(
                e.member("skipped_periods").count(),
                0,
                "{order}: rate {d}: {e:#}"
            );
        }
        // Every slow call taken is in its rate's timing file (the one of tick 290, due after
        // the last tick, when it completed before the run's end) and in MEAS.log.
        let t10 = read(&free.join("timing_rate10.csv"));
        assert!(
            t10.starts_with("# rt-runner timing_rate.csv layout 2\ntick,function,"),
            "{t10}"
        );
        let ticks = logged_slow_ticks(&free, 10, "makeOptStep");
        let taken: Vec<u64> = (0..290).step_by(10).collect();
        assert!(
            ticks == taken || ticks == [&taken[..], &[290]].concat(),
            "{order}: {ticks:?}"
        );
        // Periodic: the same data as long as every slow result was ready by its deadline.
        // A late one (a stall of a noisy machine) is held, by design, so the rows from its
        // deadline on may differ; the rows before it may not.
        let same = ticks_before_first_late_result(&periodic, &[2, 10], 300) as usize;
        let p = gems_rows(&periodic);
        assert_eq!(p.len(), 300, "{order}");
        assert_eq!(
            p[..same],
            want[..same],
            "{order}: periodic vs inline, ticks 0 to {same}"
        );
        if same < 300 {
            eprintln!(
                "{order}: periodic rows compared up to tick {same}, a slow result was late then"
            );
        }
        let ticks = logged_slow_ticks(&periodic, 10, "makeOptStep");
        assert!(
            ticks.iter().all(|t| t % 10 == 0) && ticks.windows(2).all(|w| w[0] < w[1]),
            "{order}: {ticks:?}"
        );
    }
}

/// A run of 1000 base periods of 1 ms whose optimizer (divisor 10) busy-spins 3 ms per call.
fn busy_run(dir: &Path, mode: &str) -> PathBuf {
    let (f, o) = run_file(
        dir,
        &format!("busy-{mode}"),
        "period_us = 1000\nsteps = 1000\noverrun = \"skip\"",
        &format!("optimizer = 10\nmode = \"{mode}\""),
        "EMB_FAULT = \"makeOptStep@%1=spin:3000\"",
    );
    run(dir, &f, o)
}

#[test]
fn a_busy_optimizer_delays_only_an_inline_base_rate() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-busy");
    // Inline: the base cycle of every slow tick runs 3 ms, so each slow tick misses.
    let out = busy_run(dir.path(), "inline");
    let rep = report(&out);
    let slow = rate(&out, 10);
    let ticks = slow.member("ticks").count();
    assert_eq!(ticks, 100);
    let misses = rep.member("deadline_misses").count();
    assert!(
        misses >= ticks,
        "inline: {misses} base misses for {ticks} slow ticks"
    );
    println!("inline: {misses} base misses, {ticks} slow ticks");
    if !needs_root() {
        return;
    }
    // Preemptive: the spinning call runs at a lower priority on the same CPU, so the base
    // rate preempts it; both rates' misses stay near zero. Judged against the inline run
    // just before, which saw the same machine: the host's stalls (a 20 ms stall misses 20
    // base periods and two slow ones) add to both, the spin only to inline's.
    let out = busy_run(dir.path(), "preemptive");
    let rep = report(&out);
    let base = rep.member("deadline_misses").count();
    let slow = rate(&out, 10);
    let slow_misses = slow.member("deadline_misses").count();
    println!(
        "preemptive: {base} base misses of 1000, {slow_misses} slow misses of {}",
        slow.member("ticks").count()
    );
    assert!(
        base * 2 < misses,
        "preemptive: {base} base misses of 1000, not under half of inline's {misses}"
    );
    let slow_ticks = slow.member("ticks").count();
    assert!(
        slow_misses * 2 < slow_ticks,
        "preemptive: {slow_misses} slow misses of {slow_ticks}"
    );
    let thread = slow.get("thread").expect("the slow rate's thread");
    assert_eq!(thread.member("name").str(), "rt-rate-10");
}

/// Starts `rt-runner run` on the run file `name` ([`run_file`], no `[env]`) in `dir`, its
/// output in files there.
fn start(dir: &Path, name: &str, cycle: &str, rates: &str) -> common::Running {
    let (f, _) = run_file(dir, name, cycle, rates, "");
    let mut c = rt_runner_command();
    c.current_dir(dir);
    spawn(
        c,
        &["run".as_ref(), f.as_os_str()],
        Capture::Files(dir.to_path_buf()),
    )
}

/// A thread's name, policy, RT priority and allowed CPUs, from /proc.
type ThreadSeen = (String, Option<u64>, Option<u64>, Option<String>);

#[test]
fn the_slow_thread_is_fifo_below_the_base_thread_on_the_same_cpu() {
    if !needs_root() {
        return;
    }
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-proc");
    let mut running = start(
        dir.path(),
        "proc",
        "period_us = 1000\nsteps = 4000",
        "optimizer = 10\nobserver = 5\nmode = \"preemptive\"",
    );
    let pid = running.child.id();
    // Each thread sets its own policy right after it starts: poll until all three have.
    let read_threads = || -> Vec<ThreadSeen> {
        let mut seen: Vec<_> = ["rt-cycle", "rt-rate-5", "rt-rate-10"]
            .iter()
            .filter_map(|name| {
                let tid = wait_for_thread(pid, name, Duration::from_secs(10))?;
                Some((
                    name.to_string(),
                    stat_field(pid, tid, STAT_POLICY),
                    stat_field(pid, tid, STAT_RT_PRIORITY),
                    status_value(
                        &format!("/proc/{pid}/task/{tid}/status"),
                        "Cpus_allowed_list",
                    ),
                ))
            })
            .collect();
        seen.sort();
        seen
    };
    let start = std::time::Instant::now();
    let mut seen = read_threads();
    while seen.iter().any(|s| s.1 != Some(1)) && start.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
        seen = read_threads();
    }
    let status = running.child.wait().expect("the run ends");
    assert!(status.success(), "{status:?}");
    let names: Vec<&str> = seen.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, ["rt-cycle", "rt-rate-10", "rt-rate-5"], "{seen:?}");
    for (name, policy, _, cpus) in &seen {
        assert_eq!(*policy, Some(1), "{name} is not SCHED_FIFO: {seen:?}");
        assert_eq!(
            cpus.as_deref(),
            Some("0"),
            "{name} is not on the base thread's CPU: {seen:?}"
        );
    }
    // Rate-monotonic: base 80, divisor 5 at 79, divisor 10 at 78.
    let prio = |n: &str| seen.iter().find(|s| s.0 == n).and_then(|s| s.2);
    assert_eq!(
        (prio("rt-cycle"), prio("rt-rate-5"), prio("rt-rate-10")),
        (Some(80), Some(79), Some(78)),
        "{seen:?}"
    );
}

#[test]
fn an_event_for_a_slower_optimizer_acts_from_its_next_slow_tick() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-events");
    // kp = 5 from step 13: the optimizer at divisor 10 gets it before its call at tick 20.
    let extra = "\n[optimizer]\nparameters = { kp = 2.0, kd = 3.0 }\n\
                 [[events]]\nstep = 13\noptimizer.parameters = { kp = 5.0 }\n";
    let want = reference_with_kp(['b', 'o', 's'], 10, 1, 100, (20, 5.0));
    for (mode, period) in [("inline", 0), ("preemptive", 1000), ("preemptive", 0)] {
        let name = format!("{mode}-{period}");
        let (file, out) = run_file(
            dir.path(),
            &name,
            &format!("period_us = {period}\nsteps = 100"),
            &format!("optimizer = 10\nmode = \"{mode}\"{extra}"),
            "",
        );
        let out = run(dir.path(), &file, out);
        let got = trace_rows(&out);
        assert_eq!(got.len(), 100, "{name}");
        // A periodic run's rows from a late result's deadline on may differ (see
        // `ticks_before_first_late_result`); inline and free-run have none.
        let same = ticks_before_first_late_result(&out, &[10], 100) as usize;
        for (t, (g, w)) in got.iter().zip(&want).enumerate().take(same) {
            assert_eq!(g, w, "{name}: row {t} (x, y, u)");
        }
        let events = read(&out.join("events.csv"));
        let rows: Vec<&str> = events.lines().skip(1).collect();
        assert_eq!(rows.len(), 1, "{name}: {events}");
        // The row names the step before whose calls the setter ran: tick 20, not 13.
        assert!(rows[0].starts_with("20,0.2,"), "{name}: {events}");
        assert!(rows[0].contains("optimizer.parameters"), "{name}: {events}");
        // The setter's time is in the row of the call it preceded (tick 20) of the rate's
        // timing file, the only row with a time there; the base rate applied no event.
        let timed: Vec<(u64, u64)> = csv_column(&out.join("timing_rate10.csv"), "event_ns")
            .into_iter()
            .zip(csv_column(&out.join("timing_rate10.csv"), "tick"))
            .filter(|&(ns, _)| ns > 0)
            .map(|(ns, tick)| (tick, ns))
            .collect();
        assert_eq!(
            timed.iter().map(|t| t.0).collect::<Vec<_>>(),
            [20],
            "{name}: {timed:?}"
        );
        let base = csv_column(&out.join("timing.csv"), "event_ns");
        assert_eq!(base.len(), 100, "{name}");
        assert!(
            base.iter().all(|&ns| ns == 0),
            "{name}: timing.csv event_ns"
        );
    }
}

#[test]
fn a_slower_rates_event_row_names_the_tick_whose_call_it_preceded() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-event-row");
    // kp = 5 from step 5: the optimizer at divisor 10 gets it before its call at tick 10, and
    // its result (u) changes at step 20.
    let extra = "\n[optimizer]\nparameters = { kp = 2.0, kd = 3.0 }\n\
                 [[events]]\nstep = 5\noptimizer.parameters = { kp = 5.0 }\n";
    let want = reference_with_kp(['b', 'o', 's'], 10, 1, 40, (10, 5.0));
    for (mode, period) in [("inline", 0), ("preemptive", 0)] {
        let name = format!("{mode}-{period}");
        let (file, out) = run_file(
            dir.path(),
            &name,
            &format!("period_us = {period}\nsteps = 40"),
            &format!("optimizer = 10\nmode = \"{mode}\"{extra}"),
            "",
        );
        let out = run(dir.path(), &file, out);
        assert_eq!(trace_rows(&out), want, "{name}: x, y, u");
        assert_eq!(
            read(&out.join("events.csv")),
            "step,t_s,target,names,values\n10,0.1,optimizer.parameters,kp,5.0\n",
            "{name}"
        );
    }
}

#[test]
fn a_failing_event_of_a_slower_rate_stops_the_run_at_its_tick() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-event-fails");
    // The DI optimizer refuses a gain that is not finite (its code 4); at divisor 10 its
    // setter runs before the call of tick 10. No step after tick 10 may run.
    let extra = "\n[optimizer]\nparameters = { kp = 2.0, kd = 3.0 }\n\
                 [[events]]\nstep = 5\noptimizer.parameters = { kp = nan }\n";
    for (mode, period) in [("inline", 0), ("preemptive", 0), ("preemptive", 1000)] {
        let name = format!("{mode}-{period}");
        let (file, out) = run_file(
            dir.path(),
            &name,
            &format!("period_us = {period}\nsteps = 200"),
            &format!("optimizer = 10\nmode = \"{mode}\"{extra}"),
            "",
        );
        let r = run_in(dir.path(), &["run".as_ref(), file.as_os_str()], &[]);
        assert_eq!(r.code, Some(1), "{name}: {}", r.show());
        assert_eq!(
            r.stderr.lines().last(),
            Some("rt-runner: stopped: optimizer setOptParameter returned 4 for event 0 (optimizer.parameters) before step 10"),
            "{name}: {}",
            r.show()
        );
        let rep = report(&out);
        assert_eq!(rep.member("stop_reason").str(), "event", "{name}: {rep:#}");
        assert_eq!(
            rep.member("last_step").count(),
            9,
            "{name}: steps 0-9 are on disk: {rep:#}"
        );
        assert_eq!(trace_rows(&out).len(), 10, "{name}: trace.csv");
        assert_eq!(
            read(&out.join("events.csv")),
            "step,t_s,target,names,values\n",
            "{name}"
        );
    }
}

/// The column `name` of a CSV file whose first line is a `#` layout line, as numbers.
fn csv_column(path: &Path, name: &str) -> Vec<u64> {
    let text = read(path);
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let i = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("{}: no column {name}: {header:?}", path.display()));
    lines
        .map(|l| {
            l.split(',')
                .nth(i)
                .and_then(|v| v.parse().ok())
                .unwrap_or(u64::MAX)
        })
        .collect()
}

/// A preemptive run (optimizer at divisor 10, watchdog at 200 base periods) that `fault`
/// stops abnormally: the process ends with `code` or by `signal`, `report.json` says
/// `stop_reason`, and its `rates` list the base rate and the slower one with the counts the
/// base thread had reached (six slow calls launched: ticks 0 to 50), as after a normal stop;
/// `rt-runner report` prints one summary line per rate from it.
fn abnormal_stop_keeps_the_rates(fault: &str, code: Option<i32>, signal: Option<i32>, stop: &str) {
    common::no_core_dumps();
    let dir = TempDir::new("multirate-abnormal");
    let (f, out) = run_file(
        dir.path(),
        "abnormal",
        "period_us = 1000\nsteps = 2000\nwatchdog_periods = 200",
        "optimizer = 10\nmode = \"preemptive\"",
        &format!("EMB_FAULT = \"{fault}\""),
    );
    let r = run_in(dir.path(), &["run".as_ref(), f.as_os_str()], &[]);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        (r.code, r.status.signal()),
        (code, signal),
        "{fault}: {}",
        r.show()
    );
    let rep = report(&out);
    assert_eq!(rep.member("stop_reason").str(), stop, "{fault}: {rep:#}");
    assert_eq!(
        rep.member("rate_mode").str(),
        "preemptive",
        "{fault}: {rep:#}"
    );
    let rates = rep.member("rates").as_array().cloned().unwrap_or_default();
    let divisors: Vec<u64> = rates.iter().map(|e| e.member("divisor").count()).collect();
    assert_eq!(divisors, [1, 10], "{fault}: {rep:#}");
    let slow = rate(&out, 10);
    assert_eq!(slow.member("period_ns").count(), 10_000_000, "{fault}");
    assert_eq!(slow.member("calls")[0].str(), "makeOptStep", "{fault}");
    assert_eq!(slow.member("ticks").count(), 6, "{fault}: {slow:#}");
    for key in ["deadline_misses", "skipped_periods"] {
        assert!(slow.get(key).is_some_and(|v| v.is_u64()), "{fault}: {key}");
    }
    let thread = slow.get("thread").expect("the slow rate's thread");
    assert_eq!(thread.member("name").str(), "rt-rate-10", "{fault}");
    assert!(thread.member("tid").count() > 0, "{fault}: {thread:#}");
    assert_eq!(
        rate(&out, 1).member("deadline_misses"),
        rep.member("deadline_misses"),
        "{fault}: the base rate's misses are the top level's"
    );
    let again = run_in(dir.path(), &["report".as_ref(), out.as_os_str()], &[]);
    assert_eq!(again.code, Some(0), "{}", again.show());
    assert!(
        again
            .stdout
            .contains("rate 1/10 (10000.0 us) makeOptStep: deadline misses"),
        "{fault}: the summary has no line for the slower rate:\n{}",
        again.stdout
    );
}

#[test]
fn a_watchdog_stop_on_the_slow_thread_keeps_the_rates_in_the_report() {
    let _serial = one_at_a_time();
    // The optimizer's call 5 (tick 50) hangs on its own thread.
    abnormal_stop_keeps_the_rates("makeOptStep@5=hang", Some(1), None, "watchdog");
}

#[test]
fn a_crash_on_either_thread_keeps_the_rates_in_the_report() {
    let _serial = one_at_a_time();
    // The optimizer's call 5 (tick 50) on its own thread; the plant at step 50 (its call 51,
    // after the optimizer's launch at that tick) on the base thread.
    for fault in ["makeOptStep@5=segv", "makeSimStep@51=segv"] {
        abnormal_stop_keeps_the_rates(fault, None, Some(libc::SIGSEGV), "crash");
    }
}

/// The `timing_rate<N>.csv` lines of `out`: (tick, function, start_ns).
fn rate_calls(out: &Path, divisor: u64) -> Vec<(u64, String, u64)> {
    read(&out.join(format!("timing_rate{divisor}.csv")))
        .lines()
        .skip(2)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].to_string(),
                f[2].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn an_optimizer_and_an_observer_at_one_divisor_share_its_thread_in_the_cycles_order() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-shared");
    let rates = "optimizer = 5\nobserver = 5\nmode = \"preemptive\"";
    for (order, calls) in ORDERS {
        // Free-run: the data are those of the rate-transition semantics, and each tick's two
        // calls ran one after the other on the rate's thread, in the cycle's order.
        let name = format!("shared-{order}");
        let cycle = format!("period_us = 0\nsteps = 120\norder = \"{order}\"");
        let (f, o) = run_file(dir.path(), &name, &cycle, rates, "");
        let out = run(dir.path(), &f, o);
        let got = trace_rows(&out);
        let want = reference(calls, 5, 5, 120);
        assert_eq!(got.len(), 120, "{name}");
        for (t, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g, w, "{name}: row {t} (x, y, u)");
        }
        let first = if order == "gems" {
            "makeOptStep"
        } else {
            "makeObsStep"
        };
        // Two calls per slow tick; those of tick 115 are in the file only if they completed
        // before the run's last cycle (their results were due at tick 120).
        let lines = rate_calls(&out, 5);
        assert!((46..=48).contains(&lines.len()), "{name}: {lines:?}");
        for tick in (0..120).step_by(5).take(23) {
            let at: Vec<_> = lines.iter().filter(|l| l.0 == tick).collect();
            assert_eq!(at.len(), 2, "{name}: tick {tick}: {at:?}");
            let (a, b) = if at[0].2 <= at[1].2 {
                (at[0], at[1])
            } else {
                (at[1], at[0])
            };
            assert_eq!(a.1, first, "{name}: tick {tick}: {at:?}");
            assert_ne!(a.1, b.1, "{name}: tick {tick}: {at:?}");
        }
        let e = rate(&out, 5);
        assert_eq!(
            e.member("thread").member("name").str(),
            "rt-rate-5",
            "{name}"
        );
        assert_eq!(e.member("ticks").count(), 48, "{name}: {e:#}");
        assert_eq!(
            report(&out).member("rates").as_array().map(Vec::len),
            Some(2)
        );
    }
    // Periodic: one thread for the rate, named for it; as root, SCHED_FIFO one priority below
    // the base thread, on its CPU.
    let mut running = start(
        dir.path(),
        "shared-proc",
        "period_us = 1000\nsteps = 3000",
        rates,
    );
    let pid = running.child.id();
    let tid = wait_for_thread(pid, "rt-rate-5", Duration::from_secs(10)).expect("rt-rate-5");
    // The base thread starts after the slower rates' threads.
    wait_for_thread(pid, "rt-cycle", Duration::from_secs(10)).expect("rt-cycle");
    let start = std::time::Instant::now();
    while is_root()
        && stat_field(pid, tid, STAT_POLICY) != Some(1)
        && start.elapsed() < Duration::from_secs(3)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    let named: Vec<String> = common::threads(pid)
        .into_iter()
        .map(|t| t.1)
        .filter(|n| n == "rt-cycle" || n.starts_with("rt-rate"))
        .collect();
    let (policy, priority) = (
        stat_field(pid, tid, STAT_POLICY),
        stat_field(pid, tid, STAT_RT_PRIORITY),
    );
    let status = running.child.wait().expect("the run ends");
    assert!(status.success(), "{status:?}");
    let mut sorted = named.clone();
    sorted.sort();
    assert_eq!(sorted, ["rt-cycle", "rt-rate-5"], "{named:?}");
    if is_root() {
        assert_eq!((policy, priority), (Some(1), Some(79)), "rt-rate-5");
    }
}

#[test]
fn a_failing_call_on_a_shared_rate_thread_stops_the_run_naming_it() {
    let _serial = one_at_a_time();
    let dir = TempDir::new("multirate-shared-fails");
    // The observer's call 2 (tick 10) returns 7 on the thread it shares with the optimizer.
    // In io-first order the base thread takes the optimizer's result first, the call the
    // thread never ran once it ended: the run must stop, naming the observer, in free-run too.
    for (order, _) in ORDERS {
        for period in [0, 1000] {
            let name = format!("fails-{order}-{period}");
            let (f, out) = run_file(
                dir.path(),
                &name,
                &format!("period_us = {period}\nsteps = 200\norder = \"{order}\""),
                "optimizer = 5\nobserver = 5\nmode = \"preemptive\"",
                "EMB_FAULT = \"makeObsStep@2=rc:7\"",
            );
            let mut c = rt_runner_command();
            c.current_dir(dir.path());
            let r = spawn(c, &["run".as_ref(), f.as_os_str()], Capture::Pipes)
                .finish(Duration::from_secs(30));
            assert_eq!(r.code, Some(1), "{name}: {}", r.show());
            let rep = report(&out);
            assert_eq!(rep.member("stop_reason").str(), "error", "{name}: {rep:#}");
            let detail = rep.member("stop_detail").str();
            assert!(
                detail.contains("makeObsStep") && detail.contains("7"),
                "{name}: {detail}"
            );
        }
    }
}
