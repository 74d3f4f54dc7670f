//! Writing to stdout and stderr without panicking.
//!
//! `print!` and `eprintln!` panic when the write fails: stdout redirected to `/dev/full`, or a
//! pipe whose reader has gone (`rt-runner run ... | head`; Rust ignores SIGPIPE, so the write
//! fails with EPIPE). Every write of the binary goes through this module instead. A failed
//! write is remembered: the process then ends with status 1 after saying so in one line on
//! stderr where that still works (see `main.rs`). The run's files do not depend on either
//! stream, so they are complete whatever happens here.
//!
//! Not for the RT thread: these functions lock the standard streams.

use std::io::{self, Write};
use std::sync::Mutex;

use crate::shell::exit::{Exit, ExitCode};

/// The first failed write to stdout or stderr, as the line that reports it.
static FAILED: Mutex<Option<String>> = Mutex::new(None);

fn remember(what: &str, e: &io::Error) {
    let mut first = FAILED.lock().unwrap_or_else(|p| p.into_inner());
    if first.is_none() {
        *first = Some(format!("cannot write to {what}: {e}"));
    }
}

/// Writes `text` to stdout and flushes it. A failure is remembered (the process then exits
/// 1) and returned as an exit with status 1 that says what failed.
pub fn out(text: &str) -> Result<(), Exit> {
    let mut o = io::stdout().lock();
    match o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        Ok(()) => Ok(()),
        Err(e) => {
            remember("stdout", &e);
            Err(Exit::new(
                ExitCode::Failed,
                format!("cannot write to stdout: {e}"),
            ))
        }
    }
}

/// Writes `line` and a newline to stderr. A failure is remembered: the process then exits 1.
pub fn err_line(line: &str) {
    let mut e = io::stderr().lock();
    if let Err(err) = e
        .write_all(line.as_bytes())
        .and_then(|()| e.write_all(b"\n"))
    {
        remember("stderr", &err);
    }
}

/// Writes `rt-runner: warning: MSG` to stderr (see [`err_line`]).
pub fn warning(msg: &str) {
    err_line(&format!("rt-runner: warning: {msg}"));
}

/// The line that reports the first failed write to stdout or stderr, if one failed.
pub fn failure() -> Option<String> {
    FAILED.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_is_remembered_once_with_its_stream() {
        assert_eq!(failure(), None);
        // ENOSPC, then EPIPE: the first one is the one reported.
        remember("stdout", &io::Error::from_raw_os_error(28));
        remember("stderr", &io::Error::from_raw_os_error(32));
        let line = failure().expect("remembered");
        assert!(line.starts_with("cannot write to stdout: "), "{line}");
    }
}
