//! The lock-free path from the RT thread to the logger thread.
//!
//! Two single-producer single-consumer queues (rtrb) form a loop:
//! - `filled` carries each cycle's [`CycleRecord`] (fixed size, `Copy`) together with the
//!   slot that holds the cycle's variable-length data (x, y, u, p and the true values),
//!   from the RT thread to the logger;
//! - `free` hands the emptied slots back.
//!
//! Slots are boxed slices allocated once, at setup, from the model counts, so moving a slot
//! through a queue moves ownership without copying and without `unsafe`. The RT thread never
//! allocates: when no free slot is left it either drops the record and counts it (periodic
//! mode) or waits for the logger (free-run mode, where nothing may be lost).
//!
//! Capacity: [`RING_CAPACITY`] - 1 = 4095 entries per queue. At 10 kHz
//! this absorbs 0.4 s of logger stall (a slow disk, page-cache writeback) before anything is
//! dropped; the records take 4095 × 144 bytes, the slots 4095 × their stride in doubles,
//! capped by [`SLAB_BYTES_MAX`] (fewer slots for very large models).
//!
//! A third, small queue carries the [`SlowRecord`]s of slower rates ([`crate::rates`]), each
//! sent before the cycle record it goes with; when it is full a slow record is dropped.
//!
//! The queues are wait-free per operation. The two hot queues are rtrb's: each end keeps
//! its own copy of the other end's index and reads the shared one only when its copy says
//! full (or empty), and the two indices live on cache lines of their own. A queue that loads
//! the other end's index on every operation, with both indices on one line (heapless's), moves
//! that line between the two CPUs twice per cycle: in a free run of trivial plugins those two
//! loads were 43 % of the RT thread's cycles. The slow-record queue is idle unless rates
//! are configured and stays a heapless queue of compile-time capacity.

use heapless::spsc::{Consumer, Producer, Queue};
use rtrb::{Consumer as RingConsumer, Producer as RingProducer, RingBuffer};

use crate::setter::Setter;

/// Each queue holds `RING_CAPACITY - 1` entries (the number kept from the earlier
/// heapless queues, whose const capacity N held N - 1).
pub const RING_CAPACITY: usize = 4096;

/// heapless's const capacity of the slow-record queue.
pub const SLOW_CAPACITY: usize = 256;

/// Upper bound for the memory of all slots together.
pub const SLAB_BYTES_MAX: usize = 256 << 20;

/// The four calls of the cycle that are timed, as indices into the record's arrays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Call {
    /// `makeObsStep`.
    Obs = 0,
    /// `makeOptStep`.
    Opt = 1,
    /// `makeSimStep`.
    Sim = 2,
}

impl Call {
    /// All calls, in index order.
    pub const ALL: [Call; 3] = [Call::Obs, Call::Opt, Call::Sim];

    /// The C function name.
    pub fn function(self) -> &'static str {
        match self {
            Call::Obs => "makeObsStep",
            Call::Opt => "makeOptStep",
            Call::Sim => "makeSimStep",
        }
    }

    /// The plugin role that implements the call.
    pub fn role(self) -> &'static str {
        match self {
            Call::Obs => "observer",
            Call::Opt => "optimizer",
            Call::Sim => "simulation",
        }
    }

    /// The inverse of `as u8`.
    pub fn from_index(i: u8) -> Option<Call> {
        match i {
            0 => Some(Call::Obs),
            1 => Some(Call::Opt),
            2 => Some(Call::Sim),
            _ => None,
        }
    }
}

/// A plugin function the RT thread calls: one of the three step calls or one of the optional
/// queries. The watchdog, the flight recorder and the stop reasons name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PluginFn {
    /// A step call.
    Step(Call),
    /// `getTrueStates` of the simulation.
    TrueStates,
    /// `getTrueParameters` of the simulation.
    TrueParameters,
    /// `getOptStepDetails` of the optimizer.
    OptStepDetails,
    /// `getObsStepDetails` of the observer.
    ObsStepDetails,
    /// A parameter setter called by a scenario event.
    Setter(Setter),
}

impl PluginFn {
    /// The C function name.
    pub fn function(self) -> &'static str {
        match self {
            PluginFn::Step(c) => c.function(),
            PluginFn::TrueStates => "getTrueStates",
            PluginFn::TrueParameters => "getTrueParameters",
            PluginFn::OptStepDetails => "getOptStepDetails",
            PluginFn::ObsStepDetails => "getObsStepDetails",
            PluginFn::Setter(s) => s.function(),
        }
    }

    /// The plugin role that implements it.
    pub fn role(self) -> &'static str {
        match self {
            PluginFn::Step(c) => c.role(),
            PluginFn::TrueStates | PluginFn::TrueParameters => "simulation",
            PluginFn::OptStepDetails => "optimizer",
            PluginFn::ObsStepDetails => "observer",
            PluginFn::Setter(s) => s.role(),
        }
    }

    /// A non-zero code for an atomic (the inverse of [`PluginFn::from_code`]).
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn code(self) -> u8 {
        match self {
            PluginFn::Step(c) => 1 + c as u8,
            PluginFn::TrueStates => 4,
            PluginFn::TrueParameters => 5,
            PluginFn::OptStepDetails => 6,
            PluginFn::ObsStepDetails => 7,
            PluginFn::Setter(s) => 8 + s.code(),
        }
    }

    /// The function of a [`PluginFn::code`]; `None` for 0 and unknown codes.
    pub fn from_code(code: u8) -> Option<PluginFn> {
        match code {
            1..=3 => Call::from_index(code - 1).map(PluginFn::Step),
            4 => Some(PluginFn::TrueStates),
            5 => Some(PluginFn::TrueParameters),
            6 => Some(PluginFn::OptStepDetails),
            7 => Some(PluginFn::ObsStepDetails),
            8..=11 => Some(PluginFn::Setter(Setter::ALL[usize::from(code - 8)])),
            _ => None,
        }
    }
}

impl From<Call> for PluginFn {
    fn from(c: Call) -> Self {
        PluginFn::Step(c)
    }
}

/// Flags of a [`CycleRecord`].
pub mod flags {
    /// The cycle ended after its deadline `t_k + T`.
    pub const MISSED: u8 = 1;
    /// The slot's true-state section holds `getTrueStates` values.
    pub const TRUE_STATES: u8 = 2;
    /// The slot's true-parameter section holds `getTrueParameters` values.
    pub const TRUE_PARAMETERS: u8 = 4;
    /// The slot's step-details section holds `getOptStepDetails` values.
    pub const OPT_DETAILS: u8 = 8;
    /// A NaN or Inf was seen in this cycle and the run continued (nan policy "continue").
    pub const NAN: u8 = 16;
    /// Scenario events were applied before this cycle's calls (`event_first`,
    /// `event_count`, `event_ns`).
    pub const EVENT: u8 = 32;
    /// `makeOptStep` did not run in this cycle (a slower rate: not its tick, or it runs on
    /// its own thread); its `call_*` fields are 0.
    pub const OPT_NOT_RUN: u8 = 64;
    /// `makeObsStep` did not run in this cycle (a slower rate); its `call_*` fields are 0.
    pub const OBS_NOT_RUN: u8 = 128;

    /// The "did not run in this cycle" flag of `call` (0 for the simulation, which always
    /// runs).
    ///
    /// # Real-time
    /// Arithmetic only.
    #[inline]
    pub fn not_run(call: super::Call) -> u8 {
        match call {
            super::Call::Opt => OPT_NOT_RUN,
            super::Call::Obs => OBS_NOT_RUN,
            super::Call::Sim => 0,
        }
    }
}

/// Flags of a [`SlowRecord`].
pub mod slow_flags {
    /// The record holds a slow call (else it is empty).
    pub const PRESENT: u8 = 1;
    /// Its result was ready by its deadline, the release of tick `tick + divisor`.
    pub const READY: u8 = 2;
    /// It ran on its own thread (`preemptive`); else inside the base cycle (`inline`).
    pub const THREAD: u8 = 4;
}

/// One call of a slower rate, sent through the ring's small third queue just before the
/// [`CycleRecord`] of the base tick at which the base thread first saw it complete. Every
/// `*_ns` is CLOCK_MONOTONIC nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub struct SlowRecord {
    /// The step of the cycle record it goes with.
    pub step: u64,
    /// The base tick (step) whose inputs it computed from.
    pub tick: u64,
    /// When the call started.
    pub start_ns: u64,
    /// Its duration.
    pub call_ns: u64,
    /// Its thread CPU time (0 unless CPU timing is on).
    pub cpu_ns: u64,
    /// When its result was handed over.
    pub done_ns: u64,
    /// When its result was due: the release of tick `tick + divisor` (0 in free-run).
    pub deadline_ns: u64,
    /// [`slow_flags`] bits.
    pub flags: u8,
    /// The call, as `Call as u8`.
    pub call: u8,
    /// Scenario events applied before the call: the first one's place in the rate's own
    /// event table, and how many.
    pub event_first: u32,
    /// How many events were applied before the call.
    pub event_count: u16,
    /// The time in the setters of those events, on the thread that made the call (0 when
    /// none was applied).
    pub event_ns: u64,
}

impl SlowRecord {
    /// The call.
    pub fn call(&self) -> Call {
        Call::from_index(self.call).unwrap_or(Call::Opt)
    }

    /// Whether the record holds a call.
    pub fn present(&self) -> bool {
        self.flags & slow_flags::PRESENT != 0
    }

    /// Whether its result was ready in time.
    pub fn ready(&self) -> bool {
        self.flags & slow_flags::READY != 0
    }
}

/// The timing of one executed cycle. Every `*_ns` is CLOCK_MONOTONIC nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub struct CycleRecord {
    /// The step: 0, 1, 2, ... counting executed cycles.
    pub step: u64,
    /// The release time `t_k = t0 + k*T`; in free-run the previous cycle's `done_ns` (the
    /// first cycle's: the time it started), and equal to `wake_ns`.
    pub release_ns: u64,
    /// When the thread woke up for this cycle.
    pub wake_ns: u64,
    /// When the cycle's last step call returned.
    pub end_ns: u64,
    /// When the cycle was complete: queries, bookkeeping and the hand-off to the ring done.
    /// The deadline is checked against this.
    pub done_ns: u64,
    /// Time spent in the optional plugin queries after the step calls (`getTrueStates`,
    /// `getTrueParameters`, `getOptStepDetails`).
    pub query_ns: u64,
    /// The start of each call, indexed by [`Call`].
    pub call_start_ns: [u64; 3],
    /// The duration of each call, indexed by [`Call`].
    pub call_ns: [u64; 3],
    /// The thread CPU time of each call (0 unless CPU timing is on).
    pub call_cpu_ns: [u64; 3],
    /// Time spent in the setters of the scenario events applied before this cycle's calls
    /// (0 without events): the plugins' cost, not the executive's.
    pub event_ns: u64,
    /// Periods skipped before this cycle (overrun policy "skip").
    pub skipped_before: u32,
    /// The index in the event table of the first event applied before this cycle.
    pub event_first: u32,
    /// Events applied before this cycle (with [`flags::EVENT`]).
    pub event_count: u16,
    /// [`flags`] bits.
    pub flags: u8,
    /// The round trip of the step request to a plant over UDP, in ns (saturated): 0 for a
    /// plant in this process, [`IO_TIMEOUT`] when no valid reply came in time.
    pub io_rtt_ns: u32,
}

/// [`CycleRecord::io_rtt_ns`] of a cycle whose step request had no valid reply in time.
pub const IO_TIMEOUT: u32 = u32::MAX;

impl CycleRecord {
    /// `wake_ns - release_ns`.
    pub fn wake_latency_ns(&self) -> u64 {
        self.wake_ns.saturating_sub(self.release_ns)
    }

    /// `done_ns - wake_ns`: the cycle's execution time, plugin calls included.
    pub fn cycle_exec_ns(&self) -> u64 {
        self.done_ns.saturating_sub(self.wake_ns)
    }

    /// The cycle's time outside every plugin call: the executive's own overhead.
    pub fn overhead_ns(&self) -> u64 {
        self.cycle_exec_ns()
            .saturating_sub(self.call_ns.iter().sum::<u64>() + self.query_ns + self.event_ns)
    }

    /// Whether the deadline was missed.
    pub fn missed(&self) -> bool {
        self.flags & flags::MISSED != 0
    }
}

/// Where each vector lives inside a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlotLayout {
    /// States.
    pub nx: usize,
    /// Outputs.
    pub ny: usize,
    /// Inputs.
    pub nu: usize,
    /// Model parameters (also the simulation's parameter count).
    pub np: usize,
    /// Rows of optimizer step details kept per cycle (0 = none).
    pub details_horizon: usize,
}

impl SlotLayout {
    /// Doubles per slot: x, y, u, p, true x, true p, then details (u, y, x rows).
    pub fn stride(&self) -> usize {
        2 * self.nx + self.ny + self.nu + 2 * self.np + self.details_len()
    }

    /// Doubles of the details section.
    pub fn details_len(&self) -> usize {
        self.details_horizon * (self.nu + self.ny + self.nx)
    }

    /// Splits a slot into its sections.
    pub fn split<'a>(&self, slot: &'a [f64]) -> SlotView<'a> {
        let (x, r) = slot.split_at(self.nx);
        let (y, r) = r.split_at(self.ny);
        let (u, r) = r.split_at(self.nu);
        let (p, r) = r.split_at(self.np);
        let (x_true, r) = r.split_at(self.nx);
        let (p_true, r) = r.split_at(self.np);
        let h = self.details_horizon;
        let (du, r) = r.split_at(h * self.nu);
        let (dy, dx) = r.split_at(h * self.ny);
        SlotView {
            x,
            y,
            u,
            p,
            x_true,
            p_true,
            details_u: du,
            details_y: dy,
            details_x: dx,
        }
    }

    /// Splits a slot mutably into its sections.
    ///
    /// # Real-time
    /// Slice arithmetic only.
    pub fn split_mut<'a>(&self, slot: &'a mut [f64]) -> SlotViewMut<'a> {
        let (x, r) = slot.split_at_mut(self.nx);
        let (y, r) = r.split_at_mut(self.ny);
        let (u, r) = r.split_at_mut(self.nu);
        let (p, r) = r.split_at_mut(self.np);
        let (x_true, r) = r.split_at_mut(self.nx);
        let (p_true, r) = r.split_at_mut(self.np);
        let h = self.details_horizon;
        let (du, r) = r.split_at_mut(h * self.nu);
        let (dy, dx) = r.split_at_mut(h * self.ny);
        SlotViewMut {
            x,
            y,
            u,
            p,
            x_true,
            p_true,
            details_u: du,
            details_y: dy,
            details_x: dx,
        }
    }
}

/// The sections of a slot.
#[derive(Debug)]
#[allow(missing_docs)]
pub struct SlotView<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub u: &'a [f64],
    pub p: &'a [f64],
    pub x_true: &'a [f64],
    pub p_true: &'a [f64],
    pub details_u: &'a [f64],
    pub details_y: &'a [f64],
    pub details_x: &'a [f64],
}

/// The sections of a slot, writable.
#[derive(Debug)]
#[allow(missing_docs)]
pub struct SlotViewMut<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub u: &'a mut [f64],
    pub p: &'a mut [f64],
    pub x_true: &'a mut [f64],
    pub p_true: &'a mut [f64],
    pub details_u: &'a mut [f64],
    pub details_y: &'a mut [f64],
    pub details_x: &'a mut [f64],
}

/// One filled entry: the timing record and the slot with the cycle's data.
#[derive(Debug)]
pub struct Entry {
    /// The timing record.
    pub record: CycleRecord,
    /// The slot ([`SlotLayout`] gives its sections).
    pub data: Box<[f64]>,
}

/// The two queues and their slots. Build it once at setup with [`Ring::new`], then
/// [`Ring::split`] it into the RT end and the logger end.
pub struct Ring {
    // The hot queues' ends, lent to the RT end and the logger end by `split`.
    filled_in: RingProducer<Entry>,
    filled_out: RingConsumer<Entry>,
    free_in: RingProducer<Box<[f64]>>,
    free_out: RingConsumer<Box<[f64]>>,
    slow: Box<Queue<SlowRecord, SLOW_CAPACITY>>,
    layout: SlotLayout,
    slots: usize,
}

impl std::fmt::Debug for Ring {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ring")
            .field("layout", &self.layout)
            .field("slots", &self.slots)
            .finish()
    }
}

impl Ring {
    /// Allocates the queues on the heap and `slots` slots (at most `RING_CAPACITY - 1`, fewer
    /// when the slots would exceed [`SLAB_BYTES_MAX`]; at least 2).
    pub fn new(layout: SlotLayout, slots: usize) -> Box<Ring> {
        let stride_bytes = (layout.stride() * 8).max(1);
        let slots = slots
            .min(RING_CAPACITY - 1)
            .min(SLAB_BYTES_MAX / stride_bytes)
            .max(2);
        let (mut free_in, free_out) = RingBuffer::new(RING_CAPACITY - 1);
        for _ in 0..slots {
            let slot = vec![0.0; layout.stride()].into_boxed_slice();
            if free_in.push(slot).is_err() {
                unreachable!("free queue holds RING_CAPACITY - 1 slots");
            }
        }
        let (filled_in, filled_out) = RingBuffer::new(RING_CAPACITY - 1);
        Box::new(Ring {
            filled_in,
            filled_out,
            free_in,
            free_out,
            slow: Box::new(Queue::new()),
            layout,
            slots,
        })
    }

    /// The slot layout.
    pub fn layout(&self) -> SlotLayout {
        self.layout
    }

    /// The number of slots.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Splits into the RT end and the logger end (again after both are dropped: what is in
    /// the queues stays there).
    pub fn split(&mut self) -> (RtEnd<'_>, LogEnd<'_>) {
        let (fp, fc) = (&mut self.filled_in, &mut self.filled_out);
        let (rp, rc) = (&mut self.free_in, &mut self.free_out);
        let (sp, sc) = self.slow.split();
        (
            RtEnd {
                filled: fp,
                free: rc,
                slow: sp,
                layout: self.layout,
            },
            LogEnd {
                filled: fc,
                free: rp,
                slow: sc,
                layout: self.layout,
                slots: self.slots,
            },
        )
    }
}

/// The RT thread's end of the ring.
pub struct RtEnd<'a> {
    filled: &'a mut RingProducer<Entry>,
    free: &'a mut RingConsumer<Box<[f64]>>,
    slow: Producer<'a, SlowRecord>,
    layout: SlotLayout,
}

impl std::fmt::Debug for RtEnd<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RtEnd")
            .field("layout", &self.layout)
            .finish()
    }
}

impl RtEnd<'_> {
    /// Takes a free slot, if the logger has returned one.
    ///
    /// # Real-time
    /// One wait-free pop; no allocation, lock or system call. It reads the logger's index
    /// only when the slots it last saw are used up.
    #[inline]
    pub fn take_slot(&mut self) -> Option<Box<[f64]>> {
        self.free.pop().ok()
    }

    /// Sends a filled slot. Cannot fail: there are fewer slots than queue places.
    ///
    /// # Real-time
    /// One wait-free push; no allocation, lock or system call. It reads the logger's index
    /// only when the room it last saw is used up.
    #[inline]
    pub fn send(&mut self, record: CycleRecord, data: Box<[f64]>) {
        if let Err(rtrb::PushError::Full(entry)) = self.filled.push(Entry { record, data }) {
            // Excluded by Ring::new (fewer slots than queue places). Never free on the RT
            // thread: leak the slot instead.
            debug_assert!(false, "filled queue overflow");
            std::mem::forget(entry);
        }
    }

    /// Sends the record of a slower rate's call, before the cycle record it goes with.
    /// Returns false (the record is dropped) when the queue is full.
    ///
    /// # Real-time
    /// One wait-free enqueue; no allocation, lock or system call.
    #[inline]
    pub fn send_slow(&mut self, record: SlowRecord) -> bool {
        self.slow.enqueue(record).is_ok()
    }

    /// The slot layout.
    pub fn layout(&self) -> SlotLayout {
        self.layout
    }
}

/// The logger thread's end of the ring.
pub struct LogEnd<'a> {
    filled: &'a mut RingConsumer<Entry>,
    free: &'a mut RingProducer<Box<[f64]>>,
    slow: Consumer<'a, SlowRecord>,
    layout: SlotLayout,
    slots: usize,
}

impl std::fmt::Debug for LogEnd<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogEnd")
            .field("layout", &self.layout)
            .finish()
    }
}

impl LogEnd<'_> {
    /// Takes the next filled entry.
    pub fn receive(&mut self) -> Option<Entry> {
        self.filled.pop().ok()
    }

    /// The next record of a slower rate's call that goes with a cycle record up to `step`.
    pub fn receive_slow(&mut self, step: u64) -> Option<SlowRecord> {
        if self.slow.peek()?.step <= step {
            self.slow.dequeue()
        } else {
            None
        }
    }

    /// Returns an emptied slot to the RT thread.
    pub fn recycle(&mut self, data: Box<[f64]>) {
        if self.free.push(data).is_err() {
            unreachable!("free queue has room for every slot");
        }
    }

    /// Entries waiting for the logger.
    pub fn pending(&self) -> usize {
        self.filled.slots()
    }

    /// The number of slots.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// The slot layout.
    pub fn layout(&self) -> SlotLayout {
        self.layout
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn layout() -> SlotLayout {
        SlotLayout {
            nx: 2,
            ny: 2,
            nu: 1,
            np: 1,
            details_horizon: 0,
        }
    }

    #[test]
    fn sections_cover_the_slot() {
        let l = SlotLayout {
            details_horizon: 3,
            ..layout()
        };
        let slot = vec![0.0; l.stride()];
        let v = l.split(&slot);
        let total = v.x.len()
            + v.y.len()
            + v.u.len()
            + v.p.len()
            + v.x_true.len()
            + v.p_true.len()
            + v.details_u.len()
            + v.details_y.len()
            + v.details_x.len();
        assert_eq!(total, l.stride());
        assert_eq!(v.details_u.len(), 3);
        assert_eq!(v.details_x.len(), 6);
    }

    #[test]
    fn slots_are_capped() {
        let huge = SlotLayout {
            nx: 1 << 22,
            ..layout()
        };
        let ring = Ring::new(huge, 4095);
        assert!(ring.slots() * huge.stride() * 8 <= SLAB_BYTES_MAX.max(2 * huge.stride() * 8));
    }

    #[test]
    fn a_ring_splits_again_and_keeps_what_is_in_its_queues() {
        let mut ring = Ring::new(layout(), 4);
        {
            let (mut rt, _log) = ring.split();
            for step in 0..3 {
                let slot = rt.take_slot().expect("a free slot");
                rt.send(
                    CycleRecord {
                        step,
                        ..Default::default()
                    },
                    slot,
                );
            }
        }
        let (mut rt, mut log) = ring.split();
        let mut steps = Vec::new();
        while let Some(e) = log.receive() {
            steps.push(e.record.step);
            log.recycle(e.data);
        }
        assert_eq!(steps, [0, 1, 2]);
        let mut free = 0;
        while rt.take_slot().is_some() {
            free += 1;
        }
        assert_eq!(free, 4, "every slot is back");
    }

    proptest! {
        /// Random fill and drain patterns: every record that got a slot arrives once, in order,
        /// with its data; records without a slot are the only ones missing.
        #[test]
        fn round_trip_under_random_fill_and_drain(ops in proptest::collection::vec((0usize..50, 0usize..50), 1..60), slots in 2usize..64) {
            let mut ring = Ring::new(layout(), slots);
            let (mut rt, mut log) = ring.split();
            let mut next = 0u64;
            let mut sent = Vec::new();
            let mut got = Vec::new();
            for (pushes, pops) in ops {
                for _ in 0..pushes {
                    if let Some(mut slot) = rt.take_slot() {
                        slot[0] = next as f64;
                        rt.send(CycleRecord { step: next, ..Default::default() }, slot);
                        sent.push(next);
                    }
                    next += 1;
                }
                for _ in 0..pops {
                    if let Some(e) = log.receive() {
                        prop_assert_eq!(e.data[0], e.record.step as f64);
                        got.push(e.record.step);
                        log.recycle(e.data);
                    }
                }
            }
            while let Some(e) = log.receive() {
                got.push(e.record.step);
                log.recycle(e.data);
            }
            prop_assert_eq!(&got, &sent);
            // All slots are back.
            let mut n = 0;
            while rt.take_slot().is_some() { n += 1; }
            prop_assert_eq!(n, ring_slots(slots));
        }
    }

    fn ring_slots(requested: usize) -> usize {
        requested.clamp(2, RING_CAPACITY - 1)
    }
}
