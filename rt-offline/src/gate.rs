//! A regression gate: a TOML file naming KPIs (or globs of them, `*` for any text) and their
//! tolerances, checked against a comparison.
//!
//! ```toml
//! "track.cart_pos.iae" = { worse_by_pct = 5 }
//! "bound_violations.*" = { max = 0 }
//! ```
//!
//! - `worse_by_pct`: the KPI fails when its verdict is `worse` and its relative change is
//!   above this many % (or the baseline's median is 0, so there is no relative change).
//! - `max`: the KPI fails when a completed run of a set under test (the set, not the
//!   baseline, of each comparison; every set when there is no comparison) has a value above
//!   it.

use std::path::{Path, PathBuf};

use crate::compare::{num, Runs};
use crate::verdict::{p_text, Pair, Verdict, Verdicts};
use crate::Error;

/// One KPI pattern and its tolerances.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    /// The KPI name or glob.
    pub pattern: String,
    /// Its line in the file.
    pub line: usize,
    /// The allowed worsening, in %.
    pub worse_by_pct: Option<f64>,
    /// The bound of every run's value.
    pub max: Option<f64>,
}

/// A gate file.
#[derive(Debug, Clone, PartialEq)]
pub struct Gate {
    /// The file.
    pub path: PathBuf,
    /// Its rules, in the file's order.
    pub rules: Vec<Rule>,
}

/// Whether `name` matches `pattern`, where `*` stands for any text (also none).
///
/// ```
/// use rt_offline::gate::glob;
/// assert!(glob("bound_violations.*", "bound_violations.u_cart"));
/// assert!(glob("track.*.iae", "track.cart_pos.iae"));
/// assert!(!glob("track.*.iae", "track.cart_pos.ise"));
/// ```
pub fn glob(pattern: &str, name: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    if parts.len() == 1 {
        return pattern == name;
    }
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if !name.starts_with(first) || name.len() < first.len() + last.len() || !name.ends_with(last) {
        return false;
    }
    let mut rest = &name[first.len()..name.len() - last.len()];
    for mid in &parts[1..parts.len() - 1] {
        match rest.find(mid) {
            Some(i) => rest = &rest[i + mid.len()..],
            None => return false,
        }
    }
    true
}

/// The line (from 1) of the key `key` in the TOML text: the first line that starts with it,
/// quoted or bare, or holds it as a table header.
fn line_of(text: &str, key: &str) -> usize {
    let quoted = format!("\"{key}\"");
    let single = format!("'{key}'");
    text.lines()
        .position(|l| {
            let t = l.trim_start().trim_start_matches('[');
            t.starts_with(&quoted)
                || t.starts_with(&single)
                || t.strip_prefix(key)
                    .is_some_and(|r| r.trim_start().starts_with(['=', ']']))
        })
        .map_or(1, |i| i + 1)
}

impl Gate {
    /// Reads and checks a gate file: each key a table with `worse_by_pct` (a number, 0 or
    /// more) and/or `max` (a number), nothing else.
    pub fn load(path: &Path) -> Result<Gate, Error> {
        let shown = path.display();
        let text = std::fs::read_to_string(path).map_err(|e| Error(format!("{shown}: {e}")))?;
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let line = e
                .span()
                .map_or(1, |s| text[..s.start].matches('\n').count() + 1);
            Error(format!(
                "{shown}: line {line}: {}",
                e.message().lines().next().unwrap_or("not TOML")
            ))
        })?;
        let mut rules = Vec::new();
        for (key, value) in &table {
            let line = line_of(&text, key);
            let bad = |what: String| Error(format!("{shown}: line {line}: \"{key}\": {what}"));
            let toml::Value::Table(t) = value else {
                return Err(bad(format!(
                    "wants a table such as {{ worse_by_pct = 5 }} or {{ max = 0 }}, got {}",
                    value.type_str()
                )));
            };
            let mut rule = Rule {
                pattern: key.clone(),
                line,
                worse_by_pct: None,
                max: None,
            };
            for (field, v) in t {
                let number = match v {
                    toml::Value::Integer(i) => *i as f64,
                    toml::Value::Float(f) if f.is_finite() => *f,
                    _ => return Err(bad(format!("{field} wants a number, got {v}"))),
                };
                match field.as_str() {
                    "worse_by_pct" if number < 0.0 => {
                        return Err(bad(format!("worse_by_pct must be 0 or more, got {v}")))
                    }
                    "worse_by_pct" => rule.worse_by_pct = Some(number),
                    "max" => rule.max = Some(number),
                    _ => {
                        return Err(bad(format!(
                            "unknown field \"{field}\" (the fields: worse_by_pct, max)"
                        )))
                    }
                }
            }
            if rule.worse_by_pct.is_none() && rule.max.is_none() {
                return Err(bad("names no tolerance (worse_by_pct, max)".into()));
            }
            rules.push(rule);
        }
        rules.sort_by_key(|r| r.line);
        Ok(Gate {
            path: path.to_path_buf(),
            rules,
        })
    }

    /// Refuses a rule that matches none of the KPIs `kpis` of the runs, naming it.
    pub fn check_names(&self, kpis: &[String]) -> Result<(), Error> {
        for r in &self.rules {
            if !kpis.iter().any(|k| glob(&r.pattern, k)) {
                return Err(Error(format!(
                    "{}: line {}: \"{}\" matches no KPI of the runs compared",
                    self.path.display(),
                    r.line,
                    r.pattern
                )));
            }
        }
        Ok(())
    }

    /// The lines of the gated KPIs that fail, with their figures (none: the gate passes).
    pub fn failures(&self, runs: &Runs, pairs: &[Pair], v: &Verdicts) -> Vec<String> {
        let mut out = Vec::new();
        for rule in &self.rules {
            if let Some(tol) = rule.worse_by_pct {
                for r in v.rows.iter().filter(|r| glob(&rule.pattern, &r.kpi)) {
                    let beyond = r.rel_pct.is_none_or(|pct| pct > tol);
                    if r.verdict == Verdict::Worse && beyond {
                        out.push(format!(
                            "gate: {} in scenario {}: {} is worse than {} by {} (median difference {}, 95 % CI [{}, {}], p (Holm) {}), beyond worse_by_pct = {} ({} line {})",
                            r.kpi,
                            r.scenario,
                            r.set,
                            r.baseline,
                            r.rel_pct.map_or_else(|| "an infinite %, the baseline's median being 0".into(), |p| format!("{p:+.1} %")),
                            r.median_diff.map_or_else(|| "-".into(), num),
                            r.ci_low.map_or_else(|| "-".into(), num),
                            r.ci_high.map_or_else(|| "-".into(), num),
                            r.p_holm.map_or_else(|| "-".into(), p_text),
                            tol,
                            self.path.display(),
                            rule.line
                        ));
                    }
                }
            }
            if let Some(max) = rule.max {
                let mut tested: Vec<(String, String)> = pairs
                    .iter()
                    .map(|p| (p.set.clone(), p.scenario.clone()))
                    .collect();
                if tested.is_empty() {
                    tested = runs.completed.keys().cloned().collect();
                }
                tested.sort();
                tested.dedup();
                for (set, sc) in tested {
                    let list = runs.completed.get(&(set.clone(), sc.clone()));
                    for (seed, kpis) in list.into_iter().flatten() {
                        for (k, val) in kpis.iter().filter(|(k, _)| glob(&rule.pattern, k)) {
                            if let Some(x) = val.filter(|x| *x > max) {
                                out.push(format!(
                                    "gate: {k} in scenario {sc}: {set}{} has {}, above max = {max} ({} line {})",
                                    seed.map_or_else(String::new, |s| format!(" seed {s}")),
                                    num(x),
                                    self.path.display(),
                                    rule.line
                                ));
                            }
                        }
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs_and_bad_gate_files() {
        assert!(glob("*", "anything"));
        assert!(glob("a*b*c", "a_b_c"));
        assert!(!glob("a*b*c", "a_c"));
        assert!(!glob("ab*ba", "aba"));
        let dir = tempfile::Builder::new()
            .prefix("rt-offline-gate-")
            .tempdir()
            .unwrap();
        let p = dir.path().join("gate.toml");
        for (text, says) in [
            ("\"x\" = 5\n", "line 1: \"x\": wants a table"),
            (
                "# c\n\"x\" = { worse = 5 }\n",
                "line 2: \"x\": unknown field \"worse\"",
            ),
            ("x = { max = \"0\" }\n", "line 1: \"x\": max wants a number"),
            ("x = { }\n", "names no tolerance"),
            ("x = { worse_by_pct = -1 }\n", "must be 0 or more"),
            ("x = \n", "line 1"),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = Gate::load(&p).unwrap_err().0;
            assert!(e.contains(says) && e.contains("gate.toml"), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        std::fs::write(
            &p,
            "\"track.*\" = { worse_by_pct = 5 }\n\"b.*\" = { max = 0 }\n",
        )
        .unwrap();
        let g = Gate::load(&p).unwrap();
        assert_eq!(g.rules.len(), 2);
        assert_eq!((g.rules[1].line, g.rules[1].max), (2, Some(0.0)));
        assert!(g.check_names(&["track.x.iae".into(), "b.u".into()]).is_ok());
        let e = g.check_names(&["track.x.iae".into()]).unwrap_err().0;
        assert!(e.contains("line 2: \"b.*\" matches no KPI"), "{e}");
    }
}
