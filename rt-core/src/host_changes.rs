//! Host changes: parameter values a host sends while the run runs, applied by the RT thread
//! between two cycles, the way a scenario event ([`crate::events`]) is applied.
//!
//! A [`HostQueue`] of a few preallocated slots goes from one producer (the thread that
//! serves the host; callers serialize their pushes) to the RT thread, which polls it once
//! per cycle, after the scenario events due ([`HostChanges::apply_due`]). A slot holds up
//! to `width` `(setter, index, value)` entries, all applied before the same step; the RT
//! thread writes them into the setter's full, preallocated vector (the run file's values
//! with the scenario events so far and every earlier host change), calls each setter
//! touched once, and marks the slot applied with its step, or failed with the setter's
//! code. The logger then reads the applied slots in order to write their `events.csv`
//! rows, and the producer takes the step back and frees the slot.
//!
//! A host's value stays until a later scenario event sets the same name: each scenario
//! event still hands its setter the vector with the host's values for the names it does not
//! set (the setter is called once more, right after the event, with that vector).
//!
//! Every value crosses as the bits of an `f64` in an atomic: no lock, no allocation, no
//! `unsafe` on either side.

use std::os::raw::c_int;
use std::sync::atomic::{AtomicI32, AtomicU32, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::Arc;

use crate::events::Events;
use crate::guard::{self, Arg, Guarded, InputShadow};
use crate::os;
use crate::ring::{flags, CycleRecord, PluginFn};
use crate::setter::Setter;
use crate::status::{Status, StopReason};
use crate::supervisor::Parts;

/// The event index of [`StopReason::Event`] when a host change's setter failed.
pub use crate::status::HOST_CHANGE;

/// Where a slot is in its round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum SlotState {
    /// Free for the producer.
    Free = 0,
    /// Filled, waiting for the RT thread.
    Filled = 1,
    /// Applied before [`HostQueue::step`]; its rows are not logged yet.
    Applied = 2,
    /// Applied and logged.
    Logged = 3,
    /// A setter returned non-zero ([`HostQueue::code`]): the run stops.
    Failed = 4,
}

impl SlotState {
    fn from_u8(v: u8) -> SlotState {
        match v {
            1 => SlotState::Filled,
            2 => SlotState::Applied,
            3 => SlotState::Logged,
            4 => SlotState::Failed,
            _ => SlotState::Free,
        }
    }
}

/// Why a change could not be queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushError {
    /// Every slot is in use.
    Full,
    /// More entries than a slot holds (the count given).
    TooWide(usize),
}

#[derive(Debug)]
struct Slot {
    state: AtomicU8,
    len: AtomicUsize,
    setter: Box<[AtomicU8]>,
    index: Box<[AtomicU32]>,
    value: Box<[AtomicU64]>,
    step: AtomicU64,
    code: AtomicI32,
}

/// The slots from the producer to the RT thread, shared by the producer, the RT thread
/// ([`HostChanges`]) and the logger.
#[derive(Debug)]
pub struct HostQueue {
    slots: Box<[Slot]>,
    /// The next slot the producer fills.
    head: AtomicUsize,
    /// The next slot the RT thread takes.
    tail: AtomicUsize,
}

impl HostQueue {
    /// `slots` slots of `width` entries each, allocated here once.
    pub fn new(slots: usize, width: usize) -> Arc<HostQueue> {
        let slot = || Slot {
            state: AtomicU8::new(SlotState::Free as u8),
            len: AtomicUsize::new(0),
            setter: (0..width).map(|_| AtomicU8::new(0)).collect(),
            index: (0..width).map(|_| AtomicU32::new(0)).collect(),
            value: (0..width).map(|_| AtomicU64::new(0)).collect(),
            step: AtomicU64::new(0),
            code: AtomicI32::new(0),
        };
        Arc::new(HostQueue {
            slots: (0..slots.max(1)).map(|_| slot()).collect(),
            head: AtomicUsize::new(0),
            tail: AtomicUsize::new(0),
        })
    }

    /// # Real-time
    /// Arithmetic and an index; no allocation, lock or I/O.
    fn slot(&self, id: usize) -> &Slot {
        &self.slots[id % self.slots.len()]
    }

    /// Queues one change, `(setter, index in its vector, value)` entries applied together;
    /// returns the slot's id. One producer at a time.
    pub fn push(&self, entries: &[(Setter, u32, f64)]) -> Result<usize, PushError> {
        let id = self.head.load(Ordering::Relaxed);
        let slot = self.slot(id);
        if entries.len() > slot.value.len() {
            return Err(PushError::TooWide(entries.len()));
        }
        if self.state(id) != SlotState::Free {
            return Err(PushError::Full);
        }
        for (k, &(setter, index, value)) in entries.iter().enumerate() {
            slot.setter[k].store(setter.code(), Ordering::Relaxed);
            slot.index[k].store(index, Ordering::Relaxed);
            slot.value[k].store(value.to_bits(), Ordering::Relaxed);
        }
        slot.len.store(entries.len(), Ordering::Relaxed);
        slot.state.store(SlotState::Filled as u8, Ordering::Release);
        self.head.store(id.wrapping_add(1), Ordering::Relaxed);
        Ok(id)
    }

    /// The id the next [`HostQueue::push`] will return.
    pub fn next_id(&self) -> usize {
        self.head.load(Ordering::Relaxed)
    }

    /// How many slots there are.
    pub fn slots(&self) -> usize {
        self.slots.len()
    }

    /// Where slot `id` is.
    ///
    /// # Real-time
    /// One atomic load; no allocation, lock or I/O.
    pub fn state(&self, id: usize) -> SlotState {
        SlotState::from_u8(self.slot(id).state.load(Ordering::Acquire))
    }

    /// The step before which slot `id` was applied (once [`SlotState::Applied`] or later).
    pub fn step(&self, id: usize) -> u64 {
        self.slot(id).step.load(Ordering::Relaxed)
    }

    /// The code of the setter that failed (with [`SlotState::Failed`]).
    pub fn code(&self, id: usize) -> i32 {
        self.slot(id).code.load(Ordering::Relaxed)
    }

    /// The logger: marks slot `id`'s rows written.
    pub fn mark_logged(&self, id: usize) {
        let _ = self.slot(id).state.compare_exchange(
            SlotState::Applied as u8,
            SlotState::Logged as u8,
            Ordering::AcqRel,
            Ordering::Relaxed,
        );
    }

    /// The producer: frees slot `id` once it has its answer.
    pub fn release(&self, id: usize) {
        self.slot(id)
            .state
            .store(SlotState::Free as u8, Ordering::Release);
    }

    /// How many changes the RT thread has taken so far: the slots before this id are
    /// applied or failed.
    pub fn taken(&self) -> usize {
        self.tail.load(Ordering::Acquire)
    }
}

/// One tunable vector on the RT thread.
#[derive(Debug)]
struct Vector {
    setter: Setter,
    /// What the setter is handed: the scenario's values with the host's on top.
    current: Guarded,
    flags: Guarded<c_int>,
    /// The values as the run file and the scenario events so far define them.
    scenario: Box<[f64]>,
    /// The names whose value is the host's.
    host: Box<[bool]>,
    dirty: bool,
}

impl Vector {
    /// A scenario event handed its setter `values`: the scenario's vector follows it, and
    /// the names it sets are no longer the host's; the others keep the host's values, and
    /// the setter is to be called again with them when there are any.
    ///
    /// # Real-time
    /// A pass over the vector; no allocation, lock or I/O.
    #[inline]
    fn follow_event(&mut self, values: &[f64], flags: &[c_int]) {
        let mut kept = false;
        for (i, &x) in values.iter().enumerate().take(self.scenario.len()) {
            if x.to_bits() != self.scenario[i].to_bits() {
                // The event sets this name: its value wins over the host's.
                self.host[i] = false;
            }
            self.scenario[i] = x;
            if self.host[i] {
                kept = true;
            } else {
                self.current[i] = x;
            }
        }
        if self.setter.is_model() && flags.len() == self.flags.len() {
            self.flags.copy_from_slice(flags);
        }
        self.dirty |= kept;
    }

    /// The host sets the name at `index` to `value`.
    ///
    /// # Real-time
    /// Three stores; no allocation, lock or I/O.
    #[inline]
    fn set_by_host(&mut self, index: usize, value: f64) {
        if index < self.current.len() {
            self.current[index] = value;
            self.host[index] = true;
            self.dirty = true;
        }
    }
}

/// The RT thread's end: the full vectors of the tunable setters and the queue.
#[derive(Debug)]
pub struct HostChanges {
    queue: Arc<HostQueue>,
    vectors: [Option<Vector>; 4],
    shadow: InputShadow,
}

impl HostChanges {
    /// The RT end of `queue`, for the setters in `vectors`, each with its full vector as the
    /// run file sets it and, for the model setters, its `p_flag` vector.
    pub fn new(queue: Arc<HostQueue>, vectors: &[(Setter, &[f64], &[i32])]) -> HostChanges {
        let mut out: [Option<Vector>; 4] = Default::default();
        let mut longest = 0;
        for &(setter, values, flags) in vectors {
            longest = longest.max(values.len());
            out[usize::from(setter.code())] = Some(Vector {
                setter,
                current: Guarded::from_slice(values),
                flags: Guarded::from_slice(if setter.is_model() { flags } else { &[] }),
                scenario: values.into(),
                host: vec![false; values.len()].into(),
                dirty: false,
            });
        }
        HostChanges {
            queue,
            vectors: out,
            shadow: InputShadow::new(longest),
        }
    }

    /// The values a tunable setter is handed now (for tests and the report).
    pub fn values(&self, setter: Setter) -> Option<&[f64]> {
        self.vectors[usize::from(setter.code())]
            .as_ref()
            .map(|v| &v.current[..])
    }

    /// After the scenario events of this cycle (`rec`, `events`): keeps the host's values
    /// in the vectors those events set, then applies the change the host queued, if any.
    /// Each setter touched is called once, timed into `rec.event_ns`, published as in flight,
    /// and its guard zones and const vector are checked. Returns the time the last call
    /// ended (`t_ns` when none was due).
    ///
    /// # Real-time
    /// One atomic load when no change is queued and no event was applied. Otherwise slice
    /// writes into the preallocated vectors, one setter call and one vDSO `clock_gettime`
    /// per setter touched, and a few atomic stores. No allocation, lock or I/O.
    #[inline]
    pub fn apply_due(
        &mut self,
        sup: &mut Parts<'_>,
        events: &Events,
        rec: &mut CycleRecord,
        t_ns: u64,
        status: &Status,
    ) -> Result<u64, StopReason> {
        if rec.flags & flags::EVENT != 0 {
            let first = rec.event_first as usize;
            let applied = events
                .table()
                .get(first..first + usize::from(rec.event_count))
                .unwrap_or(&[]);
            for e in applied {
                if let Some(v) = self.vectors[usize::from(e.setter.code())].as_mut() {
                    v.follow_event(e.values(), e.flags());
                }
            }
        }
        let id = self.queue.tail.load(Ordering::Relaxed);
        let queued = self.queue.state(id) == SlotState::Filled;
        if queued {
            let slot = self.queue.slot(id);
            let len = slot.len.load(Ordering::Relaxed).min(slot.value.len());
            for k in 0..len {
                let code = slot.setter[k].load(Ordering::Relaxed);
                let index = slot.index[k].load(Ordering::Relaxed) as usize;
                let value = f64::from_bits(slot.value[k].load(Ordering::Relaxed));
                if let Some(v) = self
                    .vectors
                    .get_mut(usize::from(code))
                    .and_then(Option::as_mut)
                {
                    v.set_by_host(index, value);
                }
            }
        }
        let mut t = t_ns;
        let mut result = Ok(());
        for v in self.vectors.iter_mut().flatten() {
            if !v.dirty || result.is_err() {
                continue;
            }
            v.dirty = false;
            let function = PluginFn::Setter(v.setter);
            let arg = if v.setter.is_model() {
                Arg::new("p", "np")
            } else {
                Arg::new("optp", "n_optp")
            };
            self.shadow.save(&[&v.current]);
            status.enter(function, rec.step, t);
            let r = match (
                v.setter,
                sup.optimizer.as_deref_mut(),
                sup.observer.as_deref_mut(),
            ) {
                (Setter::OptimizerParameters, Some(o), _) => o.set_parameter(&v.current),
                (Setter::ObserverParameters, _, Some(o)) => o.set_parameter(&v.current),
                (Setter::OptimizerModel, Some(o), _) => o.set_model_parameter(&v.current, &v.flags),
                (Setter::ObserverModel, _, Some(o)) => o.set_model_parameter(&v.current, &v.flags),
                // A plugin on a slower rate's thread is not tunable (refused at setup).
                _ => Ok(-1),
            };
            let end = os::monotonic_ns();
            status.leave();
            t = end;
            let overwrite = |violation| StopReason::Overwrite {
                function,
                step: rec.step,
                violation,
            };
            let checked = guard::check(arg, &v.current)
                .and_then(|()| guard::check(Arg::new("p_flag", "np"), &v.flags))
                .and_then(|()| self.shadow.compare(&[arg], &[&v.current]))
                .map_err(overwrite);
            result = checked.and_then(|()| match r.unwrap_or(-1) {
                0 => Ok(()),
                code => Err(StopReason::Event {
                    setter: v.setter,
                    step: rec.step,
                    index: HOST_CHANGE,
                    code,
                }),
            });
        }
        rec.event_ns += t - t_ns;
        if queued {
            let slot = self.queue.slot(id);
            slot.step.store(rec.step, Ordering::Relaxed);
            let state = match result {
                Ok(()) => SlotState::Applied,
                Err(StopReason::Event { code, .. }) => {
                    slot.code.store(code, Ordering::Relaxed);
                    SlotState::Failed
                }
                Err(_) => {
                    slot.code.store(-1, Ordering::Relaxed);
                    SlotState::Failed
                }
            };
            slot.state.store(state as u8, Ordering::Release);
            self.queue.tail.store(id.wrapping_add(1), Ordering::Release);
        }
        result.map(|()| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hosts_value_stays_until_an_event_sets_the_same_name() {
        let q = HostQueue::new(1, 1);
        let mut h = HostChanges::new(q, &[(Setter::OptimizerParameters, &[1.0, 2.0, 3.0], &[])]);
        let v = h.vectors[0].as_mut().unwrap();
        v.set_by_host(1, 20.0);
        assert_eq!((&v.current[..], v.dirty), (&[1.0, 20.0, 3.0][..], true));
        v.dirty = false;
        // An event on the vector that sets only the first name keeps the host's second.
        v.follow_event(&[5.0, 2.0, 3.0], &[]);
        assert_eq!((&v.current[..], v.dirty), (&[5.0, 20.0, 3.0][..], true));
        v.dirty = false;
        // One that sets the host's name wins, and then nothing is the host's.
        v.follow_event(&[5.0, 7.0, 3.0], &[]);
        assert_eq!((&v.current[..], v.dirty), (&[5.0, 7.0, 3.0][..], false));
        v.follow_event(&[6.0, 7.0, 3.0], &[]);
        assert_eq!((&v.current[..], v.dirty), (&[6.0, 7.0, 3.0][..], false));
        assert_eq!(
            h.values(Setter::OptimizerParameters),
            Some(&[6.0, 7.0, 3.0][..])
        );
        assert_eq!(h.values(Setter::ObserverParameters), None);
    }

    #[test]
    fn slots_go_round_and_refuse_what_they_cannot_hold() {
        let q = HostQueue::new(2, 2);
        let a = q.push(&[(Setter::OptimizerParameters, 1, 2.5)]).unwrap();
        let b = q.push(&[(Setter::ObserverParameters, 0, 1.0)]).unwrap();
        assert_eq!(
            q.push(&[(Setter::OptimizerParameters, 0, 1.0)]),
            Err(PushError::Full)
        );
        assert_eq!(
            q.push(&[(Setter::OptimizerParameters, 0, 1.0); 3]),
            Err(PushError::TooWide(3))
        );
        assert_eq!(
            (q.state(a), q.state(b)),
            (SlotState::Filled, SlotState::Filled)
        );
        // What the RT thread does, by hand.
        q.slot(a).step.store(7, Ordering::Relaxed);
        q.slot(a)
            .state
            .store(SlotState::Applied as u8, Ordering::Release);
        q.mark_logged(a);
        assert_eq!((q.state(a), q.step(a)), (SlotState::Logged, 7));
        q.release(a);
        assert!(q.push(&[(Setter::OptimizerParameters, 0, 1.0)]).is_ok());
    }
}
