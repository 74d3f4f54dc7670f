//! `rt-runner compare` and `rt-runner db import` from the outside, on run folders whose
//! `report.json` this test writes: the KPI values are chosen, so every figure is known.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// A run folder `dir/name` with a completed run's `report.json`: `scenario`, `seed` and the
/// KPIs `kpis`.
fn fake_run(dir: &Path, name: &str, scenario: &str, seed: u64, kpis: &[(&str, f64)]) -> PathBuf {
    let run = dir.join(name);
    std::fs::create_dir_all(&run).unwrap();
    let kpi: serde_json::Map<String, serde_json::Value> = kpis
        .iter()
        .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
        .collect();
    let report = serde_json::json!({
        "stop_reason": "steps", "stop_detail": "", "cycles": 100,
        "deadline_misses": 0, "skipped_periods": 0,
        "scenario": {"name": scenario, "seed": seed}, "kpi": kpi,
    });
    write_file(&run, "report.json", &report.to_string());
    run
}

/// Imports `runs` (set name, run folder) into `db` and names their sets and campaign as a
/// campaign would.
fn import(cwd: &Path, db: &Path, runs: &[(&str, PathBuf)]) {
    let mut args = vec!["db".to_string(), "import".into()];
    args.extend(runs.iter().map(|(_, d)| d.display().to_string()));
    args.extend(["--db".into(), db.display().to_string()]);
    output_of(command(cwd), &args).expect_code(0);
    let c = rusqlite::Connection::open(db).unwrap();
    for (set, d) in runs {
        let dir = std::fs::canonicalize(d).unwrap();
        let n = c
            .execute(
                "UPDATE runs SET set_name = ?1, campaign = 'c' WHERE dir = ?2",
                rusqlite::params![set, dir.to_string_lossy()],
            )
            .unwrap();
        assert_eq!(n, 1, "{}", dir.display());
    }
}

fn count(db: &Path, sql: &str) -> i64 {
    rusqlite::Connection::open(db)
        .unwrap()
        .query_row(sql, [], |r| r.get(0))
        .unwrap_or_else(|e| panic!("{sql}: {e}"))
}

#[test]
fn compare_never_calls_a_tie_significant_and_says_nothing_with_two_seeds() {
    let t = TempDir::new("compare-ties");
    let db = t.join("results.sqlite");
    let mut runs = Vec::new();
    for (set, iae) in [("a", [1.0, 1.5]), ("b", [3.0, 3.5])] {
        for (seed, v) in [1, 2].into_iter().zip(iae) {
            let kpis = [("bound_violations.u_cart", 0.0), ("track.x.iae", v)];
            runs.push((
                set,
                fake_run(t.path(), &format!("{set}{seed}"), "n", seed, &kpis),
            ));
        }
    }
    import(t.path(), &db, &runs);
    let run = output_of(
        command(t.path()),
        &["compare", "--db", db.to_str().unwrap(), "--format", "json"],
    );
    run.expect_code(0);
    let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
    let best = &v["best"]["n"];
    assert_eq!(
        best["bound_violations.u_cart"]["significant"],
        serde_json::json!(false),
        "0 vs 0 is a tie: {}",
        run.stdout
    );
    assert_eq!(
        best["track.x.iae"]["significant"],
        serde_json::Value::Null,
        "two seeds tell nothing: {}",
        run.stdout
    );
    assert_eq!(best["track.x.iae"]["set"], "a");
    let text = output_of(
        command(t.path()),
        &["compare", "--db", db.to_str().unwrap()],
    );
    let row = text
        .stdout
        .lines()
        .find(|l| l.starts_with("bound_violations.u_cart"))
        .unwrap_or_else(|| panic!("{}", text.show()));
    assert!(row.contains("*~"), "{row}");
}

#[test]
fn compare_reads_the_database_read_only_and_refuses_a_foreign_one_in_one_line() {
    let t = TempDir::new("compare-foreign");
    let foreign = t.join("foreign.sqlite");
    rusqlite::Connection::open(&foreign)
        .unwrap()
        .execute_batch("CREATE TABLE notes(id INTEGER PRIMARY KEY, text TEXT);")
        .unwrap();
    let before = std::fs::read(&foreign).unwrap();
    let run = output_of(
        command(t.path()),
        &["compare", "--db", foreign.to_str().unwrap()],
    );
    run.expect_code(2);
    let line = run.one_line_error();
    assert!(
        line.contains("foreign.sqlite") && line.contains("not a results database"),
        "{line}"
    );
    assert_eq!(std::fs::read(&foreign).unwrap(), before, "the file changed");
    assert_eq!(
        count(
            &foreign,
            "SELECT count(*) FROM sqlite_master WHERE name IN ('runs', 'kpis', 'calls')"
        ),
        0
    );
    // A file that is no SQLite at all: one line too.
    let junk = write_file(t.path(), "junk.sqlite", &"not a database\n".repeat(100));
    let run = output_of(
        command(t.path()),
        &["compare", "--db", junk.to_str().unwrap()],
    );
    run.expect_code(2);
    assert!(
        run.one_line_error().contains("junk.sqlite"),
        "{}",
        run.show()
    );
    assert_eq!(read(&junk), "not a database\n".repeat(100));
}

#[test]
fn db_import_takes_a_folder_once_by_any_spelling_and_refuses_a_junk_report() {
    let t = TempDir::new("db-import-canon");
    let db = t.join("x.sqlite");
    let x = fake_run(t.path(), "x", "n", 1, &[("track.x.iae", 1.0)]);
    std::os::unix::fs::symlink(&x, t.join("link")).unwrap();
    let xs = x.display().to_string();
    for spelling in [
        xs.clone(),
        format!("{xs}/"),
        format!("{xs}/../x"),
        t.join("link").display().to_string(),
    ] {
        output_of(
            command(t.path()),
            &["db", "import", &spelling, "--db", db.to_str().unwrap()],
        )
        .expect_code(0);
    }
    assert_eq!(count(&db, "SELECT count(*) FROM runs"), 1);
    // Relative to the working folder, too.
    output_of(
        command(t.path()),
        &["db", "import", "x", "--db", db.to_str().unwrap()],
    )
    .expect_code(0);
    assert_eq!(count(&db, "SELECT count(*) FROM runs"), 1);
    for (name, text, says) in [
        ("foo", "{\"foo\":1}", "not a run report"),
        ("garbage", "this is not JSON", "not JSON"),
    ] {
        let d = t.join(name);
        std::fs::create_dir_all(&d).unwrap();
        write_file(&d, "report.json", text);
        // Listed after a good folder: nothing is imported.
        let run = output_of(
            command(t.path()),
            &[
                "db",
                "import",
                x.to_str().unwrap(),
                d.to_str().unwrap(),
                "--db",
                t.join("y.sqlite").to_str().unwrap(),
            ],
        );
        run.expect_code(2);
        let line = run.one_line_error();
        assert!(
            line.contains(&format!("{name}/report.json")) && line.contains(says),
            "{line}"
        );
        assert!(
            !t.join("y.sqlite").exists(),
            "{name}: the database was created"
        );
    }
}
