//! The logger thread's loop ([`drain`]): drains the ring into the [`Logger`] until the RT
//! thread is done, flushes when idle, feeds the live tap, and shows the live status line.

use std::io::{self, IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::time::{Duration, Instant};

use rt_core::cycle::Status;
use rt_core::ring::LogEnd;

use crate::logs::logger::Logger;
use crate::logs::rt_drift;

/// How [`drain`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrainEnd {
    /// The RT thread finished and the ring is empty.
    Done,
    /// The RT thread crashed (fault signal) or was abandoned by the watchdog; everything it
    /// had published was drained.
    Abnormal,
}

/// Drains the ring until the RT thread is done and the ring is empty (the files are flushed
/// by the caller, after any trailer, with [`crate::logs::outputs::Outputs::finish`]), or until the RT thread
/// crashed or was abandoned (`abandon`), after draining what it had published. Shows a live
/// status line every 250 ms when `live` (stdout is a terminal). Stops the run through
/// `status.stop` when a file cannot be written. Re-reads the RT thread's scheduling and
/// memory locking about once a second (`drift`).
#[allow(clippy::too_many_arguments)] // the run's shared state, each piece on its own
pub fn drain(
    logger: &mut Logger,
    ring: &mut LogEnd<'_>,
    status: &Status,
    rt_done: &AtomicBool,
    abandon: &AtomicBool,
    live: &Live,
    drift: &mut rt_drift::Watch<'_>,
) -> DrainEnd {
    let started = Instant::now();
    let mut last_status = Instant::now();
    let mut last_flush = Instant::now();
    let mut shown = false;
    let end = loop {
        let done = rt_done.load(std::sync::atomic::Ordering::Acquire);
        let abnormal =
            abandon.load(std::sync::atomic::Ordering::Acquire) || rt_core::os::crash::abnormal();
        let mut n = 0;
        while let Some(e) = ring.receive() {
            // The slower rates' records sent before this one (at most two per cycle; none
            // without `[rates]`).
            match ring.receive_slow(e.record.step) {
                None => logger.handle_with(&e, &[]),
                Some(first) => {
                    let mut slow = [first; 4];
                    let mut k = 1;
                    while k < slow.len() {
                        match ring.receive_slow(e.record.step) {
                            Some(s) => {
                                slow[k] = s;
                                k += 1;
                            }
                            None => break,
                        }
                    }
                    logger.handle_with(&e, &slow[..k]);
                }
            }
            ring.recycle(e.data);
            if crate::logs::record::wants_stop(&logger.outputs) {
                status.stop.store(true, Relaxed);
            }
            n += 1;
            if n % 4096 == 0 && live.on() && last_status.elapsed() >= Duration::from_millis(250) {
                break;
            }
            // A long backlog (a free-run) still lets the live tap send its frames.
            if n % 4096 == 0
                && logger
                    .outputs
                    .live
                    .as_ref()
                    .is_some_and(|t| t.has_subscribers())
            {
                break;
            }
        }
        if logger.outputs.first_error().is_some()
            || crate::logs::record::wants_stop(&logger.outputs)
        {
            status.stop.store(true, Relaxed);
        }
        if let Some(t) = logger.outputs.live.as_mut() {
            t.poll(status);
        }
        drift.poll(status);
        if live.on() && last_status.elapsed() >= Duration::from_millis(250) {
            show_status(status, ring, live, started);
            shown = true;
            last_status = Instant::now();
        }
        if abnormal && ring.pending() == 0 {
            break DrainEnd::Abnormal;
        }
        if done && ring.pending() == 0 {
            break DrainEnd::Done;
        }
        if n == 0 {
            if last_flush.elapsed() >= Duration::from_millis(50) {
                // Idle: hand what is buffered to the kernel, so that it is on disk early and
                // a full disk is noticed early.
                logger.outputs.flush();
                last_flush = Instant::now();
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    if let Some(t) = logger.outputs.live.as_mut() {
        t.flush(status);
    }
    if shown {
        live_write(live, "\r\x1b[2K");
    }
    end
}

/// Where the live status line goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveTo {
    /// Nowhere.
    Off,
    /// Standard output (`run`).
    Stdout,
    /// Standard error (`bench`, whose stdout is cyclictest's).
    Stderr,
}

/// The live status line: where it goes and how many cycles the run will have, for
/// `cycles N/TOTAL` and the ETA.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Live {
    /// Where.
    pub to: LiveTo,
    /// The run's cycles, when known (steps, or a duration over the period).
    pub total: Option<u64>,
}

impl Live {
    /// No status line.
    pub const OFF: Live = Live {
        to: LiveTo::Off,
        total: None,
    };

    fn on(&self) -> bool {
        self.to != LiveTo::Off
    }
}

/// The text of the live status line after `elapsed` of the run:
/// `cycles 120/500  ETA 7.6 s  misses 0 ...`; the ETA from the pace so far.
pub fn status_text(
    cycles: u64,
    total: Option<u64>,
    elapsed: Duration,
    rest: std::fmt::Arguments<'_>,
) -> String {
    let (count, eta) = match total {
        Some(t) => {
            let eta = if cycles > 0 {
                let left = t.saturating_sub(cycles) as f64;
                format!(
                    "  ETA {:.1} s",
                    elapsed.as_secs_f64() * left / cycles as f64
                )
            } else {
                String::new()
            };
            (format!("{cycles}/{t}"), eta)
        }
        None => (cycles.to_string(), String::new()),
    };
    format!("cycles {count}{eta}  {rest}")
}

fn show_status(status: &Status, ring: &LogEnd<'_>, live: &Live, started: Instant) {
    let text = status_text(
        status.cycles.load(Relaxed),
        live.total,
        started.elapsed(),
        format_args!(
            "misses {}  skipped {}  dropped {}  max latency {:.1} us  ring {}/{}",
            status.misses.load(Relaxed),
            status.skipped.load(Relaxed),
            status.dropped.load(Relaxed),
            status.max_latency_ns.load(Relaxed) as f64 / 1000.0,
            ring.pending(),
            ring.slots()
        ),
    );
    let line = format!("\r\x1b[2K{text}");
    live_write(live, &line);
}

fn live_write(live: &Live, text: &str) {
    let _ = match live.to {
        LiveTo::Off => Ok(()),
        LiveTo::Stdout => {
            let mut o = io::stdout();
            o.write_all(text.as_bytes()).and_then(|()| o.flush())
        }
        LiveTo::Stderr => {
            let mut e = io::stderr();
            e.write_all(text.as_bytes()).and_then(|()| e.flush())
        }
    };
}

/// Whether the live status line should be shown: on stdout when it is a terminal.
pub fn live_status_wanted() -> bool {
    io::stdout().is_terminal()
}

/// Where `bench`'s live status line goes: stderr, when it is a terminal.
pub fn live_to_stderr_wanted() -> bool {
    io::stderr().is_terminal()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_line_counts_to_the_total_with_an_eta() {
        let t = status_text(
            100,
            Some(500),
            Duration::from_secs(2),
            format_args!("misses 0"),
        );
        assert_eq!(t, "cycles 100/500  ETA 8.0 s  misses 0");
        let t = status_text(0, Some(500), Duration::from_secs(0), format_args!("x"));
        assert_eq!(t, "cycles 0/500  x");
        let t = status_text(42, None, Duration::from_secs(1), format_args!("x"));
        assert_eq!(t, "cycles 42  x");
    }
}
