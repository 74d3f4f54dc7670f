//! What the plots share: the size, font, colours and legends, the number formats, the
//! linear and log-scaled axis ranges and ticks, and the two chart layouts (a log-scaled µs
//! axis over steps, and a linear axis over time).

use super::*;

/// Plot width in pixels.
pub(super) const WIDTH: u32 = 1100;

pub(super) const FONT: &str = "sans-serif";

pub(super) const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// A number for an axis label or a legend: like C's `%g` with 3 to 4 digits.
pub fn fmt_num(v: f64) -> String {
    let a = v.abs();
    let s = if a == 0.0 {
        return "0".into();
    } else if !(1e-3..1e6).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A duration in ns as µs for a legend.
pub(super) fn us_label(ns: u64) -> String {
    format!("{} µs", fmt_num(ns as f64 / 1000.0))
}

/// Width of the legend column beside a chart.
pub(super) const LEGEND_WIDTH: u32 = 280;

/// How a legend entry is drawn.
#[derive(Debug, Clone, Copy)]
pub(super) enum Mark {
    /// A line of this colour and width.
    Line(RGBColor, u32),
    /// A dashed line.
    Dashed(RGBColor, u32),
    /// A filled box (histogram bars).
    Bar(RGBColor),
    /// A cross (missed cycles).
    Cross(RGBColor),
    /// A dot (measurements).
    Dot(RGBColor),
    /// A triangle (skipped periods).
    Triangle(RGBColor),
}

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Draws one legend entry with its mark at `(x, y)` (the mark's left end, vertically
/// centred) and returns the x where the next entry of a row may start.
pub(super) fn legend_entry(
    area: &Area<'_>,
    x: i32,
    y: i32,
    mark: Mark,
    text: &str,
) -> Result<i32, PlotError> {
    match mark {
        Mark::Line(c, w) => {
            area.draw(&PathElement::new([(x, y), (x + 24, y)], c.stroke_width(w)))?
        }
        Mark::Dashed(c, w) => {
            for i in 0..3 {
                let x0 = x + i * 9;
                area.draw(&PathElement::new([(x0, y), (x0 + 6, y)], c.stroke_width(w)))?;
            }
        }
        Mark::Bar(c) => area.draw(&Rectangle::new(
            [(x, y - 6), (x + 24, y + 6)],
            c.mix(0.75).filled(),
        ))?,
        Mark::Cross(c) => area.draw(&Cross::new((x + 12, y), 5, c.stroke_width(1)))?,
        Mark::Dot(c) => area.draw(&Circle::new((x + 12, y), 3, c.mix(0.8).filled()))?,
        Mark::Triangle(c) => area.draw(&TriangleMarker::new((x + 12, y), 6, c.filled()))?,
    }
    let style = TextStyle::from((FONT, 16).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    area.draw(&Text::new(text.to_string(), (x + 32, y), style))?;
    // The SVG backend cannot measure text: about 7 px per character at this size.
    Ok(x + 32 + (text.chars().count() as f64 * 7.0) as i32 + 24)
}

/// A legend in its own column beside the chart, so that it never hides data.
pub(super) fn legend_column(area: &Area<'_>, entries: &[(Mark, String)]) -> Result<(), PlotError> {
    let mut y = 70;
    for (mark, text) in entries {
        legend_entry(area, 8, y, *mark, text)?;
        y += 26;
    }
    Ok(())
}

/// A chart that says why there is nothing to plot (free-run latency, no timing.csv).
pub fn placeholder_svg(title: &str, message: &str) -> String {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 160)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let _ = root.draw_text(title, &(FONT, 22).into_font().color(&BLACK), (20, 20));
        let _ = root.draw_text(message, &(FONT, 17).into_font().color(&BLACK), (20, 80));
        let _ = root.present();
    }
    svg
}

/// Tick values for a log axis: 1, 2, 3, 5 and 7 times each power of ten in `lo..=hi`.
pub(super) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let d0 = lo.log10().floor() as i32;
    let d1 = hi.log10().ceil() as i32;
    for d in d0..=d1 {
        for m in [1.0, 2.0, 3.0, 5.0, 7.0] {
            let v = m * 10f64.powi(d);
            if v >= lo && v <= hi {
                out.push(v);
            }
        }
    }
    out
}

/// The y range for a log-scaled axis in µs holding `ranges` and `lines`, with some room.
pub(super) fn log_y_range(ranges: &[Option<(f64, f64)>], lines: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi: f64 = 0.0;
    for (a, b) in ranges.iter().flatten() {
        lo = lo.min(*a);
        hi = hi.max(*b);
    }
    for v in lines {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() || hi <= 0.0 {
        return (0.001, 1.0);
    }
    (lo.max(1e-3) / 1.6, hi * 1.6)
}

/// The identity, for [`draw_envelope`] by step.
pub(super) fn by_step(step: f64) -> f64 {
    step
}

pub(super) fn width_note(width: u64) -> String {
    if width > 1 {
        format!(" (min/max per {width} steps)")
    } else {
        String::new()
    }
}

/// A timeline panel's chart: steps against log-scaled µs with chosen ticks.
pub(super) type TimelineChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, WithKeyPoints<LogCoord<f64>>>>;

/// What draws a timeline panel's series and adds their legend entries.
pub(super) type TimelineDraw<'c> =
    dyn FnMut(&mut TimelineChart<'_, '_>, &mut Vec<(Mark, String)>) -> Result<(), PlotError> + 'c;

/// A chart on `area` against log-scaled µs (ticks at 1, 2, 3, 5, 7 per decade) in the
/// report's style: `x` is the x-axis' description and its number of labels, `x_label`
/// formats them.
pub(super) fn log_us_chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    xr: std::ops::Range<f64>,
    (ylo, yhi): (f64, f64),
    x: (&str, usize),
    x_label: &dyn Fn(&f64) -> String,
) -> Result<TimelineChart<'a, 'b>, PlotError> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(12)
        .margin_right(20)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(
            xr,
            (ylo..yhi).log_scale().with_key_points(log_ticks(ylo, yhi)),
        )?;
    chart
        .configure_mesh()
        .x_desc(x.0)
        .x_labels(x.1)
        .y_desc("µs (log scale)")
        .x_label_formatter(x_label)
        .y_label_formatter(&|v| fmt_num(*v))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 16))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    Ok(chart)
}

/// A linear y range holding `ranges`, with some room (and some height for a flat series).
pub(super) fn lin_y_range(ranges: &[Option<(f64, f64)>]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (a, b) in ranges.iter().flatten() {
        lo = lo.min(*a);
        hi = hi.max(*b);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = if hi > lo {
        (hi - lo) * 0.08
    } else {
        lo.abs().max(1.0) * 0.1
    };
    (lo - pad, hi + pad)
}

/// A chart of `trajectories.svg`: `xr` in steps or seconds (`dt` known), linear y.
pub(super) fn time_chart<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    xr: std::ops::Range<f64>,
    (ylo, yhi): (f64, f64),
    x_desc: &str,
    dt: Option<f64>,
) -> Result<ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>, PlotError>
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(8)
        .margin_right(24)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(xr, ylo..yhi)?;
    let tiny = (yhi - ylo) * 1e-9;
    chart
        .configure_mesh()
        .x_labels(8)
        .y_labels(6)
        .x_desc(x_desc)
        .x_label_formatter(&|v| {
            if dt.is_some() {
                fmt_num(*v)
            } else {
                format!("{v:.0}")
            }
        })
        .y_label_formatter(&|v| {
            if v.abs() < tiny {
                "0".to_string()
            } else {
                fmt_num(*v)
            }
        })
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    Ok(chart)
}
