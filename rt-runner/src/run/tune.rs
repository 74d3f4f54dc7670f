//! `[tune]`: the parameters a host may change while the run runs, through the control
//! socket's `set` ([`crate::run::control`]).
//!
//! ```toml
//! [tune]
//! allow = ["optimizer.parameters.q_cart_pos", "optimizer.parameters.setpoint_cart_pos"]
//! limits = { "optimizer.parameters.q_cart_pos" = [1.0, 500.0] }
//! ```
//!
//! Names are the `[[events]]` keys with the parameter's name: `optimizer.parameters.NAME`,
//! `observer.parameters.NAME`, `optimizer.model.parameters.NAME`,
//! `observer.model.parameters.NAME`. Without `[tune]` nothing is tunable. A change goes the
//! way a scenario event goes: the RT thread applies it between cycles into the setter's full
//! vector ([`rt_core::host_changes`]), so the run file must set that vector completely, as
//! for an event; `events.csv` gets its row with `source` = `host`.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::{json, Map, Value};
use toml::Spanned;

use rt_core::events::Setter;
use rt_core::host_changes::{HostChanges, HostQueue, PushError, SlotState};
use rt_core::ring::Call;
use rt_core::supervisor::Supervisor;

use crate::config::{self, NamedValue, RunConfig};
use crate::logs::events_csv::{HostRow, HostRows};
use crate::shell::exit::{Exit, ExitCode};

/// Changes in flight at once (the control socket sends one at a time).
const SLOTS: usize = 4;

/// A refused change: its code (409, 422, 503) and its one line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    /// The HTTP-like status.
    pub code: u16,
    /// What was refused and why.
    pub error: String,
}

fn refused(code: u16, error: String) -> Refused {
    Refused { code, error }
}

#[derive(Debug, Deserialize)]
struct RawTop {
    tune: Option<Spanned<RawTune>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTune {
    #[serde(default)]
    allow: Vec<Spanned<String>>,
    #[serde(default)]
    limits: BTreeMap<Spanned<String>, Spanned<Vec<f64>>>,
}

/// One allowed name of the run file.
#[derive(Debug, Clone, PartialEq)]
pub struct Allowed {
    /// The full name, `optimizer.parameters.q_cart_pos`.
    pub name: String,
    /// The setter.
    pub setter: Setter,
    /// The parameter's name within the vector.
    pub parameter: String,
    /// Its line in the run file.
    pub line: usize,
    /// `[min, max]`, if limited.
    pub limits: Option<(f64, f64)>,
}

/// `[tune]` as the run file gives it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TuneSpec {
    /// The allowed names, in file order.
    pub allow: Vec<Allowed>,
}

fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// The setter and the parameter of a tunable name.
fn split_name(name: &str) -> Option<(Setter, &str)> {
    Setter::ALL.into_iter().find_map(|s| {
        name.strip_prefix(s.key())
            .and_then(|r| r.strip_prefix('.'))
            .filter(|p| !p.is_empty())
            .map(|p| (s, p))
    })
}

/// Parses `[tune]` from the run file's text (the other sections are the config's).
pub fn parse(path: &Path, text: &str) -> Result<TuneSpec, Exit> {
    let bad = |line: usize, msg: String| {
        Exit::new(
            ExitCode::Config,
            format!("{}:{line}: {msg}", path.display()),
        )
    };
    let raw: RawTop = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(0, |s| line_of(text, s.start));
        bad(line, format!("tune: {}", e.message().replace('\n', " ")))
    })?;
    let Some(raw) = raw.tune else {
        return Ok(TuneSpec::default());
    };
    let raw = raw.into_inner();
    let mut allow: Vec<Allowed> = Vec::new();
    for a in &raw.allow {
        let line = line_of(text, a.span().start);
        let name = a.get_ref();
        let Some((setter, parameter)) = split_name(name) else {
            return Err(bad(
                line,
                format!("tune.allow: {name:?} is not a parameter name (optimizer.parameters.NAME, observer.parameters.NAME, optimizer.model.parameters.NAME, observer.model.parameters.NAME)"),
            ));
        };
        if allow.iter().any(|x| x.name == *name) {
            return Err(bad(line, format!("tune.allow: {name:?} is named twice")));
        }
        allow.push(Allowed {
            name: name.clone(),
            setter,
            parameter: parameter.to_string(),
            line,
            limits: None,
        });
    }
    for (k, v) in &raw.limits {
        let line = line_of(text, k.span().start);
        let name = k.get_ref();
        let Some(a) = allow.iter_mut().find(|a| a.name == *name) else {
            return Err(bad(line, format!("tune.limits.{name}: not in tune.allow")));
        };
        match v.get_ref().as_slice() {
            &[lo, hi] if lo.is_finite() && hi.is_finite() && lo <= hi => {
                a.limits = Some((lo, hi));
            }
            other => {
                return Err(bad(
                    line,
                    format!(
                        "tune.limits.{name}: must be [min, max], finite, min <= max; got {other:?}"
                    ),
                ))
            }
        }
    }
    Ok(TuneSpec { allow })
}

/// Reads `[tune]` from the run file.
pub fn load(cfg: &RunConfig) -> Result<TuneSpec, Exit> {
    let text = std::fs::read_to_string(&cfg.path).map_err(|e| {
        Exit::new(
            ExitCode::Config,
            format!("cannot read run file {}: {e}", cfg.path.display()),
        )
    })?;
    parse(&cfg.path, &text)
}

/// A run file whose `[record] capture` fires on `host_change` must have a `[tune] allow`:
/// without it no host can change anything. The error names the trigger's line.
pub fn check_capture(cfg: &RunConfig, spec: &TuneSpec) -> Result<(), Exit> {
    let on = cfg
        .record
        .as_ref()
        .and_then(|r| r.capture.as_ref())
        .map_or(&[][..], |c| &c.on[..]);
    match on
        .iter()
        .enumerate()
        .find(|(_, (t, _))| *t == config::Trigger::HostChange)
    {
        Some((i, (_, line))) if spec.allow.is_empty() => Err(Exit::new(
            ExitCode::Config,
            format!(
                "{}:{line}: record.capture.on[{i}]: host_change: the run file has no [tune] allow, so no host can change anything",
                cfg.path.display()
            ),
        )),
        _ => Ok(()),
    }
}

/// A tunable name, resolved against the plugins.
#[derive(Debug)]
struct Tunable {
    allowed: Allowed,
    index: u32,
    /// The value now (bits of an `f64`): the run file's, then the host's.
    value: AtomicU64,
}

/// A validated change, ready for the RT thread.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// `(place in the tunables, value)`, in the plugin's order within each setter.
    values: Vec<(usize, f64)>,
}

#[derive(Debug)]
struct Inner {
    tunables: Vec<Tunable>,
    queue: Arc<HostQueue>,
    rows: Arc<[Mutex<Vec<HostRow>>]>,
    /// One `set` at a time.
    producer: Mutex<()>,
}

/// The control socket's end of the run's tunable parameters.
#[derive(Debug, Default)]
pub struct TuneHandle {
    inner: Option<Inner>,
}

/// What a run with tunable parameters hands to each of its threads.
#[derive(Debug)]
pub struct Prepared {
    /// The control socket's end.
    pub handle: TuneHandle,
    /// The RT thread's end.
    pub rt: HostChanges,
    /// The logger's end, for `events.csv`.
    pub rows: HostRows,
}

/// The names, the run file's values and the `p_flag` vector of `setter`'s vector.
fn vector(
    sup: &Supervisor,
    cfg: &RunConfig,
    setter: Setter,
) -> (&'static str, Vec<String>, Vec<NamedValue>, Vec<NamedValue>) {
    let n = &sup.names;
    let (o, b) = (&cfg.optimizer, &cfg.observer);
    match setter {
        Setter::OptimizerParameters => (
            "opt_p",
            n.optimizer_parameters.clone(),
            o.parameters.clone(),
            Vec::new(),
        ),
        Setter::ObserverParameters => (
            "obs_p",
            n.observer_parameters.clone(),
            b.parameters.clone(),
            Vec::new(),
        ),
        Setter::OptimizerModel => (
            "p",
            n.parameters.clone(),
            o.model.values.clone(),
            o.model.free.clone(),
        ),
        Setter::ObserverModel => (
            "p",
            n.parameters.clone(),
            b.model.values.clone(),
            b.model.free.clone(),
        ),
    }
}

/// Resolves `spec` against the plugins of `sup`: every name must exist, its setter be
/// exported and run at the base rate, and the run file must set its whole vector. `None`
/// when nothing is tunable.
pub fn prepare(
    spec: &TuneSpec,
    sup: &Supervisor,
    cfg: &RunConfig,
) -> Result<Option<Prepared>, Exit> {
    if spec.allow.is_empty() {
        return Ok(None);
    }
    let file = cfg.path.display();
    let mut tunables = Vec::new();
    let mut vectors: Vec<(Setter, Vec<f64>, Vec<i32>)> = Vec::new();
    for a in &spec.allow {
        let at = |msg: String| {
            Exit::new(
                ExitCode::Config,
                format!("{file}:{}: tune.allow: {}: {msg}", a.line, a.name),
            )
        };
        let setter = a.setter;
        let (has, lib) = match setter.role() {
            "optimizer" => (
                sup.optimizer.api().has(setter.function()),
                &sup.libraries.paths.optimizer,
            ),
            _ => (
                sup.observer.api().has(setter.function()),
                &sup.libraries.paths.observer,
            ),
        };
        if !has {
            return Err(at(format!(
                "the {} library {} does not export {}",
                setter.role(),
                lib.display(),
                setter.function()
            )));
        }
        let call = if setter.role() == "optimizer" {
            Call::Opt
        } else {
            Call::Obs
        };
        if cfg.rates.divisor(call) != 1 {
            return Err(at(format!(
                "the {} runs at a slower rate ([rates]); its parameters are not tunable",
                setter.role()
            )));
        }
        let (prefix, names, given, free) = vector(sup, cfg, setter);
        let probe = [NamedValue {
            key: a.parameter.clone(),
            value: 0.0,
            line: a.line,
        }];
        let index = config::resolve_named(&cfg.path, setter.key(), &probe, &names, prefix)
            .ok()
            .and_then(|v| v.iter().position(Option::is_some))
            .ok_or_else(|| {
                at(format!(
                    "the {} has no such parameter (known: {})",
                    setter.role(),
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ))
            })?;
        if !vectors.iter().any(|(s, _, _)| *s == setter) {
            let resolve = |key: &str, v: &[NamedValue]| {
                config::resolve_named(&cfg.path, key, v, &names, prefix)
                    .map_err(|e| Exit::new(ExitCode::Config, e.0))
            };
            let mut values = resolve(setter.key(), &given)?;
            // A plugin that exports its defaults (`get*ParameterDefaults`) fills the rest.
            super::defaults::fill(&mut values, super::defaults::of(sup, setter)?.as_deref());
            let missing = config::unset(&values, &names);
            if !missing.is_empty() {
                return Err(at(format!(
                    "the run file's {} does not set {}: a change hands {} the whole vector, the interfaces have no getter, and the plugin exports no defaults",
                    setter.key(),
                    missing.join(", "),
                    setter.function()
                )));
            }
            let free_key = format!("{}.free", setter.key().trim_end_matches(".parameters"));
            let flags = resolve(&free_key, &free)?
                .iter()
                .map(|f| i32::from(f.is_some()))
                .collect();
            vectors.push((
                setter,
                values.into_iter().map(|v| v.unwrap_or(0.0)).collect(),
                flags,
            ));
        }
        let (_, values, _) = vectors
            .iter()
            .find(|(s, _, _)| *s == setter)
            .expect("pushed above");
        tunables.push(Tunable {
            allowed: a.clone(),
            index: index as u32,
            value: AtomicU64::new(values[index].to_bits()),
        });
    }
    let queue = HostQueue::new(SLOTS, tunables.len());
    let rows: Arc<[Mutex<Vec<HostRow>>]> =
        (0..queue.slots()).map(|_| Mutex::new(Vec::new())).collect();
    let borrowed: Vec<(Setter, &[f64], &[i32])> = vectors
        .iter()
        .map(|(s, v, f)| (*s, v.as_slice(), f.as_slice()))
        .collect();
    Ok(Some(Prepared {
        rt: HostChanges::new(queue.clone(), &borrowed),
        rows: HostRows::new(queue.clone(), rows.clone(), cfg.sample_time_s),
        handle: TuneHandle {
            inner: Some(Inner {
                tunables,
                queue,
                rows,
                producer: Mutex::new(()),
            }),
        },
    }))
}

impl TuneHandle {
    /// Nothing tunable.
    pub fn none() -> Self {
        TuneHandle { inner: None }
    }

    /// `status`'s `tunable`: each name with its value and limits (`null` without).
    pub fn describe(&self) -> Map<String, Value> {
        let mut m = Map::new();
        for t in self.inner.iter().flat_map(|i| &i.tunables) {
            let (min, max) = t.allowed.limits.unzip();
            m.insert(
                t.allowed.name.clone(),
                json!({
                    "value": f64::from_bits(t.value.load(Ordering::Relaxed)),
                    "min": min,
                    "max": max,
                }),
            );
        }
        m
    }

    /// Checks a change: every name allowed, every value finite and within its limits.
    pub fn validate(&self, changes: &[(String, f64)]) -> Result<Change, Refused> {
        let mut values = Vec::new();
        for (name, x) in changes {
            let Some(inner) = &self.inner else {
                return Err(refused(
                    422,
                    format!("{name}: not tunable: the run file has no [tune] allow"),
                ));
            };
            let Some(i) = inner.tunables.iter().position(|t| t.allowed.name == *name) else {
                return Err(refused(
                    422,
                    format!("{name}: not tunable: not in the run file's [tune] allow"),
                ));
            };
            if !x.is_finite() {
                return Err(refused(422, format!("{name}: {x} is not a finite number")));
            }
            if let Some((lo, hi)) = inner.tunables[i].allowed.limits {
                if *x < lo || *x > hi {
                    return Err(refused(
                        422,
                        format!("{name}: {x} is outside its limits [{lo}, {hi}]"),
                    ));
                }
            }
            values.push((i, *x));
        }
        if let Some(inner) = &self.inner {
            let key = |&(i, _): &(usize, f64)| {
                let t = &inner.tunables[i];
                (t.allowed.setter.code(), t.index)
            };
            values.sort_by_key(key);
        }
        Ok(Change { values })
    }

    /// Hands `change` to the RT thread and waits until it is applied and its rows logged;
    /// returns its step. Gives up after `timeout`, or when `ended` says the run is over and
    /// the change was never applied.
    pub fn apply(
        &self,
        change: Change,
        timeout: Duration,
        ended: impl Fn() -> bool,
    ) -> Result<u64, Refused> {
        let Some(inner) = &self.inner else {
            return Err(refused(422, "nothing is tunable".into()));
        };
        let _one = inner
            .producer
            .lock()
            .map_err(|_| refused(503, "a change failed before".into()))?;
        let q = &inner.queue;
        let id = q.next_id();
        // The rows, by setter: the logger writes them once the RT thread applied the slot.
        let mut rows: Vec<HostRow> = Vec::new();
        for &(i, x) in &change.values {
            let t = &inner.tunables[i];
            let target = t.allowed.setter.key();
            match rows.last_mut().filter(|r| r.target == target) {
                Some(r) => {
                    r.names.push(t.allowed.parameter.clone());
                    r.values.push(x);
                }
                None => rows.push(HostRow {
                    target,
                    names: vec![t.allowed.parameter.clone()],
                    values: vec![x],
                }),
            }
        }
        if q.state(id) != SlotState::Free {
            return Err(refused(
                503,
                "an earlier change is still waiting for the RT thread".into(),
            ));
        }
        if let Ok(mut r) = inner.rows[id % inner.rows.len()].lock() {
            *r = rows;
        }
        let entries: Vec<(Setter, u32, f64)> = change
            .values
            .iter()
            .map(|&(i, x)| {
                let t = &inner.tunables[i];
                (t.allowed.setter, t.index, x)
            })
            .collect();
        match q.push(&entries) {
            Ok(_) => {}
            Err(PushError::Full) => {
                return Err(refused(
                    503,
                    "an earlier change is still waiting for the RT thread".into(),
                ))
            }
            Err(PushError::TooWide(n)) => {
                return Err(refused(422, format!("{n} names in one change")))
            }
        }
        let start = Instant::now();
        loop {
            match q.state(id) {
                SlotState::Logged => {
                    let step = q.step(id);
                    for &(i, x) in &change.values {
                        inner.tunables[i]
                            .value
                            .store(x.to_bits(), Ordering::Relaxed);
                    }
                    q.release(id);
                    return Ok(step);
                }
                SlotState::Failed => {
                    let (step, code) = (q.step(id), q.code(id));
                    q.release(id);
                    return Err(refused(
                        422,
                        format!("the plugin's setter returned {code} for the change before step {step}; the run stops"),
                    ));
                }
                SlotState::Filled if ended() => {
                    // The RT thread is gone: the slot can be taken back.
                    q.release(id);
                    return Err(refused(
                        409,
                        "the run ended before the change was applied".into(),
                    ));
                }
                _ if start.elapsed() > timeout => {
                    return Err(refused(
                        503,
                        format!("not applied within {} s", timeout.as_secs()),
                    ));
                }
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_live_crane_run_file_parses_with_its_two_tunable_names() {
        let path = Path::new("config/crane-live.toml");
        let text = include_str!("../../../config/crane-live.toml");
        let cfg = config::parse(path, text, &config::Overrides::default()).unwrap();
        assert_eq!((cfg.period_ns, cfg.sample_time_s), (1_000_000, Some(0.02)));
        assert_eq!(cfg.duration_ns, Some(600_000_000_000));
        let spec = parse(path, text).unwrap();
        let names: Vec<&str> = spec.allow.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "optimizer.parameters.q_cart_pos",
                "optimizer.parameters.setpoint_cart_pos"
            ]
        );
        assert_eq!(spec.allow[0].limits, Some((1.0, 500.0)));
    }

    #[test]
    fn tune_parses_names_limits_and_names_the_line_of_a_bad_one() {
        let p = Path::new("r.toml");
        let text = "[cycle]\nsteps = 1\n[tune]\nallow = [\"optimizer.parameters.q\", \"observer.model.parameters.m\"]\nlimits = { \"optimizer.parameters.q\" = [1.0, 5.0] }\n";
        let spec = parse(p, text).unwrap();
        assert_eq!(spec.allow.len(), 2);
        assert_eq!(spec.allow[0].setter, Setter::OptimizerParameters);
        assert_eq!(spec.allow[0].parameter, "q");
        assert_eq!(spec.allow[0].limits, Some((1.0, 5.0)));
        assert_eq!(spec.allow[1].setter, Setter::ObserverModel);
        assert_eq!((spec.allow[1].line, spec.allow[1].limits), (4, None));
        assert_eq!(parse(p, "[cycle]\n").unwrap(), TuneSpec::default());
        let err = |t: &str| parse(p, t).unwrap_err().message;
        assert_eq!(
            err("[tune]\nallow = [\"optimizer.q\"]\n"),
            "r.toml:2: tune.allow: \"optimizer.q\" is not a parameter name (optimizer.parameters.NAME, observer.parameters.NAME, optimizer.model.parameters.NAME, observer.model.parameters.NAME)"
        );
        assert_eq!(
            err("[tune]\nallow = []\nlimits = { \"optimizer.parameters.q\" = [1.0, 5.0] }\n"),
            "r.toml:3: tune.limits.optimizer.parameters.q: not in tune.allow"
        );
        assert!(err("[tune]\nallow = [\"optimizer.parameters.q\"]\nlimits = { \"optimizer.parameters.q\" = [5.0, 1.0] }\n")
            .starts_with("r.toml:3: tune.limits.optimizer.parameters.q: must be [min, max]"));
        assert!(err("[tune]\nallowed = []\n").starts_with("r.toml:2: tune: unknown field"));
    }
}
