//! `[[events]]`: parameter changes before the calls of a step.

use std::collections::BTreeMap;

use rt_core::events::Setter;
use serde::Deserialize;
use toml::Spanned;

use super::cycle::RunLength;
use super::error::{ConfigError, Ctx};
use super::params::NamedValue;

/// One `[[events]]` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEvent {
    step: Option<Spanned<i64>>,
    t_s: Option<Spanned<f64>>,
    #[serde(default)]
    optimizer: RawEventEstimator,
    #[serde(default)]
    observer: RawEventEstimator,
}

/// `optimizer` or `observer` of an event: what the run file's section of the same name sets
/// through a setter.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEventEstimator {
    parameters: Option<BTreeMap<String, Spanned<f64>>>,
    model: Option<RawEventModel>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEventModel {
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<f64>>,
    free: Option<Vec<Spanned<String>>>,
}

/// One setter call of an `[[events]]` table: the names it changes, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct EventChange {
    /// The vector it sets.
    pub setter: Setter,
    /// The values by name (or index), over the vector the run file and the earlier events
    /// set.
    pub values: Vec<NamedValue>,
    /// For the model setters: `free = [...]`, replacing the flags so far; `None` keeps them.
    pub free: Option<Vec<NamedValue>>,
}

/// One `[[events]]` table: parameter changes before the calls of a step.
#[derive(Debug, Clone, PartialEq)]
pub struct EventSpec {
    /// Its place among the `[[events]]` tables of the file, from 0.
    pub index: usize,
    /// The line of the table, for messages.
    pub line: usize,
    /// The step before whose calls it applies (`t_s` rounded to a step of `sample_time_s`).
    pub step: u64,
    /// The setter calls, in the order optimizer parameters, observer parameters, optimizer
    /// model, observer model.
    pub changes: Vec<EventChange>,
}

/// `[[events]]`: each table at a `step` or at `t_s` (which needs the sample time), before
/// the end of the run when its `length` is known, setting at least one vector. Names are
/// resolved, and the run file's vectors checked complete, at setup.
pub(super) fn events(
    cx: &Ctx<'_>,
    raw: &[Spanned<RawEvent>],
    sample_time_s: Option<f64>,
    length: Option<RunLength>,
) -> Result<Vec<EventSpec>, ConfigError> {
    let mut out = Vec::new();
    for (index, table) in raw.iter().enumerate() {
        let e = table.get_ref();
        let key = |k: &str| format!("events[{index}]{k}");
        // The step, and what the run file wrote for it: `step N`, or `t_s = T` of a sample time.
        let (step, at, written) = match (&e.step, &e.t_s) {
            (Some(s), None) => {
                let n = cx.non_negative(s, &key(".step"))?;
                (n, s.span(), format!("step {n} is"))
            }
            (None, Some(t)) => {
                let v = *t.get_ref();
                if !(v >= 0.0 && v.is_finite()) {
                    return cx.err(
                        t.span(),
                        &key(".t_s"),
                        format!("must be a finite time >= 0 in seconds, got {v}"),
                    );
                }
                let Some(dt) = sample_time_s else {
                    return cx.err(
                        t.span(),
                        &key(".t_s"),
                        "needs [cycle] sample_time_s (a free-run without it has no time); give step instead",
                    );
                };
                let written = format!("t_s = {} falls", cx.text[t.span()].trim());
                ((v / dt).round() as u64, t.span(), written)
            }
            (Some(s), Some(_)) => return cx.err(s.span(), &key(""), "give step or t_s, not both"),
            (None, None) => return cx.err(table.span(), &key(""), "give step or t_s"),
        };
        if let Some(len) = length.filter(|len| step >= len.steps) {
            let of = match (&e.t_s, sample_time_s) {
                (Some(_), Some(dt)) => format!(" of {dt} s"),
                _ => String::new(),
            };
            return cx.err(
                at,
                &key(if e.t_s.is_some() { ".t_s" } else { ".step" }),
                format!(
                    "{written} after the end of the run ({}, 0 to {}): the event would never apply",
                    len.describe(&of),
                    len.steps - 1
                ),
            );
        }
        let mut changes = Vec::new();
        for (est, params, model) in [
            (
                &e.optimizer,
                Setter::OptimizerParameters,
                Setter::OptimizerModel,
            ),
            (
                &e.observer,
                Setter::ObserverParameters,
                Setter::ObserverModel,
            ),
        ] {
            // A table given empty calls the setter with the vector so far.
            if let Some(p) = &est.parameters {
                changes.push(EventChange {
                    setter: params,
                    values: cx.named(p),
                    free: None,
                });
            }
            if let Some(m) = &est.model {
                changes.push(EventChange {
                    setter: model,
                    values: cx.named(&m.parameters),
                    free: m.free.as_deref().map(|f| cx.free(f)),
                });
            }
        }
        if changes.is_empty() {
            return cx.err(
                table.span(),
                &key(""),
                "sets nothing: give optimizer.parameters, observer.parameters, optimizer.model or observer.model",
            );
        }
        changes.sort_by_key(|c| c.setter.code());
        out.push(EventSpec {
            index,
            line: cx.line(table.span()),
            step,
            changes,
        });
    }
    Ok(out)
}
