//! What the RT threads publish and how a run ends: [`Status`], read by the logger, the
//! watchdog and the crash handler, and [`StopReason`]; with the counts of the slower rates
//! that [`Status`] carries.

use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU32, AtomicU64, AtomicU8, Ordering::Relaxed};

use crate::guard::Violation;
use crate::ring::{Call, PluginFn};
use crate::setter::Setter;

/// The event index of [`StopReason::Event`] for a host's change (`rt-runner run --control`)
/// rather than a run file's event.
pub const HOST_CHANGE: u32 = u32::MAX;

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The step count was reached.
    Steps,
    /// The duration was reached.
    Duration,
    /// The stop flag was raised (SIGINT, SIGTERM).
    Signal,
    /// A step function returned non-zero.
    Error {
        /// The call.
        call: Call,
        /// The step.
        step: u64,
        /// The return code.
        code: i32,
    },
    /// A call wrote NaN or Inf.
    Nan {
        /// The call.
        call: Call,
        /// The step.
        step: u64,
        /// The element of the call's output vector.
        index: usize,
    },
    /// A call wrote past the end of a vector it was handed (its guard zone changed), or into
    /// a vector the interface declares `const`.
    Overwrite {
        /// The function.
        function: PluginFn,
        /// The step.
        step: u64,
        /// What it wrote.
        violation: Violation,
    },
    /// The setter of a scenario event returned non-zero.
    Event {
        /// The setter.
        setter: Setter,
        /// The step before which it was applied.
        step: u64,
        /// The event's index in the sorted table.
        index: u32,
        /// The return code.
        code: i32,
    },
    /// The plant over the network did not answer: `max_consecutive_timeouts` step requests
    /// in a row (or one, with `on_timeout = "stop"`) had no valid reply in time.
    Io {
        /// The step of the last timeout.
        step: u64,
        /// Timeouts in a row.
        timeouts: u32,
    },
    /// `stop-after` misses in a row.
    Overrun {
        /// The step of the last miss.
        step: u64,
        /// The longest call of that cycle.
        call: Call,
        /// Misses in a row.
        misses: u32,
    },
}

impl StopReason {
    /// The `report.json` name: `steps`, `duration`, `signal`, `error`, `nan`, `overwrite`,
    /// `event`, `overrun`, `io`.
    pub fn key(self) -> &'static str {
        match self {
            StopReason::Steps => "steps",
            StopReason::Duration => "duration",
            StopReason::Signal => "signal",
            StopReason::Error { .. } => "error",
            StopReason::Nan { .. } => "nan",
            StopReason::Overwrite { .. } => "overwrite",
            StopReason::Event { .. } => "event",
            StopReason::Overrun { .. } => "overrun",
            StopReason::Io { .. } => "io",
        }
    }

    /// Whether this is a normal end (exit status 0).
    pub fn is_normal(self) -> bool {
        matches!(
            self,
            StopReason::Steps | StopReason::Duration | StopReason::Signal
        )
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            StopReason::Steps => write!(f, "completed the requested steps"),
            StopReason::Duration => write!(f, "completed the requested duration"),
            StopReason::Signal => write!(f, "stopped by signal at a cycle boundary"),
            StopReason::Error { call, step, code } => write!(
                f,
                "{} {} returned {code} at step {step}",
                call.role(),
                call.function()
            ),
            StopReason::Nan { call, step, index } => write!(
                f,
                "{} {} wrote a non-finite value at step {step}, element {index}",
                call.role(),
                call.function()
            ),
            StopReason::Overwrite {
                function,
                step,
                violation,
            } => match violation {
                Violation::PastEnd { .. } => write!(
                    f,
                    "{} {} wrote past the end of {} at step {step} ({})",
                    function.role(),
                    function.function(),
                    violation.target(),
                    violation.extent()
                ),
                Violation::ConstWritten { .. } => write!(
                    f,
                    "{} {} wrote to its const input {} at step {step}, {}",
                    function.role(),
                    function.function(),
                    violation.target(),
                    violation.extent()
                ),
            },
            StopReason::Event {
                setter,
                step,
                index,
                code,
            } if index == HOST_CHANGE => write!(
                f,
                "{} {} returned {code} for a host change ({}) before step {step}",
                setter.role(),
                setter.function(),
                setter.key()
            ),
            StopReason::Event {
                setter,
                step,
                index,
                code,
            } => write!(
                f,
                "{} {} returned {code} for event {index} ({}) before step {step}",
                setter.role(),
                setter.function(),
                setter.key()
            ),
            StopReason::Io { step, timeouts } => write!(
                f,
                "simulation over UDP: {timeouts} step request(s) in a row without a reply in time, the last at step {step}"
            ),
            StopReason::Overrun { step, call, misses } => write!(
                f,
                "{misses} deadline misses in a row, the last at step {step} (longest call {} {})",
                call.role(),
                call.function()
            ),
        }
    }
}

/// Values the RT thread publishes with relaxed atomic stores, for the logger's live status,
/// the watchdog and the crash handler. Async-signal-safe to read.
#[derive(Debug)]
pub struct Status {
    /// Raised by a signal-handling thread to stop at the next cycle boundary.
    pub stop: AtomicBool,
    /// Executed cycles so far.
    pub cycles: AtomicU64,
    /// Deadline misses so far.
    pub misses: AtomicU64,
    /// Skipped periods so far.
    pub skipped: AtomicU64,
    /// Records dropped because no slot was free.
    pub dropped: AtomicU64,
    /// NaN/Inf events seen (policy "continue").
    pub nan_events: AtomicU64,
    /// Largest wake-up latency so far.
    pub max_latency_ns: AtomicU64,
    /// The plugin function in flight: 0 none, else its [`PluginFn::code`].
    pub in_flight: AtomicU8,
    /// The step of the call in flight (of the last call after it returned).
    pub in_flight_step: AtomicU64,
    /// The [`PluginFn::code`] of the last plugin function started, kept after it returned (0
    /// before the first): whom to blame for a signal this process sent itself.
    pub last_call: AtomicU8,
    /// CLOCK_MONOTONIC time at which the call in flight started.
    pub in_flight_since_ns: AtomicU64,
    /// The RT thread's kernel thread id (0 until the loop starts).
    pub rt_tid: AtomicI64,
    /// The counts of the slower rates, by [`Call`] index (`Obs`, `Opt`), published by the
    /// base thread as they change, for a report written while the RT threads cannot return
    /// (a crash, the watchdog).
    pub rate_totals: [RateCounters; 2],
    /// How many events of the base rate's table have been applied, each with its cycle's
    /// setters all succeeding: the logger writes the `events.csv` rows of those whose
    /// cycle's record it never received (dropped, or the last cycles of a failed run).
    pub events_applied: AtomicU64,
}

impl Default for Status {
    fn default() -> Self {
        Status {
            stop: AtomicBool::new(false),
            cycles: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            skipped: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            nan_events: AtomicU64::new(0),
            max_latency_ns: AtomicU64::new(0),
            in_flight: AtomicU8::new(0),
            in_flight_step: AtomicU64::new(0),
            last_call: AtomicU8::new(0),
            in_flight_since_ns: AtomicU64::new(0),
            rt_tid: AtomicI64::new(0),
            rate_totals: Default::default(),
            events_applied: AtomicU64::new(0),
        }
    }
}

impl Status {
    /// The plugin function in flight and its step, if a plugin is running now.
    pub fn in_flight(&self) -> Option<(PluginFn, u64)> {
        let c = self.in_flight.load(std::sync::atomic::Ordering::Acquire);
        PluginFn::from_code(c).map(|f| (f, self.in_flight_step.load(Relaxed)))
    }

    /// Publishes `function` as in flight at `step` since `since_ns`, for the watchdog and the
    /// flight recorder, and as the last function started.
    ///
    /// # Real-time
    /// Four atomic stores; no allocation, lock or I/O.
    #[inline]
    pub fn enter(&self, function: PluginFn, step: u64, since_ns: u64) {
        self.in_flight_step.store(step, Relaxed);
        self.in_flight_since_ns.store(since_ns, Relaxed);
        // Release: whoever sees the function in flight also sees its step and start time.
        self.in_flight
            .store(function.code(), std::sync::atomic::Ordering::Release);
        self.last_call.store(function.code(), Relaxed);
    }

    /// No plugin function is in flight any more.
    ///
    /// # Real-time
    /// One atomic store.
    #[inline]
    pub fn leave(&self) {
        self.in_flight.store(0, Relaxed);
    }

    /// The plugin function in flight, or else the last one started, with its step.
    pub fn in_flight_or_last(&self) -> Option<(PluginFn, u64)> {
        self.in_flight().or_else(|| {
            let c = self.last_call.load(std::sync::atomic::Ordering::Acquire);
            PluginFn::from_code(c).map(|f| (f, self.in_flight_step.load(Relaxed)))
        })
    }
}

/// The counts of one slower rate over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RateTotals {
    /// Slow calls launched.
    pub calls: u64,
    /// Results not ready by their deadline.
    pub misses: u64,
    /// Slow ticks that launched nothing because the previous call still ran.
    pub skipped: u64,
    /// Misses in a row, now.
    pub misses_in_row: u32,
}

/// The [`RateTotals`] of one slower rate as atomics, in [`Status::rate_totals`]: stored by
/// the base thread whenever they change, readable from any thread at any time.
#[derive(Debug, Default)]
pub struct RateCounters {
    calls: AtomicU64,
    misses: AtomicU64,
    skipped: AtomicU64,
    misses_in_row: AtomicU32,
}

impl RateCounters {
    /// Publishes `t`.
    ///
    /// # Real-time
    /// Four relaxed atomic stores.
    #[inline]
    pub fn store(&self, t: &RateTotals) {
        self.calls.store(t.calls, Relaxed);
        self.misses.store(t.misses, Relaxed);
        self.skipped.store(t.skipped, Relaxed);
        self.misses_in_row.store(t.misses_in_row, Relaxed);
    }

    /// The counts last published.
    pub fn load(&self) -> RateTotals {
        RateTotals {
            calls: self.calls.load(Relaxed),
            misses: self.misses.load(Relaxed),
            skipped: self.skipped.load(Relaxed),
            misses_in_row: self.misses_in_row.load(Relaxed),
        }
    }
}
