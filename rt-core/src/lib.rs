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
//! - [`settings`]: the loop's settings ([`cycle::LoopConfig`] and its policies).
//! - [`status`]: what the RT threads publish ([`cycle::Status`]) and why a run stopped
//!   ([`cycle::StopReason`]).
//! - [`setter`]: the parameter setters an event can call.
//! - [`noise`]: seeded measurement noise.
//! - [`guard`]: guard zones behind every vector handed to a plugin, and their checks.
//! - [`ring`]: the lock-free record ring from the RT thread to the logger.
//! - [`plant`]: the plant of a run: a library in this process or [`udp`], a plant over UDP.
//! - [`udp`]: the executive's side of the UDP plant protocol (the `embocon-udp` crate).
//! - [`os`]: clocks, sleeps, scheduling, affinity, memory locking, signal masks.
//!
//! The modules import one way, each only from those below it (`A → B`: A uses B):
//! - `cycle` → `host_changes`, `rates`, `events`, `supervisor`, `udp`, `os`, `status`, `settings`,
//!   `ring`, `guard`, `noise`
//! - `host_changes` → `events`, `supervisor`, `os`, `status`, `setter`, `ring`, `guard`
//! - `rates` → `events`, `supervisor`, `plugin`, `os`, `status`, `settings`, `ring`, `guard`
//! - `events` → `supervisor`, `plugin`, `os`, `status`, `setter`, `ring`, `guard`
//! - `supervisor` → `plant`, `udp`, `plugin`, `ring`, `guard`, `noise`
//! - `plant` → `udp`, `plugin`, `guard`
//! - `udp` → `os`, `ring`
//! - `plugin` → `os`, `guard`
//! - `os` → `status`
//! - `status` → `ring`, `setter`, `guard`
//! - `settings` → `ring`
//! - `ring` → `setter`
//! - `setter` → `guard`
//! - `guard` and `noise` import no other module of the crate.
//!
//! The types that moved down keep their old paths as re-exports: `cycle::Status`,
//! `cycle::StopReason`, `cycle::LoopConfig` (and its policies), `cycle::Noise`,
//! `events::Setter`, `rates::RateTotals`, `rates::RateCounters`, `rates::SlowPlugin`.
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
pub mod noise;
pub mod os;
pub mod plant;
pub mod plugin;
pub mod rates;
pub mod ring;
pub mod setter;
pub mod settings;
pub mod status;
pub mod supervisor;
pub mod udp;
