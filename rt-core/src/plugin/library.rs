//! Opening a library and resolving its symbols: `dlopen` with the flags the crate's doc names,
//! the file it names, and why a load failed.

use std::ffi::{c_char, c_int, c_void};
use std::fmt;
use std::path::{Path, PathBuf};

use libloading::os::unix::{Library, RTLD_LOCAL, RTLD_NOW};

use super::{Interface, Role};
use crate::os::crash;

/// `RTLD_NODELETE` from `<dlfcn.h>` (glibc and musl agree on the value).
const RTLD_NODELETE: c_int = 0x01000;

/// Where a library's file is: the absolute path that a load error and `report.json` name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Located {
    /// A path (with a `/`, or a bare name that exists in the current folder), made absolute
    /// with symbolic links resolved where it exists.
    File(PathBuf),
    /// A bare name left to the dynamic loader's search (as in GEMS): the file it found, or
    /// `None` when it found none (or cannot say).
    Search(Option<PathBuf>),
}

impl Located {
    /// The absolute path, if known.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Located::File(p) | Located::Search(Some(p)) => Some(p),
            Located::Search(None) => None,
        }
    }

    /// The absolute path, and for a bare name what it was and that the loader searched.
    pub fn describe(&self, given: &Path) -> String {
        match self {
            Located::File(p) => p.display().to_string(),
            Located::Search(Some(p)) => format!(
                "{} ({}, from the dynamic loader's search)",
                p.display(),
                given.display()
            ),
            Located::Search(None) => format!(
                "{} (a bare name, for the dynamic loader's search)",
                given.display()
            ),
        }
    }
}

/// Why a library could not be loaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LoadError {
    /// `dlopen` failed (missing file, directory, not an ELF library, unresolved dependency...).
    Open {
        /// The library's role.
        role: Role,
        /// The path as given.
        path: PathBuf,
        /// Where its file is.
        located: Located,
        /// The dynamic loader's reason.
        reason: String,
    },
    /// A function the cycle needs is not exported by the library.
    MissingSymbol {
        /// The library's role.
        role: Role,
        /// The path as given.
        path: PathBuf,
        /// Where its file is.
        located: Located,
        /// The C symbol.
        symbol: &'static str,
        /// The interfaces the library does export completely (a library given in the wrong
        /// role).
        exports: Vec<Interface>,
    },
}

impl LoadError {
    /// The library's role.
    pub fn role(&self) -> Role {
        match self {
            LoadError::Open { role, .. } | LoadError::MissingSymbol { role, .. } => *role,
        }
    }

    /// `{role} library {path}`, with the absolute path of the library's file.
    pub fn library(&self) -> String {
        let (role, path, located) = match self {
            LoadError::Open {
                role,
                path,
                located,
                ..
            }
            | LoadError::MissingSymbol {
                role,
                path,
                located,
                ..
            } => (role, path, located),
        };
        format!("{role} library {}", located.describe(path))
    }
}

/// `it exports the Model interface instead` (a library given in the wrong role); `None`
/// when it exports none of the four.
pub fn exports_instead(exports: &[Interface]) -> Option<String> {
    let names: Vec<&str> = exports.iter().map(|i| i.name()).collect();
    match names.as_slice() {
        [] => None,
        [one] => Some(format!("it exports the {one} interface instead")),
        [init @ .., last] => Some(format!(
            "it exports the {} and {last} interfaces instead",
            init.join(", ")
        )),
    }
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let library = self.library();
        match self {
            LoadError::Open { reason, .. } => write!(f, "cannot load {library}: {reason}"),
            LoadError::MissingSymbol {
                symbol, exports, ..
            } => {
                write!(
                    f,
                    "cannot load {library}: required function {symbol} is missing"
                )?;
                match exports_instead(exports) {
                    Some(hint) => write!(f, "; {hint}"),
                    None => Ok(()),
                }
            }
        }
    }
}

impl std::error::Error for LoadError {}

/// A loaded shared library, kept alive as long as any table or instance made from it.
#[derive(Debug)]
pub struct LoadedLibrary {
    role: Role,
    path: PathBuf,
    located: Located,
    _lib: Library,
}

impl LoadedLibrary {
    /// Opens `path` with `RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE`, running its constructors.
    ///
    /// A path without a slash that names an existing file is opened as `./path`, so that it
    /// is never looked up on the system library path by accident.
    pub fn open(role: Role, path: &Path) -> Result<Self, LoadError> {
        let lookup = if !path.as_os_str().as_encoded_bytes().contains(&b'/') && path.exists() {
            Path::new(".").join(path)
        } else {
            path.to_path_buf()
        };
        let is_path = lookup.as_os_str().as_encoded_bytes().contains(&b'/');
        // A path: the file it names. A bare name: where dlopen's own search finds it.
        let located = if is_path {
            Located::File(
                std::fs::canonicalize(&lookup)
                    .or_else(|_| std::path::absolute(&lookup))
                    .unwrap_or_else(|_| lookup.clone()),
            )
        } else {
            Located::Search(None)
        };
        let open_err = |reason: String| LoadError::Open {
            role,
            path: path.to_path_buf(),
            located: located.clone(),
            reason,
        };
        // A path (not a bare name for dlopen's own search) must be a regular file: dlopen of
        // a FIFO blocks forever, and a device or a socket is never a library.
        if is_path {
            regular_file(&lookup).map_err(open_err)?;
        }
        let _constructors =
            crash::plugin_call(crash::Phase::Loading, role.name(), path, "its constructor");
        // SAFETY: dlopen runs the library's constructors; loading third-party plugin code is
        // the purpose of this executive and happens during setup, before any RT priority.
        let lib = unsafe { Library::open(Some(&lookup), RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE) }
            .map_err(|e| open_err(loader_reason(&e, &lookup)))?;
        let (lib, located) = match located {
            Located::Search(None) => {
                let raw = lib.into_raw();
                let found = loaded_file(raw);
                // SAFETY: `raw` is the handle that `into_raw` just took out of a Library;
                // nothing else owns it.
                (unsafe { Library::from_raw(raw) }, Located::Search(found))
            }
            file => (lib, file),
        };
        Ok(LoadedLibrary {
            role,
            path: path.to_path_buf(),
            located,
            _lib: lib,
        })
    }

    /// The path as given by the user.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where the library's file is.
    pub fn located(&self) -> &Located {
        &self.located
    }

    /// The interfaces whose required functions the library all exports.
    pub fn interfaces(&self) -> Vec<Interface> {
        Interface::ALL
            .into_iter()
            .filter(|i| {
                i.required()
                    .iter()
                    .all(|name| self.symbol::<*mut c_void>(name).is_some())
            })
            .collect()
    }

    /// Marks a setup call of `function` in this library as in flight until the guard is
    /// dropped, for the flight recorder and the exit handler (see [`crash`]).
    pub fn calling(&self, function: &'static str) -> crash::PluginCall<'_> {
        crash::plugin_call(crash::Phase::Setup, self.role.name(), &self.path, function)
    }

    /// The role the library was loaded for.
    pub fn role(&self) -> Role {
        self.role
    }

    /// Resolves `name` from this library's own handle.
    pub(super) fn symbol<T: Copy>(&self, name: &'static str) -> Option<T> {
        debug_assert_eq!(std::mem::size_of::<T>(), std::mem::size_of::<*mut c_void>());
        // SAFETY: every caller instantiates T with the `unsafe extern "C" fn` type that the
        // EMBOCON specification gives for `name` (pointer-sized, checked above), and a NULL
        // address is rejected before it becomes a function pointer; the pointer is only called
        // through that type.
        // The Library outlives the pointer: tables hold an Arc to this LoadedLibrary, and
        // RTLD_NODELETE keeps the code mapped even after dlclose.
        unsafe {
            let raw: *mut c_void = *self._lib.get::<*mut c_void>(name.as_bytes()).ok()?;
            // A symbol can resolve to address 0 (an absolute symbol): that is no function.
            if raw.is_null() {
                return None;
            }
            Some(std::mem::transmute_copy::<*mut c_void, T>(&raw))
        }
    }
}

/// The file the dynamic loader opened for `handle` (`l_name` of its `link_map`), where glibc
/// can say.
fn loaded_file(handle: *mut c_void) -> Option<PathBuf> {
    #[cfg(target_env = "gnu")]
    {
        use std::os::unix::ffi::OsStrExt;
        /// The first two fields of glibc's `struct link_map` (`<link.h>`), which are public.
        #[repr(C)]
        struct LinkMapHead {
            l_addr: usize,
            l_name: *const c_char,
        }
        let mut map: *const LinkMapHead = std::ptr::null();
        // SAFETY: `handle` is a live dlopen handle; RTLD_DI_LINKMAP stores a `struct
        // link_map *` into the pointer it is given, which is `map`.
        let rc = unsafe {
            libc::dlinfo(
                handle,
                libc::RTLD_DI_LINKMAP,
                (&mut map as *mut *const LinkMapHead).cast(),
            )
        };
        if rc != 0 || map.is_null() {
            return None;
        }
        // SAFETY: `map` points at the loader's link_map for this handle, which lives as long
        // as the library (RTLD_NODELETE: for the process); its head is the layout above.
        let name = unsafe { (*map).l_name };
        if name.is_null() {
            return None;
        }
        // SAFETY: l_name is a NUL-terminated string owned by the loader, as long-lived.
        let bytes = unsafe { std::ffi::CStr::from_ptr(name) }.to_bytes();
        (!bytes.is_empty()).then(|| PathBuf::from(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(target_env = "gnu"))]
    {
        let _ = handle;
        None
    }
}

/// Checks that `path` is a regular file without blocking: `open(O_RDONLY | O_NONBLOCK)` (a
/// FIFO with no writer opens at once), then `fstat` on what was opened. The reason names
/// what the path is instead.
fn regular_file(path: &Path) -> Result<(), String> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let kind = |t: std::fs::FileType| {
        if t.is_dir() {
            "a directory"
        } else if t.is_fifo() {
            "a FIFO"
        } else if t.is_socket() {
            "a socket"
        } else if t.is_char_device() {
            "a character device"
        } else if t.is_block_device() {
            "a block device"
        } else {
            "of another type"
        }
    };
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path);
    let meta = match file {
        Ok(f) => f.metadata(),
        // A socket cannot be opened (ENXIO); say what it is if it can be told.
        Err(e) => match std::fs::metadata(path) {
            Ok(m) if !m.is_file() => Ok(m),
            _ => return Err(e.to_string()),
        },
    }
    .map_err(|e| e.to_string())?;
    if meta.is_file() {
        Ok(())
    } else {
        Err(format!("is {}, not a regular file", kind(meta.file_type())))
    }
}

/// The dynamic loader's message without the repeated path prefix.
fn loader_reason(e: &libloading::Error, path: &Path) -> String {
    let text = match e {
        libloading::Error::DlOpen { source } => source.to_string(),
        other => other.to_string(),
    };
    let prefix = format!("{}: ", path.display());
    text.strip_prefix(&prefix).unwrap_or(&text).to_string()
}
