//! `rt-runner netfault`: a seeded, deterministic UDP fault proxy between an executive and a
//! plant, for tests and for trying a link's faults by hand (this project's stand-in for
//! netem). Each client address gets its own upstream socket, so replies go back to the client
//! that sent the request. Each direction draws its faults from its own generator, seeded from
//! `--seed`, one draw sequence per datagram in arrival order: the same traffic meets the same
//! faults. At SIGINT or SIGTERM it prints its counts and exits 0.

use std::collections::hash_map::Entry;
use std::collections::{BinaryHeap, HashMap};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::cli::exit::{Exit, ExitCode};

/// The arguments of `rt-runner netfault`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Where clients send to, `ADDR:PORT` (port 0: any free port, printed at start).
    #[arg(long)]
    pub listen: String,
    /// The server the datagrams go on to, `ADDR:PORT`.
    #[arg(long)]
    pub to: String,
    /// Probability that a datagram is dropped.
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Fixed delay of every datagram, in µs.
    #[arg(long, default_value_t = 0)]
    pub delay_us: u64,
    /// Extra delay, uniform in 0..=jitter, in µs (datagrams may overtake each other).
    #[arg(long, default_value_t = 0)]
    pub jitter_us: u64,
    /// Probability that a datagram is sent twice.
    #[arg(long, default_value_t = 0.0)]
    pub duplicate: f64,
    /// Probability that a datagram is held back and sent after the next one of its direction.
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// Probability that one byte of a datagram is flipped.
    #[arg(long, default_value_t = 0.0)]
    pub corrupt: f64,
    /// The generators' seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Datagrams of each direction and client let through untouched first (a setup
    /// exchange, for example).
    #[arg(long, default_value_t = 0)]
    pub spare: u64,
    /// Which directions get faults: `both`, `up` (client to server) or `down`.
    #[arg(long, default_value = "both")]
    pub direction: String,
}

/// What one direction did.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    received: u64,
    forwarded: u64,
    dropped: u64,
    delayed: u64,
    duplicated: u64,
    reordered: u64,
    corrupted: u64,
}

impl Counts {
    fn line(&self, name: &str) -> String {
        format!(
            "netfault: {name}: received {} forwarded {} dropped {} delayed {} duplicated {} reordered {} corrupted {}",
            self.received, self.forwarded, self.dropped, self.delayed, self.duplicated,
            self.reordered, self.corrupted
        )
    }
}

/// splitmix64: small, seedable, the same on every machine.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One direction's fault settings and state.
struct Faults {
    rng: Rng,
    a: Args,
    active: bool,
    seen: u64,
    held: Option<Vec<u8>>,
    counts: Arc<Mutex<Counts>>,
}

/// A datagram due at a time, for the delay line.
struct Due {
    at: Instant,
    order: u64,
    bytes: Vec<u8>,
    to: SocketAddr,
}

impl PartialEq for Due {
    fn eq(&self, o: &Self) -> bool {
        (self.at, self.order) == (o.at, o.order)
    }
}
impl Eq for Due {}
impl PartialOrd for Due {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Due {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        // A min-heap on (at, order).
        (o.at, o.order).cmp(&(self.at, self.order))
    }
}

impl Faults {
    /// The datagrams to send for one received, with their delays.
    fn apply(&mut self, mut d: Vec<u8>) -> Vec<(Vec<u8>, Duration)> {
        let mut c = self.counts.lock().expect("counts");
        c.received += 1;
        self.seen += 1;
        if !self.active || self.seen <= self.a.spare {
            c.forwarded += 1;
            let mut out = vec![(d, Duration::ZERO)];
            if let Some(h) = self.held.take() {
                out.push((h, Duration::ZERO));
            }
            return out;
        }
        // Every datagram draws the same six numbers, whatever happens to it.
        let r: [f64; 6] = std::array::from_fn(|_| self.rng.unit());
        let byte = self.rng.next();
        if r[0] < self.a.loss {
            c.dropped += 1;
            return Vec::new();
        }
        if r[1] < self.a.corrupt && !d.is_empty() {
            let i = (byte % d.len() as u64) as usize;
            d[i] ^= 1 << (byte >> 61);
            c.corrupted += 1;
        }
        let delay = Duration::from_micros(
            self.a.delay_us
                + (r[2] * (self.a.jitter_us as f64 + 1.0)) as u64 % (self.a.jitter_us + 1),
        );
        if !delay.is_zero() {
            c.delayed += 1;
        }
        if r[3] < self.a.reorder && self.held.is_none() {
            c.reordered += 1;
            self.held = Some(d);
            return Vec::new();
        }
        let mut out = vec![(d.clone(), delay)];
        c.forwarded += 1;
        if r[4] < self.a.duplicate {
            c.duplicated += 1;
            out.push((d, delay));
        }
        if let Some(h) = self.held.take() {
            c.forwarded += 1;
            out.push((h, delay));
        }
        out
    }
}

/// Sends what `rx` brings, each datagram at its due time, through `sock`.
fn delay_line(sock: UdpSocket, rx: mpsc::Receiver<Due>) {
    let mut heap = BinaryHeap::new();
    loop {
        let now = Instant::now();
        while heap.peek().is_some_and(|d: &Due| d.at <= now) {
            let d = heap.pop().expect("peeked");
            let _ = sock.send_to(&d.bytes, d.to);
        }
        let wait = heap
            .peek()
            .map(|d: &Due| d.at.saturating_duration_since(now))
            .unwrap_or(Duration::from_millis(100));
        match rx.recv_timeout(wait) {
            Ok(d) => heap.push(d),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) if heap.is_empty() => return,
            Err(mpsc::RecvTimeoutError::Disconnected) => std::thread::sleep(wait),
        }
    }
}

fn seed_for(seed: u64, client: u64, down: bool) -> u64 {
    Rng(seed ^ client.wrapping_mul(0x100_0000_01B3) ^ (down as u64) << 63).next()
}

fn check_probability(name: &str, p: f64) -> Result<(), Exit> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(Exit::new(
            ExitCode::Usage,
            format!("netfault: --{name}: must be between 0 and 1, got {p}"),
        ))
    }
}

/// One client of the proxy: its upstream socket's delay line and its faults.
struct Client {
    faults: Faults,
    tx: mpsc::Sender<Due>,
}

/// The upstream socket of a new client `from` (the `n`th), with the thread that carries the
/// server's replies back to it.
#[allow(clippy::too_many_arguments)]
fn new_client(
    a: &Args,
    n: u64,
    from: SocketAddr,
    to: SocketAddr,
    (up_on, down_on): (bool, bool),
    up_counts: &Arc<Mutex<Counts>>,
    down_counts: &Arc<Mutex<Counts>>,
    down_tx: &mpsc::Sender<Due>,
) -> Result<Client, Exit> {
    let io = |what: &str, e: std::io::Error| {
        Exit::new(ExitCode::Config, format!("netfault: {what}: {e}"))
    };
    let bind = if to.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
    let up = UdpSocket::bind(bind).map_err(|e| io("upstream socket", e))?;
    let (tx, rx) = mpsc::channel::<Due>();
    let s = up.try_clone().map_err(|e| io("socket", e))?;
    std::thread::spawn(move || delay_line(s, rx));
    // Replies from the server, back to this client.
    let mut down = Faults {
        rng: Rng(seed_for(a.seed, n, true)),
        a: a.clone(),
        active: down_on,
        seen: 0,
        held: None,
        counts: down_counts.clone(),
    };
    let down_tx = down_tx.clone();
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 65_536];
        let mut order = 0u64;
        loop {
            let Ok((len, src)) = up.recv_from(&mut buf) else {
                return;
            };
            if src != to {
                continue;
            }
            for (d, delay) in down.apply(buf[..len].to_vec()) {
                order += 1;
                let due = Due {
                    at: Instant::now() + delay,
                    order,
                    bytes: d,
                    to: from,
                };
                if down_tx.send(due).is_err() {
                    return;
                }
            }
        }
    });
    Ok(Client {
        faults: Faults {
            rng: Rng(seed_for(a.seed, n, false)),
            a: a.clone(),
            active: up_on,
            seen: 0,
            held: None,
            counts: up_counts.clone(),
        },
        tx,
    })
}

/// `rt-runner netfault`.
pub fn main(a: &Args) -> Result<String, Exit> {
    for (n, p) in [
        ("loss", a.loss),
        ("duplicate", a.duplicate),
        ("reorder", a.reorder),
        ("corrupt", a.corrupt),
    ] {
        check_probability(n, p)?;
    }
    let (up_on, down_on) = match a.direction.as_str() {
        "both" => (true, true),
        "up" => (true, false),
        "down" => (false, true),
        other => {
            return Err(Exit::new(
                ExitCode::Usage,
                format!(
                    "netfault: --direction: '{other}' is not one of \"both\", \"up\", \"down\""
                ),
            ))
        }
    };
    let stop = super::plant::stop_on_signals();
    let io = |what: &str, e: std::io::Error| {
        Exit::new(ExitCode::Config, format!("netfault: {what}: {e}"))
    };
    let to: SocketAddr = std::net::ToSocketAddrs::to_socket_addrs(&a.to)
        .map_err(|e| io(&format!("--to {}", a.to), e))?
        .next()
        .ok_or_else(|| {
            Exit::new(
                ExitCode::Config,
                format!("netfault: --to {}: no address", a.to),
            )
        })?;
    let listen =
        UdpSocket::bind(&a.listen).map_err(|e| io(&format!("--listen {}", a.listen), e))?;
    listen
        .set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(|e| io("socket", e))?;
    let local = listen.local_addr().map_err(|e| io("socket", e))?;
    crate::cli::console::err_line(&format!("netfault: forwarding {local} to {to}"));
    let up_counts = Arc::new(Mutex::new(Counts::default()));
    let down_counts = Arc::new(Mutex::new(Counts::default()));
    // Toward the clients: one delay line through the listening socket.
    let (down_tx, down_rx) = mpsc::channel::<Due>();
    {
        let s = listen.try_clone().map_err(|e| io("socket", e))?;
        std::thread::spawn(move || delay_line(s, down_rx));
    }
    let mut clients: HashMap<SocketAddr, Client> = HashMap::new();
    let mut order = 0u64;
    let mut buf = vec![0u8; 65_536];
    while !stop.load(Ordering::Relaxed) {
        let (len, from) = match listen.recv_from(&mut buf) {
            Ok(x) => x,
            Err(_) => continue,
        };
        let n = clients.len() as u64;
        let c = match clients.entry(from) {
            Entry::Occupied(o) => o.into_mut(),
            Entry::Vacant(v) => v.insert(new_client(
                a,
                n,
                from,
                to,
                (up_on, down_on),
                &up_counts,
                &down_counts,
                &down_tx,
            )?),
        };
        for (d, delay) in c.faults.apply(buf[..len].to_vec()) {
            order += 1;
            let _ = c.tx.send(Due {
                at: Instant::now() + delay,
                order,
                bytes: d,
                to,
            });
        }
    }
    let up = *up_counts.lock().expect("counts");
    let down = *down_counts.lock().expect("counts");
    Ok(format!(
        "{}\n{}\nnetfault: clients {}\n",
        up.line("up"),
        down.line("down"),
        clients.len()
    ))
}
