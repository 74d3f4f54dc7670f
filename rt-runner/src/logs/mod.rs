//! The log files a run writes, off the RT thread: the logger thread that drains the ring
//! ([`drain`]) into the [`logger::Logger`], which hands each record to the run's files
//! ([`outputs`], each a chunked [`file::LogFile`]) and to the control socket's live tap
//! ([`live`]); GEMS's trace files and their `%g` formatting ([`trace`], [`gfmt`]),
//! `trace.csv`, `timing.csv` and `events.csv` ([`trace_csv`], [`timing_csv`], [`events_csv`]),
//! the logger's look at the RT thread's scheduling during the run ([`rt_drift`]), and
//! `[record]`'s selection, decimation, capture windows, budget and streamed KPIs
//! ([`record`]).

pub mod csvfmt;
pub mod drain;
pub mod events_csv;
pub mod file;
pub mod gfmt;
pub mod live;
pub mod logger;
pub mod outputs;
pub mod record;
pub mod rt_drift;
pub mod timing_csv;
pub mod trace;
pub mod trace_csv;
