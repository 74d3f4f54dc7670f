//! What the FMI 2.0 and FMI 3.0 instances ([`crate::fmi2`], [`crate::fmi3`]) do alike:
//! load the binary, resolve its functions (collecting the missing ones for one line),
//! check a returned status, and call a function that a role may not have resolved.
#![allow(unsafe_code)]

use std::ffi::c_int;
use std::path::Path;

use libloading::os::unix::Library;

use crate::api::{Fail, Res};
use crate::log::Log;

/// `Ok` for `OK` and `Warning` (status 0 and 1), else the failure naming `func`.
///
/// # Real-time
/// A comparison; no allocation.
pub fn check(func: &'static str, status: c_int) -> Res {
    if status <= 1 {
        Ok(())
    } else {
        Err(Fail { func, status })
    }
}

/// `Some(f)`, or the failure "function missing" (status -1) naming `func`.
///
/// # Real-time
/// A match; no allocation.
pub fn need<T: Copy>(f: Option<T>, func: &'static str) -> Res<T> {
    f.ok_or(Fail { func, status: -1 })
}

/// Loads an FMU's binary `RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE`.
pub fn load(binary: &Path) -> Result<Library, String> {
    // SAFETY: loading a library runs its constructors; an FMU's binary is trusted code the
    // user chose to run, as every plugin is.
    unsafe {
        Library::open(
            Some(binary),
            libc::RTLD_NOW | libc::RTLD_LOCAL | libc::RTLD_NODELETE,
        )
    }
    .map_err(|e| format!("cannot load its binary: {e}"))
}

/// Resolves the functions of one loaded binary and remembers the ones it lacks.
pub struct Symbols<'a> {
    lib: &'a Library,
    missing: Vec<&'static str>,
}

impl<'a> Symbols<'a> {
    /// Resolves from `lib`.
    pub fn new(lib: &'a Library) -> Symbols<'a> {
        Symbols {
            lib,
            missing: Vec::new(),
        }
    }

    /// The function `name` if `needed` (a missing one is remembered), else `None`.
    ///
    /// # Safety
    /// `T` must be the C type of the function `name` in the FMI standard. The pointer stays
    /// valid while the library is loaded: the instance keeps it.
    pub unsafe fn get<T: Copy>(&mut self, needed: bool, name: &'static str) -> Option<T> {
        if !needed {
            return None;
        }
        let c = format!("{name}\0");
        // SAFETY: the caller guarantees `T`; the pointer is copied out.
        match unsafe { self.lib.get::<T>(c.as_bytes()) } {
            Ok(s) => Some(*s),
            Err(_) => {
                self.missing.push(name);
                None
            }
        }
    }

    /// The line "its binary lacks ..., which FMI `version` `role` needs".
    pub fn lacks(&self, version: &str, role: &str) -> String {
        format!(
            "its binary lacks {}, which FMI {version} {role} needs",
            self.missing.join(", ")
        )
    }

    /// `Err` with [`Symbols::lacks`] if a needed function is missing.
    pub fn complete(&self, version: &str, role: &str) -> Result<(), String> {
        if self.missing.is_empty() {
            Ok(())
        } else {
            Err(self.lacks(version, role))
        }
    }
}

/// The line for an instantiate function `func` that returned NULL, with the FMU's last
/// log message if it gave one.
pub fn instantiate_failed(func: &str, log: &Log) -> String {
    let msg = log.last();
    if msg.is_empty() {
        format!("{func} returned NULL")
    } else {
        format!("{func} returned NULL: {msg}")
    }
}

/// `fmi_call!(f, "fmiXName"(args...))` calls the resolved function `f` and checks its
/// status; `fmi_call!(optional f, "fmiXName"(args...))` first turns an unresolved `f`
/// (an `Option`) into the failure "missing".
///
/// Every use passes the live instance handle first and, for each pointer, the length of
/// the same slice (or a local the call may write): what the FMI standard asks of a call.
macro_rules! fmi_call {
    (optional $f:expr, $name:literal ( $($arg:expr),* $(,)? )) => {{
        let f = $crate::call::need($f, $name)?;
        $crate::call::fmi_call!(f, $name($($arg),*))
    }};
    ($f:expr, $name:literal ( $($arg:expr),* $(,)? )) => {
        // SAFETY: `$f` was resolved with the standard's C type of `$name`; the instance
        // handle is live (freed only in `Drop`) and every pointer argument comes with the
        // length of its slice, or points to a local the call may write.
        $crate::call::check($name, unsafe { ($f)($($arg),*) })
    };
}
pub(crate) use fmi_call;

/// `sym!(symbols, needed, "fmiXName")`: [`Symbols::get`] with the type annotated on the
/// left of the `let`.
macro_rules! sym {
    ($syms:ident, $needed:expr, $name:literal) => {
        // SAFETY: the annotated type on the left of each use is the standard's type of
        // the function `$name`.
        unsafe { $syms.get($needed, $name) }
    };
}
pub(crate) use sym;
