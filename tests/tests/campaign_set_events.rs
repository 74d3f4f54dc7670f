//! A scenario whose event names a parameter that only some sets have: `sets = [...]` in a
//! `[[scenario.events]]` gives each kind of set its own event (the double integrator's PD
//! optimizer, whose gain is `kp`, against the generic NMPC, whose position reference is
//! `xref.pos`), and an event that names a parameter a set's plugin does not have stops the
//! campaign before its first run, in one line naming the set, the scenario, the parameter
//! and the campaign file's line.

mod common;

use std::path::Path;

use common::*;

/// The base (the double integrator's own plugins) and a campaign of a PD set and a generic
/// set in two scenarios; `step_events` are the `[[scenario.events]]` of the second.
fn write(dir: &Path, step_events: &str) -> String {
    write_file(
        dir,
        "base.toml",
        &format!(
            "{}[cycle]\nperiod_us = 10000\nsample_time_s = 0.01\nsteps = 120\n",
            plugins_table(&di())
        ),
    );
    let text = format!(
        "[campaign]\nname = \"kinds\"\nbase = \"base.toml\"\nseeds = [1]\nmode = \"free-run\"\njobs = 2\n\
         [[set]]\nname = \"pd\"\noptimizer = {{ parameters = {{ kp = 2.0, kd = 3.0 }} }}\n\
         [[set]]\nname = \"nmpc\"\nplugins = {{ optimizer = {}, observer = {} }}\n\
         optimizer = {{ parameters = {{ horizon = 20, sample_time_s = 0.01, substeps = 1 }} }}\n\
         observer = {{ parameters = {{ sample_time_s = 0.01 }} }}\n\
         [[scenario]]\nname = \"nominal\"\n\
         [[scenario]]\nname = \"step\"\n{step_events}",
        toml_str(&artifact("libembocon_nmpc.so")),
        toml_str(&artifact("libembocon_ekf.so")),
    );
    write_file(dir, "campaign.toml", &text);
    text
}

const PER_SET: &str = "[[scenario.events]]\nstep = 50\nsets = [\"pd\"]\noptimizer.parameters = { kp = 6.0 }\n\
                       [[scenario.events]]\nstep = 50\nsets = [\"nmpc\"]\noptimizer.parameters = { \"xref.pos\" = 0.5 }\n";

#[test]
fn each_kind_of_set_gets_its_own_event() {
    let t = TempDir::new("campaign-set-events");
    write(t.path(), PER_SET);
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(0).expect_no_panic();
    assert!(
        run.stdout.contains("4 runs: 4 completed now"),
        "{}",
        run.show()
    );
    let events = |id: &str| read(&out.join("runs").join(id).join("events.csv"));
    let pd = events("pd__step__seed1");
    let nmpc = events("nmpc__step__seed1");
    assert!(pd.contains("kp") && !pd.contains("xref.pos"), "pd: {pd}");
    assert!(
        nmpc.contains("xref.pos") && !nmpc.contains("kp"),
        "nmpc: {nmpc}"
    );
    // The expanded run files are ordinary run files: no `sets` key, one event each.
    for id in ["pd__step__seed1", "nmpc__step__seed1"] {
        let plan = read(&out.join("plan").join(format!("{id}.toml")));
        assert_eq!(plan.matches("[[events]]").count(), 1, "{id}: {plan}");
        assert!(!plan.contains("sets ="), "{id}: {plan}");
    }
    // The nominal scenario has no event: no events.csv, or one without rows.
    let nominal = std::fs::read_to_string(out.join("runs/nmpc__nominal__seed1/events.csv"));
    assert!(nominal.map_or(true, |t| t.lines().count() <= 1));
}

#[test]
fn an_event_naming_a_parameter_a_set_lacks_stops_the_campaign_before_the_first_run() {
    let t = TempDir::new("campaign-set-events-bad");
    // the PD gain for every set: the NMPC has no `kp`
    let text = write(
        t.path(),
        "[[scenario.events]]\nstep = 50\noptimizer.parameters = { kp = 6.0 }\n",
    );
    let out = t.join("out");
    let run = campaign(t.path(), &out, &[]);
    run.expect_code(2);
    let line = run.one_line_error();
    let file = t.join("campaign.toml");
    let want = format!(
        "{}:{}: set nmpc, scenario step: events[0].optimizer.parameters.kp: no such name",
        file.display(),
        line_of(&text, "optimizer.parameters = { kp = 6.0 }")
    );
    assert!(line.contains(&want), "{line}\n(want {want})");
    assert!(!line.contains("/plan/"), "{line}");
    // Nothing ran.
    assert!(!out.join("runs").exists(), "{}", run.show());
}

#[test]
fn sets_must_name_sets_of_the_campaign() {
    let t = TempDir::new("campaign-set-events-names");
    let text = write(
        t.path(),
        &PER_SET.replace("sets = [\"nmpc\"]", "sets = [\"nmcp\"]"),
    );
    let run = campaign(t.path(), &t.join("out"), &[]);
    run.expect_code(2);
    let want = format!(
        "{}:{}: scenario step: events[1].sets: 'nmcp' is not a [[set]] of this campaign (its sets: pd, nmpc)",
        t.join("campaign.toml").display(),
        line_of(&text, "sets = [\"nmcp\"]")
    );
    assert_eq!(
        run.one_line_error(),
        format!("rt-runner: {want}"),
        "{}",
        run.show()
    );
}
