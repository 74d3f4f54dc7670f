//! `[record] format = "parquet"` from the outside, through the `rt-runner` binary, on the
//! crane demo (`config/crane.toml`, free-running without privileges):
//!
//! * a Parquet run and a CSV run of the same seeded run file give `rt-runner report` the
//!   same KPIs and byte-identical plots, and every table's folder holds parts of `part_s`;
//! * pyarrow reads each folder as one table equal to the CSV file value for value (exact
//!   doubles, nulls where a CSV field is empty); without pyarrow: "skipped: no pyarrow";
//! * a run killed with SIGKILL leaves closed parts and one unfinished part, which
//!   `rt-runner report` reads and reports in one line, not as an error;
//! * `on_full = "drop-oldest"` keeps the folders within the budget and one part, and keeps
//!   the parts of a capture window.
//!
//! Build the binary and the plugins first with `cargo build --workspace`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use common::{crane_free_run, output_of, read, report, rt_runner_command, write_file, TempDir};

fn path_str(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// `rt-runner run` of `text` as `dir/name.toml` into `dir/name`, exit 0.
fn ok_run(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let file = write_file(dir.path(), &format!("{name}.toml"), text);
    let out = dir.join(name);
    let mut c = rt_runner_command();
    c.env_remove("CRANE_SIM_CONFIG");
    output_of(c, &["run", path_str(&file), "--out", path_str(&out)]).expect_code(0);
    out
}

/// `rt-runner report DIR`, exit 0; its standard output.
fn regenerate(dir: &Path) -> String {
    let r = output_of(rt_runner_command(), &["report", path_str(dir)]);
    r.expect_code(0);
    r.stdout.clone()
}

/// The parts of a table's folder, by name.
fn parts(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

const TABLES: [&str; 4] = ["trace", "timing", "truth", "opt_details"];

/// One seeded crane run of 1200 steps as CSV and as Parquet (parts of 5 s: 250 steps).
fn both(dir: &TempDir) -> (PathBuf, PathBuf) {
    let base = crane_free_run("crane.toml", 1200).replace("plots = false", "plots = true");
    let csv = ok_run(dir, "csv", &(base.clone() + "[record]\n"));
    let pq = ok_run(
        dir,
        "parquet",
        &(base + "[record]\nformat = \"parquet\"\npart_s = 5\n"),
    );
    (csv, pq)
}

const PLOTS: [&str; 4] = [
    "latency.svg",
    "timeline.svg",
    "calls.svg",
    "trajectories.svg",
];

#[test]
fn a_parquet_run_reports_the_kpis_and_plots_of_the_csv_run() {
    let dir = TempDir::new("parquet-same");
    let (csv, pq) = both(&dir);
    for t in TABLES {
        assert!(csv.join(format!("{t}.csv")).is_file(), "{t}.csv");
        assert!(
            !pq.join(format!("{t}.csv")).exists(),
            "{t}.csv in the Parquet run"
        );
        let want: Vec<String> = (0..5).map(|k| format!("part-{k:05}.parquet")).collect();
        assert_eq!(parts(&pq.join(t)), want, "{t}: 1200 steps in parts of 250");
    }
    assert_eq!(report(&csv)["kpi"], report(&pq)["kpi"]);
    // The plots the runs drew from their records, against those `rt-runner report` draws
    // from the files: the same bytes, for either format.
    let drawn = |d: &Path| PLOTS.map(|f| read(&d.join(f)));
    let (csv_drawn, pq_drawn) = (drawn(&csv), drawn(&pq));
    let (a, b) = (regenerate(&csv), regenerate(&pq));
    assert!(!b.contains("missing"), "{b}");
    for (i, svg) in PLOTS.iter().enumerate() {
        assert!(
            read(&csv.join(svg)) == csv_drawn[i],
            "csv: {svg} differs from the run's"
        );
        assert!(
            read(&pq.join(svg)) == pq_drawn[i],
            "parquet: {svg} differs from the run's"
        );
    }
    // The timing differs from run to run; the values, the KPIs and their plot do not.
    assert!(read(&csv.join("trajectories.svg")) == read(&pq.join("trajectories.svg")));
    let (ra, rb) = (report(&csv), report(&pq));
    assert!(ra["kpi"].as_object().is_some_and(|k| !k.is_empty()));
    assert_eq!(ra["kpi"], rb["kpi"], "the KPIs of the files");
    assert_eq!(ra["kpi_from_records"], rb["kpi_from_records"]);
    let cycles = |s: &str| s.lines().nth(1).map(str::to_string);
    assert_eq!(cycles(&a), cycles(&b));
}

#[test]
fn pyarrow_reads_each_folder_as_the_csv_table() {
    let probe = Command::new("python3")
        .args(["-c", "import pyarrow.parquet"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: no pyarrow");
        return;
    }
    let dir = TempDir::new("parquet-pyarrow");
    let (csv, pq) = both(&dir);
    // Each CSV field as Python reads it: an int, a float (shortest round-trip text reads
    // back to the same double), or None for an empty field; each Parquet value as pyarrow
    // gives it. Floats are compared by their bits, so that NaN equals NaN and -0.0 is not 0.0.
    let script = r##"
import csv, math, struct, sys
import pyarrow.parquet as pq
def key(v):
    if isinstance(v, float):
        return ("f", struct.pack("<d", v))
    return v
for name in ["trace", "timing", "truth", "opt_details"]:
    with open(sys.argv[1] + "/" + name + ".csv", newline="") as f:
        rows = [r for r in csv.reader(f) if not r[0].startswith("#")]
    header, rows = rows[0], rows[1:]
    table = pq.read_table(sys.argv[2] + "/" + name)
    assert table.column_names == header, (name, table.column_names, header)
    assert table.num_rows == len(rows), (name, table.num_rows, len(rows))
    nulls = 0
    for j, col in enumerate(header):
        if name == "timing" and col != "step":
            # The times of two runs differ: the columns' type and sign only.
            got = table.column(col).to_pylist()
            assert str(table.schema.field(col).type) == "int64", (col, table.schema.field(col).type)
            assert all(v is not None and v >= 0 for v in got), col
            continue
        kind = str(table.schema.field(col).type)
        got = table.column(col).to_pylist()
        for i, r in enumerate(rows):
            s = r[j]
            if s == "":
                want = None
                nulls += 1
            elif kind == "int64":
                want = int(s)
            else:
                want = float(s)
            if key(got[i]) != key(want):
                sys.exit(f"{name} row {i} {col}: parquet {got[i]!r}, csv {s!r} ({kind})")
    print(name, table.num_rows, "rows", len(header), "columns", nulls, "nulls")
"##;
    let out = Command::new("python3")
        .args(["-c", script, path_str(&csv), path_str(&pq)])
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("trace 1200 rows"), "{text}");
    assert!(text.contains("opt_details 30000 rows"), "{text}");
}

#[test]
fn a_killed_run_leaves_closed_parts_that_report_reads() {
    let dir = TempDir::new("parquet-killed");
    // 20 ms a step, parts of 1 s (50 steps): killed after about 2.5 s, in its third part.
    let text = crane_free_run("crane.toml", 500).replace("period_us = 0", "period_us = 20000")
        + "[record]\nformat = \"parquet\"\npart_s = 1\n";
    let file = write_file(dir.path(), "killed.toml", &text);
    let out = dir.join("killed");
    let mut c = rt_runner_command();
    c.env_remove("CRANE_SIM_CONFIG");
    let mut r = common::spawn(
        c,
        &["run", path_str(&file), "--out", path_str(&out)],
        common::Capture::Pipes,
    );
    r.wait_until(Duration::from_secs(20), |_| {
        out.join("trace/part-00001.parquet").is_file()
    });
    std::thread::sleep(Duration::from_millis(500));
    r.signal(libc::SIGKILL);
    r.finish(Duration::from_secs(10))
        .expect_signal(libc::SIGKILL);
    let left: Vec<String> = std::fs::read_dir(out.join("trace"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert_eq!(left.len(), 1, "one unfinished part: {left:?}");
    let text = regenerate(&out);
    let line = text
        .lines()
        .find(|l| l.starts_with("trace: "))
        .unwrap_or_else(|| panic!("no line on the trace: {text}"));
    let closed = parts(&out.join("trace")).len() as u64;
    let prefix = format!("trace: steps 0..={} on disk, ", closed * 50 - 1);
    assert!(line.starts_with(&prefix), "{line}");
    let missing: u64 = line[prefix.len()..]
        .split(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count in {line}"));
    assert!((1..=50).contains(&missing), "{line}");
    assert!(
        line.ends_with(" steps of the unfinished last part are missing"),
        "{line}"
    );
    // The report covers the steps on disk.
    assert_eq!(report(&out)["last_step"], closed * 50 - 1);
}

/// The bytes of every file under `dir`, and the largest file of each table's folder.
fn sizes(dir: &Path) -> (u64, u64) {
    let mut total = 0;
    let mut parts = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_dir() {
            let mut largest = 0;
            for f in std::fs::read_dir(&p).unwrap() {
                let n = f.unwrap().metadata().unwrap().len();
                total += n;
                largest = largest.max(n);
            }
            parts += largest;
        } else if !name.ends_with(".json") && !name.ends_with(".toml") {
            total += std::fs::metadata(&p).unwrap().len();
        }
    }
    (total, parts)
}

#[test]
fn drop_oldest_keeps_the_budget_like_a_ring_and_the_parts_of_a_capture_window() {
    let dir = TempDir::new("parquet-drop");
    // Parts of 100 steps (about 280 kB over the four tables); the band exits of cart_pos
    // while the cart moves to its setpoint open windows in the first few hundred steps.
    let text = crane_free_run("crane.toml", 3000)
        .replace("plots = false", "plots = false\ntrace = false\nmeas = false")
        + "[record]\nformat = \"parquet\"\npart_steps = 100\nmax_mb = 1.5\non_full = \"drop-oldest\"\n\
           capture = { after_s = 1.0, on = [\"band_exit:cart_pos\"] }\n";
    let out = ok_run(&dir, "drop", &text);
    let rep = report(&out);
    let b = &rep["record_budget"];
    assert_eq!(b["action"], "drop-oldest", "{b}");
    assert_eq!(b["max_bytes"], 1_500_000);
    let windows: Vec<(u64, u64)> = rep["captures"]
        .as_array()
        .expect("captures")
        .iter()
        .map(|w| {
            (
                w["first_step"].as_u64().unwrap(),
                w["last_step"].as_u64().unwrap(),
            )
        })
        .collect();
    assert!(!windows.is_empty());
    let in_window = |first: u64, last: u64| windows.iter().any(|&(a, b)| first <= b && a <= last);
    let dropped = b["dropped"].as_array().expect("the parts dropped");
    assert!(!dropped.is_empty());
    for d in dropped {
        let (first, last) = (
            d["first_step"].as_u64().unwrap(),
            d["last_step"].as_u64().unwrap(),
        );
        assert!(!in_window(first, last), "a part of a window went: {d}");
    }
    // Within the budget, and at most the part each table was writing at the end over it.
    let (total, one_part) = sizes(&out);
    assert!(
        total <= 1_500_000 + one_part,
        "{total} bytes: more than the budget and one part ({one_part})"
    );
    for t in TABLES {
        let p = parts(&out.join(t));
        assert!(p.len() < 30, "{t}: {} parts, none dropped", p.len());
        assert!(
            p.iter().any(|n| n == "part-00029.parquet"),
            "{t}: the last part"
        );
        // Every part with a step of a window is there.
        for k in 0..30u64 {
            if in_window(k * 100, k * 100 + 99) {
                let name = format!("part-{k:05}.parquet");
                assert!(p.contains(&name), "{t}/{name} is in a window and went");
            }
        }
    }
    // The KPIs are those of every step, not of the parts left.
    assert_eq!(rep["kpi_from_records"], true);
}
