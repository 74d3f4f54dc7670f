//! A build without the `parquet` feature: a Parquet folder is found and listed, and reading
//! it fails with [`crate::NO_PARQUET`].

use std::io::{self, Read};
use std::path::Path;

use crate::read::Parts;
use crate::NO_PARQUET;

pub(crate) fn first_column(path: &Path) -> Result<Vec<i64>, String> {
    Err(format!("{}: {NO_PARQUET}", path.display()))
}

/// A part folder read as CSV text: in this build, an error naming the missing feature.
#[derive(Debug)]
pub struct CsvReader {
    dir: std::path::PathBuf,
}

impl CsvReader {
    /// Reads the closed parts of `parts` (in this build: fails on the first read).
    pub fn new(parts: &Parts) -> CsvReader {
        CsvReader {
            dir: parts.dir.clone(),
        }
    }
}

impl Read for CsvReader {
    fn read(&mut self, _: &mut [u8]) -> io::Result<usize> {
        Err(io::Error::other(format!(
            "{}: {NO_PARQUET}",
            self.dir.display()
        )))
    }
}
