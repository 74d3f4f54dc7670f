//! `rt-runner campaign` used carelessly and with hostile input: two campaigns on one folder,
//! reruns with failed or deleted runs, Ctrl-C on a hanging run, a killed campaign, long names,
//! paths that are not what they seem, and the smaller inconsistencies. One test per defect,
//! with the C double-integrator plugins.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;

const TIMEOUT: Duration = Duration::from_secs(300);

/// A base run file of `steps` double-integrator steps in `dir`, and a campaign on it with
/// one set, the given scenarios (TOML of `[[scenario]]` tables) and seeds, and `extra` lines
/// in `[campaign]`.
fn write_small(dir: &Path, steps: u64, seeds: &str, scenarios: &str, extra: &str) -> PathBuf {
    write_file(
        dir,
        "base.toml",
        &format!(
            "{}[cycle]\nperiod_us = 1000\nsteps = {steps}\n[optimizer]\nparameters = {{ kp = 2.0, kd = 3.0 }}\n",
            plugins_table(&di())
        ),
    );
    write_file(
        dir,
        "campaign.toml",
        &format!(
            "[campaign]\nname = \"small\"\nbase = \"base.toml\"\nseeds = [{seeds}]\nmode = \"free-run\"\n{extra}\
             [[set]]\nname = \"soft\"\n{scenarios}"
        ),
    )
}

const NOMINAL: &str = "[[scenario]]\nname = \"nominal\"\n";

fn count(c: &rusqlite::Connection, sql: &str) -> i64 {
    c.query_row(sql, [], |r| r.get(0))
        .unwrap_or_else(|e| panic!("{sql}: {e}"))
}

/// The pids of the processes whose command line names `needle`.
fn processes_naming(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            // A zombie has an empty command line.
            if String::from_utf8_lossy(&cmd).contains(needle) {
                out.push(pid);
            }
        }
    }
    out
}

/// Waits until a file in `out/plan` ends with `.log`: a run is in flight.
fn wait_for_a_run_in_flight(c: &mut Running, out: &Path) {
    c.wait_until(TIMEOUT, |_| {
        std::fs::read_dir(out.join("plan")).is_ok_and(|d| {
            d.flatten()
                .any(|e| e.path().extension().is_some_and(|x| x == "log"))
        })
    });
}

#[test]
fn a_second_campaign_on_the_same_folder_names_the_holder_and_exits_2() {
    let t = TempDir::new("campaign-lock");
    write_small(t.path(), 20_000, "1, 2, 3", NOMINAL, "");
    let out = t.join("out");
    let mut first = spawn(
        command(t.path()),
        &campaign_args(t.path(), &out, &["--jobs", "1"]),
        Capture::Pipes,
    );
    wait_for_a_run_in_flight(&mut first, &out);
    let second = campaign(t.path(), &out, &[]);
    second.expect_code(2);
    let line = second.one_line_error();
    assert!(
        line.contains(&format!("in use by process {}", first.pid())),
        "{}",
        second.show()
    );
    assert!(line.contains("campaign.lock"), "{line}");
    first.signal(libc::SIGINT);
    first.finish(TIMEOUT).expect_code(130);
    // Nothing of the second ran: every row is the first's.
    assert!(!out.join("attempts").exists());
    // Once the first has ended, the folder is free again.
    campaign(t.path(), &out, &[]).expect_code(0);
}

#[test]
fn a_rerun_with_failed_runs_exits_1_and_a_missing_plugin_is_caught_before_anything_runs() {
    let t = TempDir::new("campaign-fail-exit");
    write_small(
        t.path(),
        50,
        "1",
        "[[scenario]]\nname = \"broken\"\nenv = { EMB_FAULT = \"makeOptStep@5=rc:7\" }\n",
        "",
    );
    let out = t.join("out");
    campaign(t.path(), &out, &[]).expect_code(1);
    let again = campaign(t.path(), &out, &[]);
    again.expect_code(1);
    assert!(
        again.stdout.contains("1 failed before (not retried)"),
        "{}",
        again.show()
    );
    // A plugin library that does not exist: one line naming the key and its line, nothing run.
    let t = TempDir::new("campaign-missing-plugin");
    write_small(
        t.path(),
        50,
        "1, 2",
        "[[scenario]]\nname = \"gone\"\nplugins = { optimizer = \"libnot_there.so\" }\n",
        "",
    );
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(2);
    let line = run.one_line_error();
    let text = read(&t.join("campaign.toml"));
    let want = format!(
        "{}:{}: plugins.optimizer: {}: no such file",
        t.join("campaign.toml").display(),
        line_of(&text, "plugins = {"),
        t.join("libnot_there.so").display()
    );
    assert!(line.contains(&want), "{line} (want {want})");
    assert!(!out.join("runs").exists(), "nothing ran");
}

#[test]
fn ctrl_c_on_a_hanging_run_sends_a_second_sigint_and_imports_its_cycles() {
    let t = TempDir::new("campaign-hang");
    write_small(
        t.path(),
        20_000,
        "1",
        "[[scenario]]\nname = \"hang\"\nenv = { EMB_FAULT = \"makeOptStep@48=hang\" }\n",
        "",
    );
    let out = t.join("out");
    let mut c = spawn(
        command(t.path()),
        &campaign_args(t.path(), &out, &[]),
        Capture::Pipes,
    );
    // The run hangs in its 49th optimizer step, after 48 cycles.
    wait_for_a_run_in_flight(&mut c, &out);
    std::thread::sleep(Duration::from_secs(1));
    let started = Instant::now();
    c.signal(libc::SIGINT);
    let run = c.finish(TIMEOUT);
    run.expect_code(130).expect_no_panic();
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "the second SIGINT comes before the SIGKILL ({:?})",
        started.elapsed()
    );
    let db = db_of(&out);
    let (status, stop, cycles): (String, String, i64) = db
        .query_row("SELECT status, stop_reason, cycles FROM runs", [], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?))
        })
        .unwrap();
    assert_eq!(
        (status.as_str(), stop.as_str(), cycles),
        ("interrupted", "forced", 48),
        "{}",
        run.show()
    );
}

#[test]
fn a_deleted_run_folder_is_rerun_and_its_row_replaced() {
    let t = TempDir::new("campaign-deleted");
    write_small(t.path(), 50, "1, 2", NOMINAL, "");
    let out = t.join("out");
    campaign(t.path(), &out, &[]).expect_code(0);
    let gone = out.join("runs/soft__nominal__seed2");
    std::fs::remove_dir_all(&gone).unwrap();
    let again = campaign(t.path(), &out, &[]);
    again.expect_code(0);
    assert!(
        again
            .stdout
            .contains("2 runs: 1 completed now, 1 already completed"),
        "{}",
        again.show()
    );
    assert_eq!(report(&gone)["stop_reason"], "steps");
    let db = db_of(&out);
    assert_eq!(count(&db, "SELECT count(*) FROM runs"), 2);
    assert_eq!(
        count(
            &db,
            &format!(
                "SELECT count(*) FROM runs WHERE status = 'completed' AND dir = '{}'",
                gone.display()
            )
        ),
        1
    );
}

#[test]
fn children_die_with_a_killed_campaign_and_finished_folders_are_imported_not_rerun() {
    let t = TempDir::new("campaign-orphan");
    write_small(t.path(), 200_000, "1, 2", NOMINAL, "jobs = 2\n");
    let out = t.join("out");
    let mut c = spawn(
        command(t.path()),
        &campaign_args(t.path(), &out, &[]),
        Capture::Pipes,
    );
    wait_for_a_run_in_flight(&mut c, &out);
    let needle = out.join("plan").display().to_string();
    c.wait_until(TIMEOUT, |_| !processes_naming(&needle).is_empty());
    c.signal(libc::SIGKILL);
    c.finish(TIMEOUT).expect_signal(libc::SIGKILL);
    let start = Instant::now();
    while !processes_naming(&needle).is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(3),
            "the runs {:?} outlived their campaign",
            processes_naming(&needle)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Finished folders the database does not hold (here: it was deleted) are imported.
    let t = TempDir::new("campaign-adopt");
    write_small(t.path(), 50, "1, 2", NOMINAL, "");
    let out = t.join("out");
    campaign(t.path(), &out, &[]).expect_code(0);
    std::fs::remove_file(out.join("results.sqlite")).unwrap();
    let again = campaign(t.path(), &out, &[]);
    again.expect_code(0);
    assert!(
        again
            .stdout
            .contains("0 completed now, 0 already completed")
            && again
                .stdout
                .contains("imported 2 runs that had finished after their campaign ended"),
        "{}",
        again.show()
    );
    assert!(!out.join("attempts").exists(), "nothing ran again");
    assert_eq!(
        count(
            &db_of(&out),
            "SELECT count(*) FROM runs WHERE status = 'completed' AND run_file_hash IS NOT NULL"
        ),
        2
    );
}

#[test]
fn long_names_fail_at_parse_time_and_a_newline_in_the_path_keeps_the_plan_valid() {
    let t = TempDir::new("campaign-long");
    let long = "n".repeat(300);
    write_small(
        t.path(),
        50,
        "1",
        &format!("[[scenario]]\nname = \"{long}\"\n"),
        "",
    );
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(2);
    let text = read(&t.join("campaign.toml"));
    let want = format!(
        "{}:{}: scenario.0.name: is 300 characters long, at most 64",
        t.join("campaign.toml").display(),
        line_of(&text, &format!("name = \"{long}\""))
    );
    assert!(run.one_line_error().contains(&want), "{}", run.show());
    assert!(!out.exists(), "nothing written");
    // A newline in the campaign's path stays inside the plan file's comment.
    let t = TempDir::new("campaign-new\nline");
    write_small(t.path(), 50, "1", NOMINAL, "");
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(0);
    let plan = read(&out.join("plan/soft__nominal__seed1.toml"));
    assert!(
        plan.lines().next().unwrap().contains("new\\nline"),
        "{plan}"
    );
    assert!(
        plan.lines().nth(1).unwrap().starts_with("# Base: "),
        "{plan}"
    );
}

#[test]
fn printed_hints_quote_paths_so_that_pasting_them_runs_no_command() {
    let t = TempDir::new("campaign-quote");
    write_small(
        t.path(),
        50,
        "1",
        "[[scenario]]\nname = \"broken\"\nenv = { EMB_FAULT = \"makeOptStep@5=rc:7\" }\n",
        "",
    );
    let out = t.join("out \"$(touch x)\"");
    campaign(t.path(), &out, &[]).expect_code(1);
    let again = campaign(t.path(), &out, &[]);
    again.expect_code(1);
    let hint = again
        .stdout
        .lines()
        .find_map(|l| l.strip_prefix("re-run the failed ones with: "))
        .unwrap_or_else(|| panic!("no hint: {}", again.show()));
    let compare = again
        .stdout
        .lines()
        .find_map(|l| l.strip_prefix("compare: rt-runner compare "))
        .unwrap_or_else(|| panic!("no compare line: {}", again.show()));
    let pasted = output(
        std::process::Command::new("sh")
            .arg("-c")
            .arg(format!("{hint}; echo ; printf '%s' {compare}"))
            .current_dir(t.path())
            .env_remove("EMB_FAULT"),
    );
    let stdout = String::from_utf8_lossy(&pasted.stdout);
    assert!(!t.join("x").exists(), "pasting {hint} ran a command");
    // The pasted line is the same campaign: it retried the failed run in the same folder.
    assert!(stdout.contains("1 failed now"), "{stdout}");
    assert!(stdout.ends_with(out.to_str().unwrap()), "{stdout}");
}

#[test]
fn the_smaller_inconsistencies_are_one_line_errors() {
    let t = TempDir::new("campaign-small");
    let out = t.join("out");
    let file = write_small(t.path(), 50, "1", NOMINAL, "");
    let text = read(&file);
    let error_of = |text: &str| {
        write_file(t.path(), "campaign.toml", text);
        let run = campaign(t.path(), &out, &[]);
        run.expect_code(2);
        run.one_line_error().to_string()
    };
    let shown = file.display().to_string();
    // --jobs is capped as `jobs` is.
    let run = campaign(t.path(), &out, &["--jobs", "100000"]);
    run.expect_code(2);
    assert!(
        run.one_line_error()
            .contains("--jobs: must be 1..1024, got 100000"),
        "{}",
        run.show()
    );
    // A seed beyond i64 names its key.
    let e = error_of(&text.replace("seeds = [1]", "seeds = [18446744073709551615]"));
    assert!(e.contains(&format!("{shown}:4: campaign.seeds: ")), "{e}");
    // Names starting with '.' say so.
    for name in [".", "...", ".hidden"] {
        let e = error_of(&text.replace("name = \"soft\"", &format!("name = \"{name}\"")));
        assert!(
            e.contains(&format!("set.0.name: '{name}' must not start with '.'")),
            "{e}"
        );
    }
    // A base that is a folder or a FIFO is not "missing".
    let e = error_of(&text.replace("base = \"base.toml\"", "base = \".\""));
    assert!(
        e.contains("campaign.base: ") && e.contains("is a folder"),
        "{e}"
    );
    let fifo = t.join("fifo.toml");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo has no other preconditions.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let e = error_of(&text.replace("base = \"base.toml\"", "base = \"fifo.toml\""));
    assert!(e.contains("is not a regular file"), "{e}");
    // A set's output.dir and scenario.seed are the campaign's.
    for (key, value) in [
        ("output", "{ dir = \"elsewhere\" }"),
        ("scenario", "{ seed = 9 }"),
    ] {
        let e = error_of(&text.replace(
            "name = \"soft\"\n",
            &format!("name = \"soft\"\n{key} = {value}\n"),
        ));
        let sub = if key == "output" { "dir" } else { "seed" };
        assert!(
            e.contains(&format!(
                "{shown}:8: set.0.{key}.{sub}: cannot be set in a [[set]]"
            )),
            "{e}"
        );
    }
    assert!(!out.exists(), "nothing written");
    write_file(t.path(), "campaign.toml", &text);
    // plots = false: no run names a report.html it did not write.
    campaign(t.path(), &out, &[]).expect_code(0);
    let console = read(&out.join("runs/soft__nominal__seed1/console.log"));
    assert!(!console.contains("report.html"), "{console}");
    assert!(console.contains("report.json"), "{console}");
}

#[test]
fn collect_names_a_garbage_exit_record_and_a_local_run_waits_for_slurm_tasks() {
    let t = TempDir::new("campaign-slurm-state");
    write_small(t.path(), 50, "1", NOMINAL, "");
    let out = t.join("out");
    let state = out.join("slurm");
    std::fs::create_dir_all(&state).unwrap();
    write_file(&state, "submitted", "41_0 soft__nominal__seed1\n");
    // A submitted task whose state squeue does not know here: a local run refuses.
    let mut no_squeue = command(t.path());
    no_squeue.env("PATH", t.join("no-bin"));
    let run = campaign_with(no_squeue, t.path(), &out, &[]);
    run.expect_code(2);
    assert!(run.one_line_error().contains("--force"), "{}", run.show());
    assert!(!out.join("runs").exists());
    // A garbage exit record is named as one, not as "exit status None".
    write_file(&state, "soft__nominal__seed1.started", "task=41_0 host=h\n");
    write_file(&state, "soft__nominal__seed1.exit", "task=41_0 garbage\n");
    let got = campaign(t.path(), &out, &["--collect"]);
    got.expect_code(1);
    assert!(!got.stdout.contains("None"), "{}", got.show());
    assert!(got.stdout.contains("holds no exit code"), "{}", got.show());
    // --force runs it here anyway.
    campaign(t.path(), &out, &["--force", "--retry-failed"]).expect_code(0);
}
