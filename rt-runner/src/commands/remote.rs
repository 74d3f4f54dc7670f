//! `rt-runner remote URL ...`: operate a target's service from a host (the client is in the
//! `rt-serve` crate).

use std::path::PathBuf;

use crate::cli::exit::{Exit, ExitCode};
use rt_serve::remote::{Client, RemoteCommand};

/// Operate a target's `rt-runner serve` from this host.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The service: http://HOST:PORT or https://HOST:PORT.
    pub url: String,
    /// A file holding the token (default: the RT_RUNNER_TOKEN environment variable).
    #[arg(long, global = true)]
    pub token_file: Option<PathBuf>,
    /// For HTTPS: a PEM file of the certificates to trust (the target's own).
    #[arg(long, global = true)]
    pub ca_file: Option<PathBuf>,
    /// What to do.
    #[command(subcommand)]
    pub command: Sub,
}

/// The remote subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Sub {
    /// The target: version, CPUs, doctor verdict, the current run.
    Status,
    /// The run folders on the target.
    Runs,
    /// Start a run: a local run file goes up as a bundle when the service takes uploads;
    /// otherwise FILE is a path under the target's root.
    Start {
        /// The run file.
        file: PathBuf,
        /// Watch the run after starting it.
        #[arg(long)]
        watch: bool,
        /// Override cycle.steps.
        #[arg(long)]
        steps: Option<u64>,
        /// Override cycle.period_us.
        #[arg(long)]
        period_us: Option<u64>,
    },
    /// A live status line until the run ends (Ctrl-C leaves the run running).
    Watch {
        /// The run's id.
        id: String,
    },
    /// Change parameters the run file allows: optimizer.parameters.q_cart_pos=200 ...
    Set {
        /// The run's id.
        id: String,
        /// NAME=VALUE, one or more.
        #[arg(required = true)]
        changes: Vec<String>,
    },
    /// Stop a run at the next cycle boundary.
    Stop {
        /// The run's id.
        id: String,
    },
    /// Download a run folder and extract it into DIR/ID.
    Fetch {
        /// The run's id.
        id: String,
        /// The folder to put it in.
        #[arg(long, default_value = ".")]
        out: PathBuf,
    },
}

/// Runs the remote command.
pub fn main(a: &Args) -> Result<String, Exit> {
    let token = match &a.token_file {
        Some(p) => Some(rt_serve::read_token_file(p).map_err(|e| Exit::new(ExitCode::Usage, e))?),
        None => std::env::var("RT_RUNNER_TOKEN")
            .ok()
            .map(|t| t.trim_end().to_string())
            .filter(|t| !t.is_empty()),
    };
    let cmd = match &a.command {
        Sub::Status => RemoteCommand::Status,
        Sub::Runs => RemoteCommand::Runs,
        Sub::Start {
            file,
            watch,
            steps,
            period_us,
        } => RemoteCommand::Start {
            file: file.clone(),
            watch: *watch,
            steps: *steps,
            period_us: *period_us,
        },
        Sub::Watch { id } => RemoteCommand::Watch { id: id.clone() },
        Sub::Set { id, changes } => RemoteCommand::Set {
            id: id.clone(),
            changes: changes.clone(),
        },
        Sub::Stop { id } => RemoteCommand::Stop { id: id.clone() },
        Sub::Fetch { id, out } => RemoteCommand::Fetch {
            id: id.clone(),
            out: out.clone(),
        },
    };
    let fail = |e: rt_serve::remote::RemoteError| {
        let code = if e.status == 2 {
            ExitCode::Usage
        } else {
            ExitCode::Failed
        };
        Exit::new(code, e.message)
    };
    let client = Client::new(&a.url, token, a.ca_file.as_deref()).map_err(fail)?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    rt_serve::remote::run(&client, &cmd, &mut out).map_err(fail)?;
    Ok(String::new())
}
