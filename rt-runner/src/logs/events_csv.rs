//! `events.csv`: the scenario events a run applied, one row per event, in the order they
//! were applied:
//!
//! ```text
//! step,t_s,target,names,values
//! 250,5.0,optimizer.parameters,setpoint_cart_pos,0.5
//! 100,2.0,observer.model.parameters,mass;damping,1.1;0.02
//! ```
//!
//! - `step`: the step before whose calls the setter ran (its new values act from that step's
//!   calls on): for an event aimed at a slower plugin, the slow tick whose call it preceded,
//!   the first at or after the event's step; `t_s` is `step * sample_time_s` as in
//!   `trace.csv` (empty without a sample time);
//! - `target`: the run-file key of the vector, which names the setter
//!   (`optimizer.parameters` is `setOptParameter`, `observer.model.parameters`
//!   `setObsModelParameter`, ...);
//! - `names`, `values`: the names the event changed, in the plugin's order, and their new
//!   values (shortest round-trip form), each list joined by `;`. The setter got the whole
//!   vector: the run file's values with every event so far applied. An event that changes
//!   only `free` has both lists empty.
//!
//! A row is written when the record of its cycle reaches the logger: an event whose setter
//! failed stops the run (stop reason `event`) and has no row.
//!
//! Layout 2, written by a run whose host may change parameters (`--control` with a
//! `[tune]` section), begins with the line `# rt-runner events.csv layout 2` and adds a last
//! column `source`: `run-file` for the run file's `[[events]]`, `host` for a change sent
//! through the control socket. A file without the layout line is layout 1, without
//! `source`. [`parse`] reads both.

use std::sync::{Arc, Mutex};

use rt_core::host_changes::{HostQueue, SlotState};

use crate::logs::csvfmt;
use crate::logs::trace_csv::{push_value, step_time_s};

/// The header line (layout 1).
pub const HEADER: &str = "step,t_s,target,names,values\n";

/// The first line of a layout-2 file.
pub const LAYOUT_2: &str = "# rt-runner events.csv layout 2\n";

/// The header line of layout 2.
pub const HEADER_2: &str = "step,t_s,target,names,values,source\n";

/// Where a change came from (layout 2's `source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The run file's `[[events]]`.
    RunFile,
    /// A host, through the control socket.
    Host,
}

impl Source {
    /// The column's text.
    pub fn name(self) -> &'static str {
        match self {
            Source::RunFile => "run-file",
            Source::Host => "host",
        }
    }
}

/// A layout-1 row (from [`row`]) with layout 2's `source` column.
pub fn with_source(row: &str, source: Source) -> String {
    format!("{},{}\n", row.trim_end_matches('\n'), source.name())
}

/// One row of `events.csv` read back.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRow {
    /// The step before whose calls the setter ran.
    pub step: u64,
    /// `step * sample_time_s`, when known.
    pub t_s: Option<f64>,
    /// The vector's run-file key.
    pub target: String,
    /// The names changed.
    pub names: Vec<String>,
    /// Their values.
    pub values: Vec<f64>,
    /// Where the change came from (always [`Source::RunFile`] in layout 1).
    pub source: Source,
}

/// Reads `events.csv` of either layout. Errors name the line.
///
/// ```
/// use rt_runner::logs::events_csv::{parse, Source};
/// let v1 = parse("step,t_s,target,names,values\n3,0.06,optimizer.parameters,a;b,1;2\n").unwrap();
/// let v2 = parse("# rt-runner events.csv layout 2\nstep,t_s,target,names,values,source\n7,,optimizer.parameters,a,5,host\n").unwrap();
/// assert_eq!((v1[0].names.len(), v1[0].source), (2, Source::RunFile));
/// assert_eq!((v2[0].step, v2[0].t_s, v2[0].source), (7, None, Source::Host));
/// ```
pub fn parse(text: &str) -> Result<Vec<EventRow>, String> {
    let (layout, body, first_line) = match text.strip_prefix(LAYOUT_2) {
        Some(rest) => (2, rest, 2),
        None if text.starts_with("# rt-runner events.csv layout ") => {
            return Err(format!(
                "line 1: unknown layout {:?}",
                text.lines().next().unwrap_or("")
            ))
        }
        None => (1, text, 1),
    };
    let header = if layout == 2 { HEADER_2 } else { HEADER };
    let Some(rest) = body.strip_prefix(header) else {
        return Err(format!(
            "line {first_line}: expected the header {:?}",
            header.trim_end()
        ));
    };
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(rest.as_bytes());
    let mut out = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = first_line + 1 + i;
        let rec = rec.map_err(|e| format!("line {line}: {e}"))?;
        let want = if layout == 2 { 6 } else { 5 };
        if rec.len() != want {
            return Err(format!(
                "line {line}: {} fields, layout {layout} has {want}",
                rec.len()
            ));
        }
        let list = |f: &str| -> Vec<String> {
            if f.is_empty() {
                Vec::new()
            } else {
                f.split(';').map(str::to_string).collect()
            }
        };
        let num = |f: &str| {
            f.parse::<f64>()
                .map_err(|_| format!("line {line}: {f:?} is not a number"))
        };
        out.push(EventRow {
            step: rec[0]
                .parse()
                .map_err(|_| format!("line {line}: step {:?} is not a count", &rec[0]))?,
            t_s: (!rec[1].is_empty()).then(|| num(&rec[1])).transpose()?,
            target: rec[2].to_string(),
            names: list(&rec[3]),
            values: list(&rec[4])
                .iter()
                .map(|v| num(v))
                .collect::<Result<_, _>>()?,
            source: match (layout, rec.get(5)) {
                (2, Some("host")) => Source::Host,
                (2, Some("run-file")) | (1, _) => Source::RunFile,
                (_, other) => {
                    return Err(format!("line {line}: unknown source {other:?}"));
                }
            },
        });
    }
    Ok(out)
}

/// The rows of one host change, one per vector it set (formatted by the logger once the
/// RT thread has applied the change and said before which step).
#[derive(Debug, Clone, PartialEq)]
pub struct HostRow {
    /// The vector's run-file key.
    pub target: &'static str,
    /// The names set, in the plugin's order.
    pub names: Vec<String>,
    /// Their values.
    pub values: Vec<f64>,
}

/// The logger's end of the host changes ([`rt_core::host_changes`]): writes the rows of
/// each applied change, in the order applied, when the logger reaches its step.
#[derive(Debug)]
pub struct HostRows {
    queue: Arc<HostQueue>,
    rows: Arc<[Mutex<Vec<HostRow>>]>,
    next: usize,
    sample_time_s: Option<f64>,
}

impl HostRows {
    /// The rows of `queue`'s slots, by slot (`rows[id % rows.len()]`).
    pub fn new(
        queue: Arc<HostQueue>,
        rows: Arc<[Mutex<Vec<HostRow>>]>,
        sample_time_s: Option<f64>,
    ) -> Self {
        HostRows {
            queue,
            rows,
            next: 0,
            sample_time_s,
        }
    }

    /// The queue whose applied slots these rows are.
    pub fn queue(&self) -> Arc<HostQueue> {
        self.queue.clone()
    }

    /// Appends to `buf` the rows of the changes applied up to step `upto` (all that were
    /// applied when `None`), and marks them logged.
    pub fn append(&mut self, buf: &mut Vec<u8>, upto: Option<u64>) {
        while self.next < self.queue.taken() {
            let id = self.next;
            // A failed change has no row; the others are not the logger's.
            if self.queue.state(id) == SlotState::Applied {
                let step = self.queue.step(id);
                if upto.is_some_and(|s| step > s) {
                    return;
                }
                if let Ok(rows) = self.rows[id % self.rows.len()].lock() {
                    for r in rows.iter() {
                        let names: Vec<&str> = r.names.iter().map(String::as_str).collect();
                        let line = row(step, self.sample_time_s, r.target, &names, &r.values);
                        buf.extend_from_slice(with_source(&line, Source::Host).as_bytes());
                    }
                }
                self.queue.mark_logged(id);
            }
            self.next += 1;
        }
    }
}

/// One row of an event, formatted at setup (the logger copies it when the event was applied).
pub fn row(
    step: u64,
    sample_time_s: Option<f64>,
    target: &str,
    names: &[&str],
    values: &[f64],
) -> String {
    let mut r = ryu::Buffer::new();
    let mut t = Vec::new();
    if let Some(dt) = sample_time_s {
        push_value(&mut t, step_time_s(step, dt), &mut r);
    }
    let mut v = Vec::new();
    for (i, &x) in values.iter().enumerate() {
        if i > 0 {
            v.push(b';');
        }
        push_value(&mut v, x, &mut r);
    }
    csvfmt::line([
        step.to_string().into_bytes(),
        t,
        target.as_bytes().to_vec(),
        names.join(";").into_bytes(),
        v,
    ])
}

/// Appends `row` (made by [`row`]) to `buf` with its `step` and `t_s` replaced by those of
/// `step`: a slower rate applies an event before the call of a later tick than the run file's
/// step, and the row names that tick.
pub fn restamp(buf: &mut Vec<u8>, row: &str, step: u64, sample_time_s: Option<f64>) {
    // The first two fields are a step and a time, never quoted.
    let rest = row.splitn(3, ',').nth(2).unwrap_or("");
    let mut r = ryu::Buffer::new();
    buf.extend_from_slice(step.to_string().as_bytes());
    buf.push(b',');
    if let Some(dt) = sample_time_s {
        push_value(buf, step_time_s(step, dt), &mut r);
    }
    buf.push(b',');
    buf.extend_from_slice(rest.as_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_layouts_read_back_and_bad_files_name_the_line() {
        let v1 = format!("{HEADER}250,5.0,optimizer.parameters,setpoint_cart_pos,0.5\n");
        let rows = parse(&v1).unwrap();
        assert_eq!(rows[0].step, 250);
        assert_eq!(rows[0].values, [0.5]);
        let line = row(
            9,
            None,
            "optimizer.parameters",
            &["A[1,2]", "b"],
            &[1.0, 2.0],
        );
        let v2 = format!(
            "{LAYOUT_2}{HEADER_2}{}{}",
            with_source(&line, Source::RunFile),
            with_source(&line, Source::Host)
        );
        let rows = parse(&v2).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].names, ["A[1,2]", "b"]);
        assert_eq!(
            (rows[0].source, rows[1].source),
            (Source::RunFile, Source::Host)
        );
        assert_eq!(
            parse(&format!("{HEADER}1,,x,a,1,host\n")).unwrap_err(),
            "line 2: 6 fields, layout 1 has 5"
        );
        assert_eq!(
            parse(&format!("{LAYOUT_2}{HEADER}")).unwrap_err(),
            "line 2: expected the header \"step,t_s,target,names,values,source\""
        );
    }

    #[test]
    fn rows_join_names_and_values_and_quote_what_needs_it() {
        assert_eq!(
            row(
                250,
                Some(0.02),
                "optimizer.parameters",
                &["setpoint_cart_pos"],
                &[0.5]
            ),
            "250,5.0,optimizer.parameters,setpoint_cart_pos,0.5\n"
        );
        assert_eq!(
            row(
                3,
                None,
                "observer.model.parameters",
                &["A[1,2]", "m"],
                &[1e-9, f64::NAN]
            ),
            "3,,observer.model.parameters,\"A[1,2];m\",1e-9;NaN\n"
        );
        assert_eq!(
            row(7, Some(0.5), "optimizer.model.parameters", &[], &[]),
            "7,3.5,optimizer.model.parameters,,\n"
        );
    }

    #[test]
    fn a_restamped_row_names_the_new_step_and_time_and_keeps_the_rest() {
        let r = row(5, Some(0.01), "optimizer.parameters", &["A[1,2]"], &[5.0]);
        let mut buf = Vec::new();
        restamp(&mut buf, &r, 10, Some(0.01));
        restamp(&mut buf, &r, 20, None);
        assert_eq!(
            String::from_utf8(buf).unwrap(),
            "10,0.1,optimizer.parameters,\"A[1,2]\",5.0\n20,,optimizer.parameters,\"A[1,2]\",5.0\n"
        );
    }
}
