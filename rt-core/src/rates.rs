//! Multi-rate cycles: an optimizer or an observer that runs every N base periods.
//!
//! Data moves between the rates as through Simulink's rate-transition block in its
//! deterministic mode, the same in both [`RateMode`]s. For a slower call with divisor N:
//! - at each slow tick k (k mod N = 0) it gets the inputs the base cycle holds at its place
//!   in the order (the optimizer: the latest x, and as `uprev` the controls applied at tick
//!   k; the observer: the applied controls, the measurement and its own last result);
//! - its result becomes visible from tick k+N on (the controls the simulation applies at
//!   k+N, the x the optimizer sees at k+N), swapped in just before the first call of tick
//!   k+N that reads it; until then the base rate holds the previous result (zero-order
//!   hold), and the initial one (`getInitialInputs`, `getInitialState`) until tick N.
//!
//! [`RateMode::Inline`] runs the slow call inside the base cycle at its tick.
//! [`RateMode::Preemptive`] runs it on a thread of its own at a lower priority on the same
//! CPU ([`run_slow`]): one thread per slower divisor, so that an optimizer and an observer
//! at the same divisor share one ([`Lane`]) and run in the order the base cycle launched
//! them. The two threads hand each call's data over through a [`Handover`]:
//! preallocated buffers of atomics (one set per direction besides each thread's own working
//! copy), whose ownership passes with a release store and an acquire load of a sequence
//! number. No lock in either direction; the base thread never waits for the slow one, except
//! in free-run, where it waits for the result at tick k+N so that free-run data equal
//! periodic data.
//!
//! A slow result that is not ready by the release of tick k+N is a deadline miss of that
//! rate: the base rate holds the old result, and the late result is applied at the next slow
//! tick. A slow tick at which the previous call still runs launches nothing: a skipped
//! period of that rate.
//!
//! Scenario events aimed at a slower plugin are applied by its rate, before the call of the
//! first slow tick launched at or after their step; the record of that call carries them,
//! with its tick. A setter that fails stops the run at that tick, before the steps after it:
//! in [`RateMode::Preemptive`] the base thread waits at a tick with events due until the
//! slow thread has run their setters (not the call).

use std::sync::atomic::{
    AtomicBool, AtomicI32, AtomicU32, AtomicU64,
    Ordering::{Acquire, Relaxed, Release},
};
use std::sync::Arc;

use crate::events::Events;
use crate::guard::{self, Guarded, InputShadow, Violation};
use crate::os;
use crate::plugin::{ModelCounts, Observer, Optimizer};
use crate::ring::{flags, slow_flags, Call, CycleRecord, SlowRecord};
use crate::settings::{LoopConfig, NanPolicy, Overrun};
use crate::status::{Status, StopReason};
use crate::supervisor::{args, Buffers};

pub use crate::events::SlowPlugin;
pub use crate::status::{RateCounters, RateTotals};

/// How a slower rate runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateMode {
    /// On its own SCHED_FIFO thread, at a lower priority on the same CPU.
    Preemptive,
    /// Inside the base cycle, at its tick.
    Inline,
}

impl RateMode {
    /// The run-file name: `preemptive`, `inline`.
    pub fn name(self) -> &'static str {
        match self {
            RateMode::Preemptive => "preemptive",
            RateMode::Inline => "inline",
        }
    }
}

/// The rates of a run: the divisor of the optimizer and of the observer (1 = every base
/// period) and the mode. The simulation always runs at the base rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rates {
    /// `makeOptStep` every this many base periods.
    pub optimizer: u32,
    /// `makeObsStep` every this many base periods.
    pub observer: u32,
    /// How the slower rates run.
    pub mode: RateMode,
}

impl Default for Rates {
    fn default() -> Self {
        Rates {
            optimizer: 1,
            observer: 1,
            mode: RateMode::Preemptive,
        }
    }
}

impl Rates {
    /// The divisor of `call` (the simulation's is 1).
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn divisor(&self, call: Call) -> u64 {
        u64::from(match call {
            Call::Opt => self.optimizer,
            Call::Obs => self.observer,
            Call::Sim => 1,
        })
        .max(1)
    }

    /// Whether any call runs slower than the base rate.
    pub fn is_multi(&self) -> bool {
        self.optimizer > 1 || self.observer > 1
    }

    /// The calls slower than the base rate: the observer, then the optimizer.
    pub fn slow_calls(&self) -> impl Iterator<Item = Call> + '_ {
        [Call::Obs, Call::Opt]
            .into_iter()
            .filter(|&c| self.divisor(c) > 1)
    }

    /// The distinct divisors of the slower rates, fastest first.
    pub fn slower_divisors(&self) -> Vec<u64> {
        let mut d: Vec<u64> = self.slow_calls().map(|c| self.divisor(c)).collect();
        d.sort_unstable();
        d.dedup();
        d
    }

    /// How far below the base priority `call`'s thread runs (rate-monotonic: 1 for the
    /// fastest slower rate, 2 for the next); 0 for a call at the base rate.
    pub fn priority_below_base(&self, call: Call) -> i32 {
        self.priority_below_base_of(self.divisor(call))
    }

    /// How far below the base priority the thread of the slower rate with `divisor` runs (the
    /// calls at one divisor share a thread and its priority); 0 for the base rate.
    pub fn priority_below_base_of(&self, divisor: u64) -> i32 {
        self.slower_divisors()
            .iter()
            .position(|&x| x == divisor)
            .map_or(0, |i| i as i32 + 1)
    }
}

/// The working vectors of one slow call, allocated once from the counts, each with its
/// guard zone: the inputs (the optimizer: `xcur`, `uprev`; the observer: `ucur`, `ycur`,
/// `xprev`) and the output.
#[derive(Debug)]
pub struct SlowWork {
    call: Call,
    inputs: [Guarded; 3],
    output: Guarded,
    shadow: InputShadow,
}

impl SlowWork {
    /// The vectors of `call` (`Opt` or `Obs`) from the counts.
    pub fn new(call: Call, c: ModelCounts) -> Self {
        let (lens, out) = match call {
            Call::Obs => ([c.inputs, c.outputs, c.states], c.states),
            _ => ([c.states, c.inputs, 0], c.inputs),
        };
        SlowWork {
            call,
            inputs: lens.map(Guarded::zeros),
            output: Guarded::zeros(out),
            shadow: InputShadow::new(lens.iter().sum()),
        }
    }

    /// Copies the call's inputs out of the base cycle's vectors.
    ///
    /// # Real-time
    /// Slice copies; no allocation, lock or I/O.
    #[inline]
    fn take_inputs(&mut self, b: &Buffers) {
        match self.call {
            Call::Obs => {
                self.inputs[0].copy_from_slice(&b.u);
                self.inputs[1].copy_from_slice(&b.y);
                // The slow observer's own last result, visible since this tick.
                self.inputs[2].copy_from_slice(&b.x);
            }
            _ => {
                self.inputs[0].copy_from_slice(&b.x);
                self.inputs[1].copy_from_slice(&b.u);
            }
        }
    }

    /// The base cycle's vector that the result goes to.
    ///
    /// # Real-time
    /// Field access only.
    #[inline]
    fn target(call: Call, b: &mut Buffers) -> &mut Guarded {
        match call {
            Call::Obs => &mut b.x,
            _ => &mut b.u,
        }
    }
}

/// The timing of one slow call.
#[derive(Debug, Clone, Copy, Default)]
struct Timed {
    start_ns: u64,
    call_ns: u64,
    cpu_ns: u64,
    end_ns: u64,
    nan: bool,
}

/// Runs one slow call on `w`'s vectors, timing it, checking the guard zones and the const
/// inputs, its code and NaN/Inf, with the call in flight in `status`.
///
/// # Real-time
/// One plugin call, two vDSO clock reads (two `CLOCK_THREAD_CPUTIME_ID` system calls more
/// with CPU timing), atomic stores into `status`, guard-zone scans and slice copies; no
/// allocation, lock or I/O.
#[inline]
fn slow_call(
    plugin: &mut SlowPlugin<'_>,
    w: &mut SlowWork,
    tick: u64,
    status: &Status,
    cfg: &LoopConfig,
) -> Result<Timed, StopReason> {
    let call = w.call;
    let start = os::monotonic_ns();
    status.enter(call.into(), tick, start);
    let [a, b, c] = &w.inputs;
    match plugin {
        SlowPlugin::Observer(_) => w.shadow.save(&[a, b, c]),
        SlowPlugin::Optimizer(_) => w.shadow.save(&[a, b]),
    }
    let cpu0 = if cfg.cpu_time { os::thread_cpu_ns() } else { 0 };
    let code = match plugin {
        SlowPlugin::Observer(o) => o.step(a, b, c, &mut w.output),
        SlowPlugin::Optimizer(o) => o.step(a, b, &mut w.output),
    };
    let cpu1 = if cfg.cpu_time { os::thread_cpu_ns() } else { 0 };
    let end = os::monotonic_ns();
    status.leave();
    let overwrite = |violation| StopReason::Overwrite {
        function: call.into(),
        step: tick,
        violation,
    };
    check_slow_vectors(plugin, w).map_err(overwrite)?;
    if code != 0 {
        return Err(StopReason::Error {
            call,
            step: tick,
            code,
        });
    }
    let mut nan = false;
    if let Some(index) = w.output.iter().position(|v| !v.is_finite()) {
        match cfg.nan {
            NanPolicy::Stop => {
                return Err(StopReason::Nan {
                    call,
                    step: tick,
                    index,
                })
            }
            NanPolicy::Continue => nan = true,
        }
    }
    Ok(Timed {
        start_ns: start,
        call_ns: end - start,
        cpu_ns: cpu1 - cpu0,
        end_ns: end,
        nan,
    })
}

/// The guard zones of a slow call's vectors, then its const inputs.
///
/// # Real-time
/// Guard-zone scans and a comparison with the shadow; no allocation, lock or I/O.
#[inline]
fn check_slow_vectors(plugin: &SlowPlugin<'_>, w: &SlowWork) -> Result<(), Violation> {
    use guard::check;
    let [a, b, c] = &w.inputs;
    match plugin {
        SlowPlugin::Observer(_) => {
            check(args::OBS_U, a)?;
            check(args::OBS_Y, b)?;
            check(args::OBS_XPREV, c)?;
            check(args::OBS_X, &w.output)?;
            w.shadow
                .compare(&[args::OBS_U, args::OBS_Y, args::OBS_XPREV], &[a, b, c])
        }
        SlowPlugin::Optimizer(_) => {
            check(args::OPT_X, a)?;
            check(args::OPT_UPREV, b)?;
            check(args::OPT_U, &w.output)?;
            w.shadow.compare(&[args::OPT_X, args::OPT_UPREV], &[a, b])
        }
    }
}

/// A vector of `f64` kept as the bits in atomics: written by one thread, read by the other,
/// with ownership passed by the [`Handover`]'s sequence numbers.
#[derive(Debug)]
struct Mailbox(Box<[AtomicU64]>);

impl Mailbox {
    fn new(len: usize) -> Self {
        Mailbox((0..len).map(|_| AtomicU64::new(0)).collect())
    }

    /// # Real-time
    /// Relaxed atomic stores; no allocation, lock or I/O.
    #[inline]
    fn put(&self, v: &[f64]) {
        for (m, x) in self.0.iter().zip(v) {
            m.store(x.to_bits(), Relaxed);
        }
    }

    /// # Real-time
    /// Relaxed atomic loads; no allocation, lock or I/O.
    #[inline]
    fn take(&self, v: &mut [f64]) {
        for (m, x) in self.0.iter().zip(v) {
            *x = f64::from_bits(m.load(Relaxed));
        }
    }
}

/// What the base thread and a slower rate's thread share for one call: the inputs of the
/// launched call, its result and timing, and the two sequence numbers that pass their
/// ownership. Built once at setup; every operation is wait-free.
#[derive(Debug)]
pub struct Handover {
    call: Call,
    divisor: u64,
    inputs: [Mailbox; 3],
    output: Mailbox,
    /// The tick of the launched call.
    tick: AtomicU64,
    /// Bumped by the base thread for each launch.
    launch: AtomicU32,
    /// The launch's place among the launches of its thread ([`Lane::launches`]): the thread
    /// runs the pending call launched first.
    queued: AtomicU64,
    /// Set to the launch number by the slow thread when its result is in `output` (a
    /// futex word).
    done: AtomicU32,
    start_ns: AtomicU64,
    call_ns: AtomicU64,
    cpu_ns: AtomicU64,
    done_ns: AtomicU64,
    nan: AtomicBool,
    /// The scenario events applied before the call: first place, count and the time in
    /// their setters.
    event_first: AtomicU32,
    event_count: AtomicU32,
    event_ns: AtomicU64,
    /// Set to the launch number by the slow thread once the scenario events due at its tick
    /// have been applied, before the call (a futex word): the base thread waits for it at a
    /// tick with events due, so that a failing setter stops the run at that tick.
    events_done: AtomicU32,
    failed: AtomicBool,
    code: AtomicI32,
    /// The thread that runs the call.
    lane: Arc<Lane>,
}

impl Handover {
    fn new(call: Call, divisor: u64, c: ModelCounts, lane: Arc<Lane>) -> Self {
        let w = SlowWork::new(call, c);
        Handover {
            call,
            divisor,
            inputs: w.inputs.each_ref().map(|v| Mailbox::new(v.len())),
            output: Mailbox::new(w.output.len()),
            tick: AtomicU64::new(0),
            launch: AtomicU32::new(0),
            queued: AtomicU64::new(0),
            done: AtomicU32::new(0),
            start_ns: AtomicU64::new(0),
            call_ns: AtomicU64::new(0),
            cpu_ns: AtomicU64::new(0),
            done_ns: AtomicU64::new(0),
            nan: AtomicBool::new(false),
            event_first: AtomicU32::new(0),
            event_count: AtomicU32::new(0),
            event_ns: AtomicU64::new(0),
            events_done: AtomicU32::new(0),
            failed: AtomicBool::new(false),
            code: AtomicI32::new(0),
            lane,
        }
    }

    /// The call this rate makes.
    pub fn call(&self) -> Call {
        self.call
    }

    /// Its divisor.
    pub fn divisor(&self) -> u64 {
        self.divisor
    }

    /// Marks the call failed, its launch `seq` done, and wakes a base thread waiting for it.
    ///
    /// # Real-time
    /// Atomic stores, one vDSO clock read and one non-blocking `futex` wake.
    fn fail(&self, seq: u32) {
        self.failed.store(true, Relaxed);
        self.done_ns.store(os::monotonic_ns(), Relaxed);
        self.done.store(seq, Release);
        os::futex_wake(&self.done);
        os::futex_wake(&self.events_done);
    }
}

/// One slower rate's thread as the base thread and the thread share it: the word it sleeps
/// on while it has no work, its stop flag, whether it ended on a failure, and its status. The
/// optimizer and the observer at the same divisor share one (one thread per rate, as one
/// Simulink task per sample time), each with its own [`Handover`].
#[derive(Debug)]
pub struct Lane {
    divisor: u64,
    calls: [Option<Call>; 2],
    /// Bumped by the base thread for each launch on this thread and by
    /// [`Lane::request_stop`] (a futex word).
    bell: AtomicU32,
    /// Launches so far on this thread, across its calls (written by the base thread only).
    launches: AtomicU64,
    stop: AtomicBool,
    /// Set when the thread ended because a call or a setter failed: a call of it still
    /// pending will never be done.
    ended: AtomicBool,
    /// The thread's status: the call in flight for the watchdog and the flight recorder, its
    /// thread id, its calls so far (`cycles`).
    pub status: Status,
}

impl Lane {
    fn new(divisor: u64, calls: [Option<Call>; 2]) -> Self {
        Lane {
            divisor,
            calls,
            bell: AtomicU32::new(0),
            launches: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            ended: AtomicBool::new(false),
            status: Status::default(),
        }
    }

    /// The rate's divisor.
    pub fn divisor(&self) -> u64 {
        self.divisor
    }

    /// The calls at this rate, in the order the base cycle makes them.
    pub fn calls(&self) -> impl Iterator<Item = Call> + '_ {
        self.calls.iter().flatten().copied()
    }

    /// Tells the thread to end once its call in flight, if any, has returned.
    ///
    /// # Real-time
    /// Two atomic operations and one non-blocking `futex` wake.
    pub fn request_stop(&self) {
        self.stop.store(true, Release);
        self.bell.fetch_add(1, Release);
        os::futex_wake(&self.bell);
    }
}

/// One call of a slower rate's thread: the handover shared with the base thread, the
/// thread's own vectors for it and the scenario events aimed at its plugin.
#[derive(Debug)]
pub struct SlowCall {
    /// Shared with the base thread.
    pub handover: Arc<Handover>,
    /// The thread's own vectors.
    pub work: SlowWork,
    /// The scenario events aimed at its plugin, applied on its thread before its calls.
    pub events: Events,
    /// The last launch number taken.
    seen: u32,
}

/// A slower rate's thread, before it starts: the [`Lane`] shared with the base thread and its
/// calls (one, or the observer and the optimizer at the same divisor), in the order the base
/// cycle makes them. [`run_slow`] runs it.
#[derive(Debug)]
pub struct SlowThread {
    /// Shared with the base thread.
    pub lane: Arc<Lane>,
    /// Its calls.
    pub calls: Vec<SlowCall>,
}

impl SlowThread {
    /// The plugins of this thread's calls, in the order of [`SlowThread::calls`], taken from
    /// `optimizer` and `observer` (the plugins that [`Supervisor::split`] moved away from the
    /// base cycle); `None` when one is missing.
    ///
    /// [`Supervisor::split`]: crate::supervisor::Supervisor::split
    pub fn plugins<'a>(
        &self,
        optimizer: &mut Option<&'a mut Optimizer>,
        observer: &mut Option<&'a mut Observer>,
    ) -> Option<Vec<SlowPlugin<'a>>> {
        self.calls
            .iter()
            .map(|c| match c.handover.call() {
                Call::Opt => optimizer.take().map(SlowPlugin::Optimizer),
                _ => observer.take().map(SlowPlugin::Observer),
            })
            .collect()
    }
}

/// The loop of a slower rate's thread: waits for a launch, takes the pending call launched
/// first (the observer and the optimizer of one tick at the same divisor run in the cycle's
/// order), copies its inputs, applies the scenario events due at its tick, runs it, hands the
/// result and its timing back, until [`Lane::request_stop`]. `plugins[i]` is the plugin of
/// `calls[i]` ([`SlowThread::plugins`]). Returns why the run must stop when a call or an
/// event's setter failed (its code, NaN, a guard zone), else `None`; the calls still pending
/// then are marked failed.
///
/// # Real-time
/// Allocates nothing, takes no lock, does no I/O. System calls: `futex` waits while there is
/// no work (at most 100 ms each), one non-blocking `futex` wake per call (one more after
/// scenario events), `gettid` once, two vDSO clock reads per call (two
/// `CLOCK_THREAD_CPUTIME_ID` system calls more with CPU timing).
pub fn run_slow(
    plugins: &mut [SlowPlugin<'_>],
    calls: &mut [SlowCall],
    lane: &Lane,
    cfg: &LoopConfig,
) -> Option<StopReason> {
    let status = &lane.status;
    status.rt_tid.store(os::gettid() as i64, Relaxed);
    loop {
        let bell = lane.bell.load(Acquire);
        if lane.stop.load(Acquire) {
            return None;
        }
        // The pending call launched first. Launches count from 0: one made before this
        // thread got here is still seen.
        let next = calls
            .iter()
            .enumerate()
            .filter(|(_, c)| c.handover.launch.load(Acquire) != c.seen)
            .min_by_key(|(_, c)| c.handover.queued.load(Relaxed))
            .map(|(i, _)| i);
        let (Some(i), Some(plugin)) = (next, next.and_then(|i| plugins.get_mut(i))) else {
            os::futex_wait(&lane.bell, bell, 100_000_000);
            continue;
        };
        let SlowCall {
            handover: h,
            work,
            events,
            seen,
        } = &mut calls[i];
        *seen = h.launch.load(Acquire);
        let tick = h.tick.load(Relaxed);
        for (m, v) in h.inputs.iter().zip(work.inputs.iter_mut()) {
            m.take(v);
        }
        let t0 = os::monotonic_ns();
        let called = events
            .apply_due_to(plugin, tick, t0, status)
            .and_then(|(end, applied)| {
                let (first, count) = applied.unwrap_or((0, 0));
                h.event_first.store(first, Relaxed);
                h.event_count.store(u32::from(count), Relaxed);
                h.event_ns.store(end - t0, Relaxed);
                // Release: the base thread that sees the events applied sees their record.
                h.events_done.store(*seen, Release);
                if applied.is_some() {
                    os::futex_wake(&h.events_done);
                }
                slow_call(plugin, work, tick, status, cfg)
            });
        match called {
            Ok(t) => {
                h.output.put(&work.output);
                h.start_ns.store(t.start_ns, Relaxed);
                h.call_ns.store(t.call_ns, Relaxed);
                h.cpu_ns.store(t.cpu_ns, Relaxed);
                h.nan.store(t.nan, Relaxed);
                h.done_ns.store(os::monotonic_ns(), Relaxed);
                status.cycles.fetch_add(1, Relaxed);
                // Release: whoever sees `done` sees the result and its timing.
                h.done.store(*seen, Release);
                os::futex_wake(&h.done);
            }
            Err(reason) => {
                if let StopReason::Error { code, .. } = reason {
                    h.code.store(code, Relaxed);
                }
                lane.ended.store(true, Release);
                h.fail(*seen);
                // The other call's pending launch will never run.
                for c in calls.iter_mut() {
                    let launch = c.handover.launch.load(Acquire);
                    if launch != c.seen {
                        c.seen = launch;
                        c.handover.fail(launch);
                    }
                }
                return Some(reason);
            }
        }
    }
}

/// How a slower rate runs, as the base thread sees it.
#[derive(Debug)]
enum Exec {
    /// Inside the base cycle, on these vectors, with the scenario events aimed at its plugin.
    Inline(SlowWork, Events),
    /// On its own thread, through this handover.
    Thread(Arc<Handover>),
}

/// A launched slow call whose result the base rate has not taken yet.
#[derive(Debug, Clone, Copy)]
struct Job {
    tick: u64,
    /// The launch number (threads only).
    seq: u32,
    /// The release of tick `tick + divisor`; 0 in free-run.
    deadline_ns: u64,
    /// Whether its record went into a cycle record already.
    reported: bool,
    /// Whether it missed its deadline already (it is applied, late, when it is done).
    missed: bool,
}

/// One slower rate, as the base thread sees it.
#[derive(Debug)]
struct Side {
    call: Call,
    divisor: u64,
    exec: Exec,
    job: Option<Job>,
    totals: RateTotals,
    /// The steps of the scenario events aimed at a thread's plugin, in its table's order,
    /// and how many of them are due at the ticks launched so far (empty inline, where the
    /// base thread applies them itself).
    event_steps: Box<[u64]>,
    events_launched: usize,
}

/// The base thread's side of the slower rates: the calls that run slower, how, their launched
/// calls and their counts. Lives in [`crate::cycle::CycleScratch::rates`].
#[derive(Debug)]
pub struct MultiRate {
    rates: Rates,
    sides: [Option<Side>; 2],
    failed: Option<Call>,
    /// The records of slow calls seen complete in the current cycle, by [`Call`] index.
    records: [SlowRecord; 2],
}

impl MultiRate {
    /// The base thread's side of `rates`, and for [`RateMode::Preemptive`] one
    /// [`SlowThread`] per slower divisor (the observer and the optimizer at the same divisor
    /// share one), to be run by [`run_slow`] on a thread of its own, fastest first. The
    /// scenario events aimed at a slower plugin move out of `events` (the base cycle's) to
    /// its rate, which applies them before its first slow tick at or after their step.
    pub fn new(
        rates: Rates,
        counts: ModelCounts,
        events: &mut Events,
    ) -> (MultiRate, Vec<SlowThread>) {
        let mut threads: Vec<SlowThread> = Vec::new();
        let mut sides = [None, None];
        for call in rates.slow_calls() {
            let divisor = rates.divisor(call);
            let own = events.split_off(call.role());
            let event_steps: Box<[u64]> = match rates.mode {
                RateMode::Inline => Box::new([]),
                RateMode::Preemptive => own.table().iter().map(|e| e.step).collect(),
            };
            let exec = match rates.mode {
                RateMode::Inline => Exec::Inline(SlowWork::new(call, counts), own),
                RateMode::Preemptive => {
                    // One thread per divisor: the calls at the same rate share it.
                    let at = match threads.iter().position(|t| t.lane.divisor == divisor) {
                        Some(i) => i,
                        None => {
                            let calls = rates.slow_calls().filter(|&c| rates.divisor(c) == divisor);
                            let mut both = [None, None];
                            for (slot, c) in both.iter_mut().zip(calls) {
                                *slot = Some(c);
                            }
                            threads.push(SlowThread {
                                lane: Arc::new(Lane::new(divisor, both)),
                                calls: Vec::with_capacity(2),
                            });
                            threads.len() - 1
                        }
                    };
                    let t = &mut threads[at];
                    let h = Arc::new(Handover::new(call, divisor, counts, t.lane.clone()));
                    t.calls.push(SlowCall {
                        handover: h.clone(),
                        work: SlowWork::new(call, counts),
                        events: own,
                        seen: 0,
                    });
                    Exec::Thread(h)
                }
            };
            sides[call as usize] = Some(Side {
                call,
                divisor,
                exec,
                job: None,
                totals: RateTotals::default(),
                event_steps,
                events_launched: 0,
            });
        }
        (
            MultiRate {
                rates,
                sides,
                failed: None,
                records: [SlowRecord::default(); 2],
            },
            threads,
        )
    }

    /// The rates.
    pub fn rates(&self) -> Rates {
        self.rates
    }

    /// The counts of `call`'s rate, if it is slower than the base rate.
    pub fn totals(&self, call: Call) -> Option<RateTotals> {
        self.sides
            .get(call as usize)
            .and_then(Option::as_ref)
            .map(|s| s.totals)
    }

    /// The slower call whose failure on its own thread stopped the run, if one did (the
    /// thread's [`run_slow`] returns the exact reason).
    pub fn failed(&self) -> Option<Call> {
        self.failed
    }

    /// Whether `call` runs at a slower rate.
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn is_slow(&self, call: Call) -> bool {
        matches!(call, Call::Obs | Call::Opt) && self.sides[call as usize].is_some()
    }

    /// At the start of a cycle: the records of slow calls that completed on their threads
    /// since the last cycle are kept for [`MultiRate::records`].
    ///
    /// # Real-time
    /// One atomic load per slower rate, a few more for a completed call; no allocation, lock
    /// or I/O.
    #[inline]
    pub fn collect(&mut self, rec: &mut CycleRecord) {
        self.records = [SlowRecord::default(); 2];
        for side in self.sides.iter_mut().flatten() {
            side.report_done(rec.step, &mut self.records);
        }
    }

    /// The records of the slow calls seen complete in this cycle ([`MultiRate::collect`] and
    /// the results taken), for the ring.
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn records(&self) -> impl Iterator<Item = &SlowRecord> {
        self.records.iter().filter(|r| r.present())
    }

    /// Before `call` runs in the cycle of `rec`: takes the results due at this tick (the
    /// controls before the first of the simulation and the optimizer, the state before the
    /// first of the observer and the optimizer), then, if `call` is slower, launches it at
    /// its tick (inline: runs it now, timed into `rec`) and tells the caller to skip it.
    ///
    /// Returns `Ok(true)` when `call` was handled here.
    ///
    /// # Real-time
    /// Slice copies, atomic loads and stores, one non-blocking `futex` wake per launch; in
    /// free-run a `futex` wait for a result not yet ready; at a thread's tick with scenario
    /// events due, `futex` waits (of at most 10 ms each) until its setters have run (not its
    /// call); an inline slow call runs the
    /// plugin (one plugin call, two clock reads, the guard-zone scans). No allocation, lock or I/O.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn before(
        &mut self,
        call: Call,
        rec: &mut CycleRecord,
        t: &mut u64,
        b: &mut Buffers,
        optimizer: Option<&mut Optimizer>,
        observer: Option<&mut Observer>,
        cfg: &LoopConfig,
        status: &Status,
    ) -> Result<bool, StopReason> {
        let takes: &[Call] = match call {
            Call::Sim => &[Call::Opt],
            Call::Opt => &[Call::Opt, Call::Obs],
            Call::Obs => &[Call::Obs],
        };
        for &c in takes {
            if let Some(side) = self.sides[c as usize].as_mut() {
                if let Err(e) = side.take_due(rec, &mut self.records, b, cfg, status) {
                    if matches!(side.exec, Exec::Thread(_)) && side_failed(side) {
                        self.failed = Some(c);
                    }
                    return Err(e);
                }
            }
        }
        if !self.is_slow(call) {
            return Ok(false);
        }
        let Some(side) = self.sides[call as usize].as_mut() else {
            return Ok(false);
        };
        rec.flags |= flags::not_run(call);
        if !rec.step.is_multiple_of(side.divisor) {
            return Ok(true);
        }
        let deadline_ns = if cfg.period_ns > 0 {
            rec.release_ns + side.divisor * cfg.period_ns
        } else {
            0
        };
        if side.job.is_some() {
            // The previous call still runs (or its late result waits to be taken).
            side.totals.skipped += 1;
            status.rate_totals[call as usize].store(&side.totals);
            return Ok(true);
        }
        side.totals.calls += 1;
        status.rate_totals[call as usize].store(&side.totals);
        let tick = rec.step;
        match &mut side.exec {
            Exec::Inline(w, events) => {
                w.take_inputs(b);
                let mut plugin = match (call, optimizer, observer) {
                    (Call::Opt, Some(o), _) => SlowPlugin::Optimizer(o),
                    (Call::Obs, _, Some(o)) => SlowPlugin::Observer(o),
                    _ => return Ok(true),
                };
                let (end, applied) = events.apply_due_to(&mut plugin, tick, *t, status)?;
                let event_ns = end - *t;
                *t = end;
                let (event_first, event_count) = applied.unwrap_or((0, 0));
                let timed = slow_call(&mut plugin, w, tick, status, cfg)?;
                rec.flags &= !flags::not_run(call);
                let i = call as usize;
                rec.call_start_ns[i] = timed.start_ns;
                rec.call_ns[i] = timed.call_ns;
                rec.call_cpu_ns[i] = timed.cpu_ns;
                *t = timed.end_ns;
                if timed.nan {
                    rec.flags |= flags::NAN;
                    status.nan_events.fetch_add(1, Relaxed);
                }
                self.records[i] = SlowRecord {
                    step: tick,
                    call: call as u8,
                    tick,
                    start_ns: timed.start_ns,
                    call_ns: timed.call_ns,
                    cpu_ns: timed.cpu_ns,
                    done_ns: timed.end_ns,
                    deadline_ns,
                    flags: slow_flags::PRESENT | slow_flags::READY,
                    event_first,
                    event_count,
                    event_ns,
                };
                side.job = Some(Job {
                    tick,
                    seq: 0,
                    deadline_ns,
                    reported: true,
                    missed: false,
                });
            }
            Exec::Thread(h) => {
                let inputs = match call {
                    Call::Obs => [&b.u, &b.y, &b.x],
                    _ => [&b.x, &b.u, &b.u], // the optimizer has two; the third mailbox is empty
                };
                for (m, v) in h.inputs.iter().zip(inputs) {
                    m.put(v);
                }
                h.tick.store(tick, Relaxed);
                let lane = &h.lane;
                let queued = lane.launches.load(Relaxed);
                lane.launches.store(queued + 1, Relaxed);
                h.queued.store(queued, Relaxed);
                // Release: the slow thread that sees the launch sees its inputs; then the
                // bell, which it reads before the launches.
                let seq = h.launch.fetch_add(1, Release).wrapping_add(1);
                lane.bell.fetch_add(1, Release);
                os::futex_wake(&lane.bell);
                side.job = Some(Job {
                    tick,
                    seq,
                    deadline_ns,
                    reported: false,
                    missed: false,
                });
                // Events due at this tick: wait until their setters have run, so that a
                // failing one stops the run here, before the steps after it, as inline.
                let due = side.event_steps[side.events_launched..]
                    .iter()
                    .take_while(|&&step| step <= tick)
                    .count();
                if due > 0 {
                    side.events_launched += due;
                    loop {
                        let seen = h.events_done.load(Acquire);
                        if seen == seq || h.lane.ended.load(Acquire) {
                            break;
                        }
                        if status.stop.load(Relaxed) {
                            return Err(StopReason::Signal);
                        }
                        os::futex_wait(&h.events_done, seen, 10_000_000);
                    }
                    if h.events_done.load(Acquire) != seq {
                        // The thread ended: this call's setter failed (the thread's run_slow
                        // returns the exact reason), or the other call's step did.
                        self.failed = Some(call);
                        return Err(StopReason::Error {
                            call,
                            step: tick,
                            code: h.code.load(Relaxed),
                        });
                    }
                }
            }
        }
        Ok(true)
    }

    /// Ends the slower rates' threads (after the base loop has returned).
    pub fn stop_threads(&self) {
        for side in self.sides.iter().flatten() {
            if let Exec::Thread(h) = &side.exec {
                h.lane.request_stop();
            }
        }
    }
}

/// Whether the slow thread of `side` ended on a failure (of this call, or of the other call
/// on the same thread).
fn side_failed(side: &Side) -> bool {
    match &side.exec {
        Exec::Thread(h) => h.failed.load(Acquire) || h.lane.ended.load(Acquire),
        Exec::Inline(..) => false,
    }
}

/// Puts the record of a rate's completed call into `rec` once.
///
/// # Real-time
/// Atomic loads; no allocation, lock or I/O.
#[inline]
fn report_done(call: Call, h: &Handover, job: &mut Job, step: u64, out: &mut [SlowRecord; 2]) {
    if job.reported || h.done.load(Acquire) != job.seq || h.failed.load(Relaxed) {
        return;
    }
    job.reported = true;
    let done_ns = h.done_ns.load(Relaxed);
    let in_time = job.deadline_ns == 0 || done_ns <= job.deadline_ns;
    out[call as usize] = SlowRecord {
        step,
        call: call as u8,
        tick: job.tick,
        start_ns: h.start_ns.load(Relaxed),
        call_ns: h.call_ns.load(Relaxed),
        cpu_ns: h.cpu_ns.load(Relaxed),
        done_ns,
        deadline_ns: job.deadline_ns,
        flags: slow_flags::PRESENT
            | slow_flags::THREAD
            | if in_time { slow_flags::READY } else { 0 },
        event_first: h.event_first.load(Relaxed),
        event_count: h.event_count.load(Relaxed).min(u32::from(u16::MAX)) as u16,
        event_ns: h.event_ns.load(Relaxed),
    };
}

impl Side {
    /// Puts the record of this rate's completed call into `rec` once.
    ///
    /// # Real-time
    /// Atomic loads; no allocation, lock or I/O.
    #[inline]
    fn report_done(&mut self, step: u64, out: &mut [SlowRecord; 2]) {
        if let (Exec::Thread(h), Some(job)) = (&self.exec, self.job.as_mut()) {
            report_done(self.call, h, job, step, out);
        }
    }

    /// At a slow tick after the launch: takes the result if it is ready (a thread's result
    /// must be done by its deadline, unless it missed already), else counts a miss and holds
    /// the old one. In free-run it waits for a thread's result.
    ///
    /// # Real-time
    /// Slice copies, atomic loads and stores; in free-run `futex` waits of at most 10 ms each
    /// until the result is there. No allocation, lock or I/O.
    #[inline]
    fn take_due(
        &mut self,
        rec: &mut CycleRecord,
        out: &mut [SlowRecord; 2],
        b: &mut Buffers,
        cfg: &LoopConfig,
        status: &Status,
    ) -> Result<(), StopReason> {
        let Some(mut job) = self.job else {
            return Ok(());
        };
        if !rec.step.is_multiple_of(self.divisor) || job.tick >= rec.step {
            return Ok(());
        }
        let target = SlowWork::target(self.call, b);
        match &self.exec {
            Exec::Inline(w, _) => target.copy_from_slice(&w.output),
            Exec::Thread(h) => {
                if cfg.period_ns == 0 {
                    // Free-run: the result at k+N, whatever it takes, so that the data equal
                    // a periodic run's.
                    while h.done.load(Acquire) != job.seq && !h.lane.ended.load(Acquire) {
                        if status.stop.load(Relaxed) {
                            return Err(StopReason::Signal);
                        }
                        os::futex_wait(&h.done, h.done.load(Relaxed), 10_000_000);
                    }
                }
                let done = h.done.load(Acquire) == job.seq;
                // A failed call stops the run, and so does one that will never run because
                // its thread ended on the other call's failure.
                if (done && h.failed.load(Relaxed)) || (!done && h.lane.ended.load(Acquire)) {
                    return Err(StopReason::Error {
                        call: self.call,
                        step: job.tick,
                        code: h.code.load(Relaxed),
                    });
                }
                let in_time =
                    done && (job.deadline_ns == 0 || h.done_ns.load(Relaxed) <= job.deadline_ns);
                if !(in_time || (done && job.missed)) {
                    self.totals.misses += 1;
                    self.totals.misses_in_row += 1;
                    status.rate_totals[self.call as usize].store(&self.totals);
                    job.missed = true;
                    self.job = Some(job);
                    if let Overrun::StopAfter(n) = cfg.overrun {
                        if self.totals.misses_in_row >= n.max(1) {
                            return Err(StopReason::Overrun {
                                step: rec.step,
                                call: self.call,
                                misses: self.totals.misses_in_row,
                            });
                        }
                    }
                    return Ok(());
                }
                report_done(self.call, h, &mut job, rec.step, out);
                h.output.take(target);
                if h.nan.load(Relaxed) {
                    rec.flags |= flags::NAN;
                    status.nan_events.fetch_add(1, Relaxed);
                }
                if in_time {
                    self.totals.misses_in_row = 0;
                    status.rate_totals[self.call as usize].store(&self.totals);
                }
            }
        }
        self.job = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn divisors_and_priorities_are_rate_monotonic() {
        let r = Rates {
            optimizer: 10,
            observer: 2,
            mode: RateMode::Preemptive,
        };
        assert!(r.is_multi());
        assert_eq!(r.slower_divisors(), vec![2, 10]);
        assert_eq!(r.priority_below_base(Call::Obs), 1);
        assert_eq!(r.priority_below_base(Call::Opt), 2);
        assert_eq!(r.priority_below_base(Call::Sim), 0);
        assert!(!Rates::default().is_multi());
    }

    #[test]
    fn mailboxes_carry_the_bits() {
        let m = Mailbox::new(3);
        m.put(&[1.5, -0.0, f64::NAN]);
        let mut v = [0.0; 3];
        m.take(&mut v);
        assert_eq!(v[0], 1.5);
        assert!(v[1].is_sign_negative());
        assert!(v[2].is_nan());
    }
}
