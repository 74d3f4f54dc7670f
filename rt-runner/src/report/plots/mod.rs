//! The run's plots as SVG, drawn with `plotters` (SVG backend: text stays `<text>`, no system
//! fonts needed):
//!
//! - `latency.svg`: the wake-up latency histogram, log-spaced bins, log-scaled counts;
//! - `timeline.svg`: wake-up latency, cycle duration and completion time per step, with the
//!   period and the deadline;
//! - `calls.svg`: one histogram per step call (`makeObsStep`, `makeOptStep`, `makeSimStep`);
//! - `trajectories.svg`: each state (estimate against the simulation's true state where it
//!   provides one) and each control input over the steps;
//! - for `rt-runner compare`'s `compare.html`, the same charts over several runs: a tracked
//!   signal of each set ([`overlay_svg`]) and each call's duration quantiles
//!   ([`quantiles_svg`]).
//!
//! Long runs are reduced to min/max per bucket of steps by [`Envelope`], so a plot holds a
//! few thousand points whatever the run's length. Everything here runs after the run, on the
//! main thread; nothing of it is on the RT path.

use std::fmt;

use hdrhistogram::Histogram;
use plotters::coord::combinators::{LogCoord, WithKeyPoints};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use rt_core::ring::Call;

use crate::logs::trace_csv;
use crate::report::kpi::KpiSection;
use crate::stats::Stats;

/// The file names of the plots, in the order of the report page.
pub const FILES: [&str; 4] = [
    "latency.svg",
    "timeline.svg",
    "calls.svg",
    "trajectories.svg",
];

/// A plot could not be drawn.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlotError(pub String);

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PlotError {}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError(e.to_string())
    }
}

mod axis;
mod calls;
mod envelope;
mod histogram;
mod latency;
mod overlay;
mod quantiles;
#[cfg(test)]
mod tests;
mod timeline;
mod trajectories;

use axis::*;
pub use axis::{fmt_num, placeholder_svg};
pub use calls::calls_svg;
use envelope::*;
use histogram::*;
pub use latency::latency_svg;
pub use overlay::overlay_svg;
pub use quantiles::{quantiles_svg, QUANTILES};
pub use timeline::timeline_svg;
// The decimation and the timeline's series are the statistics' (the logger builds them).
pub use crate::stats::{Envelope, TimingSeries, ENVELOPE_BUCKETS, MISS_MARKS};
pub use trajectories::{trajectories_svg, unit_of, Named, Trajectories};
