//! The results database: SQLite (the bundled library, no system one), `DIR/results.sqlite`.
//!
//! Only the campaign process writes it: runs write their folders, and the campaign imports
//! each finished one in one transaction. The journal is WAL, so a campaign killed at any
//! moment leaves a database that opens and holds every run imported before. The schema is
//! versioned with `PRAGMA user_version` ([`SCHEMA_VERSION`]) and documented in the README.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use serde_json::Value;

/// The schema version in `PRAGMA user_version`.
pub const SCHEMA_VERSION: i64 = 1;

const SCHEMA: &str = "
CREATE TABLE runs(
    id INTEGER PRIMARY KEY,
    campaign TEXT,
    set_name TEXT,
    scenario TEXT,
    seed INTEGER,
    dir TEXT NOT NULL UNIQUE,
    run_file_hash TEXT,
    status TEXT NOT NULL CHECK (status IN ('completed', 'failed', 'interrupted')),
    exit_code INTEGER,
    stop_reason TEXT,
    started_at TEXT,
    host TEXT,
    kernel TEXT,
    message TEXT,
    cycles INTEGER,
    deadline_misses INTEGER,
    skipped_periods INTEGER,
    wall_s REAL,
    imported_at TEXT NOT NULL
);
CREATE TABLE kpis(
    run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    value REAL,
    PRIMARY KEY (run_id, name)
);
CREATE TABLE calls(
    run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
    function TEXT NOT NULL,
    min_ns INTEGER,
    p50_ns INTEGER,
    p99_ns INTEGER,
    p999_ns INTEGER,
    max_ns INTEGER,
    PRIMARY KEY (run_id, function)
);
CREATE INDEX runs_by_campaign ON runs(campaign, set_name, scenario);
";

pub use crate::Error as DbError;

/// A run's status in the database.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The run stopped because it reached its steps or its duration.
    Completed,
    /// Any other stop.
    Failed,
    /// The campaign stopped it (Ctrl-C).
    Interrupted,
}

impl Status {
    /// The database's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Status::Completed => "completed",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
        }
    }

    /// The status of a run that ended on its own with `stop_reason`.
    pub fn of_stop(stop_reason: &str) -> Status {
        match stop_reason {
            "steps" | "duration" => Status::Completed,
            _ => Status::Failed,
        }
    }
}

/// Timing of one plugin call, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CallTiming {
    /// Minimum.
    pub min_ns: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Maximum.
    pub max_ns: u64,
}

/// One run as the database holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The campaign's name (none for a run imported on its own).
    pub campaign: Option<String>,
    /// The plugin set's name.
    pub set_name: Option<String>,
    /// The scenario's name.
    pub scenario: Option<String>,
    /// The noise seed.
    pub seed: Option<u64>,
    /// The run folder (absolute).
    pub dir: PathBuf,
    /// SHA-256 of the run file, hex.
    pub run_file_hash: Option<String>,
    /// The status.
    pub status: Status,
    /// The process exit status.
    pub exit_code: Option<i32>,
    /// `report.json`'s stop_reason (`missing-report` when there is none).
    pub stop_reason: String,
    /// ISO 8601 UTC.
    pub started_at: Option<String>,
    /// The host that ran it.
    pub host: Option<String>,
    /// Its kernel release.
    pub kernel: Option<String>,
    /// The error line of a failed run.
    pub message: Option<String>,
    /// Executed cycles.
    pub cycles: Option<u64>,
    /// Deadline misses.
    pub deadline_misses: Option<u64>,
    /// Skipped periods.
    pub skipped_periods: Option<u64>,
    /// Wall-clock seconds of the run's process.
    pub wall_s: Option<f64>,
    /// Control KPIs (`report.json`'s `kpi`); `None` values are nulls (never settled).
    pub kpis: BTreeMap<String, Option<f64>>,
    /// Per-call timing (`report.json`'s `calls`).
    pub calls: BTreeMap<String, CallTiming>,
}

/// Reads what the database needs from a run folder's `report.json` (and `run.toml` for the
/// hash). A missing or unreadable report gives a failed run with stop reason
/// `missing-report`.
pub fn record_from_dir(dir: &Path) -> RunRecord {
    let dir = crate::campaign::absolute(dir);
    let report: Option<Value> = std::fs::read(dir.join("report.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let hash = std::fs::read(dir.join("run.toml"))
        .ok()
        .map(|b| crate::campaign::sha256_hex(&b));
    let r = report.unwrap_or(Value::Null);
    let u = |k: &str| r.get(k).and_then(Value::as_u64);
    let s = |k: &str| r.get(k).and_then(Value::as_str).map(str::to_string);
    let stop_reason = s("stop_reason").unwrap_or_else(|| "missing-report".into());
    let mut kpis = BTreeMap::new();
    if let Some(Value::Object(m)) = r.get("kpi") {
        for (k, v) in m {
            kpis.insert(k.clone(), v.as_f64());
        }
    }
    let mut calls = BTreeMap::new();
    if let Some(Value::Object(m)) = r.get("calls") {
        for (k, v) in m {
            let g = |f: &str| v.get(f).and_then(Value::as_u64).unwrap_or(0);
            calls.insert(
                k.clone(),
                CallTiming {
                    min_ns: g("min"),
                    p50_ns: g("p50"),
                    p99_ns: g("p99"),
                    p999_ns: g("p999"),
                    max_ns: g("max"),
                },
            );
        }
    }
    let scenario = r.get("scenario");
    RunRecord {
        campaign: None,
        set_name: None,
        scenario: scenario
            .and_then(|v| v.get("name"))
            .and_then(Value::as_str)
            .map(str::to_string),
        seed: scenario.and_then(|v| v.get("seed")).and_then(Value::as_u64),
        dir,
        run_file_hash: hash,
        status: Status::of_stop(&stop_reason),
        exit_code: None,
        message: (stop_reason != "steps" && stop_reason != "duration")
            .then(|| s("stop_detail"))
            .flatten()
            .filter(|m| !m.is_empty()),
        stop_reason,
        started_at: s("started_at"),
        host: s("host"),
        kernel: s("kernel"),
        cycles: u("cycles"),
        deadline_misses: u("deadline_misses"),
        skipped_periods: u("skipped_periods"),
        wall_s: None,
        kpis,
        calls,
    }
}

/// Reads a run folder for `db import`, strictly: the folder as its canonical path (so `X`,
/// `X/`, `X/../X` and a symlink to it are one row), and a `report.json` that is a run's
/// report (a JSON object with a `stop_reason` string); anything else is refused naming the
/// file.
pub fn record_for_import(dir: &Path) -> Result<RunRecord, DbError> {
    let canon =
        std::fs::canonicalize(dir).map_err(|e| DbError(format!("{}: {e}", dir.display())))?;
    let file = canon.join("report.json");
    let shown = dir.join("report.json");
    let bytes = match std::fs::read(&file) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DbError(format!(
                "{}: no report.json (not a run folder)",
                dir.display()
            )))
        }
        Err(e) => return Err(DbError(format!("{}: {e}", shown.display()))),
    };
    let report: Value = serde_json::from_slice(&bytes)
        .map_err(|e| DbError(format!("{}: not JSON: {e}", shown.display())))?;
    if !report.get("stop_reason").is_some_and(Value::is_string) {
        return Err(DbError(format!(
            "{}: not a run report (no \"stop_reason\" string)",
            shown.display()
        )));
    }
    Ok(record_from_dir(&canon))
}

/// The results database.
pub struct Db {
    conn: Connection,
    path: PathBuf,
}

impl Db {
    /// Opens (creating it and its schema when new) the database at `path`, in WAL mode.
    pub fn open(path: &Path) -> Result<Db, DbError> {
        let e = |e: rusqlite::Error| DbError(format!("{}: {e}", path.display()));
        let conn = Connection::open(path).map_err(e)?;
        conn.busy_timeout(std::time::Duration::from_secs(10))
            .map_err(e)?;
        conn.pragma_update(None, "journal_mode", "WAL").map_err(e)?;
        conn.pragma_update(None, "foreign_keys", "ON").map_err(e)?;
        let version: i64 = conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .map_err(e)?;
        match version {
            0 => {
                conn.execute_batch(&format!(
                    "BEGIN; {SCHEMA} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;"
                ))
                .map_err(e)?;
            }
            SCHEMA_VERSION => {}
            v => {
                return Err(DbError(format!(
                    "{}: schema version {v}, this rt-runner knows {SCHEMA_VERSION}",
                    path.display()
                )))
            }
        }
        Ok(Db {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// Opens an existing results database read-only, for reading what it holds: a file that
    /// is not SQLite, or a database without this schema's version and tables, is refused in
    /// one line, and nothing is written to it.
    pub fn open_read_only(path: &Path) -> Result<Db, DbError> {
        let e = |e: rusqlite::Error| {
            let text = e.to_string();
            let line = text.lines().next().unwrap_or("").to_string();
            DbError(format!("{}: {line}", path.display()))
        };
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(e)?;
        conn.busy_timeout(std::time::Duration::from_secs(10))
            .map_err(e)?;
        let version: i64 = conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .map_err(e)?;
        let tables: i64 = conn
            .query_row(
                "SELECT count(*) FROM sqlite_master WHERE type = 'table'
                 AND name IN ('runs', 'kpis', 'calls')",
                [],
                |r| r.get(0),
            )
            .map_err(e)?;
        if version == 0 || (version == SCHEMA_VERSION && tables != 3) {
            return Err(DbError(format!(
                "{}: not a results database of rt-runner (user_version {version}, {tables} of its 3 tables runs, kpis, calls)",
                path.display()
            )));
        }
        if version != SCHEMA_VERSION {
            return Err(DbError(format!(
                "{}: schema version {version}, this rt-runner knows {SCHEMA_VERSION}",
                path.display()
            )));
        }
        Ok(Db {
            conn,
            path: path.to_path_buf(),
        })
    }

    fn err(&self, e: rusqlite::Error) -> DbError {
        DbError(format!("{}: {e}", self.path.display()))
    }

    /// Adds a run (replacing the row of the same folder) in one transaction; returns its id.
    pub fn insert(&mut self, r: &RunRecord) -> Result<i64, DbError> {
        let path = self.path.clone();
        let e = |e: rusqlite::Error| DbError(format!("{}: {e}", path.display()));
        let tx = self.conn.transaction().map_err(e)?;
        let dir = r.dir.to_string_lossy();
        tx.execute("DELETE FROM runs WHERE dir = ?1", params![dir])
            .map_err(e)?;
        tx.execute(
            "INSERT INTO runs(campaign, set_name, scenario, seed, dir, run_file_hash, status,
                exit_code, stop_reason, started_at, host, kernel, message, cycles,
                deadline_misses, skipped_periods, wall_s, imported_at)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18)",
            params![
                r.campaign,
                r.set_name,
                r.scenario,
                r.seed.map(|s| s as i64),
                dir,
                r.run_file_hash,
                r.status.name(),
                r.exit_code,
                r.stop_reason,
                r.started_at,
                r.host,
                r.kernel,
                r.message,
                r.cycles.map(|v| v as i64),
                r.deadline_misses.map(|v| v as i64),
                r.skipped_periods.map(|v| v as i64),
                r.wall_s,
                now_iso(),
            ],
        )
        .map_err(e)?;
        let id = tx.last_insert_rowid();
        {
            let mut k = tx
                .prepare("INSERT INTO kpis(run_id, name, value) VALUES (?1, ?2, ?3)")
                .map_err(e)?;
            for (name, v) in &r.kpis {
                k.execute(params![id, name, v]).map_err(e)?;
            }
            let mut c = tx
                .prepare(
                    "INSERT INTO calls(run_id, function, min_ns, p50_ns, p99_ns, p999_ns, max_ns)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                )
                .map_err(e)?;
            for (f, t) in &r.calls {
                c.execute(params![
                    id,
                    f,
                    t.min_ns as i64,
                    t.p50_ns as i64,
                    t.p99_ns as i64,
                    t.p999_ns as i64,
                    t.max_ns as i64
                ])
                .map_err(e)?;
            }
        }
        tx.commit().map_err(e)?;
        Ok(id)
    }

    /// Status and run-file hash of the run in `dir`, if the database has it.
    pub fn status_of(&self, dir: &Path) -> Result<Option<(Status, Option<String>)>, DbError> {
        self.conn
            .query_row(
                "SELECT status, run_file_hash FROM runs WHERE dir = ?1",
                params![dir.to_string_lossy()],
                |row| {
                    let s: String = row.get(0)?;
                    let h: Option<String> = row.get(1)?;
                    Ok((s, h))
                },
            )
            .optional()
            .map_err(|e| self.err(e))
            .map(|o| {
                o.map(|(s, h)| {
                    let st = match s.as_str() {
                        "completed" => Status::Completed,
                        "interrupted" => Status::Interrupted,
                        _ => Status::Failed,
                    };
                    (st, h)
                })
            })
    }

    /// The connection, for queries (the comparison reads through it).
    pub fn conn(&self) -> &Connection {
        &self.conn
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Now as ISO 8601 UTC with seconds (`2026-12-15T01:02:03Z`).
pub fn now_iso() -> String {
    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
}

/// This machine's host name and kernel release (`uname`).
pub fn host_and_kernel() -> (Option<String>, Option<String>) {
    match nix::sys::utsname::uname() {
        Ok(u) => (
            Some(u.nodename().to_string_lossy().into_owned()),
            Some(u.release().to_string_lossy().into_owned()),
        ),
        Err(_) => (None, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh folder, removed when dropped.
    fn tmp(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("rt-offline-db-{name}-"))
            .tempdir()
            .unwrap()
    }

    const REPORT: &str = r#"{"cycles": 500, "deadline_misses": 0, "skipped_periods": 0,
        "stop_reason": "steps", "stop_detail": "",
        "calls": {"makeOptStep": {"min": 1, "avg": 2, "p50": 2, "p99": 3, "p999": 4, "max": 5}},
        "scenario": {"name": "nominal", "seed": 3},
        "kpi": {"track.x.iae": 0.5, "track.x.settling_time_s": null}}"#;

    #[test]
    fn schema_is_versioned_and_a_run_round_trips() {
        let dir = tmp("roundtrip");
        let d = dir.path();
        std::fs::create_dir_all(d.join("run")).unwrap();
        std::fs::write(d.join("run/report.json"), REPORT).unwrap();
        let mut db = Db::open(&d.join("results.sqlite")).unwrap();
        let mut r = record_from_dir(&d.join("run"));
        assert_eq!((r.status, r.seed), (Status::Completed, Some(3)));
        r.campaign = Some("c".into());
        db.insert(&r).unwrap();
        // Importing the same folder again replaces its row.
        db.insert(&r).unwrap();
        let c = db.conn();
        let v: i64 = c
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .unwrap();
        assert_eq!(v, SCHEMA_VERSION);
        let mode: String = c
            .pragma_query_value(None, "journal_mode", |r| r.get(0))
            .unwrap();
        assert_eq!(mode, "wal");
        let n: i64 = c
            .query_row("SELECT count(*) FROM runs", [], |r| r.get(0))
            .unwrap();
        assert_eq!(n, 1);
        let kpis: Vec<(String, Option<f64>)> = c
            .prepare("SELECT name, value FROM kpis ORDER BY name")
            .unwrap()
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(
            kpis,
            vec![
                ("track.x.iae".to_string(), Some(0.5)),
                ("track.x.settling_time_s".to_string(), None)
            ]
        );
        let p99: i64 = c
            .query_row(
                "SELECT p99_ns FROM calls WHERE function = 'makeOptStep'",
                [],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(p99, 3);
        drop(db);
        // Reopening keeps everything.
        let db = Db::open(&d.join("results.sqlite")).unwrap();
        assert_eq!(
            db.status_of(&crate::campaign::absolute(&d.join("run")))
                .unwrap()
                .map(|s| s.0),
            Some(Status::Completed)
        );
    }

    #[test]
    fn stop_reasons_map_to_statuses() {
        assert_eq!(Status::of_stop("steps"), Status::Completed);
        assert_eq!(Status::of_stop("duration"), Status::Completed);
        for s in [
            "error",
            "nan",
            "crash",
            "signal",
            "incomplete",
            "plugin_exit",
            "watchdog",
        ] {
            assert_eq!(Status::of_stop(s), Status::Failed, "{s}");
        }
        let dir = tmp("missing");
        let d = dir.path();
        let r = record_from_dir(d);
        assert_eq!(
            (r.status, r.stop_reason.as_str()),
            (Status::Failed, "missing-report")
        );
    }

    #[test]
    fn a_newer_schema_is_refused_with_both_versions() {
        let dir = tmp("newer");
        let d = dir.path();
        let p = d.join("results.sqlite");
        Connection::open(&p)
            .unwrap()
            .pragma_update(None, "user_version", 7)
            .unwrap();
        let e = Db::open(&p).err().unwrap().0;
        assert!(
            e.contains("schema version 7") && e.contains("knows 1"),
            "{e}"
        );
    }
}
