//! `rt-runner campaign`, `db import` and `compare` from the outside, with the C
//! double-integrator plugins: 2 sets × 2 scenarios × 3 seeds in free-run at two jobs, resuming,
//! Ctrl-C, `kill -9` and errors that name the campaign file's lines.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::*;

const TIMEOUT: Duration = Duration::from_secs(300);

/// A base run file of the double integrator and a 2 × 2 × 3 campaign on it, in `dir`.
fn write_campaign(dir: &Path, steps: u64, extra_scenario: &str) -> PathBuf {
    write_file(
        dir,
        "base.toml",
        &format!(
            "{}[cycle]\nperiod_us = 1000\nsteps = {steps}\n[realtime]\npolicy = \"fifo\"\npriority = 80\n[optimizer]\nparameters = {{ kp = 2.0, kd = 3.0 }}\n",
            plugins_table(&di())
        ),
    );
    write_file(
        dir,
        "campaign.toml",
        &format!(
            "[campaign]\nname = \"di\"\nbase = \"base.toml\"\nseeds = [1, 2, 3]\nmode = \"free-run\"\njobs = 2\n\
             [[set]]\nname = \"soft\"\n\
             [[set]]\nname = \"stiff\"\noptimizer = {{ parameters = {{ kp = 6.0 }} }}\n\
             [[scenario]]\nname = \"nominal\"\n\
             [[scenario]]\nname = \"noisy\"\nscenario = {{ noise_std = {{ pos_meas = 0.01 }} }}\n{extra_scenario}"
        ),
    )
}

fn count(c: &rusqlite::Connection, sql: &str) -> i64 {
    c.query_row(sql, [], |r| r.get(0))
        .unwrap_or_else(|e| panic!("{sql}: {e}"))
}

#[test]
fn campaign_runs_the_product_into_the_database_and_resumes() {
    let t = TempDir::new("campaign");
    write_campaign(t.path(), 300, "");
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(0).expect_no_panic();
    assert!(
        run.stdout.contains("12 runs: 12 completed now"),
        "{}",
        run.show()
    );
    let db = db_of(&out);
    assert_eq!(
        count(&db, "SELECT count(*) FROM runs WHERE status = 'completed'"),
        12
    );
    assert_eq!(
        count(
            &db,
            "SELECT count(DISTINCT set_name || scenario || seed) FROM runs"
        ),
        12
    );
    let v: i64 = db
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .unwrap();
    assert_eq!(v, 1);
    // Every run has its control KPIs and its per-call timing.
    assert_eq!(
        count(
            &db,
            "SELECT count(DISTINCT run_id) FROM kpis WHERE name = 'effort.force'"
        ),
        12
    );
    assert_eq!(count(&db, "SELECT count(*) FROM calls"), 36);
    // Every run folder holds its expanded run file, which runs alone.
    let one = out.join("runs/stiff__noisy__seed2");
    let text = read(&one.join("run.toml"));
    assert!(
        text.contains("kp = 6.0") && text.contains("seed = 2"),
        "{text}"
    );
    assert_eq!(report(&one)["stop_reason"], "steps");
    assert!(
        !one.join("report.html").exists(),
        "plots are off in campaigns"
    );
    let again = output_of(
        command(t.path()),
        &["run", one.join("run.toml").to_str().unwrap()],
    );
    again.expect_code(0);
    assert!(
        out.join("runs/stiff__noisy__seed2.1").is_dir(),
        "{}",
        again.show()
    );
    // A free-run campaign's runs after the first seed record only their report, the
    // repeat too.
    let files = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(files(&one), ["console.log", "report.json", "run.toml"]);
    let repeat = out.join("runs/stiff__noisy__seed2.1");
    assert_eq!(files(&repeat), ["report.json"]);
    // The first seed keeps its files: compare.html draws its trajectories.
    assert!(out.join("runs/stiff__noisy__seed1/trace.csv").is_file());
    // Seeded runs are deterministic: the repeat's KPIs equal the campaign's.
    assert_eq!(report(&one)["kpi"], report(&repeat)["kpi"]);
    assert!(report(&one)["kpi"]["effort.force"].as_f64().is_some());
    // A second invocation runs nothing.
    let second = campaign(t.path(), &out, &[]);
    second.expect_code(0);
    assert!(
        second
            .stdout
            .contains("0 completed now, 12 already completed"),
        "{}",
        second.show()
    );
}

#[test]
fn a_campaign_that_asks_for_files_gets_them_with_the_same_kpis() {
    let t = TempDir::new("campaign-files");
    let file = write_campaign(t.path(), 100, "");
    let text = read(&file);
    let report_only = t.join("report-only");
    campaign(t.path(), &report_only, &[]).expect_code(0);
    write_file(
        t.path(),
        "campaign.toml",
        &text.replace("jobs = 2\n", "jobs = 2\nrecord = \"files\"\n"),
    );
    let files = t.join("files");
    campaign(t.path(), &files, &[]).expect_code(0);
    for id in ["soft__nominal__seed2", "stiff__noisy__seed3"] {
        let (a, b) = (
            report_only.join("runs").join(id),
            files.join("runs").join(id),
        );
        assert!(!a.join("trace.csv").exists(), "{id}: report only");
        for f in ["trace.csv", "timing.csv", "GEMSTrace.log", "MEAS.log"] {
            assert!(b.join(f).is_file(), "{id}: {f}");
        }
        // The KPIs computed as the run goes equal those computed from the files.
        let (ka, kb) = (&report(&a)["kpi"], &report(&b)["kpi"]);
        let (ka, kb) = (ka.as_object().unwrap(), kb.as_object().unwrap());
        assert_eq!(ka.len(), kb.len(), "{id}");
        for (k, x) in ka {
            let (x, y) = (x.as_f64(), kb[k].as_f64());
            match (x, y) {
                (Some(x), Some(y)) => assert!(
                    (x - y).abs() <= 1e-12 * x.abs().max(y.abs()),
                    "{id} {k}: {x} against {y}"
                ),
                _ => assert_eq!(x, y, "{id} {k}"),
            }
        }
    }
    // The database has the same runs and KPIs either way.
    let kpis = |out: &Path| {
        let db = db_of(out);
        count(&db, "SELECT count(*) FROM kpis WHERE value IS NOT NULL")
    };
    assert_eq!(kpis(&report_only), kpis(&files));
}

#[test]
fn failed_runs_are_kept_and_retried_only_when_asked() {
    let t = TempDir::new("campaign-fail");
    // The DI optimizer fails at step 5 in this scenario (its fault injection).
    write_campaign(
        t.path(),
        50,
        "[[scenario]]\nname = \"broken\"\nenv = { EMB_FAULT = \"makeOptStep@5=rc:7\" }\n",
    );
    let out = t.join("out");
    let run = campaign(t.path(), &out, &["--jobs", "1"]);
    run.expect_code(1);
    assert!(run.stdout.contains("12 completed now"), "{}", run.show());
    assert!(run.stdout.contains("6 failed now"), "{}", run.show());
    let db = db_of(&out);
    assert_eq!(
        count(
            &db,
            "SELECT count(*) FROM runs WHERE status = 'failed' AND scenario = 'broken' AND stop_reason = 'error'"
        ),
        6
    );
    // The database holds failed runs: exit 1, as --collect.
    let again = campaign(t.path(), &out, &[]);
    again.expect_code(1);
    assert!(
        again.stdout.contains("6 failed before (not retried)"),
        "{}",
        again.show()
    );
    let retry = campaign(t.path(), &out, &["--retry-failed"]);
    retry.expect_code(1);
    assert!(retry.stdout.contains("6 failed now"), "{}", retry.show());
    // The earlier attempts' folders are kept.
    assert!(out.join("attempts/soft__broken__seed1.1").is_dir());
}

#[test]
fn errors_name_the_campaign_file_and_line_not_the_generated_file() {
    let t = TempDir::new("campaign-errors");
    let file = write_campaign(
        t.path(),
        50,
        "[[scenario]]\nname = \"bad\"\ncycle = { order = \"sideways\" }\n",
    );
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(2);
    let line = run.one_line_error();
    let text = read(&file);
    let want = format!(
        "{}:{}: cycle.order",
        file.display(),
        line_of(&text, "cycle = { order")
    );
    assert!(line.contains(&want), "{line} (want {want})");
    assert!(!line.contains("/plan/"), "{line}");
    // Nothing ran.
    assert!(!out.join("runs").exists());
    // A key of the base file names the base file.
    let base = read(&t.join("base.toml")).replace("steps = 50", "steps = -1");
    write_file(t.path(), "base.toml", &base);
    let run = campaign(t.path(), &t.join("out2"), &[]);
    run.expect_code(2);
    let want = format!(
        "{}:{}: cycle.steps",
        t.join("base.toml").display(),
        line_of(&base, "steps = -1")
    );
    assert!(run.one_line_error().contains(&want), "{}", run.show());
}

/// Waits until the database holds at least `n` runs.
fn wait_for_runs(out: &Path, n: i64) {
    let start = std::time::Instant::now();
    loop {
        if out.join("results.sqlite").exists() {
            if let Ok(c) = rusqlite::Connection::open(out.join("results.sqlite")) {
                if c.query_row("SELECT count(*) FROM runs", [], |r| r.get::<_, i64>(0))
                    .is_ok_and(|k| k >= n)
                {
                    return;
                }
            }
        }
        assert!(start.elapsed() < TIMEOUT, "no run finished in time");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Starts the campaign of [`write_campaign`] with runs of 20,000 steps in a fresh folder
/// (`tag`), into its `out`, with `extra` arguments; returns the folder, `out` and the process.
fn spawn_campaign(tag: &str, extra: &[&str]) -> (TempDir, PathBuf, Running) {
    let t = TempDir::new(tag);
    write_campaign(t.path(), 20_000, "");
    let out = t.join("out");
    let args = campaign_args(t.path(), &out, extra);
    let c = spawn(command(t.path()), &args, Capture::Pipes);
    (t, out, c)
}

#[test]
fn ctrl_c_marks_the_runs_in_flight_interrupted_and_a_rerun_completes_them() {
    // One at a time: a run is always in flight once the first has finished.
    let (t, out, mut c) = spawn_campaign("campaign-int", &["--jobs", "1"]);
    c.wait_until(TIMEOUT, |_| {
        out.join("results.sqlite").exists() && out.join("plan").is_dir()
    });
    wait_for_runs(&out, 1);
    // A run in flight has its console log in plan/ (moved into its folder when it ends).
    c.wait_until(TIMEOUT, |_| {
        std::fs::read_dir(out.join("plan")).is_ok_and(|d| {
            d.flatten()
                .any(|e| e.path().extension().is_some_and(|x| x == "log"))
        })
    });
    c.signal(libc::SIGINT);
    let run = c.finish(TIMEOUT);
    run.expect_code(130).expect_no_panic();
    assert!(run.stdout.contains("resume with:"), "{}", run.show());
    let db = db_of(&out);
    let interrupted = count(
        &db,
        "SELECT count(*) FROM runs WHERE status = 'interrupted'",
    );
    assert!(interrupted >= 1, "{}", run.show());
    assert_eq!(
        count(
            &db,
            "SELECT count(*) FROM runs WHERE status = 'interrupted' \
             AND stop_reason NOT IN ('signal', 'missing-report', 'incomplete')"
        ),
        0,
        "interrupted runs stopped at a cycle boundary, or before they started their report"
    );
    drop(db);
    let rest = campaign(t.path(), &out, &[]);
    rest.expect_code(0);
    assert_eq!(
        count(
            &db_of(&out),
            "SELECT count(*) FROM runs WHERE status = 'completed'"
        ),
        12
    );
}

#[test]
fn kill_9_leaves_a_database_that_opens_and_a_rerun_completes() {
    let (t, out, mut c) = spawn_campaign("campaign-kill", &[]);
    c.wait_until(TIMEOUT, |_| out.join("results.sqlite").exists());
    wait_for_runs(&out, 2);
    c.signal(libc::SIGKILL);
    let run = c.finish(TIMEOUT);
    run.expect_signal(libc::SIGKILL);
    let db = db_of(&out);
    let ok: String = db
        .query_row("PRAGMA integrity_check", [], |r| r.get(0))
        .unwrap();
    assert_eq!(ok, "ok");
    let done = count(&db, "SELECT count(*) FROM runs WHERE status = 'completed'");
    assert!(
        (2..12).contains(&done),
        "{done} runs completed before the kill"
    );
    drop(db);
    // The children of the killed campaign stop with it (their parent-death signal); the
    // rerun moves their folders aside and runs them again.
    let rest = campaign(t.path(), &out, &[]);
    rest.expect_code(0);
    assert!(
        rest.stdout.contains(&format!("{done} already completed")),
        "{}",
        rest.show()
    );
    assert_eq!(
        count(
            &db_of(&out),
            "SELECT count(*) FROM runs WHERE status = 'completed'"
        ),
        12
    );
}

#[test]
fn db_import_adds_a_run_made_outside_a_campaign() {
    let t = TempDir::new("db-import");
    let cfg = write_file(
        t.path(),
        "run.toml",
        &format!(
            "{}{UNPRIVILEGED}[cycle]\nperiod_us = 0\nsteps = 100\n[output]\ndir = {}\nplots = false\n",
            plugins_table(&di()),
            toml_str(&t.join("one"))
        ),
    );
    output_of(command(t.path()), &["run", cfg.to_str().unwrap()]).expect_code(0);
    let dbf = t.join("x.sqlite");
    let run = output_of(
        command(t.path()),
        &[
            "db",
            "import",
            t.join("one").to_str().unwrap(),
            "--db",
            dbf.to_str().unwrap(),
        ],
    );
    run.expect_code(0);
    let db = rusqlite::Connection::open(&dbf).unwrap();
    assert_eq!(
        count(
            &db,
            "SELECT count(*) FROM runs WHERE status = 'completed' AND campaign IS NULL"
        ),
        1
    );
    assert_eq!(count(&db, "SELECT count(*) FROM calls"), 3);
    let bad = output_of(
        command(t.path()),
        &[
            "db",
            "import",
            t.path().to_str().unwrap(),
            "--db",
            dbf.to_str().unwrap(),
        ],
    );
    bad.expect_code(2);
    assert!(
        bad.one_line_error().contains("no report.json"),
        "{}",
        bad.show()
    );
}

/// Whether an SVG written by plotters has the text element `text`.
fn has_text(svg: &str, text: &str) -> bool {
    svg.contains(&format!(">\n{text}\n</text>"))
}

#[test]
fn compare_html_draws_the_sets_with_the_run_reports_plots() {
    let t = TempDir::new("compare");
    write_file(
        t.path(),
        "base.toml",
        &format!(
            "{}[cycle]\nperiod_us = 1000\nsteps = 100\nsample_time_s = 0.01\n\
             [optimizer]\nparameters = {{ kp = 2.0, kd = 3.0 }}\n\
             [[kpi.track]]\nsignal = \"pos\"\nreference = 0.0\nband = 0.05\n",
            plugins_table(&di())
        ),
    );
    write_file(
        t.path(),
        "campaign.toml",
        "[campaign]\nname = \"cmp\"\nbase = \"base.toml\"\nseeds = [1]\nmode = \"free-run\"\n\
         jobs = 1\n[[set]]\nname = \"soft\"\n[[set]]\nname = \"stiff\"\n\
         optimizer = { parameters = { kp = 6.0 } }\n[[scenario]]\nname = \"nominal\"\n",
    );
    let out = t.join("out");
    campaign(t.path(), &out, &[]).expect_code(0);
    let run = output_of(command(t.path()), &["compare", out.to_str().unwrap()]);
    run.expect_code(0);
    let html = read(&out.join("compare.html"));
    // The strip plots of the KPIs by seed are tested with `compare`'s own tests.
    let svgs: Vec<&str> = html
        .split("<svg")
        .skip(1)
        .filter(|s| !s.contains(" by seed\n</text>"))
        .collect();
    assert_eq!(
        svgs.len(),
        4,
        "one overlay of the tracked x.pos and one plot per step call: {html}"
    );
    let overlay = svgs[0];
    assert!(
        has_text(overlay, "x.pos (first seed of each set)"),
        "{overlay}"
    );
    // trajectories.svg's chart: the report's width, its time axis from sample_time_s, one
    // line per set and the sets' names in the legend column.
    assert!(overlay.contains("width=\"1100\""), "{overlay}");
    assert!(has_text(overlay, "time [s]"), "{overlay}");
    let lines = overlay
        .split("<polyline")
        .skip(1)
        .filter(|p| {
            p.split("points=\"")
                .nth(1)
                .is_some_and(|v| v.split(' ').count() > 50)
        })
        .count();
    assert_eq!(lines, 2, "a line of 100 steps per set: {overlay}");
    for set in ["soft", "stiff"] {
        assert!(has_text(overlay, set), "{set}: {overlay}");
    }
    // timeline.svg's log-scaled µs axis, one plot per call.
    for (svg, f) in svgs[1..]
        .iter()
        .zip(["makeObsStep", "makeOptStep", "makeSimStep"])
    {
        assert!(has_text(svg, &format!("{f} duration")), "{f}: {svg}");
        assert!(has_text(svg, "µs (log scale)"), "{f}: {svg}");
        assert!(has_text(svg, "p99.9"), "{f}: {svg}");
    }
}
