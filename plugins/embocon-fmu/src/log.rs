//! The FMU's log: the state the C logger callbacks (`c/log_shim.c`) write into.
//!
//! One [`Log`] per FMU instance, allocated at create time; its address is the
//! `componentEnvironment` (FMI 2) or `instanceEnvironment` (FMI 3) the FMU passes back to
//! the logger. While printing (create, free) each message is one stderr line naming the
//! FMU; during steps messages are counted and a warning or worse is kept in a
//! preallocated buffer, never printed. Every FMI call forgets the kept message first
//! ([`Log::clear_last`], in `fmi_call!`), so that a failure quotes only what the failing call
//! logged; a failure reported later (at free) is kept aside when it happens ([`Log::keep`]).
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_ulong, c_void};
use std::ptr::NonNull;

/// Mirrors `emb_fmu_log` of `c/log_shim.c`.
#[repr(C)]
struct LogState {
    printing: c_int,
    last_status: c_int,
    count: c_ulong,
    name: [c_char; 256],
    last: [c_char; 1024],
}

extern "C" {
    /// FMI 2.0's `fmi2CallbackLogger`, C-variadic: defined in C.
    fn emb_fmu_log2(
        env: *mut c_void,
        instance: *const c_char,
        status: c_int,
        category: *const c_char,
        message: *const c_char,
        ...
    );
    /// FMI 3.0's `fmi3LogMessageCallback`.
    fn emb_fmu_log3(
        env: *mut c_void,
        status: c_int,
        category: *const c_char,
        message: *const c_char,
    );
}

/// The logger state of one instance. Owns its allocation; the FMU only holds its address
/// while the instance lives (the instance is freed before the `Log`).
pub struct Log {
    state: NonNull<LogState>,
    /// The message of a failure reported later, NUL-terminated ([`Log::keep`]).
    kept: Box<[c_char; 1024]>,
}

// SAFETY: the state is plain data reached only through `&self`/`&mut self` of the one
// owner, or by the FMU's logger during a call the owner makes; moving it to another
// thread moves that ownership.
unsafe impl Send for Log {}

impl Log {
    /// A log printing on, naming the FMU `name` in its lines.
    pub fn new(name: &str) -> Log {
        let mut state = Box::new(LogState {
            printing: 1,
            last_status: 0,
            count: 0,
            name: [0; 256],
            last: [0; 1024],
        });
        for (d, s) in state.name.iter_mut().zip(name.bytes().take(255)) {
            *d = s as c_char;
        }
        Log {
            state: NonNull::from(Box::leak(state)),
            kept: Box::new([0; 1024]),
        }
    }

    /// The environment pointer handed to the FMU.
    pub fn env(&self) -> *mut c_void {
        self.state.as_ptr().cast()
    }

    /// The FMI 2 logger, as an untyped function pointer (the struct field is variadic).
    pub fn fmi2_logger() -> *const c_void {
        emb_fmu_log2 as *const c_void
    }

    /// The FMI 3 logger.
    pub fn fmi3_logger() -> super::fmi3::LogMessageCallback {
        emb_fmu_log3
    }

    /// Prints every message from now on (true) or only counts them (false).
    ///
    /// # Real-time
    /// One store.
    pub fn set_printing(&mut self, on: bool) {
        // SAFETY: we own the state; the FMU writes it only during our calls into it.
        unsafe { (*self.state.as_ptr()).printing = c_int::from(on) };
    }

    /// Forgets the last message, before each FMI call: a failure of the call then quotes
    /// only what the call logged.
    ///
    /// # Real-time
    /// One store.
    pub fn clear_last(&mut self) {
        // SAFETY: as in `set_printing`.
        unsafe { (*self.state.as_ptr()).last[0] = 0 };
    }

    /// Keeps the last message aside for a failure reported later ([`Log::kept`]): the
    /// calls made after the failure cannot replace it.
    ///
    /// # Real-time
    /// A copy of 1 KiB into a buffer allocated at create; no allocation, lock or I/O.
    pub fn keep(&mut self) {
        // SAFETY: as in `set_printing`.
        let last = unsafe { &(*self.state.as_ptr()).last };
        self.kept.copy_from_slice(last);
    }

    /// Messages received so far.
    #[allow(clippy::useless_conversion)] // c_ulong is u64 on 64-bit Linux only
    pub fn count(&self) -> u64 {
        // SAFETY: as in `set_printing`.
        u64::from(unsafe { (*self.state.as_ptr()).count })
    }

    /// The last message of status warning or worse (or any, while printing); empty if
    /// none since [`Log::clear_last`].
    pub fn last(&self) -> String {
        // SAFETY: as in `set_printing`.
        text(unsafe { &(*self.state.as_ptr()).last })
    }

    /// The message [`Log::keep`] kept; empty if none.
    pub fn kept(&self) -> String {
        text(&self.kept)
    }
}

#[cfg(test)]
impl Log {
    /// Logs `message` as an FMI 3 FMU does, through the logger it is given.
    pub fn log_as_the_fmu(&mut self, status: i32, message: &str) {
        let category = std::ffi::CString::new("test").unwrap();
        let message = std::ffi::CString::new(message).unwrap();
        self.set_printing(false);
        // SAFETY: the environment is this log's state; both strings are NUL-terminated and
        // outlive the call.
        unsafe { emb_fmu_log3(self.env(), status, category.as_ptr(), message.as_ptr()) };
    }
}

/// A message buffer's text. `last` is NUL-terminated: zeroed at creation, and the shim
/// writes it with (v)snprintf, which always terminates within the buffer's size; `kept` is a
/// copy of it.
fn text(buf: &[c_char; 1024]) -> String {
    let bytes: Vec<u8> = buf
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as u8)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

impl Drop for Log {
    fn drop(&mut self) {
        // SAFETY: allocated by `Box::new` in `new` and leaked there; freed once, here.
        drop(unsafe { Box::from_raw(self.state.as_ptr()) });
    }
}
