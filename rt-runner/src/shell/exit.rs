//! Exit statuses, documented in the README:
//! 0 a completed run (also one stopped by SIGINT or SIGTERM as asked), 1 a run stopped by a
//! plugin error, a non-finite value, the overrun policy or the watchdog (or a failed write to
//! stdout or stderr), 2 usage, config, load and setup errors, 128+signal for a crash.

use std::fmt;

/// The exit status classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitCode {
    /// 0.
    Ok,
    /// 1: the run was stopped by a plugin error, NaN, overrun policy or watchdog.
    Failed,
    /// 2: bad command line.
    Usage,
    /// 2: bad config, file or library, or a failed setup (the run never started).
    Config,
    /// 128 + the signal.
    Crash(i32),
}

impl ExitCode {
    /// The process exit status.
    pub fn status(self) -> i32 {
        match self {
            ExitCode::Ok => 0,
            ExitCode::Failed => 1,
            ExitCode::Usage | ExitCode::Config => 2,
            ExitCode::Crash(sig) => 128 + sig,
        }
    }
}

/// An exit with a message for stderr.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exit {
    /// The status class.
    pub code: ExitCode,
    /// The message (one line for errors; usage text may follow).
    pub message: String,
}

impl Exit {
    /// A new exit.
    pub fn new(code: ExitCode, message: impl Into<String>) -> Self {
        Exit {
            code,
            message: message.into(),
        }
    }
}

impl fmt::Display for Exit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl From<rt_core::supervisor::SetupError> for Exit {
    /// Every setup error is status 2, like load and count errors: a setup function that
    /// fails (a create function returning an error, `initSimApp`'s first sample refused, a
    /// parameter the plugin rejects, a write past an end, a NaN in u0, the first sample or
    /// x0) means the run never started.
    fn from(e: rt_core::supervisor::SetupError) -> Self {
        Exit::new(ExitCode::Config, e.to_string())
    }
}
