//! Run files (TOML). Every error names the file, the line and the key. Plugin paths resolve
//! relative to the run file; the output folder relative to the current directory.
//!
//! See `config/*.toml` for commented examples of every key.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use rt_core::cycle::{NanPolicy, Order, Overrun};
use rt_core::events::Setter;
use rt_core::os::Policy;
use rt_core::plugin::{LoadError, Role};
use rt_core::rates::{RateMode, Rates};
use serde::Deserialize;
use toml::Spanned;

/// A config error: one line naming the file, the line and the key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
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
}

/// `[io]`: the plant over UDP (`[plugins] simulation = "udp://HOST:PORT"`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawIo {
    timeout_us: Option<Spanned<i64>>,
    on_timeout: Option<Spanned<String>>,
    max_consecutive_timeouts: Option<Spanned<i64>>,
    setup_timeout_ms: Option<Spanned<i64>>,
}

/// One `[[events]]` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEvent {
    step: Option<Spanned<i64>>,
    t_s: Option<Spanned<f64>>,
    #[serde(default)]
    optimizer: RawEventEstimator,
    #[serde(default)]
    observer: RawEventEstimator,
}

/// `optimizer` or `observer` of an event: what the run file's section of the same name sets
/// through a setter.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEventEstimator {
    parameters: Option<BTreeMap<String, Spanned<f64>>>,
    model: Option<RawEventModel>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEventModel {
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<f64>>,
    free: Option<Vec<Spanned<String>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlugins {
    model: Option<Spanned<String>>,
    optimizer_model: Option<Spanned<String>>,
    observer_model: Option<Spanned<String>>,
    optimizer: Spanned<String>,
    observer: Spanned<String>,
    simulation: Spanned<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCycle {
    period_us: Option<Spanned<i64>>,
    sample_time_s: Option<Spanned<f64>>,
    steps: Option<Spanned<i64>>,
    duration_s: Option<Spanned<f64>>,
    order: Option<Spanned<String>>,
    overrun: Option<Spanned<String>>,
    stop_after: Option<Spanned<i64>>,
    nan: Option<Spanned<String>>,
    cpu_time: Option<bool>,
    watchdog_periods: Option<Spanned<i64>>,
    details_horizon: Option<Spanned<i64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRates {
    optimizer: Option<Spanned<i64>>,
    observer: Option<Spanned<i64>>,
    mode: Option<Spanned<String>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRealtime {
    policy: Option<Spanned<String>>,
    priority: Option<Spanned<i64>>,
    cpu: Option<Spanned<i64>>,
    lock_memory: Option<bool>,
    require_rt: Option<bool>,
    cpu_dma_latency: Option<bool>,
    pin: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    dir: Option<Spanned<String>>,
    trace: Option<bool>,
    meas: Option<bool>,
    timing: Option<bool>,
    truth: Option<bool>,
    trace_csv: Option<bool>,
    plots: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEstimator {
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    model: RawModelParams,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModelParams {
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    free: Vec<Spanned<String>>,
    #[serde(default)]
    lower: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    upper: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    variance: BTreeMap<String, Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Option<String>,
    seed: Option<Spanned<i64>>,
    #[serde(default)]
    noise_std: BTreeMap<String, Spanned<f64>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKpi {
    #[serde(default)]
    track: Vec<Spanned<RawTrack>>,
    #[serde(default)]
    input_bounds: BTreeMap<String, Spanned<Vec<f64>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTrack {
    signal: Spanned<String>,
    reference: Spanned<RawReference>,
    band: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawReference {
    Value(f64),
    Name(String),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSafety {
    safe_input: Option<Spanned<Vec<f64>>>,
}

/// A value set by name (or by index) with where it was written, resolved against the
/// plugin's names at setup.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedValue {
    /// The name or index as written.
    pub key: String,
    /// The value.
    pub value: f64,
    /// The line in the run file.
    pub line: usize,
}

/// Model parameter settings for an optimizer or observer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelParams {
    /// `set*ModelParameter` values.
    pub values: Vec<NamedValue>,
    /// Parameters flagged free (`p_flag` 1); the others are fixed (0).
    pub free: Vec<NamedValue>,
    /// Lower bounds (uncertainty type 1).
    pub lower: Vec<NamedValue>,
    /// Upper bounds (uncertainty type 1).
    pub upper: Vec<NamedValue>,
    /// Variances (uncertainty type 2, a diagonal covariance).
    pub variance: Vec<NamedValue>,
}

/// Settings for an optimizer or an observer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimatorParams {
    /// Intrinsic parameters (`setOptParameter`/`setObsParameter`).
    pub parameters: Vec<NamedValue>,
    /// Model parameters.
    pub model: ModelParams,
}

/// Measurement noise added between the simulation and the observer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scenario {
    /// A name for the report.
    pub name: Option<String>,
    /// The noise seed.
    pub seed: u64,
    /// Per-output standard deviation, by output name or index.
    pub noise_std: Vec<NamedValue>,
}

/// What a tracked signal should follow: `reference` of a `[[kpi.track]]` table.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// A constant (`reference = 1.0`).
    Value(f64),
    /// The value of an optimizer parameter that the run file sets in `[optimizer]
    /// parameters` (`reference = "optimizer.setpoint_cart_pos"`): the interfaces have no
    /// getter, so only a value the run file sets is known.
    OptimizerParameter(String),
}

/// One `[[kpi.track]]` table: a signal that should follow a reference, within a band.
/// Resolved against the plugins' names at setup by [`crate::report::kpi::resolve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// A state, output or input name as the optimizer's model gives it, or a `trace.csv`
    /// column (`x.cart_pos`, `y.cart_pos_meas`, `u.u_cart`).
    pub signal: String,
    /// What the signal should follow.
    pub reference: Reference,
    /// The tolerance: the signal is within the band when `|signal - reference| <= band`.
    pub band: Option<f64>,
    /// The line of the table in the run file, for messages.
    pub line: usize,
}

/// One entry of `[kpi] input_bounds`: the range an input should stay in.
#[derive(Debug, Clone, PartialEq)]
pub struct InputBound {
    /// The input's name (or its `trace.csv` column, `u.<name>`).
    pub input: String,
    /// The lower bound.
    pub lower: f64,
    /// The upper bound (`>= lower`).
    pub upper: f64,
    /// The line in the run file.
    pub line: usize,
}

/// The `[kpi]` section: what the run should achieve. The plots draw it; KPIs are computed
/// from it and `trace.csv`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Kpi {
    /// `[[kpi.track]]` tables, in file order.
    pub tracks: Vec<Track>,
    /// `input_bounds`, by input name.
    pub input_bounds: Vec<InputBound>,
}

/// One setter call of an `[[events]]` table: the names it changes, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct EventChange {
    /// The vector it sets.
    pub setter: Setter,
    /// The values by name (or index), over the vector the run file and the earlier events
    /// set.
    pub values: Vec<NamedValue>,
    /// For the model setters: `free = [...]`, replacing the flags so far; `None` keeps them.
    pub free: Option<Vec<NamedValue>>,
}

/// One `[[events]]` table: parameter changes before the calls of a step.
#[derive(Debug, Clone, PartialEq)]
pub struct EventSpec {
    /// Its place among the `[[events]]` tables of the file, from 0.
    pub index: usize,
    /// The line of the table, for messages.
    pub line: usize,
    /// The step before whose calls it applies (`t_s` rounded to a step of `sample_time_s`).
    pub step: u64,
    /// The setter calls, in the order optimizer parameters, observer parameters, optimizer
    /// model, observer model.
    pub changes: Vec<EventChange>,
}

/// A validated run file.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// The run file.
    pub path: PathBuf,
    /// Environment variables set before any plugin is loaded; `${CONFIG_DIR}` in a value is
    /// replaced by the run file's folder.
    pub env: Vec<(String, String)>,
    /// Plugin paths, resolved relative to the run file.
    pub plugins: rt_core::supervisor::PluginPaths,
    /// The line of the `[plugins]` key that named each role's library (`model` for
    /// [`Role::Model`], `optimizer_model` for [`Role::OptimizerModel`], ...).
    pub plugin_lines: Vec<(Role, usize)>,
    /// The period in ns (0 = free-run).
    pub period_ns: u64,
    /// The plugins' sample period in seconds (`[cycle] sample_time_s`): the simulated time
    /// of one step, `t_s = step * sample_time_s`. It defaults to the run file's period when
    /// that is not 0; `--period-us` never changes it (the plugins' own step stays what they
    /// were built for). `None` in a free-run that does not set it: the time is then unknown,
    /// and what would be in seconds is by step.
    pub sample_time_s: Option<f64>,
    /// Steps to run.
    pub steps: Option<u64>,
    /// Duration to run.
    pub duration_ns: Option<u64>,
    /// Call order.
    pub order: Order,
    /// Overrun policy.
    pub overrun: Overrun,
    /// NaN policy.
    pub nan: NanPolicy,
    /// Measure thread CPU time per call.
    pub cpu_time: bool,
    /// Periods one plugin call may run before the watchdog stops the run (0 = off; in
    /// free-run a period counts as 10 ms).
    pub watchdog_periods: u64,
    /// Rows of `getOptStepDetails` logged per step (0 = off).
    pub details_horizon: usize,
    /// RT policy.
    pub policy: Policy,
    /// RT priority (of the base rate; slower rates run below it).
    pub priority: i32,
    /// The rates (`[rates]`; without it every call runs at the base rate).
    pub rates: Rates,
    /// RT CPU (`None`: `[realtime] pin = false`, the thread is not pinned).
    pub cpu: Option<usize>,
    /// Lock memory.
    pub lock_memory: bool,
    /// Fail instead of warn without RT.
    pub require_rt: bool,
    /// Hold `/dev/cpu_dma_latency` at 0.
    pub cpu_dma_latency: bool,
    /// Output folder (relative to the current directory).
    pub out_dir: PathBuf,
    /// Write `GEMSTrace.log`.
    pub trace: bool,
    /// Write `MEAS.log`.
    pub meas: bool,
    /// Write `timing.csv`.
    pub timing: bool,
    /// Write `truth.csv`.
    pub truth: bool,
    /// Write `trace.csv`.
    pub trace_csv: bool,
    /// Draw the plots and `report.html` after the run (`[output] plots`, default true;
    /// campaigns turn it off).
    pub plots: bool,
    /// Optimizer settings.
    pub optimizer: EstimatorParams,
    /// Observer settings.
    pub observer: EstimatorParams,
    /// Noise scenario.
    pub scenario: Scenario,
    /// The safe input applied after an abnormal stop (default: the last valid controls).
    pub safe_input: Option<Vec<f64>>,
    /// The line of `safety.safe_input` in the run file, for messages.
    pub safe_input_line: usize,
    /// References and bounds (`[kpi]`).
    pub kpi: Kpi,
    /// `[[events]]`, in file order.
    pub events: Vec<EventSpec>,
    /// `[io]`: the settings of a plant over UDP.
    pub io: rt_core::udp::IoSettings,
}

impl RunConfig {
    /// A load error prefixed with the run file, the line and the key that named the
    /// library: `run.toml:4: plugins.optimizer: cannot load optimizer library ...`.
    pub fn load_error(&self, e: &LoadError) -> String {
        let role = e.role();
        match self.plugin_lines.iter().find(|(r, _)| *r == role) {
            Some((_, line)) => format!(
                "{}:{line}: plugins.{}: {e}",
                self.path.display(),
                role.key()
            ),
            None => e.to_string(),
        }
    }
}

/// Command-line overrides of a run file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Overrides {
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--period-us`.
    pub period_us: Option<u64>,
    /// `--out`.
    pub out: Option<PathBuf>,
    /// `--cpu`.
    pub cpu: Option<usize>,
    /// `--priority`.
    pub priority: Option<i32>,
    /// `--require-rt`.
    pub require_rt: bool,
}

struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn line(&self, span: Range<usize>) -> usize {
        self.text[..span.start.min(self.text.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
            + 1
    }

    fn err<T>(
        &self,
        span: Range<usize>,
        key: &str,
        msg: impl std::fmt::Display,
    ) -> Result<T, ConfigError> {
        Err(ConfigError(format!(
            "{}:{}: {key}: {msg}",
            self.path.display(),
            self.line(span)
        )))
    }

    fn enum_value<T: Copy>(
        &self,
        v: &Option<Spanned<String>>,
        key: &str,
        choices: &[(&str, T)],
        default: T,
    ) -> Result<T, ConfigError> {
        let Some(v) = v else { return Ok(default) };
        match choices.iter().find(|(n, _)| *n == v.get_ref().as_str()) {
            Some((_, t)) => Ok(*t),
            None => self.err(
                v.span(),
                key,
                format!(
                    "'{}' is not one of {}",
                    v.get_ref(),
                    choices
                        .iter()
                        .map(|(n, _)| format!("\"{n}\""))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ),
        }
    }

    fn non_negative(&self, v: &Spanned<i64>, key: &str) -> Result<u64, ConfigError> {
        if *v.get_ref() < 0 {
            self.err(
                v.span(),
                key,
                format!("must not be negative, got {}", v.get_ref()),
            )
        } else {
            Ok(*v.get_ref() as u64)
        }
    }

    fn free(&self, names: &[Spanned<String>]) -> Vec<NamedValue> {
        names
            .iter()
            .map(|s| NamedValue {
                key: s.get_ref().clone(),
                value: 1.0,
                line: self.line(s.span()),
            })
            .collect()
    }

    fn named(&self, m: &BTreeMap<String, Spanned<f64>>) -> Vec<NamedValue> {
        m.iter()
            .map(|(k, v)| NamedValue {
                key: k.clone(),
                value: *v.get_ref(),
                line: self.line(v.span()),
            })
            .collect()
    }
}

/// Text from the user for a message, in single quotes: control characters (a CR, a tab, a
/// NUL) escaped, so that the message stays one line of printable text; at most 60
/// characters, then `...`.
pub fn quoted(s: &str) -> String {
    let mut q: String = s
        .chars()
        .take(60)
        .collect::<String>()
        .escape_debug()
        .collect();
    if s.chars().count() > 60 {
        q.push_str("...");
    }
    format!("'{q}'")
}

/// `s` with its control characters escaped (`\r`, `\t`, `\u{0}`): printable, one line.
pub fn printable(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().collect()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// One line for a TOML parse error: `file:line: key 'k': message`. The key is named only
/// when the error's line is a `key = value` line (never a comment or a blank line), and a
/// missing field, which belongs to no line, names none.
fn parse_error(path: &Path, text: &str, e: &toml::de::Error) -> ConfigError {
    let msg = printable(&e.message().replace('\n', " "));
    match e.span() {
        Some(_) if msg.starts_with("missing field") => {
            ConfigError(format!("{}: {msg}", path.display()))
        }
        Some(span) => {
            let line_no = text[..span.start.min(text.len())]
                .bytes()
                .filter(|&b| b == b'\n')
                .count()
                + 1;
            let line = text.lines().nth(line_no - 1).unwrap_or("").trim_start();
            let key = (!line.starts_with('#'))
                .then(|| {
                    if line.starts_with('[') {
                        Some(line)
                    } else {
                        line.split_once('=').map(|(k, _)| k)
                    }
                })
                .flatten()
                .map(|k| k.trim().trim_matches(|c| c == '[' || c == ']').trim())
                .filter(|k| !k.is_empty())
                .map(printable);
            match key {
                Some(k) if msg.contains("unknown field") => ConfigError(format!(
                    "{}:{line_no}: unknown key '{k}': {msg}",
                    path.display()
                )),
                Some(k) => ConfigError(format!("{}:{line_no}: key '{k}': {msg}", path.display())),
                None => ConfigError(format!("{}:{line_no}: {msg}", path.display())),
            }
        }
        None => ConfigError(format!("{}: {msg}", path.display())),
    }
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
    let out = output(&cx, &raw.output, ov)?;
    let scenario = scenario(&cx, &raw.scenario)?;
    let env = env(&cx, &raw.env)?;
    let kpi = kpi(&cx, &raw.kpi)?;
    let (safe_input, safe_input_line) = safety(&cx, &raw.safety)?;
    let events = events(&cx, &raw.events, cycle.sample_time_s)?;
    let rates = rates(
        &cx,
        raw.rates.as_ref(),
        cycle.details_horizon,
        &raw.cycle.details_horizon,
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
        io: io(&cx, &raw.io)?,
    })
}

/// `[io]`: the timeout of a step's reply, what a timeout does, and how many in a row stop
/// the run.
fn io(cx: &Ctx<'_>, r: &RawIo) -> Result<rt_core::udp::IoSettings, ConfigError> {
    use rt_core::udp::{IoSettings, OnTimeout};
    let d = IoSettings::default();
    let positive = |v: &Option<Spanned<i64>>, key: &str, default: u64| match v {
        None => Ok(default),
        Some(v) if *v.get_ref() <= 0 => cx.err(
            v.span(),
            key,
            format!("must be at least 1, got {}", v.get_ref()),
        ),
        Some(v) => Ok(*v.get_ref() as u64),
    };
    Ok(IoSettings {
        timeout_us: positive(&r.timeout_us, "io.timeout_us", d.timeout_us)?,
        on_timeout: cx.enum_value(
            &r.on_timeout,
            "io.on_timeout",
            &[("hold", OnTimeout::Hold), ("stop", OnTimeout::Stop)],
            d.on_timeout,
        )?,
        max_consecutive_timeouts: positive(
            &r.max_consecutive_timeouts,
            "io.max_consecutive_timeouts",
            d.max_consecutive_timeouts as u64,
        )?
        .min(u32::MAX as u64) as u32,
        setup_timeout_ms: positive(
            &r.setup_timeout_ms,
            "io.setup_timeout_ms",
            d.setup_timeout_ms,
        )?,
    })
}

/// The run file's folder, against which relative paths resolve.
fn base_dir(path: &Path) -> &Path {
    path.parent().unwrap_or(Path::new("."))
}

/// `[plugins]`: one model or both model paths, each relative to the run file, and the line
/// of each role's key.
fn plugins(
    cx: &Ctx<'_>,
    raw: &Spanned<RawPlugins>,
) -> Result<(rt_core::supervisor::PluginPaths, Vec<(Role, usize)>), ConfigError> {
    let base = base_dir(cx.path);
    let resolve = |s: &Spanned<String>| -> PathBuf {
        let p = PathBuf::from(s.get_ref());
        // A plant over the network (`udp://HOST:PORT`) is an address, not a path.
        if p.is_absolute() || rt_core::udp::udp_target(s.get_ref()).is_some() {
            p
        } else {
            base.join(p)
        }
    };
    let pl = raw.get_ref();
    let (om, bm) = match (&pl.model, &pl.optimizer_model, &pl.observer_model) {
        (Some(m), None, None) => (resolve(m), resolve(m)),
        (None, Some(a), Some(b)) => (resolve(a), resolve(b)),
        (Some(m), _, _) => {
            return cx.err(
                m.span(),
                "plugins.model",
                "give either model or both optimizer_model and observer_model",
            )
        }
        _ => {
            return cx.err(
                raw.span(),
                "plugins",
                "give either model or both optimizer_model and observer_model",
            )
        }
    };
    let mut lines = match (&pl.model, &pl.optimizer_model, &pl.observer_model) {
        (Some(m), _, _) => vec![(Role::Model, cx.line(m.span()))],
        (_, Some(a), Some(b)) => vec![
            (Role::OptimizerModel, cx.line(a.span())),
            (Role::ObserverModel, cx.line(b.span())),
        ],
        _ => vec![],
    };
    for (role, key) in [
        (Role::Optimizer, &pl.optimizer),
        (Role::Observer, &pl.observer),
        (Role::Simulation, &pl.simulation),
    ] {
        lines.push((role, cx.line(key.span())));
    }
    let paths = rt_core::supervisor::PluginPaths {
        optimizer_model: om,
        observer_model: bm,
        optimizer: resolve(&pl.optimizer),
        observer: resolve(&pl.observer),
        simulation: resolve(&pl.simulation),
    };
    Ok((paths, lines))
}

/// `[cycle]`, validated, with `--period-us` and `--steps` applied.
struct CycleSection {
    period_ns: u64,
    sample_time_s: Option<f64>,
    steps: Option<u64>,
    duration_ns: Option<u64>,
    order: Order,
    overrun: Overrun,
    nan: NanPolicy,
    cpu_time: bool,
    watchdog_periods: u64,
    details_horizon: usize,
}

/// Longest accepted sample period: one hour.
const MAX_PERIOD_US: u64 = 3_600_000_000;

/// `[cycle]`: the period and the plugins' sample time, how long to run, the call order and
/// the policies.
fn cycle(cx: &Ctx<'_>, c: &RawCycle, ov: &Overrides) -> Result<CycleSection, ConfigError> {
    let (period_ns, sample_time_s) = period_and_sample_time(cx, c, ov)?;
    let (steps, duration_ns) = run_length(cx, c, ov)?;
    let order = cx.enum_value(
        &c.order,
        "cycle.order",
        &[
            ("spec", Order::Spec),
            ("gems", Order::Gems),
            ("io-first", Order::IoFirst),
        ],
        Order::Spec,
    )?;
    let overrun = overrun(cx, c)?;
    let nan = cx.enum_value(
        &c.nan,
        "cycle.nan",
        &[("stop", NanPolicy::Stop), ("continue", NanPolicy::Continue)],
        NanPolicy::Stop,
    )?;
    let watchdog_periods = match &c.watchdog_periods {
        Some(w) => cx.non_negative(w, "cycle.watchdog_periods")?,
        None => 1000,
    };
    let details_horizon = match &c.details_horizon {
        Some(h) => {
            let v = cx.non_negative(h, "cycle.details_horizon")?;
            if v > 100_000 {
                return cx.err(h.span(), "cycle.details_horizon", "must be at most 100000");
            }
            v as usize
        }
        None => 0,
    };
    Ok(CycleSection {
        period_ns,
        sample_time_s,
        steps,
        duration_ns,
        order,
        overrun,
        nan,
        cpu_time: c.cpu_time.unwrap_or(false),
        watchdog_periods,
        details_horizon,
    })
}

/// The period in ns (`--period-us` wins) and the plugins' sample time, which defaults to the
/// run file's own period and never follows the override.
fn period_and_sample_time(
    cx: &Ctx<'_>,
    c: &RawCycle,
    ov: &Overrides,
) -> Result<(u64, Option<f64>), ConfigError> {
    let file_period_ns = match &c.period_us {
        Some(p) => {
            let v = cx.non_negative(p, "cycle.period_us")?;
            if v > MAX_PERIOD_US {
                return cx.err(
                    p.span(),
                    "cycle.period_us",
                    format!("must be at most {MAX_PERIOD_US} (one hour), got {v}"),
                );
            }
            v * 1000
        }
        None => 1_000_000,
    };
    let period_ns = match ov.period_us {
        Some(p) if p > MAX_PERIOD_US => {
            return Err(ConfigError(format!(
                "--period-us: must be at most {MAX_PERIOD_US} (one hour), got {p}"
            )))
        }
        Some(p) => p * 1000,
        None => file_period_ns,
    };
    let sample_time_s = match &c.sample_time_s {
        Some(t) if !(*t.get_ref() > 0.0 && t.get_ref().is_finite()) => {
            return cx.err(
                t.span(),
                "cycle.sample_time_s",
                format!("must be a positive number of seconds, got {}", t.get_ref()),
            )
        }
        Some(t) => Some(*t.get_ref()),
        None => (file_period_ns > 0).then(|| file_period_ns as f64 / 1e9),
    };
    Ok((period_ns, sample_time_s))
}

/// Steps (`--steps` wins) and duration; 1000 steps when neither is given.
fn run_length(
    cx: &Ctx<'_>,
    c: &RawCycle,
    ov: &Overrides,
) -> Result<(Option<u64>, Option<u64>), ConfigError> {
    let steps = match (&ov.steps, &c.steps) {
        (Some(0), _) => return Err(ConfigError("--steps: must be at least 1".into())),
        (Some(n), _) => Some(*n),
        (None, Some(s)) => {
            let n = cx.non_negative(s, "cycle.steps")?;
            if n == 0 {
                return cx.err(s.span(), "cycle.steps", "must be at least 1");
            }
            Some(n)
        }
        (None, None) => None,
    };
    let duration_ns = match &c.duration_s {
        Some(d) if !(*d.get_ref() > 0.0 && d.get_ref().is_finite()) => {
            return cx.err(
                d.span(),
                "cycle.duration_s",
                format!("must be positive, got {}", d.get_ref()),
            )
        }
        Some(d) => Some((d.get_ref() * 1e9) as u64),
        None => None,
    };
    Ok(match (steps, duration_ns) {
        (None, None) => (Some(1000), None),
        other => other,
    })
}

/// `overrun` and `stop_after`, which only goes with `overrun = "stop-after"`.
fn overrun(cx: &Ctx<'_>, c: &RawCycle) -> Result<Overrun, ConfigError> {
    #[derive(Clone, Copy)]
    enum O {
        C,
        S,
        A,
    }
    let o = cx.enum_value(
        &c.overrun,
        "cycle.overrun",
        &[("catch-up", O::C), ("skip", O::S), ("stop-after", O::A)],
        O::S,
    )?;
    Ok(match (o, &c.stop_after) {
        (O::C | O::S, Some(n)) => {
            return cx.err(
                n.span(),
                "cycle.stop_after",
                "only applies with overrun = \"stop-after\"",
            )
        }
        (O::C, None) => Overrun::CatchUp,
        (O::S, None) => Overrun::Skip,
        (O::A, Some(n)) => {
            let v = cx.non_negative(n, "cycle.stop_after")?;
            if v == 0 || v > u32::MAX as u64 {
                return cx.err(n.span(), "cycle.stop_after", "must be at least 1");
            }
            Overrun::StopAfter(v as u32)
        }
        (O::A, None) => Overrun::StopAfter(1),
    })
}

/// `[realtime]`, validated, with `--priority`, `--cpu` and `--require-rt` applied.
struct RealtimeSection {
    policy: Policy,
    priority: i32,
    cpu: Option<usize>,
    lock_memory: bool,
    require_rt: bool,
    cpu_dma_latency: bool,
}

/// `[realtime]`: the policy, its priority, the CPU (or none with `pin = false`).
fn realtime(cx: &Ctx<'_>, r: &RawRealtime, ov: &Overrides) -> Result<RealtimeSection, ConfigError> {
    let policy = cx.enum_value(
        &r.policy,
        "realtime.policy",
        &[
            ("fifo", Policy::Fifo),
            ("rr", Policy::RoundRobin),
            ("other", Policy::Other),
        ],
        Policy::Fifo,
    )?;
    Ok(RealtimeSection {
        policy,
        priority: priority(cx, r, ov, policy)?,
        cpu: rt_cpu(cx, r, ov)?,
        lock_memory: r.lock_memory.unwrap_or(true),
        require_rt: ov.require_rt || r.require_rt.unwrap_or(false),
        cpu_dma_latency: r.cpu_dma_latency.unwrap_or(true),
    })
}

/// The priority: 1..99 for fifo and rr (default 80), 0 for other.
fn priority(
    cx: &Ctx<'_>,
    r: &RawRealtime,
    ov: &Overrides,
    policy: Policy,
) -> Result<i32, ConfigError> {
    Ok(match (ov.priority, &r.priority) {
        (Some(p), _) => {
            if policy != Policy::Other && !(1..=99).contains(&p) {
                return Err(ConfigError(format!(
                    "--priority: must be 1..99 for policy {}, got {p}",
                    policy.name()
                )));
            }
            p
        }
        (None, Some(p)) => {
            let v = *p.get_ref();
            if policy != Policy::Other && !(1..=99).contains(&v) {
                return cx.err(
                    p.span(),
                    "realtime.priority",
                    format!("must be 1..99 for policy {}, got {v}", policy.name()),
                );
            }
            if policy == Policy::Other && v != 0 {
                return cx.err(p.span(), "realtime.priority", "must be 0 for policy other");
            }
            v as i32
        }
        (None, None) => {
            if policy == Policy::Other {
                0
            } else {
                80
            }
        }
    })
}

/// The RT thread's CPU: one that exists (default the last), or none with `pin = false`.
fn rt_cpu(cx: &Ctx<'_>, r: &RawRealtime, ov: &Overrides) -> Result<Option<usize>, ConfigError> {
    let ncpu = rt_core::os::configured_cpus();
    let cpu = match (ov.cpu, &r.cpu) {
        (Some(c), _) => {
            if c >= ncpu {
                return Err(ConfigError(format!(
                    "--cpu: CPU {c} does not exist (this machine has CPUs 0..{})",
                    ncpu - 1
                )));
            }
            Some(c)
        }
        (None, Some(c)) => {
            let v = *c.get_ref();
            if v < 0 || v as usize >= ncpu {
                return cx.err(
                    c.span(),
                    "realtime.cpu",
                    format!(
                        "CPU {v} does not exist (this machine has CPUs 0..{})",
                        ncpu - 1
                    ),
                );
            }
            Some(v as usize)
        }
        (None, None) => Some(ncpu - 1),
    };
    Ok(match r.pin {
        Some(false) if ov.cpu.is_none() => {
            if let Some(c) = &r.cpu {
                return cx.err(c.span(), "realtime.cpu", "conflicts with pin = false");
            }
            None
        }
        _ => cpu,
    })
}

/// `[output]`, validated, with `--out` applied.
struct OutputSection {
    dir: PathBuf,
    trace: bool,
    meas: bool,
    timing: bool,
    truth: bool,
    trace_csv: bool,
    plots: bool,
}

/// `[output]`: the folder (default `runs/<run file name>`) and which files to write.
fn output(cx: &Ctx<'_>, out: &RawOutput, ov: &Overrides) -> Result<OutputSection, ConfigError> {
    let dir = match (&ov.out, &out.dir) {
        (Some(p), _) => p.clone(),
        (None, Some(d)) if d.get_ref().is_empty() => {
            return cx.err(
                d.span(),
                "output.dir",
                "must not be empty (it would write into the current folder)",
            )
        }
        (None, Some(d)) => PathBuf::from(d.get_ref()),
        (None, None) => PathBuf::from("runs").join(
            cx.path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into()),
        ),
    };
    Ok(OutputSection {
        dir,
        trace: out.trace.unwrap_or(true),
        meas: out.meas.unwrap_or(true),
        timing: out.timing.unwrap_or(true),
        truth: out.truth.unwrap_or(true),
        trace_csv: out.trace_csv.unwrap_or(true),
        plots: out.plots.unwrap_or(true),
    })
}

/// `[optimizer]` or `[observer]`: names and values as written; they are resolved against
/// the plugins' names at setup.
fn estimator(cx: &Ctx<'_>, e: &RawEstimator) -> EstimatorParams {
    EstimatorParams {
        parameters: cx.named(&e.parameters),
        model: ModelParams {
            values: cx.named(&e.model.parameters),
            free: cx.free(&e.model.free),
            lower: cx.named(&e.model.lower),
            upper: cx.named(&e.model.upper),
            variance: cx.named(&e.model.variance),
        },
    }
}

/// `[scenario]`: the seed (default 1) and the noise, each standard deviation finite and
/// not negative.
fn scenario(cx: &Ctx<'_>, sc: &RawScenario) -> Result<Scenario, ConfigError> {
    let seed = match &sc.seed {
        Some(s) => cx.non_negative(s, "scenario.seed")?,
        None => 1,
    };
    for (k, v) in &sc.noise_std {
        if !(*v.get_ref() >= 0.0 && v.get_ref().is_finite()) {
            return cx.err(
                v.span(),
                &format!("scenario.noise_std.{k}"),
                "must be a finite value >= 0",
            );
        }
    }
    Ok(Scenario {
        name: sc.name.clone(),
        seed,
        noise_std: cx.named(&sc.noise_std),
    })
}

/// `[env]`: names that `setenv` accepts, values without NUL; `${CONFIG_DIR}` becomes the
/// run file's folder.
fn env(
    cx: &Ctx<'_>,
    raw: &BTreeMap<String, Spanned<String>>,
) -> Result<Vec<(String, String)>, ConfigError> {
    for (k, v) in raw {
        let key = format!("env.{}", quoted(k));
        if k.is_empty() {
            return cx.err(v.span(), "env", "a variable name must not be empty");
        }
        if k.contains(['=', '\0']) {
            return cx.err(
                v.span(),
                &key,
                "a variable name must not contain '=' or a NUL byte",
            );
        }
        if v.get_ref().contains('\0') {
            return cx.err(v.span(), &key, "the value must not contain a NUL byte");
        }
    }
    let dir = base_dir(cx.path).to_string_lossy();
    let dir = if dir.is_empty() { "." } else { &dir };
    Ok(raw
        .iter()
        .map(|(k, v)| (k.clone(), v.get_ref().replace("${CONFIG_DIR}", dir)))
        .collect())
}

/// `[safety] safe_input`: every element finite; with its line, for the count check at setup.
fn safety(cx: &Ctx<'_>, raw: &RawSafety) -> Result<(Option<Vec<f64>>, usize), ConfigError> {
    let Some(s) = &raw.safe_input else {
        return Ok((None, 0));
    };
    if let Some((i, v)) = s.get_ref().iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return cx.err(
            s.span(),
            "safety.safe_input",
            format!("element {i} is {v}, not a finite number: the plant would get it"),
        );
    }
    Ok((Some(s.get_ref().clone()), cx.line(s.span())))
}

/// `[[events]]`: each table at a `step` or at `t_s` (which needs the sample time), setting
/// at least one vector. Names are resolved, and the run file's vectors checked complete, at
/// setup.
fn events(
    cx: &Ctx<'_>,
    raw: &[Spanned<RawEvent>],
    sample_time_s: Option<f64>,
) -> Result<Vec<EventSpec>, ConfigError> {
    let mut out = Vec::new();
    for (index, table) in raw.iter().enumerate() {
        let e = table.get_ref();
        let key = |k: &str| format!("events[{index}]{k}");
        let step = match (&e.step, &e.t_s) {
            (Some(s), None) => cx.non_negative(s, &key(".step"))?,
            (None, Some(t)) => {
                let v = *t.get_ref();
                if !(v >= 0.0 && v.is_finite()) {
                    return cx.err(
                        t.span(),
                        &key(".t_s"),
                        format!("must be a finite time >= 0 in seconds, got {v}"),
                    );
                }
                let Some(dt) = sample_time_s else {
                    return cx.err(
                        t.span(),
                        &key(".t_s"),
                        "needs [cycle] sample_time_s (a free-run without it has no time); give step instead",
                    );
                };
                (v / dt).round() as u64
            }
            (Some(s), Some(_)) => return cx.err(s.span(), &key(""), "give step or t_s, not both"),
            (None, None) => return cx.err(table.span(), &key(""), "give step or t_s"),
        };
        let mut changes = Vec::new();
        for (est, params, model) in [
            (
                &e.optimizer,
                Setter::OptimizerParameters,
                Setter::OptimizerModel,
            ),
            (
                &e.observer,
                Setter::ObserverParameters,
                Setter::ObserverModel,
            ),
        ] {
            // A table given empty calls the setter with the vector so far.
            if let Some(p) = &est.parameters {
                changes.push(EventChange {
                    setter: params,
                    values: cx.named(p),
                    free: None,
                });
            }
            if let Some(m) = &est.model {
                changes.push(EventChange {
                    setter: model,
                    values: cx.named(&m.parameters),
                    free: m.free.as_deref().map(|f| cx.free(f)),
                });
            }
        }
        if changes.is_empty() {
            return cx.err(
                table.span(),
                &key(""),
                "sets nothing: give optimizer.parameters, observer.parameters, optimizer.model or observer.model",
            );
        }
        changes.sort_by_key(|c| c.setter.code());
        out.push(EventSpec {
            index,
            line: cx.line(table.span()),
            step,
            changes,
        });
    }
    Ok(out)
}

/// Longest accepted divisor of a rate.
const MAX_DIVISOR: u64 = 1_000_000;

/// Validates `[rates]`: each divisor a whole number from 1 to [`MAX_DIVISOR`], the mode one of
/// the two; no optimizer step details with a slower optimizer.
fn rates(
    cx: &Ctx<'_>,
    raw: Option<&RawRates>,
    details_horizon: usize,
    details_key: &Option<Spanned<i64>>,
) -> Result<Rates, ConfigError> {
    let Some(r) = raw else {
        return Ok(Rates::default());
    };
    let divisor = |v: &Option<Spanned<i64>>, key: &str| -> Result<u32, ConfigError> {
        let Some(v) = v else { return Ok(1) };
        let n = *v.get_ref();
        if n < 1 || n as u64 > MAX_DIVISOR {
            return cx.err(
                v.span(),
                key,
                format!("must be a whole number of base periods from 1 to {MAX_DIVISOR}, got {n}"),
            );
        }
        Ok(n as u32)
    };
    let rates = Rates {
        optimizer: divisor(&r.optimizer, "rates.optimizer")?,
        observer: divisor(&r.observer, "rates.observer")?,
        mode: cx.enum_value(
            &r.mode,
            "rates.mode",
            &[
                ("preemptive", RateMode::Preemptive),
                ("inline", RateMode::Inline),
            ],
            RateMode::Preemptive,
        )?,
    };
    if let (true, Some(h)) = (rates.optimizer > 1 && details_horizon > 0, details_key) {
        return cx.err(
            h.span(),
            "cycle.details_horizon",
            format!(
                "not available with a slower optimizer (rates.optimizer = {})",
                rates.optimizer
            ),
        );
    }
    Ok(rates)
}

/// In `preemptive` mode each slower rate runs one priority below the next faster one: the
/// base priority must leave room for them above 0.
fn check_priority_room(
    cx: &Ctx<'_>,
    rates: &Rates,
    policy: Policy,
    priority: i32,
    from_command_line: Option<i32>,
    key: &Option<Spanned<i64>>,
) -> Result<(), ConfigError> {
    let below = rates.slower_divisors().len() as i32;
    if policy == Policy::Other || rates.mode != RateMode::Preemptive || priority > below {
        return Ok(());
    }
    let msg = format!(
        "{priority} leaves no room for the {below} slower rate{} below it (preemptive mode runs each slower rate one priority lower); use at least {}",
        if below == 1 { "" } else { "s" },
        below + 1
    );
    match (from_command_line, key) {
        (Some(_), _) | (None, None) => Err(ConfigError(format!(
            "{}: {}: {msg}",
            cx.path.display(),
            if from_command_line.is_some() {
                "--priority"
            } else {
                "realtime.priority"
            }
        ))),
        (None, Some(p)) => cx.err(p.span(), "realtime.priority", msg),
    }
}

/// Validates `[kpi]`: every number finite, bands positive, bounds ordered, references a
/// number or `"optimizer.<name>"`. Names are checked against the plugins at setup.
fn kpi(cx: &Ctx<'_>, raw: &RawKpi) -> Result<Kpi, ConfigError> {
    let mut tracks = Vec::new();
    for (i, t) in raw.track.iter().enumerate() {
        let table = t.get_ref();
        let key = |k: &str| format!("kpi.track[{i}].{k}");
        let reference = match table.reference.get_ref() {
            RawReference::Value(v) if !v.is_finite() => {
                return cx.err(table.reference.span(), &key("reference"), "must be finite")
            }
            RawReference::Value(v) => Reference::Value(*v),
            RawReference::Name(s) => match s.strip_prefix("optimizer.") {
                Some(name) if !name.is_empty() => Reference::OptimizerParameter(name.into()),
                _ => {
                    return cx.err(
                        table.reference.span(),
                        &key("reference"),
                        format!("'{s}' is neither a number nor \"optimizer.<parameter name>\""),
                    )
                }
            },
        };
        let band = match &table.band {
            Some(b) if !(*b.get_ref() > 0.0 && b.get_ref().is_finite()) => {
                return cx.err(
                    b.span(),
                    &key("band"),
                    format!("must be a positive number, got {}", b.get_ref()),
                )
            }
            b => b.as_ref().map(|b| *b.get_ref()),
        };
        tracks.push(Track {
            signal: table.signal.get_ref().clone(),
            reference,
            band,
            line: cx.line(t.span()),
        });
    }
    let mut input_bounds = Vec::new();
    for (name, b) in &raw.input_bounds {
        let key = format!("kpi.input_bounds.{name}");
        match b.get_ref()[..] {
            [lo, hi] if lo.is_finite() && hi.is_finite() && lo <= hi => {
                input_bounds.push(InputBound {
                    input: name.clone(),
                    lower: lo,
                    upper: hi,
                    line: cx.line(b.span()),
                })
            }
            [lo, hi] if lo.is_finite() && hi.is_finite() => {
                return cx.err(
                    b.span(),
                    &key,
                    format!("lower bound {lo} is above upper bound {hi}"),
                )
            }
            _ => {
                return cx.err(
                    b.span(),
                    &key,
                    format!(
                        "must be [lower, upper], two finite numbers; got {:?}",
                        b.get_ref()
                    ),
                )
            }
        }
    }
    Ok(Kpi {
        tracks,
        input_bounds,
    })
}

/// The names whose value `vals` (from [`resolve_named`]) leaves unset.
pub fn unset<'a>(vals: &[Option<f64>], names: &'a [String]) -> Vec<&'a str> {
    vals.iter()
        .zip(names)
        .filter(|(v, _)| v.is_none())
        .map(|(_, n)| n.as_str())
        .collect()
}

/// Resolves named values against `names` (by name, then by index `"3"`, then by GEMS's
/// default name such as `p_3`) into a full vector, erroring on unknown names.
pub fn resolve_named(
    file: &Path,
    section: &str,
    values: &[NamedValue],
    names: &[String],
    default_prefix: &str,
) -> Result<Vec<Option<f64>>, ConfigError> {
    let mut out = vec![None; names.len()];
    for v in values {
        let idx = names
            .iter()
            .position(|n| *n == v.key)
            .or_else(|| v.key.parse::<usize>().ok().filter(|&i| i < names.len()))
            .or_else(|| {
                v.key
                    .strip_prefix(default_prefix)
                    .and_then(|s| s.strip_prefix('_'))
                    .and_then(|s| s.parse::<usize>().ok())
                    .filter(|&i| i < names.len())
            });
        match idx {
            Some(i) => out[i] = Some(v.value),
            None => {
                return Err(ConfigError(format!(
                    "{}:{}: {section}.{}: no such name or index (known: {})",
                    file.display(),
                    v.line,
                    v.key,
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                )))
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[plugins]
model = "libm.so"
optimizer = "libo.so"
observer = "libb.so"
simulation = "libs.so"
"#;

    fn p(text: &str) -> Result<RunConfig, ConfigError> {
        parse(Path::new("dir/run.toml"), text, &Overrides::default())
    }

    #[test]
    fn minimal_file_resolves_paths_relative_to_the_file() {
        let c = p(MINIMAL).unwrap();
        assert_eq!(c.plugins.optimizer, PathBuf::from("dir/libo.so"));
        assert!(c.plugins.single_model());
        assert_eq!(c.period_ns, 1_000_000);
        assert_eq!(c.order, Order::Spec);
        assert_eq!(c.overrun, Overrun::Skip);
        assert_eq!(c.out_dir, PathBuf::from("runs/run"));
    }

    #[test]
    fn documented_keys_parse() {
        let text = format!(
            "{MINIMAL}[cycle]\nperiod_us = 1000\nsteps = 10000\norder = \"gems\"\noverrun = \"stop-after\"\nstop_after = 3\n[realtime]\npolicy = \"fifo\"\npriority = 80\ncpu = 0\nlock_memory = true\n[output]\ndir = \"runs/demo\"\n"
        );
        let c = p(&text).unwrap();
        assert_eq!(c.steps, Some(10000));
        assert_eq!(c.order, Order::Gems);
        assert_eq!(c.overrun, Overrun::StopAfter(3));
        assert_eq!(c.priority, 80);
        assert_eq!(c.cpu, Some(0));
        assert_eq!(c.out_dir, PathBuf::from("runs/demo"));
    }

    fn err_of(extra: &str) -> String {
        p(&format!("{MINIMAL}{extra}")).unwrap_err().0
    }

    #[test]
    fn unknown_key_names_key_and_line() {
        let e = err_of("[cycle]\nperiod_us = 1000\nbogus = 3\n");
        assert!(e.starts_with("dir/run.toml:9:"), "{e}");
        assert!(e.contains("bogus"), "{e}");
    }

    #[test]
    fn wrong_type_names_key_and_line() {
        let e = err_of("[cycle]\nperiod_us = \"fast\"\n");
        assert!(e.starts_with("dir/run.toml:8:"), "{e}");
        assert!(e.contains("period_us"), "{e}");
    }

    #[test]
    fn semantic_errors_name_key_and_line() {
        for (extra, key, line) in [
            ("[cycle]\nperiod_us = -5\n", "cycle.period_us", 8),
            ("[cycle]\nsteps = 0\n", "cycle.steps", 8),
            (
                "[realtime]\npolicy = \"fifo\"\npriority = 0\n",
                "realtime.priority",
                9,
            ),
            ("[realtime]\npriority = 100\n", "realtime.priority", 8),
            ("[realtime]\ncpu = 4096\n", "realtime.cpu", 8),
            ("[cycle]\norder = \"random\"\n", "cycle.order", 8),
        ] {
            let e = err_of(extra);
            assert!(
                e.starts_with(&format!("dir/run.toml:{line}: {key}")),
                "{extra:?} -> {e}"
            );
        }
    }

    #[test]
    fn rates_parse_and_bad_rates_name_the_key_and_line() {
        let c = p(MINIMAL).unwrap();
        assert_eq!(c.rates, Rates::default());
        let c = p(&format!(
            "{MINIMAL}[rates]\noptimizer = 10\nobserver = 1\nmode = \"inline\"\n"
        ))
        .unwrap();
        assert_eq!(
            c.rates,
            Rates {
                optimizer: 10,
                observer: 1,
                mode: RateMode::Inline
            }
        );
        for (extra, want) in [
            ("[rates]\noptimizer = 0\n", "dir/run.toml:8: rates.optimizer: must be a whole number"),
            ("[rates]\nobserver = -3\n", "dir/run.toml:8: rates.observer: must be a whole number"),
            ("[rates]\nmode = \"fast\"\n", "dir/run.toml:8: rates.mode: 'fast' is not one of"),
            ("[rates]\nspeed = 2\n", "dir/run.toml:8: unknown key 'speed'"),
            (
                "[realtime]\npriority = 1\n[rates]\noptimizer = 10\n",
                "dir/run.toml:8: realtime.priority: 1 leaves no room for the 1 slower rate below it",
            ),
            (
                "[realtime]\npriority = 2\n[rates]\noptimizer = 10\nobserver = 2\n",
                "dir/run.toml:8: realtime.priority: 2 leaves no room for the 2 slower rates",
            ),
            (
                "[cycle]\ndetails_horizon = 3\n[rates]\noptimizer = 10\n",
                "dir/run.toml:8: cycle.details_horizon: not available with a slower optimizer",
            ),
        ] {
            let e = err_of(extra);
            assert!(e.starts_with(want), "{extra:?}: {e}");
        }
        // Room enough, or no threads: accepted.
        for ok in [
            "[realtime]\npriority = 2\n[rates]\noptimizer = 10\n",
            "[realtime]\npriority = 1\n[rates]\noptimizer = 10\nmode = \"inline\"\n",
            "[realtime]\npriority = 1\n[rates]\noptimizer = 1\n",
        ] {
            p(&format!("{MINIMAL}{ok}")).unwrap_or_else(|e| panic!("{ok:?}: {e}"));
        }
        let ov = Overrides {
            priority: Some(1),
            ..Overrides::default()
        };
        let e = parse(
            Path::new("dir/run.toml"),
            &format!("{MINIMAL}[rates]\noptimizer = 10\n"),
            &ov,
        )
        .unwrap_err()
        .0;
        assert!(
            e.starts_with("dir/run.toml: --priority: 1 leaves no room"),
            "{e}"
        );
    }

    #[test]
    fn pin_false_leaves_the_thread_unpinned_and_plots_can_be_off() {
        let c = p(&format!(
            "{MINIMAL}[realtime]\npin = false\n[output]\nplots = false\n"
        ))
        .unwrap();
        assert_eq!((c.cpu, c.plots), (None, false));
        let c = p(MINIMAL).unwrap();
        assert!(c.cpu.is_some() && c.plots);
        let e = err_of("[realtime]\npin = false\ncpu = 0\n");
        assert!(
            e.starts_with("dir/run.toml:9: realtime.cpu: conflicts"),
            "{e}"
        );
    }

    #[test]
    fn bad_env_names_and_values_are_run_file_errors_with_the_line() {
        for (table, want) in [
            (
                "[env]\n\"\" = \"x\"\n",
                "dir/run.toml:2: env: a variable name must not be empty",
            ),
            (
                "[env]\n\"A=B\" = \"x\"\n",
                "dir/run.toml:2: env.'A=B': a variable name must not contain '='",
            ),
            (
                "[env]\nA = \"x\\u0000y\"\n",
                "dir/run.toml:2: env.'A': the value must not contain a NUL byte",
            ),
            (
                "[env]\n\"A\\u0000\" = \"x\"\n",
                "dir/run.toml:2: env.'A\\0': a variable name must not contain",
            ),
        ] {
            let e = p(&format!("{table}{MINIMAL}")).unwrap_err().0;
            assert!(e.starts_with(want), "{table:?}: {e}");
        }
    }

    #[test]
    fn a_truncated_file_names_no_comment_as_a_key() {
        let e = p("# A periodic real-time run\n[cycle]\nsteps = 3\n")
            .unwrap_err()
            .0;
        assert_eq!(e, "dir/run.toml: missing field `plugins`");
        let e = p(&format!("{MINIMAL}[cycle]\nst\reps = 3\n"))
            .unwrap_err()
            .0;
        assert!(!e.contains('\r'), "{e:?}");
        assert!(e.chars().all(|c| !c.is_control()), "{e:?}");
    }

    #[test]
    fn empty_output_dir_is_refused_with_its_line() {
        let e = err_of("[output]\ndir = \"\"\n");
        assert!(
            e.starts_with("dir/run.toml:8: output.dir: must not be empty"),
            "{e}"
        );
    }

    #[test]
    fn env_values_can_name_the_run_file_folder() {
        let c = p(&format!(
            "[env]\nPLANT = \"${{CONFIG_DIR}}/plant.conf\"\n{MINIMAL}"
        ))
        .unwrap();
        assert_eq!(
            c.env,
            vec![("PLANT".to_string(), "dir/plant.conf".to_string())]
        );
    }

    #[test]
    fn overrides_win() {
        // The file names the last CPU, the command line CPU 0 (on a machine with one CPU
        // they are the same, and the CPU check below cannot tell them apart).
        let last = rt_core::os::configured_cpus() - 1;
        let text = format!("{MINIMAL}[realtime]\ncpu = {last}\n");
        assert_eq!(p(&text).unwrap().cpu, Some(last), "without --cpu");
        let c = parse(
            Path::new("run.toml"),
            &text,
            &Overrides {
                steps: Some(5),
                period_us: Some(250),
                out: Some("x".into()),
                cpu: Some(0),
                priority: Some(10),
                require_rt: true,
            },
        )
        .unwrap();
        assert_eq!(c.steps, Some(5));
        assert_eq!(c.period_ns, 250_000);
        assert_eq!(c.out_dir, PathBuf::from("x"));
        assert_eq!(c.priority, 10);
        assert_eq!(c.cpu, Some(0), "--cpu 0");
        assert!(c.require_rt);
    }

    #[test]
    fn sample_time_defaults_to_the_run_files_period_and_never_to_the_override() {
        let with = |extra: &str, period_us: Option<u64>| {
            parse(
                Path::new("dir/run.toml"),
                &format!("{MINIMAL}{extra}"),
                &Overrides {
                    period_us,
                    ..Overrides::default()
                },
            )
            .unwrap()
        };
        let c = with("[cycle]\nperiod_us = 20000\n", None);
        assert_eq!(c.sample_time_s, Some(0.02));
        let c = with("[cycle]\nperiod_us = 20000\n", Some(1000));
        assert_eq!((c.period_ns, c.sample_time_s), (1_000_000, Some(0.02)));
        let c = with("[cycle]\nperiod_us = 1000\nsample_time_s = 0.05\n", Some(0));
        assert_eq!((c.period_ns, c.sample_time_s), (0, Some(0.05)));
        // Free-run without the key: unknown; the default period (1 ms) otherwise.
        assert_eq!(
            with("[cycle]\nperiod_us = 0\n", Some(500)).sample_time_s,
            None
        );
        assert_eq!(with("", None).sample_time_s, Some(0.001));
        for bad in ["0", "-0.02", "nan", "inf"] {
            let e = err_of(&format!("[cycle]\nsample_time_s = {bad}\n"));
            assert!(
                e.starts_with("dir/run.toml:8: cycle.sample_time_s: "),
                "{e}"
            );
        }
    }

    #[test]
    fn kpi_keys_parse() {
        let c = p(&format!(
            "{MINIMAL}[[kpi.track]]\nsignal = \"pos\"\nreference = 1\nband = 0.01\n[[kpi.track]]\nsignal = \"u.force\"\nreference = \"optimizer.setpoint\"\n[kpi]\ninput_bounds = {{ force = [-1, 1.5] }}\n"
        ))
        .unwrap();
        assert_eq!(
            c.kpi.tracks,
            vec![
                Track {
                    signal: "pos".into(),
                    reference: Reference::Value(1.0),
                    band: Some(0.01),
                    line: 7,
                },
                Track {
                    signal: "u.force".into(),
                    reference: Reference::OptimizerParameter("setpoint".into()),
                    band: None,
                    line: 11,
                },
            ]
        );
        assert_eq!(
            c.kpi.input_bounds,
            vec![InputBound {
                input: "force".into(),
                lower: -1.0,
                upper: 1.5,
                line: 15,
            }]
        );
        assert!(p(MINIMAL).unwrap().kpi.tracks.is_empty());
    }

    #[test]
    fn events_parse_at_a_step_or_a_time() {
        let c = p(&format!(
            "{MINIMAL}[cycle]\nperiod_us = 20000\n\
             [[events]]\nstep = 250\noptimizer.parameters = {{ kp = 4.0 }}\n\
             [[events]]\nt_s = 1.01\nobserver.model = {{ parameters = {{ mass = 1.5 }}, free = [\"mass\"] }}\n\
             optimizer.model.parameters = {{ mass = 1.2 }}\nobserver.parameters = {{ \"0\" = 1.0 }}\n"
        ))
        .unwrap();
        assert_eq!(c.events.len(), 2);
        let (a, b) = (&c.events[0], &c.events[1]);
        assert_eq!((a.index, a.line, a.step), (0, 9, 250));
        assert_eq!(a.changes.len(), 1);
        assert_eq!(a.changes[0].setter, Setter::OptimizerParameters);
        assert_eq!(
            (
                a.changes[0].values[0].key.as_str(),
                a.changes[0].values[0].value
            ),
            ("kp", 4.0)
        );
        // 1.01 s at 20 ms is step 50.5, rounded to 51 (away from zero).
        assert_eq!((b.index, b.line, b.step), (1, 12, 51));
        let setters: Vec<Setter> = b.changes.iter().map(|c| c.setter).collect();
        assert_eq!(
            setters,
            [
                Setter::ObserverParameters,
                Setter::OptimizerModel,
                Setter::ObserverModel
            ]
        );
        assert_eq!(b.changes[1].free, None, "no free: the flags so far");
        let free = b.changes[2].free.as_ref().expect("free given");
        assert_eq!((free[0].key.as_str(), free[0].line), ("mass", 14));
        assert!(p(MINIMAL).unwrap().events.is_empty());
    }

    #[test]
    fn event_errors_name_key_and_line() {
        let opt = "optimizer.parameters = { kp = 1.0 }";
        for (extra, want) in [
            (
                format!("[[events]]\n{opt}\n"),
                "dir/run.toml:7: events[0]: give step or t_s",
            ),
            (
                format!("[[events]]\nstep = 1\nt_s = 0.5\n{opt}\n"),
                "dir/run.toml:8: events[0]: give step or t_s, not both",
            ),
            (
                format!("[[events]]\nstep = -1\n{opt}\n"),
                "dir/run.toml:8: events[0].step: must not be negative, got -1",
            ),
            (
                format!("[[events]]\nt_s = -0.5\n{opt}\n"),
                "dir/run.toml:8: events[0].t_s: must be a finite time >= 0",
            ),
            (
                format!("[cycle]\nperiod_us = 0\n[[events]]\nt_s = 0.5\n{opt}\n"),
                "dir/run.toml:10: events[0].t_s: needs [cycle] sample_time_s",
            ),
            (
                "[[events]]\nstep = 3\n[[events]]\nstep = 4\n".to_string(),
                "dir/run.toml:7: events[0]: sets nothing",
            ),
            (
                "[[events]]\nstep = 3\noptimizer.model.lower = { mass = 1.0 }\n".to_string(),
                "dir/run.toml:9: unknown key 'optimizer.model.lower'",
            ),
            (
                "[[events]]\nstep = 3\nsetpoint = 1.0\n".to_string(),
                "dir/run.toml:9: unknown key 'setpoint'",
            ),
        ] {
            let e = err_of(&extra);
            assert!(e.starts_with(want), "{extra:?} -> {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn kpi_errors_name_key_and_line() {
        for (extra, key, line) in [
            (
                "[[kpi.track]]\nsignal = \"pos\"\nreference = \"setpoint\"\n",
                "kpi.track[0].reference",
                9,
            ),
            (
                "[[kpi.track]]\nsignal = \"pos\"\nreference = 1.0\nband = -1\n",
                "kpi.track[0].band",
                10,
            ),
            (
                "[[kpi.track]]\nsignal = \"pos\"\nreference = 0\n[[kpi.track]]\nsignal = \"x\"\nreference = nan\n",
                "kpi.track[1].reference",
                12,
            ),
            (
                "[kpi]\ninput_bounds = { force = [1.0, -1.0] }\n",
                "kpi.input_bounds.force",
                8,
            ),
            (
                "[kpi]\ninput_bounds = { force = [1.0] }\n",
                "kpi.input_bounds.force",
                8,
            ),
        ] {
            let e = err_of(extra);
            assert!(
                e.starts_with(&format!("dir/run.toml:{line}: {key}: ")),
                "{extra:?} -> {e}"
            );
        }
        let e = err_of("[[kpi.track]]\nsignal = \"pos\"\nreference = 1\nlimit = 2\n");
        assert!(e.starts_with("dir/run.toml:10: unknown key 'limit'"), "{e}");
        let e = err_of("[[kpi.track]]\nreference = 1\n");
        assert!(e.contains("signal"), "{e}");
    }

    #[test]
    fn names_resolve_by_name_index_and_default_name() {
        let names = vec!["kp".to_string(), "kd".to_string(), "ki".to_string()];
        let v = |k: &str, x: f64| NamedValue {
            key: k.into(),
            value: x,
            line: 1,
        };
        let r = resolve_named(
            Path::new("f"),
            "optimizer.parameters",
            &[v("kd", 1.0), v("2", 2.0), v("opt_p_0", 3.0)],
            &names,
            "opt_p",
        )
        .unwrap();
        assert_eq!(r, vec![Some(3.0), Some(1.0), Some(2.0)]);
        let e = resolve_named(
            Path::new("f"),
            "optimizer.parameters",
            &[v("zz", 1.0)],
            &names,
            "opt_p",
        )
        .unwrap_err();
        assert!(e.0.contains("optimizer.parameters.zz"), "{}", e.0);
    }

    proptest::proptest! {
        /// Any period, steps and priority are either accepted as given or refused with a
        /// message naming the key and its line; the parser never panics.
        #[test]
        fn numbers_are_validated(period in -5_000i64..5_000_000, steps in -5i64..100_000, prio in -5i64..120) {
            let text = format!("{MINIMAL}[cycle]\nperiod_us = {period}\nsteps = {steps}\n[realtime]\npriority = {prio}\n");
            match p(&text) {
                Ok(c) => {
                    proptest::prop_assert!(period >= 0 && steps >= 1 && (1..=99).contains(&prio));
                    proptest::prop_assert_eq!(c.period_ns, period as u64 * 1000);
                    proptest::prop_assert_eq!(c.steps, Some(steps as u64));
                    proptest::prop_assert_eq!(c.priority as i64, prio);
                }
                Err(e) => {
                    let expected = if period < 0 {
                        "dir/run.toml:8: cycle.period_us"
                    } else if steps < 1 {
                        "dir/run.toml:9: cycle.steps"
                    } else {
                        "dir/run.toml:11: realtime.priority"
                    };
                    let ok = e.0.starts_with(expected);
                    proptest::prop_assert!(ok, "{}", e.0);
                }
            }
        }

        /// Arbitrary text never panics the parser and errors are one line.
        #[test]
        fn arbitrary_text_gives_one_line_errors(s in "\\PC{0,200}") {
            if let Err(e) = p(&s) {
                proptest::prop_assert!(!e.0.contains('\n'), "{}", e.0);
            }
        }
    }

    /// The field names of `struct NAME` in this file: the parser's keys.
    fn parser_keys(name: &str) -> Vec<String> {
        let src = include_str!("config.rs");
        let start = src
            .find(&format!("struct {name} {{"))
            .unwrap_or_else(|| panic!("no struct {name}"));
        let body = &src[start..];
        let body = &body[..body.find("\n}").expect("the struct's end")];
        body.lines()
            .skip(1)
            .map(str::trim)
            .filter(|l| !l.starts_with('#') && !l.starts_with("//"))
            .filter_map(|l| l.split_once(':').map(|(k, _)| k.trim().to_string()))
            .collect()
    }

    /// The tables of a run file (`[name]`, also commented out as `# [name]`) and the keys
    /// each one shows (`key = ...`, also as `# key = ...`), each with whether a comment
    /// explains it (on its line or the line above).
    fn example_keys(text: &str) -> BTreeMap<String, Vec<(String, bool)>> {
        let mut tables: BTreeMap<String, Vec<(String, bool)>> = BTreeMap::new();
        let mut table = String::new();
        let mut previous = "";
        for line in text.lines() {
            let bare = line.trim_start_matches(['#', ' ']);
            // `[name]` or, for an array of tables, `[[name]]`.
            if let Some(name) = bare
                .strip_prefix('[')
                .and_then(|r| r.trim_start_matches('[').split_once(']'))
            {
                table = name.0.to_string();
                tables.entry(table.clone()).or_default();
            } else if let Some((key, _)) = bare.split_once('=') {
                let key = key.trim();
                if !key.is_empty() && key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
                    let explained = bare.contains('#') || previous.contains('#');
                    tables
                        .entry(table.clone())
                        .or_default()
                        .push((key.to_string(), explained));
                }
            }
            previous = line;
        }
        tables
    }

    #[test]
    fn the_double_integrator_example_shows_every_key_with_a_comment() {
        let text = include_str!("../../config/double-integrator.toml");
        let shown = example_keys(text);
        let tables = [
            ("plugins", "RawPlugins"),
            ("cycle", "RawCycle"),
            ("realtime", "RawRealtime"),
            ("rates", "RawRates"),
            ("output", "RawOutput"),
            ("optimizer", "RawEstimator"),
            ("observer", "RawEstimator"),
            ("optimizer.model", "RawModelParams"),
            ("observer.model", "RawModelParams"),
            ("scenario", "RawScenario"),
            ("safety", "RawSafety"),
            ("kpi", "RawKpi"),
            ("kpi.track", "RawTrack"),
            ("events", "RawEvent"),
            ("io", "RawIo"),
        ];
        // Every top-level table of the parser is here (env holds free keys).
        let mut top: Vec<String> = tables
            .iter()
            .filter(|(t, _)| !t.contains('.'))
            .map(|(t, _)| t.to_string())
            .collect();
        top.push("env".into());
        top.sort();
        let mut parsed = parser_keys("RawFile");
        parsed.sort();
        assert_eq!(parsed, top, "the tables of RawFile");
        assert!(shown.contains_key("env"), "no [env] table");
        for (table, raw) in tables {
            let keys = shown
                .get(table)
                .unwrap_or_else(|| panic!("no [{table}] table in the example"));
            for key in parser_keys(raw) {
                if tables.iter().any(|(t, _)| *t == format!("{table}.{key}")) {
                    continue; // a table of its own ([optimizer.model], [[kpi.track]])
                }
                match keys.iter().find(|(k, _)| *k == key) {
                    None => panic!("[{table}] {key} is not in config/double-integrator.toml"),
                    Some((_, explained)) => {
                        assert!(explained, "[{table}] {key} has no comment")
                    }
                }
            }
        }
        // And the parser takes the file as it stands (keys and types; the CPU it names is
        // this machine's business).
        toml::from_str::<RawFile>(text).expect("config/double-integrator.toml parses");
    }
}
