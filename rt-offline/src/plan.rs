//! The middle of the campaign pipeline: the plan, the executor trait and the import.
//!
//! A campaign goes one way through five stages, each taking the previous one's value:
//!
//! 1. parse: [`crate::campaign::load`] reads the campaign file and its base into a
//!    [`Campaign`];
//! 2. expand: [`Campaign::expand`] makes the product sets × scenarios × seeds into
//!    [`ExpandedRun`]s for a campaign folder;
//! 3. plan: [`Plan::write`] locks the folder, writes `DIR/plan/<id>.toml` and checks every run
//!    file before anything runs (once);
//! 4. execute: an [`Executor`] ([`crate::exec::Local`] here, [`crate::slurm::Slurm`] on a
//!    cluster) runs what is left to do;
//! 5. import: every run that ended goes into `DIR/results.sqlite` through [`Import`], in one
//!    transaction each.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::campaign::{absolute, sha256_hex, Campaign, CampaignError, ExpandedRun};
use crate::db::{self, Db, Status};

pub(crate) fn io_err(path: &Path, what: &str, e: std::io::Error) -> CampaignError {
    CampaignError(format!("{}: cannot {what}: {e}", path.display()))
}

pub(crate) fn db_err(e: db::DbError) -> CampaignError {
    CampaignError(e.0)
}

/// A word quoted for a POSIX shell when it needs it: a printed command line can be pasted
/// as it is, whatever the paths hold.
///
/// ```
/// use rt_offline::plan::sh_quote;
/// assert_eq!(sh_quote("runs/crane-1"), "runs/crane-1");
/// assert_eq!(sh_quote("out \"$(touch x)\""), "'out \"$(touch x)\"'");
/// assert_eq!(sh_quote("it's"), r"'it'\''s'");
/// ```
pub fn sh_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@%".contains(&b));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// [`sh_quote`] of a path.
pub fn sh_path(p: &Path) -> String {
    sh_quote(&p.to_string_lossy())
}

/// The lock a campaign holds on its folder while it runs: an `flock` on `DIR/campaign.lock`,
/// which holds the holder's process id. The kernel drops it when the process ends, however
/// it ends.
///
/// ```
/// # let tmp = tempfile::tempdir().unwrap();
/// use rt_offline::plan::Lock;
/// let held = Lock::take(tmp.path()).unwrap();
/// // A second open file description of the same lock file cannot take it, even here.
/// let e = Lock::take(tmp.path()).unwrap_err();
/// assert!(e.0.contains(&format!("in use by process {}", std::process::id())), "{e}");
/// drop(held);
/// assert!(Lock::take(tmp.path()).is_ok());
/// ```
#[derive(Debug)]
pub struct Lock {
    _file: File,
}

impl Lock {
    /// The name of the lock file in the campaign folder.
    pub const FILE: &'static str = "campaign.lock";

    /// Takes the lock of the campaign folder `dir`, or says which process holds it.
    pub fn take(dir: &Path) -> Result<Lock, CampaignError> {
        let path = dir.join(Self::FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| io_err(&path, "open", e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let who = if holder.is_empty() {
                    "another process".to_string()
                } else {
                    format!("process {holder}")
                };
                return Err(CampaignError(format!(
                    "{}: the campaign folder is in use by {who} (it holds {}); wait for it to end or stop it",
                    dir.display(),
                    path.display()
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_err(&path, "lock", e)),
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .map_err(|e| io_err(&path, "write", e))?;
        Ok(Lock { _file: file })
    }
}

/// One run of the plan: the expanded run and its run file `DIR/plan/<id>.toml`.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// The expanded run.
    pub run: ExpandedRun,
    /// Its run file in `DIR/plan/`.
    pub file: PathBuf,
}

impl PlannedRun {
    /// `DIR/plan/<id>.log`: the console output of the run's process while it runs.
    pub fn log(&self) -> PathBuf {
        self.file.with_extension("log")
    }

    /// `DIR/plan/<id>.ran`: the hash of the run file a process was started on, written before
    /// it starts, so that a folder its process finished is recognised later even when the
    /// campaign did not see the end.
    pub fn ran(&self) -> PathBuf {
        self.file.with_extension("ran")
    }
}

/// The checked plan of a campaign, in its locked folder.
#[derive(Debug)]
pub struct Plan {
    /// The campaign.
    pub campaign: Campaign,
    /// The campaign folder (absolute).
    pub dir: PathBuf,
    /// The runs, in the order of the product.
    pub runs: Vec<PlannedRun>,
    _lock: Lock,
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

impl Plan {
    /// The plan stage: takes the lock of the campaign folder `dir`, writes the expanded runs
    /// to `DIR/plan/` and checks each with the run-file parser `validate` (whose `Err` is its
    /// `FILE:LINE: key: message` line) and for plugin libraries that do not exist. An error
    /// names the campaign or base file and line.
    pub fn write(
        campaign: Campaign,
        dir: &Path,
        runs: Vec<ExpandedRun>,
        validate: &dyn Fn(&Path, &str) -> Result<(), String>,
    ) -> Result<Plan, CampaignError> {
        let dir = absolute(dir);
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, "create", e))?;
        let lock = Lock::take(&dir)?;
        let plan_dir = dir.join("plan");
        std::fs::create_dir_all(&plan_dir).map_err(|e| io_err(&plan_dir, "create", e))?;
        let mut planned = Vec::with_capacity(runs.len());
        for run in runs {
            let file = plan_dir.join(format!("{}.toml", run.id));
            write_if_changed(&file, &run.text)?;
            if let Err(msg) = validate(&file, &run.text) {
                return Err(CampaignError(run.map_error(&file, &msg)));
            }
            run.check_plugins_exist()?;
            planned.push(PlannedRun { run, file });
        }
        Ok(Plan {
            campaign,
            dir,
            runs: planned,
            _lock: lock,
        })
    }

    /// `DIR/results.sqlite`.
    pub fn db_path(&self) -> PathBuf {
        self.dir.join("results.sqlite")
    }
}

/// How a run's process ended, as the campaign learnt it (from its child, from a Slurm task's
/// exit record, or from the folder a process finished unseen).
#[derive(Debug, Clone)]
pub struct Ended {
    /// The run file the process ran (its text goes into the folder as `run.toml`).
    pub run_file_text: String,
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

/// What the database says of a planned run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Settled {
    /// Completed with this run file, and its folder is still there.
    Completed,
    /// Failed with this run file (and not to be retried).
    Failed,
    /// To do.
    No,
}

/// The import stage: the campaign's results database.
pub struct Import {
    db: Db,
}

impl Import {
    /// Opens (or creates) `DIR/results.sqlite` of a plan.
    pub fn open(plan: &Plan) -> Result<Import, CampaignError> {
        Ok(Import {
            db: Db::open(&plan.db_path()).map_err(db_err)?,
        })
    }

    /// The status and run-file hash the database holds for a run.
    pub fn status(
        &self,
        r: &PlannedRun,
    ) -> Result<Option<(Status, Option<String>)>, CampaignError> {
        self.db.status_of(&r.run.dir).map_err(db_err)
    }

    /// Whether a run needs nothing more: completed with its current run file and its folder
    /// still there, or failed with it (unless `retry_failed`).
    pub fn settled(&self, r: &PlannedRun, retry_failed: bool) -> Result<Settled, CampaignError> {
        Ok(match self.status(r)? {
            Some((Status::Completed, Some(h)))
                if h == r.run.hash && r.run.dir.join("report.json").is_file() =>
            {
                Settled::Completed
            }
            Some((Status::Failed, Some(h))) if h == r.run.hash && !retry_failed => Settled::Failed,
            _ => Settled::No,
        })
    }

    /// A folder whose process finished, with the current run file, without the campaign
    /// seeing its end (its campaign was killed before it could import it, so the database
    /// holds no row of it): what to import it with, if it is one.
    pub fn finished_unseen(&self, r: &PlannedRun) -> Result<Option<Ended>, CampaignError> {
        if self.status(r)?.is_some() {
            return Ok(None);
        }
        Ok(self.unseen_end(r))
    }

    fn unseen_end(&self, r: &PlannedRun) -> Option<Ended> {
        let ran = std::fs::read_to_string(r.ran()).ok()?;
        if ran.trim() != r.run.hash {
            return None;
        }
        let rec = db::record_from_dir(&r.run.dir);
        if !matches!(rec.stop_reason.as_str(), "steps" | "duration") {
            return None;
        }
        Some(Ended {
            run_file_text: r.run.text.clone(),
            log: r.log(),
            exit_code: None,
            signalled: false,
            started_at: None,
            host: (None, None),
            wall_s: None,
            fallback_message: None,
        })
    }

    /// After a run's process ended: its run file and console output go into its folder, the
    /// folder into the database (replacing the run's row), in one transaction. Returns the
    /// status and the error line of a failed or interrupted run.
    pub fn ended(
        &mut self,
        c: &Campaign,
        r: &PlannedRun,
        e: &Ended,
    ) -> Result<(Status, Option<String>), CampaignError> {
        let run = &r.run;
        std::fs::create_dir_all(&run.dir).map_err(|err| io_err(&run.dir, "create", err))?;
        let toml = run.dir.join("run.toml");
        std::fs::write(&toml, &e.run_file_text).map_err(|err| io_err(&toml, "write", err))?;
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
        rec.run_file_hash = Some(sha256_hex(e.run_file_text.as_bytes()));
        rec.exit_code = e.exit_code;
        rec.started_at = rec.started_at.or_else(|| e.started_at.clone());
        rec.host = rec.host.or_else(|| e.host.0.clone());
        rec.kernel = rec.kernel.or_else(|| e.host.1.clone());
        rec.wall_s = e.wall_s;
        let completed = rec.status == Status::Completed;
        let unseen = e.exit_code.is_none() && e.fallback_message.is_none() && !e.signalled;
        if e.signalled && !(completed && rec.exit_code.is_none_or(|c| c == 0)) {
            // (A run that reached its steps as the signal came stays completed.)
            rec.status = Status::Interrupted;
        } else if completed && rec.exit_code != Some(0) && !unseen {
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
                .unwrap_or_else(|| match rec.exit_code {
                    Some(code) => format!("exit status {code}"),
                    None => "no exit status was recorded".to_string(),
                });
            rec.message = Some(run.map_error(&r.file, &line));
        }
        self.db.insert(&rec).map_err(db_err)?;
        Ok((rec.status, rec.message))
    }
}

/// The execute stage: runs what a plan still has to do and imports every run that ends.
pub trait Executor {
    /// What it did.
    type Report;

    /// Runs the runs of `plan` that `import` does not hold as settled.
    fn execute(&mut self, plan: &Plan, import: &mut Import) -> Result<Self::Report, CampaignError>;
}
