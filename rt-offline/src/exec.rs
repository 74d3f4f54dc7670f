//! The local executor of a campaign's plan: every run a child `rt-runner run`, each in its
//! own process group (the terminal's Ctrl-C reaches only the campaign) and dying with the
//! campaign, up to `jobs` at once in free-run mode and one at a time in realtime mode. Each
//! finished run is imported into the results database at once, in one transaction.
//!
//! Layout of the campaign folder `DIR`:
//! - `DIR/campaign.lock`: the lock the running campaign holds, with its process id;
//! - `DIR/plan/<id>.toml`: the expanded run files (what the children run), and `<id>.ran`,
//!   the hash of the run file a child was last started on;
//! - `DIR/runs/<id>/`: each run's folder, with a copy of its run file as `run.toml` and the
//!   child's output as `console.log`;
//! - `DIR/attempts/<id>.<n>/`: folders of earlier attempts (interrupted or retried), kept;
//! - `DIR/results.sqlite`: the database.
//!
//! Resuming: a run whose folder the database holds as `completed` with the same run-file
//! hash is skipped while its folder exists; a `failed` one too, unless `retry_failed`; an
//! `interrupted` one runs again. A folder that a child finished with the current run file
//! while nobody watched (its campaign was killed) is imported, not run again.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nix::sys::signal::{killpg, Signal};
use nix::unistd::Pid;

use crate::campaign::{CampaignError, ExpandedRun, Mode};
use crate::db::{self, Status};
use crate::plan::{io_err, sh_path, Ended, Executor, Import, Plan, PlannedRun, Settled};

/// What a campaign did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Outcome {
    /// The campaign folder.
    pub dir: PathBuf,
    /// Runs in the product.
    pub total: usize,
    /// Runs skipped because they had already completed.
    pub skipped_completed: usize,
    /// Runs skipped because they had failed before (without `--retry-failed`).
    pub skipped_failed: usize,
    /// Runs executed now that completed.
    pub completed: usize,
    /// Runs executed now that failed.
    pub failed: usize,
    /// Runs stopped by Ctrl-C.
    pub interrupted: usize,
    /// Runs not started because of Ctrl-C.
    pub not_started: usize,
    /// Finished folders imported without running them again (their campaign did not see
    /// their end).
    pub adopted: usize,
    /// One line per failed run: its error, naming the run.
    pub failures: Vec<String>,
}

impl Outcome {
    /// The summary for stdout; `hint` is the command line to repeat, quoted for the shell.
    pub fn summary(&self, hint: &str) -> String {
        let mut s = format!(
            "campaign folder {}\n{} runs: {} completed now, {} already completed, {} failed now, {} failed before (not retried), {} interrupted, {} not started\n",
            self.dir.display(),
            self.total,
            self.completed,
            self.skipped_completed,
            self.failed,
            self.skipped_failed,
            self.interrupted,
            self.not_started
        );
        if self.adopted > 0 {
            s.push_str(&format!(
                "imported {} runs that had finished after their campaign ended\n",
                self.adopted
            ));
        }
        for f in &self.failures {
            s.push_str(&format!("failed: {f}\n"));
        }
        s.push_str(&format!(
            "results: {}\ncompare: rt-runner compare {}\n",
            self.dir.join("results.sqlite").display(),
            sh_path(&self.dir)
        ));
        if self.interrupted + self.not_started > 0 {
            s.push_str(&format!(
                "interrupted: the runs in flight were stopped and marked interrupted; resume with: {hint}\n"
            ));
        } else if self.skipped_failed > 0 {
            s.push_str(&format!(
                "re-run the failed ones with: {hint} --retry-failed\n"
            ));
        }
        s
    }
}

/// The local executor: every run a child `rt-runner run`.
pub struct Local {
    /// `--jobs`: parallel free-run runs (default: the campaign file's `jobs`).
    pub jobs: Option<usize>,
    /// `--retry-failed`.
    pub retry_failed: bool,
    /// The `rt-runner` binary the children run.
    pub exe: PathBuf,
}

struct Running {
    run: PlannedRun,
    child: Child,
    started: Instant,
    started_at: String,
    signalled: bool,
}

/// Moves an old folder of a run aside to `DIR/attempts/<id>.<n>`.
fn move_aside(out: &Path, r: &ExpandedRun) -> Result<(), CampaignError> {
    if !r.dir.exists() {
        return Ok(());
    }
    let attempts = out.join("attempts");
    std::fs::create_dir_all(&attempts).map_err(|e| io_err(&attempts, "create", e))?;
    let mut n = 1;
    loop {
        let to = attempts.join(format!("{}.{n}", r.id));
        if !to.exists() {
            return std::fs::rename(&r.dir, &to).map_err(|e| io_err(&r.dir, "move aside", e));
        }
        n += 1;
    }
}

/// The signal a child gets when its campaign dies, however it dies: it stops at a cycle
/// boundary and writes its report.
const PARENT_DEATH_SIGNAL: Signal = Signal::SIGTERM;

/// The environment variable that tells a child `rt-runner run` the process id of the
/// campaign it belongs to: the child calls [`die_with_campaign`] first.
pub const CAMPAIGN_PID_ENV: &str = "RT_RUNNER_CAMPAIGN_PID";

/// In a child `rt-runner run` of a campaign (one whose environment holds
/// [`CAMPAIGN_PID_ENV`]): asks the kernel for SIGTERM when the campaign dies. When the
/// campaign died before that (the child's parent is no longer it), returns the line to stop
/// with. Elsewhere, does nothing.
pub fn die_with_campaign() -> Result<(), String> {
    let Some(pid) = std::env::var(CAMPAIGN_PID_ENV)
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
    else {
        return Ok(());
    };
    nix::sys::prctl::set_pdeathsig(PARENT_DEATH_SIGNAL)
        .map_err(|e| format!("cannot ask to end with the campaign (prctl): {e}"))?;
    if nix::unistd::getppid() != Pid::from_raw(pid) {
        return Err(format!(
            "the campaign (process {pid}) has ended; not starting"
        ));
    }
    Ok(())
}

/// Starts `exe run PLAN` in its own process group (the terminal's Ctrl-C reaches only the
/// campaign), with stdout and stderr to `log`; it dies with the campaign
/// ([`die_with_campaign`]).
fn start_child(exe: &Path, plan: &Path, log: &Path) -> Result<Child, CampaignError> {
    use std::os::unix::process::CommandExt;
    let f = std::fs::File::create(log).map_err(|e| io_err(log, "create", e))?;
    let f2 = f.try_clone().map_err(|e| io_err(log, "open", e))?;
    Command::new(exe)
        .arg("run")
        .arg(plan)
        .env(CAMPAIGN_PID_ENV, std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(f)
        .stderr(f2)
        .process_group(0)
        .spawn()
        .map_err(|e| io_err(exe, "start", e))
}

fn spawn(exe: &Path, run: PlannedRun, out: &Path) -> Result<Running, CampaignError> {
    move_aside(out, &run.run)?;
    let ran = run.ran();
    std::fs::write(&ran, format!("{}\n", run.run.hash)).map_err(|e| io_err(&ran, "write", e))?;
    let child = start_child(exe, &run.file, &run.log())?;
    Ok(Running {
        run,
        child,
        started: Instant::now(),
        started_at: db::now_iso(),
        signalled: false,
    })
}

/// After a child ended: the import, with what the campaign saw of it.
fn finish(
    import: &mut Import,
    plan: &Plan,
    r: &Running,
    exit: std::process::ExitStatus,
    host: &(Option<String>, Option<String>),
) -> Result<(Status, Option<String>), CampaignError> {
    use std::os::unix::process::ExitStatusExt;
    let ended = Ended {
        run_file_text: r.run.run.text.clone(),
        log: r.run.log(),
        exit_code: exit.code().or_else(|| exit.signal().map(|s| 128 + s)),
        signalled: r.signalled,
        started_at: Some(r.started_at.clone()),
        host: host.clone(),
        wall_s: Some(r.started.elapsed().as_secs_f64()),
        fallback_message: None,
    };
    let (status, message) = import.ended(&plan.campaign, &r.run, &ended)?;
    // The local campaign reports only failures (interrupted runs are counted).
    Ok((status, message.filter(|_| status == Status::Failed)))
}

/// After the first stop signal, the children get a second SIGINT (a run stuck inside a plugin
/// call then stops `forced` with the cycles it made) after this long, and SIGKILL after
/// [`KILL_AFTER`].
const SECOND_SIGINT_AFTER: Duration = Duration::from_secs(2);
/// See [`SECOND_SIGINT_AFTER`].
const KILL_AFTER: Duration = Duration::from_secs(7);

impl Executor for Local {
    type Report = Outcome;

    fn execute(&mut self, plan: &Plan, import: &mut Import) -> Result<Outcome, CampaignError> {
        let c = &plan.campaign;
        let mut outcome = Outcome {
            dir: plan.dir.clone(),
            total: plan.runs.len(),
            ..Outcome::default()
        };
        let mut todo = std::collections::VecDeque::new();
        for r in &plan.runs {
            match import.settled(r, self.retry_failed)? {
                Settled::Completed => outcome.skipped_completed += 1,
                Settled::Failed => outcome.skipped_failed += 1,
                Settled::No => match import.finished_unseen(r)? {
                    Some(ended) => {
                        import.ended(c, r, &ended)?;
                        outcome.adopted += 1;
                    }
                    None => todo.push_back(r.clone()),
                },
            }
        }
        let jobs = match c.mode {
            Mode::Realtime => 1,
            Mode::FreeRun => self.jobs.unwrap_or(c.jobs).max(1),
        };
        let stop = Arc::new(AtomicBool::new(false));
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            signal_hook::flag::register(sig, stop.clone())
                .map_err(|e| CampaignError(format!("cannot install the signal handler: {e}")))?;
        }
        let bar =
            ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:30} {pos}/{len} runs  {elapsed} elapsed, ETA {eta}  {msg}",
            )
            .expect("a valid template"),
        );
        let host = db::host_and_kernel();
        let mut running: Vec<Running> = Vec::new();
        let mut stop_sent: Option<Instant> = None;
        let mut second_sent = false;
        loop {
            if stop.load(Ordering::Relaxed) && stop_sent.is_none() {
                stop_sent = Some(Instant::now());
                for r in &mut running {
                    r.signalled = true;
                    let _ = killpg(Pid::from_raw(r.child.id() as i32), Signal::SIGINT);
                }
            }
            if let Some(t) = stop_sent {
                // A run stuck inside a plugin call does not stop at a cycle boundary: a
                // second SIGINT makes it stop `forced`, writing its report; SIGKILL last.
                if !second_sent && t.elapsed() > SECOND_SIGINT_AFTER {
                    second_sent = true;
                    for r in &running {
                        let _ = killpg(Pid::from_raw(r.child.id() as i32), Signal::SIGINT);
                    }
                }
                if t.elapsed() > KILL_AFTER {
                    for r in &running {
                        let _ = killpg(Pid::from_raw(r.child.id() as i32), Signal::SIGKILL);
                    }
                }
            }
            while stop_sent.is_none() && running.len() < jobs {
                let Some(r) = todo.pop_front() else {
                    break;
                };
                bar.set_message(r.run.id.clone());
                running.push(spawn(&self.exe, r, &plan.dir)?);
            }
            if running.is_empty() {
                break;
            }
            let mut i = 0;
            while i < running.len() {
                match running[i].child.try_wait() {
                    Ok(Some(status)) => {
                        let r = running.swap_remove(i);
                        let (st, msg) = finish(import, plan, &r, status, &host)?;
                        match st {
                            Status::Completed => outcome.completed += 1,
                            Status::Failed => {
                                outcome.failed += 1;
                                let line = msg.unwrap_or_else(|| r.run.run.id.clone());
                                bar.println(format!("failed: {line}"));
                                outcome.failures.push(line);
                            }
                            Status::Interrupted => outcome.interrupted += 1,
                        }
                        bar.inc(1);
                    }
                    Ok(None) => i += 1,
                    Err(e) => {
                        return Err(CampaignError(format!(
                            "waiting for {}: {e}",
                            running[i].run.run.id
                        )))
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        bar.finish_and_clear();
        if stop_sent.is_some() {
            outcome.not_started = todo.len();
        }
        Ok(outcome)
    }
}
