//! Drawing the decimation of long runs: [`draw_envelope`] draws an [`Envelope`] (min and
//! max per bucket of steps, [`crate::stats::Envelope`]) as lines or bands.

use super::*;

/// How [`draw_envelope`] draws.
#[derive(Debug, Clone, Copy)]
pub(super) enum Draw {
    /// Polylines.
    Line(ShapeStyle),
    /// A dot per point.
    Dots(RGBColor),
}

/// Draws an envelope with its x (the step) mapped by `fx`.
pub(super) fn draw_envelope<DB: DrawingBackend, CT>(
    chart: &mut ChartContext<'_, DB, CT>,
    e: &Envelope,
    fx: &dyn Fn(f64) -> f64,
    how: Draw,
) -> Result<(), PlotError>
where
    CT: plotters::coord::CoordTranslate<From = (f64, f64)>,
    DB::ErrorType: 'static,
{
    for seg in e.segments() {
        let points = seg.into_iter().map(|(x, y)| (fx(x), y));
        match how {
            Draw::Line(style) => chart.draw_series(LineSeries::new(points, style)),
            Draw::Dots(c) => {
                chart.draw_series(points.map(|p| Circle::new(p, 2, c.mix(0.55).filled())))
            }
        }
        .map_err(|e| PlotError(e.to_string()))?;
    }
    Ok(())
}
