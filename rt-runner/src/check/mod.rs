//! The connection test: GEMS's `-t` forms and `rt-runner check`.
//!
//! Every function of each library's interface is called once with buffers sized from the
//! library's own counts, initialised, and followed by a guard zone that catches writes past
//! the end. One line per function, in GEMS's style:
//!
//! ```text
//! ** (01/15) - createModel():                      passed **
//! ** (08/21) - getObsModelStateType():             missing **
//! ** (12/21) - makeObsStep():                      crashed (SIGSEGV) in makeObsStep **
//! ```
//!
//! The word `missing` appears only on the line of an absent function, so that scripts can
//! grep for it; the summary line of each library counts them as `absent`. Two rule checks of
//! the specification get lines of their own: the clone rule (5.3, 5.4: steps on a context and
//! on its clone, with the same inputs, give bit-identical outputs) and the name rules (5.2:
//! `maxlen` 0 leaves the buffer untouched, a small `maxlen` truncates with a NUL inside it and
//! writes nothing past it, `reqlen` is the full length plus one).
//!
//! # Isolation
//! Each library is tested in a child process: the parent re-executes its own binary as
//! `rt-runner --check-worker ROLE ...` ([`worker_main`]). The worker prints one event per line
//! on stdout, flushed, among them a `call` marker before every call into the plugin. The
//! parent prints the results as they arrive. A worker that dies by a signal is reported as
//! `crashed (SIGSEGV) in <function>`, the function of the last marker; one that exits before
//! its end (a plugin's `exit()`, status 0 too) as `exited with status N in <function>`; one
//! that outlives the timeout is killed (SIGKILL) and reported as `timed out in <function>`.
//! The setup checks' markers name the library as well (`freeObserver of observer PATH`). The
//! test then goes on with the next library. Whatever a plugin itself prints on stdout is passed on to stderr,
//! so that stdout holds only the test's lines.
//!
//! # Exit status
//! 1 if a required function (the ones the cycle needs, [`rt_core::plugin::ModelApi::REQUIRED`]
//! and the others) is absent or fails, if a library cannot be loaded, if a worker crashes or
//! times out, or if a setup check fails; 0 otherwise. Failures of optional functions and of
//! the rule checks are reported and counted but do not change the status: the executive
//! copes with them (default names, skipped calls).
//!
//! # Modules
//! In the order a test runs: `plan` (the command lines and what to test), `worker` (the child
//! process, its event lines and the parent's reading of them), `render` (the result lines),
//! the interface tests `model`, `estimator` (the optimizer and the observer), `simulation`
//! and `setup`, which share `verdict` (verdicts and the guarded buffers), `names` (the name
//! rules) and `clone_rule`. [`readiness`] holds the checks of `rt-runner doctor`.

pub mod readiness;

mod clone_rule;
mod estimator;
mod model;
mod names;
mod plan;
mod render;
mod setup;
mod simulation;
#[cfg(test)]
mod tests;
mod verdict;
mod worker;

pub use plan::{check_main, gems_main, CheckArgs};
pub use worker::worker_main;

/// The hidden first argument that makes `rt-runner` a connection-test worker.
pub const WORKER_ARG: &str = "--check-worker";

/// Default time a library's test may take before its worker is killed.
pub const DEFAULT_TIMEOUT_MS: u64 = 10_000;

/// The environment variable that sets the timeout of GEMS's `-t` forms, in milliseconds
/// (GEMS's command line has no place for it; `rt-runner check` has `--timeout-ms`).
pub const TIMEOUT_ENV: &str = "RT_RUNNER_CHECK_TIMEOUT_MS";

/// Buffer size for `ucur` and `meascur` of a simulation tested without `NU NY`.
pub const GENEROUS_LEN: usize = 4096;
