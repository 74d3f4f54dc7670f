//! For `compare.html`: one call's duration quantiles of several runs.

use super::*;

/// The quantiles that [`quantiles_svg`] draws, in order.
pub const QUANTILES: [&str; 5] = ["min", "p50", "p99", "p99.9", "max"];

/// One call's duration quantiles of several named runs (or sets), for `compare.html`: per
/// run a line through its [`QUANTILES`] in µs, on the log-scaled µs axis of `timeline.svg`
/// (ticks at 1, 2, 3, 5, 7 per decade), the names in a legend column beside it.
pub fn quantiles_svg(title: &str, runs: &[(String, [f64; 5])]) -> Result<String, PlotError> {
    if runs.is_empty() {
        return Ok(placeholder_svg(title, "no calls were recorded"));
    }
    let ranges: Vec<Option<(f64, f64)>> = runs
        .iter()
        .map(|(_, q)| {
            let lo = q.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = q.iter().copied().fold(0.0, f64::max);
            Some((lo, hi))
        })
        .collect();
    let (ylo, yhi) = log_y_range(&ranges, &[]);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 360)).into_drawing_area();
        root.fill(&WHITE)?;
        let (plot, side) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
        let quantile = |x: &f64| QUANTILES.get(x.round() as usize).unwrap_or(&"").to_string();
        let mut chart = log_us_chart(&plot, title, 0.0..4.0, (ylo, yhi), ("", 5), &quantile)?;
        let mut entries = Vec::new();
        for (i, (name, q)) in runs.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            let points: Vec<(f64, f64)> = q
                .iter()
                .enumerate()
                .map(|(j, v)| (j as f64, v.max(ylo)))
                .collect();
            chart.draw_series(LineSeries::new(points.clone(), c.stroke_width(2)))?;
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))?;
            entries.push((Mark::Line(c, 2), name.clone()));
        }
        legend_column(&side, &entries)?;
        root.present()?;
    }
    Ok(svg)
}
