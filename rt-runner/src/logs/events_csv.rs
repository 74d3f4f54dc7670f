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
//!   calls on); `t_s` is `step * sample_time_s` as in `trace.csv` (empty without a sample time);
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
}
