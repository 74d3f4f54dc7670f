//! One run of `scripts/bench-live.sh`: starts a run through a service, optionally with live
//! clients and a parameter change every so often, and prints one JSON line of figures:
//! wake-up latency p99 and deadline misses (from report.json), the logger thread's CPU per
//! step, frame lag (the run's step when a frame is sent minus the frame's last step), and the
//! time from a `POST .../parameters` to its answer (sent once the RT thread applied it).
//!
//! `live_load URL RUN_FILE STEPS CLIENTS TUNE_EVERY_MS` (token from RT_RUNNER_TOKEN;
//! TUNE_EVERY_MS 0 = no changes).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

fn request(port: u16, token: &str, method: &str, path: &str, body: Option<&Value>) -> (u16, Value) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("the service");
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let mut req = format!("{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n");
    if !token.is_empty() {
        req.push_str(&format!("Authorization: Bearer {token}\r\n"));
    }
    if method == "POST" {
        req.push_str(&format!(
            "Content-Type: application/json\r\nContent-Length: {}\r\n",
            body.len()
        ));
    }
    req.push_str("\r\n");
    req.push_str(&body);
    s.write_all(req.as_bytes()).unwrap();
    let mut all = Vec::new();
    s.read_to_end(&mut all).unwrap();
    let text = String::from_utf8_lossy(&all);
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    (status, serde_json::from_str(body).unwrap_or(Value::Null))
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// utime + stime of the run's thread named `logger`, in clock ticks.
fn logger_ticks(pid: u64) -> Option<u64> {
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .ok()?
        .flatten()
    {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if comm.trim() == "logger" {
            let stat = std::fs::read_to_string(t.path().join("stat")).ok()?;
            let after = stat.rsplit_once(')')?.1;
            let f: Vec<&str> = after.split_whitespace().collect();
            return Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?);
        }
    }
    None
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() != 6 {
        eprintln!("usage: live_load URL RUN_FILE STEPS CLIENTS TUNE_EVERY_MS");
        std::process::exit(2);
    }
    let port: u16 = a[1]
        .rsplit(':')
        .next()
        .unwrap()
        .trim_end_matches('/')
        .parse()
        .expect("URL with a port");
    let token = std::env::var("RT_RUNNER_TOKEN").unwrap_or_default();
    let (clients, tune_ms): (usize, u64) = (a[4].parse().unwrap(), a[5].parse().unwrap());
    let steps: u64 = a[3].parse().unwrap();
    let (st, r) = request(
        port,
        &token,
        "POST",
        "/api/v1/runs",
        Some(&json!({"run_file": a[2], "steps": steps})),
    );
    assert_eq!(st, 201, "start: {r}");
    let id = r["id"].as_str().unwrap().to_string();
    let (_, t) = request(port, &token, "GET", "/api/v1/target", None);
    let pid = t["run"]["pid"].as_u64().expect("the run's pid in /target");
    let done = Arc::new(AtomicBool::new(false));
    let lags = Arc::new(Mutex::new(Vec::<f64>::new()));
    let lost = Arc::new(Mutex::new(0u64));
    let mut threads = Vec::new();
    for _ in 0..clients {
        let (id, token, lags, lost, done) = (
            id.clone(),
            token.clone(),
            lags.clone(),
            lost.clone(),
            done.clone(),
        );
        threads.push(std::thread::spawn(move || {
            use tungstenite::client::IntoClientRequest;
            let mut req = format!("ws://127.0.0.1:{port}/api/v1/runs/{id}/live")
                .into_client_request()
                .unwrap();
            if !token.is_empty() {
                req.headers_mut()
                    .insert("Authorization", format!("Bearer {token}").parse().unwrap());
            }
            let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
            let Ok((mut ws, _)) = tungstenite::client(req, stream) else {
                return;
            };
            while !done.load(Ordering::Relaxed) {
                let Ok(tungstenite::Message::Text(m)) = ws.read() else {
                    break;
                };
                let v: Value = serde_json::from_str(m.as_str()).unwrap_or(Value::Null);
                if v["type"] == "frame" {
                    let lag = v["run_step"].as_f64().unwrap_or(0.0)
                        - v["last_step"].as_f64().unwrap_or(0.0);
                    lags.lock().unwrap().push(lag);
                    *lost.lock().unwrap() += v["lost_frames"].as_u64().unwrap_or(0);
                } else if v["type"] == "end" {
                    break;
                }
            }
        }));
    }
    let posts = Arc::new(Mutex::new(Vec::<f64>::new()));
    if tune_ms > 0 {
        let (id, token, posts, done) = (id.clone(), token.clone(), posts.clone(), done.clone());
        threads.push(std::thread::spawn(move || {
            let mut k = 0u64;
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(tune_ms));
                let v = if k.is_multiple_of(2) { 25.0 } else { 20.0 };
                k += 1;
                let t = Instant::now();
                let (st, _) = request(
                    port,
                    &token,
                    "POST",
                    &format!("/api/v1/runs/{id}/parameters"),
                    Some(&json!({"optimizer.parameters": {"q_cart_pos": v}})),
                );
                if st == 200 {
                    posts.lock().unwrap().push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
        }));
    }
    let mut ticks = 0;
    loop {
        if let Some(t) = logger_ticks(pid) {
            ticks = t;
        }
        let (_, r) = request(port, &token, "GET", &format!("/api/v1/runs/{id}"), None);
        if r["status"] != "running" {
            done.store(true, Ordering::Relaxed);
            for t in threads {
                let _ = t.join();
            }
            let rep = &r["report"];
            let cycles = rep["cycles"].as_f64().unwrap_or(f64::NAN);
            // SAFETY: sysconf has no preconditions.
            let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
            let mut lags = lags.lock().unwrap().clone();
            let mut posts = posts.lock().unwrap().clone();
            let out = json!({
                "id": id,
                "clients": clients,
                "tune_every_ms": tune_ms,
                "cycles": cycles,
                "wake_p99_ns": rep["wake_latency_ns"]["p99"],
                "deadline_misses": rep["deadline_misses"],
                "logger_cpu_ns_per_step": ticks as f64 / hz * 1e9 / cycles,
                "frames": lags.len(),
                "lost_frames": *lost.lock().unwrap(),
                "lag_steps_p50": percentile(&mut lags, 0.5),
                "lag_steps_p99": percentile(&mut lags, 0.99),
                "changes": posts.len(),
                "post_ms_p50": percentile(&mut posts, 0.5),
                "post_ms_p99": percentile(&mut posts, 0.99),
            });
            println!("{out}");
            return;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}
