//! The offline subcommands, one small module each: they parse their arguments and call into
//! the `rt-offline` crate, where the work lives.

pub mod campaign;
pub mod db;
