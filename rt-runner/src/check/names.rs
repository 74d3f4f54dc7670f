//! The name functions' test and the name rules (specification 5.2).

use std::fmt::Write as _;

use rt_core::plugin::{Handle, NameFnRef};

use super::render::plural;
use super::verdict::Verdict::{Fail, Pass, Skip};
use super::verdict::{need, Verdict};
use super::worker::Worker;

/// The longest name the test reads.
const NAME_MAXLEN: usize = 1 << 16;
/// Names read per name function, at most.
const NAME_LIMIT: usize = 10_000;

/// Tests a name function (every index with a 256-byte buffer), then its rule line.
pub(super) fn test_names(
    w: &mut Worker,
    symbol: &'static str,
    f: Option<NameFnRef>,
    handle: Handle,
    count: (Option<usize>, &str),
) {
    let ready = need(&[count]).and_then(|n| {
        if n[0] == 0 {
            Err(format!("{} returned 0: no index to ask for", count.1))
        } else {
            Ok(n[0])
        }
    });
    let mut first: Option<Vec<u8>> = None;
    let not_called = ready.as_ref().err().cloned();
    let passed = w.run(symbol, f.is_some(), ready, |_, n| {
        let Some(f) = f else {
            return Skip(format!("{symbol} is absent"));
        };
        let mut empty = 0;
        for i in 0..n.min(NAME_LIMIT) {
            let mut r = f.call(handle, i, 256);
            if r.rc == 0 && !r.overran {
                if let Some(req) = r.reqlen.filter(|&q| q > 256 && q <= NAME_MAXLEN) {
                    r = f.call(handle, i, req);
                }
            }
            if r.rc != 0 {
                return Fail(format!("code {} for index {i}", r.rc));
            }
            if r.overran {
                return Fail(format!("index {i}: wrote past maxlen"));
            }
            if !r.terminated {
                return Fail(format!("index {i}: no terminating NUL within maxlen"));
            }
            if r.text.is_empty() {
                empty += 1;
            }
            if i == 0 {
                first = Some(r.text);
            }
        }
        let mut t = plural(n.min(NAME_LIMIT), "name", "names");
        if empty > 0 {
            let _ = write!(t, ", {empty} empty");
        }
        if n > NAME_LIMIT {
            let _ = write!(t, ", the first {NAME_LIMIT} of {n} read");
        }
        Pass(t)
    });
    if f.is_none() {
        return;
    }
    let label = format!("name rules, {symbol}():");
    w.rule(&label, |w| match (passed, f, first, not_called) {
        (true, Some(f), Some(full), _) => {
            w.call(symbol);
            name_rules(f, handle, &full)
        }
        (_, _, _, Some(reason)) => Skip(reason),
        _ => Skip(format!("{symbol} failed")),
    });
}

/// Specification 5.2 on index 0, whose full name is `full`.
fn name_rules(f: NameFnRef, handle: Handle, full: &[u8]) -> Verdict {
    let len = full.len();
    let want = len + 1;
    let reqlen = |r: &rt_core::plugin::RawName, maxlen: usize| -> Option<String> {
        match r.reqlen {
            Some(q) if q == want => None,
            Some(q) => Some(format!("maxlen {maxlen}: reqlen {q}, expected {want}")),
            None => Some(format!("maxlen {maxlen}: reqlen not written")),
        }
    };
    // maxlen 0: nothing written.
    let r = f.call(handle, 0, 0);
    if r.overran {
        return Fail("maxlen 0: the buffer was written".into());
    }
    if r.rc != 0 {
        return Fail(format!("maxlen 0: code {}", r.rc));
    }
    if let Some(e) = reqlen(&r, 0) {
        return Fail(e);
    }
    // An exact fit.
    let r = f.call(handle, 0, want);
    if r.rc != 0 {
        return Fail(format!("maxlen {want}: code {}", r.rc));
    }
    if r.overran || !r.terminated || r.text != full {
        return Fail(format!(
            "maxlen {want}: the name does not come back whole with its NUL"
        ));
    }
    if let Some(e) = reqlen(&r, want) {
        return Fail(e);
    }
    // Truncation.
    let mut checked = vec!["maxlen 0 untouched".to_string()];
    let mut small = vec![1];
    if want / 2 > 1 {
        small.insert(0, want / 2);
    }
    for m in small {
        let r = f.call(handle, 0, m);
        if r.overran {
            return Fail(format!("maxlen {m}: wrote past maxlen"));
        }
        if r.rc != 0 {
            return Fail(format!(
                "maxlen {m}: code {} (truncation is no failure)",
                r.rc
            ));
        }
        if !r.terminated {
            return Fail(format!("maxlen {m}: no terminating NUL within maxlen"));
        }
        if !full.starts_with(&r.text) {
            return Fail(format!("maxlen {m}: the truncated name is not a prefix"));
        }
        if let Some(e) = reqlen(&r, m) {
            return Fail(e);
        }
        checked.push(format!("maxlen {m} truncated to {} bytes", r.text.len()));
    }
    if len == 0 {
        checked.push("empty name: no truncation to check".into());
    }
    checked.push(format!("reqlen {want}"));
    Pass(checked.join(", "))
}
