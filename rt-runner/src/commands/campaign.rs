//! `rt-runner campaign FILE.toml [--jobs N] [--out DIR] [--retry-failed] [--force]`, and on
//! Slurm `--slurm`, `--submit`, `--collect`: the stages of [`rt_offline::plan`], wired.

use std::cell::RefCell;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use rt_offline::campaign;
use rt_offline::exec::Local;
use rt_offline::plan::{sh_path, sh_quote, Executor, Import, Plan};
use rt_offline::slurm::{Action, Report, Slurm};

use crate::cli::console;
use crate::cli::exit::{Exit, ExitCode};
use crate::config::{self, Overrides};
use crate::run::names::NAMES_ARG;

/// Run a campaign: a base run file × plugin sets × scenarios × seeds.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The campaign file.
    file: PathBuf,
    /// Parallel free-run runs (default: the campaign file's `jobs`; realtime runs one at a time).
    #[arg(long, conflicts_with_all = ["slurm", "submit", "collect"])]
    jobs: Option<usize>,
    /// The campaign folder (default: `runs/campaigns/<name>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the runs that failed before again (locally, or in the Slurm job array).
    #[arg(long, conflicts_with = "collect")]
    retry_failed: bool,
    /// Write DIR/campaign.sbatch, a Slurm job array with one task per run still to do,
    /// instead of running the runs here.
    #[arg(long)]
    slurm: bool,
    /// Write DIR/campaign.sbatch and submit it with sbatch.
    #[arg(long)]
    submit: bool,
    /// Import the run folders of finished Slurm tasks into DIR/results.sqlite.
    #[arg(long, conflicts_with_all = ["slurm", "submit"])]
    collect: bool,
    /// An extra sbatch argument for --submit (repeatable): --sbatch-arg=--exclusive.
    #[arg(long, allow_hyphen_values = true, requires = "submit")]
    sbatch_arg: Vec<String>,
    /// Run here even while runs of this campaign are queued or running on Slurm.
    #[arg(long, conflicts_with_all = ["slurm", "submit", "collect"])]
    force: bool,
}

/// The run-file check for expanded runs: `rt-runner run`'s own parser.
pub fn validate(path: &Path, text: &str) -> Result<(), String> {
    config::parse(path, text, &Overrides::default())
        .map(|_| ())
        .map_err(|e| e.0)
}

/// [`validate`], then the plugins' parameter names, once per set and scenario (the seeds
/// change only the noise): a child `rt-runner --check-names FILE` ([`crate::run::names`])
/// loads the run's plugins and resolves every name. Its error is the generated file's
/// `FILE:LINE: key: message` line with the set and the scenario after the line number, so
/// that the plan maps it to the campaign file's line.
fn validate_names(exe: &Path) -> impl Fn(&Path, &str) -> Result<(), String> + '_ {
    let checked = RefCell::new(HashSet::new());
    move |path, text| {
        validate(path, text)?;
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut parts = stem.split("__");
        let (set, scenario) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
        if !checked.borrow_mut().insert(format!("{set}__{scenario}")) {
            return Ok(());
        }
        let out = Command::new(exe)
            .arg(NAMES_ARG)
            .arg(path)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| format!("cannot start {} {NAMES_ARG}: {e}", exe.display()))?;
        if out.status.code() != Some(ExitCode::Config.status()) {
            // Checked, not checkable, or a check that crashed: the run says what it meets.
            return Ok(());
        }
        let stderr = String::from_utf8_lossy(&out.stderr);
        let line = stderr.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
        let line = line.strip_prefix("rt-runner: ").unwrap_or(line);
        Err(with_set_and_scenario(line, path, set, scenario))
    }
}

/// `FILE:LINE: key: message` as `FILE:LINE: set S, scenario C: key: message`.
fn with_set_and_scenario(line: &str, file: &Path, set: &str, scenario: &str) -> String {
    let shown = format!("{}:", file.display());
    let here = format!("set {set}, scenario {scenario}: ");
    let Some(at) = line.find(&shown).map(|i| i + shown.len()) else {
        return format!("{here}{line}");
    };
    let digits = line[at..].bytes().take_while(u8::is_ascii_digit).count();
    let rest = &line[at + digits..];
    match rest.strip_prefix(": ") {
        Some(tail) if digits > 0 => format!("{}: {here}{tail}", &line[..at + digits]),
        _ => format!("{here}{line}"),
    }
}

fn config_error(e: impl std::fmt::Display) -> Exit {
    Exit::new(ExitCode::Config, e.to_string())
}

/// The most parallel runs a campaign takes (as `[campaign] jobs`).
const MAX_JOBS: usize = 1024;

/// The command line without the flags that select what to do: what to repeat it with, each
/// word quoted for the shell.
fn hint_of(argv: &[String]) -> String {
    argv.iter()
        .filter(|s| {
            !matches!(
                s.as_str(),
                "--retry-failed" | "--slurm" | "--submit" | "--collect" | "--force"
            ) && !s.starts_with("--sbatch-arg")
        })
        .map(|s| sh_quote(s))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs the subcommand: parse, expand, plan, execute (here or on Slurm), import.
pub fn main(a: &Args, argv: &[String]) -> Result<String, Exit> {
    if let Some(j) = a.jobs.filter(|j| !(1..=MAX_JOBS).contains(j)) {
        return Err(Exit::new(
            ExitCode::Usage,
            format!("--jobs: must be 1..{MAX_JOBS}, got {j}"),
        ));
    }
    let exe = std::env::current_exe().map_err(|e| {
        Exit::new(
            ExitCode::Config,
            format!("cannot find rt-runner itself: {e}"),
        )
    })?;
    let hint = hint_of(argv);
    // Parse.
    let c = campaign::load(&a.file).map_err(config_error)?;
    let dir = campaign::absolute(&a.out.clone().unwrap_or_else(|| c.default_out()));
    let slurm = a.slurm || a.submit || a.collect;
    if slurm && !a.collect {
        rt_offline::slurm::check_dir(&dir).map_err(config_error)?;
    }
    // Expand, plan.
    let runs = c.expand(&dir).map_err(config_error)?;
    let plan = Plan::write(c, &dir, runs, &validate_names(&exe)).map_err(config_error)?;
    let mut import = Import::open(&plan).map_err(config_error)?;
    // Execute and import.
    if slurm {
        let action = if a.collect {
            Action::Collect
        } else if a.submit {
            Action::Submit
        } else {
            Action::Write
        };
        let mut ex = Slurm {
            action,
            retry_failed: a.retry_failed,
            exe,
            sbatch_args: a.sbatch_arg.clone(),
        };
        let report = ex.execute(&plan, &mut import).map_err(config_error)?;
        return slurm_summary(&plan, &report, &hint);
    }
    if !a.force {
        match rt_offline::slurm::pending(&plan) {
            (0, 0) => {}
            (alive, 0) => {
                return Err(Exit::new(
                    ExitCode::Usage,
                    format!("{}: {alive} runs are queued or running on Slurm; collect them with: {hint} --collect (or run here anyway with --force)", plan.dir.display()),
                ))
            }
            (_, unknown) => {
                return Err(Exit::new(
                    ExitCode::Usage,
                    format!("{}: {unknown} runs were submitted to Slurm and squeue cannot say whether they still run; run here anyway with --force", plan.dir.display()),
                ))
            }
        }
    }
    let mut ex = Local {
        jobs: a.jobs,
        retry_failed: a.retry_failed,
        exe,
    };
    let outcome = ex.execute(&plan, &mut import).map_err(config_error)?;
    let text = outcome.summary(&hint);
    if outcome.interrupted + outcome.not_started > 0 {
        console::out(&text)?;
        // 128 + SIGINT, as a shell reports a job stopped by Ctrl-C.
        Err(Exit::new(
            ExitCode::Crash(2),
            format!("campaign interrupted; resume with: {hint}"),
        ))
    } else if outcome.failed + outcome.skipped_failed > 0 {
        console::out(&text)?;
        Err(Exit::new(
            ExitCode::Failed,
            if outcome.failed > 0 {
                format!("{} of {} runs failed", outcome.failed, outcome.total)
            } else {
                format!(
                    "{} of {} runs failed before and were not retried",
                    outcome.skipped_failed, outcome.total
                )
            },
        ))
    } else {
        Ok(text)
    }
}

/// What `--slurm`, `--submit` and `--collect` say, and their exit status.
fn slurm_summary(plan: &Plan, report: &Report, hint: &str) -> Result<String, Exit> {
    let p = match report {
        Report::Collected(got) => {
            let text = got.summary(hint);
            let bad = got.not_completed_in_db();
            if bad > 0 && got.queued + got.running + got.unknown == 0 {
                console::out(&text)?;
                return Err(Exit::new(
                    ExitCode::Failed,
                    format!("{bad} of {} runs failed or were interrupted", got.total),
                ));
            }
            return Ok(text);
        }
        Report::Prepared(p) => p,
    };
    let mut text = String::new();
    let before = &p.collected;
    if before.completed + before.failed + before.interrupted > 0 {
        text.push_str(&format!(
            "collected {} finished runs first\n",
            before.completed + before.failed + before.interrupted
        ));
    }
    match (&p.sbatch, &p.job) {
        (None, _) => text.push_str(&format!(
            "nothing to submit: of {} runs, none is left to do ({} queued, {} running); collect with: {hint} --collect\n",
            before.total, before.queued, before.running
        )),
        (Some(s), None) => text.push_str(&format!(
            "{}: a job array of {} runs ({} mode)\nsubmit it with: sbatch {}\nthen collect with: {hint} --collect\n",
            s.display(),
            p.tasks,
            plan.campaign.mode.name(),
            sh_path(s)
        )),
        (Some(s), Some(job)) => text.push_str(&format!(
            "submitted {}: Slurm job {job}, {} tasks\nwatch it with: squeue -j {job}\ncollect with: {hint} --collect\n",
            s.display(),
            p.tasks
        )),
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_check_error_names_the_set_and_the_scenario_after_the_line() {
        let f = Path::new("/c/plan/generic__step__seed1.toml");
        assert_eq!(
            with_set_and_scenario(
                "/c/plan/generic__step__seed1.toml:12: events[0].optimizer.parameters.k: no such name",
                f,
                "generic",
                "step"
            ),
            "/c/plan/generic__step__seed1.toml:12: set generic, scenario step: events[0].optimizer.parameters.k: no such name"
        );
        assert_eq!(
            with_set_and_scenario("no line here", f, "generic", "step"),
            "set generic, scenario step: no line here"
        );
    }
    use rt_core::events::Setter;

    /// `config/campaign-crane.toml`, the README's example: 2 sets × 3 scenarios × 3 seeds,
    /// each expanded run file valid for `rt-runner run` (the check a campaign makes before it
    /// runs anything), the setpoint step an event at step 250.
    #[test]
    fn the_example_campaign_expands_into_valid_run_files() {
        let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
        let c = rt_offline::campaign::load(&config.join("campaign-crane.toml")).expect("loads");
        let out = Path::new("/campaign-out");
        let runs = c.expand(out).expect("expands");
        assert_eq!(runs.len(), 18);
        for r in &runs {
            let file = out.join("plan").join(format!("{}.toml", r.id));
            let cfg = config::parse(&file, &r.text, &Overrides::default())
                .unwrap_or_else(|e| panic!("{}: {e}", r.id));
            assert_eq!(
                (
                    cfg.period_ns,
                    cfg.sample_time_s,
                    cfg.steps,
                    cfg.plots,
                    cfg.cpu
                ),
                (0, Some(0.02), Some(500), false, None),
                "{}: a free-run of 10 s",
                r.id
            );
            let mpc = &cfg.plugins.optimizer;
            assert!(mpc.is_absolute() && mpc.ends_with("target/release/libcrane_mpc.so"));
            let p = &cfg.optimizer.parameters;
            assert_eq!(p.len(), 20, "{}: every MPC parameter", r.id);
            let q = p
                .iter()
                .find(|v| v.key == "q_cart_pos")
                .expect("q_cart_pos");
            assert_eq!(q.value, if r.set == "mpc-fast" { 200.0 } else { 20.0 });
            let plant = cfg
                .env
                .iter()
                .find(|(k, _)| k == "CRANE_SIM_CONFIG")
                .map(|(_, v)| PathBuf::from(v))
                .expect("a plant file");
            let payload = std::fs::read_to_string(&plant).expect("the plant file exists");
            assert_eq!(cfg.scenario.seed, r.seed);
            let noise = cfg.scenario.noise_std.len();
            match r.scenario.as_str() {
                "nominal" | "setpoint-step" => {
                    assert!(
                        payload.contains("payload_mass = 1.0 "),
                        "{}",
                        plant.display()
                    );
                    assert_eq!(noise, 0);
                }
                "heavy-noisy" => {
                    assert!(
                        payload.contains("payload_mass = 1.1 "),
                        "{}",
                        plant.display()
                    );
                    assert_eq!(noise, 3);
                }
                other => panic!("scenario {other}"),
            }
            if r.scenario == "setpoint-step" {
                let [e] = &cfg.events[..] else {
                    panic!("{}: one event, got {:?}", r.id, cfg.events)
                };
                assert_eq!(e.step, 250, "t_s = 5.0 at 20 ms");
                let [ch] = &e.changes[..] else {
                    panic!("one setter call")
                };
                assert_eq!(ch.setter, Setter::OptimizerParameters);
                assert_eq!(
                    (ch.values[0].key.as_str(), ch.values[0].value),
                    ("setpoint_cart_pos", 0.5)
                );
            } else {
                assert!(cfg.events.is_empty(), "{}", r.id);
            }
        }
    }
}
