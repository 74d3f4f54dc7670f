//! `rt-runner report RUN_DIR`, and the plots and `report.html` that every run writes.
//!
//! A run folder's files are enough to inspect the run later or on another machine:
//! `report.json` is rebuilt from `timing.csv` with the same statistics code the logger uses
//! ([`Stats`], [`report::build`]); what cannot be rebuilt from the files (the plugins, the RT
//! settings, the stop reason, the scenario, the order and the overrun policy) is kept from
//! the existing `report.json` when there is one. The plots (see [`crate::report::plots`]) come from
//! `timing.csv`, `GEMSTrace.log` and `truth.csv`; `report.html` shows the summary table and
//! the plots on one page.
//!
//! Errors name the file and, for a malformed line, the line.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use rt_core::cycle::{Order, RunSummary, StopReason};
use rt_core::ring::{Call, CycleRecord};
use serde_json::Value;

use crate::logs::logger::{self, Stats, TIMING_HEADER, TIMING_LAYOUT, TIMING_LAYOUT_PREFIX};
use crate::report::model::RtReport;
use crate::report::plots::{self, Envelope, Named, TimingSeries, Trajectories, ENVELOPE_BUCKETS};
use crate::report::{self, Dist, Report};
use crate::shell::exit::{Exit, ExitCode};

/// `rt-runner report RUN_DIR`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// The run folder (with timing.csv; GEMSTrace.log, truth.csv and report.json when present).
    pub run_dir: PathBuf,
}

fn bad(path: &Path, line: usize, what: impl std::fmt::Display) -> Exit {
    Exit::new(
        ExitCode::Config,
        format!("{}:{line}: {what}", path.display()),
    )
}

fn unreadable(path: &Path, e: std::io::Error) -> Exit {
    Exit::new(
        ExitCode::Config,
        format!("{}: cannot read: {e}", path.display()),
    )
}

/// A file's lines, read into one buffer that each line reuses (`std::io::Lines` allocates a
/// `String` a line, which was most of the time spent reading a long run's files).
struct Lines<'p> {
    reader: BufReader<Box<dyn std::io::Read + Send>>,
    buf: String,
    n: usize,
    path: &'p Path,
}

impl<'p> Lines<'p> {
    fn open(path: &'p Path) -> Result<Self, Exit> {
        // A file, or a folder of Parquet parts read as the same CSV text.
        let f = rt_columnar::open_path(path).map_err(|e| unreadable(path, e))?;
        Ok(Lines {
            reader: BufReader::with_capacity(1 << 16, f),
            buf: String::new(),
            n: 0,
            path,
        })
    }

    /// The next line and its number (from 1), without its `\n` or `\r\n` (as
    /// `std::io::Lines`); `None` at the end of the file.
    fn next_line(&mut self) -> Result<Option<(usize, &str)>, Exit> {
        self.buf.clear();
        let read = self
            .reader
            .read_line(&mut self.buf)
            .map_err(|e| unreadable(self.path, e))?;
        if read == 0 {
            return Ok(None);
        }
        self.n += 1;
        let mut line = self.buf.as_str();
        if let Some(l) = line.strip_suffix('\n') {
            line = l.strip_suffix('\r').unwrap_or(l);
        }
        Ok(Some((self.n, line)))
    }
}

/// A line for an error message: at most 60 characters of it.
fn snippet(line: &str) -> String {
    let mut s: String = line.chars().take(60).collect();
    if s.len() < line.len() {
        s.push_str("...");
    }
    format!("{s:?}")
}

/// What `timing.csv` gives.
#[derive(Debug, Clone)]
pub struct TimingData {
    /// The histograms, built as the logger builds them.
    pub stats: Stats,
    /// The per-step series for the timeline.
    pub series: TimingSeries,
    /// The sample period: from `report.json`, else inferred from the release times.
    pub period_ns: u64,
    /// Cycle records in the file.
    pub records: u64,
    /// The last step in the file.
    pub last_step: Option<u64>,
    /// Records flagged with a non-finite value.
    pub nan_flagged: u64,
    /// The first call of the order, for the first-call offset.
    pub first_call: Call,
}

impl TimingData {
    /// Nothing yet, for records of a run of period `period_ns` whose order starts with
    /// `first_call`.
    pub fn new(period_ns: u64, first_call: Call) -> Self {
        // As the logger of `rt-runner run` builds them (it also records the near-zero wake
        // latency of a free-run cycle, whose release is its start), so that a rebuilt report
        // equals the original.
        TimingData {
            stats: Stats::new(0),
            series: TimingSeries::new(period_ns),
            period_ns,
            records: 0,
            last_step: None,
            nan_flagged: 0,
            first_call,
        }
    }

    /// Adds one cycle's record, a line of `timing.csv`.
    pub fn add(&mut self, r: &CycleRecord) {
        self.stats.add(r, self.first_call);
        self.series.add(r);
        self.records = self.stats.records;
        self.last_step = Some(r.step);
        self.nan_flagged += u64::from(r.flags & rt_core::ring::flags::NAN != 0);
    }
}

/// Reads `timing.csv`, line by line: the layout line (`# rt-runner timing.csv layout N`,
/// which must name [`TIMING_LAYOUT`]; a file without it is taken as layout 1, whose columns
/// files had before the line was written), the column names, then the records.
fn timing_lines(
    path: &Path,
    mut f: impl FnMut(usize, &CycleRecord) -> Result<(), Exit>,
) -> Result<(), Exit> {
    let mut prev: Option<u64> = None;
    let mut header_seen = false;
    let mut layout = 1;
    let mut lines = Lines::open(path)?;
    while let Some((n, line)) = lines.next_line()? {
        if n == 1 {
            if let Some(v) = line.strip_prefix(TIMING_LAYOUT_PREFIX) {
                match v.trim().parse::<u32>() {
                    Ok(known) if logger::timing_header_of(known).is_some() => {
                        layout = known;
                        continue;
                    }
                    Ok(other) => {
                        return Err(bad(
                            path,
                            n,
                            format!(
                                "timing.csv layout {other}; this rt-runner reads layouts 1 to {TIMING_LAYOUT}{}",
                                if other > TIMING_LAYOUT {
                                    " (the file was written by a newer rt-runner)"
                                } else {
                                    ""
                                }
                            ),
                        ))
                    }
                    Err(_) => return Err(bad(path, n, format!("not a layout number: {}", snippet(line)))),
                }
            }
        }
        if !header_seen {
            let header = logger::timing_header_of(layout).unwrap_or(TIMING_HEADER);
            if line.trim_end() != header.trim_end() {
                return Err(bad(
                    path,
                    n,
                    format!(
                        "not the timing.csv header of layout {layout} (expected {}): {}",
                        snippet(header.trim_end()),
                        snippet(line)
                    ),
                ));
            }
            header_seen = true;
            continue;
        }
        let r = logger::parse_timing(line).ok_or_else(|| {
            bad(
                path,
                n,
                format!(
                    "malformed timing record (expected {} unsigned integers): {}",
                    if layout == 1 { 17 } else { 19 },
                    snippet(line)
                ),
            )
        })?;
        if prev.is_some_and(|p| r.step <= p) {
            return Err(bad(
                path,
                n,
                format!("step {} after step {}", r.step, prev.unwrap_or(0)),
            ));
        }
        prev = Some(r.step);
        f(n, &r)?;
    }
    Ok(())
}

/// The period from the release times: a periodic run releases cycle `k` at `t0 + k·T`,
/// `k` counting executed and skipped periods. 0 when the releases are not on such a grid
/// (free-run, where the release is the cycle's start).
fn infer_period_ns(path: &Path) -> Result<u64, Exit> {
    let mut first: Option<u64> = None; // t0
    let mut last: Option<(u64, u64)> = None; // (step, k)
    let mut period: Option<u64> = None;
    let mut on_grid = true;
    timing_lines(path, |_, r| {
        let k = match last {
            None => 0,
            Some((s, kp)) => kp + (r.step - s) + u64::from(r.skipped_before),
        };
        last = Some((r.step, k));
        let Some(t0) = first else {
            first = Some(r.release_ns);
            return Ok(());
        };
        match period {
            None if r.release_ns > t0 && (r.release_ns - t0) % k == 0 => {
                period = Some((r.release_ns - t0) / k);
            }
            None => on_grid = false,
            Some(t) => on_grid &= r.release_ns == t0 + k * t,
        }
        Ok(())
    })?;
    Ok(period.filter(|_| on_grid).unwrap_or(0))
}

/// Reads `timing.csv` into statistics and series. `period_ns` from `report.json` if known.
pub fn read_timing(
    path: &Path,
    period_ns: Option<u64>,
    first_call: Call,
) -> Result<TimingData, Exit> {
    let period_ns = match period_ns {
        Some(p) => p,
        None => infer_period_ns(path)?,
    };
    let mut t = TimingData::new(period_ns, first_call);
    timing_lines(path, |_, r| {
        t.add(r);
        Ok(())
    })?;
    Ok(t)
}

/// What `GEMSTrace.log` gives: the column names by kind and the series.
#[derive(Debug, Clone)]
pub struct TraceData {
    /// State names.
    pub states: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Parameter names.
    pub parameters: Vec<String>,
    /// The states' and inputs' series.
    pub trajectories: Trajectories,
    /// The state estimates per step, `states.len()` values a step, for the estimate-minus-
    /// truth panel; kept for the first [`ESTIMATES_KEPT`] values only.
    pub estimates: Vec<f64>,
    /// The steps of `estimates`.
    pub estimate_steps: Vec<u64>,
}

/// State values kept from `GEMSTrace.log` for the estimate-minus-truth panel (32 MB).
pub const ESTIMATES_KEPT: usize = 4 << 20;

/// Parses a GEMS value (`%g` output, also `nan`, `-nan`, `inf`).
fn parse_value(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().or_else(|| {
        let t = s.trim_start_matches(['-', '+']);
        t.eq_ignore_ascii_case("nan").then_some(f64::NAN)
    })
}

/// Reads `GEMSTrace.log`.
pub fn read_trace(path: &Path) -> Result<TraceData, Exit> {
    let mut counts: [Option<usize>; 4] = [None; 4];
    let keys = [
        "# number of states:",
        "# number of outputs:",
        "# number of inputs:",
        "# number of parameters:",
    ];
    let mut names: Option<Vec<String>> = None;
    let mut t: Option<Trajectories> = None;
    let mut estimates = Vec::new();
    let mut estimate_steps = Vec::new();
    let mut lines = Lines::open(path)?;
    while let Some((n, line)) = lines.next_line()? {
        let line = line.trim_end_matches('\r');
        if let Some(k) = keys.iter().position(|k| line.starts_with(k)) {
            if t.is_some() {
                // the columns are fixed by the #step line
                return Err(bad(
                    path,
                    n,
                    format!("a count after the #step line: {}", snippet(line)),
                ));
            }
            let v = line[keys[k].len()..].trim();
            counts[k] = Some(
                v.parse()
                    .map_err(|_| bad(path, n, format!("not a count: {}", snippet(line))))?,
            );
            continue;
        }
        if let Some(rest) = line.strip_prefix("#step\t") {
            let all: Vec<String> = rest
                .split('\t')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect();
            let [Some(nx), Some(ny), Some(nu), Some(np)] = counts else {
                return Err(bad(
                    path,
                    n,
                    "#step line before the '# number of states/outputs/inputs/parameters' lines",
                ));
            };
            let columns = [ny, nu, np].iter().try_fold(nx, |a, b| a.checked_add(*b));
            if columns != Some(all.len()) {
                return Err(bad(
                    path,
                    n,
                    format!(
                        "#step names {} columns, the header counts {} states, {ny} outputs, {nu} inputs, {np} parameters",
                        all.len(),
                        nx
                    ),
                ));
            }
            let env = |name: &String| Named {
                name: name.clone(),
                values: Envelope::new(ENVELOPE_BUCKETS),
            };
            t = Some(Trajectories {
                states: all[..nx].iter().map(env).collect(),
                true_states: (0..nx).map(|_| Envelope::new(ENVELOPE_BUCKETS)).collect(),
                outputs: all[nx..nx + ny].iter().map(env).collect(),
                inputs: all[nx + ny..nx + ny + nu].iter().map(env).collect(),
                ..Trajectories::default()
            });
            names = Some(all);
            continue;
        }
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (Some(t), Some(all)) = (t.as_mut(), names.as_ref()) else {
            return Err(bad(path, n, "data row before the #step line"));
        };
        let mut fields = line.split('\t');
        let step: u64 = fields
            .next()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad(path, n, format!("no step number: {}", snippet(line))))?;
        let vals: Vec<&str> = fields.collect();
        let vals = match vals.split_last() {
            Some((&"", rest)) => rest,
            _ => &vals[..],
        };
        if vals.len() != all.len() {
            return Err(bad(
                path,
                n,
                format!(
                    "{} values, the #step line names {}: {}",
                    vals.len(),
                    all.len(),
                    snippet(line)
                ),
            ));
        }
        let nx = t.states.len();
        let ny = counts[1].unwrap_or(0);
        let keep = estimates.len() + nx <= ESTIMATES_KEPT;
        if keep {
            estimate_steps.push(step);
        }
        for (j, s) in vals.iter().enumerate() {
            let v = parse_value(s)
                .ok_or_else(|| bad(path, n, format!("not a number: {}", snippet(s))))?;
            if j < nx {
                t.states[j].values.push(step, v);
                if keep {
                    estimates.push(v);
                }
            } else if j < nx + ny {
                t.outputs[j - nx].values.push(step, v);
            } else if j < nx + ny + t.inputs.len() {
                t.inputs[j - nx - ny].values.push(step, v);
            }
        }
    }
    let (Some(t), Some(all)) = (t, names) else {
        return Err(Exit::new(
            ExitCode::Config,
            format!("{}: no #step line", path.display()),
        ));
    };
    let [nx, ny, nu, _] = counts.map(|c| c.unwrap_or(0));
    Ok(TraceData {
        states: all[..nx].to_vec(),
        outputs: all[nx..nx + ny].to_vec(),
        inputs: all[nx + ny..nx + ny + nu].to_vec(),
        parameters: all[nx + ny + nu..].to_vec(),
        trajectories: t,
        estimates,
        estimate_steps,
    })
}

/// Reads the true states of `truth.csv` into the trace's `true_states`, and the estimate
/// minus the true state into its `errors`: the estimate of step `k + lag` against the true
/// state of step `k` (`trajectories.lag`, see [`Trajectories`]).
pub fn read_truth(path: &Path, trace: &mut TraceData) -> Result<(), Exit> {
    let nx = trace.states.len();
    let lag = trace.trajectories.lag;
    trace.trajectories.errors = (0..nx).map(|_| Envelope::new(ENVELOPE_BUCKETS)).collect();
    let columns = 1 + nx + trace.parameters.len();
    // The state of each field after `step`: by place in the full layout, by name in one
    // that `[record] signals` narrowed (`true_<name>` of the chosen states and parameters).
    let mut state_of: Vec<Option<usize>> = (0..nx).map(Some).collect();
    let mut width = columns;
    let mut lines = Lines::open(path)?;
    while let Some((n, line)) = lines.next_line()? {
        // The header's names may be quoted (RFC 4180); the data lines are numbers.
        let header = if n == 1 {
            crate::logs::csvfmt::fields(line)
        } else {
            Vec::new()
        };
        let fields: Vec<&str> = if n == 1 {
            header.iter().map(String::as_str).collect()
        } else {
            line.split(',').collect()
        };
        if n == 1 && fields.len() != columns && fields.len() > 1 {
            if let Some(narrowed) = narrowed_truth(&fields[1..], trace) {
                state_of = narrowed;
                width = fields.len();
            }
        }
        let expected = width;
        if fields.len() != expected {
            return Err(bad(
                path,
                n,
                format!(
                    "{} columns, expected {expected} (step, {nx} states, {} parameters of GEMSTrace.log)",
                    fields.len(),
                    trace.parameters.len()
                ),
            ));
        }
        if n == 1 {
            if fields[0] != "step" {
                return Err(bad(path, n, "the header does not start with 'step'"));
            }
            continue;
        }
        let step: u64 = fields[0]
            .parse()
            .map_err(|_| bad(path, n, format!("no step number: {}", snippet(line))))?;
        for (k, s) in fields[1..].iter().enumerate() {
            let Some(j) = state_of.get(k).copied().flatten() else {
                continue;
            };
            if s.is_empty() {
                continue;
            }
            let v = parse_value(s)
                .ok_or_else(|| bad(path, n, format!("not a number: {}", snippet(s))))?;
            trace.trajectories.true_states[j].push(step, v);
            if let Ok(i) = trace.estimate_steps.binary_search(&(step + lag)) {
                let x = trace.estimates[i * nx + j];
                trace.trajectories.errors[j].push(step + lag, x - v);
            }
        }
    }
    Ok(())
}

/// The states of a `truth.csv` header narrowed by `[record] signals`, one per field after
/// `step` (`None` for a parameter); `None` when a field names neither a state nor a parameter.
fn narrowed_truth(fields: &[&str], trace: &TraceData) -> Option<Vec<Option<usize>>> {
    let mut used = vec![false; trace.states.len()];
    fields
        .iter()
        .map(|f| {
            let name = f.strip_prefix("true_")?;
            match (0..used.len()).find(|&j| !used[j] && trace.states[j] == name) {
                Some(j) => {
                    used[j] = true;
                    Some(Some(j))
                }
                None => trace.parameters.iter().any(|p| p == name).then_some(None),
            }
        })
        .collect()
}

/// The first call of an order name from `report.json` (`spec` when unknown).
fn first_call(order: &str) -> Call {
    let o = match order {
        "gems" => Order::Gems,
        "io-first" => Order::IoFirst,
        _ => Order::Spec,
    };
    o.calls()[0]
}

/// Writes `dir/name` through a temporary file and a rename, so that a full disk leaves the
/// old file or none, never half a file.
fn write(dir: &Path, name: &str, text: &str) -> Result<(), Exit> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Exit::new(
                ExitCode::Failed,
                format!("cannot write {}: {e}", path.display()),
            )
        })
}

fn plot_exit(name: &str, e: plots::PlotError) -> Exit {
    Exit::new(ExitCode::Failed, format!("{name}: cannot draw: {e}"))
}

/// Writes the four plots and `report.html` into the run folder of a finished run, from its
/// files. A missing `timing.csv` or `GEMSTrace.log` gives plots that say so.
pub fn write_figures(dir: &Path, rep: &Report) -> Result<(), Exit> {
    let timing = if let Some(path) = rt_columnar::table_path(dir, "timing") {
        Some(read_timing(
            &path,
            Some(rep.period_ns),
            first_call(&rep.order),
        )?)
    } else {
        None
    };
    write_figures_with(dir, rep, timing.as_ref().map(|t| (&t.stats, &t.series)))
}

/// [`write_figures`] with the timing figures given (`None`: no `timing.csv`): the
/// histograms and the series (with the period), as [`read_timing`] gathers them from
/// `timing.csv`, or as a run gathers them from the records it writes that file from (so that
/// the run does not read the file back).
pub fn write_figures_with(
    dir: &Path,
    rep: &Report,
    timing: Option<(&Stats, &TimingSeries)>,
) -> Result<(), Exit> {
    let no_timing = |title: &str| {
        plots::placeholder_svg(
            title,
            "no timing.csv in the run folder (output.timing = false)",
        )
    };
    let (latency, timeline, calls) = match timing {
        Some((stats, series)) => (
            plots::latency_svg(stats, series.period_ns).map_err(|e| plot_exit("latency.svg", e))?,
            plots::timeline_svg(series).map_err(|e| plot_exit("timeline.svg", e))?,
            plots::calls_svg(stats).map_err(|e| plot_exit("calls.svg", e))?,
        ),
        None => (
            no_timing("Wake-up latency"),
            no_timing("Timeline"),
            no_timing("Plugin call durations"),
        ),
    };
    let trace_path = dir.join("GEMSTrace.log");
    let trajectories = if trace_path.is_file() {
        let mut trace = read_trace(&trace_path)?;
        let t = &mut trace.trajectories;
        t.sample_time_s = rep.sample_time_s;
        // The same pairing as the estimation KPIs.
        t.lag = rt_offline::kpi::estimate_lag(&rep.order);
        t.kpi = rep.kpi_spec.clone();
        if let Some(truth_path) = rt_columnar::table_path(dir, "truth") {
            read_truth(&truth_path, &mut trace)?;
        }
        plots::trajectories_svg(&trace.trajectories)
            .map_err(|e| plot_exit("trajectories.svg", e))?
    } else {
        plots::placeholder_svg(
            "Trajectories",
            "no GEMSTrace.log in the run folder (output.trace = false)",
        )
    };
    for (name, svg) in plots::FILES
        .iter()
        .zip([&latency, &timeline, &calls, &trajectories])
    {
        write(dir, name, svg)?;
    }
    write(dir, "report.html", &html(dir, rep))
}

/// The report fields that `timing.csv` cannot give, from an existing `report.json`.
fn keep_from(old: &Value, rep: &mut Report, path: &Path) -> Result<(), Exit> {
    fn take<T: serde::de::DeserializeOwned>(
        old: &Value,
        key: &str,
        path: &Path,
    ) -> Result<Option<T>, Exit> {
        match old.get(key) {
            None => Ok(None),
            Some(v) => serde_json::from_value(v.clone()).map(Some).map_err(|e| {
                Exit::new(
                    ExitCode::Config,
                    format!("{}: key '{key}': {e}", path.display()),
                )
            }),
        }
    }
    macro_rules! keep {
        ($($field:ident),*) => {$(
            if let Some(v) = take(old, stringify!($field), path)? {
                rep.$field = v;
            }
        )*};
    }
    keep!(
        run_file,
        start_time,
        machine,
        culprit,
        order,
        overrun,
        ring_dropped,
        records_lost,
        records_lost_reason,
        nan_events,
        rt,
        stop_reason,
        stop_detail,
        safe_input,
        plugins,
        steal_ns,
        sync_ns,
        scenario,
        sample_time_s,
        kpi_spec,
        captures,
        record_budget,
        rate_mode,
        rates,
        io
    );
    Ok(())
}

/// The KPIs of the existing `report.json`, when they read as KPIs.
fn keep_from_kpis(old: &Value, rep: &mut Report) {
    if let Some(k) = old
        .get("kpi")
        .and_then(|k| serde_json::from_value(k.clone()).ok())
    {
        rep.kpi = k;
    }
}

/// Rebuilds the report of a run folder: `report.json` from `timing.csv` (keeping what
/// cannot be rebuilt from the existing `report.json`), then the plots and `report.html`.
/// Returns the summary for stdout.
pub fn regenerate(dir: &Path) -> Result<String, Exit> {
    if !dir.is_dir() {
        return Err(Exit::new(
            ExitCode::Config,
            format!("{}: no such run folder", dir.display()),
        ));
    }
    let json_path = dir.join("report.json");
    let old: Option<Value> = if json_path.is_file() {
        let text = std::fs::read_to_string(&json_path).map_err(|e| unreadable(&json_path, e))?;
        Some(
            serde_json::from_str(&text)
                .map_err(|e| bad(&json_path, e.line(), format!("malformed JSON: {e}")))?,
        )
    } else {
        None
    };
    let period = old
        .as_ref()
        .and_then(|o| o.get("period_ns"))
        .and_then(Value::as_u64);
    let order = old
        .as_ref()
        .and_then(|o| o.get("order"))
        .and_then(Value::as_str)
        .unwrap_or("spec")
        .to_string();
    let Some(timing_path) = rt_columnar::table_path(dir, "timing") else {
        return Err(Exit::new(
            ExitCode::Config,
            format!(
                "{}: missing (the report is rebuilt from it)",
                dir.join("timing.csv").display()
            ),
        ));
    };
    let timing = read_timing(&timing_path, period, first_call(&order))?;
    let cycles = timing.last_step.map_or(0, |s| s + 1).max(timing.records);
    let summary = RunSummary {
        cycles,
        misses: timing.stats.misses,
        skipped: timing.stats.skipped,
        dropped: 0,
        nan_events: timing.nan_flagged,
        stop: StopReason::Steps,
        t0_ns: 0,
        end_ns: 0,
    };
    let mut rep = report::build(&summary, &timing.stats, &RtReport::default());
    rep.period_ns = timing.period_ns;
    rep.order = order;
    rep.last_step = timing.last_step;
    rep.records_lost = cycles - timing.records;
    rep.stop_reason = "unknown".into();
    rep.stop_detail = "not recorded (no report.json)".into();
    rep.rt.policy = "unknown".into();
    if let Some(old) = &old {
        keep_from(old, &mut rep, &json_path)?;
    }
    if let Some(old) = old.as_ref().filter(|o| o["kpi_from_records"] == true) {
        // `[record]` kept less than the files would need: the KPIs of every record stay.
        rep.kpi_from_records = true;
        keep_from_kpis(old, &mut rep);
    } else if rt_columnar::table_path(dir, "trace").is_some() {
        rep.kpi = crate::report::kpi::control_kpis(dir, &rep)
            .map_err(|e| Exit::new(ExitCode::Config, e.0))?;
    }
    let json = serde_json::to_string_pretty(&rep).expect("report serialises");
    write(dir, "report.json", &(json + "\n"))?;
    write_figures_with(dir, &rep, Some((&timing.stats, &timing.series)))?;
    let mut text = report::rt_banner(&rep);
    text.push_str(&format!("run folder {}\n", dir.display()));
    text.push_str(&missing_parts(dir)?);
    text.push_str(&report::summary_body(&rep));
    text.push_str(&format!(
        "rewrote report.json, {} and report.html\n",
        plots::FILES.join(", ")
    ));
    Ok(text)
}

/// One line for each table whose Parquet folder a killed run left with an unfinished part:
/// the steps on disk and how many are missing.
fn missing_parts(dir: &Path) -> Result<String, Exit> {
    let mut text = String::new();
    for name in ["trace", "timing", "truth", "opt_details"] {
        if let Some(rt_columnar::TableSource::Parquet(parts)) = rt_columnar::open_table(dir, name) {
            let line = parts
                .missing(name)
                .map_err(|e| Exit::new(ExitCode::Config, e))?;
            if let Some(l) = line {
                text.push_str(&l);
                text.push('\n');
            }
        }
    }
    Ok(text)
}

/// Runs `rt-runner report`.
pub fn main(args: &ReportArgs) -> Result<String, Exit> {
    regenerate(&args.run_dir)
}

/// Escapes text for HTML.
fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '&' => o.push_str("&amp;"),
            '"' => o.push_str("&quot;"),
            _ => o.push(c),
        }
    }
    o
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;margin:24px auto;max-width:1140px;color:#222;padding:0 12px}
h1{font-size:1.6em;margin:0 0 4px}h2{font-size:1.2em;margin:28px 0 8px;border-bottom:1px solid #ddd;padding-bottom:4px}
.sub{color:#555;margin:0 0 16px}
.cols{display:flex;gap:28px;flex-wrap:wrap;align-items:flex-start}
table{border-collapse:collapse;font-size:14px}
th,td{padding:4px 10px;border-bottom:1px solid #e5e5e5;text-align:left;vertical-align:top}
th{background:#f4f4f4}
td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}
table.summary{max-width:760px}td.v{font-variant-numeric:tabular-nums}
.bad{color:#b00020;font-weight:600}.ok{color:#17803d}
ul.warn{margin:4px 0;padding-left:18px;color:#8a5300}
img{width:100%;max-width:1100px;height:auto;border:1px solid #e5e5e5;margin:4px 0}
code{font-size:13px;background:#f4f4f4;padding:1px 4px}";

/// `report.html`: the summary table and the plots.
pub fn html(dir: &Path, r: &Report) -> String {
    let mut h = String::new();
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string());
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>rt-runner run {}</title>\n<style>\n{CSS}\n</style>\n</head>\n<body>\n",
        esc(&name)
    );
    let normal = report::is_normal_stop(&r.stop_reason);
    let _ = write!(
        h,
        "<h1>Run <code>{}</code></h1>\n<p class=\"sub\">{} cycles, {}, order {}. Stop: <span class=\"{}\">{}</span></p>\n",
        esc(&name),
        r.cycles,
        if r.period_ns == 0 {
            "free-run".to_string()
        } else {
            format!("period {} µs", us(r.period_ns))
        },
        esc(&r.order),
        if normal { "ok" } else { "bad" },
        esc(&r.stop_detail)
    );
    let _ = writeln!(
        h,
        "<p class=\"sub\">Run file <code>{}</code>, started {} on host <code>{}</code>, kernel {}, rt-runner {}</p>",
        esc(r.run_file.as_deref().unwrap_or("none (GEMS's -r)")),
        esc(r.start_time.as_deref().unwrap_or("at an unknown time")),
        esc(r.machine.as_ref().map_or("unknown", |m| m.host.as_str())),
        esc(r.machine.as_ref().map_or("unknown", |m| m.kernel.as_str())),
        esc(r.machine.as_ref().map_or("unknown", |m| m.rt_runner.as_str())),
    );
    h.push_str("<div class=\"cols\">\n<table class=\"summary\">\n<tr><th colspan=\"2\">Summary</th></tr>\n");
    let mut row = |k: &str, v: String, bad: bool| {
        let _ = writeln!(
            h,
            "<tr><td>{k}</td><td class=\"v{}\">{v}</td></tr>",
            if bad { " bad" } else { "" }
        );
    };
    row("cycles", r.cycles.to_string(), false);
    row(
        "period",
        if r.period_ns == 0 {
            "0 (free-run)".into()
        } else {
            format!("{} µs", us(r.period_ns))
        },
        false,
    );
    row(
        "deadline misses",
        r.deadline_misses.to_string(),
        r.deadline_misses > 0,
    );
    row(
        "skipped periods",
        r.skipped_periods.to_string(),
        r.skipped_periods > 0,
    );
    row(
        "ring dropped",
        r.ring_dropped.to_string(),
        r.ring_dropped > 0,
    );
    row(
        "records lost",
        match &r.records_lost_reason {
            Some(why) => format!("{} ({})", r.records_lost, esc(why)),
            None => r.records_lost.to_string(),
        },
        r.records_lost > 0,
    );
    if r.nan_events > 0 {
        row("non-finite values", r.nan_events.to_string(), true);
    }
    row(
        "stop reason",
        format!("{} ({})", esc(&r.stop_reason), esc(&r.stop_detail)),
        !normal,
    );
    if !r.overrun.is_empty() {
        row("overrun policy", esc(&r.overrun), false);
    }
    let rt = &r.rt;
    row(
        "rt policy",
        format!(
            "{} prio {}{}",
            esc(&rt.policy),
            rt.priority,
            if rt.active {
                ""
            } else {
                " (requested policy not in effect)"
            }
        ),
        !rt.active,
    );
    row(
        "rt cpu / logger cpu",
        format!(
            "{} / {}",
            rt.cpu.map_or("any".into(), |c| c.to_string()),
            rt.logger_cpu.map_or("any".into(), |c| c.to_string())
        ),
        false,
    );
    row(
        "memory locked",
        if rt.memory_locked { "yes" } else { "no" }.into(),
        !rt.memory_locked,
    );
    row(
        "cpu_dma_latency held at 0",
        if rt.cpu_dma_latency_held { "yes" } else { "no" }.into(),
        false,
    );
    if rt.voluntary_ctxt_switches.is_some() || rt.involuntary_ctxt_switches.is_some() {
        let f = |v: Option<u64>| v.map_or("?".into(), |v| v.to_string());
        row(
            "RT thread context switches",
            format!(
                "{} voluntary, {} involuntary",
                f(rt.voluntary_ctxt_switches),
                f(rt.involuntary_ctxt_switches)
            ),
            false,
        );
    }
    row(
        "host steal time",
        r.steal_ns
            .map_or("not available".into(), |s| format!("{} µs", us(s))),
        false,
    );
    if let Some(u) = &r.safe_input {
        row("safe input applied", esc(&format!("{u:?}")), true);
    }
    if !rt.warnings.is_empty() {
        let mut w = String::from("<ul class=\"warn\">");
        for x in &rt.warnings {
            let _ = write!(w, "<li>{}</li>", esc(x));
        }
        w.push_str("</ul>");
        let _ = writeln!(h, "<tr><td>rt warnings</td><td>{w}</td></tr>");
    }
    h.push_str("</table>\n");

    h.push_str("<table>\n<tr><th>µs</th><th class=\"n\">min</th><th class=\"n\">p50</th><th class=\"n\">p99</th><th class=\"n\">p99.9</th><th class=\"n\">max</th></tr>\n");
    let mut dist = |name: &str, d: Option<&Dist>| match d {
        Some(d) => {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
                esc(name),
                us(d.min),
                us(d.p50),
                us(d.p99),
                us(d.p999),
                us(d.max)
            );
        }
        None => {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td colspan=\"5\">n/a (free-run)</td></tr>",
                esc(name)
            );
        }
    };
    dist(
        "wake latency",
        (r.period_ns > 0).then_some(&r.wake_latency_ns),
    );
    dist("cycle", Some(&r.cycle_exec_ns));
    dist("overhead", Some(&r.overhead_ns));
    for (name, d) in &r.calls {
        dist(name, Some(d));
    }
    h.push_str("</table>\n");
    if !r.plugins.is_empty() {
        h.push_str("<table>\n<tr><th>plugin</th><th>library</th></tr>\n");
        for (role, p) in &r.plugins {
            let file = Path::new(&p.path)
                .file_name()
                .map_or(p.path.clone(), |f| f.to_string_lossy().into_owned());
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td title=\"{}\">{}{}</td></tr>",
                esc(role),
                esc(&p.path),
                esc(&file),
                if p.missing.is_empty() {
                    String::new()
                } else {
                    format!("<br><small>missing: {}</small>", esc(&p.missing.join(", ")))
                }
            );
        }
        h.push_str("</table>\n");
    }
    h.push_str("</div>\n");
    let captions: BTreeMap<&str, &str> = BTreeMap::from([
        ("latency.svg", "Wake-up latency"),
        ("timeline.svg", "Timeline"),
        ("calls.svg", "Plugin call durations"),
        ("trajectories.svg", "Trajectories"),
    ]);
    for f in plots::FILES {
        let c = captions.get(f).copied().unwrap_or(f);
        let _ = writeln!(
            h,
            "<h2>{c}</h2>\n<a href=\"{f}\"><img src=\"{f}\" alt=\"{c} ({f})\"></a>"
        );
    }
    h.push_str("<p class=\"sub\">Written by rt-runner; regenerate with <code>rt-runner report RUN_DIR</code>.</p>\n</body>\n</html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_numbered_from_1_and_lose_lf_or_crlf_only() {
        let scratch = rt_offline::scratch::Scratch::new("runner-lines").unwrap();
        let path = scratch.join("lines.txt");
        std::fs::write(&path, "a\r\nb\n\nc\rd\r\ne").unwrap();
        let mut lines = Lines::open(&path).unwrap();
        let mut got = Vec::new();
        while let Some((n, line)) = lines.next_line().unwrap() {
            got.push((n, line.to_string()));
        }
        let want: Vec<(usize, String)> = [(1, "a"), (2, "b"), (3, ""), (4, "c\rd"), (5, "e")]
            .iter()
            .map(|&(n, l)| (n, l.to_string()))
            .collect();
        assert_eq!(got, want);
        std::fs::write(&path, b"ok\n\xff\n").unwrap();
        let mut lines = Lines::open(&path).unwrap();
        assert_eq!(lines.next_line().unwrap(), Some((1, "ok")));
        let e = lines.next_line().unwrap_err().message;
        assert!(e.contains("cannot read") && e.contains("UTF-8"), "{e}");
    }
}
