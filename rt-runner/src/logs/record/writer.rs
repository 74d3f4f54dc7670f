//! The one trait the recorder hands its tables to: a [`Writer`] takes rows of a table whose
//! columns it was given once (a [`Schema`]) and knows nothing of where the rows came from.
//! [`CsvWriter`] writes them as a CSV file through a [`LogFile`], which is only ever cut at
//! line boundaries.

use crate::logs::logger::LogFile;

/// The columns of one table: `step`, then optionally a row index (`row` of
/// `opt_details.csv`) and the simulated time (`t_s`), then the values.
#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    /// Whether a row index follows `step`.
    pub row_index: bool,
    /// Whether `t_s` follows.
    pub time: bool,
    /// The value columns, by name.
    pub values: Vec<String>,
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
        n
    }
}

/// One row: its step, its row index and time when the schema has them, and its values,
/// some of which may be unknown (written as empty fields).
#[derive(Debug, Clone, Copy)]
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
}

/// A table's destination.
pub trait Writer: std::fmt::Debug + Send {
    /// Appends one row.
    ///
    /// # Real-time
    ///
    /// Called by the logger thread, never by the RT thread; may allocate and write.
    fn row(&mut self, row: &Row<'_>);

    /// Ends step `step`, whose rows (none or more) were given: the unit a failed write loses
    /// and the step [`Writer::file`] reports as on disk.
    ///
    /// # Real-time
    ///
    /// Called by the logger thread, never by the RT thread.
    fn end_step(&mut self, step: u64);

    /// The file it writes, for the logger's flush, sync and error handling.
    fn file(&self) -> &LogFile;

    /// The same, writable.
    fn file_mut(&mut self) -> &mut LogFile;
}

/// A [`Writer`] of CSV: the header row at creation, then one line per row; values in the
/// shortest form that reads back to the same `f64`, non-finite ones as `NaN`, `inf`, `-inf`.
#[derive(Debug)]
pub struct CsvWriter {
    file: LogFile,
    schema: Schema,
}

impl CsvWriter {
    /// Writes the header of `schema` into `file` (whose buffer must be empty) and takes it.
    pub fn new(mut file: LogFile, schema: Schema) -> Self {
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
                crate::logs::trace_csv::push_value(buf, t, &mut r);
            }
        }
        for (i, &x) in row.values.iter().enumerate() {
            buf.push(b',');
            if !row.blank.get(i).copied().unwrap_or(false) {
                crate::logs::trace_csv::push_value(buf, x, &mut r);
            }
        }
        buf.push(b'\n');
    }

    fn end_step(&mut self, step: u64) {
        self.file.commit_step(step);
    }

    fn file(&self) -> &LogFile {
        &self.file
    }

    fn file_mut(&mut self) -> &mut LogFile {
        &mut self.file
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_follow_the_schema() {
        let dir = super::super::tests::Scratch::new("writer");
        let path = dir.0.join("t.csv");
        let schema = Schema {
            row_index: false,
            time: true,
            values: vec!["x.a".into(), "u.b,c".into()],
        };
        let mut w = CsvWriter::new(LogFile::create(&path).unwrap(), schema);
        w.row(&Row {
            step: 0,
            index: 0,
            t_s: Some(0.0),
            values: &[0.1 + 0.2, f64::NAN],
            blank: &[],
        });
        w.end_step(0);
        w.row(&Row {
            step: 1,
            index: 0,
            t_s: None,
            values: &[1.0, 2.0],
            blank: &[true, true],
        });
        w.end_step(1);
        w.file_mut().flush();
        assert_eq!(w.file().last_step_written(), Some(1));
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text,
            "step,t_s,x.a,\"u.b,c\"\n0,0.0,0.30000000000000004,NaN\n1,,,\n"
        );
    }
}
