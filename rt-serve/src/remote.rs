//! `rt-runner remote URL ...`: the host's command line for a target's service.
//!
//! A small blocking HTTP client. Every failure is one line naming the URL and the HTTP
//! status (with the service's error line) or the connection error.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use serde_json::{json, Value};

/// What `rt-runner remote URL` was asked to do.
#[derive(Debug, Clone)]
pub enum RemoteCommand {
    /// `status`: the target, its doctor verdict, the current run.
    Status,
    /// `runs`: the run folders.
    Runs,
    /// `start FILE [--watch]`.
    Start {
        /// A local run file (sent as a bundle when the service takes uploads) or a path
        /// under the target's root.
        file: PathBuf,
        /// Watch the run after starting it.
        watch: bool,
        /// Override `cycle.steps`.
        steps: Option<u64>,
        /// Override `cycle.period_us`.
        period_us: Option<u64>,
    },
    /// `watch ID`: a status line until the run ends (Ctrl-C leaves it running).
    Watch {
        /// The run.
        id: String,
    },
    /// `set ID NAME=VALUE...`.
    Set {
        /// The run.
        id: String,
        /// `optimizer.parameters.q_cart_pos=200`.
        changes: Vec<String>,
    },
    /// `stop ID`.
    Stop {
        /// The run.
        id: String,
    },
    /// `fetch ID [--out DIR]`: the run folder, extracted into `DIR/ID`.
    Fetch {
        /// The run.
        id: String,
        /// Where to put it (default: the current folder).
        out: PathBuf,
    },
}

/// A failed remote command: the exit status (1, or 2 for a bad argument) and one line.
#[derive(Debug)]
pub struct RemoteError {
    /// 1 or 2.
    pub status: i32,
    /// One line.
    pub message: String,
}

fn usage(message: impl Into<String>) -> RemoteError {
    RemoteError {
        status: 2,
        message: message.into(),
    }
}

fn failed(message: impl Into<String>) -> RemoteError {
    RemoteError {
        status: 1,
        message: message.into(),
    }
}

/// The crypto provider of the service and its client: rustls with *ring*.
#[allow(deprecated)] // rustls 0.23.48 marks ring's provider so for its key exchanges; still ring's.
pub fn ring_provider() -> rustls::crypto::CryptoProvider {
    rustls::crypto::ring::default_provider()
}

/// A client of one service.
pub struct Client {
    base: String,
    token: Option<String>,
    agent: ureq::Agent,
}

struct Answer {
    status: u16,
    body: Value,
}

impl Client {
    /// A client of the service at `url` (`http://target:8760`, `https://...`), with the
    /// token and, for HTTPS with a certificate of its own, the PEM file of the certificates
    /// to trust.
    pub fn new(
        url: &str,
        token: Option<String>,
        ca_file: Option<&Path>,
    ) -> Result<Self, RemoteError> {
        let base = url.trim_end_matches('/').to_string();
        if !(base.starts_with("http://") || base.starts_with("https://")) {
            return Err(usage(format!(
                "{url}: expected http://HOST:PORT or https://HOST:PORT"
            )));
        }
        let mut tls = ureq::tls::TlsConfig::builder()
            .provider(ureq::tls::TlsProvider::Rustls)
            .unversioned_rustls_crypto_provider(Arc::new(ring_provider()));
        if let Some(ca) = ca_file {
            let pem =
                std::fs::read(ca).map_err(|e| usage(format!("--ca-file {}: {e}", ca.display())))?;
            let certs: Vec<ureq::tls::Certificate<'static>> = ureq::tls::parse_pem(&pem)
                .filter_map(|i| match i {
                    Ok(ureq::tls::PemItem::Certificate(c)) => Some(c),
                    _ => None,
                })
                .collect();
            if certs.is_empty() {
                return Err(usage(format!(
                    "--ca-file {}: no certificate in it",
                    ca.display()
                )));
            }
            tls = tls.root_certs(ureq::tls::RootCerts::Specific(Arc::new(certs)));
        }
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs(10)))
            .timeout_recv_response(Some(Duration::from_secs(60)))
            .max_redirects(0)
            .tls_config(tls.build())
            .build()
            .into();
        Ok(Client { base, token, agent })
    }

    fn url(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.base)
    }

    fn auth<B>(&self, r: ureq::RequestBuilder<B>) -> ureq::RequestBuilder<B> {
        match &self.token {
            Some(t) => r.header("Authorization", format!("Bearer {t}")),
            None => r,
        }
    }

    fn answer(
        &self,
        url: &str,
        r: Result<ureq::http::Response<ureq::Body>, ureq::Error>,
    ) -> Result<Answer, RemoteError> {
        let mut resp = r.map_err(|e| failed(format!("{url}: {}", one_line(&e.to_string()))))?;
        let status = resp.status().as_u16();
        let text = resp
            .body_mut()
            .with_config()
            .limit(64 << 20)
            .read_to_string()
            .map_err(|e| {
                failed(format!(
                    "{url}: HTTP {status}: {}",
                    one_line(&e.to_string())
                ))
            })?;
        let body: Value = serde_json::from_str(&text).unwrap_or(Value::String(text));
        if !(200..300).contains(&status) {
            let why = body
                .get("error")
                .and_then(Value::as_str)
                .map(str::to_string)
                .unwrap_or_else(|| body.as_str().unwrap_or("").to_string());
            return Err(failed(format!("{url}: HTTP {status}: {}", one_line(&why))));
        }
        Ok(Answer { status, body })
    }

    fn get(&self, path: &str) -> Result<Value, RemoteError> {
        let url = self.url(path);
        let r = self.auth(self.agent.get(&url)).call();
        self.answer(&url, r).map(|a| a.body)
    }

    fn post(&self, path: &str, body: &Value) -> Result<Value, RemoteError> {
        let url = self.url(path);
        let r = self
            .auth(self.agent.post(&url))
            .header("Content-Type", "application/json")
            .send(body.to_string().as_bytes());
        self.answer(&url, r).map(|a| a.body)
    }

    fn post_bundle(&self, data: &[u8]) -> Result<Value, RemoteError> {
        let url = self.url("/bundles");
        let r = self
            .auth(self.agent.post(&url))
            .header("Content-Type", "application/gzip")
            .send(data);
        let a = self.answer(&url, r)?;
        debug_assert!(a.status == 201);
        Ok(a.body)
    }
}

fn one_line(s: &str) -> String {
    s.lines().next().unwrap_or("").to_string()
}

/// Runs one remote command, writing its output to `out`.
pub fn run(client: &Client, cmd: &RemoteCommand, out: &mut dyn Write) -> Result<(), RemoteError> {
    let w = |out: &mut dyn Write, s: String| -> Result<(), RemoteError> {
        writeln!(out, "{s}").map_err(|e| failed(format!("stdout: {e}")))
    };
    match cmd {
        RemoteCommand::Status => {
            let t = client.get("/target")?;
            let s = |k: &str| {
                t.get(k)
                    .map(|v| {
                        v.as_str()
                            .map(str::to_string)
                            .unwrap_or_else(|| v.to_string())
                    })
                    .unwrap_or_default()
            };
            w(
                out,
                format!(
                    "target {}: rt-runner {}, {} CPUs, kernel {}",
                    s("host"),
                    s("version"),
                    s("cpus"),
                    s("kernel")
                ),
            )?;
            let verdict = t["doctor"]["verdict"]["text"].as_str().unwrap_or("unknown");
            w(out, format!("doctor: {verdict}"))?;
            match t.get("run").filter(|r| !r.is_null()) {
                Some(r) => w(
                    out,
                    format!(
                        "run: {} ({}, started {})",
                        r["id"].as_str().unwrap_or(""),
                        r["run_file"].as_str().unwrap_or(""),
                        r["started_at"].as_str().unwrap_or("")
                    ),
                )?,
                None => w(out, "run: none".to_string())?,
            }
            w(
                out,
                format!(
                    "uploads: {}",
                    if t["allow_upload"] == Value::Bool(true) {
                        "allowed"
                    } else {
                        "off"
                    }
                ),
            )
        }
        RemoteCommand::Runs => {
            let r = client.get("/runs")?;
            w(
                out,
                format!(
                    "{:<40} {:<10} {:>10} {:>8}  stop",
                    "id", "status", "cycles", "misses"
                ),
            )?;
            for run in r["runs"].as_array().into_iter().flatten() {
                let n = |k: &str| match &run[k] {
                    Value::Null => "-".to_string(),
                    v => v.to_string(),
                };
                w(
                    out,
                    format!(
                        "{:<40} {:<10} {:>10} {:>8}  {}",
                        run["id"].as_str().unwrap_or(""),
                        run["status"].as_str().unwrap_or(""),
                        n("cycles"),
                        n("deadline_misses"),
                        run["stop_reason"].as_str().unwrap_or("-")
                    ),
                )?;
            }
            Ok(())
        }
        RemoteCommand::Start {
            file,
            watch,
            steps,
            period_us,
        } => {
            let target = client.get("/target")?;
            let upload = target["allow_upload"] == Value::Bool(true) && file.is_file();
            let mut req = if upload {
                let data = crate::bundle::pack(file)
                    .map_err(|e| failed(format!("bundle of {}: {e}", file.display())))?;
                let b = client.post_bundle(&data)?;
                json!({"bundle": b["id"]})
            } else {
                let rel = file
                    .to_str()
                    .ok_or_else(|| usage(format!("{}: not UTF-8", file.display())))?;
                json!({"run_file": rel})
            };
            if let Some(s) = steps {
                req["steps"] = json!(s);
            }
            if let Some(p) = period_us {
                req["period_us"] = json!(p);
            }
            let a = client.post("/runs", &req)?;
            let id = a["id"].as_str().unwrap_or("").to_string();
            w(
                out,
                format!(
                    "started {id}{}",
                    if upload {
                        " (uploaded as a bundle)"
                    } else {
                        ""
                    }
                ),
            )?;
            if *watch {
                watch_run(client, &id, out)?;
            }
            Ok(())
        }
        RemoteCommand::Watch { id } => watch_run(client, id, out),
        RemoteCommand::Set { id, changes } => {
            let mut body = json!({});
            for c in changes {
                let (name, value) = c
                    .split_once('=')
                    .ok_or_else(|| usage(format!("{c}: expected NAME=VALUE")))?;
                let (group, param) = name.rsplit_once('.').ok_or_else(|| {
                    usage(format!(
                        "{c}: expected a name like optimizer.parameters.q_cart_pos"
                    ))
                })?;
                let v: f64 = value
                    .trim()
                    .parse()
                    .map_err(|_| usage(format!("{c}: {value:?} is not a number")))?;
                body[group][param] = json!(v);
            }
            let a = client.post(&format!("/runs/{id}/parameters"), &body)?;
            w(out, format!("applied at step {}", a["step"]))
        }
        RemoteCommand::Stop { id } => {
            client.post(&format!("/runs/{id}/stop"), &json!({}))?;
            w(out, format!("stopping {id}"))
        }
        RemoteCommand::Fetch { id, out: dir } => {
            let url = client.url(&format!("/runs/{id}/archive"));
            let resp = client.auth(client.agent.get(&url)).call();
            let mut resp =
                resp.map_err(|e| failed(format!("{url}: {}", one_line(&e.to_string()))))?;
            let status = resp.status().as_u16();
            if status != 200 {
                return client.answer(&url, Ok(resp)).map(|_| ());
            }
            let to = dir.join(id);
            if to.exists() {
                return Err(failed(format!("{}: exists already", to.display())));
            }
            std::fs::create_dir_all(dir).map_err(|e| failed(format!("{}: {e}", dir.display())))?;
            let reader = resp.body_mut().with_config().limit(u64::MAX).reader();
            let limits = crate::bundle::ArchiveLimits {
                entries: 100_000,
                unpacked_bytes: 1 << 40,
            };
            crate::bundle::extract(reader, dir, limits)
                .map_err(|e| failed(format!("{url}: {e}")))?;
            w(out, format!("{}", to.display()))
        }
    }
}

/// Prints the run's figures every half second until it ends; the last line says how.
fn watch_run(client: &Client, id: &str, out: &mut dyn Write) -> Result<(), RemoteError> {
    let mut last = String::new();
    loop {
        let r = client.get(&format!("/runs/{id}"))?;
        if r["status"] != "running" {
            let rep = &r["report"];
            let line = format!(
                "{id}: {} ({}), cycles {}, deadline misses {}",
                r["status"].as_str().unwrap_or(""),
                r["stop_reason"].as_str().unwrap_or("-"),
                rep["cycles"],
                rep["deadline_misses"]
            );
            writeln!(out, "{line}").map_err(|e| failed(format!("stdout: {e}")))?;
            return Ok(());
        }
        let l = &r["live"];
        let line = format!(
            "{id}: step {} cycles {} deadline misses {} skipped {} ring drops {}",
            l["step"], l["cycles"], l["deadline_misses"], l["skipped_periods"], l["ring_drops"]
        );
        if line != last {
            writeln!(out, "{line}").map_err(|e| failed(format!("stdout: {e}")))?;
            let _ = out.flush();
            last = line;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}
