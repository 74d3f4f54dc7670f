//! Executing a campaign: every expanded run as a child `rt-runner run`, each in its own
//! process group (the terminal's Ctrl-C reaches only the campaign), up to `jobs` at once in
//! free-run mode and one at a time in realtime mode. Each finished run is imported into the
//! results database at once, in one transaction.
//!
//! Layout of the campaign folder `DIR`:
//! - `DIR/plan/<id>.toml`: the expanded run files (what the children run);
//! - `DIR/runs/<id>/`: each run's folder, with a copy of its run file as `run.toml` and the
//!   child's output as `console.log`;
//! - `DIR/attempts/<id>.<n>/`: folders of earlier attempts (interrupted or retried), kept;
//! - `DIR/results.sqlite`: the database.
//!
//! Resuming: a run whose folder the database holds as `completed` with the same run-file
//! hash is skipped; a `failed` one too, unless `retry_failed`; an `interrupted` one runs again.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nix::sys::signal::{killpg, Signal};
use nix::unistd::Pid;

use crate::campaign::{Campaign, CampaignError, ExpandedRun, Mode};
use crate::db::{self, Db, Status};

/// How to run a campaign.
pub struct Options<'a> {
    /// `--jobs`: parallel free-run runs (default: the campaign file's `jobs`).
    pub jobs: Option<usize>,
    /// `--out` (default: `runs/campaigns/<name>`).
    pub out: Option<PathBuf>,
    /// `--retry-failed`.
    pub retry_failed: bool,
    /// The `rt-runner` binary the children run.
    pub exe: PathBuf,
    /// Validates an expanded run file (`rt-runner`'s run-file parser): `Err` holds its
    /// `FILE:LINE: key: message` line.
    pub validate: &'a dyn Fn(&Path, &str) -> Result<(), String>,
    /// What to say for resuming, e.g. the command line.
    pub resume_hint: String,
}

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
    /// One line per failed run: its error, naming the run.
    pub failures: Vec<String>,
}

impl Outcome {
    /// The summary for stdout.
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
        for f in &self.failures {
            s.push_str(&format!("failed: {f}\n"));
        }
        s.push_str(&format!(
            "results: {}\ncompare: rt-runner compare {}\n",
            self.dir.join("results.sqlite").display(),
            self.dir.display()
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

pub(crate) fn io_err(path: &Path, what: &str, e: std::io::Error) -> CampaignError {
    CampaignError(format!("{}: cannot {what}: {e}", path.display()))
}

pub(crate) fn db_err(e: db::DbError) -> CampaignError {
    CampaignError(e.0)
}

/// Writes `text` to `path` unless it already holds exactly that.
fn write_if_changed(path: &Path, text: &str) -> Result<(), CampaignError> {
    if std::fs::read(path).is_ok_and(|b| b == text.as_bytes()) {
        return Ok(());
    }
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| io_err(path, "write", e))
}

/// The expanded runs of a campaign written to `DIR/plan/` and checked with the run-file
/// parser; an error names the campaign or base file and line.
pub fn plan(
    c: &Campaign,
    out: &Path,
    validate: &dyn Fn(&Path, &str) -> Result<(), String>,
) -> Result<Vec<(ExpandedRun, PathBuf)>, CampaignError> {
    let runs = c.expand(out)?;
    let plan_dir = crate::campaign::absolute(out).join("plan");
    std::fs::create_dir_all(&plan_dir).map_err(|e| io_err(&plan_dir, "create", e))?;
    let mut planned = Vec::new();
    for r in runs {
        let path = plan_dir.join(format!("{}.toml", r.id));
        write_if_changed(&path, &r.text)?;
        if let Err(msg) = validate(&path, &r.text) {
            return Err(CampaignError(r.map_error(&path, &msg)));
        }
        planned.push((r, path));
    }
    Ok(planned)
}

struct Running {
    run: ExpandedRun,
    plan: PathBuf,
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

fn spawn(exe: &Path, r: ExpandedRun, plan: PathBuf, out: &Path) -> Result<Running, CampaignError> {
    move_aside(out, &r)?;
    let log = plan.with_extension("log");
    let f = std::fs::File::create(&log).map_err(|e| io_err(&log, "create", e))?;
    let f2 = f.try_clone().map_err(|e| io_err(&log, "open", e))?;
    let child = {
        use std::os::unix::process::CommandExt;
        Command::new(exe)
            .arg("run")
            .arg(&plan)
            .stdin(Stdio::null())
            .stdout(f)
            .stderr(f2)
            .process_group(0)
            .spawn()
            .map_err(|e| io_err(exe, "start", e))?
    };
    Ok(Running {
        run: r,
        plan,
        child,
        started: Instant::now(),
        started_at: db::now_iso(),
        signalled: false,
    })
}

/// How a run's process ended, as the campaign learnt it (from its child, or from a Slurm
/// task's exit record).
pub(crate) struct Ended<'a> {
    /// The run file the process ran (its text goes into the folder as `run.toml`).
    pub run_file_text: &'a str,
    /// The plan file it ran, which error lines name.
    pub plan: &'a Path,
    /// The process's console output, moved into the folder as `console.log`.
    pub log: PathBuf,
    /// The exit status (`128 + signal` for a signal); `None` when nobody saw the end.
    pub exit_code: Option<i32>,
    /// Whether the campaign (or the scheduler) stopped it.
    pub signalled: bool,
    /// When it started, when the report does not say.
    pub started_at: Option<String>,
    /// Its host and kernel, when the report does not say.
    pub host: (Option<String>, Option<String>),
    /// Wall-clock seconds of its process.
    pub wall_s: Option<f64>,
    /// What to say when it failed without an error line of its own.
    pub fallback_message: Option<String>,
}

/// After a run's process ended: its run file and console output go into its folder, the
/// folder into the database, in one transaction. Returns the status and the error line of a
/// failed or interrupted run.
pub(crate) fn import_ended(
    db: &mut Db,
    c: &Campaign,
    run: &ExpandedRun,
    e: &Ended<'_>,
) -> Result<(Status, Option<String>), CampaignError> {
    std::fs::create_dir_all(&run.dir).map_err(|err| io_err(&run.dir, "create", err))?;
    let toml = run.dir.join("run.toml");
    std::fs::write(&toml, e.run_file_text).map_err(|err| io_err(&toml, "write", err))?;
    let console = run.dir.join("console.log");
    if e.log.exists() {
        std::fs::rename(&e.log, &console)
            .or_else(|_| std::fs::copy(&e.log, &console).map(|_| ()))
            .map_err(|err| io_err(&console, "write", err))?;
    }
    let mut rec = db::record_from_dir(&run.dir);
    rec.campaign = Some(c.name.clone());
    rec.set_name = Some(run.set.clone());
    rec.scenario = Some(run.scenario.clone());
    rec.seed = Some(run.seed);
    rec.run_file_hash = Some(crate::campaign::sha256_hex(e.run_file_text.as_bytes()));
    rec.exit_code = e.exit_code;
    rec.started_at = rec.started_at.or_else(|| e.started_at.clone());
    rec.host = rec.host.or_else(|| e.host.0.clone());
    rec.kernel = rec.kernel.or_else(|| e.host.1.clone());
    rec.wall_s = e.wall_s;
    let completed = rec.status == Status::Completed;
    if e.signalled && !(completed && rec.exit_code.is_none_or(|c| c == 0)) {
        // (A run that reached its steps as the signal came stays completed.)
        rec.status = Status::Interrupted;
    } else if completed && rec.exit_code != Some(0) {
        rec.status = Status::Failed;
    }
    if rec.status != Status::Completed {
        // The process's last error line, naming the campaign's files instead of the plan's.
        let text = std::fs::read_to_string(&console).unwrap_or_default();
        let line = text
            .lines()
            .rev()
            .find(|l| l.starts_with("rt-runner: "))
            .map(|l| l.trim_start_matches("rt-runner: ").to_string())
            .or(rec.message.clone())
            .or(e.fallback_message.clone())
            .unwrap_or_else(|| format!("exit status {:?}", rec.exit_code));
        rec.message = Some(run.map_error(e.plan, &line));
    }
    db.insert(&rec).map_err(db_err)?;
    Ok((rec.status, rec.message))
}

/// After a child ended: [`import_ended`] with what the campaign saw of it.
fn finish(
    db: &mut Db,
    c: &Campaign,
    r: &Running,
    exit: std::process::ExitStatus,
    host: &(Option<String>, Option<String>),
) -> Result<(Status, Option<String>), CampaignError> {
    use std::os::unix::process::ExitStatusExt;
    let ended = Ended {
        run_file_text: &r.run.text,
        plan: &r.plan,
        log: r.plan.with_extension("log"),
        exit_code: exit.code().or_else(|| exit.signal().map(|s| 128 + s)),
        signalled: r.signalled,
        started_at: Some(r.started_at.clone()),
        host: host.clone(),
        wall_s: Some(r.started.elapsed().as_secs_f64()),
        fallback_message: None,
    };
    let (status, message) = import_ended(db, c, &r.run, &ended)?;
    // The local campaign reports only failures (interrupted runs are counted).
    Ok((status, message.filter(|_| status == Status::Failed)))
}

/// Runs a campaign (see the module docs).
pub fn execute(c: &Campaign, opts: &Options<'_>) -> Result<Outcome, CampaignError> {
    let out = crate::campaign::absolute(&opts.out.clone().unwrap_or_else(|| c.default_out()));
    let planned = plan(c, &out, opts.validate)?;
    let mut db = Db::open(&out.join("results.sqlite")).map_err(db_err)?;
    let mut outcome = Outcome {
        dir: out.clone(),
        total: planned.len(),
        ..Outcome::default()
    };
    let mut todo = std::collections::VecDeque::new();
    for (r, plan) in planned {
        match db.status_of(&r.dir).map_err(db_err)? {
            Some((Status::Completed, Some(h))) if h == r.hash => outcome.skipped_completed += 1,
            Some((Status::Failed, Some(h))) if h == r.hash && !opts.retry_failed => {
                outcome.skipped_failed += 1
            }
            _ => todo.push_back((r, plan)),
        }
    }
    let jobs = match c.mode {
        Mode::Realtime => 1,
        Mode::FreeRun => opts.jobs.unwrap_or(c.jobs).max(1),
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
    let bar = ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} runs  {elapsed} elapsed, ETA {eta}  {msg}",
        )
        .expect("a valid template"),
    );
    let host = db::host_and_kernel();
    let mut running: Vec<Running> = Vec::new();
    let mut stop_sent: Option<Instant> = None;
    loop {
        if stop.load(Ordering::Relaxed) && stop_sent.is_none() {
            stop_sent = Some(Instant::now());
            for r in &mut running {
                r.signalled = true;
                let _ = killpg(Pid::from_raw(r.child.id() as i32), Signal::SIGINT);
            }
        }
        if let Some(t) = stop_sent {
            // A run stuck inside a plugin call does not stop at a cycle boundary.
            if t.elapsed() > Duration::from_secs(5) {
                for r in &running {
                    let _ = killpg(Pid::from_raw(r.child.id() as i32), Signal::SIGKILL);
                }
            }
        }
        while stop_sent.is_none() && running.len() < jobs {
            let Some((r, plan)) = todo.pop_front() else {
                break;
            };
            bar.set_message(r.id.clone());
            running.push(spawn(&opts.exe, r, plan, &out)?);
        }
        if running.is_empty() {
            break;
        }
        let mut i = 0;
        while i < running.len() {
            match running[i].child.try_wait() {
                Ok(Some(status)) => {
                    let r = running.swap_remove(i);
                    let (st, msg) = finish(&mut db, c, &r, status, &host)?;
                    match st {
                        Status::Completed => outcome.completed += 1,
                        Status::Failed => {
                            outcome.failed += 1;
                            let line = msg.unwrap_or_else(|| r.run.id.clone());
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
                        running[i].run.id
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
