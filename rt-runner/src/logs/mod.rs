//! The log files a run writes, off the RT thread: the logger thread that drains the ring, GEMS's
//! trace files and their `%g` formatting, trace.csv / timing.csv, and the logger's look at the RT
//! thread's scheduling during the run.

pub mod csvfmt;
pub mod events_csv;
pub mod gfmt;
pub mod live;
pub mod logger;
pub mod rt_drift;
pub mod trace;
pub mod trace_csv;
