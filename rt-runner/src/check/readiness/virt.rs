//! Virtualization: a hypervisor, and steal time sampled on the cycle's CPU.

use std::time::Duration;

use serde_json::json;

use crate::run::host::Host;

use super::{Check, Status};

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

pub(super) fn virtualization(host: &Host, cpu: usize, sample: Duration) -> Check {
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
}
