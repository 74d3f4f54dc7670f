//! Memory and privileges: transparent huge pages, the memory-lock and real-time priority
//! limits, and capabilities.

use serde_json::{json, Value};

use crate::run::host::{self, Host, Limit, CAP_IPC_LOCK, CAP_SYS_NICE};

use super::{Check, Status};

const THP: &str = "sys/kernel/mm/transparent_hugepage/enabled";

pub(super) fn hugepages(host: &Host) -> Check {
    let Some(text) = host.read_trim(THP) else {
        return Check::new("transparent hugepages", Status::NotApplicable, "no THP")
            .from(host, &[THP]);
    };
    let mode = text
        .split_once('[')
        .and_then(|(_, r)| r.split_once(']'))
        .map_or(text.as_str(), |(m, _)| m)
        .to_string();
    let c = if mode == "always" {
        Check::new(
            "transparent hugepages",
            Status::Warn,
            "always (page faults and khugepaged may compact memory under the cycle)",
        )
        .fix(format!(
            "echo madvise > {} (root), or transparent_hugepage=madvise on the kernel command line",
            host.show(THP)
        ))
    } else {
        Check::new("transparent hugepages", Status::Ok, mode.clone())
    };
    c.from(host, &[THP]).value("mode", json!(mode))
}

/// A run locks all its memory; the RT thread's stack alone is 16 MiB.
const MEMLOCK_NEEDED: u64 = 64 << 20;

/// A resource limit's check: `ok` with `cap` effective, else `grade(limit)` gives the status
/// and the words after what was read; `warn` and `fail` get the limits.conf line `conf`
/// (with `hint`, before it) or the `setcap` command as the fix.
struct LimitCheck {
    name: &'static str,
    which: fn(&host::Limits) -> host::SoftHard,
    show: fn(Limit) -> String,
    cap: (u32, &'static str),
    conf: &'static str,
}

impl LimitCheck {
    fn run(
        &self,
        host: &Host,
        grade: impl FnOnce(host::SoftHard) -> (Status, String, Option<String>),
    ) -> Check {
        let from = [host::LIMITS_FILE, host::STATUS_FILE];
        let (Some(l), proc_) = (host::limits(host), host::process(host)) else {
            return Check::new(self.name, Status::NotApplicable, "not readable").from(host, &from);
        };
        let lim = (self.which)(&l);
        let read = format!(
            "soft {}, hard {}",
            (self.show)(lim.soft),
            (self.show)(lim.hard)
        );
        let c = if proc_.is_some_and(|p| p.has(self.cap.0)) {
            Check::new(
                self.name,
                Status::Ok,
                format!("{read}; {} lifts it", self.cap.1),
            )
        } else {
            let (status, words, hint) = grade(lim);
            let c = Check::new(self.name, status, format!("{read}{words}"));
            if matches!(status, Status::Warn | Status::Fail) {
                c.fix(format!(
                    "{}`{}` in /etc/security/limits.conf for a group you are in (then log in again), or `{}`",
                    hint.map(|h| h + ", or ").unwrap_or_default(),
                    self.conf,
                    host::setcap_command()
                ))
            } else {
                c
            }
        };
        c.from(host, &from)
            .value("soft", limit_json(lim.soft))
            .value("hard", limit_json(lim.hard))
    }
}

pub(super) fn memlock(host: &Host) -> Check {
    LimitCheck {
        name: "memlock limit",
        which: |l| l.memlock,
        show: Limit::bytes,
        cap: (CAP_IPC_LOCK, "CAP_IPC_LOCK"),
        conf: "@realtime - memlock unlimited",
    }
    .run(host, |m| {
        if m.hard == Limit::Unlimited {
            (
                Status::Ok,
                "; a run raises the soft limit to the hard one".into(),
                None,
            )
        } else if m.hard.at_least(MEMLOCK_NEEDED) {
            (
                Status::Warn,
                ": mlockall works only while the run maps less".into(),
                None,
            )
        } else {
            (
                Status::Fail,
                ": mlockall of a run fails (the RT thread's stack alone is 16 MiB)".into(),
                None,
            )
        }
    })
}

fn limit_json(l: Limit) -> Value {
    match l {
        Limit::Unlimited => json!("unlimited"),
        Limit::Value(v) => json!(v),
    }
}

pub(super) fn rtprio(host: &Host, priority: u64) -> Check {
    LimitCheck {
        name: "rtprio limit",
        which: |l| l.rtprio,
        show: Limit::number,
        cap: (CAP_SYS_NICE, "CAP_SYS_NICE"),
        conf: "@realtime - rtprio 99",
    }
    .run(host, |r| {
        let hard = r.hard.number();
        if r.hard.at_least(priority) {
            (
                Status::Ok,
                format!(": SCHED_FIFO up to priority {hard} is allowed"),
                None,
            )
        } else if r.hard.at_least(1) {
            (
                Status::Warn,
                format!(": SCHED_FIFO only up to priority {hard}, below {priority}"),
                Some(format!("[realtime] priority = {hard} or less")),
            )
        } else {
            (Status::Fail, ": no SCHED_FIFO at all".into(), None)
        }
    })
}

pub(super) fn capabilities(host: &Host) -> Check {
    let from = [host::STATUS_FILE, host::LIMITS_FILE];
    let Some(p) = host::process(host) else {
        return Check::new("capabilities", Status::NotApplicable, "not readable").from(host, &from);
    };
    let l = host::limits(host);
    // A capability is needed where its limit check fails: no SCHED_FIFO at all, or too
    // little lockable memory for a run.
    let caps = [
        (
            CAP_SYS_NICE,
            "CAP_SYS_NICE",
            l.is_some_and(|l| l.rtprio.hard.at_least(1)),
        ),
        (
            CAP_IPC_LOCK,
            "CAP_IPC_LOCK",
            l.is_some_and(|l| l.memlock.hard.at_least(MEMLOCK_NEEDED)),
        ),
    ];
    let missing: Vec<&str> = caps.iter().filter(|c| !p.has(c.0)).map(|c| c.1).collect();
    let needed: Vec<&str> = caps
        .iter()
        .filter(|c| !p.has(c.0) && !c.2)
        .map(|c| c.1)
        .collect();
    let c = if missing.is_empty() {
        Check::new(
            "capabilities",
            Status::Ok,
            format!("CAP_SYS_NICE and CAP_IPC_LOCK effective (uid {})", p.uid),
        )
    } else if needed.is_empty() {
        Check::new(
            "capabilities",
            Status::Ok,
            format!(
                "no {} (uid {}), but the limits allow what it gives",
                missing.join(", "),
                p.uid
            ),
        )
    } else {
        Check::new(
            "capabilities",
            Status::Fail,
            format!(
                "no {} (uid {}) and the limits do not allow it either",
                needed.join(", "),
                p.uid
            ),
        )
        .fix(format!("`{}`, or run as root", host::setcap_command()))
    };
    c.from(host, &from)
        .value("cap_eff", json!(format!("{:016x}", p.cap_eff)))
        .value("missing", json!(missing))
}
