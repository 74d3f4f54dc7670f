//! The adapter's settings: an `.fmu` path or a TOML settings file, named by an
//! environment variable.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Which FMI interface to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interface {
    /// Co-simulation: the FMU integrates itself (`doStep`).
    CoSimulation,
    /// Model exchange: the adapter integrates the FMU's derivatives.
    ModelExchange,
}

/// A start value from `[start]`.
#[derive(Clone, Debug, PartialEq)]
pub enum Start {
    /// One number.
    Scalar(f64),
    /// An array, row-major.
    Array(Vec<f64>),
}

/// The settings of one role.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The FMU file.
    pub fmu: PathBuf,
    /// The interface asked for, if any.
    pub interface: Option<Interface>,
    /// The plant's sample period, s.
    pub step_s: Option<f64>,
    /// FMU variables behind EMBOCON's `u`, in order.
    pub inputs: Option<Vec<String>>,
    /// Behind `y`.
    pub outputs: Option<Vec<String>>,
    /// Behind `p`.
    pub parameters: Option<Vec<String>>,
    /// Behind the true states.
    pub states: Option<Vec<String>>,
    /// Values set before initialization, in the file's order.
    pub start: Vec<(String, Start)>,
    /// Relative tolerance of the model-exchange integrator.
    pub rtol: f64,
    /// Absolute tolerance of the model-exchange integrator.
    pub atol: f64,
    /// Where the variable lists (`inputs`, `outputs`, `parameters`, `states`) are, as
    /// `path:line`, for errors about their entries; empty for an `.fmu` alone.
    pub at: BTreeMap<&'static str, String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    fmu: PathBuf,
    interface: Option<String>,
    step_s: Option<f64>,
    inputs: Option<Vec<String>>,
    outputs: Option<Vec<String>>,
    parameters: Option<Vec<String>>,
    states: Option<Vec<String>>,
    start: Option<toml::Table>,
    rtol: Option<f64>,
    atol: Option<f64>,
}

/// Default relative tolerance of the integrator.
pub const RTOL: f64 = 1e-8;
/// Default absolute tolerance of the integrator.
pub const ATOL: f64 = 1e-10;

impl Settings {
    /// Only an FMU, every key at its default.
    pub fn of_fmu(fmu: &Path) -> Settings {
        Settings {
            fmu: fmu.to_path_buf(),
            interface: None,
            step_s: None,
            inputs: None,
            outputs: None,
            parameters: None,
            states: None,
            start: Vec::new(),
            rtol: RTOL,
            atol: ATOL,
            at: BTreeMap::new(),
        }
    }

    /// Where `key` is, for an error: `path:line: key` (or just `key`).
    pub fn where_is(&self, key: &str) -> String {
        match self.at.get(key) {
            Some(at) => format!("{at}: {key}"),
            None => key.to_string(),
        }
    }

    /// Reads what the environment variable `var` names: an `.fmu`, or a settings file.
    /// The error is one line naming the variable or the file.
    pub fn from_env(var: &str) -> Result<Settings, String> {
        let value = std::env::var_os(var)
            .filter(|v| !v.is_empty())
            .ok_or_else(|| format!("{var} is not set: it names the .fmu or a settings file"))?;
        let path = PathBuf::from(value);
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("fmu"))
        {
            return Ok(Settings::of_fmu(&path));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| {
            format!(
                "{}: cannot read the file named by {var}: {e}",
                path.display()
            )
        })?;
        Settings::parse(&text, &path)
    }

    /// Parses a settings file's text; `path` names it in errors and anchors `fmu`.
    pub fn parse(text: &str, path: &Path) -> Result<Settings, String> {
        let at = |span: Option<std::ops::Range<usize>>| match span {
            Some(r) => format!(
                "{}:{}",
                path.display(),
                text[..r.start.min(text.len())].matches('\n').count() + 1
            ),
            None => path.display().to_string(),
        };
        let f: File = toml::from_str(text).map_err(|e| {
            format!(
                "{}: {}",
                at(e.span()),
                e.message().split_whitespace().collect::<Vec<_>>().join(" ")
            )
        })?;
        let line_of = |key: &str| {
            text.lines()
                .position(|l| l.trim_start().starts_with(key))
                .map(|i| format!("{}:{}", path.display(), i + 1))
                .unwrap_or_else(|| path.display().to_string())
        };
        let interface = match f.interface.as_deref() {
            None => None,
            Some("co-simulation") => Some(Interface::CoSimulation),
            Some("model-exchange") => Some(Interface::ModelExchange),
            Some(other) => {
                return Err(format!(
                    "{}: interface = {other:?}: expected \"co-simulation\" or \"model-exchange\"",
                    line_of("interface")
                ))
            }
        };
        if let Some(h) = f.step_s {
            if !(h > 0.0 && h.is_finite()) {
                return Err(format!("{}: step_s = {h}: must be > 0", line_of("step_s")));
            }
        }
        for (key, v) in [("rtol", f.rtol), ("atol", f.atol)] {
            if let Some(v) = v {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(format!("{}: {key} = {v}: must be > 0", line_of(key)));
                }
            }
        }
        let mut start = Vec::new();
        for (name, value) in f.start.unwrap_or_default() {
            let num = |v: &toml::Value| match v {
                toml::Value::Float(x) => Some(*x),
                toml::Value::Integer(i) => Some(*i as f64),
                toml::Value::Boolean(b) => Some(f64::from(u8::from(*b))),
                _ => None,
            };
            let bad = || {
                format!(
                    "{}: [start] {name}: expected a number or an array of numbers",
                    line_of(&name)
                )
            };
            let s = match &value {
                toml::Value::Array(a) => Start::Array(
                    a.iter()
                        .map(num)
                        .collect::<Option<Vec<_>>>()
                        .ok_or_else(bad)?,
                ),
                v => Start::Scalar(num(v).ok_or_else(bad)?),
            };
            start.push((name, s));
        }
        let mut at = BTreeMap::new();
        for (key, list) in [
            ("inputs", &f.inputs),
            ("outputs", &f.outputs),
            ("parameters", &f.parameters),
            ("states", &f.states),
        ] {
            let Some(list) = list else { continue };
            let here = line_of(key);
            for (j, name) in list.iter().enumerate() {
                if let Some(i) = list[..j].iter().position(|n| n == name) {
                    return Err(format!(
                        "{here}: {key}: {name} is named twice (entries {} and {})",
                        i + 1,
                        j + 1
                    ));
                }
            }
            at.insert(key, here);
        }
        let base = path.parent().unwrap_or(Path::new("."));
        Ok(Settings {
            fmu: base.join(&f.fmu),
            interface,
            step_s: f.step_s,
            inputs: f.inputs,
            outputs: f.outputs,
            parameters: f.parameters,
            states: f.states,
            start,
            rtol: f.rtol.unwrap_or(RTOL),
            atol: f.atol.unwrap_or(ATOL),
            at,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_file_parses_and_fmu_is_relative_to_it() {
        let text = "fmu = \"Plant.fmu\"\ninterface = \"model-exchange\"\nstep_s = 0.01\n\
                    inputs = [\"u\"]\noutputs = [\"y\"]\nparameters = []\nstates = [\"x\"]\n\
                    rtol = 1e-6\n[start]\nA = [0.0, 1, 0.0, 0.0]\nk = 2\n";
        let s = Settings::parse(text, Path::new("/cfg/plant.toml")).unwrap();
        assert_eq!(s.fmu, Path::new("/cfg/Plant.fmu"));
        assert_eq!(s.interface, Some(Interface::ModelExchange));
        assert_eq!(s.step_s, Some(0.01));
        assert_eq!(s.parameters, Some(vec![]));
        assert_eq!(s.rtol, 1e-6);
        assert_eq!(s.atol, ATOL);
        assert_eq!(
            s.start,
            vec![
                ("A".into(), Start::Array(vec![0.0, 1.0, 0.0, 0.0])),
                ("k".into(), Start::Scalar(2.0))
            ]
        );
    }

    #[test]
    fn errors_are_one_line_with_file_and_line() {
        let cases = [
            (
                "fmu = \"a.fmu\"\nstepp = 1\n",
                "p.toml:2: unknown field `stepp`",
            ),
            (
                "fmu = \"a.fmu\"\ninterface = \"cs\"\n",
                "p.toml:2: interface = \"cs\"",
            ),
            (
                "fmu = \"a.fmu\"\nstep_s = -1\n",
                "p.toml:2: step_s = -1: must be > 0",
            ),
            (
                "fmu = \"a.fmu\"\n[start]\nk = \"x\"\n",
                "p.toml:3: [start] k: expected a number",
            ),
            (
                "interface = \"co-simulation\"\n",
                "p.toml:1: missing field `fmu`",
            ),
            (
                "fmu = \"a.fmu\"\ninputs = []\nparameters = [\"mass\", \"k\", \"mass\"]\n",
                "p.toml:3: parameters: mass is named twice (entries 1 and 3)",
            ),
        ];
        for (text, want) in cases {
            let e = Settings::parse(text, Path::new("p.toml")).unwrap_err();
            assert!(e.starts_with(want), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
