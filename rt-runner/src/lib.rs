//! rt-runner: the command line, run files, threads, logger, log files and reports of the
//! EMBOCON real-time executive. The RT path itself is in `rt_core::cycle`.
//!
//! The rooms and their imports, each one way (a room imports only those below it):
//!
//! - [`cli`] (GEMS's command line) imports `run`, `report`, `logs`, `config`, `shell`;
//! - [`run`] (a run: setup, threads, control socket) imports `report`, `netio`, `logs`,
//!   `config`, `stats`, `shell`;
//! - [`report`] (`report.json`, the summary, the plots) imports `netio`, `logs`, `config`,
//!   `stats`, `shell`; the types a run fills in for it are its own ([`report::model`]);
//! - [`netio`] (the plant over UDP: `rt-runner plant`, `netfault`, the `io` report) imports
//!   `logs`;
//! - [`logs`] (the logger thread, the log files, `[record]`) imports `config`, `stats`,
//!   `shell`;
//! - [`config`] (run files) imports none of these;
//! - [`stats`] (the timing statistics) and [`shell`] (exit statuses, the console) import
//!   nothing of the crate.
//!
//! The subcommands' rooms (`commands`, `check`, `bench`) sit above them all.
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
pub mod shell;
pub mod stats;
pub mod untrusted;
