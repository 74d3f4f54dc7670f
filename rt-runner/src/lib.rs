//! rt-runner: the command line, run files, threads, logger, log files and reports of the
//! EMBOCON real-time executive. The RT path itself is in `rt_core::cycle`.
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod bench;
pub mod check;
pub mod cli;
pub mod commands;
pub mod config;
pub mod logs;
pub mod netio;
pub mod report;
pub mod run;
pub mod untrusted;
