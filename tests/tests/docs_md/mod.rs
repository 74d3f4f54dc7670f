//! The documentation's Markdown files, as the doc tests read them: `README.md` and every
//! `.md` file under `docs/src/`, with their fenced blocks.
#![allow(dead_code)] // each doc test uses a different subset

use std::fs;
use std::path::{Path, PathBuf};

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lies in the repository")
        .to_path_buf()
}

/// `README.md`, then the book's `.md` files (`docs/src/**`) in path order, as paths
/// relative to the repository's root.
pub fn markdown_files() -> Vec<PathBuf> {
    fn walk(root: &Path, rel: &Path, out: &mut Vec<PathBuf>) {
        let dir = root.join(rel);
        let mut entries: Vec<_> = fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
            .map(|e| e.expect("a directory entry").file_name())
            .collect();
        entries.sort();
        for name in entries {
            let rel = rel.join(&name);
            if root.join(&rel).is_dir() {
                walk(root, &rel, out);
            } else if rel.extension().is_some_and(|e| e == "md") {
                out.push(rel);
            }
        }
    }
    let root = repo_root();
    let mut files = vec![PathBuf::from("README.md")];
    walk(&root, Path::new("docs/src"), &mut files);
    files
}

/// A fenced block: its info string (` ```console ` gives `console`), the 1-based line of
/// its opening fence, and its lines with their 1-based line numbers.
#[derive(Debug)]
pub struct Block {
    pub info: String,
    pub line: usize,
    pub lines: Vec<(usize, String)>,
}

/// A Markdown file's text split into fenced blocks and the lines outside them.
#[derive(Debug)]
pub struct Doc {
    pub path: PathBuf,
    pub blocks: Vec<Block>,
    /// The lines outside fenced blocks, with their 1-based line numbers.
    pub prose: Vec<(usize, String)>,
}

/// Reads and splits one file (`rel` relative to the repository's root). A fence left open
/// at the end of the file is an error naming the file and the fence's line.
pub fn read_doc(rel: &Path) -> Doc {
    let path = repo_root().join(rel);
    let text =
        fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", rel.display()));
    let mut blocks = Vec::new();
    let mut prose = Vec::new();
    let mut open: Option<Block> = None;
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        // A fence: three or more backticks and an info string without one (CommonMark),
        // so that a line starting with a code span of backticks is no fence.
        let trimmed = line.trim_start();
        let fence = trimmed.starts_with("```") && !trimmed.trim_start_matches('`').contains('`');
        match (&mut open, fence) {
            (None, true) => {
                open = Some(Block {
                    info: line.trim_start().trim_start_matches('`').trim().to_string(),
                    line: n,
                    lines: Vec::new(),
                })
            }
            (Some(_), true) => blocks.push(open.take().expect("an open block")),
            (Some(b), false) => b.lines.push((n, line.to_string())),
            (None, false) => prose.push((n, line.to_string())),
        }
    }
    if let Some(b) = open {
        panic!(
            "{}:{}: a fenced block that is never closed",
            rel.display(),
            b.line
        );
    }
    Doc {
        path: rel.to_path_buf(),
        blocks,
        prose,
    }
}
