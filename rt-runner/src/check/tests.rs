//! Unit tests of the connection test's parts.

use std::path::PathBuf;

use rt_core::guard::Arg;
use rt_core::plugin::{ModelApi, ObserverApi, OptimizerApi, Role, SimulationApi};

use crate::cli::exit::ExitCode;

use super::estimator::{OBSERVER_ORDER, OPTIMIZER_ORDER};
use super::model::MODEL_ORDER;
use super::plan::{check_main, CheckArgs};
use super::render::{function_line, rule_line, Render};
use super::simulation::SIMULATION_ORDER;
use super::verdict::{fmt_values, In, Out};
use super::worker::{signal_name, Ending};
use super::DEFAULT_TIMEOUT_MS;
use clap::Parser;

#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    check: CheckArgs,
}

fn parse(args: &[&str]) -> Result<CheckArgs, clap::Error> {
    Cli::try_parse_from(std::iter::once("check").chain(args.iter().copied())).map(|c| c.check)
}

#[test]
fn orders_are_permutations_of_the_interfaces() {
    for (order, symbols) in [
        (&MODEL_ORDER[..], ModelApi::SYMBOLS),
        (&OPTIMIZER_ORDER[..], OptimizerApi::SYMBOLS),
        (&OBSERVER_ORDER[..], ObserverApi::SYMBOLS),
        (&SIMULATION_ORDER[..], SimulationApi::SYMBOLS),
    ] {
        let mut a: Vec<_> = order.to_vec();
        let mut b: Vec<_> = symbols.to_vec();
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }
    assert_eq!(OPTIMIZER_ORDER[0], "createOptimizer");
    assert_eq!(OBSERVER_ORDER[11], "makeObsStep");
    assert_eq!(OBSERVER_ORDER[20], "freeObserver");
}

#[test]
fn lines_have_gems_shape() {
    assert_eq!(
        function_line(1, 15, "createModel", "passed"),
        "** (01/15) - createModel():                      passed **"
    );
    let long = function_line(10, 21, "setOptModelParameterUncertainty", "missing");
    assert!(
        long.contains("setOptModelParameterUncertainty():  missing **"),
        "{long}"
    );
    assert_eq!(
        rule_line("clone rule, cloneOptContext():", "passed").find("passed"),
        function_line(1, 15, "createModel", "passed").find("passed")
    );
}

#[test]
fn only_absent_lines_say_missing() {
    let mut buf = Vec::new();
    {
        let mut r = Render::new(&mut buf, Role::Observer, "./x.so");
        for l in [
            "@@check item\t1\tcreateObserver",
            "@@check call\tcreateObserver",
            "@@check done\tpass\t",
            "@@check item\t12\tmakeObsStep",
            "@@check done\tabsent\t",
            "@@check item\t14\tcloneObsContext",
            "@@check done\tabsent\t",
            "@@check item\t0\tclone rule, cloneObsContext():",
            "@@check done\tskip\tcloneObsContext is absent",
            "@@check end",
        ] {
            r.line(l).unwrap();
        }
        r.finish(Ending::Exited0).unwrap();
        assert_eq!(r.required_bad, vec!["makeObsStep absent".to_string()]);
        assert!(r.failure().is_some());
    }
    let text = String::from_utf8(buf).unwrap();
    let missing: Vec<&str> = text.lines().filter(|l| l.contains("missing")).collect();
    assert_eq!(missing.len(), 2, "{text}");
    assert!(missing[0].contains("makeObsStep():") && missing[0].contains("(required)"));
    assert!(
        text.contains("observer ./x.so: 1 passed, 0 failed, 2 absent"),
        "{text}"
    );
}

#[test]
fn a_crash_names_the_function_and_the_rest_is_not_run() {
    let mut buf = Vec::new();
    {
        let mut r = Render::new(&mut buf, Role::Simulation, "./s.so");
        for l in ["@@check item\t5\tmakeSimStep", "@@check call\tmakeSimStep"] {
            r.line(l).unwrap();
        }
        r.finish(Ending::Signal(11)).unwrap();
    }
    let text = String::from_utf8(buf).unwrap();
    assert!(
        text.contains("makeSimStep():                      crashed (SIGSEGV) in makeSimStep **"),
        "{text}"
    );
    assert!(text.contains("(08/08) - freeSimApp():"), "{text}");
    assert!(
        text.contains("3 not run; crashed (SIGSEGV) in makeSimStep"),
        "{text}"
    );
}

#[test]
fn check_args() {
    let a = parse(&["--model", "m.so", "--simulation", "s.so"]).unwrap();
    assert_eq!(a.model, Some(PathBuf::from("m.so")));
    assert_eq!(a.timeout_ms, DEFAULT_TIMEOUT_MS);
    assert!(parse(&["--model", "m.so", "--optimizer-model", "o.so"]).is_err());
    assert!(parse(&["--simulation", "s.so", "--nu", "1"]).is_err());
    assert!(parse(&["--simulation", "s.so", "--timeout-ms", "0"]).is_err());
    let a = parse(&["--simulation", "s.so", "--nu", "1", "--ny", "2"]).unwrap();
    assert_eq!(a.nu.zip(a.ny), Some((1, 2)));
    let e = check_main(&CheckArgs::default()).unwrap_err();
    assert_eq!(e.code, ExitCode::Usage);
}

#[test]
fn guard_zone_and_values() {
    // Writes past the end are rt_core::guard's tests; here the values and const inputs.
    let mut o = Out::new(2);
    o.all()[1] = 3.0;
    assert_eq!(o.problem(Arg::new("x", "nx")), None);
    let mut o = Out::new(1);
    o.all()[0] = f64::NAN;
    assert_eq!(o.problem(Arg::new("u", "nu")).unwrap(), "u[0] = NaN");
    let mut i = In::new(&[1.0, 2.0]);
    assert_eq!(i.problem(Arg::new("ycur", "ny")), None);
    i.v[1] = 0.5;
    assert_eq!(
        i.problem(Arg::new("ycur", "ny")).unwrap(),
        "wrote to its const input ycur (ny = 2), element 1"
    );
    assert_eq!(fmt_values(&[1.0, -0.5]), "[1.0, -0.5]");
    assert_eq!(signal_name(11), "SIGSEGV");
}
