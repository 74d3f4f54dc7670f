//! The target service of `rt-runner`: `rt-runner serve` and `rt-runner remote`.
//!
//! A host operates a target through this crate: an HTTP JSON API under `/api/v1`, a live
//! WebSocket per run, a web console at `/` served from the binary, and uploads of bundles
//! (a run file with the libraries it names). Each run is a child `rt-runner run FILE
//! --control SOCKET` in its own process group; the service talks to it over that Unix socket
//! and never touches the real-time cycle. Nothing here runs on the RT thread: the service is
//! a tokio program on `SCHED_OTHER` threads kept off the run's RT CPU.
//!
//! The modules that check what a client sends ([`validate`], [`paths`], [`bundle`]) are
//! public so that the fuzz target can call them.
#![deny(unsafe_code)]

pub mod api;
pub mod auth;
pub mod bundle;
mod console;
pub mod control;
mod http;
mod live;
#[allow(unsafe_code)] // the OS layer: every block says why it is sound
pub mod os;
pub mod paths;
pub mod remote;
pub mod runs;
pub mod time;
pub mod validate;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// The limits the service applies to clients, each with a flag of `rt-runner serve`.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Largest JSON request body (`--max-body-bytes`, default 64 KiB).
    pub body_bytes: usize,
    /// Largest bundle upload (`--max-bundle-bytes`, default 256 MiB).
    pub bundle_bytes: usize,
    /// Most entries in a bundle (`--max-bundle-entries`, default 256).
    pub bundle_entries: usize,
    /// Most bytes a bundle unpacks to (`--max-bundle-unpacked-bytes`, default 1 GiB).
    pub bundle_unpacked_bytes: u64,
    /// Largest request head: request line and headers (`--max-header-bytes`, default 16 KiB,
    /// at least 8 KiB).
    pub header_bytes: usize,
    /// Time a client has to send a request head, and a TLS handshake (`--header-timeout-ms`,
    /// default 10 s); a slower client is dropped.
    pub header_timeout: Duration,
    /// Time a client has to send a request body (`--body-timeout-ms`, default 30 s).
    pub body_timeout: Duration,
    /// Most connections at once (`--max-connections`, default 128); one more is answered 503
    /// and closed.
    pub connections: usize,
    /// Most live (WebSocket) clients at once (`--max-live-clients`, default 4, at most 6: the
    /// run's control socket takes 8 connections and the service keeps two for itself); one
    /// more gets 503.
    pub live_clients: usize,
    /// Most bytes of frames queued for one live client (`--max-client-queue-bytes`, default
    /// 1 MiB): a client that reads slower loses frames, and the next frame says how many.
    pub client_queue_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            body_bytes: 64 * 1024,
            bundle_bytes: 256 * 1024 * 1024,
            bundle_entries: 256,
            bundle_unpacked_bytes: 1024 * 1024 * 1024,
            header_bytes: 16 * 1024,
            header_timeout: Duration::from_secs(10),
            body_timeout: Duration::from_secs(30),
            connections: 128,
            live_clients: 4,
            client_queue_bytes: 1024 * 1024,
        }
    }
}

/// Everything `rt-runner serve` was told.
#[derive(Debug, Clone)]
pub struct Config {
    /// The address to listen on (`--listen`, default `127.0.0.1:8760`).
    pub listen: SocketAddr,
    /// The only folder run files, bundles and run folders are taken from or written to.
    pub root: PathBuf,
    /// The token every API request but `/health` must carry; `None` without `--token-file`.
    pub token: Option<String>,
    /// Whether `POST /bundles` is allowed (`--allow-upload`).
    pub allow_upload: bool,
    /// `--tls-cert` and `--tls-key`: PEM files; the service speaks HTTPS with them.
    pub tls: Option<(PathBuf, PathBuf)>,
    /// The client limits.
    pub limits: Limits,
    /// The `rt-runner` binary that runs the children (this process's own executable).
    pub exe: PathBuf,
}

/// Why the service did not start or stopped: a one-line message and the exit status.
#[derive(Debug)]
pub struct ServeError {
    /// 2 for a bad flag or file, 1 for a failure while serving.
    pub status: i32,
    /// One line, naming the thing.
    pub message: String,
}

impl ServeError {
    fn usage(message: impl Into<String>) -> Self {
        ServeError {
            status: 2,
            message: message.into(),
        }
    }
    fn failed(message: impl Into<String>) -> Self {
        ServeError {
            status: 1,
            message: message.into(),
        }
    }
}

/// Reads a token file: its content with trailing whitespace trimmed, which must not be
/// empty.
pub fn read_token_file(path: &std::path::Path) -> Result<String, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("--token-file {}: {e}", path.display()))?;
    let token = text.trim_end().to_string();
    if token.is_empty() {
        return Err(format!(
            "--token-file {}: the file is empty",
            path.display()
        ));
    }
    if token.chars().any(|c| c.is_control()) {
        return Err(format!(
            "--token-file {}: the token has a control character",
            path.display()
        ));
    }
    Ok(token)
}

/// Checks a configuration before anything starts: a non-loopback listen address needs a
/// token, the root must be a folder, the limits must be possible.
pub fn check_config(cfg: &Config) -> Result<(), String> {
    if !cfg.listen.ip().is_loopback() && cfg.token.is_none() {
        return Err(format!(
            "--listen {}: not a loopback address, so --token-file is required",
            cfg.listen
        ));
    }
    if !cfg.root.is_dir() {
        return Err(format!("--root {}: not a folder", cfg.root.display()));
    }
    if cfg.limits.header_bytes < 8192 {
        return Err(format!(
            "--max-header-bytes {}: must be at least 8192",
            cfg.limits.header_bytes
        ));
    }
    if cfg.limits.live_clients == 0 || cfg.limits.live_clients > 6 {
        return Err(format!(
            "--max-live-clients {}: must be 1 to 6",
            cfg.limits.live_clients
        ));
    }
    if cfg.limits.connections == 0 {
        return Err("--max-connections 0: must be at least 1".to_string());
    }
    if cfg.tls.is_some() {
        http::load_tls(cfg)?;
    }
    Ok(())
}

/// Runs the service until SIGINT or SIGTERM: then it stops the current run at a cycle
/// boundary and returns. Prints one line with the address it listens on.
pub fn serve(cfg: Config) -> Result<(), ServeError> {
    check_config(&cfg).map_err(ServeError::usage)?;
    let root = std::fs::canonicalize(&cfg.root)
        .map_err(|e| ServeError::usage(format!("--root {}: {e}", cfg.root.display())))?;
    let cfg = Config { root, ..cfg };
    for sub in ["runs", "bundles"] {
        let p = cfg.root.join(sub);
        std::fs::create_dir_all(&p)
            .map_err(|e| ServeError::failed(format!("{}: {e}", p.display())))?;
    }
    // The threads the runtime starts inherit this mask; a run's RT CPU is taken out of it
    // (for every thread of the service) when the run starts.
    os::remember_affinity();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(16)
        .enable_all()
        .thread_name("rt-serve")
        .build()
        .map_err(|e| ServeError::failed(format!("cannot start the service's threads: {e}")))?;
    rt.block_on(http::run(cfg))
}
