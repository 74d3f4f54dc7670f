//! The run's plots as SVG, drawn with `plotters` (SVG backend: text stays `<text>`, no system
//! fonts needed):
//!
//! - `latency.svg`: the wake-up latency histogram, log-spaced bins, log-scaled counts;
//! - `timeline.svg`: wake-up latency, cycle duration and completion time per step, with the
//!   period and the deadline;
//! - `calls.svg`: one histogram per step call (`makeObsStep`, `makeOptStep`, `makeSimStep`);
//! - `trajectories.svg`: each state (estimate against the simulation's true state where it
//!   provides one) and each control input over the steps.
//!
//! Long runs are reduced to min/max per bucket of steps by [`Envelope`], so a plot holds a
//! few thousand points whatever the run's length. Everything here runs after the run, on the
//! main thread; nothing of it is on the RT path.

use std::fmt;

use hdrhistogram::Histogram;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use rt_core::ring::Call;

use crate::logger::Stats;

/// The file names of the plots, in the order of the report page.
pub const FILES: [&str; 4] = [
    "latency.svg",
    "timeline.svg",
    "calls.svg",
    "trajectories.svg",
];

/// Buckets an [`Envelope`] keeps at most: up to this many steps are plotted exactly.
pub const ENVELOPE_BUCKETS: usize = 4096;

/// Log-spaced histogram bins per decade.
const BINS_PER_DECADE: f64 = 20.0;

/// Plot width in pixels.
const WIDTH: u32 = 1100;

const FONT: &str = "sans-serif";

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

/// Min and max of a series per bucket of consecutive steps. The bucket width starts at one
/// step and doubles (neighbouring buckets merge) whenever more than `cap` buckets would be
/// needed, so memory and plot size stay bounded and the extremes are never lost.
/// Non-finite values are left out (a gap in the line).
///
/// ```
/// use rt_runner::plots::Envelope;
/// let mut e = Envelope::new(4);
/// for step in 0..10 {
///     e.push(step, step as f64);
/// }
/// assert_eq!(e.width(), 4); // 10 steps in at most 4 buckets
/// assert_eq!(e.y_range(), Some((0.0, 9.0)));
/// ```
#[derive(Debug, Clone)]
pub struct Envelope {
    width: u64,
    cap: usize,
    buckets: Vec<Bucket>,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    key: u64,
    min: f64,
    max: f64,
}

impl Envelope {
    /// An empty envelope of at most `cap` buckets (at least 2).
    pub fn new(cap: usize) -> Self {
        Envelope {
            width: 1,
            cap: cap.max(2),
            buckets: Vec::new(),
        }
    }

    /// Adds the value of `step`; steps come in increasing order.
    pub fn push(&mut self, step: u64, v: f64) {
        if !v.is_finite() {
            return;
        }
        let mut key = step / self.width;
        if let Some(last) = self.buckets.last_mut() {
            if key <= last.key {
                last.min = last.min.min(v);
                last.max = last.max.max(v);
                return;
            }
        }
        if self.buckets.len() == self.cap {
            self.merge();
            key = step / self.width;
            if let Some(last) = self.buckets.last_mut() {
                if key <= last.key {
                    last.min = last.min.min(v);
                    last.max = last.max.max(v);
                    return;
                }
            }
        }
        self.buckets.push(Bucket {
            key,
            min: v,
            max: v,
        });
    }

    fn merge(&mut self) {
        self.width *= 2;
        let mut out: Vec<Bucket> = Vec::with_capacity(self.cap);
        for b in &self.buckets {
            let key = b.key / 2;
            match out.last_mut() {
                Some(last) if last.key == key => {
                    last.min = last.min.min(b.min);
                    last.max = last.max.max(b.max);
                }
                _ => out.push(Bucket { key, ..*b }),
            }
        }
        self.buckets = out;
    }

    /// Steps per bucket (1 while the series is plotted exactly).
    pub fn width(&self) -> u64 {
        self.width
    }

    /// Whether no finite value was added.
    pub fn is_empty(&self) -> bool {
        self.buckets.is_empty()
    }

    /// The smallest and largest value.
    pub fn y_range(&self) -> Option<(f64, f64)> {
        let lo = self.buckets.iter().map(|b| b.min).reduce(f64::min)?;
        let hi = self.buckets.iter().map(|b| b.max).reduce(f64::max)?;
        Some((lo, hi))
    }

    /// The first and last step covered.
    pub fn x_range(&self) -> Option<(u64, u64)> {
        let first = self.buckets.first()?.key * self.width;
        let last = (self.buckets.last()?.key + 1) * self.width - 1;
        Some((first, last))
    }

    /// Polylines through each bucket's min and max (a zig-zag that draws the band the
    /// values filled), split where buckets are missing.
    pub fn segments(&self) -> Vec<Vec<(f64, f64)>> {
        let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut prev: Option<u64> = None;
        for b in &self.buckets {
            if prev.is_none_or(|p| b.key != p + 1) {
                out.push(Vec::new());
            }
            let seg = out.last_mut().expect("a segment was just pushed");
            let x = (b.key * self.width) as f64 + (self.width - 1) as f64 / 2.0;
            seg.push((x, b.min));
            if b.max > b.min {
                seg.push((x, b.max));
            }
            prev = Some(b.key);
        }
        out
    }
}

/// The per-step timing series of a run, in µs.
#[derive(Debug, Clone)]
pub struct TimingSeries {
    /// The sample period in ns (0 = free-run).
    pub period_ns: u64,
    /// Wake-up latency: wake − release.
    pub latency_us: Envelope,
    /// Cycle duration: done − wake.
    pub cycle_us: Envelope,
    /// Completion time: done − release, what the deadline is checked against.
    pub completion_us: Envelope,
    /// The first missed cycles: step and completion time in µs.
    pub misses: Vec<(u64, f64)>,
    /// All missed cycles.
    pub miss_count: u64,
}

/// Missed cycles marked in the timeline at most.
pub const MISS_MARKS: usize = 2000;

impl TimingSeries {
    /// Empty series.
    pub fn new(period_ns: u64) -> Self {
        TimingSeries {
            period_ns,
            latency_us: Envelope::new(ENVELOPE_BUCKETS),
            cycle_us: Envelope::new(ENVELOPE_BUCKETS),
            completion_us: Envelope::new(ENVELOPE_BUCKETS),
            misses: Vec::new(),
            miss_count: 0,
        }
    }

    /// Adds one cycle's record.
    pub fn add(&mut self, r: &rt_core::ring::CycleRecord) {
        let us = |ns: u64| ns.max(1) as f64 / 1000.0;
        self.cycle_us.push(r.step, us(r.cycle_exec_ns()));
        if self.period_ns > 0 {
            let completion = us(r.done_ns.saturating_sub(r.release_ns));
            self.latency_us.push(r.step, us(r.wake_latency_ns()));
            self.completion_us.push(r.step, completion);
            if r.missed() {
                self.miss_count += 1;
                if self.misses.len() < MISS_MARKS {
                    self.misses.push((r.step, completion));
                }
            }
        }
    }
}

/// A named series of a trajectory plot.
#[derive(Debug, Clone)]
pub struct Named {
    /// The column's name.
    pub name: String,
    /// Its values.
    pub values: Envelope,
}

/// What the trajectory plot shows.
#[derive(Debug, Clone)]
pub struct Trajectories {
    /// The estimated states (the observer's x).
    pub states: Vec<Named>,
    /// The simulation's true states, one per state (empty envelopes when not provided).
    pub true_states: Vec<Envelope>,
    /// The control inputs u.
    pub inputs: Vec<Named>,
}

/// Panels of the trajectory plot at most.
const MAX_PANELS: usize = 16;

const COLORS: [RGBColor; 6] = [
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
fn us_label(ns: u64) -> String {
    format!("{} µs", fmt_num(ns as f64 / 1000.0))
}

/// Width of the legend column beside a chart.
const LEGEND_WIDTH: u32 = 280;

/// How a legend entry is drawn.
#[derive(Debug, Clone, Copy)]
enum Mark {
    /// A line of this colour and width.
    Line(RGBColor, u32),
    /// A dashed line.
    Dashed(RGBColor, u32),
    /// A filled box (histogram bars).
    Bar(RGBColor),
    /// A cross (missed cycles).
    Cross(RGBColor),
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Draws one legend entry with its mark at `(x, y)` (the mark's left end, vertically
/// centred) and returns the x where the next entry of a row may start.
fn legend_entry(area: &Area<'_>, x: i32, y: i32, mark: Mark, text: &str) -> Result<i32, PlotError> {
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
    }
    let style = TextStyle::from((FONT, 16).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    area.draw(&Text::new(text.to_string(), (x + 32, y), style))?;
    // The SVG backend cannot measure text: about 7 px per character at this size.
    Ok(x + 32 + (text.chars().count() as f64 * 7.0) as i32 + 24)
}

/// A legend in its own column beside the chart, so that it never hides data.
fn legend_column(area: &Area<'_>, entries: &[(Mark, String)]) -> Result<(), PlotError> {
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

/// One log-spaced histogram bin: lower and upper edge (µs) and count.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bin {
    lo: f64,
    hi: f64,
    count: u64,
}

/// The exponent of the lower edge of the bin holding `us`.
fn bin_index(us: f64) -> i64 {
    (us.log10() * BINS_PER_DECADE).floor() as i64
}

fn bin_edge(i: i64) -> f64 {
    10f64.powf(i as f64 / BINS_PER_DECADE)
}

/// The non-empty log-spaced bins of a histogram of ns values, in µs.
fn log_bins(h: &Histogram<u32>) -> Vec<Bin> {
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
fn us_range<'a>(hs: impl Iterator<Item = &'a Histogram<u32>>) -> Option<(f64, f64)> {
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

/// The percentile markers of a histogram: label, value in µs, colour.
fn markers(h: &Histogram<u32>) -> Vec<(String, f64, RGBColor)> {
    let d = crate::report::Dist::of(h);
    [
        ("p50", d.p50, RGBColor(44, 160, 44)),
        ("p99", d.p99, RGBColor(255, 127, 14)),
        ("p99.9", d.p999, RGBColor(148, 103, 189)),
        ("max", d.max, RGBColor(214, 39, 40)),
    ]
    .into_iter()
    .map(|(n, v, c)| (format!("{n} {}", us_label(v)), v as f64 / 1000.0, c))
    .collect()
}

/// Draws one histogram panel: bars with log-scaled counts on a log-scaled µs axis, and
/// vertical lines at p50, p99, p99.9 and max, with the legend in a column on the right.
fn histogram_panel(
    area: &Area<'_>,
    title: &str,
    h: &Histogram<u32>,
    x_range: (f64, f64),
    color: RGBColor,
) -> Result<(), PlotError> {
    let (plot, side) = area.split_horizontally(WIDTH - LEGEND_WIDTH);
    let bins = log_bins(h);
    let top = bins.iter().map(|b| b.count).max().unwrap_or(1) as f64;
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, (FONT, 22))
        .margin(12)
        .margin_right(20)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(
            (x_range.0..x_range.1).log_scale(),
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
        .label_style((FONT, 16))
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
    for (label, v, c) in markers(h) {
        chart.draw_series(LineSeries::new(
            [(v.max(x_range.0), 0.7), (v.max(x_range.0), top * 3.0)],
            c.stroke_width(2),
        ))?;
        entries.push((Mark::Line(c, 2), label));
    }
    legend_column(&side, &entries)
}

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
    let range = us_range(std::iter::once(h)).unwrap_or((0.001, 1.0));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        histogram_panel(
            &root,
            &format!(
                "Wake-up latency (wake − release), period {}",
                us_label(period_ns)
            ),
            h,
            range,
            COLORS[0],
        )?;
        root.present()?;
    }
    Ok(svg)
}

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
            )?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// The y range for a log-scaled axis in µs holding `ranges` and `lines`, with some room.
fn log_y_range(ranges: &[Option<(f64, f64)>], lines: &[f64]) -> (f64, f64) {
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

fn draw_envelope<DB: DrawingBackend, CT>(
    chart: &mut ChartContext<'_, DB, CT>,
    e: &Envelope,
    style: ShapeStyle,
) -> Result<(), PlotError>
where
    CT: plotters::coord::CoordTranslate<From = (f64, f64)>,
    DB::ErrorType: 'static,
{
    for seg in e.segments() {
        chart
            .draw_series(LineSeries::new(seg, style))
            .map_err(|e| PlotError(e.to_string()))?;
    }
    Ok(())
}

fn width_note(width: u64) -> String {
    if width > 1 {
        format!(" (min/max per {width} steps)")
    } else {
        String::new()
    }
}

/// `timeline.svg`: wake-up latency, cycle duration and completion time per step on a
/// log-scaled µs axis, with the period and the deadline as horizontal lines and the missed
/// cycles marked. In free-run only the cycle duration, as the title says.
pub fn timeline_svg(t: &TimingSeries) -> Result<String, PlotError> {
    let Some((x0, x1)) = t.cycle_us.x_range() else {
        return Ok(placeholder_svg("Timeline", "no cycles were recorded"));
    };
    let periodic = t.period_ns > 0;
    let period_us = t.period_ns as f64 / 1000.0;
    let lines: Vec<f64> = if periodic { vec![period_us] } else { vec![] };
    let (ylo, yhi) = log_y_range(
        &[
            t.latency_us.y_range(),
            t.cycle_us.y_range(),
            t.completion_us.y_range(),
        ],
        &lines,
    );
    let title = if periodic {
        format!(
            "Timeline: period {}, {} deadline misses{}",
            us_label(t.period_ns),
            t.miss_count,
            width_note(t.cycle_us.width())
        )
    } else {
        format!(
            "Timeline: cycle duration (free-run, period 0: no wake-up latency){}",
            width_note(t.cycle_us.width())
        )
    };
    let xr = x0 as f64..(x1 as f64).max(x0 as f64 + 1.0);
    let grey = RGBColor(90, 90, 90);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 560)).into_drawing_area();
        root.fill(&WHITE)?;
        let (plot, side) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
        let mut chart = ChartBuilder::on(&plot)
            .caption(title, (FONT, 22))
            .margin(12)
            .margin_right(20)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(xr.clone(), (ylo..yhi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("µs (log scale)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 17))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.12))
            .draw()?;
        let mut entries = Vec::new();
        if periodic {
            draw_envelope(
                &mut chart,
                &t.completion_us,
                COLORS[2].mix(0.8).stroke_width(1),
            )?;
            entries.push((
                Mark::Line(COLORS[2], 2),
                "completion (done − release)".to_string(),
            ));
            draw_envelope(&mut chart, &t.latency_us, COLORS[0].stroke_width(1))?;
            entries.push((
                Mark::Line(COLORS[0], 2),
                "wake-up latency (wake − release)".to_string(),
            ));
        }
        draw_envelope(&mut chart, &t.cycle_us, COLORS[1].stroke_width(1))?;
        entries.push((
            Mark::Line(COLORS[1], 2),
            "cycle duration (done − wake)".to_string(),
        ));
        if periodic {
            let line = [(xr.start, period_us), (xr.end, period_us)];
            chart.draw_series(LineSeries::new(line, RED.stroke_width(3)))?;
            chart.draw_series(DashedLineSeries::new(line, 8, 6, grey.stroke_width(2)))?;
            entries.push((
                Mark::Dashed(grey, 2),
                format!("period T = {}", us_label(t.period_ns)),
            ));
            entries.push((
                Mark::Line(RED, 3),
                "deadline: done ≤ release + T".to_string(),
            ));
            if !t.misses.is_empty() {
                chart.draw_series(
                    t.misses
                        .iter()
                        .map(|&(s, v)| Cross::new((s as f64, v), 4, RED.stroke_width(1))),
                )?;
                entries.push((Mark::Cross(RED), format!("missed: {}", t.miss_count)));
            }
        }
        legend_column(&side, &entries)?;
        root.present()?;
    }
    Ok(svg)
}

/// A linear y range holding `ranges`, with some room (and some height for a flat series).
fn lin_y_range(ranges: &[Option<(f64, f64)>]) -> (f64, f64) {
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

/// `trajectories.svg`: one panel per state (the estimate, and the true state where the
/// simulation provides it) and per control input.
pub fn trajectories_svg(t: &Trajectories) -> Result<String, PlotError> {
    let total = t.states.len() + t.inputs.len();
    let x_range = t
        .states
        .iter()
        .chain(&t.inputs)
        .filter_map(|n| n.values.x_range())
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
    let Some((x0, x1)) = x_range else {
        return Ok(placeholder_svg(
            "Trajectories",
            "GEMSTrace.log holds no steps",
        ));
    };
    let shown = total.min(MAX_PANELS);
    let cols = if shown > 4 { 2 } else { 1 };
    let rows = shown.div_ceil(cols);
    let has_truth = t.true_states.iter().any(|e| !e.is_empty());
    let width = t
        .states
        .iter()
        .chain(&t.inputs)
        .map(|n| n.values.width())
        .max()
        .unwrap_or(1);
    let mut title = format!(
        "Trajectories from GEMSTrace.log: {} states, {} inputs{}",
        t.states.len(),
        t.inputs.len(),
        width_note(width)
    );
    if shown < total {
        title.push_str(&format!(", first {shown} of {total} shown"));
    }
    let truth_color = RGBColor(170, 170, 170);
    let mut svg = String::new();
    {
        let height = 80 + rows as u32 * 240;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (head, body) = root.split_vertically(80);
        head.draw(&Text::new(
            title,
            (WIDTH as i32 / 2, 12),
            TextStyle::from((FONT, 22).into_font())
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Top)),
        ))?;
        let mut x = 90;
        x = legend_entry(
            &head,
            x,
            58,
            Mark::Line(COLORS[0], 2),
            "state estimate x (observer)",
        )?;
        x = legend_entry(
            &head,
            x,
            58,
            Mark::Line(truth_color, 5),
            if has_truth {
                "true state (truth.csv)"
            } else {
                "true state: not provided by the simulation"
            },
        )?;
        legend_entry(&head, x, 58, Mark::Line(COLORS[3], 2), "control input u")?;
        let panels = body.split_evenly((rows, cols));
        let xr = x0 as f64..(x1 as f64).max(x0 as f64 + 1.0);
        let n_states = t.states.len();
        for (i, area) in panels.iter().enumerate().take(shown) {
            let (named, truth, color) = if i < n_states {
                (&t.states[i], t.true_states.get(i), COLORS[0])
            } else {
                (&t.inputs[i - n_states], None, COLORS[3])
            };
            let kind = if i < n_states { "state" } else { "input" };
            let truth = truth.filter(|e| !e.is_empty());
            let (ylo, yhi) =
                lin_y_range(&[named.values.y_range(), truth.and_then(Envelope::y_range)]);
            let tiny = (yhi - ylo) * 1e-9;
            let y_fmt = move |v: &f64| {
                if v.abs() < tiny {
                    "0".to_string()
                } else {
                    fmt_num(*v)
                }
            };
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{kind} {}", named.name), (FONT, 18))
                .margin(8)
                .margin_right(24)
                .x_label_area_size(36)
                .y_label_area_size(72)
                .build_cartesian_2d(xr.clone(), ylo..yhi)?;
            chart
                .configure_mesh()
                .x_labels(8)
                .y_labels(6)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&y_fmt)
                .label_style((FONT, 15))
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(BLACK.mix(0.12))
                .draw()?;
            if let Some(tr) = truth {
                draw_envelope(&mut chart, tr, truth_color.stroke_width(5))?;
            }
            draw_envelope(&mut chart, &named.values, color.stroke_width(2))?;
        }
        root.present()?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_is_exact_up_to_its_cap_and_keeps_extremes_beyond() {
        let mut e = Envelope::new(8);
        for s in 0..8 {
            e.push(s, s as f64);
        }
        assert_eq!(e.width(), 1);
        assert_eq!(
            e.segments(),
            vec![(0..8).map(|s| (s as f64, s as f64)).collect::<Vec<_>>()]
        );
        let mut e = Envelope::new(8);
        for s in 0..1000u64 {
            e.push(s, if s == 777 { 1e6 } else { (s % 3) as f64 });
        }
        assert!(
            e.buckets.len() <= 8 && e.buckets.len() > 4,
            "{}",
            e.buckets.len()
        );
        assert_eq!(e.y_range(), Some((0.0, 1e6)));
        assert_eq!(e.x_range().map(|r| r.0), Some(0));
    }

    #[test]
    fn envelope_gaps_split_the_line() {
        let mut e = Envelope::new(16);
        for s in [0, 1, 2, 5, 6] {
            e.push(s, 1.0);
        }
        e.push(7, f64::NAN);
        e.push(8, 2.0);
        let segs = e.segments();
        assert_eq!(segs.len(), 3, "{segs:?}");
    }

    #[test]
    fn log_bins_count_every_sample() {
        let mut h = Histogram::<u32>::new_with_bounds(1, 100_000_000_000, 3).unwrap();
        for v in [1_000u64, 1_100, 20_000, 20_500, 5_000_000] {
            h.record(v).unwrap();
        }
        let bins = log_bins(&h);
        assert_eq!(bins.iter().map(|b| b.count).sum::<u64>(), 5);
        assert!(bins.windows(2).all(|w| w[0].hi <= w[1].lo * 1.000_001));
        for b in &bins {
            assert!(b.lo < b.hi);
        }
    }

    #[test]
    fn svgs_carry_text_elements() {
        let mut stats = Stats::new(0);
        let mut series = TimingSeries::new(1_000_000);
        for step in 0..500u64 {
            let r = rt_core::ring::CycleRecord {
                step,
                release_ns: step * 1_000_000,
                wake_ns: step * 1_000_000 + 20_000 + step * 10,
                done_ns: step * 1_000_000 + 40_000,
                call_ns: [1_000, 5_000 + step, 2_000],
                ..Default::default()
            };
            stats.add(&r, Call::Obs);
            series.add(&r);
        }
        for svg in [
            latency_svg(&stats, 1_000_000).unwrap(),
            calls_svg(&stats).unwrap(),
            timeline_svg(&series).unwrap(),
            placeholder_svg("t", "m"),
        ] {
            assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
            assert!(svg.contains("<text"));
        }
    }

    #[test]
    fn numbers_read_like_g() {
        assert_eq!(fmt_num(1000.0), "1000");
        assert_eq!(fmt_num(12.34), "12.3");
        assert_eq!(fmt_num(0.5), "0.5");
        assert_eq!(fmt_num(2.0), "2");
        assert_eq!(fmt_num(0.0), "0");
    }
}
