//! `timeline.svg`: wake-up latency, cycle duration and completion time per step, with the
//! period and the deadline, from a [`TimingSeries`].

use super::*;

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
