//! The kernel's checks: its preemption model, the clock source, and real-time throttling.

use serde_json::json;

use crate::run::host::{self, Host};

use super::{Check, Cmdline, Status, CMDLINE};

const VERSION: &str = "proc/sys/kernel/version";
const REALTIME: &str = "sys/kernel/realtime";
const DEBUG_PREEMPT: &str = "sys/kernel/debug/sched/preempt";

pub(super) fn preemption(host: &Host, cmdline: &Cmdline) -> Check {
    let Some(version) = host.read_trim(VERSION) else {
        return Check::new("preemption", Status::NotApplicable, "uname -v not readable")
            .from(host, &[VERSION]);
    };
    let words: Vec<&str> = version.split_whitespace().collect();
    let rt_fix = "a PREEMPT_RT kernel (Debian and Ubuntu: linux-image-rt-amd64 / linux-realtime; mainline 6.12+: CONFIG_PREEMPT_RT=y)";
    let is_rt = host.read_trim(REALTIME).as_deref() == Some("1") || words.contains(&"PREEMPT_RT");
    if is_rt {
        return Check::new(
            "preemption",
            Status::Ok,
            format!("PREEMPT_RT (uname -v: {version})"),
        )
        .from(host, &[VERSION, REALTIME])
        .value("model", json!("PREEMPT_RT"));
    }
    if words.contains(&"PREEMPT_DYNAMIC") {
        // /sys/kernel/debug/sched/preempt: "none voluntary (full) lazy", the mode in use.
        let debugfs = host.read_trim(DEBUG_PREEMPT).and_then(|s| {
            let (_, rest) = s.split_once('(')?;
            Some(rest.split_once(')')?.0.to_string())
        });
        let (mode, from): (_, &[&str]) = match (debugfs, cmdline.get("preempt")) {
            (Some(m), _) => (Some(m), &[VERSION, DEBUG_PREEMPT]),
            (None, Some(m)) => (Some(m.to_string()), &[VERSION, CMDLINE]),
            (None, None) => (None, &[VERSION, CMDLINE, DEBUG_PREEMPT]),
        };
        let c = match mode.as_deref() {
            Some("full") | Some("lazy") => Check::new(
                "preemption",
                Status::Warn,
                format!(
                    "PREEMPT_DYNAMIC, mode {} (fully preemptible, not real-time: latencies up to milliseconds under load)",
                    mode.as_deref().unwrap_or_default()
                ),
            )
            .fix(rt_fix),
            Some(m) => Check::new(
                "preemption",
                Status::Fail,
                format!("PREEMPT_DYNAMIC, mode {m} (the kernel preempts only at explicit points)"),
            )
            .fix(format!("boot with preempt=full, or better {rt_fix}")),
            None => Check::new(
                "preemption",
                Status::Warn,
                format!(
                    "PREEMPT_DYNAMIC, mode not known: no preempt= on the kernel command line and {} not readable (debugfs not mounted), so the kernel's build default applies (uname -v: {version})",
                    host.show(DEBUG_PREEMPT)
                ),
            )
            .fix(format!(
                "boot with preempt=full (or mount debugfs to read the mode: mount -t debugfs none /sys/kernel/debug), or better {rt_fix}"
            )),
        };
        return c
            .from(host, from)
            .value("model", json!("PREEMPT_DYNAMIC"))
            .value("mode", json!(mode));
    }
    if words.contains(&"PREEMPT") {
        return Check::new(
            "preemption",
            Status::Warn,
            format!("PREEMPT (fully preemptible, not real-time; uname -v: {version})"),
        )
        .from(host, &[VERSION])
        .fix(rt_fix)
        .value("model", json!("PREEMPT"));
    }
    Check::new(
        "preemption",
        Status::Fail,
        format!("no PREEMPT in uname -v ({version}): voluntary or no preemption"),
    )
    .from(host, &[VERSION])
    .fix(rt_fix)
    .value("model", json!("none or voluntary"))
}

const CLOCKSOURCE: &str = "sys/devices/system/clocksource/clocksource0/current_clocksource";
const CLOCKSOURCES: &str = "sys/devices/system/clocksource/clocksource0/available_clocksource";

pub(super) fn clocksource(host: &Host) -> Check {
    let Some(cur) = host.read_trim(CLOCKSOURCE) else {
        return Check::new("clocksource", Status::NotApplicable, "not readable")
            .from(host, &[CLOCKSOURCE]);
    };
    let avail = host.read_trim(CLOCKSOURCES).unwrap_or_default();
    let fast = [
        "tsc",
        "kvm-clock",
        "arch_sys_counter",
        "hyperv_clocksource_tsc_page",
        "xen",
    ];
    let c = if fast.contains(&cur.as_str()) {
        Check::new(
            "clocksource",
            Status::Ok,
            format!("{cur} (read in user space through the vDSO)"),
        )
    } else if cur.contains("jiffies") {
        Check::new(
            "clocksource",
            Status::Fail,
            format!("{cur} (a 1-10 ms tick: no precise time)"),
        )
        .fix("a hardware clocksource: clocksource=tsc on the kernel command line")
    } else {
        let better = avail
            .split_whitespace()
            .find(|a| fast.contains(a))
            .map(|a| {
                format!(
                    "echo {a} > {} (root), or clocksource={a} on the kernel command line",
                    host.show(CLOCKSOURCE)
                )
            })
            .unwrap_or_else(|| {
                "none of the fast clocksources is available here (available: see the file)".into()
            });
        Check::new(
            "clocksource",
            Status::Warn,
            format!("{cur} (no vDSO: every clock read is a system call; available: {avail})"),
        )
        .fix(better)
    };
    c.from(host, &[CLOCKSOURCE, CLOCKSOURCES])
        .value("current", json!(cur))
}

pub(super) fn throttling(host: &Host) -> Check {
    let from = [host::RT_RUNTIME_FILE, host::RT_PERIOD_FILE];
    let Some(t) = host::throttling(host) else {
        return Check::new("rt throttling", Status::NotApplicable, "not readable")
            .from(host, &from);
    };
    let off = "sysctl kernel.sched_rt_runtime_us=-1 turns it off";
    let c = if !t.is_on() {
        Check::new(
            "rt throttling",
            Status::Ok,
            format!(
                "off (sched_rt_runtime_us {}, sched_rt_period_us {})",
                t.sched_rt_runtime_us, t.sched_rt_period_us
            ),
        )
    } else if t.sched_rt_runtime_us == 0 {
        Check::new(
            "rt throttling",
            Status::Fail,
            "sched_rt_runtime_us 0: RT threads get no CPU time at all",
        )
        .fix(format!(
            "sysctl kernel.sched_rt_runtime_us=950000 (the Linux default), or -1; {off}"
        ))
    } else if t.sched_rt_runtime_us * 10 >= t.sched_rt_period_us * 9 {
        Check::new(
            "rt throttling",
            Status::Ok,
            format!(
                "on: RT threads get {} of every {} us; it stops only a cycle that runs {:.2} s of a {:.2} s period without sleeping (a run reports it then; {off})",
                t.sched_rt_runtime_us,
                t.sched_rt_period_us,
                t.runtime_ns() as f64 / 1e9,
                t.period_ns() as f64 / 1e9
            ),
        )
    } else {
        Check::new(
            "rt throttling",
            Status::Warn,
            format!(
                "on: RT threads get only {} of every {} us ({} %)",
                t.sched_rt_runtime_us,
                t.sched_rt_period_us,
                t.sched_rt_runtime_us * 100 / t.sched_rt_period_us.max(1)
            ),
        )
        .fix(format!(
            "sysctl kernel.sched_rt_runtime_us=950000 (the Linux default); {off}"
        ))
    };
    c.from(host, &from)
        .value("sched_rt_runtime_us", json!(t.sched_rt_runtime_us))
        .value("sched_rt_period_us", json!(t.sched_rt_period_us))
}
