//! The SimulationApplication interface's instance.

use std::ffi::c_int;
use std::sync::Arc;

use super::model::count;
use super::{CallError, Handle, SimulationApi};
use crate::guard::Guarded;

/// A simulation or application instance.
#[derive(Debug)]
pub struct Simulation {
    api: Arc<SimulationApi>,
    handle: Handle,
}

impl Simulation {
    /// Calls `createSimApp` (no `initSimApp` yet).
    pub fn create(api: &Arc<SimulationApi>) -> Self {
        let _call = api.library().calling("createSimApp");
        // SAFETY: createSimApp takes no arguments; NULL is a valid handle.
        let handle = unsafe { (api.create)() };
        Simulation {
            api: api.clone(),
            handle,
        }
    }

    /// The interface table.
    pub fn api(&self) -> &Arc<SimulationApi> {
        &self.api
    }

    /// The raw handle.
    pub fn handle(&self) -> Handle {
        self.handle
    }

    /// `initSimApp`.
    pub fn init(&mut self) {
        let _call = self.api.library().calling("initSimApp");
        // SAFETY: the handle came from this library's createSimApp.
        unsafe { (self.api.init)(self.handle) }
    }

    /// `getSimStateCount`.
    pub fn state_count(&self) -> usize {
        count(
            self.api.library(),
            "getSimStateCount",
            self.api.state_count,
            self.handle,
        )
    }

    /// `getSimParameterCount`.
    pub fn parameter_count(&self) -> usize {
        count(
            self.api.library(),
            "getSimParameterCount",
            self.api.parameter_count,
            self.handle,
        )
    }

    /// `makeSimStep(ucur) -> meascur, pcur`.
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn step(&mut self, ucur: &Guarded, meas: &mut Guarded, params: &mut Guarded) -> c_int {
        // SAFETY: the vectors are preallocated from the agreed counts (nu, ny, np), each a
        // valid pointer with a guard zone behind it, also when empty.
        unsafe {
            (self.api.step)(
                self.handle,
                ucur.as_ptr(),
                meas.as_mut_ptr(),
                params.as_mut_ptr(),
            )
        }
    }

    /// `getTrueStates`; `Err` when the function is absent. A code of 1 means "not available".
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn true_states(&mut self, x: &mut Guarded) -> Result<c_int, CallError> {
        let f = self
            .api
            .true_states
            .ok_or(CallError::Unsupported("getTrueStates"))?;
        // SAFETY: the vector holds getSimStateCount values and a guard zone.
        Ok(unsafe { f(self.handle, x.as_mut_ptr()) })
    }

    /// `getTrueParameters`; `Err` when absent. A code of 1 means "not available".
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn true_parameters(&mut self, p: &mut Guarded) -> Result<c_int, CallError> {
        let f = self
            .api
            .true_parameters
            .ok_or(CallError::Unsupported("getTrueParameters"))?;
        // SAFETY: the vector holds getSimParameterCount values and a guard zone.
        Ok(unsafe { f(self.handle, p.as_mut_ptr()) })
    }
}

impl Drop for Simulation {
    fn drop(&mut self) {
        // SAFETY: the handle came from this library's createSimApp and is freed once.
        unsafe { (self.api.free)(self.handle) }
    }
}

// SAFETY: see the Send impl of Optimizer: handles are used from one thread at a time.
unsafe impl Send for Simulation {}
