//! Run files (TOML). Every error names the file, the line and the key. Plugin paths resolve
//! relative to the run file; the output folder relative to the current directory.
//!
//! See `config/*.toml` for commented examples of every key.
//!
//! `parse` reads the file as TOML and hands each section to its module: `plugins`, `cycle`
//! (with the run's length), `realtime`, `rates`, `output`, `params` (`[optimizer]`,
//! `[observer]` and their model parameters), `scenario`, `safety`, `events`, `kpi`, `record`,
//! `io` (the plant over UDP) and `env`.
//! `error` maps a byte span to its line and a TOML error to its line and key.

mod cycle;
mod env;
mod error;
mod events;
mod io;
mod kpi;
mod output;
mod params;
mod parse;
mod plugins;
mod rates;
mod realtime;
mod record;
mod safety;
mod scenario;
#[cfg(test)]
mod tests;

pub use error::{printable, quoted, ConfigError};
pub use events::{EventChange, EventSpec};
pub use kpi::{InputBound, Kpi, Reference, Track};
pub use params::{resolve_named, unset, EstimatorParams, ModelParams, NamedValue};
pub use parse::{load, parse};
pub use record::{glob_match, Capture, Format, Level, Record, Trigger, DEFAULT_PART_STEPS};
pub use scenario::Scenario;

use std::path::PathBuf;

use rt_core::cycle::{NanPolicy, Order, Overrun};
use rt_core::os::Policy;
use rt_core::plugin::{LoadError, Role};
use rt_core::rates::Rates;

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
    /// `[record]` (`None`: no section, every step of every file `[output]` asks for).
    pub record: Option<Record>,
    /// `--force`: no refusal of a run whose files would not fit on the disk.
    pub force: bool,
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
    /// `--force`: run even when the estimate of the recorded bytes exceeds the free space.
    pub force: bool,
}
