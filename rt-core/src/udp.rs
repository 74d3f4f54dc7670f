//! The plant over UDP: the executive's side of the protocol of the `embocon-udp` crate.
//!
//! [`UdpPlant::connect`] opens a socket, sends the hello and checks the plant's answer
//! (protocol version, counts, names) during setup. Each cycle, [`UdpPlant::step`] sends one
//! step request and waits, bounded by `timeout_us`, for the reply with the same run id and
//! sequence number from the configured peer. Every other datagram is dropped and counted by
//! kind ([`IoCounters`]): it never reaches the observer. A step without a valid reply in time
//! holds the last measurement or stops the run, as [`OnTimeout`] says.

use std::fmt;
use std::io;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::os::fd::AsFd;

use embocon_udp as wire;

use crate::os;

/// What a step without a valid reply in time does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnTimeout {
    /// Keep the last measurement, count the timeout, and go on (up to
    /// `max_consecutive_timeouts` in a row).
    Hold,
    /// Stop the run with the stop reason `io`.
    Stop,
}

/// `[io]` of a run file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IoSettings {
    /// How long a step waits for its reply, in µs.
    pub timeout_us: u64,
    /// What a step without a reply in time does.
    pub on_timeout: OnTimeout,
    /// Timeouts in a row that stop the run under `hold`.
    pub max_consecutive_timeouts: u32,
    /// How long setup waits for the hello reply and the initial measurement, in ms.
    pub setup_timeout_ms: u64,
}

impl Default for IoSettings {
    fn default() -> Self {
        IoSettings {
            timeout_us: 1000,
            on_timeout: OnTimeout::Hold,
            max_consecutive_timeouts: 10,
            setup_timeout_ms: 2000,
        }
    }
}

/// The prefix of a simulation given as a network address.
pub const SCHEME: &str = "udp://";

/// `HOST:PORT` of `udp://HOST:PORT`, or `None` for a library path.
pub fn udp_target(simulation: &str) -> Option<&str> {
    simulation.strip_prefix(SCHEME)
}

/// What the executive counted of the datagrams of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IoCounters {
    /// Step requests sent (the initial measurement included).
    pub sent: u64,
    /// Valid replies used.
    pub received: u64,
    /// Steps without a valid reply in time.
    pub timeouts: u64,
    /// The longest run of timeouts in a row.
    pub max_consecutive_timeouts: u64,
    /// Replies to an earlier request, after its step had timed out.
    pub late: u64,
    /// A second copy of a reply already used.
    pub duplicate: u64,
    /// Replies to a request older than one whose reply was already used.
    pub reordered: u64,
    /// Datagrams of the wrong length for their kind and the run's counts.
    pub wrong_size: u64,
    /// Datagrams of another protocol version.
    pub wrong_version: u64,
    /// Datagrams of another run.
    pub wrong_run_id: u64,
    /// Datagrams from an address other than the configured peer.
    pub wrong_source: u64,
    /// Datagrams whose checksum does not match their bytes.
    pub corrupt: u64,
    /// Datagrams without the magic, of an unknown or unexpected kind, or for a request not
    /// yet sent.
    pub malformed: u64,
}

impl IoCounters {
    /// Every dropped datagram.
    pub fn dropped(&self) -> u64 {
        self.late
            + self.duplicate
            + self.reordered
            + self.wrong_size
            + self.wrong_version
            + self.wrong_run_id
            + self.wrong_source
            + self.corrupt
            + self.malformed
    }
}

/// A log-linear histogram of durations in ns, preallocated: 64 sub-buckets per power of two
/// (a relative error under 1.6 %).
#[derive(Debug, Clone)]
pub struct DurationHistogram {
    counts: Box<[u64]>,
    n: u64,
    min: u64,
    max: u64,
}

const SUB: usize = 64;
const SUB_BITS: u32 = 6;

impl Default for DurationHistogram {
    fn default() -> Self {
        DurationHistogram {
            counts: vec![0; 64 * SUB].into_boxed_slice(),
            n: 0,
            min: u64::MAX,
            max: 0,
        }
    }
}

impl DurationHistogram {
    fn index(v: u64) -> usize {
        if v < SUB as u64 {
            return v as usize;
        }
        let e = 63 - v.leading_zeros(); // >= SUB_BITS
        let shift = e - SUB_BITS;
        let sub = ((v >> shift) as usize) & (SUB - 1);
        ((shift as usize + 1) * SUB + sub).min(64 * SUB - 1)
    }

    fn lower(i: usize) -> u64 {
        if i < SUB {
            return i as u64;
        }
        let shift = (i / SUB - 1) as u32;
        ((SUB + i % SUB) as u64) << shift
    }

    /// Records one value.
    ///
    /// # Real-time
    /// Arithmetic and one store; no allocation.
    pub fn record(&mut self, v: u64) {
        self.counts[Self::index(v)] += 1;
        self.n += 1;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }

    /// Values recorded.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The smallest value (0 when empty).
    pub fn min(&self) -> u64 {
        if self.n == 0 {
            0
        } else {
            self.min
        }
    }

    /// The largest value.
    pub fn max(&self) -> u64 {
        self.max
    }

    /// The value at quantile `q` (0..=1): the lower edge of its bucket, within the recorded
    /// minimum and maximum.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        if rank == self.n {
            return self.max;
        }
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Self::lower(i).clamp(self.min, self.max);
            }
        }
        self.max
    }
}

/// The counters and the round-trip figures of a run.
#[derive(Debug, Clone, Default)]
pub struct IoStats {
    /// What was sent, received and dropped.
    pub counters: IoCounters,
    /// Round trip minus the plant's own time (its receive-to-send interval), per reply used.
    pub rtt_net: DurationHistogram,
    /// The plant's own time per reply used.
    pub plant: DurationHistogram,
    /// Round trip as measured, per reply used.
    pub rtt: DurationHistogram,
}

/// Why the plant over UDP could not be set up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum IoSetupError {
    /// The address does not resolve, or the socket cannot be opened.
    Address(String),
    /// No reply within the setup timeout.
    NoReply {
        /// What was awaited: `hello reply` or `initial measurement`.
        what: &'static str,
        /// The timeout, in ms.
        timeout_ms: u64,
    },
    /// The plant speaks another protocol version.
    Version {
        /// The plant's version.
        plant: u16,
    },
    /// The plant serves another executive.
    Busy,
    /// The plant could not create its simulation.
    CreateFailed,
    /// An input or output name differs.
    Name {
        /// `input` or `output`.
        kind: &'static str,
        /// Its index.
        index: usize,
        /// The executive's model's name.
        ours: String,
        /// The plant's name.
        plant: String,
    },
}

impl fmt::Display for IoSetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IoSetupError::Address(e) => f.write_str(e),
            IoSetupError::NoReply { what, timeout_ms } => {
                write!(f, "no {what} within {timeout_ms} ms")
            }
            IoSetupError::Version { plant } => write!(
                f,
                "protocol version mismatch: the executive speaks {}, the plant {plant}",
                wire::VERSION
            ),
            IoSetupError::Busy => f.write_str("the plant serves another executive's run"),
            IoSetupError::CreateFailed => {
                f.write_str("the plant could not create or initialize its simulation")
            }
            IoSetupError::Name {
                kind,
                index,
                ours,
                plant,
            } => write!(
                f,
                "{kind} {index} name mismatch: the model says {ours:?}, the plant {plant:?}"
            ),
        }
    }
}

/// The outcome of one step request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IoStep {
    /// A valid reply with the plant's status (`makeSimStep`'s code).
    Reply(i32),
    /// No valid reply in time; the last measurement is held.
    Held,
    /// No valid reply in time, and the run stops: timeouts in a row.
    Stop(u32),
}

/// A plant reached over UDP: the socket, the peer, the buffers, the counters.
#[derive(Debug)]
pub struct UdpPlant {
    socket: UdpSocket,
    peer: SocketAddr,
    settings: IoSettings,
    run_id: u64,
    /// The sequence number of the last request sent.
    seq: u64,
    /// Bit i: the reply to `seq - i` was used.
    used: u64,
    /// The highest sequence number whose reply was used.
    highest_used: u64,
    in_row: u32,
    counts: wire::Counts,
    /// The plant's flags: whether its replies carry true values.
    plant_flags: u32,
    send_buf: Box<[u8]>,
    recv_buf: Box<[u8]>,
    x_true: Box<[f64]>,
    p_true: Box<[f64]>,
    have_true_states: bool,
    have_true_parameters: bool,
    /// The last step's round trip (ns, saturated), or [`crate::ring::IO_TIMEOUT`].
    last_rtt_ns: u32,
    stats: IoStats,
}

impl UdpPlant {
    /// Opens the socket, sends the hello with the model's counts, and waits for the plant's
    /// reply (resending every 100 ms, up to `setup_timeout_ms`). Returns the plant and its
    /// answer; the caller checks the counts. Names are checked here when the plant has them.
    pub fn connect(
        target: &str,
        counts: wire::Counts,
        names: (&[String], &[String]),
        settings: IoSettings,
    ) -> Result<(UdpPlant, wire::HelloReply), IoSetupError> {
        let peer = target
            .to_socket_addrs()
            .map_err(|e| IoSetupError::Address(format!("cannot resolve {target}: {e}")))?
            .next()
            .ok_or_else(|| IoSetupError::Address(format!("{target} resolves to no address")))?;
        let local: SocketAddr = if peer.is_ipv4() {
            "0.0.0.0:0".parse().expect("address")
        } else {
            "[::]:0".parse().expect("address")
        };
        let socket = UdpSocket::bind(local)
            .and_then(|s| s.set_nonblocking(true).map(|()| s))
            .map_err(|e| IoSetupError::Address(format!("cannot open a UDP socket: {e}")))?;
        let run_id = os::monotonic_ns() ^ ((std::process::id() as u64) << 40) | 1;
        let (nu, ny, nx, np) = (
            counts.nu as usize,
            counts.ny as usize,
            counts.nx as usize,
            counts.np as usize,
        );
        let send_len = wire::step_len(nu).max(wire::HELLO_LEN);
        let mut plant = UdpPlant {
            socket,
            peer,
            settings,
            run_id,
            seq: 0,
            used: 0,
            highest_used: 0,
            in_row: 0,
            counts,
            plant_flags: 0,
            send_buf: vec![0; send_len].into_boxed_slice(),
            recv_buf: vec![0; wire::MAX_DATAGRAM + 1].into_boxed_slice(),
            x_true: vec![0.0; nx].into_boxed_slice(),
            p_true: vec![0.0; np].into_boxed_slice(),
            have_true_states: false,
            have_true_parameters: false,
            last_rtt_ns: 0,
            stats: IoStats::default(),
        };
        let _ = ny;
        let reply = plant.hello()?;
        plant.plant_flags = reply.flags;
        if !reply.names.is_empty() {
            let (inputs, outputs) = names;
            let pairs = inputs
                .iter()
                .map(|n| ("input", n))
                .enumerate()
                .chain(outputs.iter().map(|n| ("output", n)).enumerate());
            for (i, (kind, ours)) in pairs {
                let at = if kind == "input" { i } else { inputs.len() + i };
                match reply.names.get(at) {
                    Some(theirs) if theirs.is_empty() || theirs == ours => {}
                    Some(theirs) => {
                        return Err(IoSetupError::Name {
                            kind,
                            index: i,
                            ours: ours.clone(),
                            plant: theirs.clone(),
                        })
                    }
                    None => {}
                }
            }
        }
        Ok((plant, reply))
    }

    fn hello(&mut self) -> Result<wire::HelloReply, IoSetupError> {
        let h = wire::Header::new(wire::Kind::Hello, self.run_id, 0, 0, os::monotonic_ns());
        let hello = wire::Hello {
            counts: self.counts,
            want_true_values: true,
        };
        let n = hello.encode(&mut self.send_buf, &h);
        let end = os::monotonic_ns() + self.settings.setup_timeout_ms * 1_000_000;
        loop {
            let _ = self.socket.send_to(&self.send_buf[..n], self.peer);
            let resend = (os::monotonic_ns() + 100_000_000).min(end);
            while let Some(len) = self.receive_until(resend) {
                let d = &self.recv_buf[..len];
                match wire::decode(d) {
                    Ok(r) if r.kind == wire::Kind::HelloReply && r.run_id == self.run_id => {
                        let reply = wire::HelloReply::parse(d)
                            .map_err(|e| IoSetupError::Address(format!("hello reply: {e}")))?;
                        return match reply.status {
                            wire::HelloStatus::Ok => Ok(reply),
                            wire::HelloStatus::Busy => Err(IoSetupError::Busy),
                            wire::HelloStatus::CreateFailed => Err(IoSetupError::CreateFailed),
                        };
                    }
                    Err(wire::DecodeError::WrongVersion(v)) => {
                        return Err(IoSetupError::Version { plant: v })
                    }
                    _ => self.stats.counters.malformed += 1,
                }
            }
            if os::monotonic_ns() >= end {
                return Err(IoSetupError::NoReply {
                    what: "hello reply",
                    timeout_ms: self.settings.setup_timeout_ms,
                });
            }
        }
    }

    /// One datagram from the peer before `deadline_ns` (others are counted as wrong-source).
    ///
    /// # Real-time
    /// `ppoll` and `recvfrom` on the socket; no allocation.
    fn receive_until(&mut self, deadline_ns: u64) -> Option<usize> {
        loop {
            match self.socket.recv_from(&mut self.recv_buf) {
                Ok((len, from)) if from == self.peer => return Some(len),
                Ok(_) => {
                    self.stats.counters.wrong_source += 1;
                    continue;
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                // ECONNREFUSED from an earlier send (ICMP port unreachable) and the like:
                // nothing to read, try again until the deadline.
                Err(_) => {}
            }
            let now = os::monotonic_ns();
            if now >= deadline_ns {
                return None;
            }
            os::wait_readable_ns(self.socket.as_fd(), deadline_ns - now);
        }
    }

    /// The setup's initial measurement: a step request with step [`wire::SETUP_STEP`],
    /// resent every 100 ms until `setup_timeout_ms` (the plant answers a repeated request
    /// from its cache, without a second step).
    pub fn initial_step(
        &mut self,
        u: &[f64],
        y: &mut [f64],
        p: &mut [f64],
    ) -> Result<i32, IoSetupError> {
        let end = os::monotonic_ns() + self.settings.setup_timeout_ms * 1_000_000;
        self.seq += 1;
        self.used <<= 1;
        loop {
            let wait = (os::monotonic_ns() + 100_000_000).min(end);
            if let IoStep::Reply(code) = self.exchange(wire::SETUP_STEP, u, y, p, wait, false) {
                return Ok(code);
            }
            if os::monotonic_ns() >= end {
                return Err(IoSetupError::NoReply {
                    what: "initial measurement",
                    timeout_ms: self.settings.setup_timeout_ms,
                });
            }
        }
    }

    /// Sends the step request of `step` with the controls `u` and waits up to `timeout_us`
    /// for its reply; on a valid reply writes the measurement into `y`, the parameters into
    /// `p`, and keeps the true values for [`UdpPlant::true_states`].
    ///
    /// # Real-time
    /// Allocates nothing and takes no lock. System calls: one `sendto`, then `recvfrom`
    /// until the socket is empty and `ppoll` with the time left until the reply or the
    /// timeout; two vDSO clock reads plus one per wake-up.
    pub fn step(&mut self, step: u64, u: &[f64], y: &mut [f64], p: &mut [f64]) -> IoStep {
        self.seq += 1;
        self.used = self.used.wrapping_shl(1);
        let deadline = os::monotonic_ns() + self.settings.timeout_us * 1000;
        match self.exchange(step, u, y, p, deadline, true) {
            IoStep::Reply(code) => {
                self.in_row = 0;
                IoStep::Reply(code)
            }
            _ => {
                self.in_row += 1;
                let c = &mut self.stats.counters;
                c.timeouts += 1;
                c.max_consecutive_timeouts = c.max_consecutive_timeouts.max(self.in_row as u64);
                self.last_rtt_ns = crate::ring::IO_TIMEOUT;
                self.have_true_states = false;
                self.have_true_parameters = false;
                if self.settings.on_timeout == OnTimeout::Stop
                    || self.in_row >= self.settings.max_consecutive_timeouts.max(1)
                {
                    IoStep::Stop(self.in_row)
                } else {
                    IoStep::Held
                }
            }
        }
    }

    /// Sends the current sequence number's request (again) and reads datagrams until its
    /// reply or `deadline_ns`. `Held` means no reply in time.
    ///
    /// # Real-time
    /// As [`UdpPlant::step`].
    fn exchange(
        &mut self,
        step: u64,
        u: &[f64],
        y: &mut [f64],
        p: &mut [f64],
        deadline_ns: u64,
        cycle: bool,
    ) -> IoStep {
        let sent = os::monotonic_ns();
        let h = wire::Header::new(wire::Kind::Step, self.run_id, step, self.seq, sent);
        let n = wire::encode_step(&mut self.send_buf, &h, u);
        if self.socket.send_to(&self.send_buf[..n], self.peer).is_ok() {
            self.stats.counters.sent += 1;
        }
        let (ny, np, nx) = (y.len(), p.len(), self.x_true.len());
        while let Some(len) = self.receive_until(deadline_ns) {
            let got = os::monotonic_ns();
            let d = &self.recv_buf[..len];
            let c = &mut self.stats.counters;
            let head = match wire::decode(d) {
                Ok(h) => h,
                Err(wire::DecodeError::WrongSize { .. }) => {
                    c.wrong_size += 1;
                    continue;
                }
                Err(wire::DecodeError::BadChecksum) => {
                    c.corrupt += 1;
                    continue;
                }
                Err(wire::DecodeError::WrongVersion(_)) => {
                    c.wrong_version += 1;
                    continue;
                }
                Err(_) => {
                    c.malformed += 1;
                    continue;
                }
            };
            if head.run_id != self.run_id {
                c.wrong_run_id += 1;
                continue;
            }
            if head.kind != wire::Kind::StepReply || head.seq > self.seq || head.seq == 0 {
                c.malformed += 1;
                continue;
            }
            let age = self.seq - head.seq;
            if age < 64 && self.used & (1 << age) != 0 {
                c.duplicate += 1;
                continue;
            }
            // Read after the deadline (the thread woke late, or the reply was late): late,
            // whatever its sequence number; the step has timed out.
            if age > 0 || got > deadline_ns {
                if head.seq < self.highest_used {
                    c.reordered += 1;
                } else {
                    c.late += 1;
                }
                continue;
            }
            let reply = match wire::StepReply::parse(d, ny, np, nx) {
                Ok(r) => r,
                Err(_) => {
                    c.wrong_size += 1;
                    continue;
                }
            };
            reply.y_into(y);
            reply.p_into(p);
            self.have_true_states = reply.x_true_into(&mut self.x_true);
            self.have_true_parameters = reply.p_true_into(&mut self.p_true);
            self.used |= 1;
            self.highest_used = self.seq;
            c.received += 1;
            if cycle {
                let rtt = got.saturating_sub(sent);
                let plant = reply.head.plant_ns().min(rtt);
                self.stats.rtt.record(rtt);
                self.stats.plant.record(plant);
                self.stats.rtt_net.record(rtt - plant);
                self.last_rtt_ns = rtt.min(crate::ring::IO_TIMEOUT as u64 - 1) as u32;
            }
            return IoStep::Reply(reply.head.status);
        }
        IoStep::Held
    }

    /// The last step's round trip in ns (saturated), or [`crate::ring::IO_TIMEOUT`].
    ///
    /// # Real-time
    /// A field read.
    pub fn last_rtt_ns(&self) -> u32 {
        self.last_rtt_ns
    }

    /// The true states of the last reply into `x`: `Ok(0)`, `Ok(1)` when the last step had
    /// none, `Err` when the plant never sends them.
    ///
    /// # Real-time
    /// A slice copy.
    pub fn true_states(&self, x: &mut [f64]) -> Result<i32, &'static str> {
        if self.plant_flags & wire::HAS_TRUE_STATES == 0 {
            return Err("getTrueStates");
        }
        if !self.have_true_states {
            return Ok(1);
        }
        x.copy_from_slice(&self.x_true);
        Ok(0)
    }

    /// The true parameters of the last reply into `p`, as [`UdpPlant::true_states`].
    ///
    /// # Real-time
    /// A slice copy.
    pub fn true_parameters(&self, p: &mut [f64]) -> Result<i32, &'static str> {
        if self.plant_flags & wire::HAS_TRUE_PARAMETERS == 0 {
            return Err("getTrueParameters");
        }
        if !self.have_true_parameters {
            return Ok(1);
        }
        p.copy_from_slice(&self.p_true);
        Ok(0)
    }

    /// The counters and round-trip figures so far.
    pub fn stats(&self) -> &IoStats {
        &self.stats
    }

    /// The peer's address.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// This run's id.
    pub fn run_id(&self) -> u64 {
        self.run_id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles_within_bucket_precision() {
        let mut h = DurationHistogram::default();
        for v in 1..=10_000u64 {
            h.record(v * 1000);
        }
        assert_eq!(h.min(), 1000);
        assert_eq!(h.max(), 10_000_000);
        for (q, want) in [(0.5, 5_000_000.0), (0.99, 9_900_000.0)] {
            let got = h.quantile(q) as f64;
            assert!((got - want).abs() / want < 0.02, "q{q}: {got} vs {want}");
        }
        assert_eq!(h.quantile(1.0), 10_000_000);
        assert_eq!(DurationHistogram::default().quantile(0.5), 0);
    }

    #[test]
    fn udp_target_parses_the_scheme() {
        assert_eq!(udp_target("udp://127.0.0.1:9"), Some("127.0.0.1:9"));
        assert_eq!(udp_target("./libsim.so"), None);
    }
}
