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

/// Waits up to `timeout` for one of `signals` (which the caller must have blocked), with
/// `sigtimedwait`. Returns the signal, or `None` on timeout.
pub fn wait_for_signal(
    signals: &[nix::sys::signal::Signal],
    timeout: std::time::Duration,
) -> Option<nix::sys::signal::Signal> {
    let mut set = nix::sys::signal::SigSet::empty();
    for &s in signals {
        set.add(s);
    }
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: the set and timespec are valid; the siginfo pointer may be NULL.
    let rc = unsafe { libc::sigtimedwait(set.as_ref(), std::ptr::null_mut(), &ts) };
    if rc > 0 {
        nix::sys::signal::Signal::try_from(rc).ok()
    } else {
        None
    }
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

/// The flight recorder: a fault handler for the RT thread.
///
/// When a plugin raises SIGSEGV, SIGBUS, SIGFPE, SIGILL or SIGABRT on the RT thread, the
/// handler records the signal, waits (bounded) until the logger thread has drained the ring
/// and flushed the files ([`crash::mark_flushed`]), writes one last line to stderr naming the
/// signal, the plugin role and function in flight and the step, then restores the default
/// action and re-raises the signal, so that the process ends with the signal's status.
/// Everything the handler does is async-signal-safe: atomic loads and stores, `nanosleep`,
/// `write`, `signal`, `pthread_sigmask`, `raise`, and formatting into a stack buffer.
pub mod crash {
    use std::sync::atomic::{AtomicBool, AtomicI32, AtomicPtr, Ordering};

    use crate::cycle::Status;

    static STATUS: AtomicPtr<Status> = AtomicPtr::new(std::ptr::null_mut());
    static SIGNAL: AtomicI32 = AtomicI32::new(0);
    static FLUSHED: AtomicBool = AtomicBool::new(false);
    static RT_TID: AtomicI32 = AtomicI32::new(0);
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
        FLUSHED.store(false, Ordering::Release);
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

    impl std::fmt::Write for StackBuf {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            let n = s.len().min(self.buf.len() - self.len);
            self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
            self.len += n;
            Ok(())
        }
    }

    extern "C" fn handler(sig: libc::c_int, _info: *mut libc::siginfo_t, _ctx: *mut libc::c_void) {
        let on_rt = RT_TID.load(Ordering::Acquire) == super::gettid();
        let first = on_rt
            && SIGNAL
                .compare_exchange(0, sig, Ordering::AcqRel, Ordering::Acquire)
                .is_ok();
        if first {
            let ts = libc::timespec {
                tv_sec: 0,
                tv_nsec: 1_000_000,
            };
            let mut waited = 0;
            while !FLUSHED.load(Ordering::Acquire) && waited < FLUSH_WAIT_MS.load(Ordering::Acquire)
            {
                // SAFETY: nanosleep is async-signal-safe; `ts` is valid.
                unsafe { libc::nanosleep(&ts, std::ptr::null_mut()) };
                waited += 1;
            }
            let mut msg = StackBuf {
                buf: [0; 512],
                len: 0,
            };
            let status = STATUS.load(Ordering::Acquire);
            // SAFETY: STATUS points to the run's Status while the handlers are installed.
            let in_flight = unsafe { status.as_ref() }.and_then(|s| s.in_flight());
            use std::fmt::Write as _;
            let _ = match in_flight {
                Some((call, 0)) => writeln!(
                    msg,
                    "rt-runner: crash: {} in {} {} at step 0; no step had completed",
                    signal_name(sig),
                    call.role(),
                    call.function(),
                ),
                Some((call, step)) => writeln!(
                    msg,
                    "rt-runner: crash: {} in {} {} at step {step}; steps 0-{} are on disk{}",
                    signal_name(sig),
                    call.role(),
                    call.function(),
                    step - 1,
                    if FLUSHED.load(Ordering::Acquire) {
                        ""
                    } else {
                        " (the logger did not confirm in time)"
                    }
                ),
                None => writeln!(
                    msg,
                    "rt-runner: crash: {} on the RT thread outside a plugin call",
                    signal_name(sig)
                ),
            };
            // SAFETY: write(2) on stderr with a valid buffer is async-signal-safe.
            unsafe { libc::write(2, msg.buf.as_ptr().cast(), msg.len) };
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
