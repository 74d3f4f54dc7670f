//! The runs: starting a child `rt-runner run`, knowing the current one, listing the
//! folders under `ROOT/runs`.
//!
//! Each child runs in its own process group with `PR_SET_PDEATHSIG` = SIGTERM, started by a
//! thread of its own that waits for it (the death signal follows the thread that forked).
//! When the child ends, the service writes `serve.json` into its folder (the exit status,
//! the run file, the times) and moves the child's output there as `run.log`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use serde_json::{json, Value};
use tokio::sync::watch;

use crate::control;

/// The run the service runs now.
#[derive(Debug, Clone)]
pub struct Current {
    /// Its id, the name of its folder under `ROOT/runs`.
    pub id: String,
    /// Its folder (created by the run).
    pub dir: PathBuf,
    /// Its control socket.
    pub socket: PathBuf,
    /// Its process group.
    pub pgid: u32,
    /// The run file, relative to the root.
    pub run_file: String,
    /// When it was started (UTC).
    pub started_at: String,
    /// How the child ended, once it has: `exit status 0`, `killed by signal 9`.
    pub ended: watch::Receiver<Option<String>>,
}

/// Why a start failed: the status to answer with and one line (and the running run's id
/// for a 409).
#[derive(Debug)]
pub struct StartError {
    /// 404, 409, 422 or 500.
    pub code: u16,
    /// One line.
    pub message: String,
    /// The run that runs (409) or that ended at start (422).
    pub id: Option<String>,
}

fn start_err(code: u16, message: impl Into<String>) -> StartError {
    StartError {
        code,
        message: message.into(),
        id: None,
    }
}

/// The runs of one service.
pub struct Runs {
    root: PathBuf,
    exe: PathBuf,
    current: Mutex<Option<Current>>,
}

/// What to start: the run file (absolute, confined to the root) and its overrides.
pub struct StartPlan {
    /// The run file.
    pub file: PathBuf,
    /// The run file as the client named it (relative to the root).
    pub shown: String,
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--period-us`.
    pub period_us: Option<u64>,
}

impl Runs {
    /// The runs under `root` (canonical), started with the binary `exe`.
    pub fn new(root: PathBuf, exe: PathBuf) -> Self {
        Runs {
            root,
            exe,
            current: Mutex::new(None),
        }
    }

    /// The run folder `ROOT/runs`.
    pub fn runs_dir(&self) -> PathBuf {
        self.root.join("runs")
    }

    /// The current run, if one runs (or is still ending).
    pub fn current(&self) -> Option<Current> {
        self.current
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// The current run if its id is `id`.
    pub fn current_if(&self, id: &str) -> Option<Current> {
        self.current().filter(|c| c.id == id)
    }

    /// Starts a run, waits until its control socket answers, and returns its id.
    pub async fn start(self: &std::sync::Arc<Self>, plan: StartPlan) -> Result<String, StartError> {
        let (current, argv) = {
            let mut slot = self.current.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(c) = slot.as_ref() {
                return Err(StartError {
                    code: 409,
                    message: format!("run {} is running: one run at a time", c.id),
                    id: Some(c.id.clone()),
                });
            }
            let id = self.new_id(&plan.file);
            let dir = self.runs_dir().join(&id);
            let socket = socket_path(&self.runs_dir(), &id);
            let _ = std::fs::remove_file(&socket);
            let mut argv: Vec<String> = vec![
                "run".into(),
                plan.file.display().to_string(),
                "--out".into(),
                dir.display().to_string(),
                "--control".into(),
                socket.display().to_string(),
            ];
            if let Some(s) = plan.steps {
                argv.extend(["--steps".into(), s.to_string()]);
            }
            if let Some(p) = plan.period_us {
                argv.extend(["--period-us".into(), p.to_string()]);
            }
            // Keep the service's threads off the run's RT CPU.
            let rt_cpu = rt_cpu_of(&plan.file);
            let _ = crate::os::set_all_threads_affinity(&crate::os::service_cpus(rt_cpu));
            let (tx, rx) = watch::channel(None);
            let pgid = self.spawn(&id, &dir, &socket, &argv, &plan.shown, tx)?;
            let c = Current {
                id,
                dir,
                socket,
                pgid,
                run_file: plan.shown.clone(),
                started_at: crate::time::now_iso(),
                ended: rx,
            };
            *slot = Some(c.clone());
            (c, argv)
        };
        let _ = argv;
        // Wait for the socket, or for the child's end.
        let mut ended = current.ended.clone();
        let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
        loop {
            if let Some(how) = ended.borrow_and_update().clone() {
                let log = self.runs_dir().join(&current.id).join("run.log");
                let last = last_line(&log).unwrap_or_default();
                return Err(StartError {
                    code: 422,
                    message: format!("run {} ended at its start ({how}): {last}", current.id),
                    id: Some(current.id.clone()),
                });
            }
            if control::status(&current.socket).await.is_ok() {
                return Ok(current.id);
            }
            if tokio::time::Instant::now() > deadline {
                let _ = crate::os::signal_group(current.pgid, libc::SIGTERM);
                return Err(StartError {
                    code: 500,
                    message: format!(
                        "run {}: its control socket did not answer within 20 s; it was sent SIGTERM",
                        current.id
                    ),
                    id: Some(current.id.clone()),
                });
            }
            let _ = tokio::time::timeout(Duration::from_millis(50), ended.changed()).await;
        }
    }

    fn new_id(&self, file: &Path) -> String {
        let stem: String = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .take(40)
            .collect();
        let base = format!("{}-{stem}", crate::time::now_compact());
        let mut id = base.clone();
        let mut n = 2;
        while self.runs_dir().join(&id).exists()
            || self.runs_dir().join(format!(".{id}.log")).exists()
        {
            id = format!("{base}-{n}");
            n += 1;
        }
        id
    }

    fn spawn(
        self: &std::sync::Arc<Self>,
        id: &str,
        dir: &Path,
        socket: &Path,
        argv: &[String],
        shown: &str,
        ended: watch::Sender<Option<String>>,
    ) -> Result<u32, StartError> {
        let log = self.runs_dir().join(format!(".{id}.log"));
        let out = std::fs::File::create(&log)
            .map_err(|e| start_err(500, format!("{}: {e}", log.display())))?;
        let err = out
            .try_clone()
            .map_err(|e| start_err(500, format!("{}: {e}", log.display())))?;
        let mut cmd = Command::new(&self.exe);
        cmd.args(argv)
            .current_dir(&self.root)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err);
        crate::os::child_settings(&mut cmd);
        let (pid_tx, pid_rx) = std::sync::mpsc::channel();
        let me = std::sync::Arc::clone(self);
        let record = Record {
            id: id.to_string(),
            dir: dir.to_path_buf(),
            socket: socket.to_path_buf(),
            log,
            run_file: shown.to_string(),
            argv: argv.to_vec(),
            started_at: crate::time::now_iso(),
        };
        let exe = self.exe.clone();
        std::thread::Builder::new()
            .name(format!("run {id}"))
            .spawn(move || {
                // This thread forks the child and lives as long as it: PR_SET_PDEATHSIG
                // fires when the forking thread ends.
                let mut child = match cmd.spawn() {
                    Ok(c) => c,
                    Err(e) => {
                        let _ = pid_tx.send(Err(format!("{}: {e}", exe.display())));
                        return;
                    }
                };
                let _ = pid_tx.send(Ok(child.id()));
                let how = match child.wait() {
                    Ok(s) => describe_exit(s),
                    Err(e) => format!("lost: {e}"),
                };
                me.finish(&record, &how);
                let _ = ended.send(Some(how));
            })
            .map_err(|e| start_err(500, format!("cannot start a thread: {e}")))?;
        match pid_rx.recv() {
            Ok(Ok(pid)) => Ok(pid),
            Ok(Err(e)) => Err(start_err(500, e)),
            Err(_) => Err(start_err(500, "the run's thread ended at once")),
        }
    }

    /// After the child's end: `serve.json` and `run.log` into its folder, the socket
    /// removed, the slot freed, the service's threads back on every CPU.
    fn finish(&self, r: &Record, how: &str) {
        let _ = std::fs::create_dir_all(&r.dir);
        let _ = std::fs::rename(&r.log, r.dir.join("run.log"));
        let _ = std::fs::remove_file(&r.socket);
        let record = json!({
            "id": r.id,
            "run_file": r.run_file,
            "argv": r.argv,
            "started_at": r.started_at,
            "ended_at": crate::time::now_iso(),
            "exit": how,
        });
        let text = serde_json::to_string_pretty(&record).unwrap_or_default() + "\n";
        let tmp = r.dir.join(".serve.json.tmp");
        if std::fs::write(&tmp, text).is_ok() {
            let _ = std::fs::rename(&tmp, r.dir.join("serve.json"));
        }
        let mut slot = self.current.lock().unwrap_or_else(|p| p.into_inner());
        if slot.as_ref().map(|c| c.id.as_str()) == Some(r.id.as_str()) {
            *slot = None;
        }
        let _ = crate::os::set_all_threads_affinity(&crate::os::service_cpus(None));
    }

    /// Asks the current run `id` to stop at the next cycle boundary; when it has not ended
    /// 5 s later (a plugin hangs, the process is stopped) its process group gets SIGTERM,
    /// and 3 s after that SIGKILL.
    pub async fn stop(&self, id: &str) -> Result<(), control::ControlError> {
        let c = self.current_if(id).ok_or_else(|| control::ControlError {
            code: 409,
            message: format!("run {id} is not running"),
        })?;
        let asked = control::open(&c.socket, &json!({"op": "stop"}), Duration::from_secs(3)).await;
        if asked.is_err() {
            let _ = crate::os::signal_group(c.pgid, libc::SIGTERM);
        }
        let mut ended = c.ended.clone();
        tokio::spawn(async move {
            for (wait_s, sig) in [(5, libc::SIGTERM), (3, libc::SIGKILL)] {
                let done = tokio::time::timeout(
                    Duration::from_secs(wait_s),
                    ended.wait_for(|e| e.is_some()),
                )
                .await;
                if done.is_ok() {
                    return;
                }
                let _ = crate::os::signal_group(c.pgid, sig);
            }
        });
        Ok(())
    }

    /// At the service's end: stops the current run and waits up to 15 s for it.
    pub async fn shutdown(&self) {
        if let Some(c) = self.current() {
            let _ = self.stop(&c.id).await;
            let mut ended = c.ended.clone();
            let _ = tokio::time::timeout(Duration::from_secs(15), ended.wait_for(|e| e.is_some()))
                .await;
        }
    }

    /// One run folder as `GET /runs` lists it.
    pub async fn describe(&self, id: &str) -> Option<Value> {
        let dir = self.runs_dir().join(id);
        if !dir.is_dir() && self.current_if(id).is_none() {
            return None;
        }
        if let Some(c) = self.current_if(id) {
            let live = control::status(&c.socket).await.ok();
            let field = |k: &str| {
                live.as_ref()
                    .and_then(|l| l.get(k))
                    .cloned()
                    .unwrap_or(Value::Null)
            };
            return Some(json!({
                "id": id, "status": "running", "run_file": c.run_file,
                "stop_reason": Value::Null, "started_at": c.started_at,
                "cycles": field("cycles"), "deadline_misses": field("deadline_misses"),
            }));
        }
        Some(describe_folder(id, &dir))
    }

    /// Every run folder, newest first.
    pub async fn list(&self) -> Vec<Value> {
        let mut ids: Vec<String> = std::fs::read_dir(self.runs_dir())
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .filter(|e| e.file_type().map(|t| t.is_dir()).unwrap_or(false))
                    .filter_map(|e| e.file_name().to_str().map(str::to_string))
                    .filter(|n| crate::paths::check_name("run", n).is_ok())
                    .collect()
            })
            .unwrap_or_default();
        if let Some(c) = self.current() {
            if !ids.contains(&c.id) {
                ids.push(c.id);
            }
        }
        ids.sort_unstable_by(|a, b| b.cmp(a));
        let mut out = Vec::with_capacity(ids.len());
        for id in ids.iter().take(1000) {
            if let Some(v) = self.describe(id).await {
                out.push(v);
            }
        }
        out
    }
}

struct Record {
    id: String,
    dir: PathBuf,
    socket: PathBuf,
    log: PathBuf,
    run_file: String,
    argv: Vec<String>,
    started_at: String,
}

/// A finished (or abandoned) run folder: `report.json` says how it ended; without one,
/// `serve.json` says how its process ended.
pub fn describe_folder(id: &str, dir: &Path) -> Value {
    let read = |name: &str| -> Option<Value> {
        let text = std::fs::read(dir.join(name)).ok()?;
        serde_json::from_slice(&text).ok()
    };
    let serve = read("serve.json");
    let run_file = serve
        .as_ref()
        .and_then(|s| s.get("run_file"))
        .cloned()
        .unwrap_or(Value::Null);
    // A run writes a placeholder report ("incomplete") at its start and the real one at its
    // end: a placeholder left behind means the process died before its end.
    let report = read("report.json")
        .filter(|r| r.get("stop_reason").and_then(Value::as_str) != Some("incomplete"));
    if let Some(rep) = report {
        let f = |k: &str| rep.get(k).cloned().unwrap_or(Value::Null);
        return json!({
            "id": id, "status": "finished", "run_file": run_file,
            "stop_reason": f("stop_reason"), "started_at": f("start_time"),
            "cycles": f("cycles"), "deadline_misses": f("deadline_misses"),
        });
    }
    let (status, reason, started) = match &serve {
        Some(s) => (
            "failed",
            s.get("exit").cloned().unwrap_or(Value::Null),
            s.get("started_at").cloned().unwrap_or(Value::Null),
        ),
        None => ("incomplete", Value::Null, Value::Null),
    };
    json!({
        "id": id, "status": status, "run_file": run_file, "stop_reason": reason,
        "started_at": started, "cycles": Value::Null, "deadline_misses": Value::Null,
    })
}

/// `exit status 0`, `killed by signal 9`.
fn describe_exit(s: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "ended".to_string(),
    }
}

/// The socket of run `id`: `ROOT/runs/.ID.sock`, or one in the temporary folder when that
/// path is too long for a Unix socket (108 bytes).
fn socket_path(runs: &Path, id: &str) -> PathBuf {
    let p = runs.join(format!(".{id}.sock"));
    if p.as_os_str().len() < 100 {
        p
    } else {
        std::env::temp_dir().join(format!("rt-serve-{}-{id}.sock", std::process::id()))
    }
}

/// `[realtime] cpu` of a run file, if it names one.
fn rt_cpu_of(file: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(file).ok()?;
    let t: toml::Table = text.parse().ok()?;
    let cpu = t.get("realtime")?.get("cpu")?.as_integer()?;
    usize::try_from(cpu).ok()
}

/// The error line of a child's output (the first `rt-runner: ...` or `error: ...` line), or
/// its last non-empty line; at most 300 characters.
fn last_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text
        .lines()
        .find(|l| l.starts_with("rt-runner: ") || l.starts_with("error: "))
        .or_else(|| text.lines().rev().find(|l| !l.trim().is_empty()))?;
    Some(line.chars().take(300).collect())
}
