//! The report's types that a run produces and the report reads: what the RT threads ran
//! under ([`RtReport`], [`ThreadReport`], the slower rates' [`RateOutcome`]s), the RT settings
//! that failed ([`RtFailure`]), the RT throttling setting ([`Throttling`]) and a stop signal
//! that plugin code sent ([`SelfSignal`]). `run` fills them in; `report` turns them into
//! `report.json` and the summary.

use rt_core::rates::RateTotals;
use rt_core::ring::Call;

use crate::logs::rt_drift;

/// One slower rate of a finished run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RateOutcome {
    /// The call at that rate.
    pub call: Call,
    /// Its divisor.
    pub divisor: u64,
    /// Its counts.
    pub totals: RateTotals,
    /// Its thread (`preemptive`): name, policy, priority, CPU, thread id.
    pub thread: Option<ThreadReport>,
}

/// What one RT thread ran under.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ThreadReport {
    /// The thread's name (`rt-cycle`, `rt-rate-10`).
    pub name: String,
    /// Its kernel thread id.
    pub tid: i64,
    /// Its policy (`fifo`, `rr`, `other`).
    pub policy: String,
    /// Its priority.
    pub priority: i32,
    /// The CPU it was pinned to.
    pub cpu: Option<usize>,
}

/// What the run actually got, for the report.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport {
    /// The policy the RT thread ran under (`fifo`, `rr`, `other`).
    pub policy: String,
    /// Its priority.
    pub priority: i32,
    /// The CPU it was pinned to.
    pub cpu: Option<usize>,
    /// Whether `mlockall` succeeded.
    pub memory_locked: bool,
    /// Whether the requested RT policy is in effect.
    pub active: bool,
    /// Whether `/dev/cpu_dma_latency` was held at 0.
    pub dma_latency_held: bool,
    /// The CPU of the logger thread.
    pub logger_cpu: Option<usize>,
    /// Warnings, each printed once: what failed (see `failures`) and the rest.
    pub warnings: Vec<String>,
    /// What the run asked for and did not get, each with its fix.
    pub failures: Vec<RtFailure>,
    /// The RT throttling setting, when it could be read.
    pub throttling: Option<Throttling>,
    /// The most time the RT thread's cycles took within one RT throttling period.
    pub max_busy_ns: u64,
    /// Whether that reached the throttling runtime, so that the kernel may have stopped the
    /// RT thread (only with an RT policy in effect).
    pub throttling_mattered: bool,
    /// The RT thread's kernel thread id.
    pub rt_tid: i64,
    /// Voluntary context switches of the RT thread during the run.
    pub voluntary_switches: Option<u64>,
    /// Involuntary context switches of the RT thread during the run.
    pub involuntary_switches: Option<u64>,
    /// Signals left pending on the RT thread at the end of the run (a plugin raised them;
    /// the thread blocks them).
    pub pending_signals: Vec<i32>,
    /// What changed of the RT thread's policy, priority or memory locking during the run
    /// (a plugin did it), as the logger saw it.
    pub changed: Vec<rt_drift::Change>,
}

/// Which of the run's RT settings failed.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// The RT policy (SCHED_FIFO or SCHED_RR) was refused.
    Policy,
    /// `mlockall` was refused.
    Memory,
    /// The RT thread could not be pinned to its CPU.
    Cpu,
    /// `/dev/cpu_dma_latency` could not be held at 0.
    CpuDmaLatency,
}

/// An RT setting the run asked for and did not get: what happened and how to fix it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RtFailure {
    /// Which setting.
    pub kind: FailureKind,
    /// What was refused and why (the error, the limit, the missing capability).
    pub what: String,
    /// The fix.
    pub fix: String,
}

impl RtFailure {
    pub(crate) fn new(kind: FailureKind, (what, fix): (String, String)) -> Self {
        RtFailure { kind, what, fix }
    }
}

/// The banner of a run that is not real time, naming what failed:
/// `NOT REAL-TIME: SCHED_OTHER, memory not locked`. `None` when the policy, the memory lock
/// and the pinning all succeeded (`/dev/cpu_dma_latency` alone does not make a run
/// non-real-time; it is listed with the failures).
pub fn banner(failures: &[RtFailure]) -> Option<String> {
    let parts: Vec<&str> = [
        (FailureKind::Policy, "SCHED_OTHER"),
        (FailureKind::Memory, "memory not locked"),
        (FailureKind::Cpu, "not pinned"),
    ]
    .iter()
    .filter(|(k, _)| failures.iter().any(|f| f.kind == *k))
    .map(|(_, w)| *w)
    .collect();
    (!parts.is_empty()).then(|| format!("NOT REAL-TIME: {}", parts.join(", ")))
}

/// The failures, two lines each: `  what` and `    fix: ...`.
pub fn failure_lines(failures: &[RtFailure]) -> String {
    failures
        .iter()
        .map(|f| format!("  {}\n    fix: {}\n", f.what, f.fix))
        .collect()
}

/// A stop signal that this process sent itself (`kill(getpid(), SIGTERM)` in a plugin).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SelfSignal {
    /// The call in flight when the signal arrived, else the last call started before it,
    /// with its step (`None` before the first step call).
    pub call: Option<(rt_core::ring::PluginFn, u64)>,
    /// Whether `call` was still in flight when the signal arrived (else it had returned, and
    /// the signal came from it or from plugin code that ran before it).
    pub in_flight: bool,
}

/// The RT throttling setting: RT threads together get `runtime_us` of every `period_us` on
/// each CPU (`runtime_us` -1: no throttling).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Throttling {
    /// `/proc/sys/kernel/sched_rt_runtime_us`.
    pub sched_rt_runtime_us: i64,
    /// `/proc/sys/kernel/sched_rt_period_us`.
    pub sched_rt_period_us: i64,
}

impl Throttling {
    /// Whether RT threads are throttled at all.
    pub fn is_on(&self) -> bool {
        self.sched_rt_runtime_us >= 0 && self.sched_rt_runtime_us < self.sched_rt_period_us
    }

    /// The throttling period in ns.
    pub fn period_ns(&self) -> u64 {
        self.sched_rt_period_us.max(0) as u64 * 1000
    }

    /// The RT runtime per period in ns (0 when throttling is off).
    pub fn runtime_ns(&self) -> u64 {
        self.sched_rt_runtime_us.max(0) as u64 * 1000
    }
}
