//! Is this target ready for a control cycle, and what to change: the checks of
//! `rt-runner doctor` (the subcommand itself is `commands/doctor.rs`).
//!
//! Each check reads the machine's files through a [`Host`], so that a test can point it at a
//! fixture tree, and says `ok`, `warn`, `fail` or `n/a`, what it read and from where, and the
//! fix. Only the steal-time sample takes time (it sleeps between two reads of `/proc/stat`);
//! everything else reads a few small files.

mod cpu;
mod kernel;
mod limits;
mod virt;

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Serialize;
use serde_json::Value;

use crate::run::host::{self, Host};

use cpu::{cstates, governor, irqs, isolation, smt};
use kernel::{clocksource, preemption, throttling};
use limits::{capabilities, hugepages, memlock, rtprio};
use virt::virtualization;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_stops_at_the_init_arguments() {
        let scratch = rt_offline::scratch::Scratch::new("runner-cmdline").unwrap();
        let dir = scratch.path();
        std::fs::create_dir_all(dir.join("proc")).unwrap();
        std::fs::write(
            dir.join("proc/cmdline"),
            "quiet isolcpus=managed_irq,domain,2-3 preempt=none preempt=full -- preempt=none\n",
        )
        .unwrap();
        let c = Cmdline::read(&Host::new(dir));
        assert_eq!(c.get("preempt"), Some("full"));
        assert_eq!(c.cpus("isolcpus"), Some(vec![2, 3]));
        assert_eq!(c.get("nohz_full"), None);
    }
}
