//! `[io]`: the plant over UDP (`[plugins] simulation = "udp://HOST:PORT"`): the timeout of a
//! step's reply, what a timeout does, and how many in a row stop the run.

use serde::Deserialize;
use toml::Spanned;

use rt_core::udp::{IoSettings, OnTimeout};

use super::error::{ConfigError, Ctx};

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawIo {
    timeout_us: Option<Spanned<i64>>,
    on_timeout: Option<Spanned<String>>,
    max_consecutive_timeouts: Option<Spanned<i64>>,
    setup_timeout_ms: Option<Spanned<i64>>,
}

/// `[io]`: each key at least 1, `on_timeout` one of `hold` and `stop`.
pub(super) fn io(cx: &Ctx<'_>, r: &RawIo) -> Result<IoSettings, ConfigError> {
    let d = IoSettings::default();
    let positive = |v: &Option<Spanned<i64>>, key: &str, default: u64| match v {
        None => Ok(default),
        Some(v) if *v.get_ref() <= 0 => cx.err(
            v.span(),
            key,
            format!("must be at least 1, got {}", v.get_ref()),
        ),
        Some(v) => Ok(*v.get_ref() as u64),
    };
    Ok(IoSettings {
        timeout_us: positive(&r.timeout_us, "io.timeout_us", d.timeout_us)?,
        on_timeout: cx.enum_value(
            &r.on_timeout,
            "io.on_timeout",
            &[("hold", OnTimeout::Hold), ("stop", OnTimeout::Stop)],
            d.on_timeout,
        )?,
        max_consecutive_timeouts: positive(
            &r.max_consecutive_timeouts,
            "io.max_consecutive_timeouts",
            d.max_consecutive_timeouts as u64,
        )?
        .min(u32::MAX as u64) as u32,
        setup_timeout_ms: positive(
            &r.setup_timeout_ms,
            "io.setup_timeout_ms",
            d.setup_timeout_ms,
        )?,
    })
}
