//! The `rt-runner` binary: GEMS's command line (`-h`, `-?`, `-r`, `-t`) and the subcommands
//! (`run`, `report`, `check`, `bench`; the offline `campaign` and `db` in `commands/`).
#![forbid(unsafe_code)]

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use rt_runner::cli::console;
use rt_runner::cli::exit::{Exit, ExitCode};
use rt_runner::cli::gems::{self, GemsCommand};
use rt_runner::config::Overrides;

/// Real-time executive for EMBOCON plugins (Model, Optimizer, Observer, SimulationApplication).
///
/// GEMS 0.32's command line also works (below); `rt-runner -h` prints GEMS's usage.
#[derive(Debug, Parser)]
#[command(
    name = "rt-runner",
    version,
    after_help = "GEMS 0.32's forms (rt-runner -h or -? prints their usage):
  rt-runner -r model opt obs sim steps
  rt-runner -r optmodel obsmodel opt obs sim steps
  rt-runner -t model opt obs sim [nu ny]
  rt-runner -t optmodel obsmodel opt obs sim [nu ny]
  rt-runner -t 0 model | -t 1 opt | -t 2 obs | -t 3 sim nu ny

At the top level -h is GEMS's usage, not a summary of this help. The help of a command:
rt-runner help COMMAND, or rt-runner COMMAND --help."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a periodic, real-time run from a TOML run file (see config/*.toml).
    Run(RunArgs),
    /// Rebuild report.json, the summary, the plots and report.html from a run folder.
    Report(rt_runner::report::command::ReportArgs),
    /// Connection test: call every function of the given libraries (GEMS's -t).
    Check(rt_runner::check::CheckArgs),
    /// Wake-up latency of the executive's own cycle, with cyclictest's options and output.
    Bench(rt_runner::bench::BenchArgs),
    /// Run a campaign: a base run file x plugin sets x scenarios x seeds, into a results database.
    Campaign(rt_runner::commands::campaign::Args),
    /// The results database (import run folders).
    Db(rt_runner::commands::db::Args),
    /// Compare the sets of a campaign: control KPIs by set x scenario, and compare.html.
    Compare(rt_runner::commands::compare::Args),
    /// Is this machine ready for a control cycle? One line per check, the fix, a verdict.
    Doctor(rt_runner::commands::doctor::DoctorArgs),
    /// Serve a SimulationApplication library or an FMU over UDP (`plant serve`).
    Plant(rt_runner::commands::plant::Args),
    /// A seeded UDP fault proxy: loss, delay, jitter, duplicates, reordering, corruption.
    Netfault(rt_runner::commands::netfault::Args),
    /// The target service: HTTP API, live signals and tuning, web console (see --help).
    Serve(rt_runner::commands::serve::Args),
    /// Operate a target's service from a host: status, runs, start, watch, set, stop, fetch.
    Remote(rt_runner::commands::remote::Args),
}

#[derive(Debug, clap::Args)]
struct RunArgs {
    /// The run file.
    config: PathBuf,
    /// Override cycle.steps.
    #[arg(long, allow_negative_numbers = true)]
    steps: Option<i64>,
    /// Override cycle.period_us (0 = free-run).
    #[arg(long, allow_negative_numbers = true)]
    period_us: Option<i64>,
    /// Override output.dir.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override realtime.cpu.
    #[arg(long, allow_negative_numbers = true)]
    cpu: Option<i64>,
    /// Pin the RT thread to the first CPU of this process's affinity mask (the CPUs a batch
    /// scheduler or taskset gave it) instead of realtime.cpu; the logger takes the next one.
    #[arg(long, conflicts_with = "cpu")]
    cpu_from_affinity: bool,
    /// Override realtime.priority.
    #[arg(long, allow_negative_numbers = true)]
    priority: Option<i32>,
    /// Fail (exit 2, listing every failure) instead of warning when SCHED_FIFO, pinning or
    /// mlockall are not available.
    #[arg(long)]
    require_rt: bool,
    /// Serve the run's control socket at this path (a Unix socket): status, live frames,
    /// tuning of the run file's `[tune]` parameters, stop.
    #[arg(long, value_name = "PATH")]
    control: Option<PathBuf>,
    /// Run even when the estimate of the bytes the run will record exceeds the free space of
    /// the output folder's file system.
    #[arg(long)]
    force: bool,
}

fn main() {
    let argv: Vec<String> = std::env::args().collect();
    let result = dispatch(&argv).and_then(|text| console::out(&text));
    let status = match result {
        Ok(()) => 0,
        Err(e) if e.code == ExitCode::Ok => match console::out(&e.message) {
            Ok(()) => 0,
            Err(_) => 1,
        },
        Err(e) => {
            console::err_line(&format!("rt-runner: {}", e.message.trim_end()));
            e.code.status()
        }
    };
    // A failed write to stdout or stderr anywhere makes the status 1; the line that says so
    // goes to stderr (once, and only where that still works).
    match console::failure() {
        Some(line) if status == 0 => {
            console::err_line(&format!("rt-runner: {line}"));
            std::process::exit(1)
        }
        _ => std::process::exit(status),
    }
}

/// A numeric override that must not be negative, refused the way a run file's key is:
/// `--period-us: must not be negative, got -5`.
fn non_negative(flag: &str, v: Option<i64>) -> Result<Option<u64>, Exit> {
    match v {
        Some(n) if n < 0 => Err(Exit::new(
            ExitCode::Config,
            format!("{flag}: must not be negative, got {n}"),
        )),
        v => Ok(v.map(|n| n as u64)),
    }
}

/// `--cpu-from-affinity`: the lowest CPU this process may run on.
fn first_allowed_cpu() -> Result<usize, Exit> {
    rt_core::os::allowed_cpus()
        .into_iter()
        .min()
        .ok_or_else(|| {
            Exit::new(
                ExitCode::Config,
                "--cpu-from-affinity: cannot read this process's affinity mask",
            )
        })
}

fn dispatch(argv: &[String]) -> Result<String, Exit> {
    let args = &argv[1..];
    match args.first().map(String::as_str) {
        // The connection test's child process (not for users).
        Some(rt_runner::check::WORKER_ARG) => rt_runner::check::worker_main(&args[1..]),
        // A campaign's check of a run file's parameter names (not for users).
        Some(rt_runner::run::names::NAMES_ARG) => rt_runner::run::names::main(&args[1..]),
        Some("-h") | Some("-?") | Some("-r") | Some("-t") => match gems::parse(args)? {
            GemsCommand::Help => Ok(gems::USAGE.to_string()),
            GemsCommand::Run { paths, steps } => {
                gems::run(&paths, steps, argv, std::path::Path::new("."))
            }
            cmd @ (GemsCommand::TestAll { .. } | GemsCommand::TestOne { .. }) => {
                rt_runner::check::gems_main(&cmd)
            }
        },
        None => Err(Exit::new(ExitCode::Usage, gems::USAGE)),
        _ => {
            let cli = match Cli::try_parse_from(argv) {
                Ok(c) => c,
                Err(e) => {
                    let code = if e.use_stderr() {
                        ExitCode::Usage
                    } else {
                        ExitCode::Ok
                    };
                    return Err(Exit::new(code, e.to_string()));
                }
            };
            match cli.command {
                Command::Run(a) => {
                    // A campaign's child ends with its campaign.
                    rt_offline::exec::die_with_campaign()
                        .map_err(|e| Exit::new(ExitCode::Crash(15), e))?;
                    rt_runner::run::run_with(
                        &a.config,
                        &Overrides {
                            steps: non_negative("--steps", a.steps)?,
                            period_us: non_negative("--period-us", a.period_us)?,
                            out: a.out,
                            cpu: match a.cpu_from_affinity {
                                true => Some(first_allowed_cpu()?),
                                false => non_negative("--cpu", a.cpu)?.map(|c| c as usize),
                            },
                            priority: a.priority,
                            require_rt: a.require_rt,
                            force: a.force,
                        },
                        argv,
                        a.control.as_deref(),
                    )
                }
                Command::Report(a) => rt_runner::report::command::main(&a),
                Command::Check(a) => rt_runner::check::check_main(&a),
                Command::Bench(a) => rt_runner::bench::run(&a, argv),
                Command::Campaign(a) => rt_runner::commands::campaign::main(&a, argv),
                Command::Db(a) => rt_runner::commands::db::main(&a),
                Command::Compare(a) => rt_runner::commands::compare::main(&a),
                Command::Doctor(a) => rt_runner::commands::doctor::main(&a),
                Command::Plant(a) => rt_runner::commands::plant::main(&a),
                Command::Netfault(a) => rt_runner::commands::netfault::main(&a),
                Command::Serve(a) => rt_runner::commands::serve::main(&a),
                Command::Remote(a) => rt_runner::commands::remote::main(&a),
            }
        }
    }
}
