//! The `[kpi]` section resolved against a run's plugins: which `trace.csv` column each
//! tracked signal and each bounded input is, and the number each reference stands for.
//!
//! The run file says what a run should achieve:
//!
//! ```toml
//! [[kpi.track]]
//! signal = "cart_pos"                       # a state, output or input name, or a trace.csv column
//! reference = "optimizer.setpoint_cart_pos" # a number, or an optimizer parameter the run file sets
//! band = 0.01                               # optional: |signal - reference| <= band
//! [kpi]
//! input_bounds = { u_cart = [-1.0, 1.0] }   # an input's [lower, upper]
//! ```
//!
//! [`resolve`] checks it at setup, before the first step, and gives a [`KpiSection`], which
//! `report.json` keeps as `kpi_spec` (so `rt-runner report` and later tools need no run
//! file). The plots draw it; the control KPIs (`report.json`'s `kpi`) are computed from it,
//! `trace.csv` and `truth.csv` by [`control_kpis`], after the run.

use std::path::Path;

use rt_core::plugin::Names;

use crate::config::{ConfigError, Kpi, Reference};
use crate::logs::trace::ParamLine;
use crate::logs::trace_csv::{self, GROUPS};

/// A tracked signal and an input's bounds, resolved: `rt_offline::kpi`'s types, which the
/// KPIs are computed from. They are plain data; the code of `rt_offline` runs only after the
/// run ([`control_kpis`]), never on the RT path.
pub use rt_offline::kpi::{Bound as InputBounds, KpiSection, Track as TrackedSignal};

/// The `trace.csv` column that `signal` names among the groups `groups` (indices into
/// [`GROUPS`]): the column itself (`x.cart_pos`), or a name found in exactly one group.
fn column_of(signal: &str, names: &Names, groups: &[usize]) -> Result<String, String> {
    let all = [
        &names.states,
        &names.outputs,
        &names.inputs,
        &names.parameters,
    ];
    let mut found = Vec::new();
    let mut known = Vec::new();
    for &g in groups {
        for n in trace_csv::unique(all[g]) {
            let column = format!("{}.{n}", GROUPS[g]);
            if column == signal {
                return Ok(column);
            }
            if n == signal {
                found.push(column.clone());
            }
            known.push(column);
        }
    }
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(format!(
            "no such name (known: {})",
            if known.is_empty() {
                "none".into()
            } else {
                known.join(", ")
            }
        )),
        _ => Err(format!(
            "'{signal}' is ambiguous, give the column: {}",
            found.join(" or ")
        )),
    }
}

/// Resolves `[kpi]` against the optimizer model's names and the optimizer parameters the
/// run file sets, with the changes scenario events make to them (`(step, name, value)` in
/// step order). Errors name the run file, the line and the key.
pub fn resolve(
    file: &Path,
    kpi: &Kpi,
    names: &Names,
    optimizer_parameters: &[ParamLine],
    optimizer_changes: &[(u64, String, f64)],
) -> Result<KpiSection, ConfigError> {
    let err = |line: usize, key: String, msg: String| {
        ConfigError(format!("{}:{line}: {key}: {msg}", file.display()))
    };
    let mut out = KpiSection::default();
    for (i, t) in kpi.tracks.iter().enumerate() {
        let column = column_of(&t.signal, names, &[0, 1, 2])
            .map_err(|m| err(t.line, format!("kpi.track[{i}].signal"), m))?;
        let (reference, reference_from) = match &t.reference {
            Reference::Value(v) => (*v, None),
            Reference::OptimizerParameter(p) => {
                let key = format!("kpi.track[{i}].reference");
                let Some(line) = optimizer_parameters.iter().find(|l| l.name == *p) else {
                    let known: Vec<&str> = optimizer_parameters
                        .iter()
                        .map(|l| l.name.as_str())
                        .collect();
                    return Err(err(
                        t.line,
                        key,
                        format!(
                            "the optimizer has no parameter '{p}' (known: {})",
                            if known.is_empty() {
                                "none".into()
                            } else {
                                known.join(", ")
                            }
                        ),
                    ));
                };
                let Some(v) = line.value else {
                    return Err(err(
                        t.line,
                        key,
                        format!(
                            "optimizer.{p} is not set in [optimizer] parameters (the interfaces have no getter, so only a value the run file sets is known)"
                        ),
                    ));
                };
                (v, Some(format!("optimizer.{p}")))
            }
        };
        // A change is a new value: an event that sets the value in force changes nothing.
        let mut changes = Vec::new();
        if let Reference::OptimizerParameter(p) = &t.reference {
            let mut current = reference;
            for (step, _, v) in optimizer_changes.iter().filter(|(_, n, _)| n == p) {
                if v.to_bits() != current.to_bits() {
                    changes.push((*step, *v));
                    current = *v;
                }
            }
        }
        out.tracks.push(TrackedSignal {
            column,
            reference,
            reference_from,
            band: t.band,
            changes,
        });
    }
    for b in &kpi.input_bounds {
        let column = column_of(&b.input, names, &[2])
            .map_err(|m| err(b.line, format!("kpi.input_bounds.{}", b.input), m))?;
        out.input_bounds.push(InputBounds {
            column,
            lower: b.lower,
            upper: b.upper,
        });
    }
    Ok(out)
}

/// The control KPIs of a finished run folder from its `trace.csv` and `truth.csv`, with the
/// report's `kpi_spec` and `sample_time_s` (see `rt_offline::kpi` for the definitions).
/// Runs after the cycle, never on the RT thread.
pub fn control_kpis(
    dir: &Path,
    rep: &crate::report::Report,
) -> Result<rt_offline::kpi::Kpis, rt_offline::kpi::KpiError> {
    use rt_offline::kpi;
    let spec = kpi::Spec {
        tracks: rep.kpi_spec.tracks.clone(),
        bounds: rep.kpi_spec.input_bounds.clone(),
        sample_time_s: rep.sample_time_s,
        estimate_lag: kpi::estimate_lag(&rep.order),
    };
    Ok(kpi::compute(&kpi::read_run(dir)?, &spec))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{InputBound, Track};

    fn names() -> Names {
        let s = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
        Names {
            states: s(&["pos", "vel", "pos"]),
            outputs: s(&["pos_meas", "vel"]),
            inputs: s(&["force"]),
            parameters: s(&["mass"]),
            ..Names::default()
        }
    }

    fn track(signal: &str, reference: Reference) -> Track {
        Track {
            signal: signal.into(),
            reference,
            band: Some(0.1),
            line: 12,
        }
    }

    fn params() -> Vec<ParamLine> {
        vec![
            ParamLine {
                name: "setpoint".into(),
                value: Some(2.5),
            },
            ParamLine {
                name: "kd".into(),
                value: None,
            },
        ]
    }

    fn one(t: Track) -> Result<KpiSection, ConfigError> {
        let kpi = Kpi {
            tracks: vec![t],
            input_bounds: vec![],
        };
        resolve(Path::new("run.toml"), &kpi, &names(), &params(), &[])
    }

    #[test]
    fn signals_resolve_by_name_or_column() {
        let k = one(track("pos_meas", Reference::Value(1.0))).unwrap();
        assert_eq!(k.tracks[0].column, "y.pos_meas");
        let k = one(track("x.pos#2", Reference::Value(1.0))).unwrap();
        assert_eq!(k.tracks[0].column, "x.pos#2");
        let k = one(track(
            "force",
            Reference::OptimizerParameter("setpoint".into()),
        ))
        .unwrap();
        assert_eq!(k.tracks[0].column, "u.force");
        assert_eq!(k.tracks[0].reference, 2.5);
        assert_eq!(
            k.tracks[0].reference_from.as_deref(),
            Some("optimizer.setpoint")
        );
    }

    #[test]
    fn errors_name_the_key_and_the_line() {
        for (t, key, what) in [
            (
                track("nope", Reference::Value(0.0)),
                "kpi.track[0].signal",
                "known: x.pos",
            ),
            (
                track("vel", Reference::Value(0.0)),
                "kpi.track[0].signal",
                "x.vel or y.vel",
            ),
            (
                track("mass", Reference::Value(0.0)),
                "kpi.track[0].signal",
                "no such name",
            ),
            (
                track("pos_meas", Reference::OptimizerParameter("kd".into())),
                "kpi.track[0].reference",
                "not set in [optimizer] parameters",
            ),
            (
                track("pos_meas", Reference::OptimizerParameter("ki".into())),
                "kpi.track[0].reference",
                "no parameter 'ki' (known: setpoint, kd)",
            ),
        ] {
            let e = one(t).unwrap_err().0;
            assert!(e.starts_with(&format!("run.toml:12: {key}: ")), "{e}");
            assert!(e.contains(what), "{e}");
        }
        let kpi = Kpi {
            tracks: vec![],
            input_bounds: vec![InputBound {
                input: "pos".into(),
                lower: 0.0,
                upper: 1.0,
                line: 4,
            }],
        };
        let e = resolve(Path::new("run.toml"), &kpi, &names(), &params(), &[])
            .unwrap_err()
            .0;
        assert_eq!(
            e,
            "run.toml:4: kpi.input_bounds.pos: no such name (known: u.force)"
        );
    }
}
