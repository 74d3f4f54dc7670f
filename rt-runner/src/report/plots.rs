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

use crate::logs::logger::Stats;
use crate::logs::trace_csv;
use crate::report::kpi::KpiSection;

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
/// use rt_runner::report::plots::Envelope;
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
    /// The first cycles after skipped periods: step and periods skipped before it.
    pub skips: Vec<(u64, u32)>,
    /// All skipped periods.
    pub skipped_total: u64,
    /// The first steps whose plant over UDP did not reply in time: step and cycle duration
    /// in µs.
    pub io_timeouts: Vec<(u64, f64)>,
    /// All such steps.
    pub io_timeout_count: u64,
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
            skips: Vec::new(),
            skipped_total: 0,
            io_timeouts: Vec::new(),
            io_timeout_count: 0,
        }
    }

    /// Adds one cycle's record.
    pub fn add(&mut self, r: &rt_core::ring::CycleRecord) {
        let us = |ns: u64| ns.max(1) as f64 / 1000.0;
        self.cycle_us.push(r.step, us(r.cycle_exec_ns()));
        if r.io_rtt_ns == rt_core::ring::IO_TIMEOUT {
            self.io_timeout_count += 1;
            if self.io_timeouts.len() < MISS_MARKS {
                self.io_timeouts.push((r.step, us(r.cycle_exec_ns())));
            }
        }
        if self.period_ns > 0 {
            let completion = us(r.done_ns.saturating_sub(r.release_ns));
            self.latency_us.push(r.step, us(r.wake_latency_ns()));
            self.completion_us.push(r.step, completion);
            if r.skipped_before > 0 {
                self.skipped_total += u64::from(r.skipped_before);
                if self.skips.len() < MISS_MARKS {
                    self.skips.push((r.step, r.skipped_before));
                }
            }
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
#[derive(Debug, Clone, Default)]
pub struct Trajectories {
    /// The estimated states (the observer's x).
    pub states: Vec<Named>,
    /// The simulation's true states, one per state (empty envelopes when not provided).
    pub true_states: Vec<Envelope>,
    /// The measurements y, as the observer saw them.
    pub outputs: Vec<Named>,
    /// The control inputs u.
    pub inputs: Vec<Named>,
    /// Estimate minus true state per state (see `lag`); empty without `truth.csv`.
    pub errors: Vec<Envelope>,
    /// The plugins' sample period: the x-axis is the time when known, else the step.
    pub sample_time_s: Option<f64>,
    /// Steps from a row's `y` and true state to the estimate made from them: 1 in the
    /// specification's order (the observer runs first, on the previous cycle's measurement),
    /// 0 in `gems` and `io-first` (it runs after the plant). The measurements and true states
    /// of step `k` are drawn at step `k + lag`, beside the estimate they lead to.
    pub lag: u64,
    /// References and input bounds to draw.
    pub kpi: KpiSection,
}

/// [`Trajectories::lag`] for an order name of `report.json`.
pub fn observer_lag(order: &str) -> u64 {
    match order {
        "gems" | "io-first" => 0,
        _ => 1,
    }
}

/// The unit a signal's name carries: `pos[m]`, `pos (m)`, or a suffix such as `_m`, `_s`,
/// `_rad`, `_N` (SI symbols and a few common ones).
///
/// ```
/// use rt_runner::report::plots::unit_of;
/// assert_eq!(unit_of("cart_pos_m"), Some("m".into()));
/// assert_eq!(unit_of("F [kN]"), Some("kN".into()));
/// assert_eq!(unit_of("cart_pos"), None);
/// ```
pub fn unit_of(name: &str) -> Option<String> {
    const SUFFIXES: [&str; 22] = [
        "m", "mm", "cm", "km", "s", "ms", "us", "ns", "rad", "deg", "N", "kN", "Nm", "kg", "V",
        "A", "W", "kW", "K", "Pa", "bar", "Hz",
    ];
    let n = name.trim();
    for (open, close) in [('[', ']'), ('(', ')')] {
        if let Some(rest) = n.strip_suffix(close) {
            if let Some(i) = rest.rfind(open) {
                let u = rest[i + 1..].trim();
                if !u.is_empty() && i > 0 {
                    return Some(u.to_string());
                }
            }
        }
    }
    let (_, suffix) = n.rsplit_once('_')?;
    SUFFIXES.contains(&suffix).then(|| suffix.to_string())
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
    /// A dot (measurements).
    Dot(RGBColor),
    /// A triangle (skipped periods).
    Triangle(RGBColor),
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

/// The percentile markers of a histogram: label, value in µs, colour, dashed. A marker
/// equal to the next one says so (`p99.9 5.4 ms (= max)`): the dashed line is drawn over
/// the solid one, so both stay visible.
fn markers(h: &Histogram<u32>) -> Vec<(String, f64, RGBColor, bool)> {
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

/// Tick values for a log axis: 1, 2, 3, 5 and 7 times each power of ten in `lo..=hi`.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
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

/// Draws one histogram panel: bars with log-scaled counts on a log-scaled µs axis (ticks at
/// 1, 2, 3, 5, 7 per decade), vertical lines at p50, p99, p99.9 and max, and the period when
/// given, with the legend in a column on the right.
fn histogram_panel(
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

/// How [`draw_envelope`] draws.
#[derive(Debug, Clone, Copy)]
enum Draw {
    /// Polylines.
    Line(ShapeStyle),
    /// A dot per point.
    Dots(RGBColor),
}

/// Draws an envelope with its x (the step) mapped by `fx`.
fn draw_envelope<DB: DrawingBackend, CT>(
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

/// The identity, for [`draw_envelope`] by step.
fn by_step(step: f64) -> f64 {
    step
}

fn width_note(width: u64) -> String {
    if width > 1 {
        format!(" (min/max per {width} steps)")
    } else {
        String::new()
    }
}

/// A timeline panel's chart: steps against log-scaled µs with chosen ticks.
type TimelineChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, WithKeyPoints<LogCoord<f64>>>>;

/// What draws a timeline panel's series and adds their legend entries.
type TimelineDraw<'c> =
    dyn FnMut(&mut TimelineChart<'_, '_>, &mut Vec<(Mark, String)>) -> Result<(), PlotError> + 'c;

/// A chart on `area` against log-scaled µs (ticks at 1, 2, 3, 5, 7 per decade) in the
/// report's style: `x` is the x-axis' description and its number of labels, `x_label`
/// formats them.
fn log_us_chart<'a, 'b>(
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

/// `timeline.svg`, in two panels over the steps on log-scaled µs axes. Above, what the
/// deadline is checked against: the completion time (done − release) with the deadline
/// (release + T) as a red line, the missed cycles as crosses and the cycles after skipped
/// periods as triangles. Below, the wake-up latency and the cycle duration (done − wake),
/// with the period T as a dashed line: the budget one cycle's work has. In free-run only the
/// cycle duration, as the title says.
pub fn timeline_svg(t: &TimingSeries) -> Result<String, PlotError> {
    let Some((x0, x1)) = t.cycle_us.x_range() else {
        return Ok(placeholder_svg("Timeline", "no cycles were recorded"));
    };
    let periodic = t.period_ns > 0;
    let period_us = t.period_ns as f64 / 1000.0;
    let lines: Vec<f64> = if periodic { vec![period_us] } else { vec![] };
    let title = if periodic {
        format!(
            "Timeline: period {}, {} deadline misses, {} skipped periods{}",
            us_label(t.period_ns),
            t.miss_count,
            t.skipped_total,
            width_note(t.cycle_us.width())
        )
    } else {
        format!(
            "Timeline: cycle duration (free-run, period 0: no wake-up latency){}",
            width_note(t.cycle_us.width())
        )
    };
    let xr = x0 as f64..(x1 as f64).max(x0 as f64 + 1.0);
    let grey = RGBColor(60, 60, 60);
    let skip_color = RGBColor(230, 120, 0);
    let mut svg = String::new();
    {
        let height = if periodic { 860 } else { 480 };
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (head, body) = root.split_vertically(44);
        head.draw(&Text::new(
            title,
            (WIDTH as i32 / 2, 12),
            TextStyle::from((FONT, 22).into_font())
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Top)),
        ))?;
        let areas = if periodic {
            body.split_evenly((2, 1))
        } else {
            vec![body]
        };
        let panel = |area: &Area<'_>,
                     caption: &str,
                     ranges: &[Option<(f64, f64)>],
                     draw: &mut TimelineDraw<'_>|
         -> Result<(), PlotError> {
            let (plot, side) = area.split_horizontally(WIDTH - LEGEND_WIDTH);
            let y = log_y_range(ranges, &lines);
            let by_step = |v: &f64| format!("{v:.0}");
            let mut chart = log_us_chart(&plot, caption, xr.clone(), y, ("step", 10), &by_step)?;
            let mut entries = Vec::new();
            draw(&mut chart, &mut entries)?;
            legend_column(&side, &entries)
        };
        if periodic {
            let top = log_y_range(&[t.completion_us.y_range()], &lines).1;
            panel(
                &areas[0],
                "Completion against the deadline",
                &[t.completion_us.y_range()],
                &mut |chart, entries| {
                    draw_envelope(
                        chart,
                        &t.completion_us,
                        &by_step,
                        Draw::Line(COLORS[2].stroke_width(1)),
                    )?;
                    entries.push((
                        Mark::Line(COLORS[2], 2),
                        "completion (done − release)".to_string(),
                    ));
                    chart.draw_series(LineSeries::new(
                        [(xr.start, period_us), (xr.end, period_us)],
                        RED.stroke_width(3),
                    ))?;
                    entries.push((
                        Mark::Line(RED, 3),
                        format!("deadline: release + {}", us_label(t.period_ns)),
                    ));
                    if !t.misses.is_empty() {
                        chart.draw_series(
                            t.misses
                                .iter()
                                .map(|&(s, v)| Cross::new((s as f64, v), 5, RED.stroke_width(2))),
                        )?;
                    }
                    entries.push((Mark::Cross(RED), format!("missed: {}", t.miss_count)));
                    if !t.skips.is_empty() {
                        let y = top / 1.25;
                        chart.draw_series(t.skips.iter().map(|&(s, _)| {
                            TriangleMarker::new((s as f64, y), 6, skip_color.filled())
                        }))?;
                    }
                    entries.push((
                        Mark::Triangle(skip_color),
                        format!(
                            "skipped periods: {} (before {} cycles)",
                            t.skipped_total,
                            t.skips.len()
                        ),
                    ));
                    Ok(())
                },
            )?;
        }
        let work = areas.last().expect("one panel at least");
        panel(
            work,
            if periodic {
                "Wake-up latency and cycle duration against the period"
            } else {
                "Cycle duration"
            },
            &[t.latency_us.y_range(), t.cycle_us.y_range()],
            &mut |chart, entries| {
                if periodic {
                    draw_envelope(
                        chart,
                        &t.latency_us,
                        &by_step,
                        Draw::Line(COLORS[0].stroke_width(1)),
                    )?;
                    entries.push((
                        Mark::Line(COLORS[0], 2),
                        "wake-up latency (wake − release)".to_string(),
                    ));
                }
                draw_envelope(
                    chart,
                    &t.cycle_us,
                    &by_step,
                    Draw::Line(COLORS[1].stroke_width(1)),
                )?;
                entries.push((
                    Mark::Line(COLORS[1], 2),
                    "cycle duration (done − wake)".to_string(),
                ));
                // A plant over UDP: the cycles whose reply did not come in time.
                if t.io_timeout_count > 0 {
                    let purple = RGBColor(140, 40, 160);
                    chart.draw_series(
                        t.io_timeouts
                            .iter()
                            .map(|&(s, v)| Cross::new((s as f64, v), 5, purple.stroke_width(2))),
                    )?;
                    entries.push((
                        Mark::Cross(purple),
                        format!("io timeouts: {}", t.io_timeout_count),
                    ));
                }
                if periodic {
                    chart.draw_series(DashedLineSeries::new(
                        [(xr.start, period_us), (xr.end, period_us)],
                        8,
                        6,
                        grey.stroke_width(2),
                    ))?;
                    entries.push((
                        Mark::Dashed(grey, 2),
                        format!("period T = {}", us_label(t.period_ns)),
                    ));
                }
                Ok(())
            },
        )?;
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

/// A reference as `(from step, value)` segments (the first from step 0, then the changes of
/// scenario events), with its band.
type PanelReference = (Vec<(u64, f64)>, Option<f64>);

/// One panel of `trajectories.svg`.
#[derive(Debug)]
struct Panel<'a> {
    title: String,
    /// The line (estimate or input) and its colour.
    line: Option<(&'a Envelope, RGBColor)>,
    /// The true state, drawn `lag` steps later.
    truth: Option<&'a Envelope>,
    /// Measurements, drawn as dots `lag` steps later.
    dots: Vec<&'a Envelope>,
    /// The references with their bands.
    refs: Vec<PanelReference>,
    /// Input bounds.
    bounds: Option<(f64, f64)>,
}

/// The state an output measures, by name: the longest state name that the output's name
/// is or starts with followed by `_` (`cart_pos_meas` measures `cart_pos`).
fn measured_state(output: &str, states: &[Named]) -> Option<usize> {
    states
        .iter()
        .enumerate()
        .filter(|(_, s)| {
            output == s.name
                || output
                    .strip_prefix(s.name.as_str())
                    .is_some_and(|r| r.starts_with('_'))
        })
        .max_by_key(|(_, s)| s.name.len())
        .map(|(i, _)| i)
}

/// The panels: one per state (estimate, true state, the measurements of it), one per output
/// that measures no state by name, one per input; references and bounds where declared.
fn panels(t: &Trajectories) -> Vec<Panel<'_>> {
    let title = |kind: &str, name: &str| match unit_of(name) {
        Some(u) => format!("{kind} {name}  [{u}]"),
        None => format!("{kind} {name}"),
    };
    let mut out: Vec<Panel<'_>> = Vec::new();
    let mut columns: Vec<(String, usize)> = Vec::new();
    let names = |v: &[Named]| v.iter().map(|n| n.name.clone()).collect::<Vec<_>>();
    for (i, (s, col)) in t
        .states
        .iter()
        .zip(trace_csv::unique(&names(&t.states)))
        .enumerate()
    {
        columns.push((format!("x.{col}"), out.len()));
        out.push(Panel {
            title: title("state", &s.name),
            line: Some((&s.values, COLORS[0])),
            truth: t.true_states.get(i).filter(|e| !e.is_empty()),
            dots: Vec::new(),
            refs: Vec::new(),
            bounds: None,
        });
    }
    for (o, col) in t.outputs.iter().zip(trace_csv::unique(&names(&t.outputs))) {
        let at = match measured_state(&o.name, &t.states) {
            Some(i) => i,
            None => {
                out.push(Panel {
                    title: title("output", &o.name),
                    line: None,
                    truth: None,
                    dots: Vec::new(),
                    refs: Vec::new(),
                    bounds: None,
                });
                out.len() - 1
            }
        };
        out[at].dots.push(&o.values);
        columns.push((format!("y.{col}"), at));
    }
    for (u, col) in t.inputs.iter().zip(trace_csv::unique(&names(&t.inputs))) {
        let column = format!("u.{col}");
        let bounds = t
            .kpi
            .input_bounds
            .iter()
            .find(|b| b.column == column)
            .map(|b| (b.lower, b.upper));
        columns.push((column, out.len()));
        out.push(Panel {
            title: title("input", &u.name),
            line: Some((&u.values, COLORS[3])),
            truth: None,
            dots: Vec::new(),
            refs: Vec::new(),
            bounds,
        });
    }
    for tr in &t.kpi.tracks {
        if let Some((_, i)) = columns.iter().find(|(c, _)| *c == tr.column) {
            let mut segments = vec![(0, tr.reference)];
            segments.extend(tr.changes.iter().copied());
            out[*i].refs.push((segments, tr.band));
        }
    }
    out
}

/// Where each segment of a reference is drawn: `(x from, x to, value)`, from its step (or
/// the plot's start) to the next segment's step (or the plot's end), `fx` turning steps into
/// the x axis; segments outside the plot are left out.
fn reference_spans(
    segments: &[(u64, f64)],
    xr: &std::ops::Range<f64>,
    fx: &dyn Fn(f64) -> f64,
) -> Vec<(f64, f64, f64)> {
    segments
        .iter()
        .enumerate()
        .map(|(k, &(from, r))| {
            let end = segments.get(k + 1).map_or(xr.end, |&(s, _)| fx(s as f64));
            (fx(from as f64).max(xr.start), end.min(xr.end), r)
        })
        .filter(|(a, b, _)| a < b)
        .collect()
}

/// A chart of `trajectories.svg`: `xr` in steps or seconds (`dt` known), linear y.
fn time_chart<'a, 'b>(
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

/// `trajectories.svg`: one panel per state (the estimate, the true state where the
/// simulation provides it, and the measurements of that state as dots), per output that
/// measures no state by name, and per control input; the declared references (with their
/// bands) and input bounds; and, when `truth.csv` has the states, a panel of estimate minus
/// truth. The x-axis is the time `step * sample_time_s`, or the step in a free-run without it.
pub fn trajectories_svg(t: &Trajectories) -> Result<String, PlotError> {
    let x_range = t
        .states
        .iter()
        .chain(&t.inputs)
        .chain(&t.outputs)
        .filter_map(|n| n.values.x_range())
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
    let Some((x0, x1)) = x_range else {
        return Ok(placeholder_svg(
            "Trajectories",
            "GEMSTrace.log holds no steps",
        ));
    };
    let mut all = panels(t);
    let has_errors = t.errors.iter().any(|e| !e.is_empty());
    let total = all.len() + usize::from(has_errors);
    let shown = total.min(MAX_PANELS);
    let cols = if shown > 4 { 2 } else { 1 };
    let rows = shown.div_ceil(cols);
    let has_truth = t.true_states.iter().any(|e| !e.is_empty());
    let has_dots = all.iter().any(|p| !p.dots.is_empty());
    let has_refs = all.iter().any(|p| !p.refs.is_empty());
    let has_bounds = all.iter().any(|p| p.bounds.is_some());
    let width = t
        .states
        .iter()
        .chain(&t.inputs)
        .map(|n| n.values.width())
        .max()
        .unwrap_or(1);
    let mut title = format!(
        "Trajectories: {} states, {} outputs, {} inputs{}",
        t.states.len(),
        t.outputs.len(),
        t.inputs.len(),
        width_note(width)
    );
    if shown < total {
        title.push_str(&format!(", first {shown} of {total} panels shown"));
    }
    let dt = t.sample_time_s;
    let lag = t.lag as f64;
    let fx = move |step: f64| dt.map_or(step, |d| step * d);
    let fx_later = move |step: f64| fx(step + lag);
    let x_desc = if dt.is_some() {
        "time [s]".to_string()
    } else {
        "step (free-run without [cycle] sample_time_s: the time is unknown)".to_string()
    };
    let truth_color = RGBColor(170, 170, 170);
    let ref_color = RGBColor(44, 160, 44);
    let bound_color = RGBColor(120, 0, 0);
    let mut svg = String::new();
    {
        let head_h = 112;
        let height = head_h + rows as u32 * 250;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (head, body) = root.split_vertically(head_h);
        head.draw(&Text::new(
            title,
            (WIDTH as i32 / 2, 10),
            TextStyle::from((FONT, 22).into_font())
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Top)),
        ))?;
        let mut entries: Vec<(Mark, String)> = vec![
            (Mark::Line(COLORS[0], 2), "estimate x (observer)".into()),
            (
                Mark::Line(truth_color, 5),
                if has_truth {
                    "true state (truth.csv)".into()
                } else {
                    "true state: not provided".into()
                },
            ),
        ];
        if has_dots {
            entries.push((Mark::Dot(COLORS[1]), "measurement y".into()));
        }
        entries.push((Mark::Line(COLORS[3], 2), "control input u".into()));
        if has_refs {
            entries.push((Mark::Dashed(ref_color, 2), "reference ± band".into()));
        }
        if has_bounds {
            entries.push((Mark::Dashed(bound_color, 2), "input bounds".into()));
        }
        let (mut x, mut y) = (24, 50);
        for (mark, text) in &entries {
            let next = legend_entry(&head, x, y, *mark, text)?;
            if next > WIDTH as i32 - 260 {
                x = 24;
                y += 28;
            } else {
                x = next;
            }
        }
        let areas = body.split_evenly((rows, cols));
        let xr = fx(x0 as f64)..fx((x1 as f64).max(x0 as f64 + 1.0) + lag);
        let mut areas = areas.iter().take(shown);
        for p in all
            .drain(..)
            .take(shown - usize::from(has_errors && shown == total))
        {
            let Some(area) = areas.next() else { break };
            let mut ranges = vec![
                p.line.and_then(|(e, _)| e.y_range()),
                p.truth.and_then(Envelope::y_range),
            ];
            ranges.extend(p.dots.iter().map(|e| e.y_range()));
            for (segments, band) in &p.refs {
                let b = band.unwrap_or(0.0);
                ranges.extend(segments.iter().map(|(_, r)| Some((r - b, r + b))));
            }
            let spans = |segments: &[(u64, f64)]| reference_spans(segments, &xr, &fx);
            if let Some((lo, hi)) = p.bounds {
                ranges.push(Some((lo, hi)));
            }
            let (ylo, yhi) = lin_y_range(&ranges);
            let mut chart = time_chart(area, &p.title, xr.clone(), (ylo, yhi), &x_desc, dt)?;
            for (segments, band) in &p.refs {
                if let Some(b) = band {
                    for (x0, x1, r) in spans(segments) {
                        chart.draw_series(std::iter::once(Rectangle::new(
                            [(x0, r - b), (x1, r + b)],
                            ref_color.mix(0.15).filled(),
                        )))?;
                    }
                }
            }
            if let Some((lo, hi)) = p.bounds {
                for v in [lo, hi] {
                    chart.draw_series(DashedLineSeries::new(
                        [(xr.start, v), (xr.end, v)],
                        8,
                        5,
                        bound_color.stroke_width(2),
                    ))?;
                }
            }
            if let Some(tr) = p.truth {
                draw_envelope(
                    &mut chart,
                    tr,
                    &fx_later,
                    Draw::Line(truth_color.stroke_width(5)),
                )?;
            }
            for d in &p.dots {
                draw_envelope(&mut chart, d, &fx_later, Draw::Dots(COLORS[1]))?;
            }
            if let Some((e, c)) = p.line {
                draw_envelope(&mut chart, e, &fx, Draw::Line(c.stroke_width(2)))?;
            }
            // Over the data, so that a signal on its reference leaves it visible.
            for (segments, _) in &p.refs {
                for (x0, x1, r) in spans(segments) {
                    chart.draw_series(DashedLineSeries::new(
                        [(x0, r), (x1, r)],
                        8,
                        5,
                        ref_color.stroke_width(2),
                    ))?;
                }
            }
        }
        if has_errors && shown == total {
            if let Some(area) = areas.next() {
                let ranges: Vec<_> = t.errors.iter().map(Envelope::y_range).collect();
                let (ylo, yhi) = lin_y_range(&ranges);
                let mut chart = time_chart(
                    area,
                    "estimate − true state (each state's unit)",
                    xr.clone(),
                    (ylo, yhi),
                    &x_desc,
                    dt,
                )?;
                for (i, (e, s)) in t.errors.iter().zip(&t.states).enumerate() {
                    let c = COLORS[i % COLORS.len()];
                    draw_envelope(&mut chart, e, &fx, Draw::Line(c.stroke_width(1)))?;
                    // The legend entry: an empty series carrying the label.
                    chart
                        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2))
                        });
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK.mix(0.3))
                    .label_font((FONT, 13))
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()?;
            }
        }
        root.present()?;
    }
    Ok(svg)
}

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

    #[test]
    fn log_axes_have_five_ticks_per_decade() {
        let t = log_ticks(1.0, 1000.0);
        assert_eq!(t.len(), 16, "{t:?}");
        assert_eq!(&t[..6], &[1.0, 2.0, 3.0, 5.0, 7.0, 10.0]);
        assert_eq!(
            log_ticks(15.0, 600.0),
            [20.0, 30.0, 50.0, 70.0, 100.0, 200.0, 300.0, 500.0]
        );
    }

    #[test]
    fn equal_percentiles_say_so_and_the_latency_title_counts_the_samples() {
        let mut stats = Stats::new(0);
        for step in 0..10u64 {
            stats.add(
                &rt_core::ring::CycleRecord {
                    step,
                    release_ns: step * 1_000_000,
                    wake_ns: step * 1_000_000 + 5_000,
                    done_ns: step * 1_000_000 + 9_000,
                    ..Default::default()
                },
                Call::Obs,
            );
        }
        let labels: Vec<String> = markers(&stats.wake_latency)
            .into_iter()
            .map(|m| m.0)
            .collect();
        assert_eq!(labels[2], "p99.9 5 µs (= max)");
        assert_eq!(labels[0], "p50 5 µs (= p99 = p99.9 = max)");
        let svg = latency_svg(&stats, 1_000_000).unwrap();
        assert!(svg.contains("10 samples, period 1000 µs"), "title");
        assert!(svg.contains("period T = 1000 µs"), "the period line");
        assert!(svg.contains("(= max)"));
    }

    #[test]
    fn the_timeline_marks_skipped_periods_and_names_period_and_deadline_apart() {
        let mut series = TimingSeries::new(1_000_000);
        for step in 0..20u64 {
            series.add(&rt_core::ring::CycleRecord {
                step,
                release_ns: step * 1_000_000,
                wake_ns: step * 1_000_000 + 1_000,
                done_ns: step * 1_000_000 + if step == 7 { 2_500_000 } else { 9_000 },
                skipped_before: if step == 8 { 2 } else { 0 },
                flags: u8::from(step == 7),
                ..Default::default()
            });
        }
        assert_eq!(series.skips, vec![(8, 2)]);
        let svg = timeline_svg(&series).unwrap();
        assert!(svg.contains("skipped periods: 2 (before 1 cycles)"));
        assert!(svg.contains("deadline: release + 1000 µs"));
        assert!(svg.contains("period T = 1000 µs"));
        assert!(svg.contains("<polygon"), "the skip marker");
    }

    fn named(name: &str, vals: &[f64]) -> Named {
        let mut values = Envelope::new(64);
        for (k, v) in vals.iter().enumerate() {
            values.push(k as u64, *v);
        }
        Named {
            name: name.into(),
            values,
        }
    }

    #[test]
    fn trajectories_by_time_with_measurements_references_bounds_and_errors() {
        let mut t = Trajectories {
            states: vec![
                named("pos", &[0.0, 0.5, 0.9]),
                named("pos_rate", &[1.0, 1.0, 0.5]),
            ],
            outputs: vec![
                named("pos_meas", &[0.1, 0.4, 1.0]),
                named("force_m", &[1.0, 2.0]),
            ],
            inputs: vec![named("u", &[1.0, 0.0, -1.0])],
            sample_time_s: Some(0.5),
            lag: 1,
            ..Trajectories::default()
        };
        t.kpi.tracks.push(crate::report::kpi::TrackedSignal {
            column: "x.pos".into(),
            reference: 1.0,
            reference_from: None,
            band: Some(0.1),
            changes: Vec::new(),
        });
        t.kpi.input_bounds.push(crate::report::kpi::InputBounds {
            column: "u.u".into(),
            lower: -1.0,
            upper: 1.0,
        });
        assert_eq!(measured_state("pos_meas", &t.states), Some(0));
        assert_eq!(measured_state("force_m", &t.states), None);
        let p = panels(&t);
        assert_eq!(p.len(), 4, "pos, pos_rate, force_m, u");
        assert_eq!(p[0].dots.len(), 1);
        assert_eq!(p[0].refs, vec![(vec![(0, 1.0)], Some(0.1))]);
        assert_eq!(p[2].title, "output force_m  [m]");
        assert_eq!(p[3].bounds, Some((-1.0, 1.0)));
        let svg = trajectories_svg(&t).unwrap();
        for text in [
            "time [s]",
            "measurement y",
            "reference ± band",
            "input bounds",
        ] {
            assert!(svg.contains(text), "{text}");
        }
        assert!(!svg.contains("estimate − true state"));
        // A setpoint event at step 1: the reference and its band step with it.
        t.kpi.tracks[0].changes = vec![(1, 0.5)];
        assert_eq!(
            panels(&t)[0].refs,
            vec![(vec![(0, 1.0), (1, 0.5)], Some(0.1))]
        );
        let half = |step: f64| step * 0.5;
        assert_eq!(
            reference_spans(&[(0, 1.0), (1, 0.5), (9, 0.2)], &(0.0..1.5), &half),
            [(0.0, 0.5, 1.0), (0.5, 1.5, 0.5)]
        );
        let stepped = trajectories_svg(&t).unwrap();
        assert_eq!(
            stepped.matches("<rect").count(),
            svg.matches("<rect").count() + 1,
            "one band per reference segment"
        );
        let mut e = Envelope::new(8);
        e.push(1, 0.01);
        t.errors = vec![e, Envelope::new(8)];
        t.sample_time_s = None;
        let svg = trajectories_svg(&t).unwrap();
        assert!(svg.contains("estimate − true state"));
        assert!(svg.contains("step (free-run without [cycle] sample_time_s"));
    }
}
