//! The operating-system layer: clocks, absolute sleeps, scheduling, affinity, memory locking
//! and signal masks. With [`crate::plugin`], the only module of this crate with `unsafe`.

use std::io;

/// Nanoseconds on CLOCK_MONOTONIC.
///
/// # Real-time
/// One `clock_gettime` through the vDSO (about 20 ns here); no allocation, lock or I/O.
#[inline]
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CPU time of the calling thread in nanoseconds (CLOCK_THREAD_CPUTIME_ID).
///
/// # Real-time
/// One `clock_gettime` system call (about 200 ns here); no allocation, lock or I/O.
#[inline]
pub fn thread_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

#[inline]
fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clock ids exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC with `clock_nanosleep(TIMER_ABSTIME)`,
/// retrying on EINTR. Returns at once if the deadline has passed.
///
/// # Real-time
/// `clock_nanosleep` system calls only; no allocation, lock or I/O.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be NULL with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Sleeps for `ns` nanoseconds on CLOCK_MONOTONIC (relative `clock_nanosleep`; an EINTR
/// ends the sleep early, which is harmless for its one caller, the free-run backpressure).
///
/// # Real-time
/// One `clock_nanosleep` system call; no allocation, lock or I/O.
#[inline]
pub fn sleep_for_ns(ns: u64) {
    let ts = libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be NULL.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, 0, &ts, std::ptr::null_mut()) };
}

/// Starts the writeback of `len` bytes of `file` from `offset` to its disk, without waiting
/// for it (`sync_file_range(SYNC_FILE_RANGE_WRITE)`), so that a later `fdatasync` finds
/// little left to do. Not for the RT thread: it may block while the device queue is full.
pub fn start_writeback(file: &std::fs::File, offset: u64, len: u64) -> io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: the descriptor is open for the lifetime of `file`; the call reads no memory.
    let rc = unsafe {
        libc::sync_file_range(
            file.as_raw_fd(),
            offset as libc::off64_t,
            len as libc::off64_t,
            libc::SYNC_FILE_RANGE_WRITE,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Waits while `word` holds `expected` (`FUTEX_WAIT`, private), at most `timeout_ns`; returns
/// at once when it holds another value. Wakes may be spurious: the caller re-checks.
///
/// # Real-time
/// One `futex` system call, which blocks the calling thread (only a slower rate's thread
/// waiting for work, or a free-running base thread waiting for a slow result, calls it); no
/// allocation, lock or I/O.
#[inline]
pub fn futex_wait(word: &std::sync::atomic::AtomicU32, expected: u32, timeout_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `word` is a valid, aligned 32-bit atomic that outlives the call; `ts` is a
    // valid relative timeout; the other arguments are unused by FUTEX_WAIT.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT | libc::FUTEX_PRIVATE_FLAG,
            expected,
            &ts as *const libc::timespec,
        )
    };
}

/// Wakes every thread waiting on `word` in [`futex_wait`] (`FUTEX_WAKE`, private).
///
/// # Real-time
/// One `futex` system call that never blocks; no allocation, lock or I/O.
#[inline]
pub fn futex_wake(word: &std::sync::atomic::AtomicU32) {
    // SAFETY: `word` is a valid, aligned 32-bit atomic; FUTEX_WAKE only reads its address.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE | libc::FUTEX_PRIVATE_FLAG,
            i32::MAX,
        )
    };
}

/// Ends the process at once with `code` (`_exit`): no exit handlers, no C++ static
/// destructors, no stdio flush. For abandoning a run whose RT thread is still inside plugin
/// code, after the logs are written.
pub fn exit_now(code: i32) -> ! {
    // SAFETY: _exit has no preconditions and does not return.
    unsafe { libc::_exit(code) }
}

/// Scheduling policy of a thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// SCHED_FIFO.
    Fifo,
    /// SCHED_RR.
    RoundRobin,
    /// SCHED_OTHER (the normal time-sharing policy).
    Other,
}

impl Policy {
    /// The name used in configs and reports: `fifo`, `rr`, `other`.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Fifo => "fifo",
            Policy::RoundRobin => "rr",
            Policy::Other => "other",
        }
    }

    fn raw(self) -> libc::c_int {
        match self {
            Policy::Fifo => libc::SCHED_FIFO,
            Policy::RoundRobin => libc::SCHED_RR,
            Policy::Other => libc::SCHED_OTHER,
        }
    }
}

/// Sets the calling thread's policy and priority (`pthread_setschedparam`).
pub fn set_current_thread_policy(policy: Policy, priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: if policy == Policy::Other { 0 } else { priority },
    };
    // SAFETY: pthread_self is always valid for the calling thread; `param` is initialised.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy.raw(), &param) };
    if rc == 0 {
        Ok(())
    } else {
        // pthread functions return the error number instead of setting errno.
        Err(io::Error::from_raw_os_error(rc))
    }
}

/// The calling thread's policy and priority.
pub fn current_thread_policy() -> (i32, i32) {
    let mut policy = 0;
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: both out-pointers are valid.
    unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    (policy, param.sched_priority)
}

/// Pins the calling thread to `cpu`.
pub fn pin_current_thread(cpu: usize) -> io::Result<()> {
    let mut set = nix::sched::CpuSet::new();
    set.set(cpu).map_err(io::Error::from)?;
    nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set).map_err(io::Error::from)
}

/// The CPUs in the calling thread's affinity mask.
pub fn allowed_cpus() -> Vec<usize> {
    match nix::sched::sched_getaffinity(nix::unistd::Pid::from_raw(0)) {
        Ok(set) => (0..nix::sched::CpuSet::count())
            .filter(|&c| set.is_set(c).unwrap_or(false))
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// The number of CPUs configured on the machine.
pub fn configured_cpus() -> usize {
    // SAFETY: sysconf has no memory-safety preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    if n > 0 {
        n as usize
    } else {
        1
    }
}

/// The CPU the calling thread runs on now.
pub fn current_cpu() -> Option<usize> {
    // SAFETY: sched_getcpu has no preconditions.
    let c = unsafe { libc::sched_getcpu() };
    (c >= 0).then_some(c as usize)
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
pub fn lock_memory() -> io::Result<()> {
    use nix::sys::mman::{mlockall, MlockAllFlags};
    mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE).map_err(io::Error::from)
}

/// Touches `bytes` of the calling thread's stack so that its pages are mapped (and, after
/// [`lock_memory`], locked) before the cycle starts.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(depth: usize) {
        let mut buf = [0u8; CHUNK];
        std::hint::black_box(&mut buf);
        if depth > 1 {
            touch(depth - 1);
        }
        std::hint::black_box(&buf);
    }
    touch(bytes.div_ceil(CHUNK).max(1));
}

/// The asynchronous signals the RT thread never handles: they go to another thread.
pub const ASYNC_SIGNALS: [nix::sys::signal::Signal; 8] = {
    use nix::sys::signal::Signal::*;
    [
        SIGINT, SIGTERM, SIGHUP, SIGUSR1, SIGUSR2, SIGCHLD, SIGPIPE, SIGALRM,
    ]
};

/// The names of the signals blocked on the calling thread, from its signal mask.
pub fn blocked_signals() -> Vec<nix::sys::signal::Signal> {
    use nix::sys::signal::{pthread_sigmask, SigSet, SigmaskHow};
    let mut old = SigSet::empty();
    if pthread_sigmask(SigmaskHow::SIG_BLOCK, None, Some(&mut old)).is_err() {
        return Vec::new();
    }
    old.iter().collect()
}

/// The calling thread's kernel thread id.
pub fn gettid() -> i32 {
    nix::unistd::gettid().as_raw()
}

/// Raises the soft RLIMIT_MEMLOCK to the hard limit, for `mlockall` as non-root.
pub fn raise_memlock_limit() {
    use nix::sys::resource::{getrlimit, setrlimit, Resource};
    if let Ok((_, hard)) = getrlimit(Resource::RLIMIT_MEMLOCK) {
        let _ = setrlimit(Resource::RLIMIT_MEMLOCK, hard, hard);
    }
}

/// A signal taken by [`wait_for_signal`], with who sent it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Received {
    /// The signal.
    pub signal: nix::sys::signal::Signal,
    /// The sender's process id (`si_pid`; 0 for a signal from the kernel).
    pub sender_pid: i32,
}

impl Received {
    /// Whether this process sent it to itself (`kill(getpid(), ...)`, `raise` on another
    /// thread's behalf): no thread of the executive does, so plugin code did.
    pub fn from_this_process(&self) -> bool {
        self.sender_pid == std::process::id() as i32
    }
}

/// Waits up to `timeout` for one of `signals` (which the caller must have blocked), with
/// `sigtimedwait`. Returns the signal and its sender, or `None` on timeout.
pub fn wait_for_signal(
    signals: &[nix::sys::signal::Signal],
    timeout: std::time::Duration,
) -> Option<Received> {
    let mut set = nix::sys::signal::SigSet::empty();
    for &s in signals {
        set.add(s);
    }
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: an all-zero siginfo_t is a valid value to be overwritten.
    let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
    // SAFETY: the set, the siginfo and the timespec are valid for the call.
    let rc = unsafe { libc::sigtimedwait(set.as_ref(), &mut info, &ts) };
    if rc <= 0 {
        return None;
    }
    // SAFETY: for a signal taken by sigtimedwait the kernel fills si_pid (0 when the kernel
    // itself sent it).
    let sender_pid = unsafe { info.si_pid() };
    nix::sys::signal::Signal::try_from(rc)
        .ok()
        .map(|signal| Received { signal, sender_pid })
}

/// The signals pending on the calling thread itself (not on the process), from the
/// `SigPnd` line of `/proc/thread-self/status`: a signal a plugin raised on a thread that
/// blocks it stays there.
pub fn thread_pending_signals() -> Vec<i32> {
    let Ok(text) = std::fs::read_to_string("/proc/thread-self/status") else {
        return Vec::new();
    };
    let mask = text
        .lines()
        .find_map(|l| l.strip_prefix("SigPnd:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .unwrap_or(0);
    (1..=64).filter(|s| mask & (1u64 << (s - 1)) != 0).collect()
}

/// Blocks `signals` on the calling thread (threads spawned afterwards inherit the mask). The
/// executive blocks [`ASYNC_SIGNALS`] this way, never the synchronous fault signals
/// (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT): a blocked fault raised by a plugin would be
/// lost or kill the process without a trace.
pub fn block_signals(signals: &[nix::sys::signal::Signal]) -> io::Result<()> {
    use nix::sys::signal::{pthread_sigmask, SigSet, SigmaskHow};
    let mut set = SigSet::empty();
    for &s in signals {
        set.add(s);
    }
    pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), None).map_err(io::Error::from)
}

/// The flight recorder: a fault handler and an exit handler for plugin code.
///
/// When a plugin raises SIGSEGV, SIGBUS, SIGFPE, SIGILL or SIGABRT on the RT thread, the
/// handler records the signal, waits (bounded) until the logger thread has drained the ring
/// and flushed the files ([`crash::mark_flushed`]), writes one last line to stderr naming the
/// signal, the plugin role and function in flight and the step, then restores the default
/// action and re-raises the signal, so that the process ends with the signal's status.
/// Everything the handler does is async-signal-safe: atomic loads and stores, `nanosleep`,
/// `write`, `signal`, `pthread_sigmask`, `raise`, and formatting into a stack buffer.
///
/// Outside the cycle (loading a library, which runs its constructors, and the setup calls)
/// the executive marks each plugin call with [`crash::plugin_call`]; a fault there gives the
/// last line `crash: SIGSEGV while loading LIB (its constructor)` or `crash: SIGSEGV in
/// simulation initSimApp during setup (LIB)`. [`crash::install_handlers`] is called before
/// the first `dlopen`.
///
/// A plugin that calls `exit()` runs the handler [`crash::install_exit_handler`] registers
/// with `on_exit`. It acts only while a plugin call is in flight (a step call on the RT
/// thread, or a marked setup call on its own thread), which the executive's own exits never
/// are: on the RT thread it lets the logger write every completed step and the report
/// (`plugin_exit`), prints the last line and ends with `_exit(1)`; during setup it calls the
/// hook set by [`crash::set_setup_exit_hook`] and ends with `_exit(2)`. `_exit` and
/// `quick_exit` run no handlers and cannot be caught.
pub mod crash {
    use std::marker::PhantomData;
    use std::path::Path;
    use std::sync::atomic::{AtomicBool, AtomicI32, AtomicPtr, AtomicU8, AtomicUsize, Ordering};

    use crate::status::Status;

    /// Where plugin code outside the cycle runs.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Phase {
        /// `dlopen` of a library: its constructors.
        Loading,
        /// A setup call (create, init, counts, names, parameters, the initial state).
        Setup,
    }

    impl Phase {
        /// The name in reports: `loading`, `setup`.
        pub fn name(self) -> &'static str {
            match self {
                Phase::Loading => "loading",
                Phase::Setup => "setup",
            }
        }
    }

    /// A `&str` kept in two atomics, readable from a signal handler.
    struct AtomicStr {
        ptr: AtomicPtr<u8>,
        len: AtomicUsize,
    }

    impl AtomicStr {
        const fn new() -> Self {
            AtomicStr {
                ptr: AtomicPtr::new(std::ptr::null_mut()),
                len: AtomicUsize::new(0),
            }
        }

        fn set(&self, s: &[u8]) {
            self.ptr.store(s.as_ptr() as *mut u8, Ordering::Relaxed);
            self.len.store(s.len(), Ordering::Relaxed);
        }

        /// The bytes last set.
        ///
        /// # Safety
        /// The slice given to `set` must still be alive (the [`PluginCall`] that set it).
        unsafe fn get(&self) -> &[u8] {
            let p = self.ptr.load(Ordering::Relaxed);
            if p.is_null() {
                return &[];
            }
            // SAFETY: ptr and len were stored together from one live slice (the caller's
            // contract).
            unsafe { std::slice::from_raw_parts(p, self.len.load(Ordering::Relaxed)) }
        }
    }

    /// The thread that has a marked plugin call in flight (0: none).
    static CALL_TID: AtomicI32 = AtomicI32::new(0);
    /// 1 + [`Phase`] of that call.
    static CALL_PHASE: AtomicU8 = AtomicU8::new(0);
    static CALL_ROLE: AtomicStr = AtomicStr::new();
    static CALL_LIBRARY: AtomicStr = AtomicStr::new();
    static CALL_FUNCTION: AtomicStr = AtomicStr::new();

    /// A marked call as stored: the thread, the phase and the three strings.
    #[derive(Debug, Clone, Copy)]
    struct RawCall<'a> {
        tid: i32,
        phase: Phase,
        role: &'a [u8],
        library: &'a [u8],
        function: &'a [u8],
    }

    /// A plugin call outside the cycle, in flight until this is dropped.
    #[derive(Debug)]
    pub struct PluginCall<'a> {
        previous: Option<RawCall<'static>>,
        _library: PhantomData<&'a Path>,
    }

    /// The marked call on this thread.
    ///
    /// # Safety
    /// The strings are valid only while the [`PluginCall`] that set them lives, which holds
    /// for its own thread until it is dropped; the caller must not keep them longer.
    unsafe fn current_raw() -> Option<RawCall<'static>> {
        let tid = CALL_TID.load(Ordering::Acquire);
        if tid == 0 || tid != super::gettid() {
            return None;
        }
        let phase = match CALL_PHASE.load(Ordering::Relaxed) {
            1 => Phase::Loading,
            _ => Phase::Setup,
        };
        // SAFETY: the call was marked on this thread and is still in flight (the caller's
        // contract); the lifetimes are widened only for the caller's immediate use.
        unsafe {
            Some(RawCall {
                tid,
                phase,
                role: std::mem::transmute::<&[u8], &'static [u8]>(CALL_ROLE.get()),
                library: std::mem::transmute::<&[u8], &'static [u8]>(CALL_LIBRARY.get()),
                function: std::mem::transmute::<&[u8], &'static [u8]>(CALL_FUNCTION.get()),
            })
        }
    }

    /// Marks a call of `function` in the `role` library at `library` as in flight on the
    /// calling thread until the returned guard is dropped (calls may nest: the outer call is
    /// marked again afterwards). For the fault handler and the exit handler.
    pub fn plugin_call<'a>(
        phase: Phase,
        role: &'static str,
        library: &'a Path,
        function: &'static str,
    ) -> PluginCall<'a> {
        // SAFETY: the previous call, if any, is on this thread and outlives this one (guards
        // drop in reverse order), so its strings stay valid while this guard keeps them.
        let previous = unsafe { current_raw() };
        set_call(&RawCall {
            tid: super::gettid(),
            phase,
            role: role.as_bytes(),
            library: library.as_os_str().as_encoded_bytes(),
            function: function.as_bytes(),
        });
        PluginCall {
            previous,
            _library: PhantomData,
        }
    }

    fn set_call(c: &RawCall<'_>) {
        CALL_TID.store(0, Ordering::Release);
        CALL_PHASE.store(c.phase as u8 + 1, Ordering::Relaxed);
        CALL_ROLE.set(c.role);
        CALL_LIBRARY.set(c.library);
        CALL_FUNCTION.set(c.function);
        CALL_TID.store(c.tid, Ordering::Release);
    }

    impl Drop for PluginCall<'_> {
        fn drop(&mut self) {
            match &self.previous {
                Some(c) => set_call(c),
                None => CALL_TID.store(0, Ordering::Release),
            }
        }
    }

    /// A marked plugin call outside the cycle, as the exit hook sees it.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct SetupCall {
        /// Loading or setup.
        pub phase: Phase,
        /// The plugin role (`simulation`).
        pub role: String,
        /// The library path.
        pub library: String,
        /// The C function, or `its constructor`.
        pub function: String,
    }

    /// The marked call in flight on the calling thread.
    pub fn current_call() -> Option<SetupCall> {
        // SAFETY: read on the thread that marked it, while its guard lives.
        unsafe { current_raw() }.map(|c| SetupCall {
            phase: c.phase,
            role: String::from_utf8_lossy(c.role).into_owned(),
            library: String::from_utf8_lossy(c.library).into_owned(),
            function: String::from_utf8_lossy(c.function).into_owned(),
        })
    }

    /// What the exit handler calls when a plugin calls `exit(status)` during setup, before it
    /// prints the last line and ends with `_exit(2)`: for writing the report.
    pub type SetupExitHook = fn(&SetupCall, i32);

    static SETUP_EXIT_HOOK: AtomicPtr<()> = AtomicPtr::new(std::ptr::null_mut());

    /// Sets (or, with `None`, clears) the hook of a plugin's `exit()` during setup.
    pub fn set_setup_exit_hook(hook: Option<SetupExitHook>) {
        SETUP_EXIT_HOOK.store(
            hook.map_or(std::ptr::null_mut(), |h| h as *mut ()),
            Ordering::Release,
        );
    }

    /// No plugin exit seen.
    const NO_EXIT: i32 = i32::MIN;
    static EXIT_STATUS: AtomicI32 = AtomicI32::new(NO_EXIT);

    /// The status a plugin passed to `exit()` on the RT thread, if one did.
    pub fn plugin_exit_status() -> Option<i32> {
        match EXIT_STATUS.load(Ordering::Acquire) {
            NO_EXIT => None,
            s => Some(s),
        }
    }

    /// Whether the RT thread ended abnormally inside a plugin: a fault signal, or `exit()`.
    pub fn abnormal() -> bool {
        signal().is_some() || plugin_exit_status().is_some()
    }

    extern "C" {
        /// glibc's `on_exit`: like `atexit`, with the exit status.
        fn on_exit(
            function: extern "C" fn(libc::c_int, *mut libc::c_void),
            arg: *mut libc::c_void,
        ) -> libc::c_int;
    }

    /// Registers the exit handler (once per process; later calls do nothing). Call before the
    /// first `dlopen`.
    pub fn install_exit_handler() {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // SAFETY: the handler has the signature on_exit expects and lives for the whole
            // program; the argument is unused.
            unsafe { on_exit(exit_handler, std::ptr::null_mut()) };
        });
    }

    /// Installs the fault handlers with no run yet (before the first `dlopen`, so that a
    /// library constructor's crash is named); [`install`] then adds the run's status.
    pub fn install_handlers() {
        install_actions();
    }

    fn write_stderr(msg: &StackBuf) {
        // SAFETY: write(2) on stderr with a valid buffer is async-signal-safe.
        unsafe { libc::write(2, msg.buf.as_ptr().cast(), msg.len) };
    }

    /// Waits, bounded, until the logger thread says the logs are on disk.
    fn wait_for_logger() {
        let ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 1_000_000,
        };
        let mut waited = 0;
        while !FLUSHED.load(Ordering::Acquire) && waited < FLUSH_WAIT_MS.load(Ordering::Acquire) {
            // SAFETY: nanosleep is async-signal-safe; `ts` is valid.
            unsafe { libc::nanosleep(&ts, std::ptr::null_mut()) };
            waited += 1;
        }
    }

    /// `on step N; steps 0-(N-1) are on disk` for the last line.
    fn write_step(msg: &mut StackBuf, step: u64) {
        use std::fmt::Write as _;
        let _ = if step == 0 {
            write!(msg, " at step 0; no step had completed")
        } else {
            write!(
                msg,
                " at step {step}; steps 0-{} are on disk{}",
                step - 1,
                if FLUSHED.load(Ordering::Acquire) {
                    ""
                } else {
                    " (the logger did not confirm in time)"
                }
            )
        };
    }

    extern "C" fn exit_handler(status: libc::c_int, _arg: *mut libc::c_void) {
        use std::fmt::Write as _;
        let mut msg = StackBuf {
            buf: [0; 512],
            len: 0,
        };
        let run = this_threads_status();
        let on_rt = !run.is_null();
        // SAFETY: the pointer is one of the run's statuses while the handlers are installed.
        let in_flight = unsafe { run.as_ref() }.and_then(|s| s.in_flight());
        if let (true, Some((call, step))) = (on_rt, in_flight) {
            FAULT_TID.store(super::gettid(), Ordering::Release);
            EXIT_STATUS.store(status, Ordering::Release);
            wait_for_logger();
            let _ = write!(
                msg,
                "rt-runner: plugin_exit: {} {} called exit({status})",
                call.role(),
                call.function()
            );
            write_step(&mut msg, step);
            let _ = writeln!(msg);
            write_stderr(&msg);
            super::exit_now(1);
        }
        if let Some(call) = current_call() {
            let hook = SETUP_EXIT_HOOK.load(Ordering::Acquire);
            if !hook.is_null() {
                // SAFETY: the pointer was stored from a SetupExitHook by set_setup_exit_hook.
                let hook: SetupExitHook =
                    unsafe { std::mem::transmute::<*mut (), SetupExitHook>(hook) };
                hook(&call, status);
            }
            let _ = writeln!(
                msg,
                "rt-runner: plugin_exit: {}",
                describe(&call, &format!("called exit({status})"))
            );
            write_stderr(&msg);
            super::exit_now(2);
        }
        // The executive's own exit: nothing to do.
    }

    /// `simulation initSimApp called exit(3) during setup (LIB)`, or `LIB called exit(3)
    /// while loading (its constructor)`: `what` happened in the marked call.
    pub fn describe(call: &SetupCall, what: &str) -> String {
        match call.phase {
            Phase::Loading => format!(
                "{what} while loading {} library {} ({})",
                call.role, call.library, call.function
            ),
            Phase::Setup => format!(
                "{what} in {} {} during setup ({})",
                call.role, call.function, call.library
            ),
        }
    }

    static STATUS: AtomicPtr<Status> = AtomicPtr::new(std::ptr::null_mut());
    static SIGNAL: AtomicI32 = AtomicI32::new(0);
    static FLUSHED: AtomicBool = AtomicBool::new(false);
    static RT_TID: AtomicI32 = AtomicI32::new(0);
    /// The threads of the slower rates (`preemptive`), and their statuses.
    static SLOW_TIDS: [AtomicI32; 2] = [AtomicI32::new(0), AtomicI32::new(0)];
    static SLOW_STATUS: [AtomicPtr<Status>; 2] = [
        AtomicPtr::new(std::ptr::null_mut()),
        AtomicPtr::new(std::ptr::null_mut()),
    ];
    /// The thread that raised the fault signal or called `exit()` (0: none).
    static FAULT_TID: AtomicI32 = AtomicI32::new(0);

    /// The status of the calling thread when it is one of the run's RT threads (the base
    /// rate's or a slower rate's), else NULL. Async-signal-safe.
    fn this_threads_status() -> *mut Status {
        let tid = super::gettid();
        if RT_TID.load(Ordering::Acquire) == tid {
            return STATUS.load(Ordering::Acquire);
        }
        for (t, s) in SLOW_TIDS.iter().zip(&SLOW_STATUS) {
            if t.load(Ordering::Acquire) == tid {
                return s.load(Ordering::Acquire);
            }
        }
        std::ptr::null_mut()
    }

    /// The kernel thread id of the RT thread (base or slower rate) that raised the fault
    /// signal or called `exit()`, if one did.
    pub fn fault_tid() -> Option<i32> {
        match FAULT_TID.load(Ordering::Acquire) {
            0 => None,
            t => Some(t),
        }
    }

    /// Marks the calling thread as the thread of a slower rate (`slot` 0 or 1), publishing
    /// into `status`, and gives it an alternate signal stack like [`arm_current_thread`].
    /// `status` must stay alive until [`disarm`] is called.
    pub fn arm_slow_thread(slot: usize, status: &Status) {
        let slot = slot.min(SLOW_TIDS.len() - 1);
        SLOW_STATUS[slot].store(status as *const Status as *mut Status, Ordering::Release);
        SLOW_TIDS[slot].store(super::gettid(), Ordering::Release);
        alternate_stack();
    }
    static FLUSH_WAIT_MS: AtomicI32 = AtomicI32::new(10_000);

    /// The signals the flight recorder handles.
    pub const FAULT_SIGNALS: [libc::c_int; 5] = [
        libc::SIGSEGV,
        libc::SIGBUS,
        libc::SIGFPE,
        libc::SIGILL,
        libc::SIGABRT,
    ];

    /// Installs the handlers for a run whose RT loop publishes into `status`. `status` must
    /// stay alive until [`disarm`] is called.
    pub fn install(status: &Status) {
        STATUS.store(status as *const Status as *mut Status, Ordering::Release);
        SIGNAL.store(0, Ordering::Release);
        FAULT_TID.store(0, Ordering::Release);
        EXIT_STATUS.store(NO_EXIT, Ordering::Release);
        FLUSHED.store(false, Ordering::Release);
        install_actions();
    }

    fn install_actions() {
        let mut saved = OLD_ACTIONS.lock().unwrap_or_else(|e| e.into_inner());
        for (i, sig) in FAULT_SIGNALS.into_iter().enumerate() {
            // SAFETY: `sa` is zero-initialised then filled; the handler has the SA_SIGINFO
            // signature and only does async-signal-safe work; `old` receives the previous
            // action (the Rust runtime's stack-overflow handler for SIGSEGV/SIGBUS).
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = handler as *const () as usize;
                sa.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK | libc::SA_NODEFER;
                libc::sigemptyset(&mut sa.sa_mask);
                let mut old: libc::sigaction = std::mem::zeroed();
                if libc::sigaction(sig, &sa, &mut old) == 0 && saved[i].is_none() {
                    saved[i] = Some(SavedAction(old));
                }
            }
        }
    }

    /// A previous signal action, kept to be restored by [`disarm`].
    struct SavedAction(libc::sigaction);

    // SAFETY: a sigaction is plain data (a handler address, flags and a mask); it is only
    // read and written under the mutex, from the thread that installs and disarms.
    unsafe impl Send for SavedAction {}

    static OLD_ACTIONS: std::sync::Mutex<[Option<SavedAction>; 5]> =
        std::sync::Mutex::new([None, None, None, None, None]);

    /// Marks the calling thread as the RT thread and gives it an alternate signal stack, so
    /// that a stack overflow in a plugin is reported too. Call on the RT thread, before the
    /// loop (it allocates the stack once).
    pub fn arm_current_thread() {
        RT_TID.store(super::gettid(), Ordering::Release);
        alternate_stack();
    }

    /// Gives the calling thread an alternate signal stack (allocated once per thread).
    fn alternate_stack() {
        const SIZE: usize = 256 * 1024;
        let stack = Box::leak(vec![0u8; SIZE].into_boxed_slice());
        let ss = libc::stack_t {
            ss_sp: stack.as_mut_ptr().cast(),
            ss_flags: 0,
            ss_size: SIZE,
        };
        // SAFETY: `ss` describes a leaked (never freed) buffer of SIZE bytes.
        unsafe { libc::sigaltstack(&ss, std::ptr::null_mut()) };
    }

    /// Restores the actions in place before [`install`]; called after the run.
    pub fn disarm() {
        let mut saved = OLD_ACTIONS.lock().unwrap_or_else(|e| e.into_inner());
        for (i, sig) in FAULT_SIGNALS.into_iter().enumerate() {
            match saved[i].take() {
                // SAFETY: restores the action that was in place before `install`.
                Some(old) => unsafe {
                    libc::sigaction(sig, &old.0, std::ptr::null_mut());
                },
                // SAFETY: restoring SIG_DFL has no preconditions.
                None => unsafe {
                    libc::signal(sig, libc::SIG_DFL);
                },
            }
        }
        RT_TID.store(0, Ordering::Release);
        STATUS.store(std::ptr::null_mut(), Ordering::Release);
        for (t, s) in SLOW_TIDS.iter().zip(&SLOW_STATUS) {
            t.store(0, Ordering::Release);
            s.store(std::ptr::null_mut(), Ordering::Release);
        }
    }

    /// The fault signal raised on the RT thread, if any.
    pub fn signal() -> Option<i32> {
        match SIGNAL.load(Ordering::Acquire) {
            0 => None,
            s => Some(s),
        }
    }

    /// Tells the handler that the logs are on disk.
    pub fn mark_flushed() {
        FLUSHED.store(true, Ordering::Release);
    }

    /// How long the handler waits for the logger (default 10 s).
    pub fn set_flush_wait_ms(ms: i32) {
        FLUSH_WAIT_MS.store(ms, Ordering::Release);
    }

    /// The signal's name, for messages.
    pub fn signal_name(sig: i32) -> &'static str {
        match sig {
            libc::SIGSEGV => "SIGSEGV",
            libc::SIGBUS => "SIGBUS",
            libc::SIGFPE => "SIGFPE",
            libc::SIGILL => "SIGILL",
            libc::SIGABRT => "SIGABRT",
            _ => "signal",
        }
    }

    struct StackBuf {
        buf: [u8; 512],
        len: usize,
    }

    impl StackBuf {
        /// Appends what fits of `b`.
        fn push_bytes(&mut self, b: &[u8]) {
            let n = b.len().min(self.buf.len() - self.len);
            self.buf[self.len..self.len + n].copy_from_slice(&b[..n]);
            self.len += n;
        }
    }

    impl std::fmt::Write for StackBuf {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            self.push_bytes(s.as_bytes());
            Ok(())
        }
    }

    extern "C" fn handler(sig: libc::c_int, _info: *mut libc::siginfo_t, _ctx: *mut libc::c_void) {
        use std::fmt::Write as _;
        let mut msg = StackBuf {
            buf: [0; 512],
            len: 0,
        };
        let status = this_threads_status();
        let on_rt = !status.is_null();
        let first = SIGNAL
            .compare_exchange(0, sig, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        if on_rt && first {
            FAULT_TID.store(super::gettid(), Ordering::Release);
            wait_for_logger();
            // SAFETY: the pointer is one of the run's statuses while the handlers are installed.
            let in_flight = unsafe { status.as_ref() }.and_then(|s| s.in_flight());
            let _ = match in_flight {
                Some((call, step)) => {
                    let _ = write!(
                        msg,
                        "rt-runner: crash: {} in {} {}",
                        signal_name(sig),
                        call.role(),
                        call.function(),
                    );
                    write_step(&mut msg, step);
                    writeln!(msg)
                }
                None => writeln!(
                    msg,
                    "rt-runner: crash: {} on the RT thread outside a plugin call",
                    signal_name(sig)
                ),
            };
            write_stderr(&msg);
        } else if first {
            // SAFETY: read on the faulting thread, inside the marked call, and used only here.
            let marked = unsafe { current_raw() };
            if let Some(RawCall {
                phase,
                role,
                library,
                function,
                ..
            }) = marked
            {
                let _ = write!(msg, "rt-runner: crash: {}", signal_name(sig));
                let parts: [&[u8]; 7] = match phase {
                    Phase::Loading => [
                        b" while loading ",
                        role,
                        b" library ",
                        library,
                        b" (",
                        function,
                        b")\n",
                    ],
                    Phase::Setup => [
                        b" in ",
                        role,
                        b" ",
                        function,
                        b" during setup (",
                        library,
                        b")\n",
                    ],
                };
                for p in parts {
                    msg.push_bytes(p);
                }
                write_stderr(&msg);
            }
        }
        // SAFETY: restoring the default action, unblocking and re-raising are
        // async-signal-safe; the process ends with the signal's status.
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, sig);
            libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
            libc::raise(sig);
        }
    }
}

/// Waits until `fd` is readable or `timeout_ns` has passed (`ppoll` with one descriptor and
/// a nanosecond timeout); returns whether it is readable. An interrupted wait (`EINTR`)
/// returns `false`: the caller reads the clock and decides whether time is left.
///
/// # Real-time
/// One `ppoll` system call, blocking at most `timeout_ns`; no allocation or lock.
#[inline]
pub fn wait_readable_ns(fd: std::os::fd::BorrowedFd<'_>, timeout_ns: u64) -> bool {
    use std::os::fd::AsRawFd;
    let mut pfd = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `pfd` is one valid pollfd for an open descriptor borrowed for this call, `ts`
    // a valid timespec; a NULL signal mask leaves the thread's mask unchanged.
    let n = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    n > 0 && pfd.revents & libc::POLLIN != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_advances_and_sleep_until_waits() {
        let t0 = monotonic_ns();
        sleep_until_ns(t0 + 2_000_000);
        let t1 = monotonic_ns();
        assert!(
            t1 >= t0 + 2_000_000,
            "woke {} ns early",
            t0 + 2_000_000 - t1
        );
    }

    #[test]
    fn sleep_until_past_deadline_returns() {
        // A deadline 1 s in the past returns at once; the bound only tells "returns" from
        // "sleeps or hangs" (a relative sleep would last the machine's uptime), so it is
        // generous for this noisy VM. The sleeping thread is left behind on a failure.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let t0 = monotonic_ns();
            sleep_until_ns(t0.saturating_sub(1_000_000_000));
            let _ = tx.send(());
        });
        assert!(
            rx.recv_timeout(std::time::Duration::from_secs(1)).is_ok(),
            "sleep_until_ns with a past deadline did not return within 1 s"
        );
    }

    #[test]
    fn blocking_async_signals_leaves_fault_signals_alone() {
        use nix::sys::signal::Signal::*;
        std::thread::spawn(|| {
            block_signals(&ASYNC_SIGNALS).unwrap();
            let blocked = blocked_signals();
            // The README's list, written out here, not taken from ASYNC_SIGNALS.
            for s in [
                SIGINT, SIGTERM, SIGHUP, SIGUSR1, SIGUSR2, SIGCHLD, SIGPIPE, SIGALRM,
            ] {
                assert!(blocked.contains(&s), "{s:?} not blocked");
            }
            for s in [SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT] {
                assert!(!blocked.contains(&s), "{s:?} blocked");
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn allowed_cpus_is_within_configured() {
        let n = configured_cpus();
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty());
        assert!(allowed.iter().all(|&c| c < n), "{allowed:?} vs {n} CPUs");
    }
}
