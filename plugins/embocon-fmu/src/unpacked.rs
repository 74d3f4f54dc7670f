//! The folders FMUs are unpacked into: removed when their instance is freed, and, for the
//! instances never freed (a model handed to an optimizer of another library, which frees
//! only its own models; a process that exits after a failed setup), when the library is
//! finalized at exit or unload.
#![allow(unsafe_code)]

use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The folders of the instances alive now.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// An unpacked FMU's folder: removed when dropped.
pub struct Unpacked {
    dir: tempfile::TempDir,
}

impl Unpacked {
    /// A new empty folder `embocon-fmu-*` in the temporary folder (`TMPDIR`).
    pub fn new() -> std::io::Result<Unpacked> {
        let dir = tempfile::Builder::new().prefix("embocon-fmu-").tempdir()?;
        LIVE.lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(dir.path().to_path_buf());
        Ok(Unpacked { dir })
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Unpacked {
    fn drop(&mut self) {
        let mut live = LIVE.lock().unwrap_or_else(|e| e.into_inner());
        live.retain(|p| p != self.dir.path());
        // The TempDir removes the folder next.
    }
}

/// Removes the folders of the instances still alive: the library is being finalized (the
/// process exits, or the library is unloaded), nothing will use them again.
extern "C" fn remove_left_folders() {
    let live = std::mem::take(&mut *LIVE.lock().unwrap_or_else(|e| e.into_inner()));
    for dir in live {
        let _ = std::fs::remove_dir_all(dir);
    }
}

// SAFETY: an entry of `.fini_array` is a function without arguments that the dynamic
// loader calls once when the library is finalized; `remove_left_folders` is one, and does
// not unwind (it only locks, takes and removes, ignoring errors).
#[used]
#[link_section = ".fini_array"]
static REMOVE_AT_FINI: extern "C" fn() = remove_left_folders;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_is_removed_at_drop_and_those_left_at_finalization() {
        let a = Unpacked::new().unwrap();
        let b = Unpacked::new().unwrap();
        let (pa, pb) = (a.path().to_path_buf(), b.path().to_path_buf());
        assert!(pa.is_dir() && pb.is_dir());
        drop(a);
        assert!(!pa.exists());
        assert!(!LIVE.lock().unwrap().contains(&pa));
        // b is never dropped, as an instance nobody frees.
        std::mem::forget(b);
        remove_left_folders();
        assert!(!pb.exists(), "{} left", pb.display());
    }
}
