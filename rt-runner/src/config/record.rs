//! `[record]`: what a run keeps of its steps: which `trace.csv` columns, every how many
//! steps, whether every cycle's timing, or nothing but the report. Without the section a run
//! writes what `[output]` says, every step.

use serde::Deserialize;
use toml::Spanned;

use super::error::{ConfigError, Ctx};

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRecord {
    signals: Option<Vec<Spanned<String>>>,
    decimate: Option<Spanned<i64>>,
    details_every: Option<Spanned<i64>>,
    timing: Option<Spanned<String>>,
    level: Option<Spanned<String>>,
}

/// What `[record] level` keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// The files `[output]` asks for (the default).
    Files,
    /// `report.json` alone: no log file, no plot; the control KPIs are computed as the run
    /// goes.
    Report,
}

/// `[record]`, validated. The signal patterns are checked against the plugins' names at
/// setup ([`crate::record`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// `signals`: globs over `trace.csv` column names (`*` any text, `?` one character),
    /// each with its line in the run file; `None`: every column.
    pub signals: Option<Vec<(String, usize)>>,
    /// `decimate`: every N-th step is kept in `trace.csv`, `truth.csv` and
    /// `opt_details.csv`, and step 0 and the last step (default 1: every step).
    pub decimate: u64,
    /// `details_every`: the same for `opt_details.csv` alone (default: `decimate`).
    pub details_every: u64,
    /// `timing = "all"`: `timing.csv` has every cycle (the default); `"stats"`: only the
    /// report's histograms and counts, no `timing.csv`.
    pub timing_all: bool,
    /// `level`.
    pub level: Level,
}

impl Record {
    /// Whether the run writes any log file.
    pub fn writes_files(&self) -> bool {
        self.level == Level::Files
    }

    /// Whether the files keep less than the control KPIs need (every step of every
    /// column): then only the KPIs computed as the run goes are right.
    pub fn kpis_need_records(&self) -> bool {
        !self.writes_files() || self.signals.is_some() || self.decimate > 1
    }
}

fn every(cx: &Ctx<'_>, v: &Option<Spanned<i64>>, key: &str) -> Result<Option<u64>, ConfigError> {
    match v {
        None => Ok(None),
        Some(n) if *n.get_ref() >= 1 => Ok(Some(*n.get_ref() as u64)),
        Some(n) => cx.err(
            n.span(),
            key,
            format!("must be at least 1, got {}", n.get_ref()),
        ),
    }
}

/// `[record]`, checked: positive counts, known words, non-empty patterns.
pub(super) fn record(cx: &Ctx<'_>, raw: &RawRecord) -> Result<Record, ConfigError> {
    let signals = match &raw.signals {
        None => None,
        Some(list) => {
            let mut out = Vec::new();
            for (i, p) in list.iter().enumerate() {
                if p.get_ref().is_empty() {
                    return cx.err(p.span(), &format!("record.signals[{i}]"), "is empty");
                }
                out.push((p.get_ref().clone(), cx.line(p.span())));
            }
            Some(out)
        }
    };
    let decimate = every(cx, &raw.decimate, "record.decimate")?.unwrap_or(1);
    let details_every = every(cx, &raw.details_every, "record.details_every")?.unwrap_or(decimate);
    let timing_all = cx.enum_value(
        &raw.timing,
        "record.timing",
        &[("all", true), ("stats", false)],
        true,
    )?;
    let level = cx.enum_value(
        &raw.level,
        "record.level",
        &[("files", Level::Files), ("report", Level::Report)],
        Level::Files,
    )?;
    Ok(Record {
        signals,
        decimate,
        details_every,
        timing_all,
        level,
    })
}

/// Whether `name` matches the glob `pattern`: `*` stands for any text (also none), `?` for
/// one character, anything else for itself.
///
/// ```
/// use rt_runner::config::glob_match;
/// assert!(glob_match("x.*", "x.cart_pos"));
/// assert!(glob_match("?.cart_*", "y.cart_pos_meas"));
/// assert!(!glob_match("x.*", "y.cart_pos"));
/// assert!(!glob_match("u.f", "u.force"));
/// ```
pub fn glob_match(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let n: Vec<char> = name.chars().collect();
    // The classic backtracking match: on a mismatch, let the last `*` take one more character.
    let (mut i, mut j) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while j < n.len() {
        if i < p.len() && (p[i] == '?' || p[i] == n[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some((i, j));
            i += 1;
        } else if let Some((si, sj)) = star {
            i = si + 1;
            j = sj + 1;
            star = Some((si, sj + 1));
        } else {
            return false;
        }
    }
    while i < p.len() && p[i] == '*' {
        i += 1;
    }
    i == p.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn parse(text: &str) -> Result<Record, ConfigError> {
        #[derive(Deserialize)]
        struct File {
            record: RawRecord,
        }
        let f: File = toml::from_str(text).expect("valid TOML");
        let cx = Ctx {
            path: Path::new("run.toml"),
            text,
        };
        record(&cx, &f.record)
    }

    #[test]
    fn defaults_keep_everything() {
        let r = parse("[record]\n").unwrap();
        assert_eq!(
            r,
            Record {
                signals: None,
                decimate: 1,
                details_every: 1,
                timing_all: true,
                level: Level::Files,
            }
        );
        let r = parse("[record]\ndecimate = 10\n").unwrap();
        assert_eq!((r.decimate, r.details_every), (10, 10));
        let r = parse("[record]\ndecimate = 10\ndetails_every = 3\n").unwrap();
        assert_eq!((r.decimate, r.details_every), (10, 3));
    }

    #[test]
    fn patterns_keep_their_lines_and_bad_values_name_key_and_line() {
        let r = parse("[record]\nsignals = [\n  \"x.*\",\n  \"u.*\",\n]\n").unwrap();
        assert_eq!(
            r.signals,
            Some(vec![("x.*".to_string(), 3), ("u.*".to_string(), 4)])
        );
        let e = parse("[record]\n\ndecimate = 0\n").unwrap_err().0;
        assert_eq!(e, "run.toml:3: record.decimate: must be at least 1, got 0");
        let e = parse("[record]\ndetails_every = -2\n").unwrap_err().0;
        assert_eq!(
            e,
            "run.toml:2: record.details_every: must be at least 1, got -2"
        );
        let e = parse("[record]\ntiming = \"some\"\n").unwrap_err().0;
        assert_eq!(
            e,
            "run.toml:2: record.timing: 'some' is not one of \"all\", \"stats\""
        );
        let e = parse("[record]\nsignals = [\"\"]\n").unwrap_err().0;
        assert_eq!(e, "run.toml:2: record.signals[0]: is empty");
        assert_eq!(
            parse("[record]\nlevel = \"report\"\n").unwrap().level,
            Level::Report
        );
    }

    #[test]
    fn globs_match_whole_names() {
        assert!(glob_match("*", ""));
        assert!(glob_match("x.*", "x."));
        assert!(glob_match("*pos*", "y.cart_pos_meas"));
        assert!(glob_match("a*b*c", "a_b_b_c"));
        assert!(!glob_match("a*b*c", "a_b_b_c_"));
        assert!(!glob_match("x.cart", "x.cart_pos"));
        assert!(!glob_match("x.cart_pos?", "x.cart_pos"));
        assert!(glob_match("x.A[1,2]", "x.A[1,2]"));
    }
}
