//! `[[events]]` at setup: every event's names resolved against the plugins' names, over the
//! full vectors that the run file sets, into rt-core's sorted event table
//! ([`rt_core::events::Events`]), the rows of `events.csv`, and the reference changes of the
//! tracked KPIs.
//!
//! The interfaces have no getters, so the executive knows a vector only when the run file
//! gives every value of it, or the plugin exports its defaults ([`super::defaults`]): an
//! event on a vector the run file does not set completely is otherwise an error naming the
//! missing names. Each event hands the setter the whole vector: the run
//! file's values, with every earlier event on the same vector and then its own names
//! applied. For the model setters, `free = [...]` in an event replaces the flags so far.

use std::path::Path;

use rt_core::events::{Event, Events, Setter};
use rt_core::supervisor::Supervisor;

use crate::config::{self, NamedValue, RunConfig};
use crate::logs::events_csv;
use crate::shell::exit::{Exit, ExitCode};

/// What setup makes of the run file's `[[events]]`.
#[derive(Debug, Default)]
pub struct ScenarioEvents {
    /// rt-core's table, for the RT thread.
    pub table: Events,
    /// The `events.csv` row of each event of the table, in table order.
    pub rows: Vec<String>,
    /// Changes of optimizer parameters by name: `(step, name, value)`, in step order (for a
    /// `[[kpi.track]]` reference `"optimizer.<name>"`).
    pub optimizer_changes: Vec<(u64, String, f64)>,
}

/// One vector an event can set: its names and, once the run file's values are known to be
/// complete, its values and flags so far.
struct Vector<'a> {
    setter: Setter,
    names: &'a [String],
    prefix: &'static str,
    /// The values so far, or the names the run file leaves unset.
    values: Result<Vec<f64>, Vec<&'a str>>,
    flags: Vec<i32>,
}

impl<'a> Vector<'a> {
    /// The vector as the run file sets it.
    fn from_run_file(
        file: &Path,
        setter: Setter,
        names: &'a [String],
        set: (&[NamedValue], &[NamedValue]),
        defaults: Option<&[f64]>,
    ) -> Result<Self, Exit> {
        let prefix = match setter {
            Setter::OptimizerParameters => "opt_p",
            Setter::ObserverParameters => "obs_p",
            Setter::OptimizerModel | Setter::ObserverModel => "p",
        };
        let resolve = |key: &str, v: &[NamedValue]| {
            config::resolve_named(file, key, v, names, prefix)
                .map_err(|e| Exit::new(ExitCode::Config, e.0))
        };
        let mut given = resolve(setter.key(), set.0)?;
        super::defaults::fill(&mut given, defaults);
        let missing = config::unset(&given, names);
        let values = if missing.is_empty() {
            Ok(given.iter().map(|v| v.unwrap_or(0.0)).collect())
        } else {
            Err(missing)
        };
        let free_key = format!("{}.free", setter.key().trim_end_matches(".parameters"));
        let flags = resolve(&free_key, set.1)?
            .iter()
            .map(|f| i32::from(f.is_some()))
            .collect();
        Ok(Vector {
            setter,
            names,
            prefix,
            values,
            flags,
        })
    }
}

/// Builds the event table of `cfg` for the plugins of `sup`. Errors name the run file, the
/// event's line and key: an unknown name, a vector the run file does not set completely (with
/// the missing names), a setter the library does not export.
pub fn build(sup: &Supervisor, cfg: &RunConfig) -> Result<ScenarioEvents, Exit> {
    if cfg.events.is_empty() {
        return Ok(ScenarioEvents::default());
    }
    let file = &cfg.path;
    let n = &sup.names;
    let (opt, obs) = (&cfg.optimizer, &cfg.observer);
    let mut vectors = [
        Vector::from_run_file(
            file,
            Setter::OptimizerParameters,
            &n.optimizer_parameters,
            (&opt.parameters, &[]),
            super::defaults::of(sup, Setter::OptimizerParameters)?.as_deref(),
        )?,
        Vector::from_run_file(
            file,
            Setter::ObserverParameters,
            &n.observer_parameters,
            (&obs.parameters, &[]),
            super::defaults::of(sup, Setter::ObserverParameters)?.as_deref(),
        )?,
        Vector::from_run_file(
            file,
            Setter::OptimizerModel,
            &n.parameters,
            (&opt.model.values, &opt.model.free),
            super::defaults::of(sup, Setter::OptimizerModel)?.as_deref(),
        )?,
        Vector::from_run_file(
            file,
            Setter::ObserverModel,
            &n.parameters,
            (&obs.model.values, &obs.model.free),
            super::defaults::of(sup, Setter::ObserverModel)?.as_deref(),
        )?,
    ];
    // In the order they apply: by step, and in file order within a step.
    let mut specs: Vec<&config::EventSpec> = cfg.events.iter().collect();
    specs.sort_by_key(|e| e.step);
    let mut out = ScenarioEvents::default();
    let mut table = Vec::new();
    for spec in specs {
        for change in &spec.changes {
            let key = format!("events[{}].{}", spec.index, change.setter.key());
            let at = |msg: String| {
                Exit::new(
                    ExitCode::Config,
                    format!("{}:{}: {key}: {msg}", file.display(), spec.line),
                )
            };
            exported(sup, change.setter).map_err(at)?;
            let v = &mut vectors[usize::from(change.setter.code())];
            let values = match &mut v.values {
                Ok(values) => values,
                Err(missing) => {
                    return Err(at(format!(
                        "the run file's {} does not set {}: an event hands {} the whole vector, and the interfaces have no getter",
                        v.setter.key(),
                        missing.join(", "),
                        v.setter.function()
                    )))
                }
            };
            let resolve = |key: &str, given: &[NamedValue]| {
                config::resolve_named(file, key, given, v.names, v.prefix)
                    .map_err(|e| Exit::new(ExitCode::Config, e.0))
            };
            let new = resolve(&key, &change.values)?;
            let mut names = Vec::new();
            let mut changed = Vec::new();
            for (i, x) in new.iter().enumerate() {
                if let Some(x) = *x {
                    values[i] = x;
                    names.push(v.names[i].as_str());
                    changed.push(x);
                    if change.setter == Setter::OptimizerParameters {
                        out.optimizer_changes
                            .push((spec.step, v.names[i].clone(), x));
                    }
                }
            }
            if let Some(free) = &change.free {
                let free_key =
                    format!("events[{}].{}.model.free", spec.index, change.setter.role());
                v.flags = resolve(&free_key, free)?
                    .iter()
                    .map(|f| i32::from(f.is_some()))
                    .collect();
            }
            table.push(Event::new(spec.step, change.setter, values, &v.flags));
            out.rows.push(events_csv::row(
                spec.step,
                cfg.sample_time_s,
                change.setter.key(),
                &names,
                &changed,
            ));
        }
    }
    out.table = Events::new(table);
    Ok(out)
}

/// Whether the library of `setter` exports it.
fn exported(sup: &Supervisor, setter: Setter) -> Result<(), String> {
    let (has, path) = match setter {
        Setter::OptimizerParameters | Setter::OptimizerModel => (
            sup.optimizer.api().has(setter.function()),
            &sup.libraries.paths.optimizer,
        ),
        Setter::ObserverParameters | Setter::ObserverModel => (
            sup.observer.api().has(setter.function()),
            &sup.libraries.paths.observer,
        ),
    };
    if has {
        Ok(())
    } else {
        Err(format!(
            "the {} library {} does not export {}",
            setter.role(),
            path.display(),
            setter.function()
        ))
    }
}
