//! [`TimingSeries`]: the per-step figures of the timeline plot.

use super::{Envelope, ENVELOPE_BUCKETS};

/// The per-step timing series of a run, in µs.
#[derive(Debug, Clone)]
pub struct TimingSeries {
    /// The sample period in ns (0 = free-run).
    pub period_ns: u64,
    /// Wake-up latency: wake − release.
    pub latency_us: Envelope,
    /// Cycle duration: done − wake.
    pub cycle_us: Envelope,
    /// Completion time: done − release, what the deadline is checked against.
    pub completion_us: Envelope,
    /// The first missed cycles: step and completion time in µs.
    pub misses: Vec<(u64, f64)>,
    /// All missed cycles.
    pub miss_count: u64,
    /// The first cycles after skipped periods: step and periods skipped before it.
    pub skips: Vec<(u64, u32)>,
    /// All skipped periods.
    pub skipped_total: u64,
    /// The first steps whose plant over UDP did not reply in time: step and cycle duration
    /// in µs.
    pub io_timeouts: Vec<(u64, f64)>,
    /// All such steps.
    pub io_timeout_count: u64,
}

/// Missed cycles marked in the timeline at most.
pub const MISS_MARKS: usize = 2000;

impl TimingSeries {
    /// Empty series.
    pub fn new(period_ns: u64) -> Self {
        TimingSeries {
            period_ns,
            latency_us: Envelope::new(ENVELOPE_BUCKETS),
            cycle_us: Envelope::new(ENVELOPE_BUCKETS),
            completion_us: Envelope::new(ENVELOPE_BUCKETS),
            misses: Vec::new(),
            miss_count: 0,
            skips: Vec::new(),
            skipped_total: 0,
            io_timeouts: Vec::new(),
            io_timeout_count: 0,
        }
    }

    /// Adds one cycle's record.
    pub fn add(&mut self, r: &rt_core::ring::CycleRecord) {
        let us = |ns: u64| ns.max(1) as f64 / 1000.0;
        self.cycle_us.push(r.step, us(r.cycle_exec_ns()));
        if r.io_rtt_ns == rt_core::ring::IO_TIMEOUT {
            self.io_timeout_count += 1;
            if self.io_timeouts.len() < MISS_MARKS {
                self.io_timeouts.push((r.step, us(r.cycle_exec_ns())));
            }
        }
        if self.period_ns > 0 {
            let completion = us(r.done_ns.saturating_sub(r.release_ns));
            self.latency_us.push(r.step, us(r.wake_latency_ns()));
            self.completion_us.push(r.step, completion);
            if r.skipped_before > 0 {
                self.skipped_total += u64::from(r.skipped_before);
                if self.skips.len() < MISS_MARKS {
                    self.skips.push((r.step, r.skipped_before));
                }
            }
            if r.missed() {
                self.miss_count += 1;
                if self.misses.len() < MISS_MARKS {
                    self.misses.push((r.step, completion));
                }
            }
        }
    }
}
