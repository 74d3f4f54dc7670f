//! `rt-runner compare DIR|--db FILE [--format md|csv|json]`: the control KPIs by set ×
//! scenario (`rt_offline::compare`), on the terminal or as Markdown, CSV or JSON, and
//! `compare.html` beside the database: the table, the tracked signals of the sets overlaid
//! per scenario, and the per-call timing of the sets side by side.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use rt_offline::compare::Comparison;
use rt_offline::db::Db;

use crate::cli::exit::{Exit, ExitCode};

/// Compare the sets of a campaign.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign folder (with `results.sqlite`).
    dir: Option<PathBuf>,
    /// A results database instead of a campaign folder.
    #[arg(long, conflicts_with = "dir")]
    db: Option<PathBuf>,
    /// Only this campaign's runs (default: every completed run in the database).
    #[arg(long)]
    campaign: Option<String>,
    /// Output format on stdout (default: a table for the terminal).
    #[arg(long, value_parser = ["md", "csv", "json"])]
    format: Option<String>,
}

fn failed(e: impl std::fmt::Display) -> Exit {
    Exit::new(ExitCode::Failed, e.to_string())
}

/// Runs the subcommand.
pub fn main(a: &Args) -> Result<String, Exit> {
    let db_path = match (&a.db, &a.dir) {
        (Some(f), _) => f.clone(),
        (None, Some(d)) => d.join("results.sqlite"),
        (None, None) => {
            return Err(Exit::new(
                ExitCode::Usage,
                "give a campaign folder or --db FILE",
            ))
        }
    };
    if !db_path.is_file() {
        return Err(Exit::new(
            ExitCode::Config,
            format!("{}: no such database", db_path.display()),
        ));
    }
    let db = Db::open(&db_path).map_err(|e| Exit::new(ExitCode::Config, e.0))?;
    let c = rt_offline::compare::load(&db, a.campaign.as_deref())
        .map_err(|e| Exit::new(ExitCode::Config, e.0))?;
    if c.cells.is_empty() {
        return Err(Exit::new(
            ExitCode::Failed,
            format!("{}: no completed runs to compare", db_path.display()),
        ));
    }
    let html_path = db_path.with_file_name("compare.html");
    let page = html(&db, &c).map_err(failed)?;
    std::fs::write(&html_path, page)
        .map_err(|e| failed(format!("cannot write {}: {e}", html_path.display())))?;
    Ok(match a.format.as_deref() {
        Some("md") => c.table(true),
        Some("csv") => c.csv(),
        Some("json") => serde_json::to_string_pretty(&c.json()).expect("JSON serialises") + "\n",
        _ => format!("{}wrote {}\n", c.table(false), html_path.display()),
    })
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The first completed run folder of each set in a scenario (lowest seed).
fn run_dirs(db: &Db, scenario: &str) -> Result<Vec<(String, PathBuf)>, String> {
    let mut q = db
        .conn()
        .prepare(
            "SELECT set_name, dir FROM runs WHERE status = 'completed' AND scenario = ?1
             AND set_name IS NOT NULL ORDER BY set_name, seed",
        )
        .map_err(|e| e.to_string())?;
    let rows = q
        .query_map([scenario], |r| {
            Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?))
        })
        .map_err(|e| e.to_string())?;
    let mut out: Vec<(String, PathBuf)> = Vec::new();
    for r in rows {
        let (s, d) = r.map_err(|e| e.to_string())?;
        if !out.iter().any(|(x, _)| *x == s) {
            out.push((s, PathBuf::from(d)));
        }
    }
    Ok(out)
}

/// `trace.csv`'s tracked columns (from `report.json`'s `kpi_spec`) with `t_s` (or the step).
fn tracked(dir: &Path) -> Vec<(String, Vec<(f64, f64)>)> {
    let spec: Vec<String> = std::fs::read(dir.join("report.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|r| {
            r.get("kpi_spec")?.get("tracks")?.as_array().map(|a| {
                a.iter()
                    .filter_map(|t| t.get("column")?.as_str().map(str::to_string))
                    .collect()
            })
        })
        .unwrap_or_default();
    let Ok(mut r) = csv::Reader::from_path(dir.join("trace.csv")) else {
        return Vec::new();
    };
    let Ok(head) = r.headers().cloned() else {
        return Vec::new();
    };
    let idx: Vec<(String, usize)> = spec
        .iter()
        .filter_map(|c| head.iter().position(|h| h == c).map(|i| (c.clone(), i)))
        .collect();
    let mut out: Vec<(String, Vec<(f64, f64)>)> =
        idx.iter().map(|(c, _)| (c.clone(), Vec::new())).collect();
    for rec in r.records().flatten() {
        let t = rec
            .get(1)
            .and_then(|s| s.parse::<f64>().ok())
            .or_else(|| rec.get(0).and_then(|s| s.parse::<f64>().ok()))
            .unwrap_or(0.0);
        for (k, (_, i)) in idx.iter().enumerate() {
            if let Some(v) = rec.get(*i).and_then(|s| s.parse::<f64>().ok()) {
                out[k].1.push((t, v));
            }
        }
    }
    out
}

type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// Named series of `(t, value)` points.
type Series = Vec<(String, Vec<(f64, f64)>)>;

fn overlay_svg(title: &str, series: &[(String, Vec<(f64, f64)>)]) -> DrawResult<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (700, 300)).into_drawing_area();
        root.fill(&WHITE)?;
        let pts = series.iter().flat_map(|(_, p)| p.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 >= x1 {
            x1 = x0 + 1.0;
        }
        if y0 >= y1 {
            y0 -= 0.5;
            y1 += 0.5;
        }
        let pad = (y1 - y0) * 0.05;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
        chart.configure_mesh().x_desc("time [s]").draw()?;
        for (i, (name, p)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(p.iter().copied(), color.stroke_width(2)))?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}

/// Per function, the sets' median min/p50/p99/p99.9/max over their runs, on a log scale.
fn calls_svg(function: &str, sets: &BTreeMap<String, [f64; 5]>) -> DrawResult<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (420, 280)).into_drawing_area();
        root.fill(&WHITE)?;
        let lo = sets
            .values()
            .flat_map(|v| v.iter())
            .fold(f64::MAX, |a, &b| a.min(b.max(1.0)));
        let hi = sets
            .values()
            .flat_map(|v| v.iter())
            .fold(1.0f64, |a, &b| a.max(b));
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{function} [ns]"), ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0f64..4.0, (lo * 0.8..hi * 1.25).log_scale())?;
        chart
            .configure_mesh()
            .x_labels(5)
            .x_label_formatter(&|x| {
                ["min", "p50", "p99", "p99.9", "max"]
                    .get(x.round() as usize)
                    .unwrap_or(&"")
                    .to_string()
            })
            .draw()?;
        for (i, (set, q)) in sets.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let pts: Vec<(f64, f64)> = q
                .iter()
                .enumerate()
                .map(|(j, v)| (j as f64, v.max(1.0)))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
                .label(set.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(svg)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `compare.html`.
fn html(db: &Db, c: &Comparison) -> DrawResult<String> {
    let mut scenarios: Vec<&str> = c.cells.iter().map(|x| x.scenario.as_str()).collect();
    scenarios.dedup();
    scenarios.sort_unstable();
    scenarios.dedup();
    let mut page = String::from(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>rt-runner compare</title>\
         <style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}\
         td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}td:first-child{text-align:left}\
         .row{display:flex;flex-wrap:wrap;gap:8px}</style></head><body><h1>Comparison of sets</h1>\n<pre>",
    );
    page.push_str(&escape(&c.table(false)));
    page.push_str("</pre>\n");
    for sc in &scenarios {
        page.push_str(&format!(
            "<h2>scenario {}</h2>\n<div class=\"row\">",
            escape(sc)
        ));
        let dirs = run_dirs(db, sc)?;
        let per_set: Vec<(String, Series)> =
            dirs.iter().map(|(s, d)| (s.clone(), tracked(d))).collect();
        let columns: Vec<String> = per_set
            .first()
            .map(|(_, t)| t.iter().map(|(c, _)| c.clone()).collect())
            .unwrap_or_default();
        for col in &columns {
            let series: Vec<(String, Vec<(f64, f64)>)> = per_set
                .iter()
                .filter_map(|(s, t)| {
                    t.iter()
                        .find(|(c, _)| c == col)
                        .map(|(_, p)| (s.clone(), p.clone()))
                })
                .collect();
            page.push_str(&overlay_svg(
                &format!("{col} (first seed of each set)"),
                &series,
            )?);
        }
        page.push_str("</div>\n<div class=\"row\">");
        let mut q = db.conn().prepare(
            "SELECT r.set_name, c.function, c.min_ns, c.p50_ns, c.p99_ns, c.p999_ns, c.max_ns
             FROM runs r JOIN calls c ON c.run_id = r.id
             WHERE r.status = 'completed' AND r.scenario = ?1 AND r.set_name IS NOT NULL",
        )?;
        let mut by_fn: BTreeMap<String, BTreeMap<String, Vec<[f64; 5]>>> = BTreeMap::new();
        for row in q.query_map([sc], |r| {
            Ok((
                r.get::<_, String>(0)?,
                r.get::<_, String>(1)?,
                [2, 3, 4, 5, 6].map(|i| r.get::<_, i64>(i).unwrap_or(0) as f64),
            ))
        })? {
            let (s, f, v) = row?;
            by_fn.entry(f).or_default().entry(s).or_default().push(v);
        }
        for (f, sets) in by_fn {
            let med: BTreeMap<String, [f64; 5]> = sets
                .into_iter()
                .map(|(s, runs)| {
                    let q = std::array::from_fn(|j| {
                        median(&mut runs.iter().map(|r| r[j]).collect::<Vec<_>>())
                    });
                    (s, q)
                })
                .collect();
            page.push_str(&calls_svg(&f, &med)?);
        }
        page.push_str("</div>\n");
    }
    page.push_str("<p>Timing figures are each set's median over its runs; they depend on the machine and are not reproducible, the control KPIs of seeded free-runs are.</p></body></html>\n");
    Ok(page)
}
