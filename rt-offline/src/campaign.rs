//! Campaign files: a base run file × plugin sets × scenarios × seeds, expanded into ordinary
//! run files.
//!
//! Sets and scenarios are overlays on the base: tables merge deeply, scalars and arrays
//! replace, `[[events]]` append. Every value remembers the file and line it came from, so that
//! an error in an expanded run file is reported at the campaign file or the base file that
//! held the key, never at the generated file. Relative plugin paths and `${CONFIG_DIR}`
//! resolve against the file that held the key; expanded run files hold absolute paths and
//! run from anywhere.
//!
//! A scenario's `[[scenario.events]]` may list the sets it applies to (`sets = [...]`, in
//! `campaign/set_events.rs`), for plugin sets whose parameters have other names.
//!
//! ```
//! # let tmp = tempfile::tempdir().unwrap();
//! let dir = tmp.path(); // a fresh folder
//! std::fs::write(dir.join("base.toml"), "[plugins]\nmodel = \"m.so\"\noptimizer = \"o.so\"\nobserver = \"b.so\"\nsimulation = \"s.so\"\n").unwrap();
//! std::fs::write(dir.join("c.toml"), "[campaign]\nname = \"demo\"\nbase = \"base.toml\"\nseeds = [1, 2]\n[[set]]\nname = \"a\"\n[[scenario]]\nname = \"nominal\"\n").unwrap();
//! let c = rt_offline::campaign::load(&dir.join("c.toml")).unwrap();
//! let runs = c.expand(&dir.join("out")).unwrap();
//! assert_eq!(runs.len(), 2);
//! assert_eq!(runs[1].id, "a__nominal__seed2");
//! assert!(runs[0].text.contains("seed = 1"));
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use sha2::{Digest, Sha256};
use toml::Value;

pub use crate::Error as CampaignError;

mod set_events;

/// Where a value was written: a file and a 1-based line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Origin {
    /// The file (the campaign file or the base run file).
    pub file: Rc<PathBuf>,
    /// The line.
    pub line: usize,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// A run-file tree that remembers where each value came from.
#[derive(Debug, Clone)]
enum Node {
    Table(BTreeMap<String, Node>, Origin),
    /// `[[events]]`: appended, not replaced, by an overlay.
    Events(Vec<Node>, Origin),
    Leaf(Value, Origin),
}

impl Node {
    fn origin(&self) -> &Origin {
        match self {
            Node::Table(_, o) | Node::Events(_, o) | Node::Leaf(_, o) => o,
        }
    }

    fn to_value(&self) -> Value {
        match self {
            Node::Table(t, _) => {
                Value::Table(t.iter().map(|(k, v)| (k.clone(), v.to_value())).collect())
            }
            Node::Events(v, _) => Value::Array(v.iter().map(Node::to_value).collect()),
            Node::Leaf(v, _) => v.clone(),
        }
    }
}

type Tree = BTreeMap<String, Node>;

/// Deep merge: tables merge, `[[events]]` append, everything else replaces.
fn merge(base: &mut Tree, overlay: &Tree) {
    for (k, v) in overlay {
        match (base.get_mut(k), v) {
            (Some(Node::Table(b, _)), Node::Table(o, _)) => merge(b, o),
            (Some(Node::Events(b, _)), Node::Events(o, _)) => b.extend(o.iter().cloned()),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// The deepest origin recorded along `path` (`["cycle", "steps"]`, `["events", "1", "step"]`).
fn origin_at<'a>(tree: &'a Tree, path: &[String]) -> Option<&'a Origin> {
    let (first, rest) = path.split_first()?;
    let mut node = tree.get(first)?;
    let mut best = node.origin();
    for seg in rest {
        let next = match node {
            Node::Table(t, _) => t.get(seg),
            Node::Events(v, _) => seg.parse::<usize>().ok().and_then(|i| v.get(i)),
            Node::Leaf(..) => None,
        };
        match next {
            Some(n) => {
                best = n.origin();
                node = n;
            }
            None => break,
        }
    }
    Some(best)
}

/// Line of a byte offset (1-based).
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// A parsed file: its values and, for every key path, the line it was written on.
struct Parsed {
    file: Rc<PathBuf>,
    table: toml::Table,
    /// `(line, key path)` of every key, in file order.
    lines: Vec<(usize, Vec<String>)>,
}

fn parse_file(path: &Path) -> Result<Parsed, CampaignError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CampaignError(format!("cannot read {}: {e}", path.display())))?;
    parse_text(path, &text)
}

fn parse_text(path: &Path, text: &str) -> Result<Parsed, CampaignError> {
    let syntax = |e: toml::de::Error| {
        let line = e.span().map_or(1, |s| line_of(text, s.start));
        let key = key_on_line(text, line).map_or(String::new(), |k| format!("{k}: "));
        CampaignError(format!(
            "{}:{line}: {key}{}",
            path.display(),
            e.message().replace('\n', " ")
        ))
    };
    let table: toml::Table = toml::from_str(text).map_err(syntax)?;
    let de = toml::de::DeTable::parse(text).map_err(syntax)?;
    let mut lines = Vec::new();
    collect_lines(text, de.get_ref(), &mut Vec::new(), &mut lines);
    lines.sort_by_key(|(l, _)| *l);
    Ok(Parsed {
        file: Rc::new(path.to_path_buf()),
        table,
        lines,
    })
}

/// The dotted key written on a 1-based line (`seeds = [...]` under `[campaign]` is
/// `campaign.seeds`), for errors of values the TOML parser cannot hold.
fn key_on_line(text: &str, line: usize) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let here = lines.get(line.checked_sub(1)?)?.trim();
    let (key, _) = here.split_once('=')?;
    let key = key.trim().trim_matches('"');
    if key.is_empty() || key.starts_with('[') {
        return None;
    }
    let table = lines[..line - 1]
        .iter()
        .rev()
        .map(|l| l.trim())
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match table {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key.to_string(),
    })
}

fn collect_lines(
    text: &str,
    t: &toml::de::DeTable<'_>,
    prefix: &mut Vec<String>,
    out: &mut Vec<(usize, Vec<String>)>,
) {
    for (k, v) in t.iter() {
        prefix.push(k.get_ref().to_string());
        let line = line_of(text, k.span().start);
        out.push((line, prefix.clone()));
        collect_value_lines(text, v, prefix, out);
        prefix.pop();
    }
}

fn collect_value_lines(
    text: &str,
    v: &toml::Spanned<toml::de::DeValue<'_>>,
    prefix: &mut Vec<String>,
    out: &mut Vec<(usize, Vec<String>)>,
) {
    match v.get_ref() {
        toml::de::DeValue::Table(t) => collect_lines(text, t, prefix, out),
        toml::de::DeValue::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                prefix.push(i.to_string());
                out.push((line_of(text, e.span().start), prefix.clone()));
                collect_value_lines(text, e, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

impl Parsed {
    /// The line of a key path (the first key written at or below it).
    fn line(&self, path: &[String]) -> usize {
        self.lines
            .iter()
            .find(|(_, p)| p.as_slice() == path)
            .or_else(|| self.lines.iter().find(|(_, p)| p.starts_with(path)))
            .map_or(1, |(l, _)| *l)
    }

    fn origin(&self, path: &[String]) -> Origin {
        Origin {
            file: self.file.clone(),
            line: self.line(path),
        }
    }

    fn err<T>(&self, path: &[String], msg: impl fmt::Display) -> Result<T, CampaignError> {
        Err(CampaignError(format!(
            "{}: {}: {msg}",
            self.origin(path),
            path.join(".")
        )))
    }

    /// The tree of a run-file table at `path` in this file. `run_path` is the path the
    /// values take in the run file (for which keys are paths).
    fn tree(
        &self,
        table: &toml::Table,
        path: &mut Vec<String>,
        run_path: &mut Vec<String>,
    ) -> Tree {
        let dir = self.file.parent().unwrap_or(Path::new("."));
        let mut out = Tree::new();
        for (k, v) in table {
            path.push(k.clone());
            run_path.push(k.clone());
            let node = self.node(v, path, run_path, dir);
            out.insert(k.clone(), node);
            run_path.pop();
            path.pop();
        }
        out
    }

    fn node(
        &self,
        v: &Value,
        path: &mut Vec<String>,
        run_path: &mut Vec<String>,
        dir: &Path,
    ) -> Node {
        let origin = self.origin(path);
        match v {
            Value::Table(t) => Node::Table(self.tree(t, path, run_path), origin),
            Value::Array(a) if run_path.len() == 1 && run_path[0] == "events" => Node::Events(
                a.iter()
                    .enumerate()
                    .map(|(i, e)| {
                        path.push(i.to_string());
                        run_path.push(i.to_string());
                        let n = self.node(e, path, run_path, dir);
                        run_path.pop();
                        path.pop();
                        n
                    })
                    .collect(),
                origin,
            ),
            Value::String(s) => Node::Leaf(Value::String(resolve_string(s, run_path, dir)), origin),
            other => Node::Leaf(other.clone(), origin),
        }
    }
}

/// `${CONFIG_DIR}` becomes the folder of the file that held the key; a relative plugin path
/// becomes absolute against that folder.
fn resolve_string(s: &str, run_path: &[String], dir: &Path) -> String {
    let dir = absolute(dir);
    let s = s.replace("${CONFIG_DIR}", &dir.to_string_lossy());
    if run_path.len() == 2 && run_path[0] == "plugins" {
        let p = Path::new(&s);
        if p.is_relative() {
            return dir.join(p).to_string_lossy().into_owned();
        }
    }
    s
}

/// An absolute form of `p` without touching the file system beyond the current directory.
pub fn absolute(p: &Path) -> PathBuf {
    let p = if p.as_os_str().is_empty() {
        Path::new(".")
    } else {
        p
    };
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// How the runs of a campaign are timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Period 0, SCHED_OTHER, no pinning, no memory locking: runs can go in parallel.
    FreeRun,
    /// The base's period and RT settings; runs go one at a time.
    Realtime,
}

impl Mode {
    /// The campaign file's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Mode::FreeRun => "free-run",
            Mode::Realtime => "realtime",
        }
    }
}

/// What a campaign's runs record: `[campaign] record`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recording {
    /// Not given: a free-run's runs record only their `report.json` (`[record] level =
    /// "report"`) unless the run (its base or an overlay) has a `[record]` section of its
    /// own, `plots = true` asks for plots, or it is of the first seed (whose trajectories
    /// `compare.html` draws); a realtime run records what its run file says.
    Default,
    /// `"files"`: every run records what its run file says.
    Files,
    /// `"report"`: every run records only its `report.json`.
    Report,
}

impl Recording {
    /// The campaign file's spelling (`None` for the default).
    pub fn name(self) -> Option<&'static str> {
        match self {
            Recording::Default => None,
            Recording::Files => Some("files"),
            Recording::Report => Some("report"),
        }
    }
}

/// A named overlay (`[[set]]` or `[[scenario]]`).
#[derive(Debug, Clone)]
struct Overlay {
    name: String,
    name_origin: Origin,
    tree: Tree,
}

/// A loaded campaign file.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The campaign file.
    pub path: PathBuf,
    /// `[campaign] name`.
    pub name: String,
    /// The base run file (absolute).
    pub base_path: PathBuf,
    /// `[campaign] seeds`.
    pub seeds: Vec<u64>,
    /// `[campaign] mode`.
    pub mode: Mode,
    /// `[campaign] jobs` (parallel free-run runs).
    pub jobs: usize,
    /// `[campaign] plots`: per-run plots and report.html (default off).
    pub plots: bool,
    /// `[campaign] record`.
    pub record: Recording,
    base: Tree,
    sets: Vec<Overlay>,
    scenarios: Vec<Overlay>,
    seeds_origin: Origin,
    mode_origin: Origin,
    campaign_origin: Origin,
    plots_origin: Origin,
    record_origin: Origin,
}

/// One expanded run.
#[derive(Debug, Clone)]
pub struct ExpandedRun {
    /// `<set>__<scenario>__seed<N>`: the run's folder name.
    pub id: String,
    /// The set's name.
    pub set: String,
    /// The scenario's name.
    pub scenario: String,
    /// The seed.
    pub seed: u64,
    /// The run folder, `DIR/runs/<id>` (absolute).
    pub dir: PathBuf,
    /// The expanded run file's text.
    pub text: String,
    /// SHA-256 of `text`, hex.
    pub hash: String,
    tree: Tree,
}

impl ExpandedRun {
    /// Rewrites an error that names a line of the generated run file at `generated` (such as
    /// `rt-runner run`'s `FILE:LINE: key: message`) to name the campaign or base file and
    /// line that held the key. Other messages come back prefixed with the run's id.
    pub fn map_error(&self, generated: &Path, message: &str) -> String {
        let message = message.trim_end();
        let shown = generated.display().to_string();
        let Some(rest) = message.find(&shown).map(|i| &message[i + shown.len()..]) else {
            return format!("{}: {message}", self.id);
        };
        let Some(rest) = rest.strip_prefix(':') else {
            return format!("{}: {message}", self.id);
        };
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        let Ok(line) = digits.parse::<usize>() else {
            return format!("{}: {message}", self.id);
        };
        let tail = &rest[digits.len()..];
        let Ok(parsed) = parse_text(generated, &self.text) else {
            return format!("{}: {message}", self.id);
        };
        // The key written on that line, or the last one before it.
        let path = parsed
            .lines
            .iter()
            .rev()
            .find(|(l, _)| *l <= line)
            .map(|(_, p)| p.clone());
        match path.as_deref().and_then(|p| origin_at(&self.tree, p)) {
            Some(o) => format!("{o}{tail} (in run {})", self.id),
            None => format!("{}: {message}", self.id),
        }
    }
}

impl ExpandedRun {
    /// A plugin library path (a `[plugins]` value that is not a URL such as `udp://...`)
    /// that does not exist is an error naming the key and the line that held it.
    pub fn check_plugins_exist(&self) -> Result<(), CampaignError> {
        let Some(Node::Table(plugins, _)) = self.tree.get("plugins") else {
            return Ok(());
        };
        for (key, node) in plugins {
            let Node::Leaf(Value::String(s), origin) = node else {
                continue;
            };
            if s.contains("://") {
                continue;
            }
            let p = Path::new(s);
            if !p.exists() {
                return Err(CampaignError(format!(
                    "{origin}: plugins.{key}: {}: no such file (in run {})",
                    p.display(),
                    self.id
                )));
            }
        }
        Ok(())
    }
}

fn str_of<'a>(
    p: &Parsed,
    v: Option<&'a Value>,
    path: &[String],
) -> Result<Option<&'a str>, CampaignError> {
    match v {
        None => Ok(None),
        Some(Value::String(s)) => Ok(Some(s)),
        Some(other) => p.err(path, format!("must be a string, got {}", other.type_str())),
    }
}

fn keys(parts: &[&str]) -> Vec<String> {
    parts.iter().map(|s| s.to_string()).collect()
}

/// The longest campaign, set or scenario name: a run's folder name holds a set's and a
/// scenario's, and a file name has at most 255 bytes.
pub const MAX_NAME: usize = 64;

/// A campaign, set or scenario name goes into folder names: letters, digits, `.`, `_`, `-`,
/// not starting with `.`, without `__`, at most [`MAX_NAME`] characters. The reason when it
/// is not one.
fn name_problem(s: &str) -> Option<String> {
    if s.is_empty() {
        Some("is empty; it names the run folders".into())
    } else if s.chars().count() > MAX_NAME {
        Some(format!(
            "is {} characters long, at most {MAX_NAME}: it names the run folders",
            s.chars().count()
        ))
    } else if !s
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
    {
        Some(format!(
            "'{s}' must be letters, digits, '.', '_', '-': it names the run folders"
        ))
    } else if s.starts_with('.') {
        Some(format!(
            "'{s}' must not start with '.': it names the run folders, which would be hidden or mean another folder"
        ))
    } else if s.contains("__") {
        Some(format!(
            "'{s}' must not contain '__': it separates the names in a run folder's name"
        ))
    } else {
        None
    }
}

fn overlays(p: &Parsed, key: &str) -> Result<Vec<Overlay>, CampaignError> {
    let list = match p.table.get(key) {
        None => return p.err(&keys(&[key]), format!("at least one [[{key}]] is needed")),
        Some(Value::Array(a)) => a,
        Some(_) => {
            return p.err(
                &keys(&[key]),
                format!("must be an array of tables ([[{key}]])"),
            )
        }
    };
    if list.is_empty() {
        return p.err(&keys(&[key]), format!("at least one [[{key}]] is needed"));
    }
    let mut out: Vec<Overlay> = Vec::new();
    for (i, item) in list.iter().enumerate() {
        let here = keys(&[key, &i.to_string()]);
        let Value::Table(t) = item else {
            return p.err(&here, "must be a table");
        };
        let mut name_path = here.clone();
        name_path.push("name".into());
        let name = match str_of(p, t.get("name"), &name_path)? {
            Some(n) => n.to_string(),
            None => return p.err(&here, format!("[[{key}]] number {} has no name", i + 1)),
        };
        if let Some(why) = name_problem(&name) {
            return p.err(&name_path, why);
        }
        for (table, k, what) in [
            ("output", "dir", "the campaign sets each run's folder"),
            ("scenario", "seed", "the seeds come from [campaign] seeds"),
        ] {
            if let Some(Value::Table(sub)) = t.get(table) {
                if sub.contains_key(k) {
                    let mut path = here.clone();
                    path.push(table.into());
                    path.push(k.into());
                    return p.err(&path, format!("cannot be set in a [[{key}]]: {what}"));
                }
            }
        }
        if let Some(prev) = out.iter().find(|o| o.name == name) {
            return p.err(
                &name_path,
                format!("'{name}' is used twice (also at {})", prev.name_origin),
            );
        }
        let mut rest = t.clone();
        rest.remove("name");
        let tree = p.tree(&rest, &mut here.clone(), &mut Vec::new());
        out.push(Overlay {
            name,
            name_origin: p.origin(&name_path),
            tree,
        });
    }
    Ok(out)
}

/// Reads a campaign file and its base run file.
pub fn load(path: &Path) -> Result<Campaign, CampaignError> {
    let path = absolute(path);
    let p = parse_file(&path)?;
    for k in p.table.keys() {
        if !matches!(k.as_str(), "campaign" | "set" | "scenario") {
            return p.err(
                &keys(&[k]),
                "unknown key (expected [campaign], [[set]], [[scenario]])",
            );
        }
    }
    let Some(Value::Table(c)) = p.table.get("campaign") else {
        return Err(CampaignError(format!(
            "{}:1: [campaign]: missing (name, base, seeds, mode, jobs)",
            path.display()
        )));
    };
    let ck = |k: &str| keys(&["campaign", k]);
    for k in c.keys() {
        if !matches!(
            k.as_str(),
            "name" | "base" | "seeds" | "mode" | "jobs" | "plots" | "record"
        ) {
            return p.err(
                &ck(k),
                "unknown key (known: name, base, seeds, mode, jobs, plots, record)",
            );
        }
    }
    let name = match str_of(&p, c.get("name"), &ck("name"))? {
        Some(n) => match name_problem(n) {
            None => n.to_string(),
            Some(why) => return p.err(&ck("name"), why),
        },
        None => return p.err(&keys(&["campaign"]), "campaign.name is missing"),
    };
    let base_rel = match str_of(&p, c.get("base"), &ck("base"))? {
        Some(b) => b.to_string(),
        None => {
            return p.err(
                &keys(&["campaign"]),
                "campaign.base (the base run file) is missing",
            )
        }
    };
    let dir = path.parent().unwrap_or(Path::new("/"));
    let base_path = dir.join(base_rel.replace("${CONFIG_DIR}", &dir.to_string_lossy()));
    match std::fs::metadata(&base_path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return p.err(
                &ck("base"),
                format!("{}: no such file", base_path.display()),
            )
        }
        Err(e) => return p.err(&ck("base"), format!("{}: {e}", base_path.display())),
        Ok(m) if !m.is_file() => {
            let kind = if m.is_dir() {
                "a folder"
            } else {
                "not a regular file"
            };
            return p.err(
                &ck("base"),
                format!("{}: is {kind}, not a run file", base_path.display()),
            );
        }
        Ok(_) => {}
    }
    let seeds = match c.get("seeds") {
        None => vec![1],
        Some(Value::Array(a)) if !a.is_empty() => {
            let mut out = Vec::new();
            for v in a {
                match v {
                    Value::Integer(i) if *i >= 0 => out.push(*i as u64),
                    other => {
                        return p.err(
                            &ck("seeds"),
                            format!("seeds are integers >= 0, got {other}"),
                        )
                    }
                }
            }
            out
        }
        Some(_) => return p.err(&ck("seeds"), "must be a non-empty array of integers"),
    };
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    if sorted.windows(2).any(|w| w[0] == w[1]) {
        return p.err(&ck("seeds"), "a seed is listed twice");
    }
    let mode = match str_of(&p, c.get("mode"), &ck("mode"))? {
        None | Some("free-run") => Mode::FreeRun,
        Some("realtime") => Mode::Realtime,
        Some(m) => {
            return p.err(
                &ck("mode"),
                format!("'{m}' is not one of \"free-run\", \"realtime\""),
            )
        }
    };
    let jobs = match c.get("jobs") {
        None => 1,
        Some(Value::Integer(j)) if *j >= 1 && *j <= 1024 => *j as usize,
        Some(v) => return p.err(&ck("jobs"), format!("must be an integer 1..1024, got {v}")),
    };
    let plots = match c.get("plots") {
        None => false,
        Some(Value::Boolean(b)) => *b,
        Some(v) => return p.err(&ck("plots"), format!("must be true or false, got {v}")),
    };
    let record = match str_of(&p, c.get("record"), &ck("record"))? {
        None => Recording::Default,
        Some("files") => Recording::Files,
        Some("report") if plots => {
            return p.err(
                &ck("record"),
                "\"report\" records no files, and plots = true draws them: choose one",
            )
        }
        Some("report") => Recording::Report,
        Some(r) => {
            return p.err(
                &ck("record"),
                format!("'{r}' is not one of \"files\", \"report\""),
            )
        }
    };
    let sets = overlays(&p, "set")?;
    let scenarios = overlays(&p, "scenario")?;
    set_events::check(&sets, &scenarios)?;
    let b = parse_file(&base_path)?;
    let base = b.tree(&b.table, &mut Vec::new(), &mut Vec::new());
    Ok(Campaign {
        name,
        base_path,
        seeds,
        mode,
        jobs,
        plots,
        record,
        base,
        sets,
        scenarios,
        seeds_origin: p.origin(&ck("seeds")),
        mode_origin: p.origin(&ck("mode")),
        campaign_origin: p.origin(&keys(&["campaign"])),
        plots_origin: p.origin(&ck("plots")),
        record_origin: p.origin(&ck("record")),
        path,
    })
}

fn set_leaf(tree: &mut Tree, path: &[&str], v: Value, origin: &Origin) {
    let (last, parents) = path.split_last().expect("a key");
    let mut t = tree;
    for k in parents {
        let entry = t
            .entry(k.to_string())
            .or_insert_with(|| Node::Table(Tree::new(), origin.clone()));
        if !matches!(entry, Node::Table(..)) {
            *entry = Node::Table(Tree::new(), origin.clone());
        }
        let Node::Table(next, _) = entry else {
            unreachable!("made a table above")
        };
        t = next;
    }
    t.insert(last.to_string(), Node::Leaf(v, origin.clone()));
}

fn remove_leaf(tree: &mut Tree, path: &[&str]) {
    let (last, parents) = path.split_last().expect("a key");
    let mut t = tree;
    for k in parents {
        match t.get_mut(*k) {
            Some(Node::Table(next, _)) => t = next,
            _ => return,
        }
    }
    t.remove(*last);
}

impl Campaign {
    /// The default output folder: `runs/campaigns/<name>` under the current directory.
    pub fn default_out(&self) -> PathBuf {
        PathBuf::from("runs").join("campaigns").join(&self.name)
    }

    /// The number of runs of the product sets × scenarios × seeds.
    pub fn run_count(&self) -> usize {
        self.sets.len() * self.scenarios.len() * self.seeds.len()
    }

    /// Expands the product sets × scenarios × seeds into run files whose output folders are
    /// `out/runs/<set>__<scenario>__seed<N>` (absolute).
    pub fn expand(&self, out: &Path) -> Result<Vec<ExpandedRun>, CampaignError> {
        let out = absolute(out);
        let mut runs = Vec::new();
        for set in &self.sets {
            for sc in &self.scenarios {
                for &seed in &self.seeds {
                    runs.push(self.expand_one(&out, set, sc, seed));
                }
            }
        }
        Ok(runs)
    }

    /// Whether the run of `seed` whose merged tree is `tree` records only its report. By
    /// default the first seed's runs keep their files: `rt-runner compare` draws the
    /// trajectories of each set's first seed in `compare.html`.
    fn report_only(&self, tree: &Tree, seed: u64) -> bool {
        match self.record {
            Recording::Files => false,
            Recording::Report => true,
            Recording::Default => {
                let first = self.seeds.iter().min() == Some(&seed);
                self.mode == Mode::FreeRun && !self.plots && !first && !tree.contains_key("record")
            }
        }
    }

    fn expand_one(&self, out: &Path, set: &Overlay, sc: &Overlay, seed: u64) -> ExpandedRun {
        let id = format!("{}__{}__seed{seed}", set.name, sc.name);
        let dir = out.join("runs").join(&id);
        let mut tree = self.base.clone();
        merge(&mut tree, &set.tree);
        merge(&mut tree, &sc.tree);
        set_events::select(&mut tree, &set.name);
        set_leaf(
            &mut tree,
            &["scenario", "seed"],
            Value::Integer(seed as i64),
            &self.seeds_origin,
        );
        set_leaf(
            &mut tree,
            &["scenario", "name"],
            Value::String(sc.name.clone()),
            &sc.name_origin,
        );
        if self.mode == Mode::FreeRun {
            let m = &self.mode_origin;
            // Seconds stay the plugins' seconds when the period goes to 0.
            let period = match tree.get("cycle") {
                Some(Node::Table(cycle, _)) => {
                    match (cycle.get("period_us"), cycle.get("sample_time_s")) {
                        (Some(Node::Leaf(Value::Integer(us), o)), None) if *us > 0 => {
                            Some((*us, o.clone()))
                        }
                        _ => None,
                    }
                }
                _ => None,
            };
            if let Some((us, o)) = period {
                set_leaf(
                    &mut tree,
                    &["cycle", "sample_time_s"],
                    Value::Float(us as f64 * 1e-6),
                    &o,
                );
            }
            set_leaf(&mut tree, &["cycle", "period_us"], Value::Integer(0), m);
            set_leaf(
                &mut tree,
                &["realtime", "policy"],
                Value::String("other".into()),
                m,
            );
            set_leaf(&mut tree, &["realtime", "priority"], Value::Integer(0), m);
            set_leaf(&mut tree, &["realtime", "pin"], Value::Boolean(false), m);
            set_leaf(
                &mut tree,
                &["realtime", "lock_memory"],
                Value::Boolean(false),
                m,
            );
            set_leaf(
                &mut tree,
                &["realtime", "cpu_dma_latency"],
                Value::Boolean(false),
                m,
            );
            set_leaf(
                &mut tree,
                &["realtime", "require_rt"],
                Value::Boolean(false),
                m,
            );
            remove_leaf(&mut tree, &["realtime", "cpu"]);
        }
        set_leaf(
            &mut tree,
            &["output", "dir"],
            Value::String(dir.to_string_lossy().into_owned()),
            &self.campaign_origin,
        );
        set_leaf(
            &mut tree,
            &["output", "plots"],
            Value::Boolean(self.plots),
            &self.plots_origin,
        );
        if self.report_only(&tree, seed) {
            set_leaf(
                &mut tree,
                &["record", "level"],
                Value::String("report".into()),
                &self.record_origin,
            );
        }
        let body =
            toml::to_string(&Node::Table(tree.clone(), self.campaign_origin.clone()).to_value())
                .expect("a TOML table serialises");
        let text = format!(
            "# Expanded from campaign {} ({}), set {}, scenario {}, seed {seed}.\n# Base: {}. Run it alone with: rt-runner run THIS_FILE\n{body}",
            self.name,
            comment_safe(&self.path),
            set.name,
            sc.name,
            comment_safe(&self.base_path),
        );
        let hash = sha256_hex(text.as_bytes());
        ExpandedRun {
            id,
            set: set.name.clone(),
            scenario: sc.name.clone(),
            seed,
            dir,
            text,
            hash,
            tree,
        }
    }
}

/// A path for a `#` comment line: control characters (a newline would end the comment) are
/// escaped.
fn comment_safe(p: &Path) -> String {
    p.to_string_lossy()
        .chars()
        .flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect()
}

/// SHA-256 of bytes, lower-case hex: the run-file hash.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scratch folder (its path first) with a `sub` folder in it.
    struct Dir(PathBuf, #[allow(dead_code)] crate::scratch::Scratch);
    fn tmp(name: &str) -> Dir {
        let s = crate::scratch::Scratch::new(&format!("offline-{name}")).unwrap();
        std::fs::create_dir_all(s.join("sub")).unwrap();
        Dir(s.path().to_path_buf(), s)
    }

    const BASE: &str = "[env]\nPLANT = \"${CONFIG_DIR}/plant.conf\"\n[plugins]\nmodel = \"m.so\"\noptimizer = \"/abs/o.so\"\nobserver = \"b.so\"\nsimulation = \"s.so\"\n[cycle]\nperiod_us = 20000\nsteps = 500\n[realtime]\ncpu = 1\n[optimizer]\nparameters = { a = 1.0, b = 2.0, c = 3.0 }\n[[events]]\nstep = 10\noptimizer.parameters = { a = 5.0 }\n";

    fn campaign(d: &Dir, text: &str) -> Result<Campaign, CampaignError> {
        std::fs::write(d.0.join("sub/base.toml"), BASE).unwrap();
        std::fs::write(d.0.join("c.toml"), text).unwrap();
        load(&d.0.join("c.toml"))
    }

    const CAMPAIGN: &str = "[campaign]\nname = \"t\"\nbase = \"sub/base.toml\"\nseeds = [1, 2, 3]\nmode = \"free-run\"\njobs = 2\n[[set]]\nname = \"h25\"\noptimizer = { parameters = { b = 25.0 } }\n[[set]]\nname = \"h10\"\noptimizer = { parameters = { b = 10.0 } }\n[[scenario]]\nname = \"nominal\"\n[[scenario]]\nname = \"step\"\nenv = { CRANE = \"${CONFIG_DIR}/heavy.conf\" }\nscenario = { noise_std = { y = 0.005 } }\n[[scenario.events]]\nstep = 250\noptimizer.parameters = { c = 9.0 }\n";

    #[test]
    fn product_of_sets_scenarios_and_seeds() {
        let d = tmp("product");
        let c = campaign(&d, CAMPAIGN).unwrap();
        let runs = c.expand(&d.0.join("out")).unwrap();
        assert_eq!(runs.len(), 12);
        let ids: Vec<&str> = runs.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids[0], "h25__nominal__seed1");
        assert_eq!(ids[11], "h10__step__seed3");
        assert!(runs.iter().all(|r| r.dir.starts_with(d.0.join("out/runs"))));
        let mut hashes: Vec<&str> = runs.iter().map(|r| r.hash.as_str()).collect();
        hashes.sort_unstable();
        hashes.dedup();
        assert_eq!(hashes.len(), 12);
    }

    #[test]
    fn overlays_merge_tables_replace_scalars_and_append_events() {
        let d = tmp("merge");
        let c = campaign(&d, CAMPAIGN).unwrap();
        let runs = c.expand(&d.0.join("out")).unwrap();
        let r = runs.iter().find(|r| r.id == "h10__step__seed2").unwrap();
        let v: toml::Table = toml::from_str(&r.text).unwrap();
        let opt = v["optimizer"]["parameters"].as_table().unwrap();
        assert_eq!(
            (
                opt["a"].as_float(),
                opt["b"].as_float(),
                opt["c"].as_float()
            ),
            (Some(1.0), Some(10.0), Some(3.0))
        );
        let events = v["events"].as_array().unwrap();
        assert_eq!(events.len(), 2);
        assert_eq!(events[0]["step"].as_integer(), Some(10));
        assert_eq!(events[1]["step"].as_integer(), Some(250));
        assert_eq!(v["scenario"]["seed"].as_integer(), Some(2));
        assert_eq!(v["scenario"]["noise_std"]["y"].as_float(), Some(0.005));
        // Free-run: period 0, SCHED_OTHER, unpinned, unlocked.
        assert_eq!(v["cycle"]["period_us"].as_integer(), Some(0));
        assert_eq!(v["cycle"]["sample_time_s"].as_float(), Some(0.02));
        assert_eq!(v["cycle"]["steps"].as_integer(), Some(500));
        assert_eq!(v["realtime"]["policy"].as_str(), Some("other"));
        assert_eq!(v["realtime"]["lock_memory"].as_bool(), Some(false));
        assert!(v["realtime"].get("cpu").is_none());
        assert_eq!(v["output"]["plots"].as_bool(), Some(false));
        let nominal = runs.iter().find(|r| r.id == "h10__nominal__seed2").unwrap();
        let v: toml::Table = toml::from_str(&nominal.text).unwrap();
        assert_eq!(v["events"].as_array().unwrap().len(), 1);
    }

    #[test]
    fn paths_resolve_against_the_file_that_held_the_key() {
        let d = tmp("paths");
        let c = campaign(&d, CAMPAIGN).unwrap();
        let runs = c.expand(&d.0.join("out")).unwrap();
        let r = runs.iter().find(|r| r.scenario == "step").unwrap();
        let v: toml::Table = toml::from_str(&r.text).unwrap();
        let root = absolute(&d.0);
        assert_eq!(
            v["plugins"]["model"].as_str().unwrap(),
            root.join("sub/m.so").to_str().unwrap()
        );
        assert_eq!(v["plugins"]["optimizer"].as_str(), Some("/abs/o.so"));
        assert_eq!(
            v["env"]["PLANT"].as_str().unwrap(),
            format!("{}/plant.conf", root.join("sub").display())
        );
        assert_eq!(
            v["env"]["CRANE"].as_str().unwrap(),
            format!("{}/heavy.conf", root.display())
        );
    }

    #[test]
    fn realtime_mode_keeps_the_base_settings() {
        let d = tmp("rt");
        let c = campaign(&d, &CAMPAIGN.replace("free-run", "realtime")).unwrap();
        let runs = c.expand(&d.0.join("out")).unwrap();
        let v: toml::Table = toml::from_str(&runs[0].text).unwrap();
        assert_eq!(v["cycle"]["period_us"].as_integer(), Some(20000));
        assert_eq!(v["realtime"]["cpu"].as_integer(), Some(1));
    }

    #[test]
    fn free_runs_record_only_their_report_unless_the_campaign_or_the_run_asks_for_files() {
        let d = tmp("record");
        // The `[record] level` of a run of seed 2, if any, and whether it has `[record]`.
        let level = |c: &Campaign| {
            let runs = c.expand(&d.0.join("out")).unwrap();
            assert_eq!(runs[1].seed, 2);
            let first: toml::Table = toml::from_str(&runs[0].text).unwrap();
            if c.record != Recording::Report {
                assert!(
                    first.get("record").is_none(),
                    "the first seed keeps its files"
                );
            }
            let v: toml::Table = toml::from_str(&runs[1].text).unwrap();
            let rec = v.get("record").map(|r| r.as_table().unwrap().clone());
            rec.map(|r| r.get("level").and_then(|l| l.as_str()).map(String::from))
        };
        let report = Some(Some("report".to_string()));
        assert_eq!(level(&campaign(&d, CAMPAIGN).unwrap()), report);
        let rt = CAMPAIGN.replace("free-run", "realtime");
        assert_eq!(level(&campaign(&d, &rt).unwrap()), None);
        let with =
            |key: &str, text: &str| text.replace("jobs = 2\n", &format!("jobs = 2\n{key}\n"));
        let c = campaign(&d, &with("record = \"files\"", CAMPAIGN)).unwrap();
        assert_eq!((c.record, level(&c)), (Recording::Files, None));
        let c = campaign(&d, &with("record = \"report\"", &rt)).unwrap();
        assert_eq!(level(&c), report, "asked for in realtime too");
        let c = campaign(&d, &with("plots = true", CAMPAIGN)).unwrap();
        assert_eq!(level(&c), None, "plots are drawn from the files");
        // A run with a [record] section of its own (here from an overlay) keeps it.
        let own = CAMPAIGN.replace(
            "name = \"h10\"\n",
            "name = \"h10\"\nrecord = { decimate = 10 }\n",
        );
        let c = campaign(&d, &own).unwrap();
        let runs = c.expand(&d.0.join("out")).unwrap();
        for r in &runs {
            let v: toml::Table = toml::from_str(&r.text).unwrap();
            let rec = v.get("record").map(|t| t.to_string());
            if r.set == "h10" {
                assert_eq!(rec.as_deref(), Some("{ decimate = 10 }"), "{}", r.id);
            } else if r.seed == 1 {
                assert_eq!(rec, None, "{}", r.id);
            } else {
                assert_eq!(rec.as_deref(), Some("{ level = \"report\" }"), "{}", r.id);
            }
        }
        // Bad values name the line.
        let bad = |text: &str| campaign(&d, text).unwrap_err().0;
        let file = absolute(&d.0.join("c.toml"));
        assert_eq!(
            bad(&with("record = \"all\"", CAMPAIGN)),
            format!(
                "{}:7: campaign.record: 'all' is not one of \"files\", \"report\"",
                file.display()
            )
        );
        assert_eq!(
            bad(&with("plots = true\nrecord = \"report\"", CAMPAIGN)),
            format!(
                "{}:8: campaign.record: \"report\" records no files, and plots = true draws them: choose one",
                file.display()
            )
        );
    }

    #[test]
    fn campaign_errors_name_the_campaign_file_and_line() {
        let d = tmp("errors");
        let cases = [
            (
                CAMPAIGN.replace("mode = \"free-run\"", "mode = \"fast\""),
                5,
                "campaign.mode",
            ),
            (
                CAMPAIGN.replace("seeds = [1, 2, 3]", "seeds = [1, -2]"),
                4,
                "campaign.seeds",
            ),
            (
                CAMPAIGN.replace("name = \"h10\"", "name = \"h 10\""),
                11,
                "set.1.name",
            ),
            (
                CAMPAIGN.replace("name = \"h10\"", "name = \"h25\""),
                11,
                "set.1.name",
            ),
            (
                CAMPAIGN.replace("jobs = 2", "jobs = 2\nbogus = 1"),
                7,
                "campaign.bogus",
            ),
            (
                CAMPAIGN.replace("sub/base.toml", "nope.toml"),
                3,
                "campaign.base",
            ),
        ];
        for (text, line, key) in cases {
            let e = campaign(&d, &text).unwrap_err().0;
            let want = format!("{}:{line}: {key}", absolute(&d.0.join("c.toml")).display());
            assert!(e.starts_with(&want), "{e} (want {want})");
            assert!(!e.contains('\n'), "{e}");
        }
        let e = campaign(&d, "[campaign\nname = 1").unwrap_err().0;
        assert!(e.contains("c.toml:1:"), "{e}");
    }

    #[test]
    fn errors_in_generated_files_map_back_to_their_source() {
        let d = tmp("map");
        let c = campaign(&d, CAMPAIGN).unwrap();
        let runs = c.expand(&d.0.join("out")).unwrap();
        let r = runs.iter().find(|r| r.id == "h10__step__seed1").unwrap();
        let generated = Path::new("/x/plan/h10__step__seed1.toml");
        let line_of_key =
            |needle: &str| r.text.lines().position(|l| l.starts_with(needle)).unwrap() + 1;
        let campaign_file = absolute(&d.0.join("c.toml"));
        let base_file = absolute(&d.0.join("sub/base.toml"));
        // A key from the set overlay: the campaign file's line 12.
        let l = line_of_key("b = 10.0");
        let m = r.map_error(
            generated,
            &format!("{}:{l}: optimizer.parameters.b: bad", generated.display()),
        );
        assert!(
            m.starts_with(&format!(
                "{}:12: optimizer.parameters.b: bad",
                campaign_file.display()
            )),
            "{m}"
        );
        // A key of the base: steps on the base's line 10.
        let l = line_of_key("steps = 500");
        let m = r.map_error(
            generated,
            &format!("rt-runner: {}:{l}: cycle.steps: bad", generated.display()),
        );
        assert!(
            m.starts_with(&format!("{}:10:", base_file.display())),
            "{m}"
        );
        // Free-run's period comes from the campaign's mode line.
        let l = line_of_key("period_us = 0");
        let m = r.map_error(
            generated,
            &format!("{}:{l}: cycle.period_us: bad", generated.display()),
        );
        assert!(
            m.starts_with(&format!("{}:5:", campaign_file.display())),
            "{m}"
        );
        // The seed comes from the campaign's seeds line.
        let l = line_of_key("seed = 1");
        let m = r.map_error(
            generated,
            &format!("{}:{l}: scenario.seed: bad", generated.display()),
        );
        assert!(
            m.starts_with(&format!("{}:4:", campaign_file.display())),
            "{m}"
        );
        // The appended event's keys: the campaign file's [[scenario.events]] (line 20).
        let l = r
            .text
            .lines()
            .collect::<Vec<_>>()
            .iter()
            .rposition(|l| l.starts_with("step = 250"))
            .unwrap()
            + 1;
        let m = r.map_error(
            generated,
            &format!("{}:{l}: events[1].step: bad", generated.display()),
        );
        assert!(
            m.starts_with(&format!("{}:20:", campaign_file.display())),
            "{m}"
        );
        assert_eq!(
            r.map_error(generated, "something else"),
            "h10__step__seed1: something else"
        );
    }
}
