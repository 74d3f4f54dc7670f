//! The parser: the file as TOML, then each section by its own module, then the
//! command-line overrides where they apply.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use super::cycle::{cycle, RawCycle};
use super::env::env;
use super::error::{parse_error, ConfigError, Ctx};
use super::events::{events, RawEvent};
use super::io::{io, RawIo};
use super::kpi::{kpi, RawKpi};
use super::output::{output, RawOutput};
use super::params::{estimator, RawEstimator};
use super::plugins::{plugins, RawPlugins};
use super::rates::{rates, RawRates};
use super::realtime::{check_priority_room, realtime, RawRealtime};
use super::record::{record, RawRecord};
use super::safety::{safety, RawSafety};
use super::scenario::{scenario, RawScenario};
use super::{Overrides, RunConfig};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFile {
    #[serde(default)]
    env: BTreeMap<String, Spanned<String>>,
    plugins: Spanned<RawPlugins>,
    #[serde(default)]
    cycle: RawCycle,
    #[serde(default)]
    realtime: RawRealtime,
    rates: Option<RawRates>,
    #[serde(default)]
    output: RawOutput,
    #[serde(default)]
    optimizer: RawEstimator,
    #[serde(default)]
    observer: RawEstimator,
    #[serde(default)]
    scenario: RawScenario,
    #[serde(default)]
    safety: RawSafety,
    #[serde(default)]
    kpi: RawKpi,
    #[serde(default)]
    events: Vec<Spanned<RawEvent>>,
    #[serde(default)]
    io: RawIo,
    /// `[tune]`: parsed from the same text by `run::tune`.
    #[serde(default)]
    #[allow(dead_code)]
    tune: Option<serde::de::IgnoredAny>,
    record: Option<RawRecord>,
}

/// Reads and validates a run file, then applies the command-line overrides.
pub fn load(path: &Path, ov: &Overrides) -> Result<RunConfig, ConfigError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ConfigError(format!("cannot read run file {}: {e}", path.display())))?;
    parse(path, &text, ov)
}

/// Validates run-file text (see [`load`]): the file's sections in turn, each by a step of
/// its own, then the command-line overrides where they apply.
pub fn parse(path: &Path, text: &str, ov: &Overrides) -> Result<RunConfig, ConfigError> {
    let raw: RawFile = toml::from_str(text).map_err(|e| parse_error(path, text, &e))?;
    let cx = Ctx { path, text };
    let (plugins, plugin_lines) = plugins(&cx, &raw.plugins)?;
    let cycle = cycle(&cx, &raw.cycle, ov)?;
    let rt = realtime(&cx, &raw.realtime, ov)?;
    let mut out = output(&cx, &raw.output, ov)?;
    let record = raw
        .record
        .as_ref()
        .map(|r| record(&cx, r, cycle.sample_time_s))
        .transpose()?;
    if let Some(r) = &record {
        out.timing &= r.timing_all && r.writes_files();
        if !r.writes_files() {
            (out.trace, out.meas, out.truth, out.trace_csv, out.plots) =
                (false, false, false, false, false);
        }
    }
    let scenario = scenario(&cx, &raw.scenario)?;
    let env = env(&cx, &raw.env)?;
    let kpi = kpi(&cx, &raw.kpi)?;
    let (safe_input, safe_input_line) = safety(&cx, &raw.safety)?;
    let events = events(&cx, &raw.events, cycle.sample_time_s, cycle.length)?;
    let io = io(&cx, &raw.io)?;
    let rates = rates(
        &cx,
        raw.rates.as_ref(),
        cycle.details_horizon,
        &raw.cycle.details_horizon,
        cycle.length,
    )?;
    check_priority_room(
        &cx,
        &rates,
        rt.policy,
        rt.priority,
        ov.priority,
        &raw.realtime.priority,
    )?;
    Ok(RunConfig {
        path: path.to_path_buf(),
        env,
        plugins,
        plugin_lines,
        period_ns: cycle.period_ns,
        sample_time_s: cycle.sample_time_s,
        steps: cycle.steps,
        duration_ns: cycle.duration_ns,
        order: cycle.order,
        overrun: cycle.overrun,
        nan: cycle.nan,
        cpu_time: cycle.cpu_time,
        watchdog_periods: cycle.watchdog_periods,
        details_horizon: cycle.details_horizon,
        policy: rt.policy,
        priority: rt.priority,
        rates,
        cpu: rt.cpu,
        lock_memory: rt.lock_memory,
        require_rt: rt.require_rt,
        cpu_dma_latency: rt.cpu_dma_latency,
        out_dir: out.dir,
        trace: out.trace,
        meas: out.meas,
        timing: out.timing,
        truth: out.truth,
        trace_csv: out.trace_csv,
        plots: out.plots,
        optimizer: estimator(&cx, &raw.optimizer),
        observer: estimator(&cx, &raw.observer),
        scenario,
        safe_input,
        safe_input_line,
        kpi,
        events,
        record,
        force: ov.force,
        io,
    })
}

/// The run file's folder, against which relative paths resolve.
pub(super) fn base_dir(path: &Path) -> &Path {
    path.parent().unwrap_or(Path::new("."))
}
