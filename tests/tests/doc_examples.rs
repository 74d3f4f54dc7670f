//! The examples of `README.md` and of the book (`docs/src/**/*.md`) cannot rot:
//!
//! - A ```` ```console ```` block holds commands, each a line `$ rt-runner ARGS`, each
//!   followed by the output it must print. The test runs every command with the built
//!   binary, from the repository's root, and compares what it printed (its stdout, then its
//!   stderr, as a terminal shows a command that writes one and then the other) line by
//!   line: `[..]` in an expected line stands for any text within the line (measured
//!   figures, times, paths), and a line `...` for any number of lines. A line `? N`
//!   right after the command is the exit status it must end with (default 0). Commands
//!   write their run folders under `target/doc-examples/`, which the test empties before
//!   and removes after. A failure names the file and the line of the command, and shows
//!   the expected and the actual output.
//! - Every `$ rt-runner` line of the documentation is in such a block.
//! - A TOML example is a part of a run file, a campaign file or a plugin's settings file,
//!   marked ```` ```toml,fragment ```` (the complete files are the ones in `config/`, which
//!   the other tests run): it must be valid TOML. A bare ```` ```toml ```` block is an
//!   error, so that no example escapes the check unmarked.

mod common;
mod docs_md;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use docs_md::{markdown_files, read_doc, repo_root};

/// The folder the examples write into, relative to the repository's root.
const OUT: &str = "target/doc-examples";

/// One command of a console block.
#[derive(Debug)]
struct Example {
    file: PathBuf,
    line: usize,
    args: Vec<String>,
    status: i32,
    expected: Vec<String>,
}

/// The commands of every console block, in file order; other `$ ` lines are errors.
fn examples() -> (Vec<Example>, Vec<String>) {
    let mut out = Vec::new();
    let mut problems = Vec::new();
    for rel in markdown_files() {
        let doc = read_doc(&rel);
        for (n, line) in &doc.prose {
            if line.trim_start().starts_with("$ rt-runner") {
                problems.push(format!(
                    "{}:{n}: a `$ rt-runner` line outside a console block",
                    rel.display()
                ));
            }
        }
        for b in &doc.blocks {
            if b.info != "console" {
                if let Some((n, _)) = b
                    .lines
                    .iter()
                    .find(|(_, l)| l.trim_start().starts_with("$ rt-runner"))
                {
                    problems.push(format!(
                        "{}:{n}: a `$ rt-runner` line in a ```{} block, not ```console",
                        rel.display(),
                        b.info
                    ));
                }
                continue;
            }
            let mut current: Option<Example> = None;
            for (n, l) in &b.lines {
                if let Some(cmd) = l.strip_prefix("$ ") {
                    out.extend(current.take());
                    let mut words = cmd.split_whitespace().map(str::to_string);
                    if words.next().as_deref() != Some("rt-runner") || cmd.contains(['"', '\'']) {
                        problems.push(format!(
                            "{}:{n}: a console command must be `$ rt-runner ARGS` without quotes: {l:?}",
                            rel.display()
                        ));
                        continue;
                    }
                    current = Some(Example {
                        file: rel.clone(),
                        line: *n,
                        args: words.collect(),
                        status: 0,
                        expected: Vec::new(),
                    });
                } else if let Some(ex) = current.as_mut() {
                    match l.strip_prefix("? ").map(str::parse) {
                        Some(Ok(s)) if ex.expected.is_empty() => ex.status = s,
                        _ => ex.expected.push(l.clone()),
                    }
                } else {
                    problems.push(format!(
                        "{}:{n}: a console block must start with a `$ rt-runner` line",
                        rel.display()
                    ));
                }
            }
            out.extend(current);
        }
    }
    (out, problems)
}

/// Whether `line` matches the expected line `pattern`, in which `[..]` is any text.
fn line_matches(pattern: &str, line: &str) -> bool {
    let parts: Vec<&str> = pattern.split("[..]").collect();
    if parts.len() == 1 {
        return pattern == line;
    }
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if !line.starts_with(first) || line.len() < first.len() + last.len() || !line.ends_with(last) {
        return false;
    }
    let mut rest = &line[first.len()..line.len() - last.len()];
    for part in &parts[1..parts.len() - 1] {
        match rest.find(part) {
            Some(i) => rest = &rest[i + part.len()..],
            None => return false,
        }
    }
    true
}

/// Whether the actual lines match the expected ones, a line `...` matching any number.
fn lines_match(expected: &[String], actual: &[&str]) -> bool {
    match expected.split_first() {
        None => actual.is_empty(),
        Some((e, rest)) if e == "..." => {
            (0..=actual.len()).any(|skip| lines_match(rest, &actual[skip..]))
        }
        Some((e, rest)) => actual
            .split_first()
            .is_some_and(|(a, more)| line_matches(e, a) && lines_match(rest, more)),
    }
}

/// Empties [`OUT`] when made and removes it when dropped, also when the test fails.
struct OutDir(PathBuf);

impl OutDir {
    fn new() -> Self {
        let p = repo_root().join(OUT);
        let _ = fs::remove_dir_all(&p);
        fs::create_dir_all(&p).unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()));
        OutDir(p)
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// Runs one example; `Err` holds the report of a mismatch.
fn run(bin: &Path, ex: &Example) -> Result<(), String> {
    let out = Command::new(bin)
        .args(&ex.args)
        .current_dir(repo_root())
        .env_remove("EMBOCON_FMU_TIMING")
        .output()
        .map_err(|e| {
            format!(
                "{}:{}: cannot run rt-runner: {e}",
                ex.file.display(),
                ex.line
            )
        })?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let actual: Vec<&str> = text.lines().collect();
    let status = out.status.code().unwrap_or(-1);
    if status == ex.status && lines_match(&ex.expected, &actual) {
        return Ok(());
    }
    Err(format!(
        "{}:{}: `rt-runner {}`: {}\n--- expected\n{}\n--- actual\n{}\n---",
        ex.file.display(),
        ex.line,
        ex.args.join(" "),
        if status == ex.status {
            "the output differs".to_string()
        } else {
            format!("exit status {status}, not {}", ex.status)
        },
        ex.expected.join("\n"),
        actual.join("\n"),
    ))
}

#[test]
fn every_console_example_prints_what_the_docs_show() {
    let (examples, mut problems) = examples();
    let bin = common::rt_runner();
    for lib in [
        "libcrane_model.so",
        "libcrane_mpc.so",
        "libcrane_ekf.so",
        "libcrane_sim.so",
    ] {
        let p = repo_root().join("target/release").join(lib);
        assert!(
            p.is_file(),
            "the examples run the crane's release plugins: build them first with \
             cargo build --release --workspace (looked for {})",
            p.display()
        );
    }
    let _out = OutDir::new();
    for ex in &examples {
        if let Err(e) = run(&bin, ex) {
            problems.push(e);
        }
    }
    assert!(
        problems.is_empty(),
        "{} of {} examples fail:\n{}",
        problems.len(),
        examples.len(),
        problems.join("\n")
    );
    assert!(
        examples.len() >= 5,
        "only {} examples found",
        examples.len()
    );
}

/// The TOML blocks of the docs (file, line, whether marked `toml,fragment`, text).
fn toml_blocks() -> Vec<(PathBuf, usize, bool, String)> {
    let mut out = Vec::new();
    for rel in markdown_files() {
        for b in read_doc(&rel).blocks {
            let fragment = match b.info.as_str() {
                "toml" => false,
                "toml,fragment" => true,
                _ => continue,
            };
            let text: Vec<&str> = b.lines.iter().map(|(_, l)| l.as_str()).collect();
            out.push((rel.clone(), b.line, fragment, text.join("\n")));
        }
    }
    out
}

#[test]
fn every_toml_example_is_valid_toml() {
    let mut problems = Vec::new();
    let blocks = toml_blocks();
    for (file, line, fragment, text) in &blocks {
        if !fragment {
            problems.push(format!(
                "{}:{line}: a ```toml block: mark it ```toml,fragment",
                file.display()
            ));
        }
        if let Err(e) = text.parse::<toml::Table>() {
            problems.push(format!("{}:{line}: not valid TOML: {e}", file.display()));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(
        blocks.len() >= 5,
        "only {} TOML examples found",
        blocks.len()
    );
}

#[test]
fn matching_rules() {
    assert!(line_matches(
        "cycles [..] (period [..] us)",
        "cycles 20 (period 20000.0 us)"
    ));
    assert!(!line_matches("cycles [..] (period", "cycles 20 (perio"));
    assert!(line_matches("[..]", ""));
    assert!(!line_matches("a[..]b[..]c", "acb"));
    let v = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    assert!(lines_match(&v(&["a", "...", "d"]), &["a", "b", "c", "d"]));
    assert!(lines_match(&v(&["...", "d"]), &["d"]));
    assert!(!lines_match(&v(&["a", "...", "d"]), &["a", "b"]));
    assert!(!lines_match(&v(&["a"]), &["a", "b"]));
}
