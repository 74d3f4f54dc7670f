//! The run's timing statistics, built on the logger thread from the records and read by the
//! reports: latency and duration histograms ([`Stats`]), the busy time per RT throttling
//! window ([`BusyWindow`]), the per-step series of the timeline plot ([`TimingSeries`]) and
//! the min/max decimation that keeps such series bounded ([`Envelope`]).

mod envelope;
mod series;

pub use envelope::{Envelope, ENVELOPE_BUCKETS};
pub use series::{TimingSeries, MISS_MARKS};

use hdrhistogram::Histogram;
use rt_core::ring::{flags, slow_flags, Call, CycleRecord, SlowRecord};

/// The figures of one slower call, from its [`SlowRecord`]s.
#[derive(Debug, Clone)]
pub struct SlowStats {
    /// The call's duration.
    pub call_ns: Histogram<u32>,
    /// Calls seen.
    pub records: u64,
    /// Calls whose result was not ready by its deadline.
    pub late: u64,
}

/// Latency and duration histograms, built on the logger thread from the records.
#[derive(Debug, Clone)]
pub struct Stats {
    /// Wake-up latency.
    pub wake_latency: Histogram<u32>,
    /// Cycle execution time.
    pub cycle_exec: Histogram<u32>,
    /// Per call duration, indexed by [`Call`].
    pub calls: [Histogram<u32>; 3],
    /// The executive's own time per cycle: cycle minus calls.
    pub overhead: Histogram<u32>,
    /// Start of the first call after the release (the I/O instant in `io-first` order).
    pub first_call_offset: Histogram<u32>,
    /// Records seen.
    pub records: u64,
    /// Records flagged as missed.
    pub misses: u64,
    /// Skipped periods seen in records.
    pub skipped: u64,
    /// Wake latencies in buckets of `bucket_ns` (1 µs unless changed), for cyclictest-style
    /// output.
    pub us_buckets: Vec<u64>,
    /// The width of one `us_buckets` bucket in ns: 1000 (cyclictest), 1 (cyclictest `-N`).
    pub bucket_ns: u64,
    /// Latencies at or above the last bucket.
    pub us_overflows: u64,
    /// Cycle numbers of the first overflows (as many as there are buckets, at least 1024).
    pub overflow_cycles: Vec<u64>,
    /// Minimum wake latency (ns).
    pub min_latency_ns: u64,
    /// Sum of wake latencies (ns), for the average.
    pub sum_latency_ns: u128,
    /// Sum of wake latencies each truncated to whole `bucket_ns`, for cyclictest's average.
    pub sum_latency_buckets: u128,
    /// The last wake latency (ns), cyclictest's `Act`.
    pub last_latency_ns: u64,
    /// Maximum wake latency (ns).
    pub max_latency_ns: u64,
    /// Whether the cycle's own figures are recorded: wake-up latency, release offsets, cycle
    /// time and overhead. GEMS's `-r` records only the per-call durations, the figures of its
    /// MEAS.log, to keep up with a free-running cycle.
    pub periodic: bool,
    /// The RT thread's busiest RT throttling period.
    pub busy: BusyWindow,
    /// The slower calls' figures, indexed by [`Call`] (`Obs`, `Opt`).
    pub slow: [SlowStats; 2],
}

/// The most time the RT thread ran (did not sleep) within any window of `window_ns`: with
/// the RT throttling period as the window, whether the kernel's RT throttling could have
/// stopped the thread. The thread runs from its wake-up to the cycle's end, and from the end
/// of the previous cycle when it did not sleep in between (its release had passed, or a
/// free-run, whose release is its wake-up). A stretch counts wholly in the windows that
/// contain its start.
#[derive(Debug, Clone)]
pub struct BusyWindow {
    window_ns: u64,
    recent: std::collections::VecDeque<(u64, u64)>,
    sum_ns: u64,
    max_ns: u64,
    last_done_ns: Option<u64>,
}

impl BusyWindow {
    /// An empty window of `window_ns` (0 = not tracked).
    pub fn new(window_ns: u64) -> Self {
        BusyWindow {
            window_ns,
            recent: std::collections::VecDeque::new(),
            sum_ns: 0,
            max_ns: 0,
            last_done_ns: None,
        }
    }

    /// Changes the window (before the first cycle).
    pub fn set_window(&mut self, window_ns: u64) {
        *self = BusyWindow::new(window_ns);
    }

    /// Adds one cycle released at `release_ns`, woken at `wake_ns`, done at `done_ns`.
    pub fn add(&mut self, release_ns: u64, wake_ns: u64, done_ns: u64) {
        if self.window_ns == 0 {
            return;
        }
        let start = match self.last_done_ns {
            Some(prev) if release_ns <= prev || release_ns == wake_ns => prev.min(wake_ns),
            _ => wake_ns,
        };
        self.last_done_ns = Some(done_ns);
        let busy = done_ns.saturating_sub(start);
        self.recent.push_back((start, busy));
        self.sum_ns += busy;
        while let Some(&(w, b)) = self.recent.front() {
            if w.saturating_add(self.window_ns) >= done_ns {
                break;
            }
            self.recent.pop_front();
            self.sum_ns -= b;
        }
        self.max_ns = self.max_ns.max(self.sum_ns);
    }

    /// The busiest window's busy time.
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }
}

/// Durations from 1 ns to 100 s at 3 significant digits; longer ones count as 100 s. `u32`
/// counts keep the seven histograms small enough for the cache (the logger records five or
/// seven values per cycle).
fn histogram() -> Histogram<u32> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

impl Stats {
    /// Empty statistics with `buckets` 1-µs latency buckets.
    pub fn new(buckets: usize) -> Self {
        Stats {
            wake_latency: histogram(),
            cycle_exec: histogram(),
            calls: [histogram(), histogram(), histogram()],
            overhead: histogram(),
            first_call_offset: histogram(),
            records: 0,
            misses: 0,
            skipped: 0,
            us_buckets: vec![0; buckets],
            bucket_ns: 1000,
            us_overflows: 0,
            overflow_cycles: Vec::new(),
            min_latency_ns: u64::MAX,
            sum_latency_ns: 0,
            sum_latency_buckets: 0,
            last_latency_ns: 0,
            max_latency_ns: 0,
            periodic: true,
            busy: BusyWindow::new(1_000_000_000),
            slow: [0, 1].map(|_| SlowStats {
                call_ns: histogram(),
                records: 0,
                late: 0,
            }),
        }
    }

    /// Statistics for a free-running run: no latency histograms.
    pub fn free_run() -> Self {
        Stats {
            periodic: false,
            ..Stats::new(0)
        }
    }

    /// Adds the record of one call of a slower rate.
    pub fn add_slow(&mut self, s: &SlowRecord) {
        let c = s.call();
        if s.flags & slow_flags::THREAD != 0 {
            // On its own thread: not among the cycle's calls, counted here.
            self.calls[c as usize].saturating_record(s.call_ns.max(1));
        }
        let st = &mut self.slow[c as usize];
        st.call_ns.saturating_record(s.call_ns.max(1));
        st.records += 1;
        st.late += u64::from(!s.ready());
    }

    /// Adds one record.
    pub fn add(&mut self, r: &CycleRecord, first_call: Call) {
        for c in Call::ALL {
            if r.flags & flags::not_run(c) == 0 {
                self.calls[c as usize].saturating_record(r.call_ns[c as usize].max(1));
            }
        }

        self.records += 1;
        if !self.periodic {
            return;
        }
        self.cycle_exec.saturating_record(r.cycle_exec_ns().max(1));
        self.overhead.saturating_record(r.overhead_ns().max(1));
        let lat = r.wake_latency_ns();
        self.wake_latency.saturating_record(lat.max(1));
        // The first call that ran (with slower rates, the first in the order may not have).
        let first = if r.flags & flags::not_run(first_call) == 0 {
            r.call_start_ns[first_call as usize]
        } else {
            Call::ALL
                .iter()
                .filter(|&&c| r.flags & flags::not_run(c) == 0)
                .map(|&c| r.call_start_ns[c as usize])
                .min()
                .unwrap_or(r.wake_ns)
        };
        self.first_call_offset
            .saturating_record(first.saturating_sub(r.release_ns).max(1));
        self.busy.add(r.release_ns, r.wake_ns, r.done_ns);
        self.misses += u64::from(r.missed());
        self.skipped += u64::from(r.skipped_before);
        self.min_latency_ns = self.min_latency_ns.min(lat);
        self.max_latency_ns = self.max_latency_ns.max(lat);
        self.sum_latency_ns += u128::from(lat);
        self.last_latency_ns = lat;
        let bucket = lat / self.bucket_ns;
        self.sum_latency_buckets += u128::from(bucket);
        if let Some(n) = self.us_buckets.get_mut(bucket as usize) {
            *n += 1;
        } else {
            self.us_overflows += 1;
            if self.overflow_cycles.len() < self.us_buckets.len().max(1024) {
                self.overflow_cycles.push(r.step);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_buckets_and_overflows() {
        let mut s = Stats::new(10);
        for (i, lat) in [500u64, 1500, 9_999, 10_000, 50_000].iter().enumerate() {
            s.add(
                &CycleRecord {
                    step: i as u64,
                    release_ns: 1000,
                    wake_ns: 1000 + lat,
                    end_ns: 2000 + lat,
                    ..Default::default()
                },
                Call::Obs,
            );
        }
        assert_eq!(s.us_buckets[0], 1);
        assert_eq!(s.us_buckets[1], 1);
        assert_eq!(s.us_buckets[9], 1);
        assert_eq!(s.us_overflows, 2);
        assert_eq!(s.overflow_cycles, vec![3, 4]);
        assert_eq!(s.min_latency_ns, 500);
        assert_eq!(s.max_latency_ns, 50_000);
    }

    #[test]
    fn busy_window_counts_only_what_the_thread_ran() {
        const MS: u64 = 1_000_000;
        // Periodic, 1 ms period, 0.1 ms per cycle, 3 s: 0.1 s in any 1 s window.
        let mut b = BusyWindow::new(1000 * MS);
        for k in 0..3000 {
            let release = k * MS;
            b.add(release, release + 20_000, release + 20_000 + MS / 10);
        }
        let m = b.max_ns();
        assert!((99 * MS..=101 * MS).contains(&m), "{m}");
        // Free-run: the release is the wake-up, the thread never sleeps: the whole window.
        let mut b = BusyWindow::new(1000 * MS);
        let mut t = 0;
        for _ in 0..3000 {
            b.add(t + 50, t + 50, t + MS);
            t += MS;
        }
        assert!(b.max_ns() >= 1000 * MS, "{}", b.max_ns());
        // Overruns back to back (each release already past): from one end to the next.
        let mut b = BusyWindow::new(1000 * MS);
        for k in 0..3000 {
            let done = (k + 1) * 2 * MS;
            b.add(k * MS, k * 2 * MS + 1000, done);
        }
        assert!(b.max_ns() >= 1000 * MS, "{}", b.max_ns());
        // Not tracked.
        let mut b = BusyWindow::new(0);
        b.add(0, 0, 5 * MS);
        assert_eq!(b.max_ns(), 0);
    }
}
