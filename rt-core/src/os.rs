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

/// Blocks [`ASYNC_SIGNALS`] on the calling thread. The synchronous fault signals (SIGSEGV,
/// SIGBUS, SIGFPE, SIGILL, SIGABRT) stay unblocked: a blocked fault raised by a plugin would be
/// lost or kill the process without a trace.
pub fn block_async_signals() -> io::Result<()> {
    use nix::sys::signal::{pthread_sigmask, SigSet, SigmaskHow};
    let mut set = SigSet::empty();
    for s in ASYNC_SIGNALS {
        set.add(s);
    }
    pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), None).map_err(io::Error::from)
}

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

/// Blocks `signals` on the calling thread (threads spawned afterwards inherit the mask).
pub fn block_signals(signals: &[nix::sys::signal::Signal]) -> io::Result<()> {
    use nix::sys::signal::{pthread_sigmask, SigSet, SigmaskHow};
    let mut set = SigSet::empty();
    for &s in signals {
        set.add(s);
    }
    pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), None).map_err(io::Error::from)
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
        let t0 = monotonic_ns();
        sleep_until_ns(t0.saturating_sub(1_000_000_000));
        assert!(monotonic_ns() >= t0);
    }

    #[test]
    fn blocking_async_signals_leaves_fault_signals_alone() {
        use nix::sys::signal::Signal::*;
        std::thread::spawn(|| {
            block_async_signals().unwrap();
            let blocked = blocked_signals();
            for s in ASYNC_SIGNALS {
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
        assert!(allowed.iter().all(|&c| c < n.max(allowed.len())));
    }
}
