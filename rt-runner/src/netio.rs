//! The network plant's figures in a run's outputs: `report.json`'s `io` section and the
//! summary's `io` lines, from the counters of [`rt_core::udp::IoStats`].

use std::net::{ToSocketAddrs, UdpSocket};
use std::time::Duration;

use embocon_udp as wire;
use serde::{Deserialize, Serialize};

use rt_core::udp::{DurationHistogram, IoStats};

/// Durations of the replies used, in ns.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Spread {
    /// Smallest.
    pub min_ns: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
}

impl Spread {
    fn of(h: &DurationHistogram) -> Self {
        Spread {
            min_ns: h.min(),
            p50_ns: h.quantile(0.5),
            p99_ns: h.quantile(0.99),
            p999_ns: h.quantile(0.999),
            max_ns: h.max(),
        }
    }
}

/// `report.json`'s `io`: what the executive sent to and received from a plant over UDP.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct IoReport {
    /// The plant's address (`udp://HOST:PORT`).
    pub peer: String,
    /// Step requests sent (the initial measurement included).
    pub sent: u64,
    /// Valid replies used.
    pub received: u64,
    /// Steps without a valid reply in time.
    pub timeouts: u64,
    /// The longest run of timeouts in a row.
    pub max_consecutive_timeouts: u64,
    /// Every dropped datagram (the sum of the kinds below).
    pub dropped: u64,
    /// Replies to an earlier, timed-out request.
    pub late: u64,
    /// Copies of a reply already used.
    pub duplicate: u64,
    /// Replies older than one already used.
    pub reordered: u64,
    /// Of the wrong length.
    pub wrong_size: u64,
    /// Of another protocol version.
    pub wrong_version: u64,
    /// Of another run.
    pub wrong_run_id: u64,
    /// From another address than the peer.
    pub wrong_source: u64,
    /// With a checksum that does not match.
    pub corrupt: u64,
    /// Without the magic, of an unexpected kind, or for a request not sent.
    pub malformed: u64,
    /// Round trip minus the plant's own time, per reply used in a cycle.
    pub rtt: Spread,
    /// The plant's own time (receive to send, on its clock), per reply used in a cycle.
    pub plant: Spread,
    /// Round trip as measured, the plant's time included.
    pub rtt_raw: Spread,
}

impl IoReport {
    /// The section from the plant's counters.
    pub fn new(peer: String, s: &IoStats) -> Self {
        let c = s.counters;
        IoReport {
            peer,
            sent: c.sent,
            received: c.received,
            timeouts: c.timeouts,
            max_consecutive_timeouts: c.max_consecutive_timeouts,
            dropped: c.dropped(),
            late: c.late,
            duplicate: c.duplicate,
            reordered: c.reordered,
            wrong_size: c.wrong_size,
            wrong_version: c.wrong_version,
            wrong_run_id: c.wrong_run_id,
            wrong_source: c.wrong_source,
            corrupt: c.corrupt,
            malformed: c.malformed,
            rtt: Spread::of(&s.rtt_net),
            plant: Spread::of(&s.plant),
            rtt_raw: Spread::of(&s.rtt),
        }
    }

    /// The summary's lines.
    pub fn summary(&self) -> String {
        let us = |ns: u64| ns as f64 / 1000.0;
        let row = |name: &str, s: &Spread| {
            format!(
                "{name:<22}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>10.1}\n",
                us(s.min_ns),
                us(s.p50_ns),
                us(s.p99_ns),
                us(s.p999_ns),
                us(s.max_ns)
            )
        };
        let mut t = format!(
            "io {}: sent {} received {} timeouts {} (at most {} in a row) dropped {}",
            self.peer,
            self.sent,
            self.received,
            self.timeouts,
            self.max_consecutive_timeouts,
            self.dropped
        );
        if self.dropped > 0 {
            let kinds = [
                ("late", self.late),
                ("duplicate", self.duplicate),
                ("reordered", self.reordered),
                ("wrong_size", self.wrong_size),
                ("wrong_version", self.wrong_version),
                ("wrong_run_id", self.wrong_run_id),
                ("wrong_source", self.wrong_source),
                ("corrupt", self.corrupt),
                ("malformed", self.malformed),
            ];
            let named: Vec<String> = kinds
                .iter()
                .filter(|(_, n)| *n > 0)
                .map(|(k, n)| format!("{k} {n}"))
                .collect();
            t.push_str(&format!(" ({})", named.join(", ")));
        }
        t.push('\n');
        t.push_str(&row("io round trip - plant", &self.rtt));
        t.push_str(&row("io plant time", &self.plant));
        t
    }
}

/// What `rt-runner doctor --peer` measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProbeResult {
    /// Probes sent.
    pub sent: u64,
    /// Replies received in time.
    pub received: u64,
    /// Round trips of the replies, in ns.
    pub rtt: Spread,
}

/// Sends `count` probes to a plant (`HOST:PORT`) one after the other, each waiting up to
/// `timeout` for its reply, and measures the round trips.
pub fn probe(target: &str, count: u64, timeout: Duration) -> Result<ProbeResult, String> {
    let peer = target
        .to_socket_addrs()
        .map_err(|e| format!("cannot resolve {target}: {e}"))?
        .next()
        .ok_or_else(|| format!("{target} resolves to no address"))?;
    let bind = if peer.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    };
    let sock = UdpSocket::bind(bind).map_err(|e| format!("cannot open a UDP socket: {e}"))?;
    sock.set_read_timeout(Some(timeout))
        .map_err(|e| format!("socket: {e}"))?;
    let mut h = DurationHistogram::default();
    let (mut out, mut back) = ([0u8; wire::PROBE_LEN], [0u8; 256]);
    let run_id = rt_core::os::monotonic_ns() | 1;
    let mut received = 0;
    for seq in 1..=count {
        let t = rt_core::os::monotonic_ns();
        let header = wire::Header::new(wire::Kind::Probe, run_id, 0, seq, t);
        let n = wire::encode_header_only(&mut out, &header);
        sock.send_to(&out[..n], peer)
            .map_err(|e| format!("send to {target}: {e}"))?;
        let deadline = t + timeout.as_nanos() as u64;
        while rt_core::os::monotonic_ns() < deadline {
            let Ok((len, from)) = sock.recv_from(&mut back) else {
                break;
            };
            let ok = from == peer
                && wire::decode(&back[..len]).is_ok_and(|r| {
                    r.kind == wire::Kind::ProbeReply && r.run_id == run_id && r.seq == seq
                });
            if ok {
                h.record(rt_core::os::monotonic_ns() - t);
                received += 1;
                break;
            }
        }
    }
    Ok(ProbeResult {
        sent: count,
        received,
        rtt: Spread::of(&h),
    })
}
