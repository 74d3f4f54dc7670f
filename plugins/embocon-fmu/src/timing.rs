//! Measuring the adapter's own cost: with `EMBOCON_FMU_TIMING=1` in the environment, every
//! FMI call is timed ([`Timed`]), and the plant prints at free the time per step spent in
//! `makeSimStep`, inside the FMU's functions, and the difference: the adapter's overhead.
//! Off by default (two clock reads per FMI call).

use std::time::Instant;

use crate::api::{Api, EventInfo, Res};
use crate::log::Log;

/// The environment variable that turns the measurement on.
pub const TIMING_ENV: &str = "EMBOCON_FMU_TIMING";

/// Whether [`TIMING_ENV`] is set to something other than empty or `0`.
pub fn enabled() -> bool {
    std::env::var_os(TIMING_ENV).is_some_and(|v| !v.is_empty() && v != "0")
}

/// Per-step times of a timed plant, in a buffer allocated once (at most [`StepTimes::MAX`]
/// steps are kept).
pub struct StepTimes {
    /// (time in `makeSimStep`, time inside the FMU), ns, per step.
    samples: Vec<(u32, u32)>,
    calls: u64,
    steps: u64,
    /// The median cost of one clock read, ns: each timed FMI call adds about one read to
    /// the time outside the FMU and one to the time inside.
    clock_ns: f64,
}

impl Default for StepTimes {
    fn default() -> Self {
        Self::new()
    }
}

impl StepTimes {
    /// Steps kept.
    pub const MAX: usize = 1 << 20;

    /// An empty record with room for [`StepTimes::MAX`] steps.
    pub fn new() -> StepTimes {
        let mut reads: Vec<u64> = (0..1001)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(Instant::now());
                t.elapsed().as_nanos() as u64
            })
            .collect();
        reads.sort_unstable();
        StepTimes {
            samples: Vec::with_capacity(Self::MAX),
            calls: 0,
            steps: 0,
            // One `now` inside the pair measured plus the pair's own read.
            clock_ns: reads[500] as f64 / 2.0,
        }
    }

    /// Records one step.
    ///
    /// # Real-time
    /// A store into the preallocated buffer (nothing once it is full).
    pub fn record(&mut self, step_ns: u64, inside_ns: u64, calls: u64) {
        if self.samples.len() < self.samples.capacity() {
            let c = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
            self.samples.push((c(step_ns), c(inside_ns)));
        }
        self.calls += calls;
        self.steps += 1;
    }

    /// One line: medians and 99th percentiles of the step, of the time inside the FMU, and
    /// of their difference (the adapter's overhead). `None` before any step.
    pub fn summary(&self) -> Option<String> {
        if self.samples.is_empty() {
            return None;
        }
        let pick = |mut v: Vec<u64>| {
            v.sort_unstable();
            (v[v.len() / 2], v[(v.len() * 99 / 100).min(v.len() - 1)])
        };
        let step = pick(self.samples.iter().map(|s| u64::from(s.0)).collect());
        let inside = pick(self.samples.iter().map(|s| u64::from(s.1)).collect());
        let over = pick(
            self.samples
                .iter()
                .map(|s| u64::from(s.0.saturating_sub(s.1)))
                .collect(),
        );
        let calls = self.calls as f64 / self.steps as f64;
        let reads = calls * self.clock_ns;
        Some(format!(
            "timing over {} steps (median / p99): makeSimStep {} / {} ns, inside the FMU {} / {} ns \
             ({calls:.1} FMI calls per step), adapter overhead {} / {} ns; less the timing's \
             own clock reads ({:.0} ns each): inside {:.0} ns, overhead {:.0} ns (medians)",
            self.steps,
            step.0,
            step.1,
            inside.0,
            inside.1,
            over.0,
            over.1,
            self.clock_ns,
            (inside.0 as f64 - reads).max(0.0),
            (over.0 as f64 - reads).max(0.0),
        ))
    }
}

/// An [`Api`] that times every call into the FMU it wraps.
pub struct Timed {
    inner: Box<dyn Api>,
    /// Nanoseconds spent inside the FMU's functions.
    pub inside_ns: u64,
    /// FMI calls made.
    pub calls: u64,
}

impl Timed {
    /// Wraps `inner`.
    pub fn new(inner: Box<dyn Api>) -> Timed {
        Timed {
            inner,
            inside_ns: 0,
            calls: 0,
        }
    }
}

macro_rules! timed {
    ($($name:ident($($arg:ident: $ty:ty),*) -> $ret:ty;)*) => {
        $(
            fn $name(&mut self $(, $arg: $ty)*) -> $ret {
                let t = Instant::now();
                let r = self.inner.$name($($arg),*);
                self.inside_ns += t.elapsed().as_nanos() as u64;
                self.calls += 1;
                r
            }
        )*
    };
}

impl Api for Timed {
    fn log(&mut self) -> &mut Log {
        self.inner.log()
    }

    fn timing(&mut self) -> Option<(u64, u64)> {
        Some((self.inside_ns, self.calls))
    }

    timed! {
        set_f64(vrs: &[u32], values: &[f64]) -> Res;
        get_f64(vrs: &[u32], values: &mut [f64]) -> Res;
        set_u64(vrs: &[u32], values: &[u64]) -> Res;
        get_u64(vrs: &[u32], values: &mut [u64]) -> Res;
        enter_configuration_mode() -> Res;
        exit_configuration_mode() -> Res;
        enter_initialization(start: f64, tolerance: Option<f64>) -> Res;
        exit_initialization() -> Res;
        reset() -> Res;
        terminate() -> Res;
        do_step(t: f64, h: f64) -> Res;
        enter_event_mode() -> Res;
        update_discrete_states() -> Res<EventInfo>;
        enter_continuous_time_mode() -> Res;
        completed_integrator_step() -> Res<(bool, bool)>;
        set_time(t: f64) -> Res;
        set_states(x: &[f64]) -> Res;
        get_states(x: &mut [f64]) -> Res;
        get_derivatives(dx: &mut [f64]) -> Res;
        get_event_indicators(z: &mut [f64]) -> Res;
        counts() -> Res<(usize, usize)>;
    }
}
