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

use crate::logs::csvfmt;
use crate::logs::trace_csv::{push_value, step_time_s};

/// The header line.
pub const HEADER: &str = "step,t_s,target,names,values\n";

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
