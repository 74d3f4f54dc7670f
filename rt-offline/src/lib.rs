//! The offline half of rt-runner: campaigns (a base run file × plugin sets × scenarios ×
//! seeds, parsed, expanded, planned, executed as child processes or handed to Slurm, and
//! imported: see [`plan`] for the pipeline), the control KPIs of a finished run, the SQLite
//! results database, the comparison of sets with paired verdicts over the seeds
//! ([`verdict`], its statistics in [`stats`]) and a regression gate ([`gate`]).
//!
//! Nothing here runs on, or is linked into, the real-time path: `rt-runner`'s binary
//! dispatches its `campaign`, `compare` and `db` subcommands to this crate, and a run calls
//! [`kpi`] only after its cycle has ended, from the files it wrote.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

/// An error of the offline work: one line naming the file and, where there is one, the line
/// (the campaign file's, the base run file's, a run folder's file, the database).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error(pub String);

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

pub mod campaign;
pub mod compare;
pub mod db;
pub mod exec;
pub mod gate;
pub mod kpi;
pub mod plan;
pub mod scratch;
pub mod slurm;
pub mod stats;
pub mod verdict;
