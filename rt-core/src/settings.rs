//! The settings of the cycle loop: the call order, the overrun, NaN and backpressure
//! policies, and [`LoopConfig`], which holds them.

use crate::ring::Call;

/// The order of the three calls in a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// The specification's order: obs → opt → sim.
    Spec,
    /// GEMS 0.32's order: opt → sim → obs.
    Gems,
    /// Fixed I/O instant: sim (with the previous cycle's controls) → obs → opt. The plant
    /// sees a constant one-period delay instead of one that drifts with the solve time.
    IoFirst,
}

impl Order {
    /// The config name: `spec`, `gems`, `io-first`.
    pub fn name(self) -> &'static str {
        match self {
            Order::Spec => "spec",
            Order::Gems => "gems",
            Order::IoFirst => "io-first",
        }
    }

    /// The calls in execution order.
    pub fn calls(self) -> [Call; 3] {
        match self {
            Order::Spec => [Call::Obs, Call::Opt, Call::Sim],
            Order::Gems => [Call::Opt, Call::Sim, Call::Obs],
            Order::IoFirst => [Call::Sim, Call::Obs, Call::Opt],
        }
    }
}

/// What happens after a missed deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overrun {
    /// Late cycles run at once until the schedule is caught up; each late one is a miss.
    CatchUp,
    /// Jump to the next future slot and count every skipped period.
    Skip,
    /// Like `Skip`, but stop after this many misses in a row.
    StopAfter(u32),
}

/// What to do when a call writes NaN or Inf.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NanPolicy {
    /// Stop at that step, naming the function and the element index.
    Stop,
    /// Go on and count the events.
    Continue,
}

/// What the RT thread does when no ring slot is free.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backpressure {
    /// Count the record as dropped and go on (periodic mode: never block).
    Drop,
    /// Wait for the logger (free-run mode: lose nothing).
    Wait,
}

/// The settings of the cycle loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// The call order.
    pub order: Order,
    /// The sample period; 0 = free-run.
    pub period_ns: u64,
    /// Stop after this many executed cycles.
    pub steps: Option<u64>,
    /// Stop when the next release would be this long after the first.
    pub duration_ns: Option<u64>,
    /// The overrun policy.
    pub overrun: Overrun,
    /// The NaN/Inf policy.
    pub nan: NanPolicy,
    /// Ring backpressure.
    pub backpressure: Backpressure,
    /// Also measure each call's thread CPU time (a system call per read).
    pub cpu_time: bool,
    /// Rows of `getOptStepDetails` copied into each slot (0 = off).
    pub details_horizon: usize,
    /// Delay from the loop's start to the first release.
    pub start_delay_ns: u64,
    /// Query `getTrueStates` and `getTrueParameters` each cycle (GEMS's `-r` does not).
    pub true_values: bool,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            order: Order::Spec,
            period_ns: 0,
            steps: Some(10),
            duration_ns: None,
            overrun: Overrun::Skip,
            nan: NanPolicy::Stop,
            backpressure: Backpressure::Drop,
            cpu_time: false,
            details_horizon: 0,
            start_delay_ns: 0,
            true_values: true,
        }
    }
}
