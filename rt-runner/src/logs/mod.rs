//! The log files a run writes, off the RT thread: the logger thread that drains the ring, GEMS's
//! trace files and their `%g` formatting, and trace.csv / timing.csv.

pub mod csvfmt;
pub mod events_csv;
pub mod gfmt;
pub mod logger;
pub mod trace;
pub mod trace_csv;
