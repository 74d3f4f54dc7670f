//! Reading a part folder: [`Parts`] lists it, [`CsvReader`] reads it back as CSV text, and
//! [`open_table`] finds a table as `NAME.csv` or `NAME/`.

use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use crate::pq::{first_column, CsvReader};
use crate::PROGRESS_NAME;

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
