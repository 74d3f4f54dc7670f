//! The client side of a run's control socket (`rt-runner run --control PATH`):
//! newline-delimited JSON, one request and one response per line; after `subscribe`, frames.

use std::path::Path;
use std::time::Duration;

use serde_json::Value;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::UnixStream;

/// Longest line the service reads from a run (a frame with many columns stays far below).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// A failed exchange: the status the API answers with, and one line.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlError {
    /// The run's `code` (400, 404, 409, 422, 503), or 502/504 when the socket failed.
    pub code: u16,
    /// One line.
    pub message: String,
}

fn err(code: u16, message: impl Into<String>) -> ControlError {
    ControlError {
        code,
        message: message.into(),
    }
}

/// Reads lines of at most [`MAX_LINE_BYTES`] from a run's socket.
pub struct Lines {
    reader: BufReader<tokio::net::unix::OwnedReadHalf>,
    buf: Vec<u8>,
    _writer: tokio::net::unix::OwnedWriteHalf,
}

impl Lines {
    /// The next line as JSON; `None` when the run closed the socket.
    pub async fn next(&mut self) -> Result<Option<Value>, ControlError> {
        self.buf.clear();
        loop {
            let chunk = self
                .reader
                .fill_buf()
                .await
                .map_err(|e| err(502, format!("the run's control socket: {e}")))?;
            if chunk.is_empty() {
                return if self.buf.is_empty() {
                    Ok(None)
                } else {
                    Err(err(502, "the run's control socket closed within a line"))
                };
            }
            let (take, done) = match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (chunk.len(), false),
            };
            if self.buf.len() + take > MAX_LINE_BYTES {
                return Err(err(502, "the run sent a line longer than 1 MiB"));
            }
            self.buf.extend_from_slice(&chunk[..take]);
            self.reader.consume(take);
            if done {
                let v = serde_json::from_slice(&self.buf)
                    .map_err(|e| err(502, format!("the run sent a line that is not JSON: {e}")))?;
                return Ok(Some(v));
            }
        }
    }
}

async fn connect(path: &Path) -> Result<UnixStream, ControlError> {
    tokio::time::timeout(Duration::from_secs(5), UnixStream::connect(path))
        .await
        .map_err(|_| err(504, "the run's control socket did not accept within 5 s"))?
        .map_err(|e| err(502, format!("the run's control socket: {e}")))
}

/// Sends one request and returns the connection for the answer and what follows.
pub async fn open(
    path: &Path,
    request: &Value,
    within: Duration,
) -> Result<(Value, Lines), ControlError> {
    let stream = connect(path).await?;
    let (r, mut w) = stream.into_split();
    let mut line = serde_json::to_vec(request).map_err(|e| err(500, e.to_string()))?;
    line.push(b'\n');
    w.write_all(&line)
        .await
        .map_err(|e| err(502, format!("the run's control socket: {e}")))?;
    let mut lines = Lines {
        reader: BufReader::new(r),
        buf: Vec::new(),
        _writer: w,
    };
    let answer = tokio::time::timeout(within, lines.next())
        .await
        .map_err(|_| {
            err(
                504,
                format!("the run did not answer within {} ms", within.as_millis()),
            )
        })??
        .ok_or_else(|| err(502, "the run closed its control socket without an answer"))?;
    if answer.get("ok") == Some(&Value::Bool(true)) {
        Ok((answer, lines))
    } else {
        let code = answer
            .get("code")
            .and_then(Value::as_u64)
            .filter(|c| (400..600).contains(c))
            .unwrap_or(502) as u16;
        let message = answer
            .get("error")
            .and_then(Value::as_str)
            .unwrap_or("the run refused the request")
            .lines()
            .next()
            .unwrap_or("")
            .to_string();
        Err(err(code, message))
    }
}

/// One request, one answer within 10 s (a `set` waits for the cycle that applies it).
pub async fn request(path: &Path, request: &Value) -> Result<Value, ControlError> {
    open(path, request, Duration::from_secs(10))
        .await
        .map(|(v, _)| v)
}

/// `{"op":"status"}`, answered within 2 s (a run that hangs must not hold up the service).
pub async fn status(path: &Path) -> Result<Value, ControlError> {
    open(
        path,
        &serde_json::json!({"op": "status"}),
        Duration::from_secs(2),
    )
    .await
    .map(|(v, _)| v)
}
