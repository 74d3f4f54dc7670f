//! Scenario events: a parameter vector handed to a plugin's setter at a given step, on the
//! RT thread, between two cycles.
//!
//! The table is built at setup from full vectors (the interfaces have no getters, so the
//! caller knows every value), sorted by step, and owned by the RT thread through
//! [`crate::cycle::CycleScratch`]. Applying the events of a step walks a cursor through the
//! table: no allocation, no lock, no I/O. The setter calls are timed apart from the step
//! calls (`CycleRecord::event_ns`), and a setter that fails stops the run like a failing
//! step ([`crate::cycle::StopReason::Event`]).

use std::os::raw::c_int;

use crate::guard::{self, Arg, Guarded, InputShadow};
use crate::os;
use crate::plugin::CallError;
use crate::plugin::{Observer, Optimizer};
use crate::ring::{flags, CycleRecord, PluginFn};
use crate::status::{Status, StopReason};
use crate::supervisor::Parts;

pub use crate::setter::Setter;

/// The plugin a slower rate calls.
#[derive(Debug)]
pub enum SlowPlugin<'a> {
    /// `makeOptStep`.
    Optimizer(&'a mut Optimizer),
    /// `makeObsStep`.
    Observer(&'a mut Observer),
}

/// `p_flag` of the model setters, for guard-zone messages.
const FLAGS: Arg = Arg::new("p_flag", "np");

/// One event: at the start of cycle `step`, hand `values` (and `flags`) to the setter.
#[derive(Debug, Clone)]
pub struct Event {
    /// The cycle before which it is applied.
    pub step: u64,
    /// The setter.
    pub setter: Setter,
    /// Its place in the run's sorted table (kept when a slower rate takes its plugin's
    /// events into a table of its own).
    pub index: u32,
    values: Guarded,
    flags: Guarded<c_int>,
}

impl Event {
    /// An event with the full vector `values` and, for the model setters, the `p_flag`
    /// vector `flags` (1 free, 0 fixed; ignored for intrinsic parameters).
    pub fn new(step: u64, setter: Setter, values: &[f64], flags: &[i32]) -> Self {
        Event {
            step,
            setter,
            index: 0,
            values: Guarded::from_slice(values),
            flags: Guarded::from_slice(if setter.is_model() { flags } else { &[] }),
        }
    }

    /// The full vector handed to the setter.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The `p_flag` vector handed to a model setter (empty for the others).
    ///
    /// # Real-time
    /// A borrow; no allocation, lock or I/O.
    pub fn flags(&self) -> &[c_int] {
        &self.flags
    }
}

/// The sorted event table of a run and the cursor of the next event due.
#[derive(Debug, Clone)]
pub struct Events {
    table: Vec<Event>,
    next: usize,
    /// A copy of the const vector of a setter call, compared after it.
    shadow: InputShadow,
}

impl Default for Events {
    fn default() -> Self {
        Events::new(Vec::new())
    }
}

impl Events {
    /// The table of `events`, sorted by step; events of one step keep their given order.
    pub fn new(mut events: Vec<Event>) -> Self {
        events.sort_by_key(|e| e.step);
        for (i, e) in events.iter_mut().enumerate() {
            e.index = i as u32;
        }
        let longest = events.iter().map(|e| e.values.len()).max().unwrap_or(0);
        Events {
            shadow: InputShadow::new(longest),
            table: events,
            next: 0,
        }
    }

    /// The events in the order they are applied.
    pub fn table(&self) -> &[Event] {
        &self.table
    }

    /// Whether the table is empty.
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// Moves the events aimed at `role` (`optimizer`, `observer`) into a table of their own,
    /// for a slower rate that applies them on its plugin's thread before its calls. Call at
    /// setup, before any event is applied. Both tables keep their events in order.
    pub fn split_off(&mut self, role: &str) -> Events {
        let (theirs, ours): (Vec<Event>, Vec<Event>) = std::mem::take(&mut self.table)
            .into_iter()
            .partition(|e| e.setter.role() == role);
        let longest = |t: &[Event]| t.iter().map(|e| e.values.len()).max().unwrap_or(0);
        self.shadow = InputShadow::new(longest(&ours));
        self.table = ours;
        Events {
            shadow: InputShadow::new(longest(&theirs)),
            table: theirs,
            next: 0,
        }
    }

    /// Events applied so far.
    pub fn applied(&self) -> usize {
        self.next
    }

    /// Applies every event due at `rec.step` (and any earlier one not yet applied), in table
    /// order, starting at `t_ns`, to the plugins of `sup`. Each setter call is published as in
    /// flight, timed, and its guard zones and const vector are checked. Adds the time spent to
    /// `rec.event_ns`, sets `rec.event_first`, `rec.event_count` and [`flags::EVENT`], and
    /// returns the time the last call ended (`t_ns` when none was due).
    ///
    /// # Real-time
    /// One setter call per due event and one vDSO `clock_gettime` after each; a slice copy
    /// and a comparison per call, and one atomic store of the count applied; nothing when no
    /// event is due (one comparison). No allocation, lock or I/O of its own.
    #[inline]
    pub fn apply_due(
        &mut self,
        sup: &mut Parts<'_>,
        rec: &mut CycleRecord,
        t_ns: u64,
        status: &Status,
    ) -> Result<u64, StopReason> {
        let (t, applied) = self.apply(rec.step, t_ns, status, |setter, values, flags| {
            match (
                setter,
                sup.optimizer.as_deref_mut(),
                sup.observer.as_deref_mut(),
            ) {
                (Setter::OptimizerParameters, Some(o), _) => o.set_parameter(values),
                (Setter::ObserverParameters, _, Some(o)) => o.set_parameter(values),
                (Setter::OptimizerModel, Some(o), _) => o.set_model_parameter(values, flags),
                (Setter::ObserverModel, _, Some(o)) => o.set_model_parameter(values, flags),
                // A slower rate's events are in its own table (Events::split_off).
                _ => Ok(-1),
            }
        })?;
        if let Some((first, count)) = applied {
            rec.flags |= flags::EVENT;
            rec.event_first = first;
            rec.event_count = count;
            rec.event_ns += t - t_ns;
            status
                .events_applied
                .store(self.next as u64, std::sync::atomic::Ordering::Relaxed);
        }
        Ok(t)
    }

    /// Applies the events due at `step` to a slower rate's plugin, on its thread, before its
    /// call of that tick. Returns the time the last setter call ended, and the first applied
    /// event's place in this table with the count applied.
    ///
    /// # Real-time
    /// As [`Events::apply_due`].
    #[inline]
    pub fn apply_due_to(
        &mut self,
        plugin: &mut SlowPlugin<'_>,
        step: u64,
        t_ns: u64,
        status: &Status,
    ) -> Result<(u64, Option<(u32, u16)>), StopReason> {
        self.apply(step, t_ns, status, |setter, values, flags| {
            match (setter, &mut *plugin) {
                (Setter::OptimizerParameters, SlowPlugin::Optimizer(o)) => o.set_parameter(values),
                (Setter::ObserverParameters, SlowPlugin::Observer(o)) => o.set_parameter(values),
                (Setter::OptimizerModel, SlowPlugin::Optimizer(o)) => {
                    o.set_model_parameter(values, flags)
                }
                (Setter::ObserverModel, SlowPlugin::Observer(o)) => {
                    o.set_model_parameter(values, flags)
                }
                _ => Ok(-1),
            }
        })
    }

    /// The loop of [`Events::apply_due`]: the events due at `step` through `set`. Returns the
    /// end of the last call, and the first applied event's place in this table with the
    /// count applied.
    ///
    /// # Real-time
    /// As [`Events::apply_due`].
    #[inline]
    fn apply(
        &mut self,
        step: u64,
        t_ns: u64,
        status: &Status,
        mut set: impl FnMut(Setter, &Guarded, &Guarded<c_int>) -> Result<c_int, CallError>,
    ) -> Result<(u64, Option<(u32, u16)>), StopReason> {
        let mut t = t_ns;
        let first = self.next;
        while let Some(e) = self.table.get(self.next).filter(|e| e.step <= step) {
            let function = PluginFn::Setter(e.setter);
            self.shadow.save(&[&e.values]);
            status.enter(function, step, t);
            let r = set(e.setter, &e.values, &e.flags);
            let end = os::monotonic_ns();
            status.leave();
            t = end;
            let overwrite = |violation| StopReason::Overwrite {
                function,
                step,
                violation,
            };
            guard::check(e.setter.arg(), &e.values).map_err(overwrite)?;
            guard::check(FLAGS, &e.flags).map_err(overwrite)?;
            self.shadow
                .compare(&[e.setter.arg()], &[&e.values])
                .map_err(overwrite)?;
            let index = e.index;
            self.next += 1;
            // An absent setter is refused at setup; should one slip through, it fails here.
            let code = r.unwrap_or(-1);
            if code != 0 {
                return Err(StopReason::Event {
                    setter: e.setter,
                    step,
                    index,
                    code,
                });
            }
        }
        // The first one's place in this table: the logger's rows of the table are in its order.
        let applied = (self.next > first).then(|| {
            (
                first as u32,
                (self.next - first).min(u16::MAX as usize) as u16,
            )
        });
        Ok((t, applied))
    }
}
