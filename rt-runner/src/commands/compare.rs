//! `rt-runner compare DIR|--db FILE [--format md|csv|json]`: the control KPIs by set ×
//! scenario (`rt_offline::compare`), on the terminal or as Markdown, CSV or JSON, and
//! `compare.html` beside the database: the table, the tracked signals of the sets overlaid
//! per scenario, and the per-call timing of the sets side by side, drawn by the run
//! reports' plotting ([`crate::report::plots::overlay_svg`], [`quantiles_svg`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rt_offline::compare::Comparison;
use rt_offline::db::Db;

use crate::cli::exit::{Exit, ExitCode};
use crate::report::plots::{overlay_svg, quantiles_svg, Envelope, Named, ENVELOPE_BUCKETS};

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
    let db = Db::open_read_only(&db_path).map_err(|e| Exit::new(ExitCode::Config, e.0))?;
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
    let Ok(mut r) = csv::Reader::from_path(dir.join("trace.csv")) else {
        return out;
    };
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
