//! Comparing sets: the control KPIs of the completed runs by set × scenario, with the median
//! and the min–max over the seeds, the best set per KPI (lowest median: lower is better for
//! every KPI), and whether that lead is significant: never for a tie, not for min–max ranges
//! that overlap, and not known (`None`) with fewer than three seeds. The paired test of
//! the differences seed by seed is [`crate::verdict`]'s.

use std::collections::{BTreeMap, BTreeSet};

use rusqlite::params;

use crate::db::Db;
use crate::Error;

/// Median, minimum and maximum of a KPI over a cell's runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    /// Median.
    pub median: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
}

impl Stat {
    /// Of values (none: `None`).
    pub fn of(values: &[f64]) -> Option<Stat> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
        Some(Stat {
            median,
            min: v[0],
            max: v[n - 1],
        })
    }

    fn overlaps(&self, o: &Stat) -> bool {
        self.min <= o.max && o.min <= self.max
    }
}

/// One set × scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// The set.
    pub set: String,
    /// The scenario.
    pub scenario: String,
    /// Completed runs.
    pub runs: usize,
    /// KPI statistics by name (`None`: no run had a value).
    pub kpis: BTreeMap<String, Option<Stat>>,
}

/// The comparison.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Comparison {
    /// Cells in set, scenario order.
    pub cells: Vec<Cell>,
    /// Every KPI name.
    pub kpi_names: Vec<String>,
    /// `(scenario, kpi)` -> the best set.
    pub best: BTreeMap<(String, String), String>,
    /// `(scenario, kpi)` -> whether the best set's lead is significant: `Some(false)` for a
    /// tie with another set's median or a min–max range that overlaps another's, `None` (not
    /// known) with fewer than three seeds in a set.
    pub significant: BTreeMap<(String, String), Option<bool>>,
}

/// A run's KPIs by name (`None`: null, never settled).
pub type Kpis = BTreeMap<String, Option<f64>>;

/// The completed runs of one set and scenario: their seed (`None` for a run without one) and
/// their KPIs.
pub type SeededRuns = Vec<(Option<u64>, Kpis)>;

/// The runs a comparison reads, by `(set, scenario)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Runs {
    /// The completed runs: their seed (`None` for a run without one, never paired) and
    /// their KPIs (`None`: null, never settled).
    pub completed: BTreeMap<(String, String), SeededRuns>,
    /// The runs that did not complete: seed -> status (`failed`, `interrupted`).
    pub not_completed: BTreeMap<(String, String), BTreeMap<u64, String>>,
    /// The sets in the order of their first run in the database (a campaign's file order).
    pub sets: Vec<String>,
}

impl Runs {
    /// Reads the runs of the database (of one campaign, when given), their set names
    /// prefixed with `prefix` (`A:` and `B:` across two campaigns, empty otherwise).
    pub fn load(db: &Db, campaign: Option<&str>, prefix: &str) -> Result<Runs, Error> {
        let e = |e: rusqlite::Error| Error(format!("{}: {e}", db.path().display()));
        let mut out = Runs::default();
        let mut q = db
            .conn()
            .prepare(
                "SELECT r.id, coalesce(r.set_name, '-'), coalesce(r.scenario, '-'), r.seed,
                        r.status, k.name, k.value
                 FROM runs r LEFT JOIN kpis k ON k.run_id = r.id
                 WHERE ?1 IS NULL OR r.campaign = ?1 ORDER BY r.id",
            )
            .map_err(e)?;
        let rows = q
            .query_map(params![campaign], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, Option<i64>>(3)?,
                    r.get::<_, String>(4)?,
                    r.get::<_, Option<String>>(5)?,
                    r.get::<_, Option<f64>>(6)?,
                ))
            })
            .map_err(e)?;
        let mut last_id = None;
        for row in rows {
            let (id, set, scenario, seed, status, name, value) = row.map_err(e)?;
            let set = format!("{prefix}{set}");
            if !out.sets.contains(&set) {
                out.sets.push(set.clone());
            }
            let seed = seed.map(|s| s as u64);
            let key = (set, scenario);
            if status != "completed" {
                if let Some(seed) = seed {
                    out.not_completed
                        .entry(key)
                        .or_default()
                        .insert(seed, status);
                }
                continue;
            }
            let runs = out.completed.entry(key).or_default();
            if last_id != Some(id) {
                runs.push((seed, BTreeMap::new()));
                last_id = Some(id);
            }
            if let (Some(name), Some(last)) = (name, runs.last_mut()) {
                last.1.insert(name, value);
            }
        }
        Ok(out)
    }

    /// Both sides' runs in one (their set names prefixed apart).
    pub fn merge(mut self, other: Runs) -> Runs {
        self.completed.extend(other.completed);
        self.not_completed.extend(other.not_completed);
        for s in other.sets {
            if !self.sets.contains(&s) {
                self.sets.push(s);
            }
        }
        self
    }

    /// Every KPI name of the completed runs.
    pub fn kpi_names(&self) -> Vec<String> {
        let names: BTreeSet<&String> = self
            .completed
            .values()
            .flatten()
            .flat_map(|(_, k)| k.keys())
            .collect();
        names.into_iter().cloned().collect()
    }

    /// The summary table's comparison of these runs.
    pub fn summary(&self) -> Comparison {
        let mut values: BTreeMap<(String, String), BTreeMap<String, Vec<f64>>> = BTreeMap::new();
        let mut runs = BTreeMap::new();
        for (key, list) in &self.completed {
            runs.insert(key.clone(), list.len());
            let m = values.entry(key.clone()).or_default();
            for (_, kpis) in list {
                for (k, v) in kpis {
                    m.entry(k.clone()).or_default().push(v.unwrap_or(f64::NAN));
                }
            }
        }
        compare(values, runs, self.kpi_names())
    }
}

/// Reads the completed runs of the database (of one campaign, when given) and compares.
pub fn load(db: &Db, campaign: Option<&str>) -> Result<Comparison, Error> {
    Ok(Runs::load(db, campaign, "")?.summary())
}

fn compare(
    values: BTreeMap<(String, String), BTreeMap<String, Vec<f64>>>,
    runs: BTreeMap<(String, String), usize>,
    kpi_names: Vec<String>,
) -> Comparison {
    let cells: Vec<Cell> = values
        .into_iter()
        .map(|((set, scenario), m)| Cell {
            runs: runs
                .get(&(set.clone(), scenario.clone()))
                .copied()
                .unwrap_or(0),
            kpis: kpi_names
                .iter()
                .map(|k| (k.clone(), m.get(k).and_then(|v| Stat::of(v))))
                .collect(),
            set,
            scenario,
        })
        .collect();
    let mut best = BTreeMap::new();
    let mut significant = BTreeMap::new();
    let scenarios: BTreeSet<&String> = cells.iter().map(|c| &c.scenario).collect();
    for sc in scenarios {
        let here: Vec<&Cell> = cells.iter().filter(|c| &c.scenario == sc).collect();
        let seeded = here.iter().all(|c| c.runs >= 3);
        for k in &kpi_names {
            let stats: Vec<(&Cell, Stat)> = here
                .iter()
                .filter_map(|c| c.kpis.get(k).copied().flatten().map(|s| (*c, s)))
                .collect();
            if stats.len() < 2 {
                continue;
            }
            let (b, bs) = stats
                .iter()
                .min_by(|a, b| a.1.median.total_cmp(&b.1.median))
                .expect("two or more");
            best.insert((sc.clone(), k.clone()), b.set.clone());
            let others = || stats.iter().filter(|(c, _)| c.set != b.set);
            let verdict = if others().any(|(_, s)| s.median == bs.median) {
                Some(false)
            } else if !seeded {
                None
            } else {
                Some(!others().any(|(_, s)| s.overlaps(bs)))
            };
            significant.insert((sc.clone(), k.clone()), verdict);
        }
    }
    Comparison {
        cells,
        kpi_names,
        best,
        significant,
    }
}

/// A number for a table: 4 significant digits.
pub fn num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.3e}")
    }
}

impl Comparison {
    fn sets(&self) -> Vec<&str> {
        let s: BTreeSet<&str> = self.cells.iter().map(|c| c.set.as_str()).collect();
        s.into_iter().collect()
    }

    fn scenarios(&self) -> Vec<&str> {
        let s: BTreeSet<&str> = self.cells.iter().map(|c| c.scenario.as_str()).collect();
        s.into_iter().collect()
    }

    fn cell(&self, set: &str, scenario: &str) -> Option<&Cell> {
        self.cells
            .iter()
            .find(|c| c.set == set && c.scenario == scenario)
    }

    /// One table per scenario: a row per KPI, a column per set, `median [min–max]`; `*` marks
    /// the best set, `~` a difference that is not significant. `markdown` gives Markdown.
    pub fn table(&self, markdown: bool) -> String {
        let mut out = String::new();
        let sets = self.sets();
        for sc in self.scenarios() {
            let mut rows: Vec<Vec<String>> = Vec::new();
            let mut head = vec!["kpi".to_string()];
            for s in &sets {
                let n = self.cell(s, sc).map_or(0, |c| c.runs);
                head.push(format!("{s} (n={n})"));
            }
            rows.push(head);
            for k in &self.kpi_names {
                let mut row = vec![k.clone()];
                let key = (sc.to_string(), k.clone());
                for s in &sets {
                    let stat = self
                        .cell(s, sc)
                        .and_then(|c| c.kpis.get(k).copied().flatten());
                    let mut text = match stat {
                        None => "-".to_string(),
                        Some(st) if st.min == st.max => num(st.median),
                        Some(st) => format!("{} [{}–{}]", num(st.median), num(st.min), num(st.max)),
                    };
                    if self.best.get(&key).is_some_and(|b| b == s) {
                        text.push_str(match self.significant.get(&key).copied().flatten() {
                            Some(true) => " *",
                            Some(false) => " *~",
                            None => " *?",
                        });
                    }
                    row.push(text);
                }
                rows.push(row);
            }
            if markdown {
                out.push_str(&format!("### scenario {sc}\n\n"));
                for (i, r) in rows.iter().enumerate() {
                    out.push_str(&format!("| {} |\n", r.join(" | ")));
                    if i == 0 {
                        out.push_str(&format!("|{}\n", "---|".repeat(r.len())));
                    }
                }
                out.push('\n');
            } else {
                out.push_str(&format!("scenario {sc}\n"));
                let widths: Vec<usize> = (0..rows[0].len())
                    .map(|j| rows.iter().map(|r| r[j].chars().count()).max().unwrap_or(0))
                    .collect();
                for r in &rows {
                    let line: Vec<String> = r
                        .iter()
                        .zip(&widths)
                        .map(|(c, w)| format!("{c:<w$}"))
                        .collect();
                    out.push_str(line.join("  ").trim_end());
                    out.push('\n');
                }
                out.push('\n');
            }
        }
        out.push_str("median [min–max] over the seeds; * best (lowest median); ~ not significant (a tie, or min–max ranges overlap); ? fewer than 3 seeds (the paired verdicts test the differences)\n");
        out
    }

    /// CSV: one row per set × scenario: `set`, `scenario`, `runs`, then `<kpi>.median`,
    /// `<kpi>.min`, `<kpi>.max` (empty where there is no value).
    pub fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut head = vec!["set".to_string(), "scenario".into(), "runs".into()];
        for k in &self.kpi_names {
            for s in ["median", "min", "max"] {
                head.push(format!("{k}.{s}"));
            }
        }
        w.write_record(&head).expect("writing to memory");
        for c in &self.cells {
            let mut row = vec![c.set.clone(), c.scenario.clone(), c.runs.to_string()];
            for k in &self.kpi_names {
                match c.kpis.get(k).copied().flatten() {
                    Some(s) => row.extend([s.median, s.min, s.max].iter().map(|v| v.to_string())),
                    None => row.extend(["", "", ""].map(String::from)),
                }
            }
            w.write_record(&row).expect("writing to memory");
        }
        String::from_utf8(w.into_inner().expect("flushing to memory")).expect("CSV of UTF-8")
    }

    /// JSON: `cells` (set, scenario, runs, kpis by name with median/min/max), and `best` by
    /// scenario and KPI: the set and `significant` (`null` with fewer than three seeds).
    pub fn json(&self) -> serde_json::Value {
        use serde_json::json;
        let cells: Vec<_> = self
            .cells
            .iter()
            .map(|c| {
                let k: serde_json::Map<String, serde_json::Value> = c
                    .kpis
                    .iter()
                    .map(|(n, s)| {
                        (
                            n.clone(),
                            s.map_or(
                                serde_json::Value::Null,
                                |s| json!({"median": s.median, "min": s.min, "max": s.max}),
                            ),
                        )
                    })
                    .collect();
                json!({"set": c.set, "scenario": c.scenario, "runs": c.runs, "kpis": k})
            })
            .collect();
        let mut best = serde_json::Map::new();
        for ((sc, k), s) in &self.best {
            let e = best
                .entry(sc.clone())
                .or_insert_with(|| json!({}))
                .as_object_mut()
                .expect("an object");
            e.insert(
                k.clone(),
                json!({"set": s, "significant": self.significant.get(&(sc.clone(), k.clone())).copied().flatten()}),
            );
        }
        json!({"cells": cells, "best": best})
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmp(data: &[(&str, &str, &[f64])]) -> Comparison {
        let mut values: BTreeMap<(String, String), BTreeMap<String, Vec<f64>>> = BTreeMap::new();
        let mut runs = BTreeMap::new();
        for (set, sc, v) in data {
            values
                .entry((set.to_string(), sc.to_string()))
                .or_default()
                .insert("track.x.iae".into(), v.to_vec());
            runs.insert((set.to_string(), sc.to_string()), v.len());
        }
        compare(values, runs, vec!["track.x.iae".into()])
    }

    #[test]
    fn median_min_max_best_and_significance() {
        assert_eq!(
            Stat::of(&[3.0, 1.0, 2.0, 10.0]),
            Some(Stat {
                median: 2.5,
                min: 1.0,
                max: 10.0
            })
        );
        assert_eq!(Stat::of(&[f64::NAN]), None);
        // a: [1, 2, 3], b: [5, 6, 7]: a best, ranges apart: significant.
        let c = cmp(&[("a", "n", &[1.0, 2.0, 3.0]), ("b", "n", &[5.0, 6.0, 7.0])]);
        let key = ("n".to_string(), "track.x.iae".to_string());
        assert_eq!(c.best[&key], "a");
        assert_eq!(c.significant[&key], Some(true));
        // b: [2.5, 6, 7] overlaps a's [1, 3]: not significant.
        let c = cmp(&[("a", "n", &[1.0, 2.0, 3.0]), ("b", "n", &[2.5, 6.0, 7.0])]);
        assert_eq!(c.significant[&key], Some(false));
        // Two seeds: no significance claim either way.
        let c = cmp(&[("a", "n", &[1.0, 3.0]), ("b", "n", &[2.5, 7.0])]);
        assert_eq!(c.significant[&key], None);
        let t = c.table(false);
        assert!(t.contains("2.000 [1.000–3.000] *?"), "{t}");
        // A tie is never significant, whatever the seeds.
        let c = cmp(&[("a", "n", &[0.0, 0.0, 0.0]), ("b", "n", &[0.0, 0.0, 0.0])]);
        assert_eq!(c.significant[&key], Some(false));
        assert!(c.table(false).contains("0 *~"), "{}", c.table(false));
    }

    #[test]
    fn csv_has_one_row_per_set_and_scenario() {
        let c = cmp(&[
            ("a", "n", &[1.0, 2.0, 3.0]),
            ("b", "n", &[5.0, 6.0, 7.0]),
            ("a", "h", &[1.0]),
            ("b", "h", &[2.0]),
        ]);
        let text = c.csv();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "set,scenario,runs,track.x.iae.median,track.x.iae.min,track.x.iae.max"
        );
        assert_eq!(lines.len(), 5);
        assert!(lines.contains(&"b,n,3,6,5,7"), "{text}");
    }
}
