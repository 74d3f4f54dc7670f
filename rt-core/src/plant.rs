//! The plant of a run, chosen at setup: a SimulationApplication library in this process, or
//! a plant reached over UDP ([`crate::udp`]). The cycle calls both the same way.

use std::ffi::c_int;

use crate::guard::Guarded;
use crate::plugin::{CallError, Simulation};
use crate::udp::{IoStats, IoStep, UdpPlant};

/// The simulation or application of a run.
#[derive(Debug)]
pub enum Plant {
    /// A SimulationApplication library loaded into this process.
    Library(Simulation),
    /// A plant in another process or on another machine, over UDP.
    Udp(Box<UdpPlant>),
}

impl Plant {
    /// One step: `makeSimStep(ucur) -> meascur, pcur`, or one request and its reply.
    /// `step` is the cycle's step, sent in the request.
    ///
    /// # Real-time
    /// A library: one indirect call into the plugin. UDP: what [`UdpPlant::step`] does (one
    /// `sendto`, `recvfrom`s and `ppoll`s bounded by the timeout). No allocation or lock.
    #[inline]
    pub fn step(&mut self, step: u64, u: &Guarded, y: &mut Guarded, p: &mut Guarded) -> IoStep {
        match self {
            Plant::Library(s) => IoStep::Reply(s.step(u, y, p)),
            Plant::Udp(n) => n.step(step, u, y, p),
        }
    }

    /// `getTrueStates`, or the true states of the last reply.
    ///
    /// # Real-time
    /// One plugin call, or a slice copy.
    #[inline]
    pub fn true_states(&mut self, x: &mut Guarded) -> Result<c_int, CallError> {
        match self {
            Plant::Library(s) => s.true_states(x),
            Plant::Udp(n) => n.true_states(x).map_err(CallError::Unsupported),
        }
    }

    /// `getTrueParameters`, or the true parameters of the last reply.
    ///
    /// # Real-time
    /// One plugin call, or a slice copy.
    #[inline]
    pub fn true_parameters(&mut self, p: &mut Guarded) -> Result<c_int, CallError> {
        match self {
            Plant::Library(s) => s.true_parameters(p),
            Plant::Udp(n) => n.true_parameters(p).map_err(CallError::Unsupported),
        }
    }

    /// The last step's round trip in ns: 0 in this process, [`crate::ring::IO_TIMEOUT`]
    /// after a timeout.
    ///
    /// # Real-time
    /// A field read.
    #[inline]
    pub fn last_rtt_ns(&self) -> u32 {
        match self {
            Plant::Library(_) => 0,
            Plant::Udp(n) => n.last_rtt_ns(),
        }
    }

    /// The network counters and round trips of a plant over UDP.
    pub fn io_stats(&self) -> Option<&IoStats> {
        match self {
            Plant::Library(_) => None,
            Plant::Udp(n) => Some(n.stats()),
        }
    }
}
