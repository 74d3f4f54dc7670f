//! Control KPIs of a finished run, computed from its files (`trace.csv`, `truth.csv`), never
//! on the RT thread. Lower is better for every one of them.
//!
//! With `T` = `sample_time_s` and `t_k = k·T`, the error of a tracked signal is
//! `e_k = s_k − r_k`, where `s_k` is the true state when `truth.csv` has it (else the
//! estimate, the output or the input in `trace.csv`) and `r_k` the reference in force at step
//! `k` (the declared reference, changed by setpoint events):
//!
//! | KPI | definition |
//! |---|---|
//! | `track.<signal>.iae` | `Σ |e_k|·T` |
//! | `track.<signal>.ise` | `Σ e_k²·T` |
//! | `track.<signal>.itae` | `Σ t_k·|e_k|·T` |
//! | `track.<signal>.max_abs_error` | `max |e_k|` |
//! | `track.<signal>.settling_time_s` | from the last reference change (or the start) to the last entry into the band `|e| ≤ band`; null if the last sample is outside it (or no band) |
//! | `track.<signal>.overshoot` | beyond the last reference change, as a fraction of that step's size: the largest excursion of `e` past the new reference in the step's direction, divided by `|r_new − r_old|` (the reference in force before the change; with no change after the first row, the signal's first value stands for `r_old`); 0 when the signal never passes the reference; null for a step no larger than the band or zero (a regulated signal) |
//! | `est_rms.<state>`, `est_max.<state>` | RMS and maximum of estimate − the true state it is of, when `truth.csv` has the state: in the specification's order the estimate of row `k` against the true state of row `k − 1` (rows without a previous row of step `k − 1`, such as step 0, do not count), in the `gems` and `io-first` orders against row `k` ([`Spec::estimate_lag`]) |
//! | `effort.<input>` | `Σ u_k²·T` |
//! | `bound_violations.<input>` | samples outside the declared bounds |
//!
//! Without a sample time the sums use `T = 1` (per step) and the KPIs in seconds are null.
//!
//! ```
//! use rt_offline::kpi::{compute, Signals, Spec, Track};
//! let sig = Signals::from_columns(
//!     vec![0, 1, 2, 3],
//!     vec![("x.pos".into(), vec![0.0, 0.5, 1.0, 1.0])],
//!     None,
//! );
//! let spec = Spec {
//!     tracks: vec![Track {
//!         column: "x.pos".into(),
//!         reference: 1.0,
//!         reference_from: None,
//!         band: Some(0.01),
//!         changes: vec![],
//!     }],
//!     bounds: vec![],
//!     sample_time_s: Some(0.5),
//!     estimate_lag: 1,
//! };
//! let k = compute(&sig, &spec);
//! assert_eq!(k["track.pos.iae"], Some(0.75)); // (1 + 0.5) · 0.5
//! assert_eq!(k["track.pos.settling_time_s"], Some(1.0));
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

pub use crate::Error as KpiError;

/// A tracked signal: a run file's `[[kpi.track]]` resolved to its `trace.csv` column. This
/// is the one type for it: rt-runner resolves the run file into it at setup and keeps it in
/// `report.json`'s `kpi_spec`: the run file's `[kpi]`, by `trace.csv` column. Shared by
/// the report (which resolves it) and the logger (which computes the KPIs as the run goes).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KpiSection {
    /// `[[kpi.track]]`, in file order.
    pub tracks: Vec<Track>,
    /// `input_bounds`.
    pub input_bounds: Vec<Bound>,
}

impl KpiSection {
    /// Whether the run file declared nothing.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty() && self.input_bounds.is_empty()
    }
}

/// `report.json`'s `kpi_spec` (the fields serialise as they are named; empty options and
/// lists are left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Its `trace.csv` column (`x.cart_pos`, `y.<output>`, `u.<input>`).
    pub column: String,
    /// The reference from the first step.
    pub reference: f64,
    /// `optimizer.<name>` when the reference is the value of that optimizer parameter (for
    /// the reader; the KPIs use `reference`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_from: Option<String>,
    /// The band for the settling time (`|signal - reference| <= band`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band: Option<f64>,
    /// Reference changes `(step, new reference)` in step order (setpoint events).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub changes: Vec<(u64, f64)>,
}

/// An input's declared bounds (`[kpi] input_bounds`, resolved to its `trace.csv` column;
/// `report.json`'s `kpi_spec.input_bounds` as well).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bound {
    /// Its `trace.csv` column, `u.<input>`.
    pub column: String,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// What the run should achieve, and its sample time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spec {
    /// Tracked signals.
    pub tracks: Vec<Track>,
    /// Input bounds.
    pub bounds: Vec<Bound>,
    /// `[cycle] sample_time_s`.
    pub sample_time_s: Option<f64>,
    /// How many rows the true state an estimate is of lies before the estimate's row: 1 in
    /// the specification's order (the observer of cycle `k` corrects with the measurement
    /// the plant gave at the end of cycle `k − 1`, the true state of `truth.csv`'s row
    /// `k − 1`), 0 in the `gems` and `io-first` orders (the observer runs after the plant).
    /// [`estimate_lag`] gives it for an order's name.
    pub estimate_lag: u64,
}

/// [`Spec::estimate_lag`] for a call order's name (`report.json`'s `order`, `[cycle] order`).
pub fn estimate_lag(order: &str) -> u64 {
    match order {
        "gems" | "io-first" => 0,
        _ => 1,
    }
}

/// The KPIs by name; `None` is JSON null.
pub type Kpis = BTreeMap<String, Option<f64>>;

/// A run's signals: `trace.csv`'s columns and the true states.
#[derive(Debug, Clone, PartialEq)]
pub struct Signals {
    steps: Vec<u64>,
    columns: Vec<(String, Vec<f64>)>,
    /// Per state (in `x.` column order), the true value at each row (NaN where unknown).
    truth: Option<Vec<Vec<f64>>>,
}

fn strip(column: &str) -> &str {
    column.split_once('.').map_or(column, |(_, n)| n)
}

impl Signals {
    /// From columns of equal length (`x.<state>`, `y.<output>`, `u.<input>`, `p.<parameter>`)
    /// and, optionally, the true states in `x.` column order.
    pub fn from_columns(
        steps: Vec<u64>,
        columns: Vec<(String, Vec<f64>)>,
        truth: Option<Vec<Vec<f64>>>,
    ) -> Signals {
        Signals {
            steps,
            columns,
            truth,
        }
    }

    #[cfg(test)]
    fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    #[cfg(test)]
    fn states(&self) -> impl Iterator<Item = &(String, Vec<f64>)> {
        self.columns.iter().filter(|(n, _)| n.starts_with("x."))
    }

    /// The true values of the state in column `name`, when every row has one.
    #[cfg(test)]
    fn truth_of(&self, name: &str) -> Option<&[f64]> {
        let i = self.states().position(|(n, _)| n == name)?;
        let t = self.truth.as_ref()?.get(i)?;
        (!t.is_empty() && t.iter().all(|v| v.is_finite())).then_some(t.as_slice())
    }
}

fn csv_err(path: &Path, e: csv::Error) -> KpiError {
    let line = e.position().map_or(0, |p| p.line());
    KpiError(format!("{}:{line}: {e}", path.display()))
}

fn number(path: &Path, line: u64, s: &str) -> Result<f64, KpiError> {
    if s.is_empty() {
        return Ok(f64::NAN);
    }
    s.parse::<f64>()
        .map_err(|_| KpiError(format!("{}:{line}: not a number: {s:?}", path.display())))
}

/// A CSV reader of a table's file or Parquet folder ([`rt_columnar::open_path`]).
fn table_reader(path: &Path) -> Result<csv::Reader<Box<dyn std::io::Read + Send>>, KpiError> {
    let f =
        rt_columnar::open_path(path).map_err(|e| KpiError(format!("{}: {e}", path.display())))?;
    Ok(csv::Reader::from_reader(f))
}

/// Reads `trace.csv` (or the Parquet folder `trace/`) and, when present, `truth.csv` (or
/// `truth/`) of a run folder.
pub fn read_run(dir: &Path) -> Result<Signals, KpiError> {
    let trace = rt_columnar::table_path(dir, "trace").unwrap_or_else(|| dir.join("trace.csv"));
    let mut r = table_reader(&trace)?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| csv_err(&trace, e))?
        .iter()
        .map(str::to_string)
        .collect();
    if header.first().map(String::as_str) != Some("step") {
        return Err(KpiError(format!(
            "{}:1: the header does not start with 'step'",
            trace.display()
        )));
    }
    let first_value = if header.get(1).map(String::as_str) == Some("t_s") {
        2
    } else {
        1
    };
    let mut steps = Vec::new();
    let mut columns: Vec<(String, Vec<f64>)> = header[first_value..]
        .iter()
        .map(|n| (n.clone(), Vec::new()))
        .collect();
    // One record for every row: `records()` allocates one a row.
    let mut rec = csv::StringRecord::new();
    while r.read_record(&mut rec).map_err(|e| csv_err(&trace, e))? {
        let line = rec.position().map_or(0, |p| p.line());
        let step = rec[0].parse::<u64>().map_err(|_| {
            KpiError(format!(
                "{}:{line}: no step number: {:?}",
                trace.display(),
                &rec[0]
            ))
        })?;
        steps.push(step);
        for (c, s) in columns.iter_mut().zip(rec.iter().skip(first_value)) {
            c.1.push(number(&trace, line, s)?);
        }
    }
    let nx = columns.iter().filter(|(n, _)| n.starts_with("x.")).count();
    let truth_path = rt_columnar::table_path(dir, "truth");
    let truth = if let Some(truth_path) = truth_path {
        let mut r = table_reader(&truth_path)?;
        // The rows' steps, and nx values a row (NaN past a short row's end), in file order.
        let mut truth_steps: Vec<u64> = Vec::new();
        let mut values: Vec<f64> = Vec::new();
        let mut rec = csv::StringRecord::new();
        while r
            .read_record(&mut rec)
            .map_err(|e| csv_err(&truth_path, e))?
        {
            let line = rec.position().map_or(0, |p| p.line());
            let Ok(step) = rec[0].parse::<u64>() else {
                return Err(KpiError(format!(
                    "{}:{line}: no step number",
                    truth_path.display()
                )));
            };
            truth_steps.push(step);
            let row = values.len();
            for s in rec.iter().skip(1).take(nx) {
                values.push(number(&truth_path, line, s)?);
            }
            values.resize(row + nx, f64::NAN);
        }
        // The row of each step: the last one of that step (a later row replaces an earlier
        // one), found by binary search in the rows sorted by step (stably, so that the last
        // of equal steps is the last of its run).
        let mut order: Vec<usize> = (0..truth_steps.len()).collect();
        order.sort_by_key(|&i| truth_steps[i]);
        let sorted: Vec<u64> = order.iter().map(|&i| truth_steps[i]).collect();
        let row_of = |s: u64| {
            let end = sorted.partition_point(|&t| t <= s);
            (end > 0 && sorted[end - 1] == s).then(|| order[end - 1])
        };
        let rows: Vec<Option<usize>> = steps.iter().map(|&s| row_of(s)).collect();
        let per_state = (0..nx)
            .map(|i| {
                rows.iter()
                    .map(|row| row.map_or(f64::NAN, |r| values[r * nx + i]))
                    .collect()
            })
            .collect();
        Some(per_state)
    } else {
        None
    };
    Ok(Signals {
        steps,
        columns,
        truth,
    })
}

/// The KPIs of a run's signals (see the module docs): its rows fed one by one to a
/// [`Stream`], the one implementation of the KPIs.
pub fn compute(sig: &Signals, spec: &Spec) -> Kpis {
    let names: Vec<String> = sig.columns.iter().map(|(n, _)| n.clone()).collect();
    let mut s = Stream::new(spec, &names, sig.truth.is_some());
    let mut row = vec![0.0; names.len()];
    let nx = sig.truth.as_ref().map_or(0, Vec::len);
    let mut truth = vec![f64::NAN; nx];
    for (i, &step) in sig.steps.iter().enumerate() {
        for (r, (_, c)) in row.iter_mut().zip(&sig.columns) {
            *r = c[i];
        }
        if let Some(t) = &sig.truth {
            for (x, col) in truth.iter_mut().zip(t) {
                *x = col.get(i).copied().unwrap_or(f64::NAN);
            }
        }
        s.push(step, &row, &truth);
    }
    s.finish()
}

/// The sum of no terms, as `Iterator::sum` gives it, which the sums start from so that they
/// are those of `Iterator::sum` over the same terms, bit for bit.
fn empty_sum() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// The error of one tracked signal, row by row: the sums from the start, and what settling
/// and overshoot need, the rows since the last reference change.
#[derive(Debug, Clone)]
struct ErrorSums {
    reference: f64,
    next_change: usize,
    rows: u64,
    sum_abs: f64,
    sum_sq: f64,
    sum_t_abs: f64,
    max_abs: Option<f64>,
    /// The step of the last reference change (or of the first row).
    change_step: u64,
    /// The size of that change: the new reference minus the one in force before it.
    change_size: f64,
    /// The step of the first row of the current run inside the band.
    entry_step: Option<u64>,
    /// The largest excursion past the reference since the change, in its direction.
    beyond: f64,
    last_error: Option<f64>,
}

impl ErrorSums {
    fn new(reference: f64) -> Self {
        ErrorSums {
            reference,
            next_change: 0,
            rows: 0,
            sum_abs: empty_sum(),
            sum_sq: empty_sum(),
            sum_t_abs: empty_sum(),
            max_abs: None,
            change_step: 0,
            change_size: 0.0,
            entry_step: None,
            beyond: 0.0,
            last_error: None,
        }
    }

    fn push(&mut self, tr: &Track, dt: f64, step: u64, v: f64) {
        // Before the first row the signal's value stands for the old reference.
        let before = if self.rows == 0 { v } else { self.reference };
        let mut changed = false;
        while let Some(&(s, r)) = tr.changes.get(self.next_change) {
            if s > step {
                break;
            }
            self.reference = r;
            changed = true;
            self.next_change += 1;
        }
        if changed || self.rows == 0 {
            // Changes that fall on one row are one step.
            self.change_step = step;
            self.change_size = self.reference - before;
            self.entry_step = None;
            self.beyond = 0.0;
        }
        let e = v - self.reference;
        let a = e.abs();
        self.sum_abs += a;
        self.sum_sq += e * e;
        self.sum_t_abs += step as f64 * dt * a;
        self.max_abs = Some(self.max_abs.map_or(a, |m| m.max(a)));
        if let Some(band) = tr.band {
            if a > band {
                self.entry_step = None;
            } else if self.entry_step.is_none() {
                self.entry_step = Some(step);
            }
        }
        self.beyond = self.beyond.max(e * self.change_size.signum());
        self.last_error = Some(e);
        self.rows += 1;
    }

    fn kpis(&self, tr: &Track, dt: f64, seconds: bool, k: &mut Kpis) {
        let name = strip(&tr.column);
        let p = |m: &str| format!("track.{name}.{m}");
        k.insert(p("iae"), Some(self.sum_abs * dt));
        k.insert(p("ise"), Some(self.sum_sq * dt));
        k.insert(p("itae"), seconds.then_some(self.sum_t_abs * dt));
        k.insert(p("max_abs_error"), self.max_abs);
        let settling = match (tr.band, self.last_error, self.entry_step) {
            (Some(band), Some(last), Some(entry)) if last.abs() <= band && seconds => {
                Some(entry as f64 * dt - self.change_step as f64 * dt)
            }
            _ => None,
        };
        k.insert(p("settling_time_s"), settling);
        // With no row, the step is from 0 to the reference.
        let step = if self.rows == 0 {
            tr.reference
        } else {
            self.change_size
        };
        // A step no larger than the band (a signal regulated at its start) has no overshoot.
        let overshoot =
            (step.abs() > tr.band.unwrap_or(0.0) && step != 0.0).then(|| self.beyond / step.abs());
        k.insert(p("overshoot"), overshoot);
    }
}

/// A tracked signal in a [`Stream`]: its column, its state (when it is one), and its error
/// against the column and against the true state.
#[derive(Debug, Clone)]
struct TrackSums {
    track: Track,
    column: usize,
    state: Option<usize>,
    of_column: ErrorSums,
    of_truth: Option<ErrorSums>,
}

/// One state's estimate against its true value.
#[derive(Debug, Clone)]
struct StateSums {
    column: usize,
    rows: u64,
    sum_sq: f64,
    max_abs: f64,
    /// Whether every row so far had a finite true value.
    all_true: bool,
}

/// The control KPIs computed as the rows come, one row at a time, with memory that does
/// not grow with the run: what [`compute`] gives from the whole files, bit for bit. Every
/// KPI streams: the sums from the start, settling time and overshoot from the rows since the
/// last reference change.
///
/// ```
/// use rt_offline::kpi::{Spec, Stream, Track};
/// let spec = Spec {
///     tracks: vec![Track {
///         column: "x.pos".into(),
///         reference: 1.0,
///         reference_from: None,
///         band: Some(0.01),
///         changes: vec![],
///     }],
///     bounds: vec![],
///     sample_time_s: Some(0.5),
///     estimate_lag: 1,
/// };
/// let mut s = Stream::new(&spec, &["x.pos".to_string()], false);
/// for (step, pos) in [0.0, 0.5, 1.0, 1.0].into_iter().enumerate() {
///     s.push(step as u64, &[pos], &[]);
/// }
/// let k = s.finish();
/// assert_eq!(k["track.pos.iae"], Some(0.75));
/// assert_eq!(k["track.pos.settling_time_s"], Some(1.0));
/// ```
#[derive(Debug, Clone)]
pub struct Stream {
    dt: f64,
    seconds: bool,
    truth: bool,
    /// [`Spec::estimate_lag`].
    lag: u64,
    /// The true states of the previous row and its step, for `lag = 1`.
    prev_truth: Vec<f64>,
    prev_step: Option<u64>,
    tracks: Vec<TrackSums>,
    states: Vec<(String, StateSums)>,
    efforts: Vec<(String, usize, f64)>,
    bounds: Vec<(Bound, usize, u64)>,
}

impl Stream {
    /// A stream of rows whose values are the `trace.csv` columns `columns` (after `step`
    /// and `t_s`), with the true states in `x.` column order when `truth` (as a run folder
    /// with `truth.csv` has them).
    pub fn new(spec: &Spec, columns: &[String], truth: bool) -> Stream {
        let index = |name: &str| columns.iter().position(|c| c == name);
        let state_cols: Vec<usize> = (0..columns.len())
            .filter(|&i| columns[i].starts_with("x."))
            .collect();
        let tracks = spec
            .tracks
            .iter()
            .filter_map(|t| {
                let column = index(&t.column)?;
                let state = state_cols.iter().position(|&c| c == column);
                Some(TrackSums {
                    track: t.clone(),
                    column,
                    state,
                    of_column: ErrorSums::new(t.reference),
                    of_truth: (truth && state.is_some()).then(|| ErrorSums::new(t.reference)),
                })
            })
            .collect();
        let states = state_cols
            .iter()
            .map(|&c| {
                (
                    strip(&columns[c]).to_string(),
                    StateSums {
                        column: c,
                        rows: 0,
                        sum_sq: empty_sum(),
                        max_abs: 0.0,
                        all_true: truth,
                    },
                )
            })
            .collect();
        let efforts = (0..columns.len())
            .filter(|&i| columns[i].starts_with("u."))
            .map(|i| (strip(&columns[i]).to_string(), i, empty_sum()))
            .collect();
        let bounds = spec
            .bounds
            .iter()
            .filter_map(|b| Some((b.clone(), index(&b.column)?, 0)))
            .collect();
        Stream {
            dt: spec.sample_time_s.unwrap_or(1.0),
            seconds: spec.sample_time_s.is_some(),
            truth,
            lag: spec.estimate_lag.min(1),
            prev_truth: vec![f64::NAN; if truth { state_cols.len() } else { 0 }],
            prev_step: None,
            tracks,
            states,
            efforts,
            bounds,
        }
    }

    /// Adds one row: its step, its values (one per column given to [`Stream::new`]) and the
    /// true states (NaN where unknown; ignored without truth).
    ///
    /// # Real-time
    ///
    /// Not for the RT thread: the logger thread calls it, one call per record it drains. It
    /// does not allocate.
    pub fn push(&mut self, step: u64, values: &[f64], truth: &[f64]) {
        let dt = self.dt;
        let true_of = |i: usize| truth.get(i).copied().unwrap_or(f64::NAN);
        for t in &mut self.tracks {
            let v = values[t.column];
            t.of_column.push(&t.track, dt, step, v);
            if let (Some(acc), Some(i)) = (t.of_truth.as_mut(), t.state) {
                acc.push(&t.track, dt, step, true_of(i));
            }
        }
        if self.truth {
            // The true state this row's estimate is of: this row's, or the previous row's
            // when that row is of the step before (a row without one does not count).
            let paired = match self.lag {
                0 => true,
                _ => self.prev_step.is_some_and(|p| p + 1 == step),
            };
            for (i, (_, s)) in self.states.iter_mut().enumerate() {
                if !paired {
                    break;
                }
                let x = match self.lag {
                    0 => true_of(i),
                    _ => self.prev_truth[i],
                };
                s.all_true &= x.is_finite();
                let d = values[s.column] - x;
                s.sum_sq += d * d;
                s.max_abs = s.max_abs.max(d.abs());
                s.rows += 1;
            }
            if self.lag > 0 {
                for (i, x) in self.prev_truth.iter_mut().enumerate() {
                    *x = true_of(i);
                }
                self.prev_step = Some(step);
            }
        }
        for (_, i, sum) in &mut self.efforts {
            let u = values[*i];
            *sum += u * u;
        }
        for (b, i, n) in &mut self.bounds {
            *n += u64::from(!(b.lower..=b.upper).contains(&values[*i]));
        }
    }

    /// The KPIs of the rows pushed so far.
    pub fn finish(&self) -> Kpis {
        let mut k = Kpis::new();
        let (dt, seconds) = (self.dt, self.seconds);
        // A state's truth counts when every row had it.
        let has_truth = |state: Option<usize>| {
            state
                .and_then(|i| self.states.get(i))
                .is_some_and(|(_, s)| s.rows > 0 && s.all_true)
        };
        for t in &self.tracks {
            match &t.of_truth {
                Some(acc) if has_truth(t.state) => acc.kpis(&t.track, dt, seconds, &mut k),
                _ => t.of_column.kpis(&t.track, dt, seconds, &mut k),
            }
        }
        for (i, (name, s)) in self.states.iter().enumerate() {
            if has_truth(Some(i)) {
                k.insert(
                    format!("est_rms.{name}"),
                    Some((s.sum_sq / s.rows as f64).sqrt()),
                );
                k.insert(format!("est_max.{name}"), Some(s.max_abs));
            }
        }
        for (name, _, sum) in &self.efforts {
            k.insert(format!("effort.{name}"), Some(sum * dt));
        }
        for (b, _, n) in &self.bounds {
            k.insert(
                format!("bound_violations.{}", strip(&b.column)),
                Some(*n as f64),
            );
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-12)
    }

    fn track(reference: f64, band: Option<f64>, changes: Vec<(u64, f64)>) -> Spec {
        Spec {
            tracks: vec![Track {
                column: "x.pos".into(),
                reference,
                reference_from: None,
                band,
                changes,
            }],
            bounds: vec![],
            sample_time_s: Some(0.1),
            estimate_lag: 0,
        }
    }

    fn sig(pos: &[f64]) -> Signals {
        Signals::from_columns(
            (0..pos.len() as u64).collect(),
            vec![("x.pos".into(), pos.to_vec())],
            None,
        )
    }

    #[test]
    fn integrals_of_the_error_by_hand() {
        // e = [-1, -0.5, 0.2, 0, 0] with T = 0.1, t = [0, .1, .2, .3, .4].
        let k = compute(
            &sig(&[0.0, 0.5, 1.2, 1.0, 1.0]),
            &track(1.0, Some(0.05), vec![]),
        );
        assert!(close(k["track.pos.iae"], (1.0 + 0.5 + 0.2) * 0.1));
        assert!(close(k["track.pos.ise"], (1.0 + 0.25 + 0.04) * 0.1));
        assert!(close(k["track.pos.itae"], (0.1 * 0.5 + 0.2 * 0.2) * 0.1));
        assert!(close(k["track.pos.max_abs_error"], 1.0));
        // Enters the band for good at t = 0.3.
        assert!(close(k["track.pos.settling_time_s"], 0.3));
        // Step 0 -> 1 from the signal's start; 0.2 beyond it.
        assert!(close(k["track.pos.overshoot"], 0.2));
    }

    #[test]
    fn settling_is_null_when_the_end_is_outside_the_band_and_counts_the_last_entry() {
        let k = compute(&sig(&[0.0, 1.0, 1.0, 0.5]), &track(1.0, Some(0.05), vec![]));
        assert_eq!(k["track.pos.settling_time_s"], None);
        // Inside, out, inside again: the last entry (t = 0.4) counts.
        let k = compute(
            &sig(&[0.0, 1.0, 0.5, 0.9, 1.0, 1.0]),
            &track(1.0, Some(0.05), vec![]),
        );
        assert!(close(k["track.pos.settling_time_s"], 0.4));
        // No band, no settling time; no sample time, no seconds.
        let k = compute(&sig(&[0.0, 1.0]), &track(1.0, None, vec![]));
        assert_eq!(k["track.pos.settling_time_s"], None);
        // Regulated at its reference from the start: no step, no overshoot.
        let k = compute(&sig(&[0.01, 0.3, 0.0]), &track(0.0, Some(0.05), vec![]));
        assert_eq!(k["track.pos.overshoot"], None);
        let mut s = track(1.0, Some(0.05), vec![]);
        s.sample_time_s = None;
        let k = compute(&sig(&[0.0, 0.5, 1.0]), &s);
        assert_eq!(
            (k["track.pos.settling_time_s"], k["track.pos.itae"]),
            (None, None)
        );
        assert!(close(k["track.pos.iae"], 1.5));
    }

    #[test]
    fn a_reference_change_restarts_settling_and_overshoot() {
        // At rest on 1.0, then the reference steps down to 0.5 at step 3: the step is -0.5,
        // the signal undershoots to 0.4 (0.1 beyond, 20 %), settles at step 6 (t 0.3 after).
        let pos = [1.0, 1.0, 1.0, 1.0, 0.7, 0.4, 0.5, 0.5];
        let k = compute(&sig(&pos), &track(1.0, Some(0.01), vec![(3, 0.5)]));
        assert!(close(k["track.pos.overshoot"], 0.2));
        assert!(close(k["track.pos.settling_time_s"], 0.3));
        // e = [0, 0, 0, 0.5, 0.2, -0.1, 0, 0]
        assert!(close(k["track.pos.iae"], 0.8 * 0.1));
        assert!(close(k["track.pos.max_abs_error"], 0.5));
    }

    #[test]
    fn overshoot_is_a_fraction_of_the_reference_step_not_of_the_signal_s_travel() {
        // Still at 0.9 (short of the reference 1.0) when it steps down to 0.5 at step 2: the
        // step is -0.5 (not the signal's -0.4); 0.4 is 0.1 beyond the new reference, 20 %.
        let pos = [0.8, 0.9, 0.9, 0.6, 0.4, 0.5];
        let k = compute(&sig(&pos), &track(1.0, Some(0.01), vec![(2, 0.5)]));
        assert!(close(k["track.pos.overshoot"], 0.2));
        // Two changes on one row are one step, 1.0 -> 0.5, not the last change's 0.7 -> 0.5.
        let k = compute(
            &sig(&pos),
            &track(1.0, Some(0.01), vec![(2, 0.7), (2, 0.5)]),
        );
        assert!(close(k["track.pos.overshoot"], 0.2));
        // In force from the first row: the step is from the signal's first value, 0.8 -> 0.5.
        let k = compute(&sig(&pos), &track(1.0, Some(0.01), vec![(0, 0.5)]));
        assert!(close(k["track.pos.overshoot"], 0.1 / 0.3));
        // Never past the new reference: 0, not null.
        let k = compute(
            &sig(&[1.0, 1.0, 0.8, 0.6, 0.5]),
            &track(1.0, Some(0.01), vec![(1, 0.5)]),
        );
        assert!(close(k["track.pos.overshoot"], 0.0));
        // A step inside the band is no step: null.
        let k = compute(
            &sig(&[1.0, 1.0, 0.8, 0.995]),
            &track(1.0, Some(0.01), vec![(1, 0.995)]),
        );
        assert_eq!(k["track.pos.overshoot"], None);
    }

    #[test]
    fn truth_replaces_the_estimate_and_gives_estimation_errors() {
        let s = Signals::from_columns(
            vec![0, 1, 2, 3],
            vec![
                ("x.pos".into(), vec![0.0, 1.0, 1.0, 1.0]),
                ("u.force".into(), vec![1.0, -2.0, 0.5, 3.0]),
            ],
            Some(vec![vec![0.0, 0.7, 1.0, 1.4]]),
        );
        let mut spec = track(1.0, None, vec![]);
        spec.bounds.push(Bound {
            column: "u.force".into(),
            lower: -1.0,
            upper: 1.0,
        });
        let k = compute(&s, &spec);
        // e from truth: [-1, -0.3, 0, 0.4]
        assert!(close(k["track.pos.iae"], 1.7 * 0.1));
        // estimate - truth = [0, 0.3, 0, -0.4]
        assert!(close(k["est_rms.pos"], (0.25f64 / 4.0).sqrt()));
        assert!(close(k["est_max.pos"], 0.4));
        assert!(close(k["effort.force"], (1.0 + 4.0 + 0.25 + 9.0) * 0.1));
        assert_eq!(k["bound_violations.force"], Some(2.0));
    }

    #[test]
    fn in_the_specification_order_an_estimate_is_paired_with_the_previous_rows_truth() {
        // Steps 0, 1, 2, then 4 (step 3 missing, so step 4 has no row to pair with).
        let s = Signals::from_columns(
            vec![0, 1, 2, 4],
            vec![("x.pos".into(), vec![5.0, 0.1, 0.7, 9.0])],
            Some(vec![vec![0.0, 0.5, 1.0, 1.4]]),
        );
        let mut spec = track(1.0, None, vec![]);
        spec.estimate_lag = 1;
        let k = compute(&s, &spec);
        // Rows 1 and 2 count: 0.1 - 0.0 and 0.7 - 0.5.
        assert!(close(k["est_rms.pos"], ((0.01f64 + 0.04) / 2.0).sqrt()));
        assert!(close(k["est_max.pos"], 0.2));
        // The same rows paired as they are (gems, io-first) give other figures.
        spec.estimate_lag = 0;
        let same = compute(&s, &spec);
        assert!(close(same["est_max.pos"], 7.6));
        assert_eq!(estimate_lag("spec"), 1);
        assert_eq!(estimate_lag("io-first"), 0);
        assert_eq!(estimate_lag("gems"), 0);
    }

    /// A run folder (removed when dropped) with `trace.csv` and `truth.csv`.
    fn run_folder(trace: &str, truth: &str) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("trace.csv"), trace).unwrap();
        std::fs::write(d.path().join("truth.csv"), truth).unwrap();
        d
    }

    #[test]
    fn reads_trace_and_truth_files() {
        let folder = run_folder(
            "step,t_s,x.pos,\"x.a,b\",y.pos_meas,u.force,p.mass\n0,0,0,1,0,1,1\n1,0.1,0.5,1,0.5,NaN,1\n",
            "step,true_pos,true_a,true_mass\n0,0.1,1,\n1,0.4,1,\n",
        );
        let d = folder.path();
        let s = read_run(d).unwrap();
        assert_eq!(s.steps, vec![0, 1]);
        assert_eq!(s.column("x.a,b"), Some(&[1.0, 1.0][..]));
        assert_eq!(s.truth_of("x.pos"), Some(&[0.1, 0.4][..]));
        assert!(s.column("u.force").unwrap()[1].is_nan());
        std::fs::write(d.join("trace.csv"), "step,t_s,x.pos\n0,0,zz\n").unwrap();
        let e = read_run(d).unwrap_err().0;
        assert!(e.ends_with("trace.csv:2: not a number: \"zz\""), "{e}");
    }

    #[test]
    fn truth_rows_join_by_step_in_any_order_the_last_of_a_step_wins() {
        // out of order, step 1 twice (the second replaces the first), no step 3, and a
        // row for step 0 without b
        let folder = run_folder(
            "step,x.a,x.b\n0,0,0\n1,0,0\n2,0,0\n3,0,0\n",
            "step,true_a,true_b\n2,20,21\n1,10,11\n0,5,\n1,12,13\n",
        );
        let d = folder.path();
        let s = read_run(d).unwrap();
        let t = s.truth.as_ref().unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&t[0]), bits(&[5.0, 12.0, 20.0, f64::NAN]));
        assert_eq!(bits(&t[1]), bits(&[f64::NAN, 13.0, 21.0, f64::NAN]));
    }
}
