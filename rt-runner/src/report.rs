//! The run report: `report.json` in the run folder and the human summary on stdout.
//! Every `*_ns` figure is CLOCK_MONOTONIC nanoseconds.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use rt_core::cycle::{RunSummary, StopReason};
use rt_core::plugin::Role;
use rt_core::ring::Call;
use rt_core::supervisor::Supervisor;
use serde::Serialize;

use crate::engine::{self, RtFailure, RtReport};
use crate::host::Throttling;
use crate::logger::Stats;

/// `{min, avg, p50, p99, p999, max}` of a histogram, in ns.
#[derive(Debug, Clone, Copy, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct Dist {
    /// Minimum.
    pub min: u64,
    /// Mean (truncated).
    pub avg: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Maximum.
    pub max: u64,
}

impl Dist {
    /// From a histogram; all zero when it is empty.
    pub fn of(h: &Histogram<u32>) -> Dist {
        if h.is_empty() {
            return Dist::default();
        }
        Dist {
            min: h.min(),
            avg: h.mean() as u64,
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }
}

/// One plugin's entry in the report.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct PluginEntry {
    /// The library path as given.
    pub path: String,
    /// Its counts, by name.
    pub counts: BTreeMap<String, usize>,
    /// Optional functions it does not export.
    pub missing: Vec<String>,
}

/// The `rt` section.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq, Default)]
pub struct RtSection {
    /// The policy in effect.
    pub policy: String,
    /// The priority in effect.
    pub priority: i32,
    /// The CPU the RT thread was pinned to.
    pub cpu: Option<usize>,
    /// Whether memory was locked.
    pub memory_locked: bool,
    /// Whether the requested policy was in effect.
    pub active: bool,
    /// Whether `/dev/cpu_dma_latency` was held at 0 for the run.
    pub cpu_dma_latency_held: bool,
    /// The logger thread's CPU.
    pub logger_cpu: Option<usize>,
    /// Voluntary context switches of the RT thread during the run.
    pub voluntary_ctxt_switches: Option<u64>,
    /// Involuntary context switches of the RT thread during the run.
    pub involuntary_ctxt_switches: Option<u64>,
    /// Warnings: what failed (as in `failures`) and the rest.
    pub warnings: Vec<String>,
    /// What the run asked for and did not get, each with its fix.
    #[serde(default)]
    pub failures: Vec<RtFailure>,
    /// RT throttling: `sched_rt_runtime_us` of every `sched_rt_period_us`.
    #[serde(default)]
    pub throttling: Option<Throttling>,
    /// The most time the RT thread's cycles took within one RT throttling period.
    #[serde(default)]
    pub max_busy_ns_per_rt_period: u64,
    /// Whether that reached the throttling runtime under an RT policy (then stderr said so).
    #[serde(default)]
    pub throttling_mattered: bool,
}

impl From<&RtReport> for RtSection {
    fn from(r: &RtReport) -> Self {
        RtSection {
            policy: r.policy.clone(),
            priority: r.priority,
            cpu: r.cpu,
            memory_locked: r.memory_locked,
            active: r.active,
            cpu_dma_latency_held: r.dma_latency_held,
            logger_cpu: r.logger_cpu,
            voluntary_ctxt_switches: r.voluntary_switches,
            involuntary_ctxt_switches: r.involuntary_switches,
            warnings: r.warnings.clone(),
            failures: r.failures.clone(),
            throttling: r.throttling,
            max_busy_ns_per_rt_period: r.max_busy_ns,
            throttling_mattered: r.throttling_mattered,
        }
    }
}

/// `report.json`.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct Report {
    /// Executed cycles.
    pub cycles: u64,
    /// The sample period (0 = free-run).
    pub period_ns: u64,
    /// The call order.
    pub order: String,
    /// The overrun policy.
    pub overrun: String,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Skipped periods.
    pub skipped_periods: u64,
    /// Records dropped at the ring.
    pub ring_dropped: u64,
    /// Records that could not be written to disk.
    pub records_lost: u64,
    /// Why records were lost (a write error), if any were.
    pub records_lost_reason: Option<String>,
    /// NaN/Inf events counted (policy "continue").
    pub nan_events: u64,
    /// Wake-up latency.
    pub wake_latency_ns: Dist,
    /// Cycle execution time.
    pub cycle_exec_ns: Dist,
    /// The executive's own time per cycle (cycle minus plugin calls).
    pub overhead_ns: Dist,
    /// Offset of the cycle's first call from its release (the I/O instant for io-first).
    pub first_call_offset_ns: Dist,
    /// Per call: `makeObsStep`, `makeOptStep`, `makeSimStep`.
    pub calls: BTreeMap<String, Dist>,
    /// RT settings in effect.
    pub rt: RtSection,
    /// `steps`, `duration`, `signal`, `error`, `nan`, `overrun`, `watchdog`, `crash`,
    /// `write-error`.
    pub stop_reason: String,
    /// The stop in words.
    pub stop_detail: String,
    /// The last step on disk.
    pub last_step: Option<u64>,
    /// The safe input applied after an abnormal stop.
    pub safe_input: Option<Vec<f64>>,
    /// Plugins by role.
    pub plugins: BTreeMap<String, PluginEntry>,
    /// Host steal time during the run, from `/proc/stat`.
    pub steal_ns: Option<u64>,
    /// Scenario settings (noise seed and the like).
    pub scenario: BTreeMap<String, serde_json::Value>,
}

/// The plugin entries from a supervisor.
pub fn plugin_entries(sup: &Supervisor) -> BTreeMap<String, PluginEntry> {
    let libs = &sup.libraries;
    let mut m = BTreeMap::new();
    let c = sup.counts;
    let model_counts = || {
        BTreeMap::from([
            ("states".to_string(), c.states),
            ("inputs".to_string(), c.inputs),
            ("outputs".to_string(), c.outputs),
            ("parameters".to_string(), c.parameters),
        ])
    };
    for (role, missing) in libs.missing() {
        let path = match role {
            Role::Model | Role::OptimizerModel => &libs.paths.optimizer_model,
            Role::ObserverModel => &libs.paths.observer_model,
            Role::Optimizer => &libs.paths.optimizer,
            Role::Observer => &libs.paths.observer,
            Role::Simulation => &libs.paths.simulation,
        };
        let mut counts = model_counts();
        match role {
            Role::Optimizer => {
                counts.insert("optimizer_parameters".into(), sup.optimizer_parameters);
            }
            Role::Observer => {
                counts.insert("observer_parameters".into(), sup.observer_parameters);
            }
            Role::Simulation => {
                counts = BTreeMap::from([
                    ("states".to_string(), c.states),
                    ("parameters".to_string(), c.parameters),
                ]);
            }
            _ => {}
        }
        m.insert(
            role.key().to_string(),
            PluginEntry {
                path: path.display().to_string(),
                counts,
                missing: missing.iter().map(|s| s.to_string()).collect(),
            },
        );
    }
    m
}

/// The calls section from the statistics.
pub fn call_dists(stats: &Stats) -> BTreeMap<String, Dist> {
    Call::ALL
        .iter()
        .map(|&c| (c.function().to_string(), Dist::of(&stats.calls[c as usize])))
        .collect()
}

/// The stop reason's report key.
pub fn stop_key(stop: &StopReason) -> &'static str {
    stop.key()
}

/// Builds the report from the pieces of a finished run.
pub fn build(summary: &RunSummary, stats: &Stats, rt: &RtReport) -> Report {
    Report {
        cycles: summary.cycles,
        period_ns: 0,
        order: String::new(),
        overrun: String::new(),
        deadline_misses: summary.misses,
        skipped_periods: summary.skipped,
        ring_dropped: summary.dropped,
        records_lost: 0,
        records_lost_reason: None,
        nan_events: summary.nan_events,
        wake_latency_ns: Dist::of(&stats.wake_latency),
        cycle_exec_ns: Dist::of(&stats.cycle_exec),
        overhead_ns: Dist::of(&stats.overhead),
        first_call_offset_ns: Dist::of(&stats.first_call_offset),
        calls: call_dists(stats),
        rt: RtSection::from(rt),
        stop_reason: summary.stop.key().into(),
        stop_detail: summary.stop.to_string(),
        last_step: None,
        safe_input: None,
        plugins: BTreeMap::new(),
        steal_ns: None,
        scenario: BTreeMap::new(),
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// The human summary: [`rt_banner`], then [`summary_body`].
pub fn human(r: &Report) -> String {
    rt_banner(r) + &summary_body(r)
}

/// The summary's first lines when the run did not get every RT setting it asked for: the
/// `NOT REAL-TIME: ...` banner naming what failed, then each failure with its fix. Empty
/// when nothing failed.
pub fn rt_banner(r: &Report) -> String {
    let f = &r.rt.failures;
    if f.is_empty() {
        return String::new();
    }
    let head = engine::banner(f).unwrap_or_else(|| "RT settings not obtained:".into());
    format!("{head}\n{}", engine::failure_lines(f))
}

/// The summary without the banner.
pub fn summary_body(r: &Report) -> String {
    let mut s = String::new();
    let mode = if r.period_ns == 0 {
        "free-run".to_string()
    } else {
        format!("period {} us", us(r.period_ns))
    };
    s.push_str(&format!(
        "cycles {}  ({mode}, order {}, stop: {})\n",
        r.cycles, r.order, r.stop_detail
    ));
    if r.period_ns > 0 {
        s.push_str(&format!(
            "deadline misses {}  skipped periods {}  ring dropped {}\n",
            r.deadline_misses, r.skipped_periods, r.ring_dropped
        ));
    }
    if r.records_lost > 0 {
        s.push_str(&format!(
            "records lost {} ({})\n",
            r.records_lost,
            r.records_lost_reason.as_deref().unwrap_or("unknown")
        ));
    }
    if r.nan_events > 0 {
        s.push_str(&format!(
            "non-finite values seen in {} calls\n",
            r.nan_events
        ));
    }
    s.push_str(&format!(
        "{:<16}{:>10}{:>10}{:>10}{:>10}{:>10}   (us)\n",
        "", "min", "p50", "p99", "p99.9", "max"
    ));
    let mut row = |name: &str, d: &Dist| {
        s.push_str(&format!(
            "{:<16}{:>10}{:>10}{:>10}{:>10}{:>10}\n",
            name,
            us(d.min),
            us(d.p50),
            us(d.p99),
            us(d.p999),
            us(d.max)
        ))
    };
    if r.period_ns > 0 {
        row("wake latency", &r.wake_latency_ns);
    }
    // GEMS's -r records only the calls: no empty rows for what was not measured.
    if r.cycle_exec_ns.max > 0 {
        row("cycle", &r.cycle_exec_ns);
        row("overhead", &r.overhead_ns);
    }
    for (name, d) in &r.calls {
        row(name, d);
    }
    s.push_str(&format!(
        "rt: policy {} prio {} cpu {} memory {}{}\n",
        r.rt.policy,
        r.rt.priority,
        r.rt.cpu.map_or("any".into(), |c| c.to_string()),
        if r.rt.memory_locked {
            "locked"
        } else {
            "not locked"
        },
        if r.rt.cpu_dma_latency_held {
            ", cpu_dma_latency held at 0"
        } else {
            ""
        }
    ));
    if r.rt.throttling_mattered {
        if let Some(t) = r.rt.throttling {
            s.push_str(&format!(
                "RT throttling may have stopped the RT thread: it ran {:.3} s within one {:.3} s period, of which RT threads get {:.3} s\n",
                r.rt.max_busy_ns_per_rt_period as f64 / 1e9,
                t.period_ns() as f64 / 1e9,
                t.runtime_ns() as f64 / 1e9
            ));
        }
    }
    if let Some(st) = r.steal_ns {
        s.push_str(&format!("host steal time during the run: {} us\n", us(st)));
    }
    if let Some(u) = &r.safe_input {
        s.push_str(&format!("safe input applied: {u:?}\n"));
    }
    s
}

/// Total steal time of all CPUs in ns, from `/proc/stat` (USER_HZ ticks).
pub fn steal_ns_now() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let steal: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
    Some(steal * 10_000_000)
}
