//! rt-core: the EMBOCON plugin ABI, the loader, setup, the real-time supervisor cycle and its
//! timing. No file I/O and no printing: the `rt-runner` binary does those.
//!
//! - [`plugin`]: the C ABI, `dlopen` and the typed function tables (all FFI lives here).
//! - [`supervisor`]: setup per specification chapter 6: instances, count checks, names,
//!   buffers, initial state.
//! - [`cycle`]: the RT path, readable top to bottom.
//! - [`events`]: scenario events, parameter setters applied between cycles.
//! - [`host_changes`]: a host's parameter changes while the run runs, applied the same way.
//! - [`rates`]: multi-rate cycles: a slower optimizer or observer, inline or on its own
//!   thread, and the lock-free hand-over between the rates.
//! - [`guard`]: guard zones behind every vector handed to a plugin, and their checks.
//! - [`ring`]: the lock-free record ring from the RT thread to the logger.
//! - [`os`]: clocks, sleeps, scheduling, affinity, memory locking, signal masks.
//!
//! ```no_run
//! use rt_core::supervisor::{Libraries, PluginPaths, Supervisor, InitialMeasurement};
//! use std::path::Path;
//! let paths = PluginPaths::single(
//!     Path::new("./libdi_model.so"),
//!     Path::new("./libdi_opt.so"),
//!     Path::new("./libdi_obs.so"),
//!     Path::new("./libdi_sim.so"),
//! );
//! let libs = Libraries::load(&paths)?;
//! let mut sup = Supervisor::new(libs)?;
//! sup.initialize(InitialMeasurement::SimStep)?;
//! println!("{} states", sup.counts.states);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod cycle;
pub mod events;
pub mod guard;
pub mod host_changes;
pub mod os;
pub mod plugin;
pub mod rates;
pub mod ring;
pub mod supervisor;
