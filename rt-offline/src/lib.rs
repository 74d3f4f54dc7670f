//! The offline half of rt-runner: campaigns (a base run file × plugin sets × scenarios ×
//! seeds, expanded, executed as child processes, or handed to Slurm), the control KPIs of a
//! finished run, the SQLite results database and the comparison of sets.
//!
//! Nothing here runs on, or is linked into, the real-time path: `rt-runner`'s binary
//! dispatches its `campaign`, `compare` and `db` subcommands to this crate, and a run calls
//! its KPIs only after its cycle has ended, from the files it wrote.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod campaign;
pub mod db;
pub mod exec;
