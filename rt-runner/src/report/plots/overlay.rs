//! For `compare.html`: one tracked signal of several runs in one chart.

use super::*;

/// One signal of several runs on one axis, for `compare.html`: each run's values (by step)
/// drawn as [`trajectories_svg`] draws a panel's line (the same chart, axis formatting,
/// colours and [`Envelope`] reduction), the runs' names in a legend column beside it. The
/// x-axis is the time `step * sample_time_s`, or the step without a sample time.
pub fn overlay_svg(
    title: &str,
    runs: &[Named],
    sample_time_s: Option<f64>,
) -> Result<String, PlotError> {
    let x_range = runs
        .iter()
        .filter_map(|n| n.values.x_range())
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
    let Some((x0, x1)) = x_range else {
        return Ok(placeholder_svg(title, "no values"));
    };
    let dt = sample_time_s;
    let fx = move |step: f64| dt.map_or(step, |d| step * d);
    let x_desc = if dt.is_some() { "time [s]" } else { "step" };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 330)).into_drawing_area();
        root.fill(&WHITE)?;
        let (plot, side) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
        let ranges: Vec<_> = runs.iter().map(|n| n.values.y_range()).collect();
        let xr = fx(x0 as f64)..fx((x1 as f64).max(x0 as f64 + 1.0));
        let mut chart = time_chart(&plot, title, xr, lin_y_range(&ranges), x_desc, dt)?;
        let mut entries = Vec::new();
        for (i, n) in runs.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            draw_envelope(&mut chart, &n.values, &fx, Draw::Line(c.stroke_width(2)))?;
            entries.push((Mark::Line(c, 2), n.name.clone()));
        }
        legend_column(&side, &entries)?;
        root.present()?;
    }
    Ok(svg)
}
