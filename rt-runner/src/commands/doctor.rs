//! `rt-runner doctor [--cpu N] [--json]`: is this target ready for a control cycle, and what
//! to change. The checks are [`crate::check::readiness`]; this module parses the arguments and
//! prints one line per check and the verdict, or the same fields as JSON.

use std::path::PathBuf;
use std::time::Duration;

use crate::check::readiness::{self, Options, Readiness, Status};
use crate::cli::exit::{Exit, ExitCode};
use crate::run::host::Host;

/// The arguments of `rt-runner doctor`.
#[derive(Debug, Clone, clap::Args)]
pub struct DoctorArgs {
    /// The RT CPU to check (default: the last online CPU, which `rt-runner run` also picks).
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Print the checks as JSON (the same fields as the lines).
    #[arg(long)]
    pub json: bool,
    /// Check against this RT priority's rtprio limit.
    #[arg(long, default_value_t = 80)]
    pub priority: u64,
    /// How long to sample the host's steal time, in ms (0: no sample).
    #[arg(long, default_value_t = 1000)]
    pub sample_ms: u64,
    /// Read the machine's files (/proc, /sys, /dev) under this folder instead of / (a copy
    /// of another machine's, or a test's fixture tree).
    #[arg(long, default_value = "/")]
    pub root: PathBuf,
    /// Also check the route to a plant over UDP, `HOST:PORT` (`rt-runner plant serve`): the
    /// round trip of `--probes` probes (text output only).
    #[arg(long, conflicts_with = "json")]
    pub peer: Option<String>,
    /// Probes sent to `--peer`.
    #[arg(long, default_value_t = 1000)]
    pub probes: u64,
}

/// The `io peer` line of `--peer`, and whether the peer answered.
fn peer_line(peer: &str, probes: u64) -> (String, bool) {
    match crate::netio::probe(peer, probes, Duration::from_millis(100)) {
        Ok(p) if p.received > 0 => {
            let us = |ns: u64| ns as f64 / 1000.0;
            (
                format!(
                    "{:<5} {:<22} {peer}: {} of {} probes answered, round trip min {:.1} p50 {:.1} p99 {:.1} max {:.1} us\n",
                    if p.received == p.sent { "ok" } else { "warn" },
                    "io peer",
                    p.received,
                    p.sent,
                    us(p.rtt.min_ns),
                    us(p.rtt.p50_ns),
                    us(p.rtt.p99_ns),
                    us(p.rtt.max_ns)
                ),
                true,
            )
        }
        Ok(p) => (
            format!(
                "{:<5} {:<22} {peer}: none of {} probes answered within 100 ms; fix: start rt-runner plant serve there, and check the address, the port and any firewall\n",
                "fail", "io peer", p.sent
            ),
            false,
        ),
        Err(e) => (format!("{:<5} {:<22} {peer}: {e}\n", "fail", "io peer"), false),
    }
}

/// Runs the checks; exit status 0 when nothing fails (warnings included), 1 when something
/// must change, 2 for a CPU that is not online.
pub fn main(a: &DoctorArgs) -> Result<String, Exit> {
    let host = Host::new(&a.root);
    let r = readiness::check(
        &host,
        &Options {
            cpu: a.cpu,
            steal_sample: Duration::from_millis(a.sample_ms),
            priority: a.priority,
        },
    )
    .map_err(|e| Exit::new(ExitCode::Usage, e))?;
    let mut text = if a.json {
        serde_json::to_string_pretty(&r).expect("the checks serialise") + "\n"
    } else {
        lines(&r)
    };
    if let Some(peer) = &a.peer {
        let (line, answered) = peer_line(peer, a.probes.max(1));
        text.push_str(&line);
        if !answered && r.verdict.status != Status::Fail {
            crate::cli::console::out(&text)?;
            return Err(Exit::new(
                ExitCode::Failed,
                format!("doctor: no answer from the peer {peer}"),
            ));
        }
    }
    if r.verdict.status == Status::Fail {
        // The report is the output; the status says "not ready".
        crate::cli::console::out(&text)?;
        return Err(Exit::new(
            ExitCode::Failed,
            format!(
                "doctor: {} check{} failed",
                r.verdict.fail,
                if r.verdict.fail == 1 { "" } else { "s" }
            ),
        ));
    }
    Ok(text)
}

/// One line per check (`status  name  what was read (from where); fix: ...`), then the
/// verdict.
pub fn lines(r: &Readiness) -> String {
    let mut s = String::new();
    for c in &r.checks {
        s.push_str(&format!(
            "{:<5} {:<22} {} ({})",
            c.status.word(),
            c.name,
            c.read,
            c.from.join(", ")
        ));
        if let Some(f) = &c.fix {
            s.push_str(&format!("; fix: {f}"));
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "{:<5} {:<22} {}\n",
        r.verdict.status.word(),
        "verdict",
        r.verdict.text
    ));
    s
}
