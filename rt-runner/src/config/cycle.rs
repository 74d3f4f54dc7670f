//! `[cycle]`: the period and the plugins' sample time, how long to run, the call order and
//! the policies.

use rt_core::cycle::{NanPolicy, Order, Overrun};
use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};
use super::Overrides;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCycle {
    period_us: Option<Spanned<i64>>,
    sample_time_s: Option<Spanned<f64>>,
    steps: Option<Spanned<i64>>,
    duration_s: Option<Spanned<f64>>,
    order: Option<Spanned<String>>,
    overrun: Option<Spanned<String>>,
    stop_after: Option<Spanned<i64>>,
    nan: Option<Spanned<String>>,
    cpu_time: Option<bool>,
    watchdog_periods: Option<Spanned<i64>>,
    pub(super) details_horizon: Option<Spanned<i64>>,
}

/// `[cycle]`, validated, with `--period-us` and `--steps` applied.
pub(super) struct CycleSection {
    pub(super) period_ns: u64,
    pub(super) sample_time_s: Option<f64>,
    pub(super) steps: Option<u64>,
    pub(super) duration_ns: Option<u64>,
    /// The most steps the run makes, when that is known before it runs.
    pub(super) length: Option<RunLength>,
    pub(super) order: Order,
    pub(super) overrun: Overrun,
    pub(super) nan: NanPolicy,
    pub(super) cpu_time: bool,
    pub(super) watchdog_periods: u64,
    pub(super) details_horizon: usize,
}

/// Longest accepted sample period: one hour.
pub(super) const MAX_PERIOD_US: u64 = 3_600_000_000;

/// `[cycle]`: the period and the plugins' sample time, how long to run, the call order and
/// the policies.
pub(super) fn cycle(
    cx: &Ctx<'_>,
    c: &RawCycle,
    ov: &Overrides,
) -> Result<CycleSection, ConfigError> {
    let (period_ns, sample_time_s) = period_and_sample_time(cx, c, ov)?;
    let (steps, duration_ns) = run_length(cx, c, ov)?;
    let length = RunLength::of(c, ov, steps, duration_ns, period_ns);
    let order = cx.enum_value(
        &c.order,
        "cycle.order",
        &[
            ("spec", Order::Spec),
            ("gems", Order::Gems),
            ("io-first", Order::IoFirst),
        ],
        Order::Spec,
    )?;
    let overrun = overrun(cx, c)?;
    let nan = cx.enum_value(
        &c.nan,
        "cycle.nan",
        &[("stop", NanPolicy::Stop), ("continue", NanPolicy::Continue)],
        NanPolicy::Stop,
    )?;
    let watchdog_periods = match &c.watchdog_periods {
        Some(w) => cx.non_negative(w, "cycle.watchdog_periods")?,
        None => 1000,
    };
    let details_horizon = match &c.details_horizon {
        Some(h) => {
            let v = cx.non_negative(h, "cycle.details_horizon")?;
            if v > 100_000 {
                return cx.err(h.span(), "cycle.details_horizon", "must be at most 100000");
            }
            v as usize
        }
        None => 0,
    };
    Ok(CycleSection {
        period_ns,
        sample_time_s,
        steps,
        duration_ns,
        length,
        order,
        overrun,
        nan,
        cpu_time: c.cpu_time.unwrap_or(false),
        watchdog_periods,
        details_horizon,
    })
}

/// The period in ns (`--period-us` wins) and the plugins' sample time, which defaults to the
/// run file's own period and never follows the override.
pub(super) fn period_and_sample_time(
    cx: &Ctx<'_>,
    c: &RawCycle,
    ov: &Overrides,
) -> Result<(u64, Option<f64>), ConfigError> {
    let file_period_ns = match &c.period_us {
        Some(p) => {
            let v = cx.non_negative(p, "cycle.period_us")?;
            if v > MAX_PERIOD_US {
                return cx.err(
                    p.span(),
                    "cycle.period_us",
                    format!("must be at most {MAX_PERIOD_US} (one hour), got {v}"),
                );
            }
            v * 1000
        }
        None => 1_000_000,
    };
    let period_ns = match ov.period_us {
        Some(p) if p > MAX_PERIOD_US => {
            return Err(ConfigError(format!(
                "--period-us: must be at most {MAX_PERIOD_US} (one hour), got {p}"
            )))
        }
        Some(p) => p * 1000,
        None => file_period_ns,
    };
    let sample_time_s = match &c.sample_time_s {
        Some(t) if !(*t.get_ref() > 0.0 && t.get_ref().is_finite()) => {
            return cx.err(
                t.span(),
                "cycle.sample_time_s",
                format!("must be a positive number of seconds, got {}", t.get_ref()),
            )
        }
        Some(t) => Some(*t.get_ref()),
        None => (file_period_ns > 0).then(|| file_period_ns as f64 / 1e9),
    };
    Ok((period_ns, sample_time_s))
}

/// The most steps a run makes, and what sets that: an event or a slow rate's result due after
/// them would never act.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct RunLength {
    /// Steps 0 to `steps - 1` run, at most.
    pub(super) steps: u64,
    /// What sets it: `--steps`, `cycle.steps`, `cycle.duration_s` or the default.
    from: &'static str,
}

impl RunLength {
    /// From the steps (`--steps` applied) and the duration of [`run_length`] and the period:
    /// a periodic run with a duration ends at the first release at or after it, so it makes
    /// at most `ceil(duration / period)` steps (at least one). A free-run that only has a
    /// duration has no length known before it runs: `None`.
    fn of(
        c: &RawCycle,
        ov: &Overrides,
        steps: Option<u64>,
        duration_ns: Option<u64>,
        period_ns: u64,
    ) -> Option<RunLength> {
        let by_steps = steps.map(|steps| RunLength {
            steps,
            from: match (ov.steps, &c.steps) {
                (Some(_), _) => "--steps",
                (None, Some(_)) => "cycle.steps",
                (None, None) => "by default",
            },
        });
        let by_duration = duration_ns.filter(|_| period_ns > 0).map(|d| RunLength {
            steps: d.div_ceil(period_ns).max(1),
            from: "cycle.duration_s",
        });
        match (by_steps, by_duration) {
            (Some(a), Some(b)) => Some(if b.steps < a.steps { b } else { a }),
            (a, b) => a.or(b),
        }
    }

    /// `2000 steps from cycle.steps`, `1000 steps by default`; `of` after `steps` (` of 0.01 s`).
    pub(super) fn describe(&self, of: &str) -> String {
        let from = if self.from == "by default" {
            self.from.to_string()
        } else {
            format!("from {}", self.from)
        };
        let steps = if self.steps == 1 { "step" } else { "steps" };
        format!("{} {steps}{of} {from}", self.steps)
    }
}

/// Steps (`--steps` wins) and duration; 1000 steps when neither is given.
pub(super) fn run_length(
    cx: &Ctx<'_>,
    c: &RawCycle,
    ov: &Overrides,
) -> Result<(Option<u64>, Option<u64>), ConfigError> {
    let steps = match (&ov.steps, &c.steps) {
        (Some(0), _) => return Err(ConfigError("--steps: must be at least 1".into())),
        (Some(n), _) => Some(*n),
        (None, Some(s)) => {
            let n = cx.non_negative(s, "cycle.steps")?;
            if n == 0 {
                return cx.err(s.span(), "cycle.steps", "must be at least 1");
            }
            Some(n)
        }
        (None, None) => None,
    };
    let duration_ns = match &c.duration_s {
        Some(d) if !(*d.get_ref() > 0.0 && d.get_ref().is_finite()) => {
            return cx.err(
                d.span(),
                "cycle.duration_s",
                format!("must be positive, got {}", d.get_ref()),
            )
        }
        Some(d) => Some((d.get_ref() * 1e9) as u64),
        None => None,
    };
    Ok(match (steps, duration_ns) {
        (None, None) => (Some(1000), None),
        other => other,
    })
}

/// `overrun` and `stop_after`, which only goes with `overrun = "stop-after"`.
pub(super) fn overrun(cx: &Ctx<'_>, c: &RawCycle) -> Result<Overrun, ConfigError> {
    #[derive(Clone, Copy)]
    enum O {
        C,
        S,
        A,
    }
    let o = cx.enum_value(
        &c.overrun,
        "cycle.overrun",
        &[("catch-up", O::C), ("skip", O::S), ("stop-after", O::A)],
        O::S,
    )?;
    Ok(match (o, &c.stop_after) {
        (O::C | O::S, Some(n)) => {
            return cx.err(
                n.span(),
                "cycle.stop_after",
                "only applies with overrun = \"stop-after\"",
            )
        }
        (O::C, None) => Overrun::CatchUp,
        (O::S, None) => Overrun::Skip,
        (O::A, Some(n)) => {
            let v = cx.non_negative(n, "cycle.stop_after")?;
            if v == 0 || v > u32::MAX as u64 {
                return cx.err(n.span(), "cycle.stop_after", "must be at least 1");
            }
            Overrun::StopAfter(v as u32)
        }
        (O::A, None) => Overrun::StopAfter(1),
    })
}
