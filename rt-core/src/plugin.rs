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

use std::ffi::{c_char, c_int, c_uint, c_void};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::os::crash;

use libloading::os::unix::{Library, RTLD_LOCAL, RTLD_NOW};

use crate::guard::Guarded;

pub mod ext;

/// `emb_size_type` of the C interfaces.
pub type EmbSize = c_uint;
/// `emb_handle` of the C interfaces: opaque, and NULL is a valid value.
pub type Handle = *mut c_void;

/// `RTLD_NODELETE` from `<dlfcn.h>` (glibc and musl agree on the value).
const RTLD_NODELETE: c_int = 0x01000;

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

/// A call to an optional function the library does not export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CallError {
    /// The function is absent from the library; nothing was called.
    Unsupported(&'static str),
}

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
    fn symbol<T: Copy>(&self, name: &'static str) -> Option<T> {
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

/// Declares a function-pointer table: required entries fail the load, optional entries are
/// `Option`s whose absence is recorded in `missing`.
macro_rules! api_table {
    (
        $(#[$meta:meta])*
        $name:ident {
            required { $($rf:ident : $rsym:literal => $rty:ty,)* }
            optional { $($of:ident : $osym:literal => $oty:ty,)* }
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug)]
        pub struct $name {
            lib: Arc<LoadedLibrary>,
            $(pub(crate) $rf: $rty,)*
            $(pub(crate) $of: Option<$oty>,)*
            missing: Vec<&'static str>,
        }

        impl $name {
            /// Every C symbol of this interface, required ones first.
            pub const SYMBOLS: &'static [&'static str] = &[$($rsym,)* $($osym,)*];
            /// The symbols the cycle needs; a library without one of them fails to load.
            pub const REQUIRED: &'static [&'static str] = &[$($rsym,)*];

            /// Resolves the interface from `lib`'s own handle.
            pub fn resolve(lib: Arc<LoadedLibrary>) -> Result<Self, LoadError> {
                let mut missing = Vec::new();
                $(
                    let $rf = lib.symbol::<$rty>($rsym).ok_or_else(|| LoadError::MissingSymbol {
                        role: lib.role(),
                        path: lib.path().to_path_buf(),
                        located: lib.located().clone(),
                        symbol: $rsym,
                        exports: lib.interfaces(),
                    })?;
                )*
                $(
                    let $of = lib.symbol::<$oty>($osym);
                    if $of.is_none() {
                        missing.push($osym);
                    }
                )*
                Ok($name { lib, $($rf,)* $($of,)* missing })
            }

            /// Resolves the interface leniently, for the connection test only: an absent
            /// required function is recorded in `missing` like an optional one and replaced by
            /// a stub that does nothing and returns NULL, 0 or -1. The connection test asks
            /// [`Self::has`] before every call; a run never uses a table made this way.
            pub fn resolve_lenient(lib: Arc<LoadedLibrary>) -> Self {
                let mut missing = Vec::new();
                $(
                    let $rf = lib.symbol::<$rty>($rsym).unwrap_or_else(|| {
                        missing.push($rsym);
                        <$rty as Absent>::STUB
                    });
                )*
                $(
                    let $of = lib.symbol::<$oty>($osym);
                    if $of.is_none() {
                        missing.push($osym);
                    }
                )*
                $name { lib, $($rf,)* $($of,)* missing }
            }

            /// Opens `path` and resolves the interface.
            pub fn load(role: Role, path: &Path) -> Result<Arc<Self>, LoadError> {
                Ok(Arc::new(Self::resolve(Arc::new(LoadedLibrary::open(role, path)?))?))
            }

            /// The optional functions the library does not export (with
            /// [`Self::resolve_lenient`], the absent required ones too).
            pub fn missing(&self) -> &[&'static str] {
                &self.missing
            }

            /// Whether `symbol` is exported by the library.
            pub fn has(&self, symbol: &str) -> bool {
                Self::SYMBOLS.contains(&symbol) && !self.missing.contains(&symbol)
            }

            /// The library.
            pub fn library(&self) -> &LoadedLibrary {
                &self.lib
            }
        }
    };
}

type CreateFn = unsafe extern "C" fn() -> Handle;
type CreateFromModelFn = unsafe extern "C" fn(Handle) -> Handle;
type FreeFn = unsafe extern "C" fn(Handle);
type CountFn = unsafe extern "C" fn(Handle) -> EmbSize;
type StateTypeFn = unsafe extern "C" fn(Handle, *mut c_int) -> c_int;
type SetVecFn = unsafe extern "C" fn(Handle, *const f64) -> c_int;
type GetVecFn = unsafe extern "C" fn(Handle, *mut f64) -> c_int;
type InitialStateFn = unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64) -> c_int;
type DerivativesFn =
    unsafe extern "C" fn(Handle, *const f64, *const f64, *mut f64, *mut f64) -> c_int;
type NameFn = unsafe extern "C" fn(Handle, c_int, *mut c_char, usize, *mut usize) -> c_int;
type InitContextFn = unsafe extern "C" fn(Handle) -> Handle;
type CloneContextFn = unsafe extern "C" fn(Handle, Handle) -> Handle;
type FreeContextFn = unsafe extern "C" fn(Handle, Handle);
type SetModelParamFn = unsafe extern "C" fn(Handle, Handle, *const f64, *const c_int) -> c_int;
type SetUncertaintyFn =
    unsafe extern "C" fn(Handle, *const c_int, *const f64, *const f64, *const f64) -> c_int;
type SetCtxVecFn = unsafe extern "C" fn(Handle, Handle, *const f64) -> c_int;
type OptStepFn = unsafe extern "C" fn(Handle, Handle, *const f64, *const f64, *mut f64) -> c_int;
type ObsStepFn =
    unsafe extern "C" fn(Handle, Handle, *const f64, *const f64, *const f64, *mut f64) -> c_int;
type DetailsFn = unsafe extern "C" fn(
    Handle,
    Handle,
    EmbSize,
    *mut EmbSize,
    *mut f64,
    *mut f64,
    *mut f64,
) -> c_int;
type InitSimFn = unsafe extern "C" fn(Handle);
type SimStepFn = unsafe extern "C" fn(Handle, *const f64, *mut f64, *mut f64) -> c_int;

/// A stand-in for an absent required function in a table made by `resolve_lenient` (the
/// connection test): it touches nothing and returns NULL, 0 or -1, never success.
trait Absent: Copy {
    const STUB: Self;
}

macro_rules! absent_stub {
    ($($ty:ty => fn($($at:ty),*) -> $rt:ty { $ret:expr })*) => {
        $(
            impl Absent for $ty {
                const STUB: Self = {
                    extern "C" fn stub($(_: $at),*) -> $rt {
                        $ret
                    }
                    stub
                };
            }
        )*
    };
}

absent_stub! {
    CreateFn => fn() -> Handle { std::ptr::null_mut() }
    CreateFromModelFn => fn(Handle) -> Handle { std::ptr::null_mut() } // = InitContextFn
    FreeFn => fn(Handle) -> () { () } // = InitSimFn
    CountFn => fn(Handle) -> EmbSize { 0 }
    GetVecFn => fn(Handle, *mut f64) -> c_int { -1 }
    InitialStateFn => fn(Handle, *const f64, *const f64, *mut f64) -> c_int { -1 }
    FreeContextFn => fn(Handle, Handle) -> () { () }
    OptStepFn => fn(Handle, Handle, *const f64, *const f64, *mut f64) -> c_int { -1 }
    ObsStepFn => fn(Handle, Handle, *const f64, *const f64, *const f64, *mut f64) -> c_int { -1 }
    SimStepFn => fn(Handle, *const f64, *mut f64, *mut f64) -> c_int { -1 }
}

api_table! {
    /// The Model interface (specification 5.2), 15 functions.
    ModelApi {
        required {
            create: "createModel" => CreateFn,
            free: "freeModel" => FreeFn,
            parameter_count: "getParameterCount" => CountFn,
            state_count: "getStateCount" => CountFn,
            input_count: "getInputCount" => CountFn,
            output_count: "getOutputCount" => CountFn,
            initial_inputs: "getInitialInputs" => GetVecFn,
            initial_state: "getInitialState" => InitialStateFn,
        }
        optional {
            state_type: "getStateType" => StateTypeFn,
            set_parameter: "setParameter" => SetVecFn,
            derivatives: "getDerivatives" => DerivativesFn,
            parameter_name: "getParameterName" => NameFn,
            state_name: "getStateName" => NameFn,
            input_name: "getInputName" => NameFn,
            output_name: "getOutputName" => NameFn,
        }
    }
}

api_table! {
    /// The Optimizer interface (specification 5.3), 21 functions.
    OptimizerApi {
        required {
            create: "createOptimizer" => CreateFromModelFn,
            free: "freeOptimizer" => FreeFn,
            init_context: "initOptContext" => InitContextFn,
            free_context: "freeOptContext" => FreeContextFn,
            model_parameter_count: "getOptModelParameterCount" => CountFn,
            model_state_count: "getOptModelStateCount" => CountFn,
            model_input_count: "getOptModelInputCount" => CountFn,
            model_output_count: "getOptModelOutputCount" => CountFn,
            parameter_count: "getOptParameterCount" => CountFn,
            step: "makeOptStep" => OptStepFn,
        }
        optional {
            clone_context: "cloneOptContext" => CloneContextFn,
            model_state_type: "getOptModelStateType" => StateTypeFn,
            set_model_parameter: "setOptModelParameter" => SetModelParamFn,
            set_model_parameter_uncertainty: "setOptModelParameterUncertainty" => SetUncertaintyFn,
            set_parameter: "setOptParameter" => SetCtxVecFn,
            step_details: "getOptStepDetails" => DetailsFn,
            model_parameter_name: "getOptModelParameterName" => NameFn,
            model_state_name: "getOptModelStateName" => NameFn,
            model_input_name: "getOptModelInputName" => NameFn,
            model_output_name: "getOptModelOutputName" => NameFn,
            parameter_name: "getOptParameterName" => NameFn,
        }
    }
}

api_table! {
    /// The Observer interface (specification 5.4), 21 functions.
    ObserverApi {
        required {
            create: "createObserver" => CreateFromModelFn,
            free: "freeObserver" => FreeFn,
            init_context: "initObsContext" => InitContextFn,
            free_context: "freeObsContext" => FreeContextFn,
            model_parameter_count: "getObsModelParameterCount" => CountFn,
            model_state_count: "getObsModelStateCount" => CountFn,
            model_input_count: "getObsModelInputCount" => CountFn,
            model_output_count: "getObsModelOutputCount" => CountFn,
            parameter_count: "getObsParameterCount" => CountFn,
            step: "makeObsStep" => ObsStepFn,
        }
        optional {
            clone_context: "cloneObsContext" => CloneContextFn,
            model_state_type: "getObsModelStateType" => StateTypeFn,
            set_model_parameter: "setObsModelParameter" => SetModelParamFn,
            set_model_parameter_uncertainty: "setObsModelParameterUncertainty" => SetUncertaintyFn,
            set_parameter: "setObsParameter" => SetCtxVecFn,
            step_details: "getObsStepDetails" => DetailsFn,
            model_parameter_name: "getObsModelParameterName" => NameFn,
            model_state_name: "getObsModelStateName" => NameFn,
            model_input_name: "getObsModelInputName" => NameFn,
            model_output_name: "getObsModelOutputName" => NameFn,
            parameter_name: "getObsParameterName" => NameFn,
        }
    }
}

api_table! {
    /// The SimulationApplication interface (specification 5.5), 8 functions.
    SimulationApi {
        required {
            create: "createSimApp" => CreateFn,
            free: "freeSimApp" => FreeFn,
            init: "initSimApp" => InitSimFn,
            step: "makeSimStep" => SimStepFn,
            parameter_count: "getSimParameterCount" => CountFn,
            state_count: "getSimStateCount" => CountFn,
        }
        optional {
            true_states: "getTrueStates" => GetVecFn,
            true_parameters: "getTrueParameters" => GetVecFn,
        }
    }
}

/// Which name function to call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameKind {
    /// Model parameters, default `p_<i>`.
    Parameter,
    /// States, default `x_<i>`.
    State,
    /// Inputs, default `u_<i>`.
    Input,
    /// Outputs, default `y_<i>`.
    Output,
    /// Intrinsic optimizer parameters, default `opt_p_<i>`.
    OptimizerParameter,
    /// Intrinsic observer parameters, default `obs_p_<i>`.
    ObserverParameter,
}

impl NameKind {
    /// The kind's name in `report.json`: `state`, `output`, `input`, `parameter`,
    /// `optimizer_parameter`, `observer_parameter`.
    pub fn key(self) -> &'static str {
        match self {
            NameKind::Parameter => "parameter",
            NameKind::State => "state",
            NameKind::Input => "input",
            NameKind::Output => "output",
            NameKind::OptimizerParameter => "optimizer_parameter",
            NameKind::ObserverParameter => "observer_parameter",
        }
    }

    /// GEMS's default name for element `idx`.
    pub fn default_name(self, idx: usize) -> String {
        let prefix = match self {
            NameKind::Parameter => "p",
            NameKind::State => "x",
            NameKind::Input => "u",
            NameKind::Output => "y",
            NameKind::OptimizerParameter => "opt_p",
            NameKind::ObserverParameter => "obs_p",
        };
        format!("{prefix}_{idx}")
    }
}

/// The result of one raw name call, for the connection test's name-semantics checks.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawName {
    /// The return code.
    pub rc: c_int,
    /// The bytes written before the first NUL (all `maxlen` bytes if none was written).
    pub text: Vec<u8>,
    /// Whether a NUL was found within `maxlen` bytes.
    pub terminated: bool,
    /// The value written to `*reqlen`, or `None` if it was left untouched.
    pub reqlen: Option<usize>,
    /// Whether bytes past `maxlen` in the caller's buffer were changed (a buffer overrun).
    pub overran: bool,
}

const REQLEN_SENTINEL: usize = usize::MAX - 7;
const GUARD: usize = 64;
const GUARD_BYTE: u8 = 0xA5;

/// Calls a name function with a `maxlen`-byte buffer followed by a guard zone.
fn raw_name(f: NameFn, handle: Handle, idx: usize, maxlen: usize) -> RawName {
    let mut buf = vec![GUARD_BYTE; maxlen + GUARD];
    let mut reqlen = REQLEN_SENTINEL;
    let idx = c_int::try_from(idx).unwrap_or(c_int::MAX);
    // SAFETY: `buf` holds maxlen + GUARD writable bytes and `reqlen` is a valid usize; the
    // plugin is told maxlen, so a conforming plugin writes at most maxlen bytes.
    let rc = unsafe { f(handle, idx, buf.as_mut_ptr().cast(), maxlen, &mut reqlen) };
    let overran = buf[maxlen..].iter().any(|&b| b != GUARD_BYTE);
    let body = &buf[..maxlen];
    let (text, terminated) = match body.iter().position(|&b| b == 0) {
        Some(n) => (body[..n].to_vec(), true),
        None => (body.to_vec(), false),
    };
    RawName {
        rc,
        text,
        terminated,
        reqlen: (reqlen != REQLEN_SENTINEL).then_some(reqlen),
        overran,
    }
}

/// Reads one name as the plugin wrote it: the bytes before the NUL, or `None` when the call is
/// missing, fails or writes past `maxlen`. Retries once with a larger buffer when `reqlen`
/// says the name was truncated. The bytes are raw: setup sanitizes them
/// ([`crate::supervisor::sanitize_name`]).
fn read_name(f: Option<NameFn>, handle: Handle, idx: usize) -> Option<Vec<u8>> {
    let f = f?;
    let mut maxlen = 256;
    for _ in 0..2 {
        let r = raw_name(f, handle, idx, maxlen);
        if r.rc != 0 || r.overran {
            return None;
        }
        match r.reqlen {
            Some(n) if n > maxlen && n <= 1 << 16 => maxlen = n,
            _ => return Some(r.text),
        }
    }
    None
}

/// An optimizer or observer context that is not current, made by
/// [`Optimizer::clone_context`] or [`Observer::clone_context`] or returned by `swap_context`.
#[derive(Debug)]
pub struct Context {
    handle: Handle,
    owner: Handle,
}

impl Context {
    /// The raw context handle, for the connection test's check that a clone is not its
    /// source.
    pub fn handle(&self) -> Handle {
        self.handle
    }
}

/// An opaque reference to a resolved name function, handed out for the connection test.
#[derive(Debug, Clone, Copy)]
pub struct NameFnRef(NameFn);

/// A model instance created by `createModel`.
///
/// Dropping it calls `freeModel`, unless ownership was passed to an optimizer or observer
/// with [`Optimizer::create`] or [`Observer::create`]: the specification makes them free their model, so
/// the executive never frees a model it handed over (GEMS does, which double-frees).
#[derive(Debug)]
pub struct Model {
    api: Arc<ModelApi>,
    handle: Handle,
    freed: bool,
}

/// The four counts of a model, as reported by a plugin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ModelCounts {
    /// Parameters, np.
    pub parameters: usize,
    /// States (differential and algebraic), nx.
    pub states: usize,
    /// Inputs, nu.
    pub inputs: usize,
    /// Outputs, ny.
    pub outputs: usize,
}

fn count(lib: &LoadedLibrary, function: &'static str, f: CountFn, handle: Handle) -> usize {
    let _call = lib.calling(function);
    // SAFETY: `f` is a count function of the specification, called with the handle its own
    // library created.
    unsafe { f(handle) as usize }
}

impl Model {
    /// Calls `createModel`.
    pub fn create(api: &Arc<ModelApi>) -> Self {
        let _call = api.library().calling("createModel");
        // SAFETY: createModel takes no arguments; any returned value, NULL included, is a
        // valid handle.
        let handle = unsafe { (api.create)() };
        Model {
            api: api.clone(),
            handle,
            freed: false,
        }
    }

    /// The raw handle.
    pub fn handle(&self) -> Handle {
        self.handle
    }

    /// The interface table.
    pub fn api(&self) -> &Arc<ModelApi> {
        &self.api
    }

    /// `getParameterCount`, `getStateCount`, `getInputCount`, `getOutputCount`.
    pub fn counts(&self) -> ModelCounts {
        ModelCounts {
            parameters: self.count("getParameterCount", self.api.parameter_count),
            states: self.count("getStateCount", self.api.state_count),
            inputs: self.count("getInputCount", self.api.input_count),
            outputs: self.count("getOutputCount", self.api.output_count),
        }
    }

    /// Calls one count function by its C name (`getParameterCount`, `getStateCount`,
    /// `getInputCount`, `getOutputCount`), for the connection test, which reports every call
    /// on its own; `None` for any other name.
    pub fn count_of(&self, symbol: &str) -> Option<usize> {
        let (name, f) = match symbol {
            "getParameterCount" => ("getParameterCount", self.api.parameter_count),
            "getStateCount" => ("getStateCount", self.api.state_count),
            "getInputCount" => ("getInputCount", self.api.input_count),
            "getOutputCount" => ("getOutputCount", self.api.output_count),
            _ => return None,
        };
        Some(self.count(name, f))
    }

    fn count(&self, function: &'static str, f: CountFn) -> usize {
        count(self.api.library(), function, f, self.handle)
    }

    /// One name as setup makes it ([`crate::supervisor::sanitize_name`]), GEMS's default
    /// when the plugin gives none.
    pub fn name(&self, kind: NameKind, idx: usize) -> String {
        crate::supervisor::name_or_default(kind, idx, self.name_bytes(kind, idx).as_deref())
    }

    /// One name's bytes as the plugin wrote them; `None` when its name function is absent or
    /// fails (`OptimizerParameter`/`ObserverParameter` kinds do not exist on a model).
    pub fn name_bytes(&self, kind: NameKind, idx: usize) -> Option<Vec<u8>> {
        let f = match kind {
            NameKind::Parameter => self.api.parameter_name,
            NameKind::State => self.api.state_name,
            NameKind::Input => self.api.input_name,
            NameKind::Output => self.api.output_name,
            _ => None,
        };
        read_name(f, self.handle, idx)
    }

    /// The raw name function of `kind`, for the connection test.
    pub fn name_fn(&self, kind: NameKind) -> Option<NameFnRef> {
        match kind {
            NameKind::Parameter => self.api.parameter_name,
            NameKind::State => self.api.state_name,
            NameKind::Input => self.api.input_name,
            NameKind::Output => self.api.output_name,
            _ => None,
        }
        .map(NameFnRef)
    }

    /// `getInitialInputs`; `u0` must hold nu values.
    pub fn initial_inputs(&self, u0: &mut Guarded) -> c_int {
        // SAFETY: u0 is sized by the model's input count, with a guard zone behind it.
        unsafe { (self.api.initial_inputs)(self.handle, u0.as_mut_ptr()) }
    }

    /// `getInitialState`; `u` holds nu, `y` ny and `x0` nx values.
    pub fn initial_state(&self, u: &Guarded, y: &Guarded, x0: &mut Guarded) -> c_int {
        // SAFETY: the vectors are sized from the model's counts by the caller, each with a
        // guard zone behind it.
        unsafe { (self.api.initial_state)(self.handle, u.as_ptr(), y.as_ptr(), x0.as_mut_ptr()) }
    }

    /// `getStateType`; `is_algebraic` holds nx values.
    pub fn state_type(&self, is_algebraic: &mut Guarded<c_int>) -> Result<c_int, CallError> {
        let f = self
            .api
            .state_type
            .ok_or(CallError::Unsupported("getStateType"))?;
        // SAFETY: the vector is sized by the state count, with a guard zone behind it.
        Ok(unsafe { f(self.handle, is_algebraic.as_mut_ptr()) })
    }

    /// `setParameter`; `p` holds np values.
    pub fn set_parameter(&self, p: &Guarded) -> Result<c_int, CallError> {
        let f = self
            .api
            .set_parameter
            .ok_or(CallError::Unsupported("setParameter"))?;
        // SAFETY: the vector is sized by the parameter count, with a guard zone behind it.
        Ok(unsafe { f(self.handle, p.as_ptr()) })
    }

    /// `getDerivatives`; `x`, `deriv` hold nx values, `u` nu values.
    pub fn derivatives(
        &self,
        x: &Guarded,
        u: &Guarded,
        deriv: &mut Guarded,
        objective: &mut f64,
    ) -> Result<c_int, CallError> {
        let f = self
            .api
            .derivatives
            .ok_or(CallError::Unsupported("getDerivatives"))?;
        // SAFETY: the vectors are sized from the model's counts by the caller, each with a
        // guard zone behind it.
        Ok(unsafe {
            f(
                self.handle,
                x.as_ptr(),
                u.as_ptr(),
                deriv.as_mut_ptr(),
                objective,
            )
        })
    }

    /// Whether the model was handed to an optimizer or observer, which frees it
    /// (specification 5.3, 5.4); the executive then never calls `freeModel` on it.
    pub fn owned_by_plugin(&self) -> bool {
        self.freed
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        if !self.freed {
            // SAFETY: the handle came from this library's createModel and is freed once.
            unsafe { (self.api.free)(self.handle) };
        }
    }
}

/// A name that setup had to change to make it safe for every file: the plugin's bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChangedName {
    /// What it names.
    pub kind: NameKind,
    /// The element.
    pub index: usize,
    /// The bytes the plugin wrote (before the NUL).
    pub raw: Vec<u8>,
}

/// The names of all columns, read once at setup and sanitized there: the name every file,
/// run-file key, KPI and plot uses.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Names {
    /// State names.
    pub states: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Model parameter names.
    pub parameters: Vec<String>,
    /// Optimizer parameter names.
    pub optimizer_parameters: Vec<String>,
    /// Observer parameter names.
    pub observer_parameters: Vec<String>,
    /// The names that were changed, with the plugin's bytes.
    pub changed: Vec<ChangedName>,
}

impl Names {
    /// The names of `kind`.
    pub fn of(&self, kind: NameKind) -> &[String] {
        match kind {
            NameKind::State => &self.states,
            NameKind::Output => &self.outputs,
            NameKind::Input => &self.inputs,
            NameKind::Parameter => &self.parameters,
            NameKind::OptimizerParameter => &self.optimizer_parameters,
            NameKind::ObserverParameter => &self.observer_parameters,
        }
    }
}

/// Generates the safe wrapper of an optimizer or an observer: the two interfaces have the
/// same shape apart from the step functions.
macro_rules! estimator {
    ($(#[$meta:meta])* $name:ident, $api:ident, $param_kind:expr, $defaults:literal, $model_defaults:literal) => {
        $(#[$meta])*
        #[derive(Debug)]
        pub struct $name {
            api: Arc<$api>,
            handle: Handle,
            context: Handle,
            /// The result of `embocon_bind_model`, `None` when the library has none, and
            /// the bound model's library, kept alive beside the instance.
            bound: Option<(c_int, Arc<ModelApi>)>,
        }

        impl $name {
            /// Calls the create function with `model` (ownership of the model passes to the
            /// plugin: `model` stays usable while this instance lives, and is never freed by
            /// the executive), then initialises one context.
            pub fn create(api: &Arc<$api>, model: &mut Model) -> Self {
                model.freed = true;
                let call = api.library().calling(<$api>::SYMBOLS[0]);
                // SAFETY: the model handle was created by createModel and is handed over.
                let handle = unsafe { (api.create)(model.handle) };
                drop(call);
                let bound = ext::bind(api.library(), handle, &model.api, model.handle)
                    .map(|rc| (rc, model.api.clone()));
                let _call = api.library().calling(<$api>::SYMBOLS[2]);
                // SAFETY: init*Context takes the handle its own library created.
                let context = unsafe { (api.init_context)(handle) };
                $name { api: api.clone(), handle, context, bound }
            }

            /// The code `embocon_bind_model` returned at create (0 on success); `None`
            /// when the library does not export that extension.
            pub fn bind_code(&self) -> Option<c_int> {
                self.bound.as_ref().map(|b| b.0)
            }

            /// The intrinsic parameters' defaults from the library's
            /// `get*ParameterDefaults` extension; `None` when it has none, `Err(code)`
            /// when the call fails.
            pub fn parameter_defaults(&self) -> Option<Result<Vec<f64>, c_int>> {
                let n = self.parameter_count();
                ext::defaults(self.api.library(), $defaults, self.handle, n)
            }

            /// The model parameters' defaults from the library's
            /// `get*ModelParameterDefaults` extension; as [`Self::parameter_defaults`].
            pub fn model_parameter_defaults(&self) -> Option<Result<Vec<f64>, c_int>> {
                let n = self.model_counts().parameters;
                ext::defaults(self.api.library(), $model_defaults, self.handle, n)
            }

            /// For the connection test: like [`Self::create`], but `model` may be `None`
            /// (a NULL model handle, as GEMS's `-t 1` and `-t 2` pass), and `before(symbol)`
            /// is called before the create and the init-context calls, so that a crash can
            /// be attributed to the right function.
            pub fn create_for_test(
                api: &Arc<$api>,
                model: Option<&mut Model>,
                mut before: impl FnMut(&'static str),
            ) -> Self {
                let (model_handle, model_api) = match model {
                    Some(m) => {
                        m.freed = true;
                        (m.handle, Some(m.api.clone()))
                    }
                    None => (std::ptr::null_mut(), None),
                };
                before(<$api>::SYMBOLS[0]);
                // SAFETY: the model handle was created by createModel and is handed over, or
                // is NULL, which GEMS's connection test passes too.
                let handle = unsafe { (api.create)(model_handle) };
                // embocon_bind_model (an extension) runs as a part of the create step: a
                // crash in it is attributed to the create function
                let bound = model_api
                    .and_then(|m| ext::bind(api.library(), handle, &m, model_handle).map(|rc| (rc, m)));
                before(<$api>::SYMBOLS[2]);
                // SAFETY: init*Context takes the handle its own library created.
                let context = unsafe { (api.init_context)(handle) };
                $name { api: api.clone(), handle, context, bound }
            }

            /// For the connection test: frees the current context and then the instance, as
            /// dropping does, calling `before(symbol)` before each of the two calls.
            pub fn free_for_test(self, mut before: impl FnMut(&'static str)) {
                let this = std::mem::ManuallyDrop::new(self);
                before(<$api>::SYMBOLS[3]);
                // SAFETY: as in Drop: the context and the handle come from this library and are
                // freed once, context first; `this` is never dropped, so Drop does not free
                // them again.
                unsafe { (this.api.free_context)(this.handle, this.context) };
                before(<$api>::SYMBOLS[1]);
                // SAFETY: as above.
                unsafe { (this.api.free)(this.handle) };
                // SAFETY: the Arc is moved out of `this` exactly once, and `this` is never used
                // or dropped afterwards.
                drop(unsafe { std::ptr::read(&this.api) });
                // SAFETY: likewise for the bound model's library, moved out exactly once.
                drop(unsafe { std::ptr::read(&this.bound) });
            }

            /// The interface table.
            pub fn api(&self) -> &Arc<$api> {
                &self.api
            }

            /// The raw handle.
            pub fn handle(&self) -> Handle {
                self.handle
            }

            /// Calls one count function by its C name (the four `get*Model*Count` functions
            /// and `get*ParameterCount`), for the connection test, which reports every call on
            /// its own; `None` for any other name.
            pub fn count_of(&self, symbol: &str) -> Option<usize> {
                let s = <$api>::SYMBOLS;
                let (i, f) = if symbol == s[4] {
                    (4, self.api.model_parameter_count)
                } else if symbol == s[5] {
                    (5, self.api.model_state_count)
                } else if symbol == s[6] {
                    (6, self.api.model_input_count)
                } else if symbol == s[7] {
                    (7, self.api.model_output_count)
                } else if symbol == s[8] {
                    (8, self.api.parameter_count)
                } else {
                    return None;
                };
                Some(self.count(i, f))
            }

            /// The current context.
            pub fn context(&self) -> Handle {
                self.context
            }

            /// The model counts the plugin reports.
            pub fn model_counts(&self) -> ModelCounts {
                ModelCounts {
                    parameters: self.count(4, self.api.model_parameter_count),
                    states: self.count(5, self.api.model_state_count),
                    inputs: self.count(6, self.api.model_input_count),
                    outputs: self.count(7, self.api.model_output_count),
                }
            }

            /// Calls the count function `SYMBOLS[i]`.
            fn count(&self, i: usize, f: CountFn) -> usize {
                count(self.api.library(), <$api>::SYMBOLS[i], f, self.handle)
            }

            /// The count of intrinsic parameters.
            pub fn parameter_count(&self) -> usize {
                self.count(8, self.api.parameter_count)
            }

            /// The raw name function of `kind`, for the connection test.
            pub fn name_fn(&self, kind: NameKind) -> Option<NameFnRef> {
                match kind {
                    NameKind::Parameter => self.api.model_parameter_name,
                    NameKind::State => self.api.model_state_name,
                    NameKind::Input => self.api.model_input_name,
                    NameKind::Output => self.api.model_output_name,
                    k if k == $param_kind => self.api.parameter_name,
                    _ => None,
                }
                .map(NameFnRef)
            }

            /// One name as setup makes it ([`crate::supervisor::sanitize_name`]), GEMS's
            /// default when the plugin gives none.
            pub fn name(&self, kind: NameKind, idx: usize) -> String {
                crate::supervisor::name_or_default(kind, idx, self.name_bytes(kind, idx).as_deref())
            }

            /// One name's bytes as the plugin wrote them; `None` when its name function is
            /// absent or fails.
            pub fn name_bytes(&self, kind: NameKind, idx: usize) -> Option<Vec<u8>> {
                read_name(self.name_fn(kind).map(|f| f.0), self.handle, idx)
            }

            /// The model state types; `is_algebraic` holds nx values.
            pub fn model_state_type(&self, is_algebraic: &mut Guarded<c_int>) -> Result<c_int, CallError> {
                let f = self.api.model_state_type.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[11],
                ))?;
                // SAFETY: the vector is sized by the state count and is a valid pointer with a
                // guard zone behind it, also when empty.
                Ok(unsafe { f(self.handle, is_algebraic.as_mut_ptr()) })
            }

            /// Sets the model parameters with their flags (0 fixed, 1 free) in the current
            /// context.
            ///
            /// # Real-time
            /// Calls the plugin's setter (a scenario event); no allocation, lock or I/O of
            /// its own. What the plugin does is its own cost, timed by the cycle.
            pub fn set_model_parameter(&self, p: &Guarded, flags: &Guarded<c_int>) -> Result<c_int, CallError> {
                let f = self.api.set_model_parameter.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[12],
                ))?;
                // SAFETY: both vectors are sized by the model's parameter count, each a valid
                // pointer with a guard zone behind it.
                Ok(unsafe { f(self.handle, self.context, p.as_ptr(), flags.as_ptr()) })
            }

            /// Sets the parameter uncertainty: `unc_type` per parameter (0 certain,
            /// 1 bounded, 2 statistical), `lower`/`upper` bounds and an np×np row-major `cov`;
            /// `None` is passed as NULL, as the specification allows.
            pub fn set_model_parameter_uncertainty(
                &self,
                unc_type: &Guarded<c_int>,
                lower: Option<&Guarded>,
                upper: Option<&Guarded>,
                cov: Option<&Guarded>,
            ) -> Result<c_int, CallError> {
                let f = self.api.set_model_parameter_uncertainty.ok_or(
                    CallError::Unsupported(<$api>::SYMBOLS[13]),
                )?;
                let ptr = |s: Option<&Guarded>| s.map_or(std::ptr::null(), Guarded::as_ptr);
                // SAFETY: the vectors are sized by the parameter count (cov np*np), each with a
                // guard zone behind it, or NULL.
                Ok(unsafe { f(self.handle, unc_type.as_ptr(), ptr(lower), ptr(upper), ptr(cov)) })
            }

            /// Sets the intrinsic parameters in the current context.
            ///
            /// # Real-time
            /// Calls the plugin's setter (a scenario event); no allocation, lock or I/O of
            /// its own. What the plugin does is its own cost, timed by the cycle.
            pub fn set_parameter(&self, values: &Guarded) -> Result<c_int, CallError> {
                let f = self.api.set_parameter.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[14],
                ))?;
                // SAFETY: the vector is sized by the intrinsic parameter count, with a guard
                // zone behind it.
                Ok(unsafe { f(self.handle, self.context, values.as_ptr()) })
            }

            /// Queries step details of the current context for `horizon` rows. `u`, `y`, `x`
            /// hold horizon*nu, horizon*ny, horizon*nx values (a zero-length one is a valid
            /// pointer to its guard zone). Returns the code and the plugin's actual horizon.
            ///
            /// # Real-time
            /// Calls the plugin's details function; no allocation, lock or I/O of its own.
            pub fn step_details(
                &self,
                horizon: usize,
                u: &mut Guarded,
                y: &mut Guarded,
                x: &mut Guarded,
            ) -> Result<(c_int, usize), CallError> {
                let f = self.api.step_details.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[15],
                ))?;
                let mut actual: EmbSize = 0;
                // SAFETY: the vectors hold `horizon` rows of the model's counts, each with a
                // guard zone behind it; `actual` is a valid EmbSize.
                let rc = unsafe {
                    f(
                        self.handle,
                        self.context,
                        horizon as EmbSize,
                        &mut actual,
                        u.as_mut_ptr(),
                        y.as_mut_ptr(),
                        x.as_mut_ptr(),
                    )
                };
                Ok((rc, actual as usize))
            }

            /// Clones the current context (the specification's clone rule, 5.3 and 5.4).
            pub fn clone_context(&self) -> Result<Context, CallError> {
                let f = self.api.clone_context.ok_or(CallError::Unsupported(
                    <$api>::SYMBOLS[10],
                ))?;
                // SAFETY: the current context belongs to this handle.
                let handle = unsafe { f(self.handle, self.context) };
                Ok(Context { handle, owner: self.handle })
            }

            /// Makes `context` current and returns the previous one. A context of another
            /// instance is refused and handed back.
            pub fn swap_context(&mut self, context: Context) -> Context {
                if context.owner != self.handle {
                    return context;
                }
                let old = std::mem::replace(&mut self.context, context.handle);
                Context { handle: old, owner: self.handle }
            }

            /// Frees a context that is not current. A context of another instance is leaked
            /// rather than passed to the wrong instance.
            pub fn free_context(&self, context: Context) {
                if context.owner == self.handle {
                    // SAFETY: the context was made by this instance and is not current (the
                    // current one is never wrapped in a Context), so it is freed once.
                    unsafe { (self.api.free_context)(self.handle, context.handle) };
                }
            }
        }

        impl Drop for $name {
            fn drop(&mut self) {
                // SAFETY: the context and the handle come from this library and are freed once,
                // context first. The plugin frees the model it was given.
                unsafe {
                    (self.api.free_context)(self.handle, self.context);
                    (self.api.free)(self.handle);
                }
            }
        }

        // SAFETY: the specification ties a handle to no thread; the executive moves the whole
        // plugin set to the RT thread and calls each handle from one thread at a time.
        unsafe impl Send for $name {}
    };
}

estimator!(
    /// An optimizer instance with its current context.
    Optimizer,
    OptimizerApi,
    NameKind::OptimizerParameter,
    "getOptParameterDefaults",
    "getOptModelParameterDefaults"
);
estimator!(
    /// An observer instance with its current context.
    Observer,
    ObserverApi,
    NameKind::ObserverParameter,
    "getObsParameterDefaults",
    "getObsModelParameterDefaults"
);

impl Optimizer {
    /// `makeOptStep(xcur, uprev) -> ucur`.
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn step(&mut self, xcur: &Guarded, uprev: &Guarded, ucur: &mut Guarded) -> c_int {
        // SAFETY: the vectors are preallocated from the agreed counts (nx, nu, nu), each a
        // valid pointer with a guard zone behind it, also when empty.
        unsafe {
            (self.api.step)(
                self.handle,
                self.context,
                xcur.as_ptr(),
                uprev.as_ptr(),
                ucur.as_mut_ptr(),
            )
        }
    }
}

impl Observer {
    /// `makeObsStep(ucur, ycur, xprev) -> xcur`.
    ///
    /// # Real-time
    /// One indirect call into the plugin; no allocation, lock or I/O of its own.
    #[inline]
    pub fn step(
        &mut self,
        ucur: &Guarded,
        ycur: &Guarded,
        xprev: &Guarded,
        xcur: &mut Guarded,
    ) -> c_int {
        // SAFETY: the vectors are preallocated from the agreed counts (nu, ny, nx, nx), each a
        // valid pointer with a guard zone behind it, also when empty.
        unsafe {
            (self.api.step)(
                self.handle,
                self.context,
                ucur.as_ptr(),
                ycur.as_ptr(),
                xprev.as_ptr(),
                xcur.as_mut_ptr(),
            )
        }
    }
}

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
// SAFETY: as above.
unsafe impl Send for Model {}

/// Calls a raw name function pointer, for the connection test.
impl NameFnRef {
    /// Calls the function with `maxlen` and a guard zone behind the buffer.
    pub fn call(self, handle: Handle, idx: usize, maxlen: usize) -> RawName {
        raw_name(self.0, handle, idx, maxlen)
    }
}
