//! `[output]`: the output folder and which files to write.

use std::path::PathBuf;

use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};
use super::Overrides;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOutput {
    dir: Option<Spanned<String>>,
    trace: Option<bool>,
    meas: Option<bool>,
    timing: Option<bool>,
    truth: Option<bool>,
    trace_csv: Option<bool>,
    plots: Option<bool>,
}

/// `[output]`, validated, with `--out` applied.
pub(super) struct OutputSection {
    pub(super) dir: PathBuf,
    pub(super) trace: bool,
    pub(super) meas: bool,
    pub(super) timing: bool,
    pub(super) truth: bool,
    pub(super) trace_csv: bool,
    pub(super) plots: bool,
}

/// `[output]`: the folder (default `runs/<run file name>`) and which files to write.
pub(super) fn output(
    cx: &Ctx<'_>,
    out: &RawOutput,
    ov: &Overrides,
) -> Result<OutputSection, ConfigError> {
    let dir = match (&ov.out, &out.dir) {
        (Some(p), _) => p.clone(),
        (None, Some(d)) if d.get_ref().is_empty() => {
            return cx.err(
                d.span(),
                "output.dir",
                "must not be empty (it would write into the current folder)",
            )
        }
        (None, Some(d)) => PathBuf::from(d.get_ref()),
        (None, None) => PathBuf::from("runs").join(
            cx.path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into()),
        ),
    };
    Ok(OutputSection {
        dir,
        trace: out.trace.unwrap_or(true),
        meas: out.meas.unwrap_or(true),
        timing: out.timing.unwrap_or(true),
        truth: out.truth.unwrap_or(true),
        trace_csv: out.trace_csv.unwrap_or(true),
        plots: out.plots.unwrap_or(true),
    })
}
