//! `rt-runner bench` speaks cyclictest's formats: its `-q -h` output and cyclictest's parse
//! with one parser, its summary line is cyclictest's C format, its JSON has cyclictest's
//! keys, and it runs without privileges with one warning. No timing is asserted: the
//! figures depend on the machine.
//!
//! The cyclictest halves run when cyclictest is installed (Debian package rt-tests) and say
//! "skipped: ..." otherwise.

mod common;

use std::process::{Command, Output};

use common::{is_root, output_ok, read_json, rt_runner, PublicCopies, TempDir};

fn bench(args: &[&str]) -> Output {
    let out = output_ok(
        Command::new(rt_runner()).arg("bench").args(args),
        "rt-runner bench",
    );
    assert_one_warning_at_most(&out);
    out
}

/// Runs cyclictest with `args`, or says why not.
fn cyclictest(args: &[&str]) -> Option<Output> {
    match Command::new("cyclictest").args(args).output() {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            println!("skipped: cyclictest not installed");
            None
        }
        Err(e) => panic!("cannot run cyclictest: {e}"),
        Ok(out) if !out.status.success() => {
            // cyclictest refuses to run without SCHED_FIFO privileges.
            println!(
                "skipped: cyclictest {args:?} failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            );
            None
        }
        Ok(out) => Some(out),
    }
}

/// stderr is at most one `rt-runner: warning:` line (RT throttling as root, the SCHED_OTHER
/// fallback and the rest without privileges), then the line of the skipped periods and the
/// deadline misses, which cyclictest's output has no place for.
fn assert_one_warning_at_most(out: &Output) {
    let err = String::from_utf8_lossy(&out.stderr);
    let mut lines: Vec<&str> = err.lines().collect();
    let counts = lines.pop().unwrap_or_default();
    assert!(
        counts.starts_with("rt-runner: bench: ")
            && counts.contains(" skipped periods, ")
            && counts.ends_with(" deadline misses"),
        "the last line on stderr should count the skipped periods and the misses:\n{err}"
    );
    assert!(lines.len() <= 1, "more than one warning on stderr:\n{err}");
    for l in lines {
        assert!(l.starts_with("rt-runner: warning: "), "{l}");
    }
}

/// The summary line's numbers: T, tid, P, I, C, Min, Act, Avg, Max.
type Summary = [u64; 9];

/// What cyclictest-style output holds, as a script that parses cyclictest reads it.
#[derive(Debug, Default)]
struct Parsed {
    /// The kind of each line, in order; histogram rows collapse to one `row` entry.
    kinds: Vec<String>,
    /// Histogram rows: (bucket, count).
    rows: Vec<(u64, u64)>,
    total: Option<u64>,
    min: Option<u64>,
    avg: Option<u64>,
    max: Option<u64>,
    overflows: Option<u64>,
    overflow_cycles: Vec<u64>,
    /// The `# NNNNN others` count after the cycle list.
    others: u64,
    summaries: Vec<Summary>,
}

fn numbers(s: &str) -> Vec<u64> {
    s.split(|c: char| !c.is_ascii_digit())
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().expect("digits"))
        .collect()
}

/// Parses the output of `cyclictest -q [-h N] [-N]` or `rt-runner bench` with the same
/// options. Every line must be exactly what cyclictest's C format strings print for its
/// numbers (widths, zero padding, spacing), or the parse panics naming the line.
fn parse(text: &str, nsecs: bool) -> Parsed {
    let mut p = Parsed::default();
    assert!(text.ends_with('\n'), "output ends without a newline");
    for line in text.lines() {
        let n = numbers(line);
        let value = |label: &str, width: usize| {
            assert_eq!(n.len(), 1, "{line}");
            assert_eq!(
                line,
                format!("{label} {:0width$}", n[0]),
                "format of {line:?}"
            );
            n[0]
        };
        let kind = if line.starts_with("T:") {
            assert_eq!(n.len(), 9, "{line}");
            let (aw, vw) = if nsecs { (8, 8) } else { (5, 5) };
            let expect = format!(
                "T:{:2} ({:5}) P:{:2} I:{} C:{:7} Min:{:7} Act:{:aw$} Avg:{:vw$} Max:{:8}",
                n[0], n[1], n[2], n[3], n[4], n[5], n[6], n[7], n[8]
            );
            assert_eq!(line, expect, "summary line format");
            p.summaries.push(n.clone().try_into().unwrap());
            "T"
        } else if line.starts_with(|c: char| c.is_ascii_digit()) {
            assert_eq!(n.len(), 2, "{line}");
            assert_eq!(line, format!("{:06} {:06}", n[0], n[1]), "row format");
            p.rows.push((n[0], n[1]));
            "row"
        } else if line.starts_with("# Total:") {
            p.total = Some(value("# Total:", 9));
            "total"
        } else if line.starts_with("# Min Latencies:") {
            p.min = Some(value("# Min Latencies:", 5));
            "min"
        } else if line.starts_with("# Avg Latencies:") {
            p.avg = Some(value("# Avg Latencies:", 5));
            "avg"
        } else if line.starts_with("# Max Latencies:") {
            p.max = Some(value("# Max Latencies:", 5));
            "max"
        } else if line.starts_with("# Histogram Overflows:") {
            p.overflows = Some(value("# Histogram Overflows:", 5));
            "overflows"
        } else if let Some(rest) = line.strip_prefix("# Thread 0:") {
            let (list, others) = match rest.split_once(" # ") {
                Some((list, o)) => {
                    let count = o.strip_suffix(" others").expect("` # N others`");
                    (list, Some(count))
                }
                None => (rest, None),
            };
            p.overflow_cycles = numbers(list);
            p.others = others.map_or(0, |o| o.parse().expect("others count"));
            let mut expect = String::from("# Thread 0:");
            for c in &p.overflow_cycles {
                expect.push_str(&format!(" {c:05}"));
            }
            if let Some(o) = others {
                expect.push_str(&format!(" # {:05} others", o.parse::<u64>().unwrap()));
            }
            assert_eq!(line, expect, "overflow list format");
            "thread0"
        } else if line == "# Histogram"
            || line == "# Histogram Overflow at cycle number:"
            || line == "# /dev/cpu_dma_latency set to 0us"
            || line.is_empty()
        {
            line
        } else {
            panic!("unknown line in cyclictest-style output: {line:?}");
        };
        if !(kind == "row" && p.kinds.last().is_some_and(|k| k == "row")) {
            p.kinds.push(kind.to_string());
        }
    }
    p
}

/// The invariants of a `-q -h buckets` run of `cycles` cycles.
fn check_histogram(p: &Parsed, buckets: u64, cycles: u64, who: &str) {
    assert!(p.summaries.is_empty(), "{who}: -q -h prints no T: line");
    assert_eq!(p.rows.len() as u64, buckets, "{who}: one row per bucket");
    for (i, &(b, _)) in p.rows.iter().enumerate() {
        assert_eq!(b, i as u64, "{who}: rows are buckets 0..{buckets}");
    }
    let sum: u64 = p.rows.iter().map(|r| r.1).sum();
    let total = p.total.expect("# Total:");
    let overflows = p.overflows.expect("# Histogram Overflows:");
    assert_eq!(total, sum, "{who}: Total is the sum of the rows");
    assert_eq!(
        total + overflows,
        cycles,
        "{who}: every cycle is counted once"
    );
    let (min, avg, max) = (p.min.unwrap(), p.avg.unwrap(), p.max.unwrap());
    assert!(
        min <= avg && avg <= max,
        "{who}: min {min} avg {avg} max {max}"
    );
    assert_eq!(
        overflows > 0,
        max >= buckets,
        "{who}: overflows iff max >= {buckets}"
    );
    if total > 0 {
        let first = p.rows.iter().find(|r| r.1 > 0).unwrap().0;
        assert_eq!(
            first, min,
            "{who}: the first non-empty bucket is the minimum"
        );
    }
    assert_eq!(
        p.overflow_cycles.len() as u64 + p.others,
        overflows,
        "{who}: listed overflow cycles plus others"
    );
    assert!(
        p.overflow_cycles.windows(2).all(|w| w[0] < w[1])
            && p.overflow_cycles.iter().all(|&c| c < cycles),
        "{who}: overflow cycle numbers increase and are cycles of the run: {:?}",
        p.overflow_cycles
    );
}

fn stdout(out: &Output) -> String {
    String::from_utf8(out.stdout.clone()).expect("UTF-8 output")
}

#[test]
fn histogram_output_parses_with_cyclictests_parser() {
    let args = ["-q", "-h", "1000", "-l", "2000", "-i", "500"];
    let ours = parse(&stdout(&bench(&args)), false);
    check_histogram(&ours, 1000, 2000, "rt-runner bench");
    let expected: Vec<&str> = [
        "# Histogram",
        "row",
        "total",
        "min",
        "avg",
        "max",
        "overflows",
        "# Histogram Overflow at cycle number:",
        "thread0",
        "",
    ]
    .to_vec();
    let body: Vec<&str> = ours
        .kinds
        .iter()
        .map(String::as_str)
        .skip_while(|k| *k == "# /dev/cpu_dma_latency set to 0us")
        .collect();
    assert_eq!(body, expected);

    let Some(ct) = cyclictest(&args) else { return };
    let theirs = parse(&stdout(&ct), false);
    check_histogram(&theirs, 1000, 2000, "cyclictest");
    assert_eq!(
        ours.kinds, theirs.kinds,
        "rt-runner bench and cyclictest print the same lines in the same order"
    );
}

#[test]
fn nanosecond_histogram_has_nanosecond_buckets() {
    // cyclictest -N: the buckets are 1 ns wide and -h counts them.
    let args = ["-q", "-N", "-h", "200", "-l", "300", "-i", "500"];
    let ours = parse(&stdout(&bench(&args)), true);
    check_histogram(&ours, 200, 300, "rt-runner bench -N");
    let Some(ct) = cyclictest(&args) else { return };
    let theirs = parse(&stdout(&ct), true);
    check_histogram(&theirs, 200, 300, "cyclictest -N");
    assert_eq!(ours.kinds, theirs.kinds);
}

#[test]
fn summary_line_is_cyclictests_format() {
    for (args, nsecs) in [
        (&["-q", "-l", "300", "-i", "500"][..], false),
        (&["-q", "-N", "-l", "300", "-i", "500"][..], true),
    ] {
        let ours = parse(&stdout(&bench(args)), nsecs);
        assert_eq!(ours.summaries.len(), 1, "one T: line with -q");
        let [t, tid, prio, interval, cycles, min, act, avg, max] = ours.summaries[0];
        assert_eq!((t, interval, cycles), (0, 500, 300));
        assert!(tid > 0);
        if is_root() {
            assert_eq!(prio, 80, "P: as root, SCHED_FIFO at the default priority");
        } else {
            // P: is 0 under SCHED_OTHER; a user with CAP_SYS_NICE may get 80.
            assert!(prio == 80 || prio == 0, "P:{prio}");
        }
        assert!(min <= avg && avg <= max && act <= max && min <= act);
        assert!(ours.rows.is_empty() && ours.total.is_none());

        if let Some(ct) = cyclictest(args) {
            let theirs = parse(&stdout(&ct), nsecs);
            assert_eq!(theirs.summaries.len(), 1);
            assert_eq!(theirs.summaries[0][4], 300, "cyclictest's C:");
            assert_eq!(ours.kinds, theirs.kinds);
        }
    }
    // Without -q: cyclictest's last screen, the policy line, an empty line, the T: line.
    let text = stdout(&bench(&["-l", "50", "-i", "500"]));
    let lines: Vec<&str> = text
        .lines()
        .skip_while(|l| l.starts_with("# /dev/cpu_dma_latency"))
        .collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert!(
        lines[0].starts_with("policy: ") && lines[0].contains(": loadavg: "),
        "{}",
        lines[0]
    );
    assert_eq!(lines[1], "");
    assert_eq!(parse(&format!("{}\n", lines[2]), false).summaries.len(), 1);
}

fn object_keys(v: &serde_json::Value) -> Vec<String> {
    let mut k: Vec<String> = v
        .as_object()
        .expect("a JSON object")
        .keys()
        .cloned()
        .collect();
    k.sort();
    k
}

#[test]
fn json_has_cyclictests_keys_and_the_run_figures() {
    let dir = TempDir::new("bench-json");
    let ours_path = dir.join("bench.json");
    let out = bench(&[
        "-q",
        "-h",
        "300",
        "-l",
        "400",
        "-i",
        "500",
        "--json",
        ours_path.to_str().unwrap(),
    ]);
    let text = stdout(&out);
    parse(&text, false);
    let ours = read_json(&ours_path);
    for key in [
        "file_version",
        "start_time",
        "end_time",
        "return_code",
        "sysinfo",
        "num_threads",
        "resolution_in_ns",
        "thread",
        "overflows",
        "skipped_periods",
        "deadline_misses",
        "ring_dropped",
        "min_ns",
        "max_ns",
        "p50",
        "p99",
        "p999",
        "steal_ns",
    ] {
        assert!(ours.get(key).is_some(), "key {key} missing: {ours:#}");
    }
    assert_eq!(
        object_keys(&ours["sysinfo"]),
        ["machine", "nodename", "realtime", "release", "sysname", "version"]
    );
    let t = &ours["thread"]["0"];
    assert_eq!(
        object_keys(t),
        ["avg", "cpu", "cycles", "histogram", "max", "min", "node"]
    );
    assert_eq!(ours["num_threads"], 1);
    assert_eq!(ours["resolution_in_ns"], 0);
    assert_eq!(ours["return_code"], 0);
    assert_eq!(t["cycles"], 400);
    let in_range: u64 = t["histogram"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(in_range + ours["overflows"].as_u64().unwrap(), 400);
    let p50 = ours["p50"].as_u64().unwrap();
    let (p99, p999) = (
        ours["p99"].as_u64().unwrap(),
        ours["p999"].as_u64().unwrap(),
    );
    assert!(p50 > 0 && p50 <= p99 && p99 <= p999, "{p50} {p99} {p999}");
    // min_ns and max_ns are the run's extremes, of which the thread's min and max are the
    // whole µs; 400 records cannot fill a ring of 4095, and a miss is a cycle of the run.
    let ns = |key: &str| {
        ours[key]
            .as_u64()
            .unwrap_or_else(|| panic!("{key}: {}", ours[key]))
    };
    assert_eq!(Some(ns("min_ns") / 1000), t["min"].as_u64(), "min_ns");
    assert_eq!(Some(ns("max_ns") / 1000), t["max"].as_u64(), "max_ns");
    assert_eq!(ns("ring_dropped"), 0, "ring_dropped");
    assert!(ns("deadline_misses") <= 400, "deadline_misses");
    // The JSON and the histogram on stdout are the same run.
    let parsed = parse(&text, false);
    assert_eq!(t["min"].as_u64(), parsed.min);
    assert_eq!(t["max"].as_u64(), parsed.max);
    assert_eq!(ours["overflows"].as_u64(), parsed.overflows);

    let ct_path = dir.join("cyclictest.json");
    let json_arg = format!("--json={}", ct_path.display());
    if cyclictest(&["-q", "-h", "300", "-l", "400", "-i", "500", &json_arg]).is_some() {
        let theirs = read_json(&ct_path);
        // Every key of cyclictest's, except its own version, is in ours.
        for key in object_keys(&theirs) {
            if key != "rt_test_version:" {
                assert!(ours.get(&key).is_some(), "cyclictest's key {key} missing");
            }
        }
        assert_eq!(
            object_keys(&theirs["sysinfo"]),
            object_keys(&ours["sysinfo"])
        );
        assert_eq!(object_keys(&theirs["thread"]["0"]), object_keys(t));
        assert_eq!(theirs["sysinfo"], ours["sysinfo"], "the same machine");
    }
}

#[test]
fn runs_without_privileges_with_one_warning() {
    let root = is_root();
    let bin = rt_runner();
    // As root, a copy of the binary that nobody can reach wherever the checkout lies.
    let copies = PublicCopies::new("bench-nobody");
    let out = if root {
        // Drop to nobody for the child: no SCHED_FIFO, no cpu_dma_latency, an 8 MiB memlock
        // limit.
        let mut cmd = Command::new("setpriv");
        cmd.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(&copies.bin)
            .args(["bench", "-m", "-q", "-l", "200", "-i", "500"])
            .current_dir(copies.dir.path())
            .env_remove("TMPDIR");
        match cmd.output() {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                println!("skipped: setpriv not installed (util-linux)");
                return;
            }
            Err(e) => panic!("cannot run setpriv: {e}"),
            Ok(o) => o,
        }
    } else {
        Command::new(&bin)
            .args(["bench", "-m", "-q", "-l", "200", "-i", "500"])
            .output()
            .expect("run rt-runner")
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let p = parse(&stdout(&out), false);
    assert_eq!(p.summaries.len(), 1);
    assert_eq!(p.summaries[0][4], 200);
    if root || p.summaries[0][2] == 0 {
        assert_eq!(
            err.lines().count(),
            2,
            "one warning line and the counts:\n{err}"
        );
        let counts = err.lines().nth(1).unwrap_or_default();
        assert!(
            counts.starts_with("rt-runner: bench: ")
                && counts.contains(" skipped periods, ")
                && counts.ends_with(" deadline misses"),
            "{err}"
        );
        assert!(
            err.starts_with("rt-runner: warning: ") && err.contains("SCHED_OTHER"),
            "{err}"
        );
        assert_eq!(p.summaries[0][2], 0, "P: 0 under SCHED_OTHER");
    } else {
        println!("skipped: this user may use SCHED_FIFO, nothing to fall back from");
    }
}
