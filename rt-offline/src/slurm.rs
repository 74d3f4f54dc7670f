//! Campaigns on Slurm: a job array with one task per expanded run, each task running
//! `rt-runner run` on its run file; the finished run folders are imported into the results
//! database afterwards (the campaign folder is on a file system the nodes share).
//!
//! Layout, in addition to [`crate::exec`]'s:
//! - `DIR/campaign.sbatch`: the job array, for the runs that had not completed when it was
//!   written (array index `i` runs the `i`-th of its list);
//! - `DIR/slurm/<id>.toml`, `.started`, `.log`, `.exit`: what a task ran, where and when it
//!   started, its console output and its exit record (written last, atomically);
//!   `.exit.collected` once imported;
//! - `DIR/slurm/submitted`: `JOB_INDEX RUN_ID` per submitted task (`--submit` writes it);
//! - `DIR/slurm/%A_%a.out`: Slurm's own output of a task (empty unless the task script itself
//!   fails).
//!
//! Collecting imports every run whose current task left an exit record. A task that is no
//! longer queued or running (as `squeue` says) but left none (cancelled, out of time, its
//! node failed) is imported as `interrupted`, so nothing is lost; a task still queued or
//! running is counted and left for the next collection. Collecting again changes nothing.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::campaign::{Campaign, CampaignError, ExpandedRun, Mode};
use crate::db::Status;
use crate::plan::{io_err, sh_path, Ended, Executor, Import, Plan, PlannedRun, Settled};

/// The environment variable that names, at submission, the `rt-runner` the tasks run
/// (default: the binary that wrote the job script).
pub const EXE_ENV: &str = "RT_RUNNER_EXE";

/// The option of `rt-runner run` that realtime tasks get: the RT thread takes the first CPU
/// of the process's affinity mask (the CPUs Slurm gave the task), not `realtime.cpu`.
pub const CPU_FROM_AFFINITY: &str = "--cpu-from-affinity";

/// What the Slurm executor does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// `--slurm`: collect, then write the job script.
    Write,
    /// `--submit`: collect, write the job script and submit it.
    Submit,
    /// `--collect`: import the finished tasks only.
    Collect,
}

/// The Slurm executor: a job array with one task per run still to do.
pub struct Slurm {
    /// What to do.
    pub action: Action,
    /// `--retry-failed`: failed runs go into the job array again.
    pub retry_failed: bool,
    /// The `rt-runner` binary the tasks run (absolute).
    pub exe: PathBuf,
    /// Extra `sbatch` arguments for `--submit` (`--partition=rt`, `--exclusive`, ...).
    pub sbatch_args: Vec<String>,
}

/// What the Slurm executor did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Report {
    /// `--collect`.
    Collected(Collected),
    /// `--slurm` or `--submit`.
    Prepared(Prepared),
}

/// Where each run of a campaign stands.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Collected {
    /// The campaign folder.
    pub dir: PathBuf,
    /// Runs in the product.
    pub total: usize,
    /// Imported now, by status.
    pub completed: usize,
    /// Imported now as failed.
    pub failed: usize,
    /// Imported now as interrupted (the task was stopped, or ended without an exit record).
    pub interrupted: usize,
    /// Already in the database from an earlier collection (or a local run).
    pub already: usize,
    /// Tasks still queued.
    pub queued: usize,
    /// Tasks running.
    pub running: usize,
    /// Tasks without an exit record that `squeue` could not be asked about.
    pub unknown: usize,
    /// Runs never submitted (and not in the database).
    pub not_submitted: usize,
    /// One line per run imported now as failed or interrupted.
    pub problems: Vec<String>,
    /// Why `squeue` could not say which tasks are alive, if it could not.
    pub squeue_error: Option<String>,
    /// The database's statuses of this campaign's runs, after collecting.
    pub in_db: BTreeMap<&'static str, usize>,
}

impl Collected {
    /// The summary for stdout; `hint` is the command line to repeat, quoted for the shell.
    pub fn summary(&self, hint: &str) -> String {
        let mut s = format!(
            "campaign folder {}\n{} runs: {} collected now ({} completed, {} failed, {} interrupted), {} collected before, {} queued, {} running, {} not submitted\n",
            self.dir.display(),
            self.total,
            self.completed + self.failed + self.interrupted,
            self.completed,
            self.failed,
            self.interrupted,
            self.already,
            self.queued,
            self.running,
            self.not_submitted,
        );
        for p in &self.problems {
            s.push_str(&format!("{p}\n"));
        }
        if self.unknown > 0 {
            s.push_str(&format!(
                "{} runs have no exit record yet and squeue cannot say whether their tasks are alive ({}); collect again where squeue works\n",
                self.unknown,
                self.squeue_error.as_deref().unwrap_or("no answer")
            ));
        }
        let db: Vec<String> = self.in_db.iter().map(|(k, v)| format!("{v} {k}")).collect();
        s.push_str(&format!(
            "database: {} ({})\n",
            self.dir.join("results.sqlite").display(),
            if db.is_empty() {
                "no runs".to_string()
            } else {
                db.join(", ")
            }
        ));
        if self.queued + self.running + self.unknown > 0 {
            s.push_str(&format!(
                "collect again when the tasks have ended: {hint} --collect\n"
            ));
        } else {
            s.push_str(&format!(
                "compare: rt-runner compare {}\n",
                sh_path(&self.dir)
            ));
        }
        s
    }

    /// Runs of this campaign the database holds as failed or interrupted.
    pub fn not_completed_in_db(&self) -> usize {
        self.in_db.get("failed").copied().unwrap_or(0)
            + self.in_db.get("interrupted").copied().unwrap_or(0)
    }
}

/// What `--slurm` (and `--submit`) did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prepared {
    /// The collection done first (so that finished runs are not submitted again).
    pub collected: Collected,
    /// The job script, when there was something to submit.
    pub sbatch: Option<PathBuf>,
    /// The runs in it.
    pub tasks: usize,
    /// The Slurm job id, after `--submit`.
    pub job: Option<String>,
}

/// A one-line `key=value ...` record of the task files.
fn fields(text: &str) -> BTreeMap<String, String> {
    text.split_whitespace()
        .filter_map(|w| w.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn read_fields(path: &Path) -> Option<BTreeMap<String, String>> {
    std::fs::read_to_string(path).ok().map(|t| fields(&t))
}

/// `JOB_INDEX` → the job id as a number, for "which is newer".
fn job_number(task: &str) -> u64 {
    task.split('_')
        .next()
        .and_then(|j| j.parse().ok())
        .unwrap_or(0)
}

/// The array tasks (`JOB_INDEX`) and jobs Slurm holds as queued or running, from `squeue`.
pub fn alive_tasks() -> Result<HashSet<String>, String> {
    let out = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i"])
        .output()
        .map_err(|e| format!("squeue: cannot run it: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "squeue failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
                .trim()
                .replace('\n', "; ")
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
        .collect())
}

/// The latest submitted task of each run (`DIR/slurm/submitted`).
fn submitted(state: &Path) -> BTreeMap<String, String> {
    let mut m: BTreeMap<String, String> = BTreeMap::new();
    for line in std::fs::read_to_string(state.join("submitted"))
        .unwrap_or_default()
        .lines()
    {
        if let Some((task, id)) = line.split_once(' ') {
            let newer = m
                .get(id)
                .is_none_or(|old| job_number(task) >= job_number(old));
            if newer {
                m.insert(id.to_string(), task.to_string());
            }
        }
    }
    m
}

enum Where {
    Collected,
    Ended(BTreeMap<String, String>),
    Alive { running: bool },
    Lost { task: String, started: bool },
    Unknown,
    NotSubmitted,
}

fn where_is(
    state: &Path,
    id: &str,
    submitted: &BTreeMap<String, String>,
    alive: &Result<HashSet<String>, String>,
) -> Where {
    let file = |ext: &str| state.join(format!("{id}.{ext}"));
    let started = read_fields(&file("started"));
    let started_task = started.as_ref().and_then(|f| f.get("task").cloned());
    // The run's current task: the newest of the one that started and the one submitted.
    let current = match (started_task.clone(), submitted.get(id).cloned()) {
        (Some(s), Some(q)) => Some(if job_number(&q) > job_number(&s) {
            q
        } else {
            s
        }),
        (s, q) => s.or(q),
    };
    let Some(task) = current else {
        return Where::NotSubmitted;
    };
    let task_of = |ext: &str| read_fields(&file(ext)).filter(|f| f.get("task") == Some(&task));
    if task_of("exit.collected").is_some() {
        return Where::Collected;
    }
    if let Some(f) = task_of("exit") {
        return Where::Ended(f);
    }
    let running = started_task.as_deref() == Some(task.as_str());
    match alive {
        Ok(set) if set.contains(&task) => Where::Alive { running },
        // A pending array shows as `JOB_[0-9]` in some squeue versions even with -r.
        Ok(set)
            if set
                .iter()
                .any(|t| t.starts_with(&format!("{}_[", job_number(&task)))) =>
        {
            Where::Alive { running }
        }
        Ok(_) => Where::Lost {
            task,
            started: running,
        },
        Err(_) => Where::Unknown,
    }
}

/// Writes `text` to `path` through a temporary file and a rename.
fn write_atomic(path: &Path, text: &str) -> Result<(), CampaignError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| io_err(path, "write", e))
}

fn import_task(
    import: &mut Import,
    c: &Campaign,
    r: &PlannedRun,
    state: &Path,
    exit: &BTreeMap<String, String>,
) -> Result<(Status, Option<String>), CampaignError> {
    let file = |ext: &str| state.join(format!("{}.{ext}", r.run.id));
    let started = read_fields(&file("started")).unwrap_or_default();
    let text = std::fs::read_to_string(file("toml")).unwrap_or_else(|_| r.run.text.clone());
    let num = |k: &str| exit.get(k).and_then(|v| v.parse::<f64>().ok());
    let task = exit.get("task").cloned().unwrap_or_default();
    let lost = exit.get("lost").is_some_and(|v| v == "1");
    let exit_code = exit.get("code").and_then(|v| v.parse().ok());
    let exit_file = file("exit");
    let ended = Ended {
        run_file_text: text,
        log: file("log"),
        exit_code,
        signalled: lost || exit.get("signalled").is_some_and(|v| v == "1"),
        started_at: started.get("started_at").cloned(),
        host: (started.get("host").cloned(), None),
        wall_s: num("end_s")
            .zip(num("start_s"))
            .map(|(e, s)| e - s)
            .filter(|w| *w >= 0.0),
        fallback_message: if lost {
            Some(if started.get("task") == Some(&task) {
                format!("Slurm task {task} ended without an exit record (cancelled, out of time, or its node failed)")
            } else {
                format!("Slurm task {task} ended before it started (cancelled while queued?)")
            })
        } else if exit_code.is_none() {
            Some(format!(
                "Slurm task {task}: its exit record {} holds no exit code",
                exit_file.display()
            ))
        } else {
            None
        },
    };
    let result = import.ended(c, r, &ended)?;
    std::fs::rename(&exit_file, file("exit.collected"))
        .map_err(|e| io_err(&exit_file, "mark as collected", e))?;
    Ok(result)
}

/// The runs of a plan whose Slurm tasks are queued or running, or that were submitted while
/// `squeue` cannot say whether they still are: `(queued or running, unknown)`.
pub fn pending(plan: &Plan) -> (usize, usize) {
    let state = plan.dir.join("slurm");
    let submitted = submitted(&state);
    if submitted.is_empty() {
        return (0, 0);
    }
    let alive = alive_tasks();
    let (mut alive_n, mut unknown) = (0, 0);
    for r in &plan.runs {
        match where_is(&state, &r.run.id, &submitted, &alive) {
            Where::Alive { .. } => alive_n += 1,
            Where::Unknown => unknown += 1,
            _ => {}
        }
    }
    (alive_n, unknown)
}

/// Imports every finished task's run folder into `DIR/results.sqlite` (see the module docs).
fn collect(plan: &Plan, import: &mut Import) -> Result<Collected, CampaignError> {
    let out = &plan.dir;
    let c = &plan.campaign;
    let state = out.join("slurm");
    let submitted = submitted(&state);
    let alive = alive_tasks();
    let mut got = Collected {
        dir: out.clone(),
        total: plan.runs.len(),
        squeue_error: alive.as_ref().err().cloned(),
        ..Collected::default()
    };
    for r in &plan.runs {
        let exit = match where_is(&state, &r.run.id, &submitted, &alive) {
            Where::Ended(f) => f,
            Where::Lost { task, started } => {
                let rec = format!("task={task} lost=1 started={}\n", u8::from(started));
                write_atomic(&state.join(format!("{}.exit", r.run.id)), &rec)?;
                fields(&rec)
            }
            Where::Collected => {
                got.already += 1;
                continue;
            }
            Where::Alive { running: true } => {
                got.running += 1;
                continue;
            }
            Where::Alive { running: false } => {
                got.queued += 1;
                continue;
            }
            Where::Unknown => {
                got.unknown += 1;
                continue;
            }
            Where::NotSubmitted => {
                match import.status(r)? {
                    Some(_) => got.already += 1,
                    None => got.not_submitted += 1,
                }
                continue;
            }
        };
        let (status, message) = import_task(import, c, r, &state, &exit)?;
        match status {
            Status::Completed => got.completed += 1,
            Status::Failed => got.failed += 1,
            Status::Interrupted => got.interrupted += 1,
        }
        if let Some(m) = message {
            got.problems.push(format!("{}: {m}", status.name()));
        }
    }
    for r in &plan.runs {
        if let Some((s, _)) = import.status(r)? {
            *got.in_db.entry(s.name()).or_default() += 1;
        }
    }
    Ok(got)
}

/// Single-quoted for bash, always (the job script's values).
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The job script of a campaign's runs `todo` (see the module docs).
pub fn job_script(c: &Campaign, out: &Path, exe: &Path, todo: &[&ExpandedRun]) -> String {
    let (resources, extra) = match c.mode {
        // Free-run tasks share nodes: one CPU each.
        Mode::FreeRun => ("#SBATCH --cpus-per-task=1\n", ""),
        // The RT thread and the logger, each on a CPU of its own.
        Mode::Realtime => ("#SBATCH --cpus-per-task=2\n", CPU_FROM_AFFINITY),
    };
    let mut ids = String::new();
    for r in todo {
        ids.push_str(&format!("    {}\n", sh_quote(&r.id)));
    }
    format!(
        r#"#!/bin/bash
# The Slurm job array of campaign {name} ({file}), mode {mode}: one task per run that
# had not completed when this file was written; task i runs the i-th run of the list below
# with `rt-runner run` on its expanded run file.
#   submit:  sbatch {script}   (or: rt-runner campaign CAMPAIGN_FILE --submit)
#   collect: rt-runner campaign CAMPAIGN_FILE --collect
# (with the same --out as here). The tasks run {exe_shown};
# set {env} when submitting to run another (its path on the nodes).
#SBATCH --job-name={name}
#SBATCH --array=0-{last}
#SBATCH --ntasks=1
{resources}#SBATCH --chdir={out_shown}
#SBATCH --output=slurm/%A_%a.out
set -u
default_exe={exe}
exe="${{{env}:-$default_exe}}"
out={out}
runs=(
{ids})
i="${{SLURM_ARRAY_TASK_ID:?run this file with sbatch}}"
id="${{runs[$i]}}"
task="${{SLURM_ARRAY_JOB_ID}}_$i"
state="$out/slurm/$id"
run="$out/runs/$id"
# A folder of an earlier attempt is kept in attempts/.
if [ -e "$run" ]; then
    mkdir -p "$out/attempts"
    n=1
    while [ -e "$out/attempts/$id.$n" ]; do n=$((n + 1)); done
    mv "$run" "$out/attempts/$id.$n"
fi
rm -f "$state.exit"
cp "$out/plan/$id.toml" "$state.toml"
cpus="$(sed -n 's/^Cpus_allowed_list:[[:space:]]*//p' /proc/self/status)"
printf 'task=%s host=%s started_at=%s cpus=%s\n' "$task" "$(hostname)" \
    "$(date -u +%Y-%m-%dT%H:%M:%SZ)" "$cpus" >"$state.started"
# Slurm's SIGTERM (scancel, the time limit) reaches rt-runner too, which stops at a cycle
# boundary; the trap only lets this script write the exit record after it.
signalled=0
trap 'signalled=1' TERM INT
start_s="$(date +%s.%N)"
"$exe" run "$out/plan/$id.toml" {extra} >"$state.log" 2>&1
code=$?
printf 'task=%s code=%s signalled=%s start_s=%s end_s=%s\n' "$task" "$code" "$signalled" \
    "$start_s" "$(date +%s.%N)" >"$state.exit.tmp"
mv "$state.exit.tmp" "$state.exit"
exit "$code"
"#,
        name = c.name,
        file = c.path.display(),
        mode = c.mode.name(),
        script = out.join("campaign.sbatch").display(),
        exe_shown = exe.display(),
        env = EXE_ENV,
        last = todo.len().saturating_sub(1),
        out_shown = out.display(),
        exe = sh_quote(&exe.to_string_lossy()),
        out = sh_quote(&out.to_string_lossy()),
    )
}

/// Checks that a campaign folder can go into `#SBATCH` lines, before anything is written.
pub fn check_dir(dir: &Path) -> Result<(), CampaignError> {
    let shown = dir.to_string_lossy();
    if shown.contains(|ch: char| ch.is_whitespace() || ch == '%') {
        return Err(CampaignError(format!(
            "{shown}: a campaign folder for Slurm must not contain spaces or '%' (#SBATCH lines cannot quote them)"
        )));
    }
    Ok(())
}

impl Executor for Slurm {
    type Report = Report;

    fn execute(&mut self, plan: &Plan, import: &mut Import) -> Result<Report, CampaignError> {
        if self.action == Action::Collect {
            return collect(plan, import).map(Report::Collected);
        }
        check_dir(&plan.dir)?;
        self.prepare(plan, import).map(Report::Prepared)
    }
}

impl Slurm {
    /// `--slurm`: collects what has finished, then writes `DIR/campaign.sbatch` for the runs
    /// that are neither completed (nor failed, unless `retry_failed`) nor queued or running;
    /// with `--submit`, hands it to `sbatch`.
    fn prepare(&self, plan: &Plan, import: &mut Import) -> Result<Prepared, CampaignError> {
        let submit = self.action == Action::Submit;
        let collected = collect(plan, import)?;
        let (c, out) = (&plan.campaign, &plan.dir);
        let state = out.join("slurm");
        std::fs::create_dir_all(&state).map_err(|e| io_err(&state, "create", e))?;
        let submitted = submitted(&state);
        let alive = alive_tasks();
        let mut todo = Vec::new();
        for r in &plan.runs {
            let done = import.settled(r, self.retry_failed)? != Settled::No;
            let pending = matches!(
                where_is(&state, &r.run.id, &submitted, &alive),
                Where::Alive { .. } | Where::Unknown
            ) && (submit || alive.is_ok());
            if !done && !pending {
                todo.push(&r.run);
            }
        }
        self.write_and_submit(c, out, &state, collected, &todo)
    }

    fn write_and_submit(
        &self,
        c: &Campaign,
        out: &Path,
        state: &Path,
        collected: Collected,
        todo: &[&ExpandedRun],
    ) -> Result<Prepared, CampaignError> {
        let submit = self.action == Action::Submit;
        let script = out.join("campaign.sbatch");
        if todo.is_empty() {
            // An old script would submit runs that need nothing.
            let _ = std::fs::remove_file(&script);
            return Ok(Prepared {
                collected,
                sbatch: None,
                tasks: 0,
                job: None,
            });
        }
        write_atomic(&script, &job_script(c, out, &self.exe, todo))?;
        let job = if submit {
            let job = sbatch(&script, &self.sbatch_args)?;
            let mut lines = std::fs::read_to_string(state.join("submitted")).unwrap_or_default();
            for (i, r) in todo.iter().enumerate() {
                lines.push_str(&format!("{job}_{i} {}\n", r.id));
            }
            write_atomic(&state.join("submitted"), &lines)?;
            Some(job)
        } else {
            None
        };
        Ok(Prepared {
            collected,
            sbatch: Some(script),
            tasks: todo.len(),
            job,
        })
    }
}

/// Runs `sbatch --parsable ARGS SCRIPT`; returns the job id. A missing or failing sbatch is a
/// one-line error naming sbatch, with its stderr.
pub fn sbatch(script: &Path, args: &[String]) -> Result<String, CampaignError> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| {
            CampaignError(if e.kind() == std::io::ErrorKind::NotFound {
                format!(
                    "sbatch: not found on PATH (is Slurm installed here?); the job script is {}",
                    script.display()
                )
            } else {
                format!("sbatch: cannot run it: {e}")
            })
        })?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let why = stderr.trim().replace('\n', "; ");
        return Err(CampaignError(format!(
            "sbatch {} failed ({}): {}",
            script.display(),
            out.status,
            if why.is_empty() { "no message" } else { &why }
        )));
    }
    // `--parsable` prints `JOB` or `JOB;CLUSTER`.
    let job = stdout.trim().split(';').next().unwrap_or("").to_string();
    if job.is_empty() || !job.bytes().all(|b| b.is_ascii_digit()) {
        return Err(CampaignError(format!(
            "sbatch {}: no job id in its output '{}'",
            script.display(),
            stdout.trim()
        )));
    }
    Ok(job)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_and_quoting() {
        let f = fields("task=12_3 code=0 signalled=1 start_s=1.5 end_s=3.0\n");
        assert_eq!(f["task"], "12_3");
        assert_eq!(f["signalled"], "1");
        assert_eq!(job_number("12_3"), 12);
        assert_eq!(sh_quote("a'b"), r"'a'\''b'");
        assert_eq!(crate::plan::sh_quote("/plain/path_1.x"), "/plain/path_1.x");
        assert_eq!(crate::plan::sh_quote("a b"), "'a b'");
    }

    #[test]
    fn the_newest_submission_of_a_run_counts() {
        let d = crate::scratch::Scratch::new("offline-slurm").unwrap();
        std::fs::write(d.join("submitted"), "9_0 a\n10_1 a\n9_1 b\n").unwrap();
        let m = submitted(d.path());
        assert_eq!((m["a"].as_str(), m["b"].as_str()), ("10_1", "9_1"));
    }
}
