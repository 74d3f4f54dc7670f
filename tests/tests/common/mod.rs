//! Helpers shared by `gems_mode.rs` and `errors.rs`: where the `rt-runner` binary and the C
//! test plugins are, fresh temporary folders, running the binary, run files, the double
//! integrator's trajectory computed independently of the product, GEMS's value formatting
//! through C's own `snprintf("%g")`, and a small JSON reader for `report.json`.
//!
//! Nothing here uses the product's crates: the tests judge the binary from the outside.
#![allow(dead_code)] // each test file uses a different subset

use std::ffi::{c_char, CStr, OsStr, OsString};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

/// Folder with the C plugin libraries built by `build.rs`.
pub const PLUGINS: &str = env!("EMB_TEST_PLUGINS");

/// A library of the plugin folder.
pub fn plugin(name: &str) -> PathBuf {
    Path::new(PLUGINS).join(name)
}

/// The double-integrator set: model, optimizer, observer, simulation.
pub fn di() -> [PathBuf; 4] {
    [
        plugin("libdi_model.so"),
        plugin("libdi_opt.so"),
        plugin("libdi_obs.so"),
        plugin("libdi_sim.so"),
    ]
}

/// The `rt-runner` binary next to this test executable's `deps/` folder.
pub fn rt_runner() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    let profile = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test executable lies in <target>/<profile>/deps");
    let bin = profile.join("rt-runner");
    if !bin.is_file() {
        panic!(
            "build rt-runner first: cargo build --workspace (looked for {})",
            bin.display()
        );
    }
    bin
}

/// A fresh, empty folder under the system's temporary folder, removed when dropped (kept
/// when the test fails, for a look at what was left).
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `<tmp>/embocon-itest-<tag>-<pid>-<n>-<ns>`.
    pub fn new(tag: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let path = std::env::temp_dir().join(format!(
            "embocon-itest-{tag}-{}-{n}-{ns}",
            std::process::id()
        ));
        fs::create_dir_all(&path)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
        TempDir(path)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside the folder.
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("test failed: its files are kept in {}", self.0.display());
        } else {
            let _ = fs::remove_dir_all(&self.0);
        }
    }
}

/// A command for `rt-runner` with `cwd` as its current directory, no stdin, and none of
/// the fault-injection environment inherited from whoever runs the tests.
pub fn command(cwd: &Path) -> Command {
    let mut c = Command::new(rt_runner());
    c.current_dir(cwd)
        .stdin(Stdio::null())
        .env_remove("EMB_FAULT")
        .env("RUST_BACKTRACE", "1");
    c
}

/// What a finished `rt-runner` gave.
#[derive(Debug)]
pub struct Run {
    /// The exit code (`None` if killed by a signal).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
    /// The argument vector the binary saw, argv[0] included.
    pub argv: Vec<String>,
}

impl From<(Output, Vec<String>)> for Run {
    fn from((o, argv): (Output, Vec<String>)) -> Self {
        Run {
            code: o.status.code(),
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
            argv,
        }
    }
}

/// Runs `rt-runner args...` in `cwd` with the extra environment `env`.
pub fn run_in<S: AsRef<OsStr>>(cwd: &Path, args: &[S], env: &[(&str, &str)]) -> Run {
    let mut c = command(cwd);
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    let argv: Vec<String> = std::iter::once(rt_runner().display().to_string())
        .chain(
            args.iter()
                .map(|a| a.as_ref().to_string_lossy().into_owned()),
        )
        .collect();
    let out = c
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", rt_runner().display()));
    Run::from((out, argv))
}

/// `-r` arguments: `-r <libs...> <steps>`.
pub fn gems_args(libs: &[PathBuf], steps: &str) -> Vec<OsString> {
    let mut a = vec![OsString::from("-r")];
    a.extend(libs.iter().map(|p| p.as_os_str().to_owned()));
    a.push(steps.into());
    a
}

impl Run {
    /// Asserts the exit code, showing everything on failure.
    pub fn expect_code(&self, code: i32) -> &Self {
        assert_eq!(
            self.code,
            Some(code),
            "exit code of {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.argv,
            self.stdout,
            self.stderr
        );
        self
    }

    /// Asserts that stderr holds no panic and no backtrace.
    pub fn expect_no_panic(&self) -> &Self {
        for bad in ["panicked", "stack backtrace", "RUST_BACKTRACE", "thread '"] {
            assert!(
                !self.stderr.contains(bad),
                "stderr of {:?} contains {bad:?}:\n{}",
                self.argv,
                self.stderr
            );
        }
        self
    }

    /// Asserts that stderr is exactly one line, and returns it.
    pub fn one_line_error(&self) -> &str {
        self.expect_no_panic();
        let text = self.stderr.trim_end_matches('\n');
        assert!(
            !text.is_empty() && !text.contains('\n'),
            "stderr of {:?} is not one line:\n{}",
            self.argv,
            self.stderr
        );
        text
    }

    /// Asserts that stderr contains `what`.
    pub fn expect_stderr(&self, what: &str) -> &Self {
        assert!(
            self.stderr.contains(what),
            "stderr of {:?} lacks {what:?}:\n{}",
            self.argv,
            self.stderr
        );
        self
    }
}

/// A TOML literal string (no escapes; test paths hold no `'`).
pub fn toml_str(p: &Path) -> String {
    let s = p.display().to_string();
    assert!(
        !s.contains('\''),
        "path {s} cannot be a TOML literal string"
    );
    format!("'{s}'")
}

/// The `[plugins]` table of a run file for model, optimizer, observer, simulation.
pub fn plugins_table(libs: &[PathBuf; 4]) -> String {
    format!(
        "[plugins]\nmodel = {}\noptimizer = {}\nobserver = {}\nsimulation = {}\n",
        toml_str(&libs[0]),
        toml_str(&libs[1]),
        toml_str(&libs[2]),
        toml_str(&libs[3])
    )
}

/// Real-time settings that need no privileges, for runs that must work as any user.
pub const UNPRIVILEGED: &str =
    "[realtime]\npolicy = \"other\"\nlock_memory = false\ncpu_dma_latency = false\n";

/// Writes `dir/name` with `text` and returns its path.
pub fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    fs::write(&p, text).unwrap_or_else(|e| panic!("cannot write {}: {e}", p.display()));
    p
}

/// The 1-based line of the first line of `text` that starts with `prefix`.
pub fn line_of(text: &str, prefix: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no line starting with {prefix:?} in\n{text}"))
        + 1
}

/// Reads a file as text, panicking with its path.
pub fn read(p: &Path) -> String {
    fs::read_to_string(p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

/// A GEMS value: `round(v, 5)` = `floor(v * 1e5 + 0.5) / 1e5`, printed by C's
/// `snprintf("%g")` (what a default C++ `ostream` prints).
pub fn gems_value(v: f64) -> String {
    let r = (v * 1e5 + 0.5).floor() / 1e5;
    let mut buf = [0 as c_char; 64];
    // SAFETY: `buf` is 64 writable bytes and snprintf is told so; the format "%g" consumes
    // exactly one double, which `r` is (an f64 is passed as a C double through varargs).
    let n = unsafe { libc::snprintf(buf.as_mut_ptr(), buf.len(), c"%g".as_ptr(), r) };
    assert!(n > 0 && (n as usize) < buf.len(), "snprintf gave {n}");
    // SAFETY: snprintf NUL-terminated the output inside `buf` (n < buf.len()).
    let s = unsafe { CStr::from_ptr(buf.as_ptr()) };
    s.to_str().expect("%g output is ASCII").to_string()
}

/// A trace row: the step, then each value formatted the GEMS way and followed by a tab.
pub fn gems_row(step: usize, values: &[f64]) -> String {
    let mut s = format!("{step}\t");
    for &v in values {
        s.push_str(&gems_value(v));
        s.push('\t');
    }
    s
}

/// One step of the double integrator, as its README gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiStep {
    /// The observer's estimate (pos, vel).
    pub x: [f64; 2],
    /// The measurement (pos, vel).
    pub y: [f64; 2],
    /// The force.
    pub u: f64,
    /// The mass reported by the plant.
    pub p: f64,
}

impl DiStep {
    /// The row's values in trace order: x, y, u, p.
    pub fn values(&self) -> [f64; 6] {
        [self.x[0], self.x[1], self.y[0], self.y[1], self.u, self.p]
    }
}

/// The double integrator under GEMS's setup and order, computed here from its README:
/// `u0 = 0`, `x0 = getInitialState = (1, 0)` (no setup sample); each step the optimizer
/// `u = -(kp*pos + kd*vel)` with kp = 2, kd = 3 on the current estimate, then the plant's
/// exact discretisation with dt = 0.01 and mass 1 (the README's C expression tree), then the
/// pass-through observer `x = y`.
pub fn di_gems_trajectory(steps: usize) -> Vec<DiStep> {
    let (kp, kd, dt, mass) = (2.0_f64, 3.0_f64, 0.01_f64, 1.0_f64);
    let mut x = [1.0_f64, 0.0];
    let (mut pos, mut vel) = (1.0_f64, 0.0_f64);
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let u = -(kp * x[0] + kd * x[1]);
        let a = u / mass;
        pos += vel * dt + 0.5 * a * dt * dt;
        vel += a * dt;
        let y = [pos, vel];
        x = y;
        out.push(DiStep { x, y, u, p: mass });
    }
    out
}

/// The data rows of a trace (lines that start with a digit), without their newline.
pub fn data_rows(trace: &str) -> Vec<&str> {
    trace
        .lines()
        .filter(|l| l.as_bytes().first().is_some_and(u8::is_ascii_digit))
        .collect()
}

/// Checks that a trace holds complete rows numbered 0..N-1, each with `values` values
/// (each followed by a tab), and ends with a blank line and the `# Arguments:` trailer.
/// Returns N.
pub fn check_complete_trace(trace: &str, values: usize) -> usize {
    assert!(
        trace.ends_with('\n'),
        "the trace does not end with a newline"
    );
    let lines: Vec<&str> = trace.lines().collect();
    let header = lines
        .iter()
        .position(|l| l.starts_with("#step\t"))
        .expect("a #step header line");
    let n = lines.len();
    assert!(n >= header + 3, "no trailer after the header");
    assert!(
        lines[n - 1].starts_with("# Arguments: "),
        "the last line is not the trailer: {:?}",
        lines[n - 1]
    );
    assert_eq!(lines[n - 2], "", "no blank line before the trailer");
    let rows = &lines[header + 1..n - 2];
    for (i, row) in rows.iter().enumerate() {
        let fields: Vec<&str> = row.split('\t').collect();
        assert_eq!(
            fields.len(),
            values + 2,
            "row {i} has not {values} tab-terminated values: {row:?}"
        );
        assert_eq!(
            fields[0],
            i.to_string(),
            "row {i} is numbered {:?}",
            fields[0]
        );
        assert_eq!(fields[values + 1], "", "row {i} does not end with a tab");
        for f in &fields[1..=values] {
            assert!(!f.is_empty(), "row {i} has an empty value: {row:?}");
        }
    }
    rows.len()
}

/// A parsed JSON value (enough for `report.json`).
#[derive(Debug, Clone, PartialEq)]
pub enum Json {
    /// `null`.
    Null,
    /// `true`/`false`.
    Bool(bool),
    /// A number.
    Num(f64),
    /// A string.
    Str(String),
    /// An array.
    Arr(Vec<Json>),
    /// An object, in file order.
    Obj(Vec<(String, Json)>),
}

impl Json {
    /// Parses a whole document.
    pub fn parse(text: &str) -> Json {
        let mut p = JsonParser {
            s: text.as_bytes(),
            i: 0,
        };
        let v = p.value();
        p.ws();
        assert_eq!(p.i, p.s.len(), "trailing text after the JSON value");
        v
    }

    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Json {
        Json::parse(&read(path))
    }

    /// The member `key` of an object.
    pub fn get(&self, key: &str) -> &Json {
        match self {
            Json::Obj(m) => m
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v)
                .unwrap_or_else(|| panic!("no key {key:?} in {self:?}")),
            _ => panic!("not an object: {self:?}"),
        }
    }

    /// A string value.
    pub fn str(&self) -> &str {
        match self {
            Json::Str(s) => s,
            _ => panic!("not a string: {self:?}"),
        }
    }

    /// A number value.
    pub fn num(&self) -> f64 {
        match self {
            Json::Num(n) => *n,
            _ => panic!("not a number: {self:?}"),
        }
    }

    /// An array value.
    pub fn arr(&self) -> &[Json] {
        match self {
            Json::Arr(a) => a,
            _ => panic!("not an array: {self:?}"),
        }
    }
}

struct JsonParser<'a> {
    s: &'a [u8],
    i: usize,
}

impl JsonParser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) {
        self.ws();
        assert_eq!(
            self.s.get(self.i),
            Some(&c),
            "JSON: expected {:?} at byte {}",
            c as char,
            self.i
        );
        self.i += 1;
    }

    fn peek(&mut self) -> u8 {
        self.ws();
        *self.s.get(self.i).expect("JSON: unexpected end")
    }

    fn value(&mut self) -> Json {
        match self.peek() {
            b'{' => {
                self.eat(b'{');
                let mut m = Vec::new();
                if self.peek() == b'}' {
                    self.i += 1;
                    return Json::Obj(m);
                }
                loop {
                    let k = self.string();
                    self.eat(b':');
                    m.push((k, self.value()));
                    match self.peek() {
                        b',' => self.i += 1,
                        _ => {
                            self.eat(b'}');
                            return Json::Obj(m);
                        }
                    }
                }
            }
            b'[' => {
                self.eat(b'[');
                let mut a = Vec::new();
                if self.peek() == b']' {
                    self.i += 1;
                    return Json::Arr(a);
                }
                loop {
                    a.push(self.value());
                    match self.peek() {
                        b',' => self.i += 1,
                        _ => {
                            self.eat(b']');
                            return Json::Arr(a);
                        }
                    }
                }
            }
            b'"' => Json::Str(self.string()),
            b't' => self.word("true", Json::Bool(true)),
            b'f' => self.word("false", Json::Bool(false)),
            b'n' => self.word("null", Json::Null),
            _ => {
                let start = self.i;
                while self.i < self.s.len()
                    && matches!(
                        self.s[self.i],
                        b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9'
                    )
                {
                    self.i += 1;
                }
                let t = std::str::from_utf8(&self.s[start..self.i]).expect("ASCII");
                Json::Num(
                    t.parse()
                        .unwrap_or_else(|_| panic!("JSON: bad number {t:?} at byte {start}")),
                )
            }
        }
    }

    fn word(&mut self, w: &str, v: Json) -> Json {
        assert!(
            self.s[self.i..].starts_with(w.as_bytes()),
            "JSON: bad literal at byte {}",
            self.i
        );
        self.i += w.len();
        v
    }

    fn string(&mut self) -> String {
        self.eat(b'"');
        let mut out = Vec::new();
        loop {
            let c = *self.s.get(self.i).expect("JSON: unterminated string");
            self.i += 1;
            match c {
                b'"' => break,
                b'\\' => {
                    let e = self.s[self.i];
                    self.i += 1;
                    match e {
                        b'n' => out.push(b'\n'),
                        b't' => out.push(b'\t'),
                        b'r' => out.push(b'\r'),
                        b'b' => out.push(8),
                        b'f' => out.push(12),
                        b'u' => {
                            let hex = std::str::from_utf8(&self.s[self.i..self.i + 4]).unwrap();
                            self.i += 4;
                            let cp = u32::from_str_radix(hex, 16).expect("JSON: bad \\u escape");
                            let ch = char::from_u32(cp).unwrap_or('\u{fffd}');
                            out.extend_from_slice(ch.to_string().as_bytes());
                        }
                        other => out.push(other),
                    }
                }
                other => out.push(other),
            }
        }
        String::from_utf8(out).expect("JSON strings are UTF-8")
    }
}
