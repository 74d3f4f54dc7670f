//! The operating-system calls of the service: the children's process settings, the
//! threads' CPU affinity, signals to a run's process group. Every `unsafe` block is here.

use std::io;
use std::process::Command;
use std::sync::OnceLock;

static START_MASK: OnceLock<Vec<usize>> = OnceLock::new();

/// Remembers the CPUs this process may run on, before the service takes a run's RT CPU
/// out of them: children get this mask back.
pub fn remember_affinity() {
    let _ = START_MASK.set(current_affinity());
}

/// The CPUs the calling thread may run on.
pub fn current_affinity() -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is a valid (empty) set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a cpu_set_t of the size passed; pid 0 is this thread.
    let r = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if r != 0 {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: `i` is below CPU_SETSIZE, the set's capacity.
        .filter(|&i| unsafe { libc::CPU_ISSET(i, &set) })
        .collect()
}

fn cpu_set(cpus: &[usize]) -> libc::cpu_set_t {
    // SAFETY: an all-zero cpu_set_t is a valid (empty) set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
        // SAFETY: `c` is below CPU_SETSIZE, the set's capacity.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    set
}

/// The CPUs the service's threads use while a run pins its RT thread to `rt_cpu`: the mask
/// the service started with, less that CPU (unchanged when that would leave none).
pub fn service_cpus(rt_cpu: Option<usize>) -> Vec<usize> {
    let start = START_MASK.get().cloned().unwrap_or_else(current_affinity);
    let without: Vec<usize> = start
        .iter()
        .copied()
        .filter(|&c| Some(c) != rt_cpu)
        .collect();
    if without.is_empty() {
        start
    } else {
        without
    }
}

/// Sets the affinity of every thread of this process to `cpus` (threads started later
/// inherit it from the thread that starts them). Returns how many threads it set.
pub fn set_all_threads_affinity(cpus: &[usize]) -> io::Result<usize> {
    let set = cpu_set(cpus);
    let mut n = 0;
    for entry in std::fs::read_dir("/proc/self/task")? {
        let Ok(tid) = entry?.file_name().to_string_lossy().parse::<libc::pid_t>() else {
            continue;
        };
        // SAFETY: `set` is a valid cpu_set_t of the size passed; a thread that ended
        // meanwhile makes the call fail with ESRCH, which is ignored.
        let r =
            unsafe { libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) };
        if r == 0 {
            n += 1;
        }
    }
    Ok(n)
}

/// The CPUs online (not only those of this process's mask).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// This thread's scheduling policy (`SCHED_OTHER` is 0).
pub fn current_policy() -> i32 {
    // SAFETY: sched_getscheduler(0) asks about the calling thread; it has no preconditions.
    unsafe { libc::sched_getscheduler(0) }
}

/// Prepares a child: its own process group, the CPU mask the service started with, and a
/// stop at a cycle boundary when the service's process dies.
///
/// The kernel sends the parent-death signal each time the child is handed to another
/// parent, and a dying multi-threaded service hands it from thread to thread: a run would
/// get SIGTERM several times, and a second SIGTERM before a cycle boundary abandons the RT
/// thread. So the forked child stays a single-threaded keeper that ignores SIGINT, SIGTERM
/// and SIGHUP, has `PR_SET_PDEATHSIG` = SIGKILL, forks the run (which gets
/// `PR_SET_PDEATHSIG` = SIGTERM, once, when its keeper dies), waits for it, and ends the way
/// it ended (its exit status, or killed by its signal). The process group is the keeper's
/// pid; the run is the keeper's only child.
pub fn child_settings(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid has no preconditions.
    let service = unsafe { libc::getpid() };
    let set = cpu_set(&START_MASK.get().cloned().unwrap_or_else(current_affinity));
    cmd.process_group(0);
    // SAFETY: the closure runs between fork and exec in a child of a multi-threaded process
    // and calls only async-signal-safe functions (fork, prctl, getpid, getppid, signal,
    // sched_setaffinity, syscall(close_range), waitpid, kill, _exit) on values copied before
    // the fork; the keeper branch never returns.
    unsafe {
        cmd.pre_exec(move || {
            let keeper = libc::getpid();
            let run = libc::fork();
            if run < 0 {
                return Err(io::Error::last_os_error());
            }
            if run == 0 {
                // The run: SIGTERM when its keeper dies, once.
                if libc::prctl(
                    libc::PR_SET_PDEATHSIG,
                    libc::SIGTERM as libc::c_ulong,
                    0,
                    0,
                    0,
                ) != 0
                {
                    return Err(io::Error::last_os_error());
                }
                if libc::getppid() != keeper {
                    libc::_exit(1);
                }
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                return Ok(());
            }
            // The keeper.
            for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGPIPE] {
                libc::signal(sig, libc::SIG_IGN);
            }
            libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            );
            if libc::getppid() != service {
                // The service died before the prctl.
                libc::kill(run, libc::SIGTERM);
            }
            // Close every descriptor but the standard ones, among them the pipe on which the
            // service learns that the exec succeeded (the run holds its own copy).
            libc::syscall(libc::SYS_close_range, 3u32, u32::MAX, 0u32);
            let mut status = 0;
            loop {
                let r = libc::waitpid(run, &mut status, 0);
                if r == run {
                    break;
                }
                if r < 0 && *libc::__errno_location() != libc::EINTR {
                    libc::_exit(127);
                }
            }
            if libc::WIFSIGNALED(status) {
                let sig = libc::WTERMSIG(status);
                libc::signal(sig, libc::SIG_DFL);
                libc::kill(libc::getpid(), sig);
                libc::_exit(128 + sig);
            }
            libc::_exit(libc::WEXITSTATUS(status));
        });
    }
}

/// The run under a keeper started with [`child_settings`]: the keeper's only child.
pub fn run_pid(keeper: u32) -> Option<u32> {
    let rd = std::fs::read_dir(format!("/proc/{keeper}/task")).ok()?;
    for t in rd.flatten() {
        if let Ok(s) = std::fs::read_to_string(t.path().join("children")) {
            if let Some(p) = s.split_whitespace().next().and_then(|p| p.parse().ok()) {
                return Some(p);
            }
        }
    }
    None
}

/// Sends `sig` to the process group `pgid` (a child started with [`child_settings`]).
pub fn signal_group(pgid: u32, sig: i32) -> io::Result<()> {
    // SAFETY: kill with a negative pid signals that process group; no memory is involved.
    let r = unsafe { libc::kill(-(pgid as libc::pid_t), sig) };
    if r == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// The host name (`uname -n`) and the kernel release and version (`uname -r -v`).
pub fn uname() -> (String, String) {
    // SAFETY: an all-zero utsname is valid storage for uname to fill.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    // SAFETY: `u` is a utsname the call fills; it has no other precondition.
    if unsafe { libc::uname(&mut u) } != 0 {
        return (String::new(), String::new());
    }
    let field = |f: &[libc::c_char]| -> String {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    (
        field(&u.nodename),
        format!("{} {}", field(&u.release), field(&u.version)),
    )
}
