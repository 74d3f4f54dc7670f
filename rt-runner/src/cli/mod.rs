//! The command line around the subcommands: GEMS 0.32's forms, the console's messages, the
//! exit codes and the library options that several subcommands share.

use std::path::PathBuf;

pub mod gems;

// The exit statuses and the console are the shell's; by their old paths too.
pub use crate::shell::{console, exit};

/// `--optimizer`, `--observer` and `--simulation`: the libraries that `rt-runner check` and
/// `rt-runner bench` take besides their model options (flattened into their arguments, so
/// that the argument ids stay `optimizer`, `observer` and `simulation`).
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct LibraryArgs {
    /// The optimizer library.
    #[arg(long, value_name = "PATH")]
    pub optimizer: Option<PathBuf>,
    /// The observer library.
    #[arg(long, value_name = "PATH")]
    pub observer: Option<PathBuf>,
    /// The simulation or application library.
    #[arg(long, value_name = "PATH")]
    pub simulation: Option<PathBuf>,
}
