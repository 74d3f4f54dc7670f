//! The wire protocol of an EMBOCON plant reached over UDP: one datagram each way per step.
//!
//! This crate is the protocol alone, free of the executive: a small Rust plant, a test or a
//! proxy can use it by itself. `include/embocon_udp.h` gives the same layout to C.
//!
//! # Datagrams
//! Every datagram is little-endian and starts with the same 40-byte [`Header`]; a CRC-32
//! (IEEE 802.3, the one of zlib and Ethernet) of every byte before it ends it. A datagram
//! whose length, checksum or magic is wrong (checked in that order) is refused by [`decode`]
//! before any field is trusted.
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | magic [`MAGIC`] (the bytes `EMBU`) |
//! | 4 | u16 | protocol version ([`VERSION`]) |
//! | 6 | u16 | kind ([`Kind`]) |
//! | 8 | u64 | run id: chosen by the executive for each run |
//! | 16 | u64 | step ([`SETUP_STEP`] for the initial measurement) |
//! | 24 | u64 | sequence number: 0 for the hello, then 1, 2, ... one per step request |
//! | 32 | u64 | the executive's send time (CLOCK_MONOTONIC, ns) |
//!
//! A reply echoes the header of its request, except the kind. The body of each kind follows
//! the header; see [`Hello`], [`HelloReply`], [`encode_step`] and [`StepReplyHead`]. A probe
//! (kind 5) and its reply (kind 6) are the header alone: `rt-runner doctor --peer` measures
//! the route's round trip with them, without touching a run.
//!
//! # Real-time
//! [`encode_step`], [`encode_step_reply`], [`decode`] and [`StepReply`]'s accessors work on
//! caller-provided buffers: no allocation, lock or system call. Only the setup messages
//! ([`Hello`], [`HelloReply`]) allocate, for the names.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::fmt;

/// The first four bytes of every datagram: `EMBU`.
pub const MAGIC: u32 = u32::from_le_bytes(*b"EMBU");
/// The protocol version this crate speaks.
pub const VERSION: u16 = 1;
/// Bytes of the [`Header`].
pub const HEADER_LEN: usize = 40;
/// Bytes of the checksum at the end of every datagram.
pub const CRC_LEN: usize = 4;
/// The step field of the initial measurement, taken during setup before step 0.
pub const SETUP_STEP: u64 = u64::MAX;
/// The largest datagram either side sends or accepts (the IPv4 UDP payload limit).
pub const MAX_DATAGRAM: usize = 65_507;
/// Bytes before the vectors of a step request: header, `nu`, a reserved word.
pub const STEP_HEAD_LEN: usize = HEADER_LEN + 8;
/// Bytes before the vectors of a step reply.
pub const STEP_REPLY_HEAD_LEN: usize = HEADER_LEN + 40;
/// The longest name a [`HelloReply`] carries.
pub const MAX_NAME_LEN: usize = 255;

/// What a datagram is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum Kind {
    /// Executive to plant: the start of a run, with the executive's counts.
    Hello = 1,
    /// Plant to executive: the plant's counts and names, or why it refuses.
    HelloReply = 2,
    /// Executive to plant: the controls of one step.
    Step = 3,
    /// Plant to executive: the measurement after one step.
    StepReply = 4,
    /// Anyone to plant: a round-trip probe, the header alone; no run is touched.
    Probe = 5,
    /// Plant to prober: the probe's header echoed.
    ProbeReply = 6,
}

impl Kind {
    fn from_u16(v: u16) -> Option<Kind> {
        Some(match v {
            1 => Kind::Hello,
            2 => Kind::HelloReply,
            3 => Kind::Step,
            4 => Kind::StepReply,
            5 => Kind::Probe,
            6 => Kind::ProbeReply,
            _ => return None,
        })
    }
}

/// The 40 bytes every datagram starts with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// The sender's protocol version.
    pub version: u16,
    /// What follows.
    pub kind: Kind,
    /// The run id.
    pub run_id: u64,
    /// The step ([`SETUP_STEP`] for the initial measurement).
    pub step: u64,
    /// The sequence number.
    pub seq: u64,
    /// The executive's send time (CLOCK_MONOTONIC, ns).
    pub send_ns: u64,
}

impl Header {
    /// A header of this crate's [`VERSION`].
    pub fn new(kind: Kind, run_id: u64, step: u64, seq: u64, send_ns: u64) -> Self {
        Header {
            version: VERSION,
            kind,
            run_id,
            step,
            seq,
            send_ns,
        }
    }

    /// The same header with another kind: what a reply echoes.
    pub fn reply(&self, kind: Kind) -> Self {
        Header {
            version: VERSION,
            kind,
            ..*self
        }
    }
}

/// Why a datagram was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// Shorter than a header and a checksum, or than its body needs.
    WrongSize {
        /// The length the datagram needs.
        expected: usize,
        /// Its length.
        got: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    BadMagic,
    /// The checksum does not match the bytes.
    BadChecksum,
    /// A version this crate does not speak (the layout after the header may differ).
    WrongVersion(u16),
    /// An unknown kind.
    BadKind(u16),
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::WrongSize { expected, got } => {
                write!(f, "{got} bytes where {expected} were expected")
            }
            DecodeError::BadMagic => f.write_str("not an EMBU datagram (bad magic)"),
            DecodeError::BadChecksum => f.write_str("checksum mismatch"),
            DecodeError::WrongVersion(v) => {
                write!(f, "protocol version {v}, this side speaks {VERSION}")
            }
            DecodeError::BadKind(k) => write!(f, "unknown kind {k}"),
        }
    }
}

impl std::error::Error for DecodeError {}

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320) of `bytes`.
///
/// # Real-time
/// A table look-up per byte; no allocation.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c = CRC_TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

const CRC_TABLE: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// Little-endian writer over a caller's buffer.
struct W<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl W<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes())
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes())
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes())
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
    fn header(&mut self, h: &Header) {
        self.u32(MAGIC);
        self.u16(h.version);
        self.u16(h.kind as u16);
        self.u64(h.run_id);
        self.u64(h.step);
        self.u64(h.seq);
        self.u64(h.send_ns);
    }
    /// Appends the checksum; returns the datagram's length.
    fn finish(mut self) -> usize {
        let c = crc32(&self.buf[..self.at]);
        self.u32(c);
        self.at
    }
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}
fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_bits(u64_at(b, at))
}

/// Checks a datagram's length, checksum, magic, version and kind, and reads its header.
/// The body is the caller's to read with the decoder of its kind.
///
/// # Real-time
/// One pass over the bytes (the checksum); no allocation.
pub fn decode(datagram: &[u8]) -> Result<Header, DecodeError> {
    let min = HEADER_LEN + CRC_LEN;
    if datagram.len() < min {
        return Err(DecodeError::WrongSize {
            expected: min,
            got: datagram.len(),
        });
    }
    // The checksum first: a flipped bit of the magic is corruption too.
    let body = datagram.len() - CRC_LEN;
    if crc32(&datagram[..body]) != u32_at(datagram, body) {
        return Err(DecodeError::BadChecksum);
    }
    if u32_at(datagram, 0) != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    let version = u16_at(datagram, 4);
    if version != VERSION {
        return Err(DecodeError::WrongVersion(version));
    }
    let kind = u16_at(datagram, 6);
    let kind = Kind::from_u16(kind).ok_or(DecodeError::BadKind(kind))?;
    Ok(Header {
        version,
        kind,
        run_id: u64_at(datagram, 8),
        step: u64_at(datagram, 16),
        seq: u64_at(datagram, 24),
        send_ns: u64_at(datagram, 32),
    })
}

/// The version field of a datagram that has a valid magic and checksum, whatever its
/// version: for the message that names both sides' versions.
pub fn peek_version(datagram: &[u8]) -> Option<u16> {
    let ok = datagram.len() >= HEADER_LEN + CRC_LEN && u32_at(datagram, 0) == MAGIC;
    ok.then(|| u16_at(datagram, 4))
}

/// Bytes of a probe and of its reply: the header and the checksum.
pub const PROBE_LEN: usize = HEADER_LEN + CRC_LEN;

/// Writes a probe, or with [`Header::reply`] its reply, into `buf` (at least [`PROBE_LEN`]
/// bytes); returns its length.
pub fn encode_header_only(buf: &mut [u8], h: &Header) -> usize {
    let mut w = W { buf, at: 0 };
    w.header(h);
    w.finish()
}

/// Bytes of a step request with `nu` controls.
pub const fn step_len(nu: usize) -> usize {
    STEP_HEAD_LEN + 8 * nu + CRC_LEN
}

/// Writes a step request (header, `nu`, a reserved word, `u`) into `buf`; returns its length.
/// Panics if `buf` is shorter than [`step_len`]`(u.len())`.
///
/// # Real-time
/// Byte copies into `buf` and the checksum; no allocation.
pub fn encode_step(buf: &mut [u8], h: &Header, u: &[f64]) -> usize {
    let mut w = W { buf, at: 0 };
    w.header(&Header {
        kind: Kind::Step,
        ..*h
    });
    w.u32(u.len() as u32);
    w.u32(0);
    w.f64s(u);
    w.finish()
}

/// Reads the controls of a step request checked by [`decode`] into `u`. Fails when the
/// request does not carry exactly `u.len()` controls.
///
/// # Real-time
/// Byte copies; no allocation.
pub fn decode_step(datagram: &[u8], u: &mut [f64]) -> Result<(), DecodeError> {
    let expected = step_len(u.len());
    if datagram.len() != expected || u32_at(datagram, HEADER_LEN) as usize != u.len() {
        return Err(DecodeError::WrongSize {
            expected,
            got: datagram.len(),
        });
    }
    for (i, x) in u.iter_mut().enumerate() {
        *x = f64_at(datagram, STEP_HEAD_LEN + 8 * i);
    }
    Ok(())
}

/// Flag of [`StepReplyHead::flags`]: the reply carries the true states.
pub const HAS_TRUE_STATES: u32 = 1;
/// Flag of [`StepReplyHead::flags`]: the reply carries the true parameters.
pub const HAS_TRUE_PARAMETERS: u32 = 2;

/// The fixed fields of a step reply after the header.
///
/// | offset | type | field |
/// |---|---|---|
/// | 40 | u64 | the plant's receive time (its own clock, ns) |
/// | 48 | u64 | the plant's send time (its own clock, ns) |
/// | 56 | i32 | status: `makeSimStep`'s return code |
/// | 60 | u32 | flags: [`HAS_TRUE_STATES`], [`HAS_TRUE_PARAMETERS`] |
/// | 64 | u32 | ny |
/// | 68 | u32 | np |
/// | 72 | u32 | nx of the true states (0 without them) |
/// | 76 | u32 | np of the true parameters (0 without them) |
/// | 80 | f64 × (ny + np + nx + np) | y, p, then the true states and parameters |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepReplyHead {
    /// When the plant received the request, on its own clock (ns).
    pub plant_recv_ns: u64,
    /// When the plant sent the reply, on its own clock (ns).
    pub plant_send_ns: u64,
    /// The plant's status: `makeSimStep`'s return code, 0 for success.
    pub status: i32,
    /// [`HAS_TRUE_STATES`] and [`HAS_TRUE_PARAMETERS`].
    pub flags: u32,
}

impl StepReplyHead {
    /// The plant's own time for the step: `plant_send_ns - plant_recv_ns`.
    pub fn plant_ns(&self) -> u64 {
        self.plant_send_ns.saturating_sub(self.plant_recv_ns)
    }
}

/// Bytes of a step reply.
pub const fn step_reply_len(ny: usize, np: usize, nx_true: usize, np_true: usize) -> usize {
    STEP_REPLY_HEAD_LEN + 8 * (ny + np + nx_true + np_true) + CRC_LEN
}

/// The vectors of a step reply.
#[derive(Debug, Clone, Copy)]
pub struct ReplyVectors<'a> {
    /// The measurement (`meascur`).
    pub y: &'a [f64],
    /// The parameters `makeSimStep` wrote (`pcur`).
    pub p: &'a [f64],
    /// The true states, if the plant has them.
    pub x_true: Option<&'a [f64]>,
    /// The true parameters, if the plant has them.
    pub p_true: Option<&'a [f64]>,
}

/// Writes a step reply to the request `request` into `buf`; returns its length. Panics if
/// `buf` is shorter than [`step_reply_len`].
///
/// # Real-time
/// Byte copies into `buf` and the checksum; no allocation.
pub fn encode_step_reply(
    buf: &mut [u8],
    request: &Header,
    head: &StepReplyHead,
    v: &ReplyVectors<'_>,
) -> usize {
    let mut flags = head.flags & !(HAS_TRUE_STATES | HAS_TRUE_PARAMETERS);
    if v.x_true.is_some() {
        flags |= HAS_TRUE_STATES;
    }
    if v.p_true.is_some() {
        flags |= HAS_TRUE_PARAMETERS;
    }
    let xt = v.x_true.unwrap_or(&[]);
    let pt = v.p_true.unwrap_or(&[]);
    let mut w = W { buf, at: 0 };
    w.header(&request.reply(Kind::StepReply));
    w.u64(head.plant_recv_ns);
    w.u64(head.plant_send_ns);
    w.u32(head.status as u32);
    w.u32(flags);
    w.u32(v.y.len() as u32);
    w.u32(v.p.len() as u32);
    w.u32(xt.len() as u32);
    w.u32(pt.len() as u32);
    w.f64s(v.y);
    w.f64s(v.p);
    w.f64s(xt);
    w.f64s(pt);
    w.finish()
}

/// A step reply checked by [`decode`] and by its counts, read in place.
#[derive(Debug, Clone, Copy)]
pub struct StepReply<'a> {
    bytes: &'a [u8],
    /// The fixed fields.
    pub head: StepReplyHead,
    ny: usize,
    np: usize,
    nx_true: usize,
    np_true: usize,
}

impl<'a> StepReply<'a> {
    /// Reads the body of a step reply whose header [`decode`] accepted, expecting `ny`
    /// measurements and `np` parameters; the true values may be absent, and when present
    /// must count `nx` and `np`.
    ///
    /// # Real-time
    /// Reads a few fields; no allocation.
    pub fn parse(datagram: &'a [u8], ny: usize, np: usize, nx: usize) -> Result<Self, DecodeError> {
        let short = DecodeError::WrongSize {
            expected: step_reply_len(ny, np, 0, 0),
            got: datagram.len(),
        };
        if datagram.len() < STEP_REPLY_HEAD_LEN + CRC_LEN {
            return Err(short);
        }
        let head = StepReplyHead {
            plant_recv_ns: u64_at(datagram, HEADER_LEN),
            plant_send_ns: u64_at(datagram, HEADER_LEN + 8),
            status: u32_at(datagram, HEADER_LEN + 16) as i32,
            flags: u32_at(datagram, HEADER_LEN + 20),
        };
        let counts = [
            u32_at(datagram, HEADER_LEN + 24) as usize,
            u32_at(datagram, HEADER_LEN + 28) as usize,
            u32_at(datagram, HEADER_LEN + 32) as usize,
            u32_at(datagram, HEADER_LEN + 36) as usize,
        ];
        let [gy, gp, gxt, gpt] = counts;
        let xt_ok = gxt == 0 && head.flags & HAS_TRUE_STATES == 0
            || gxt == nx && head.flags & HAS_TRUE_STATES != 0;
        let pt_ok = gpt == 0 && head.flags & HAS_TRUE_PARAMETERS == 0
            || gpt == np && head.flags & HAS_TRUE_PARAMETERS != 0;
        let expected = step_reply_len(ny, np, gxt, gpt);
        if gy != ny || gp != np || !xt_ok || !pt_ok || datagram.len() != expected {
            return Err(DecodeError::WrongSize {
                expected: step_reply_len(ny, np, gxt.min(nx), gpt.min(np)),
                got: datagram.len(),
            });
        }
        Ok(StepReply {
            bytes: datagram,
            head,
            ny,
            np,
            nx_true: gxt,
            np_true: gpt,
        })
    }

    fn read(&self, first: usize, out: &mut [f64]) {
        for (i, x) in out.iter_mut().enumerate() {
            *x = f64_at(self.bytes, STEP_REPLY_HEAD_LEN + 8 * (first + i));
        }
    }

    /// Copies the measurement into `y` (of length ny).
    ///
    /// # Real-time
    /// Byte copies; no allocation.
    pub fn y_into(&self, y: &mut [f64]) {
        self.read(0, &mut y[..self.ny]);
    }

    /// Copies the parameters into `p` (of length np).
    ///
    /// # Real-time
    /// Byte copies; no allocation.
    pub fn p_into(&self, p: &mut [f64]) {
        self.read(self.ny, &mut p[..self.np]);
    }

    /// Copies the true states into `x` when the reply has them; returns whether it did.
    ///
    /// # Real-time
    /// Byte copies; no allocation.
    pub fn x_true_into(&self, x: &mut [f64]) -> bool {
        if self.nx_true == 0 && self.head.flags & HAS_TRUE_STATES == 0 {
            return false;
        }
        self.read(self.ny + self.np, &mut x[..self.nx_true]);
        true
    }

    /// Copies the true parameters into `p` when the reply has them; returns whether it did.
    ///
    /// # Real-time
    /// Byte copies; no allocation.
    pub fn p_true_into(&self, p: &mut [f64]) -> bool {
        if self.np_true == 0 && self.head.flags & HAS_TRUE_PARAMETERS == 0 {
            return false;
        }
        self.read(self.ny + self.np + self.nx_true, &mut p[..self.np_true]);
        true
    }
}

/// The counts of a run, as each side sees them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Inputs (controls).
    pub nu: u32,
    /// Outputs (measurements).
    pub ny: u32,
    /// States.
    pub nx: u32,
    /// Parameters.
    pub np: u32,
}

/// Executive to plant, sequence number 0: a new run.
///
/// | offset | type | field |
/// |---|---|---|
/// | 40 | u32 × 4 | the executive's nu, ny, nx, np |
/// | 56 | u32 | flags: bit 0, send the true values with each reply |
/// | 60 | u32 | reserved, 0 |
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    /// The executive's counts (from its model).
    pub counts: Counts,
    /// Whether the executive wants the true states and parameters in each reply.
    pub want_true_values: bool,
}

/// Bytes of a [`Hello`].
pub const HELLO_LEN: usize = HEADER_LEN + 24 + CRC_LEN;

impl Hello {
    /// Writes the hello into `buf` (at least [`HELLO_LEN`] bytes); returns its length.
    pub fn encode(&self, buf: &mut [u8], h: &Header) -> usize {
        let mut w = W { buf, at: 0 };
        w.header(&Header {
            kind: Kind::Hello,
            ..*h
        });
        let c = self.counts;
        for v in [c.nu, c.ny, c.nx, c.np] {
            w.u32(v);
        }
        w.u32(self.want_true_values as u32);
        w.u32(0);
        w.finish()
    }

    /// Reads a hello checked by [`decode`].
    pub fn parse(datagram: &[u8]) -> Result<Self, DecodeError> {
        if datagram.len() != HELLO_LEN {
            return Err(DecodeError::WrongSize {
                expected: HELLO_LEN,
                got: datagram.len(),
            });
        }
        let r = |i: usize| u32_at(datagram, HEADER_LEN + 4 * i);
        Ok(Hello {
            counts: Counts {
                nu: r(0),
                ny: r(1),
                nx: r(2),
                np: r(3),
            },
            want_true_values: r(4) & 1 != 0,
        })
    }
}

/// The status of a [`HelloReply`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum HelloStatus {
    /// The plant is set up and has taken no step yet.
    Ok = 0,
    /// The plant could not create or initialize its simulation.
    CreateFailed = 1,
    /// The plant serves another executive's run.
    Busy = 2,
}

/// Plant to executive, sequence number 0: the plant's counts, whether it has true values,
/// and optionally its input and output names.
///
/// | offset | type | field |
/// |---|---|---|
/// | 40 | i32 | status ([`HelloStatus`]) |
/// | 44 | u32 × 4 | the plant's nu, ny, nx, np |
/// | 60 | u32 | flags: [`HAS_TRUE_STATES`], [`HAS_TRUE_PARAMETERS`] |
/// | 64 | u32 | number of names: 0, or nu + ny (inputs, then outputs) |
/// | 68 | (u8 length, bytes) × names | each name, at most 255 bytes of UTF-8 |
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HelloReply {
    /// Whether the plant is ready.
    pub status: HelloStatus,
    /// The plant's counts. A plant that takes any nu and ny echoes the executive's.
    pub counts: Counts,
    /// [`HAS_TRUE_STATES`] and [`HAS_TRUE_PARAMETERS`]: what its step replies will carry.
    pub flags: u32,
    /// Empty, or the input names then the output names.
    pub names: Vec<String>,
}

impl HelloReply {
    /// Bytes of the encoded reply.
    pub fn len(&self) -> usize {
        HEADER_LEN
            + 28
            + self
                .names
                .iter()
                .map(|n| 1 + n.len().min(MAX_NAME_LEN))
                .sum::<usize>()
            + CRC_LEN
    }

    /// Always false: a reply has a header.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Writes the reply to `request` into `buf` (at least [`HelloReply::len`] bytes); returns
    /// its length. Names longer than [`MAX_NAME_LEN`] bytes are cut.
    pub fn encode(&self, buf: &mut [u8], request: &Header) -> usize {
        let mut w = W { buf, at: 0 };
        w.header(&request.reply(Kind::HelloReply));
        w.u32(self.status as i32 as u32);
        let c = self.counts;
        for v in [c.nu, c.ny, c.nx, c.np] {
            w.u32(v);
        }
        w.u32(self.flags);
        w.u32(self.names.len() as u32);
        for n in &self.names {
            let b = &n.as_bytes()[..n.len().min(MAX_NAME_LEN)];
            w.bytes(&[b.len() as u8]);
            w.bytes(b);
        }
        w.finish()
    }

    /// Reads a reply checked by [`decode`].
    pub fn parse(datagram: &[u8]) -> Result<Self, DecodeError> {
        let min = HEADER_LEN + 28 + CRC_LEN;
        let short = |expected| DecodeError::WrongSize {
            expected,
            got: datagram.len(),
        };
        if datagram.len() < min {
            return Err(short(min));
        }
        let r = |i: usize| u32_at(datagram, HEADER_LEN + 4 * i);
        let status = match r(0) as i32 {
            0 => HelloStatus::Ok,
            1 => HelloStatus::CreateFailed,
            _ => HelloStatus::Busy,
        };
        let counts = Counts {
            nu: r(1),
            ny: r(2),
            nx: r(3),
            np: r(4),
        };
        let n = r(6) as usize;
        let end = datagram.len() - CRC_LEN;
        let mut at = HEADER_LEN + 28;
        let mut names = Vec::with_capacity(n.min(end));
        for _ in 0..n {
            if at >= end {
                return Err(short(at + 1 + CRC_LEN));
            }
            let len = datagram[at] as usize;
            if at + 1 + len > end {
                return Err(short(at + 1 + len + CRC_LEN));
            }
            names.push(String::from_utf8_lossy(&datagram[at + 1..at + 1 + len]).into_owned());
            at += 1 + len;
        }
        if at != end {
            return Err(short(at + CRC_LEN));
        }
        Ok(HelloReply {
            status,
            counts,
            flags: r(5),
            names,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn step_round_trip_and_layout() {
        let h = Header::new(Kind::Step, 7, 3, 4, 99);
        let mut buf = [0u8; 128];
        let n = encode_step(&mut buf, &h, &[1.5, -2.0]);
        assert_eq!(n, step_len(2));
        assert_eq!(&buf[0..4], b"EMBU");
        assert_eq!(u16_at(&buf, 4), VERSION);
        assert_eq!(u64_at(&buf, 8), 7);
        assert_eq!(f64_at(&buf, STEP_HEAD_LEN + 8), -2.0);
        assert_eq!(decode(&buf[..n]), Ok(h));
        let mut u = [0.0; 2];
        decode_step(&buf[..n], &mut u).unwrap();
        assert_eq!(u, [1.5, -2.0]);
        let mut u3 = [0.0; 3];
        assert!(decode_step(&buf[..n], &mut u3).is_err());
    }

    #[test]
    fn every_flipped_bit_is_a_checksum_mismatch() {
        let h = Header::new(Kind::Step, 1, 2, 3, 4);
        let mut buf = [0u8; 64];
        let n = encode_step(&mut buf, &h, &[0.25]);
        for i in 0..n {
            for bit in 0..8 {
                let mut b = buf;
                b[i] ^= 1 << bit;
                assert_eq!(
                    decode(&b[..n]),
                    Err(DecodeError::BadChecksum),
                    "byte {i} bit {bit}"
                );
            }
        }
    }

    #[test]
    fn reply_round_trip_with_and_without_true_values() {
        let req = Header::new(Kind::Step, 5, 0, 1, 10);
        let head = StepReplyHead {
            plant_recv_ns: 100,
            plant_send_ns: 130,
            status: 0,
            flags: 0,
        };
        let mut buf = [0u8; 256];
        let v = ReplyVectors {
            y: &[1.0, 2.0],
            p: &[3.0],
            x_true: Some(&[4.0, 5.0, 6.0]),
            p_true: Some(&[7.0]),
        };
        let n = encode_step_reply(&mut buf, &req, &head, &v);
        assert_eq!(n, step_reply_len(2, 1, 3, 1));
        let h = decode(&buf[..n]).unwrap();
        assert_eq!(h.kind, Kind::StepReply);
        assert_eq!((h.run_id, h.seq, h.send_ns), (5, 1, 10));
        let r = StepReply::parse(&buf[..n], 2, 1, 3).unwrap();
        assert_eq!(r.head.plant_ns(), 30);
        let (mut y, mut p, mut x, mut pt) = ([0.0; 2], [0.0; 1], [0.0; 3], [0.0; 1]);
        r.y_into(&mut y);
        r.p_into(&mut p);
        assert!(r.x_true_into(&mut x));
        assert!(r.p_true_into(&mut pt));
        assert_eq!((y, p, x, pt), ([1.0, 2.0], [3.0], [4.0, 5.0, 6.0], [7.0]));
        // Wrong counts: refused.
        assert!(StepReply::parse(&buf[..n], 3, 1, 3).is_err());
        assert!(StepReply::parse(&buf[..n], 2, 1, 2).is_err());
        let v = ReplyVectors {
            x_true: None,
            p_true: None,
            ..v
        };
        let n = encode_step_reply(&mut buf, &req, &head, &v);
        let r = StepReply::parse(&buf[..n], 2, 1, 3).unwrap();
        assert!(!r.x_true_into(&mut x));
    }

    #[test]
    fn hello_and_reply_round_trip() {
        let h = Header::new(Kind::Hello, 9, 0, 0, 1);
        let hello = Hello {
            counts: Counts {
                nu: 1,
                ny: 2,
                nx: 3,
                np: 4,
            },
            want_true_values: true,
        };
        let mut buf = [0u8; 512];
        let n = hello.encode(&mut buf, &h);
        assert_eq!(n, HELLO_LEN);
        assert_eq!(decode(&buf[..n]).unwrap().kind, Kind::Hello);
        assert_eq!(Hello::parse(&buf[..n]), Ok(hello));
        let reply = HelloReply {
            status: HelloStatus::Ok,
            counts: hello.counts,
            flags: HAS_TRUE_STATES,
            names: vec!["force".into(), "pos".into(), "angle".into()],
        };
        let n = reply.encode(&mut buf, &h);
        assert_eq!(n, reply.len());
        assert_eq!(decode(&buf[..n]).unwrap().kind, Kind::HelloReply);
        assert_eq!(HelloReply::parse(&buf[..n]), Ok(reply));
    }

    #[test]
    fn a_probe_is_the_header_alone() {
        let h = Header::new(Kind::Probe, 3, 0, 9, 77);
        let mut buf = [0u8; PROBE_LEN];
        let n = encode_header_only(&mut buf, &h);
        assert_eq!(n, PROBE_LEN);
        assert_eq!(decode(&buf[..n]), Ok(h));
        let n = encode_header_only(&mut buf, &h.reply(Kind::ProbeReply));
        assert_eq!(
            decode(&buf[..n]).map(|r| (r.kind, r.seq)),
            Ok((Kind::ProbeReply, 9))
        );
    }

    #[test]
    fn another_version_is_named() {
        let h = Header {
            version: 2,
            ..Header::new(Kind::Step, 1, 0, 1, 0)
        };
        let mut buf = [0u8; 64];
        let n = encode_step(&mut buf, &h, &[]);
        assert_eq!(decode(&buf[..n]), Err(DecodeError::WrongVersion(2)));
        assert_eq!(peek_version(&buf[..n]), Some(2));
    }
}
