//! `trajectories.svg`: each state (estimate against the true state where the simulation
//! provides one) and each control input over the steps, in panels.

use super::*;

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
pub(super) const MAX_PANELS: usize = 16;

/// A reference as `(from step, value)` segments (the first from step 0, then the changes of
/// scenario events), with its band.
pub(super) type PanelReference = (Vec<(u64, f64)>, Option<f64>);

/// One panel of `trajectories.svg`.
#[derive(Debug)]
pub(super) struct Panel<'a> {
    pub(super) title: String,
    /// The line (estimate or input) and its colour.
    line: Option<(&'a Envelope, RGBColor)>,
    /// The true state, drawn `lag` steps later.
    truth: Option<&'a Envelope>,
    /// Measurements, drawn as dots `lag` steps later.
    pub(super) dots: Vec<&'a Envelope>,
    /// The references with their bands.
    pub(super) refs: Vec<PanelReference>,
    /// Input bounds.
    pub(super) bounds: Option<(f64, f64)>,
}

/// The state an output measures, by name: the longest state name that the output's name
/// is or starts with followed by `_` (`cart_pos_meas` measures `cart_pos`).
pub(super) fn measured_state(output: &str, states: &[Named]) -> Option<usize> {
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
pub(super) fn panels(t: &Trajectories) -> Vec<Panel<'_>> {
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
pub(super) fn reference_spans(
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
