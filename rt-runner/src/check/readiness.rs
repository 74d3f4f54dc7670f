//! Is this target ready for a control cycle, and what to change: the checks of
//! `rt-runner doctor` (the subcommand itself is `commands/doctor.rs`).
//!
//! Each check reads the machine's files through a [`Host`], so that a test can point it at a
//! fixture tree, and says `ok`, `warn`, `fail` or `n/a`, what it read and from where, and the
//! fix. Only the steal-time sample takes time (it sleeps between two reads of `/proc/stat`);
//! everything else reads a few small files.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Serialize;
use serde_json::{json, Value};

use crate::run::host::{self, Host, Limit, CAP_IPC_LOCK, CAP_SYS_NICE};

/// The outcome of one check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Status {
    /// Nothing to change.
    #[serde(rename = "ok")]
    Ok,
    /// Not applicable on this machine.
    #[serde(rename = "n/a")]
    NotApplicable,
    /// Works, but costs latency or determinism.
    #[serde(rename = "warn")]
    Warn,
    /// Must change for a control cycle.
    #[serde(rename = "fail")]
    Fail,
}

impl Status {
    /// `ok`, `warn`, `fail`, `n/a`.
    pub fn word(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::NotApplicable => "n/a",
            Status::Warn => "warn",
            Status::Fail => "fail",
        }
    }
}

/// One check's line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// What is checked: `preemption`, `clocksource`, ...
    pub name: &'static str,
    /// The outcome.
    pub status: Status,
    /// What was read, in words.
    pub read: String,
    /// The files it was read from.
    pub from: Vec<String>,
    /// What to change (for `warn` and `fail`).
    pub fix: Option<String>,
    /// The figures read, for scripts.
    pub values: BTreeMap<&'static str, Value>,
}

impl Check {
    fn new(name: &'static str, status: Status, read: impl Into<String>) -> Self {
        Check {
            name,
            status,
            read: read.into(),
            from: Vec::new(),
            fix: None,
            values: BTreeMap::new(),
        }
    }

    fn from(mut self, host: &Host, rels: &[&str]) -> Self {
        self.from.extend(rels.iter().map(|r| host.show(r)));
        self
    }

    fn fix(mut self, fix: impl Into<String>) -> Self {
        self.fix = Some(fix.into());
        self
    }

    fn value(mut self, key: &'static str, v: Value) -> Self {
        self.values.insert(key, v);
        self
    }
}

/// The final line: the worst status and the counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// `ok` (ready), `warn` (ready, with warnings) or `fail` (not ready).
    pub status: Status,
    /// The verdict in words.
    pub text: String,
    /// Checks that failed.
    pub fail: usize,
    /// Checks that warned.
    pub warn: usize,
}

/// All checks for one CPU.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Readiness {
    /// The RT CPU the checks are about.
    pub cpu: usize,
    /// One per check, in the order printed.
    pub checks: Vec<Check>,
    /// The final line.
    pub verdict: Verdict,
}

/// What the checks are asked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Options {
    /// The RT CPU (default: the last online CPU, as `rt-runner run` picks).
    pub cpu: Option<usize>,
    /// How long to sample steal time (0: no sample).
    pub steal_sample: Duration,
    /// The RT priority to check the rtprio limit against (rt-runner's default 80).
    pub priority: u64,
}

/// The online CPUs.
const ONLINE: &str = "sys/devices/system/cpu/online";

/// Runs every check. Fails only when `cpu` is not an online CPU.
pub fn check(host: &Host, opts: &Options) -> Result<Readiness, String> {
    let online = host
        .read(ONLINE)
        .and_then(|s| host::parse_cpu_list(&s))
        .unwrap_or_default();
    let cpu = match opts.cpu {
        Some(c) if !online.is_empty() && !online.contains(&c) => {
            return Err(format!(
                "--cpu {c}: CPU {c} is not online (online: {}, {})",
                host::cpu_list(&online),
                host.show(ONLINE)
            ))
        }
        Some(c) => c,
        None => online.last().copied().unwrap_or(0),
    };
    let cmdline = Cmdline::read(host);
    let checks = vec![
        preemption(host, &cmdline),
        clocksource(host),
        throttling(host),
        isolation(host, &cmdline, cpu, &online),
        smt(host, cpu),
        irqs(host, cpu),
        governor(host, cpu),
        cstates(host, cpu),
        hugepages(host),
        memlock(host),
        rtprio(host, opts.priority),
        capabilities(host),
        virtualization(host, cpu, opts.steal_sample),
    ];
    let count = |s| checks.iter().filter(|c| c.status == s).count();
    let (fail, warn) = (count(Status::Fail), count(Status::Warn));
    let names = |s| {
        checks
            .iter()
            .filter(|c| c.status == s)
            .map(|c| c.name)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let (status, text) = if fail > 0 {
        (
            Status::Fail,
            format!(
                "not ready for a control cycle on CPU {cpu}: {fail} to fix ({}){}",
                names(Status::Fail),
                if warn > 0 {
                    format!(", {warn} to consider ({})", names(Status::Warn))
                } else {
                    String::new()
                }
            ),
        )
    } else if warn > 0 {
        (
            Status::Warn,
            format!(
                "ready for a control cycle on CPU {cpu}, with {warn} to consider ({})",
                names(Status::Warn)
            ),
        )
    } else {
        (
            Status::Ok,
            format!("ready for a control cycle on CPU {cpu}"),
        )
    };
    Ok(Readiness {
        cpu,
        checks,
        verdict: Verdict {
            status,
            text,
            fail,
            warn,
        },
    })
}

/// The kernel command line, without what follows `--` (the init process's arguments).
struct Cmdline {
    params: Vec<String>,
}

const CMDLINE: &str = "proc/cmdline";

impl Cmdline {
    fn read(host: &Host) -> Self {
        let text = host.read(CMDLINE).unwrap_or_default();
        let params = text
            .split_whitespace()
            .take_while(|w| *w != "--")
            .map(str::to_string)
            .collect();
        Cmdline { params }
    }

    /// The value of `key=` (the last one, as the kernel takes it).
    fn get(&self, key: &str) -> Option<&str> {
        self.params
            .iter()
            .rev()
            .find_map(|p| p.strip_prefix(key)?.strip_prefix('='))
    }

    /// The CPUs of a CPU-list parameter, leaving out flags (`isolcpus=managed_irq,domain,3`).
    fn cpus(&self, key: &str) -> Option<Vec<usize>> {
        let v = self.get(key)?;
        let list: Vec<&str> = v
            .split(',')
            .filter(|p| p.starts_with(|c: char| c.is_ascii_digit()))
            .collect();
        host::parse_cpu_list(&list.join(","))
    }
}

const VERSION: &str = "proc/sys/kernel/version";
const REALTIME: &str = "sys/kernel/realtime";
const DEBUG_PREEMPT: &str = "sys/kernel/debug/sched/preempt";

fn preemption(host: &Host, cmdline: &Cmdline) -> Check {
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

fn clocksource(host: &Host) -> Check {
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

fn throttling(host: &Host) -> Check {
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

const ISOLATED: &str = "sys/devices/system/cpu/isolated";
const NOHZ_FULL: &str = "sys/devices/system/cpu/nohz_full";

fn isolation(host: &Host, cmdline: &Cmdline, cpu: usize, online: &[usize]) -> Check {
    let from = [CMDLINE, ISOLATED, NOHZ_FULL];
    if online.len() == 1 {
        return Check::new(
            "cpu isolation",
            Status::NotApplicable,
            "one CPU: nothing to isolate it from",
        )
        .from(host, &from);
    }
    let sys = |rel| host.read(rel).and_then(|s| host::parse_cpu_list(&s));
    let isolcpus = cmdline
        .cpus("isolcpus")
        .or_else(|| sys(ISOLATED))
        .unwrap_or_default();
    let nohz = cmdline
        .cpus("nohz_full")
        .or_else(|| sys(NOHZ_FULL))
        .unwrap_or_default();
    // nohz_full CPUs are also RCU callback-offloaded.
    let mut nocbs = cmdline.cpus("rcu_nocbs").unwrap_or_default();
    nocbs.extend(&nohz);
    let has = [
        ("isolcpus", isolcpus.contains(&cpu)),
        ("nohz_full", nohz.contains(&cpu)),
        ("rcu_nocbs", nocbs.contains(&cpu)),
    ];
    let missing: Vec<&str> = has.iter().filter(|(_, h)| !h).map(|(n, _)| *n).collect();
    let got: Vec<&str> = has.iter().filter(|(_, h)| *h).map(|(n, _)| *n).collect();
    let c = if missing.is_empty() {
        Check::new(
            "cpu isolation",
            Status::Ok,
            format!("CPU {cpu} is in isolcpus, nohz_full and rcu_nocbs"),
        )
    } else {
        Check::new(
            "cpu isolation",
            Status::Warn,
            format!(
                "CPU {cpu} is not in {}{} (it shares its time with every other task, the scheduler tick and RCU callbacks)",
                missing.join(", "),
                if got.is_empty() {
                    String::new()
                } else {
                    format!("; it is in {}", got.join(", "))
                }
            ),
        )
        .fix(format!(
            "add {} to the kernel command line (GRUB_CMDLINE_LINUX in /etc/default/grub, then update-grub and reboot)",
            missing
                .iter()
                .map(|m| format!("{m}={cpu}"))
                .collect::<Vec<_>>()
                .join(" ")
        ))
    };
    c.from(host, &from)
        .value("isolcpus", json!(has[0].1))
        .value("nohz_full", json!(has[1].1))
        .value("rcu_nocbs", json!(has[2].1))
}

fn smt(host: &Host, cpu: usize) -> Check {
    let rel = format!("sys/devices/system/cpu/cpu{cpu}/topology/thread_siblings_list");
    let Some(list) = host.read(&rel).and_then(|s| host::parse_cpu_list(&s)) else {
        return Check::new("smt siblings", Status::NotApplicable, "no CPU topology")
            .from(host, &[&rel]);
    };
    let others: Vec<usize> = list.into_iter().filter(|&c| c != cpu).collect();
    let c = if others.is_empty() {
        Check::new(
            "smt siblings",
            Status::Ok,
            format!("CPU {cpu} has its core to itself"),
        )
    } else {
        Check::new(
            "smt siblings",
            Status::Warn,
            format!(
                "CPU {cpu} shares its core with CPU {} (what runs there slows the RT thread)",
                host::cpu_list(&others)
            ),
        )
        .fix(format!(
            "keep CPU {} idle too (isolate it with CPU {cpu}), or turn SMT off: nosmt on the kernel command line, or echo off > /sys/devices/system/cpu/smt/control",
            host::cpu_list(&others)
        ))
    };
    c.from(host, &[&rel]).value("siblings", json!(others))
}

const INTERRUPTS: &str = "proc/interrupts";

fn irqs(host: &Host, cpu: usize) -> Check {
    let from = ["proc/irq/*/smp_affinity_list", INTERRUPTS];
    let Ok(dir) = std::fs::read_dir(host.path("proc/irq")) else {
        return Check::new("irq affinity", Status::NotApplicable, "no /proc/irq").from(host, &from);
    };
    let mut hit: Vec<u32> = dir
        .filter_map(|e| {
            let e = e.ok()?;
            let irq: u32 = e.file_name().to_str()?.parse().ok()?;
            let list = std::fs::read_to_string(e.path().join("smp_affinity_list")).ok()?;
            host::parse_cpu_list(&list)?.contains(&cpu).then_some(irq)
        })
        .collect();
    hit.sort_unstable();
    // Names from /proc/interrupts: "  26:   0   2  IO-APIC   4-edge   ttyS0".
    let names: BTreeMap<u32, String> = host
        .read(INTERRUPTS)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| {
            let (n, rest) = l.trim_start().split_once(':')?;
            Some((n.parse().ok()?, rest.split_whitespace().last()?.to_string()))
        })
        .collect();
    let shown: Vec<String> = hit
        .iter()
        .take(8)
        .map(|i| match names.get(i) {
            Some(n) => format!("{i} ({n})"),
            None => i.to_string(),
        })
        .collect();
    let c = if hit.is_empty() {
        Check::new(
            "irq affinity",
            Status::Ok,
            format!("no device IRQ may be routed to CPU {cpu}"),
        )
    } else {
        Check::new(
            "irq affinity",
            Status::Warn,
            format!(
                "{} IRQs may interrupt CPU {cpu}: {}{}",
                hit.len(),
                shown.join(", "),
                if hit.len() > shown.len() {
                    format!(" and {} more", hit.len() - shown.len())
                } else {
                    String::new()
                }
            ),
        )
        .fix(format!(
            "route them to other CPUs: irqaffinity=<the other CPUs> on the kernel command line, or as root echo <the other CPUs> > /proc/irq/N/smp_affinity_list for each; tell irqbalance to leave CPU {cpu} alone (IRQBALANCE_BANNED_CPULIST={cpu})"
        ))
    };
    c.from(host, &from).value("irqs", json!(hit))
}

fn governor(host: &Host, cpu: usize) -> Check {
    let rel = format!("sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_governor");
    let Some(g) = host.read_trim(&rel) else {
        return Check::new(
            "cpufreq governor",
            Status::NotApplicable,
            format!("no cpufreq for CPU {cpu} (a VM, or the firmware sets the frequency)"),
        )
        .from(host, &[&rel]);
    };
    let c = if g == "performance" {
        Check::new("cpufreq governor", Status::Ok, "performance")
    } else {
        Check::new(
            "cpufreq governor",
            Status::Warn,
            format!("{g} (the frequency changes under the cycle: its run time varies)"),
        )
        .fix(format!(
            "cpupower frequency-set -g performance, or echo performance > {}",
            host.show(&rel)
        ))
    };
    c.from(host, &[&rel]).value("governor", json!(g))
}

const DMA_LATENCY: &str = "dev/cpu_dma_latency";

fn cstates(host: &Host, cpu: usize) -> Check {
    let states_dir = format!("sys/devices/system/cpu/cpu{cpu}/cpuidle");
    let from = [DMA_LATENCY, states_dir.as_str()];
    // The deepest enabled idle state: name and exit latency (µs).
    let mut deepest: Option<(String, u64)> = None;
    for k in 0.. {
        let base = format!("{states_dir}/state{k}");
        let Some(name) = host.read_trim(&format!("{base}/name")) else {
            break;
        };
        let latency: u64 = host
            .read_trim(&format!("{base}/latency"))
            .and_then(|l| l.parse().ok())
            .unwrap_or(0);
        let disabled = host.read_trim(&format!("{base}/disable")).as_deref() == Some("1");
        if !disabled && deepest.as_ref().is_none_or(|(_, l)| latency >= *l) {
            deepest = Some((name, latency));
        }
    }
    let states = match &deepest {
        Some((n, l)) => format!("deepest idle state {n}, exit latency {l} us"),
        None => format!("no cpuidle states for CPU {cpu}"),
    };
    let exit_us = deepest.as_ref().map_or(0, |(_, l)| *l);
    let path = host.path(DMA_LATENCY);
    let opened = std::fs::OpenOptions::new().write(true).open(&path);
    let deep_fix = "processor.max_cstate=1 intel_idle.max_cstate=0 on the kernel command line";
    let c = match opened {
        Ok(_) => Check::new(
            "c-states",
            Status::Ok,
            format!("{} is writable: a run holds it at 0, so the CPU stays out of deep idle states ({states})", host.show(DMA_LATENCY)),
        ),
        Err(e) if path.exists() => {
            let status = if exit_us > 10 { Status::Warn } else { Status::Ok };
            let c = Check::new(
                "c-states",
                status,
                format!("{} not writable ({e}): a run cannot hold it at 0 ({states})", host.show(DMA_LATENCY)),
            );
            if status == Status::Warn {
                c.fix(format!("run as root, or a udev rule: KERNEL==\"cpu_dma_latency\", GROUP=\"realtime\", MODE=\"0660\"; or {deep_fix}"))
            } else {
                c
            }
        }
        Err(_) if exit_us > 10 => Check::new(
            "c-states",
            Status::Warn,
            format!("no {} ({states})", host.show(DMA_LATENCY)),
        )
        .fix(deep_fix),
        Err(_) => Check::new(
            "c-states",
            Status::NotApplicable,
            format!("no {} ({states})", host.show(DMA_LATENCY)),
        ),
    };
    c.from(host, &from)
        .value("deepest_exit_latency_us", json!(exit_us))
}

const THP: &str = "sys/kernel/mm/transparent_hugepage/enabled";

fn hugepages(host: &Host) -> Check {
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

fn memlock(host: &Host) -> Check {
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

fn rtprio(host: &Host, priority: u64) -> Check {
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

fn capabilities(host: &Host) -> Check {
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

const CPUINFO: &str = "proc/cpuinfo";
const STAT: &str = "proc/stat";
const UPTIME: &str = "proc/uptime";
/// `/proc/stat` counts in USER_HZ ticks: 10 ms.
const TICK_MS: u64 = 10;

/// The steal ticks of the `cpu` total line and of `cpuN`.
fn steal_ticks(host: &Host, cpu: usize) -> Option<(u64, u64)> {
    let text = host.read(STAT)?;
    let field = |prefix: &str| {
        text.lines()
            .find(|l| l.split_whitespace().next() == Some(prefix))?
            .split_whitespace()
            .nth(8)?
            .parse::<u64>()
            .ok()
    };
    Some((field("cpu")?, field(&format!("cpu{cpu}"))?))
}

/// How a guest's steal time grades: steal seen on the RT CPU during the sample fails, a
/// hypervisor without it warns.
fn steal_status(hypervisor: bool, sample_ticks_on_cpu: Option<u64>) -> Status {
    match (hypervisor, sample_ticks_on_cpu) {
        (_, Some(t)) if t > 0 => Status::Fail,
        (true, _) => Status::Warn,
        (false, _) => Status::Ok,
    }
}

fn virtualization(host: &Host, cpu: usize, sample: Duration) -> Check {
    let from = [CPUINFO, STAT, UPTIME, "sys/class/dmi/id/sys_vendor"];
    let Some(cpuinfo) = host.read(CPUINFO) else {
        return Check::new("virtualization", Status::NotApplicable, "no CPU flags")
            .from(host, &from);
    };
    let hypervisor = cpuinfo
        .lines()
        .filter(|l| l.starts_with("flags"))
        .any(|l| l.split_whitespace().any(|w| w == "hypervisor"));
    let before = steal_ticks(host, cpu);
    let started = std::time::Instant::now();
    if !sample.is_zero() {
        std::thread::sleep(sample);
    }
    let after = steal_ticks(host, cpu);
    let secs = started.elapsed().as_secs_f64();
    let vendor = ["sys/hypervisor/type", "sys/class/dmi/id/sys_vendor"]
        .iter()
        .find_map(|r| host.read_trim(r).filter(|v| !v.is_empty()));
    let sampled = (!sample.is_zero()).then_some(()).and(before.zip(after));
    let sample_cpu = sampled.map(|(b, a)| a.1.saturating_sub(b.1));
    let sample_all = sampled.map(|(b, a)| a.0.saturating_sub(b.0));
    let uptime_s: Option<f64> = host
        .read(UPTIME)
        .and_then(|u| u.split_whitespace().next()?.parse().ok());
    let mut read = if hypervisor {
        format!(
            "a virtual machine (hypervisor flag in {}{})",
            host.show(CPUINFO),
            vendor
                .as_deref()
                .map(|v| format!("; vendor {v}"))
                .unwrap_or_default()
        )
    } else {
        format!("no hypervisor flag in {}", host.show(CPUINFO))
    };
    match (sample_cpu, sample_all) {
        (Some(c), Some(a)) => read.push_str(&format!(
            "; steal time over a {secs:.1} s sample: {} ms on CPU {cpu}, {} ms on all CPUs (counted in {TICK_MS} ms ticks)",
            c * TICK_MS,
            a * TICK_MS
        )),
        _ => read.push_str("; steal time not sampled"),
    }
    if let (Some(a), Some(up)) = (after.or(before), uptime_s) {
        read.push_str(&format!(
            "; {:.2} s on all CPUs since boot ({up:.0} s ago)",
            (a.0 * TICK_MS) as f64 / 1000.0
        ));
    }
    let status = steal_status(hypervisor, sample_cpu);
    let mut c = Check::new("virtualization", status, read);
    if status != Status::Ok {
        c = c.fix("a VM keeps deadlines only on dedicated host CPUs: pin each vCPU to its own host CPU, isolate those on the host, no overcommit; measure final timing on the target hardware");
    }
    c.from(host, &from)
        .value("hypervisor", json!(hypervisor))
        .value(
            "steal_ms_sample_cpu",
            json!(sample_cpu.map(|t| t * TICK_MS)),
        )
        .value(
            "steal_ms_sample_all",
            json!(sample_all.map(|t| t * TICK_MS)),
        )
        .value("sample_s", json!(secs))
        .value(
            "steal_ms_since_boot",
            json!(after.or(before).map(|a| a.0 * TICK_MS)),
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steal_during_the_sample_fails_a_hypervisor_alone_warns() {
        assert_eq!(steal_status(true, Some(3)), Status::Fail);
        assert_eq!(steal_status(false, Some(1)), Status::Fail);
        assert_eq!(steal_status(true, Some(0)), Status::Warn);
        assert_eq!(steal_status(true, None), Status::Warn);
        assert_eq!(steal_status(false, Some(0)), Status::Ok);
    }

    #[test]
    fn the_command_line_stops_at_the_init_arguments() {
        let dir = std::env::temp_dir().join(format!("rt-runner-cmdline-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("proc")).unwrap();
        std::fs::write(
            dir.join("proc/cmdline"),
            "quiet isolcpus=managed_irq,domain,2-3 preempt=none preempt=full -- preempt=none\n",
        )
        .unwrap();
        let c = Cmdline::read(&Host::new(&dir));
        assert_eq!(c.get("preempt"), Some("full"));
        assert_eq!(c.cpus("isolcpus"), Some(vec![2, 3]));
        assert_eq!(c.get("nohz_full"), None);
        let _ = std::fs::remove_dir_all(dir);
    }
}
