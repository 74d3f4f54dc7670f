//! Errors: one line naming the file, the line and the key; the mapping of a byte span to
//! its line, and of a TOML parse error to its line and key.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use toml::Spanned;

use super::params::NamedValue;

/// A config error: one line naming the file, the line and the key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

pub(super) struct Ctx<'a> {
    pub(super) path: &'a Path,
    pub(super) text: &'a str,
}

impl Ctx<'_> {
    pub(super) fn line(&self, span: Range<usize>) -> usize {
        self.text[..span.start.min(self.text.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
            + 1
    }

    pub(super) fn err<T>(
        &self,
        span: Range<usize>,
        key: &str,
        msg: impl std::fmt::Display,
    ) -> Result<T, ConfigError> {
        Err(ConfigError(format!(
            "{}:{}: {key}: {msg}",
            self.path.display(),
            self.line(span)
        )))
    }

    pub(super) fn enum_value<T: Copy>(
        &self,
        v: &Option<Spanned<String>>,
        key: &str,
        choices: &[(&str, T)],
        default: T,
    ) -> Result<T, ConfigError> {
        let Some(v) = v else { return Ok(default) };
        match choices.iter().find(|(n, _)| *n == v.get_ref().as_str()) {
            Some((_, t)) => Ok(*t),
            None => self.err(
                v.span(),
                key,
                format!(
                    "'{}' is not one of {}",
                    v.get_ref(),
                    choices
                        .iter()
                        .map(|(n, _)| format!("\"{n}\""))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ),
        }
    }

    pub(super) fn non_negative(&self, v: &Spanned<i64>, key: &str) -> Result<u64, ConfigError> {
        if *v.get_ref() < 0 {
            self.err(
                v.span(),
                key,
                format!("must not be negative, got {}", v.get_ref()),
            )
        } else {
            Ok(*v.get_ref() as u64)
        }
    }

    pub(super) fn free(&self, names: &[Spanned<String>]) -> Vec<NamedValue> {
        names
            .iter()
            .map(|s| NamedValue {
                key: s.get_ref().clone(),
                value: 1.0,
                line: self.line(s.span()),
            })
            .collect()
    }

    pub(super) fn named(&self, m: &BTreeMap<String, Spanned<f64>>) -> Vec<NamedValue> {
        m.iter()
            .map(|(k, v)| NamedValue {
                key: k.clone(),
                value: *v.get_ref(),
                line: self.line(v.span()),
            })
            .collect()
    }
}

/// Text from the user for a message, in single quotes: control characters (a CR, a tab, a
/// NUL) escaped, so that the message stays one line of printable text; at most 60
/// characters, then `...`.
pub fn quoted(s: &str) -> String {
    let mut q: String = s
        .chars()
        .take(60)
        .collect::<String>()
        .escape_debug()
        .collect();
    if s.chars().count() > 60 {
        q.push_str("...");
    }
    format!("'{q}'")
}

/// `s` with its control characters escaped (`\r`, `\t`, `\u{0}`): printable, one line.
pub fn printable(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().collect()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// One line for a TOML parse error: `file:line: key 'k': message`. The key is named only
/// when the error's line is a `key = value` line (never a comment or a blank line), and a
/// missing field, which belongs to no line, names none.
pub(super) fn parse_error(path: &Path, text: &str, e: &toml::de::Error) -> ConfigError {
    let msg = printable(&e.message().replace('\n', " "));
    match e.span() {
        Some(_) if msg.starts_with("missing field") => {
            ConfigError(format!("{}: {msg}", path.display()))
        }
        Some(span) => {
            let line_no = text[..span.start.min(text.len())]
                .bytes()
                .filter(|&b| b == b'\n')
                .count()
                + 1;
            let line = text.lines().nth(line_no - 1).unwrap_or("").trim_start();
            let key = (!line.starts_with('#'))
                .then(|| {
                    if line.starts_with('[') {
                        Some(line)
                    } else {
                        line.split_once('=').map(|(k, _)| k)
                    }
                })
                .flatten()
                .map(|k| k.trim().trim_matches(|c| c == '[' || c == ']').trim())
                .filter(|k| !k.is_empty())
                .map(printable);
            match key {
                Some(k) if msg.contains("unknown field") => ConfigError(format!(
                    "{}:{line_no}: unknown key '{k}': {msg}",
                    path.display()
                )),
                Some(k) => ConfigError(format!("{}:{line_no}: key '{k}': {msg}", path.display())),
                None => ConfigError(format!("{}:{line_no}: {msg}", path.display())),
            }
        }
        None => ConfigError(format!("{}: {msg}", path.display())),
    }
}
