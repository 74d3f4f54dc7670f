//! The one trait the recorder hands its tables to: a [`Writer`] takes rows of a table whose
//! columns it was given once (a [`Schema`]) and knows nothing of where the rows came from.
//! [`CsvWriter`] writes them as a CSV file through a [`LogFile`], which is only ever cut at
//! line boundaries; [`ParquetWriter`] as a folder of Parquet parts ([`rt_columnar`]).

use std::path::{Path, PathBuf};

use crate::logs::logger::LogFile;

/// The columns of one table: `step`, then optionally a row index (`row` of
/// `opt_details.csv`) and the simulated time (`t_s`), then the values (doubles), then the
/// counters (integers: `timing.csv`'s nanoseconds).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Schema {
    /// A line before the header (`# rt-runner timing.csv layout 3`), without its line end.
    pub note: Option<String>,
    /// Whether a row index follows `step`.
    pub row_index: bool,
    /// Whether `t_s` follows.
    pub time: bool,
    /// The value columns, by name.
    pub values: Vec<String>,
    /// The integer columns, by name, after the values.
    pub ints: Vec<String>,
}

impl Schema {
    /// Every column name, in file order.
    pub fn names(&self) -> Vec<String> {
        let mut n = vec!["step".to_string()];
        if self.row_index {
            n.push("row".into());
        }
        if self.time {
            n.push("t_s".into());
        }
        n.extend(self.values.iter().cloned());
        n.extend(self.ints.iter().cloned());
        n
    }

    /// The Parquet schema: `step`, `row` and the integers as int64, `t_s` and the values as
    /// nullable doubles.
    pub fn columnar(&self) -> rt_columnar::Table {
        use rt_columnar::{Column, Kind};
        let col = |name: &str, kind| Column {
            name: name.to_string(),
            kind,
        };
        let mut columns = vec![col("step", Kind::Int64)];
        if self.row_index {
            columns.push(col("row", Kind::Int64));
        }
        if self.time {
            columns.push(col("t_s", Kind::Double));
        }
        columns.extend(self.values.iter().map(|n| col(n, Kind::Double)));
        columns.extend(self.ints.iter().map(|n| col(n, Kind::Int64)));
        rt_columnar::Table {
            columns,
            note: self.note.clone(),
        }
    }
}

/// One row: its step, its row index and time when the schema has them, its values (some of
/// which may be unknown: empty fields, Parquet nulls) and its integers.
#[derive(Debug, Clone, Copy, Default)]
pub struct Row<'a> {
    /// The step.
    pub step: u64,
    /// The row index within the step.
    pub index: u64,
    /// The simulated time (`None`: unknown).
    pub t_s: Option<f64>,
    /// The values, one per value column of the schema.
    pub values: &'a [f64],
    /// Which values are unknown (empty: none).
    pub blank: &'a [bool],
    /// The integers, one per integer column of the schema.
    pub ints: &'a [u64],
}

/// What a writer has done, for the logger's report, budget and error handling.
#[derive(Debug, Clone, Copy)]
pub struct WriterState<'a> {
    /// The file or folder.
    pub path: &'a Path,
    /// The bytes it holds (on disk and buffered to be written).
    pub bytes: u64,
    /// The last step whose rows are on disk.
    pub last_step: Option<u64>,
    /// Steps whose rows could not be written.
    pub records_lost: u64,
    /// The first write error.
    pub error: Option<&'a str>,
}

impl LogFile {
    /// This file's [`WriterState`].
    pub fn state(&self) -> WriterState<'_> {
        WriterState {
            path: self.path(),
            bytes: self.bytes_recorded(),
            last_step: self.last_step_written(),
            records_lost: self.records_lost(),
            error: self.error(),
        }
    }
}

/// A part [`Writer::drop_oldest`] deleted.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DroppedPart {
    /// The part's file, relative to the run folder (`trace/part-00000.parquet`).
    pub part: String,
    /// Its first step.
    pub first_step: u64,
    /// Its last step.
    pub last_step: u64,
    /// Its size.
    pub bytes: u64,
}

/// A table's destination. Every method runs on the logger thread, never on the RT thread,
/// and may allocate and write.
pub trait Writer: std::fmt::Debug + Send {
    /// Appends one row.
    fn row(&mut self, row: &Row<'_>);

    /// Ends step `step`, whose rows (none or more) were given: the unit a failed write loses.
    fn end_step(&mut self, step: u64);

    /// Hands what is buffered to the kernel, as far as the format allows.
    fn flush(&mut self);

    /// At the end of the run (or before the flight recorder reports what is on disk):
    /// everything given is written, complete and synced to the disk.
    fn finish(&mut self);

    /// What it has done.
    fn state(&self) -> WriterState<'_>;

    /// Deletes its oldest closed part whose steps `keep` does not claim, for `[record]
    /// on_full = "drop-oldest"`; `None` when it has none (a CSV file never has).
    fn drop_oldest(&mut self, _keep: &dyn Fn(u64, u64) -> bool) -> Option<DroppedPart> {
        None
    }
}

/// A [`Writer`] of CSV: the note and header rows at creation, then one line per row; values
/// in the shortest form that reads back to the same `f64`, non-finite ones as `NaN`, `inf`,
/// `-inf`.
#[derive(Debug)]
pub struct CsvWriter {
    file: LogFile,
    schema: Schema,
}

impl CsvWriter {
    /// Writes the header of `schema` into `file` (whose buffer must be empty) and takes it.
    pub fn new(mut file: LogFile, schema: Schema) -> Self {
        if let Some(n) = &schema.note {
            file.buf().extend_from_slice(n.as_bytes());
            file.buf().push(b'\n');
        }
        let header = crate::logs::csvfmt::line(schema.names());
        file.buf().extend_from_slice(header.as_bytes());
        file.commit(0);
        file.flush();
        CsvWriter { file, schema }
    }
}

impl Writer for CsvWriter {
    fn row(&mut self, row: &Row<'_>) {
        let mut r = ryu::Buffer::new();
        let mut it = itoa::Buffer::new();
        let buf = self.file.buf();
        buf.extend_from_slice(it.format(row.step).as_bytes());
        if self.schema.row_index {
            buf.push(b',');
            buf.extend_from_slice(it.format(row.index).as_bytes());
        }
        if self.schema.time {
            buf.push(b',');
            if let Some(t) = row.t_s {
                rt_columnar::push_value(buf, t, &mut r);
            }
        }
        for (i, &x) in row.values.iter().enumerate() {
            buf.push(b',');
            if !row.blank.get(i).copied().unwrap_or(false) {
                rt_columnar::push_value(buf, x, &mut r);
            }
        }
        for &x in row.ints {
            buf.push(b',');
            buf.extend_from_slice(it.format(x).as_bytes());
        }
        buf.push(b'\n');
    }

    fn end_step(&mut self, step: u64) {
        self.file.commit_step(step);
    }

    fn flush(&mut self) {
        self.file.flush();
    }

    fn finish(&mut self) {
        self.file.flush();
        self.file.sync();
    }

    fn state(&self) -> WriterState<'_> {
        self.file.state()
    }
}

/// A [`Writer`] of Parquet: the table as a folder of parts of `part_steps` steps each
/// ([`rt_columnar::PartWriter`]), the columns typed by [`Schema::columnar`].
#[derive(Debug)]
pub struct ParquetWriter {
    parts: rt_columnar::PartWriter,
    schema: Schema,
    /// The folder's name in the run folder, for the report of dropped parts.
    name: String,
    /// The last step ended, and whether every step ended is in a closed part.
    ended: Option<u64>,
    finished: bool,
    lost: u64,
}

impl ParquetWriter {
    /// Creates the folder `dir` for `schema`'s rows, in parts of `part_steps` steps.
    pub fn create(dir: &Path, schema: Schema, part_steps: u64) -> Result<Self, String> {
        let parts = rt_columnar::PartWriter::create(dir, &schema.columnar(), part_steps)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let name = dir
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        Ok(ParquetWriter {
            parts,
            schema,
            name,
            ended: None,
            finished: false,
            lost: 0,
        })
    }
}

impl Writer for ParquetWriter {
    fn row(&mut self, row: &Row<'_>) {
        let p = &mut self.parts;
        p.begin_row(row.step);
        p.int(row.step as i64);
        if self.schema.row_index {
            p.int(row.index as i64);
        }
        if self.schema.time {
            p.double(row.t_s);
        }
        for (i, &x) in row.values.iter().enumerate() {
            let blank = row.blank.get(i).copied().unwrap_or(false);
            p.double((!blank).then_some(x));
        }
        for &x in row.ints {
            p.int(x as i64);
        }
        p.end_row();
        self.finished = false;
    }

    fn end_step(&mut self, step: u64) {
        if self.parts.error().is_some() {
            self.lost += 1;
        } else {
            self.ended = Some(step);
        }
    }

    fn flush(&mut self) {
        self.parts.flush();
    }

    fn finish(&mut self) {
        self.parts.close();
        self.finished = true;
    }

    fn state(&self) -> WriterState<'_> {
        WriterState {
            path: self.parts.dir(),
            bytes: self.parts.bytes_on_disk(),
            last_step: if self.finished && self.parts.error().is_none() {
                self.ended
            } else {
                self.parts.last_step_closed()
            },
            records_lost: self.lost,
            error: self.parts.error(),
        }
    }

    fn drop_oldest(&mut self, keep: &dyn Fn(u64, u64) -> bool) -> Option<DroppedPart> {
        let i = self
            .parts
            .closed()
            .iter()
            .position(|c| !keep(c.first_step, c.last_step))?;
        let c = self.parts.delete_closed(i).ok()?;
        let file = c.path.file_name().map(PathBuf::from).unwrap_or_default();
        Some(DroppedPart {
            part: format!("{}/{}", self.name, file.display()),
            first_step: c.first_step,
            last_step: c.last_step,
            bytes: c.bytes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schema() -> Schema {
        Schema {
            time: true,
            values: vec!["x.a".into(), "u.b,c".into()],
            ints: vec!["n_ns".into()],
            ..Schema::default()
        }
    }

    fn rows(w: &mut dyn Writer) {
        w.row(&Row {
            step: 0,
            t_s: Some(0.0),
            values: &[0.1 + 0.2, f64::NAN],
            ints: &[7],
            ..Row::default()
        });
        w.end_step(0);
        w.row(&Row {
            step: 1,
            values: &[1.0, 2.0],
            blank: &[true, true],
            ints: &[u64::from(u32::MAX)],
            ..Row::default()
        });
        w.end_step(1);
        w.finish();
    }

    const CSV: &str =
        "step,t_s,x.a,\"u.b,c\",n_ns\n0,0.0,0.30000000000000004,NaN,7\n1,,,,4294967295\n";

    #[test]
    fn csv_rows_follow_the_schema() {
        let dir = super::super::tests::Scratch::new("writer");
        let path = dir.0.join("t.csv");
        let mut w = CsvWriter::new(LogFile::create(&path).unwrap(), schema());
        rows(&mut w);
        assert_eq!(w.state().last_step, Some(1));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), CSV);
    }

    #[test]
    #[cfg(feature = "parquet")]
    fn parquet_rows_read_back_as_the_csv_rows() {
        use std::io::Read;
        let dir = super::super::tests::Scratch::new("writer-parquet");
        let path = dir.0.join("t");
        let mut w = ParquetWriter::create(&path, schema(), 1).unwrap();
        rows(&mut w);
        assert_eq!(w.state().last_step, Some(1));
        let parts = rt_columnar::Parts::list(&path).unwrap();
        assert_eq!(parts.parts.len(), 2, "one part a step");
        let mut text = String::new();
        rt_columnar::CsvReader::new(&parts)
            .read_to_string(&mut text)
            .unwrap();
        assert_eq!(text, CSV);
    }
}
