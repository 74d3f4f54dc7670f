//! What a client sends, checked before anything acts on it: start requests, parameter
//! changes, live column lists, bundle manifests and the run file of a bundle.
//!
//! Every function takes bytes or text and returns either plain values or a one-line error
//! (the answer's 400 or 422 text); none of them panics on any input (the fuzz target
//! `fuzz_targets/serve_requests.rs` calls them).

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;

/// The groups of parameters that `POST /runs/{id}/parameters` takes, as `[[events]]` names
/// them.
pub const PARAMETER_GROUPS: [&str; 4] = [
    "optimizer.parameters",
    "observer.parameters",
    "optimizer.model.parameters",
    "observer.model.parameters",
];

/// Most parameters one request may change.
pub const MAX_CHANGES: usize = 64;

/// `POST /runs`: a run file under the root or an uploaded bundle, and optional overrides.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartRequest {
    /// A run file, relative to the root.
    pub run_file: Option<String>,
    /// The id of a bundle under `ROOT/bundles/`.
    pub bundle: Option<String>,
    /// Override `cycle.steps`.
    pub steps: Option<u64>,
    /// Override `cycle.period_us`.
    pub period_us: Option<u64>,
}

/// Parses a `POST /runs` body: exactly one of `run_file` and `bundle`; the run file's path
/// passes [`crate::paths::check_relative`], the bundle id [`crate::paths::check_name`].
pub fn start_request(body: &[u8]) -> Result<StartRequest, String> {
    let r: StartRequest = serde_json::from_slice(body).map_err(|e| format!("request body: {e}"))?;
    match (&r.run_file, &r.bundle) {
        (Some(f), None) => {
            crate::paths::check_relative(f).map_err(|e| format!("run_file: {e}"))?;
        }
        (None, Some(b)) => crate::paths::check_name("bundle", b)?,
        _ => return Err("request body: give one of \"run_file\" and \"bundle\"".to_string()),
    }
    if r.steps == Some(0) {
        return Err("steps: must be at least 1".to_string());
    }
    Ok(r)
}

/// Parses a `POST /runs/{id}/parameters` body, `{"optimizer.parameters": {"q_cart_pos":
/// 200.0}, ...}`, into full names (`optimizer.parameters.q_cart_pos`) and values. Refuses an
/// unknown group, a name that is not `A-Z a-z 0-9 _` (1 to 64), a value that is not a finite
/// number, no change at all, or more than [`MAX_CHANGES`].
pub fn parameter_changes(body: &[u8]) -> Result<BTreeMap<String, f64>, String> {
    let v: serde_json::Value =
        serde_json::from_slice(body).map_err(|e| format!("request body: {e}"))?;
    let serde_json::Value::Object(groups) = v else {
        return Err("request body: expected an object of groups, like {\"optimizer.parameters\": {\"q_cart_pos\": 200.0}}".to_string());
    };
    let mut out = BTreeMap::new();
    for (group, names) in &groups {
        if !PARAMETER_GROUPS.contains(&group.as_str()) {
            return Err(format!(
                "unknown field {:?}: expected one of {}",
                short(group),
                PARAMETER_GROUPS.join(", ")
            ));
        }
        let serde_json::Value::Object(names) = names else {
            return Err(format!("{group}: expected an object of name: number"));
        };
        for (name, value) in names {
            let ok = !name.is_empty()
                && name.len() <= 64
                && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_');
            if !ok {
                return Err(format!(
                    "{group}.{}: a parameter name is 1 to 64 of A-Z a-z 0-9 _",
                    short(name)
                ));
            }
            let x = value
                .as_f64()
                .ok_or_else(|| format!("{group}.{name}: expected a number, got {}", kind(value)))?;
            if !x.is_finite() {
                return Err(format!("{group}.{name}: {x} is not a finite number"));
            }
            out.insert(format!("{group}.{name}"), x);
        }
    }
    if out.is_empty() {
        return Err("request body: no parameter to change".to_string());
    }
    if out.len() > MAX_CHANGES {
        return Err(format!(
            "request body: {} changes, at most {MAX_CHANGES}",
            out.len()
        ));
    }
    Ok(out)
}

/// Parses the `columns` query of `/live`: comma-separated `trace.csv` column names
/// (`x.cart_pos,u.u_cart`), at most 64; empty means the run's default (every `x.`, `y.`
/// and `u.` column).
pub fn columns(query: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    for c in query.split(',').filter(|c| !c.is_empty()) {
        let ok = c.len() <= 128
            && c.bytes().all(|b| {
                b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-' | b'[' | b']')
            });
        if !ok {
            return Err(format!(
                "columns: {:?} is not a trace.csv column name",
                short(c)
            ));
        }
        out.push(c.to_string());
    }
    if out.len() > 64 {
        return Err(format!("columns: {} columns, at most 64", out.len()));
    }
    Ok(out)
}

/// A bundle's `bundle.json`: which of its files is the run file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The run file, relative to the bundle.
    pub run_file: String,
}

/// Parses `bundle.json`; its run file's path passes [`crate::paths::check_relative`].
pub fn bundle_manifest(bytes: &[u8]) -> Result<Manifest, String> {
    let m: Manifest = serde_json::from_slice(bytes).map_err(|e| format!("bundle.json: {e}"))?;
    crate::paths::check_relative(&m.run_file).map_err(|e| format!("bundle.json: run_file: {e}"))?;
    if !m.run_file.ends_with(".toml") {
        return Err(format!(
            "bundle.json: run_file {:?}: not a .toml file",
            short(&m.run_file)
        ));
    }
    Ok(m)
}

/// The libraries a bundle's run file names (`[plugins]`), relative to the run file's
/// folder. Each must be a relative path of plain names: a bundle carries its libraries, so
/// none may lie outside it. An `[env]` value must not be an absolute path either.
pub fn bundle_run_file(text: &str) -> Result<Vec<PathBuf>, String> {
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        format!(
            "run file: {}",
            e.message().lines().next().unwrap_or("not TOML")
        )
    })?;
    let mut libs = Vec::new();
    if let Some(plugins) = table.get("plugins") {
        let plugins = plugins
            .as_table()
            .ok_or_else(|| "run file: [plugins] is not a table".to_string())?;
        for (role, path) in plugins {
            let path = path
                .as_str()
                .ok_or_else(|| format!("run file: plugins.{role}: not a string"))?;
            let p = crate::paths::check_relative(path).map_err(|e| {
                format!("run file: plugins.{role}: {e}: a bundle's libraries lie inside it")
            })?;
            libs.push(p);
        }
    }
    if let Some(env) = table.get("env").and_then(|e| e.as_table()) {
        for (k, v) in env {
            if let Some(s) = v.as_str() {
                if s.starts_with('/') {
                    return Err(format!(
                        "run file: env.{k}: {:?} is an absolute path: a bundle's files lie inside it",
                        short(s)
                    ));
                }
            }
        }
    }
    Ok(libs)
}

fn short(s: &str) -> String {
    let t: String = s.chars().filter(|c| !c.is_control()).take(80).collect();
    if t.len() < s.len() {
        format!("{t}...")
    } else {
        t
    }
}

fn kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_bodies() {
        let ok = parameter_changes(br#"{"optimizer.parameters": {"q_cart_pos": 200}}"#).unwrap();
        assert_eq!(ok.get("optimizer.parameters.q_cart_pos"), Some(&200.0));
        for (bad, says) in [
            (
                &br#"{"optimizer.parameters": {"q_cart_pos": "2"}}"#[..],
                "expected a number, got a string",
            ),
            (
                br#"{"plant.parameters": {"a": 1}}"#,
                "unknown field \"plant.parameters\"",
            ),
            (
                br#"{"optimizer.parameters": {"a b": 1}}"#,
                "a parameter name",
            ),
            (br#"{"optimizer.parameters": {"a": 1e999}}"#, "request body"),
            (br#"{}"#, "no parameter"),
            (br#"[1]"#, "expected an object"),
            (
                br#"{"optimizer.parameters": 3}"#,
                "expected an object of name",
            ),
            (b"\xff", "request body"),
        ] {
            let e = parameter_changes(bad).unwrap_err();
            assert!(e.contains(says), "{e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn start_bodies() {
        let r = start_request(br#"{"run_file": "config/crane.toml", "steps": 5}"#).unwrap();
        assert_eq!(r.steps, Some(5));
        for (bad, says) in [
            (
                &br#"{"run_file": "a.toml", "bundle": "b"}"#[..],
                "give one of",
            ),
            (br#"{"run_file": "../a.toml"}"#, "`..`"),
            (br#"{"run_file": "/etc/passwd"}"#, "absolute"),
            (
                br#"{"run_file": "a.toml", "extra": 1}"#,
                "unknown field `extra`",
            ),
            (br#"{"run_file": 3}"#, "invalid type"),
            (br#"{"bundle": "../x"}"#, "bundle"),
            (br#"{"run_file": "a.toml", "steps": -1}"#, "invalid value"),
        ] {
            let e = start_request(bad).unwrap_err();
            assert!(e.contains(says), "{e}");
        }
    }

    #[test]
    fn bundle_files() {
        assert_eq!(
            bundle_manifest(br#"{"run_file": "crane.toml"}"#)
                .unwrap()
                .run_file,
            "crane.toml"
        );
        assert!(bundle_manifest(br#"{"run_file": "../crane.toml"}"#).is_err());
        assert!(bundle_manifest(br#"{"run_file": "a.toml", "x": 1}"#).is_err());
        let libs = bundle_run_file("[plugins]\nmodel = \"lib/libm.so\"\n").unwrap();
        assert_eq!(libs, vec![PathBuf::from("lib/libm.so")]);
        let e = bundle_run_file("[plugins]\nmodel = \"/usr/lib/libm.so\"\n").unwrap_err();
        assert!(e.contains("plugins.model"), "{e}");
        assert!(bundle_run_file("[plugins]\nmodel = \"../libm.so\"\n").is_err());
        assert!(bundle_run_file("[env]\nX = \"/etc/x\"\n").is_err());
    }
}
