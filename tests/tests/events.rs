//! Scenario events (`[[events]]` in a run file, issue 12 item 1), from the outside through
//! the `rt-runner` binary:
//!
//! * the crane of `config/crane-nominal.toml` with a setpoint event at step 250: the event is
//!   in `events.csv` and flagged in `timing.csv`, the cart follows the new setpoint, and the
//!   tracked KPI is measured against the new reference;
//! * the double integrator: events on all four setters, in step order, each handed the whole
//!   vector; a failing setter stops the run like a failing step (stop reason `event`); and
//!   the setup errors, each one line naming the run file's line and key, exit status 2.
//!
//! Build the binary and the plugins first with `cargo build --workspace`.

mod common;

use std::path::{Path, PathBuf};

use common::{
    artifact, di, output_of, plugins_table, read, report, rt_runner_command, write_file, JsonExt,
    Run, TempDir, UNPRIVILEGED,
};

fn path_str(p: &Path) -> &str {
    p.to_str().expect("test paths are UTF-8")
}

/// `rt-runner run FILE --out DIR` for the run file `text`, written as `dir/name.toml`.
fn run(dir: &TempDir, name: &str, text: &str) -> (PathBuf, Run) {
    let file = write_file(dir.path(), &format!("{name}.toml"), text);
    let out = dir.join(name);
    let mut c = rt_runner_command();
    c.current_dir(dir.path()).env_remove("CRANE_SIM_CONFIG");
    let r = output_of(c, &["run", path_str(&file), "--out", path_str(&out)]);
    (out, r)
}

/// `timing.csv` as rows of `(step, flags, event_ns, events)`.
fn timing_events(out: &Path) -> Vec<(u64, u64, u64, u64)> {
    let text = read(&out.join("timing.csv"));
    assert!(
        text.starts_with("# rt-runner timing.csv layout 3\n"),
        "{}",
        &text[..60]
    );
    let mut lines = text.lines().skip(1);
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (s, f, ns, n) = (col("step"), col("flags"), col("event_ns"), col("events"));
    lines
        .map(|l| {
            let v: Vec<u64> = l
                .split(',')
                .map(|x| x.parse().expect("an integer"))
                .collect();
            (v[s], v[f], v[ns], v[n])
        })
        .collect()
}

/// The rows of `truth.csv` as numbers (`step`, then the true states and parameters).
fn truth(out: &Path) -> Vec<Vec<f64>> {
    read(&out.join("truth.csv"))
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// `config/crane-nominal.toml` with this build's crane plugins, free-running without
/// privileges, plots off.
fn crane_nominal() -> String {
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let text = read(&config.join("crane-nominal.toml"));
    let lib = |name: &str| format!("'{}'", artifact(name).display());
    let mut out = String::new();
    let mut table = "";
    for line in text.lines() {
        if let Some(t) = line.strip_prefix('[') {
            table = t.trim_end_matches(']');
        }
        let key = line.split('=').next().unwrap_or("").trim();
        let line = match (table, key) {
            ("env", "CRANE_SIM_CONFIG") => format!(
                "CRANE_SIM_CONFIG = '{}'",
                config.join("crane-plant-nominal.conf").display()
            ),
            ("plugins", "model") => format!("model = {}", lib("libcrane_model.so")),
            ("plugins", "optimizer") => format!("optimizer = {}", lib("libcrane_mpc.so")),
            ("plugins", "observer") => format!("observer = {}", lib("libcrane_ekf.so")),
            ("plugins", "simulation") => format!("simulation = {}", lib("libcrane_sim.so")),
            ("cycle", "period_us") => "period_us = 0".into(),
            ("realtime", _) | ("output", _) => continue,
            _ => line.to_string(),
        };
        out.push_str(&line);
        out.push('\n');
    }
    out + UNPRIVILEGED + "pin = false\n[output]\nplots = false\n"
}

/// The check: a setpoint event at step 250 shows in `events.csv` and `timing.csv`,
/// and the tracked KPI follows the new reference.
#[test]
fn a_setpoint_event_at_step_250_is_logged_flagged_and_followed_by_the_kpi() {
    let dir = TempDir::new("events-crane");
    let event = "[[events]]\nstep = 250\noptimizer.parameters = { setpoint_cart_pos = 0.5 }\n";
    let (out, r) = run(&dir, "step", &(crane_nominal() + event));
    r.expect_code(0).expect_no_panic();

    assert_eq!(
        read(&out.join("events.csv")),
        "step,t_s,target,names,values\n250,5.0,optimizer.parameters,setpoint_cart_pos,0.5\n"
    );
    let rows = timing_events(&out);
    assert_eq!(rows.len(), 500);
    for &(step, flags, event_ns, events) in &rows {
        if step == 250 {
            assert_eq!(
                (flags & 32, events),
                (32, 1),
                "step 250: flag 32, one event"
            );
            assert!(event_ns > 0, "the setter call is timed");
        } else {
            assert_eq!((flags & 32, event_ns, events), (0, 0, 0), "step {step}");
        }
    }

    // The plant: near the first setpoint before the event (it settles within 1 cm at about
    // 5.1 s), within 1 cm of the new one at the end.
    let x = truth(&out);
    let cart = |step: usize| x[step][1];
    assert!((cart(249) - 1.0).abs() < 0.03, "before: {}", cart(249));
    assert!((cart(499) - 0.5).abs() < 0.01, "after: {}", cart(499));

    // The KPIs measure against the reference in force: 1.0, then 0.5 from step 250.
    let rep = report(&out);
    let track = &rep.member("kpi_spec").member("tracks").arr()[0];
    assert_eq!(track.member("column").str(), "x.cart_pos");
    assert_eq!(track.member("changes"), &serde_json::json!([[250, 0.5]]));
    let kpi = rep.member("kpi");
    let settling = kpi.member("track.cart_pos.settling_time_s").num();
    assert!(
        settling > 0.5 && settling < 5.0,
        "settled after the step at 5 s: {settling}"
    );
    let overshoot = kpi.member("track.cart_pos.overshoot").num();
    assert!((0.0..0.2).contains(&overshoot), "overshoot {overshoot}");
    // The IAE by hand from truth.csv: |x - r| T with r = 1 m before step 250, 0.5 m after.
    let iae: f64 = (0..500)
        .map(|k| (cart(k) - if k < 250 { 1.0 } else { 0.5 }).abs() * 0.02)
        .sum();
    let reported = kpi.member("track.cart_pos.iae").num();
    assert!(
        (reported - iae).abs() <= 1e-9 * iae,
        "IAE {reported}, by hand {iae}"
    );
}

/// The double integrator with events on its four setters; returns the run file.
fn di_file(events: &str) -> String {
    format!(
        "{}[cycle]\nperiod_us = 0\nsample_time_s = 0.01\nsteps = 400\n{UNPRIVILEGED}pin = false\n\
         [output]\nplots = false\n[optimizer]\nparameters = {{ kp = 2.0, kd = 3.0 }}\n\
         [optimizer.model]\nparameters = {{ mass = 1.0 }}\n\
         [observer.model]\nparameters = {{ mass = 1.0 }}\n{events}",
        plugins_table(&di())
    )
}

#[test]
fn events_apply_in_step_order_each_with_the_whole_vector() {
    let dir = TempDir::new("events-di");
    let events = "[[events]]\nstep = 300\noptimizer.parameters = { kd = 5.0 }\n\
                  [[events]]\nt_s = 1.0\noptimizer.parameters = { kp = 4.0 }\n\
                  observer.model = { parameters = { mass = 1.5 }, free = [\"mass\"] }\n\
                  [[events]]\nstep = 100\noptimizer.model.parameters = { \"0\" = 2.0 }\n\
                  observer.parameters = { }\n";
    let (out, r) = run(&dir, "di", &di_file(events));
    r.expect_code(0).expect_no_panic();
    // In step order; within a step in file order, and within an event in the order
    // optimizer, observer parameters, optimizer, observer model; an empty table calls the
    // setter with the vector so far. kd joins the kp set before it.
    assert_eq!(
        read(&out.join("events.csv")),
        "step,t_s,target,names,values\n\
         100,1.0,optimizer.parameters,kp,4.0\n\
         100,1.0,observer.model.parameters,mass,1.5\n\
         100,1.0,observer.parameters,,\n\
         100,1.0,optimizer.model.parameters,mass,2.0\n\
         300,3.0,optimizer.parameters,kd,5.0\n"
    );
    let flagged: Vec<(u64, u64)> = timing_events(&out)
        .into_iter()
        .filter(|r| r.1 & 32 != 0)
        .map(|r| (r.0, r.3))
        .collect();
    assert_eq!(flagged, [(100, 4), (300, 1)]);
    // The optimizer's gains act from step 100 on: the DI's feedback is u = -(kp x + kd v).
    let trace = read(&out.join("trace.csv"));
    let row = |step: usize| -> Vec<f64> {
        let l = trace.lines().nth(1 + step).expect("a row");
        l.split(',').skip(2).map(|v| v.parse().unwrap()).collect()
    };
    for (step, kp, kd) in [
        (99, 2.0, 3.0),
        (100, 4.0, 3.0),
        (299, 4.0, 3.0),
        (300, 4.0, 5.0),
    ] {
        let v = row(step);
        let (pos, vel, force) = (v[0], v[1], v[4]);
        assert!(
            (force + kp * pos + kd * vel).abs() < 1e-12,
            "step {step}: force {force} for kp {kp}, kd {kd}"
        );
    }
}

#[test]
fn a_failing_setter_stops_the_run_before_its_step() {
    let dir = TempDir::new("events-fail");
    // The DI optimizer refuses a gain that is not finite (its code 4).
    let events = "[[events]]\nstep = 250\noptimizer.parameters = { kp = nan }\n";
    let (out, r) = run(&dir, "fail", &di_file(events));
    r.expect_code(1).expect_no_panic();
    assert_eq!(
        r.last_stderr_line(),
        "rt-runner: stopped: optimizer setOptParameter returned 4 for event 0 (optimizer.parameters) before step 250"
    );
    let rep = report(&out);
    assert_eq!(rep.member("stop_reason").str(), "event");
    assert_eq!(rep.member("cycles").count(), 250);
    assert_eq!(
        rep.member("last_step").count(),
        249,
        "steps 0-249 are on disk"
    );
    assert_eq!(
        read(&out.join("events.csv")),
        "step,t_s,target,names,values\n"
    );
}

#[test]
fn an_event_applied_in_the_cycle_that_failed_is_in_events_csv() {
    // The event's setter succeeds at step 250; the plant then fails (error code, or a
    // crash) in that cycle, whose record is never logged: the event happened all the same.
    for fault in ["rc:3", "segv"] {
        let dir = TempDir::new("events-unlogged");
        let events = format!(
            "[[events]]\nstep = 100\noptimizer.parameters = {{ kd = 4.0 }}\n\
             [[events]]\nstep = 250\noptimizer.parameters = {{ kd = 5.0 }}\n\
             [env]\nEMB_FAULT = \"makeSimStep@251={fault}\"\n"
        );
        let (out, r) = run(&dir, "fail", &di_file(&events));
        assert_ne!(r.code, Some(0), "{fault}: the run fails");
        r.expect_no_panic();
        assert_eq!(
            report(&out).member("last_step").count(),
            249,
            "{fault}: steps 0-249 are on disk"
        );
        assert_eq!(
            read(&out.join("events.csv")),
            "step,t_s,target,names,values\n\
             100,1.0,optimizer.parameters,kd,4.0\n\
             250,2.5,optimizer.parameters,kd,5.0\n",
            "{fault}"
        );
    }
}

#[test]
fn setup_errors_name_the_event_line_and_key() {
    let dir = TempDir::new("events-errors");
    let no_gains = di_file("").replace("[optimizer]\nparameters = { kp = 2.0, kd = 3.0 }\n", "");
    let minimal_obs = di_file("")
        .replace(
            path_str(&di()[2]),
            path_str(&common::plugin("libminimal_obs.so")),
        )
        .replace("[observer.model]\nparameters = { mass = 1.0 }\n", "");
    for (name, text, line, want) in [
        (
            "incomplete",
            no_gains + "[[events]]\nstep = 5\noptimizer.parameters = { kp = 1.0 }\n",
            "[[events]]",
            "events[0].optimizer.parameters: the run file's optimizer.parameters does not set kp, kd: an event hands setOptParameter the whole vector, and the interfaces have no getter",
        ),
        (
            "unknown",
            di_file("[[events]]\nstep = 5\noptimizer.parameters = { kq = 1.0 }\n"),
            "optimizer.parameters = { kq",
            "events[0].optimizer.parameters.kq: no such name or index (known: kp, kd)",
        ),
        (
            "unknown-free",
            di_file("[[events]]\nstep = 5\nobserver.model = { free = [\"mas\"] }\n"),
            "observer.model = {",
            "events[0].observer.model.free.mas: no such name or index (known: mass)",
        ),
        (
            "not-exported",
            minimal_obs + "[[events]]\nstep = 5\nobserver.parameters = { }\n",
            "[[events]]",
            "events[0].observer.parameters: the observer library",
        ),
    ] {
        let (_, r) = run(&dir, name, &text);
        r.expect_code(2).expect_no_panic();
        let n = text
            .lines()
            .position(|l| l.starts_with(line))
            .expect("the line")
            + 1;
        let err = r.one_line_error();
        let file = dir.join(&format!("{name}.toml"));
        assert!(
            err.starts_with(&format!("rt-runner: {}:{n}: {want}", file.display())),
            "{name}: {err}"
        );
    }
}
