//! Paired comparisons: a set against its baseline, KPI by KPI, over the seeds both completed
//! (seed `s` gives the same noise to every set, so the difference of two runs of one seed is
//! the effect of the set). Per KPI: the median difference (set minus baseline), a bootstrap
//! confidence interval of it, the relative change, the Wilcoxon signed-rank p-value, Holm's
//! correction over the KPIs of one table (one scenario, one set against its baseline), and a
//! verdict at `alpha`. Lower is better for every KPI.

use std::collections::{BTreeMap, BTreeSet};

use crate::compare::{num, Kpis, Runs};
use crate::stats;
use crate::Error;

/// What a paired comparison is computed with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Bootstrap resamples.
    pub resamples: usize,
    /// The bootstrap's seed.
    pub seed: u64,
    /// The level of significance, after Holm's correction.
    pub alpha: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            resamples: 10_000,
            seed: stats::BOOTSTRAP_SEED,
            alpha: 0.05,
        }
    }
}

/// The confidence level of the bootstrap interval.
pub const LEVEL: f64 = 0.95;

/// A verdict of one KPI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Significantly lower than the baseline.
    Better,
    /// Significantly higher than the baseline.
    Worse,
    /// Not significant (or no test possible).
    NoDifference,
}

impl Verdict {
    /// `better`, `worse` or `no difference`.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Better => "better",
            Verdict::Worse => "worse",
            Verdict::NoDifference => "no difference",
        }
    }
}

/// One set compared with its baseline in a scenario.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Pair {
    /// The scenario.
    pub scenario: String,
    /// The set.
    pub set: String,
    /// Its baseline.
    pub baseline: String,
}

/// One KPI of a [`Pair`].
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The scenario.
    pub scenario: String,
    /// The set.
    pub set: String,
    /// Its baseline.
    pub baseline: String,
    /// The KPI.
    pub kpi: String,
    /// The paired seeds: `(seed, baseline's value, set's value)`.
    pub pairs: Vec<(u64, f64, f64)>,
    /// The median of the differences set minus baseline (none without pairs).
    pub median_diff: Option<f64>,
    /// The bootstrap interval's low end (two pairs or more).
    pub ci_low: Option<f64>,
    /// Its high end.
    pub ci_high: Option<f64>,
    /// The median difference in % of the baseline's median over the pairs (none when that
    /// median is 0).
    pub rel_pct: Option<f64>,
    /// The signed-rank p-value (two pairs or more, and a difference that is not 0).
    pub p: Option<f64>,
    /// `p` after Holm's correction over the table's KPIs.
    pub p_holm: Option<f64>,
    /// The verdict.
    pub verdict: Verdict,
}

impl Row {
    /// The number of paired seeds.
    pub fn n(&self) -> usize {
        self.pairs.len()
    }
}

/// A seed completed by one side of a pair and not by the other: never silently dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unpaired {
    /// The pair.
    pub pair: Pair,
    /// The seed.
    pub seed: u64,
    /// The set whose run did not complete.
    pub missing_in: String,
    /// Its status there (`failed`, `interrupted`, or `missing` when there is no run).
    pub status: String,
}

/// All paired comparisons of a comparison.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Verdicts {
    /// One row per scenario, set and KPI.
    pub rows: Vec<Row>,
    /// Seeds that one side of a pair lacks.
    pub unpaired: Vec<Unpaired>,
    /// Lines for the reader: pairs with too few seeds for a test or a verdict.
    pub notes: Vec<String>,
    /// The level of significance.
    pub alpha: f64,
}

/// Within one campaign: each set against `baseline` (default: the first set), per scenario.
/// An unknown baseline is refused naming it and the sets.
pub fn pairs_within(runs: &Runs, baseline: Option<&str>) -> Result<Vec<Pair>, Error> {
    let sets: Vec<&String> = runs
        .sets
        .iter()
        .filter(|s| runs.completed.keys().any(|(set, _)| set == *s))
        .collect();
    let base = match baseline {
        Some(b) => {
            if !sets.iter().any(|s| *s == b) {
                return Err(Error(format!(
                    "--baseline {b}: no set of that name has completed runs (sets: {})",
                    sets.iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
            b.to_string()
        }
        None => match sets.first() {
            Some(s) => s.to_string(),
            None => return Ok(Vec::new()),
        },
    };
    let scenarios: BTreeSet<&String> = runs.completed.keys().map(|(_, sc)| sc).collect();
    let mut out = Vec::new();
    for sc in scenarios {
        if !runs.completed.contains_key(&(base.clone(), sc.clone())) {
            continue;
        }
        for s in &sets {
            if **s != base && runs.completed.contains_key(&((*s).clone(), sc.clone())) {
                out.push(Pair {
                    scenario: sc.clone(),
                    set: (*s).clone(),
                    baseline: base.clone(),
                });
            }
        }
    }
    Ok(out)
}

/// Across two campaigns whose sets are named `A:…` and `B:…` in `runs`: each set and
/// scenario of B against the same of A. Also returns the lines naming the sets and scenarios
/// found on one side only.
pub fn pairs_across(runs: &Runs) -> (Vec<Pair>, Vec<String>) {
    let side = |p: &str| -> BTreeSet<(String, String)> {
        runs.completed
            .keys()
            .chain(runs.not_completed.keys())
            .filter_map(|(s, sc)| Some((s.strip_prefix(p)?.to_string(), sc.clone())))
            .collect()
    };
    let (a, b) = (side("A:"), side("B:"));
    let mut pairs = Vec::new();
    for (set, sc) in a.intersection(&b) {
        let (ka, kb) = (format!("A:{set}"), format!("B:{set}"));
        if runs.completed.contains_key(&(ka.clone(), sc.clone()))
            || runs.completed.contains_key(&(kb.clone(), sc.clone()))
        {
            pairs.push(Pair {
                scenario: sc.clone(),
                set: kb,
                baseline: ka,
            });
        }
    }
    let mut lines = Vec::new();
    let names = |s: &BTreeSet<(String, String)>, f: fn(&(String, String)) -> &String| {
        s.iter().map(f).cloned().collect::<BTreeSet<String>>()
    };
    let (sets_a, sets_b) = (names(&a, |x| &x.0), names(&b, |x| &x.0));
    let (sc_a, sc_b) = (names(&a, |x| &x.1), names(&b, |x| &x.1));
    for (what, x, y, only) in [
        ("set", &sets_a, &sets_b, "A"),
        ("set", &sets_b, &sets_a, "B"),
        ("scenario", &sc_a, &sc_b, "A"),
        ("scenario", &sc_b, &sc_a, "B"),
    ] {
        for name in x.difference(y) {
            lines.push(format!("{what} {name} only in {only}: not compared"));
        }
    }
    (pairs, lines)
}

/// The paired comparisons of `pairs` over the KPIs `kpis`.
pub fn compare(runs: &Runs, pairs: &[Pair], kpis: &[String], opt: &Options) -> Verdicts {
    let mut out = Verdicts {
        alpha: opt.alpha,
        ..Verdicts::default()
    };
    let by_seed = |set: &str, sc: &str| -> BTreeMap<u64, &Kpis> {
        runs.completed
            .get(&(set.to_string(), sc.to_string()))
            .into_iter()
            .flatten()
            .filter_map(|(seed, k)| Some(((*seed)?, k)))
            .collect()
    };
    let needs = stats::min_seeds(opt.alpha);
    for pair in pairs {
        let base = by_seed(&pair.baseline, &pair.scenario);
        let set = by_seed(&pair.set, &pair.scenario);
        for (have, lack) in [(&base, &pair.set), (&set, &pair.baseline)] {
            let other = if lack == &pair.set { &set } else { &base };
            for seed in have.keys().filter(|s| !other.contains_key(s)) {
                let status = runs
                    .not_completed
                    .get(&(lack.clone(), pair.scenario.clone()))
                    .and_then(|m| m.get(seed))
                    .cloned()
                    .unwrap_or_else(|| "missing".into());
                out.unpaired.push(Unpaired {
                    pair: pair.clone(),
                    seed: *seed,
                    missing_in: lack.clone(),
                    status,
                });
            }
        }
        let first = out.rows.len();
        for k in kpis {
            let pairs: Vec<(u64, f64, f64)> = base
                .iter()
                .filter_map(|(seed, b)| {
                    let s = set.get(seed)?;
                    let (bv, sv) = ((*b.get(k)?)?, (*s.get(k)?)?);
                    (bv.is_finite() && sv.is_finite()).then_some((*seed, bv, sv))
                })
                .collect();
            if pairs.is_empty() && !base.values().chain(set.values()).any(|m| m.contains_key(k)) {
                continue;
            }
            out.rows.push(row(pair, k, pairs, opt));
        }
        let rows = &mut out.rows[first..];
        let p_holm = stats::holm(&rows.iter().map(|r| r.p).collect::<Vec<_>>());
        for (r, ph) in rows.iter_mut().zip(p_holm) {
            r.p_holm = ph;
            r.verdict = match (ph, r.median_diff) {
                (Some(ph), Some(m)) if ph < opt.alpha => {
                    if m < 0.0 {
                        Verdict::Better
                    } else if m > 0.0 {
                        Verdict::Worse
                    } else {
                        Verdict::NoDifference
                    }
                }
                _ => Verdict::NoDifference,
            };
        }
        let n = rows.iter().map(Row::n).max().unwrap_or(0);
        let what = format!(
            "scenario {}: {} against {}: {n} paired seed{}",
            pair.scenario,
            pair.set,
            pair.baseline,
            if n == 1 { "" } else { "s" }
        );
        if n < 2 {
            out.notes.push(format!("{what}, no test possible"));
        } else if n < needs {
            out.notes.push(format!(
                "{what}, too few for any verdict: a signed-rank p below {} needs {needs} or more",
                opt.alpha
            ));
        }
    }
    out
}

fn row(pair: &Pair, kpi: &str, pairs: Vec<(u64, f64, f64)>, opt: &Options) -> Row {
    let d: Vec<f64> = pairs.iter().map(|(_, b, s)| s - b).collect();
    let (median_diff, rel_pct) = if d.is_empty() {
        (None, None)
    } else {
        let m = stats::median(&mut d.clone());
        let b = stats::median(&mut pairs.iter().map(|p| p.1).collect::<Vec<_>>());
        (Some(m), (b != 0.0).then(|| m / b.abs() * 100.0))
    };
    let (ci_low, ci_high, p) = if d.len() >= 2 {
        let (lo, hi) = stats::bootstrap_median_ci(&d, opt.resamples, opt.seed, LEVEL);
        (Some(lo), Some(hi), stats::signed_rank(&d).map(|t| t.p))
    } else {
        (None, None, None)
    };
    Row {
        scenario: pair.scenario.clone(),
        set: pair.set.clone(),
        baseline: pair.baseline.clone(),
        kpi: kpi.to_string(),
        pairs,
        median_diff,
        ci_low,
        ci_high,
        rel_pct,
        p,
        p_holm: None,
        verdict: Verdict::NoDifference,
    }
}

/// A p-value for a table.
pub fn p_text(p: f64) -> String {
    if p >= 0.001 {
        format!("{p:.3}")
    } else {
        format!("{p:.1e}")
    }
}

fn opt_text(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or_else(|| "-".to_string(), f)
}

impl Verdicts {
    /// The tables' cells, per pair: a header, then one row per KPI (the text and Markdown
    /// tables show them, and `compare.html`).
    pub fn tables(&self) -> Vec<(Pair, Vec<Vec<String>>)> {
        let mut out: Vec<(Pair, Vec<Vec<String>>)> = Vec::new();
        for r in &self.rows {
            let pair = Pair {
                scenario: r.scenario.clone(),
                set: r.set.clone(),
                baseline: r.baseline.clone(),
            };
            if out.last().is_none_or(|(p, _)| *p != pair) {
                let head = [
                    "kpi",
                    "n",
                    "median diff",
                    "95 % CI",
                    "change",
                    "p",
                    "p (Holm)",
                    "verdict",
                ];
                out.push((pair, vec![head.iter().map(|s| s.to_string()).collect()]));
            }
            let cells = vec![
                r.kpi.clone(),
                r.n().to_string(),
                opt_text(r.median_diff, num),
                match (r.ci_low, r.ci_high) {
                    (Some(lo), Some(hi)) => format!("[{}, {}]", num(lo), num(hi)),
                    _ => "-".into(),
                },
                opt_text(r.rel_pct, |v| format!("{v:+.1} %")),
                opt_text(r.p, p_text),
                opt_text(r.p_holm, p_text),
                r.verdict.name().to_string(),
            ];
            out.last_mut().expect("pushed above").1.push(cells);
        }
        out
    }

    /// The lines after the tables: the unpaired seeds and the notes.
    pub fn footer(&self) -> Vec<String> {
        let mut lines: Vec<String> = self
            .unpaired
            .iter()
            .map(|u| {
                format!(
                    "scenario {}: seed {} {} in {}: not paired ({} against {})",
                    u.pair.scenario, u.seed, u.status, u.missing_in, u.pair.set, u.pair.baseline
                )
            })
            .collect();
        lines.extend(self.notes.iter().cloned());
        lines
    }

    /// One table per scenario and set against its baseline; `markdown` gives Markdown.
    pub fn table(&self, markdown: bool) -> String {
        let mut out = String::new();
        for (pair, rows) in self.tables() {
            let title = format!(
                "verdicts in scenario {}: {} against {}",
                pair.scenario, pair.set, pair.baseline
            );
            if markdown {
                out.push_str(&format!("### {title}\n\n"));
                for (i, r) in rows.iter().enumerate() {
                    out.push_str(&format!("| {} |\n", r.join(" | ")));
                    if i == 0 {
                        out.push_str(&format!("|---|{}\n", "--:|".repeat(r.len() - 2) + "---|"));
                    }
                }
            } else {
                out.push_str(&title);
                out.push('\n');
                let widths: Vec<usize> = (0..rows[0].len())
                    .map(|j| rows.iter().map(|r| r[j].chars().count()).max().unwrap_or(0))
                    .collect();
                for r in &rows {
                    let line: Vec<String> = r
                        .iter()
                        .zip(&widths)
                        .enumerate()
                        .map(|(j, (c, w))| match j {
                            0 | 7 => format!("{c:<w$}"),
                            _ => format!("{c:>w$}"),
                        })
                        .collect();
                    out.push_str(line.join("  ").trim_end());
                    out.push('\n');
                }
            }
            out.push('\n');
        }
        if !self.rows.is_empty() {
            out.push_str(&format!(
                "paired by seed: set minus baseline, lower is better; {} % bootstrap CI of the median difference; Wilcoxon signed-rank p, Holm over each table's KPIs; verdicts at alpha {}\n",
                (LEVEL * 100.0).round(),
                self.alpha
            ));
        }
        for l in self.footer() {
            if markdown {
                out.push_str("- ");
            }
            out.push_str(&l);
            out.push('\n');
        }
        out
    }

    /// The comparisons as JSON objects with the fields `scenario`, `set`, `baseline`, `kpi`,
    /// `n`, `median_diff`, `ci_low`, `ci_high`, `rel_pct`, `p`, `p_holm` and `verdict`.
    pub fn json(&self) -> Vec<serde_json::Value> {
        self.rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "scenario": r.scenario, "set": r.set, "baseline": r.baseline,
                    "kpi": r.kpi, "n": r.n(), "median_diff": r.median_diff,
                    "ci_low": r.ci_low, "ci_high": r.ci_high, "rel_pct": r.rel_pct,
                    "p": r.p, "p_holm": r.p_holm, "verdict": r.verdict.name(),
                })
            })
            .collect()
    }

    /// The unpaired seeds as JSON objects: `scenario`, `set`, `baseline`, `seed`,
    /// `missing_in`, `status`.
    pub fn unpaired_json(&self) -> Vec<serde_json::Value> {
        self.unpaired
            .iter()
            .map(|u| {
                serde_json::json!({
                    "scenario": u.pair.scenario, "set": u.pair.set,
                    "baseline": u.pair.baseline, "seed": u.seed,
                    "missing_in": u.missing_in, "status": u.status,
                })
            })
            .collect()
    }

    /// CSV of the comparisons, one row each, the JSON's fields as columns (empty for none).
    pub fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record([
            "scenario",
            "set",
            "baseline",
            "kpi",
            "n",
            "median_diff",
            "ci_low",
            "ci_high",
            "rel_pct",
            "p",
            "p_holm",
            "verdict",
        ])
        .expect("writing to memory");
        let o = |v: Option<f64>| v.map_or_else(String::new, |v| v.to_string());
        for r in &self.rows {
            w.write_record([
                r.scenario.clone(),
                r.set.clone(),
                r.baseline.clone(),
                r.kpi.clone(),
                r.n().to_string(),
                o(r.median_diff),
                o(r.ci_low),
                o(r.ci_high),
                o(r.rel_pct),
                o(r.p),
                o(r.p_holm),
                r.verdict.name().to_string(),
            ])
            .expect("writing to memory");
        }
        String::from_utf8(w.into_inner().expect("flushing to memory")).expect("CSV of UTF-8")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs of sets `a` and `b` in scenario `n`: `a` has `base[i]` at seed i + 1, `b`
    /// `base[i] + shift[i]`.
    fn runs(base: &[f64], shift: &[f64]) -> Runs {
        let mut r = Runs::default();
        for (set, add) in [("a", false), ("b", true)] {
            r.sets.push(set.into());
            let list = r.completed.entry((set.into(), "n".into())).or_default();
            for (i, (b, s)) in base.iter().zip(shift).enumerate() {
                let v = if add { b + s } else { *b };
                let kpis = [
                    ("track.x.iae".to_string(), Some(v)),
                    ("bound_violations.u".to_string(), Some(0.0)),
                ];
                list.push((Some(i as u64 + 1), kpis.into_iter().collect()));
            }
        }
        r
    }

    #[test]
    fn a_consistent_shift_over_ten_seeds_is_a_verdict_and_a_tie_never_is() {
        let base = [1.0, 1.2, 0.9, 1.1, 1.3, 1.0, 0.8, 1.2, 1.1, 1.0];
        let shift = [0.1, 0.12, 0.08, 0.11, 0.15, 0.09, 0.1, 0.13, 0.1, 0.11];
        let r = runs(&base, &shift);
        let pairs = pairs_within(&r, None).unwrap();
        assert_eq!(pairs.len(), 1);
        assert_eq!(
            (pairs[0].set.as_str(), pairs[0].baseline.as_str()),
            ("b", "a")
        );
        let v = compare(&r, &pairs, &r.kpi_names(), &Options::default());
        let iae = v.rows.iter().find(|r| r.kpi == "track.x.iae").unwrap();
        assert_eq!(iae.n(), 10);
        // All ten differences positive: exact p = 2 / 1024, Holm over the two KPIs with a
        // p (the tie has none): the same.
        assert_eq!(iae.p, Some(2.0 / 1024.0));
        assert_eq!(iae.p_holm, Some(2.0 / 1024.0));
        assert_eq!(iae.verdict, Verdict::Worse);
        assert!((iae.median_diff.unwrap() - 0.105).abs() < 1e-12);
        let (lo, hi) = (iae.ci_low.unwrap(), iae.ci_high.unwrap());
        assert!(lo > 0.0 && lo <= 0.105 && 0.105 <= hi, "[{lo}, {hi}]");
        let tie = v
            .rows
            .iter()
            .find(|r| r.kpi == "bound_violations.u")
            .unwrap();
        assert_eq!((tie.p, tie.verdict), (None, Verdict::NoDifference));
        assert!(v.notes.is_empty(), "{:?}", v.notes);
        // The other way round: better.
        let v = compare(
            &r,
            &pairs_within(&r, Some("b")).unwrap(),
            &r.kpi_names(),
            &Options::default(),
        );
        assert_eq!(v.rows[1].verdict, Verdict::Better, "{:?}", v.rows);
        assert!(pairs_within(&r, Some("c"))
            .unwrap_err()
            .0
            .contains("--baseline c: no set"));
    }

    #[test]
    fn few_seeds_are_said_and_a_failed_run_is_listed() {
        let mut r = runs(&[1.0, 2.0, 3.0], &[1.0, 1.0, 1.0]);
        // b's seed 3 failed.
        r.completed
            .get_mut(&("b".into(), "n".into()))
            .unwrap()
            .pop();
        r.not_completed
            .entry(("b".into(), "n".into()))
            .or_default()
            .insert(3, "failed".into());
        let pairs = pairs_within(&r, None).unwrap();
        let v = compare(&r, &pairs, &r.kpi_names(), &Options::default());
        assert_eq!(v.unpaired.len(), 1);
        assert_eq!(
            (v.unpaired[0].seed, v.unpaired[0].status.as_str()),
            (3, "failed")
        );
        assert!(
            v.notes[0].contains("2 paired seeds, too few"),
            "{:?}",
            v.notes
        );
        let t = v.table(false);
        assert!(t.contains("seed 3 failed in b: not paired"), "{t}");
        // One seed: no test.
        let r = runs(&[1.0], &[1.0]);
        let v = compare(
            &r,
            &pairs_within(&r, None).unwrap(),
            &r.kpi_names(),
            &Options::default(),
        );
        assert!(
            v.notes[0].ends_with("1 paired seed, no test possible"),
            "{:?}",
            v.notes
        );
        assert!(v
            .rows
            .iter()
            .all(|r| r.p.is_none() && r.verdict == Verdict::NoDifference));
    }
}
