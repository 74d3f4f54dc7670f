//! The EMBOCON C ABI and the plugin loader: the only module of this crate that talks to C.
//!
//! Each library is opened once with `RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE` and every function
//! of its interface is resolved from that library's own handle into a typed table
//! ([`ModelApi`], [`OptimizerApi`], [`ObserverApi`], [`SimulationApi`]). A missing function
//! that the cycle needs fails the load with a [`LoadError::MissingSymbol`] naming the library
//! path and the symbol; a missing optional function is recorded in the table's `missing` list
//! and every call through it is skipped or reported as [`CallError::Unsupported`]. No code
//! path calls through a null function pointer.
//!
//! `RTLD_LOCAL` matters: GEMS-era optimizer and observer libraries carry their own copy of the
//! model functions, so the same symbol names exist in several loaded libraries. `RTLD_NODELETE`
//! keeps a library mapped after it is closed, so a plugin's thread-local destructors or atexit
//! handlers never jump into unmapped code.
//!
//! Handles are opaque: NULL is a valid handle (the public crane example's `createModel`
//! returns 0), so nothing here treats a NULL handle as a failure.

mod estimator;
pub mod ext;
mod library;
mod model;
mod names;
mod simulation;
mod tables;

use std::ffi::{c_uint, c_void};
use std::fmt;

pub use estimator::{Context, Observer, Optimizer};
pub use library::{exports_instead, LoadError, LoadedLibrary, Located};
pub use model::{Model, ModelCounts};
pub use names::{name_or_default, sanitize_name, ChangedName, NameFnRef, NameKind, Names, RawName};
pub use simulation::Simulation;
pub use tables::{ModelApi, ObserverApi, OptimizerApi, SimulationApi};

/// `emb_size_type` of the C interfaces.
pub type EmbSize = c_uint;
/// `emb_handle` of the C interfaces: opaque, and NULL is a valid value.
pub type Handle = *mut c_void;

/// The role a library plays in a run; it names the library in every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// The model shared by the optimizer and the observer.
    Model,
    /// The optimizer's model in two-model mode.
    OptimizerModel,
    /// The observer's model in two-model mode.
    ObserverModel,
    /// The optimizer.
    Optimizer,
    /// The observer.
    Observer,
    /// The simulation or application (the plant).
    Simulation,
}

impl Role {
    /// The role's name as used in messages, config keys and `report.json`.
    pub fn key(self) -> &'static str {
        match self {
            Role::Model => "model",
            Role::OptimizerModel => "optimizer_model",
            Role::ObserverModel => "observer_model",
            Role::Optimizer => "optimizer",
            Role::Observer => "observer",
            Role::Simulation => "simulation",
        }
    }
}

impl Role {
    /// The role's name in sentences (`optimizer model`).
    pub fn name(self) -> &'static str {
        match self {
            Role::Model => "model",
            Role::OptimizerModel => "optimizer model",
            Role::ObserverModel => "observer model",
            Role::Optimizer => "optimizer",
            Role::Observer => "observer",
            Role::Simulation => "simulation",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One of the four EMBOCON interfaces a library can export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Interface {
    /// The Model interface (specification 5.2).
    Model,
    /// The Optimizer interface (specification 5.3).
    Optimizer,
    /// The Observer interface (specification 5.4).
    Observer,
    /// The SimulationApplication interface (specification 5.5).
    Simulation,
}

impl Interface {
    /// All four, in the specification's order.
    pub const ALL: [Interface; 4] = [
        Interface::Model,
        Interface::Optimizer,
        Interface::Observer,
        Interface::Simulation,
    ];

    /// The interface's name in the specification (`SimulationApplication`).
    pub fn name(self) -> &'static str {
        match self {
            Interface::Model => "Model",
            Interface::Optimizer => "Optimizer",
            Interface::Observer => "Observer",
            Interface::Simulation => "SimulationApplication",
        }
    }

    /// The functions a library needs to export to be used as this interface.
    pub fn required(self) -> &'static [&'static str] {
        match self {
            Interface::Model => ModelApi::REQUIRED,
            Interface::Optimizer => OptimizerApi::REQUIRED,
            Interface::Observer => ObserverApi::REQUIRED,
            Interface::Simulation => SimulationApi::REQUIRED,
        }
    }
}

impl fmt::Display for Interface {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Role {
    /// The interface a library in this role must export.
    pub fn interface(self) -> Interface {
        match self {
            Role::Model | Role::OptimizerModel | Role::ObserverModel => Interface::Model,
            Role::Optimizer => Interface::Optimizer,
            Role::Observer => Interface::Observer,
            Role::Simulation => Interface::Simulation,
        }
    }
}

/// A call to an optional function the library does not export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CallError {
    /// The function is absent from the library; nothing was called.
    Unsupported(&'static str),
}
