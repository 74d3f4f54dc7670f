//! `[tune]`: the parameters a host may change while the run runs, through the control
//! socket's `set` ([`crate::run::control`]).
//!
//! ```toml
//! [tune]
//! allow = ["optimizer.parameters.q_cart_pos", "optimizer.parameters.setpoint_cart_pos"]
//! limits = { "optimizer.parameters.q_cart_pos" = [1.0, 500.0] }
//! ```
//!
//! Without `[tune]` nothing is tunable.

use std::time::Duration;

use serde_json::{Map, Value};

/// A refused change: its code (409, 422) and its one line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    /// The HTTP-like status.
    pub code: u16,
    /// What was refused and why.
    pub error: String,
}

/// A validated change, ready for the RT thread.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    values: Vec<(String, f64)>,
}

/// The control socket's end of the run's tunable parameters.
#[derive(Debug, Default)]
pub struct TuneHandle {}

impl TuneHandle {
    /// Nothing tunable.
    pub fn none() -> Self {
        TuneHandle {}
    }

    /// `status`'s `tunable`: each name with its value and limits.
    pub fn describe(&self) -> Map<String, Value> {
        Map::new()
    }

    /// Checks a change: every name allowed, every value finite and within its limits.
    pub fn validate(&self, changes: &[(String, f64)]) -> Result<Change, Refused> {
        let (name, _) = &changes[0];
        Err(Refused {
            code: 422,
            error: format!("{name}: not tunable (the run file's [tune] allow does not name it)"),
        })
    }

    /// Hands `change` to the RT thread and waits until it is applied and logged; returns its
    /// step. Gives up after `timeout` or when `ended` says the run is over.
    pub fn apply(
        &self,
        change: Change,
        _timeout: Duration,
        _ended: impl Fn() -> bool,
    ) -> Result<u64, Refused> {
        Err(Refused {
            code: 409,
            error: format!("cannot apply {} changes", change.values.len()),
        })
    }
}
