//! [`PartWriter`]: rows into a folder of parts of `part_steps` steps each.

use std::fs::File;
use std::io::{self, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, Encoding, Repetition, Type as Physical, ZstdLevel};
use parquet::data_type::{DoubleType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnPath, Type};

use crate::{part_name, tmp_name, Closed, Kind, Table, NOTE_KEY, PART_STEPS_KEY, PROGRESS_NAME};

/// Rows buffered before they are written as a row group of the open part.
const ROW_GROUP_ROWS: usize = 64 * 1024;

/// One column's buffered values.
#[derive(Debug)]
enum Buf {
    Int(Vec<i64>),
    /// The values that are not null, and a definition level per row (1: a value, 0: null).
    Double(Vec<f64>, Vec<i16>),
}

/// A part being written.
struct Open {
    index: u64,
    /// `first_step / part_steps`: the range of steps it takes.
    range: u64,
    first_step: u64,
    last_step: u64,
    tmp: PathBuf,
    writer: SerializedFileWriter<File>,
}

impl std::fmt::Debug for Open {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Open")
            .field("index", &self.index)
            .field("first_step", &self.first_step)
            .field("tmp", &self.tmp)
            .finish()
    }
}

/// Writes the rows of one table into a folder of Parquet parts, numbered from 0, each
/// holding rows of the steps `k * part_steps ..= (k + 1) * part_steps - 1` for one `k`. Rows are buffered by column
/// and written as row groups of 65,536 rows; a part is written as
/// `.part-NNNNN.parquet.tmp` and renamed to `part-NNNNN.parquet` when the first row of a
/// later part comes or [`PartWriter::close`] is called.
///
/// A write error is kept ([`PartWriter::error`]) and every later row is counted as lost.
#[derive(Debug)]
pub struct PartWriter {
    dir: PathBuf,
    schema: Arc<Type>,
    props: Arc<WriterProperties>,
    part_steps: u64,
    bufs: Vec<Buf>,
    rows: usize,
    col: usize,
    open: Option<Open>,
    next_index: u64,
    closed: Vec<Closed>,
    /// How many of `closed` were synced by [`PartWriter::close`].
    synced: usize,
    closed_bytes: u64,
    last_step: Option<u64>,
    progress: Option<File>,
    error: Option<String>,
}

impl PartWriter {
    /// Creates the folder `dir` (removing the parts an earlier run left in it) for a table
    /// of schema `table`, in parts of `part_steps` steps (at least 1).
    pub fn create(dir: &Path, table: &Table, part_steps: u64) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        for e in std::fs::read_dir(dir)? {
            let p = e?.path();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            let ours = name.trim_start_matches('.').starts_with("part-") || name == PROGRESS_NAME;
            if ours && p.is_file() {
                std::fs::remove_file(&p)?;
            }
        }
        let fields = table
            .columns
            .iter()
            .map(|c| {
                let (physical, rep) = match c.kind {
                    Kind::Int64 => (Physical::INT64, Repetition::REQUIRED),
                    Kind::Double => (Physical::DOUBLE, Repetition::OPTIONAL),
                };
                Type::primitive_type_builder(&c.name, physical)
                    .with_repetition(rep)
                    .build()
                    .map(Arc::new)
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(io::Error::other)?;
        let schema = Type::group_type_builder("schema")
            .with_fields(fields)
            .build()
            .map_err(io::Error::other)?;
        let mut kv = vec![KeyValue::new(
            PART_STEPS_KEY.to_string(),
            part_steps.to_string(),
        )];
        if let Some(n) = &table.note {
            kv.push(KeyValue::new(NOTE_KEY.to_string(), n.clone()));
        }
        let zstd = ZstdLevel::try_new(3).map_err(io::Error::other)?;
        // No dictionaries (a run's doubles rarely repeat, and hashing each costs more than
        // it saves); doubles split by byte (the exponents and high bytes compress well),
        // integers as deltas (steps and clock readings grow steadily).
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(zstd))
            .set_dictionary_enabled(false)
            .set_key_value_metadata(Some(kv))
            .set_created_by("rt-runner".into());
        for c in &table.columns {
            let encoding = match c.kind {
                Kind::Int64 => Encoding::DELTA_BINARY_PACKED,
                Kind::Double => Encoding::BYTE_STREAM_SPLIT,
            };
            props = props.set_column_encoding(ColumnPath::new(vec![c.name.clone()]), encoding);
        }
        let props = props.build();
        let bufs = table
            .columns
            .iter()
            .map(|c| match c.kind {
                Kind::Int64 => Buf::Int(Vec::with_capacity(ROW_GROUP_ROWS)),
                Kind::Double => Buf::Double(
                    Vec::with_capacity(ROW_GROUP_ROWS),
                    Vec::with_capacity(ROW_GROUP_ROWS),
                ),
            })
            .collect();
        Ok(PartWriter {
            dir: dir.to_path_buf(),
            schema: Arc::new(schema),
            props: Arc::new(props),
            part_steps: part_steps.max(1),
            bufs,
            rows: 0,
            col: 0,
            open: None,
            next_index: 0,
            closed: Vec::new(),
            synced: 0,
            closed_bytes: 0,
            last_step: None,
            progress: None,
            error: None,
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Starts a row of step `step`: closes the open part when `step` belongs to a later one
    /// and opens the part of `step`. Steps never go back.
    pub fn begin_row(&mut self, step: u64) {
        self.col = 0;
        let range = step / self.part_steps;
        if self.open.as_ref().is_some_and(|o| o.range != range) {
            self.close_part();
        }
        if self.error.is_none() && self.open.is_none() {
            let index = self.next_index;
            self.next_index += 1;
            let tmp = self.dir.join(tmp_name(index));
            let opened = File::create(&tmp).map_err(|e| e.to_string()).and_then(|f| {
                SerializedFileWriter::new(f, self.schema.clone(), self.props.clone())
                    .map_err(|e| e.to_string())
            });
            match opened {
                Ok(writer) => {
                    self.open = Some(Open {
                        index,
                        range,
                        first_step: step,
                        last_step: step,
                        tmp,
                        writer,
                    })
                }
                Err(e) => self.fail(&tmp, e),
            }
        }
        if let Some(o) = self.open.as_mut() {
            o.last_step = step;
        }
        self.last_step = Some(step);
    }

    /// The next column's value: an integer column's.
    pub fn int(&mut self, v: i64) {
        if let Some(Buf::Int(b)) = self.bufs.get_mut(self.col) {
            b.push(v);
        }
        self.col += 1;
    }

    /// The next column's value: a double column's (`None`: null).
    pub fn double(&mut self, v: Option<f64>) {
        if let Some(Buf::Double(b, def)) = self.bufs.get_mut(self.col) {
            match v {
                Some(x) => {
                    b.push(x);
                    def.push(1);
                }
                None => def.push(0),
            }
        }
        self.col += 1;
    }

    /// Ends the row begun by [`PartWriter::begin_row`]; writes a row group when enough rows
    /// are buffered.
    pub fn end_row(&mut self) {
        debug_assert_eq!(self.col, self.bufs.len(), "a value for every column");
        self.rows += 1;
        if self.rows >= ROW_GROUP_ROWS {
            self.write_row_group();
        }
    }

    /// Records the last step given in the folder's progress file (what a killed run's
    /// unfinished part had reached). Cheap: one 20-byte write.
    pub fn flush(&mut self) {
        let Some(step) = self.last_step else {
            return;
        };
        if self.progress.is_none() {
            self.progress = File::create(self.dir.join(PROGRESS_NAME)).ok();
        }
        if let Some(f) = self.progress.as_mut() {
            let text = format!("{step:>19}\n");
            let _ = f.rewind().and_then(|()| f.write_all(text.as_bytes()));
        }
    }

    /// Closes the open part (its last rows, its footer, the rename), then `fdatasync`s every
    /// part closed since the last call and the folder; the folder then holds only closed
    /// parts, on disk. A later row opens a new part.
    pub fn close(&mut self) {
        self.close_part();
        self.flush();
        for c in &self.closed[self.synced.min(self.closed.len())..] {
            if let Err(e) = File::open(&c.path).and_then(|f| f.sync_data()) {
                if self.error.is_none() {
                    self.error = Some(format!("{}: fdatasync: {e}", c.path.display()));
                }
            }
        }
        self.synced = self.closed.len();
        if let Ok(d) = File::open(&self.dir) {
            let _ = d.sync_all();
        }
    }

    /// The closed parts, oldest first.
    pub fn closed(&self) -> &[Closed] {
        &self.closed
    }

    /// Deletes the closed part at `position` in [`PartWriter::closed`], and returns it.
    pub fn delete_closed(&mut self, position: usize) -> io::Result<Closed> {
        let c = self.closed.remove(position);
        if position < self.synced {
            self.synced -= 1;
        }
        std::fs::remove_file(&c.path)?;
        self.closed_bytes -= c.bytes;
        Ok(c)
    }

    /// The bytes on disk: the closed parts and what the open one holds so far.
    pub fn bytes_on_disk(&self) -> u64 {
        self.closed_bytes
            + self
                .open
                .as_ref()
                .map_or(0, |o| o.writer.bytes_written() as u64)
    }

    /// The last step of the last closed part.
    pub fn last_step_closed(&self) -> Option<u64> {
        self.closed.last().map(|c| c.last_step)
    }

    /// The first write error.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn fail(&mut self, path: &Path, e: String) {
        if self.error.is_none() {
            self.error = Some(format!("{}: {e}", path.display()));
        }
        self.open = None;
        self.clear();
    }

    fn clear(&mut self) {
        for b in &mut self.bufs {
            match b {
                Buf::Int(v) => v.clear(),
                Buf::Double(v, d) => {
                    v.clear();
                    d.clear();
                }
            }
        }
        self.rows = 0;
    }

    fn write_row_group(&mut self) {
        if self.rows == 0 {
            return;
        }
        let Some(o) = self.open.as_mut() else {
            self.clear();
            return;
        };
        let result = (|| -> parquet::errors::Result<()> {
            let mut rg = o.writer.next_row_group()?;
            for b in &self.bufs {
                let mut col = rg.next_column()?.expect("a column writer per buffer");
                match b {
                    Buf::Int(v) => {
                        col.typed::<Int64Type>().write_batch(v, None, None)?;
                    }
                    Buf::Double(v, def) => {
                        col.typed::<DoubleType>().write_batch(v, Some(def), None)?;
                    }
                }
                col.close()?;
            }
            rg.close()?;
            Ok(())
        })();
        let tmp = o.tmp.clone();
        self.clear();
        if let Err(e) = result {
            self.fail(&tmp, e.to_string());
        }
    }

    fn close_part(&mut self) {
        self.write_row_group();
        let Some(o) = self.open.take() else {
            return;
        };
        let path = self.dir.join(part_name(o.index));
        let tmp = o.tmp.clone();
        let done = o
            .writer
            .into_inner()
            .map_err(|e| e.to_string())
            .and_then(|f| {
                // Not synced here: a sync of each part would stall the logger at a high rate;
                // the kernel writes the part back, and close() syncs it.
                drop(f);
                std::fs::rename(&tmp, &path).map_err(|e| e.to_string())
            })
            .and_then(|()| std::fs::metadata(&path).map_err(|e| e.to_string()));
        match done {
            Ok(meta) => {
                self.closed_bytes += meta.len();
                self.closed.push(Closed {
                    index: o.index,
                    path,
                    bytes: meta.len(),
                    first_step: o.first_step,
                    last_step: o.last_step,
                });
            }
            Err(e) => self.fail(&tmp, e),
        }
    }
}
