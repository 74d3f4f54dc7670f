//! `rt-runner serve`: the target service (the work is in the `rt-serve` crate).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use crate::cli::exit::{Exit, ExitCode};

/// The target service: an HTTP JSON API, live signals, tuning and a web console.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The address and port to listen on; a non-loopback address needs --token-file.
    #[arg(long, default_value = "127.0.0.1:8760")]
    pub listen: SocketAddr,
    /// The only folder run files, bundles and run folders are taken from or written to.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
    /// A file holding the token every API request but /health must carry.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Take bundles (POST /api/v1/bundles): loading an uploaded library runs its code.
    #[arg(long)]
    pub allow_upload: bool,
    /// A PEM certificate (chain): serve HTTPS (with --tls-key).
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Largest JSON request body, bytes.
    #[arg(long, default_value_t = 64 * 1024)]
    pub max_body_bytes: usize,
    /// Largest bundle upload, bytes.
    #[arg(long, default_value_t = 256 * 1024 * 1024)]
    pub max_bundle_bytes: usize,
    /// Most entries in a bundle.
    #[arg(long, default_value_t = 256)]
    pub max_bundle_entries: usize,
    /// Most bytes a bundle unpacks to.
    #[arg(long, default_value_t = 1024 * 1024 * 1024)]
    pub max_bundle_unpacked_bytes: u64,
    /// Largest request head (request line and headers), bytes (at least 8192).
    #[arg(long, default_value_t = 16 * 1024)]
    pub max_header_bytes: usize,
    /// Time a client has to send a request head or finish a TLS handshake, ms.
    #[arg(long, default_value_t = 10_000)]
    pub header_timeout_ms: u64,
    /// Time a client has to send a request body, ms.
    #[arg(long, default_value_t = 30_000)]
    pub body_timeout_ms: u64,
    /// Most connections at once; one more gets 503.
    #[arg(long, default_value_t = 128)]
    pub max_connections: usize,
    /// Most live (WebSocket) clients at once, 1 to 6; one more gets 503.
    #[arg(long, default_value_t = 4)]
    pub max_live_clients: usize,
    /// Most bytes of frames queued for one live client; a slower client loses frames.
    #[arg(long, default_value_t = 1024 * 1024)]
    pub max_client_queue_bytes: usize,
}

/// Runs the service until SIGINT or SIGTERM.
pub fn main(a: &Args) -> Result<String, Exit> {
    let usage = |m: String| Exit::new(ExitCode::Usage, m);
    let token = match &a.token_file {
        Some(p) => Some(rt_serve::read_token_file(p).map_err(usage)?),
        None => None,
    };
    let exe = std::env::current_exe()
        .map_err(|e| Exit::new(ExitCode::Failed, format!("this program's own path: {e}")))?;
    let cfg = rt_serve::Config {
        listen: a.listen,
        root: a.root.clone(),
        token,
        allow_upload: a.allow_upload,
        tls: a.tls_cert.clone().zip(a.tls_key.clone()),
        limits: rt_serve::Limits {
            body_bytes: a.max_body_bytes,
            bundle_bytes: a.max_bundle_bytes,
            bundle_entries: a.max_bundle_entries,
            bundle_unpacked_bytes: a.max_bundle_unpacked_bytes,
            header_bytes: a.max_header_bytes,
            header_timeout: Duration::from_millis(a.header_timeout_ms),
            body_timeout: Duration::from_millis(a.body_timeout_ms),
            connections: a.max_connections,
            live_clients: a.max_live_clients,
            client_queue_bytes: a.max_client_queue_bytes,
        },
        exe,
    };
    rt_serve::serve(cfg).map_err(|e| {
        let code = if e.status == 2 {
            ExitCode::Usage
        } else {
            ExitCode::Failed
        };
        Exit::new(code, e.message)
    })?;
    Ok(String::new())
}
