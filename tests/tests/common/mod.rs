//! Helpers shared by the integration tests: where the `rt-runner` binary, the C test plugins
//! and the other build products are, fresh temporary folders, root detection, running the
//! binary (to its end, or spawned with a timeout, waited for and signalled), run files,
//! reading `report.json`, the double integrator's trajectory computed independently of the
//! product, GEMS's value formatting through C's own `snprintf("%g")`, and checks of the
//! trace's and the process's shape; running a campaign and opening its results database.
//!
//! Nothing here uses the product's crates: the tests judge the binary from the outside.
#![allow(dead_code)] // each test file uses a different subset

use std::ffi::{c_char, CStr, OsStr, OsString};
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;

// ---------------------------------------------------------------------------------------
// Where things are
// ---------------------------------------------------------------------------------------

/// Folder with the C plugin libraries built by `build.rs`.
pub const PLUGINS: &str = env!("EMB_TEST_PLUGINS");

/// A library of the plugin folder.
pub fn plugin(name: &str) -> PathBuf {
    Path::new(PLUGINS).join(name)
}

/// The optional functions that `libminimal_obs.so` (an observer with only the required
/// functions) lacks.
pub const MINIMAL_OBS_MISSING: [&str; 11] = [
    "cloneObsContext",
    "getObsModelStateType",
    "setObsModelParameter",
    "setObsModelParameterUncertainty",
    "setObsParameter",
    "getObsStepDetails",
    "getObsModelParameterName",
    "getObsModelStateName",
    "getObsModelInputName",
    "getObsModelOutputName",
    "getObsParameterName",
];

/// The double-integrator set: model, optimizer, observer, simulation.
pub fn di() -> [PathBuf; 4] {
    [
        plugin("libdi_model.so"),
        plugin("libdi_opt.so"),
        plugin("libdi_obs.so"),
        plugin("libdi_sim.so"),
    ]
}

/// `<target>/<profile>/`: the test executable is `<target>/<profile>/deps/<name>-<hash>`.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    exe.parent()
        .and_then(Path::parent)
        .expect("the test executable lies in <target>/<profile>/deps")
        .to_path_buf()
}

/// A build product in `<target>/<profile>/` (the binary, the Rust plugin libraries), which
/// is not a dependency of this package: panics, saying so, when it has not been built.
pub fn artifact(name: &str) -> PathBuf {
    let p = profile_dir().join(name);
    if !p.is_file() {
        panic!(
            "build it first: cargo build --workspace (looked for {})",
            p.display()
        );
    }
    p
}

/// The `rt-runner` binary next to this test executable's `deps/` folder.
pub fn rt_runner() -> PathBuf {
    artifact("rt-runner")
}

/// Whether this process runs as root.
pub fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() == 0 }
}

/// For the tests that need root: whether this process runs as root; prints "skipped: needs
/// root" when it does not.
pub fn needs_root() -> bool {
    let root = is_root();
    if !root {
        eprintln!("skipped: needs root");
    }
    root
}

// ---------------------------------------------------------------------------------------
// Temporary folders
// ---------------------------------------------------------------------------------------

/// The environment variable that keeps a failed test's folders (any value but empty or `0`).
pub const KEEP_TEST_DIRS: &str = "EMBOCON_KEEP_TEST_DIRS";

/// Whether [`KEEP_TEST_DIRS`] asks to keep a failed test's folders.
pub fn keep_failed_test_dirs() -> bool {
    std::env::var_os(KEEP_TEST_DIRS).is_some_and(|v| !v.is_empty() && v != "0")
}

/// A fresh, empty folder under the system's temporary folder, removed when dropped: also
/// when the test fails, unless [`KEEP_TEST_DIRS`] is set, for a look at what was left.
#[derive(Debug)]
pub struct TempDir {
    path: PathBuf,
    keep_if_failed: bool,
}

impl TempDir {
    /// Creates `<tmp>/embocon-itest-<tag>-<pid>-<n>-<ns>`.
    pub fn new(tag: &str) -> Self {
        Self::new_in(&std::env::temp_dir(), tag)
    }

    /// Creates `<base>/embocon-itest-<tag>-<pid>-<n>-<ns>`.
    pub fn new_in(base: &Path, tag: &str) -> Self {
        Self::create(base, tag, keep_failed_test_dirs())
    }

    /// Creates `<base>/embocon-itest-<tag>-<pid>-<n>-<ns>`, kept when dropped during a
    /// panic if `keep_if_failed` (what [`KEEP_TEST_DIRS`] sets for [`TempDir::new_in`]).
    pub fn create(base: &Path, tag: &str, keep_if_failed: bool) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let path = base.join(format!(
            "embocon-itest-{tag}-{}-{n}-{ns}",
            std::process::id()
        ));
        fs::create_dir_all(&path)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
        TempDir {
            path,
            keep_if_failed,
        }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A path inside the folder.
    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }
}

/// Copies of the `rt-runner` binary and the double-integrator plugins, for a test that runs
/// them as user `nobody`: in a fresh folder under `/tmp` that every user may enter and read,
/// so that the test runs wherever the checkout lies (one in root's home folder is not
/// enterable by other users).
#[derive(Debug)]
pub struct PublicCopies {
    /// The folder (mode 0755; make a folder inside it writable for the run's output).
    pub dir: TempDir,
    /// The copy of the binary (mode 0755).
    pub bin: PathBuf,
    /// The copies of [`di`]'s libraries, in the same order (mode 0644).
    pub di: [PathBuf; 4],
}

impl PublicCopies {
    /// Makes the copies.
    pub fn new(tag: &str) -> Self {
        use std::os::unix::fs::PermissionsExt;
        // Not the temporary folder of TMPDIR, which may be private.
        let dir = TempDir::new_in(Path::new("/tmp"), tag);
        let copy = |from: &Path, mode: u32| {
            let to = dir.join(&from.file_name().expect("a file name").to_string_lossy());
            fs::copy(from, &to).unwrap_or_else(|e| panic!("copy {}: {e}", from.display()));
            fs::set_permissions(&to, fs::Permissions::from_mode(mode)).expect("chmod");
            to
        };
        fs::set_permissions(dir.path(), fs::Permissions::from_mode(0o755)).expect("chmod");
        let bin = copy(&rt_runner(), 0o755);
        let di = di().map(|p| copy(&p, 0o644));
        PublicCopies { dir, bin, di }
    }

    /// A command for the copied binary, set up as [`rt_runner_command`].
    pub fn command(&self) -> Command {
        let mut c = Command::new(&self.bin);
        c.stdin(Stdio::null()).env_remove("EMB_FAULT");
        c
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let failed = std::thread::panicking();
        if failed && self.keep_if_failed {
            eprintln!("test failed: its files are kept in {}", self.path.display());
            return;
        }
        if let Err(e) = fs::remove_dir_all(&self.path) {
            eprintln!("cannot remove {}: {e}", self.path.display());
        } else if failed {
            eprintln!(
                "test failed: {} removed ({KEEP_TEST_DIRS}=1 keeps a failed test's files)",
                self.path.display()
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// Running the binary
// ---------------------------------------------------------------------------------------

/// A command for `rt-runner` with no stdin and none of the fault-injection environment
/// inherited from whoever runs the tests.
pub fn rt_runner_command() -> Command {
    let mut c = Command::new(rt_runner());
    c.stdin(Stdio::null()).env_remove("EMB_FAULT");
    c
}

/// [`rt_runner_command`] with `cwd` as its current directory and `RUST_BACKTRACE=1`, so that
/// a panic would show in full (and [`Run::expect_no_panic`] would see it).
pub fn command(cwd: &Path) -> Command {
    let mut c = rt_runner_command();
    c.current_dir(cwd).env("RUST_BACKTRACE", "1");
    c
}

/// Sets this process's soft RLIMIT_CORE to 0 (children inherit it), so that the crash tests
/// do not write or pipe core dumps.
pub fn no_core_dumps() {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid, writable rlimit for getrlimit and a valid one for setrlimit;
    // lowering the soft limit needs no privilege and affects only core dump sizes.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_CORE, &mut lim) == 0 {
            lim.rlim_cur = 0;
            libc::setrlimit(libc::RLIMIT_CORE, &lim);
        }
    }
}

/// The argument vector `rt-runner args...` gets, argv[0] included.
pub fn argv_of<S: AsRef<OsStr>>(args: &[S]) -> Vec<String> {
    std::iter::once(rt_runner().display().to_string())
        .chain(
            args.iter()
                .map(|a| a.as_ref().to_string_lossy().into_owned()),
        )
        .collect()
}

/// What a finished `rt-runner` gave.
#[derive(Debug)]
pub struct Run {
    /// How it ended.
    pub status: ExitStatus,
    /// The exit code (`None` if killed by a signal).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
    /// The argument vector the binary saw, argv[0] included.
    pub argv: Vec<String>,
    /// From its start (or, for a spawned run, from the end of [`spawn`]) to its end.
    pub elapsed: Duration,
}

impl Run {
    fn new(
        status: ExitStatus,
        stdout: &[u8],
        stderr: &[u8],
        argv: Vec<String>,
        elapsed: Duration,
    ) -> Self {
        Run {
            status,
            code: status.code(),
            stdout: String::from_utf8_lossy(stdout).into_owned(),
            stderr: String::from_utf8_lossy(stderr).into_owned(),
            argv,
            elapsed,
        }
    }

    /// Everything about the run, for assertion messages.
    pub fn show(&self) -> String {
        format!(
            "{:?} ended with {} after {:?}\n--- stdout\n{}\n--- stderr\n{}",
            self.argv, self.status, self.elapsed, self.stdout, self.stderr
        )
    }

    /// Asserts the exit code, showing everything on failure.
    #[track_caller]
    pub fn expect_code(&self, code: i32) -> &Self {
        assert_eq!(self.code, Some(code), "exit code of {}", self.show());
        self
    }

    /// Asserts that the process was killed by signal `sig`.
    #[track_caller]
    pub fn expect_signal(&self, sig: i32) -> &Self {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(self.status.signal(), Some(sig), "{}", self.show());
        self
    }

    /// Asserts that stderr holds no panic and no backtrace.
    #[track_caller]
    pub fn expect_no_panic(&self) -> &Self {
        for bad in ["panicked", "stack backtrace", "RUST_BACKTRACE", "thread '"] {
            assert!(
                !self.stderr.contains(bad),
                "stderr contains {bad:?}: {}",
                self.show()
            );
        }
        self
    }

    /// Asserts that stderr is exactly one line, and returns it.
    #[track_caller]
    pub fn one_line_error(&self) -> &str {
        self.expect_no_panic();
        let text = self.stderr.trim_end_matches('\n');
        assert!(
            !text.is_empty() && !text.contains('\n'),
            "stderr is not one line: {}",
            self.show()
        );
        text
    }

    /// Asserts that stderr contains `what`.
    #[track_caller]
    pub fn expect_stderr(&self, what: &str) -> &Self {
        assert!(
            self.stderr.contains(what),
            "stderr lacks {what:?}: {}",
            self.show()
        );
        self
    }

    /// The last non-empty line of stderr.
    pub fn last_stderr_line(&self) -> &str {
        self.stderr
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("")
    }
}

/// Runs `c` (an `rt-runner` command, see [`rt_runner_command`]) with `args` to its end.
pub fn output_of<S: AsRef<OsStr>>(mut c: Command, args: &[S]) -> Run {
    c.args(args);
    let argv = argv_of(args);
    let start = Instant::now();
    let out = c
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", rt_runner().display()));
    Run::new(out.status, &out.stdout, &out.stderr, argv, start.elapsed())
}

/// A standard output that fails every write.
#[derive(Clone, Copy, Debug)]
pub enum BadStdout {
    /// `/dev/full`: every write fails with ENOSPC.
    DevFull,
    /// A pipe whose reading end is closed right after the start: writes fail with EPIPE,
    /// as in `rt-runner ... | head` once `head` has gone.
    ClosedPipe,
}

impl BadStdout {
    /// The error line the executive prints for a failed write to this stdout.
    pub fn error_line(self) -> &'static str {
        match self {
            BadStdout::DevFull => {
                "rt-runner: cannot write to stdout: No space left on device (os error 28)"
            }
            BadStdout::ClosedPipe => "rt-runner: cannot write to stdout: Broken pipe (os error 32)",
        }
    }
}

/// Runs `rt-runner args...` in `cwd` (see [`command`]) to its end with the standard output
/// `bad`; `stdout` of the result is empty.
pub fn run_with_bad_stdout<S: AsRef<OsStr>>(cwd: &Path, args: &[S], bad: BadStdout) -> Run {
    let mut c = command(cwd);
    c.args(args).stderr(Stdio::piped());
    match bad {
        BadStdout::DevFull => {
            let full = fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .expect("open /dev/full");
            c.stdout(full);
        }
        BadStdout::ClosedPipe => {
            c.stdout(Stdio::piped());
        }
    }
    let start = Instant::now();
    let mut child = c
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", rt_runner().display()));
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait for rt-runner");
    Run::new(out.status, &[], &out.stderr, argv_of(args), start.elapsed())
}

/// Runs `rt-runner args...` in `cwd` (see [`command`]) with the extra environment `env`.
pub fn run_in<S: AsRef<OsStr>>(cwd: &Path, args: &[S], env: &[(&str, &str)]) -> Run {
    let mut c = command(cwd);
    c.envs(env.iter().copied());
    output_of(c, args)
}

/// `-r` arguments: `-r <libs...> <steps>`.
pub fn gems_args(libs: &[PathBuf], steps: &str) -> Vec<OsString> {
    let mut a = vec![OsString::from("-r")];
    a.extend(libs.iter().map(|p| p.as_os_str().to_owned()));
    a.push(steps.into());
    a
}

/// Where a spawned run's stdout and stderr go.
pub enum Capture {
    /// Pipes, each drained by a thread of this process (so the child never blocks on one).
    Pipes,
    /// `stdout.txt` and `stderr.txt` in this folder: a long run can neither block on a full
    /// pipe nor escape a timeout, and this process does no work while it runs.
    Files(PathBuf),
}

enum Sink {
    Pipes {
        out: JoinHandle<Vec<u8>>,
        err: JoinHandle<Vec<u8>>,
    },
    Files(PathBuf),
}

impl Sink {
    /// How often [`Running::finish`] polls the child: the file-captured runs are the long
    /// timing runs, polled less often to stay out of their way.
    fn poll(&self) -> Duration {
        match self {
            Sink::Pipes { .. } => Duration::from_millis(5),
            Sink::Files(_) => Duration::from_millis(20),
        }
    }

    /// Stdout and stderr, once the child has ended.
    fn collect(self) -> (Vec<u8>, Vec<u8>) {
        match self {
            Sink::Pipes { out, err } => (
                out.join().unwrap_or_default(),
                err.join().unwrap_or_default(),
            ),
            Sink::Files(dir) => (
                fs::read(dir.join("stdout.txt")).unwrap_or_default(),
                fs::read(dir.join("stderr.txt")).unwrap_or_default(),
            ),
        }
    }
}

fn drain(mut from: impl Read + Send + 'static) -> JoinHandle<Vec<u8>> {
    std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = from.read_to_end(&mut s);
        s
    })
}

/// A spawned `rt-runner`, see [`spawn`].
pub struct Running {
    /// The child process.
    pub child: Child,
    argv: Vec<String>,
    start: Instant,
    sink: Sink,
    /// How it ended, when [`Running::wait_until`] saw it end (and reaped it).
    exited: Option<ExitStatus>,
}

/// Starts `c` (an `rt-runner` command) with `args`, its output going to `capture`.
pub fn spawn<S: AsRef<OsStr>>(mut c: Command, args: &[S], capture: Capture) -> Running {
    c.args(args);
    let argv = argv_of(args);
    match &capture {
        Capture::Pipes => {
            c.stdout(Stdio::piped()).stderr(Stdio::piped());
        }
        Capture::Files(dir) => {
            let file = |name: &str| {
                let p = dir.join(name);
                fs::File::create(&p)
                    .unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()))
            };
            c.stdout(file("stdout.txt")).stderr(file("stderr.txt"));
        }
    }
    let mut child = c
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {argv:?}: {e}"));
    let sink = match capture {
        Capture::Pipes => Sink::Pipes {
            out: drain(child.stdout.take().expect("piped stdout")),
            err: drain(child.stderr.take().expect("piped stderr")),
        },
        Capture::Files(dir) => Sink::Files(dir),
    };
    Running {
        child,
        argv,
        start: Instant::now(),
        sink,
        exited: None,
    }
}

impl Running {
    /// The child's pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Polls until `ready(pid)` holds or the child has ended; after `timeout` kills the
    /// child (by its own handle), reaps it and fails, showing its threads.
    pub fn wait_until(&mut self, timeout: Duration, mut ready: impl FnMut(u32) -> bool) {
        let pid = self.pid();
        let start = Instant::now();
        while !ready(pid) {
            if start.elapsed() > timeout {
                let diag = threads_of(pid);
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "{:?} did not start within {timeout:?}; killed; its threads:\n{diag}",
                    self.argv
                );
            }
            if let Some(status) = self.child.try_wait().expect("poll the child") {
                self.exited = Some(status);
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends `sig` to the child, which must not have ended yet.
    pub fn signal(&self, sig: libc::c_int) {
        assert!(
            self.exited.is_none(),
            "{:?} ended ({:?}) before it could be sent signal {sig}",
            self.argv,
            self.exited
        );
        // SAFETY: kill(2) with the pid of our own child, which has not been reaped (no wait
        // or try_wait has returned its status, checked above), so the pid cannot have been
        // reused; it touches no memory of this process.
        let rc = unsafe { libc::kill(self.pid() as libc::pid_t, sig) };
        assert_eq!(
            rc,
            0,
            "kill({sig}) of {:?}: {}",
            self.argv,
            std::io::Error::last_os_error()
        );
    }

    /// Waits for the child at most `timeout` (from this call), killing it (by its own
    /// handle) and failing after that, and collects its output.
    pub fn finish(mut self, timeout: Duration) -> Run {
        let waited = Instant::now();
        let status = loop {
            if let Some(status) = self.exited {
                break status;
            }
            if let Some(status) = self.child.try_wait().expect("poll rt-runner") {
                break status;
            }
            if waited.elapsed() > timeout {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let (_, stderr) = self.sink.collect();
                panic!(
                    "{:?} did not end within {timeout:?}; killed\n--- stderr\n{}",
                    self.argv,
                    String::from_utf8_lossy(&stderr)
                );
            }
            std::thread::sleep(self.sink.poll());
        };
        let elapsed = self.start.elapsed();
        let (stdout, stderr) = self.sink.collect();
        Run::new(status, &stdout, &stderr, self.argv, elapsed)
    }
}

/// Whether a thread of `pid` blocks `sig`. The executive blocks SIGINT and SIGTERM in its
/// main thread before it spawns the RT and logger threads, which inherit the mask, and then
/// waits for them with `sigtimedwait`. Only the spawned threads are checked reliably: while
/// the main thread sleeps in `sigtimedwait`, the kernel shows the awaited signals as
/// unblocked in its `SigBlk`.
pub fn blocks_signal(pid: u32, sig: libc::c_int) -> bool {
    let Ok(tasks) = fs::read_dir(format!("/proc/{pid}/task")) else {
        return false;
    };
    tasks.flatten().any(|t| {
        fs::read_to_string(t.path().join("status"))
            .ok()
            .and_then(|status| {
                status
                    .lines()
                    .find_map(|l| l.strip_prefix("SigBlk:"))
                    .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
            })
            .is_some_and(|m| m & (1 << (sig - 1)) != 0)
    })
}

/// For a failure message: each thread of `pid` with its name, state, kernel wait channel
/// and blocked signals.
pub fn threads_of(pid: u32) -> String {
    let mut out = String::new();
    let Ok(tasks) = fs::read_dir(format!("/proc/{pid}/task")) else {
        return format!("/proc/{pid}/task is not readable");
    };
    for t in tasks.flatten() {
        let dir = t.path();
        let status = fs::read_to_string(dir.join("status")).unwrap_or_default();
        let field = |k: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(k))
                .unwrap_or("?")
                .trim()
                .to_string()
        };
        let wchan = fs::read_to_string(dir.join("wchan")).unwrap_or_default();
        out.push_str(&format!(
            "tid {} {} state {} wchan {} SigBlk {}\n",
            t.file_name().to_string_lossy(),
            field("Name:"),
            field("State:"),
            wchan.trim(),
            field("SigBlk:")
        ));
    }
    out
}

// ---------------------------------------------------------------------------------------
// Other commands
// ---------------------------------------------------------------------------------------

/// Runs a command to completion; panics if it cannot start.
pub fn output(cmd: &mut Command) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"))
}

/// Runs a command and asserts it succeeded, showing its output otherwise.
#[track_caller]
pub fn output_ok(cmd: &mut Command, what: &str) -> Output {
    let out = output(cmd);
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{cmd:?}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

// ---------------------------------------------------------------------------------------
// Files
// ---------------------------------------------------------------------------------------

/// A TOML literal string (no escapes; test paths hold no `'`).
pub fn toml_str(p: &Path) -> String {
    let s = p.display().to_string();
    assert!(
        !s.contains('\''),
        "path {s} cannot be a TOML literal string"
    );
    format!("'{s}'")
}

/// The `[plugins]` table of a run file for model, optimizer, observer, simulation.
pub fn plugins_table(libs: &[PathBuf; 4]) -> String {
    format!(
        "[plugins]\nmodel = {}\noptimizer = {}\nobserver = {}\nsimulation = {}\n",
        toml_str(&libs[0]),
        toml_str(&libs[1]),
        toml_str(&libs[2]),
        toml_str(&libs[3])
    )
}

/// Real-time settings that need no privileges, for runs that must work as any user.
pub const UNPRIVILEGED: &str =
    "[realtime]\npolicy = \"other\"\nlock_memory = false\ncpu_dma_latency = false\n";

/// `config/<name>` with this build's crane plugins, free-running without privileges, plots
/// off, `steps` steps.
pub fn crane_free_run(name: &str, steps: u64) -> String {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let text = read(&config.join(name));
    let lib = |name: &str| format!("'{}'", artifact(name).display());
    let mut out = String::new();
    let mut table = "";
    for line in text.lines() {
        if let Some(t) = line.strip_prefix('[') {
            table = t.trim_end_matches(']');
        }
        let key = line.split('=').next().unwrap_or("").trim();
        let line = match (table, key) {
            ("env", "CRANE_SIM_CONFIG") => {
                let conf = line.split('"').nth(1).expect("a quoted path");
                let conf = conf.replace("${CONFIG_DIR}", config.to_str().expect("UTF-8 paths"));
                format!("CRANE_SIM_CONFIG = '{conf}'")
            }
            ("plugins", "model") => format!("model = {}", lib("libcrane_model.so")),
            ("plugins", "optimizer") => format!("optimizer = {}", lib("libcrane_mpc.so")),
            ("plugins", "observer") => format!("observer = {}", lib("libcrane_ekf.so")),
            ("plugins", "simulation") => format!("simulation = {}", lib("libcrane_sim.so")),
            ("cycle", "period_us") => "period_us = 0".into(),
            ("cycle", "steps") => format!("steps = {steps}"),
            ("realtime", _) | ("output", _) => continue,
            _ => line.to_string(),
        };
        out.push_str(&line);
        out.push('\n');
    }
    out + UNPRIVILEGED + "pin = false\n[output]\nplots = false\n"
}

/// Writes `dir/name` with `text` and returns its path.
pub fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    fs::write(&p, text).unwrap_or_else(|e| panic!("cannot write {}: {e}", p.display()));
    p
}

/// The 1-based line of the first line of `text` that starts with `prefix`.
pub fn line_of(text: &str, prefix: &str) -> usize {
    text.lines()
        .position(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no line starting with {prefix:?} in\n{text}"))
        + 1
}

/// Reads a file as text, panicking with its path.
pub fn read(p: &Path) -> String {
    fs::read_to_string(p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

// ---------------------------------------------------------------------------------------
// JSON
// ---------------------------------------------------------------------------------------

/// Reads and parses a JSON file, panicking with its path.
pub fn read_json(path: &Path) -> Value {
    let text = read(path);
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{} does not parse: {e}\n{text}", path.display()))
}

/// Reads and parses `report.json` in the run folder `out`.
pub fn report(out: &Path) -> Value {
    read_json(&out.join("report.json"))
}

/// Strict accessors of a JSON value: each panics unless the value has the asked-for shape
/// (where indexing a `Value` would give `null`).
pub trait JsonExt {
    /// The member `key` of an object.
    fn member(&self, key: &str) -> &Value;
    /// A string value.
    fn str(&self) -> &str;
    /// A number value.
    fn num(&self) -> f64;
    /// A count: a non-negative integer.
    fn count(&self) -> u64;
    /// An array value.
    fn arr(&self) -> &[Value];
}

impl JsonExt for Value {
    #[track_caller]
    fn member(&self, key: &str) -> &Value {
        match self {
            Value::Object(m) => m
                .get(key)
                .unwrap_or_else(|| panic!("no key {key:?} in {self}")),
            _ => panic!("not an object: {self}"),
        }
    }

    #[track_caller]
    fn str(&self) -> &str {
        self.as_str()
            .unwrap_or_else(|| panic!("not a string: {self}"))
    }

    #[track_caller]
    fn num(&self) -> f64 {
        self.as_f64()
            .unwrap_or_else(|| panic!("not a number: {self}"))
    }

    #[track_caller]
    fn count(&self) -> u64 {
        self.as_u64()
            .unwrap_or_else(|| panic!("not a count: {self}"))
    }

    #[track_caller]
    fn arr(&self) -> &[Value] {
        self.as_array()
            .unwrap_or_else(|| panic!("not an array: {self}"))
    }
}

// ---------------------------------------------------------------------------------------
// GEMS traces and the double integrator
// ---------------------------------------------------------------------------------------

/// A GEMS value: `round(v, 5)` = `floor(v * 1e5 + 0.5) / 1e5`, printed by C's
/// `snprintf("%g")` (what a default C++ `ostream` prints).
pub fn gems_value(v: f64) -> String {
    let r = (v * 1e5 + 0.5).floor() / 1e5;
    let mut buf = [0 as c_char; 64];
    // SAFETY: `buf` is 64 writable bytes and snprintf is told so; the format "%g" consumes
    // exactly one double, which `r` is (an f64 is passed as a C double through varargs).
    let n = unsafe { libc::snprintf(buf.as_mut_ptr(), buf.len(), c"%g".as_ptr(), r) };
    assert!(n > 0 && (n as usize) < buf.len(), "snprintf gave {n}");
    // SAFETY: snprintf NUL-terminated the output inside `buf` (n < buf.len()).
    let s = unsafe { CStr::from_ptr(buf.as_ptr()) };
    s.to_str().expect("%g output is ASCII").to_string()
}

/// A trace row: the step, then each value formatted the GEMS way and followed by a tab.
pub fn gems_row(step: usize, values: &[f64]) -> String {
    let mut s = format!("{step}\t");
    for &v in values {
        s.push_str(&gems_value(v));
        s.push('\t');
    }
    s
}

/// One step of the double integrator, as its README gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiStep {
    /// The observer's estimate (pos, vel).
    pub x: [f64; 2],
    /// The measurement (pos, vel).
    pub y: [f64; 2],
    /// The force.
    pub u: f64,
    /// The mass reported by the plant.
    pub p: f64,
}

impl DiStep {
    /// The row's values in trace order: x, y, u, p.
    pub fn values(&self) -> [f64; 6] {
        [self.x[0], self.x[1], self.y[0], self.y[1], self.u, self.p]
    }
}

/// The double integrator under GEMS's setup and order, computed here from its README:
/// `u0 = 0`, `x0 = getInitialState = (1, 0)` (no setup sample); each step the optimizer
/// `u = -(kp*pos + kd*vel)` with kp = 2, kd = 3 on the current estimate, then the plant's
/// exact discretisation with dt = 0.01 and mass 1 (the README's C expression tree), then the
/// pass-through observer `x = y`.
pub fn di_gems_trajectory(steps: usize) -> Vec<DiStep> {
    let (kp, kd, dt, mass) = (2.0_f64, 3.0_f64, 0.01_f64, 1.0_f64);
    let mut x = [1.0_f64, 0.0];
    let (mut pos, mut vel) = (1.0_f64, 0.0_f64);
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let u = -(kp * x[0] + kd * x[1]);
        let a = u / mass;
        pos += vel * dt + 0.5 * a * dt * dt;
        vel += a * dt;
        let y = [pos, vel];
        x = y;
        out.push(DiStep { x, y, u, p: mass });
    }
    out
}

/// The data rows of a trace (lines that start with a digit), without their newline.
pub fn data_rows(trace: &str) -> Vec<&str> {
    trace
        .lines()
        .filter(|l| l.as_bytes().first().is_some_and(u8::is_ascii_digit))
        .collect()
}

/// Checks that a trace holds complete rows numbered 0..N-1, each with `values` values
/// (each followed by a tab), and ends with a blank line and the `# Arguments:` trailer.
/// Returns N.
pub fn check_complete_trace(trace: &str, values: usize) -> usize {
    complete_trace(trace, values, false)
}

/// [`check_complete_trace`], and every value is a finite number.
pub fn check_complete_finite_trace(trace: &str, values: usize) -> usize {
    complete_trace(trace, values, true)
}

fn complete_trace(trace: &str, values: usize, finite: bool) -> usize {
    assert!(
        trace.ends_with('\n'),
        "the trace does not end with a newline"
    );
    let lines: Vec<&str> = trace.lines().collect();
    let header = lines
        .iter()
        .position(|l| l.starts_with("#step\t"))
        .expect("a #step header line");
    let n = lines.len();
    assert!(n >= header + 3, "no trailer after the header");
    assert!(
        lines[n - 1].starts_with("# Arguments: "),
        "the last line is not the trailer: {:?}",
        lines[n - 1]
    );
    assert_eq!(lines[n - 2], "", "no blank line before the trailer");
    let rows = &lines[header + 1..n - 2];
    for (i, row) in rows.iter().enumerate() {
        let fields: Vec<&str> = row.split('\t').collect();
        assert_eq!(
            fields.len(),
            values + 2,
            "row {i} has not {values} tab-terminated values: {row:?}"
        );
        assert_eq!(
            fields[0],
            i.to_string(),
            "row {i} is numbered {:?}",
            fields[0]
        );
        assert_eq!(fields[values + 1], "", "row {i} does not end with a tab");
        for f in &fields[1..=values] {
            assert!(!f.is_empty(), "row {i} has an empty value: {row:?}");
            if finite {
                let v: f64 = f
                    .parse()
                    .unwrap_or_else(|_| panic!("row {i}: {f:?} is not a number: {row:?}"));
                assert!(v.is_finite(), "row {i}: {f:?} is not finite");
            }
        }
    }
    rows.len()
}

// ---------------------------------------------------------------------------------------
// Threads, from /proc
// ---------------------------------------------------------------------------------------

/// proc(5): field 39 of `stat`, the CPU the thread last ran on.
pub const STAT_PROCESSOR: usize = 39;
/// proc(5): field 40 of `stat`, the RT priority.
pub const STAT_RT_PRIORITY: usize = 40;
/// proc(5): field 41 of `stat`, the policy (1 = SCHED_FIFO).
pub const STAT_POLICY: usize = 41;

/// The tids and names (`comm`) of the threads of `pid`.
pub fn threads(pid: u32) -> Vec<(u32, String)> {
    let Ok(dir) = fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    dir.filter_map(|e| {
        let tid: u32 = e.ok()?.file_name().to_str()?.parse().ok()?;
        let comm = fs::read_to_string(format!("/proc/{pid}/task/{tid}/comm")).ok()?;
        Some((tid, comm.trim_end().to_string()))
    })
    .collect()
}

/// Polls until `pid` has a thread named `name`.
pub fn wait_for_thread(pid: u32, name: &str, timeout: Duration) -> Option<u32> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some((tid, _)) = threads(pid).into_iter().find(|(_, c)| c == name) {
            return Some(tid);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// Field `n` (1-based, as in proc(5)) of `/proc/<pid>/task/<tid>/stat`.
pub fn stat_field(pid: u32, tid: u32, n: usize) -> Option<u64> {
    let s = fs::read_to_string(format!("/proc/{pid}/task/{tid}/stat")).ok()?;
    // comm (field 2) is in parentheses and may contain anything: fields 3.. follow the last ')'.
    let rest = &s[s.rfind(')')? + 1..];
    rest.split_whitespace().nth(n - 3)?.parse().ok()
}

/// A `Key:` line of a `/proc/.../status` file.
pub fn status_value(path: &str, key: &str) -> Option<String> {
    fs::read_to_string(path).ok()?.lines().find_map(|l| {
        l.strip_prefix(key)
            .and_then(|v| v.strip_prefix(':'))
            .map(|v| v.trim().to_string())
    })
}

/// The arguments `campaign DIR/campaign.toml --out OUT EXTRA...`.
pub fn campaign_args(dir: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "campaign".into(),
        dir.join("campaign.toml").display().to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// `rt-runner campaign DIR/campaign.toml --out OUT EXTRA...`, run in `dir` to its end.
pub fn campaign(dir: &Path, out: &Path, extra: &[&str]) -> Run {
    campaign_with(command(dir), dir, out, extra)
}

/// [`campaign`] through the command `c` (one with another `PATH`, say).
pub fn campaign_with(c: Command, dir: &Path, out: &Path, extra: &[&str]) -> Run {
    output_of(c, &campaign_args(dir, out, extra))
}

/// The results database of a campaign's output folder.
pub fn db_of(out: &Path) -> rusqlite::Connection {
    rusqlite::Connection::open(out.join("results.sqlite")).expect("the database opens")
}
