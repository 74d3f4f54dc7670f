//! The process's surface toward its shell, below every other room: the exit statuses and
//! the one-line errors they carry ([`exit`]), and what goes to stdout and stderr
//! ([`console`]: the warnings, the summary, a failed write noticed once).

pub mod console;
pub mod exit;
