//! [`Outputs`]: the files of a run, each optional, and the `events.csv` rows they are
//! given; the headers of `truth.csv` and `opt_details.csv`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rt_core::ring::Call;

use crate::logs::file::{sync_dir, LogFile};
use crate::logs::record::writer::WriterState;
use crate::logs::trace;

/// One of the files in [`Outputs`]. `rt-runner run` creates them from a table of these
/// with one header function each (`run/mod.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFile {
    /// `GEMSTrace.log`.
    Trace,
    /// `MEAS.log`.
    Meas,
    /// `timing.csv`.
    Timing,
    /// `trace.csv`.
    TraceCsv,
    /// `truth.csv`.
    Truth,
    /// `opt_details.csv`.
    Details,
    /// `events.csv`.
    Events,
}

impl OutputFile {
    /// Every file, in the order they are created.
    pub const ALL: [OutputFile; 7] = [
        OutputFile::Trace,
        OutputFile::Meas,
        OutputFile::Timing,
        OutputFile::TraceCsv,
        OutputFile::Truth,
        OutputFile::Details,
        OutputFile::Events,
    ];

    /// The file name in the run folder.
    pub fn file_name(self) -> &'static str {
        match self {
            OutputFile::Trace => "GEMSTrace.log",
            OutputFile::Meas => "MEAS.log",
            OutputFile::Timing => "timing.csv",
            OutputFile::TraceCsv => "trace.csv",
            OutputFile::Truth => "truth.csv",
            OutputFile::Details => "opt_details.csv",
            OutputFile::Events => "events.csv",
        }
    }
}

/// The header line of `truth.csv`: `step,true_<state>...,true_<parameter>...`.
pub fn truth_header(n: &rt_core::plugin::Names) -> String {
    let true_names = n
        .states
        .iter()
        .chain(&n.parameters)
        .map(|s| format!("true_{s}"));
    crate::logs::csvfmt::line(std::iter::once("step".to_string()).chain(true_names))
}

/// The header line of `opt_details.csv`: `step,row,<input>...,<output>...,<state>...`.
pub fn details_header(n: &rt_core::plugin::Names) -> String {
    let columns = n.inputs.iter().chain(&n.outputs).chain(&n.states);
    crate::logs::csvfmt::line(
        ["step", "row"]
            .into_iter()
            .chain(columns.map(String::as_str)),
    )
}

/// The output files of a run; each is optional.
#[derive(Debug, Default)]
pub struct Outputs {
    /// `GEMSTrace.log`.
    pub trace: Option<LogFile>,
    /// `MEAS.log`.
    pub meas: Option<LogFile>,
    /// `timing.csv`.
    pub timing: Option<LogFile>,
    /// `opt_details.csv`: `getOptStepDetails` each step.
    pub details: Option<LogFile>,
    /// `truth.csv`: the simulation's true states and parameters each step.
    pub truth: Option<LogFile>,
    /// `trace.csv`: x, y, u, p at full precision, with the simulated time.
    pub trace_csv: Option<LogFile>,
    /// `events.csv`: the scenario events applied.
    pub events: Option<LogFile>,
    /// The `events.csv` row of each event, in the order of rt-core's event table (the base
    /// rate's, without the events of a slower plugin).
    pub event_rows: Vec<String>,
    /// How many of `event_rows` are in `events.csv`'s buffer.
    pub event_rows_written: usize,
    /// The `events.csv` rows of the events aimed at a slower plugin, by [`Call`] index
    /// (`Obs`, `Opt`), in the order of that rate's table.
    pub slow_event_rows: [Vec<String>; 2],
    /// The plugins' sample period, for `trace.csv`'s `t_s` (`None`: left empty).
    pub sample_time_s: Option<f64>,
    /// `timing_rate<N>.csv`, one per slower rate.
    pub rates: Vec<RateFile>,
    /// The texts of `GEMSTrace.log`'s last row.
    pub trace_cache: trace::RowCache,
    /// `[record]`: the trace, truth and details files it selects and decimates, and the
    /// KPIs computed as the run goes.
    pub record: Option<Box<crate::logs::record::Recorder>>,
    /// The live tap of the control socket (`rt-runner run --control`), if any.
    pub live: Option<Box<crate::logs::live::LiveTap>>,
    /// The rows of the host's parameter changes (`--control` with `[tune]`), for
    /// `events.csv` (layout 2).
    pub host_rows: Option<crate::logs::events_csv::HostRows>,
}

/// The timing file of one slower rate.
#[derive(Debug)]
pub struct RateFile {
    /// The rate's divisor.
    pub divisor: u64,
    /// The calls at that rate.
    pub calls: Vec<Call>,
    /// `timing_rate<N>.csv`.
    pub file: LogFile,
}

impl Outputs {
    /// Appends to `events.csv` the rows of the base rate's events from the first not yet
    /// written up to (not including) the one at `upto` in the table.
    pub(crate) fn append_event_rows(&mut self, upto: usize) {
        let Some(f) = self.events.as_mut() else {
            return;
        };
        let upto = upto.min(self.event_rows.len());
        for row in self
            .event_rows
            .get(self.event_rows_written..upto)
            .unwrap_or(&[])
        {
            f.buf().extend_from_slice(row.as_bytes());
        }
        self.event_rows_written = self.event_rows_written.max(upto);
    }

    /// The place of one file.
    pub fn slot(&mut self, f: OutputFile) -> &mut Option<LogFile> {
        match f {
            OutputFile::Trace => &mut self.trace,
            OutputFile::Meas => &mut self.meas,
            OutputFile::Timing => &mut self.timing,
            OutputFile::TraceCsv => &mut self.trace_csv,
            OutputFile::Truth => &mut self.truth,
            OutputFile::Details => &mut self.details,
            OutputFile::Events => &mut self.events,
        }
    }

    fn each(&mut self) -> impl Iterator<Item = &mut LogFile> {
        [
            self.trace.as_mut(),
            self.meas.as_mut(),
            self.timing.as_mut(),
            self.trace_csv.as_mut(),
            self.details.as_mut(),
            self.truth.as_mut(),
            self.events.as_mut(),
        ]
        .into_iter()
        .flatten()
        .chain(self.rates.iter_mut().map(|r| &mut r.file))
    }

    /// The files the logger writes itself (not those of `[record]`'s writers).
    pub fn files(&self) -> impl Iterator<Item = &LogFile> {
        [
            self.trace.as_ref(),
            self.meas.as_ref(),
            self.timing.as_ref(),
            self.trace_csv.as_ref(),
            self.details.as_ref(),
            self.truth.as_ref(),
            self.events.as_ref(),
        ]
        .into_iter()
        .flatten()
        .chain(self.rates.iter().map(|r| &r.file))
    }

    /// What every file and every writer of `[record]` has done.
    pub fn states(&self) -> impl Iterator<Item = WriterState<'_>> {
        self.files()
            .map(LogFile::state)
            .chain(self.record.iter().flat_map(|r| r.states()))
    }

    /// The first write error of any file.
    pub fn first_error(&self) -> Option<String> {
        self.states().find_map(|s| s.error.map(str::to_string))
    }

    /// The largest number of records any file lost.
    pub fn records_lost(&self) -> u64 {
        self.states().map(|s| s.records_lost).max().unwrap_or(0)
    }

    /// Writes what every file has buffered.
    pub fn flush(&mut self) {
        for f in self.each() {
            f.flush();
        }
        if let Some(r) = self.record.as_mut() {
            r.flush();
        }
    }

    /// The last step every file has on disk (the smallest of the files' last steps); `None`
    /// when a file has none or there are no files.
    pub fn last_step_on_disk(&self) -> Option<u64> {
        self.states()
            .map(|s| s.last_step)
            .collect::<Option<Vec<u64>>>()
            .and_then(|v| v.into_iter().min())
    }

    /// Makes the logs durable at the end of a run (also before the flight recorder says
    /// "steps 0-N are on disk"): writes what every file has buffered, `fdatasync`s each file,
    /// then `fsync`s the run folder and its parent, so that the new directory entries
    /// survive a power loss too. Returns how long the syncs took.
    pub fn finish(&mut self) -> Duration {
        self.flush();
        let start = Instant::now();
        for f in self.each() {
            f.sync();
        }
        if let Some(r) = self.record.as_mut() {
            r.finish();
        }
        let mut dirs: Vec<PathBuf> = Vec::new();
        for s in self.states() {
            if let Some(d) = s.path.parent() {
                if !dirs.iter().any(|x| x == d) {
                    dirs.push(d.to_path_buf());
                }
            }
        }
        for d in dirs {
            sync_dir(&d);
            if let Some(parent) = d.parent() {
                sync_dir(if parent.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    parent
                });
            }
        }
        start.elapsed()
    }
}
