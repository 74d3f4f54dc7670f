//! The run's control socket: `rt-runner run FILE --control PATH`.
//!
//! A Unix stream socket at PATH, served by ordinary threads of the run (never the RT
//! thread): one that accepts, and one per connection, at most [`MAX_CONNECTIONS`] at once.
//! Each connection speaks newline-delimited JSON, one request object per line and one
//! response object per line; every response has `"ok"`, and a failure has `"code"` (400
//! malformed, 404 unknown op, 409 wrong state, 422 refused value, 503 too many) and a
//! one-line `"error"`. The requests:
//!
//! - `{"op":"status"}`: the run's state, counts, columns and tunable parameters;
//! - `{"op":"subscribe"}` (optional `"columns"`, `"max_fps"`): from then on the connection
//!   carries frames from the live tap ([`crate::logs::live`]), then one `end` line;
//! - `{"op":"set","changes":{NAME:VALUE,...}}`: a host change of tunable parameters
//!   ([`crate::run::tune`]), answered once the RT thread applied it, with its step;
//! - `{"op":"stop"}`: stops the run at the next cycle boundary, as SIGINT does.
//!
//! The socket file is removed when the run ends; an existing PATH is refused unless it is
//! a stale socket (nobody accepts on it).

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::{json, Map, Value};

use rt_core::cycle::Status;

use crate::logs::live::{LiveHandle, Subscription, MAX_FPS, QUEUE_FRAMES};
use crate::run::tune::{Refused, TuneHandle};
use crate::shell::exit::{Exit, ExitCode};

/// The most connections served at once; one more gets one error line (503) and is closed.
pub const MAX_CONNECTIONS: usize = 8;

/// The send buffer the kernel keeps for each connection (it doubles it): a client that
/// reads too slowly holds at most this much besides its frame queue, and loses frames soon.
const SEND_BUFFER: usize = 16 << 10;

/// The longest request line accepted.
const MAX_LINE: usize = 64 << 10;

/// How long a `set` waits for the RT thread to apply its change and the logger to log it.
const SET_TIMEOUT: Duration = Duration::from_secs(10);

/// Where the run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum State {
    /// Loading and setting up the plugins.
    Setup = 0,
    /// The cycle runs.
    Running = 1,
    /// The run has ended.
    Finished = 2,
}

impl State {
    fn name(self) -> &'static str {
        match self {
            State::Setup => "setup",
            State::Running => "running",
            State::Finished => "finished",
        }
    }
}

/// What a run tells its clients once its setup is done.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Every value column of `trace.csv`.
    pub columns: Vec<String>,
    /// The wall period (0 in free-run).
    pub period_ns: u64,
    /// The plugins' sample time.
    pub sample_time_s: Option<f64>,
    /// The steps the run will have, when known.
    pub steps: Option<u64>,
}

/// How the run ended, for `status` and the subscribers' `end` line.
#[derive(Debug, Clone)]
struct End {
    stop_reason: String,
    cycles: u64,
}

/// What the connection threads share with the run.
#[derive(Debug)]
struct Shared {
    state: AtomicU8,
    info: OnceLock<RunInfo>,
    status: Arc<Status>,
    live: LiveHandle,
    tune: OnceLock<TuneHandle>,
    stop_request: Arc<AtomicBool>,
    end: Mutex<Option<End>>,
    shutdown: AtomicBool,
    connections: AtomicUsize,
    /// A clone of each open connection, to end it at shutdown.
    streams: Mutex<Vec<(u64, UnixStream)>>,
    handles: Mutex<Vec<JoinHandle<()>>>,
}

impl Shared {
    fn state(&self) -> State {
        match self.state.load(Ordering::Acquire) {
            0 => State::Setup,
            1 => State::Running,
            _ => State::Finished,
        }
    }
}

/// The control socket of a run. Dropping it ends every connection and removes the socket.
#[derive(Debug)]
pub struct Control {
    shared: Arc<Shared>,
    path: PathBuf,
    accept: Option<JoinHandle<()>>,
}

/// A failed request: its code and its one line.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Failure(u16, String);

fn failure(code: u16, error: impl Into<String>) -> Failure {
    Failure(code, error.into())
}

impl Failure {
    fn json(&self) -> Value {
        json!({"ok": false, "code": self.0, "error": self.1})
    }
}

impl From<Refused> for Failure {
    fn from(r: Refused) -> Self {
        Failure(r.code, r.error)
    }
}

/// Binds the socket at `path`: an existing path is refused unless it is a stale socket,
/// which is replaced.
fn bind(path: &Path) -> Result<UnixListener, Exit> {
    let refuse = |why: String| {
        Exit::new(
            ExitCode::Config,
            format!("--control {}: {why}", path.display()),
        )
    };
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_socket() => match UnixStream::connect(path) {
            Ok(_) => return Err(refuse("another process accepts on this socket".into())),
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                std::fs::remove_file(path)
                    .map_err(|e| refuse(format!("cannot remove the stale socket: {e}")))?;
            }
            Err(e) => return Err(refuse(format!("cannot tell whether it is in use: {e}"))),
        },
        Ok(_) => return Err(refuse("exists and is not a socket".into())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(refuse(e.to_string())),
    }
    UnixListener::bind(path).map_err(|e| refuse(format!("cannot bind: {e}")))
}

/// Spawns a thread with the asynchronous signals blocked, so that SIGINT and SIGTERM keep
/// going to the thread that waits for them.
fn spawn_blocked(name: &str, f: impl FnOnce() + Send + 'static) -> std::io::Result<JoinHandle<()>> {
    use nix::sys::signal::{pthread_sigmask, SigSet, SigmaskHow};
    let mut set = SigSet::empty();
    for s in rt_core::os::ASYNC_SIGNALS {
        set.add(s);
    }
    let mut old = SigSet::empty();
    let blocked = pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), Some(&mut old)).is_ok();
    let h = std::thread::Builder::new().name(name.into()).spawn(f);
    if blocked {
        let _ = pthread_sigmask(SigmaskHow::SIG_SETMASK, Some(&old), None);
    }
    h
}

impl Control {
    /// Binds `path` and starts accepting. `status` is the run's (the RT thread publishes
    /// into it), `live` the live tap's handle, `stop_request` what `stop` raises.
    pub fn start(
        path: &Path,
        status: Arc<Status>,
        live: LiveHandle,
        stop_request: Arc<AtomicBool>,
    ) -> Result<Control, Exit> {
        let listener = bind(path)?;
        listener.set_nonblocking(true).map_err(|e| {
            Exit::new(
                ExitCode::Config,
                format!("--control {}: {e}", path.display()),
            )
        })?;
        let shared = Arc::new(Shared {
            state: AtomicU8::new(State::Setup as u8),
            info: OnceLock::new(),
            status,
            live,
            tune: OnceLock::new(),
            stop_request,
            end: Mutex::new(None),
            shutdown: AtomicBool::new(false),
            connections: AtomicUsize::new(0),
            streams: Mutex::new(Vec::new()),
            handles: Mutex::new(Vec::new()),
        });
        let s = shared.clone();
        let accept = spawn_blocked("control", move || accept_loop(&listener, &s)).map_err(|e| {
            let _ = std::fs::remove_file(path);
            Exit::new(
                ExitCode::Failed,
                format!("--control {}: cannot start its thread: {e}", path.display()),
            )
        })?;
        Ok(Control {
            shared,
            path: path.to_path_buf(),
            accept: Some(accept),
        })
    }

    /// The setup is done: the columns and the tunable parameters are known, and the cycle
    /// is about to start.
    pub fn running(&self, info: RunInfo, tune: TuneHandle) {
        let _ = self.shared.info.set(info);
        let _ = self.shared.tune.set(tune);
        self.shared
            .state
            .store(State::Running as u8, Ordering::Release);
    }

    /// The run has ended with `stop_reason` after `cycles` cycles. The subscribers get
    /// their `end` line once the live tap is dropped.
    pub fn finished(&self, stop_reason: &str, cycles: u64) {
        if let Ok(mut e) = self.shared.end.lock() {
            *e = Some(End {
                stop_reason: stop_reason.into(),
                cycles,
            });
        }
        self.shared
            .state
            .store(State::Finished as u8, Ordering::Release);
    }
}

impl Drop for Control {
    fn drop(&mut self) {
        if self.shared.state() != State::Finished {
            // The run failed before it could say how it ended.
            let cycles = self.shared.status.cycles.load(Ordering::Relaxed);
            self.finished("error", cycles);
        }
        self.shared.shutdown.store(true, Ordering::Release);
        // The subscribers write their last frames and their end line (the tap is gone);
        // a client that does not read gets a little time, then its connection is ended.
        let deadline = Instant::now() + Duration::from_secs(2);
        while self.shared.connections.load(Ordering::Acquire) > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        if let Ok(streams) = self.shared.streams.lock() {
            for (_, s) in streams.iter() {
                let _ = s.shutdown(std::net::Shutdown::Both);
            }
        }
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        let handles = self
            .shared
            .handles
            .lock()
            .map(|mut h| std::mem::take(&mut *h))
            .unwrap_or_default();
        for h in handles {
            let _ = h.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

fn accept_loop(listener: &UnixListener, shared: &Arc<Shared>) {
    let mut next_id = 0u64;
    while !shared.shutdown.load(Ordering::Acquire) {
        match listener.accept() {
            Ok((mut stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = nix::sys::socket::setsockopt(
                    &stream,
                    nix::sys::socket::sockopt::SndBuf,
                    &SEND_BUFFER,
                );
                if shared.connections.load(Ordering::Acquire) >= MAX_CONNECTIONS {
                    let line = failure(
                        503,
                        format!("too many connections: at most {MAX_CONNECTIONS} at once"),
                    )
                    .json();
                    let _ = writeln!(stream, "{line}");
                    continue;
                }
                let Ok(clone) = stream.try_clone() else {
                    continue;
                };
                next_id += 1;
                let id = next_id;
                shared.connections.fetch_add(1, Ordering::AcqRel);
                if let Ok(mut s) = shared.streams.lock() {
                    s.push((id, clone));
                }
                let s = shared.clone();
                let spawned = std::thread::Builder::new()
                    .name("control-conn".into())
                    .spawn(move || {
                        serve(stream, &s);
                        if let Ok(mut streams) = s.streams.lock() {
                            streams.retain(|(i, _)| *i != id);
                        }
                        s.connections.fetch_sub(1, Ordering::AcqRel);
                    });
                match spawned {
                    Ok(h) => {
                        if let Ok(mut hs) = shared.handles.lock() {
                            hs.retain(|h| !h.is_finished());
                            hs.push(h);
                        }
                    }
                    Err(_) => {
                        shared.connections.fetch_sub(1, Ordering::AcqRel);
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

/// Reads one line of at most [`MAX_LINE`] bytes; `Ok(None)` at the end of the stream.
/// Returns an error line for a line too long or not UTF-8.
fn read_line(
    reader: &mut BufReader<UnixStream>,
    shared: &Shared,
) -> std::io::Result<Option<Result<String, Failure>>> {
    let mut buf = Vec::new();
    loop {
        let chunk = match reader.fill_buf() {
            Ok([]) => return Ok(None),
            Ok(c) => c,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if shared.shutdown.load(Ordering::Acquire) {
                    return Ok(None);
                }
                continue;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        let (used, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => {
                buf.extend_from_slice(&chunk[..i]);
                (i + 1, true)
            }
            None => {
                buf.extend_from_slice(chunk);
                (chunk.len(), false)
            }
        };
        reader.consume(used);
        if buf.len() > MAX_LINE {
            return Ok(Some(Err(failure(
                400,
                format!("request line longer than {MAX_LINE} bytes"),
            ))));
        }
        if done {
            return Ok(Some(
                String::from_utf8(buf).map_err(|_| failure(400, "request line is not UTF-8")),
            ));
        }
    }
}

/// One connection: requests and responses until it closes or subscribes.
fn serve(stream: UnixStream, shared: &Shared) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    loop {
        let line = match read_line(&mut reader, shared) {
            Ok(Some(line)) => line,
            Ok(None) | Err(_) => return,
        };
        let reply = match line.and_then(|l| parse_request(&l)) {
            Err(f) => Reply::Line(f.json()),
            Ok(req) => handle(req, shared),
        };
        match reply {
            Reply::Line(v) => {
                if writeln!(out, "{v}").is_err() {
                    return;
                }
            }
            Reply::Stream(v, sub) => {
                if writeln!(out, "{v}").is_err() {
                    return;
                }
                stream_frames(&mut out, sub, shared);
                return;
            }
        }
    }
}

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
enum Request {
    Status,
    Subscribe {
        columns: Option<Vec<String>>,
        max_fps: u32,
    },
    Set(Vec<(String, f64)>),
    Stop,
}

/// Parses one request line; unknown fields and wrong types are 400, an unknown op 404.
fn parse_request(line: &str) -> Result<Request, Failure> {
    let v: Value =
        serde_json::from_str(line).map_err(|e| failure(400, format!("malformed JSON: {e}")))?;
    let Value::Object(o) = v else {
        return Err(failure(400, "a request is a JSON object"));
    };
    let op = match o.get("op") {
        Some(Value::String(s)) => s.as_str(),
        Some(_) => return Err(failure(400, "op: must be a string")),
        None => return Err(failure(400, "missing field op")),
    };
    let allowed: &[&str] = match op {
        "status" | "stop" => &["op"],
        "subscribe" => &["op", "columns", "max_fps"],
        "set" => &["op", "changes"],
        other => return Err(failure(404, format!("unknown op {other:?}"))),
    };
    if let Some(k) = o.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(failure(400, format!("unknown field {k:?} for op {op}")));
    }
    match op {
        "status" => Ok(Request::Status),
        "stop" => Ok(Request::Stop),
        "subscribe" => {
            let columns = match o.get("columns") {
                None => None,
                Some(Value::Array(a)) => Some(
                    a.iter()
                        .map(|c| {
                            c.as_str()
                                .map(str::to_string)
                                .ok_or_else(|| failure(400, "columns: must be strings"))
                        })
                        .collect::<Result<Vec<_>, _>>()?,
                ),
                Some(_) => return Err(failure(400, "columns: must be an array of strings")),
            };
            let max_fps = match o.get("max_fps") {
                None => MAX_FPS,
                Some(v) => match v.as_u64() {
                    Some(n) if n >= 1 => n.min(u64::from(MAX_FPS)) as u32,
                    _ => return Err(failure(400, "max_fps: must be an integer of at least 1")),
                },
            };
            Ok(Request::Subscribe { columns, max_fps })
        }
        _ => {
            let Some(Value::Object(changes)) = o.get("changes") else {
                return Err(failure(
                    400,
                    "changes: must be an object of names and numbers",
                ));
            };
            if changes.is_empty() {
                return Err(failure(400, "changes: is empty"));
            }
            let mut out = Vec::new();
            for (name, v) in changes {
                let x = match v {
                    Value::Number(n) => n.as_f64(),
                    // JSON cannot spell them: taken as strings, to be refused (422) as
                    // values, not as malformed requests.
                    Value::String(t) => non_finite(t),
                    _ => None,
                }
                .ok_or_else(|| failure(400, format!("changes.{name}: must be a number")))?;
                out.push((name.clone(), x));
            }
            Ok(Request::Set(out))
        }
    }
}

/// `"NaN"`, `"Inf"`, `"-Infinity"`, ...: the values JSON has no number for.
fn non_finite(text: &str) -> Option<f64> {
    match text.to_ascii_lowercase().as_str() {
        "nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" | "+infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

enum Reply {
    Line(Value),
    Stream(Value, std::sync::mpsc::Receiver<String>),
}

fn handle(req: Request, shared: &Shared) -> Reply {
    let r = match req {
        Request::Status => Ok(status(shared)),
        Request::Stop => stop(shared),
        Request::Set(changes) => set(&changes, shared),
        Request::Subscribe { columns, max_fps } => {
            return match subscribe(columns, max_fps, shared) {
                Ok((v, rx)) => Reply::Stream(v, rx),
                Err(f) => Reply::Line(f.json()),
            }
        }
    };
    Reply::Line(r.unwrap_or_else(|f| f.json()))
}

fn status(shared: &Shared) -> Value {
    let s = &shared.status;
    let load = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    let info = shared.info.get();
    let tunable: Map<String, Value> = shared
        .tune
        .get()
        .map(TuneHandle::describe)
        .unwrap_or_default();
    let stop_reason = shared
        .end
        .lock()
        .ok()
        .and_then(|e| e.as_ref().map(|e| e.stop_reason.clone()));
    json!({
        "ok": true,
        "state": shared.state().name(),
        "step": shared.live.shared.step().unwrap_or(0),
        "cycles": load(&s.cycles),
        "deadline_misses": load(&s.misses),
        "skipped_periods": load(&s.skipped),
        "ring_drops": load(&s.dropped),
        "period_ns": info.map_or(0, |i| i.period_ns),
        "sample_time_s": info.and_then(|i| i.sample_time_s),
        "steps": info.and_then(|i| i.steps),
        "columns": info.map(|i| i.columns.clone()).unwrap_or_default(),
        "tunable": tunable,
        "stop_reason": stop_reason,
    })
}

fn stop(shared: &Shared) -> Result<Value, Failure> {
    if shared.state() == State::Finished {
        return Err(failure(409, "the run has ended"));
    }
    shared.stop_request.store(true, Ordering::Release);
    // The RT thread sees it at its next cycle boundary; the main thread names it SIGINT.
    shared.status.stop.store(true, Ordering::Relaxed);
    Ok(json!({"ok": true}))
}

/// Waits, while the run is in setup, until its columns are known.
fn info(shared: &Shared) -> Result<&RunInfo, Failure> {
    loop {
        if let Some(i) = shared.info.get() {
            return Ok(i);
        }
        if shared.state() == State::Finished || shared.shutdown.load(Ordering::Acquire) {
            return Err(failure(409, "the run ended before its setup was done"));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn subscribe(
    columns: Option<Vec<String>>,
    max_fps: u32,
    shared: &Shared,
) -> Result<(Value, std::sync::mpsc::Receiver<String>), Failure> {
    let info = info(shared)?;
    if shared.state() == State::Finished {
        return Err(failure(409, "the run has ended"));
    }
    let place = |name: &str| info.columns.iter().position(|c| c == name);
    let chosen: Vec<(String, usize)> = match columns {
        Some(names) => names
            .into_iter()
            .map(|n| match place(&n) {
                Some(i) => Ok((n, i)),
                None => Err(failure(422, format!("unknown column {n:?}"))),
            })
            .collect::<Result<_, _>>()?,
        None => info
            .columns
            .iter()
            .enumerate()
            .filter(|(_, c)| ["x.", "y.", "u."].iter().any(|p| c.starts_with(p)))
            .map(|(i, c)| (c.clone(), i))
            .collect(),
    };
    let names: Vec<String> = chosen.iter().map(|(n, _)| n.clone()).collect();
    let (tx, rx) = std::sync::mpsc::sync_channel(QUEUE_FRAMES);
    shared
        .live
        .subscribe
        .send(Subscription {
            columns: chosen,
            max_fps,
            frames: tx,
        })
        .map_err(|_| failure(409, "the run has ended"))?;
    Ok((json!({"ok": true, "columns": names}), rx))
}

/// Writes the frames of a subscription until the tap is gone (the run ended: then the
/// `end` line) or the client went away.
fn stream_frames(out: &mut UnixStream, rx: std::sync::mpsc::Receiver<String>, shared: &Shared) {
    let mut buf = Vec::with_capacity(4096);
    for frame in rx.iter() {
        buf.clear();
        buf.extend_from_slice(frame.as_bytes());
        buf.push(b'\n');
        if out.write_all(&buf).is_err() {
            return;
        }
    }
    let end = shared.end.lock().ok().and_then(|e| e.clone());
    let end = end.unwrap_or(End {
        stop_reason: "error".into(),
        cycles: shared.status.cycles.load(Ordering::Relaxed),
    });
    let _ = writeln!(
        out,
        "{}",
        json!({"type": "end", "stop_reason": end.stop_reason, "cycles": end.cycles})
    );
}

fn set(changes: &[(String, f64)], shared: &Shared) -> Result<Value, Failure> {
    let state = shared.state();
    let Some(t) = shared.tune.get() else {
        return Err(match state {
            State::Finished => failure(409, "the run has ended"),
            _ => failure(409, "the run is in setup"),
        });
    };
    let change = t.validate(changes)?;
    if state == State::Finished {
        return Err(failure(409, "the run has ended"));
    }
    let step = t.apply(change, SET_TIMEOUT, || {
        shared.state() == State::Finished || shared.status.stop.load(Ordering::Relaxed)
    })?;
    Ok(json!({"ok": true, "step": step}))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_and_bad_ones_get_their_codes() {
        assert_eq!(parse_request(r#"{"op":"status"}"#), Ok(Request::Status));
        assert_eq!(
            parse_request(r#"{"op":"subscribe","columns":["x.a"],"max_fps":100}"#),
            Ok(Request::Subscribe {
                columns: Some(vec!["x.a".into()]),
                max_fps: MAX_FPS
            })
        );
        assert_eq!(
            parse_request(r#"{"op":"set","changes":{"optimizer.parameters.q":2}}"#),
            Ok(Request::Set(vec![("optimizer.parameters.q".into(), 2.0)]))
        );
        let code = |l: &str| parse_request(l).unwrap_err().0;
        assert_eq!(code("{"), 400);
        assert_eq!(code("[1]"), 400);
        assert_eq!(code(r#"{"op":"dance"}"#), 404);
        assert_eq!(code(r#"{"op":"status","x":1}"#), 400);
        assert_eq!(code(r#"{"op":"subscribe","max_fps":0}"#), 400);
        assert_eq!(code(r#"{"op":"set","changes":{"a":"b"}}"#), 400);
        assert_eq!(code(r#"{"op":"set","changes":{}}"#), 400);
    }
}
