//! The command line around the subcommands: GEMS 0.32's forms, the console's messages and the
//! exit codes.

pub mod console;
pub mod exit;
pub mod gems;
