//! `latency.svg`: the wake-up latency histogram.

use super::*;

/// `latency.svg`: the wake-up latency histogram with log-scaled counts.
pub fn latency_svg(stats: &Stats, period_ns: u64) -> Result<String, PlotError> {
    let h = &stats.wake_latency;
    if period_ns == 0 || h.is_empty() {
        let why = if period_ns == 0 {
            "free-run (period 0): cycles have no release time, so there is no wake-up latency"
        } else {
            "no cycles were recorded"
        };
        return Ok(placeholder_svg("Wake-up latency", why));
    }
    let (lo, hi) = us_range(std::iter::once(h)).unwrap_or((0.001, 1.0));
    // The period is on the axis, so the margin to it shows.
    let range = (lo, hi.max(period_ns as f64 / 1000.0 * 1.3));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        histogram_panel(
            &root,
            &format!(
                "Wake-up latency (wake − release): {} samples, period {}",
                h.len(),
                us_label(period_ns)
            ),
            h,
            range,
            COLORS[0],
            Some(period_ns),
        )?;
        root.present()?;
    }
    Ok(svg)
}
