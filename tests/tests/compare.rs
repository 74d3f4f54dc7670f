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
    let before = std::fs::read(&db).unwrap();
    let run = output_of(
        command(t.path()),
        &["compare", "--db", db.to_str().unwrap(), "--format", "json"],
    );
    run.expect_code(0);
    assert_eq!(
        std::fs::read(&db).unwrap(),
        before,
        "compare wrote to its database"
    );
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

/// A fake run that stopped on an error.
fn failed_run(dir: &Path, name: &str, scenario: &str, seed: u64) -> PathBuf {
    let run = fake_run(dir, name, scenario, seed, &[]);
    let report = serde_json::json!({
        "stop_reason": "error", "stop_detail": "makeOptStep returned 3", "cycles": 10,
        "scenario": {"name": scenario, "seed": seed}, "kpi": {},
    });
    write_file(&run, "report.json", &report.to_string());
    run
}

/// Ten seeds of sets `soft` and `stiff` in scenario `nominal` (and `extra` scenarios):
/// stiff's `track.x.iae` 10 % below soft's seed by seed, `effort.u` the same plus noise
/// of both signs, `bound_violations.u` 0 for both; stiff's seed 10 failed.
fn ten_seeds(dir: &Path, db: &Path, scenarios: &[&str], stiff_factor: f64) {
    let mut runs = Vec::new();
    for sc in scenarios {
        for seed in 1..=10u64 {
            let base = 1.0 + 0.03 * seed as f64;
            let wobble = if seed % 2 == 0 { 0.01 } else { -0.01 } * seed as f64;
            for (set, f, w) in [("soft", 1.0, 0.0), ("stiff", stiff_factor, wobble)] {
                let name = format!("{set}-{sc}-{seed}");
                let run = if set == "stiff" && seed == 10 {
                    failed_run(dir, &name, sc, seed)
                } else {
                    let kpis = [
                        ("track.x.iae", base * f),
                        ("effort.u", 2.0 + w),
                        ("bound_violations.u", 0.0),
                    ];
                    fake_run(dir, &name, sc, seed, &kpis)
                };
                runs.push((set, run));
            }
        }
    }
    import(dir, db, &runs);
}

fn json_of(run: &Run) -> serde_json::Value {
    serde_json::from_str(&run.stdout).unwrap_or_else(|e| panic!("{e}: {}", run.show()))
}

#[test]
fn compare_gives_paired_verdicts_in_every_format() {
    let t = TempDir::new("compare-verdicts");
    let db = t.join("results.sqlite");
    ten_seeds(t.path(), &db, &["nominal"], 0.9);
    let d = db.to_str().unwrap();
    let run = output_of(
        command(t.path()),
        &["compare", "--db", d, "--format", "json"],
    );
    run.expect_code(0);
    let v = json_of(&run);
    let rows = v["comparisons"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "{}", run.stdout);
    let fields = [
        "scenario",
        "set",
        "baseline",
        "kpi",
        "n",
        "median_diff",
        "ci_low",
        "ci_high",
        "rel_pct",
        "p",
        "p_holm",
        "verdict",
    ];
    for r in rows {
        let keys: Vec<&String> = r.as_object().unwrap().keys().collect();
        assert_eq!(keys.len(), fields.len(), "{r}");
        assert!(fields.iter().all(|f| r.get(*f).is_some()), "{r}");
    }
    let row = |kpi: &str| rows.iter().find(|r| r["kpi"] == kpi).unwrap();
    let iae = row("track.x.iae");
    assert_eq!(
        (&iae["set"], &iae["baseline"]),
        (&"stiff".into(), &"soft".into())
    );
    // Nine pairs (seed 10 failed in stiff), all nine differences negative: exact
    // p = 2 / 512, Holm over the two KPIs that have a p: twice that.
    assert_eq!(iae["n"], 9);
    assert_eq!(iae["p"].as_f64(), Some(2.0 / 512.0));
    assert_eq!(iae["p_holm"].as_f64(), Some(4.0 / 512.0));
    assert_eq!(iae["verdict"], "better");
    let rel = iae["rel_pct"].as_f64().unwrap();
    assert!((rel + 10.0).abs() < 1e-9, "{rel}");
    let (lo, hi, m) = (
        iae["ci_low"].as_f64().unwrap(),
        iae["ci_high"].as_f64().unwrap(),
        iae["median_diff"].as_f64().unwrap(),
    );
    assert!(lo <= m && m <= hi && hi < 0.0, "[{lo}, {hi}] around {m}");
    let effort = row("effort.u");
    assert_eq!(effort["verdict"], "no difference", "{effort}");
    let tie = row("bound_violations.u");
    assert_eq!(
        (&tie["p"], &tie["verdict"]),
        (&serde_json::Value::Null, &"no difference".into())
    );
    let unpaired = v["unpaired"].as_array().unwrap();
    assert_eq!(unpaired.len(), 1, "{}", run.stdout);
    assert_eq!(
        (
            &unpaired[0]["seed"],
            &unpaired[0]["status"],
            &unpaired[0]["missing_in"]
        ),
        (&10.into(), &"failed".into(), &"stiff".into())
    );
    // The same seed gives the same interval: a second run's JSON is the same.
    let again = output_of(
        command(t.path()),
        &["compare", "--db", d, "--format", "json"],
    );
    assert_eq!(json_of(&again)["comparisons"], v["comparisons"]);
    // Fewer resamples, another interval, the same p.
    let few = output_of(
        command(t.path()),
        &[
            "compare",
            "--db",
            d,
            "--format",
            "json",
            "--resamples",
            "200",
        ],
    );
    let few_iae = json_of(&few)["comparisons"][2].clone();
    assert_eq!(few_iae["p"], iae["p"]);
    // The other way round, at a stricter alpha: worse, then no difference.
    let rev = output_of(
        command(t.path()),
        &[
            "compare",
            "--db",
            d,
            "--format",
            "json",
            "--baseline",
            "stiff",
        ],
    );
    let r = json_of(&rev)["comparisons"][2].clone();
    assert_eq!(
        (&r["set"], &r["verdict"]),
        (&"soft".into(), &"worse".into())
    );
    let strict = output_of(
        command(t.path()),
        &["compare", "--db", d, "--format", "json", "--alpha", "0.005"],
    );
    assert_eq!(
        json_of(&strict)["comparisons"][2]["verdict"],
        "no difference"
    );
    // Text, Markdown and the verdicts' CSV: the same figures.
    let text = output_of(command(t.path()), &["compare", "--db", d]);
    text.expect_code(0);
    let line = text
        .stdout
        .lines()
        .find(|l| l.starts_with("track.x.iae") && l.ends_with("better"))
        .unwrap_or_else(|| panic!("{}", text.show()));
    assert!(line.contains("-10.0 %") && line.contains("0.004"), "{line}");
    assert!(
        text.stdout
            .contains("scenario nominal: seed 10 failed in stiff: not paired"),
        "{}",
        text.show()
    );
    let md = output_of(command(t.path()), &["compare", "--db", d, "--format", "md"]);
    assert!(
        md.stdout
            .contains("### verdicts in scenario nominal: stiff against soft")
            && md.stdout.contains("| track.x.iae | 9 |"),
        "{}",
        md.show()
    );
    let csv = output_of(
        command(t.path()),
        &["compare", "--db", d, "--format", "verdicts-csv"],
    );
    let lines: Vec<&str> = csv.stdout.lines().collect();
    assert_eq!(lines[0], fields.join(","));
    assert_eq!(lines.len(), 4, "{}", csv.stdout);
    assert!(
        lines[3].starts_with("nominal,stiff,soft,track.x.iae,9,") && lines[3].ends_with(",better")
    );
    // --format csv keeps its rows, one per set × scenario.
    let old = output_of(
        command(t.path()),
        &["compare", "--db", d, "--format", "csv"],
    );
    assert_eq!(old.stdout.lines().count(), 3, "{}", old.stdout);
    assert!(
        old.stdout.starts_with("set,scenario,runs,"),
        "{}",
        old.stdout
    );
    // compare.html: a strip plot per scenario and KPI, nine paired lines in each, and
    // the verdict table.
    let html = read(&t.join("compare.html"));
    let strips: Vec<&str> = html
        .split("<svg")
        .filter(|s| s.contains(" by seed\n</text>"))
        .collect();
    assert_eq!(strips.len(), 3, "{html}");
    for s in &strips {
        // The paired lines are drawn at a quarter's opacity, the axes' ticks fully.
        let paired = s
            .lines()
            .filter(|l| l.starts_with("<polyline") && l.contains("opacity=\"0.25\""))
            .count();
        assert_eq!(paired, 9, "{s}");
        assert_eq!(s.matches("<circle").count(), 19, "{s}");
    }
    assert!(html.contains("<h3>verdicts in scenario nominal: stiff against soft</h3>"));
    assert_eq!(
        html.matches("<td style=\"color:#2ca02c\">better</td>")
            .count(),
        1
    );
    assert!(
        html.contains("seed 10 failed in stiff: not paired"),
        "{html}"
    );
}

#[test]
fn compare_refuses_bad_input_in_one_line_and_says_when_no_test_is_possible() {
    let t = TempDir::new("compare-bad");
    let db = t.join("results.sqlite");
    ten_seeds(t.path(), &db, &["nominal"], 0.9);
    let d = db.to_str().unwrap();
    let run = output_of(
        command(t.path()),
        &["compare", "--db", d, "--baseline", "hard"],
    );
    run.expect_code(2);
    let line = run.one_line_error();
    assert!(
        line.contains("--baseline hard: no set") && line.contains("soft, stiff"),
        "{line}"
    );
    for (args, says) in [
        (&["--alpha", "1.5"][..], "--alpha: must lie between 0 and 1"),
        (
            &["--resamples", "10"][..],
            "--resamples: must be 100 or more",
        ),
    ] {
        let mut a = vec!["compare", "--db", d];
        a.extend(args);
        let run = output_of(command(t.path()), &a);
        run.expect_code(2);
        assert!(run.one_line_error().contains(says), "{}", run.show());
    }
    // A single seed: said so, exit 0, no verdict.
    let one = t.join("one");
    std::fs::create_dir_all(&one).unwrap();
    let one_db = one.join("results.sqlite");
    let runs = [
        ("a", fake_run(&one, "a1", "n", 1, &[("track.x.iae", 1.0)])),
        ("b", fake_run(&one, "b1", "n", 1, &[("track.x.iae", 2.0)])),
    ];
    import(&one, &one_db, &runs);
    let run = output_of(command(&one), &["compare", one.to_str().unwrap()]);
    run.expect_code(0).expect_no_panic();
    assert!(
        run.stdout
            .contains("scenario n: b against a: 1 paired seed, no test possible"),
        "{}",
        run.show()
    );
    let j = json_of(&output_of(
        command(&one),
        &["compare", one.to_str().unwrap(), "--format", "json"],
    ));
    assert_eq!(j["comparisons"][0]["p"], serde_json::Value::Null);
    assert_eq!(j["comparisons"][0]["verdict"], "no difference");
    // Two databases of different schema versions: the other one is named.
    let other = t.join("other.sqlite");
    std::fs::copy(&db, &other).unwrap();
    rusqlite::Connection::open(&other)
        .unwrap()
        .pragma_update(None, "user_version", 2)
        .unwrap();
    let run = output_of(
        command(t.path()),
        &["compare", "--db", d, "--db", other.to_str().unwrap()],
    );
    run.expect_code(2);
    let line = run.one_line_error();
    assert!(
        line.contains("other.sqlite: schema version 2") && line.contains("knows 1"),
        "{line}"
    );
}

#[test]
fn compare_across_two_campaigns_pairs_by_set_scenario_and_seed() {
    let t = TempDir::new("compare-across");
    let (a, b) = (t.join("a"), t.join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    // A: the old build, B: the new one, 10 % worse in stiff's track.x.iae; B has a scenario
    // A lacks, A a set B lacks.
    ten_seeds(&a, &a.join("results.sqlite"), &["nominal"], 0.9);
    ten_seeds(&b, &b.join("results.sqlite"), &["nominal", "windy"], 0.99);
    import(
        &a,
        &a.join("results.sqlite"),
        &[(
            "old",
            fake_run(&a, "old1", "nominal", 1, &[("track.x.iae", 1.0)]),
        )],
    );
    let run = output_of(
        command(t.path()),
        &[
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--format",
            "json",
        ],
    );
    run.expect_code(0);
    let v = json_of(&run);
    let rows = v["comparisons"].as_array().unwrap();
    // soft and stiff in nominal, 3 KPIs each.
    assert_eq!(rows.len(), 6, "{}", run.stdout);
    let stiff = rows
        .iter()
        .find(|r| r["set"] == "B:stiff" && r["kpi"] == "track.x.iae")
        .unwrap();
    assert_eq!(stiff["baseline"], "A:stiff");
    assert_eq!(stiff["n"], 9);
    assert_eq!(stiff["verdict"], "worse");
    assert!(
        (stiff["rel_pct"].as_f64().unwrap() - 10.0).abs() < 1e-9,
        "{stiff}"
    );
    let soft = rows
        .iter()
        .find(|r| r["set"] == "B:soft" && r["kpi"] == "track.x.iae")
        .unwrap();
    assert_eq!(
        (&soft["n"], &soft["verdict"]),
        (&10.into(), &"no difference".into())
    );
    let one_sided: Vec<&str> = v["one_sided"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect();
    assert!(
        one_sided.contains(&"set old only in A: not compared"),
        "{one_sided:?}"
    );
    assert!(
        one_sided.contains(&"scenario windy only in B: not compared"),
        "{one_sided:?}"
    );
    // The same with --db twice; compare.html goes beside the second.
    let run = output_of(
        command(t.path()),
        &[
            "compare",
            "--db",
            a.join("results.sqlite").to_str().unwrap(),
            "--db",
            b.join("results.sqlite").to_str().unwrap(),
        ],
    );
    run.expect_code(0);
    assert!(
        run.stdout
            .contains("verdicts in scenario nominal: B:stiff against A:stiff"),
        "{}",
        run.show()
    );
    assert!(b.join("compare.html").is_file());
    // A gate on it: stiff got 10 % worse, more than the 5 % allowed; the bound holds.
    let gate = write_file(
        t.path(),
        "gate.toml",
        "\"track.x.iae\" = { worse_by_pct = 5 }\n\"bound_violations.*\" = { max = 0 }\n",
    );
    let args = [
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--gate",
        gate.to_str().unwrap(),
    ];
    let run = output_of(command(t.path()), &args);
    run.expect_code(1).expect_no_panic();
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{}", run.show());
    assert!(
        lines[0].contains(
            "gate: track.x.iae in scenario nominal: B:stiff is worse than A:stiff by +10.0 %"
        ) && lines[0].contains("beyond worse_by_pct = 5")
            && lines[0].contains("gate.toml line 1"),
        "{}",
        lines[0]
    );
    assert!(
        run.stdout.contains("verdicts in scenario nominal"),
        "the tables are printed too"
    );
    // 15 % allowed: passes; a bound broken: fails, naming the run.
    write_file(
        t.path(),
        "gate.toml",
        "\"track.x.iae\" = { worse_by_pct = 15 }\n\"effort.*\" = { max = 2.05 }\n",
    );
    let run = output_of(command(t.path()), &args);
    run.expect_code(1);
    let lines: Vec<&str> = run.stderr.lines().collect();
    assert!(
        lines
            .iter()
            .all(|l| l.contains("effort.u in scenario nominal: B:stiff seed")
                && l.contains("above max = 2.05")),
        "{}",
        run.show()
    );
    assert_eq!(
        lines.len(),
        2,
        "seeds 6 and 8 have 2.06 and 2.08: {}",
        run.show()
    );
    write_file(
        t.path(),
        "gate.toml",
        "\"track.x.iae\" = { worse_by_pct = 15 }\n",
    );
    output_of(command(t.path()), &args).expect_code(0);
    // A gate naming a KPI that no run has.
    write_file(t.path(), "gate.toml", "\"track.y.*\" = { max = 1 }\n");
    let run = output_of(command(t.path()), &args);
    run.expect_code(2);
    let line = run.one_line_error();
    assert!(
        line.contains("gate.toml: line 1: \"track.y.*\" matches no KPI"),
        "{line}"
    );
}
