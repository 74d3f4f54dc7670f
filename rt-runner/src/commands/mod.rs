//! One module per subcommand: each parses its arguments and calls into the library modules
//! that do the work.

pub mod doctor;
