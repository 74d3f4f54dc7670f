//! The logger thread: drains the ring, writes the log files, builds the histograms, shows the
//! live status line. It runs at normal priority, on another CPU than the RT thread, and may
//! allocate and block; the RT thread never waits for it in periodic mode.
//!
//! Files are written so that a failure never leaves half a line: complete lines are collected
//! in memory and written in large chunks; if a write fails (a full disk), the file is cut back
//! to the end of the last complete chunk, the error is kept for the report, the run is asked
//! to stop, and every record that could not be written is counted as lost.

use rt_core::ring::{Call, CycleRecord, Entry, SlotLayout, SlotView, SlowRecord};

use crate::logs::trace;
pub use crate::stats::{BusyWindow, SlowStats, Stats};
// The files, their formats and the drain loop, by their old paths too.
pub use crate::logs::drain::{
    drain, live_status_wanted, live_to_stderr_wanted, status_text, DrainEnd, Live, LiveTo,
};
pub use crate::logs::file::{sync_dir, LogFile};
pub use crate::logs::outputs::{details_header, truth_header, OutputFile, Outputs, RateFile};
pub use crate::logs::timing_csv::{
    format_timing, format_timing_rate, parse_timing, timing_header, timing_header_of,
    timing_rate_header, timing_rate_name, TIMING_HEADER, TIMING_HEADER_V1, TIMING_HEADER_V2,
    TIMING_LAYOUT, TIMING_LAYOUT_PREFIX, TIMING_RATE_HEADER, TIMING_RATE_LAYOUT,
    TIMING_RATE_LAYOUT_PREFIX,
};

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
    pub figures: Option<Box<crate::stats::TimingSeries>>,
}

impl Logger {
    /// The last step on disk in every file, or the last step handled when no file is written.
    pub fn last_step_on_disk(&self) -> Option<u64> {
        if self.outputs.states().next().is_some() {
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
    /// cycles were dropped or the run stopped before those cycles were logged; and, with
    /// `[record]`, the rows of the last step that its decimation left out.
    pub fn write_unlogged_events(&mut self, applied: u64) {
        if let Some(r) = self.outputs.record.as_mut() {
            r.end_of_run();
        }
        self.outputs.append_event_rows(applied as usize);
        if let Some(f) = self.outputs.events.as_mut() {
            if let Some(h) = self.outputs.host_rows.as_mut() {
                h.append(f.buf(), None);
            }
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
        if let Some(rec) = self.outputs.record.as_mut() {
            rec.handle(r, &e.data);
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
        if let Some(t) = self.outputs.live.as_mut() {
            t.add(r, &v);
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
            // The host's changes applied up to this step, after the run file's.
            if let Some(h) = self.outputs.host_rows.as_mut() {
                h.append(f.buf(), Some(r.step));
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
        crate::logs::record::after_record(&mut self.outputs, r.step);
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

#[cfg(test)]
mod tests {
    use super::*;
    use rt_core::ring::flags;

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
}
