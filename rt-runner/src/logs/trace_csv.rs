//! `trace.csv`: the run's values in a form that analysis tools read with no arguments
//! (`pandas.read_csv("trace.csv")`, Python's `csv.DictReader`).
//!
//! One header row, then one row per executed step:
//!
//! ```text
//! step,t_s,x.<state>...,y.<output>...,u.<input>...,p.<parameter>...
//! ```
//!
//! - `t_s` is the simulated time, `step * sample_time_s` (see [`step_time_s`]); empty in a
//!   free-run that does not set `[cycle] sample_time_s`;
//! - `y` is the measurement as the observer saw it (with the scenario's noise), as in
//!   `GEMSTrace.log`;
//! - every value is written at full precision, in the shortest form that reads back to the
//!   same `f64` (`ryu`); non-finite values are `NaN`, `inf`, `-inf`;
//! - names are the optimizer model's, as in `GEMSTrace.log`. A name repeated within its
//!   group gets `#2`, `#3`, ... ([`columns`]), and a field that needs it is quoted as RFC 4180
//!   says (by the `csv` crate): names may hold commas, as FMI's `A[1,2]` does.
//!
//! `GEMSTrace.log` stays as it is, for GEMS compatibility; `trace.csv` is written by
//! `rt-runner run` only (`[output] trace_csv`, default on), never by `-r`.

use std::collections::HashSet;

use rt_core::plugin::Names;
use rt_core::ring::SlotView;

/// The column groups of `trace.csv` after `step,t_s`, with their prefixes.
pub const GROUPS: [&str; 4] = ["x", "y", "u", "p"];

/// The names of one group made unique: the second `a` becomes `a#2`, the third `a#3` (a
/// number that another name already has is passed over).
///
/// ```
/// let names = ["a", "b", "a", "a#2", "a"].map(String::from);
/// assert_eq!(rt_runner::logs::trace_csv::unique(&names), ["a", "b", "a#3", "a#2", "a#4"]);
/// ```
pub fn unique(names: &[String]) -> Vec<String> {
    let given: HashSet<&str> = names.iter().map(String::as_str).collect();
    let mut used: HashSet<String> = HashSet::new();
    names
        .iter()
        .map(|n| {
            if used.insert(n.clone()) {
                return n.clone();
            }
            let mut k = 2;
            loop {
                let c = format!("{n}#{k}");
                if !given.contains(c.as_str()) && used.insert(c.clone()) {
                    return c;
                }
                k += 1;
            }
        })
        .collect()
}

/// The value columns of `trace.csv` (after `step` and `t_s`): `x.<name>`, `y.<name>`,
/// `u.<name>`, `p.<name>`, names made unique within their group by [`unique`]. These are
/// also the names by which `[kpi]` signals can be given.
pub fn columns(names: &Names) -> Vec<String> {
    [
        &names.states,
        &names.outputs,
        &names.inputs,
        &names.parameters,
    ]
    .iter()
    .zip(GROUPS)
    .flat_map(|(group, prefix)| {
        unique(group)
            .into_iter()
            .map(move |n| format!("{prefix}.{n}"))
    })
    .collect()
}

/// The header row of `trace.csv`, quoted where RFC 4180 needs it.
pub fn header(names: &Names) -> Vec<u8> {
    let mut row = vec!["step".to_string(), "t_s".to_string()];
    row.extend(columns(names));
    crate::logs::csvfmt::line(row).into_bytes()
}

/// The simulated time of `step`: `step * sample_time_s`, computed as `step / rate` when the
/// rate `1 / sample_time_s` is a whole number, so that step 3 of a 20 ms sample time is
/// `0.06` (not `0.06000000000000001`).
///
/// ```
/// assert_eq!(rt_runner::logs::trace_csv::step_time_s(3, 0.02), 0.06);
/// assert_eq!(rt_runner::logs::trace_csv::step_time_s(4, 0.3), 4.0 * 0.3);
/// ```
pub fn step_time_s(step: u64, sample_time_s: f64) -> f64 {
    let rate = 1.0 / sample_time_s;
    let whole = rate.round();
    if whole >= 1.0 && (rate - whole).abs() <= 1e-9 * whole {
        step as f64 / whole
    } else {
        step as f64 * sample_time_s
    }
}

/// Appends one value: the shortest round-trip form, or `NaN`, `inf`, `-inf`.
pub(crate) fn push_value(buf: &mut Vec<u8>, v: f64, r: &mut ryu::Buffer) {
    rt_columnar::push_value(buf, v, r);
}

/// Appends one row: `step,t_s,x...,y...,u...,p...`. Numbers never need quoting, so the row
/// is formatted in place (no allocation beyond the buffer's growth).
pub fn format_row(buf: &mut Vec<u8>, step: u64, sample_time_s: Option<f64>, v: &SlotView<'_>) {
    let mut r = ryu::Buffer::new();
    buf.extend_from_slice(itoa::Buffer::new().format(step).as_bytes());
    buf.push(b',');
    if let Some(dt) = sample_time_s {
        push_value(buf, step_time_s(step, dt), &mut r);
    }
    for &x in v.x.iter().chain(v.y).chain(v.u).chain(v.p) {
        buf.push(b',');
        push_value(buf, x, &mut r);
    }
    buf.push(b'\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Names {
        let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
        Names {
            states: s(&["pos", "A[1,2]", "pos"]),
            outputs: s(&["pos"]),
            inputs: s(&["say \"hi\""]),
            parameters: s(&[]),
            ..Names::default()
        }
    }

    #[test]
    fn header_dedups_within_a_group_and_quotes_as_rfc_4180_says() {
        let h = String::from_utf8(header(&names())).unwrap();
        assert_eq!(
            h,
            "step,t_s,x.pos,\"x.A[1,2]\",x.pos#2,y.pos,\"u.say \"\"hi\"\"\"\n"
        );
    }

    #[test]
    fn pythons_csv_module_reads_the_quoted_header_back_to_the_names() {
        use std::io::Write as _;
        use std::process::{Command, Stdio};
        let mut child = Command::new("python3")
            .args([
                "-c",
                "import csv, json, sys; print(json.dumps(next(csv.reader(sys.stdin))))",
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("python3 runs");
        let mut stdin = child.stdin.take().expect("stdin");
        stdin.write_all(&header(&names())).unwrap();
        drop(stdin);
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success());
        let fields: Vec<String> = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            fields,
            [
                "step",
                "t_s",
                "x.pos",
                "x.A[1,2]",
                "x.pos#2",
                "y.pos",
                "u.say \"hi\""
            ]
        );
    }

    #[test]
    fn rows_are_shortest_round_trip() {
        let x = [-1.2e-6, 0.1 + 0.2];
        let y = [f64::NAN];
        let u = [f64::INFINITY, -0.0];
        let v = SlotView {
            x: &x,
            y: &y,
            u: &u,
            p: &[],
            x_true: &[],
            p_true: &[],
            details_u: &[],
            details_y: &[],
            details_x: &[],
        };
        let mut buf = Vec::new();
        format_row(&mut buf, 3, Some(0.02), &v);
        format_row(&mut buf, 4, None, &v);
        assert_eq!(
            String::from_utf8(buf).unwrap(),
            "3,0.06,-1.2e-6,0.30000000000000004,NaN,inf,-0.0\n4,,-1.2e-6,0.30000000000000004,NaN,inf,-0.0\n"
        );
        for s in ["-1.2e-6", "0.30000000000000004"] {
            assert!(s.parse::<f64>().is_ok());
        }
    }

    #[test]
    fn step_times_are_exact_for_whole_rates() {
        for k in 0..10_000u64 {
            let t = step_time_s(k, 0.02);
            assert_eq!(t, (k as f64) / 50.0);
            assert!(ryu::Buffer::new().format(t).len() <= 8, "{t}");
        }
        assert_eq!(step_time_s(7, 0.3), 7.0 * 0.3);
    }
}
