//! The clone rule (specification 5.3, 5.4): steps on a context and on its clone, with the
//! same inputs, give bit-identical outputs.

use std::ffi::c_int;
use std::sync::Arc;

use rt_core::plugin::{CallError, Context};

use super::estimator::{est, free_clone, sym, Estimator, Inputs, StepOutcome};
use super::verdict::Verdict::{Fail, Pass, Skip};
use super::verdict::{pass, In, Out, Verdict};
use super::worker::Worker;

/// 14 clone, then the clone rule (specification 5.3/5.4) on the clone.
pub(super) fn test_clone_and_rule<E: Estimator>(
    w: &mut Worker,
    e: &mut E,
    api: &Arc<E::Api>,
    step: &StepOutcome,
    ctx: &Result<(), String>,
    has: &dyn Fn(&str) -> bool,
) {
    let clone = sym::<E>(est::CLONE);
    let mut cloned: Option<Context> = None;
    w.run(clone, has(clone), ctx.clone(), |_, ()| {
        match e.clone_context() {
            Ok(c) => {
                let null = c.handle().is_null();
                cloned = Some(c);
                if null {
                    Pass("a NULL context".into())
                } else {
                    pass()
                }
            }
            Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
        }
    });
    let rule_label = format!("clone rule, {clone}():");
    let (step_fn, details) = (sym::<E>(est::STEP), sym::<E>(est::DETAILS));
    let free_ctx = sym::<E>(est::FREE_CONTEXT);
    w.rule(&rule_label, |w| {
        let Some(b) = cloned.take() else {
            return Skip(if has(clone) {
                format!("{clone} failed or was not called")
            } else {
                format!("{clone} is absent")
            });
        };
        match (step.ok, &step.sizes, &step.base) {
            (true, Ok(n), Some(base)) => {
                clone_rule(w, e, b, n, base, api, step_fn, details, free_ctx)
            }
            _ => {
                let why = if has(step_fn) {
                    format!("{step_fn} failed or was not called")
                } else {
                    format!("{step_fn} is absent")
                };
                free_clone(w, e, b, free_ctx);
                Skip(why)
            }
        }
    });
}

/// One step of the clone rule: the code, the output's bits, and the details' code and bits
/// (the actual horizon last).
type StepRecord = (c_int, Vec<u64>, Option<(c_int, Vec<u64>)>);

/// Specification 5.3/5.4: a context A is copied to B; a sequence of steps on A, then the same
/// sequence on B, must give the same return values and bit-identical outputs.
#[allow(clippy::too_many_arguments)]
fn clone_rule<E: Estimator>(
    w: &mut Worker,
    e: &mut E,
    b: Context,
    n: &[usize],
    base: &Inputs,
    api: &Arc<E::Api>,
    step: &'static str,
    details: &'static str,
    free_ctx: &'static str,
) -> Verdict {
    const STEPS: usize = 4;
    if !b.handle().is_null() && b.handle() == e.context() {
        // Never freed: it is the current context.
        return Fail(format!(
            "the clone is the source context itself ({:p})",
            b.handle()
        ));
    }
    let with_details = E::has(api, details);
    let (nx, nu, ny) = (n[0], n[1], n[2]);
    let run = |w: &mut Worker, e: &mut E| -> Vec<StepRecord> {
        (0..STEPS)
            .map(|k| {
                let inp = base.nth(k);
                let (x, u, y) = (In::new(&inp.x), In::new(&inp.u), In::new(&inp.y));
                let mut o = Out::new(E::out_len(nx, nu));
                w.call(step);
                let rc = e.step(&x.v, &u.v, &y.v, o.all());
                let d = with_details.then(|| {
                    let (mut x, mut u, mut y) = (Out::new(nx), Out::new(nu), Out::new(ny));
                    w.call(details);
                    let (rc, act) = e.details(1, u.all(), y.all(), x.all()).unwrap_or((-1, 0));
                    let mut bits: Vec<u64> = [u.values(), y.values(), x.values()]
                        .concat()
                        .iter()
                        .map(|v| v.to_bits())
                        .collect();
                    bits.push(act as u64);
                    (rc, bits)
                });
                (rc, o.values().iter().map(|v| v.to_bits()).collect(), d)
            })
            .collect()
    };
    let on_a = run(w, e);
    let a = e.swap_context(b);
    let on_b = run(w, e);
    let b = e.swap_context(a);
    free_clone(w, e, b, free_ctx);
    for (k, (ra, rb)) in on_a.iter().zip(&on_b).enumerate() {
        if ra.0 != rb.0 {
            return Fail(format!(
                "step {k}: {step} returned {} on the original, {} on the clone",
                ra.0, rb.0
            ));
        }
        if let Some(i) = (0..ra.1.len()).find(|&i| ra.1[i] != rb.1[i]) {
            return Fail(format!(
                "step {k}: {}[{i}] = {:?} on the original, {:?} on the clone",
                E::OUT.name,
                f64::from_bits(ra.1[i]),
                f64::from_bits(rb.1[i])
            ));
        }
        if ra.2 != rb.2 {
            return Fail(format!(
                "step {k}: {details} differs between the original and the clone"
            ));
        }
    }
    Pass(format!(
        "{STEPS} steps{} on a context and on its clone: identical",
        if with_details {
            format!(" and {details}")
        } else {
            String::new()
        }
    ))
}
