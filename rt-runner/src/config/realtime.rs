//! `[realtime]`: the scheduling policy, its priority and the CPU.

use rt_core::os::Policy;
use rt_core::rates::{RateMode, Rates};
use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};
use super::Overrides;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRealtime {
    policy: Option<Spanned<String>>,
    pub(super) priority: Option<Spanned<i64>>,
    cpu: Option<Spanned<i64>>,
    lock_memory: Option<bool>,
    require_rt: Option<bool>,
    cpu_dma_latency: Option<bool>,
    pin: Option<bool>,
}

/// `[realtime]`, validated, with `--priority`, `--cpu` and `--require-rt` applied.
pub(super) struct RealtimeSection {
    pub(super) policy: Policy,
    pub(super) priority: i32,
    pub(super) cpu: Option<usize>,
    pub(super) lock_memory: bool,
    pub(super) require_rt: bool,
    pub(super) cpu_dma_latency: bool,
}

/// `[realtime]`: the policy, its priority, the CPU (or none with `pin = false`).
pub(super) fn realtime(
    cx: &Ctx<'_>,
    r: &RawRealtime,
    ov: &Overrides,
) -> Result<RealtimeSection, ConfigError> {
    let policy = cx.enum_value(
        &r.policy,
        "realtime.policy",
        &[
            ("fifo", Policy::Fifo),
            ("rr", Policy::RoundRobin),
            ("other", Policy::Other),
        ],
        Policy::Fifo,
    )?;
    Ok(RealtimeSection {
        policy,
        priority: priority(cx, r, ov, policy)?,
        cpu: rt_cpu(cx, r, ov)?,
        lock_memory: r.lock_memory.unwrap_or(true),
        require_rt: ov.require_rt || r.require_rt.unwrap_or(false),
        cpu_dma_latency: r.cpu_dma_latency.unwrap_or(true),
    })
}

/// The priority: 1..99 for fifo and rr (default 80), 0 for other.
pub(super) fn priority(
    cx: &Ctx<'_>,
    r: &RawRealtime,
    ov: &Overrides,
    policy: Policy,
) -> Result<i32, ConfigError> {
    Ok(match (ov.priority, &r.priority) {
        (Some(p), _) => {
            if policy != Policy::Other && !(1..=99).contains(&p) {
                return Err(ConfigError(format!(
                    "--priority: must be 1..99 for policy {}, got {p}",
                    policy.name()
                )));
            }
            p
        }
        (None, Some(p)) => {
            let v = *p.get_ref();
            if policy != Policy::Other && !(1..=99).contains(&v) {
                return cx.err(
                    p.span(),
                    "realtime.priority",
                    format!("must be 1..99 for policy {}, got {v}", policy.name()),
                );
            }
            if policy == Policy::Other && v != 0 {
                return cx.err(p.span(), "realtime.priority", "must be 0 for policy other");
            }
            v as i32
        }
        (None, None) => {
            if policy == Policy::Other {
                0
            } else {
                80
            }
        }
    })
}

/// The RT thread's CPU: one that exists (default the last), or none with `pin = false`.
pub(super) fn rt_cpu(
    cx: &Ctx<'_>,
    r: &RawRealtime,
    ov: &Overrides,
) -> Result<Option<usize>, ConfigError> {
    let ncpu = rt_core::os::configured_cpus();
    let cpu = match (ov.cpu, &r.cpu) {
        (Some(c), _) => {
            if c >= ncpu {
                return Err(ConfigError(format!(
                    "--cpu: CPU {c} does not exist (this machine has CPUs 0..{})",
                    ncpu - 1
                )));
            }
            Some(c)
        }
        (None, Some(c)) => {
            let v = *c.get_ref();
            if v < 0 || v as usize >= ncpu {
                return cx.err(
                    c.span(),
                    "realtime.cpu",
                    format!(
                        "CPU {v} does not exist (this machine has CPUs 0..{})",
                        ncpu - 1
                    ),
                );
            }
            Some(v as usize)
        }
        (None, None) => Some(ncpu - 1),
    };
    Ok(match r.pin {
        Some(false) if ov.cpu.is_none() => {
            if let Some(c) = &r.cpu {
                return cx.err(c.span(), "realtime.cpu", "conflicts with pin = false");
            }
            None
        }
        _ => cpu,
    })
}

/// In `preemptive` mode each slower rate runs one priority below the next faster one: the
/// base priority must leave room for them above 0.
pub(super) fn check_priority_room(
    cx: &Ctx<'_>,
    rates: &Rates,
    policy: Policy,
    priority: i32,
    from_command_line: Option<i32>,
    key: &Option<Spanned<i64>>,
) -> Result<(), ConfigError> {
    let below = rates.slower_divisors().len() as i32;
    if policy == Policy::Other || rates.mode != RateMode::Preemptive || priority > below {
        return Ok(());
    }
    let msg = format!(
        "{priority} leaves no room for the {below} slower rate{} below it (preemptive mode runs each slower rate one priority lower); use at least {}",
        if below == 1 { "" } else { "s" },
        below + 1
    );
    match (from_command_line, key) {
        (Some(_), _) | (None, None) => Err(ConfigError(format!(
            "{}: {}: {msg}",
            cx.path.display(),
            if from_command_line.is_some() {
                "--priority"
            } else {
                "realtime.priority"
            }
        ))),
        (None, Some(p)) => cx.err(p.span(), "realtime.priority", msg),
    }
}
