//! The RT thread's scheduling and memory locking as the kernel sees them during the run.
//!
//! A plugin can switch the RT thread to SCHED_OTHER, change its priority or call
//! `munlockall()` mid-run; the report would still say what setup achieved. The logger thread
//! re-reads the RT thread's policy and priority (`/proc/self/task/<tid>/stat`, fields 41 and
//! 40 of proc(5)) and the process's `VmLck` (`/proc/self/status`) about once a second
//! ([`INTERVAL`]), compares them with what setup established ([`Expected`]), and keeps the
//! first change of each, with the step the run had reached when it was seen ([`Change`]).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

use rt_core::cycle::Status;

/// How often the logger re-reads.
pub const INTERVAL: Duration = Duration::from_secs(1);

/// `SCHED_OTHER`, `SCHED_FIFO`, `SCHED_RR` as the kernel numbers them (`policy` in proc(5)).
const POLICIES: [(i32, &str); 6] = [
    (0, "other"),
    (1, "fifo"),
    (2, "rr"),
    (3, "batch"),
    (5, "idle"),
    (6, "deadline"),
];

/// The name of a kernel policy number: `fifo`, or `policy 7` for one not listed.
fn policy_name(policy: i32) -> String {
    POLICIES
        .iter()
        .find(|(n, _)| *n == policy)
        .map_or_else(|| format!("policy {policy}"), |(_, name)| name.to_string())
}

/// What setup established for the RT thread, published by it before its first cycle.
#[derive(Debug, Default)]
pub struct Expected {
    armed: AtomicBool,
    policy: AtomicI32,
    priority: AtomicI32,
    locked: AtomicBool,
}

impl Expected {
    /// Publishes the RT thread's policy (`fifo`, `rr`, `other`: the report's names), its
    /// priority and whether memory is locked.
    ///
    /// # Real-time
    /// Called on the RT thread before its first cycle: four atomic stores, no allocation,
    /// no lock, no system call.
    pub fn publish(&self, policy: &str, priority: i32, memory_locked: bool) {
        let code = POLICIES
            .iter()
            .find(|(_, name)| *name == policy)
            .map_or(0, |(n, _)| *n);
        self.policy.store(code, Ordering::Relaxed);
        self.priority.store(priority, Ordering::Relaxed);
        self.locked.store(memory_locked, Ordering::Relaxed);
        self.armed.store(true, Ordering::Release);
    }
}

/// One reading of the RT thread's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reading {
    /// The scheduling policy (kernel number).
    pub policy: i32,
    /// The real-time priority (0 under SCHED_OTHER).
    pub priority: i32,
    /// The process's locked memory, in kB.
    pub vm_lck_kb: u64,
}

/// Reads the state of thread `tid` of this process; `None` when a file cannot be read or
/// parsed (the thread has ended).
pub fn read(tid: i64) -> Option<Reading> {
    let stat = std::fs::read_to_string(format!("/proc/self/task/{tid}/stat")).ok()?;
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let (priority, policy) = parse_stat(&stat)?;
    Some(Reading {
        policy,
        priority,
        vm_lck_kb: parse_vm_lck(&status)?,
    })
}

/// `(rt_priority, policy)`, fields 40 and 41 of a `stat` line. The command name (field 2)
/// may hold spaces and parentheses, so fields are counted after its last `)`.
fn parse_stat(text: &str) -> Option<(i32, i32)> {
    let rest = &text[text.rfind(')')? + 1..];
    let mut fields = rest.split_ascii_whitespace().skip(40 - 3);
    let priority = fields.next()?.parse().ok()?;
    let policy = fields.next()?.parse().ok()?;
    Some((priority, policy))
}

/// `VmLck:  1234 kB` of a `status` file, in kB.
fn parse_vm_lck(text: &str) -> Option<u64> {
    text.lines()
        .find_map(|l| l.strip_prefix("VmLck:"))
        .and_then(|v| v.trim().strip_suffix("kB"))
        .and_then(|v| v.trim().parse().ok())
}

/// A change of the RT thread's state during the run.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Change {
    /// `policy`, `priority` or `memory`.
    pub what: String,
    /// What setup established (`fifo`, `80`, `locked`).
    pub from: String,
    /// What was read (`other`, `0`, `not locked (VmLck 0 kB)`).
    pub to: String,
    /// The cycles the run had completed when the change was first seen (read about once a
    /// second, so the change happened at most that long before).
    pub step: u64,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {} -> {} (first seen at step {})",
            self.what, self.from, self.to, self.step
        )
    }
}

/// The logger's side: when to read next and what changed.
#[derive(Debug)]
pub struct Watch<'a> {
    expected: &'a Expected,
    next: Option<Instant>,
    changes: Vec<Change>,
}

impl<'a> Watch<'a> {
    /// A watch of what `expected` will hold.
    pub fn new(expected: &'a Expected) -> Self {
        Watch {
            expected,
            next: None,
            changes: Vec::new(),
        }
    }

    /// Reads the RT thread's state when a reading is due (the first as soon as the RT thread
    /// has published its state and started its loop, then every [`INTERVAL`]) and records
    /// what differs from what setup established, once per kind.
    pub fn poll(&mut self, status: &Status) {
        let now = Instant::now();
        if self.next.is_some_and(|t| now < t) || !self.expected.armed.load(Ordering::Acquire) {
            return;
        }
        let tid = status.rt_tid.load(Ordering::Relaxed);
        if tid == 0 {
            return;
        }
        self.next = Some(now + INTERVAL);
        let step = status.cycles.load(Ordering::Relaxed);
        if let Some(r) = read(tid) {
            self.compare(r, step);
        }
    }

    /// Records each difference of `r` from the expected state that is not recorded yet.
    fn compare(&mut self, r: Reading, step: u64) {
        let e = self.expected;
        let policy = e.policy.load(Ordering::Relaxed);
        let priority = e.priority.load(Ordering::Relaxed);
        let locked = e.locked.load(Ordering::Relaxed);
        let locked_text = |l: bool| if l { "locked" } else { "not locked" };
        let found = [
            (
                "policy",
                r.policy != policy,
                policy_name(policy),
                policy_name(r.policy),
            ),
            (
                "priority",
                r.priority != priority,
                priority.to_string(),
                r.priority.to_string(),
            ),
            (
                "memory",
                (r.vm_lck_kb > 0) != locked,
                locked_text(locked).to_string(),
                format!(
                    "{} (VmLck {} kB)",
                    locked_text(r.vm_lck_kb > 0),
                    r.vm_lck_kb
                ),
            ),
        ];
        for (what, differs, from, to) in found {
            if differs && !self.changes.iter().any(|c| c.what == what) {
                self.changes.push(Change {
                    what: what.to_string(),
                    from,
                    to,
                    step,
                });
            }
        }
    }

    /// The changes seen, in the order they were seen.
    pub fn changes(self) -> Vec<Change> {
        self.changes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `stat` line of a thread named `rt (x) y` under SCHED_FIFO 80 (policy 1).
    const STAT: &str = "4242 (rt (x) y) S 1 4242 4242 0 -1 4194368 120 0 0 0 5 3 0 0 -81 0 \
        3 0 12345 1000000 200 18446744073709551615 1 1 0 0 0 0 0 0 0 0 0 0 17 1 80 1 0 0 0 \
        0 0 0 0 0 0 0 0\n";

    #[test]
    fn stat_fields_count_after_the_last_parenthesis() {
        assert_eq!(parse_stat(STAT), Some((80, 1)));
        assert_eq!(parse_stat("1 (x) S 1"), None);
    }

    #[test]
    fn vm_lck_in_kb() {
        let status = "Name:\trt-runner\nVmLck:\t   10244 kB\nVmPin:\t       0 kB\n";
        assert_eq!(parse_vm_lck(status), Some(10244));
        assert_eq!(parse_vm_lck("VmLck:\t0 kB\n"), Some(0));
        assert_eq!(parse_vm_lck("Name:\tx\n"), None);
    }

    #[test]
    fn the_first_change_of_each_kind_is_kept_with_its_step() {
        let e = Expected::default();
        e.publish("fifo", 80, true);
        let mut w = Watch::new(&e);
        let same = Reading {
            policy: 1,
            priority: 80,
            vm_lck_kb: 4096,
        };
        w.compare(same, 10);
        assert!(w.changes.is_empty());
        w.compare(
            Reading {
                vm_lck_kb: 0,
                ..same
            },
            2000,
        );
        w.compare(
            Reading {
                policy: 0,
                priority: 0,
                vm_lck_kb: 0,
            },
            3000,
        );
        // Seen again later: still the first sighting.
        w.compare(
            Reading {
                vm_lck_kb: 0,
                ..same
            },
            4000,
        );
        let text: Vec<String> = w.changes().iter().map(Change::to_string).collect();
        assert_eq!(
            text,
            [
                "memory locked -> not locked (VmLck 0 kB) (first seen at step 2000)",
                "policy fifo -> other (first seen at step 3000)",
                "priority 80 -> 0 (first seen at step 3000)",
            ]
        );
    }

    #[test]
    fn this_thread_can_be_read() {
        let r = read(rt_core::os::gettid() as i64).expect("this thread's stat and status");
        assert!(POLICIES.iter().any(|(n, _)| *n == r.policy), "{r:?}");
    }
}
