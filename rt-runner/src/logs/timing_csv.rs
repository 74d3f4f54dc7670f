//! `timing.csv` and `timing_rate<N>.csv`: their layout lines, headers, and the formatting
//! and parsing of their lines.

use rt_core::ring::{CycleRecord, SlowRecord};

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

/// The fields of one `timing.csv` line, in [`TIMING_HEADER`]'s order.
pub fn timing_fields(r: &CycleRecord) -> [u64; 20] {
    [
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
    ]
}

/// Appends one `timing.csv` line.
pub fn format_timing(buf: &mut Vec<u8>, r: &CycleRecord) {
    let mut it = itoa::Buffer::new();
    for (i, f) in timing_fields(r).iter().enumerate() {
        if i > 0 {
            buf.push(b',');
        }
        buf.extend_from_slice(it.format(*f).as_bytes());
    }
    buf.push(b'\n');
}

/// The schema of `timing.csv` for a [`crate::logs::record::writer::Writer`]: its layout
/// line, `step`, and the other columns of [`TIMING_HEADER`] as integers.
pub fn timing_schema() -> crate::logs::record::writer::Schema {
    crate::logs::record::writer::Schema {
        note: Some(format!("{TIMING_LAYOUT_PREFIX}{TIMING_LAYOUT}")),
        ints: TIMING_HEADER
            .trim_end()
            .split(',')
            .skip(1)
            .map(String::from)
            .collect(),
        ..Default::default()
    }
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
}
