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

use crate::cycle::{Status, StopReason};
use crate::guard::{self, Arg, Guarded, InputShadow};
use crate::os;
use crate::ring::{flags, CycleRecord, PluginFn};
use crate::supervisor::Supervisor;

/// The parameter vector an event sets, named as the run file's keys name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Setter {
    /// `optimizer.parameters`: `setOptParameter`.
    OptimizerParameters,
    /// `observer.parameters`: `setObsParameter`.
    ObserverParameters,
    /// `optimizer.model.parameters` (and `free`): `setOptModelParameter`.
    OptimizerModel,
    /// `observer.model.parameters` (and `free`): `setObsModelParameter`.
    ObserverModel,
}

impl Setter {
    /// All setters, in [`Setter::code`] order.
    pub const ALL: [Setter; 4] = [
        Setter::OptimizerParameters,
        Setter::ObserverParameters,
        Setter::OptimizerModel,
        Setter::ObserverModel,
    ];

    /// The run-file key: `optimizer.parameters`, `observer.model.parameters`, ...
    pub fn key(self) -> &'static str {
        match self {
            Setter::OptimizerParameters => "optimizer.parameters",
            Setter::ObserverParameters => "observer.parameters",
            Setter::OptimizerModel => "optimizer.model.parameters",
            Setter::ObserverModel => "observer.model.parameters",
        }
    }

    /// The C function.
    pub fn function(self) -> &'static str {
        match self {
            Setter::OptimizerParameters => "setOptParameter",
            Setter::ObserverParameters => "setObsParameter",
            Setter::OptimizerModel => "setOptModelParameter",
            Setter::ObserverModel => "setObsModelParameter",
        }
    }

    /// The plugin role that implements it.
    pub fn role(self) -> &'static str {
        match self {
            Setter::OptimizerParameters | Setter::OptimizerModel => "optimizer",
            Setter::ObserverParameters | Setter::ObserverModel => "observer",
        }
    }

    /// Whether it sets model parameters (with `p_flag`).
    pub fn is_model(self) -> bool {
        matches!(self, Setter::OptimizerModel | Setter::ObserverModel)
    }

    /// 0..=3, the index into [`Setter::ALL`].
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The values argument, for guard-zone messages.
    fn arg(self) -> Arg {
        if self.is_model() {
            Arg::new("p", "np")
        } else {
            Arg::new("optp", "n_optp")
        }
    }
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
            values: Guarded::from_slice(values),
            flags: Guarded::from_slice(if setter.is_model() { flags } else { &[] }),
        }
    }

    /// The full vector handed to the setter.
    pub fn values(&self) -> &[f64] {
        &self.values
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

    /// Events applied so far.
    pub fn applied(&self) -> usize {
        self.next
    }

    /// Applies every event due at `rec.step` (and any earlier one not yet applied), in table
    /// order, starting at `t_ns`. Each setter call is published as in flight, timed, and its
    /// guard zones and const vector are checked. Adds the time spent to `rec.event_ns`, sets
    /// `rec.event_first`, `rec.event_count` and [`flags::EVENT`], and returns the time the
    /// last call ended (`t_ns` when none was due).
    ///
    /// # Real-time
    /// One setter call per due event and one vDSO `clock_gettime` after each; a slice copy
    /// and a comparison per call; nothing when no event is due (one comparison). No
    /// allocation, lock or I/O of its own.
    #[inline]
    pub fn apply_due(
        &mut self,
        sup: &mut Supervisor,
        rec: &mut CycleRecord,
        t_ns: u64,
        status: &Status,
    ) -> Result<u64, StopReason> {
        let mut t = t_ns;
        let first = self.next;
        while let Some(e) = self.table.get(self.next).filter(|e| e.step <= rec.step) {
            let function = PluginFn::Setter(e.setter);
            let step = rec.step;
            self.shadow.save(&[&e.values]);
            status.enter(function, step, t);
            let r = match e.setter {
                Setter::OptimizerParameters => sup.optimizer.set_parameter(&e.values),
                Setter::ObserverParameters => sup.observer.set_parameter(&e.values),
                Setter::OptimizerModel => sup.optimizer.set_model_parameter(&e.values, &e.flags),
                Setter::ObserverModel => sup.observer.set_model_parameter(&e.values, &e.flags),
            };
            let end = os::monotonic_ns();
            status.leave();
            rec.event_ns += end - t;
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
            let index = self.next as u32;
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
        if self.next > first {
            rec.flags |= flags::EVENT;
            rec.event_first = first as u32;
            rec.event_count = (self.next - first).min(u16::MAX as usize) as u16;
        }
        Ok(t)
    }
}
