//! `calls.svg`: one duration histogram per step call.

use super::*;

/// `calls.svg`: one duration histogram per step call, on a common log-scaled axis.
pub fn calls_svg(stats: &Stats) -> Result<String, PlotError> {
    let Some(range) = us_range(stats.calls.iter()) else {
        return Ok(placeholder_svg(
            "Plugin call durations",
            "no cycles were recorded",
        ));
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 3 * 330)).into_drawing_area();
        root.fill(&WHITE)?;
        let panels = root.split_evenly((3, 1));
        for (i, c) in Call::ALL.iter().enumerate() {
            histogram_panel(
                &panels[i],
                &format!("{} {} duration", c.role(), c.function()),
                &stats.calls[*c as usize],
                range,
                COLORS[i],
                None,
            )?;
        }
        root.present()?;
    }
    Ok(svg)
}
