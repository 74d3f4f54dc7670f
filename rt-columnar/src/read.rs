//! Reading a part folder: [`Parts`] lists it, [`CsvReader`] reads it back as CSV text, and
//! [`open_table`] finds a table as `NAME.csv` or `NAME/`.

use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use parquet::column::reader::{get_typed_column_reader, ColumnReader};
use parquet::data_type::{DoubleType, Int64Type};
use parquet::file::reader::{FileReader, RowGroupReader, SerializedFileReader};

use crate::{csv_line, push_value, NOTE_KEY, PROGRESS_NAME};

/// The parts of a table's folder, in step order, and what a killed run left in it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Parts {
    /// The folder.
    pub dir: PathBuf,
    /// The closed parts, by index.
    pub parts: Vec<(u64, PathBuf)>,
    /// An unfinished part (`.part-NNNNN.parquet.tmp`): the run was killed while writing it.
    pub unfinished: Option<PathBuf>,
    /// The last step the writer was given, from the progress file (`None`: none).
    pub progress_step: Option<u64>,
}

impl Parts {
    /// Lists `dir`.
    pub fn list(dir: &Path) -> io::Result<Parts> {
        let mut parts = Vec::new();
        let mut unfinished = None;
        for e in std::fs::read_dir(dir)? {
            let p = e?.path();
            let Some(name) = p.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            if let Some(k) = name
                .strip_prefix("part-")
                .and_then(|n| n.strip_suffix(".parquet"))
                .and_then(|n| n.parse::<u64>().ok())
            {
                parts.push((k, p));
            } else if name.starts_with(".part-") && name.ends_with(".parquet.tmp") {
                unfinished = Some(p);
            }
        }
        parts.sort();
        let progress_step = std::fs::read_to_string(dir.join(PROGRESS_NAME))
            .ok()
            .and_then(|t| t.trim().parse().ok());
        Ok(Parts {
            dir: dir.to_path_buf(),
            parts,
            unfinished,
            progress_step,
        })
    }

    /// The first and last step the closed parts hold (their first column), `None` when
    /// there is no row.
    pub fn step_range(&self) -> Result<Option<(u64, u64)>, String> {
        let first = match self.parts.first() {
            Some((_, p)) => first_column(p)?.first().copied(),
            None => None,
        };
        let last = match self.parts.last() {
            Some((_, p)) => first_column(p)?.last().copied(),
            None => None,
        };
        Ok(first.zip(last).map(|(a, b)| (a as u64, b as u64)))
    }

    /// One line when the folder is a killed run's: the steps on disk, and how many steps of
    /// the unfinished last part are missing; `None` when every part was closed.
    pub fn missing(&self, table: &str) -> Result<Option<String>, String> {
        if self.unfinished.is_none() {
            return Ok(None);
        }
        let range = self.step_range()?;
        let on_disk = match range {
            Some((a, b)) => format!("steps {a}..={b} on disk"),
            None => "no step on disk".to_string(),
        };
        let missing = match (self.progress_step, range) {
            (Some(p), Some((_, b))) if p > b => format!("{} steps", p - b),
            (Some(p), None) => format!("{} steps", p + 1),
            _ => "the steps".to_string(),
        };
        Ok(Some(format!(
            "{table}: {on_disk}, {missing} of the unfinished last part are missing"
        )))
    }
}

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

fn first_column(path: &Path) -> Result<Vec<i64>, String> {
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

/// Where a run folder keeps one table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TableSource {
    /// `NAME.csv`.
    Csv(PathBuf),
    /// `NAME/`, a folder of Parquet parts.
    Parquet(Parts),
}

impl TableSource {
    /// The file or folder.
    pub fn path(&self) -> &Path {
        match self {
            TableSource::Csv(p) => p,
            TableSource::Parquet(p) => &p.dir,
        }
    }

    /// The table as CSV text.
    pub fn reader(&self) -> io::Result<Box<dyn Read + Send>> {
        Ok(match self {
            TableSource::Csv(p) => Box::new(File::open(p)?),
            TableSource::Parquet(parts) => Box::new(CsvReader::new(parts)),
        })
    }
}

/// Opens a table's file (`NAME.csv`) or folder (`NAME/`) as CSV text.
pub fn open_path(path: &Path) -> io::Result<Box<dyn Read + Send>> {
    if path.is_dir() {
        Ok(Box::new(CsvReader::new(&Parts::list(path)?)))
    } else {
        Ok(Box::new(File::open(path)?))
    }
}

/// The path of table `name` in run folder `dir`: `NAME.csv` when it is a file, else `NAME/`
/// when it is a folder, else `None`.
pub fn table_path(dir: &Path, name: &str) -> Option<PathBuf> {
    open_table(dir, name).map(|t| t.path().to_path_buf())
}

/// Finds table `name` (`trace`, `timing`, `truth`, `opt_details`) in run folder `dir`: the
/// file `NAME.csv`, or else the folder `NAME/` of Parquet parts; `None` when neither exists.
pub fn open_table(dir: &Path, name: &str) -> Option<TableSource> {
    let csv = dir.join(format!("{name}.csv"));
    if csv.is_file() {
        return Some(TableSource::Csv(csv));
    }
    let folder = dir.join(name);
    if folder.is_dir() {
        return Parts::list(&folder).ok().map(TableSource::Parquet);
    }
    None
}
