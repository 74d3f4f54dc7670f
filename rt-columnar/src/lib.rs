//! Parquet part folders for the tables a run records (`trace`, `timing`, `truth`,
//! `opt_details`): a table is a folder of part files, `part-00000.parquet`,
//! `part-00001.parquet`, ..., each holding the rows of a fixed range of steps, so that
//! pandas, polars, DuckDB and Arrow read the folder as one table.
//!
//! - [`Table`] is the schema: the CSV's column names, `step` (and a row index) as int64,
//!   values as nullable doubles (a blank CSV field is a null), counters as int64.
//! - [`PartWriter`] writes rows into parts of `part_steps` steps each, zstd-compressed. A
//!   part is written under a hidden name, `.part-NNNNN.parquet.tmp`, and renamed when it is
//!   closed, so that a reader never sees a half-written part; a killed run loses at most the
//!   part being written.
//! - [`Parts`] lists a folder's parts and what a killed run left, and [`CsvReader`] reads a
//!   folder back as the CSV text the same rows make, byte for byte, so that every reader of
//!   the CSV files reads a Parquet run unchanged.
//!
//! Nothing here runs on the real-time thread: the writer runs on the logger thread.

#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[cfg(feature = "parquet")]
#[path = "read_pq.rs"]
mod pq;
#[cfg(not(feature = "parquet"))]
#[path = "read_off.rs"]
mod pq;
mod read;
#[cfg(feature = "parquet")]
mod write;
#[cfg(not(feature = "parquet"))]
#[path = "write_off.rs"]
mod write;

pub use pq::CsvReader;
pub use read::{open_path, open_table, table_path, Parts, TableSource};
pub use write::PartWriter;

/// Whether this build writes and reads Parquet (the `parquet` feature).
pub const PARQUET: bool = cfg!(feature = "parquet");

/// What a build without the `parquet` feature says when it is asked to write or read Parquet.
pub const NO_PARQUET: &str = "this build has no Parquet support; build it with `cargo build --release --workspace --features rt-runner/parquet`";

/// A closed part: its file, its size and its steps.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Closed {
    /// Its index (the `NNNNN` of its name): the parts are numbered from 0 in step order.
    pub index: u64,
    /// Its path.
    pub path: std::path::PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// Its first and last step.
    pub first_step: u64,
    /// Its last step.
    pub last_step: u64,
}

/// The type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A required 64-bit integer (`step`, `row`, the nanoseconds of `timing`).
    Int64,
    /// A nullable double (`t_s` and the values; a blank CSV field is a null).
    Double,
}

/// One column: its name (the CSV's) and its type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Column {
    /// The CSV column name.
    pub name: String,
    /// Its type.
    pub kind: Kind,
}

/// The schema of a table: its columns, and the comment line the CSV file has before its
/// header (`# rt-runner timing.csv layout 3`), kept in each part's key-value metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Table {
    /// The columns, in file order.
    pub columns: Vec<Column>,
    /// The CSV's line before the header, without its line end.
    pub note: Option<String>,
}

/// The key-value metadata key of [`Table::note`].
pub const NOTE_KEY: &str = "rt-runner.csv_note";

/// The key-value metadata key of the number of steps a part covers.
pub const PART_STEPS_KEY: &str = "rt-runner.part_steps";

/// The file name of part `index`.
pub fn part_name(index: u64) -> String {
    format!("part-{index:05}.parquet")
}

/// The file name part `index` has while it is written.
pub fn tmp_name(index: u64) -> String {
    format!(".{}.tmp", part_name(index))
}

/// The file in a table's folder that holds the last step handed to the writer, rewritten at
/// every flush: what a killed run's unfinished part had reached.
pub const PROGRESS_NAME: &str = ".progress";

/// Appends `v` as the CSV files write it: the shortest form that reads back to the same
/// `f64`, `NaN`, `inf`, `-inf`.
pub fn push_value(buf: &mut Vec<u8>, v: f64, r: &mut ryu::Buffer) {
    if v.is_finite() {
        buf.extend_from_slice(r.format_finite(v).as_bytes());
    } else if v.is_nan() {
        buf.extend_from_slice(b"NaN");
    } else if v > 0.0 {
        buf.extend_from_slice(b"inf");
    } else {
        buf.extend_from_slice(b"-inf");
    }
}

/// One CSV line of `fields`, quoted as RFC 4180 needs, ending in `\n`.
pub fn csv_line<I>(fields: I) -> String
where
    I: IntoIterator,
    I::Item: AsRef<[u8]>,
{
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    // Writing to memory cannot fail, and the fields are UTF-8 text.
    w.write_record(fields).expect("writing to memory");
    let bytes = w.into_inner().expect("writing to memory");
    String::from_utf8(bytes).expect("UTF-8 fields give a UTF-8 line")
}

#[cfg(all(test, feature = "parquet"))]
mod tests;
