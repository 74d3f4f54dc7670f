//! The FMU's log: the state the C logger callbacks (`c/log_shim.c`) write into.
//!
//! One [`Log`] per FMU instance, allocated at create time; its address is the
//! `componentEnvironment` (FMI 2) or `instanceEnvironment` (FMI 3) the FMU passes back to
//! the logger. While printing (create, free) each message is one stderr line naming the
//! FMU; during steps messages are counted and a warning or worse is kept in a
//! preallocated buffer, never printed.
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_ulong, c_void, CStr};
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
pub struct Log(NonNull<LogState>);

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
        Log(NonNull::from(Box::leak(state)))
    }

    /// The environment pointer handed to the FMU.
    pub fn env(&self) -> *mut c_void {
        self.0.as_ptr().cast()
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
        unsafe { (*self.0.as_ptr()).printing = c_int::from(on) };
    }

    /// Forgets the last kept message, before a call whose message an error should name.
    ///
    /// # Real-time
    /// One store.
    pub fn clear_last(&mut self) {
        // SAFETY: as in `set_printing`.
        unsafe { (*self.0.as_ptr()).last[0] = 0 };
    }

    /// Messages received so far.
    #[allow(clippy::useless_conversion)] // c_ulong is u64 on 64-bit Linux only
    pub fn count(&self) -> u64 {
        // SAFETY: as in `set_printing`.
        u64::from(unsafe { (*self.0.as_ptr()).count })
    }

    /// The last message of status warning or worse (or any, while printing); empty if
    /// none since [`Log::clear_last`].
    pub fn last(&self) -> String {
        // SAFETY: `last` is NUL-terminated: zeroed at creation, and the shim writes it with
        // (v)snprintf, which always terminates within the buffer's size.
        let s = unsafe { CStr::from_ptr((*self.0.as_ptr()).last.as_ptr()) };
        s.to_string_lossy().into_owned()
    }
}

impl Drop for Log {
    fn drop(&mut self) {
        // SAFETY: allocated by `Box::new` in `new` and leaked there; freed once, here.
        drop(unsafe { Box::from_raw(self.0.as_ptr()) });
    }
}
