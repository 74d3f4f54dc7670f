//! Reading Parquet parts: a part's first column, and a folder read back as CSV text.

use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use parquet::column::reader::{get_typed_column_reader, ColumnReader};
use parquet::data_type::{DoubleType, Int64Type};
use parquet::file::reader::{FileReader, RowGroupReader, SerializedFileReader};

use crate::read::Parts;
use crate::{csv_line, push_value, NOTE_KEY};

fn open(path: &Path) -> Result<SerializedFileReader<File>, String> {
    let f = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    SerializedFileReader::new(f).map_err(|e| format!("{}: {e}", path.display()))
}

/// One column of a row group: integers, or doubles with `None` for a null.
enum Values {
    Int(Vec<i64>),
    Double(Vec<Option<f64>>),
}

fn read_column(rg: &dyn RowGroupReader, i: usize, rows: usize) -> parquet::errors::Result<Values> {
    Ok(match rg.get_column_reader(i)? {
        r @ ColumnReader::Int64ColumnReader(_) => {
            let mut r = get_typed_column_reader::<Int64Type>(r);
            let mut v = Vec::with_capacity(rows);
            while v.len() < rows {
                let (n, _, _) = r.read_records(rows - v.len(), None, None, &mut v)?;
                if n == 0 {
                    break;
                }
            }
            Values::Int(v)
        }
        r @ ColumnReader::DoubleColumnReader(_) => {
            let mut r = get_typed_column_reader::<DoubleType>(r);
            let (mut v, mut def) = (Vec::with_capacity(rows), Vec::with_capacity(rows));
            while def.len() < rows {
                let (n, _, _) = r.read_records(rows - def.len(), Some(&mut def), None, &mut v)?;
                if n == 0 {
                    break;
                }
            }
            let mut it = v.into_iter();
            Values::Double(
                def.iter()
                    .map(|&d| if d > 0 { it.next() } else { None })
                    .collect(),
            )
        }
        _ => {
            return Err(parquet::errors::ParquetError::General(format!(
                "column {i}: neither int64 nor double"
            )))
        }
    })
}

pub(crate) fn first_column(path: &Path) -> Result<Vec<i64>, String> {
    let r = open(path)?;
    let mut out = Vec::new();
    for g in 0..r.num_row_groups() {
        let rg = r
            .get_row_group(g)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let rows = rg.metadata().num_rows() as usize;
        match read_column(rg.as_ref(), 0, rows) {
            Ok(Values::Int(v)) => out.extend(v),
            Ok(Values::Double(_)) => {
                return Err(format!("{}: the first column is not int64", path.display()))
            }
            Err(e) => return Err(format!("{}: {e}", path.display())),
        }
    }
    Ok(out)
}

/// A part folder read as the CSV text of its rows: the note line (if any), the header, then
/// one line per row, integers in decimal, doubles in the shortest form that reads back the
/// same `f64` (`NaN`, `inf`, `-inf`), nulls as empty fields: the bytes the CSV writer writes
/// for the same rows. One row group is held in memory at a time.
pub struct CsvReader {
    parts: Vec<PathBuf>,
    next_part: usize,
    reader: Option<(SerializedFileReader<File>, usize)>,
    buf: Vec<u8>,
    pos: usize,
    started: bool,
}

impl std::fmt::Debug for CsvReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CsvReader")
            .field("parts", &self.parts)
            .field("next_part", &self.next_part)
            .finish()
    }
}

impl CsvReader {
    /// Reads the closed parts of `parts`.
    pub fn new(parts: &Parts) -> CsvReader {
        CsvReader {
            parts: parts.parts.iter().map(|(_, p)| p.clone()).collect(),
            next_part: 0,
            reader: None,
            buf: Vec::new(),
            pos: 0,
            started: false,
        }
    }

    /// Renders the next row group into `buf`; false at the end.
    fn fill(&mut self) -> Result<bool, String> {
        self.buf.clear();
        self.pos = 0;
        loop {
            if self.reader.is_none() {
                let Some(p) = self.parts.get(self.next_part) else {
                    return Ok(false);
                };
                self.next_part += 1;
                let r = open(p)?;
                if !self.started {
                    self.started = true;
                    self.header(&r);
                }
                self.reader = Some((r, 0));
                if !self.buf.is_empty() {
                    return Ok(true);
                }
            }
            let (r, g) = self.reader.as_mut().expect("a part");
            if *g >= r.num_row_groups() {
                self.reader = None;
                continue;
            }
            let path = &self.parts[self.next_part - 1];
            let err = |e: parquet::errors::ParquetError| format!("{}: {e}", path.display());
            let rg = r.get_row_group(*g).map_err(err)?;
            *g += 1;
            let rows = rg.metadata().num_rows() as usize;
            let n = rg.num_columns();
            let cols = (0..n)
                .map(|i| read_column(rg.as_ref(), i, rows))
                .collect::<Result<Vec<_>, _>>()
                .map_err(err)?;
            let (mut it, mut ry) = (itoa::Buffer::new(), ryu::Buffer::new());
            for row in 0..rows {
                for (i, c) in cols.iter().enumerate() {
                    if i > 0 {
                        self.buf.push(b',');
                    }
                    match c {
                        Values::Int(v) => {
                            if let Some(x) = v.get(row) {
                                self.buf.extend_from_slice(it.format(*x).as_bytes());
                            }
                        }
                        Values::Double(v) => {
                            if let Some(Some(x)) = v.get(row) {
                                push_value(&mut self.buf, *x, &mut ry);
                            }
                        }
                    }
                }
                self.buf.push(b'\n');
            }
            return Ok(true);
        }
    }

    fn header(&mut self, r: &SerializedFileReader<File>) {
        let meta = r.metadata().file_metadata();
        let note = meta
            .key_value_metadata()
            .and_then(|kv| kv.iter().find(|k| k.key == NOTE_KEY))
            .and_then(|k| k.value.clone());
        if let Some(n) = note {
            self.buf.extend_from_slice(n.as_bytes());
            self.buf.push(b'\n');
        }
        let names = meta
            .schema_descr()
            .columns()
            .iter()
            .map(|c| c.name().to_string());
        self.buf
            .extend_from_slice(csv_line(names.collect::<Vec<_>>()).as_bytes());
    }
}

impl Read for CsvReader {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        if self.pos >= self.buf.len() && !self.fill().map_err(io::Error::other)? {
            return Ok(0);
        }
        let n = out.len().min(self.buf.len() - self.pos);
        out[..n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}
