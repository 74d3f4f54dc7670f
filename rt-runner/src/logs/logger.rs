//! The logger thread: drains the ring, writes the log files, builds the histograms, shows the
//! live status line. It runs at normal priority, on another CPU than the RT thread, and may
//! allocate and block; the RT thread never waits for it in periodic mode.
//!
//! Files are written so that a failure never leaves half a line: complete lines are collected
//! in memory and written in large chunks; if a write fails (a full disk), the file is cut back
//! to the end of the last complete chunk, the error is kept for the report, the run is asked
//! to stop, and every record that could not be written is counted as lost.

use std::fs::File;
use std::io::{self, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use rt_core::cycle::Status;
use rt_core::ring::{
    flags, slow_flags, Call, CycleRecord, Entry, LogEnd, SlotLayout, SlotView, SlowRecord,
};

use crate::logs::{rt_drift, trace};

/// Chunk size of the file writes.
const CHUNK: usize = 256 << 10;

/// Bytes written between two starts of their writeback to disk: the final `fdatasync` of a
/// long free run then waits for the last few megabytes, not for hundreds.
const WRITEBACK: u64 = 8 << 20;

/// An output file that is only ever cut at line boundaries.
#[derive(Debug)]
pub struct LogFile {
    path: PathBuf,
    file: File,
    buf: Vec<u8>,
    good_len: u64,
    written_back: u64,
    records_in_buf: u64,
    records_written: u64,
    records_lost: u64,
    error: Option<String>,
    last_in_buf: Option<u64>,
    last_written: Option<u64>,
}

impl LogFile {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(LogFile {
            path: path.to_path_buf(),
            file: File::create(path)?,
            buf: Vec::with_capacity(CHUNK + 4096),
            good_len: 0,
            written_back: 0,
            records_in_buf: 0,
            records_written: 0,
            records_lost: 0,
            error: None,
            last_in_buf: None,
            last_written: None,
        })
    }

    /// Like [`LogFile::commit`] for one record of step `step`.
    pub fn commit_step(&mut self, step: u64) {
        if self.error.is_none() {
            self.last_in_buf = Some(step);
        }
        self.commit(1);
    }

    /// The step of the last record on disk.
    pub fn last_step_written(&self) -> Option<u64> {
        self.last_written
    }

    /// The buffer to append complete lines to; call [`LogFile::commit`] after each record.
    pub fn buf(&mut self) -> &mut Vec<u8> {
        &mut self.buf
    }

    /// Marks the lines appended since the last commit as one record, and writes a chunk when
    /// the buffer is full.
    pub fn commit(&mut self, records: u64) {
        if self.error.is_some() {
            self.buf.clear();
            self.records_lost += records;
            return;
        }
        self.records_in_buf += records;
        if self.buf.len() >= CHUNK {
            self.flush();
        }
    }

    /// Writes what is buffered. On failure the file is cut back to its last good length.
    pub fn flush(&mut self) {
        if self.error.is_some() {
            self.buf.clear();
            return;
        }
        // Records without lines (events.csv in a cycle without events) are written as soon
        // as they are committed.
        match self.file.write_all(&self.buf) {
            Ok(()) => {
                self.good_len += self.buf.len() as u64;
                self.records_written += self.records_in_buf;
                if self.last_in_buf.is_some() {
                    self.last_written = self.last_in_buf;
                }
                if self.good_len - self.written_back >= WRITEBACK {
                    // Only a head start for fdatasync, which reports any error: a failure
                    // here (a filesystem without it) changes nothing else.
                    let len = self.good_len - self.written_back;
                    let _ = rt_core::os::start_writeback(&self.file, self.written_back, len);
                    self.written_back = self.good_len;
                }
            }
            Err(e) => {
                let _ = self.file.set_len(self.good_len);
                self.records_lost += self.records_in_buf;
                self.error = Some(format!("{}: {e}", self.path.display()));
            }
        }
        self.records_in_buf = 0;
        self.buf.clear();
    }

    /// `fdatasync`: what was written reaches the disk. A failure is kept like a write
    /// error (the records may not be on disk).
    pub fn sync(&mut self) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.file.sync_data() {
            self.error = Some(format!("{}: fdatasync: {e}", self.path.display()));
        }
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Records on disk.
    pub fn records_written(&self) -> u64 {
        self.records_written
    }

    /// Records that could not be written.
    pub fn records_lost(&self) -> u64 {
        self.records_lost
    }
}

/// The layout of `timing.csv`: which columns, in which order, with which meaning. Raise it
/// with any change to [`TIMING_HEADER`] or to a column's meaning; `rt-runner report` refuses
/// a layout it does not know.
pub const TIMING_LAYOUT: u32 = 3;

/// The first line of `timing.csv`, naming its layout: `# rt-runner timing.csv layout 3`.
pub const TIMING_LAYOUT_PREFIX: &str = "# rt-runner timing.csv layout ";

/// The lines before the first record of `timing.csv`: the layout line and the column names.
pub fn timing_header() -> String {
    format!("{TIMING_LAYOUT_PREFIX}{TIMING_LAYOUT}\n{TIMING_HEADER}")
}

/// The header line of `timing.csv` (after the layout line); one line per executed cycle
/// follows. All times are CLOCK_MONOTONIC nanoseconds; `*_start_ns` are absolute, durations
/// relative. Layout 2 added `event_ns` (the time in the setters of the scenario events
/// applied before the cycle's calls) and `events` (how many), flag 32 marking those cycles.
/// Layout 3 added `io_rtt_ns`: the round trip of the step request to a plant over UDP (0 for
/// a plant in the process, 4294967295 for a step whose reply did not come in time).
pub const TIMING_HEADER: &str = "step,release_ns,wake_ns,end_ns,done_ns,query_ns,obs_start_ns,obs_ns,opt_start_ns,opt_ns,sim_start_ns,sim_ns,obs_cpu_ns,opt_cpu_ns,sim_cpu_ns,skipped_before,flags,event_ns,events,io_rtt_ns\n";

/// The header line of layout 2 (before the plant over UDP), which `rt-runner report` still
/// reads.
pub const TIMING_HEADER_V2: &str = "step,release_ns,wake_ns,end_ns,done_ns,query_ns,obs_start_ns,obs_ns,opt_start_ns,opt_ns,sim_start_ns,sim_ns,obs_cpu_ns,opt_cpu_ns,sim_cpu_ns,skipped_before,flags,event_ns,events\n";

/// The header line of layout 1 (before scenario events), which `rt-runner report` still
/// reads.
pub const TIMING_HEADER_V1: &str = "step,release_ns,wake_ns,end_ns,done_ns,query_ns,obs_start_ns,obs_ns,opt_start_ns,opt_ns,sim_start_ns,sim_ns,obs_cpu_ns,opt_cpu_ns,sim_cpu_ns,skipped_before,flags\n";

/// The header line of timing.csv layout `layout` (1 to 3).
pub fn timing_header_of(layout: u32) -> Option<&'static str> {
    match layout {
        1 => Some(TIMING_HEADER_V1),
        2 => Some(TIMING_HEADER_V2),
        TIMING_LAYOUT => Some(TIMING_HEADER),
        _ => None,
    }
}

/// Appends one `timing.csv` line.
pub fn format_timing(buf: &mut Vec<u8>, r: &CycleRecord) {
    let mut it = itoa::Buffer::new();
    let fields = [
        r.step,
        r.release_ns,
        r.wake_ns,
        r.end_ns,
        r.done_ns,
        r.query_ns,
        r.call_start_ns[0],
        r.call_ns[0],
        r.call_start_ns[1],
        r.call_ns[1],
        r.call_start_ns[2],
        r.call_ns[2],
        r.call_cpu_ns[0],
        r.call_cpu_ns[1],
        r.call_cpu_ns[2],
        u64::from(r.skipped_before),
        u64::from(r.flags),
        r.event_ns,
        u64::from(r.event_count),
        u64::from(r.io_rtt_ns),
    ];
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            buf.push(b',');
        }
        buf.extend_from_slice(it.format(*f).as_bytes());
    }
    buf.push(b'\n');
}

/// Parses one `timing.csv` line back into a record: 20 fields (layout 3), 19 (layout 2,
/// without `io_rtt_ns`), or 17 (layout 1, without events). `event_first` is not in the file
/// and reads as 0.
pub fn parse_timing(line: &str) -> Option<CycleRecord> {
    // Into an array, not a Vec: a line of a million-step run is read a million times.
    let mut v = [0u64; 20];
    let mut len = 0;
    for f in line.split(',') {
        *v.get_mut(len)? = f.trim().parse().ok()?;
        len += 1;
    }
    if len != 17 && len != 19 && len != 20 {
        return None;
    }
    Some(CycleRecord {
        step: v[0],
        release_ns: v[1],
        wake_ns: v[2],
        end_ns: v[3],
        done_ns: v[4],
        query_ns: v[5],
        call_start_ns: [v[6], v[8], v[10]],
        call_ns: [v[7], v[9], v[11]],
        call_cpu_ns: [v[12], v[13], v[14]],
        skipped_before: v[15] as u32,
        flags: v[16] as u8,
        event_ns: v[17],
        event_first: 0,
        event_count: v[18].min(u64::from(u16::MAX)) as u16,
        io_rtt_ns: v[19].min(u64::from(u32::MAX)) as u32,
    })
}

/// The layout of `timing_rate<N>.csv` (one file per slower rate): raise it with any change to
/// [`TIMING_RATE_HEADER`] or to a column's meaning. Layout 2 added `event_ns` as the last
/// column, so that the columns of layout 1 keep their places.
pub const TIMING_RATE_LAYOUT: u32 = 2;

/// The first line of `timing_rate<N>.csv`, naming its layout.
pub const TIMING_RATE_LAYOUT_PREFIX: &str = "# rt-runner timing_rate.csv layout ";

/// The column names of `timing_rate<N>.csv`; one line per slow call follows, in the order the
/// base rate saw them complete. `tick` is the base tick whose inputs the call computed from,
/// `function` the C function, `start_ns` and `done_ns` (the hand-over of the result) are
/// absolute CLOCK_MONOTONIC times, `call_ns` and `cpu_ns` durations, `deadline_ns` the release
/// of tick `tick + N` (0 in free-run), `ready` 1 when the result was there by then,
/// `event_ns` the time in the setters of the scenario events the rate applied just before
/// the call, on the thread that made it (0 when none was due).
pub const TIMING_RATE_HEADER: &str =
    "tick,function,start_ns,call_ns,cpu_ns,done_ns,deadline_ns,ready,event_ns\n";

/// The lines before the first record of `timing_rate<N>.csv`.
pub fn timing_rate_header() -> String {
    format!("{TIMING_RATE_LAYOUT_PREFIX}{TIMING_RATE_LAYOUT}\n{TIMING_RATE_HEADER}")
}

/// The file name of a slower rate's timing: `timing_rate10.csv` for divisor 10.
pub fn timing_rate_name(divisor: u64) -> String {
    format!("timing_rate{divisor}.csv")
}

/// Appends one `timing_rate<N>.csv` line.
pub fn format_timing_rate(buf: &mut Vec<u8>, s: &SlowRecord) {
    let mut it = itoa::Buffer::new();
    buf.extend_from_slice(it.format(s.tick).as_bytes());
    buf.push(b',');
    buf.extend_from_slice(s.call().function().as_bytes());
    for f in [s.start_ns, s.call_ns, s.cpu_ns, s.done_ns, s.deadline_ns] {
        buf.push(b',');
        buf.extend_from_slice(it.format(f).as_bytes());
    }
    buf.extend_from_slice(if s.ready() { b",1," } else { b",0," });
    buf.extend_from_slice(it.format(s.event_ns).as_bytes());
    buf.push(b'\n');
}

/// The figures of one slower call, from its [`SlowRecord`]s.
#[derive(Debug, Clone)]
pub struct SlowStats {
    /// The call's duration.
    pub call_ns: Histogram<u32>,
    /// Calls seen.
    pub records: u64,
    /// Calls whose result was not ready by its deadline.
    pub late: u64,
}

/// Latency and duration histograms, built on the logger thread from the records.
#[derive(Debug, Clone)]
pub struct Stats {
    /// Wake-up latency.
    pub wake_latency: Histogram<u32>,
    /// Cycle execution time.
    pub cycle_exec: Histogram<u32>,
    /// Per call duration, indexed by [`Call`].
    pub calls: [Histogram<u32>; 3],
    /// The executive's own time per cycle: cycle minus calls.
    pub overhead: Histogram<u32>,
    /// Start of the first call after the release (the I/O instant in `io-first` order).
    pub first_call_offset: Histogram<u32>,
    /// Records seen.
    pub records: u64,
    /// Records flagged as missed.
    pub misses: u64,
    /// Skipped periods seen in records.
    pub skipped: u64,
    /// Wake latencies in buckets of `bucket_ns` (1 µs unless changed), for cyclictest-style
    /// output.
    pub us_buckets: Vec<u64>,
    /// The width of one `us_buckets` bucket in ns: 1000 (cyclictest), 1 (cyclictest `-N`).
    pub bucket_ns: u64,
    /// Latencies at or above the last bucket.
    pub us_overflows: u64,
    /// Cycle numbers of the first overflows (as many as there are buckets, at least 1024).
    pub overflow_cycles: Vec<u64>,
    /// Minimum wake latency (ns).
    pub min_latency_ns: u64,
    /// Sum of wake latencies (ns), for the average.
    pub sum_latency_ns: u128,
    /// Sum of wake latencies each truncated to whole `bucket_ns`, for cyclictest's average.
    pub sum_latency_buckets: u128,
    /// The last wake latency (ns), cyclictest's `Act`.
    pub last_latency_ns: u64,
    /// Maximum wake latency (ns).
    pub max_latency_ns: u64,
    /// Whether the cycle's own figures are recorded: wake-up latency, release offsets, cycle
    /// time and overhead. GEMS's `-r` records only the per-call durations, the figures of its
    /// MEAS.log, to keep up with a free-running cycle.
    pub periodic: bool,
    /// The RT thread's busiest RT throttling period.
    pub busy: BusyWindow,
    /// The slower calls' figures, indexed by [`Call`] (`Obs`, `Opt`).
    pub slow: [SlowStats; 2],
}

/// The most time the RT thread ran (did not sleep) within any window of `window_ns`: with
/// the RT throttling period as the window, whether the kernel's RT throttling could have
/// stopped the thread. The thread runs from its wake-up to the cycle's end, and from the end
/// of the previous cycle when it did not sleep in between (its release had passed, or a
/// free-run, whose release is its wake-up). A stretch counts wholly in the windows that
/// contain its start.
#[derive(Debug, Clone)]
pub struct BusyWindow {
    window_ns: u64,
    recent: std::collections::VecDeque<(u64, u64)>,
    sum_ns: u64,
    max_ns: u64,
    last_done_ns: Option<u64>,
}

impl BusyWindow {
    /// An empty window of `window_ns` (0 = not tracked).
    pub fn new(window_ns: u64) -> Self {
        BusyWindow {
            window_ns,
            recent: std::collections::VecDeque::new(),
            sum_ns: 0,
            max_ns: 0,
            last_done_ns: None,
        }
    }

    /// Changes the window (before the first cycle).
    pub fn set_window(&mut self, window_ns: u64) {
        *self = BusyWindow::new(window_ns);
    }

    /// Adds one cycle released at `release_ns`, woken at `wake_ns`, done at `done_ns`.
    pub fn add(&mut self, release_ns: u64, wake_ns: u64, done_ns: u64) {
        if self.window_ns == 0 {
            return;
        }
        let start = match self.last_done_ns {
            Some(prev) if release_ns <= prev || release_ns == wake_ns => prev.min(wake_ns),
            _ => wake_ns,
        };
        self.last_done_ns = Some(done_ns);
        let busy = done_ns.saturating_sub(start);
        self.recent.push_back((start, busy));
        self.sum_ns += busy;
        while let Some(&(w, b)) = self.recent.front() {
            if w.saturating_add(self.window_ns) >= done_ns {
                break;
            }
            self.recent.pop_front();
            self.sum_ns -= b;
        }
        self.max_ns = self.max_ns.max(self.sum_ns);
    }

    /// The busiest window's busy time.
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }
}

/// Durations from 1 ns to 100 s at 3 significant digits; longer ones count as 100 s. `u32`
/// counts keep the seven histograms small enough for the cache (the logger records five or
/// seven values per cycle).
fn histogram() -> Histogram<u32> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

impl Stats {
    /// Empty statistics with `buckets` 1-µs latency buckets.
    pub fn new(buckets: usize) -> Self {
        Stats {
            wake_latency: histogram(),
            cycle_exec: histogram(),
            calls: [histogram(), histogram(), histogram()],
            overhead: histogram(),
            first_call_offset: histogram(),
            records: 0,
            misses: 0,
            skipped: 0,
            us_buckets: vec![0; buckets],
            bucket_ns: 1000,
            us_overflows: 0,
            overflow_cycles: Vec::new(),
            min_latency_ns: u64::MAX,
            sum_latency_ns: 0,
            sum_latency_buckets: 0,
            last_latency_ns: 0,
            max_latency_ns: 0,
            periodic: true,
            busy: BusyWindow::new(1_000_000_000),
            slow: [0, 1].map(|_| SlowStats {
                call_ns: histogram(),
                records: 0,
                late: 0,
            }),
        }
    }

    /// Statistics for a free-running run: no latency histograms.
    pub fn free_run() -> Self {
        Stats {
            periodic: false,
            ..Stats::new(0)
        }
    }

    /// Adds the record of one call of a slower rate.
    pub fn add_slow(&mut self, s: &SlowRecord) {
        let c = s.call();
        if s.flags & slow_flags::THREAD != 0 {
            // On its own thread: not among the cycle's calls, counted here.
            self.calls[c as usize].saturating_record(s.call_ns.max(1));
        }
        let st = &mut self.slow[c as usize];
        st.call_ns.saturating_record(s.call_ns.max(1));
        st.records += 1;
        st.late += u64::from(!s.ready());
    }

    /// Adds one record.
    pub fn add(&mut self, r: &CycleRecord, first_call: Call) {
        for c in Call::ALL {
            if r.flags & flags::not_run(c) == 0 {
                self.calls[c as usize].saturating_record(r.call_ns[c as usize].max(1));
            }
        }

        self.records += 1;
        if !self.periodic {
            return;
        }
        self.cycle_exec.saturating_record(r.cycle_exec_ns().max(1));
        self.overhead.saturating_record(r.overhead_ns().max(1));
        let lat = r.wake_latency_ns();
        self.wake_latency.saturating_record(lat.max(1));
        // The first call that ran (with slower rates, the first in the order may not have).
        let first = if r.flags & flags::not_run(first_call) == 0 {
            r.call_start_ns[first_call as usize]
        } else {
            Call::ALL
                .iter()
                .filter(|&&c| r.flags & flags::not_run(c) == 0)
                .map(|&c| r.call_start_ns[c as usize])
                .min()
                .unwrap_or(r.wake_ns)
        };
        self.first_call_offset
            .saturating_record(first.saturating_sub(r.release_ns).max(1));
        self.busy.add(r.release_ns, r.wake_ns, r.done_ns);
        self.misses += u64::from(r.missed());
        self.skipped += u64::from(r.skipped_before);
        self.min_latency_ns = self.min_latency_ns.min(lat);
        self.max_latency_ns = self.max_latency_ns.max(lat);
        self.sum_latency_ns += u128::from(lat);
        self.last_latency_ns = lat;
        let bucket = lat / self.bucket_ns;
        self.sum_latency_buckets += u128::from(bucket);
        if let Some(n) = self.us_buckets.get_mut(bucket as usize) {
            *n += 1;
        } else {
            self.us_overflows += 1;
            if self.overflow_cycles.len() < self.us_buckets.len().max(1024) {
                self.overflow_cycles.push(r.step);
            }
        }
    }
}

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
    fn append_event_rows(&mut self, upto: usize) {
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

    /// The files that are written.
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

    /// The first write error of any file.
    pub fn first_error(&self) -> Option<String> {
        self.files().find_map(|f| f.error().map(str::to_string))
    }

    /// The largest number of records any file lost.
    pub fn records_lost(&self) -> u64 {
        self.files().map(LogFile::records_lost).max().unwrap_or(0)
    }

    /// Writes what every file has buffered.
    pub fn flush(&mut self) {
        for f in self.each() {
            f.flush();
        }
    }

    /// The last step every file has on disk (the smallest of the files' last steps); `None`
    /// when a file has none or there are no files.
    pub fn last_step_on_disk(&self) -> Option<u64> {
        self.files()
            .map(LogFile::last_step_written)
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
        let mut dirs: Vec<PathBuf> = Vec::new();
        for f in self.each() {
            f.sync();
            if let Some(d) = f.path().parent() {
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

/// `fsync` of a folder, for its directory entries; best effort (some file systems refuse).
pub fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    }) {
        let _ = d.sync_all();
    }
}

/// The logger's state.
#[derive(Debug)]
pub struct Logger {
    /// The files.
    pub outputs: Outputs,
    /// The statistics.
    pub stats: Stats,
    /// The call order (for MEAS.log and the first-call offset).
    pub order: [Call; 3],
    /// The slot layout.
    pub layout: SlotLayout,
    /// The last step written, for the report.
    pub last_step: Option<u64>,
    /// The timeline plot's series, gathered from the records as `timing.csv` is written from
    /// them (`None`: not gathered). With `stats`, the timing plots of a single-rate run.
    pub figures: Option<Box<crate::report::plots::TimingSeries>>,
}

impl Logger {
    /// The last step on disk in every file, or the last step handled when no file is written.
    pub fn last_step_on_disk(&self) -> Option<u64> {
        if self.outputs.files().next().is_some() {
            self.outputs.last_step_on_disk()
        } else {
            self.last_step
        }
    }

    /// Handles one entry.
    pub fn handle(&mut self, e: &Entry) {
        self.handle_with(e, &[]);
    }

    /// After the last record: writes the `events.csv` rows of the first `applied` events
    /// (`Status::events_applied`) that no record brought, because the records of their
    /// cycles were dropped or the run stopped before those cycles were logged.
    pub fn write_unlogged_events(&mut self, applied: u64) {
        self.outputs.append_event_rows(applied as usize);
        if let Some(f) = self.outputs.events.as_mut() {
            f.commit(0);
        }
    }

    /// Handles one entry and the records of the slower rates' calls that go with it.
    pub fn handle_with(&mut self, e: &Entry, slow: &[SlowRecord]) {
        let r = &e.record;
        let v = self.layout.split(&e.data);
        self.stats.add(r, self.order[0]);
        for s in slow {
            self.stats.add_slow(s);
        }
        if let Some(t) = self.figures.as_mut() {
            t.add(r);
        }
        if let Some(f) = self.outputs.trace.as_mut() {
            trace::format_row(f.buf(), r.step, &v, &mut self.outputs.trace_cache);
            f.commit_step(r.step);
        }
        if let Some(f) = self.outputs.meas.as_mut() {
            trace::format_meas(f.buf(), self.order, r, slow);
            f.commit_step(r.step);
        }
        if let Some(f) = self.outputs.timing.as_mut() {
            format_timing(f.buf(), r);
            f.commit_step(r.step);
        }
        if let Some(f) = self.outputs.trace_csv.as_mut() {
            crate::logs::trace_csv::format_row(f.buf(), r.step, self.outputs.sample_time_s, &v);
            f.commit_step(r.step);
        }
        if let Some(f) = self.outputs.details.as_mut() {
            if r.flags & rt_core::ring::flags::OPT_DETAILS != 0 {
                format_details(f.buf(), r.step, &v, &self.layout);
            }
            f.commit_step(r.step);
        }
        if let Some(f) = self.outputs.truth.as_mut() {
            format_truth(f.buf(), r, &v);
            f.commit_step(r.step);
        }
        if r.flags & rt_core::ring::flags::EVENT != 0 {
            // Up to this record's last event, with those applied in cycles whose records
            // were dropped before it.
            self.outputs
                .append_event_rows(r.event_first as usize + usize::from(r.event_count));
        }
        if let Some(f) = self.outputs.events.as_mut() {
            // The events a slower rate applied before its calls, from its own table, at the
            // tick of the call they preceded.
            for s in slow.iter().filter(|s| s.event_count > 0) {
                let rows = &self.outputs.slow_event_rows[s.call as usize & 1];
                let applied = rows.iter().skip(s.event_first as usize);
                for row in applied.take(usize::from(s.event_count)) {
                    let dt = self.outputs.sample_time_s;
                    crate::logs::events_csv::restamp(f.buf(), row, s.tick, dt);
                }
            }
            f.commit_step(r.step);
        }
        for rf in &mut self.outputs.rates {
            for s in slow.iter().filter(|s| rf.calls.contains(&s.call())) {
                format_timing_rate(rf.file.buf(), s);
            }
            // One commit per base tick, lines or not, like opt_details.csv.
            rf.file.commit_step(r.step);
        }
        self.last_step = Some(r.step);
    }
}

fn push_values(buf: &mut Vec<u8>, vals: &[f64]) {
    for &x in vals {
        buf.push(b',');
        if x.is_finite() {
            let mut r = ryu::Buffer::new();
            buf.extend_from_slice(r.format_finite(x).as_bytes());
        } else {
            buf.extend_from_slice(format!("{x}").as_bytes());
        }
    }
}

/// Appends the `opt_details.csv` lines of one step: one line per horizon row,
/// `step,row,u...,y...,x...`.
fn format_details(buf: &mut Vec<u8>, step: u64, v: &SlotView<'_>, l: &SlotLayout) {
    for row in 0..l.details_horizon {
        buf.extend_from_slice(format!("{step},{row}").as_bytes());
        push_values(buf, &v.details_u[row * l.nu..(row + 1) * l.nu]);
        push_values(buf, &v.details_y[row * l.ny..(row + 1) * l.ny]);
        push_values(buf, &v.details_x[row * l.nx..(row + 1) * l.nx]);
        buf.push(b'\n');
    }
}

/// Appends one `truth.csv` line: `step,x_true...,p_true...` (empty fields when the simulation
/// did not provide them).
fn format_truth(buf: &mut Vec<u8>, r: &CycleRecord, v: &SlotView<'_>) {
    use rt_core::ring::flags;
    buf.extend_from_slice(r.step.to_string().as_bytes());
    if r.flags & flags::TRUE_STATES != 0 {
        push_values(buf, v.x_true);
    } else {
        buf.extend(std::iter::repeat_n(b',', v.x_true.len()));
    }
    if r.flags & flags::TRUE_PARAMETERS != 0 {
        push_values(buf, v.p_true);
    } else {
        buf.extend(std::iter::repeat_n(b',', v.p_true.len()));
    }
    buf.push(b'\n');
}

/// How [`drain`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrainEnd {
    /// The RT thread finished and the ring is empty.
    Done,
    /// The RT thread crashed (fault signal) or was abandoned by the watchdog; everything it
    /// had published was drained.
    Abnormal,
}

/// Drains the ring until the RT thread is done and the ring is empty (the files are flushed
/// by the caller, after any trailer, with [`Outputs::finish`]), or until the RT thread
/// crashed or was abandoned (`abandon`), after draining what it had published. Shows a live
/// status line every 250 ms when `live` (stdout is a terminal). Stops the run through
/// `status.stop` when a file cannot be written. Re-reads the RT thread's scheduling and
/// memory locking about once a second (`drift`).
#[allow(clippy::too_many_arguments)] // the run's shared state, each piece on its own
pub fn drain(
    logger: &mut Logger,
    ring: &mut LogEnd<'_>,
    status: &Status,
    rt_done: &AtomicBool,
    abandon: &AtomicBool,
    live: &Live,
    drift: &mut rt_drift::Watch<'_>,
) -> DrainEnd {
    let started = Instant::now();
    let mut last_status = Instant::now();
    let mut last_flush = Instant::now();
    let mut shown = false;
    let end = loop {
        let done = rt_done.load(std::sync::atomic::Ordering::Acquire);
        let abnormal =
            abandon.load(std::sync::atomic::Ordering::Acquire) || rt_core::os::crash::abnormal();
        let mut n = 0;
        while let Some(e) = ring.receive() {
            // The slower rates' records sent before this one (at most two per cycle; none
            // without `[rates]`).
            match ring.receive_slow(e.record.step) {
                None => logger.handle_with(&e, &[]),
                Some(first) => {
                    let mut slow = [first; 4];
                    let mut k = 1;
                    while k < slow.len() {
                        match ring.receive_slow(e.record.step) {
                            Some(s) => {
                                slow[k] = s;
                                k += 1;
                            }
                            None => break,
                        }
                    }
                    logger.handle_with(&e, &slow[..k]);
                }
            }
            ring.recycle(e.data);
            n += 1;
            if n % 4096 == 0 && live.on() && last_status.elapsed() >= Duration::from_millis(250) {
                break;
            }
        }
        if logger.outputs.first_error().is_some() {
            status.stop.store(true, Relaxed);
        }
        drift.poll(status);
        if live.on() && last_status.elapsed() >= Duration::from_millis(250) {
            show_status(status, ring, live, started);
            shown = true;
            last_status = Instant::now();
        }
        if abnormal && ring.pending() == 0 {
            break DrainEnd::Abnormal;
        }
        if done && ring.pending() == 0 {
            break DrainEnd::Done;
        }
        if n == 0 {
            if last_flush.elapsed() >= Duration::from_millis(50) {
                // Idle: hand what is buffered to the kernel, so that it is on disk early and
                // a full disk is noticed early.
                logger.outputs.flush();
                last_flush = Instant::now();
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    if shown {
        live_write(live, "\r\x1b[2K");
    }
    end
}

/// Where the live status line goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveTo {
    /// Nowhere.
    Off,
    /// Standard output (`run`).
    Stdout,
    /// Standard error (`bench`, whose stdout is cyclictest's).
    Stderr,
}

/// The live status line: where it goes and how many cycles the run will have, for
/// `cycles N/TOTAL` and the ETA.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Live {
    /// Where.
    pub to: LiveTo,
    /// The run's cycles, when known (steps, or a duration over the period).
    pub total: Option<u64>,
}

impl Live {
    /// No status line.
    pub const OFF: Live = Live {
        to: LiveTo::Off,
        total: None,
    };

    fn on(&self) -> bool {
        self.to != LiveTo::Off
    }
}

/// The text of the live status line after `elapsed` of the run:
/// `cycles 120/500  ETA 7.6 s  misses 0 ...`; the ETA from the pace so far.
pub fn status_text(
    cycles: u64,
    total: Option<u64>,
    elapsed: Duration,
    rest: std::fmt::Arguments<'_>,
) -> String {
    let (count, eta) = match total {
        Some(t) => {
            let eta = if cycles > 0 {
                let left = t.saturating_sub(cycles) as f64;
                format!(
                    "  ETA {:.1} s",
                    elapsed.as_secs_f64() * left / cycles as f64
                )
            } else {
                String::new()
            };
            (format!("{cycles}/{t}"), eta)
        }
        None => (cycles.to_string(), String::new()),
    };
    format!("cycles {count}{eta}  {rest}")
}

fn show_status(status: &Status, ring: &LogEnd<'_>, live: &Live, started: Instant) {
    let text = status_text(
        status.cycles.load(Relaxed),
        live.total,
        started.elapsed(),
        format_args!(
            "misses {}  skipped {}  dropped {}  max latency {:.1} us  ring {}/{}",
            status.misses.load(Relaxed),
            status.skipped.load(Relaxed),
            status.dropped.load(Relaxed),
            status.max_latency_ns.load(Relaxed) as f64 / 1000.0,
            ring.pending(),
            ring.slots()
        ),
    );
    let line = format!("\r\x1b[2K{text}");
    live_write(live, &line);
}

fn live_write(live: &Live, text: &str) {
    let _ = match live.to {
        LiveTo::Off => Ok(()),
        LiveTo::Stdout => {
            let mut o = io::stdout();
            o.write_all(text.as_bytes()).and_then(|()| o.flush())
        }
        LiveTo::Stderr => {
            let mut e = io::stderr();
            e.write_all(text.as_bytes()).and_then(|()| e.flush())
        }
    };
}

/// Whether the live status line should be shown: on stdout when it is a terminal.
pub fn live_status_wanted() -> bool {
    io::stdout().is_terminal()
}

/// Where `bench`'s live status line goes: stderr, when it is a terminal.
pub fn live_to_stderr_wanted() -> bool {
    io::stderr().is_terminal()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_lines_round_trip() {
        let r = CycleRecord {
            step: 7,
            release_ns: 100,
            wake_ns: 120,
            end_ns: 900,
            done_ns: 950,
            query_ns: 20,
            call_start_ns: [120, 300, 500],
            call_ns: [180, 200, 400],
            call_cpu_ns: [1, 2, 3],
            skipped_before: 2,
            flags: 1 | rt_core::ring::flags::EVENT,
            event_ns: 2500,
            event_first: 0,
            event_count: 1,
            io_rtt_ns: 123_456,
        };
        let mut buf = Vec::new();
        format_timing(&mut buf, &r);
        let line = String::from_utf8(buf).unwrap();
        assert_eq!(parse_timing(line.trim_end()), Some(r));
        assert_eq!(
            TIMING_HEADER.trim_end().split(',').count(),
            line.trim_end().split(',').count()
        );
        assert_eq!(
            timing_header(),
            format!("# rt-runner timing.csv layout {TIMING_LAYOUT}\n{TIMING_HEADER}")
        );
    }

    #[test]
    fn timing_lines_of_17_19_or_20_integers_parse_and_others_do_not() {
        let line = |n: u64| (1..=n).map(|i| i.to_string()).collect::<Vec<_>>().join(",");
        let r = parse_timing(&line(20)).unwrap();
        assert_eq!((r.step, r.event_count, r.io_rtt_ns), (1, 19, 20));
        // layout 2: no io_rtt_ns
        let r = parse_timing(&line(19)).unwrap();
        assert_eq!(
            (r.step, r.event_ns, r.event_count, r.io_rtt_ns),
            (1, 18, 19, 0)
        );
        // layout 1: no event columns
        let r = parse_timing(&line(17)).unwrap();
        assert_eq!((r.flags, r.event_ns, r.event_count), (17, 0, 0));
        for n in [16, 18, 21, 40] {
            assert_eq!(parse_timing(&line(n)), None, "{n} fields");
        }
        assert_eq!(parse_timing(&line(19).replacen("5", "x", 1)), None);
        assert_eq!(parse_timing(&format!("{},", line(19))), None);
    }

    #[test]
    fn events_of_dropped_records_and_of_unlogged_cycles_are_written_in_order() {
        let dir = std::env::temp_dir().join(format!("rt-runner-events-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("events.csv");
        let layout = SlotLayout {
            nx: 1,
            ny: 1,
            nu: 1,
            np: 0,
            details_horizon: 0,
        };
        let mut logger = Logger {
            outputs: Outputs {
                events: Some(LogFile::create(&path).unwrap()),
                event_rows: (0..5).map(|i| format!("row {i}\n")).collect(),
                ..Outputs::default()
            },
            stats: Stats::new(10),
            order: [Call::Obs, Call::Opt, Call::Sim],
            layout,
            last_step: None,
            figures: None,
        };
        let entry = |step, first, count| Entry {
            record: CycleRecord {
                step,
                flags: if count > 0 { flags::EVENT } else { 0 },
                event_first: first,
                event_count: count,
                ..CycleRecord::default()
            },
            data: vec![0.0; layout.stride()].into_boxed_slice(),
        };
        // Step 1 brought event 0; the records of steps 2 and 3 (events 1 and 2) were
        // dropped; step 4 brought event 3; event 4 was applied in a cycle never logged.
        logger.handle(&entry(0, 0, 0));
        logger.handle(&entry(1, 0, 1));
        logger.handle(&entry(4, 3, 1));
        logger.write_unlogged_events(5);
        logger.write_unlogged_events(5);
        logger.outputs.finish();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(text, "row 0\nrow 1\nrow 2\nrow 3\nrow 4\n");
    }

    #[test]
    fn stats_buckets_and_overflows() {
        let mut s = Stats::new(10);
        for (i, lat) in [500u64, 1500, 9_999, 10_000, 50_000].iter().enumerate() {
            s.add(
                &CycleRecord {
                    step: i as u64,
                    release_ns: 1000,
                    wake_ns: 1000 + lat,
                    end_ns: 2000 + lat,
                    ..Default::default()
                },
                Call::Obs,
            );
        }
        assert_eq!(s.us_buckets[0], 1);
        assert_eq!(s.us_buckets[1], 1);
        assert_eq!(s.us_buckets[9], 1);
        assert_eq!(s.us_overflows, 2);
        assert_eq!(s.overflow_cycles, vec![3, 4]);
        assert_eq!(s.min_latency_ns, 500);
        assert_eq!(s.max_latency_ns, 50_000);
    }

    /// A tmpfs of 64 KiB mounted on a fresh folder (root only), unmounted when dropped.
    struct SmallTmpfs(PathBuf);

    impl SmallTmpfs {
        fn mount() -> Option<SmallTmpfs> {
            use std::process::Command;
            let dir = std::env::temp_dir().join(format!(
                "rt-runner-logger-tmpfs-{}-{:?}",
                std::process::id(),
                std::thread::current().id()
            ));
            std::fs::create_dir_all(&dir).ok()?;
            let ok = Command::new("mount")
                .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
                .arg(&dir)
                .output()
                .is_ok_and(|o| o.status.success());
            if ok {
                Some(SmallTmpfs(dir))
            } else {
                let _ = std::fs::remove_dir(&dir);
                eprintln!("skipped: needs root (cannot mount a tmpfs)");
                None
            }
        }
    }

    impl Drop for SmallTmpfs {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(&self.0).status();
            let _ = std::fs::remove_dir(&self.0);
        }
    }

    #[test]
    fn failed_write_cuts_back_to_last_good_chunk() {
        // A real file on a 64 KiB tmpfs: the first chunk (40,000 bytes) fits; of the second
        // the kernel writes what fits before ENOSPC, and the file must be cut back to the
        // first chunk's end.
        let Some(fs) = SmallTmpfs::mount() else {
            return;
        };
        let path = fs.0.join("trace.log");
        let mut f = LogFile::create(&path).expect("create on the tmpfs");
        let line = [b"0123456789".repeat(9).as_slice(), b"\n"].concat(); // 91 bytes
        let chunk = |f: &mut LogFile, step: u64| {
            while f.buf().len() + line.len() <= 40_000 {
                f.buf().extend_from_slice(&line);
            }
            f.commit_step(step);
            f.flush();
        };
        chunk(&mut f, 0);
        assert_eq!(f.error(), None);
        let good = std::fs::metadata(&path).unwrap().len();
        assert_eq!(good, (40_000 / 91) * 91);
        chunk(&mut f, 1);
        assert!(
            f.error().unwrap().contains("No space left"),
            "{:?}",
            f.error()
        );
        let text = std::fs::read(&path).unwrap();
        assert_eq!(
            text.len() as u64,
            good,
            "not cut back to the last good chunk"
        );
        assert!(text.ends_with(b"\n"));
        assert_eq!(f.last_step_written(), Some(0));
        assert_eq!((f.records_written(), f.records_lost()), (1, 1));
        f.buf().extend_from_slice(&line);
        f.commit(1);
        assert_eq!(f.records_lost(), 2);
        assert_eq!(f.records_written(), 1);
    }

    #[test]
    fn busy_window_counts_only_what_the_thread_ran() {
        const MS: u64 = 1_000_000;
        // Periodic, 1 ms period, 0.1 ms per cycle, 3 s: 0.1 s in any 1 s window.
        let mut b = BusyWindow::new(1000 * MS);
        for k in 0..3000 {
            let release = k * MS;
            b.add(release, release + 20_000, release + 20_000 + MS / 10);
        }
        let m = b.max_ns();
        assert!((99 * MS..=101 * MS).contains(&m), "{m}");
        // Free-run: the release is the wake-up, the thread never sleeps: the whole window.
        let mut b = BusyWindow::new(1000 * MS);
        let mut t = 0;
        for _ in 0..3000 {
            b.add(t + 50, t + 50, t + MS);
            t += MS;
        }
        assert!(b.max_ns() >= 1000 * MS, "{}", b.max_ns());
        // Overruns back to back (each release already past): from one end to the next.
        let mut b = BusyWindow::new(1000 * MS);
        for k in 0..3000 {
            let done = (k + 1) * 2 * MS;
            b.add(k * MS, k * 2 * MS + 1000, done);
        }
        assert!(b.max_ns() >= 1000 * MS, "{}", b.max_ns());
        // Not tracked.
        let mut b = BusyWindow::new(0);
        b.add(0, 0, 5 * MS);
        assert_eq!(b.max_ns(), 0);
    }

    #[test]
    fn the_status_line_counts_to_the_total_with_an_eta() {
        let t = status_text(
            100,
            Some(500),
            Duration::from_secs(2),
            format_args!("misses 0"),
        );
        assert_eq!(t, "cycles 100/500  ETA 8.0 s  misses 0");
        let t = status_text(0, Some(500), Duration::from_secs(0), format_args!("x"));
        assert_eq!(t, "cycles 0/500  x");
        let t = status_text(42, None, Duration::from_secs(1), format_args!("x"));
        assert_eq!(t, "cycles 42  x");
    }
}
