//! What the service's tests share: the binary, temporary roots, a service child, raw HTTP.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `<target>/<profile>/`: the test executable is `<target>/<profile>/deps/<name>-<hash>`.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    exe.parent()
        .and_then(Path::parent)
        .expect("the test executable lies in <target>/<profile>/deps")
        .to_path_buf()
}

/// The `rt-runner` binary of this profile (build it first: `cargo build -p rt-runner`).
pub fn rt_runner() -> PathBuf {
    let p = profile_dir().join("rt-runner");
    assert!(
        p.is_file(),
        "build it first: cargo build -p rt-runner (looked for {})",
        p.display()
    );
    p
}

/// A temporary folder, removed when dropped (also when the test fails).
pub struct TempDir(PathBuf);

impl TempDir {
    /// A new, empty folder named after `tag`.
    pub fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!(
            "rt-serve-{tag}-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        std::fs::create_dir_all(&p).unwrap();
        TempDir(std::fs::canonicalize(&p).unwrap())
    }
    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A running `rt-runner serve`, stopped (SIGTERM, then SIGKILL) when dropped.
pub struct Service {
    pub child: Child,
    pub port: u16,
    pub url: String,
    pub token: Option<String>,
    pub stderr: std::sync::Arc<std::sync::Mutex<String>>,
}

impl Service {
    /// Starts `rt-runner serve --listen 127.0.0.1:0 --root ROOT ARGS` and waits for its
    /// "listening on" line.
    pub fn start(root: &Path, args: &[&str], token: Option<&str>) -> Service {
        let mut cmd = Command::new(rt_runner());
        cmd.args(["serve", "--listen", "127.0.0.1:0", "--root"])
            .arg(root)
            .args(args);
        if let Some(t) = token {
            let f = root.join(".token");
            std::fs::write(&f, format!("{t}\n")).unwrap();
            cmd.arg("--token-file").arg(&f);
        }
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http"))
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .trim_end_matches('/')
            .to_string();
        let port: u16 = url.rsplit(':').next().unwrap().parse().unwrap();
        let stderr = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        let mut err = child.stderr.take().unwrap();
        let sink = stderr.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    break;
                }
                sink.lock()
                    .unwrap()
                    .push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        });
        std::thread::spawn(move || {
            let mut sink = String::new();
            let _ = out.read_to_string(&mut sink);
        });
        Service {
            child,
            port,
            url,
            token: token.map(str::to_string),
            stderr,
        }
    }

    /// A request with the service's token (when it has one).
    pub fn call(&self, method: &str, path: &str, body: Option<&str>) -> Reply {
        let mut headers = vec![];
        let auth;
        if let Some(t) = &self.token {
            auth = format!("Bearer {t}");
            headers.push(("Authorization", auth.as_str()));
        }
        if body.is_some() {
            headers.push(("Content-Type", "application/json"));
        }
        http(
            self.port,
            method,
            path,
            &headers,
            body.unwrap_or("").as_bytes(),
        )
    }

    /// Whether the service still answers `/health`.
    pub fn answers(&self) -> bool {
        http(self.port, "GET", "/api/v1/health", &[], b"").status == 200
    }

    /// The pid of the service.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        // SAFETY: kill on the pid of our own child process.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(20) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An HTTP answer.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub head: String,
    pub body: Vec<u8>,
}

impl Reply {
    /// The body as JSON.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }
    /// The `error` line of a JSON error body.
    pub fn error(&self) -> String {
        self.json()["error"]
            .as_str()
            .unwrap_or_else(|| panic!("no error in {:?}", self.text()))
            .to_string()
    }
    /// The body as text.
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    /// A header's value.
    pub fn header(&self, name: &str) -> Option<String> {
        self.head.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.trim()
                .eq_ignore_ascii_case(name)
                .then(|| v.trim().to_string())
        })
    }
}

/// One request over a new connection (`Connection: close`), raw bytes for the body.
pub fn http(port: u16, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Reply {
    let mut req =
        format!("{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n");
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    if !body.is_empty() || method == "POST" {
        req.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    req.push_str("\r\n");
    let mut bytes = req.into_bytes();
    bytes.extend_from_slice(body);
    raw(port, &bytes)
}

/// Sends raw bytes and parses the answer (status 0 when the connection closed without one).
pub fn raw(port: u16, bytes: &[u8]) -> Reply {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let _ = s.write_all(bytes);
    let mut all = Vec::new();
    let _ = s.read_to_end(&mut all);
    parse(&all)
}

/// Parses an HTTP/1.1 answer (plain or chunked body).
pub fn parse(all: &[u8]) -> Reply {
    let Some(split) = all.windows(4).position(|w| w == b"\r\n\r\n") else {
        return Reply {
            status: 0,
            head: String::from_utf8_lossy(all).into_owned(),
            body: vec![],
        };
    };
    let head = String::from_utf8_lossy(&all[..split]).into_owned();
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut body = all[split + 4..].to_vec();
    let chunked = head.lines().any(|l| {
        l.to_ascii_lowercase()
            .starts_with("transfer-encoding: chunked")
    });
    if chunked {
        let mut out = Vec::new();
        let mut rest = &body[..];
        while let Some(nl) = rest.windows(2).position(|w| w == b"\r\n") {
            let n =
                usize::from_str_radix(String::from_utf8_lossy(&rest[..nl]).trim(), 16).unwrap_or(0);
            if n == 0 || rest.len() < nl + 2 + n {
                break;
            }
            out.extend_from_slice(&rest[nl + 2..nl + 2 + n]);
            rest = &rest[nl + 2 + n + 2..];
        }
        body = out;
    }
    Reply { status, head, body }
}

/// The crane demo as a run file in `root`, at `period_us`, with (when `tune`) `[tune]`
/// allowing `optimizer.parameters.q_cart_pos` in [1, 500]; the plugins of `target/release`
/// (or of this profile when those are not built).
pub fn crane_run_file(root: &Path, name: &str, period_us: u64, steps: u64, tune: bool) -> PathBuf {
    let target = profile_dir().parent().unwrap().to_path_buf();
    let lib_dir = ["release", "debug"]
        .iter()
        .map(|p| target.join(p))
        .find(|d| d.join("libcrane_mpc.so").is_file())
        .expect("build the crane plugins first: cargo build --release --workspace");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let crane = std::fs::read_to_string(repo.join("config/crane.toml")).unwrap();
    let mut text = crane
        .replace("../target/release", &lib_dir.display().to_string())
        .replace(
            "${CONFIG_DIR}/crane-plant.conf",
            &repo.join("config/crane-plant.conf").display().to_string(),
        )
        .replace("period_us = 20000", &format!("period_us = {period_us}"))
        .replace("steps = 500 ", &format!("steps = {steps} "))
        .replace("details_horizon = 25", "details_horizon = 0");
    if tune {
        text.push_str(
        "\n[tune]\nallow = [\"optimizer.parameters.q_cart_pos\"]\nlimits = { \"optimizer.parameters.q_cart_pos\" = [1.0, 500.0] }\n",
        );
    }
    let p = root.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Waits until `f` is true, at most `secs` seconds.
pub fn wait_for(secs: u64, mut f: impl FnMut() -> bool) -> bool {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(secs) {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

/// Opens the WebSocket `path` with extra request headers.
pub fn ws(
    port: u16,
    path: &str,
    headers: &[(&str, &str)],
) -> Result<tungstenite::WebSocket<TcpStream>, tungstenite::Error> {
    use tungstenite::client::IntoClientRequest;
    let mut req = format!("ws://127.0.0.1:{port}{path}").into_client_request()?;
    for (k, v) in headers {
        req.headers_mut().insert(
            tungstenite::http::HeaderName::from_bytes(k.as_bytes()).unwrap(),
            v.parse().unwrap(),
        );
    }
    let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    tungstenite::client(req, stream)
        .map(|(ws, _)| ws)
        .map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => e,
            tungstenite::HandshakeError::Interrupted(_) => tungstenite::Error::ConnectionClosed,
        })
}

/// The next JSON message of a WebSocket.
pub fn next_json(ws: &mut tungstenite::WebSocket<TcpStream>) -> Option<serde_json::Value> {
    loop {
        match ws.read() {
            Ok(tungstenite::Message::Text(t)) => {
                return Some(serde_json::from_str(t.as_str()).unwrap())
            }
            Ok(tungstenite::Message::Close(_)) | Err(_) => return None,
            Ok(_) => {}
        }
    }
}

/// The child processes of `pid` (every thread's `children`).
pub fn children_of(pid: u32) -> Vec<i32> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for t in rd.flatten() {
            if let Ok(s) = std::fs::read_to_string(t.path().join("children")) {
                out.extend(s.split_whitespace().filter_map(|p| p.parse::<i32>().ok()));
            }
        }
    }
    out
}

/// Starts `run_file` (relative to the root) through the API and returns the run's id.
pub fn start_run(svc: &Service, run_file: &str, extra: &str) -> String {
    let r = svc.call(
        "POST",
        "/api/v1/runs",
        Some(&format!("{{\"run_file\": \"{run_file}\"{extra}}}")),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    r.json()["id"].as_str().unwrap().to_string()
}

/// Waits until run `id` is no longer running (at most `secs`) and returns its `GET /runs/{id}`.
pub fn wait_ended(svc: &Service, id: &str, secs: u64) -> serde_json::Value {
    let mut last = serde_json::Value::Null;
    let ended = wait_for(secs, || {
        last = svc.call("GET", &format!("/api/v1/runs/{id}"), None).json();
        last["status"] != "running"
    });
    assert!(ended, "run {id} still running after {secs} s: {last}");
    last
}

/// The CPUs online.
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) as usize }
}

/// Every thread of `pid`: its id, scheduling policy (0 = SCHED_OTHER) and allowed CPUs.
pub fn threads_of(pid: u32) -> Vec<(i32, u64, Vec<usize>)> {
    let mut out = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .flatten()
    {
        let tid: i32 = t.file_name().to_string_lossy().parse().unwrap();
        let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
            continue;
        };
        let f: Vec<&str> = stat
            .rsplit_once(')')
            .unwrap()
            .1
            .split_whitespace()
            .collect();
        // Field 41 of stat is the policy; after the command, fields count from 3.
        let policy: u64 = f[41 - 3].parse().unwrap();
        let status = std::fs::read_to_string(t.path().join("status")).unwrap_or_default();
        let list = status
            .lines()
            .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            .unwrap_or("")
            .trim()
            .to_string();
        let mut cpus = Vec::new();
        for part in list.split(',').filter(|p| !p.is_empty()) {
            match part.split_once('-') {
                Some((a, b)) => {
                    cpus.extend(a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap())
                }
                None => cpus.push(part.parse().unwrap()),
            }
        }
        out.push((tid, policy, cpus));
    }
    out
}
