//! The plant over UDP, on 127.0.0.1 only: `rt-runner plant serve` with the crane's plant,
//! the executive with `simulation = "udp://..."`, and `rt-runner netfault` between them for
//! loss, delay, duplicates, reordering and corruption. Every count the executive reports is
//! checked against what the proxy or the test itself did.

mod common;

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Stdio};
use std::time::{Duration, Instant};

use common::{artifact, read, report, rt_runner_command, toml_str, write_file, TempDir};
use serde_json::Value;

/// A child process killed when dropped, with the address it printed at start.
struct Server {
    child: Child,
    addr: String,
    stderr: BufReader<ChildStderr>,
}

impl Server {
    /// Starts `rt-runner ARGS` and waits for its line `... on ADDR` / `... forwarding ADDR to`.
    fn start(args: &[&str], env: &[(&str, &Path)]) -> Server {
        let mut c = rt_runner_command();
        c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
        for (k, v) in env {
            c.env(k, v);
        }
        let mut child = c.spawn().expect("start rt-runner");
        let mut stderr = BufReader::new(child.stderr.take().expect("stderr"));
        let mut line = String::new();
        stderr.read_line(&mut line).expect("first line");
        let addr = line
            .split_whitespace()
            .find(|w| w.starts_with("127.0.0.1:"))
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_string();
        Server {
            child,
            addr,
            stderr,
        }
    }

    /// The next line on stderr.
    fn line(&mut self) -> String {
        let mut line = String::new();
        self.stderr.read_line(&mut line).expect("a line");
        line
    }

    /// SIGTERM, then stdout and the rest of stderr.
    fn stop(mut self) -> (String, String) {
        let pid = self.child.id() as i32;
        // SAFETY: kill with a pid of our own child and a valid signal.
        unsafe { libc::kill(pid, libc::SIGTERM) };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut self.stderr, &mut err).ok();
        let mut out = String::new();
        if let Some(mut o) = self.child.stdout.take() {
            std::io::Read::read_to_string(&mut o, &mut out).ok();
        }
        let _ = self.child.wait();
        (out, err)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The crane's plant, served on a free port; its log in `dir`.
fn plant(dir: &Path, extra: &[&str]) -> Server {
    let lib = artifact("libcrane_sim.so");
    let log = dir.join("plant.log");
    let mut args = vec![
        "plant",
        "serve",
        lib.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--log",
        log.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    Server::start(&args, &[("CRANE_SIM_CONFIG", &crane_plant_conf())])
}

fn crane_plant_conf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/crane-plant.conf")
}

/// A proxy from a free port to `to`.
fn netfault(to: &str, faults: &[&str]) -> Server {
    let mut args = vec!["netfault", "--listen", "127.0.0.1:0", "--to", to];
    args.extend_from_slice(faults);
    Server::start(&args, &[])
}

/// The crane run file: deterministic (no noise), free-run unless `period_us` is given.
fn run_file(dir: &Path, name: &str, simulation: &str, steps: u32, extra: &str) -> PathBuf {
    let lib = |n| toml_str(&artifact(n));
    let sim = if simulation.starts_with("udp://") {
        format!("'{simulation}'")
    } else {
        lib("libcrane_sim.so")
    };
    let text = format!(
        "[env]\nCRANE_SIM_CONFIG = {}\n[plugins]\nmodel = {}\noptimizer = {}\nobserver = {}\nsimulation = {sim}\n\
         [cycle]\nperiod_us = 0\nsample_time_s = 0.02\nsteps = {steps}\norder = \"spec\"\n\
         [scenario]\nseed = 7\n[output]\nplots = false\n{}{extra}",
        toml_str(&crane_plant_conf()),
        lib("libcrane_model.so"),
        lib("libcrane_mpc.so"),
        lib("libcrane_ekf.so"),
        common::UNPRIVILEGED,
    );
    write_file(dir, name, &text)
}

/// `rt-runner run FILE --out DIR`.
fn run(file: &Path, out: &Path) -> common::Run {
    let c = rt_runner_command();
    common::output_of(
        c,
        &[
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    )
}

/// The in-process run of the same file: the reference trace.
fn reference(tmp: &TempDir, steps: u32) -> (String, String) {
    let f = run_file(tmp.path(), "local.toml", "", steps, "");
    let out = tmp.join("local");
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    (read(&out.join("trace.csv")), read(&out.join("truth.csv")))
}

/// `got` equals `want`, byte for byte; else the first line that differs.
fn assert_same(got: &str, want: &str, what: &str) {
    if got == want {
        return;
    }
    let (g, w): (Vec<&str>, Vec<&str>) = (got.lines().collect(), want.lines().collect());
    let i = (0..g.len().max(w.len()))
        .find(|&i| g.get(i) != w.get(i))
        .unwrap_or(0);
    panic!(
        "{what} differs from the in-process run at line {}: {:?} against {:?} ({} and {} lines)",
        i + 1,
        g.get(i),
        w.get(i),
        g.len(),
        w.len()
    );
}

fn io_of(rep: &Value) -> &Value {
    rep.get("io")
        .unwrap_or_else(|| panic!("no io section in {rep}"))
}

fn n(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// `netfault: up: received N ... dropped N ...` as (key, value) look-ups.
fn proxy_count(out: &str, direction: &str, key: &str) -> u64 {
    let line = out
        .lines()
        .find(|l| l.starts_with(&format!("netfault: {direction}:")))
        .unwrap_or_else(|| panic!("no {direction} line in {out:?}"));
    let w: Vec<&str> = line.split_whitespace().collect();
    let i = w.iter().position(|x| *x == key).expect("key");
    w[i + 1].parse().expect("number")
}

const IO: &str = "[io]\ntimeout_us = 50000\non_timeout = \"hold\"\nmax_consecutive_timeouts = 20\n";

#[test]
fn over_udp_the_trace_is_bit_identical_to_the_in_process_run() {
    let tmp = TempDir::new("udp-identical");
    let (trace, truth) = reference(&tmp, 200);
    let mut p = plant(tmp.path(), &[]);
    let target = format!("udp://{}", p.addr);
    let f = run_file(tmp.path(), "udp.toml", &target, 200, IO);
    let out = tmp.join("udp");
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_same(&read(&out.join("trace.csv")), &trace, "trace.csv");
    assert_same(&read(&out.join("truth.csv")), &truth, "truth.csv");
    let rep = report(&out);
    let io = io_of(&rep);
    // 200 steps and the initial measurement, every one answered.
    assert_eq!((n(io, "sent"), n(io, "received")), (201, 201), "{io}");
    assert_eq!((n(io, "timeouts"), n(io, "dropped")), (0, 0), "{io}");
    assert!(n(&io["rtt"], "p50_ns") > 0 && n(&io["rtt"], "max_ns") >= n(&io["rtt"], "p99_ns"));
    assert!(n(&io["plant"], "max_ns") > 0, "{io}");
    assert!(r.stdout.contains("io udp://127.0.0.1:"), "{}", r.stdout);
    assert!(p.line().contains("set up with nu 2 ny 3 nx 6 np 8"));
    let (_, err) = p.stop();
    assert!(err.contains("steps 201 repeated 0 stale 0"), "{err}");
    assert!(read(&tmp.join("plant.log")).contains("steps 201 repeated 0"));
}

fn lossy_run(tmp: &TempDir, loss: &str, reference_trace: &str) {
    let p = plant(tmp.path(), &[]);
    let nf = netfault(&p.addr, &["--loss", loss, "--seed", "5", "--spare", "2"]);
    let f = run_file(
        tmp.path(),
        &format!("loss{loss}.toml"),
        &format!("udp://{}", nf.addr),
        300,
        IO,
    );
    let out = tmp.join(&format!("loss{loss}"));
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}{}", r.stdout, r.stderr);
    let (counts, _) = nf.stop();
    let dropped = proxy_count(&counts, "up", "dropped") + proxy_count(&counts, "down", "dropped");
    let rep = report(&out);
    let io = io_of(&rep);
    assert!(dropped > 0, "{counts}");
    // Each lost request or reply is one step without a reply; a reply that came after its
    // timeout (a slow host) is one more, and counted late.
    assert_eq!(n(io, "timeouts"), dropped + n(io, "late"), "{io} {counts}");
    assert_eq!(n(io, "received") + n(io, "timeouts"), n(io, "sent"), "{io}");
    assert_eq!(rep["cycles"], 300);
    // timing.csv (layout 3) marks the same steps in io_rtt_ns; the others have a round trip.
    let timing = read(&out.join("timing.csv"));
    assert!(timing.starts_with("# rt-runner timing.csv layout 3\n"));
    assert!(timing.lines().nth(1).unwrap().ends_with(",io_rtt_ns"));
    let rtts: Vec<&str> = timing
        .lines()
        .skip(2)
        .map(|l| l.rsplit(',').next().unwrap())
        .collect();
    let marked = rtts.iter().filter(|v| **v == "4294967295").count() as u64;
    assert_eq!(marked, n(io, "timeouts"), "{io}");
    assert!(
        rtts.iter().all(|v| *v != "0"),
        "every cycle has a round trip or a timeout"
    );
    let trace = read(&out.join("trace.csv"));
    assert_eq!(trace.lines().count(), 301);
    assert_ne!(
        trace, reference_trace,
        "a lossy run follows another trajectory"
    );
}

#[test]
fn loss_with_hold_counts_what_the_proxy_dropped() {
    let tmp = TempDir::new("udp-loss");
    let (trace, _) = reference(&tmp, 300);
    lossy_run(&tmp, "0.01", &trace);
    lossy_run(&tmp, "0.1", &trace);
}

#[test]
fn late_replies_are_counted_and_never_used() {
    let tmp = TempDir::new("udp-late");
    let p = plant(tmp.path(), &[]);
    // Every reply after the setup comes 20 ms late; the executive waits 5 ms.
    let nf = netfault(
        &p.addr,
        &["--direction", "down", "--delay-us", "20000", "--spare", "2"],
    );
    let io_cfg = "[io]\ntimeout_us = 5000\nmax_consecutive_timeouts = 1000\n";
    let f = run_file(
        tmp.path(),
        "late.toml",
        &format!("udp://{}", nf.addr),
        50,
        io_cfg,
    );
    let out = tmp.join("late");
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let rep = report(&out);
    let io = io_of(&rep);
    assert_eq!(n(io, "received"), 1, "only the initial measurement: {io}");
    assert_eq!(n(io, "timeouts"), 50, "{io}");
    // The replies of the last few steps are still on their way when the run ends.
    let late = n(io, "late");
    assert!((40..=50).contains(&late), "{io}");
    // Held: every row measures what the initial measurement did.
    let trace = read(&out.join("trace.csv"));
    let header: Vec<&str> = trace.lines().next().unwrap().split(',').collect();
    let ys: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].starts_with("y."))
        .collect();
    let rows: Vec<Vec<&str>> = trace
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 50);
    for row in &rows {
        for &i in &ys {
            assert_eq!(row[i], rows[0][i], "{}", header[i]);
        }
    }
}

#[test]
fn duplicates_never_reach_the_observer_and_reordered_replies_are_dropped() {
    let tmp = TempDir::new("udp-dup");
    let (trace, _) = reference(&tmp, 200);
    let p = plant(tmp.path(), &[]);
    let nf = netfault(&p.addr, &["--duplicate", "0.3", "--seed", "11"]);
    let f = run_file(
        tmp.path(),
        "dup.toml",
        &format!("udp://{}", nf.addr),
        200,
        IO,
    );
    let out = tmp.join("dup");
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let (counts, _) = nf.stop();
    let (_, plant_err) = p.stop();
    let rep = report(&out);
    let io = io_of(&rep);
    // Nothing lost, every copy dropped: the same trace as in this process.
    assert_same(&read(&out.join("trace.csv")), &trace, "trace.csv");
    assert_eq!(n(io, "timeouts"), 0, "{io}");
    // A duplicated request is answered again from the plant's cache, without a second
    // step: one more copy of the reply. The last copies may arrive after the run.
    let copies =
        proxy_count(&counts, "up", "duplicated") + proxy_count(&counts, "down", "duplicated");
    let dup = n(io, "duplicate");
    assert!(
        dup > 0 && dup <= copies && dup + 3 >= copies,
        "{io} {counts}"
    );
    assert!(plant_err.contains("steps 201 "), "{plant_err}");

    // Reordering of the replies: a held-back reply arrives after the next one.
    let tmp2 = TempDir::new("udp-reorder");
    let p = plant(tmp2.path(), &[]);
    let nf = netfault(
        &p.addr,
        &[
            "--reorder",
            "0.1",
            "--direction",
            "down",
            "--seed",
            "3",
            "--spare",
            "2",
        ],
    );
    let io_cfg = "[io]\ntimeout_us = 20000\nmax_consecutive_timeouts = 100\n";
    let f = run_file(
        tmp2.path(),
        "re.toml",
        &format!("udp://{}", nf.addr),
        200,
        io_cfg,
    );
    let out = tmp2.join("re");
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let (counts, _) = nf.stop();
    let rep = report(&out);
    let io = io_of(&rep);
    let held = proxy_count(&counts, "down", "reordered");
    assert!(held > 0, "{counts}");
    // Each held reply costs its step a timeout and arrives after the next reply (the proxy
    // still holds the last one when the run ends).
    let after = n(io, "reordered") + n(io, "late");
    assert!(after == held || after + 1 == held, "{io} {counts}");
    assert!(n(io, "reordered") > 0, "{io}");
    assert_eq!(n(io, "timeouts"), held, "{io} {counts}");
    let steps: Vec<u64> = read(&out.join("trace.csv"))
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps, (0..200).collect::<Vec<u64>>());
}

#[test]
fn corrupt_and_stray_datagrams_are_dropped_and_counted() {
    let tmp = TempDir::new("udp-corrupt");
    let (trace, _) = reference(&tmp, 300);
    let p = plant(tmp.path(), &[]);
    let nf = netfault(
        &p.addr,
        &[
            "--corrupt",
            "0.1",
            "--direction",
            "down",
            "--seed",
            "9",
            "--spare",
            "2",
        ],
    );
    let f = run_file(tmp.path(), "c.toml", &format!("udp://{}", nf.addr), 300, IO);
    let out = tmp.join("c");
    let r = run(&f, &out);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let (counts, _) = nf.stop();
    let rep = report(&out);
    let io = io_of(&rep);
    let corrupted = proxy_count(&counts, "down", "corrupted");
    assert!(corrupted > 0, "{counts}");
    assert_eq!(n(io, "corrupt"), corrupted, "{io} {counts}");
    assert_eq!(n(io, "timeouts"), corrupted + n(io, "late"), "{io}");

    // A third socket sends garbage and a well-formed reply to the executive's socket, while
    // the run is on: all dropped as wrong-source, and the trace is the in-process one.
    let mut p = plant(tmp.path(), &[]);
    let f = run_file(
        tmp.path(),
        "stray.toml",
        &format!("udp://{}", p.addr),
        300,
        "[io]\ntimeout_us = 50000\n",
    );
    let f2 = f.clone();
    let out = tmp.join("stray");
    let out2 = out.clone();
    let runner = std::thread::spawn(move || {
        // A 2 ms period: long enough for the stray datagrams to arrive during the run.
        let mut c = rt_runner_command();
        c.args(["run", f2.to_str().unwrap(), "--out", out2.to_str().unwrap()])
            .args(["--period-us", "2000"]);
        c.output().expect("run")
    });
    let hello = p.line();
    let exec_addr = hello
        .split_whitespace()
        .find(|w| w.starts_with("127.0.0.1:"))
        .unwrap_or_else(|| panic!("{hello}"))
        .trim_end_matches(':')
        .to_string();
    let third = UdpSocket::bind("127.0.0.1:0").unwrap();
    for i in 0..20u8 {
        let d = vec![i; 10 + 7 * i as usize];
        third.send_to(&d, &exec_addr).unwrap();
    }
    let o = runner.join().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rep = report(&out);
    let io = io_of(&rep);
    assert_eq!(n(io, "wrong_source"), 20, "{io}");
    assert_eq!((n(io, "timeouts"), n(io, "received")), (0, 301), "{io}");
    assert_same(&read(&out.join("trace.csv")), &trace, "trace.csv");
}

#[test]
fn a_killed_plant_stops_the_run_with_io_after_the_timeouts() {
    let tmp = TempDir::new("udp-kill");
    let mut p = plant(tmp.path(), &[]);
    let io_cfg = "[io]\ntimeout_us = 5000\non_timeout = \"hold\"\nmax_consecutive_timeouts = 5\n";
    let f = run_file(
        tmp.path(),
        "k.toml",
        &format!("udp://{}", p.addr),
        5000,
        io_cfg,
    );
    let out = tmp.join("k");
    let out2 = out.clone();
    let runner = std::thread::spawn(move || {
        let mut c = rt_runner_command();
        c.args(["run", f.to_str().unwrap(), "--out", out2.to_str().unwrap()])
            .args(["--period-us", "2000"]);
        c.output().expect("run")
    });
    assert!(p.line().contains("set up"));
    std::thread::sleep(Duration::from_millis(300));
    p.child.kill().unwrap();
    let t = Instant::now();
    let o = runner.join().unwrap();
    assert!(t.elapsed() < Duration::from_secs(20));
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rep = report(&out);
    assert_eq!(rep["stop_reason"], "io", "{rep}");
    let detail = rep["stop_detail"].as_str().unwrap();
    assert!(detail.contains("5 step request(s) in a row"), "{detail}");
    let cycles = rep["cycles"].as_u64().unwrap();
    assert!(cycles > 10 && cycles < 5000, "{cycles}");
    // Every completed step is on disk: the failing one is not a step.
    let rows = read(&out.join("trace.csv")).lines().count() as u64 - 1;
    assert_eq!(rows, cycles);
    assert!(n(io_of(&rep), "timeouts") >= 5);
}

#[test]
fn a_plant_with_other_counts_is_refused_at_setup_naming_both() {
    let tmp = TempDir::new("udp-counts");
    let p = plant(tmp.path(), &["--ny", "4"]);
    let target = format!("udp://{}", p.addr);
    let f = run_file(tmp.path(), "n.toml", &target, 10, IO);
    let r = run(&f, &tmp.join("n"));
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    let line = r.stderr.trim_end().lines().last().unwrap().to_string();
    assert!(
        line.contains("outputs count mismatch: optimizer")
            && line.contains("reports 3, simulation ")
            && line.contains(&format!("{target} reports 4")),
        "{line}"
    );
}

#[test]
fn a_plant_of_another_protocol_version_or_none_is_named_at_setup() {
    let tmp = TempDir::new("udp-version");
    // A fake plant that answers every hello with a version-2 header.
    let fake = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = fake.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut b = [0u8; 2048];
        while let Ok((len, from)) = fake.recv_from(&mut b) {
            let mut d = b[..len].to_vec();
            d[4] = 2;
            d[6] = 2;
            let body = d.len() - 4;
            let c = embocon_crc(&d[..body]);
            d[body..].copy_from_slice(&c.to_le_bytes());
            let _ = fake.send_to(&d, from);
        }
    });
    let f = run_file(tmp.path(), "v.toml", &format!("udp://{addr}"), 10, IO);
    let r = run(&f, &tmp.join("v"));
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("protocol version mismatch: the executive speaks 1, the plant 2"),
        "{}",
        r.stderr
    );
    // Nobody there: the hello times out, named.
    let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
    let f = run_file(
        tmp.path(),
        "s.toml",
        &format!("udp://{}", silent.local_addr().unwrap()),
        10,
        "[io]\nsetup_timeout_ms = 300\n",
    );
    let r = run(&f, &tmp.join("s"));
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("no hello reply within 300 ms"),
        "{}",
        r.stderr
    );
    // A bad [io] key: one line, the file, the line and the key.
    let f = run_file(
        tmp.path(),
        "b.toml",
        "udp://127.0.0.1:9",
        10,
        "[io]\ntimeout_us = 0\n",
    );
    let r = run(&f, &tmp.join("b"));
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("io.timeout_us: must be at least 1, got 0"),
        "{}",
        r.stderr
    );
}

/// CRC-32 as the protocol has it, written out here so that the test does not trust the
/// crate it checks.
fn embocon_crc(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

#[test]
fn doctor_measures_the_route_to_a_peer_with_probes() {
    let tmp = TempDir::new("udp-doctor");
    let p = plant(tmp.path(), &[]);
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/doctor/stock-vm");
    let doctor = |peer: &str, probes: &str| {
        common::output_of(
            rt_runner_command(),
            &[
                "doctor",
                "--root",
                fixture.to_str().unwrap(),
                "--sample-ms",
                "0",
                "--peer",
                peer,
                "--probes",
                probes,
            ],
        )
    };
    let r = doctor(&p.addr, "200");
    let line = r
        .stdout
        .lines()
        .find(|l| l.contains("io peer"))
        .unwrap_or_else(|| panic!("no io peer line: {}", r.stdout))
        .to_string();
    assert!(
        line.contains(&format!("{}: ", p.addr))
            && line.contains(" of 200 probes answered, round trip min "),
        "{line}"
    );
    // The probes touch no run: the plant set nothing up.
    let (_, err) = p.stop();
    assert!(!err.contains("set up"), "{err}");
    // Nobody there.
    let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap().to_string();
    let r = doctor(&addr, "3");
    assert_eq!(r.code, Some(1));
    assert!(
        r.stdout.contains(&format!(
            "fail  io peer                {addr}: none of 3 probes answered"
        )),
        "{}",
        r.stdout
    );
}

#[test]
fn an_fmu_served_over_udp_gives_the_in_process_fmu_trace() {
    let tmp = TempDir::new("udp-fmu");
    let fmu = Path::new(env!("EMB_TEST_FMUS")).join("di2.fmu");
    let adapter = artifact("libembocon_fmu.so");
    let di = common::di();
    let file = |name: &str, sim: &str, env: &str| {
        write_file(
            tmp.path(),
            name,
            &format!(
                "[env]\n{env}\n[plugins]\nmodel = {}\noptimizer = {}\nobserver = {}\nsimulation = {sim}\n\
                 [cycle]\nperiod_us = 0\nsample_time_s = 0.01\nsteps = 100\n{}{IO}[output]\nplots = false\n",
                toml_str(&di[0]),
                toml_str(&di[1]),
                toml_str(&di[2]),
                common::UNPRIVILEGED
            ),
        )
    };
    let local = file(
        "local.toml",
        &toml_str(&adapter),
        &format!("EMBOCON_FMU_SIM = {}", toml_str(&fmu)),
    );
    let r = run(&local, &tmp.join("local"));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let mut p = Server::start(
        &[
            "plant",
            "serve",
            fmu.to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
            "--adapter",
            adapter.to_str().unwrap(),
        ],
        &[],
    );
    let remote = file("udp.toml", &format!("'udp://{}'", p.addr), "");
    let r = run(&remote, &tmp.join("udp"));
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    // The FMU adapter logs to stderr too: the plant's own line.
    let set_up = (0..20)
        .map(|_| p.line())
        .find(|l| l.contains("set up with"))
        .expect("the set-up line");
    assert!(set_up.contains("di2.fmu through "), "{set_up}");
    assert_eq!(
        read(&tmp.join("udp").join("trace.csv")).lines().count(),
        101
    );
    assert_same(
        &read(&tmp.join("udp").join("trace.csv")),
        &read(&tmp.join("local").join("trace.csv")),
        "trace.csv",
    );
}

/// A plant written in C against `include/embocon_udp.h` (its structs and its CRC) builds a
/// step reply; the Rust protocol crate reads the same values from it.
#[test]
fn the_c_header_and_the_rust_crate_agree_on_the_layout() {
    use embocon_udp as wire;
    let tmp = TempDir::new("udp-header");
    let src = write_file(
        tmp.path(),
        "plant.c",
        r#"#include <stdio.h>
#include <string.h>
#include "embocon_udp.h"
int main(void) {
    unsigned char d[EMBU_STEP_REPLY_LEN(2, 1, 0, 0)];
    embu_header h = { EMBU_MAGIC, EMBU_VERSION, EMBU_STEP_REPLY, 42, 7, 8, 123456789 };
    embu_step_reply r = { 1000, 1250, 0, 0, 2, 1, 0, 0 };
    double v[3] = { 1.5, -2.25, 3.0 };
    memcpy(d, &h, sizeof h);
    memcpy(d + EMBU_HEADER_LEN, &r, sizeof r);
    memcpy(d + 80, v, sizeof v);
    uint32_t c = embu_crc32(d, sizeof d - EMBU_CRC_LEN);
    memcpy(d + sizeof d - EMBU_CRC_LEN, &c, 4);
    fwrite(d, 1, sizeof d, stdout);
    return sizeof(embu_header) == 40 && sizeof(embu_step_reply) == 40 ? 0 : 1;
}
"#,
    );
    let include = Path::new(env!("CARGO_MANIFEST_DIR")).join("../include");
    let exe = tmp.join("plant");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let built = std::process::Command::new(cc)
        .args(["-std=c99", "-Wall", "-Werror", "-pedantic", "-I"])
        .arg(&include)
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .expect("run the C compiler");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let out = std::process::Command::new(&exe)
        .output()
        .expect("run the C plant");
    assert!(out.status.success(), "the C structs are not 40 bytes");
    let d = out.stdout;
    assert_eq!(d.len(), wire::step_reply_len(2, 1, 0, 0));
    let h = wire::decode(&d).expect("a valid datagram");
    assert_eq!(
        (h.kind, h.run_id, h.step, h.seq, h.send_ns),
        (wire::Kind::StepReply, 42, 7, 8, 123_456_789)
    );
    let r = wire::StepReply::parse(&d, 2, 1, 6).expect("a step reply of ny 2, np 1");
    assert_eq!(r.head.plant_ns(), 250);
    let (mut y, mut p) = ([0.0; 2], [0.0; 1]);
    r.y_into(&mut y);
    r.p_into(&mut p);
    assert_eq!((y, p), ([1.5, -2.25], [3.0]));
}
