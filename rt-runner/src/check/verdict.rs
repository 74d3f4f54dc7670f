//! Verdicts, and the guarded buffers whose guard zones and values they judge.

use std::ffi::c_int;
use std::fmt::Write as _;

use rt_core::guard::{self, Arg, Guarded};
use rt_core::plugin::CallError;
use rt_core::supervisor::MAX_COUNT;

use super::model::state_type_verdict;

/// A test verdict.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Verdict {
    Pass(String),
    Fail(String),
    Skip(String),
}

use Verdict::{Fail, Pass, Skip};

pub(super) fn pass() -> Verdict {
    Pass(String::new())
}

pub(super) fn code(rc: c_int) -> Verdict {
    Fail(format!("code {rc}"))
}

/// Counts as reported by a library; `None` when the function is absent or its value unusable.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Counts {
    pub(super) np: Option<usize>,
    pub(super) nx: Option<usize>,
    pub(super) nu: Option<usize>,
    pub(super) ny: Option<usize>,
    /// Intrinsic optimizer or observer parameters.
    pub(super) own: Option<usize>,
}

/// The counts `need` names, or why they are not available.
pub(super) fn need(need: &[(Option<usize>, &str)]) -> Result<Vec<usize>, String> {
    need.iter()
        .map(|(n, sym)| n.ok_or_else(|| format!("no usable count from {sym}")))
        .collect()
}

/// Checks a count and records it.
pub(super) fn count_verdict(n: usize, what: &str, slot: &mut Option<usize>) -> Verdict {
    if n > MAX_COUNT {
        Fail(format!("{what} = {n}, more than the limit of {MAX_COUNT}"))
    } else {
        *slot = Some(n);
        Pass(format!("{what} = {n}"))
    }
}

/// An output vector of `n` zeros with its guard zone (zero-length ones too: a valid pointer).
pub(super) struct Out(Guarded);

impl Out {
    pub(super) fn new(n: usize) -> Self {
        Out(Guarded::zeros(n))
    }

    /// The vector to hand to the plugin.
    pub(super) fn all(&mut self) -> &mut Guarded {
        &mut self.0
    }

    pub(super) fn values(&self) -> &[f64] {
        &self.0
    }

    /// What the plugin wrote past the end, as a sentence.
    pub(super) fn overrun(&self, arg: Arg) -> Option<String> {
        guard::check(arg, &self.0).err().map(|v| v.to_string())
    }

    /// `None` if fine, else what is wrong with the vector `arg`: a write past its end, or a
    /// NaN or an infinity in it.
    pub(super) fn problem(&self, arg: Arg) -> Option<String> {
        self.overrun(arg).or_else(|| {
            self.values()
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| format!("{}[{i}] = {}", arg.name, self.0[i]))
        })
    }
}

/// A const input vector with its guard zone and the values it was given, to see whether the
/// plugin wrote to it.
pub(super) struct In {
    pub(super) v: Guarded,
    given: Vec<f64>,
}

impl In {
    pub(super) fn new(values: &[f64]) -> Self {
        In {
            v: Guarded::from_slice(values),
            given: values.to_vec(),
        }
    }

    /// `None` if untouched, else what the plugin wrote.
    pub(super) fn problem(&self, arg: Arg) -> Option<String> {
        if let Err(v) = guard::check(arg, &self.v) {
            return Some(v.to_string());
        }
        let mut shadow = guard::InputShadow::new(self.given.len());
        shadow.save(&[&self.given]);
        shadow
            .compare(&[arg], &[&self.v])
            .err()
            .map(|v| v.to_string())
    }
}

/// The first problem of the const inputs `ins`.
fn inputs_problem(ins: &[(Arg, &In)]) -> Option<String> {
    ins.iter().find_map(|(arg, i)| i.problem(*arg))
}

/// The verdict of a call that reads `ins`, returns a code and fills `outs`: writes past an
/// end or into a const input first (memory the plugin must not touch), then the code, then
/// NaN/Inf. Passes with the values.
pub(super) fn output_verdict(rc: c_int, ins: &[(Arg, &In)], outs: &[(Arg, &Out)]) -> Verdict {
    if let Some(p) = outs
        .iter()
        .find_map(|(arg, o)| o.overrun(*arg))
        .or_else(|| inputs_problem(ins))
    {
        return Fail(p);
    }
    if rc != 0 {
        return code(rc);
    }
    for (arg, o) in outs {
        if let Some(p) = o.problem(*arg) {
            return Fail(p);
        }
    }
    let shown: Vec<String> = outs
        .iter()
        .filter(|(_, o)| !o.values().is_empty())
        .map(|(arg, o)| format!("{} = {}", arg.name, fmt_values(o.values())))
        .collect();
    Pass(shown.join(", "))
}

/// The verdict of a setter that reads `ins` only.
pub(super) fn setter_verdict(r: Result<c_int, CallError>, ins: &[(Arg, &In)]) -> Verdict {
    if let Some(p) = inputs_problem(ins) {
        return Fail(p);
    }
    match r {
        Ok(0) => pass(),
        Ok(rc) => code(rc),
        Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
    }
}

/// The verdict of a state-type call: its guard zone, its code, its values.
pub(super) fn state_type_call(r: Result<c_int, CallError>, t: &Guarded<c_int>) -> Verdict {
    if let Err(v) = guard::check(Arg::new("is_algebraic", "nx"), t) {
        return Fail(v.to_string());
    }
    match r {
        Ok(0) => state_type_verdict(t),
        Ok(rc) => code(rc),
        Err(CallError::Unsupported(s)) => Skip(format!("{s} is absent")),
    }
}

/// `[1.0, -0.5]`, at most four values.
pub(super) fn fmt_values(v: &[f64]) -> String {
    let mut s = String::from("[");
    for (i, x) in v.iter().take(4).enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        let _ = write!(s, "{x:?}");
    }
    if v.len() > 4 {
        let _ = write!(s, ", ... ({} values)", v.len());
    }
    s.push(']');
    s
}
