//! GEMS 0.32's command line through the `rt-runner` binary: `-r` with the double-integrator
//! plugins writes GEMSTrace.log and MEAS.log with GEMS's exact bytes (minus its bugs) into
//! the current directory, the rows agree byte for byte with a trajectory computed here
//! independently of the product, two-model mode gives the same rows, and bad command
//! lines get a usage message and exit code 2.

mod common;

use std::ffi::{c_char, CStr, OsString};
use std::fs;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use common::{
    data_rows, di, di_gems_trajectory, gems_args, gems_row, plugin, read, run_in, Run, TempDir,
};

/// GEMS 0.32's own output for a 3-step run of the double-integrator set (how it was
/// produced: `tests/fixtures/gems-0.32/README.md`).
const GEMS_EXCERPT: &str = include_str!("../fixtures/gems-0.32/di-r-3-steps.excerpt");

/// The three data rows of [`GEMS_EXCERPT`], without their newlines.
fn gems_rows() -> Vec<&'static str> {
    let rows: Vec<&str> = GEMS_EXCERPT
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .collect();
    assert_eq!(rows.len(), 3, "the GEMS fixture's rows");
    rows
}

/// `unix_secs` formatted like C's `__DATE__` (`Dec 12 2026`, `Jan  1 2026`) by C's own
/// strftime, in UTC (`utc`) or local time.
fn c_date(unix_secs: u64, utc: bool) -> String {
    let t = unix_secs as libc::time_t;
    // SAFETY: `tm` is plain old data; all-zero is a valid value that gmtime_r/localtime_r
    // overwrite.
    let mut tm: libc::tm = unsafe { std::mem::zeroed() };
    // SAFETY: both pointers are to live, properly aligned locals.
    let ok = unsafe {
        if utc {
            !libc::gmtime_r(&t, &mut tm).is_null()
        } else {
            !libc::localtime_r(&t, &mut tm).is_null()
        }
    };
    assert!(ok, "gmtime_r/localtime_r failed");
    let mut buf = [0 as c_char; 64];
    // SAFETY: `buf` is 64 writable bytes and strftime is told so; the format is a
    // NUL-terminated literal and `tm` was filled in above.
    let n = unsafe { libc::strftime(buf.as_mut_ptr(), buf.len(), c"%b %e %Y".as_ptr(), &tm) };
    assert!(n > 0, "strftime failed");
    // SAFETY: strftime wrote a NUL-terminated string of n < 64 bytes into `buf`.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_str()
        .expect("ASCII date")
        .to_string()
}

fn now_secs() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("a clock after 1970")
        .as_secs()
}

/// Checks a `#GEMS 0.32 (Mmm dd yyyy) - Generic EMBOCON Minimal Supervisor` line, with the
/// date of the run (UTC or local, at its start or end).
fn check_version_line(line: &str, start: u64, end: u64) {
    let date = line
        .strip_prefix("#GEMS 0.32 (")
        .and_then(|r| r.strip_suffix(") - Generic EMBOCON Minimal Supervisor"))
        .unwrap_or_else(|| panic!("not a GEMS version line: {line:?}"));
    let b = date.as_bytes();
    const MONTHS: [&str; 12] = [
        "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
    ];
    assert_eq!(b.len(), 11, "date {date:?} is not 'Mmm dd yyyy'");
    assert!(MONTHS.contains(&&date[0..3]), "month of {date:?}");
    assert_eq!(b[3], b' ', "{date:?}");
    assert!(
        (b[4] == b' ' || (b'1'..=b'3').contains(&b[4])) && b[5].is_ascii_digit(),
        "day of {date:?} (space-padded like __DATE__)"
    );
    assert_eq!(b[6], b' ', "{date:?}");
    assert!(b[7..].iter().all(u8::is_ascii_digit), "year of {date:?}");
    let candidates: Vec<String> = [start, end]
        .iter()
        .flat_map(|&t| [c_date(t, true), c_date(t, false)])
        .collect();
    assert!(
        candidates.iter().any(|c| c == date),
        "date {date:?} is not the date of the run ({candidates:?})"
    );
}

/// Runs `-r libs steps` in a fresh folder; returns the folder, the result and the time span.
fn gems_run(libs: &[PathBuf], steps: &str, tag: &str) -> (TempDir, Run, u64, u64) {
    let dir = TempDir::new(tag);
    let start = now_secs();
    let run = run_in(dir.path(), &gems_args(libs, steps), &[]);
    let end = now_secs();
    (dir, run, start, end)
}

#[test]
fn three_step_run_writes_gems_bytes() {
    let libs = di();
    let (dir, run, start, end) = gems_run(&libs, "3", "three");
    run.expect_code(0).expect_no_panic();

    // -r writes only the two logs, into the current directory.
    let mut names: Vec<String> = fs::read_dir(dir.path())
        .expect("the run folder")
        .map(|e| {
            e.expect("an entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    assert_eq!(names, ["GEMSTrace.log", "MEAS.log"]);

    let trace = read(&dir.join("GEMSTrace.log"));
    assert!(!trace.contains('\r'), "GEMSTrace.log contains a CR");
    let (first, rest) = trace.split_once('\n').expect("a first line");
    check_version_line(first, start, end);
    let expected_rest = format!(
        "\n\
         # GENERAL STATISTICS:\n\
         # number of states: 2\n\
         # number of outputs: 2\n\
         # number of inputs: 1\n\
         # number of parameters: 1\n\
         # number of optimizer parameters: 2\n\
         # number of observer parameters: 0\n\
         # number of steps: 3\n\
         # optimizer parameter kp=default\n\
         # optimizer parameter kd=default\n\
         \n\
         #step\tpos\tvel\tpos_meas\tvel_meas\tforce\tmass\t\n\
         {}\n{}\n{}\n\
         \n\
         # Arguments: {}\n",
        gems_rows()[0],
        gems_rows()[1],
        gems_rows()[2],
        run.argv.join(" ")
    );
    assert_eq!(rest, expected_rest, "GEMSTrace.log after the version line");

    let meas = read(&dir.join("MEAS.log"));
    assert!(!meas.contains('\r'), "MEAS.log contains a CR");
    let lines: Vec<&str> = meas.lines().collect();
    assert!(meas.ends_with('\n'), "MEAS.log does not end with a newline");
    assert_eq!(lines.len(), 1 + 3 * 3, "MEAS.log:\n{meas}");
    assert_eq!(
        lines[0], first,
        "MEAS.log's version line differs from the trace's"
    );
    let labels = [
        "optimizer: makeOptStep",
        "simulator/application: makeSimStep",
        "observer: makeObsStep",
    ];
    for (i, line) in lines[1..].iter().enumerate() {
        let label = labels[i % 3];
        let ns = line
            .strip_prefix(label)
            .and_then(|r| r.strip_prefix("\twith measure CPU time:\t"))
            .and_then(|r| r.strip_suffix("\tns"))
            .unwrap_or_else(|| panic!("MEAS.log line {} is not a {label} line: {line:?}", i + 2));
        assert!(
            !ns.is_empty() && ns.bytes().all(|b| b.is_ascii_digit()),
            "MEAS.log line {}: {ns:?} is not a number of ns",
            i + 2
        );
    }
}

/// The 500 rows of a `-r` run of `libs` in `dir`, with the result checked.
fn rows_of_500_step_run(libs: &[PathBuf], tag: &str) -> Vec<String> {
    let (dir, run, _, _) = gems_run(libs, "500", tag);
    run.expect_code(0).expect_no_panic();
    let trace = read(&dir.join("GEMSTrace.log"));
    assert!(
        trace.contains("# number of steps: 500\n"),
        "steps line:\n{trace}"
    );
    assert!(
        trace.ends_with(&format!("\n\n# Arguments: {}\n", run.argv.join(" "))),
        "trailer of the trace"
    );
    data_rows(&trace).into_iter().map(str::to_string).collect()
}

fn expected_500() -> Vec<String> {
    di_gems_trajectory(500)
        .iter()
        .enumerate()
        .map(|(k, s)| gems_row(k, &s.values()))
        .collect()
}

fn assert_rows(rows: &[String], expected: &[String]) {
    assert_eq!(rows.len(), expected.len(), "number of data rows");
    for (k, (got, want)) in rows.iter().zip(expected).enumerate() {
        assert_eq!(got, want, "row {k} differs from the independent trajectory");
    }
}

#[test]
fn five_hundred_rows_match_independent_trajectory() {
    let expected = expected_500();
    // The independent computation itself reproduces GEMS's rows.
    assert_eq!(expected[..3].to_vec(), gems_rows());
    let rows = rows_of_500_step_run(&di(), "five-hundred");
    assert_rows(&rows, &expected);
    for (k, row) in rows.iter().enumerate() {
        assert!(
            row.starts_with(&format!("{k}\t")),
            "row {k} is numbered wrong"
        );
    }
}

#[test]
fn two_model_mode_with_the_model_path_given_twice() {
    let [model, opt, obs, sim] = di();
    let rows = rows_of_500_step_run(&[model.clone(), model, opt, obs, sim], "two-same");
    assert_rows(&rows, &expected_500());
}

#[test]
fn two_model_mode_with_two_model_libraries() {
    // A copy of the model library at another path: two loaded model libraries, one for
    // the optimizer and one for the observer.
    let [model, opt, obs, sim] = di();
    let copies = TempDir::new("two-copy-lib");
    let copy = copies.join("libdi_model_copy.so");
    fs::copy(&model, &copy).expect("copy the model library");
    let rows = rows_of_500_step_run(&[model, copy, opt, obs, sim], "two-copy");
    assert_rows(&rows, &expected_500());
}

/// The (force, vel) columns of every row of a `-r` run of `libs` with the tagged plugins
/// (`tests/c/tagged_di.c`): the mass of the optimizer's model instance and the mass of the
/// observer's, each read by that plugin through the model handle it was given.
fn tagged_masses(libs: &[&str], tag: &str) -> (f64, f64) {
    let paths: Vec<PathBuf> = libs.iter().map(|l| plugin(l)).collect();
    let (dir, run, _, _) = gems_run(&paths, "20", tag);
    run.expect_code(0).expect_no_panic();
    let trace = read(&dir.join("GEMSTrace.log"));
    let rows = data_rows(&trace);
    assert_eq!(rows.len(), 20, "rows of\n{trace}");
    let column = |row: &str, i: usize| -> f64 {
        let v = row
            .split('\t')
            .nth(i)
            .unwrap_or_else(|| panic!("column {i} of {row:?}"));
        v.parse()
            .unwrap_or_else(|e| panic!("column {i} of {row:?}: {e}"))
    };
    let first = (column(rows[0], 5), column(rows[0], 2));
    for row in &rows {
        assert_eq!((column(row, 5), column(row, 2)), first, "row {row:?}");
    }
    first
}

#[test]
fn two_model_mode_gives_each_role_the_instance_of_its_own_model_library() {
    // libtagged_a.so's first instance has mass 2, libtagged_b.so's 3: force is the
    // optimizer's model mass, vel the observer's.
    let sim = "libdi_sim.so";
    let (a, b) = ("libtagged_a.so", "libtagged_b.so");
    assert_eq!(tagged_masses(&[a, b, a, a, sim], "tagged-ab"), (2.0, 3.0));
    assert_eq!(tagged_masses(&[b, a, a, a, sim], "tagged-ba"), (3.0, 2.0));
    // The roles' own libraries do not matter, only the model each was given.
    assert_eq!(tagged_masses(&[a, b, b, b, sim], "tagged-ab-b"), (2.0, 3.0));
}

#[test]
fn one_model_library_gives_each_role_an_instance_of_its_own() {
    // One library, two createModel calls: its instances have masses 2 and 4 (or 3 and 6),
    // one per role, never one instance for both.
    let sim = "libdi_sim.so";
    for (lib, masses) in [
        ("libtagged_a.so", [2.0, 4.0]),
        ("libtagged_b.so", [3.0, 6.0]),
    ] {
        for (form, libs) in [
            ("single", vec![lib, lib, lib, sim]),
            ("twice", vec![lib, lib, lib, lib, sim]),
        ] {
            let (opt, obs) = tagged_masses(&libs, &format!("tagged-{form}"));
            let mut got = [opt, obs];
            got.sort_by(f64::total_cmp);
            assert_eq!(got, masses, "{form} {lib}: optimizer {opt}, observer {obs}");
        }
    }
}

/// Asserts a usage error: exit 2, the usage text on stderr, nothing on stdout, no logs.
fn assert_usage_error(args: &[OsString]) {
    let dir = TempDir::new("usage");
    let run = run_in(dir.path(), args, &[]);
    run.expect_code(2).expect_no_panic();
    assert!(
        run.stderr.contains("usage"),
        "no usage on stderr for {args:?}:\n{}",
        run.stderr
    );
    assert!(
        run.stdout.is_empty(),
        "stdout for {args:?}:\n{}",
        run.stdout
    );
    assert!(
        !dir.join("GEMSTrace.log").exists() && !dir.join("MEAS.log").exists(),
        "{args:?} wrote logs"
    );
}

#[test]
fn gems_run_with_a_wrong_argument_count_is_a_usage_error() {
    let libs = di();
    let os = |v: &[&str]| v.iter().map(OsString::from).collect::<Vec<_>>();
    assert_usage_error(&os(&["-r"]));
    // 3 and 4 libraries plus steps, 6 libraries plus steps, and 4 libraries without steps.
    assert_usage_error(&gems_args(&libs[..3], "3"));
    let mut four_no_steps = gems_args(&libs, "3");
    four_no_steps.pop();
    assert_usage_error(&four_no_steps);
    let mut six = libs.to_vec();
    six.insert(0, libs[0].clone());
    six.insert(0, libs[0].clone());
    assert_usage_error(&gems_args(&six, "3"));
    assert_usage_error(&os(&["-r", "a", "b"]));
}

#[test]
fn gems_run_with_bad_steps_is_a_usage_error() {
    let libs = di();
    for steps in ["abc", "-1", "1.5", "", "0"] {
        assert_usage_error(&gems_args(&libs, steps));
    }
    // The same in two-model mode.
    let [m, o, b, s] = libs;
    assert_usage_error(&gems_args(&[m.clone(), m, o, b, s], "abc"));
}

#[test]
fn help_prints_usage_on_stdout() {
    for flag in ["-h", "-?"] {
        let dir = TempDir::new("help");
        let run = run_in(dir.path(), &[flag], &[]);
        run.expect_code(0).expect_no_panic();
        assert!(
            run.stdout.contains("usage") && run.stdout.contains("-r MODEL OPT OBS SIM STEPS"),
            "{flag}: stdout:\n{}",
            run.stdout
        );
        assert!(run.stderr.is_empty(), "{flag}: stderr:\n{}", run.stderr);
    }
}

#[test]
fn no_arguments_is_a_usage_error() {
    assert_usage_error(&[]);
}

#[test]
fn gems_run_takes_relative_library_paths_from_the_current_directory() {
    // GEMS users give paths like ./libmodel.so or libmodel.so from their working folder.
    let dir = TempDir::new("relative");
    for (i, p) in di().iter().enumerate() {
        let name = format!("lib{i}.so");
        fs::copy(p, dir.join(&name)).expect("copy a library");
    }
    let args = ["-r", "lib0.so", "./lib1.so", "lib2.so", "./lib3.so", "3"];
    let run = run_in(dir.path(), &args, &[]);
    run.expect_code(0).expect_no_panic();
    let trace = read(&dir.join("GEMSTrace.log"));
    assert_eq!(data_rows(&trace), gems_rows());
}

#[test]
fn the_minimal_observer_gives_the_same_rows() {
    // Missing optional observer functions change nothing in a -r run.
    let [model, opt, _, sim] = di();
    let rows = rows_of_500_step_run(&[model, opt, plugin("libminimal_obs.so"), sim], "minimal");
    assert_rows(&rows, &expected_500());
}
