//! One module per subcommand: each parses its arguments and calls into the library modules
//! (or, for the offline subcommands `campaign` and `db`, the `rt-offline` crate) that do the
//! work.

pub mod campaign;
pub mod compare;
pub mod db;
pub mod doctor;
pub mod netfault;
pub mod plant;
pub mod remote;
pub mod serve;
