//! [`LogFile`]: one log file written in large chunks of complete lines, so that a failed
//! write (a full disk) never leaves half a line: the file is cut back to the end of its last
//! complete chunk, the error is kept for the report, and every record not written is counted
//! as lost.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Chunk size of the file writes.
const CHUNK: usize = 256 << 10;

/// Bytes written between two starts of their writeback to disk: the final `fdatasync` of a
/// long free run then waits for the last few megabytes, not for hundreds.
const WRITEBACK: u64 = 8 << 20;

/// An output file that is only ever cut at line boundaries.
#[derive(Debug)]
pub struct LogFile {
    path: PathBuf,
    file: File,
    buf: Vec<u8>,
    good_len: u64,
    written_back: u64,
    records_in_buf: u64,
    records_written: u64,
    records_lost: u64,
    error: Option<String>,
    last_in_buf: Option<u64>,
    last_written: Option<u64>,
}

impl LogFile {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(LogFile {
            path: path.to_path_buf(),
            file: File::create(path)?,
            buf: Vec::with_capacity(CHUNK + 4096),
            good_len: 0,
            written_back: 0,
            records_in_buf: 0,
            records_written: 0,
            records_lost: 0,
            error: None,
            last_in_buf: None,
            last_written: None,
        })
    }

    /// Like [`LogFile::commit`] for one record of step `step`.
    pub fn commit_step(&mut self, step: u64) {
        if self.error.is_none() {
            self.last_in_buf = Some(step);
        }
        self.commit(1);
    }

    /// The step of the last record on disk.
    pub fn last_step_written(&self) -> Option<u64> {
        self.last_written
    }

    /// The buffer to append complete lines to; call [`LogFile::commit`] after each record.
    pub fn buf(&mut self) -> &mut Vec<u8> {
        &mut self.buf
    }

    /// Marks the lines appended since the last commit as one record, and writes a chunk when
    /// the buffer is full.
    pub fn commit(&mut self, records: u64) {
        if self.error.is_some() {
            self.buf.clear();
            self.records_lost += records;
            return;
        }
        self.records_in_buf += records;
        if self.buf.len() >= CHUNK {
            self.flush();
        }
    }

    /// Writes what is buffered. On failure the file is cut back to its last good length.
    pub fn flush(&mut self) {
        if self.error.is_some() {
            self.buf.clear();
            return;
        }
        // Records without lines (events.csv in a cycle without events) are written as soon
        // as they are committed.
        match self.file.write_all(&self.buf) {
            Ok(()) => {
                self.good_len += self.buf.len() as u64;
                self.records_written += self.records_in_buf;
                if self.last_in_buf.is_some() {
                    self.last_written = self.last_in_buf;
                }
                if self.good_len - self.written_back >= WRITEBACK {
                    // Only a head start for fdatasync, which reports any error: a failure
                    // here (a filesystem without it) changes nothing else.
                    let len = self.good_len - self.written_back;
                    let _ = rt_core::os::start_writeback(&self.file, self.written_back, len);
                    self.written_back = self.good_len;
                }
            }
            Err(e) => {
                let _ = self.file.set_len(self.good_len);
                self.records_lost += self.records_in_buf;
                self.error = Some(format!("{}: {e}", self.path.display()));
            }
        }
        self.records_in_buf = 0;
        self.buf.clear();
    }

    /// `fdatasync`: what was written reaches the disk. A failure is kept like a write
    /// error (the records may not be on disk).
    pub fn sync(&mut self) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.file.sync_data() {
            self.error = Some(format!("{}: fdatasync: {e}", self.path.display()));
        }
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Records on disk.
    pub fn records_written(&self) -> u64 {
        self.records_written
    }

    /// Records that could not be written.
    pub fn records_lost(&self) -> u64 {
        self.records_lost
    }
}

/// `fsync` of a folder, for its directory entries; best effort (some file systems refuse).
pub fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    }) {
        let _ = d.sync_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tmpfs of 64 KiB mounted on a fresh folder (root only), unmounted when dropped.
    struct SmallTmpfs(PathBuf);

    impl SmallTmpfs {
        fn mount() -> Option<SmallTmpfs> {
            use std::process::Command;
            let dir = std::env::temp_dir().join(format!(
                "rt-runner-logger-tmpfs-{}-{:?}",
                std::process::id(),
                std::thread::current().id()
            ));
            std::fs::create_dir_all(&dir).ok()?;
            let ok = Command::new("mount")
                .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
                .arg(&dir)
                .output()
                .is_ok_and(|o| o.status.success());
            if ok {
                Some(SmallTmpfs(dir))
            } else {
                let _ = std::fs::remove_dir(&dir);
                eprintln!("skipped: needs root (cannot mount a tmpfs)");
                None
            }
        }
    }

    impl Drop for SmallTmpfs {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(&self.0).status();
            let _ = std::fs::remove_dir(&self.0);
        }
    }

    #[test]
    fn failed_write_cuts_back_to_last_good_chunk() {
        // A real file on a 64 KiB tmpfs: the first chunk (40,000 bytes) fits; of the second
        // the kernel writes what fits before ENOSPC, and the file must be cut back to the
        // first chunk's end.
        let Some(fs) = SmallTmpfs::mount() else {
            return;
        };
        let path = fs.0.join("trace.log");
        let mut f = LogFile::create(&path).expect("create on the tmpfs");
        let line = [b"0123456789".repeat(9).as_slice(), b"\n"].concat(); // 91 bytes
        let chunk = |f: &mut LogFile, step: u64| {
            while f.buf().len() + line.len() <= 40_000 {
                f.buf().extend_from_slice(&line);
            }
            f.commit_step(step);
            f.flush();
        };
        chunk(&mut f, 0);
        assert_eq!(f.error(), None);
        let good = std::fs::metadata(&path).unwrap().len();
        assert_eq!(good, (40_000 / 91) * 91);
        chunk(&mut f, 1);
        assert!(
            f.error().unwrap().contains("No space left"),
            "{:?}",
            f.error()
        );
        let text = std::fs::read(&path).unwrap();
        assert_eq!(
            text.len() as u64,
            good,
            "not cut back to the last good chunk"
        );
        assert!(text.ends_with(b"\n"));
        assert_eq!(f.last_step_written(), Some(0));
        assert_eq!((f.records_written(), f.records_lost()), (1, 1));
        f.buf().extend_from_slice(&line);
        f.commit(1);
        assert_eq!(f.records_lost(), 2);
        assert_eq!(f.records_written(), 1);
    }
}
