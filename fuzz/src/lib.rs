//! Shared by the fuzz targets: one scratch folder per fuzzing process, in memory where
//! /dev/shm exists, for the targets that read a run folder's files. It is removed when the
//! process exits (not when it is killed or crashes).
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

static DIR: OnceLock<PathBuf> = OnceLock::new();

/// The scratch folder, created on first use.
pub fn scratch() -> &'static Path {
    DIR.get_or_init(|| {
        let shm = Path::new("/dev/shm");
        let root = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
        let d = root.join(format!("rt-runner-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch folder");
        d
    })
}

/// Removes the scratch folder, if one was made: the process is exiting.
extern "C" fn remove_scratch() {
    if let Some(d) = DIR.get() {
        let _ = std::fs::remove_dir_all(d);
    }
}

// SAFETY: an entry of `.fini_array` is a function without arguments that the loader calls
// once at exit; `remove_scratch` is one, and does not unwind.
#[used]
#[link_section = ".fini_array"]
static REMOVE_AT_EXIT: extern "C" fn() = remove_scratch;
