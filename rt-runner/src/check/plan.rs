//! The command line of `rt-runner check` and GEMS's `-t` forms, the plan they make, and
//! the parent's run of it: one worker per library, then the verdict line.

use std::ffi::OsString;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use rt_core::plugin::Role;
use rt_core::supervisor::PluginPaths;

use crate::cli::exit::{Exit, ExitCode};
use crate::cli::gems::GemsCommand;
use crate::cli::LibraryArgs;

use super::render::{interface_title, plural, rule_line, Render, STARS};
use super::worker::run_worker;
use super::{DEFAULT_TIMEOUT_MS, TIMEOUT_ENV, WORKER_ARG};

/// `rt-runner check`: the connection test of any subset of the libraries of a run.
///
/// With a complete set (a model or both models, the optimizer, the observer and the
/// simulation) the setup checks run as well: the counts of the models, the optimizer, the
/// observer and the simulation must agree.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct CheckArgs {
    /// The model library (one model for the optimizer and the observer).
    #[arg(long, value_name = "PATH", conflicts_with_all = ["optimizer_model", "observer_model"])]
    pub model: Option<PathBuf>,
    /// The optimizer's model library (two-model mode).
    #[arg(long, value_name = "PATH")]
    pub optimizer_model: Option<PathBuf>,
    /// The observer's model library (two-model mode).
    #[arg(long, value_name = "PATH")]
    pub observer_model: Option<PathBuf>,
    /// The optimizer, observer and simulation libraries.
    #[command(flatten)]
    pub libraries: LibraryArgs,
    /// Inputs of the simulation (the simulation interface has no input count). Without
    /// --nu/--ny the model's counts are used, or else buffers of 4096 values.
    #[arg(long, value_name = "N", requires = "ny")]
    pub nu: Option<usize>,
    /// Outputs (measurements) of the simulation.
    #[arg(long, value_name = "N", requires = "nu")]
    pub ny: Option<usize>,
    /// Time a library's test may take before it is killed and reported as timed out.
    #[arg(long, value_name = "MS", default_value_t = DEFAULT_TIMEOUT_MS,
          value_parser = clap::value_parser!(u64).range(1..))]
    pub timeout_ms: u64,
}

/// `rt-runner check`: prints the test as it runs and returns the verdict line.
pub fn check_main(args: &CheckArgs) -> Result<String, Exit> {
    let mut targets = Vec::new();
    let mut add = |role, path: &Option<PathBuf>, model: Option<(Role, &PathBuf)>| {
        if let Some(p) = path {
            targets.push(Target {
                role,
                path: p.clone(),
                model: model.map(|(r, m)| (r, m.clone())),
            });
        }
    };
    add(Role::Model, &args.model, None);
    add(Role::OptimizerModel, &args.optimizer_model, None);
    add(Role::ObserverModel, &args.observer_model, None);
    let opt_model = match (&args.model, &args.optimizer_model) {
        (Some(m), _) => Some((Role::Model, m)),
        (None, Some(m)) => Some((Role::OptimizerModel, m)),
        _ => None,
    };
    let obs_model = match (&args.model, &args.observer_model) {
        (Some(m), _) => Some((Role::Model, m)),
        (None, Some(m)) => Some((Role::ObserverModel, m)),
        _ => None,
    };
    add(Role::Optimizer, &args.libraries.optimizer, opt_model);
    add(Role::Observer, &args.libraries.observer, obs_model);
    add(Role::Simulation, &args.libraries.simulation, None);
    if targets.is_empty() {
        return Err(Exit::new(
            ExitCode::Usage,
            "check needs at least one library: --model, --optimizer-model, --observer-model, \
             --optimizer, --observer or --simulation (see rt-runner check --help)",
        ));
    }
    let setup = match (
        opt_model,
        obs_model,
        &args.libraries.optimizer,
        &args.libraries.observer,
        &args.libraries.simulation,
    ) {
        (Some((_, om)), Some((_, bm)), Some(opt), Some(obs), Some(sim)) => Some(PluginPaths {
            optimizer_model: om.clone(),
            observer_model: bm.clone(),
            optimizer: opt.clone(),
            observer: obs.clone(),
            simulation: sim.clone(),
        }),
        _ => None,
    };
    for (flag, n) in [("--nu", args.nu), ("--ny", args.ny)] {
        if let Some(n) = n.filter(|&n| n > rt_core::supervisor::MAX_COUNT) {
            return Err(Exit::new(
                ExitCode::Usage,
                format!(
                    "{flag} must be a whole number from 0 to {}, got {n}",
                    rt_core::supervisor::MAX_COUNT
                ),
            ));
        }
    }
    let plan = Plan {
        targets,
        sizes: args.nu.zip(args.ny),
        setup,
        timeout: Duration::from_millis(args.timeout_ms),
    };
    run_plan_stdout(&plan)
}

/// GEMS's `-t` forms ([`GemsCommand::TestAll`], [`GemsCommand::TestOne`]), with the timeout
/// from [`TIMEOUT_ENV`] or the default. Any other command is a usage error.
pub fn gems_main(cmd: &GemsCommand) -> Result<String, Exit> {
    let timeout = match std::env::var(TIMEOUT_ENV) {
        Err(_) => DEFAULT_TIMEOUT_MS,
        Ok(v) => match v.trim().parse::<u64>() {
            Ok(ms) if ms > 0 => ms,
            _ => {
                return Err(Exit::new(
                    ExitCode::Usage,
                    format!("{TIMEOUT_ENV} must be a positive number of milliseconds, got '{v}'"),
                ))
            }
        },
    };
    let timeout = Duration::from_millis(timeout);
    let plan = match cmd {
        GemsCommand::TestAll { paths, sizes } => {
            let mut targets = Vec::new();
            let (om_role, bm_role) = if paths.single_model() {
                targets.push(Target::new(Role::Model, &paths.optimizer_model, None));
                (Role::Model, Role::Model)
            } else {
                targets.push(Target::new(
                    Role::OptimizerModel,
                    &paths.optimizer_model,
                    None,
                ));
                targets.push(Target::new(
                    Role::ObserverModel,
                    &paths.observer_model,
                    None,
                ));
                (Role::OptimizerModel, Role::ObserverModel)
            };
            targets.push(Target::new(
                Role::Optimizer,
                &paths.optimizer,
                Some((om_role, &paths.optimizer_model)),
            ));
            targets.push(Target::new(
                Role::Observer,
                &paths.observer,
                Some((bm_role, &paths.observer_model)),
            ));
            targets.push(Target::new(Role::Simulation, &paths.simulation, None));
            Plan {
                targets,
                sizes: *sizes,
                setup: Some(paths.clone()),
                timeout,
            }
        }
        GemsCommand::TestOne { which, path, sizes } => {
            let role = match which {
                0 => Role::Model,
                1 => Role::Optimizer,
                2 => Role::Observer,
                3 => Role::Simulation,
                _ => return Err(Exit::new(ExitCode::Usage, crate::cli::gems::USAGE)),
            };
            Plan {
                targets: vec![Target::new(role, path, None)],
                sizes: *sizes,
                setup: None,
                timeout,
            }
        }
        _ => return Err(Exit::new(ExitCode::Usage, crate::cli::gems::USAGE)),
    };
    run_plan_stdout(&plan)
}

/// One library to test.
#[derive(Debug, Clone)]
struct Target {
    role: Role,
    path: PathBuf,
    /// For an optimizer or observer: the model library whose instance is handed to
    /// create*, and its role.
    model: Option<(Role, PathBuf)>,
}

impl Target {
    fn new(role: Role, path: &Path, model: Option<(Role, &PathBuf)>) -> Self {
        Target {
            role,
            path: path.to_path_buf(),
            model: model.map(|(r, m)| (r, m.clone())),
        }
    }
}

/// What to test.
#[derive(Debug, Clone)]
struct Plan {
    targets: Vec<Target>,
    /// `NU NY` from the command line.
    sizes: Option<(usize, usize)>,
    /// The complete set, for the setup checks.
    setup: Option<PluginPaths>,
    timeout: Duration,
}

fn run_plan_stdout(plan: &Plan) -> Result<String, Exit> {
    let exe = std::env::current_exe().map_err(|e| {
        Exit::new(
            ExitCode::Config,
            format!("cannot find the rt-runner executable to start the test workers: {e}"),
        )
    })?;
    let stdout = io::stdout();
    let mut out = stdout.lock();
    let failed = |e: io::Error| Exit::new(ExitCode::Failed, format!("cannot write to stdout: {e}"));
    let verdict = run_plan(plan, &exe, &mut out).map_err(failed)?;
    out.flush().map_err(failed)?;
    match verdict {
        Ok(line) => Ok(line),
        Err(line) => Err(Exit::new(ExitCode::Failed, line)),
    }
}

/// Runs every worker of `plan`, printing to `out`; returns the verdict line, `Err` for a
/// failed test.
fn run_plan(plan: &Plan, exe: &Path, out: &mut dyn Write) -> io::Result<Result<String, String>> {
    let n = plan.targets.len();
    write!(
        out,
        "connection test of {}, in a child process each (timeout {} ms)",
        plural(n, "library", "libraries"),
        plan.timeout.as_millis()
    )?;
    if plan.setup.is_some() {
        write!(
            out,
            ", then the setup checks (the counts of the models, optimizer, observer and \
             simulation must agree)"
        )?;
    }
    writeln!(out)?;
    out.flush()?;

    let mut failures: Vec<String> = Vec::new();
    let mut model_counts: Option<[usize; 4]> = None;
    let mut unloadable = false;
    for t in &plan.targets {
        let mut args: Vec<OsString> = vec![WORKER_ARG.into(), t.role.key().into()];
        args.push(t.path.clone().into());
        match t.role {
            Role::Optimizer | Role::Observer => match &t.model {
                Some((r, p)) => {
                    args.push(r.key().into());
                    args.push(p.clone().into());
                }
                None => {
                    args.push("".into());
                    args.push("".into());
                }
            },
            Role::Simulation => {
                let sizes = plan.sizes.map(|s| (s, "given")).or_else(|| {
                    model_counts
                        .map(|c| ((c[2], c[3]), "the model's getInputCount and getOutputCount"))
                });
                match sizes {
                    Some(((nu, ny), from)) => {
                        args.push(nu.to_string().into());
                        args.push(ny.to_string().into());
                        args.push(from.into());
                    }
                    None => {
                        args.push("".into());
                        args.push("".into());
                        args.push("".into());
                    }
                }
            }
            _ => {}
        }
        writeln!(out)?;
        writeln!(out, "{STARS}")?;
        writeln!(
            out,
            "** Testing EMBOCON {} Interface",
            interface_title(t.role)
        )?;
        writeln!(out, "**   {} {}", t.role, t.path.display())?;
        writeln!(out, "{STARS}")?;
        out.flush()?;
        let mut r = Render::new(out, t.role, &t.path.display().to_string());
        r.without_model = matches!(t.role, Role::Optimizer | Role::Observer) && t.model.is_none();
        let ending = run_worker(exe, &args, plan.timeout, |line| r.line(&line))?;
        r.finish(ending)?;
        if matches!(t.role, Role::Model | Role::OptimizerModel) && model_counts.is_none() {
            model_counts = r.counts;
        }
        unloadable |= r.load_failed || !r.required_bad.is_empty();
        if let Some(f) = r.failure() {
            failures.push(f);
        }
    }

    if let Some(paths) = &plan.setup {
        writeln!(out)?;
        writeln!(out, "{STARS}")?;
        writeln!(out, "** Setup checks (specification chapter 6)")?;
        writeln!(out, "{STARS}")?;
        if unloadable {
            writeln!(
                out,
                "{}",
                rule_line(
                    "setup:",
                    "skipped (a library above cannot be loaded for a run)"
                )
            )?;
            writeln!(out, "setup checks: skipped")?;
        } else {
            let mut args: Vec<OsString> = vec![WORKER_ARG.into(), "setup".into()];
            for p in [
                &paths.optimizer_model,
                &paths.observer_model,
                &paths.optimizer,
                &paths.observer,
                &paths.simulation,
            ] {
                args.push(p.clone().into());
            }
            match plan.sizes {
                Some((nu, ny)) => {
                    args.push(nu.to_string().into());
                    args.push(ny.to_string().into());
                }
                None => {
                    args.push("".into());
                    args.push("".into());
                }
            }
            let mut r = Render::new(out, SETUP_ROLE, "");
            let ending = run_worker(exe, &args, plan.timeout, |line| r.line(&line))?;
            r.finish(ending)?;
            if let Some(f) = r.failure() {
                failures.push(f);
            }
        }
    }
    writeln!(out)?;
    out.flush()?;
    Ok(if failures.is_empty() {
        Ok(format!(
            "connection test passed: {}{}\n",
            plural(n, "library", "libraries"),
            if plan.setup.is_some() && !unloadable {
                ", setup checks passed"
            } else {
                ""
            }
        ))
    } else {
        Err(format!("connection test failed: {}", failures.join("; ")))
    })
}

/// A stand-in role for the setup checks' worker.
const SETUP_ROLE: Option<Role> = None;
