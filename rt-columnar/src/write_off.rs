//! A build without the `parquet` feature: [`PartWriter::create`] fails with
//! [`crate::NO_PARQUET`], so no writer ever exists and its other methods cannot be called.

use std::convert::Infallible;
use std::io;
use std::path::Path;

use crate::{Closed, Table, NO_PARQUET};

/// The Parquet part writer; in this build it cannot be created.
#[derive(Debug)]
pub struct PartWriter {
    never: Infallible,
}

#[allow(missing_docs, clippy::missing_errors_doc)]
impl PartWriter {
    pub fn create(dir: &Path, _table: &Table, _part_steps: u64) -> io::Result<Self> {
        Err(io::Error::other(format!("{}: {NO_PARQUET}", dir.display())))
    }
    pub fn dir(&self) -> &Path {
        match self.never {}
    }
    pub fn begin_row(&mut self, _step: u64) {
        match self.never {}
    }
    pub fn int(&mut self, _v: i64) {
        match self.never {}
    }
    pub fn double(&mut self, _v: Option<f64>) {
        match self.never {}
    }
    pub fn end_row(&mut self) {
        match self.never {}
    }
    pub fn flush(&mut self) {
        match self.never {}
    }
    pub fn close(&mut self) {
        match self.never {}
    }
    pub fn closed(&self) -> &[Closed] {
        match self.never {}
    }
    pub fn delete_closed(&mut self, _position: usize) -> io::Result<Closed> {
        match self.never {}
    }
    pub fn bytes_on_disk(&self) -> u64 {
        match self.never {}
    }
    pub fn last_step_closed(&self) -> Option<u64> {
        match self.never {}
    }
    pub fn error(&self) -> Option<&str> {
        match self.never {}
    }
}
