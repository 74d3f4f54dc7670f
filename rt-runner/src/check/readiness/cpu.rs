//! The checks of the cycle's CPU: isolation, its SMT sibling, interrupts, the frequency
//! governor and C-states.

use std::collections::BTreeMap;

use serde_json::json;

use crate::run::host::{self, Host};

use super::{Check, Cmdline, Status, CMDLINE};

const ISOLATED: &str = "sys/devices/system/cpu/isolated";
const NOHZ_FULL: &str = "sys/devices/system/cpu/nohz_full";

pub(super) fn isolation(host: &Host, cmdline: &Cmdline, cpu: usize, online: &[usize]) -> Check {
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

pub(super) fn smt(host: &Host, cpu: usize) -> Check {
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

pub(super) fn irqs(host: &Host, cpu: usize) -> Check {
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

pub(super) fn governor(host: &Host, cpu: usize) -> Check {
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

pub(super) fn cstates(host: &Host, cpu: usize) -> Check {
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
