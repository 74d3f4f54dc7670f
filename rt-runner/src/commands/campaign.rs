//! `rt-runner campaign FILE.toml [--jobs N] [--out DIR] [--retry-failed]`.

use std::path::{Path, PathBuf};

use crate::cli::console;
use crate::cli::exit::{Exit, ExitCode};
use crate::config::{self, Overrides};

/// Run a campaign: a base run file × plugin sets × scenarios × seeds.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file.
    file: PathBuf,
    /// Parallel free-run runs (default: the campaign file's `jobs`; realtime runs one at a time).
    #[arg(long)]
    jobs: Option<usize>,
    /// The campaign folder (default: `runs/campaigns/<name>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the runs that failed before again.
    #[arg(long)]
    retry_failed: bool,
}

/// The run-file check for expanded runs: `rt-runner run`'s own parser.
pub fn validate(path: &Path, text: &str) -> Result<(), String> {
    config::parse(path, text, &Overrides::default())
        .map(|_| ())
        .map_err(|e| e.0)
}

fn config_error(e: impl std::fmt::Display) -> Exit {
    Exit::new(ExitCode::Config, e.to_string())
}

/// Runs the subcommand.
pub fn main(a: &Args, argv: &[String]) -> Result<String, Exit> {
    let c = rt_offline::campaign::load(&a.file).map_err(config_error)?;
    if a.jobs == Some(0) {
        return Err(Exit::new(ExitCode::Usage, "--jobs: must be at least 1"));
    }
    let exe = std::env::current_exe().map_err(|e| {
        Exit::new(
            ExitCode::Config,
            format!("cannot find rt-runner itself: {e}"),
        )
    })?;
    let hint = argv
        .iter()
        .filter(|s| s.as_str() != "--retry-failed")
        .cloned()
        .collect::<Vec<_>>()
        .join(" ");
    let opts = rt_offline::exec::Options {
        jobs: a.jobs,
        out: a.out.clone(),
        retry_failed: a.retry_failed,
        exe,
        validate: &validate,
        resume_hint: hint.clone(),
    };
    let outcome = rt_offline::exec::execute(&c, &opts).map_err(config_error)?;
    let text = outcome.summary(&hint);
    if outcome.interrupted + outcome.not_started > 0 {
        console::out(&text)?;
        // 128 + SIGINT, as a shell reports a job stopped by Ctrl-C.
        Err(Exit::new(
            ExitCode::Crash(2),
            format!("campaign interrupted; resume with: {hint}"),
        ))
    } else if outcome.failed > 0 {
        console::out(&text)?;
        Err(Exit::new(
            ExitCode::Failed,
            format!("{} of {} runs failed", outcome.failed, outcome.total),
        ))
    } else {
        Ok(text)
    }
}
