//! What the machine offers a control cycle, read from its files under a root path: the
//! process's limits and capabilities, RT throttling, CPU lists. `rt-runner doctor` reads
//! everything through a [`Host`], so that a test can point it at a fixture tree; a run
//! reads the same files under `/` to explain what it could not get, with the fix.

use std::io;
use std::path::{Path, PathBuf};

/// The machine's files under a root folder (`/` for this machine).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Host {
    root: PathBuf,
}

impl Host {
    /// The files under `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Host { root: root.into() }
    }

    /// This machine.
    pub fn system() -> Self {
        Host::new("/")
    }

    /// The path of `rel` (written like `proc/cmdline`) under the root.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// The path of `rel` for messages: `/proc/cmdline` on this machine, the fixture path
    /// under another root.
    pub fn show(&self, rel: &str) -> String {
        self.path(rel).display().to_string()
    }

    /// The contents of `rel`, if it can be read.
    pub fn read(&self, rel: &str) -> Option<String> {
        std::fs::read_to_string(self.path(rel)).ok()
    }

    /// The contents of `rel`, trimmed, if it can be read.
    pub fn read_trim(&self, rel: &str) -> Option<String> {
        self.read(rel).map(|s| s.trim().to_string())
    }

    /// Whether the root is this machine's `/`.
    pub fn is_system(&self) -> bool {
        self.root == Path::new("/")
    }
}

/// A resource limit's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// No limit.
    Unlimited,
    /// A value (bytes for memlock, a priority for rtprio).
    Value(u64),
}

impl Limit {
    fn parse(s: &str) -> Option<Limit> {
        if s == "unlimited" {
            Some(Limit::Unlimited)
        } else {
            s.parse().ok().map(Limit::Value)
        }
    }

    /// Whether the limit is at least `n`.
    pub fn at_least(self, n: u64) -> bool {
        match self {
            Limit::Unlimited => true,
            Limit::Value(v) => v >= n,
        }
    }

    /// The limit as bytes in words: `8 MiB`, `unlimited`.
    pub fn bytes(self) -> String {
        match self {
            Limit::Unlimited => "unlimited".into(),
            Limit::Value(v) => bytes(v),
        }
    }

    /// The limit as a number: `0`, `unlimited`.
    pub fn number(self) -> String {
        match self {
            Limit::Unlimited => "unlimited".into(),
            Limit::Value(v) => v.to_string(),
        }
    }
}

/// A byte count in words: `512 B`, `64 KiB`, `8 MiB`, `1.5 GiB`.
pub fn bytes(v: u64) -> String {
    const K: u64 = 1024;
    let (unit, div) = if v >= K * K * K {
        ("GiB", K * K * K)
    } else if v >= K * K {
        ("MiB", K * K)
    } else if v >= K {
        ("KiB", K)
    } else {
        return format!("{v} B");
    };
    if v.is_multiple_of(div) {
        format!("{} {unit}", v / div)
    } else {
        format!("{:.1} {unit}", v as f64 / div as f64)
    }
}

/// A soft and a hard limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoftHard {
    /// What applies now.
    pub soft: Limit,
    /// What the process may raise the soft limit to.
    pub hard: Limit,
}

/// The process's limits that real time needs, from `proc/self/limits`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// RLIMIT_MEMLOCK (bytes).
    pub memlock: SoftHard,
    /// RLIMIT_RTPRIO.
    pub rtprio: SoftHard,
}

/// The file the limits come from.
pub const LIMITS_FILE: &str = "proc/self/limits";

/// Reads [`Limits`] from `proc/self/limits` (`Max locked memory  8388608  8388608  bytes`).
pub fn limits(host: &Host) -> Option<Limits> {
    let text = host.read(LIMITS_FILE)?;
    let get = |name: &str| {
        let rest = text.lines().find_map(|l| l.strip_prefix(name))?;
        let mut it = rest.split_whitespace();
        Some(SoftHard {
            soft: Limit::parse(it.next()?)?,
            hard: Limit::parse(it.next()?)?,
        })
    };
    Some(Limits {
        memlock: get("Max locked memory")?,
        rtprio: get("Max realtime priority")?,
    })
}

/// CAP_IPC_LOCK: lock memory beyond RLIMIT_MEMLOCK.
pub const CAP_IPC_LOCK: u32 = 14;
/// CAP_SYS_NICE: real-time policies beyond RLIMIT_RTPRIO.
pub const CAP_SYS_NICE: u32 = 23;

/// The file the capabilities and the process's sizes come from.
pub const STATUS_FILE: &str = "proc/self/status";

/// The process's effective capabilities and user, from `proc/self/status`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Process {
    /// The effective capability set (`CapEff`).
    pub cap_eff: u64,
    /// The effective user id.
    pub uid: u32,
    /// The virtual memory size (`VmSize`), bytes.
    pub vm_size: Option<u64>,
}

impl Process {
    /// Whether capability `cap` is effective.
    pub fn has(&self, cap: u32) -> bool {
        self.cap_eff >> cap & 1 == 1
    }
}

/// Reads [`Process`] from `proc/self/status`.
pub fn process(host: &Host) -> Option<Process> {
    let text = host.read(STATUS_FILE)?;
    let field = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .map(str::trim)
    };
    Some(Process {
        cap_eff: u64::from_str_radix(field("CapEff:")?, 16).ok()?,
        uid: field("Uid:")?.split_whitespace().nth(1)?.parse().ok()?,
        vm_size: field("VmSize:")
            .and_then(|v| v.strip_suffix("kB"))
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map(|kb| kb * 1024),
    })
}

pub use crate::report::model::Throttling;

/// The file of the RT runtime.
pub const RT_RUNTIME_FILE: &str = "proc/sys/kernel/sched_rt_runtime_us";
/// The file of the RT period.
pub const RT_PERIOD_FILE: &str = "proc/sys/kernel/sched_rt_period_us";

/// Reads the RT throttling setting.
pub fn throttling(host: &Host) -> Option<Throttling> {
    let num = |rel| host.read_trim(rel)?.parse().ok();
    Some(Throttling {
        sched_rt_runtime_us: num(RT_RUNTIME_FILE)?,
        sched_rt_period_us: num(RT_PERIOD_FILE)?,
    })
}

/// Parses a kernel CPU list (`0-3,5,7-8`); `None` if malformed.
pub fn parse_cpu_list(s: &str) -> Option<Vec<usize>> {
    let mut v = Vec::new();
    for part in s.trim().split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (usize, usize) = (a.parse().ok()?, b.parse().ok()?);
                v.extend(a..=b);
            }
            None => v.push(part.parse().ok()?),
        }
    }
    Some(v)
}

/// Writes CPUs as a kernel CPU list: `0-1,3`.
pub fn cpu_list(cpus: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            cpus[i].to_string()
        } else {
            format!("{}-{}", cpus[i], cpus[j])
        });
        i = j + 1;
    }
    out.join(",")
}

/// The path of the running binary, for a `setcap` command line.
fn exe() -> String {
    std::env::current_exe()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| "rt-runner".into())
}

/// The `setcap` command that gives the binary both capabilities.
pub fn setcap_command() -> String {
    format!("sudo setcap cap_sys_nice,cap_ipc_lock+ep {}", exe())
}

/// Why a real-time policy at `priority` was refused, and the fix. `err` is the error of
/// `pthread_setschedparam`.
pub fn policy_refused(
    host: &Host,
    policy: &str,
    priority: i32,
    err: &io::Error,
) -> (String, String) {
    let lim = limits(host);
    let proc_ = process(host);
    let mut what = format!("SCHED_{policy} priority {priority} refused: {err}");
    let has_nice = proc_.is_some_and(|p| p.has(CAP_SYS_NICE));
    if let Some(l) = lim {
        what.push_str(&format!(
            "; the rtprio limit is {} (hard {}, {})",
            l.rtprio.soft.number(),
            l.rtprio.hard.number(),
            host.show(LIMITS_FILE)
        ));
    }
    if proc_.is_some() && !has_nice {
        what.push_str(" and the process lacks CAP_SYS_NICE");
    }
    let p = priority.max(0) as u64;
    let fix = if has_nice {
        "the process has CAP_SYS_NICE, so the kernel's RT group scheduling refused it: give this cgroup RT runtime (cpu.rt_runtime_us), or run outside the container or cgroup".to_string()
    } else {
        let ulimit = if lim.is_some_and(|l| l.rtprio.hard.at_least(p)) {
            format!("`ulimit -r {p}` in the shell that starts the run, or ")
        } else {
            String::new()
        };
        format!(
            "{ulimit}`@realtime - rtprio 99` in /etc/security/limits.conf for a group you are in (then log in again); or give the binary the capability: `{}`",
            setcap_command()
        )
    };
    (what, fix)
}

/// Why `mlockall` was refused, and the fix.
pub fn memory_refused(host: &Host, err: &io::Error) -> (String, String) {
    let mut what = format!("mlockall refused: {err}");
    if let Some(l) = limits(host) {
        what.push_str(&format!(
            "; the memlock limit is {} (hard {}, {})",
            l.memlock.soft.bytes(),
            l.memlock.hard.bytes(),
            host.show(LIMITS_FILE)
        ));
    }
    if let Some(p) = process(host) {
        if let Some(vm) = p.vm_size {
            what.push_str(&format!(", the process maps {}", bytes(vm)));
        }
        if !p.has(CAP_IPC_LOCK) {
            what.push_str(", no CAP_IPC_LOCK");
        }
    }
    let fix = format!(
        "`ulimit -l unlimited` (within the hard limit) in the shell that starts the run, or `@realtime - memlock unlimited` in /etc/security/limits.conf for a group you are in (then log in again); or `{}`",
        setcap_command()
    );
    (what, fix)
}

/// Why `/dev/cpu_dma_latency` could not be held, and the fix.
pub fn dma_latency_refused(err: &io::Error) -> (String, String) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let mut what = format!("/dev/cpu_dma_latency not held at 0: {err}");
    if let Ok(m) = std::fs::metadata("/dev/cpu_dma_latency") {
        what.push_str(&format!(
            " (owner uid {}, mode {:o})",
            m.uid(),
            m.permissions().mode() & 0o777
        ));
    }
    let fix = "run as root, or let a group write it with a udev rule: `KERNEL==\"cpu_dma_latency\", GROUP=\"realtime\", MODE=\"0660\"` in /etc/udev/rules.d/; or `[realtime] cpu_dma_latency = false` to not ask".to_string();
    (what, fix)
}

/// Why the RT thread could not be pinned to `cpu`, and the fix.
pub fn pin_refused(cpu: usize, allowed: &[usize], err: &io::Error) -> (String, String) {
    let what = format!(
        "cannot pin the RT thread to CPU {cpu}: {err}; this process may use CPUs {}",
        cpu_list(allowed)
    );
    let fix = format!(
        "choose one of CPUs {} (--cpu, or [realtime] cpu), or start rt-runner outside the taskset or cpuset that leaves out CPU {cpu}",
        cpu_list(allowed)
    );
    (what, fix)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_round_trip() {
        assert_eq!(
            parse_cpu_list("0-3,5,7-8\n"),
            Some(vec![0, 1, 2, 3, 5, 7, 8])
        );
        assert_eq!(cpu_list(&[0, 1, 2, 3, 5, 7, 8]), "0-3,5,7-8");
        assert_eq!(parse_cpu_list(""), Some(vec![]));
        assert_eq!(parse_cpu_list("1-x"), None);
    }

    #[test]
    fn byte_counts_in_words() {
        assert_eq!(bytes(8 << 20), "8 MiB");
        assert_eq!(bytes(65536), "64 KiB");
        assert_eq!(bytes(1536 << 20), "1.5 GiB");
        assert_eq!(bytes(12), "12 B");
    }
}
