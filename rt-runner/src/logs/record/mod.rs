//! What a run with a `[record]` section keeps, on the logger thread: the `trace.csv` columns
//! its `signals` select (and the matching true states in `truth.csv`), every `decimate`-th
//! step of `trace.csv` and `truth.csv` and every `details_every`-th of `opt_details.csv`,
//! always with step 0 and the last step; and the control KPIs of every step, computed as the
//! records are drained ([`rt_offline::kpi::Stream`]), whatever is written.
//!
//! The [`Recorder`] hands its rows to [`writer::Writer`]s and knows no file format.

pub mod writer;

use std::path::Path;
use std::sync::Arc;

use rt_core::host_changes::{HostQueue, SlotState};
use rt_core::plugin::Names;
use rt_core::ring::{flags, CycleRecord, SlotLayout, SlotView};
use rt_offline::kpi;

use crate::config::{glob_match, RunConfig};
use crate::logs::logger::{LogFile, Logger, OutputFile, Outputs, RateFile};
use crate::logs::trace_csv;
use writer::{CsvWriter, DroppedPart, ParquetWriter, Row, Schema, Writer, WriterState};

/// A table the recorder writes and the values it takes from each record.
#[derive(Debug)]
struct Table {
    writer: Box<dyn Writer>,
    /// Indices into the record's values (`x,y,u,p` for `trace.csv`, `x_true,p_true` for
    /// `truth.csv`).
    pick: Vec<usize>,
}

/// The copy of the last record drained, while some of its rows were not written: written at
/// the end of the run when no later record came.
#[derive(Debug, Default)]
struct Pending {
    active: bool,
    record: CycleRecord,
    data: Vec<f64>,
    trace: bool,
    details: bool,
}

/// The logger's part of `[record]`.
#[derive(Debug)]
pub struct Recorder {
    decimate: u64,
    details_every: u64,
    layout: SlotLayout,
    sample_time_s: Option<f64>,
    trace: Option<Table>,
    truth: Option<Table>,
    details: Option<Box<dyn Writer>>,
    /// `timing.csv`'s rows, every cycle's (not decimated).
    timing: Option<Box<dyn Writer>>,
    kpis: kpi::Stream,
    values: Vec<f64>,
    truth_values: Vec<f64>,
    picked: Vec<f64>,
    blank: Vec<bool>,
    pending: Pending,
    /// The last step whose trace and truth rows, and whose details, were written.
    trace_written: Option<u64>,
    details_written: Option<u64>,
    capture: Option<Box<Windows>>,
    budget: Option<Budget>,
}

/// `[record] max_mb`: the bytes the recorded files may hold, and what happened when they
/// were full.
#[derive(Debug)]
struct Budget {
    max_bytes: u64,
    stop_run: bool,
    drop_oldest: bool,
    full: Option<BudgetFull>,
    /// The logger's files, taken out of its hands when recording stopped (still flushed and
    /// synced at the end).
    held: Vec<LogFile>,
    held_rates: Vec<RateFile>,
}

/// What the size budget did: `report.json`'s `record_budget`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BudgetFull {
    /// `max_mb` in bytes.
    pub max_bytes: u64,
    /// `stop-recording` or `stop-run`.
    pub action: String,
    /// The step whose rows took the files past the budget (the last step recorded).
    pub step: u64,
    /// The bytes the files held then.
    pub bytes: u64,
    /// With `drop-oldest`: the parts deleted, oldest first (`step` and `bytes` are those of
    /// the first deletion).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dropped: Vec<DroppedPart>,
}

/// One capture window: every step from `first_step` to `last_step` is in the files.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Window {
    /// The trigger that opened it (`deadline_miss`, `event`, `nan`, `band_exit:<signal>`,
    /// `host_change`).
    pub trigger: String,
    /// The step that fired it.
    pub trigger_step: u64,
    /// Its first step.
    pub first_step: u64,
    /// Its last step.
    pub last_step: u64,
    /// Why it ended: `after_s` (its steps after the last trigger ran out) or `run_end`.
    pub ended: String,
}

/// A tracked signal whose band exit opens a window.
#[derive(Debug)]
struct BandWatch {
    name: String,
    column: usize,
    reference: f64,
    changes: Vec<(u64, f64)>,
    next_change: usize,
    band: f64,
    inside: bool,
}

/// The logger's view of the host changes, for the `host_change` trigger: the next change
/// (by its id in the queue) whose step it has not reached yet.
///
/// The recorder looks at a change before the logger writes its `events.csv` rows and marks
/// it logged, so its slot still holds the step the change was applied before: the host
/// frees a slot only once it is logged.
#[derive(Debug)]
struct HostWatch {
    queue: Arc<HostQueue>,
    next: usize,
}

impl HostWatch {
    /// Whether a change took effect at or before `step` since the last call.
    ///
    /// # Real-time
    ///
    /// On the logger thread only: a few atomic loads, no allocation, lock or I/O.
    fn fired(&mut self, step: u64) -> bool {
        let mut hit = false;
        while self.next < self.queue.taken() {
            let id = self.next;
            match self.queue.state(id) {
                SlotState::Applied | SlotState::Logged => {
                    if self.queue.step(id) > step {
                        break;
                    }
                    hit = true;
                }
                // A failed change took no effect (the run stops); the others cannot be
                // before the RT thread's tail.
                _ => {}
            }
            self.next += 1;
        }
        hit
    }
}

/// The capture windows' state: the records of the last `before` steps not fully written,
/// in a ring allocated at setup, and the windows so far.
#[derive(Debug)]
struct Windows {
    before: u64,
    after: u64,
    deadline_miss: bool,
    event: bool,
    nan: bool,
    /// `host_change` is asked for.
    host_change: bool,
    /// Windows keep the optimizer's details of every step (`capture.details`).
    details: bool,
    /// The host changes, once the run has a control socket ([`Recorder::watch_host`]).
    host: Option<HostWatch>,
    bands: Vec<BandWatch>,
    ring: Vec<Pending>,
    head: usize,
    len: usize,
    open_until: Option<u64>,
    windows: Vec<Window>,
}

impl Windows {
    /// The trigger that record `r` with values `values` fires, if any.
    fn fired(&mut self, r: &CycleRecord, values: &[f64]) -> Option<String> {
        let mut hit = None;
        for b in &mut self.bands {
            while let Some(&(s, v)) = b.changes.get(b.next_change) {
                if s > r.step {
                    break;
                }
                b.reference = v;
                b.next_change += 1;
            }
            let inside = (values[b.column] - b.reference).abs() <= b.band;
            if b.inside && !inside && hit.is_none() {
                hit = Some(format!("band_exit:{}", b.name));
            }
            b.inside = inside;
        }
        // Every record moves the watch on, whichever trigger fires.
        let host = self.host.as_mut().is_some_and(|h| h.fired(r.step));
        if self.deadline_miss && r.flags & flags::MISSED != 0 {
            return Some("deadline_miss".into());
        }
        if self.event && r.flags & flags::EVENT != 0 {
            return Some("event".into());
        }
        if self.nan && r.flags & flags::NAN != 0 {
            return Some("nan".into());
        }
        if host {
            return Some("host_change".into());
        }
        hit
    }

    /// Keeps a copy of a record whose rows were not all written.
    fn keep(&mut self, r: &CycleRecord, data: &[f64], trace: bool, details: bool) {
        if self.ring.is_empty() {
            return;
        }
        let cap = self.ring.len();
        let slot = &mut self.ring[self.head];
        slot.record = *r;
        slot.data.clear();
        slot.data.extend_from_slice(data);
        slot.trace = trace;
        slot.details = details;
        self.head = (self.head + 1) % cap;
        self.len = (self.len + 1).min(cap);
    }
}

/// The `trace.csv` columns the patterns select, in column order. A pattern that selects
/// nothing is an error naming it and its line.
pub fn select(
    file: &Path,
    patterns: &[(String, usize)],
    columns: &[String],
) -> Result<Vec<usize>, String> {
    let mut keep = vec![false; columns.len()];
    for (i, (p, line)) in patterns.iter().enumerate() {
        let mut any = false;
        for (k, c) in keep.iter_mut().zip(columns) {
            if glob_match(p, c) {
                *k = true;
                any = true;
            }
        }
        if !any {
            return Err(format!(
                "{}:{line}: record.signals[{i}]: '{p}' matches no trace.csv column (known: {})",
                file.display(),
                columns.join(", ")
            ));
        }
    }
    Ok((0..columns.len()).filter(|&i| keep[i]).collect())
}

/// Sets up `[record]` in the logger of a run whose files are created: the run's trace,
/// truth and details files are written again with the columns `signals` selects, through the
/// recorder; the KPIs are computed from every record against `kpi_spec`. Nothing without a
/// `[record]` section. Errors name the run file, the line and the key.
pub fn attach(
    cfg: &RunConfig,
    names: &Names,
    kpi_spec: &rt_offline::kpi::KpiSection,
    logger: &mut Logger,
) -> Result<(), String> {
    let Some(rec) = &cfg.record else {
        return Ok(());
    };
    let columns = trace_csv::columns(names);
    let chosen = match &rec.signals {
        Some(p) => select(&cfg.path, p, &columns)?,
        None => (0..columns.len()).collect(),
    };
    let out = &mut logger.outputs;
    let parquet = rec.format == crate::config::Format::Parquet;
    // The writer of one table, in the file `[output]` created (CSV) or in the folder of
    // the same name (Parquet).
    let make = |f: LogFile, schema: Schema| -> Result<Box<dyn Writer>, String> {
        let path = f.path().to_path_buf();
        drop(f);
        if parquet {
            std::fs::remove_file(&path)
                .map_err(|e| format!("cannot remove {}: {e}", path.display()))?;
            let folder = path.with_extension("");
            Ok(Box::new(ParquetWriter::create(
                &folder,
                schema,
                rec.part_steps,
            )?))
        } else {
            let f = LogFile::create(&path)
                .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
            Ok(Box::new(CsvWriter::new(f, schema)))
        }
    };
    let trace = match out.trace_csv.take() {
        Some(f) => Some(Table {
            writer: make(
                f,
                Schema {
                    time: true,
                    values: chosen.iter().map(|&i| columns[i].clone()).collect(),
                    ..Schema::default()
                },
            )?,
            pick: chosen.clone(),
        }),
        None => None,
    };
    let timing = match out.timing.take() {
        Some(f) => Some(make(f, crate::logs::timing_csv::timing_schema())?),
        None => None,
    };
    let (nx, ny, nu) = (names.states.len(), names.outputs.len(), names.inputs.len());
    let truth = match out.truth.take() {
        Some(f) => {
            // The true states of the chosen x. columns, and the true parameters of the p. ones.
            let mut pick = Vec::new();
            let mut values = Vec::new();
            for &c in &chosen {
                if c < nx {
                    pick.push(c);
                    values.push(format!("true_{}", names.states[c]));
                } else if c >= nx + ny + nu {
                    let j = c - nx - ny - nu;
                    pick.push(nx + j);
                    values.push(format!("true_{}", names.parameters[j]));
                }
            }
            let schema = Schema {
                values,
                ..Schema::default()
            };
            Some(Table {
                writer: make(f, schema)?,
                pick,
            })
        }
        None => None,
    };
    let details = match out.details.take() {
        Some(f) => {
            let values = names
                .inputs
                .iter()
                .chain(&names.outputs)
                .chain(&names.states)
                .cloned()
                .collect();
            let schema = Schema {
                row_index: true,
                values,
                ..Schema::default()
            };
            Some(make(f, schema)?)
        }
        None => None,
    };
    let spec = kpi::Spec {
        tracks: kpi_spec.tracks.clone(),
        bounds: kpi_spec.input_bounds.clone(),
        sample_time_s: cfg.sample_time_s,
        estimate_lag: kpi::estimate_lag(cfg.order.name()),
    };
    let capture = match &rec.capture {
        Some(c) => Some(Box::new(windows(
            cfg,
            c,
            kpi_spec,
            &columns,
            logger.layout,
        )?)),
        None => None,
    };
    let width = trace.as_ref().map_or(0, |t| t.pick.len());
    out.record = Some(Box::new(Recorder {
        decimate: rec.decimate,
        details_every: rec.details_every,
        layout: logger.layout,
        sample_time_s: cfg.sample_time_s,
        trace,
        truth,
        details,
        timing,
        kpis: kpi::Stream::new(&spec, &columns, true),
        values: Vec::with_capacity(columns.len()),
        truth_values: Vec::with_capacity(nx),
        picked: Vec::with_capacity(width.max(columns.len())),
        blank: Vec::with_capacity(columns.len()),
        pending: Pending {
            data: Vec::with_capacity(logger.layout.stride()),
            ..Pending::default()
        },
        trace_written: None,
        details_written: None,
        capture,
        budget: rec.max_bytes.map(|max_bytes| Budget {
            max_bytes,
            stop_run: rec.stop_run,
            drop_oldest: rec.drop_oldest,
            full: None,
            held: Vec::new(),
            held_rates: Vec::new(),
        }),
    }));
    Ok(())
}

/// The capture windows of `[record] capture`: its `band_exit` triggers resolved against the
/// tracked signals, its ring of `before` records allocated.
fn windows(
    cfg: &RunConfig,
    c: &crate::config::Capture,
    kpi_spec: &rt_offline::kpi::KpiSection,
    columns: &[String],
    layout: SlotLayout,
) -> Result<Windows, String> {
    use crate::config::Trigger;
    let mut w = Windows {
        before: c.before_steps,
        after: c.after_steps,
        deadline_miss: false,
        event: false,
        nan: false,
        host_change: false,
        details: c.details,
        host: None,
        bands: Vec::new(),
        ring: Vec::new(),
        head: 0,
        len: 0,
        open_until: None,
        windows: Vec::new(),
    };
    for (i, (t, line)) in c.on.iter().enumerate() {
        match t {
            Trigger::DeadlineMiss => w.deadline_miss = true,
            Trigger::Event => w.event = true,
            Trigger::Nan => w.nan = true,
            Trigger::HostChange => w.host_change = true,
            Trigger::BandExit(name) => {
                let track = kpi_spec.tracks.iter().find(|k| {
                    k.band.is_some()
                        && (k.column == *name
                            || k.column.split_once('.').map(|x| x.1) == Some(name))
                });
                let Some(k) = track else {
                    return Err(format!(
                        "{}:{line}: record.capture.on[{i}]: band_exit:{name}: no [[kpi.track]] of '{name}' with a band",
                        cfg.path.display()
                    ));
                };
                let column = columns.iter().position(|c| *c == k.column).ok_or_else(|| {
                    format!("{}: no trace.csv column {}", cfg.path.display(), k.column)
                })?;
                w.bands.push(BandWatch {
                    name: name.clone(),
                    column,
                    reference: k.reference,
                    changes: k.changes.clone(),
                    next_change: 0,
                    band: k.band.unwrap_or(0.0),
                    inside: true,
                });
            }
        }
    }
    w.ring = (0..c.before_steps)
        .map(|_| Pending {
            data: Vec::with_capacity(layout.stride()),
            ..Pending::default()
        })
        .collect();
    Ok(w)
}

impl Recorder {
    /// Gives the `host_change` trigger the run's host changes (a run with a control socket
    /// and `[tune]`); nothing when the run file's capture does not ask for it.
    pub fn watch_host(&mut self, queue: Arc<HostQueue>) {
        if let Some(w) = self.capture.as_mut().filter(|w| w.host_change) {
            w.host = Some(HostWatch { queue, next: 0 });
        }
    }

    /// Takes one record: its values into the KPIs, its rows into the files when its step is
    /// kept.
    ///
    /// # Real-time
    ///
    /// On the logger thread only. After the first records it does not allocate beyond the
    /// writers' buffers.
    pub fn handle(&mut self, r: &CycleRecord, data: &[f64]) {
        let layout = self.layout;
        let v = layout.split(data);
        self.values.clear();
        self.values
            .extend(v.x.iter().chain(v.y).chain(v.u).chain(v.p).copied());
        self.truth_values.clear();
        if r.flags & flags::TRUE_STATES != 0 {
            self.truth_values.extend_from_slice(v.x_true);
        } else {
            self.truth_values.resize(v.x.len(), f64::NAN);
        }
        self.kpis.push(r.step, &self.values, &self.truth_values);
        if self.recording_stopped() {
            return;
        }
        if let Some(t) = self.timing.as_mut() {
            let fields = crate::logs::timing_csv::timing_fields(r);
            t.row(&Row {
                step: r.step,
                ints: &fields[1..],
                ..Row::default()
            });
            t.end_step(r.step);
        }
        let mut trace = r.step.is_multiple_of(self.decimate);
        let mut details = r.step.is_multiple_of(self.details_every);
        if self.in_window(r) {
            trace = true;
            details |= self.capture.as_ref().is_some_and(|w| w.details);
        }
        self.write(r, &v, trace, details);
        if let Some(w) = self.capture.as_mut() {
            // The rows a window opened later would write.
            let later_details = !details && w.details;
            if !trace || later_details {
                w.keep(r, data, !trace, later_details);
            }
        }
        // Kept for the end of the run, in case this is the last step.
        let p = &mut self.pending;
        p.active = !(trace && details);
        if p.active {
            p.record = *r;
            p.data.clear();
            p.data.extend_from_slice(data);
            p.trace = !trace;
            p.details = !details;
        }
        self.end_step(r.step);
    }

    /// Whether record `r` is in a capture window: fires its triggers, opens a window (after
    /// writing the records of the `before` steps it covers) or extends the open one (windows
    /// that overlap merge), closes the window that ended.
    fn in_window(&mut self, r: &CycleRecord) -> bool {
        let Some(w) = self.capture.as_mut() else {
            return false;
        };
        let fired = w.fired(r, &self.values);
        if let Some(u) = w.open_until {
            if r.step > u {
                w.open_until = None;
                if let Some(last) = w.windows.last_mut() {
                    last.ended = "after_s".into();
                }
            }
        }
        if let Some(trigger) = fired {
            let first = r.step.saturating_sub(w.before);
            let until = r.step + w.after;
            let merge = w
                .windows
                .last()
                .is_some_and(|last| w.open_until.is_some() || last.last_step + 1 >= first);
            if merge {
                let last = w.windows.last_mut().expect("a window to merge with");
                last.ended = "open".into();
                w.open_until = Some(w.open_until.map_or(until, |u| u.max(until)));
            } else {
                w.windows.push(Window {
                    trigger,
                    trigger_step: r.step,
                    first_step: first,
                    last_step: r.step,
                    ended: "open".into(),
                });
                w.open_until = Some(until);
            }
            self.flush_before(first, r.step);
        }
        let w = self.capture.as_mut().expect("capture windows");
        match w.open_until {
            Some(u) if r.step <= u => {
                if let Some(last) = w.windows.last_mut() {
                    last.last_step = r.step;
                }
                true
            }
            _ => false,
        }
    }

    /// Writes what the ring holds of the steps from `first` to before `step`, each file's
    /// rows only after the last it has, so that every file stays in step order.
    fn flush_before(&mut self, first: u64, step: u64) {
        let Some(mut w) = self.capture.take() else {
            return;
        };
        let cap = w.ring.len();
        let start = (w.head + cap - w.len) % cap.max(1);
        for k in 0..w.len {
            let slot = &w.ring[(start + k) % cap];
            let s = slot.record.step;
            if s < first || s >= step {
                continue;
            }
            let trace = slot.trace && self.trace_written.is_none_or(|t| s > t);
            let details = slot.details && self.details_written.is_none_or(|t| s > t);
            if !(trace || details) {
                continue;
            }
            let layout = self.layout;
            let v = layout.split(&slot.data);
            self.values.clear();
            self.values
                .extend(v.x.iter().chain(v.y).chain(v.u).chain(v.p).copied());
            self.write(&slot.record, &v, trace, details);
            self.end_step(s);
        }
        w.len = 0;
        self.capture = Some(w);
    }

    /// The capture windows so far; the open one ends with the run.
    pub fn windows(&self) -> Vec<Window> {
        let mut v = self
            .capture
            .as_ref()
            .map_or_else(Vec::new, |w| w.windows.clone());
        if let Some(last) = v.last_mut().filter(|l| l.ended == "open") {
            last.ended = "run_end".into();
        }
        v
    }

    /// After the last record: writes the rows of the last step drained that its decimation
    /// left out, so that every file ends with the run's last step.
    pub fn end_of_run(&mut self) {
        if !std::mem::take(&mut self.pending.active) || self.recording_stopped() {
            return;
        }
        let s = self.pending.record.step;
        self.pending.trace &= self.trace_written.is_none_or(|t| s > t);
        self.pending.details &= self.details_written.is_none_or(|t| s > t);
        let data = std::mem::take(&mut self.pending.data);
        let r = self.pending.record;
        let layout = self.layout;
        let v = layout.split(&data);
        self.values.clear();
        self.values
            .extend(v.x.iter().chain(v.y).chain(v.u).chain(v.p).copied());
        self.write(&r, &v, self.pending.trace, self.pending.details);
        self.end_step(r.step);
        self.pending.data = data;
    }

    /// The KPIs of every record drained so far.
    pub fn kpis(&self) -> kpi::Kpis {
        self.kpis.finish()
    }

    /// Its writers.
    fn writers(&self) -> impl Iterator<Item = &dyn Writer> {
        let tables = [self.trace.as_ref(), self.truth.as_ref()]
            .into_iter()
            .flatten()
            .map(|t| t.writer.as_ref());
        tables
            .chain(self.details.as_deref())
            .chain(self.timing.as_deref())
    }

    /// Its writers, writable.
    fn writers_mut(&mut self) -> impl Iterator<Item = &mut (dyn Writer + 'static)> {
        let tables = [self.trace.as_mut(), self.truth.as_mut()]
            .into_iter()
            .flatten()
            .map(|t| t.writer.as_mut());
        tables
            .chain(self.details.as_deref_mut())
            .chain(self.timing.as_deref_mut())
    }

    /// What its writers have done, with the files the budget took from the logger.
    pub fn states(&self) -> impl Iterator<Item = WriterState<'_>> {
        let held = self
            .budget
            .iter()
            .flat_map(|b| b.held.iter().chain(b.held_rates.iter().map(|r| &r.file)));
        self.writers()
            .map(|w| w.state())
            .chain(held.map(LogFile::state))
    }

    /// Hands what its writers and the held files buffer to the kernel.
    pub fn flush(&mut self) {
        for w in self.writers_mut() {
            w.flush();
        }
        for f in self.held_mut() {
            f.flush();
        }
    }

    /// Writes, closes and syncs everything ([`Writer::finish`]).
    pub fn finish(&mut self) {
        for w in self.writers_mut() {
            w.finish();
        }
        for f in self.held_mut() {
            f.flush();
            f.sync();
        }
    }

    fn held_mut(&mut self) -> impl Iterator<Item = &mut LogFile> {
        self.budget.iter_mut().flat_map(|b| {
            b.held
                .iter_mut()
                .chain(b.held_rates.iter_mut().map(|r| &mut r.file))
        })
    }

    /// With `drop-oldest`: deletes, in every table, its oldest closed part outside every
    /// capture window (the tables' parts cover the same steps, so they stay aligned).
    /// Returns what it deleted: nothing when no table has such a part.
    fn drop_oldest(&mut self) -> Vec<DroppedPart> {
        let windows = self.windows();
        let keep = |first: u64, last: u64| {
            windows
                .iter()
                .any(|w| first <= w.last_step && w.first_step <= last)
        };
        self.writers_mut()
            .filter_map(|w| w.drop_oldest(&keep))
            .collect()
    }

    /// Whether the budget stopped the recording.
    fn recording_stopped(&self) -> bool {
        self.budget
            .as_ref()
            .is_some_and(|b| b.full.is_some() && !b.stop_run && !b.drop_oldest)
    }

    /// What the size budget did, if the files reached it.
    pub fn budget_full(&self) -> Option<BudgetFull> {
        self.budget.as_ref().and_then(|b| b.full.clone())
    }

    fn end_step(&mut self, step: u64) {
        for t in [self.trace.as_mut(), self.truth.as_mut()]
            .into_iter()
            .flatten()
        {
            t.writer.end_step(step);
        }
        if let Some(d) = self.details.as_mut() {
            d.end_step(step);
        }
    }

    /// Writes the rows of `r`, whose values are in `self.values`: trace and truth when
    /// `trace`, the optimizer's details when `details` and the record has them.
    fn write(&mut self, r: &CycleRecord, v: &SlotView<'_>, trace: bool, details: bool) {
        if trace {
            self.trace_written = Some(r.step);
        }
        if details {
            self.details_written = Some(r.step);
        }
        if trace {
            if let Some(t) = self.trace.as_mut() {
                self.picked.clear();
                self.picked.extend(t.pick.iter().map(|&i| self.values[i]));
                t.writer.row(&Row {
                    step: r.step,
                    index: 0,
                    t_s: self
                        .sample_time_s
                        .map(|dt| trace_csv::step_time_s(r.step, dt)),
                    values: &self.picked,
                    ..Row::default()
                });
            }
            if let Some(t) = self.truth.as_mut() {
                let nx = v.x_true.len();
                let states = r.flags & flags::TRUE_STATES != 0;
                let params = r.flags & flags::TRUE_PARAMETERS != 0;
                self.picked.clear();
                self.blank.clear();
                for &i in &t.pick {
                    let (x, known) = if i < nx {
                        (v.x_true[i], states)
                    } else {
                        (v.p_true[i - nx], params)
                    };
                    self.picked.push(x);
                    self.blank.push(!known);
                }
                t.writer.row(&Row {
                    step: r.step,
                    index: 0,
                    t_s: None,
                    values: &self.picked,
                    blank: &self.blank,
                    ..Row::default()
                });
            }
        }
        if let Some(d) = self.details.as_mut() {
            if details && r.flags & flags::OPT_DETAILS != 0 {
                let l = &self.layout;
                for row in 0..l.details_horizon {
                    self.picked.clear();
                    self.picked
                        .extend_from_slice(&v.details_u[row * l.nu..(row + 1) * l.nu]);
                    self.picked
                        .extend_from_slice(&v.details_y[row * l.ny..(row + 1) * l.ny]);
                    self.picked
                        .extend_from_slice(&v.details_x[row * l.nx..(row + 1) * l.nx]);
                    d.row(&Row {
                        step: r.step,
                        index: row as u64,
                        t_s: None,
                        values: &self.picked,
                        ..Row::default()
                    });
                }
            }
        }
    }
}

/// After each record: when the recorded files hold more than `[record] max_mb`, stops the
/// recording (the logger's files are taken from it, flushed and synced at the end as
/// always) or asks for the run to stop ([`wants_stop`]).
///
/// # Real-time
///
/// On the logger thread only; sums the sizes of the run's files (a few additions a record).
pub fn after_record(out: &mut Outputs, step: u64) {
    let Some(b) = out.record.as_ref().and_then(|r| r.budget.as_ref()) else {
        return;
    };
    if b.full.is_some() && !b.drop_oldest {
        return;
    }
    let max = b.max_bytes;
    let bytes: u64 = out.states().map(|s| s.bytes).sum();
    if bytes <= max {
        return;
    }
    if b.drop_oldest {
        drop_oldest(out, step, bytes);
        return;
    }
    let mut held = Vec::new();
    let mut held_rates = Vec::new();
    let stop_run = b.stop_run;
    if !stop_run {
        for f in OutputFile::ALL {
            if let Some(file) = out.slot(f).take() {
                held.push(file);
            }
        }
        held_rates = std::mem::take(&mut out.rates);
    }
    let b = out
        .record
        .as_mut()
        .and_then(|r| r.budget.as_mut())
        .expect("a budget");
    b.held = held;
    b.held_rates = held_rates;
    b.full = Some(BudgetFull {
        max_bytes: max,
        action: if stop_run {
            "stop-run"
        } else {
            "stop-recording"
        }
        .into(),
        step,
        bytes,
        dropped: Vec::new(),
    });
}

/// `drop-oldest`: deletes the oldest parts outside every capture window until the files
/// hold no more than the budget, or no part can go (the open parts, the parts in windows,
/// and the files that are not parts stay).
fn drop_oldest(out: &mut Outputs, step: u64, bytes: u64) {
    let Some(rec) = out.record.as_mut() else {
        return;
    };
    let max = rec.budget.as_ref().map_or(u64::MAX, |b| b.max_bytes);
    let mut dropped = Vec::new();
    let mut now = bytes;
    while now > max {
        let d = rec.drop_oldest();
        if d.is_empty() {
            break;
        }
        now -= d.iter().map(|p| p.bytes).sum::<u64>();
        dropped.extend(d);
    }
    let Some(b) = rec.budget.as_mut() else {
        return;
    };
    match b.full.as_mut() {
        Some(f) => f.dropped.extend(dropped),
        None if !dropped.is_empty() => {
            b.full = Some(BudgetFull {
                max_bytes: max,
                action: "drop-oldest".into(),
                step,
                bytes,
                dropped,
            })
        }
        None => {}
    }
}

/// Whether `[record] on_full = "stop-run"` asks for the run to stop.
pub fn wants_stop(out: &Outputs) -> bool {
    out.record
        .as_ref()
        .and_then(|r| r.budget.as_ref())
        .is_some_and(|b| b.stop_run && b.full.is_some())
}

/// The bytes a step's rows take in the run's files, estimated from the counts of values
/// (about 21 characters a value in the CSV files, 10 in `GEMSTrace.log`), with `[record]`'s
/// columns and decimation.
pub fn bytes_per_step(cfg: &RunConfig, l: SlotLayout) -> f64 {
    let rec = cfg.record.as_ref();
    if rec.is_some_and(|r| !r.writes_files()) {
        return 0.0;
    }
    let values = (l.nx + l.ny + l.nu + l.np) as f64;
    let kept = |every: u64| 1.0 / every as f64;
    let (decimate, details_every) = rec.map_or((1, 1), |r| (r.decimate, r.details_every));
    let mut b = 0.0;
    if cfg.trace_csv {
        b += (16.0 + 21.0 * values) * kept(decimate);
    }
    if cfg.truth {
        b += (8.0 + 21.0 * (l.nx + l.np) as f64) * kept(decimate);
    }
    if cfg.details_horizon > 0 {
        let row = 8.0 + 21.0 * (l.nu + l.ny + l.nx) as f64;
        b += row * l.details_horizon as f64 * kept(details_every);
    }
    if cfg.timing {
        b += 140.0;
    }
    if cfg.trace {
        b += 8.0 + 10.0 * values;
    }
    if cfg.meas {
        b += 180.0;
    }
    b
}

/// Before the first step: refuses a run whose files, estimated from [`bytes_per_step`] and
/// its steps, would not fit in the free space of `dir`'s file system, unless `[record]
/// max_mb` bounds them or `--force` is given. A run of unknown length is not checked. The
/// error gives both numbers.
pub fn check_space(cfg: &RunConfig, layout: SlotLayout, dir: &Path) -> Result<(), String> {
    if cfg.force || cfg.record.as_ref().is_some_and(|r| r.max_bytes.is_some()) {
        return Ok(());
    }
    let steps = match (cfg.steps, cfg.duration_ns) {
        (Some(s), _) => s,
        (None, Some(d)) if cfg.period_ns > 0 => d / cfg.period_ns,
        _ => return Ok(()),
    };
    let per_step = bytes_per_step(cfg, layout);
    let estimate = per_step * steps as f64;
    let Ok(fs) = nix::sys::statvfs::statvfs(dir) else {
        return Ok(());
    };
    let free = fs.blocks_available() as f64 * fs.fragment_size() as f64;
    if estimate <= free {
        return Ok(());
    }
    Err(format!(
        "{}: the run would record about {:.0} bytes ({per_step:.0} a step for {steps} steps), but {} has {free:.0} bytes free: record less ([record]), set [record] max_mb, or pass --force",
        cfg.path.display(),
        estimate,
        dir.display()
    ))
}

/// The header of `captures.csv`.
pub const CAPTURES_HEADER: &str = "trigger,trigger_step,first_step,last_step,ended\n";

/// Writes `captures.csv` into the run folder `dir` when the run file asks for capture
/// windows and files; a failure is a warning (the windows are in `report.json` too).
pub fn write_captures(cfg: &RunConfig, dir: &Path, windows: &[Window]) {
    let wanted = cfg.record.as_ref();
    if !wanted.is_some_and(|r| r.capture.is_some() && r.writes_files()) {
        return;
    }
    let mut text = String::from(CAPTURES_HEADER);
    for w in windows {
        text.push_str(&crate::logs::csvfmt::line([
            w.trigger.clone(),
            w.trigger_step.to_string(),
            w.first_step.to_string(),
            w.last_step.to_string(),
            w.ended.clone(),
        ]));
    }
    let path = dir.join("captures.csv");
    if let Err(e) = std::fs::write(&path, text) {
        crate::shell::console::warning(&format!("cannot write {}: {e}", path.display()));
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A fresh folder under the temporary folder (its path first), removed when dropped
    /// (also when a test fails).
    pub(crate) struct Scratch(
        pub(crate) std::path::PathBuf,
        #[allow(dead_code)] rt_offline::scratch::Scratch,
    );

    impl Scratch {
        pub(crate) fn new(name: &str) -> Self {
            let s = rt_offline::scratch::Scratch::new(&format!("runner-record-{name}")).unwrap();
            Scratch(s.path().to_path_buf(), s)
        }
    }

    #[test]
    fn patterns_select_in_column_order_and_one_that_selects_nothing_is_named() {
        let cols: Vec<String> = ["x.pos", "x.vel", "y.pos_meas", "u.force", "p.mass"]
            .map(String::from)
            .to_vec();
        let p = |v: &[(&str, usize)]| -> Vec<(String, usize)> {
            v.iter().map(|(s, l)| (s.to_string(), *l)).collect()
        };
        let f = Path::new("run.toml");
        assert_eq!(
            select(f, &p(&[("u.*", 3), ("x.pos", 4)]), &cols).unwrap(),
            [0, 3]
        );
        assert_eq!(select(f, &p(&[("*pos*", 3)]), &cols).unwrap(), [0, 2]);
        let e = select(f, &p(&[("x.*", 3), ("z.*", 7)]), &cols).unwrap_err();
        assert_eq!(
            e,
            "run.toml:7: record.signals[1]: 'z.*' matches no trace.csv column (known: x.pos, x.vel, y.pos_meas, u.force, p.mass)"
        );
    }
}
