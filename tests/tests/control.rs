//! The run's control socket (`rt-runner run FILE --control PATH`), from the outside: a client
//! on the Unix socket asks for the status, subscribes to live frames, tunes `[tune]`
//! parameters and stops the run, while the run writes its folder as always; a host's change
//! opens a `[record] capture` window on `host_change`.
//!
//! Build the binary and the plugins first with `cargo build --workspace`.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{
    artifact, read, report, rt_runner_command, spawn, write_file, Capture, JsonExt, Running,
    TempDir, UNPRIVILEGED,
};
use serde_json::{json, Value};

fn path_str(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// `config/crane-nominal.toml` with this build's crane plugins, without privileges, plots
/// off, at `period_us` for `steps` steps (the plugins keep their 20 ms sample time), with
/// `extra` appended.
fn crane(period_us: u64, steps: u64, extra: &str) -> String {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let text = read(&config.join("crane-nominal.toml"));
    let lib = |name: &str| format!("'{}'", artifact(name).display());
    let mut out = String::new();
    let mut table = "";
    for line in text.lines() {
        if let Some(t) = line.strip_prefix('[') {
            table = t.trim_end_matches(']');
        }
        let key = line.split('=').next().unwrap_or("").trim();
        let line = match (table, key) {
            ("env", "CRANE_SIM_CONFIG") => format!(
                "CRANE_SIM_CONFIG = '{}'",
                config.join("crane-plant-nominal.conf").display()
            ),
            ("plugins", "model") => format!("model = {}", lib("libcrane_model.so")),
            ("plugins", "optimizer") => format!("optimizer = {}", lib("libcrane_mpc.so")),
            ("plugins", "observer") => format!("observer = {}", lib("libcrane_ekf.so")),
            ("plugins", "simulation") => format!("simulation = {}", lib("libcrane_sim.so")),
            ("cycle", "period_us") => format!("period_us = {period_us}"),
            ("cycle", "steps") => format!("steps = {steps}"),
            ("realtime", _) | ("output", _) => continue,
            _ => line.to_string(),
        };
        out.push_str(&line);
        out.push('\n');
    }
    out + UNPRIVILEGED + "pin = false\n[output]\nplots = false\n" + extra
}

/// A run with a control socket: the child, its folder and its socket.
struct Live {
    run: Running,
    out: PathBuf,
    socket: PathBuf,
}

/// Starts `rt-runner run` on `text` with `--control dir/c.sock`, and waits for the socket.
fn start(dir: &TempDir, text: &str) -> Live {
    let file = write_file(dir.path(), "run.toml", text);
    let out = dir.join("run");
    let socket = dir.join("c.sock");
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let mut run = spawn(
        c,
        &[
            "run",
            path_str(&file),
            "--out",
            path_str(&out),
            "--control",
            path_str(&socket),
        ],
        Capture::Pipes,
    );
    let s = socket.clone();
    run.wait_until(Duration::from_secs(30), |_| UnixStream::connect(&s).is_ok());
    Live { run, out, socket }
}

/// A connection: requests and responses, one JSON line each.
struct Client {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
}

impl Client {
    fn connect(socket: &Path) -> Client {
        let s = UnixStream::connect(socket)
            .unwrap_or_else(|e| panic!("connect {}: {e}", socket.display()));
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        Client {
            writer: s.try_clone().unwrap(),
            reader: BufReader::new(s),
        }
    }

    /// The next line as JSON; `None` at the end of the stream.
    fn line(&mut self) -> Option<Value> {
        let mut l = String::new();
        match self.reader.read_line(&mut l) {
            Ok(0) => None,
            Ok(_) => Some(serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l:?}"))),
            Err(e) => panic!("read: {e}"),
        }
    }

    fn send_raw(&mut self, text: &str) -> Value {
        self.writer.write_all(text.as_bytes()).unwrap();
        self.writer.write_all(b"\n").unwrap();
        self.line().expect("a response")
    }

    fn request(&mut self, v: Value) -> Value {
        self.send_raw(&v.to_string())
    }
}

/// Waits until the run's status says `running` (its setup is done).
fn wait_running(socket: &Path) -> Value {
    let mut c = Client::connect(socket);
    let start = Instant::now();
    loop {
        let s = c.request(json!({"op": "status"}));
        assert_eq!(s["ok"], true, "{s}");
        if s["state"] == "running" && s["cycles"].count() > 0 {
            return s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "never running: {s}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `trace.csv` as its header and rows of numbers.
fn trace(out: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = read(&out.join("trace.csv"));
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (header, rows)
}

/// Every frame of a subscription until its end line, which is returned too.
fn frames(c: &mut Client) -> (Vec<Value>, Value) {
    let mut frames = Vec::new();
    loop {
        let l = c.line().expect("frames end with an end line");
        match l["type"].str() {
            "frame" => frames.push(l),
            "end" => return (frames, l),
            other => panic!("unexpected line type {other}: {l}"),
        }
    }
}

#[test]
fn status_names_the_columns_and_frames_hold_min_max_last_of_trace_csv() {
    let dir = TempDir::new("control-frames");
    let live = start(&dir, &crane(2000, 800, ""));
    let s = wait_running(&live.socket);
    assert_eq!(s["period_ns"], 2_000_000);
    assert_eq!(s["sample_time_s"], 0.02);
    assert_eq!(s["steps"], 800);
    assert_eq!(s["tunable"], json!({}));
    assert_eq!(s["stop_reason"], Value::Null);
    let columns: Vec<&str> = s["columns"].arr().iter().map(|c| c.str()).collect();
    assert_eq!(&columns[..2], ["x.cart_pos", "x.cart_vel"]);

    let mut c = Client::connect(&live.socket);
    let chosen = ["x.cart_pos", "x.swing", "u.u_cart", "y.cart_pos_meas"];
    let r = c.request(json!({"op": "subscribe", "columns": chosen}));
    assert_eq!(r, json!({"ok": true, "columns": chosen}));
    let subscribed = Instant::now();
    let (frames, end) = frames(&mut c);
    let elapsed = subscribed.elapsed().as_secs_f64();
    let run = live.run.finish(Duration::from_secs(60));
    run.expect_code(0).expect_no_panic();
    assert_eq!(
        end,
        json!({"type": "end", "stop_reason": "steps", "cycles": 800})
    );

    let (header, rows) = trace(&live.out);
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    assert!(
        frames.len() >= 10,
        "{} frames in {elapsed:.2} s",
        frames.len()
    );
    assert!(
        frames.len() as f64 <= elapsed * 30.0 + 2.0,
        "{} frames in {elapsed:.2} s: more than 30 a second",
        frames.len()
    );
    let mut next_first = None;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f["seq"], i as u64);
        assert_eq!(f["lost_frames"], 0);
        let (first, last) = (f["first_step"].count(), f["last_step"].count());
        assert!(first <= last && f["run_step"].count() >= last, "{f}");
        if let Some(n) = next_first {
            assert_eq!(first, n, "frames follow each other without a gap");
        }
        next_first = Some(last + 1);
        let span = &rows[first as usize..=last as usize];
        assert_eq!(f["t_first"].num(), span[0][col("t_s")]);
        assert_eq!(f["t_last"].num(), span.last().unwrap()[col("t_s")]);
        for name in chosen {
            let k = col(name);
            let sig = &f["signals"][name];
            let min = span.iter().map(|r| r[k]).fold(f64::INFINITY, f64::min);
            let max = span.iter().map(|r| r[k]).fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(sig["min"].num(), min, "frame {i} {name}");
            assert_eq!(sig["max"].num(), max, "frame {i} {name}");
            assert_eq!(
                sig["last"].num(),
                span.last().unwrap()[k],
                "frame {i} {name}"
            );
        }
        let lat = &f["latency_ns"];
        assert!(lat["p50"].count() <= lat["p99"].count());
        assert!(lat["p99"].count() <= lat["max"].count());
        for call in ["obs", "opt", "sim"] {
            let c = &f["calls_ns"][call];
            assert!(
                c["max"].count() > 0 && c["p50"].count() <= c["max"].count(),
                "{f}"
            );
        }
    }
    // The last frame reaches the last step.
    assert_eq!(frames.last().unwrap()["last_step"], 799);
    assert!(!live.socket.exists(), "the socket is removed at the end");
}

#[test]
fn a_slow_reader_loses_frames_counted_and_the_run_keeps_every_cycle() {
    let dir = TempDir::new("control-slow");
    let steps = 5000;
    let live = start(&dir, &crane(1000, steps, ""));
    wait_running(&live.socket);
    let mut c = Client::connect(&live.socket);
    assert_eq!(c.request(json!({"op": "subscribe"}))["ok"], true);
    // Reads nothing for a while: the kernel's buffer and the frame queue fill up.
    std::thread::sleep(Duration::from_millis(3000));
    let (frames, end) = frames(&mut c);
    let run = live.run.finish(Duration::from_secs(60));
    run.expect_code(0).expect_no_panic();
    assert_eq!(end["cycles"], steps);
    let lost = frames.last().unwrap()["lost_frames"].count();
    assert!(
        lost > 0,
        "a reader 3 s late lost no frame of {}",
        frames.len()
    );
    // Every frame produced has a number: those missing are the ones counted lost.
    for w in frames.windows(2) {
        let gap = w[1]["seq"].count() - w[0]["seq"].count() - 1;
        let counted = w[1]["lost_frames"].count() - w[0]["lost_frames"].count();
        assert_eq!(gap, counted, "{} -> {}", w[0]["seq"], w[1]["seq"]);
    }
    // The default columns: every x., y. and u. column.
    let names: Vec<&String> = frames[0]["signals"].as_object().unwrap().keys().collect();
    assert!(names.iter().all(|n| !n.starts_with("p.")), "{names:?}");
    assert_eq!(names.len(), 6 + 3 + 2);
    let rep = report(&live.out);
    assert_eq!(rep.member("cycles").count(), steps);
    assert_eq!(rep.member("stop_reason").str(), "steps");
    assert_eq!(rep.member("records_lost").count(), 0);
}

#[test]
fn stop_ends_the_run_as_sigint_does_and_a_client_leaving_mid_stream_does_no_harm() {
    let dir = TempDir::new("control-stop");
    let live = start(&dir, &crane(1000, 600_000, ""));
    wait_running(&live.socket);
    // A subscriber that goes away after two frames.
    {
        let mut c = Client::connect(&live.socket);
        assert_eq!(c.request(json!({"op": "subscribe"}))["ok"], true);
        assert_eq!(c.line().unwrap()["type"], "frame");
        assert_eq!(c.line().unwrap()["type"], "frame");
    }
    // Malformed requests are answered and the connection stays usable.
    let mut c = Client::connect(&live.socket);
    assert_eq!(c.send_raw("{not json")["code"], 400);
    assert_eq!(c.request(json!({"op": "dance"}))["code"], 404);
    assert_eq!(c.request(json!({"op": "status", "x": 1}))["code"], 400);
    assert_eq!(
        c.request(json!({"op": "subscribe", "columns": ["x.nope"]}))["code"],
        422
    );
    // Without [tune] nothing is tunable.
    let r = c.request(json!({"op": "set", "changes": {"optimizer.parameters.q_cart_pos": 2.0}}));
    assert_eq!(r["code"], 422, "{r}");
    assert!(r["error"].str().contains("no [tune]"), "{r}");
    let before = c.request(json!({"op": "status"}))["cycles"].count();
    std::thread::sleep(Duration::from_millis(200));
    let s = c.request(json!({"op": "status"}));
    assert!(s["cycles"].count() > before, "the run goes on: {s}");
    assert!(s["step"].count() + 1 >= before, "{s}");

    let mut sub = Client::connect(&live.socket);
    assert_eq!(sub.request(json!({"op": "subscribe"}))["ok"], true);
    assert_eq!(c.request(json!({"op": "stop"})), json!({"ok": true}));
    let (_, end) = frames(&mut sub);
    assert_eq!(end["stop_reason"], "signal");
    let run = live.run.finish(Duration::from_secs(30));
    run.expect_code(0).expect_no_panic();
    let rep = report(&live.out);
    assert_eq!(rep.member("stop_reason").str(), "signal");
    assert!(
        rep.member("stop_detail").str().contains("SIGINT"),
        "{}",
        rep.member("stop_detail")
    );
    let cycles = rep.member("cycles").count();
    assert_eq!(end["cycles"], cycles);
    // The folder is complete: trace.csv has every cycle, the report is final.
    let (_, rows) = trace(&live.out);
    assert_eq!(rows.len() as u64, cycles);
}

#[test]
fn a_ninth_connection_gets_503_and_a_live_socket_path_is_refused() {
    let dir = TempDir::new("control-limits");
    let live = start(&dir, &crane(1000, 600_000, ""));
    wait_running(&live.socket);
    let held: Vec<Client> = (0..8).map(|_| Client::connect(&live.socket)).collect();
    // The accept thread counts a connection once it took it: ask each one.
    let mut held = held;
    for c in &mut held {
        assert_eq!(c.request(json!({"op": "status"}))["ok"], true);
    }
    let mut ninth = Client::connect(&live.socket);
    let refused = ninth.line().expect("one error line");
    assert_eq!(refused["code"], 503, "{refused}");
    assert!(ninth.line().is_none(), "then the socket closes");
    drop(held);

    // Another run on the same socket path is refused while this one serves it.
    let file = dir.join("run.toml");
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let other = common::output_of(
        c,
        &[
            "run",
            path_str(&file),
            "--out",
            path_str(&dir.join("other")),
            "--control",
            path_str(&live.socket),
        ],
    );
    other.expect_code(2);
    assert!(
        other
            .one_line_error()
            .contains("another process accepts on this socket"),
        "{}",
        other.show()
    );

    let mut c = Client::connect(&live.socket);
    assert_eq!(c.request(json!({"op": "stop"}))["ok"], true);
    live.run
        .finish(Duration::from_secs(30))
        .expect_code(0)
        .expect_no_panic();
    // A stale socket (nobody accepts) is replaced; a file that is no socket is refused.
    let stale = dir.join("stale.sock");
    drop(std::os::unix::net::UnixListener::bind(&stale).unwrap());
    assert!(stale.exists());
    let plain = write_file(dir.path(), "plain", "x");
    for (socket, ok) in [(&stale, true), (&plain, false)] {
        let mut c = rt_runner_command();
        c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
        let r = common::output_of(
            c,
            &[
                "run",
                path_str(&dir.join("run.toml")),
                "--steps",
                "5",
                "--period-us",
                "0",
                "--out",
                path_str(&dir.join("again")),
                "--control",
                path_str(socket),
            ],
        );
        if ok {
            r.expect_code(0);
            assert!(!stale.exists(), "removed at the end");
        } else {
            r.expect_code(2);
            assert!(
                r.one_line_error().contains("exists and is not a socket"),
                "{}",
                r.show()
            );
        }
    }
}

const TUNE: &str = "[tune]\nallow = [\"optimizer.parameters.q_cart_pos\", \"optimizer.parameters.setpoint_cart_pos\"]\nlimits = { \"optimizer.parameters.q_cart_pos\" = [1.0, 500.0] }\n";

/// `events.csv` of layout 2 as `(step, target, names, values, source)`.
fn events_v2(out: &Path) -> Vec<(u64, String, String, String, String)> {
    let text = read(&out.join("events.csv"));
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("# rt-runner events.csv layout 2"),
        "{text}"
    );
    assert_eq!(lines.next(), Some("step,t_s,target,names,values,source"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 6, "{l}");
            (
                f[0].parse().unwrap(),
                f[2].into(),
                f[3].into(),
                f[4].into(),
                f[5].into(),
            )
        })
        .collect()
}

#[test]
fn a_set_applies_at_the_step_it_returns_and_refused_values_change_nothing() {
    let dir = TempDir::new("control-set");
    let event = "[[events]]\nstep = 200\noptimizer.parameters = { q_cart_pos = 25.0 }\n";
    let live = start(&dir, &crane(1000, 600_000, &format!("{TUNE}{event}")));
    let s = wait_running(&live.socket);
    assert_eq!(
        s["tunable"],
        json!({
            "optimizer.parameters.q_cart_pos": {"value": 20.0, "min": 1.0, "max": 500.0},
            "optimizer.parameters.setpoint_cart_pos": {"value": 1.0, "min": null, "max": null},
        })
    );
    let mut c = Client::connect(&live.socket);
    // Wait for the run file's event, so that the host's rows come after its row.
    while c.request(json!({"op": "status"}))["step"].count() < 300 {
        std::thread::sleep(Duration::from_millis(10));
    }
    let q = "optimizer.parameters.q_cart_pos";
    let sp = "optimizer.parameters.setpoint_cart_pos";
    let r = c.request(json!({"op": "set", "changes": {q: 200.0}}));
    assert_eq!(r["ok"], true, "{r}");
    let step1 = r["step"].count();
    // Refused: not allowed, not finite, outside the limits; one refused name refuses all.
    for (changes, words) in [
        (
            json!({"optimizer.parameters.q_swing": 3.0}),
            "optimizer.parameters.q_swing: not tunable",
        ),
        (
            json!({q: "NaN"}),
            "optimizer.parameters.q_cart_pos: NaN is not a finite number",
        ),
        (json!({q: "-Infinity"}), "is not a finite number"),
        (
            json!({q: 500.5}),
            "optimizer.parameters.q_cart_pos: 500.5 is outside its limits [1, 500]",
        ),
        (
            json!({sp: 0.5, q: 0.5}),
            "0.5 is outside its limits [1, 500]",
        ),
    ] {
        let r = c.request(json!({"op": "set", "changes": changes}));
        assert_eq!(r["code"], 422, "{r}");
        assert!(r["error"].str().contains(words), "{r}");
    }
    let s = c.request(json!({"op": "status"}));
    assert_eq!(s["tunable"][q]["value"], 200.0);
    assert_eq!(s["tunable"][sp]["value"], 1.0);
    // Two names at once: one event, one row, one step. The cart then goes to 0.5 m.
    let r = c.request(json!({"op": "set", "changes": {sp: 0.5, q: 30.0}}));
    assert_eq!(r["ok"], true, "{r}");
    let step2 = r["step"].count();
    assert!(step2 > step1);
    let s = c.request(json!({"op": "status"}));
    assert_eq!(
        (
            s["tunable"][q]["value"].num(),
            s["tunable"][sp]["value"].num()
        ),
        (30.0, 0.5)
    );
    // 30 s of simulated time at 1 kHz for 20 ms steps: the cart settles.
    while c.request(json!({"op": "status"}))["step"].count() < step2 + 1500 {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(c.request(json!({"op": "stop"}))["ok"], true);
    live.run
        .finish(Duration::from_secs(30))
        .expect_code(0)
        .expect_no_panic();

    let rows = events_v2(&live.out);
    let row = |step: u64, names: &str, values: &str, source: &str| {
        (
            step,
            "optimizer.parameters".to_string(),
            names.into(),
            values.into(),
            source.into(),
        )
    };
    assert_eq!(
        rows,
        [
            row(200, "q_cart_pos", "25.0", "run-file"),
            row(step1, "q_cart_pos", "200.0", "host"),
            row(step2, "setpoint_cart_pos;q_cart_pos", "0.5;30.0", "host"),
        ]
    );
    // The setters ran before those steps' calls: timing.csv's event_ns says so.
    let timing = read(&live.out.join("timing.csv"));
    let mut lines = timing.lines().skip(1);
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let ns = header.iter().position(|h| *h == "event_ns").unwrap();
    let event_ns: Vec<u64> = lines
        .map(|l| l.split(',').nth(ns).unwrap().parse().unwrap())
        .collect();
    for step in [200, step1, step2] {
        assert!(event_ns[step as usize] > 0, "no setter time at step {step}");
    }
    assert_eq!(event_ns.iter().filter(|&&n| n > 0).count(), 3);
    let (header, trace) = trace(&live.out);
    let cart = header.iter().position(|h| h == "x.cart_pos").unwrap();
    let at = |step: u64| trace[step as usize][cart];
    assert!(
        (at(step2 - 1) - 1.0).abs() < 0.05,
        "settled at 1 m: {}",
        at(step2 - 1)
    );
    let last = trace.last().unwrap()[cart];
    assert!(
        (last - 0.5).abs() < 0.05,
        "the cart follows the host's setpoint: {last}"
    );
    // The tracked KPI's reference follows the host's setpoint.
    let rep = report(&live.out);
    let tracks = rep.member("kpi_spec").member("tracks").arr();
    let cart_track = tracks
        .iter()
        .find(|t| t.member("column").str() == "x.cart_pos")
        .expect("a track of x.cart_pos");
    assert_eq!(cart_track.member("changes"), &json!([[step2, 0.5]]));
}

#[test]
fn a_tune_name_the_plugin_does_not_have_is_an_error_at_load_naming_its_line() {
    let dir = TempDir::new("control-tune-errors");
    let bad = "[tune]\nallow = [\"optimizer.parameters.q_nope\"]\n";
    let text = crane(0, 5, bad);
    let line = text.lines().position(|l| l.starts_with("allow")).unwrap() + 1;
    let file = write_file(dir.path(), "run.toml", &text);
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let r = common::output_of(
        c,
        &["run", path_str(&file), "--out", path_str(&dir.join("run"))],
    );
    r.expect_code(2);
    let e = r.one_line_error();
    assert!(
        e.contains(&format!(
            "run.toml:{line}: tune.allow: optimizer.parameters.q_nope: the optimizer has no such parameter"
        )),
        "{e}"
    );
    assert!(!dir.join("run").exists(), "no folder is left behind");
}

/// The steps of a CSV file of the run folder (its first column).
fn steps_of(out: &Path, file: &str) -> Vec<u64> {
    read(&out.join(file))
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn a_host_change_opens_a_capture_window_at_the_step_it_took_effect() {
    let dir = TempDir::new("control-capture");
    // Every 1000th step, and every step from 5 before to 10 after each host change (0.1 s
    // and 0.2 s at the plugins' 20 ms).
    let record = "[record]\ndecimate = 1000\ncapture = { before_s = 0.1, after_s = 0.2, on = [\"host_change\"] }\n";
    let live = start(&dir, &crane(1000, 600_000, &format!("{TUNE}{record}")));
    wait_running(&live.socket);
    let mut c = Client::connect(&live.socket);
    while c.request(json!({"op": "status"}))["step"].count() < 100 {
        std::thread::sleep(Duration::from_millis(10));
    }
    let r = c.request(json!({"op": "set", "changes": {"optimizer.parameters.q_cart_pos": 50.0}}));
    assert_eq!(r["ok"], true, "{r}");
    let step = r["step"].count();
    while c.request(json!({"op": "status"}))["step"].count() < step + 100 {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(c.request(json!({"op": "stop"}))["ok"], true);
    live.run
        .finish(Duration::from_secs(30))
        .expect_code(0)
        .expect_no_panic();

    let steps = steps_of(&live.out, "trace.csv");
    let last = *steps.last().unwrap();
    assert!(last > step + 10 && last < 1000, "{steps:?}");
    let mut want = vec![0];
    want.extend(step - 5..=step + 10);
    want.push(last);
    assert_eq!(steps, want, "the host's change at step {step}");
    assert_eq!(steps_of(&live.out, "truth.csv"), want);
    let (s, f, l) = (
        step.to_string(),
        (step - 5).to_string(),
        (step + 10).to_string(),
    );
    assert_eq!(
        read(&live.out.join("captures.csv")),
        format!(
            "trigger,trigger_step,first_step,last_step,ended\nhost_change,{s},{f},{l},after_s\n"
        )
    );
    let caps = report(&live.out)["captures"].clone();
    assert_eq!(
        caps,
        json!([{"trigger": "host_change", "trigger_step": step, "first_step": step - 5, "last_step": step + 10, "ended": "after_s"}])
    );
    // events.csv has the change at the same step.
    let rows = events_v2(&live.out);
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!((rows[0].0, rows[0].4.as_str()), (step, "host"));

    // Without [tune] no host can change anything: the trigger is an error naming its line.
    let text = crane(0, 5, record);
    let line = text.lines().position(|l| l.starts_with("capture")).unwrap() + 1;
    let file = write_file(dir.path(), "bad.toml", &text);
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let r = common::output_of(
        c,
        &["run", path_str(&file), "--out", path_str(&dir.join("bad"))],
    );
    r.expect_code(2);
    let e = r.one_line_error();
    assert!(
        e.contains(&format!("bad.toml:{line}: record.capture.on[0]: host_change: the run file has no [tune] allow, so no host can change anything")),
        "{e}"
    );
}
