//! Shared by the fuzz targets: one scratch folder per fuzzing process, in memory where
//! /dev/shm exists, for the targets that read a run folder's files.
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The scratch folder, created on first use.
pub fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let shm = Path::new("/dev/shm");
        let root = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
        let d = root.join(format!("rt-runner-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch folder");
        d
    })
}
