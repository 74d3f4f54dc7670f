//! `rt-runner compare DIR|--db FILE [DIR_B|--db FILE_B] [--format md|csv|json|verdicts-csv]`:
//! the control KPIs by set × scenario (`rt_offline::compare`), and the paired verdicts of
//! each set against a baseline, or of a second campaign's sets against the first's
//! (`rt_offline::verdict`), on the terminal or as Markdown, CSV or JSON; an optional
//! regression gate (`rt_offline::gate`, exit 1 when it fails); and `compare.html` beside the
//! (second) database: the tables, a strip plot per scenario and KPI of the seeds' values
//! with the paired lines, the tracked signals of the sets overlaid per scenario, and the
//! per-call timing of the sets side by side, drawn by the run reports' plotting
//! ([`crate::report::plots::overlay_svg`], [`quantiles_svg`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use rt_offline::compare::{Comparison, Runs};
use rt_offline::db::Db;
use rt_offline::gate::Gate;
use rt_offline::verdict::{self, Options, Verdicts};

use crate::cli::exit::{Exit, ExitCode};
use crate::report::plots::{
    fmt_num, overlay_svg, quantiles_svg, Envelope, Named, ENVELOPE_BUCKETS,
};

/// Compare the sets of a campaign, or two campaigns.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign folder (with `results.sqlite`), and a second one to compare with it.
    #[arg(num_args = 0..=2)]
    dir: Vec<PathBuf>,
    /// A results database instead of a campaign folder (twice for two campaigns).
    #[arg(long, conflicts_with = "dir")]
    db: Vec<PathBuf>,
    /// Only this campaign's runs (default: every run in the database).
    #[arg(long)]
    campaign: Option<String>,
    /// The set every other set is compared with (default: the first set of the campaign).
    #[arg(long)]
    baseline: Option<String>,
    /// The level of significance, after Holm's correction over a table's KPIs.
    #[arg(long, default_value_t = 0.05)]
    alpha: f64,
    /// Bootstrap resamples of the median difference's 95 % confidence interval.
    #[arg(long, default_value_t = 10_000)]
    resamples: usize,
    /// A regression gate: KPIs and their tolerances; exit 1 when one fails.
    #[arg(long)]
    gate: Option<PathBuf>,
    /// Output format on stdout (default: tables for the terminal).
    #[arg(long, value_parser = ["md", "csv", "json", "verdicts-csv"])]
    format: Option<String>,
}

fn failed(e: impl std::fmt::Display) -> Exit {
    Exit::new(ExitCode::Failed, e.to_string())
}

fn config(e: rt_offline::Error) -> Exit {
    Exit::new(ExitCode::Config, e.0)
}

/// Opens a database read-only, refusing a missing file in one line.
fn open(path: &Path) -> Result<Db, Exit> {
    if !path.is_file() {
        return Err(Exit::new(
            ExitCode::Config,
            format!("{}: no such database", path.display()),
        ));
    }
    Db::open_read_only(path).map_err(config)
}

/// Runs the subcommand.
pub fn main(a: &Args) -> Result<String, Exit> {
    let paths: Vec<PathBuf> = if a.db.is_empty() {
        a.dir.iter().map(|d| d.join("results.sqlite")).collect()
    } else {
        a.db.clone()
    };
    if paths.is_empty() || paths.len() > 2 {
        return Err(Exit::new(
            ExitCode::Usage,
            "give a campaign folder or --db FILE, or two of them",
        ));
    }
    if !(a.alpha > 0.0 && a.alpha < 1.0) {
        return Err(Exit::new(
            ExitCode::Usage,
            format!("--alpha: must lie between 0 and 1, got {}", a.alpha),
        ));
    }
    if a.resamples < 100 {
        return Err(Exit::new(
            ExitCode::Usage,
            format!("--resamples: must be 100 or more, got {}", a.resamples),
        ));
    }
    let across = paths.len() == 2;
    if across && a.baseline.is_some() {
        return Err(Exit::new(
            ExitCode::Usage,
            "--baseline: across two campaigns each set is compared with its namesake in the first",
        ));
    }
    let dbs: Vec<Db> = paths.iter().map(|p| open(p)).collect::<Result<_, _>>()?;
    let runs = if across {
        Runs::load(&dbs[0], a.campaign.as_deref(), "A:")
            .map_err(config)?
            .merge(Runs::load(&dbs[1], a.campaign.as_deref(), "B:").map_err(config)?)
    } else {
        Runs::load(&dbs[0], a.campaign.as_deref(), "").map_err(config)?
    };
    let c = runs.summary();
    if c.cells.is_empty() {
        let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        return Err(Exit::new(
            ExitCode::Failed,
            format!("{}: no completed runs to compare", names.join(", ")),
        ));
    }
    let (pairs, mut one_sided) = if across {
        verdict::pairs_across(&runs)
    } else {
        (
            verdict::pairs_within(&runs, a.baseline.as_deref()).map_err(config)?,
            Vec::new(),
        )
    };
    if across {
        one_sided.insert(
            0,
            format!("A = {}, B = {}", paths[0].display(), paths[1].display()),
        );
    }
    let gate = match &a.gate {
        Some(g) => {
            let g = Gate::load(g).map_err(config)?;
            g.check_names(&c.kpi_names).map_err(config)?;
            Some(g)
        }
        None => None,
    };
    let opt = Options {
        resamples: a.resamples,
        alpha: a.alpha,
        ..Options::default()
    };
    let v = verdict::compare(&runs, &pairs, &c.kpi_names, &opt);
    let html_path = paths[paths.len() - 1].with_file_name("compare.html");
    let page = html(&dbs[dbs.len() - 1], &c, &runs, &v, &one_sided).map_err(failed)?;
    std::fs::write(&html_path, page)
        .map_err(|e| failed(format!("cannot write {}: {e}", html_path.display())))?;
    let lines = |l: &[String]| l.iter().map(|x| format!("{x}\n")).collect::<String>();
    let text = match a.format.as_deref() {
        Some("md") => format!("{}{}{}", c.table(true), v.table(true), lines(&one_sided)),
        Some("csv") => c.csv(),
        Some("verdicts-csv") => v.csv(),
        Some("json") => {
            let mut j = c.json();
            j["comparisons"] = serde_json::Value::Array(v.json());
            j["unpaired"] = serde_json::Value::Array(v.unpaired_json());
            j["notes"] = serde_json::json!(v.notes);
            j["one_sided"] = serde_json::json!(one_sided);
            serde_json::to_string_pretty(&j).expect("JSON serialises") + "\n"
        }
        _ => format!(
            "{}\n{}{}wrote {}\n",
            c.table(false),
            v.table(false),
            lines(&one_sided),
            html_path.display()
        ),
    };
    match gate.map(|g| g.failures(&runs, &pairs, &v)) {
        Some(fails) if !fails.is_empty() => {
            crate::cli::console::out(&text)?;
            Err(Exit::new(ExitCode::Failed, fails.join("\n")))
        }
        _ => Ok(text),
    }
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

/// A run's tracked signals: `trace.csv`'s columns that `report.json`'s `kpi_spec` tracks,
/// by step, and the run's `sample_time_s`.
struct Tracked {
    columns: Vec<(String, Envelope)>,
    sample_time_s: Option<f64>,
}

/// The tracked signals of the run folder `dir` (none when its files are missing).
fn tracked(dir: &Path) -> Tracked {
    let report: Option<serde_json::Value> = std::fs::read(dir.join("report.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let spec: Vec<String> = report
        .as_ref()
        .and_then(|r| {
            r.get("kpi_spec")?.get("tracks")?.as_array().map(|a| {
                a.iter()
                    .filter_map(|t| t.get("column")?.as_str().map(str::to_string))
                    .collect()
            })
        })
        .unwrap_or_default();
    let sample_time_s = report
        .as_ref()
        .and_then(|r| r.get("sample_time_s")?.as_f64());
    let mut out = Tracked {
        columns: Vec::new(),
        sample_time_s,
    };
    let Some(Ok(f)) = rt_columnar::table_path(dir, "trace").map(|p| rt_columnar::open_path(&p))
    else {
        return out;
    };
    let mut r = csv::Reader::from_reader(f);
    let Ok(head) = r.headers().cloned() else {
        return out;
    };
    let idx: Vec<usize> = spec
        .iter()
        .filter_map(|c| {
            let i = head.iter().position(|h| h == c)?;
            out.columns
                .push((c.clone(), Envelope::new(ENVELOPE_BUCKETS)));
            Some(i)
        })
        .collect();
    for rec in r.records().flatten() {
        let Some(step) = rec.get(0).and_then(|s| s.parse::<u64>().ok()) else {
            continue;
        };
        for ((_, e), i) in out.columns.iter_mut().zip(&idx) {
            if let Some(v) = rec.get(*i).and_then(|s| s.parse::<f64>().ok()) {
                e.push(step, v);
            }
        }
    }
    out
}

type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The verdict tables as HTML, `better` in green and `worse` in red.
fn verdict_tables(v: &Verdicts) -> String {
    let mut out = String::new();
    for (pair, rows) in v.tables() {
        out.push_str(&format!(
            "<h3>verdicts in scenario {}: {} against {}</h3>\n<table>",
            escape(&pair.scenario),
            escape(&pair.set),
            escape(&pair.baseline)
        ));
        for (i, r) in rows.iter().enumerate() {
            out.push_str("<tr>");
            for c in r {
                let style = match c.as_str() {
                    "better" if i > 0 => " style=\"color:#2ca02c\"",
                    "worse" if i > 0 => " style=\"color:#d62728\"",
                    _ => "",
                };
                let tag = if i == 0 { "th" } else { "td" };
                out.push_str(&format!("<{tag}{style}>{}</{tag}>", escape(c)));
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</table>\n");
    }
    if !v.rows.is_empty() {
        out.push_str(&format!(
            "<p>Paired by seed: set minus baseline, lower is better; 95 % bootstrap CI of the median difference; Wilcoxon signed-rank p, Holm over each table's KPIs; verdicts at alpha {}.</p>\n",
            v.alpha
        ));
    }
    out
}

/// The run reports' palette and font.
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];
const FONT: &str = "sans-serif";

/// A strip plot of one KPI in one scenario: a column per set, a dot per seed's value, and a
/// grey line joining the values of one seed in neighbouring columns (the paired runs).
fn strip_svg(title: &str, sets: &[(&str, BTreeMap<u64, f64>)]) -> DrawResult<String> {
    let all = sets.iter().flat_map(|(_, v)| v.values().copied());
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    let pad = if hi > lo {
        (hi - lo) * 0.08
    } else {
        lo.abs().max(1.0) * 0.1
    };
    let (lo, hi) = (lo - pad, hi + pad);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (540, 340)).into_drawing_area();
        root.fill(&WHITE)?;
        let n = sets.len();
        let names: Vec<String> = sets.iter().map(|(s, _)| s.to_string()).collect();
        let label = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-9 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 18))
            .margin(12)
            .margin_right(20)
            .x_label_area_size(40)
            .y_label_area_size(72)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), lo..hi)?;
        chart
            .configure_mesh()
            .x_labels(n.max(1) * 2 + 1)
            .x_label_formatter(&label)
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 15))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.12))
            .draw()?;
        for (i, w) in sets.windows(2).enumerate() {
            for (seed, a) in &w[0].1 {
                if let Some(b) = w[1].1.get(seed) {
                    chart.draw_series(LineSeries::new(
                        [(i as f64, *a), (i as f64 + 1.0, *b)],
                        BLACK.mix(0.25).stroke_width(1),
                    ))?;
                }
            }
        }
        for (i, (_, values)) in sets.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            chart.draw_series(
                values
                    .values()
                    .map(|v| Circle::new((i as f64, *v), 4, c.filled())),
            )?;
        }
        root.present()?;
    }
    Ok(svg)
}

/// The strip plots of a scenario: one per KPI, over the sets in the runs' order.
fn strips(runs: &Runs, c: &Comparison, scenario: &str) -> DrawResult<String> {
    let mut out = String::new();
    for k in &c.kpi_names {
        let sets: Vec<(&str, BTreeMap<u64, f64>)> = runs
            .sets
            .iter()
            .filter_map(|s| {
                let list = runs.completed.get(&(s.clone(), scenario.to_string()))?;
                let values = list
                    .iter()
                    .filter_map(|(seed, kpis)| {
                        let v = (*kpis.get(k)?)?;
                        v.is_finite().then_some(((*seed)?, v))
                    })
                    .collect();
                Some((s.as_str(), values))
            })
            .collect();
        if sets.iter().all(|(_, v)| v.is_empty()) {
            continue;
        }
        out.push_str(&strip_svg(&format!("{k} by seed"), &sets)?);
    }
    Ok(out)
}

/// `compare.html`.
fn html(
    db: &Db,
    c: &Comparison,
    runs: &Runs,
    v: &Verdicts,
    one_sided: &[String],
) -> DrawResult<String> {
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
    page.push_str("</pre>\n<h2>Verdicts</h2>\n");
    page.push_str(&verdict_tables(v));
    page.push_str("<pre>");
    for l in v.footer().iter().chain(one_sided) {
        page.push_str(&escape(l));
        page.push('\n');
    }
    page.push_str("</pre>\n");
    for sc in &scenarios {
        page.push_str(&format!(
            "<h2>scenario {}</h2>\n<div class=\"row\">",
            escape(sc)
        ));
        page.push_str(&strips(runs, c, sc)?);
        page.push_str("</div>\n<div class=\"row\">");
        let dirs = run_dirs(db, sc)?;
        let per_set: Vec<(String, Tracked)> =
            dirs.iter().map(|(s, d)| (s.clone(), tracked(d))).collect();
        let Some((_, first)) = per_set.first() else {
            page.push_str("</div>\n");
            continue;
        };
        for (col, _) in &first.columns {
            let runs: Vec<Named> = per_set
                .iter()
                .filter_map(|(s, t)| {
                    let (_, e) = t.columns.iter().find(|(c, _)| c == col)?;
                    Some(Named {
                        name: s.clone(),
                        values: e.clone(),
                    })
                })
                .collect();
            page.push_str(&overlay_svg(
                &format!("{col} (first seed of each set)"),
                &runs,
                first.sample_time_s,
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
            // Each set's median over its runs, ns to µs.
            let med: Vec<(String, [f64; 5])> = sets
                .into_iter()
                .map(|(s, runs)| {
                    let q = std::array::from_fn(|j| {
                        median(&mut runs.iter().map(|r| r[j]).collect::<Vec<_>>()) / 1000.0
                    });
                    (s, q)
                })
                .collect();
            page.push_str(&quantiles_svg(&format!("{f} duration"), &med)?);
        }
        page.push_str("</div>\n");
    }
    page.push_str("<p>Timing figures are each set's median over its runs; they depend on the machine and are not reproducible, the control KPIs of seeded free-runs are.</p></body></html>\n");
    Ok(page)
}
