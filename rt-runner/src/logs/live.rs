//! The live tap: frames of a running run for the clients of its control socket
//! (`rt-runner run --control PATH`, see [`crate::run::control`]).
//!
//! The tap sits beside the log files on the logger thread: it sees every record the logger
//! writes, after the RT thread published it, so the RT thread does nothing for it. Each
//! subscriber gets its own aggregate over the steps since its previous frame: for each
//! chosen `trace.csv` column the minimum, maximum and last value (a one-sample spike still
//! shows), and the wake-up latency and the plugin calls' durations over those steps. At most
//! `max_fps` frames a second go to each subscriber, through a bounded queue: when a client
//! reads too slowly the queue fills, the frame is dropped and counted (`lost_frames`), and
//! the logger never waits.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rt_core::cycle::Status;
use rt_core::ring::{Call, CycleRecord, SlotView};

/// Frames a subscriber's queue holds before the next one is dropped.
pub const QUEUE_FRAMES: usize = 8;

/// The most frames a second a subscriber gets (and the default).
pub const MAX_FPS: u32 = 30;

/// What the tap and the control socket share.
#[derive(Debug)]
pub struct LiveShared {
    /// The newest step the logger has handled, plus one (0: none yet).
    steps_seen: AtomicU64,
}

impl LiveShared {
    /// The newest step the logger has handled.
    pub fn step(&self) -> Option<u64> {
        self.steps_seen.load(Relaxed).checked_sub(1)
    }
}

/// A client's request for frames, handed from the control socket to the tap.
#[derive(Debug)]
pub struct Subscription {
    /// The chosen columns: their names and their places among the record's values
    /// (`x`, `y`, `u`, `p`, in `trace.csv`'s order).
    pub columns: Vec<(String, usize)>,
    /// The most frames a second (the control socket keeps it within 1..=[`MAX_FPS`]).
    pub max_fps: u32,
    /// Where the frames go, one JSON line each (without the newline).
    pub frames: SyncSender<String>,
}

/// The tap's end: owned by the logger ([`crate::logs::logger::Outputs::live`]).
#[derive(Debug)]
pub struct LiveTap {
    shared: Arc<LiveShared>,
    new: Receiver<Subscription>,
    subscribers: Vec<Subscriber>,
    sample_time_s: Option<f64>,
}

/// The control socket's end: where subscriptions go.
#[derive(Debug, Clone)]
pub struct LiveHandle {
    /// Shared with the tap.
    pub shared: Arc<LiveShared>,
    /// Sends a subscription to the tap.
    pub subscribe: Sender<Subscription>,
}

/// Makes a tap and its handle.
pub fn tap(sample_time_s: Option<f64>) -> (LiveTap, LiveHandle) {
    let shared = Arc::new(LiveShared {
        steps_seen: AtomicU64::new(0),
    });
    let (tx, rx) = std::sync::mpsc::channel();
    (
        LiveTap {
            shared: shared.clone(),
            new: rx,
            subscribers: Vec::new(),
            sample_time_s,
        },
        LiveHandle {
            shared,
            subscribe: tx,
        },
    )
}

#[derive(Debug)]
struct Subscriber {
    columns: Vec<(String, usize)>,
    interval: Duration,
    frames: SyncSender<String>,
    seq: u64,
    lost: u64,
    last_sent: Instant,
    agg: Aggregate,
}

/// The figures of one subscriber's next frame.
#[derive(Debug, Default)]
struct Aggregate {
    first_step: Option<u64>,
    last_step: u64,
    min: Vec<f64>,
    max: Vec<f64>,
    last: Vec<f64>,
    latency_ns: Vec<u64>,
    call_ns: [Vec<u64>; 3],
}

impl Aggregate {
    fn clear(&mut self) {
        self.first_step = None;
        self.latency_ns.clear();
        for c in &mut self.call_ns {
            c.clear();
        }
    }
}

/// The value of the record at `place` among x, y, u, p.
fn value(v: &SlotView<'_>, mut place: usize) -> f64 {
    for part in [v.x, v.y, v.u, v.p] {
        if place < part.len() {
            return part[place];
        }
        place -= part.len();
    }
    f64::NAN
}

impl LiveTap {
    /// Adds one record to every subscriber's next frame.
    pub fn add(&mut self, r: &CycleRecord, v: &SlotView<'_>) {
        self.shared.steps_seen.store(r.step + 1, Relaxed);
        for s in &mut self.subscribers {
            let a = &mut s.agg;
            let first = a.first_step.is_none();
            if first {
                a.first_step = Some(r.step);
                a.min.clear();
                a.max.clear();
                a.last.clear();
            }
            a.last_step = r.step;
            for (i, &(_, place)) in s.columns.iter().enumerate() {
                let x = value(v, place);
                if first {
                    a.min.push(x);
                    a.max.push(x);
                    a.last.push(x);
                } else {
                    // A NaN neither hides a finite extreme nor is hidden by the first one.
                    if x < a.min[i] || a.min[i].is_nan() {
                        a.min[i] = x;
                    }
                    if x > a.max[i] || a.max[i].is_nan() {
                        a.max[i] = x;
                    }
                    a.last[i] = x;
                }
            }
            a.latency_ns.push(r.wake_latency_ns());
            for c in Call::ALL {
                a.call_ns[c as usize].push(r.call_ns[c as usize]);
            }
        }
    }

    /// Takes new subscriptions and sends the frames that are due, without waiting for any
    /// client. Returns whether a subscriber is connected.
    pub fn poll(&mut self, status: &Status) -> bool {
        self.send(status, false)
    }

    /// After the last record: sends every subscriber's frame of the steps not sent yet,
    /// however soon after the previous one.
    pub fn flush(&mut self, status: &Status) {
        self.send(status, true);
    }

    fn send(&mut self, status: &Status, last: bool) -> bool {
        while let Ok(sub) = self.new.try_recv() {
            self.subscribers.push(Subscriber {
                columns: sub.columns,
                interval: Duration::from_secs_f64(1.0 / f64::from(sub.max_fps.max(1))),
                frames: sub.frames,
                seq: 0,
                lost: 0,
                last_sent: Instant::now(),
                agg: Aggregate::default(),
            });
        }
        let now = Instant::now();
        let dt = self.sample_time_s;
        self.subscribers.retain_mut(|s| {
            if s.agg.first_step.is_none() || (!last && now.duration_since(s.last_sent) < s.interval)
            {
                return true;
            }
            let line = frame(s, status, dt);
            s.seq += 1;
            s.last_sent = now;
            s.agg.clear();
            match s.frames.try_send(line) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) => {
                    s.lost += 1;
                    true
                }
                // The client went away.
                Err(TrySendError::Disconnected(_)) => false,
            }
        });
        !self.subscribers.is_empty()
    }

    /// Whether a subscriber is connected.
    pub fn has_subscribers(&self) -> bool {
        !self.subscribers.is_empty()
    }
}

/// The `q`-quantile (0..=1) of `v`, reordering it; 0 when empty.
fn quantile(v: &mut [u64], q: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    *v.select_nth_unstable(k).1
}

/// The JSON line of a subscriber's frame.
fn frame(s: &mut Subscriber, status: &Status, dt: Option<f64>) -> String {
    use serde_json::{json, Map, Value};
    let a = &mut s.agg;
    let first = a.first_step.unwrap_or(0);
    let t = |step: u64| dt.map(|dt| crate::logs::trace_csv::step_time_s(step, dt));
    let mut signals = Map::new();
    for (i, (name, _)) in s.columns.iter().enumerate() {
        signals.insert(
            name.clone(),
            json!({"min": a.min[i], "max": a.max[i], "last": a.last[i]}),
        );
    }
    let max = |v: &[u64]| v.iter().copied().max().unwrap_or(0);
    let lat_max = max(&a.latency_ns);
    let latency = json!({
        "p50": quantile(&mut a.latency_ns, 0.5),
        "p99": quantile(&mut a.latency_ns, 0.99),
        "max": lat_max,
    });
    let mut calls = Map::new();
    for c in Call::ALL {
        let v = &mut a.call_ns[c as usize];
        let m = max(v);
        calls.insert(
            c.role_short().into(),
            json!({"p50": quantile(v, 0.5), "max": m}),
        );
    }
    // The RT thread counts a cycle just after it publishes its record: the logger may hold
    // a record of a step that the count does not have yet.
    let cycles = status.cycles.load(Relaxed).max(a.last_step + 1);
    let v: Value = json!({
        "type": "frame",
        "seq": s.seq,
        "lost_frames": s.lost,
        "first_step": first,
        "last_step": a.last_step,
        "t_first": t(first),
        "t_last": t(a.last_step),
        "run_step": cycles.saturating_sub(1),
        "cycles": cycles,
        "deadline_misses": status.misses.load(Relaxed),
        "skipped_periods": status.skipped.load(Relaxed),
        "ring_drops": status.dropped.load(Relaxed),
        "latency_ns": latency,
        "calls_ns": calls,
        "signals": signals,
    });
    v.to_string()
}

/// The short names of the calls in a frame's `calls_ns`.
trait ShortRole {
    fn role_short(self) -> &'static str;
}

impl ShortRole for Call {
    fn role_short(self) -> &'static str {
        match self {
            Call::Obs => "obs",
            Call::Opt => "opt",
            Call::Sim => "sim",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(step: u64, latency: u64) -> CycleRecord {
        CycleRecord {
            step,
            release_ns: 1000,
            wake_ns: 1000 + latency,
            call_ns: [10, 20, 30 + step],
            ..CycleRecord::default()
        }
    }

    #[test]
    fn a_frame_has_min_max_last_over_its_steps_and_a_full_queue_drops_and_counts() {
        let (mut tap, handle) = tap(Some(0.5));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        handle
            .subscribe
            .send(Subscription {
                columns: vec![("x.a".into(), 0), ("u.c".into(), 2)],
                max_fps: 1000,
                frames: tx,
            })
            .unwrap();
        let status = Status::default();
        assert!(tap.poll(&status));
        let x = [[1.0, 0.0], [5.0, 0.0], [-2.0, 0.0], [3.0, 0.0]];
        for (step, xs) in x.iter().enumerate() {
            let u = [step as f64 * 10.0];
            let v = SlotView {
                x: &xs[..1],
                y: &xs[1..],
                u: &u,
                p: &[],
                x_true: &[],
                p_true: &[],
                details_u: &[],
                details_y: &[],
                details_x: &[],
            };
            tap.add(&record(step as u64, step as u64 * 100), &v);
        }
        assert_eq!(handle.shared.step(), Some(3));
        std::thread::sleep(Duration::from_millis(2));
        tap.poll(&status);
        let f: serde_json::Value = serde_json::from_str(&rx.try_recv().unwrap()).unwrap();
        assert_eq!(f["first_step"], 0);
        assert_eq!(f["last_step"], 3);
        assert_eq!(f["t_last"], 1.5);
        assert_eq!(f["signals"]["x.a"]["min"], -2.0);
        assert_eq!(f["signals"]["x.a"]["max"], 5.0);
        assert_eq!(f["signals"]["x.a"]["last"], 3.0);
        assert_eq!(f["signals"]["u.c"]["max"], 30.0);
        assert_eq!(f["latency_ns"]["max"], 300);
        assert_eq!(f["calls_ns"]["sim"]["max"], 33);
        assert_eq!(f["lost_frames"], 0);
        // Two frames more without reading: the queue holds one, the other is lost.
        for round in 0..2u64 {
            let v = SlotView {
                x: &[7.0],
                y: &[0.0],
                u: &[0.0],
                p: &[],
                x_true: &[],
                p_true: &[],
                details_u: &[],
                details_y: &[],
                details_x: &[],
            };
            tap.add(&record(4 + round, 0), &v);
            std::thread::sleep(Duration::from_millis(2));
            tap.poll(&status);
        }
        let f: serde_json::Value = serde_json::from_str(&rx.try_recv().unwrap()).unwrap();
        assert_eq!(
            (f["seq"].as_u64(), f["first_step"].as_u64()),
            (Some(1), Some(4))
        );
        assert!(rx.try_recv().is_err());
        // The next frame says one was lost; a client that went away is dropped.
        let v = SlotView {
            x: &[7.0],
            y: &[0.0],
            u: &[0.0],
            p: &[],
            x_true: &[],
            p_true: &[],
            details_u: &[],
            details_y: &[],
            details_x: &[],
        };
        tap.add(&record(6, 0), &v);
        std::thread::sleep(Duration::from_millis(2));
        tap.poll(&status);
        let f: serde_json::Value = serde_json::from_str(&rx.try_recv().unwrap()).unwrap();
        assert_eq!(
            (f["seq"].as_u64(), f["lost_frames"].as_u64()),
            (Some(3), Some(1))
        );
        drop(rx);
        tap.add(&record(7, 0), &v);
        std::thread::sleep(Duration::from_millis(2));
        assert!(!tap.poll(&status));
    }
}
