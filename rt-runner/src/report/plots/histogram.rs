//! The log-binned histograms of `latency.svg` and `calls.svg`: bins, percentile markers
//! and one panel's drawing.

use super::*;

/// Log-spaced histogram bins per decade.
pub(super) const BINS_PER_DECADE: f64 = 20.0;

/// One log-spaced histogram bin: lower and upper edge (µs) and count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Bin {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) count: u64,
}

/// The exponent of the lower edge of the bin holding `us`.
pub(super) fn bin_index(us: f64) -> i64 {
    (us.log10() * BINS_PER_DECADE).floor() as i64
}

pub(super) fn bin_edge(i: i64) -> f64 {
    10f64.powf(i as f64 / BINS_PER_DECADE)
}

/// The non-empty log-spaced bins of a histogram of ns values, in µs.
pub(super) fn log_bins(h: &Histogram<u32>) -> Vec<Bin> {
    let mut bins: Vec<Bin> = Vec::new();
    for v in h.iter_recorded() {
        let us = h.median_equivalent(v.value_iterated_to()) as f64 / 1000.0;
        let i = bin_index(us.max(1e-3));
        let count = u64::from(v.count_at_value());
        match bins.last_mut() {
            Some(b) if bin_index(b.lo * 1.000_001) == i => b.count += count,
            _ => bins.push(Bin {
                lo: bin_edge(i),
                hi: bin_edge(i + 1),
                count,
            }),
        }
    }
    bins
}

/// The x range (µs) that holds every bin of these histograms, with some room.
pub(super) fn us_range<'a>(hs: impl Iterator<Item = &'a Histogram<u32>>) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi: f64 = 0.0;
    for h in hs.filter(|h| !h.is_empty()) {
        lo = lo.min(bin_edge(bin_index(
            (h.min().max(1) as f64 / 1000.0).max(1e-3),
        )));
        hi = hi.max(bin_edge(bin_index(h.max() as f64 / 1000.0) + 1));
    }
    (hi > 0.0).then(|| (lo / 1.3, hi * 1.3))
}

/// The percentile markers of a histogram: label, value in µs, colour, dashed. A marker
/// equal to the next one says so (`p99.9 5.4 ms (= max)`): the dashed line is drawn over
/// the solid one, so both stay visible.
pub(super) fn markers(h: &Histogram<u32>) -> Vec<(String, f64, RGBColor, bool)> {
    let d = crate::report::Dist::of(h);
    let m = [
        ("p50", d.p50, RGBColor(44, 160, 44), false),
        ("p99", d.p99, RGBColor(255, 127, 14), true),
        ("p99.9", d.p999, RGBColor(148, 103, 189), true),
        ("max", d.max, RGBColor(214, 39, 40), false),
    ];
    m.iter()
        .enumerate()
        .map(|(i, &(n, v, c, dashed))| {
            let same: Vec<&str> = m[i + 1..]
                .iter()
                .filter(|o| o.1 == v)
                .map(|o| o.0)
                .collect();
            let mut label = format!("{n} {}", us_label(v));
            if !same.is_empty() {
                label.push_str(&format!(" (= {})", same.join(" = ")));
            }
            (label, v as f64 / 1000.0, c, dashed)
        })
        .collect()
}

/// Draws one histogram panel: bars with log-scaled counts on a log-scaled µs axis (ticks at
/// 1, 2, 3, 5, 7 per decade), vertical lines at p50, p99, p99.9 and max, and the period when
/// given, with the legend in a column on the right.
pub(super) fn histogram_panel(
    area: &Area<'_>,
    title: &str,
    h: &Histogram<u32>,
    x_range: (f64, f64),
    color: RGBColor,
    period_ns: Option<u64>,
) -> Result<(), PlotError> {
    let (plot, side) = area.split_horizontally(WIDTH - LEGEND_WIDTH);
    let bins = log_bins(h);
    let top = bins.iter().map(|b| b.count).max().unwrap_or(1) as f64;
    let ticks = log_ticks(x_range.0, x_range.1);
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, (FONT, 22))
        .margin(12)
        .margin_right(20)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(
            (x_range.0..x_range.1).log_scale().with_key_points(ticks),
            (0.7..top * 3.0).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("duration (µs, log scale)")
        .y_desc("count (log scale)")
        .x_label_formatter(&|v| fmt_num(*v))
        .y_label_formatter(&|v| {
            if *v >= 1.0 {
                fmt_num(*v)
            } else {
                String::new()
            }
        })
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 17))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    chart.draw_series(bins.iter().map(|b| {
        Rectangle::new(
            [(b.lo, 0.7), (b.hi, b.count as f64)],
            color.mix(0.75).filled(),
        )
    }))?;
    let mut entries = vec![(Mark::Bar(color), format!("{} samples", h.len()))];
    // Drawn from max down, so that a dashed marker lies over an equal solid one.
    let mut lines = markers(h);
    for (_, v, c, dashed) in lines.iter().rev() {
        let x = v.max(x_range.0);
        let line = [(x, 0.7), (x, top * 3.0)];
        if *dashed {
            chart.draw_series(DashedLineSeries::new(line, 7, 5, c.stroke_width(3)))?;
        } else {
            // Wider than the dashed ones, so that an equal dashed marker lies inside it.
            chart.draw_series(LineSeries::new(line, c.stroke_width(5)))?;
        }
    }
    for (label, _, c, dashed) in lines.drain(..) {
        let mark = if dashed {
            Mark::Dashed(c, 3)
        } else {
            Mark::Line(c, 3)
        };
        entries.push((mark, label));
    }
    if let Some(p) = period_ns.filter(|&p| p > 0) {
        let x = p as f64 / 1000.0;
        chart.draw_series(DashedLineSeries::new(
            [(x, 0.7), (x, top * 3.0)],
            3,
            4,
            BLACK.stroke_width(2),
        ))?;
        entries.push((
            Mark::Dashed(BLACK, 2),
            format!("period T = {}", us_label(p)),
        ));
    }
    legend_column(&side, &entries)
}
