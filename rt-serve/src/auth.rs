//! The token and the tickets.
//!
//! With a token configured, every API request but `/health` carries `Authorization: Bearer
//! TOKEN`, compared in constant time. A browser cannot send that header when it opens a
//! WebSocket or follows a link, so an authenticated `POST /api/v1/tickets` hands out
//! tickets: a `live` ticket opens one WebSocket once (within 30 s); a `view` ticket reads
//! one run's files under `/api/v1/view/TICKET/NAME` for 10 minutes, so that the relative
//! links of `report.html` work.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use subtle::ConstantTimeEq;

/// Whether `given` equals `token`, in time that depends only on their lengths.
pub fn token_matches(token: &str, given: &str) -> bool {
    bool::from(token.as_bytes().ct_eq(given.as_bytes()))
}

/// The token of an `Authorization: Bearer TOKEN` header value.
pub fn bearer(header: &str) -> Option<&str> {
    let (scheme, rest) = header.split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| rest.trim())
}

/// What a ticket allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TicketKind {
    /// Opening `/runs/{id}/live` once.
    Live,
    /// Reading the files of one run under `/view/`.
    View,
}

impl TicketKind {
    fn lifetime(self) -> Duration {
        match self {
            TicketKind::Live => Duration::from_secs(30),
            TicketKind::View => Duration::from_secs(600),
        }
    }
}

struct Ticket {
    kind: TicketKind,
    run: String,
    expires: Instant,
}

/// The tickets handed out and not yet used or expired (at most 1024).
#[derive(Default)]
pub struct Tickets {
    map: Mutex<HashMap<String, Ticket>>,
}

impl Tickets {
    /// A new ticket of `kind` for run `run`; the oldest are dropped past 1024.
    pub fn issue(&self, kind: TicketKind, run: &str) -> (String, u64) {
        let id = random_hex(16);
        let now = Instant::now();
        let mut map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        map.retain(|_, t| t.expires > now);
        if map.len() >= 1024 {
            if let Some(oldest) = map
                .iter()
                .min_by_key(|(_, t)| t.expires)
                .map(|(k, _)| k.clone())
            {
                map.remove(&oldest);
            }
        }
        map.insert(
            id.clone(),
            Ticket {
                kind,
                run: run.to_string(),
                expires: now + kind.lifetime(),
            },
        );
        (id, kind.lifetime().as_secs())
    }

    /// Whether `ticket` is a live ticket for `run`: it is used up then.
    pub fn take_live(&self, ticket: &str, run: &str) -> bool {
        let mut map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        let ok = matches!(map.get(ticket), Some(t) if t.kind == TicketKind::Live && t.run == run && t.expires > Instant::now());
        if ok {
            map.remove(ticket);
        }
        ok
    }

    /// The run a view ticket reads, while it is valid.
    pub fn view_run(&self, ticket: &str) -> Option<String> {
        let map = self.map.lock().unwrap_or_else(|p| p.into_inner());
        map.get(ticket)
            .filter(|t| t.kind == TicketKind::View && t.expires > Instant::now())
            .map(|t| t.run.clone())
    }
}

/// `n` random bytes from the kernel as hex.
pub fn random_hex(n: usize) -> String {
    let mut buf = vec![0u8; n];
    let read = std::fs::File::open("/dev/urandom")
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut buf));
    if read.is_err() {
        // No /dev/urandom: the clock's nanoseconds through a hash still differ per call.
        use std::hash::{BuildHasher, Hasher};
        for chunk in buf.chunks_mut(8) {
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_u128(Instant::now().elapsed().as_nanos());
            let v = h.finish().to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
    }
    buf.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_and_tickets() {
        assert!(token_matches("s3cret", "s3cret"));
        assert!(!token_matches("s3cret", "s3cres"));
        assert!(!token_matches("s3cret", "s3cret "));
        assert_eq!(bearer("Bearer abc"), Some("abc"));
        assert_eq!(bearer("Basic abc"), None);
        let t = Tickets::default();
        let (live, _) = t.issue(TicketKind::Live, "r1");
        assert!(!t.take_live(&live, "r2"));
        assert!(t.take_live(&live, "r1"));
        assert!(!t.take_live(&live, "r1"), "a live ticket is used once");
        let (view, _) = t.issue(TicketKind::View, "r1");
        assert_eq!(t.view_run(&view).as_deref(), Some("r1"));
        assert!(!t.take_live(&view, "r1"));
    }
}
