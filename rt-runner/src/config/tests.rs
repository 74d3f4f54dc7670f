//! Unit tests of run-file parsing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rt_core::cycle::{Order, Overrun};
use rt_core::events::Setter;
use rt_core::rates::{RateMode, Rates};

use super::error::ConfigError;
use super::kpi::{InputBound, Reference, Track};
use super::params::{resolve_named, NamedValue};
use super::parse::{parse, RawFile};
use super::{Overrides, RunConfig};

const MINIMAL: &str = r#"
[plugins]
model = "libm.so"
optimizer = "libo.so"
observer = "libb.so"
simulation = "libs.so"
"#;

fn p(text: &str) -> Result<RunConfig, ConfigError> {
    parse(Path::new("dir/run.toml"), text, &Overrides::default())
}

#[test]
fn minimal_file_resolves_paths_relative_to_the_file() {
    let c = p(MINIMAL).unwrap();
    assert_eq!(c.plugins.optimizer, PathBuf::from("dir/libo.so"));
    assert!(c.plugins.single_model());
    assert_eq!(c.period_ns, 1_000_000);
    assert_eq!(c.order, Order::Spec);
    assert_eq!(c.overrun, Overrun::Skip);
    assert_eq!(c.out_dir, PathBuf::from("runs/run"));
}

#[test]
fn documented_keys_parse() {
    let text = format!(
            "{MINIMAL}[cycle]\nperiod_us = 1000\nsteps = 10000\norder = \"gems\"\noverrun = \"stop-after\"\nstop_after = 3\n[realtime]\npolicy = \"fifo\"\npriority = 80\ncpu = 0\nlock_memory = true\n[output]\ndir = \"runs/demo\"\n"
        );
    let c = p(&text).unwrap();
    assert_eq!(c.steps, Some(10000));
    assert_eq!(c.order, Order::Gems);
    assert_eq!(c.overrun, Overrun::StopAfter(3));
    assert_eq!(c.priority, 80);
    assert_eq!(c.cpu, Some(0));
    assert_eq!(c.out_dir, PathBuf::from("runs/demo"));
}

fn err_of(extra: &str) -> String {
    p(&format!("{MINIMAL}{extra}")).unwrap_err().0
}

#[test]
fn unknown_key_names_key_and_line() {
    let e = err_of("[cycle]\nperiod_us = 1000\nbogus = 3\n");
    assert!(e.starts_with("dir/run.toml:9:"), "{e}");
    assert!(e.contains("bogus"), "{e}");
}

#[test]
fn wrong_type_names_key_and_line() {
    let e = err_of("[cycle]\nperiod_us = \"fast\"\n");
    assert!(e.starts_with("dir/run.toml:8:"), "{e}");
    assert!(e.contains("period_us"), "{e}");
}

#[test]
fn semantic_errors_name_key_and_line() {
    for (extra, key, line) in [
        ("[cycle]\nperiod_us = -5\n", "cycle.period_us", 8),
        ("[cycle]\nsteps = 0\n", "cycle.steps", 8),
        (
            "[realtime]\npolicy = \"fifo\"\npriority = 0\n",
            "realtime.priority",
            9,
        ),
        ("[realtime]\npriority = 100\n", "realtime.priority", 8),
        ("[realtime]\ncpu = 4096\n", "realtime.cpu", 8),
        ("[cycle]\norder = \"random\"\n", "cycle.order", 8),
    ] {
        let e = err_of(extra);
        assert!(
            e.starts_with(&format!("dir/run.toml:{line}: {key}")),
            "{extra:?} -> {e}"
        );
    }
}

#[test]
fn rates_parse_and_bad_rates_name_the_key_and_line() {
    let c = p(MINIMAL).unwrap();
    assert_eq!(c.rates, Rates::default());
    let c = p(&format!(
        "{MINIMAL}[rates]\noptimizer = 10\nobserver = 1\nmode = \"inline\"\n"
    ))
    .unwrap();
    assert_eq!(
        c.rates,
        Rates {
            optimizer: 10,
            observer: 1,
            mode: RateMode::Inline
        }
    );
    for (extra, want) in [
        (
            "[rates]\noptimizer = 0\n",
            "dir/run.toml:8: rates.optimizer: must be a whole number",
        ),
        (
            "[rates]\nobserver = -3\n",
            "dir/run.toml:8: rates.observer: must be a whole number",
        ),
        (
            "[rates]\nmode = \"fast\"\n",
            "dir/run.toml:8: rates.mode: 'fast' is not one of",
        ),
        (
            "[rates]\nspeed = 2\n",
            "dir/run.toml:8: unknown key 'speed'",
        ),
        (
            "[realtime]\npriority = 1\n[rates]\noptimizer = 10\n",
            "dir/run.toml:8: realtime.priority: 1 leaves no room for the 1 slower rate below it",
        ),
        (
            "[realtime]\npriority = 2\n[rates]\noptimizer = 10\nobserver = 2\n",
            "dir/run.toml:8: realtime.priority: 2 leaves no room for the 2 slower rates",
        ),
        (
            "[cycle]\ndetails_horizon = 3\n[rates]\noptimizer = 10\n",
            "dir/run.toml:8: cycle.details_horizon: not available with a slower optimizer",
        ),
    ] {
        let e = err_of(extra);
        assert!(e.starts_with(want), "{extra:?}: {e}");
    }
    // Room enough, or no threads: accepted.
    for ok in [
        "[realtime]\npriority = 2\n[rates]\noptimizer = 10\n",
        "[realtime]\npriority = 1\n[rates]\noptimizer = 10\nmode = \"inline\"\n",
        "[realtime]\npriority = 1\n[rates]\noptimizer = 1\n",
    ] {
        p(&format!("{MINIMAL}{ok}")).unwrap_or_else(|e| panic!("{ok:?}: {e}"));
    }
    let ov = Overrides {
        priority: Some(1),
        ..Overrides::default()
    };
    let e = parse(
        Path::new("dir/run.toml"),
        &format!("{MINIMAL}[rates]\noptimizer = 10\n"),
        &ov,
    )
    .unwrap_err()
    .0;
    assert!(
        e.starts_with("dir/run.toml: --priority: 1 leaves no room"),
        "{e}"
    );
}

#[test]
fn pin_false_leaves_the_thread_unpinned_and_plots_can_be_off() {
    let c = p(&format!(
        "{MINIMAL}[realtime]\npin = false\n[output]\nplots = false\n"
    ))
    .unwrap();
    assert_eq!((c.cpu, c.plots), (None, false));
    let c = p(MINIMAL).unwrap();
    assert!(c.cpu.is_some() && c.plots);
    let e = err_of("[realtime]\npin = false\ncpu = 0\n");
    assert!(
        e.starts_with("dir/run.toml:9: realtime.cpu: conflicts"),
        "{e}"
    );
}

#[test]
fn bad_env_names_and_values_are_run_file_errors_with_the_line() {
    for (table, want) in [
        (
            "[env]\n\"\" = \"x\"\n",
            "dir/run.toml:2: env: a variable name must not be empty",
        ),
        (
            "[env]\n\"A=B\" = \"x\"\n",
            "dir/run.toml:2: env.'A=B': a variable name must not contain '='",
        ),
        (
            "[env]\nA = \"x\\u0000y\"\n",
            "dir/run.toml:2: env.'A': the value must not contain a NUL byte",
        ),
        (
            "[env]\n\"A\\u0000\" = \"x\"\n",
            "dir/run.toml:2: env.'A\\0': a variable name must not contain",
        ),
    ] {
        let e = p(&format!("{table}{MINIMAL}")).unwrap_err().0;
        assert!(e.starts_with(want), "{table:?}: {e}");
    }
}

#[test]
fn a_truncated_file_names_no_comment_as_a_key() {
    let e = p("# A periodic real-time run\n[cycle]\nsteps = 3\n")
        .unwrap_err()
        .0;
    assert_eq!(e, "dir/run.toml: missing field `plugins`");
    let e = p(&format!("{MINIMAL}[cycle]\nst\reps = 3\n"))
        .unwrap_err()
        .0;
    assert!(!e.contains('\r'), "{e:?}");
    assert!(e.chars().all(|c| !c.is_control()), "{e:?}");
}

#[test]
fn empty_output_dir_is_refused_with_its_line() {
    let e = err_of("[output]\ndir = \"\"\n");
    assert!(
        e.starts_with("dir/run.toml:8: output.dir: must not be empty"),
        "{e}"
    );
}

#[test]
fn env_values_can_name_the_run_file_folder() {
    let c = p(&format!(
        "[env]\nPLANT = \"${{CONFIG_DIR}}/plant.conf\"\n{MINIMAL}"
    ))
    .unwrap();
    assert_eq!(
        c.env,
        vec![("PLANT".to_string(), "dir/plant.conf".to_string())]
    );
}

#[test]
fn overrides_win() {
    // The file names the last CPU, the command line CPU 0 (on a machine with one CPU
    // they are the same, and the CPU check below cannot tell them apart).
    let last = rt_core::os::configured_cpus() - 1;
    let text = format!("{MINIMAL}[realtime]\ncpu = {last}\n");
    assert_eq!(p(&text).unwrap().cpu, Some(last), "without --cpu");
    let c = parse(
        Path::new("run.toml"),
        &text,
        &Overrides {
            steps: Some(5),
            period_us: Some(250),
            out: Some("x".into()),
            cpu: Some(0),
            priority: Some(10),
            require_rt: true,
            force: false,
        },
    )
    .unwrap();
    assert_eq!(c.steps, Some(5));
    assert_eq!(c.period_ns, 250_000);
    assert_eq!(c.out_dir, PathBuf::from("x"));
    assert_eq!(c.priority, 10);
    assert_eq!(c.cpu, Some(0), "--cpu 0");
    assert!(c.require_rt);
}

#[test]
fn sample_time_defaults_to_the_run_files_period_and_never_to_the_override() {
    let with = |extra: &str, period_us: Option<u64>| {
        parse(
            Path::new("dir/run.toml"),
            &format!("{MINIMAL}{extra}"),
            &Overrides {
                period_us,
                ..Overrides::default()
            },
        )
        .unwrap()
    };
    let c = with("[cycle]\nperiod_us = 20000\n", None);
    assert_eq!(c.sample_time_s, Some(0.02));
    let c = with("[cycle]\nperiod_us = 20000\n", Some(1000));
    assert_eq!((c.period_ns, c.sample_time_s), (1_000_000, Some(0.02)));
    let c = with("[cycle]\nperiod_us = 1000\nsample_time_s = 0.05\n", Some(0));
    assert_eq!((c.period_ns, c.sample_time_s), (0, Some(0.05)));
    // Free-run without the key: unknown; the default period (1 ms) otherwise.
    assert_eq!(
        with("[cycle]\nperiod_us = 0\n", Some(500)).sample_time_s,
        None
    );
    assert_eq!(with("", None).sample_time_s, Some(0.001));
    for bad in ["0", "-0.02", "nan", "inf"] {
        let e = err_of(&format!("[cycle]\nsample_time_s = {bad}\n"));
        assert!(
            e.starts_with("dir/run.toml:8: cycle.sample_time_s: "),
            "{e}"
        );
    }
}

#[test]
fn kpi_keys_parse() {
    let c = p(&format!(
            "{MINIMAL}[[kpi.track]]\nsignal = \"pos\"\nreference = 1\nband = 0.01\n[[kpi.track]]\nsignal = \"u.force\"\nreference = \"optimizer.setpoint\"\n[kpi]\ninput_bounds = {{ force = [-1, 1.5] }}\n"
        ))
        .unwrap();
    assert_eq!(
        c.kpi.tracks,
        vec![
            Track {
                signal: "pos".into(),
                reference: Reference::Value(1.0),
                band: Some(0.01),
                line: 7,
            },
            Track {
                signal: "u.force".into(),
                reference: Reference::OptimizerParameter("setpoint".into()),
                band: None,
                line: 11,
            },
        ]
    );
    assert_eq!(
        c.kpi.input_bounds,
        vec![InputBound {
            input: "force".into(),
            lower: -1.0,
            upper: 1.5,
            line: 15,
        }]
    );
    assert!(p(MINIMAL).unwrap().kpi.tracks.is_empty());
}

#[test]
fn events_parse_at_a_step_or_a_time() {
    let c = p(&format!(
            "{MINIMAL}[cycle]\nperiod_us = 20000\n\
             [[events]]\nstep = 250\noptimizer.parameters = {{ kp = 4.0 }}\n\
             [[events]]\nt_s = 1.01\nobserver.model = {{ parameters = {{ mass = 1.5 }}, free = [\"mass\"] }}\n\
             optimizer.model.parameters = {{ mass = 1.2 }}\nobserver.parameters = {{ \"0\" = 1.0 }}\n"
        ))
        .unwrap();
    assert_eq!(c.events.len(), 2);
    let (a, b) = (&c.events[0], &c.events[1]);
    assert_eq!((a.index, a.line, a.step), (0, 9, 250));
    assert_eq!(a.changes.len(), 1);
    assert_eq!(a.changes[0].setter, Setter::OptimizerParameters);
    assert_eq!(
        (
            a.changes[0].values[0].key.as_str(),
            a.changes[0].values[0].value
        ),
        ("kp", 4.0)
    );
    // 1.01 s at 20 ms is step 50.5, rounded to 51 (away from zero).
    assert_eq!((b.index, b.line, b.step), (1, 12, 51));
    let setters: Vec<Setter> = b.changes.iter().map(|c| c.setter).collect();
    assert_eq!(
        setters,
        [
            Setter::ObserverParameters,
            Setter::OptimizerModel,
            Setter::ObserverModel
        ]
    );
    assert_eq!(b.changes[1].free, None, "no free: the flags so far");
    let free = b.changes[2].free.as_ref().expect("free given");
    assert_eq!((free[0].key.as_str(), free[0].line), ("mass", 14));
    assert!(p(MINIMAL).unwrap().events.is_empty());
}

#[test]
fn event_errors_name_key_and_line() {
    let opt = "optimizer.parameters = { kp = 1.0 }";
    for (extra, want) in [
        (
            format!("[[events]]\n{opt}\n"),
            "dir/run.toml:7: events[0]: give step or t_s",
        ),
        (
            format!("[[events]]\nstep = 1\nt_s = 0.5\n{opt}\n"),
            "dir/run.toml:8: events[0]: give step or t_s, not both",
        ),
        (
            format!("[[events]]\nstep = -1\n{opt}\n"),
            "dir/run.toml:8: events[0].step: must not be negative, got -1",
        ),
        (
            format!("[[events]]\nt_s = -0.5\n{opt}\n"),
            "dir/run.toml:8: events[0].t_s: must be a finite time >= 0",
        ),
        (
            format!("[cycle]\nperiod_us = 0\n[[events]]\nt_s = 0.5\n{opt}\n"),
            "dir/run.toml:10: events[0].t_s: needs [cycle] sample_time_s",
        ),
        (
            "[[events]]\nstep = 3\n[[events]]\nstep = 4\n".to_string(),
            "dir/run.toml:7: events[0]: sets nothing",
        ),
        (
            "[[events]]\nstep = 3\noptimizer.model.lower = { mass = 1.0 }\n".to_string(),
            "dir/run.toml:9: unknown key 'optimizer.model.lower'",
        ),
        (
            "[[events]]\nstep = 3\nsetpoint = 1.0\n".to_string(),
            "dir/run.toml:9: unknown key 'setpoint'",
        ),
    ] {
        let e = err_of(&extra);
        assert!(e.starts_with(want), "{extra:?} -> {e}");
        assert!(!e.contains('\n'), "{e}");
    }
}

#[test]
fn kpi_errors_name_key_and_line() {
    for (extra, key, line) in [
            (
                "[[kpi.track]]\nsignal = \"pos\"\nreference = \"setpoint\"\n",
                "kpi.track[0].reference",
                9,
            ),
            (
                "[[kpi.track]]\nsignal = \"pos\"\nreference = 1.0\nband = -1\n",
                "kpi.track[0].band",
                10,
            ),
            (
                "[[kpi.track]]\nsignal = \"pos\"\nreference = 0\n[[kpi.track]]\nsignal = \"x\"\nreference = nan\n",
                "kpi.track[1].reference",
                12,
            ),
            (
                "[kpi]\ninput_bounds = { force = [1.0, -1.0] }\n",
                "kpi.input_bounds.force",
                8,
            ),
            (
                "[kpi]\ninput_bounds = { force = [1.0] }\n",
                "kpi.input_bounds.force",
                8,
            ),
        ] {
            let e = err_of(extra);
            assert!(
                e.starts_with(&format!("dir/run.toml:{line}: {key}: ")),
                "{extra:?} -> {e}"
            );
        }
    let e = err_of("[[kpi.track]]\nsignal = \"pos\"\nreference = 1\nlimit = 2\n");
    assert!(e.starts_with("dir/run.toml:10: unknown key 'limit'"), "{e}");
    let e = err_of("[[kpi.track]]\nreference = 1\n");
    assert!(e.contains("signal"), "{e}");
}

#[test]
fn names_resolve_by_name_index_and_default_name() {
    let names = vec!["kp".to_string(), "kd".to_string(), "ki".to_string()];
    let v = |k: &str, x: f64| NamedValue {
        key: k.into(),
        value: x,
        line: 1,
    };
    let r = resolve_named(
        Path::new("f"),
        "optimizer.parameters",
        &[v("kd", 1.0), v("2", 2.0), v("opt_p_0", 3.0)],
        &names,
        "opt_p",
    )
    .unwrap();
    assert_eq!(r, vec![Some(3.0), Some(1.0), Some(2.0)]);
    let e = resolve_named(
        Path::new("f"),
        "optimizer.parameters",
        &[v("zz", 1.0)],
        &names,
        "opt_p",
    )
    .unwrap_err();
    assert!(e.0.contains("optimizer.parameters.zz"), "{}", e.0);
}

proptest::proptest! {
    /// Any period, steps and priority are either accepted as given or refused with a
    /// message naming the key and its line; the parser never panics.
    #[test]
    fn numbers_are_validated(period in -5_000i64..5_000_000, steps in -5i64..100_000, prio in -5i64..120) {
        let text = format!("{MINIMAL}[cycle]\nperiod_us = {period}\nsteps = {steps}\n[realtime]\npriority = {prio}\n");
        match p(&text) {
            Ok(c) => {
                proptest::prop_assert!(period >= 0 && steps >= 1 && (1..=99).contains(&prio));
                proptest::prop_assert_eq!(c.period_ns, period as u64 * 1000);
                proptest::prop_assert_eq!(c.steps, Some(steps as u64));
                proptest::prop_assert_eq!(c.priority as i64, prio);
            }
            Err(e) => {
                let expected = if period < 0 {
                    "dir/run.toml:8: cycle.period_us"
                } else if steps < 1 {
                    "dir/run.toml:9: cycle.steps"
                } else {
                    "dir/run.toml:11: realtime.priority"
                };
                let ok = e.0.starts_with(expected);
                proptest::prop_assert!(ok, "{}", e.0);
            }
        }
    }

    /// Arbitrary text never panics the parser and errors are one line.
    #[test]
    fn arbitrary_text_gives_one_line_errors(s in "\\PC{0,200}") {
        if let Err(e) = p(&s) {
            proptest::prop_assert!(!e.0.contains('\n'), "{}", e.0);
        }
    }
}

/// The sources of the sections' parsers.
const PARSER_SOURCES: [&str; 14] = [
    include_str!("parse.rs"),
    include_str!("plugins.rs"),
    include_str!("cycle.rs"),
    include_str!("realtime.rs"),
    include_str!("rates.rs"),
    include_str!("output.rs"),
    include_str!("params.rs"),
    include_str!("scenario.rs"),
    include_str!("safety.rs"),
    include_str!("kpi.rs"),
    include_str!("events.rs"),
    include_str!("io.rs"),
    include_str!("../run/tune.rs"),
    include_str!("record.rs"),
];

/// The field names of `struct NAME` in the parser's sources: the parser's keys.
fn parser_keys(name: &str) -> Vec<String> {
    let src = PARSER_SOURCES
        .iter()
        .find(|s| s.contains(&format!("struct {name} {{")))
        .unwrap_or_else(|| panic!("no struct {name}"));
    let start = src
        .find(&format!("struct {name} {{"))
        .unwrap_or_else(|| panic!("no struct {name}"));
    let body = &src[start..];
    let body = &body[..body.find("\n}").expect("the struct's end")];
    body.lines()
        .skip(1)
        .map(str::trim)
        .filter(|l| !l.starts_with('#') && !l.starts_with("//"))
        .map(|l| l.strip_prefix("pub(super) ").unwrap_or(l))
        .filter_map(|l| l.split_once(':').map(|(k, _)| k.trim().to_string()))
        .collect()
}

/// The tables of a run file (`[name]`, also commented out as `# [name]`) and the keys
/// each one shows (`key = ...`, also as `# key = ...`), each with whether a comment
/// explains it (on its line or the line above).
fn example_keys(text: &str) -> BTreeMap<String, Vec<(String, bool)>> {
    let mut tables: BTreeMap<String, Vec<(String, bool)>> = BTreeMap::new();
    let mut table = String::new();
    let mut previous = "";
    for line in text.lines() {
        let bare = line.trim_start_matches(['#', ' ']);
        // `[name]` or, for an array of tables, `[[name]]`.
        if let Some(name) = bare
            .strip_prefix('[')
            .and_then(|r| r.trim_start_matches('[').split_once(']'))
        {
            table = name.0.to_string();
            tables.entry(table.clone()).or_default();
        } else if let Some((key, _)) = bare.split_once('=') {
            let key = key.trim();
            if !key.is_empty() && key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
                let explained = bare.contains('#') || previous.contains('#');
                tables
                    .entry(table.clone())
                    .or_default()
                    .push((key.to_string(), explained));
            }
        }
        previous = line;
    }
    tables
}

#[test]
fn the_double_integrator_example_shows_every_key_with_a_comment() {
    let text = include_str!("../../../config/double-integrator.toml");
    let shown = example_keys(text);
    let tables = [
        ("plugins", "RawPlugins"),
        ("cycle", "RawCycle"),
        ("realtime", "RawRealtime"),
        ("rates", "RawRates"),
        ("output", "RawOutput"),
        ("optimizer", "RawEstimator"),
        ("observer", "RawEstimator"),
        ("optimizer.model", "RawModelParams"),
        ("observer.model", "RawModelParams"),
        ("scenario", "RawScenario"),
        ("safety", "RawSafety"),
        ("kpi", "RawKpi"),
        ("kpi.track", "RawTrack"),
        ("events", "RawEvent"),
        ("io", "RawIo"),
        ("tune", "RawTune"),
        ("record", "RawRecord"),
    ];
    // Every top-level table of the parser is here (env holds free keys).
    let mut top: Vec<String> = tables
        .iter()
        .filter(|(t, _)| !t.contains('.'))
        .map(|(t, _)| t.to_string())
        .collect();
    top.push("env".into());
    top.sort();
    let mut parsed = parser_keys("RawFile");
    parsed.sort();
    assert_eq!(parsed, top, "the tables of RawFile");
    assert!(shown.contains_key("env"), "no [env] table");
    for (table, raw) in tables {
        let keys = shown
            .get(table)
            .unwrap_or_else(|| panic!("no [{table}] table in the example"));
        for key in parser_keys(raw) {
            if tables.iter().any(|(t, _)| *t == format!("{table}.{key}")) {
                continue; // a table of its own ([optimizer.model], [[kpi.track]])
            }
            match keys.iter().find(|(k, _)| *k == key) {
                None => panic!("[{table}] {key} is not in config/double-integrator.toml"),
                Some((_, explained)) => {
                    assert!(explained, "[{table}] {key} has no comment")
                }
            }
        }
    }
    // And the parser takes the file as it stands (keys and types; the CPU it names is
    // this machine's business).
    toml::from_str::<RawFile>(text).expect("config/double-integrator.toml parses");
}

#[test]
fn the_last_step_bounds_events_and_rates_by_what_sets_the_run_length() {
    let event = |at: &str| format!("[[events]]\n{at}\noptimizer.parameters = {{ kp = 1.0 }}\n");
    // The last step and the divisor one below the run are fine: a result due at the last
    // step is applied there.
    for ok in [
        format!("[cycle]\nsteps = 20\n{}", event("step = 19")),
        format!("[cycle]\nsteps = 20\n{}", event("t_s = 0.019")),
        "[cycle]\nsteps = 20\n[rates]\noptimizer = 19\n".to_string(),
        // 1000 steps by default.
        event("step = 999"),
        // A free-run with a duration only has no length known before it runs.
        format!(
            "[cycle]\nperiod_us = 0\nduration_s = 1.0\n{}",
            event("step = 5000")
        ),
        // The rate at the base period is no slower rate, whatever the length.
        "[cycle]\nsteps = 1\n[rates]\nobserver = 1\n".to_string(),
    ] {
        let text = format!("{MINIMAL}{ok}");
        assert!(p(&text).is_ok(), "{text}: {:?}", p(&text));
    }
    for (extra, want) in [
        (
            event("step = 1000"),
            "events[0].step: step 1000 is after the end of the run (1000 steps by default, 0 to 999)",
        ),
        (
            format!("[cycle]\nsteps = 20\n{}", event("t_s = 0.0196")),
            "events[0].t_s: t_s = 0.0196 falls after the end of the run (20 steps of 0.001 s from cycle.steps, 0 to 19)",
        ),
        (
            // 50 ms at 10 ms: releases at 0, 10, 20, 30 and 40 ms.
            format!("[cycle]\nperiod_us = 10000\nduration_s = 0.05\n{}", event("step = 5")),
            "events[0].step: step 5 is after the end of the run (5 steps from cycle.duration_s, 0 to 4)",
        ),
        (
            // The shorter of the two ends the run.
            "[cycle]\nsteps = 100\nduration_s = 0.01\n[rates]\noptimizer = 10\n".to_string(),
            "rates.optimizer: 10 base periods is not less than the run (10 steps from cycle.duration_s)",
        ),
        (
            "[cycle]\nsteps = 20\n[rates]\nobserver = 20\n".to_string(),
            "rates.observer: 20 base periods is not less than the run (20 steps from cycle.steps): the observer would run at step 0 only, and its result, due at step 20, would never be applied",
        ),
    ] {
        let e = err_of(&extra);
        let at = e.splitn(3, ':').nth(2).unwrap_or("").trim_start();
        assert!(at.starts_with(want), "{extra:?}: {e}");
    }
    // --steps replaces the file's steps, also as the length events and rates are held to.
    let text = format!("{MINIMAL}[cycle]\nsteps = 10\n{}", event("step = 15"));
    let ov = |steps| Overrides {
        steps: Some(steps),
        ..Overrides::default()
    };
    assert!(parse(Path::new("dir/run.toml"), &text, &ov(16)).is_ok());
    let e = parse(Path::new("dir/run.toml"), &text, &ov(15))
        .unwrap_err()
        .0;
    assert!(e.contains("(15 steps from --steps, 0 to 14)"), "{e}");
}
