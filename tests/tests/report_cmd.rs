//! The run's plots and report page (issue 4, items 3 and 4), from the outside: a short
//! periodic run of the double-integrator C plugins leaves `latency.svg`, `timeline.svg`,
//! `calls.svg`, `trajectories.svg` and `report.html` in its folder, and `rt-runner report
//! RUN_DIR` rebuilds `report.json` and the plots from the folder's files alone.
//!
//! The runs use `policy = "other"` (no root needed). Nothing here asserts on a latency figure:
//! the rebuilt report is compared with the original one, computed from the same records.
//!
//! The binary is not a dependency of this package: build it first (`cargo build --workspace`).

mod common;

use std::fs;
use std::path::{Path, PathBuf};

use common::{
    di, plugins_table, read, read_json, run_in, toml_str, write_file, Run, TempDir, UNPRIVILEGED,
};

/// The plots every run folder gets.
const SVGS: [&str; 4] = [
    "latency.svg",
    "timeline.svg",
    "calls.svg",
    "trajectories.svg",
];

/// Steps of the test run.
const STEPS: u64 = 300;

/// Runs 300 steps at 1 kHz into `<tmp>/run` and returns the run folder.
fn short_run(tmp: &TempDir) -> PathBuf {
    let out = tmp.join("run");
    let text = format!(
        "{}[cycle]\nperiod_us = 1000\nsteps = {STEPS}\n{UNPRIVILEGED}[output]\ndir = {}\n",
        plugins_table(&di()),
        toml_str(&out)
    );
    let file = write_file(tmp.path(), "run.toml", &text);
    let r = run_in(tmp.path(), &[Path::new("run"), file.as_path()], &[]);
    r.expect_code(0).expect_no_panic();
    assert!(
        !r.stderr.contains("no plots"),
        "the run could not write its plots:\n{}",
        r.stderr
    );
    out
}

/// `rt-runner report <dir>`.
fn report(tmp: &TempDir, dir: &Path) -> Run {
    run_in(tmp.path(), &[Path::new("report"), dir], &[])
}

/// Asserts that `dir/name` is a well-formed SVG with text in it and below 2 MB.
fn check_svg(dir: &Path, name: &str) {
    let path = dir.join(name);
    let svg = read(&path);
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "{name} does not start like an SVG: {:?}",
        &svg[..svg.len().min(60)]
    );
    assert!(svg.trim_end().ends_with("</svg>"), "{name} is not closed");
    assert!(svg.contains("<text"), "{name} has no <text> element");
    assert!(svg.len() < 2 << 20, "{name} is {} bytes", svg.len());
}

#[test]
fn a_run_leaves_four_plots_and_a_report_page() {
    let tmp = TempDir::new("report-run");
    let dir = short_run(&tmp);
    for name in SVGS {
        check_svg(&dir, name);
    }
    let timeline = read(&dir.join("timeline.svg"));
    assert!(timeline.contains("period T = 1000 µs"), "no period line");
    assert!(timeline.contains("deadline"), "no deadline line");
    assert!(timeline.contains("<polyline"), "no series in the timeline");
    let traj = read(&dir.join("trajectories.svg"));
    for name in [
        "state pos",
        "state vel",
        "input force",
        "true state (truth.csv)",
    ] {
        assert!(traj.contains(name), "trajectories.svg lacks {name:?}");
    }
    let calls = read(&dir.join("calls.svg"));
    for f in ["makeObsStep", "makeOptStep", "makeSimStep"] {
        assert!(calls.contains(f), "calls.svg lacks {f}");
    }

    let html = read(&dir.join("report.html"));
    assert!(html.starts_with("<!DOCTYPE html>"), "{}", &html[..40]);
    assert!(html.trim_end().ends_with("</html>"));
    for name in SVGS {
        assert!(
            html.contains(&format!("src=\"{name}\"")),
            "report.html does not show {name}"
        );
    }
    for row in [
        "cycles",
        "deadline misses",
        "skipped periods",
        "ring dropped",
        "records lost",
        "stop reason",
        "host steal time",
        "wake latency",
        "overhead",
        "makeObsStep",
        "makeOptStep",
        "makeSimStep",
    ] {
        assert!(html.contains(row), "report.html has no {row:?} row");
    }
    let rep = read_json(&dir.join("report.json"));
    assert!(
        html.contains(&format!("<td class=\"v\">{STEPS}</td>")),
        "the cycle count is not in the table"
    );
    assert_eq!(rep["cycles"], STEPS);
}

#[test]
fn report_rebuilds_the_json_and_the_plots_from_the_run_folder() {
    let tmp = TempDir::new("report-rebuild");
    let dir = short_run(&tmp);
    let original = read_json(&dir.join("report.json"));

    // Take away everything that timing.csv can give back, and the plots.
    let mut stripped = original.clone();
    let m = stripped.as_object_mut().expect("report.json is an object");
    for key in [
        "cycles",
        "deadline_misses",
        "skipped_periods",
        "wake_latency_ns",
        "cycle_exec_ns",
        "overhead_ns",
        "first_call_offset_ns",
        "calls",
        "last_step",
    ] {
        m.remove(key)
            .unwrap_or_else(|| panic!("report.json has no {key}"));
    }
    fs::write(dir.join("report.json"), stripped.to_string()).unwrap();
    let drawn: Vec<String> = SVGS.iter().map(|name| read(&dir.join(name))).collect();
    for name in SVGS.iter().chain(&["report.html"]) {
        fs::remove_file(dir.join(name)).unwrap();
    }

    let r = report(&tmp, &dir);
    r.expect_code(0).expect_no_panic();
    assert!(
        r.stdout.contains(&format!("cycles {STEPS}")),
        "{}",
        r.stdout
    );
    assert!(r.stdout.contains("wake latency"), "{}", r.stdout);
    for name in SVGS {
        check_svg(&dir, name);
    }
    assert!(dir.join("report.html").is_file());

    let rebuilt = read_json(&dir.join("report.json"));
    assert_eq!(rebuilt["cycles"], original["cycles"]);
    assert_eq!(rebuilt["deadline_misses"], original["deadline_misses"]);
    assert_eq!(
        rebuilt["wake_latency_ns"]["p50"],
        original["wake_latency_ns"]["p50"]
    );
    // Everything else comes back too: the same records give the same histograms, and the
    // fields timing.csv cannot give were kept.
    assert_eq!(rebuilt, original);
    // The run drew its timing plots from the records as it wrote them to timing.csv, not
    // from the file: byte for byte what the file gives.
    for (name, before) in SVGS.iter().zip(&drawn) {
        assert!(
            read(&dir.join(name)) == *before,
            "{name} differs from the run's"
        );
    }
}

#[test]
fn report_without_report_json_infers_the_period_from_the_releases() {
    let tmp = TempDir::new("report-nojson");
    let dir = short_run(&tmp);
    let original = read_json(&dir.join("report.json"));
    fs::remove_file(dir.join("report.json")).unwrap();

    report(&tmp, &dir).expect_code(0).expect_no_panic();
    let rebuilt = read_json(&dir.join("report.json"));
    assert_eq!(rebuilt["period_ns"], 1_000_000);
    assert_eq!(rebuilt["cycles"], original["cycles"]);
    assert_eq!(rebuilt["deadline_misses"], original["deadline_misses"]);
    assert_eq!(rebuilt["wake_latency_ns"], original["wake_latency_ns"]);
    assert_eq!(rebuilt["stop_reason"], "unknown");
}

#[test]
fn report_errors_are_one_line_naming_the_file_and_line() {
    let tmp = TempDir::new("report-errors");

    let missing = tmp.join("no-such-run");
    let r = report(&tmp, &missing);
    r.expect_code(2);
    let line = r.one_line_error();
    assert!(line.contains("no-such-run"), "{line}");

    let dir = short_run(&tmp);
    let timing = dir.join("timing.csv");
    let text = read(&timing);

    // A malformed line: its number is in the message.
    let mut lines: Vec<&str> = text.lines().collect();
    lines[5] = "5,1,2,three";
    fs::write(&timing, lines.join("\n") + "\n").unwrap();
    let r = report(&tmp, &dir);
    r.expect_code(2);
    let line = r.one_line_error();
    assert!(line.contains("timing.csv:6:"), "{line}");

    fs::remove_file(&timing).unwrap();
    let r = report(&tmp, &dir);
    r.expect_code(2);
    let line = r.one_line_error();
    assert!(line.contains("timing.csv"), "{line}");

    // A malformed trace row is named the same way.
    fs::write(&timing, text).unwrap();
    let trace_path = dir.join("GEMSTrace.log");
    let trace = read(&trace_path);
    let n = trace
        .lines()
        .position(|l| l.starts_with("#step"))
        .expect("a #step line")
        + 2;
    let broken: Vec<String> = trace
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == n {
                "0\t1\t".to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    fs::write(&trace_path, broken.join("\n") + "\n").unwrap();
    let r = report(&tmp, &dir);
    r.expect_code(2);
    let line = r.one_line_error();
    assert!(line.contains(&format!("GEMSTrace.log:{n}:")), "{line}");
}

#[test]
fn report_checks_the_layout_line_of_timing_csv() {
    let tmp = TempDir::new("report-layout");
    let dir = short_run(&tmp);
    let timing = dir.join("timing.csv");
    let text = read(&timing);
    let (first, rest) = text.split_once('\n').expect("two lines");
    assert_eq!(first, "# rt-runner timing.csv layout 3");

    // A layout this build does not know is refused, naming both numbers.
    fs::write(&timing, format!("# rt-runner timing.csv layout 4\n{rest}")).unwrap();
    let r = report(&tmp, &dir);
    r.expect_code(2);
    let line = r.one_line_error();
    assert!(
        line.contains("timing.csv:1: timing.csv layout 4; this rt-runner reads layouts 1 to 3"),
        "{line}"
    );

    // Layout 2 (before the plant over UDP: without `io_rtt_ns`) is still read.
    let v2: String = rest
        .lines()
        .map(|l| l.rsplit_once(',').expect("20 fields").0.to_string() + "\n")
        .collect();
    assert!(v2.lines().next().unwrap().ends_with(",events"));
    fs::write(&timing, format!("# rt-runner timing.csv layout 2\n{v2}")).unwrap();
    report(&tmp, &dir).expect_code(0);
    // Layout 1 (before scenario events: without `event_ns,events`) is still read, with its
    // layout line and from before there was one; layout 3's columns under layout 1 are not.
    let v1: String = rest
        .lines()
        .map(|l| l.rsplitn(4, ',').nth(3).expect("20 fields").to_string() + "\n")
        .collect();
    assert!(v1.starts_with("step,") && v1.lines().next().unwrap().ends_with(",flags"));
    fs::write(&timing, format!("# rt-runner timing.csv layout 1\n{v1}")).unwrap();
    report(&tmp, &dir).expect_code(0);
    fs::write(&timing, &v1).unwrap();
    report(&tmp, &dir).expect_code(0);
    fs::write(&timing, rest).unwrap();
    let r = report(&tmp, &dir);
    r.expect_code(2);
    assert!(
        r.one_line_error()
            .contains("timing.csv:1: not the timing.csv header of layout 1"),
        "{}",
        r.one_line_error()
    );
    fs::write(&timing, &text).unwrap();
    report(&tmp, &dir).expect_code(0);
}
