//! The real-time path, top to bottom: [`run`] waits for each absolute deadline, runs one
//! cycle in the chosen [`Order`], times every call, accounts the deadline, and sends the
//! cycle's record through the ring. Nothing here allocates, locks, prints or touches a file;
//! every function on this path has a `# Real-time` section saying what it does instead.

use std::sync::atomic::Ordering::Relaxed;

use crate::events::Events;
use crate::guard::{self, Guarded, InputShadow, Violation};
use crate::os;
use crate::rates::MultiRate;
use crate::ring::{flags, Call, CycleRecord, PluginFn, RtEnd, SlotLayout};
use crate::supervisor::{args, Buffers, Parts, Supervisor};
use crate::udp::IoStep;

pub use crate::noise::Noise;
pub use crate::settings::{Backpressure, LoopConfig, NanPolicy, Order, Overrun};
pub use crate::status::{Status, StopReason};

/// The loop's totals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSummary {
    /// Executed cycles.
    pub cycles: u64,
    /// Deadline misses.
    pub misses: u64,
    /// Skipped periods.
    pub skipped: u64,
    /// Records dropped at the ring.
    pub dropped: u64,
    /// NaN/Inf events (policy "continue").
    pub nan_events: u64,
    /// Why the loop stopped.
    pub stop: StopReason,
    /// The first release time `t0`.
    pub t0_ns: u64,
    /// When the last cycle ended.
    pub end_ns: u64,
}

/// The preallocated extra buffers the cycle needs beyond [`crate::supervisor::Buffers`].
#[derive(Debug)]
pub struct CycleScratch {
    /// Measurement noise, if the scenario has any.
    pub noise: Option<Noise>,
    /// The scenario's events, applied between cycles.
    pub events: Events,
    /// A host's parameter changes (`rt-runner run --control`), applied after the events.
    pub host: Option<crate::host_changes::HostChanges>,
    /// The controls last applied to the plant by a successful `makeSimStep`.
    pub u_applied: Vec<f64>,
    /// The slower rates, if the run has any ([`crate::rates`]).
    pub rates: Option<MultiRate>,
    /// Copies of the call's const inputs, compared after the call.
    shadow: InputShadow,
    details_u: Guarded,
    details_y: Guarded,
    details_x: Guarded,
}

impl CycleScratch {
    /// Allocates from the counts and the details horizon.
    pub fn new(sup: &Supervisor, details_horizon: usize) -> Self {
        let c = sup.counts;
        CycleScratch {
            noise: None,
            events: Events::default(),
            host: None,
            u_applied: sup.buffers.u.to_vec(),
            rates: None,
            // The longest const inputs of one call: makeObsStep's ucur, ycur and xprev.
            shadow: InputShadow::new(c.inputs + c.outputs + c.states),
            details_u: Guarded::zeros(details_horizon * c.inputs),
            details_y: Guarded::zeros(details_horizon * c.outputs),
            details_x: Guarded::zeros(details_horizon * c.states),
        }
    }
}

/// Runs the cycle loop until a stop condition, on the calling thread.
///
/// Deadlines are absolute: `t_k = t0 + k*T` on CLOCK_MONOTONIC, waited for with
/// `clock_nanosleep(TIMER_ABSTIME)`. `k` counts periods, the step counts executed cycles.
/// A cycle misses its deadline when it ends after `t_k + T`.
///
/// # Real-time
/// Allocates nothing, takes no lock, does no I/O. System calls: `clock_nanosleep` once per
/// period (in free-run only while waiting for a ring slot), and `clock_gettime` through the
/// vDSO: five reads per cycle (four in free-run), one more per scenario event applied, one more when the
/// optional queries run (true values, step details) and one after a missed deadline under
/// skip and stop-after; `gettid` once before
/// the loop; plus six `CLOCK_THREAD_CPUTIME_ID` system calls when CPU
/// timing is on. With slower rates, what [`MultiRate::before`] adds.
pub fn run(
    sup: &mut Supervisor,
    scratch: &mut CycleScratch,
    cfg: &LoopConfig,
    ring: &mut RtEnd<'_>,
    status: &Status,
) -> RunSummary {
    run_parts(&mut sup.parts(), scratch, cfg, ring, status)
}

/// [`run`] on the parts of the supervisor that stay on this thread: without the optimizer
/// or the observer when a slower rate runs it on a thread of its own.
///
/// # Real-time
/// As [`run`].
// Never inlined: the loop keeps a frame of its own for profilers, which
// `scripts/callgrind-cycle.sh` collects inside.
#[inline(never)]
pub fn run_parts(
    sup: &mut Parts<'_>,
    scratch: &mut CycleScratch,
    cfg: &LoopConfig,
    ring: &mut RtEnd<'_>,
    status: &Status,
) -> RunSummary {
    let layout = ring.layout();
    let period = cfg.period_ns;
    let t0 = os::monotonic_ns() + cfg.start_delay_ns;
    let mut k: u64 = 0; // periods since t0
    let mut step: u64 = 0; // executed cycles
    let mut misses_in_row: u32 = 0;
    let mut skipped_before: u32 = 0;
    let mut totals = RunSummary {
        cycles: 0,
        misses: 0,
        skipped: 0,
        dropped: 0,
        nan_events: 0,
        stop: StopReason::Steps,
        t0_ns: t0,
        end_ns: t0,
    };
    status.rt_tid.store(os::gettid() as i64, Relaxed);

    let stop = loop {
        if status.stop.load(Relaxed) {
            break StopReason::Signal;
        }
        if cfg.steps.is_some_and(|n| step >= n) {
            break StopReason::Steps;
        }
        // Skip and stop-after: after a missed deadline the next cycle jumps to the next
        // future slot, and every period jumped over is counted (only when another cycle
        // follows). A cycle that met its deadline never causes a skip.
        if period > 0 && misses_in_row > 0 && !matches!(cfg.overrun, Overrun::CatchUp) {
            let now = os::monotonic_ns();
            let next = t0 + k * period;
            if now > next {
                let behind = (now - next) / period + 1;
                k += behind;
                totals.skipped += behind;
                skipped_before = behind.min(u32::MAX as u64) as u32;
                status.skipped.store(totals.skipped, Relaxed);
            }
        }
        // In free-run a cycle is released when the previous one is done: its end time
        // (read last thing in `publish`) serves as the release, one clock read per cycle
        // fewer. The first cycle reads the clock.
        let release = if period > 0 {
            t0 + k * period
        } else if step > 0 {
            totals.end_ns
        } else {
            os::monotonic_ns()
        };
        if cfg
            .duration_ns
            .is_some_and(|d| release.saturating_sub(t0) >= d && step > 0)
        {
            break StopReason::Duration;
        }
        if period > 0 {
            os::sleep_until_ns(release);
        }
        // In free-run the release is "now": one time serves as both.
        let wake = if period == 0 {
            release
        } else {
            os::monotonic_ns()
        };
        let mut rec = CycleRecord {
            step,
            release_ns: release,
            wake_ns: wake,
            skipped_before,
            ..CycleRecord::default()
        };
        skipped_before = 0;

        if let Err(reason) = cycle(sup, scratch, cfg, &mut rec, status) {
            // The failing cycle is not logged: its outputs are invalid. Steps before it are.
            break reason;
        }
        let deadline = (period > 0).then(|| release + period);
        publish(
            sup,
            scratch,
            layout,
            &mut rec,
            deadline,
            cfg.backpressure,
            ring,
            status,
            &mut totals,
        );

        // Deadline accounting: a cycle misses when it ends after t_k + T.
        if rec.missed() {
            totals.misses += 1;
            misses_in_row += 1;
            status.misses.store(totals.misses, Relaxed);
        } else {
            misses_in_row = 0;
        }
        let latency = rec.wake_latency_ns();
        if latency > status.max_latency_ns.load(Relaxed) {
            status.max_latency_ns.store(latency, Relaxed);
        }

        step += 1;
        k += 1;
        totals.cycles = step;
        totals.nan_events = status.nan_events.load(Relaxed);
        totals.end_ns = rec.done_ns;
        status.cycles.store(step, Relaxed);

        if let Overrun::StopAfter(n) = cfg.overrun {
            if misses_in_row >= n.max(1) {
                break StopReason::Overrun {
                    step: rec.step,
                    call: longest_call(&rec),
                    misses: misses_in_row,
                };
            }
        }
    };
    totals.stop = stop;
    totals
}

/// Applies the scenario events due at this step, then runs the three calls once in
/// `cfg.order`, timing each, checking the guard zones and the const inputs of each, its code
/// and NaN/Inf.
///
/// # Real-time
/// Three plugin calls (and one setter call per due event), four vDSO clock reads (one more
/// per event, more with CPU timing), a few slice copies of the preallocated buffers and the
/// guard-zone scans; no allocation, lock or I/O. With a plant over UDP the simulation's call
/// is [`crate::udp::UdpPlant::step`] instead: one `sendto`, then `recvfrom` and `ppoll` on
/// its socket, bounded by `[io] timeout_us`.
#[inline]
fn cycle(
    sup: &mut Parts<'_>,
    scratch: &mut CycleScratch,
    cfg: &LoopConfig,
    rec: &mut CycleRecord,
    status: &Status,
) -> Result<(), StopReason> {
    let mut t = scratch.events.apply_due(sup, rec, rec.wake_ns, status)?;
    if let Some(h) = scratch.host.as_mut() {
        t = h.apply_due(sup, &scratch.events, rec, t, status)?;
    }
    if let Some(r) = scratch.rates.as_mut() {
        r.collect(rec);
    }
    // A plant over UDP: no reply in time, the last measurement held, or the run stops.
    let (mut held, mut io_stop) = (false, None);
    for call in cfg.order.calls() {
        if let Some(r) = scratch.rates.as_mut() {
            // A slower rate: its results due at this tick, its launch at its tick.
            let (o, b) = (sup.optimizer.as_deref_mut(), sup.observer.as_deref_mut());
            if r.before(call, rec, &mut t, sup.buffers, o, b, cfg, status)? {
                continue;
            }
        }
        let b = &mut *sup.buffers;
        status.enter(call.into(), rec.step, t);
        // The copy of the const inputs is counted in the call's duration (a few ns).
        save_inputs(call, b, &mut scratch.shadow);
        let cpu0 = if cfg.cpu_time { os::thread_cpu_ns() } else { 0 };
        let code = match (
            call,
            sup.optimizer.as_deref_mut(),
            sup.observer.as_deref_mut(),
        ) {
            (Call::Obs, _, Some(obs)) => obs.step(&b.u, &b.y, &b.x_prev, &mut b.x),
            (Call::Opt, Some(opt), _) => opt.step(&b.x, &b.u_prev, &mut b.u),
            (Call::Sim, _, _) => match sup.simulation.step(rec.step, &b.u, &mut b.y, &mut b.p) {
                IoStep::Reply(code) => code,
                IoStep::Held => {
                    held = true;
                    0
                }
                IoStep::Stop(timeouts) => {
                    io_stop = Some(timeouts);
                    0
                }
            },
            // On a thread of its own: handled by the rates above.
            _ => {
                status.leave();
                continue;
            }
        };
        let cpu1 = if cfg.cpu_time { os::thread_cpu_ns() } else { 0 };
        let end = os::monotonic_ns();
        status.leave();
        if call == Call::Sim {
            rec.io_rtt_ns = sup.simulation.last_rtt_ns();
        }
        if let Some(timeouts) = io_stop {
            // The step's outputs are the held ones: not logged, like any failing cycle.
            return Err(StopReason::Io {
                step: rec.step,
                timeouts,
            });
        }
        let i = call as usize;
        rec.call_start_ns[i] = t;
        rec.call_ns[i] = end - t;
        rec.call_cpu_ns[i] = cpu1 - cpu0;
        t = end;
        // Memory first: after a write past the end nothing the call returned is trusted.
        check_vectors(call, b, &scratch.shadow).map_err(|violation| StopReason::Overwrite {
            function: call.into(),
            step: rec.step,
            violation,
        })?;
        if call == Call::Sim && code == 0 && !held {
            // The plant accepted these controls: the default safe input from now on, unless
            // one is NaN or infinite (nan = "continue"): a safe input never is.
            if first_non_finite(&b.u).is_none() {
                scratch.u_applied.copy_from_slice(&b.u);
            }
            if let Some(noise) = scratch.noise.as_mut() {
                noise.apply(&mut b.y);
            }
        }
        if code != 0 {
            return Err(StopReason::Error {
                call,
                step: rec.step,
                code,
            });
        }
        let out: &[f64] = match call {
            Call::Obs => &b.x,
            Call::Opt => &b.u,
            Call::Sim => &b.y,
        };
        if let Some(index) = first_non_finite(out) {
            match cfg.nan {
                NanPolicy::Stop => {
                    return Err(StopReason::Nan {
                        call,
                        step: rec.step,
                        index,
                    })
                }
                NanPolicy::Continue => {
                    rec.flags |= flags::NAN;
                    status.nan_events.fetch_add(1, Relaxed);
                }
            }
        }
    }
    rec.end_ns = t;

    // Optional plugin queries, timed apart from the executive's own work. Each is in flight
    // like a step call (the watchdog and the flight recorder name it), timed from the end
    // of the last step call.
    if cfg.true_values || cfg.details_horizon > 0 {
        let b = &mut *sup.buffers;
        let step = rec.step;
        let stop = |function| {
            move |violation| StopReason::Overwrite {
                function,
                step,
                violation,
            }
        };
        if cfg.true_values {
            status.enter(PluginFn::TrueStates, step, t);
            let r = sup.simulation.true_states(&mut b.x_true);
            status.leave();
            guard::check(args::TRUE_X, &b.x_true).map_err(stop(PluginFn::TrueStates))?;
            if r == Ok(0) {
                rec.flags |= flags::TRUE_STATES;
            }
            status.enter(PluginFn::TrueParameters, step, t);
            let r = sup.simulation.true_parameters(&mut b.p_true);
            status.leave();
            guard::check(args::TRUE_P, &b.p_true).map_err(stop(PluginFn::TrueParameters))?;
            if r == Ok(0) {
                rec.flags |= flags::TRUE_PARAMETERS;
            }
        }
        if cfg.details_horizon > 0 {
            status.enter(PluginFn::OptStepDetails, step, t);
            let r = copy_details(sup, scratch, cfg.details_horizon, rec);
            status.leave();
            r.map_err(stop(PluginFn::OptStepDetails))?;
        }
        rec.query_ns = os::monotonic_ns() - t;
    }

    // The executive's bookkeeping: the vectors the next cycle reads as "previous".
    let b = &mut *sup.buffers;
    b.x_prev.copy_from_slice(&b.x);
    b.u_prev.copy_from_slice(&b.u);
    Ok(())
}

/// The const inputs of `call`, as the interface names them.
const OBS_INPUTS: [guard::Arg; 3] = [args::OBS_U, args::OBS_Y, args::OBS_XPREV];
const OPT_INPUTS: [guard::Arg; 2] = [args::OPT_X, args::OPT_UPREV];
const SIM_INPUTS: [guard::Arg; 1] = [args::SIM_U];

/// Saves the const inputs of `call` before it runs.
///
/// # Real-time
/// Slice copies into the preallocated shadow; no allocation, lock or I/O.
#[inline]
fn save_inputs(call: Call, b: &Buffers, shadow: &mut InputShadow) {
    match call {
        Call::Obs => shadow.save(&[&b.u, &b.y, &b.x_prev]),
        Call::Opt => shadow.save(&[&b.x, &b.u_prev]),
        Call::Sim => shadow.save(&[&b.u]),
    }
}

/// After `call`: the guard zone of every vector it was handed, then its const inputs
/// against the copies [`save_inputs`] made.
///
/// # Real-time
/// Scans of the guard zones and a comparison with the shadow; no allocation, lock or I/O.
#[inline]
fn check_vectors(call: Call, b: &Buffers, shadow: &InputShadow) -> Result<(), Violation> {
    use guard::check;
    match call {
        Call::Obs => {
            check(args::OBS_U, &b.u)?;
            check(args::OBS_Y, &b.y)?;
            check(args::OBS_XPREV, &b.x_prev)?;
            check(args::OBS_X, &b.x)?;
            shadow.compare(&OBS_INPUTS, &[&b.u, &b.y, &b.x_prev])
        }
        Call::Opt => {
            check(args::OPT_X, &b.x)?;
            check(args::OPT_UPREV, &b.u_prev)?;
            check(args::OPT_U, &b.u)?;
            shadow.compare(&OPT_INPUTS, &[&b.x, &b.u_prev])
        }
        Call::Sim => {
            check(args::SIM_U, &b.u)?;
            check(args::SIM_Y, &b.y)?;
            check(args::SIM_P, &b.p)?;
            shadow.compare(&SIM_INPUTS, &[&b.u])
        }
    }
}

/// The first element that is NaN or infinite.
///
/// # Real-time
/// A scan of the slice.
#[inline]
fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

/// The call that took longest in `rec`.
///
/// # Real-time
/// Arithmetic only.
fn longest_call(rec: &CycleRecord) -> Call {
    let mut best = Call::Obs;
    for c in Call::ALL {
        if rec.call_ns[c as usize] > rec.call_ns[best as usize] {
            best = c;
        }
    }
    best
}

/// Copies `getOptStepDetails` for `horizon` rows into the scratch buffers and checks their
/// guard zones.
///
/// # Real-time
/// One plugin call, three guard-zone scans and a flag; no allocation, lock or I/O.
fn copy_details(
    sup: &mut Parts<'_>,
    s: &mut CycleScratch,
    horizon: usize,
    rec: &mut CycleRecord,
) -> Result<(), Violation> {
    // A slower optimizer on its own thread has no details here (the run file refuses both).
    let Some(optimizer) = sup.optimizer.as_deref_mut() else {
        return Ok(());
    };
    let r = optimizer.step_details(
        horizon,
        &mut s.details_u,
        &mut s.details_y,
        &mut s.details_x,
    );
    guard::check(args::OPT_DETAILS_U, &s.details_u)?;
    guard::check(args::OPT_DETAILS_Y, &s.details_y)?;
    guard::check(args::OPT_DETAILS_X, &s.details_x)?;
    if let Ok((0, _)) = r {
        rec.flags |= flags::OPT_DETAILS;
    }
    Ok(())
}

/// Copies the cycle's vectors into a free slot and sends it with the record; without a free
/// slot, drops the record (and counts it) or waits, as `backpressure` says. Stamps the
/// cycle's completion time (`done_ns`) and its deadline flag last, just before sending.
///
/// # Real-time
/// Wait-free queue operations and slice copies; in `Wait` mode (free-run only), 50 µs
/// `clock_nanosleep`s while the logger catches up. No allocation, lock or I/O.
#[allow(clippy::too_many_arguments)]
#[inline]
fn publish(
    sup: &Parts<'_>,
    scratch: &CycleScratch,
    layout: SlotLayout,
    rec: &mut CycleRecord,
    deadline_ns: Option<u64>,
    backpressure: Backpressure,
    ring: &mut RtEnd<'_>,
    status: &Status,
    totals: &mut RunSummary,
) {
    let finish = |rec: &mut CycleRecord| {
        rec.done_ns = os::monotonic_ns();
        if deadline_ns.is_some_and(|d| rec.done_ns > d) {
            rec.flags |= flags::MISSED;
        }
    };
    let slot = loop {
        match ring.take_slot() {
            Some(slot) => break Some(slot),
            None if backpressure == Backpressure::Wait && !status.stop.load(Relaxed) => {
                // Free-run only: the logger is a whole ring behind; let it run instead of
                // competing with it for a CPU.
                os::sleep_for_ns(50_000)
            }
            None => break None,
        }
    };
    let Some(mut slot) = slot else {
        finish(rec);
        send_slow_records(scratch, ring);
        totals.dropped += 1;
        status.dropped.store(totals.dropped, Relaxed);
        return;
    };
    let b = &*sup.buffers;
    let v = layout.split_mut(&mut slot);
    v.x.copy_from_slice(&b.x);
    v.y.copy_from_slice(&b.y);
    v.u.copy_from_slice(&b.u);
    v.p.copy_from_slice(&b.p);
    if rec.flags & flags::TRUE_STATES != 0 {
        v.x_true.copy_from_slice(&b.x_true);
    }
    if rec.flags & flags::TRUE_PARAMETERS != 0 {
        v.p_true.copy_from_slice(&b.p_true);
    }
    if rec.flags & flags::OPT_DETAILS != 0 {
        v.details_u.copy_from_slice(&scratch.details_u);
        v.details_y.copy_from_slice(&scratch.details_y);
        v.details_x.copy_from_slice(&scratch.details_x);
    }
    finish(rec);
    send_slow_records(scratch, ring);
    ring.send(*rec, slot);
}

/// Sends the records of the slower rates' calls seen complete in this cycle, before the
/// cycle's own record.
///
/// # Real-time
/// Wait-free queue operations; no allocation, lock or I/O.
#[inline]
fn send_slow_records(scratch: &CycleScratch, ring: &mut RtEnd<'_>) {
    if let Some(r) = scratch.rates.as_ref() {
        for s in r.records() {
            ring.send_slow(*s);
        }
    }
}
