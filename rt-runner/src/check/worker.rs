//! The worker process and its protocol: the parent starts `rt-runner --check-worker ...`
//! and reads its event lines; the worker calls the plugin and writes them.

use std::ffi::OsString;
use std::io::{self, BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use rt_core::plugin::{exports_instead, LoadedLibrary, Observer, Optimizer, Role};
use rt_core::supervisor::PluginPaths;

use crate::cli::exit::{Exit, ExitCode};

use super::estimator::test_estimator;
use super::model::test_model;
use super::render::order_of;
use super::setup::test_setup;
use super::simulation::test_simulation;
use super::verdict::Verdict::{Fail, Pass, Skip};
use super::verdict::{pass, Counts, Verdict};
use super::WORKER_ARG;

/// How a worker ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum Ending {
    /// Exit status 0.
    Exited0,
    /// Another exit status.
    Exited(i32),
    /// Killed by a signal.
    Signal(i32),
    /// Killed by us after the timeout.
    TimedOut(Duration),
    /// Could not be started.
    NotStarted(String),
}

/// Starts a worker and feeds every line of its stdout to `on_line` until it ends or
/// `timeout` passes.
pub(super) fn run_worker(
    exe: &Path,
    args: &[OsString],
    timeout: Duration,
    mut on_line: impl FnMut(String) -> io::Result<()>,
) -> io::Result<Ending> {
    let started = Instant::now();
    let deadline = started + timeout;
    let mut child: Child = match Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
    {
        Ok(c) => c,
        Err(e) => return Ok(Ending::NotStarted(format!("{}: {e}", exe.display()))),
    };
    let stdout = child.stdout.take().expect("stdout is piped");
    let (tx, rx) = mpsc::channel::<String>();
    // The reader ends at EOF, when the worker and everything it started have closed the pipe.
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        let mut buf = Vec::new();
        loop {
            buf.clear();
            match reader.read_until(b'\n', &mut buf) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    while buf.last().is_some_and(|&b| b == b'\n' || b == b'\r') {
                        buf.pop();
                    }
                    if tx.send(String::from_utf8_lossy(&buf).into_owned()).is_err() {
                        break;
                    }
                }
            }
        }
    });
    let kill = |child: &mut Child| {
        // The worker is our own child; SIGKILL it and reap it.
        let _ = child.kill();
        let _ = child.wait();
        Ok(Ending::TimedOut(started.elapsed()))
    };
    loop {
        let now = Instant::now();
        if now >= deadline {
            return kill(&mut child);
        }
        match rx.recv_timeout(deadline - now) {
            Ok(line) => on_line(line)?,
            Err(mpsc::RecvTimeoutError::Timeout) => return kill(&mut child),
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    loop {
        match child.try_wait()? {
            Some(status) => return Ok(classify(status)),
            None if Instant::now() >= deadline => return kill(&mut child),
            None => std::thread::sleep(Duration::from_millis(2)),
        }
    }
}

fn classify(status: ExitStatus) -> Ending {
    match (status.code(), status.signal()) {
        (Some(0), _) => Ending::Exited0,
        (Some(c), _) => Ending::Exited(c),
        (None, Some(s)) => Ending::Signal(s),
        (None, None) => Ending::Exited(-1),
    }
}

/// `SIGSEGV` for 11, or `signal 99` for a number without a name.
pub(super) fn signal_name(sig: i32) -> String {
    nix::sys::signal::Signal::try_from(sig)
        .map(|s| s.as_str().to_string())
        .unwrap_or_else(|_| format!("signal {sig}"))
}

fn role_from_key(key: &str) -> Option<Role> {
    [
        Role::Model,
        Role::OptimizerModel,
        Role::ObserverModel,
        Role::Optimizer,
        Role::Observer,
        Role::Simulation,
    ]
    .into_iter()
    .find(|r| r.key() == key)
}

/// The prefix of every event line a worker prints.
pub(super) const TAG: &str = "@@check ";

/// The hidden worker entry: `rt-runner --check-worker ROLE ARGS...` (`args` starts after
/// [`WORKER_ARG`]). Prints events on stdout for the parent; not for users.
///
/// - `model|optimizer_model|observer_model PATH`
/// - `optimizer|observer PATH MODEL_ROLE MODEL_PATH` (both empty: a NULL model)
/// - `simulation PATH NU NY FROM` (all empty: generous buffers)
/// - `setup OPTMODEL OBSMODEL OPT OBS SIM NU NY` (`NU NY` may be empty)
pub fn worker_main(args: &[String]) -> Result<String, Exit> {
    let bad = || {
        Exit::new(
            ExitCode::Usage,
            format!("{WORKER_ARG} is internal to the connection test; bad arguments: {args:?}"),
        )
    };
    let size = |s: &String| -> Result<Option<usize>, Exit> {
        if s.is_empty() {
            Ok(None)
        } else {
            s.parse().map(Some).map_err(|_| bad())
        }
    };
    let stdout = io::stdout();
    let mut w = Worker {
        out: stdout.lock(),
        order: &[],
    };
    let p = |s: &String| PathBuf::from(s);
    match args.first().map(String::as_str) {
        Some("setup") if args.len() == 8 => {
            let paths = PluginPaths {
                optimizer_model: p(&args[1]),
                observer_model: p(&args[2]),
                optimizer: p(&args[3]),
                observer: p(&args[4]),
                simulation: p(&args[5]),
            };
            let sizes = size(&args[6])?.zip(size(&args[7])?);
            test_setup(&mut w, &paths, sizes);
        }
        Some(key) => {
            let role = role_from_key(key).ok_or_else(bad)?;
            w.order = order_of(role);
            let path = p(args.get(1).ok_or_else(bad)?);
            match (role, args.len()) {
                (Role::Model | Role::OptimizerModel | Role::ObserverModel, 2) => {
                    test_model(&mut w, role, &path)
                }
                (Role::Optimizer | Role::Observer, 4) => {
                    let model = match (args[2].as_str(), args[3].as_str()) {
                        ("", _) | (_, "") => None,
                        (r, m) => Some((role_from_key(r).ok_or_else(bad)?, PathBuf::from(m))),
                    };
                    if role == Role::Optimizer {
                        test_estimator::<Optimizer>(&mut w, role, &path, model);
                    } else {
                        test_estimator::<Observer>(&mut w, role, &path, model);
                    }
                }
                (Role::Simulation, 5) => {
                    let sizes = size(&args[2])?.zip(size(&args[3])?);
                    test_simulation(&mut w, &path, sizes, &args[4]);
                }
                _ => return Err(bad()),
            }
        }
        None => return Err(bad()),
    }
    w.send(&["end"]);
    Ok(String::new())
}

/// The worker's event writer.
pub(super) struct Worker<'a> {
    out: io::StdoutLock<'a>,
    order: &'static [&'static str],
}

impl Worker<'_> {
    /// Writes one event line and flushes it, so that the parent has it before the next call.
    fn send(&mut self, fields: &[&str]) {
        let mut line = String::from(TAG);
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                line.push('\t');
            }
            line.extend(f.chars().map(|c| if c.is_control() { ' ' } else { c }));
        }
        line.push('\n');
        // A parent that went away cannot be told anything: carry on to the end.
        let _ = self.out.write_all(line.as_bytes());
        let _ = self.out.flush();
    }

    pub(super) fn item(&mut self, label: &str) {
        let n = self
            .order
            .iter()
            .position(|s| *s == label)
            .map_or(0, |i| i + 1);
        self.send(&["item", &n.to_string(), label]);
    }

    pub(super) fn call(&mut self, symbol: &str) {
        self.send(&["call", symbol]);
    }

    pub(super) fn done(&mut self, v: &Verdict) {
        match v {
            Pass(t) => self.send(&["done", "pass", t]),
            Fail(t) => self.send(&["done", "fail", t]),
            Skip(t) => self.send(&["done", "skip", t]),
        }
    }

    pub(super) fn absent(&mut self, symbol: &str) {
        self.item(symbol);
        self.send(&["done", "absent", ""]);
    }

    pub(super) fn info(&mut self, text: &str) {
        self.send(&["info", text]);
    }

    /// Tests one function: `missing` if absent, skipped if `ready` is `Err`, else calls `f`
    /// after the call marker. Returns whether it passed.
    pub(super) fn run<T>(
        &mut self,
        symbol: &'static str,
        present: bool,
        ready: Result<T, String>,
        f: impl FnOnce(&mut Self, T) -> Verdict,
    ) -> bool {
        if !present {
            self.absent(symbol);
            return false;
        }
        self.item(symbol);
        let v = match ready {
            Err(reason) => Skip(reason),
            Ok(t) => {
                self.call(symbol);
                f(self, t)
            }
        };
        self.done(&v);
        matches!(v, Pass(_))
    }

    /// A rule-check line.
    pub(super) fn rule(&mut self, label: &str, f: impl FnOnce(&mut Self) -> Verdict) {
        self.item(label);
        let v = f(self);
        self.done(&v);
    }

    /// Reports every function of `symbols` as absent or skipped for `reason`.
    pub(super) fn skip_all(
        &mut self,
        symbols: &[&'static str],
        has: impl Fn(&str) -> bool,
        reason: &str,
    ) {
        for s in symbols {
            self.run(s, has(s), Err::<(), _>(reason.to_string()), |_, ()| pass());
        }
    }

    /// Opens a library; a load error is reported and ends the test of this library.
    pub(super) fn open(&mut self, role: Role, path: &Path) -> Option<Arc<LoadedLibrary>> {
        self.call("dlopen (the library's constructors)");
        match LoadedLibrary::open(role, path) {
            Ok(lib) => {
                // A library in the wrong role: say which interfaces it does export.
                let exports = lib.interfaces();
                if !exports.contains(&role.interface()) {
                    if let Some(hint) = exports_instead(&exports) {
                        self.send(&["exports", &hint]);
                    }
                }
                Some(Arc::new(lib))
            }
            Err(e) => {
                self.send(&["loaderror", &e.to_string()]);
                None
            }
        }
    }

    pub(super) fn counts(&mut self, c: &Counts) {
        if let (Some(np), Some(nx), Some(nu), Some(ny)) = (c.np, c.nx, c.nu, c.ny) {
            let s = [np, nx, nu, ny].map(|n| n.to_string());
            self.send(&["counts", &s[0], &s[1], &s[2], &s[3]]);
        }
    }
}
