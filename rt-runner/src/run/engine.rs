//! Runs a prepared [`Supervisor`]: memory locking, the RT thread (pinned, SCHED_FIFO, async
//! signals blocked, stack prefaulted), the logger thread on another CPU, and the main thread
//! waiting for SIGINT/SIGTERM to stop the run at a cycle boundary.

use std::fs::File;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use nix::sys::signal::Signal;
use rt_core::cycle::{self, CycleScratch, LoopConfig, RunSummary, Status, StopReason};
use rt_core::os::{self, Policy};
use rt_core::rates::{self, Lane, MultiRate, Rates, SlowPlugin, SlowThread};
use rt_core::ring::{Call, Ring, SlotLayout, RING_CAPACITY};
use rt_core::supervisor::Supervisor;

use crate::logs::logger::{self, Logger};
use crate::logs::rt_drift;
use crate::run::host::{self, Host};
// The report's types this engine fills in, by their old paths too.
pub use crate::report::model::{
    banner, failure_lines, FailureKind, RateOutcome, RtFailure, RtReport, SelfSignal, ThreadReport,
};

/// The real-time settings of a run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSettings {
    /// Scheduling policy of the RT thread.
    pub policy: Policy,
    /// Its priority (1-99 for fifo and rr).
    pub priority: i32,
    /// The CPU to pin it to; `None` leaves it unpinned.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` before the cycle starts.
    pub lock_memory: bool,
    /// Make a failure to get the policy or the memory lock an error instead of a warning.
    pub require_rt: bool,
    /// Hold `/dev/cpu_dma_latency` at 0 during the run.
    pub hold_dma_latency: bool,
    /// The rates: in `preemptive` mode each slower one gets a thread of its own, on the same
    /// CPU, one priority below the next faster rate.
    pub rates: Rates,
}

impl RtSettings {
    /// No RT at all: GEMS's free-running mode.
    pub fn none() -> Self {
        RtSettings {
            policy: Policy::Other,
            priority: 0,
            cpu: None,
            lock_memory: false,
            require_rt: false,
            hold_dma_latency: false,
            rates: Rates::default(),
        }
    }

    /// The settings of the thread of the slower rate with `divisor`: the same policy and CPU,
    /// the priority lowered by the rate's place below the base rate.
    fn for_slow(&self, divisor: u64) -> RtSettings {
        RtSettings {
            priority: if self.policy == Policy::Other {
                0
            } else {
                (self.priority - self.rates.priority_below_base_of(divisor)).max(1)
            },
            ..self.clone()
        }
    }
}

/// Why the run could not start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EngineError(pub String);

impl std::fmt::Display for EngineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The result of a run.
#[derive(Debug)]
pub struct Outcome {
    /// The loop's totals.
    pub summary: RunSummary,
    /// What RT settings were in effect.
    pub rt: RtReport,
    /// The signal that stopped the run, if any.
    pub signal: Option<Signal>,
    /// Set when that signal came from this process itself: plugin code sent it.
    pub self_signal: Option<SelfSignal>,
    /// The controls the plant last accepted (a successful `makeSimStep`), for a safe stop.
    pub u_applied: Vec<f64>,
    /// The slower rates, if the run has any.
    pub rates: Vec<RateOutcome>,
}

/// Why a run ended without the RT thread returning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Abnormal {
    /// A fault signal on the RT thread (the flight recorder re-raises it afterwards).
    Crash {
        /// The signal number.
        signal: i32,
    },
    /// A plugin call made no progress for longer than the watchdog allows.
    Watchdog {
        /// How long the call had been running.
        stuck_ns: u64,
    },
    /// A second SIGINT/SIGTERM arrived before the run reached a cycle boundary.
    Forced,
    /// A plugin called `exit(status)` on the RT thread (the exit handler prints the last line
    /// and ends the process with status 1).
    PluginExit {
        /// The status the plugin passed to `exit`.
        status: i32,
    },
}

impl Abnormal {
    /// Whether the flight recorder prints the last line itself (a crash, a plugin's exit).
    pub fn prints_own_line(self) -> bool {
        matches!(self, Abnormal::Crash { .. } | Abnormal::PluginExit { .. })
    }
}

/// Sets the flag when dropped.
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

/// The callback of [`Emergency`]: the logger, what happened, the call in flight and its
/// step, and the slower rates as far as they got.
pub type AbnormalFn<'a> = dyn Fn(&mut Logger, Abnormal, Option<(rt_core::ring::PluginFn, u64)>, &[RateOutcome])
    + Sync
    + 'a;

/// What to do when the RT thread crashes or hangs: `on_abnormal` runs on the logger thread
/// after everything the RT thread published is written, with the call in flight and the
/// slower rates' counts and threads (from [`Status::rate_totals`]); it should
/// write the trailer, flush, and write the report. After a crash the fault handler then
/// prints its last line and re-raises the signal; after a watchdog stop the process exits
/// with status 1.
pub struct Emergency<'a> {
    /// Stop the run when one plugin call runs longer than this (None = no watchdog).
    pub watchdog_ns: Option<u64>,
    /// Called on the logger thread; see above.
    pub on_abnormal: &'a AbnormalFn<'a>,
}

impl std::fmt::Debug for Emergency<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emergency")
            .field("watchdog_ns", &self.watchdog_ns)
            .finish()
    }
}

/// The signals that stop a run at a cycle boundary (a second one abandons a run stuck inside
/// a plugin call).
pub const STOP_SIGNALS: [Signal; 3] = [Signal::SIGINT, Signal::SIGTERM, Signal::SIGHUP];

/// What the scenario and a host add to the cycle: measurement noise, the event table, and
/// the control socket's stop request.
#[derive(Debug, Default)]
pub struct ScenarioInput {
    /// Noise added to the measurements.
    pub noise: Option<cycle::Noise>,
    /// Parameter changes between cycles.
    pub events: rt_core::events::Events,
    /// Raised by the control socket's `stop`: the run stops as after SIGINT.
    pub stop_request: Option<Arc<AtomicBool>>,
    /// The host's parameter changes (`[tune]` with `--control`).
    pub host: Option<rt_core::host_changes::HostChanges>,
}

/// Runs the loop on an RT thread and the logger on another, until a stop condition.
#[allow(clippy::too_many_arguments)] // each argument is a separate piece of the run's setup
pub fn execute(
    sup: &mut Supervisor,
    cfg: &LoopConfig,
    rt: &RtSettings,
    logger: &mut Logger,
    status: &Status,
    live: logger::LiveTo,
    emergency: &Emergency<'_>,
    scenario: ScenarioInput,
) -> Result<Outcome, EngineError> {
    let mut report = RtReport {
        policy: Policy::Other.name().into(),
        priority: 0,
        ..RtReport::default()
    };
    // Asynchronous signals go to the main thread only: block them before spawning, so that
    // both threads inherit the mask, and wait for them below.
    os::block_signals(&os::ASYNC_SIGNALS)
        .map_err(|e| EngineError(format!("cannot block signals: {e}")))?;

    let c = sup.counts;
    let layout = SlotLayout {
        nx: c.states,
        ny: c.outputs,
        nu: c.inputs,
        np: c.parameters,
        details_horizon: cfg.details_horizon,
    };
    // A run of N steps never holds more than N records: fewer slots then (a campaign's
    // 500-step crane run allocates and zeroes 0.3 MB of slots instead of 10 MB).
    let slots = cfg.steps.map_or(RING_CAPACITY - 1, |steps| {
        usize::try_from(steps).map_or(RING_CAPACITY - 1, |n| n.saturating_add(1))
    });
    let mut ring = Ring::new(layout, slots);
    let mut scratch = CycleScratch::new(sup, cfg.details_horizon);
    scratch.noise = scenario.noise;
    scratch.events = scenario.events;
    scratch.host = scenario.host;
    let stop_request = scenario.stop_request;
    // A host's stop is a SIGINT that no process sent.
    let host_stop = || {
        stop_request
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Acquire))
    };
    // The slower rates: their state on the base thread, and in preemptive mode their threads.
    let slow_threads = if rt.rates.is_multi() {
        // The events aimed at a slower plugin go to its rate (set scratch.events before).
        let (m, threads) = MultiRate::new(rt.rates, sup.counts, &mut scratch.events);
        scratch.rates = Some(m);
        threads
    } else {
        Vec::new()
    };
    // One thread per slower divisor; the calls at the same divisor share it.
    let lanes: Vec<Arc<Lane>> = slow_threads.iter().map(|t| t.lane.clone()).collect();
    // What each slower rate's thread got (set by the thread before its first call), for the
    // report however the run ends.
    let thread_reports: Vec<OnceLock<ThreadReport>> =
        lanes.iter().map(|_| OnceLock::new()).collect();
    let away: Vec<Call> = lanes.iter().flat_map(|l| l.calls()).collect();
    // Every RT thread's status: the base rate's first, then each slower rate's thread.
    let watched: Vec<&Status> = std::iter::once(status)
        .chain(lanes.iter().map(|l| &l.status))
        .collect();
    // The index in `watched` of the thread the watchdog abandoned.
    let culprit = AtomicUsize::new(0);

    let system = Host::system();
    // What the main thread asks for; the RT thread adds its own (policy, pinning).
    let mut failures = Vec::new();
    if rt.lock_memory {
        os::raise_memlock_limit();
        match os::lock_memory() {
            Ok(()) => report.memory_locked = true,
            Err(e) => failures.push(RtFailure::new(
                FailureKind::Memory,
                host::memory_refused(&system, &e),
            )),
        }
    }
    let _dma = if rt.hold_dma_latency {
        match hold_dma_latency() {
            Ok(f) => {
                report.dma_latency_held = true;
                Some(f)
            }
            Err(e) => {
                failures.push(RtFailure::new(
                    FailureKind::CpuDmaLatency,
                    host::dma_latency_refused(&e),
                ));
                None
            }
        }
    } else {
        None
    };
    report.throttling = host::throttling(&system);
    if let Some(t) = report.throttling {
        logger.stats.busy.set_window(t.period_ns());
    }
    let logger_cpu = rt
        .cpu
        .and_then(|rtc| os::allowed_cpus().into_iter().find(|&c| c != rtc));
    report.logger_cpu = logger_cpu;

    let live = logger::Live {
        to: live,
        total: cfg
            .steps
            .or_else(|| cfg.duration_ns.and_then(|d| d.checked_div(cfg.period_ns))),
    };
    let rt_done = AtomicBool::new(false);
    let abandon = AtomicBool::new(false);
    let forced = AtomicBool::new(false);
    os::crash::install(status);
    let (mut rt_end, mut log_end) = ring.split();
    let mut signal = None;
    let mut self_signal = None;
    // The RT thread's own failures, sent once it is prepared and before its first cycle.
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel::<Vec<RtFailure>>(1);
    let main_failures = &failures;
    let expected = rt_drift::Expected::default();
    let mut drift = rt_drift::Watch::new(&expected);
    let memory_locked = report.memory_locked;

    let (mut parts, opt_away, obs_away) = sup.split(&away);
    let (rt_result, slow_results) = std::thread::scope(|s| {
        let logger_thread = std::thread::Builder::new()
            .name("logger".into())
            .spawn_scoped(s, || {
                if let Some(cpu) = logger_cpu {
                    let _ = os::pin_current_thread(cpu);
                }
                let end = logger::drain(
                    logger,
                    &mut log_end,
                    status,
                    &rt_done,
                    &abandon,
                    &live,
                    &mut drift,
                );
                logger.write_unlogged_events(status.events_applied.load(Ordering::Acquire));
                if end == logger::DrainEnd::Abnormal {
                    // The thread that crashed, called exit() or was stuck.
                    let who = os::crash::fault_tid()
                        .and_then(|tid| {
                            watched
                                .iter()
                                .find(|w| w.rt_tid.load(Ordering::Relaxed) == i64::from(tid))
                        })
                        .copied()
                        .unwrap_or(watched[culprit.load(Ordering::Acquire).min(watched.len() - 1)]);
                    let kind = match os::crash::signal() {
                        Some(signal) => Abnormal::Crash { signal },
                        None if os::crash::plugin_exit_status().is_some() => Abnormal::PluginExit {
                            status: os::crash::plugin_exit_status().unwrap_or(0),
                        },
                        None if forced.load(Ordering::Acquire) => Abnormal::Forced,
                        None => Abnormal::Watchdog {
                            stuck_ns: os::monotonic_ns()
                                .saturating_sub(who.in_flight_since_ns.load(Ordering::Relaxed)),
                        },
                    };
                    let rates = rate_outcomes(&rt.rates, status, &lanes, &thread_reports);
                    (emergency.on_abnormal)(logger, kind, who.in_flight(), &rates);
                    os::crash::mark_flushed();
                }
            })
            .expect("spawn logger thread");
        let (slow_ready_tx, slow_ready_rx) = std::sync::mpsc::channel::<()>();
        let (mut opt_away, mut obs_away) = (opt_away, obs_away);
        let mut slow_handles = Vec::new();
        for (slot, t) in slow_threads.into_iter().enumerate() {
            let Some(plugins) = t.plugins(&mut opt_away, &mut obs_away) else {
                continue;
            };
            let settings = rt.for_slow(t.lane.divisor());
            let ready = slow_ready_tx.clone();
            let name = format!("rt-rate-{}", t.lane.divisor());
            let got = &thread_reports[slot];
            let handle = std::thread::Builder::new()
                .name(name.clone())
                .stack_size(16 << 20)
                .spawn_scoped(s, move || {
                    slow_thread(t, slot, plugins, &settings, (name, got), cfg, ready)
                })
                .expect("spawn a slower rate's thread");
            slow_handles.push(handle);
        }
        drop(slow_ready_tx);
        let rt_thread = std::thread::Builder::new()
            .name("rt-cycle".into())
            .stack_size(16 << 20)
            .spawn_scoped(s, || {
                // Tells the logger the RT thread is done however it ends, a panic included.
                let _done = SetOnDrop(&rt_done);
                // Owned here, so that an early return hangs up the channel.
                let ready_tx = ready_tx;
                os::crash::arm_current_thread();
                let mut rep = prepare_rt_thread(rt);
                if rt.require_rt {
                    let mut all: Vec<RtFailure> =
                        main_failures.iter().chain(&rep.failures).cloned().collect();
                    all.sort_by_key(|f| f.kind);
                    if let Some(b) = banner(&all) {
                        return Err(EngineError(format!(
                            "--require-rt: {b}\n{}",
                            failure_lines(&all).trim_end()
                        )));
                    }
                }
                // The slower rates' threads are prepared before the first cycle.
                let slow_ready_rx = slow_ready_rx;
                while slow_ready_rx.recv().is_ok() {}
                expected.publish(&rep.policy, rep.priority, memory_locked);
                let _ = ready_tx.send(rep.failures.clone());
                let start = thread_switches();
                let stop_slow = StopOnDrop(&lanes);
                let summary = cycle::run_parts(&mut parts, &mut scratch, cfg, &mut rt_end, status);
                drop(stop_slow);
                rep.pending_signals = os::thread_pending_signals();
                let end = thread_switches();
                if let (Some(a), Some(b)) = (start, end) {
                    rep.voluntary_switches = Some(b.0.saturating_sub(a.0));
                    rep.involuntary_switches = Some(b.1.saturating_sub(a.1));
                }
                Ok((summary, rep))
            })
            .expect("spawn RT thread");
        let abandon_now = |logger_thread: std::thread::ScopedJoinHandle<'_, ()>| -> ! {
            // The RT thread is stuck inside a plugin: it cannot be stopped, only abandoned.
            // The logger writes what completed; then the process ends without running exit
            // handlers while plugin code is still on the RT thread.
            abandon.store(true, Ordering::Release);
            let _ = logger_thread.join();
            os::exit_now(1)
        };
        // Until the RT thread is prepared (a stop signal stays pending meanwhile); it hangs
        // up without sending when it fails.
        if let Ok(rt_failures) = ready_rx.recv() {
            let all: Vec<RtFailure> = main_failures.iter().chain(&rt_failures).cloned().collect();
            if let Some(line) = start_warning(&all) {
                crate::shell::console::warning(&line);
            }
        }
        // A stop signal ends the wait at once; the end of the run is seen at the next poll.
        // A free-run (a campaign's runs last tens of ms) polls every millisecond, so that
        // the process does not idle up to 50 ms after its last step.
        let poll = Duration::from_millis(if cfg.period_ns == 0 { 1 } else { 50 });
        let all_finished = |rt: &std::thread::ScopedJoinHandle<'_, _>| {
            rt.is_finished() && slow_handles.iter().all(|h| h.is_finished())
        };
        while !all_finished(&rt_thread) {
            if let Some(rx) = os::wait_for_signal(&STOP_SIGNALS, poll) {
                if signal.is_some() && !rt_thread.is_finished() {
                    // A second stop signal: the run did not reach a cycle boundary.
                    forced.store(true, Ordering::Release);
                    abandon_now(logger_thread);
                }
                if signal.is_none() && rx.from_this_process() {
                    // No thread of the executive signals its own process: plugin code did.
                    let in_flight = status.in_flight();
                    self_signal = Some(SelfSignal {
                        call: in_flight.or_else(|| status.in_flight_or_last()),
                        in_flight: in_flight.is_some(),
                    });
                }
                signal.get_or_insert(rx.signal);
                status.stop.store(true, Ordering::Relaxed);
            }
            if signal.is_none() && host_stop() {
                signal = Some(Signal::SIGINT);
                status.stop.store(true, Ordering::Relaxed);
            }
            if let Some(limit) = emergency.watchdog_ns {
                // Every RT thread, in base periods: the base rate's and each slower rate's.
                let stuck = watched.iter().position(|w| {
                    let since = w.in_flight_since_ns.load(Ordering::Acquire);
                    w.in_flight().is_some()
                        && os::monotonic_ns().saturating_sub(since) > limit
                        && w.in_flight_since_ns.load(Ordering::Acquire) == since
                });
                // A crash being written out is the fault handler's to report.
                if let (Some(i), false) = (stuck, os::crash::abnormal()) {
                    culprit.store(i, Ordering::Release);
                    abandon_now(logger_thread);
                }
            }
        }
        if signal.is_none() && host_stop() {
            signal = Some(Signal::SIGINT);
        }
        let r = rt_thread
            .join()
            .map_err(|_| {
                EngineError("the RT thread panicked; the logs hold every completed step".into())
            })
            .and_then(|r| r);
        let slow: Vec<Option<StopReason>> = slow_handles
            .into_iter()
            .map(|h| h.join().ok().flatten())
            .collect();
        if logger_thread.join().is_err() {
            return (Err(EngineError("the logger thread panicked".into())), slow);
        }
        (r, slow)
    });
    os::crash::disarm();
    let (mut summary, rt_rep) = rt_result?;
    let rates = rate_outcomes(&rt.rates, status, &lanes, &thread_reports);
    if let Some(call) = scratch.rates.as_ref().and_then(MultiRate::failed) {
        // A call failed on a slower rate's thread: the thread's own words for the stop.
        let i = lanes.iter().position(|l| l.calls().any(|c| c == call));
        if let Some(reason) = i.and_then(|i| slow_results.get(i)).and_then(|r| *r) {
            summary.stop = reason;
        }
    }
    report.policy = rt_rep.policy;
    report.priority = rt_rep.priority;
    report.cpu = rt_rep.cpu;
    report.active = rt_rep.active;
    failures.extend(rt_rep.failures);
    failures.sort_by_key(|f| f.kind);
    report
        .warnings
        .extend(failures.iter().map(|f| f.what.clone()));
    report.failures = failures;
    report.max_busy_ns = logger.stats.busy.max_ns();
    if let Some(t) = report.throttling {
        report.throttling_mattered = report.active
            && rt.policy != Policy::Other
            && t.is_on()
            && report.max_busy_ns >= t.runtime_ns();
        if report.throttling_mattered {
            let msg = format!(
                    "RT throttling: the RT thread was busy {:.3} s within one {:.3} s period, and RT threads get {} us of every {} us ({}): the kernel may have stopped it for up to {:.3} s; `sysctl kernel.sched_rt_runtime_us=-1` turns throttling off",
                    report.max_busy_ns as f64 / 1e9,
                    t.period_ns() as f64 / 1e9,
                    t.sched_rt_runtime_us,
                    t.sched_rt_period_us,
                    system.show(host::RT_RUNTIME_FILE),
                    t.period_ns().saturating_sub(t.runtime_ns()) as f64 / 1e9,
            );
            warn(&mut report, msg);
        }
    }
    report.rt_tid = status.rt_tid.load(Ordering::Relaxed);
    report.voluntary_switches = rt_rep.voluntary_switches;
    report.involuntary_switches = rt_rep.involuntary_switches;
    report.pending_signals = rt_rep.pending_signals;
    report.changed = drift.changes();
    Ok(Outcome {
        summary,
        rt: report,
        signal,
        self_signal,
        u_applied: scratch.u_applied.clone(),
        rates,
    })
}

/// Tells the slower rates' threads to end when dropped (however the base loop ends).
struct StopOnDrop<'a>(&'a [Arc<Lane>]);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        for l in self.0 {
            l.request_stop();
        }
    }
}

/// The body of a slower rate's thread: marks it for the flight recorder, pins it and sets
/// its policy like the base thread (one priority lower per rate), puts what it got into
/// `report` (with its `name`), says it is ready, then runs [`rates::run_slow`] until the base
/// thread is done.
fn slow_thread(
    t: SlowThread,
    slot: usize,
    mut plugins: Vec<SlowPlugin<'_>>,
    settings: &RtSettings,
    (name, report): (String, &OnceLock<ThreadReport>),
    cfg: &LoopConfig,
    ready: std::sync::mpsc::Sender<()>,
) -> Option<StopReason> {
    let SlowThread { lane, mut calls } = t;
    os::crash::arm_slow_thread(slot, &lane.status);
    let rep = prepare_rt_thread(settings);
    let _ = report.set(ThreadReport {
        name,
        tid: i64::from(os::gettid()),
        policy: rep.policy,
        priority: rep.priority,
        cpu: rep.cpu,
    });
    let _ = ready.send(());
    drop(ready);
    rates::run_slow(&mut plugins, &mut calls, &lane, cfg)
}

/// The slower rates of a run, however it ended: their counts as the base thread last
/// published them ([`Status::rate_totals`]), and the thread each ran on (`threads`, by the
/// place of its lane in `lanes`).
fn rate_outcomes(
    rates: &Rates,
    status: &Status,
    lanes: &[Arc<Lane>],
    threads: &[OnceLock<ThreadReport>],
) -> Vec<RateOutcome> {
    rates
        .slow_calls()
        .map(|call| RateOutcome {
            call,
            divisor: rates.divisor(call),
            totals: status.rate_totals[call as usize].load(),
            thread: lanes
                .iter()
                .position(|l| l.calls().any(|c| c == call))
                .and_then(|i| threads.get(i))
                .and_then(OnceLock::get)
                .cloned(),
        })
        .collect()
}

/// Prints a warning once, when it happens, and keeps it for the report.
fn warn(report: &mut RtReport, msg: String) {
    crate::shell::console::warning(&msg);
    report.warnings.push(msg);
}

/// The one stderr line when the run starts without what it asked for: the banner, or the
/// one failure that does not make the run non-real-time. The summary lists the fixes.
fn start_warning(failures: &[RtFailure]) -> Option<String> {
    match banner(failures) {
        Some(b) => Some(format!(
            "{b} (the summary and report.json list each failure with its fix)"
        )),
        None => failures
            .first()
            .map(|f| format!("{} (the summary has the fix)", f.what)),
    }
}

/// Pins, sets the policy and prefaults the stack on the RT thread itself. What fails is
/// kept in `failures`, for the main thread to print: the RT thread never prints.
fn prepare_rt_thread(rt: &RtSettings) -> RtReport {
    let mut rep = RtReport {
        policy: Policy::Other.name().into(),
        ..RtReport::default()
    };
    if let Some(cpu) = rt.cpu {
        let allowed = os::allowed_cpus();
        match os::pin_current_thread(cpu) {
            Ok(()) => rep.cpu = Some(cpu),
            Err(e) => rep.failures.push(RtFailure::new(
                FailureKind::Cpu,
                host::pin_refused(cpu, &allowed, &e),
            )),
        }
    }
    if rt.policy != Policy::Other {
        match os::set_current_thread_policy(rt.policy, rt.priority) {
            Ok(()) => {
                rep.policy = rt.policy.name().into();
                rep.priority = rt.priority;
                rep.active = true;
            }
            Err(e) => rep.failures.push(RtFailure::new(
                FailureKind::Policy,
                host::policy_refused(
                    &Host::system(),
                    &rt.policy.name().to_uppercase(),
                    rt.priority,
                    &e,
                ),
            )),
        }
    } else {
        rep.active = true;
    }
    os::prefault_stack(512 << 10);
    rep
}

/// Opens `/dev/cpu_dma_latency` and writes 0, as cyclictest does; the kernel keeps the
/// request while the file stays open.
fn hold_dma_latency() -> std::io::Result<File> {
    let mut f = File::options().write(true).open("/dev/cpu_dma_latency")?;
    f.write_all(&0i32.to_ne_bytes())?;
    Ok(f)
}

/// Voluntary and involuntary context switches of the calling thread.
fn thread_switches() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/thread-self/status").ok()?;
    let get = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().parse().ok())
    };
    Some((
        get("voluntary_ctxt_switches:")?,
        get("nonvoluntary_ctxt_switches:")?,
    ))
}
