//! `rt-runner bench`: cyclictest's measurement, taken on the executive's own cycle.
//!
//! The run goes through exactly the code path of `rt-runner run`: [`Libraries::load`],
//! [`Supervisor::new`], [`Supervisor::initialize`], then [`engine::execute`] with a
//! [`Logger`] whose [`Stats`] collect the wake-up latencies (no log files). The plugins are
//! the built-in no-op library ([`NOOP_LIBRARY`], `c/trivial.c`), or the user's.
//!
//! The options and the output are cyclictest 2.4's, so that scripts that parse cyclictest
//! parse this unchanged: the summary line `T: 0 (tid) P:.. I:.. C:.. Min:.. Act:.. Avg:..
//! Max:..`, the `-h` histogram with its `#` trailer, and the `--json` file with cyclictest's
//! keys plus `overflows`, `skipped_periods`, `p50`, `p99`, `p999` and `steal_ns`.
//!
//! What a latency is: the time from the release `t_k = t0 + k*T` to the wake-up read of
//! CLOCK_MONOTONIC, truncated to whole µs (or ns with `-N`), as cyclictest measures it.

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use rt_core::cycle::{Backpressure, LoopConfig, NanPolicy, Order, Overrun, Status};
use rt_core::os::{self, Policy};
use rt_core::ring::SlotLayout;
use rt_core::supervisor::{InitialMeasurement, Libraries, PluginPaths, Supervisor};

use crate::cli::exit::{Exit, ExitCode};
use crate::cli::LibraryArgs;
use crate::config::{self, Overrides};
use crate::logs::logger::{Logger, Outputs, Stats};
use crate::report::{self, Dist};
use crate::run::engine::{self, Emergency, RtSettings};

/// The built-in no-op plugins: `c/trivial.c` compiled by the build script into one shared
/// library that implements all four interfaces with a few arithmetic operations each.
pub static NOOP_LIBRARY: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/libnoop.so"));

/// cyclictest's largest histogram (`HIST_MAX`); a larger `-h` is cut to it, as cyclictest does.
pub const MAX_HISTOGRAM: usize = 1_000_000;

/// The options of `rt-runner bench`: cyclictest's letters and meanings. `-h` is the
/// histogram, as in cyclictest; help is `--help`.
#[derive(Debug, Clone, clap::Args)]
#[command(disable_help_flag = true)]
pub struct BenchArgs {
    /// Print help (-h is the histogram, as in cyclictest).
    #[arg(long, action = clap::ArgAction::Help)]
    pub help: Option<bool>,
    /// Sample period in µs.
    #[arg(short = 'i', long, value_name = "US", default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000_000))]
    pub interval: u64,
    /// SCHED_FIFO priority of the RT thread; 0 runs it under SCHED_OTHER. Without the
    /// privilege for SCHED_FIFO the run falls back to SCHED_OTHER with one warning.
    #[arg(short = 'p', long, value_name = "N", default_value_t = 80,
          value_parser = clap::value_parser!(i32).range(0..=99))]
    pub priority: i32,
    /// Pin the RT thread to this CPU (default: the first CPU of the process's affinity
    /// mask, which is what cyclictest does for its thread 0). The logger thread runs on
    /// another CPU.
    #[arg(short = 'a', long, value_name = "CPU")]
    pub affinity: Option<usize>,
    /// Lock current and future memory (mlockall) before the cycle starts.
    #[arg(short = 'm', long)]
    pub mlockall: bool,
    /// Stop after this time: seconds, or a number with suffix s, m, h or d.
    #[arg(short = 'D', long, value_name = "TIME", value_parser = parse_duration)]
    pub duration: Option<u64>,
    /// Stop after this many cycles (0 = until -D or SIGINT).
    #[arg(short = 'l', long, value_name = "N", default_value_t = 0)]
    pub loops: u64,
    /// Print a latency histogram of MAX_US 1-µs buckets after the run (1-ns buckets with
    /// -N, as in cyclictest); 0 = none.
    #[arg(short = 'h', long, value_name = "MAX_US", default_value_t = 0)]
    pub histogram: usize,
    /// Print only the summary at the end (with -h: only the histogram).
    #[arg(short = 'q', long)]
    pub quiet: bool,
    /// Figures in ns instead of µs (cyclictest -N): the summary, the histogram's buckets
    /// and its limit, the JSON's min, max, avg and histogram.
    #[arg(short = 'N', long)]
    pub nsecs: bool,
    /// Write the results to FILE as JSON: cyclictest's keys plus overflows,
    /// skipped_periods, deadline_misses, ring_dropped, min_ns, max_ns, p50, p99, p999 (ns)
    /// and steal_ns.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Do not hold /dev/cpu_dma_latency at 0 during the run (cyclictest --laptop).
    #[arg(long)]
    pub laptop: bool,
    /// The model library (with --optimizer, --observer and --simulation: all four or none).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// The optimizer, observer and simulation libraries.
    #[command(flatten)]
    pub libraries: LibraryArgs,
    /// Take the plugins from a run file: its plugins table (and its env table); nothing
    /// else of the file is used.
    #[arg(long, value_name = "FILE",
          conflicts_with_all = ["model", "optimizer", "observer", "simulation"])]
    pub config: Option<PathBuf>,
}

/// Parses cyclictest's `-D`: whole seconds, optionally followed by `s`, `m`, `h` or `d`.
fn parse_duration(s: &str) -> Result<u64, String> {
    let digits = s.find(|c: char| !c.is_ascii_digit()).unwrap_or(s.len());
    let (num, suffix) = s.split_at(digits);
    let bad = || format!("{s:?}: expected seconds, optionally with the suffix s, m, h or d");
    let n: u64 = num.parse().map_err(|_| bad())?;
    let unit = match suffix {
        "" | "s" | "S" => 1,
        "m" | "M" => 60,
        "h" | "H" => 3600,
        "d" | "D" => 86_400,
        _ => return Err(bad()),
    };
    n.checked_mul(unit).ok_or_else(bad)
}

/// Writes [`NOOP_LIBRARY`] to a file in a scratch folder of its own under
/// [`std::env::temp_dir`], loads it with the normal loader for all four roles, and removes
/// the folder (the mapping stays), also when the write or the load fails.
pub fn load_noop() -> Result<Libraries, String> {
    let scratch = rt_offline::scratch::Scratch::new("runner-noop")?;
    let path = scratch.join("noop.so");
    std::fs::write(&path, NOOP_LIBRARY)
        .and_then(|()| std::fs::File::open(&path)?.sync_all())
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Libraries::load(&PluginPaths::single(&path, &path, &path, &path)).map_err(|e| {
        format!(
            "built-in no-op plugins: {e} (is {} mounted noexec? set TMPDIR)",
            std::env::temp_dir().display()
        )
    })
}

/// The plugins of a bench run: the user's (all four flags, or a run file), else `None` for
/// the built-in ones. A run file's `[env]` is set here, before anything is loaded.
fn user_plugins(a: &BenchArgs) -> Result<Option<PluginPaths>, Exit> {
    if let Some(file) = &a.config {
        let cfg = config::load(file, &Overrides::default())
            .map_err(|e| Exit::new(ExitCode::Config, e.0))?;
        for (k, v) in &cfg.env {
            std::env::set_var(k, v);
        }
        return Ok(Some(cfg.plugins));
    }
    let l = &a.libraries;
    match (&a.model, &l.optimizer, &l.observer, &l.simulation) {
        (None, None, None, None) => Ok(None),
        (Some(m), Some(o), Some(b), Some(s)) => Ok(Some(PluginPaths::single(m, o, b, s))),
        _ => Err(Exit::new(
            ExitCode::Usage,
            "bench: give all four of --model, --optimizer, --observer and --simulation, or --config, or none for the built-in no-op plugins",
        )),
    }
}

/// cyclictest's per-thread figures, in its unit (µs, or ns with `-N`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Figures {
    cycles: u64,
    min: u64,
    act: u64,
    avg: u64,
    max: u64,
    /// The exact mean in the same unit, for the JSON's `avg` (`%.2f`).
    mean: f64,
}

impl Figures {
    fn of(s: &Stats) -> Self {
        let unit = s.bucket_ns.max(1);
        let cycles = s.records;
        Figures {
            cycles,
            // cyclictest starts its minimum at 1000000 and prints that without samples.
            min: if cycles == 0 {
                1_000_000
            } else {
                s.min_latency_ns / unit
            },
            act: s.last_latency_ns / unit,
            avg: if cycles == 0 {
                0
            } else {
                (s.sum_latency_buckets / u128::from(cycles)) as u64
            },
            max: s.max_latency_ns / unit,
            mean: if cycles == 0 {
                0.0
            } else {
                s.sum_latency_buckets as f64 / cycles as f64
            },
        }
    }
}

/// The summary line, without its newline: cyclictest's
/// `"T:%2d (%5d) P:%2d I:%ld C:%7lu Min:%7ld Act:%5ld Avg:%5ld Max:%8ld"` (with `-N`, Act and
/// Avg are `%8ld`).
fn summary_line(tid: i64, priority: i32, interval_us: u64, f: &Figures, nsecs: bool) -> String {
    if nsecs {
        format!(
            "T:{:2} ({:5}) P:{:2} I:{} C:{:7} Min:{:7} Act:{:8} Avg:{:8} Max:{:8}",
            0, tid, priority, interval_us, f.cycles, f.min, f.act, f.avg, f.max
        )
    } else {
        format!(
            "T:{:2} ({:5}) P:{:2} I:{} C:{:7} Min:{:7} Act:{:5} Avg:{:5} Max:{:8}",
            0, tid, priority, interval_us, f.cycles, f.min, f.act, f.avg, f.max
        )
    }
}

/// The `-h` output, as cyclictest prints it for one thread: the rows, the `#` trailer and
/// the empty line that ends it.
fn histogram_text(s: &Stats, f: &Figures) -> String {
    let mut out = String::with_capacity(14 * s.us_buckets.len() + 512);
    out.push_str("# Histogram\n");
    let mut total: u64 = 0;
    for (i, &n) in s.us_buckets.iter().enumerate() {
        out.push_str(&format!("{i:06} {n:06}\n"));
        total += n;
    }
    out.push_str(&format!("# Total: {total:09}\n"));
    out.push_str(&format!("# Min Latencies: {:05}\n", f.min));
    out.push_str(&format!("# Avg Latencies: {:05}\n", f.avg));
    out.push_str(&format!("# Max Latencies: {:05}\n", f.max));
    out.push_str(&format!("# Histogram Overflows: {:05}\n", s.us_overflows));
    out.push_str("# Histogram Overflow at cycle number:\n");
    out.push_str("# Thread 0:");
    // cyclictest keeps as many overflow cycle numbers as the histogram has buckets.
    let shown = s.overflow_cycles.len().min(s.us_buckets.len());
    for c in &s.overflow_cycles[..shown] {
        out.push_str(&format!(" {c:05}"));
    }
    if (shown as u64) < s.us_overflows {
        out.push_str(&format!(" # {:05} others", s.us_overflows - shown as u64));
    }
    out.push_str("\n\n");
    out
}

/// cyclictest's `policy: ...: loadavg: ...` line and the empty line after it.
fn policy_lines(requested: Policy, active: bool) -> String {
    // cyclictest prints "other/other" for SCHED_OTHER (its "forced" SCHED_OTHER) and
    // "fifo" when SCHED_FIFO is in effect; "fifo/other" is our fallback without privilege.
    let policy = match (requested, active) {
        (Policy::Other, _) => "other/other",
        (Policy::Fifo, true) => "fifo",
        (Policy::Fifo, false) => "fifo/other",
        (Policy::RoundRobin, true) => "rr",
        (Policy::RoundRobin, false) => "rr/other",
    };
    let loadavg = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    format!(
        "policy: {policy}: loadavg: {}          \n\n",
        loadavg.trim_end()
    )
}

/// An RFC 2822 date as cyclictest writes it (`%a, %d %b %Y %T %z`), in UTC.
fn rfc2822_utc(t: SystemTime) -> String {
    const DAYS: [&str; 7] = ["Thu", "Fri", "Sat", "Sun", "Mon", "Tue", "Wed"];
    const MONTHS: [&str; 12] = [
        "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
    ];
    let secs = t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = crate::logs::trace::civil_from_days(days as i64);
    format!(
        "{}, {d:02} {} {y} {:02}:{:02}:{:02} +0000",
        DAYS[(days % 7) as usize],
        MONTHS[(m - 1) as usize],
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn read_trimmed(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim_end().to_string())
}

/// The NUMA node of `cpu` from sysfs (0 when the kernel has no NUMA information).
fn numa_node(cpu: usize) -> i64 {
    std::fs::read_dir(format!("/sys/devices/system/cpu/cpu{cpu}"))
        .ok()
        .and_then(|dir| {
            dir.filter_map(Result::ok).find_map(|e| {
                e.file_name()
                    .to_str()
                    .and_then(|n| n.strip_prefix("node"))
                    .and_then(|n| n.parse().ok())
            })
        })
        .unwrap_or(0)
}

/// What the JSON file reports besides the statistics.
struct JsonRun<'a> {
    cmdline: String,
    start: SystemTime,
    end: SystemTime,
    return_code: i32,
    nsecs: bool,
    cpu: Option<usize>,
    skipped_periods: u64,
    deadline_misses: u64,
    ring_dropped: u64,
    steal_ns: Option<u64>,
    warnings: &'a [String],
    memory_locked: bool,
}

fn json_string(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

/// The `--json` file: cyclictest's layout and keys, then ours.
fn json_text(s: &Stats, f: &Figures, r: &JsonRun<'_>) -> String {
    let sys = |p: &str| json_string(&read_trimmed(p).unwrap_or_default());
    let realtime = read_trimmed("/sys/kernel/realtime").is_some_and(|v| v == "1");
    let machine =
        read_trimmed("/proc/sys/kernel/arch").unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let mut j = String::new();
    j.push_str("{\n  \"file_version\": 1,\n");
    j.push_str(&format!("  \"cmdline:\": {},\n", json_string(&r.cmdline)));
    j.push_str(&format!(
        "  \"start_time\": {},\n",
        json_string(&rfc2822_utc(r.start))
    ));
    j.push_str(&format!(
        "  \"end_time\": {},\n",
        json_string(&rfc2822_utc(r.end))
    ));
    j.push_str(&format!("  \"return_code\": {},\n", r.return_code));
    j.push_str("  \"sysinfo\": {\n");
    j.push_str(&format!(
        "    \"sysname\": {},\n",
        sys("/proc/sys/kernel/ostype")
    ));
    j.push_str(&format!(
        "    \"nodename\": {},\n",
        sys("/proc/sys/kernel/hostname")
    ));
    j.push_str(&format!(
        "    \"release\": {},\n",
        sys("/proc/sys/kernel/osrelease")
    ));
    j.push_str(&format!(
        "    \"version\": {},\n",
        sys("/proc/sys/kernel/version")
    ));
    j.push_str(&format!("    \"machine\": {},\n", json_string(&machine)));
    j.push_str(&format!(
        "    \"realtime\": {}\n  }},\n",
        u8::from(realtime)
    ));
    j.push_str("  \"num_threads\": 1,\n");
    j.push_str(&format!("  \"resolution_in_ns\": {},\n", u8::from(r.nsecs)));
    j.push_str("  \"thread\": {\n    \"0\": {\n      \"histogram\": {");
    let mut first = true;
    for (i, &n) in s.us_buckets.iter().enumerate() {
        if n == 0 {
            continue;
        }
        j.push_str(if first { "\n" } else { ",\n" });
        j.push_str(&format!("        \"{i}\": {n}"));
        first = false;
    }
    if !first {
        j.push('\n');
    }
    j.push_str("      },\n");
    j.push_str(&format!("      \"cycles\": {},\n", f.cycles));
    j.push_str(&format!("      \"min\": {},\n", f.min));
    j.push_str(&format!("      \"max\": {},\n", f.max));
    j.push_str(&format!("      \"avg\": {:.2},\n", f.mean));
    j.push_str(&format!(
        "      \"cpu\": {},\n",
        r.cpu.map_or(-1, |c| c as i64)
    ));
    j.push_str(&format!(
        "      \"node\": {}\n    }}\n  }},\n",
        r.cpu.map_or(0, numa_node)
    ));
    // What cyclictest lacks; p50, p99, p999, min_ns and max_ns are ns whatever -N says.
    let d = Dist::of(&s.wake_latency);
    // Without -h there is no histogram and nothing overflows it (cyclictest prints 0).
    let overflows = if s.us_buckets.is_empty() {
        0
    } else {
        s.us_overflows
    };
    j.push_str(&format!("  \"overflows\": {overflows},\n"));
    j.push_str(&format!("  \"skipped_periods\": {},\n", r.skipped_periods));
    j.push_str(&format!("  \"deadline_misses\": {},\n", r.deadline_misses));
    j.push_str(&format!("  \"ring_dropped\": {},\n", r.ring_dropped));
    let (min_ns, max_ns) = if s.records == 0 {
        (0, 0)
    } else {
        (s.min_latency_ns, s.max_latency_ns)
    };
    j.push_str(&format!("  \"min_ns\": {min_ns},\n"));
    j.push_str(&format!("  \"max_ns\": {max_ns},\n"));
    // hdrhistogram answers with the top of a value's bucket (3 significant digits), which
    // can lie above the largest sample: cut at the maximum.
    j.push_str(&format!("  \"p50\": {},\n", d.p50.min(max_ns)));
    j.push_str(&format!("  \"p99\": {},\n", d.p99.min(max_ns)));
    j.push_str(&format!("  \"p999\": {},\n", d.p999.min(max_ns)));
    j.push_str(&format!(
        "  \"steal_ns\": {},\n",
        r.steal_ns.map_or("null".to_string(), |v| v.to_string())
    ));
    j.push_str(&format!("  \"memory_locked\": {},\n", r.memory_locked));
    j.push_str(&format!(
        "  \"warnings\": {},\n",
        serde_json::to_string(r.warnings).expect("strings serialise")
    ));
    j.push_str(&format!(
        "  \"rt_runner_version\": {}\n}}\n",
        json_string(env!("CARGO_PKG_VERSION"))
    ));
    j
}

/// Runs `rt-runner bench`; prints the results and returns what is left for stdout.
pub fn run(a: &BenchArgs, argv: &[String]) -> Result<String, Exit> {
    let histogram = a.histogram.min(MAX_HISTOGRAM);
    let period_ns = a.interval * 1000;
    if let Some(cpu) = a.affinity {
        if !os::allowed_cpus().contains(&cpu) {
            return Err(Exit::new(
                ExitCode::Usage,
                format!("bench: -a {cpu}: CPU {cpu} is not in this process's affinity mask"),
            ));
        }
    }

    let libs = match user_plugins(a)? {
        Some(paths) => {
            Libraries::load(&paths).map_err(|e| Exit::new(ExitCode::Config, e.to_string()))?
        }
        None => load_noop().map_err(|e| Exit::new(ExitCode::Config, e))?,
    };
    let mut sup = Supervisor::new(libs).map_err(Exit::from)?;
    sup.initialize(InitialMeasurement::SimStep)
        .map_err(Exit::from)?;

    let loop_cfg = LoopConfig {
        order: Order::Spec,
        period_ns,
        steps: (a.loops > 0).then_some(a.loops),
        duration_ns: a
            .duration
            .filter(|&d| d > 0)
            .map(|d| d.saturating_mul(1_000_000_000)),
        // Like cyclictest: after a late wake-up, go on with the next period in the future.
        overrun: Overrun::Skip,
        nan: NanPolicy::Stop,
        backpressure: Backpressure::Drop,
        cpu_time: false,
        details_horizon: 0,
        start_delay_ns: if period_ns == 0 {
            0
        } else {
            period_ns.max(1_000_000)
        },
        true_values: true,
    };
    let mut stats = Stats::new(histogram);
    stats.bucket_ns = if a.nsecs { 1 } else { 1000 };
    let mut logger = Logger {
        outputs: Outputs::default(),
        stats,
        order: loop_cfg.order.calls(),
        layout: SlotLayout {
            nx: sup.counts.states,
            ny: sup.counts.outputs,
            nu: sup.counts.inputs,
            np: sup.counts.parameters,
            details_horizon: 0,
        },
        last_step: None,
        figures: None,
    };
    // What the run cannot get without privilege is found out here, so that it gives one
    // warning line, and the engine is asked only for what it will get.
    let requested = if a.priority > 0 {
        Policy::Fifo
    } else {
        Policy::Other
    };
    let mut warnings = Vec::new();
    let fifo = requested == Policy::Fifo && {
        let probe = std::thread::spawn({
            let priority = a.priority;
            move || os::set_current_thread_policy(Policy::Fifo, priority)
        });
        match probe.join().expect("policy probe thread") {
            Ok(()) => true,
            Err(e) => {
                warnings.push(format!(
                    "cannot set SCHED_FIFO priority {} ({e}); running under SCHED_OTHER",
                    a.priority
                ));
                false
            }
        }
    };
    let hold_dma_latency = !a.laptop
        && match OpenOptions::new().write(true).open("/dev/cpu_dma_latency") {
            Ok(_) => true,
            Err(e) => {
                warnings.push(format!("cannot hold /dev/cpu_dma_latency at 0: {e}"));
                false
            }
        };
    let mut memory_locked = false;
    if a.mlockall {
        os::raise_memlock_limit();
        match os::lock_memory() {
            Ok(()) => memory_locked = true,
            Err(e) => warnings.push(format!(
                "mlockall failed ({e}); running with unlocked memory"
            )),
        }
    }
    if !warnings.is_empty() {
        crate::cli::console::warning(&warnings.join("; "));
    }
    let rt = RtSettings {
        policy: if fifo { Policy::Fifo } else { Policy::Other },
        priority: if fifo { a.priority } else { 0 },
        cpu: a.affinity.or_else(|| os::allowed_cpus().first().copied()),
        // Locked above (MCL_CURRENT | MCL_FUTURE also covers what the engine allocates).
        lock_memory: false,
        require_rt: false,
        hold_dma_latency,
        rates: rt_core::rates::Rates::default(),
    };
    let status = Status::default();
    let start = SystemTime::now();
    let steal0 = report::steal_ns_now();
    let on_abnormal = |_: &mut Logger,
                       _: engine::Abnormal,
                       _: Option<(rt_core::ring::PluginFn, u64)>,
                       _: &[engine::RateOutcome]| {};
    let outcome = engine::execute(
        &mut sup,
        &loop_cfg,
        &rt,
        &mut logger,
        &status,
        // Stdout is cyclictest's: the live status line goes to stderr.
        if crate::logs::logger::live_to_stderr_wanted() {
            crate::logs::logger::LiveTo::Stderr
        } else {
            crate::logs::logger::LiveTo::Off
        },
        &Emergency {
            watchdog_ns: None,
            on_abnormal: &on_abnormal,
        },
        Default::default(),
    )
    .map_err(|e| Exit::new(ExitCode::Config, e.0))?;
    let steal1 = report::steal_ns_now();
    let end = SystemTime::now();

    // The engine printed its own warnings (RT throttling) as they happened.
    warnings.extend(outcome.rt.warnings.iter().cloned());

    let stats = &logger.stats;
    let figures = Figures::of(stats);
    let normal = outcome.summary.stop.is_normal();
    if let Some(path) = &a.json {
        let text = json_text(
            stats,
            &figures,
            &JsonRun {
                cmdline: argv.join(" "),
                start,
                end,
                return_code: i32::from(!normal),
                nsecs: a.nsecs,
                cpu: outcome.rt.cpu,
                skipped_periods: outcome.summary.skipped,
                deadline_misses: outcome.summary.misses,
                ring_dropped: outcome.summary.dropped,
                steal_ns: steal0.zip(steal1).map(|(a, b)| b.saturating_sub(a)),
                warnings: &warnings,
                memory_locked,
            },
        );
        write_json(path, &text)?;
    }

    // Stdout stays cyclictest's; what cyclictest has no line for goes to stderr.
    crate::cli::console::err_line(&format!(
        "rt-runner: bench: {} skipped periods, {} deadline misses",
        outcome.summary.skipped, outcome.summary.misses
    ));
    let mut out = String::new();
    if outcome.rt.dma_latency_held {
        out.push_str("# /dev/cpu_dma_latency set to 0us\n");
    }
    let line = summary_line(
        outcome.rt.rt_tid,
        if outcome.rt.active {
            outcome.rt.priority
        } else {
            0
        },
        a.interval,
        &figures,
        a.nsecs,
    );
    if !a.quiet {
        out.push_str(&policy_lines(requested, fifo && outcome.rt.active));
        out.push_str(&line);
        out.push('\n');
    } else if histogram == 0 {
        out.push_str(&line);
        out.push('\n');
    }
    if histogram > 0 {
        out.push_str(&histogram_text(stats, &figures));
    }
    if normal {
        Ok(out)
    } else {
        crate::cli::console::out(&out)?;
        Err(Exit::new(
            ExitCode::Failed,
            format!("stopped: {}", outcome.summary.stop),
        ))
    }
}

fn write_json(path: &Path, text: &str) -> Result<(), Exit> {
    std::fs::write(path, text).map_err(|e| {
        Exit::new(
            ExitCode::Failed,
            format!("cannot write {}: {e}", path.display()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_core::ring::{Call, CycleRecord};

    fn stats_with(latencies_ns: &[u64], buckets: usize, bucket_ns: u64) -> Stats {
        let mut s = Stats::new(buckets);
        s.bucket_ns = bucket_ns;
        for (i, &lat) in latencies_ns.iter().enumerate() {
            let release = 1_000_000 * (i as u64 + 1);
            s.add(
                &CycleRecord {
                    step: i as u64,
                    release_ns: release,
                    wake_ns: release + lat,
                    end_ns: release + lat + 500,
                    done_ns: release + lat + 600,
                    ..Default::default()
                },
                Call::Obs,
            );
        }
        s
    }

    #[test]
    fn durations_take_cyclictest_suffixes() {
        assert_eq!(parse_duration("30"), Ok(30));
        assert_eq!(parse_duration("30s"), Ok(30));
        assert_eq!(parse_duration("2m"), Ok(120));
        assert_eq!(parse_duration("1h"), Ok(3600));
        assert_eq!(parse_duration("1d"), Ok(86_400));
        assert!(parse_duration("1x").is_err());
        assert!(parse_duration("s").is_err());
        assert!(parse_duration("-1").is_err());
    }

    #[test]
    fn summary_line_has_cyclictest_widths() {
        let s = stats_with(&[21_900, 25_000, 131_400], 0, 1000);
        let f = Figures::of(&s);
        // Each latency truncated to µs first, as cyclictest does: (21 + 25 + 131) / 3 = 59.
        assert_eq!(
            summary_line(19947, 80, 1000, &f, false),
            "T: 0 (19947) P:80 I:1000 C:      3 Min:     21 Act:  131 Avg:   59 Max:     131"
        );
        let s = stats_with(&[21_338, 23_386], 0, 1);
        assert_eq!(
            summary_line(23887, 80, 1000, &Figures::of(&s), true),
            "T: 0 (23887) P:80 I:1000 C:      2 Min:  21338 Act:   23386 Avg:   22362 Max:   23386"
        );
    }

    #[test]
    fn histogram_matches_cyclictest_layout() {
        let s = stats_with(&[500, 1_500, 1_900, 3_000, 7_000], 3, 1000);
        let text = histogram_text(&s, &Figures::of(&s));
        assert_eq!(
            text,
            "# Histogram\n000000 000001\n000001 000002\n000002 000000\n# Total: 000000003\n\
             # Min Latencies: 00000\n# Avg Latencies: 00002\n# Max Latencies: 00007\n\
             # Histogram Overflows: 00002\n# Histogram Overflow at cycle number:\n\
             # Thread 0: 00003 00004\n\n"
        );
        // More overflows than buckets: cyclictest lists as many as it has buckets.
        let s = stats_with(&[5_000, 6_000, 7_000, 8_000], 2, 1000);
        let text = histogram_text(&s, &Figures::of(&s));
        assert!(
            text.ends_with("# Thread 0: 00000 00001 # 00002 others\n\n"),
            "{text}"
        );
    }

    #[test]
    fn json_has_cyclictest_keys_and_ours() {
        let s = stats_with(&[21_900, 25_000, 131_400], 200, 1000);
        let f = Figures::of(&s);
        let text = json_text(
            &s,
            &f,
            &JsonRun {
                cmdline: "rt-runner bench \"x\"".into(),
                start: UNIX_EPOCH,
                end: UNIX_EPOCH,
                return_code: 0,
                nsecs: false,
                cpu: Some(0),
                skipped_periods: 1,
                deadline_misses: 2,
                ring_dropped: 0,
                steal_ns: Some(10),
                warnings: &[],
                memory_locked: false,
            },
        );
        let v: serde_json::Value = serde_json::from_str(&text).expect(&text);
        assert_eq!(v["start_time"], "Thu, 01 Jan 1970 00:00:00 +0000");
        assert_eq!(v["thread"]["0"]["histogram"]["21"], 1);
        assert_eq!(v["thread"]["0"]["histogram"]["131"], 1);
        assert_eq!(v["thread"]["0"]["cycles"], 3);
        assert_eq!(v["thread"]["0"]["avg"], 59.0);
        assert_eq!(v["overflows"], 0);
        assert_eq!(v["skipped_periods"], 1);
        assert_eq!(v["steal_ns"], 10);
        assert!(v["p50"].as_u64().unwrap() >= 25_000);
    }

    #[test]
    fn dates_are_rfc2822() {
        let t = UNIX_EPOCH + std::time::Duration::from_secs(1_797_080_822);
        assert_eq!(rfc2822_utc(t), "Sat, 12 Dec 2026 13:07:02 +0000");
    }
}
