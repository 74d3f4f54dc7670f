//! Every relative link of `README.md` and of the book (`docs/src/**/*.md`) resolves: to a
//! file that exists and, for `file.md#anchor` or `#anchor`, to a heading of that file by
//! mdBook's anchor rule (the heading's text lowercased, spaces to `-`, other punctuation
//! dropped, `-1`, `-2`, ... for repeated headings). mdBook checks neither the anchors nor
//! the README. A link from the book may not leave `docs/src/`: the built book holds only
//! that folder.

mod docs_md;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

use docs_md::{markdown_files, read_doc, repo_root};

/// mdBook's id of a heading's text: alphanumerics lowercased, `_` and `-` kept, whitespace
/// to `-`, everything else dropped.
fn slug(text: &str) -> String {
    text.chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '_' || c == '-' {
                Some(c.to_lowercase().next().unwrap_or(c))
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

/// The text a heading renders: links reduced to their text, code spans and emphasis marks
/// removed.
fn heading_text(raw: &str) -> String {
    let mut out = String::new();
    let mut rest = raw;
    while let Some(open) = rest.find('[') {
        out.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        match after.find("](").and_then(|close| {
            after[close + 2..]
                .find(')')
                .map(|end| (close, close + 2 + end))
        }) {
            Some((close, end)) => {
                out.push_str(&after[..close]);
                rest = &after[end + 1..];
            }
            None => {
                out.push('[');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out.replace(['`', '*'], "")
}

/// The anchors of a file's headings (`#` lines outside fenced blocks).
fn anchors(rel: &Path) -> BTreeSet<String> {
    let doc = read_doc(rel);
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for (_, line) in &doc.prose {
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if (1..=6).contains(&hashes) && line[hashes..].starts_with(' ') {
            let id = slug(heading_text(line[hashes..].trim()).trim());
            let n = seen.entry(id.clone()).or_insert(0);
            out.insert(if *n == 0 {
                id.clone()
            } else {
                format!("{id}-{n}")
            });
            *n += 1;
        }
    }
    out
}

/// The link targets of a line (`[text](target)`, `![alt](target)`), outside code spans.
fn link_targets(line: &str) -> Vec<String> {
    let mut plain = String::new();
    for (i, part) in line.split('`').enumerate() {
        if i % 2 == 0 {
            plain.push_str(part);
        }
        plain.push(' ');
    }
    let mut out = Vec::new();
    let mut rest = plain.as_str();
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let Some(end) = after.find(')') else { break };
        let target = after[..end].split_whitespace().next().unwrap_or("");
        out.push(target.to_string());
        rest = &after[end..];
    }
    out
}

/// `base/target` with `.` and `..` resolved; `None` when it climbs out of the repository.
fn resolve(base: &Path, target: &str) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in base.join(target).components() {
        match c {
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    Some(out)
}

/// The problems of one link of `rel` at `line`, if any.
fn check_link(rel: &Path, line: usize, target: &str) -> Option<String> {
    if target.contains("://") || target.starts_with("mailto:") {
        return None;
    }
    let at = format!("{}:{line}: link {target:?}", rel.display());
    let (file, anchor) = match target.split_once('#') {
        Some((f, a)) => (f, Some(a)),
        None => (target, None),
    };
    let dest = if file.is_empty() {
        rel.to_path_buf()
    } else {
        match resolve(rel.parent().unwrap_or(Path::new("")), file) {
            Some(d) => d,
            None => return Some(format!("{at}: leaves the repository")),
        }
    };
    if rel.starts_with("docs/src") && !dest.starts_with("docs/src") {
        return Some(format!(
            "{at}: leaves docs/src/, which is all the built book holds"
        ));
    }
    if !repo_root().join(&dest).exists() {
        return Some(format!("{at}: no file {}", dest.display()));
    }
    if let Some(anchor) = anchor {
        if dest.extension().is_none_or(|e| e != "md") {
            return Some(format!("{at}: an anchor into a file that is not Markdown"));
        }
        let known = anchors(&dest);
        if !known.contains(anchor) {
            return Some(format!(
                "{at}: no heading of {} has the anchor #{anchor} (its anchors: {})",
                dest.display(),
                known.into_iter().collect::<Vec<_>>().join(", ")
            ));
        }
    }
    None
}

#[test]
fn every_relative_link_and_anchor_of_the_readme_and_the_book_resolves() {
    let mut problems = Vec::new();
    let mut links = 0;
    for rel in markdown_files() {
        let doc = read_doc(&rel);
        for (n, line) in &doc.prose {
            for target in link_targets(line) {
                links += 1;
                problems.extend(check_link(&rel, *n, &target));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "{} broken links:\n{}",
        problems.len(),
        problems.join("\n")
    );
    // The README's map of the manual alone links every chapter.
    assert!(
        links >= 15,
        "only {links} links found: is the parser broken?"
    );
}

#[test]
fn anchors_follow_mdbooks_rule() {
    assert_eq!(
        slug(&heading_text("Is this machine ready? `rt-runner doctor`")),
        "is-this-machine-ready-rt-runner-doctor"
    );
    assert_eq!(
        slug(&heading_text(
            "Verdicts: paired comparisons and regression gates"
        )),
        "verdicts-paired-comparisons-and-regression-gates"
    );
    assert_eq!(
        slug(&heading_text(
            "A plant for any model library: `libembocon_model_sim.so`"
        )),
        "a-plant-for-any-model-library-libembocon_model_simso"
    );
    assert_eq!(
        slug(&heading_text("See [the cycle](cycle.md)")),
        "see-the-cycle"
    );
    assert_eq!(
        link_targets("a [b](c.md#d) and `[e](f)` and ![g](h.svg)"),
        ["c.md#d", "h.svg"]
    );
}
