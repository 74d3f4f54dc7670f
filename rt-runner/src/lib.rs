//! rt-runner: the command line, run files, threads, logger, log files and reports of the
//! EMBOCON real-time executive. The RT path itself is in `rt_core::cycle`.
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod bench;
pub mod check;
pub mod commands;
pub mod config;
pub mod console;
pub mod csvfmt;
pub mod engine;
pub mod exit;
pub mod gems;
pub mod gfmt;
pub mod host;
pub mod kpi;
pub mod logger;
pub mod plots;
pub mod readiness;
pub mod report;
pub mod report_cmd;
pub mod run;
pub mod trace;
pub mod trace_csv;
pub mod untrusted;
