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
    let text = if a.json {
        serde_json::to_string_pretty(&r).expect("the checks serialise") + "\n"
    } else {
        lines(&r)
    };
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
