//! Scratch folders: a fresh folder of its own under the temporary folder (`$TMPDIR`, else
//! `/tmp`) for files that must exist for a moment, removed with everything in it when the
//! guard is dropped, also when the code that used it returns an error or panics.
//!
//! Nothing writes into the bare temporary folder: a name there could collide with another
//! process's, and a file left behind on an error would stay. Each folder is named
//! `rt-<tag>-<pid>-<n>` and made with `mkdir`, which fails rather than reuse a folder that
//! exists.
//!
//! ```
//! use rt_offline::scratch::Scratch;
//! let path = {
//!     let s = Scratch::new("example").unwrap();
//!     std::fs::write(s.path().join("a.txt"), "x").unwrap();
//!     assert!(s.path().file_name().unwrap().to_str().unwrap().starts_with("rt-example-"));
//!     s.path().to_path_buf()
//! };
//! assert!(!path.exists(), "removed when dropped");
//! ```

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A folder removed, with what it holds, when dropped.
#[derive(Debug)]
pub struct Scratch {
    path: PathBuf,
}

/// Folders this process made so far (a part of each name).
static MADE: AtomicU64 = AtomicU64::new(0);

impl Scratch {
    /// A fresh folder `rt-<tag>-<pid>-<n>` under [`std::env::temp_dir`]. The error names the
    /// folder that could not be made.
    pub fn new(tag: &str) -> Result<Scratch, String> {
        Self::new_in(&std::env::temp_dir(), tag)
    }

    /// A fresh folder `rt-<tag>-<pid>-<n>` under `parent`.
    pub fn new_in(parent: &Path, tag: &str) -> Result<Scratch, String> {
        loop {
            let n = MADE.fetch_add(1, Ordering::Relaxed);
            let path = parent.join(format!("rt-{tag}-{}-{n}", std::process::id()));
            match std::fs::create_dir(&path) {
                Ok(()) => return Ok(Scratch { path }),
                // Left by an earlier process of the same id: take the next name.
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(format!("cannot create {}: {e}", path.display())),
            }
        }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `path()/name`.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.path.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_folder_is_new_and_goes_when_dropped_also_on_a_panic() {
        let a = Scratch::new("scratch-test").unwrap();
        let b = Scratch::new("scratch-test").unwrap();
        assert_ne!(a.path(), b.path());
        assert!(a.path().is_dir() && a.path().starts_with(std::env::temp_dir()));
        let (tx, rx) = std::sync::mpsc::channel();
        let failed = std::thread::spawn(move || {
            let s = Scratch::new("scratch-test").unwrap();
            std::fs::create_dir(s.join("sub")).unwrap();
            std::fs::write(s.join("sub/f"), "x").unwrap();
            tx.send(s.path().to_path_buf()).unwrap();
            panic!("an error while the folder is in use");
        })
        .join();
        assert!(failed.is_err());
        let path = rx.recv().unwrap();
        assert!(!path.exists(), "{} is left after a panic", path.display());
        // A name taken by someone else is skipped, not reused.
        let n = MADE.load(Ordering::Relaxed);
        let taken =
            std::env::temp_dir().join(format!("rt-scratch-test-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&taken).unwrap();
        let c = Scratch::new("scratch-test").unwrap();
        assert_ne!(c.path(), taken);
        assert!(taken.is_dir(), "the other folder is left alone");
        std::fs::remove_dir(&taken).unwrap();
        let e = Scratch::new_in(Path::new("/proc/no-such-folder"), "x").unwrap_err();
        assert!(
            e.starts_with("cannot create /proc/no-such-folder/rt-x-"),
            "{e}"
        );
    }
}
