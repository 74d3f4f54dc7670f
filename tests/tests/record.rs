//! `[record]` from the outside through the `rt-runner` binary, on the crane demos
//! (`config/crane.toml`, `config/crane-nominal.toml`, `config/crane-multirate.toml`,
//! free-running without privileges):
//!
//! * an empty `[record]` section writes `trace.csv`, `truth.csv` and `opt_details.csv` byte
//!   for byte as a run without it, with the same KPIs;
//! * `signals` keeps `step`, `t_s` and the matching columns, `truth.csv` the matching states;
//!   `decimate` keeps every N-th step and the last one, `details_every` the same for
//!   `opt_details.csv`; a pattern that matches nothing is a one-line error, exit 2;
//! * `timing = "stats"` writes no `timing.csv`; `level = "report"` nothing but `report.json`;
//! * the KPIs the logger computes as the run goes equal those `rt-runner report` computes
//!   from the files of the same run, to 1e-12 relative, on a single-rate and a multi-rate
//!   run, and those of a full run when the files are decimated.
//!
//! Build the binary and the plugins first with `cargo build --workspace`.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use common::{
    crane_free_run as crane, output_of, read, report, rt_runner_command, write_file, Run, TempDir,
};
use serde_json::Value;

fn path_str(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// `rt-runner run` of `text` as `dir/name.toml`, into `dir/name`.
fn run(dir: &TempDir, name: &str, text: &str) -> (PathBuf, Run) {
    let file = write_file(dir.path(), &format!("{name}.toml"), text);
    let out = dir.join(name);
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let r = output_of(c, &["run", path_str(&file), "--out", path_str(&out)]);
    (out, r)
}

fn ok_run(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let (out, r) = run(dir, name, text);
    r.expect_code(0);
    out
}

/// A CSV file as its header and rows of fields.
fn csv(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = read(p);
    let mut lines = text.lines();
    let split = |l: &str| l.split(',').map(str::to_string).collect::<Vec<_>>();
    let header = split(lines.next().expect("a header"));
    (header, lines.map(split).collect())
}

fn kpis(out: &Path) -> serde_json::Map<String, Value> {
    report(out)["kpi"]
        .as_object()
        .expect("report.json has KPIs")
        .clone()
}

/// Every KPI of `a` and `b` is there in both, equal to 1e-12 relative (nulls equal).
fn assert_kpis_close(a: &serde_json::Map<String, Value>, b: &serde_json::Map<String, Value>) {
    assert!(!a.is_empty(), "no KPIs");
    let keys = |m: &serde_json::Map<String, Value>| m.keys().cloned().collect::<BTreeSet<_>>();
    assert_eq!(keys(a), keys(b), "the same KPIs");
    for (k, va) in a {
        let vb = &b[k];
        match (va.as_f64(), vb.as_f64()) {
            (Some(x), Some(y)) => {
                let scale = x.abs().max(y.abs()).max(f64::MIN_POSITIVE);
                assert!((x - y).abs() <= 1e-12 * scale, "{k}: {x} against {y}");
            }
            _ => assert_eq!(va, vb, "{k}"),
        }
    }
}

/// The KPIs `rt-runner report` computes from the files of `out`, the run's report.json kept.
fn file_kpis(out: &Path) -> serde_json::Map<String, Value> {
    let saved = read(&out.join("report.json"));
    let c = rt_runner_command();
    output_of(c, &["report", path_str(out)]).expect_code(0);
    let k = kpis(out);
    std::fs::write(out.join("report.json"), saved).unwrap();
    k
}

#[test]
fn an_empty_section_changes_no_file_and_no_kpi() {
    let dir = TempDir::new("record-empty");
    let base = crane("crane.toml", 60);
    let a = ok_run(&dir, "plain", &base);
    let b = ok_run(&dir, "record", &(base + "[record]\n"));
    for f in ["trace.csv", "truth.csv", "opt_details.csv", "timing.csv"] {
        assert!(a.join(f).is_file(), "{f}");
        if f != "timing.csv" {
            assert!(read(&a.join(f)) == read(&b.join(f)), "{f} differs");
        }
    }
    assert_eq!(kpis(&a), kpis(&b));
}

#[test]
fn signals_and_decimation_keep_the_matching_columns_every_nth_step_and_the_last() {
    let dir = TempDir::new("record-decimate");
    let base = crane("crane.toml", 60);
    let full = ok_run(&dir, "full", &base);
    let rec = "[record]\nsignals = [\n  \"x.cart_*\",\n  \"u.*\",\n  \"y.swing_meas\",\n]\ndecimate = 7\ndetails_every = 25\n";
    let out = ok_run(&dir, "dec", &(base.clone() + rec));
    let (fh, frows) = csv(&full.join("trace.csv"));
    let (h, rows) = csv(&out.join("trace.csv"));
    assert_eq!(
        h,
        [
            "step",
            "t_s",
            "x.cart_pos",
            "x.cart_vel",
            "y.swing_meas",
            "u.u_cart",
            "u.u_winch"
        ]
    );
    let steps: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(
        steps,
        ["0", "7", "14", "21", "28", "35", "42", "49", "56", "59"]
    );
    // The same values as the full run's rows of those steps.
    for r in &rows {
        let s: usize = r[0].parse().unwrap();
        let f = &frows[s];
        for (name, v) in h.iter().zip(r) {
            let i = fh.iter().position(|n| n == name).unwrap();
            assert_eq!(&f[i], v, "step {s} {name}");
        }
    }
    let (th, trows) = csv(&out.join("truth.csv"));
    assert_eq!(th, ["step", "true_cart_pos", "true_cart_vel"]);
    assert_eq!(trows.len(), steps.len());
    assert_eq!(trows.last().unwrap()[0], "59");
    // Details: 25 rows of each kept step, steps 0, 25, 50 and the last.
    let (_, drows) = csv(&out.join("opt_details.csv"));
    let dsteps: BTreeSet<&str> = drows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(dsteps, BTreeSet::from(["0", "25", "50", "59"]));
    assert_eq!(drows.len(), 4 * 25);
    // The KPIs are those of every step; `rt-runner report` keeps them.
    assert_kpis_close(&kpis(&full), &kpis(&out));
    assert_eq!(report(&out)["kpi_from_records"], true);
    assert_kpis_close(&kpis(&full), &file_kpis(&out));
}

#[test]
fn a_pattern_that_matches_nothing_is_named_with_its_line() {
    let dir = TempDir::new("record-nomatch");
    let base = crane("crane-nominal.toml", 5);
    let text = base.clone() + "[record]\nsignals = [\"x.*\", \"z.*\"]\n";
    let line = text.lines().count();
    let (_, r) = run(&dir, "bad", &text);
    r.expect_code(2);
    let e = r.one_line_error();
    assert!(
        e.contains(&format!(
            "bad.toml:{line}: record.signals[1]: 'z.*' matches no trace.csv column (known: x.cart_pos,"
        )),
        "{e}"
    );
    let (_, r) = run(&dir, "zero", &(base + "[record]\ndecimate = 0\n"));
    r.expect_code(2);
    assert!(
        r.one_line_error()
            .ends_with("record.decimate: must be at least 1, got 0"),
        "{}",
        r.one_line_error()
    );
}

#[test]
fn stats_timing_and_report_level_leave_out_the_files() {
    let dir = TempDir::new("record-level");
    let base = crane("crane.toml", 40);
    let full = ok_run(&dir, "full", &base);
    let stats = ok_run(
        &dir,
        "stats",
        &(base.clone() + "[record]\ntiming = \"stats\"\n"),
    );
    assert!(!stats.join("timing.csv").exists());
    assert!(stats.join("trace.csv").is_file());
    let rep = report(&stats);
    assert_eq!(rep["cycles"], 40, "{rep}");
    let only = ok_run(&dir, "report", &(base + "[record]\nlevel = \"report\"\n"));
    let files: Vec<String> = std::fs::read_dir(&only)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files, ["report.json"]);
    assert_kpis_close(&kpis(&full), &kpis(&only));
    assert_eq!(report(&only)["last_step"], 39);
}

#[test]
fn kpis_computed_as_the_run_goes_equal_those_from_the_files() {
    let dir = TempDir::new("record-kpis");
    let event = "[[events]]\nstep = 30\noptimizer.parameters = { setpoint_cart_pos = 0.5 }\n";
    for (name, text) in [
        ("crane", crane("crane.toml", 120)),
        ("nominal", crane("crane-nominal.toml", 80) + event),
        ("multirate", crane("crane-multirate.toml", 400)),
    ] {
        let out = ok_run(&dir, name, &(text + "[record]\n"));
        let streamed = kpis(&out);
        assert!(streamed.contains_key("track.cart_pos.iae"), "{name}");
        assert_kpis_close(&streamed, &file_kpis(&out));
    }
}

#[test]
fn capture_windows_keep_every_step_around_each_trigger_and_merge_when_they_overlap() {
    let dir = TempDir::new("record-capture");
    let events = "[[events]]\nstep = 30\noptimizer.parameters = { setpoint_cart_pos = 0.5 }\n\
                  [[events]]\nstep = 38\noptimizer.parameters = { setpoint_cart_pos = 0.6 }\n\
                  [[events]]\nstep = 70\noptimizer.parameters = { setpoint_cart_pos = 0.7 }\n";
    let base = crane("crane-nominal.toml", 80) + events;
    // 0.1 s before and after at 20 ms: 5 steps each side.
    let rec =
        "[record]\ndecimate = 10\ncapture = { before_s = 0.1, after_s = 0.1, on = [\"event\"] }\n";
    let out = ok_run(&dir, "cap", &(base.clone() + rec));
    let (_, rows) = csv(&out.join("trace.csv"));
    let steps: Vec<u64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    let mut want: Vec<u64> = vec![0, 10, 20];
    want.extend(25..=43); // 30 - 5 to 38 + 5: the two windows merged
    want.extend([50, 60]);
    want.extend(65..=75); // 70 - 5 to 70 + 5
    want.push(79); // the last step
    assert_eq!(steps, want);
    let (_, truth) = csv(&out.join("truth.csv"));
    assert_eq!(truth.len(), want.len());
    let (h, caps) = csv(&out.join("captures.csv"));
    assert_eq!(
        h,
        [
            "trigger",
            "trigger_step",
            "first_step",
            "last_step",
            "ended"
        ]
    );
    assert_eq!(
        caps,
        [
            ["event", "30", "25", "43", "after_s"],
            ["event", "70", "65", "75", "after_s"],
        ]
    );
    assert_eq!(report(&out)["captures"].as_array().map(Vec::len), Some(2));
    // A window open at the end ends with the run: 50 steps after step 30 reach past the
    // last step, and the later events extend it.
    let rec =
        "[record]\ndecimate = 10\ncapture = { before_s = 0.0, after_s = 1.0, on = [\"event\"] }\n";
    let out = ok_run(&dir, "open", &(base.clone() + rec));
    let (_, caps) = csv(&out.join("captures.csv"));
    assert_eq!(caps, [["event", "30", "30", "79", "run_end"]]);
    let (_, rows) = csv(&out.join("trace.csv"));
    assert_eq!(rows.len(), 3 + 50);
    // `details = false`: the windows keep every step of trace.csv and truth.csv, and
    // opt_details.csv its every 10th step (config/crane.toml has the MPC's predictions).
    let rec = "[record]\ndecimate = 10\ncapture = { before_s = 0.1, after_s = 0.1, on = [\"event\"], details = false }\n";
    let out = ok_run(&dir, "nodetails", &(crane("crane.toml", 80) + events + rec));
    let (_, rows) = csv(&out.join("trace.csv"));
    let steps: Vec<u64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    assert_eq!(steps, want);
    let (_, rows) = csv(&out.join("opt_details.csv"));
    let mut steps: Vec<u64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    steps.dedup();
    assert_eq!(steps, [0, 10, 20, 30, 40, 50, 60, 70, 79]);
    // By default the windows keep the details of every step too.
    let out = ok_run(
        &dir,
        "details",
        &(crane("crane.toml", 80) + events + rec.replace(", details = false", "").as_str()),
    );
    let (_, rows) = csv(&out.join("opt_details.csv"));
    let mut steps: Vec<u64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    steps.dedup();
    assert_eq!(steps, want);
    // A band exit of a signal without a tracked band is named.
    let text = base + "[record]\ncapture = { on = [\"band_exit:cart_vel\"] }\n";
    let line = text.lines().count();
    let (_, r) = run(&dir, "bad", &text);
    r.expect_code(2);
    assert!(
        r.one_line_error().contains(&format!(
            "bad.toml:{line}: record.capture.on[0]: band_exit:cart_vel: no [[kpi.track]] of 'cart_vel' with a band"
        )),
        "{}",
        r.one_line_error()
    );
}

/// The bytes of the files in `dir` other than `report.json`.
fn recorded_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_name() != "report.json")
        .map(|e| e.metadata().unwrap().len())
        .sum()
}

#[test]
fn a_size_budget_stops_the_recording_or_the_run() {
    let dir = TempDir::new("record-budget");
    let base = crane("crane.toml", 200);
    let full = ok_run(&dir, "full", &base);
    // About 6.7 kB a step: 0.3 MB is reached near step 45.
    let out = ok_run(&dir, "rec", &(base.clone() + "[record]\nmax_mb = 0.3\n"));
    let rep = report(&out);
    let b = &rep["record_budget"];
    assert_eq!(b["action"], "stop-recording", "{rep}");
    assert_eq!(b["max_bytes"], 300_000);
    let step = b["step"].as_u64().unwrap();
    assert!((20..150).contains(&step), "{b}");
    // The run went on; the files end at that step, within the budget and one step's rows.
    assert_eq!(rep["cycles"], 200);
    let bytes = recorded_bytes(&out);
    assert!(bytes > 300_000 && bytes < 300_000 + 8_000, "{bytes}");
    assert_eq!(b["bytes"].as_u64(), Some(bytes));
    let (_, rows) = csv(&out.join("trace.csv"));
    assert_eq!(rows.last().unwrap()[0], step.to_string());
    assert_eq!(rep["last_step"], step);
    // The KPIs are those of every step.
    assert_kpis_close(&kpis(&full), &kpis(&out));
    // stop-run: the run stops (exit 1, as for a full disk) well before its 10,000 steps
    // (the RT thread is at most the ring's 4096 records ahead of the logger).
    let text = crane("crane.toml", 10_000) + "[record]\nmax_mb = 0.3\non_full = \"stop-run\"\n";
    let (out, r) = run(&dir, "stop", &text);
    r.expect_code(1);
    let rep = report(&out);
    assert_eq!(rep["stop_reason"], "record-budget", "{rep}");
    assert!(rep["cycles"].as_u64().unwrap() < 5_000, "{rep}");
    let detail = rep["stop_detail"].as_str().unwrap();
    assert!(detail.contains("reached [record] max_mb"), "{detail}");
}

#[test]
fn a_run_that_would_not_fit_is_refused_unless_a_budget_or_force_says_otherwise() {
    let dir = TempDir::new("record-space");
    // A trillion steps of about 7 kB: more than any disk holds.
    let text = crane("crane.toml", 1_000_000_000_000);
    let (out, r) = run(&dir, "huge", &text);
    r.expect_code(2);
    let e = r.one_line_error().to_string();
    let number_after = |what: &str| -> f64 {
        let i = e.find(what).unwrap_or_else(|| panic!("{what:?} in {e}")) + what.len();
        e[i..].split(' ').next().unwrap().parse().unwrap()
    };
    let estimate = number_after("the run would record about ");
    let per_step = number_after(" bytes (");
    assert!(
        (6_000.0..9_000.0).contains(&per_step),
        "the crane's step is about 7 kB: {e}"
    );
    assert_eq!(estimate, per_step * 1e12, "{e}");
    assert!(e.contains(" bytes free: "), "{e}");
    assert!(!out.join("trace.csv").exists());
    // A budget bounds the files: the run goes, and stops at its budget.
    let budget = text.clone() + "[record]\nmax_mb = 0.2\non_full = \"stop-run\"\n";
    let (out, r) = run(&dir, "budget", &budget);
    r.expect_code(1);
    assert_eq!(report(&out)["stop_reason"], "record-budget");
    // --force: the run goes (until SIGINT stops it).
    let file = write_file(dir.path(), "forced.toml", &text);
    let out = dir.join("forced");
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let args = ["run", path_str(&file), "--out", path_str(&out), "--force"];
    let mut child = common::spawn(c, &args, common::Capture::Pipes);
    let trace = out.join("trace.csv");
    child.wait_until(std::time::Duration::from_secs(20), |_| {
        std::fs::metadata(&trace).is_ok_and(|m| m.len() > 100_000)
    });
    child.signal(libc::SIGINT);
    let r = child.finish(std::time::Duration::from_secs(20));
    r.expect_code(0);
    assert_eq!(report(&out)["stop_reason"], "signal");
}
