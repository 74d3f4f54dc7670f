//! `rt-runner plant serve LIBRARY|FMU|SETTINGS --listen ADDR:PORT`: a SimulationApplication
//! library, or an FMU through `libembocon_fmu.so`, served over UDP to one executive at a
//! time ([`embocon_udp`] is the protocol).
//!
//! A hello with a new run id sets the plant up again: the old instance is freed, a new one
//! created and initialized. Every step request whose sequence number is new runs
//! `makeSimStep` once; a repeated one is answered from the last reply without a second step,
//! an older one is dropped. The counts of each run go to the plant's log.

use std::fmt::Write as _;
use std::io::Write as _;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use embocon_udp as wire;
use rt_core::guard::{self, Guarded};
use rt_core::os;
use rt_core::plugin::{Role, Simulation, SimulationApi};
use rt_core::supervisor::args;

use crate::cli::exit::{Exit, ExitCode};

/// The arguments of `rt-runner plant`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: PlantCommand,
}

#[derive(Debug, clap::Subcommand)]
enum PlantCommand {
    /// Serve a plant over UDP to one executive at a time.
    Serve(ServeArgs),
    /// The loopback floor: a plain UDP ping-pong of a step's datagram sizes between two
    /// pinned threads of this process, on 127.0.0.1.
    Pingpong(PingpongArgs),
}

/// The arguments of `rt-runner plant pingpong`.
#[derive(Debug, Clone, clap::Args)]
pub struct PingpongArgs {
    /// Round trips to time (after 100 not timed).
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
    pub count: u64,
    /// Bytes of each request (a step request with nu controls: 52 + 8 nu).
    #[arg(long, default_value_t = 68)]
    pub request_bytes: usize,
    /// Bytes of each reply (84 + 8 (ny + np + nx + np) with the true values).
    #[arg(long, default_value_t = 284)]
    pub reply_bytes: usize,
    /// The two CPUs, `A,B`: the pinging thread's and the echoing thread's.
    #[arg(long, default_value = "1,0")]
    pub cpus: String,
    /// Run both threads under SCHED_FIFO at this priority.
    #[arg(long)]
    pub priority: Option<i32>,
}

/// The arguments of `rt-runner plant serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// A SimulationApplication library (`.so`), an FMU (`.fmu`), or the FMU adapter's
    /// settings file (`.toml`).
    pub plant: PathBuf,
    /// The address to listen on, `ADDR:PORT` (port 0: any free port, printed at start).
    #[arg(long)]
    pub listen: String,
    /// Pin the serving thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Run under SCHED_FIFO at this priority (1..99).
    #[arg(long)]
    pub priority: Option<i32>,
    /// The plant's log: one line per run set up and per run ended, with its counts
    /// (default: stderr only).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The FMU adapter library for an FMU or a settings file (default: `libembocon_fmu.so`
    /// beside this binary).
    #[arg(long)]
    pub adapter: Option<PathBuf>,
    /// Fixed input count: a hello with another count is answered with this one, and the
    /// executive refuses (default: take the executive's).
    #[arg(long)]
    pub nu: Option<u32>,
    /// Fixed output count, as `--nu`.
    #[arg(long)]
    pub ny: Option<u32>,
    /// Exit after this many runs have ended (a new hello ends the run before it).
    #[arg(long)]
    pub runs: Option<u64>,
}

/// `rt-runner plant ...`.
pub fn main(a: &Args) -> Result<String, Exit> {
    match &a.command {
        PlantCommand::Serve(s) => serve(s),
        PlantCommand::Pingpong(p) => pingpong(p),
    }
}

/// Blocks SIGINT and SIGTERM on this thread (and the threads it starts) and raises the
/// returned flag when one of them arrives.
pub(crate) fn stop_on_signals() -> Arc<AtomicBool> {
    use nix::sys::signal::Signal;
    let stop = Arc::new(AtomicBool::new(false));
    let signals = [Signal::SIGINT, Signal::SIGTERM];
    if os::block_signals(&signals).is_ok() {
        let flag = stop.clone();
        std::thread::spawn(move || loop {
            if os::wait_for_signal(&signals, Duration::from_millis(200)).is_some() {
                flag.store(true, Ordering::Relaxed);
                return;
            }
        });
    }
    stop
}

/// What the plant counted in one run.
#[derive(Debug, Default, Clone, Copy)]
struct PlantCounts {
    steps: u64,
    repeated: u64,
    stale: u64,
    wrong_run_id: u64,
    wrong_source: u64,
    wrong_size: u64,
    wrong_version: u64,
    corrupt: u64,
    malformed: u64,
}

impl PlantCounts {
    fn line(&self) -> String {
        let c = self;
        format!(
            "steps {} repeated {} stale {} wrong_run_id {} wrong_source {} wrong_size {} wrong_version {} corrupt {} malformed {}",
            c.steps, c.repeated, c.stale, c.wrong_run_id, c.wrong_source, c.wrong_size,
            c.wrong_version, c.corrupt, c.malformed
        )
    }
}

/// One executive's run.
struct Session {
    peer: SocketAddr,
    run_id: u64,
    sim: Simulation,
    u: Guarded,
    y: Guarded,
    p: Guarded,
    x_true: Guarded,
    p_true: Guarded,
    want_true: bool,
    last_seq: u64,
    last_reply: Vec<u8>,
    last_seen: Instant,
    counts: PlantCounts,
}

struct Server {
    api: Arc<SimulationApi>,
    label: String,
    args: ServeArgs,
    log: Option<std::fs::File>,
    session: Option<Session>,
    /// Datagrams outside any run (before the first hello).
    idle: PlantCounts,
    runs_ended: u64,
}

impl Server {
    fn log(&mut self, line: &str) {
        crate::cli::console::err_line(&format!("rt-runner plant: {line}"));
        if let Some(f) = self.log.as_mut() {
            let _ = writeln!(f, "{line}");
            let _ = f.flush();
        }
    }

    fn end_session(&mut self, why: &str) {
        if let Some(s) = self.session.take() {
            let line = format!(
                "run {:016x} from {} ended ({why}): {}",
                s.run_id,
                s.peer,
                s.counts.line()
            );
            self.log(&line);
            self.runs_ended += 1;
        }
    }

    fn counts_for(&mut self, from: SocketAddr) -> &mut PlantCounts {
        match self.session.as_mut() {
            Some(s) if s.peer == from => &mut s.counts,
            Some(s) => {
                s.counts.wrong_source += 1;
                &mut self.idle
            }
            None => &mut self.idle,
        }
    }

    fn hello(&mut self, sock: &UdpSocket, d: &[u8], h: &wire::Header, from: SocketAddr) {
        let Ok(hello) = wire::Hello::parse(d) else {
            self.counts_for(from).wrong_size += 1;
            return;
        };
        let mut reply = wire::HelloReply {
            status: wire::HelloStatus::Ok,
            counts: hello.counts,
            flags: 0,
            names: Vec::new(),
        };
        if let Some(s) = &self.session {
            if s.run_id == h.run_id && s.peer == from {
                // A resent hello of the current run: answer again, change nothing.
                let counts = wire::Counts {
                    nu: s.u.len() as u32,
                    ny: s.y.len() as u32,
                    nx: s.x_true.len() as u32,
                    np: s.p.len() as u32,
                };
                reply.counts = counts;
                reply.flags = self.true_flags();
                send_hello_reply(sock, &reply, h, from);
                return;
            }
            if s.peer != from && s.last_seen.elapsed() < Duration::from_secs(1) {
                reply.status = wire::HelloStatus::Busy;
                send_hello_reply(sock, &reply, h, from);
                return;
            }
        }
        self.end_session("a new run");
        let nu = self.args.nu.unwrap_or(hello.counts.nu);
        let ny = self.args.ny.unwrap_or(hello.counts.ny);
        let mut sim = Simulation::create(&self.api);
        sim.init();
        let (nx, np) = (sim.state_count(), sim.parameter_count());
        reply.counts = wire::Counts {
            nu,
            ny,
            nx: nx as u32,
            np: np as u32,
        };
        reply.flags = self.true_flags();
        send_hello_reply(sock, &reply, h, from);
        let line = format!(
            "run {:016x} from {from}: {} set up with nu {nu} ny {ny} nx {nx} np {np} (the executive has nu {} ny {} nx {} np {})",
            h.run_id, self.label, hello.counts.nu, hello.counts.ny, hello.counts.nx, hello.counts.np
        );
        self.log(&line);
        let np_true = if reply.flags & wire::HAS_TRUE_PARAMETERS != 0 {
            np
        } else {
            0
        };
        let nx_true = if reply.flags & wire::HAS_TRUE_STATES != 0 {
            nx
        } else {
            0
        };
        self.session = Some(Session {
            peer: from,
            run_id: h.run_id,
            sim,
            u: Guarded::zeros(nu as usize),
            y: Guarded::zeros(ny as usize),
            p: Guarded::zeros(np),
            x_true: Guarded::zeros(nx),
            p_true: Guarded::zeros(np),
            want_true: hello.want_true_values,
            last_seq: 0,
            last_reply: vec![0; wire::step_reply_len(ny as usize, np, nx_true, np_true)],
            last_seen: Instant::now(),
            counts: PlantCounts::default(),
        });
    }

    fn true_flags(&self) -> u32 {
        let missing = self.api.missing();
        let mut f = 0;
        if !missing.contains(&"getTrueStates") {
            f |= wire::HAS_TRUE_STATES;
        }
        if !missing.contains(&"getTrueParameters") {
            f |= wire::HAS_TRUE_PARAMETERS;
        }
        f
    }

    fn step(
        &mut self,
        sock: &UdpSocket,
        d: &[u8],
        h: &wire::Header,
        from: SocketAddr,
        got_ns: u64,
    ) {
        let Some(s) = self.session.as_mut().filter(|s| s.peer == from) else {
            self.counts_for(from).wrong_source += 1;
            return;
        };
        if h.run_id != s.run_id {
            s.counts.wrong_run_id += 1;
            return;
        }
        s.last_seen = Instant::now();
        if h.seq == s.last_seq && h.seq > 0 {
            s.counts.repeated += 1;
            let _ = sock.send_to(&s.last_reply, from);
            return;
        }
        if h.seq < s.last_seq {
            s.counts.stale += 1;
            return;
        }
        if wire::decode_step(d, &mut s.u).is_err() {
            s.counts.wrong_size += 1;
            return;
        }
        let code = s.sim.step(&s.u, &mut s.y, &mut s.p);
        let mut code = code;
        for (arg, v) in [(args::SIM_Y, &s.y), (args::SIM_P, &s.p)] {
            if let Err(e) = guard::check(arg, v) {
                crate::cli::console::err_line(&format!("rt-runner plant: makeSimStep {e}"));
                code = -1;
            }
        }
        let mut xt = None;
        let mut pt = None;
        if s.want_true {
            if s.sim.true_states(&mut s.x_true) == Ok(0) {
                xt = Some(&s.x_true[..]);
            }
            if s.sim.true_parameters(&mut s.p_true) == Ok(0) {
                pt = Some(&s.p_true[..]);
            }
        }
        let len = wire::step_reply_len(
            s.y.len(),
            s.p.len(),
            xt.map_or(0, <[f64]>::len),
            pt.map_or(0, <[f64]>::len),
        );
        s.last_reply.resize(len, 0);
        let head = wire::StepReplyHead {
            plant_recv_ns: got_ns,
            plant_send_ns: os::monotonic_ns(),
            status: code,
            flags: 0,
        };
        let v = wire::ReplyVectors {
            y: &s.y,
            p: &s.p,
            x_true: xt,
            p_true: pt,
        };
        let n = wire::encode_step_reply(&mut s.last_reply, h, &head, &v);
        let _ = sock.send_to(&s.last_reply[..n], from);
        s.last_seq = h.seq;
        s.counts.steps += 1;
    }
}

fn send_hello_reply(sock: &UdpSocket, reply: &wire::HelloReply, h: &wire::Header, to: SocketAddr) {
    let mut buf = vec![0; reply.len()];
    let n = reply.encode(&mut buf, h);
    let _ = sock.send_to(&buf[..n], to);
}

/// The library to load and a label for the log: an `.so` as it is, an FMU or a settings
/// file through the FMU adapter (whose `EMBOCON_FMU_SIM` is set to it).
fn plant_library(a: &ServeArgs) -> Result<(PathBuf, String), Exit> {
    let p = &a.plant;
    let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    if ext != "fmu" && ext != "toml" {
        return Ok((p.clone(), p.display().to_string()));
    }
    if !p.exists() {
        return Err(Exit::new(
            ExitCode::Config,
            format!("plant serve: {}: no such file", p.display()),
        ));
    }
    let adapter = match &a.adapter {
        Some(x) => x.clone(),
        None => std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(|d| d.join("libembocon_fmu.so")))
            .unwrap_or_else(|| PathBuf::from("libembocon_fmu.so")),
    };
    let abs = std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
    std::env::set_var("EMBOCON_FMU_SIM", &abs);
    Ok((
        adapter,
        format!("{} through {}", p.display(), adapter_name(&a.adapter)),
    ))
}

fn adapter_name(a: &Option<PathBuf>) -> String {
    a.as_deref()
        .map(Path::display)
        .map(|d| d.to_string())
        .unwrap_or_else(|| "libembocon_fmu.so".into())
}

/// `rt-runner plant serve`.
fn serve(a: &ServeArgs) -> Result<String, Exit> {
    let stop = stop_on_signals();
    let (lib, label) = plant_library(a)?;
    let api = SimulationApi::load(Role::Simulation, &lib)
        .map_err(|e| Exit::new(ExitCode::Config, format!("plant serve: {e}")))?;
    let sock = UdpSocket::bind(&a.listen).map_err(|e| {
        Exit::new(
            ExitCode::Config,
            format!("plant serve: --listen {}: {e}", a.listen),
        )
    })?;
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .map_err(|e| Exit::new(ExitCode::Failed, format!("plant serve: {e}")))?;
    let log = match &a.log {
        Some(p) => Some(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(p)
                .map_err(|e| {
                    Exit::new(
                        ExitCode::Config,
                        format!("plant serve: --log {}: {e}", p.display()),
                    )
                })?,
        ),
        None => None,
    };
    let mut warnings = String::new();
    if let Some(cpu) = a.cpu {
        if let Err(e) = os::pin_current_thread(cpu) {
            let _ = write!(warnings, "cannot pin to CPU {cpu}: {e}; ");
        }
    }
    if let Some(prio) = a.priority {
        if let Err(e) = os::set_current_thread_policy(os::Policy::Fifo, prio) {
            let _ = write!(warnings, "cannot take SCHED_FIFO {prio}: {e}; ");
        }
        if let Err(e) = os::lock_memory() {
            let _ = write!(warnings, "cannot lock memory: {e}; ");
        }
    }
    let local = sock
        .local_addr()
        .map_err(|e| Exit::new(ExitCode::Failed, format!("plant serve: {e}")))?;
    let mut srv = Server {
        api,
        label: label.clone(),
        args: a.clone(),
        log,
        session: None,
        idle: PlantCounts::default(),
        runs_ended: 0,
    };
    if !warnings.is_empty() {
        srv.log(&format!("warning: {}", warnings.trim_end_matches("; ")));
    }
    srv.log(&format!("serving {label} on {local}"));
    let mut buf = vec![0u8; wire::MAX_DATAGRAM + 1];
    while !stop.load(Ordering::Relaxed) && a.runs.is_none_or(|n| srv.runs_ended < n) {
        let (len, from) = match sock.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(_) => continue,
        };
        let got = os::monotonic_ns();
        let d = &buf[..len];
        match wire::decode(d) {
            Ok(h) if h.kind == wire::Kind::Hello => srv.hello(&sock, d, &h, from),
            Ok(h) if h.kind == wire::Kind::Step => srv.step(&sock, d, &h, from, got),
            Ok(h) if h.kind == wire::Kind::Probe => {
                let mut b = [0u8; wire::PROBE_LEN];
                let n = wire::encode_header_only(&mut b, &h.reply(wire::Kind::ProbeReply));
                let _ = sock.send_to(&b[..n], from);
            }
            Ok(_) => srv.counts_for(from).malformed += 1,
            Err(wire::DecodeError::WrongVersion(v)) => {
                srv.counts_for(from).wrong_version += 1;
                // Answer a hello of another version in ours, so that its sender can name both.
                if d.len() >= wire::HEADER_LEN && d[6] == wire::Kind::Hello as u8 {
                    let run_id = u64::from_le_bytes(d[8..16].try_into().expect("8 bytes"));
                    let h = wire::Header::new(wire::Kind::Hello, run_id, 0, 0, 0);
                    let reply = wire::HelloReply {
                        status: wire::HelloStatus::CreateFailed,
                        counts: wire::Counts::default(),
                        flags: 0,
                        names: Vec::new(),
                    };
                    send_hello_reply(&sock, &reply, &h, from);
                    let _ = v;
                }
            }
            Err(wire::DecodeError::BadChecksum) => srv.counts_for(from).corrupt += 1,
            Err(wire::DecodeError::WrongSize { .. }) => srv.counts_for(from).wrong_size += 1,
            Err(_) => srv.counts_for(from).malformed += 1,
        }
    }
    let why = if stop.load(Ordering::Relaxed) {
        "signal"
    } else {
        "done"
    };
    srv.end_session(why);
    let idle = srv.idle;
    if idle.line() != PlantCounts::default().line() {
        srv.log(&format!("outside any run: {}", idle.line()));
    }
    Ok(String::new())
}

/// `rt-runner plant pingpong`: min, p50, p99 and max of the round trips, in µs.
fn pingpong(a: &PingpongArgs) -> Result<String, Exit> {
    let cpus: Vec<usize> = a
        .cpus
        .split(',')
        .map(|c| c.trim().parse())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            Exit::new(
                ExitCode::Usage,
                format!("plant pingpong: --cpus: not A,B: {}", a.cpus),
            )
        })?;
    let [ping_cpu, echo_cpu] = cpus[..] else {
        return Err(Exit::new(
            ExitCode::Usage,
            format!("plant pingpong: --cpus: not A,B: {}", a.cpus),
        ));
    };
    let fail = |e: std::io::Error| Exit::new(ExitCode::Failed, format!("plant pingpong: {e}"));
    let echo = UdpSocket::bind("127.0.0.1:0").map_err(fail)?;
    let ping = UdpSocket::bind("127.0.0.1:0").map_err(fail)?;
    let echo_addr = echo.local_addr().map_err(fail)?;
    let ping_addr = ping.local_addr().map_err(fail)?;
    let total = a.count + 100;
    let (reply_bytes, prio) = (a.reply_bytes, a.priority);
    let take_rt = move |cpu: usize| {
        let _ = os::pin_current_thread(cpu);
        if let Some(p) = prio {
            let _ = os::set_current_thread_policy(os::Policy::Fifo, p);
        }
    };
    let echo_thread = std::thread::spawn(move || {
        take_rt(echo_cpu);
        let mut buf = vec![0u8; 65_536];
        let reply = vec![0u8; reply_bytes];
        for _ in 0..total {
            if echo.recv_from(&mut buf).is_err() {
                return;
            }
            let _ = echo.send_to(&reply, ping_addr);
        }
    });
    take_rt(ping_cpu);
    let request = vec![0u8; a.request_bytes];
    let mut buf = vec![0u8; 65_536];
    let mut rtt = Vec::with_capacity(a.count as usize);
    ping.set_read_timeout(Some(Duration::from_secs(1)))
        .map_err(fail)?;
    for i in 0..total {
        let t = os::monotonic_ns();
        ping.send_to(&request, echo_addr).map_err(fail)?;
        ping.recv_from(&mut buf).map_err(fail)?;
        if i >= 100 {
            rtt.push(os::monotonic_ns() - t);
        }
    }
    let _ = echo_thread.join();
    rtt.sort_unstable();
    let q = |f: f64| rtt[((f * rtt.len() as f64) as usize).min(rtt.len() - 1)] as f64 / 1000.0;
    Ok(format!(
        "pingpong {} round trips of {} and {} bytes on 127.0.0.1 (CPUs {ping_cpu},{echo_cpu}): min {:.1} p50 {:.1} p99 {:.1} max {:.1} us\n",
        rtt.len(),
        a.request_bytes,
        a.reply_bytes,
        q(0.0),
        q(0.5),
        q(0.99),
        rtt[rtt.len() - 1] as f64 / 1000.0
    ))
}
