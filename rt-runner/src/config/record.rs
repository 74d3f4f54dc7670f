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
    capture: Option<Spanned<RawCapture>>,
    max_mb: Option<Spanned<f64>>,
    on_full: Option<Spanned<String>>,
    format: Option<Spanned<String>>,
    part_s: Option<Spanned<f64>>,
    part_steps: Option<Spanned<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCapture {
    before_s: Option<Spanned<f64>>,
    after_s: Option<Spanned<f64>>,
    on: Vec<Spanned<String>>,
    details: Option<bool>,
}

/// What opens a capture window.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Trigger {
    /// `deadline_miss`: a cycle that missed its deadline.
    DeadlineMiss,
    /// `event`: a cycle before whose calls scenario events were applied.
    Event,
    /// `nan`: a cycle in which a NaN was seen.
    Nan,
    /// `band_exit:<signal>`: a tracked signal (`[[kpi.track]]` with a band) leaving its band.
    BandExit(String),
    /// `host_change`: a cycle before whose calls a host's change (the control socket's
    /// `set`) took effect.
    HostChange,
}

impl Trigger {
    /// Its name in the run file.
    pub fn name(&self) -> String {
        match self {
            Trigger::DeadlineMiss => "deadline_miss".into(),
            Trigger::Event => "event".into(),
            Trigger::Nan => "nan".into(),
            Trigger::BandExit(s) => format!("band_exit:{s}"),
            Trigger::HostChange => "host_change".into(),
        }
    }
}

/// `[record] capture`: every step in a window around each trigger, in steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Capture {
    /// `round(before_s / sample_time_s)`.
    pub before_steps: u64,
    /// `round(after_s / sample_time_s)`.
    pub after_steps: u64,
    /// `on`, each with its line.
    pub on: Vec<(Trigger, usize)>,
    /// `details`: the optimizer's details of every step in a window too (the default);
    /// `false`: `details_every` applies inside windows as outside.
    pub details: bool,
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

/// `[record] format`: how the recorded tables are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `trace.csv`, `timing.csv`, `truth.csv`, `opt_details.csv` (the default).
    Csv,
    /// Folders of Parquet parts: `trace/part-00000.parquet`, ...
    Parquet,
}

/// The steps of a Parquet part in a free-run without `[cycle] sample_time_s` and without
/// `[record] part_steps`.
pub const DEFAULT_PART_STEPS: u64 = 10_000;

/// `[record]`, validated. The signal patterns are checked against the plugins' names at
/// setup ([`crate::logs::record`]).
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
    /// `capture` (`None`: no window).
    pub capture: Option<Capture>,
    /// `max_mb`, in bytes (`None`: no budget).
    pub max_bytes: Option<u64>,
    /// `on_full = "stop-run"` (true) or `"stop-recording"` (false, the default).
    pub stop_run: bool,
    /// `on_full = "drop-oldest"`: the oldest closed parts outside every capture window are
    /// deleted to keep the files within `max_mb` (Parquet only).
    pub drop_oldest: bool,
    /// `format`.
    pub format: Format,
    /// The steps of a Parquet part: `part_steps`, or `round(part_s / sample_time_s)`
    /// (`part_s` default 10), or [`DEFAULT_PART_STEPS`] without a sample time.
    pub part_steps: u64,
}

impl Record {
    /// Whether the run writes any log file.
    pub fn writes_files(&self) -> bool {
        self.level == Level::Files
    }

    /// Whether the files keep less than the control KPIs need (every step of every
    /// column): then only the KPIs computed as the run goes are right.
    pub fn kpis_need_records(&self) -> bool {
        !self.writes_files() || self.signals.is_some() || self.decimate > 1 || self.drop_oldest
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

fn capture(
    cx: &Ctx<'_>,
    raw: &Spanned<RawCapture>,
    sample_time_s: Option<f64>,
) -> Result<Capture, ConfigError> {
    let Some(dt) = sample_time_s else {
        return cx.err(
            raw.span(),
            "record.capture",
            "needs [cycle] sample_time_s (its windows are in simulated time)",
        );
    };
    let c = raw.get_ref();
    let steps = |v: &Option<Spanned<f64>>, key: &str| match v {
        None => Ok(0),
        Some(s) if s.get_ref().is_finite() && *s.get_ref() >= 0.0 => {
            Ok((s.get_ref() / dt).round() as u64)
        }
        Some(s) => cx.err(
            s.span(),
            key,
            format!("must be a number of seconds >= 0, got {}", s.get_ref()),
        ),
    };
    let before_steps = steps(&c.before_s, "record.capture.before_s")?;
    let after_steps = steps(&c.after_s, "record.capture.after_s")?;
    let mut on = Vec::new();
    for (i, t) in c.on.iter().enumerate() {
        let trigger = match t.get_ref().as_str() {
            "deadline_miss" => Trigger::DeadlineMiss,
            "event" => Trigger::Event,
            "nan" => Trigger::Nan,
            "host_change" => Trigger::HostChange,
            other => match other.strip_prefix("band_exit:") {
                Some(s) if !s.is_empty() => Trigger::BandExit(s.to_string()),
                _ => {
                    return cx.err(
                        t.span(),
                        &format!("record.capture.on[{i}]"),
                        format!(
                            "'{other}' is not one of \"deadline_miss\", \"event\", \"nan\", \"band_exit:<signal>\", \"host_change\""
                        ),
                    )
                }
            },
        };
        on.push((trigger, cx.line(t.span())));
    }
    if on.is_empty() {
        return cx.err(raw.span(), "record.capture.on", "names no trigger");
    }
    Ok(Capture {
        before_steps,
        after_steps,
        on,
        details: c.details.unwrap_or(true),
    })
}

/// `[record]`, checked: positive counts, known words, non-empty patterns, capture windows
/// in steps of `sample_time_s`.
pub(super) fn record(
    cx: &Ctx<'_>,
    raw: &RawRecord,
    sample_time_s: Option<f64>,
) -> Result<Record, ConfigError> {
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
    let capture = raw
        .capture
        .as_ref()
        .map(|c| capture(cx, c, sample_time_s))
        .transpose()?;
    let max_bytes = match &raw.max_mb {
        None => None,
        Some(m) if m.get_ref().is_finite() && *m.get_ref() > 0.0 => {
            Some((m.get_ref() * 1e6) as u64)
        }
        Some(m) => {
            return cx.err(
                m.span(),
                "record.max_mb",
                format!("must be a number of megabytes > 0, got {}", m.get_ref()),
            )
        }
    };
    let format = cx.enum_value(
        &raw.format,
        "record.format",
        &[("csv", Format::Csv), ("parquet", Format::Parquet)],
        Format::Csv,
    )?;
    if let (Format::Parquet, Some(f), false) = (format, &raw.format, rt_columnar::PARQUET) {
        return cx.err(f.span(), "record.format", rt_columnar::NO_PARQUET);
    }
    let (stop_run, drop_oldest) = cx.enum_value(
        &raw.on_full,
        "record.on_full",
        &[
            ("stop-recording", (false, false)),
            ("stop-run", (true, false)),
            ("drop-oldest", (false, true)),
        ],
        (false, false),
    )?;
    if let (true, Some(o)) = (drop_oldest && format == Format::Csv, &raw.on_full) {
        return cx.err(
            o.span(),
            "record.on_full",
            "\"drop-oldest\" deletes Parquet parts: it needs format = \"parquet\"",
        );
    }
    let part_steps = match (&raw.part_steps, &raw.part_s) {
        (Some(_), _) => every(cx, &raw.part_steps, "record.part_steps")?.unwrap_or(1),
        (None, Some(s)) if !(s.get_ref().is_finite() && *s.get_ref() > 0.0) => {
            return cx.err(
                s.span(),
                "record.part_s",
                format!("must be a number of seconds > 0, got {}", s.get_ref()),
            )
        }
        (None, part_s) => match sample_time_s {
            Some(dt) => {
                let s = part_s.as_ref().map_or(10.0, |s| *s.get_ref());
                ((s / dt).round() as u64).max(1)
            }
            None => DEFAULT_PART_STEPS,
        },
    };
    Ok(Record {
        signals,
        decimate,
        details_every,
        timing_all,
        level,
        capture,
        max_bytes,
        stop_run,
        drop_oldest,
        format,
        part_steps,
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
        record(&cx, &f.record, Some(0.02))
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
                capture: None,
                max_bytes: None,
                stop_run: false,
                drop_oldest: false,
                format: Format::Csv,
                part_steps: 500,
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
        let r = parse("[record]\nmax_mb = 1.5\non_full = \"stop-run\"\n").unwrap();
        assert_eq!((r.max_bytes, r.stop_run), (Some(1_500_000), true));
        let e = parse("[record]\nmax_mb = 0\n").unwrap_err().0;
        assert!(e.starts_with("run.toml:2: record.max_mb: "), "{e}");
        let e = parse("[record]\non_full = \"drop-oldest\"\n")
            .unwrap_err()
            .0;
        assert_eq!(
            e,
            "run.toml:2: record.on_full: \"drop-oldest\" deletes Parquet parts: it needs format = \"parquet\""
        );
        let r = parse("[record]\nformat = \"parquet\"\non_full = \"drop-oldest\"\npart_s = 2\n");
        if rt_columnar::PARQUET {
            let r = r.unwrap();
            assert_eq!(
                (r.format, r.drop_oldest, r.part_steps),
                (Format::Parquet, true, 100)
            );
        } else {
            // A build without the feature names the key and the fix.
            let e = r.unwrap_err().0;
            assert_eq!(
                e,
                format!("run.toml:2: record.format: {}", rt_columnar::NO_PARQUET)
            );
        }
        let r = parse("[record]\npart_s = 2\npart_steps = 7\n").unwrap();
        assert_eq!(r.part_steps, 7);
        let e = parse("[record]\nformat = \"arrow\"\n").unwrap_err().0;
        assert_eq!(
            e,
            "run.toml:2: record.format: 'arrow' is not one of \"csv\", \"parquet\""
        );
        let e = parse("[record]\npart_s = 0\n").unwrap_err().0;
        assert_eq!(
            e,
            "run.toml:2: record.part_s: must be a number of seconds > 0, got 0"
        );
    }

    #[test]
    fn capture_windows_are_in_steps_of_the_sample_time() {
        let r = parse(
            "[record]\ncapture = { before_s = 1.0, after_s = 0.05, on = [\"deadline_miss\", \"band_exit:cart_pos\", \"host_change\"] }\n",
        )
        .unwrap();
        assert_eq!(
            r.capture,
            Some(Capture {
                before_steps: 50,
                after_steps: 3,
                on: vec![
                    (Trigger::DeadlineMiss, 2),
                    (Trigger::BandExit("cart_pos".into()), 2),
                    (Trigger::HostChange, 2)
                ],
                details: true,
            })
        );
        let r = parse("[record]\ncapture = { on = [\"event\"], details = false }\n").unwrap();
        assert!(!r.capture.unwrap().details);
        let e = parse("[record]\ncapture = { on = [\"often\"] }\n")
            .unwrap_err()
            .0;
        assert!(
            e.starts_with("run.toml:2: record.capture.on[0]: 'often' is not one of"),
            "{e}"
        );
        let e = parse("[record]\ncapture = { after_s = -1.0, on = [\"nan\"] }\n")
            .unwrap_err()
            .0;
        assert_eq!(
            e,
            "run.toml:2: record.capture.after_s: must be a number of seconds >= 0, got -1"
        );
        let text = "[record]\ncapture = { on = [\"nan\"] }\n";
        #[derive(Deserialize)]
        struct File {
            record: RawRecord,
        }
        let f: File = toml::from_str(text).unwrap();
        let cx = Ctx {
            path: Path::new("run.toml"),
            text,
        };
        let e = record(&cx, &f.record, None).unwrap_err().0;
        assert_eq!(
            e,
            "run.toml:2: record.capture: needs [cycle] sample_time_s (its windows are in simulated time)"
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
