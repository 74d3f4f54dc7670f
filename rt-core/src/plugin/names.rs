//! Names of states, inputs, outputs and parameters: the raw name calls and what setup keeps.

use std::ffi::c_int;

use super::tables::NameFn;
use super::Handle;

/// Which name function to call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameKind {
    /// Model parameters, default `p_<i>`.
    Parameter,
    /// States, default `x_<i>`.
    State,
    /// Inputs, default `u_<i>`.
    Input,
    /// Outputs, default `y_<i>`.
    Output,
    /// Intrinsic optimizer parameters, default `opt_p_<i>`.
    OptimizerParameter,
    /// Intrinsic observer parameters, default `obs_p_<i>`.
    ObserverParameter,
}

impl NameKind {
    /// The kind's name in `report.json`: `state`, `output`, `input`, `parameter`,
    /// `optimizer_parameter`, `observer_parameter`.
    pub fn key(self) -> &'static str {
        match self {
            NameKind::Parameter => "parameter",
            NameKind::State => "state",
            NameKind::Input => "input",
            NameKind::Output => "output",
            NameKind::OptimizerParameter => "optimizer_parameter",
            NameKind::ObserverParameter => "observer_parameter",
        }
    }

    /// GEMS's default name for element `idx`.
    pub fn default_name(self, idx: usize) -> String {
        let prefix = match self {
            NameKind::Parameter => "p",
            NameKind::State => "x",
            NameKind::Input => "u",
            NameKind::Output => "y",
            NameKind::OptimizerParameter => "opt_p",
            NameKind::ObserverParameter => "obs_p",
        };
        format!("{prefix}_{idx}")
    }
}

/// The result of one raw name call, for the connection test's name-semantics checks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawName {
    /// The return code.
    pub rc: c_int,
    /// The bytes written before the first NUL (all `maxlen` bytes if none was written).
    pub text: Vec<u8>,
    /// Whether a NUL was found within `maxlen` bytes.
    pub terminated: bool,
    /// The value written to `*reqlen`, or `None` if it was left untouched.
    pub reqlen: Option<usize>,
    /// Whether bytes past `maxlen` in the caller's buffer were changed (a buffer overrun).
    pub overran: bool,
}

const REQLEN_SENTINEL: usize = usize::MAX - 7;
const GUARD: usize = 64;
const GUARD_BYTE: u8 = 0xA5;

/// Calls a name function with a `maxlen`-byte buffer followed by a guard zone.
fn raw_name(f: NameFn, handle: Handle, idx: usize, maxlen: usize) -> RawName {
    let mut buf = vec![GUARD_BYTE; maxlen + GUARD];
    let mut reqlen = REQLEN_SENTINEL;
    let idx = c_int::try_from(idx).unwrap_or(c_int::MAX);
    // SAFETY: `buf` holds maxlen + GUARD writable bytes and `reqlen` is a valid usize; the
    // plugin is told maxlen, so a conforming plugin writes at most maxlen bytes.
    let rc = unsafe { f(handle, idx, buf.as_mut_ptr().cast(), maxlen, &mut reqlen) };
    let overran = buf[maxlen..].iter().any(|&b| b != GUARD_BYTE);
    let body = &buf[..maxlen];
    let (text, terminated) = match body.iter().position(|&b| b == 0) {
        Some(n) => (body[..n].to_vec(), true),
        None => (body.to_vec(), false),
    };
    RawName {
        rc,
        text,
        terminated,
        reqlen: (reqlen != REQLEN_SENTINEL).then_some(reqlen),
        overran,
    }
}

/// Reads one name as the plugin wrote it: the bytes before the NUL, or `None` when the call is
/// missing, fails or writes past `maxlen`. Retries once with a larger buffer when `reqlen`
/// says the name was truncated. The bytes are raw: setup sanitizes them
/// ([`super::sanitize_name`]).
pub(super) fn read_name(f: Option<NameFn>, handle: Handle, idx: usize) -> Option<Vec<u8>> {
    let f = f?;
    let mut maxlen = 256;
    for _ in 0..2 {
        let r = raw_name(f, handle, idx, maxlen);
        if r.rc != 0 || r.overran {
            return None;
        }
        match r.reqlen {
            Some(n) if n > maxlen && n <= 1 << 16 => maxlen = n,
            _ => return Some(r.text),
        }
    }
    None
}

/// An opaque reference to a resolved name function, handed out for the connection test.
#[derive(Debug, Clone, Copy)]
pub struct NameFnRef(pub(super) NameFn);

/// Calls a raw name function pointer, for the connection test.
impl NameFnRef {
    /// Calls the function with `maxlen` and a guard zone behind the buffer.
    pub fn call(self, handle: Handle, idx: usize, maxlen: usize) -> RawName {
        raw_name(self.0, handle, idx, maxlen)
    }
}

/// A name that setup had to change to make it safe for every file: the plugin's bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChangedName {
    /// What it names.
    pub kind: NameKind,
    /// The element.
    pub index: usize,
    /// The bytes the plugin wrote (before the NUL).
    pub raw: Vec<u8>,
}

/// The names of all columns, read once at setup and sanitized there: the name every file,
/// run-file key, KPI and plot uses.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Names {
    /// State names.
    pub states: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Model parameter names.
    pub parameters: Vec<String>,
    /// Optimizer parameter names.
    pub optimizer_parameters: Vec<String>,
    /// Observer parameter names.
    pub observer_parameters: Vec<String>,
    /// The names that were changed, with the plugin's bytes.
    pub changed: Vec<ChangedName>,
}

impl Names {
    /// The names of `kind`.
    pub fn of(&self, kind: NameKind) -> &[String] {
        match kind {
            NameKind::State => &self.states,
            NameKind::Output => &self.outputs,
            NameKind::Input => &self.inputs,
            NameKind::Parameter => &self.parameters,
            NameKind::OptimizerParameter => &self.optimizer_parameters,
            NameKind::ObserverParameter => &self.observer_parameters,
        }
    }
}

/// A plugin's name made safe for every file it goes to, once, at setup: invalid UTF-8 is
/// replaced (U+FFFD), surrounding whitespace trimmed, and control characters (tab, newline,
/// CR, the other C0 and C1 codes, and the Unicode line and paragraph separators) become `_`.
/// `"` and `,` stay: CSV writers quote them. An empty result is `None` (the caller falls back
/// to GEMS's default name).
pub fn sanitize_name(raw: &[u8]) -> Option<String> {
    let text = String::from_utf8_lossy(raw);
    let clean: String = text
        .trim()
        .chars()
        .map(|c| {
            if c.is_control() || c == '\u{2028}' || c == '\u{2029}' {
                '_'
            } else {
                c
            }
        })
        .collect();
    (!clean.is_empty()).then_some(clean)
}

/// The name of element `index` of `kind` from the plugin's `raw` bytes, sanitized; GEMS's
/// default when they are absent or empty.
pub fn name_or_default(kind: NameKind, index: usize, raw: Option<&[u8]>) -> String {
    raw.and_then(sanitize_name)
        .unwrap_or_else(|| kind.default_name(index))
}
