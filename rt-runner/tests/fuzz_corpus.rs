//! Replays the fuzzers' corpus (`fuzz/corpus/<target>/`, minimised with `cargo fuzz cmin`)
//! through the same entry points the fuzz targets call: no input may panic, and the seeds
//! that are real files of a run (and the campaign seeds with events) must still be accepted.
use std::path::{Path, PathBuf};

use rt_runner::untrusted::{run_file, run_folder_file, RunFile};

/// A scratch folder of this process, removed when dropped (also when the test fails).
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("corpus entry").path())
        .collect();
    files.sort();
    assert!(files.len() >= 2, "{}: the corpus is missing", dir.display());
    files
}

/// Runs every input of `target`'s corpus through `read`; returns how many were accepted.
fn replay(target: &str, mut read: impl FnMut(&[u8]) -> bool) -> usize {
    corpus(target)
        .iter()
        .filter(|path| read(&std::fs::read(path).expect("corpus file")))
        .count()
}

#[test]
fn the_run_file_corpus_replays_without_a_panic() {
    let accepted = replay("run_file", run_file);
    assert!(
        accepted >= 1,
        "not even the example run files were accepted"
    );
}

#[test]
fn the_run_folder_corpora_replay_without_a_panic() {
    let guard = Scratch::new("fuzz-corpus");
    let scratch = &guard.0;
    for (kind, target) in RunFile::ALL {
        let accepted = replay(target, |data| run_folder_file(kind, data, scratch));
        assert!(
            accepted >= 1,
            "{target}: not even the seed from a real run was accepted"
        );
    }
}

#[test]
fn the_campaign_file_corpus_replays_without_a_panic() {
    let guard = Scratch::new("fuzz-campaign");
    let scratch = &guard.0;
    let accepted = replay("campaign_file", |data| {
        rt_runner::untrusted::campaign_file(data, scratch)
    });
    assert!(
        accepted >= 2,
        "not even the example campaign files were accepted"
    );
    // The seeds whose sets and scenarios append `[[events]]` to the base's: valid ones are
    // accepted, `seed-events-bad-*` rejected.
    let seeds: Vec<PathBuf> = corpus("campaign_file")
        .into_iter()
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("seed-events-")
        })
        .collect();
    assert!(seeds.len() >= 4, "the event seeds are missing");
    for path in seeds {
        let data = std::fs::read(&path).expect("corpus file");
        let bad = path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("seed-events-bad-");
        assert_eq!(
            rt_runner::untrusted::campaign_file(&data, scratch),
            !bad,
            "{}",
            path.display()
        );
    }
}
