//! The run report: `report.json` in the run folder and the human summary on stdout.
//! Every `*_ns` figure is CLOCK_MONOTONIC nanoseconds.

pub mod command;
pub mod kpi;
pub mod model;
pub mod plots;

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use rt_core::cycle::{RunSummary, StopReason};
use rt_core::plugin::{Names, Role};
use rt_core::ring::Call;
use rt_core::supervisor::Supervisor;
use serde::Serialize;

use self::model::{RtFailure, RtReport, Throttling};
use crate::report::kpi::KpiSection;
use crate::shell::exit::{Exit, ExitCode};
use crate::stats::Stats;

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
    /// Signals pending on the RT thread at the end of the run: a plugin raised them on a
    /// thread that blocks them, so they never acted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pending_signals: Vec<String>,
    /// What changed of the RT thread's policy, priority or memory locking during the run (a
    /// plugin did it), each with the step at which the logger first saw it; the fields above
    /// say what setup established.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub changed_during_run: Vec<crate::logs::rt_drift::Change>,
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
            pending_signals: r
                .pending_signals
                .iter()
                .map(|&s| {
                    nix::sys::signal::Signal::try_from(s)
                        .map_or_else(|_| format!("signal {s}"), |s| s.as_str().to_string())
                })
                .collect(),
            changed_during_run: r.changed.clone(),
            failures: r.failures.clone(),
            throttling: r.throttling,
            max_busy_ns_per_rt_period: r.max_busy_ns,
            throttling_mattered: r.throttling_mattered,
        }
    }
}

/// `report.json`.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct Report {
    /// The run file, as given on the command line (absent for GEMS's `-r`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_file: Option<String>,
    /// When the run started (UTC, `YYYY-MM-DDTHH:MM:SSZ`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_time: Option<String>,
    /// The machine and the executive that made the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub machine: Option<Machine>,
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
    /// Why the run ended: one of the values in the README's table of stop reasons
    /// (`steps`, `duration`, `signal`, ..., `incomplete`, `plugin_exit`).
    pub stop_reason: String,
    /// The stop in words.
    pub stop_detail: String,
    /// The plugin code that ended the run (a crash, an `exit()`, a signal it sent), when the
    /// executive knows it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub culprit: Option<Culprit>,
    /// The last step on disk.
    pub last_step: Option<u64>,
    /// The safe input applied after an abnormal stop.
    pub safe_input: Option<Vec<f64>>,
    /// Plugins by role.
    pub plugins: BTreeMap<String, PluginEntry>,
    /// How long making the logs durable took at the end of the run: `fdatasync` of every
    /// log, `fsync` of the run folder and its parent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sync_ns: Option<u64>,
    /// Host steal time during the run, from `/proc/stat`.
    pub steal_ns: Option<u64>,
    /// Scenario settings (noise seed and the like).
    pub scenario: BTreeMap<String, serde_json::Value>,
    /// The plugins' sample period in seconds (`[cycle] sample_time_s`), when known.
    #[serde(default)]
    pub sample_time_s: Option<f64>,
    /// The run file's references and bounds, by `trace.csv` column (`[kpi]`).
    #[serde(default, skip_serializing_if = "KpiSection::is_empty")]
    pub kpi_spec: KpiSection,
    /// The control KPIs, computed from the run's files after the run (`rt_offline::kpi`):
    /// a flat map, lower is better; null where a KPI has no value (never settled).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub kpi: BTreeMap<String, Option<f64>>,
    /// Whether the logger computed `kpi` from every record as the run went, because the run
    /// file's `[record]` keeps less than every step of every column in the files: then
    /// `rt-runner report` keeps them rather than compute them from the files.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub kpi_from_records: bool,
    /// `[record] capture`: each window, its trigger, its first and last step and why it
    /// ended (`captures.csv` too).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub captures: Vec<crate::logs::record::Window>,
    /// `[record] max_mb`: when and what the size budget did, when the files reached it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record_budget: Option<crate::logs::record::BudgetFull>,
    /// The plugin names that setup had to change (control characters, invalid UTF-8), with
    /// the plugin's bytes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sanitized_names: Vec<SanitizedName>,
    /// How the slower rates ran (`preemptive`, `inline`); absent without `[rates]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_mode: Option<String>,
    /// One entry per rate, the base rate first; empty without slower rates. The top-level
    /// `deadline_misses` and `skipped_periods` are the base rate's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rates: Vec<RateEntry>,
    /// A plant over UDP: what was sent, received and dropped, and the round trips.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub io: Option<crate::netio::IoReport>,
    /// The defaults in force, by role (`optimizer`, `observer`) and parameter name, from
    /// the plugins that export the `get*ParameterDefaults` extension (`EMBOCON_Extensions.h`);
    /// a run file's values override them. Non-finite defaults are `null`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parameter_defaults: BTreeMap<String, BTreeMap<String, Option<f64>>>,
}

/// One rate of a multi-rate run, in `report.json`'s `rates`.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct RateEntry {
    /// Base periods per period of this rate (1 for the base rate).
    pub divisor: u64,
    /// This rate's period (0 = free-run).
    pub period_ns: u64,
    /// The C functions at this rate.
    pub calls: Vec<String>,
    /// Deadline misses: for a slower rate, results not ready at tick k+N.
    pub deadline_misses: u64,
    /// Skipped periods: for a slower rate, slow ticks that launched nothing because the
    /// previous call still ran.
    pub skipped_periods: u64,
    /// Ticks of this rate that ran (cycles for the base rate, calls launched for a slower
    /// one).
    pub ticks: u64,
    /// Per call: the duration.
    pub call_ns: BTreeMap<String, Dist>,
    /// The thread this rate ran on, when it had one of its own (the base rate: `rt-cycle`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thread: Option<ThreadEntry>,
}

/// An RT thread of a multi-rate run.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq, Eq)]
pub struct ThreadEntry {
    /// `rt-cycle`, `rt-rate-<N>`.
    pub name: String,
    /// The kernel thread id.
    pub tid: i64,
    /// `fifo`, `rr`, `other`.
    pub policy: String,
    /// The priority.
    pub priority: i32,
    /// The CPU it was pinned to.
    pub cpu: Option<usize>,
}

impl From<&model::ThreadReport> for ThreadEntry {
    fn from(t: &model::ThreadReport) -> Self {
        ThreadEntry {
            name: t.name.clone(),
            tid: t.tid,
            policy: t.policy.clone(),
            priority: t.priority,
            cpu: t.cpu,
        }
    }
}

/// The `rates` of a multi-rate run: the base rate (its calls, misses and thread from `r`),
/// then each slower rate, fastest first, with its calls' figures from `stats`.
pub fn rate_entries(
    r: &Report,
    rates: &rt_core::rates::Rates,
    outcomes: &[model::RateOutcome],
    stats: &Stats,
    base_tid: i64,
) -> Vec<RateEntry> {
    if !rates.is_multi() {
        return Vec::new();
    }
    let base_calls: Vec<&str> = [Call::Obs, Call::Opt, Call::Sim]
        .into_iter()
        .filter(|&c| rates.divisor(c) == 1)
        .map(Call::function)
        .collect();
    let mut v = vec![RateEntry {
        divisor: 1,
        period_ns: r.period_ns,
        calls: base_calls.iter().map(|f| f.to_string()).collect(),
        deadline_misses: r.deadline_misses,
        skipped_periods: r.skipped_periods,
        ticks: r.cycles,
        call_ns: base_calls
            .iter()
            .filter_map(|f| r.calls.get(*f).map(|d| (f.to_string(), *d)))
            .collect(),
        thread: Some(ThreadEntry {
            name: "rt-cycle".into(),
            tid: base_tid,
            policy: r.rt.policy.clone(),
            priority: r.rt.priority,
            cpu: r.rt.cpu,
        }),
    }];
    for divisor in rates.slower_divisors() {
        let at: Vec<&model::RateOutcome> =
            outcomes.iter().filter(|o| o.divisor == divisor).collect();
        v.push(RateEntry {
            divisor,
            period_ns: r.period_ns * divisor,
            calls: at.iter().map(|o| o.call.function().to_string()).collect(),
            deadline_misses: at.iter().map(|o| o.totals.misses).sum(),
            skipped_periods: at.iter().map(|o| o.totals.skipped).sum(),
            ticks: at.iter().map(|o| o.totals.calls).sum(),
            call_ns: at
                .iter()
                .map(|o| {
                    let h = &stats.slow[o.call as usize].call_ns;
                    (o.call.function().to_string(), Dist::of(h))
                })
                .collect(),
            thread: at
                .iter()
                .find_map(|o| o.thread.as_ref())
                .map(ThreadEntry::from),
        });
    }
    v
}

/// One summary line per rate: `rate 1/10 (10000.0 us) makeOptStep: deadline misses 0,
/// skipped periods 0, 100 calls, p99 2345.6 us, thread rt-rate-10 fifo 79 cpu 1`.
fn rate_lines(r: &Report) -> String {
    let mut s = String::new();
    for e in &r.rates {
        let period = if e.period_ns == 0 {
            "free-run".to_string()
        } else {
            format!("{} us", us(e.period_ns))
        };
        let p99 = e
            .call_ns
            .iter()
            .map(|(f, d)| format!(", {f} p99 {} us", us(d.p99)))
            .collect::<String>();
        let thread = e.thread.as_ref().map_or(String::new(), |t| {
            format!(
                ", thread {} {} {} cpu {}",
                t.name,
                t.policy,
                t.priority,
                t.cpu.map_or("any".into(), |c| c.to_string())
            )
        });
        s.push_str(&format!(
            "rate 1/{} ({period}) {}: deadline misses {}, skipped periods {}, {} ticks{p99}{thread}\n",
            e.divisor,
            e.calls.join(" "),
            e.deadline_misses,
            e.skipped_periods,
            e.ticks,
        ));
    }
    s
}

/// Where a run ran: the host, its kernel and the rt-runner version.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct Machine {
    /// The host name (`/proc/sys/kernel/hostname`).
    pub host: String,
    /// The kernel release and version (`uname -r`, `uname -v`).
    pub kernel: String,
    /// The rt-runner version.
    pub rt_runner: String,
}

impl Machine {
    /// This machine.
    pub fn this() -> Self {
        let read = |p: &str| {
            std::fs::read_to_string(p)
                .map(|s| s.trim().to_string())
                .unwrap_or_else(|_| "unknown".into())
        };
        Machine {
            host: read("/proc/sys/kernel/hostname"),
            kernel: format!(
                "{} {}",
                read("/proc/sys/kernel/osrelease"),
                read("/proc/sys/kernel/version")
            ),
            rt_runner: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// The `stop_reason` of the report reserved when a run starts: the process ended without
/// writing its report (it was killed, or the machine went down).
pub const INCOMPLETE: &str = "incomplete";

/// Every `stop_reason` of `report.json`: the value, the exit status it comes with, and when.
/// The README's table of stop reasons is this table (a test compares them).
pub const STOP_REASONS: &[(&str, &str, &str)] = &[
    ("steps", "0", "the requested steps completed"),
    ("duration", "0", "the requested duration completed"),
    (
        "signal",
        "0",
        "SIGINT or SIGTERM from outside the process: stopped at a cycle boundary, as asked",
    ),
    (
        "hangup",
        "1",
        "SIGHUP (the terminal went away): stopped at a cycle boundary",
    ),
    (
        "plugin_signal",
        "1",
        "a plugin sent SIGINT, SIGTERM or SIGHUP to its own process (`kill(getpid(), ...)`): stopped at a cycle boundary; `culprit` names the call",
    ),
    ("error", "1", "a step function returned non-zero"),
    (
        "event",
        "1",
        "the setter of a scenario event (`[[events]]`) returned non-zero",
    ),
    ("nan", "1", "a step function wrote NaN or Inf (`[cycle] nan = \"stop\"`)"),
    (
        "overwrite",
        "1",
        "a plugin function wrote past the end of a vector it was handed (its guard zone) or into a const input",
    ),
    ("overrun", "1", "`stop-after` deadline misses in a row"),
    ("watchdog", "1", "a plugin call ran longer than the watchdog allows"),
    (
        "forced",
        "1",
        "a second stop signal while a plugin call was in flight: the RT thread was abandoned",
    ),
    ("write-error", "1", "a log file could not be written (a full disk)"),
    (
        "plugin_exit",
        "1 (2 during setup)",
        "a plugin called `exit()`; `culprit` names the function, the step and its status",
    ),
    (
        "crash",
        "128+N",
        "a plugin raised fault signal N (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT)",
    ),
    (
        INCOMPLETE,
        "none",
        "the process ended without writing its report (`kill -9`, power loss); `rt-runner report` fills in the figures",
    ),
    (
        "unknown",
        "none",
        "written by `rt-runner report` for a folder without `report.json`",
    ),
];

/// The end of a run that printed its summary, from its report's `stop_reason` (the
/// README's table, [`STOP_REASONS`]): success for the requested steps or duration and for
/// SIGINT/SIGTERM from outside, else exit 1 with one line naming the stop.
pub fn exit_of(rep: &Report) -> Result<String, Exit> {
    if is_normal_stop(&rep.stop_reason) {
        Ok(String::new())
    } else {
        Err(Exit::new(
            ExitCode::Failed,
            format!("stopped: {}", rep.stop_detail),
        ))
    }
}

/// Whether a run that ended with `stop_reason` ends with exit status 0.
pub fn is_normal_stop(stop_reason: &str) -> bool {
    STOP_REASONS
        .iter()
        .any(|(key, status, _)| *key == stop_reason && *status == "0")
}

/// Names a stop by signal in the report: SIGHUP is `hangup`, a signal that plugin code sent
/// to its own process is `plugin_signal` with the call it came from, and SIGINT/SIGTERM from
/// outside stay `signal`.
pub fn name_signal_stop(
    rep: &mut Report,
    signal: Option<nix::sys::signal::Signal>,
    self_signal: Option<model::SelfSignal>,
) {
    let Some(sig) = signal.filter(|_| rep.stop_reason == "signal") else {
        return;
    };
    let name = sig.as_str();
    match self_signal {
        Some(from) => {
            let call = from.call;
            rep.stop_reason = "plugin_signal".into();
            rep.stop_detail = match call {
                Some((c, step)) if from.in_flight => format!(
                    "{} {} at step {step} sent {name} to its own process; stopped at a cycle boundary",
                    c.role(),
                    c.function()
                ),
                Some((c, step)) => format!(
                    "plugin code sent {name} to its own process; the last call before it arrived was {} {} at step {step}; stopped at a cycle boundary",
                    c.role(),
                    c.function()
                ),
                None => format!(
                    "plugin code sent {name} to its own process before the first step call; stopped at a cycle boundary"
                ),
            };
            rep.culprit = Some(Culprit {
                phase: "cycle".into(),
                role: call.map(|(c, _)| c.role().to_string()),
                function: call.map(|(c, _)| c.function().to_string()),
                step: call.map(|(_, s)| s),
                signal: Some(name.into()),
                in_flight: Some(from.in_flight),
                ..Culprit::default()
            });
        }
        None if sig == nix::sys::signal::Signal::SIGHUP => {
            rep.stop_reason = "hangup".into();
            rep.stop_detail = "stopped by SIGHUP at a cycle boundary".into();
        }
        None => rep.stop_detail = format!("stopped by {name} at a cycle boundary"),
    }
}

/// The plugin code that ended a run.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct Culprit {
    /// `loading` (the library's constructors), `setup`, `cycle` or `teardown`.
    pub phase: String,
    /// The plugin role (`simulation`, ...), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub role: Option<String>,
    /// The library path, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub library: Option<String>,
    /// The C function in flight (`makeOptStep`), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub function: Option<String>,
    /// The step of the call, in the cycle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<u64>,
    /// The status the plugin passed to `exit()`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exit_status: Option<i32>,
    /// The signal it raised or sent (`SIGTERM`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
    /// For a signal the process sent itself: whether `function` was still running when the
    /// signal arrived (`false`: it had returned, so the sender ran in it or before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_flight: Option<bool>,
}

/// The report reserved in `report.json` when a run starts: valid JSON that says the run is
/// `incomplete` and names the run file and the start time. A run that ends writes its report
/// over it; `rt-runner report` rebuilds the rest from the folder's files.
pub fn incomplete(run_file: Option<String>, start_time: &str) -> Report {
    Report {
        machine: None,
        run_file,
        start_time: Some(start_time.to_string()),
        stop_reason: INCOMPLETE.into(),
        stop_detail: "the process ended without writing its report".into(),
        rt: RtSection {
            policy: "unknown".into(),
            ..RtSection::default()
        },
        ..Report::default()
    }
}

/// A name setup changed: what it names, the name every file uses, and the plugin's bytes.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq, Eq)]
pub struct SanitizedName {
    /// `state`, `output`, `input`, `parameter`, `optimizer_parameter`, `observer_parameter`.
    pub kind: String,
    /// The element.
    pub index: usize,
    /// The name every file uses.
    pub name: String,
    /// The bytes the plugin wrote, as lowercase hex.
    pub name_bytes_hex: String,
}

/// The changed names of `names`, for the report.
pub fn sanitized_names(names: &Names) -> Vec<SanitizedName> {
    names
        .changed
        .iter()
        .map(|c| SanitizedName {
            kind: c.kind.key().to_string(),
            index: c.index,
            name: names.of(c.kind).get(c.index).cloned().unwrap_or_default(),
            name_bytes_hex: c.raw.iter().map(|b| format!("{b:02x}")).collect(),
        })
        .collect()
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
        machine: None,
        cycles: summary.cycles,
        deadline_misses: summary.misses,
        skipped_periods: summary.skipped,
        ring_dropped: summary.dropped,
        nan_events: summary.nan_events,
        wake_latency_ns: Dist::of(&stats.wake_latency),
        cycle_exec_ns: Dist::of(&stats.cycle_exec),
        overhead_ns: Dist::of(&stats.overhead),
        first_call_offset_ns: Dist::of(&stats.first_call_offset),
        calls: call_dists(stats),
        rt: RtSection::from(rt),
        stop_reason: summary.stop.key().into(),
        stop_detail: summary.stop.to_string(),
        ..Report::default()
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

impl Report {
    /// The cycles whose records reached the logger: the samples of every distribution.
    pub fn samples(&self) -> u64 {
        self.cycles.saturating_sub(self.ring_dropped)
    }
}

/// The scenario in words, when the run has one (a name, or measurement noise): its name
/// and its seed.
pub fn scenario_words(r: &Report) -> Option<String> {
    let sc = &r.scenario;
    let name = sc.get("name").and_then(|v| v.as_str());
    let noisy = sc
        .get("noise_std")
        .and_then(|v| v.as_object())
        .is_some_and(|m| !m.is_empty());
    if name.is_none() && !noisy {
        return None;
    }
    let seed = sc
        .get("seed")
        .map(|v| v.to_string())
        .unwrap_or_else(|| "none".into());
    Some(format!("{} (seed {seed})", name.unwrap_or("unnamed")))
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
    let head = model::banner(f).unwrap_or_else(|| "RT settings not obtained:".into());
    format!("{head}\n{}", model::failure_lines(f))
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
    if !r.rates.is_empty() {
        s.push_str(&format!(
            "rates ({}):\n",
            r.rate_mode.as_deref().unwrap_or("preemptive")
        ));
        s.push_str(&rate_lines(r));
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
        "{:<16}{:>10}{:>10}{:>10}{:>10}{:>10}   (us, {} samples)\n",
        "",
        "min",
        "p50",
        "p99",
        "p99.9",
        "max",
        r.samples()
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
    if !r.rt.changed_during_run.is_empty() {
        let changes: Vec<String> =
            r.rt.changed_during_run
                .iter()
                .map(|c| c.to_string())
                .collect();
        s.push_str(&format!(
            "rt changed during the run: {} (read about once a second)\n",
            changes.join(", ")
        ));
    }
    if !r.rt.pending_signals.is_empty() {
        s.push_str(&format!(
            "signals a plugin raised on the RT thread (blocked there, never acted on): {}\n",
            r.rt.pending_signals.join(", ")
        ));
    }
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
    if let Some(ns) = r.sync_ns {
        s.push_str(&format!(
            "logs synced to disk (fdatasync, folder fsync) in {:.2} ms\n",
            ns as f64 / 1e6
        ));
    }
    if let Some(st) = r.steal_ns {
        s.push_str(&format!(
            "host steal time during the run: {} ms (/proc/stat counts it in 10 ms ticks)\n",
            st / 1_000_000
        ));
    }
    if let Some(sc) = scenario_words(r) {
        s.push_str(&format!("scenario: {sc}\n"));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The manual's table of stop reasons (`docs/src/faults.md`) is [`STOP_REASONS`], value
    /// for value and in order.
    #[test]
    fn the_readme_lists_every_stop_reason_with_its_exit_status() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/src/faults.md");
        let readme = std::fs::read_to_string(path).expect("docs/src/faults.md");
        let table: Vec<(String, String)> = readme
            .lines()
            .skip_while(|l| !l.starts_with("| `stop_reason` |"))
            .skip(2)
            .take_while(|l| l.starts_with('|'))
            .map(|l| {
                let cells: Vec<&str> = l.split('|').map(str::trim).collect();
                (cells[1].trim_matches('`').to_string(), cells[2].to_string())
            })
            .collect();
        let code: Vec<(String, String)> = STOP_REASONS
            .iter()
            .map(|(k, s, _)| (k.to_string(), s.to_string()))
            .collect();
        assert_eq!(table, code);
    }
}
