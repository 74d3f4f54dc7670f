//! GEMS 0.32's command line: `-h`, `-?`, `-r`, `-t`.
//!
//! `-r` reproduces GEMS's run: its setup (no initial simulation step,
//! `getInitialState(u0, zeros)`), its order (opt → sim → obs), free-running with no period,
//! and its two log files in the current directory. The logger waits instead of dropping, so
//! nothing is lost.

use std::path::{Path, PathBuf};

use rt_core::cycle::{Backpressure, LoopConfig, NanPolicy, Order, Overrun, Status};
use rt_core::supervisor::{InitialMeasurement, Libraries, PluginPaths, Supervisor};

use crate::logs::logger::{LogFile, Logger, Outputs, Stats};
use crate::logs::trace::{self, ParamLine, TraceHeader};
use crate::report;
use crate::run::engine::{self, RtSettings};
use crate::shell::exit::{Exit, ExitCode};

/// GEMS's usage text, with our additions.
pub const USAGE: &str = "\
usage (GEMS 0.32 compatible):
  rt-runner -h | -?                                  this help
  rt-runner -r MODEL OPT OBS SIM STEPS               run, one model for optimizer and observer
  rt-runner -r OPTMODEL OBSMODEL OPT OBS SIM STEPS   run, a model each
  rt-runner -t MODEL OPT OBS SIM [NU NY]             connection test of all libraries
  rt-runner -t OPTMODEL OBSMODEL OPT OBS SIM [NU NY]
  rt-runner -t 0 MODEL                               connection test of a model
  rt-runner -t 1 OPT                                 ... of an optimizer
  rt-runner -t 2 OBS                                 ... of an observer
  rt-runner -t 3 SIM [NU NY]                         ... of a simulation (NU inputs, NY outputs)
  -r free-runs like GEMS and writes GEMSTrace.log and MEAS.log into the current directory.
real-time executive:
  rt-runner run CONFIG.toml [options]                periodic SCHED_FIFO run from a run file
  rt-runner check ...                                connection test (see rt-runner check --help)
  rt-runner --help                                   all subcommands
";

/// A parsed GEMS command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GemsCommand {
    /// `-h` or `-?`.
    Help,
    /// `-r`.
    Run {
        /// The libraries.
        paths: PluginPaths,
        /// The steps.
        steps: u64,
    },
    /// `-t` with all libraries.
    TestAll {
        /// The libraries.
        paths: PluginPaths,
        /// `NU NY`, when given.
        sizes: Option<(usize, usize)>,
    },
    /// `-t 0|1|2|3 LIB`.
    TestOne {
        /// 0 model, 1 optimizer, 2 observer, 3 simulation.
        which: u8,
        /// The library.
        path: PathBuf,
        /// `NU NY`, when given (simulation only).
        sizes: Option<(usize, usize)>,
    },
}

fn usage_error(msg: &str) -> Exit {
    Exit::new(ExitCode::Usage, format!("{msg}\n{USAGE}"))
}

/// Parses a count argument in `min..=max`; anything else (`-1`, `0` below `min`, `x`, too
/// large) is a usage error whose first line has one wording, quoting only printable text.
fn parse_count(s: &str, what: &str, min: u64, max: u64) -> Result<u64, Exit> {
    match s.parse::<u64>() {
        Ok(n) if (min..=max).contains(&n) => Ok(n),
        _ => Err(usage_error(&format!(
            "{what} must be a whole number from {min} to {max}, got {}",
            crate::config::quoted(s)
        ))),
    }
}

/// Parses GEMS's forms; `args` excludes the program name.
pub fn parse(args: &[String]) -> Result<GemsCommand, Exit> {
    let p = |s: &String| PathBuf::from(s);
    // MODEL OPT OBS SIM, or OPT_MODEL OBS_MODEL OPT OBS SIM, at the front of `a`.
    let one_model = |a: &[String]| PluginPaths::single(&p(&a[0]), &p(&a[1]), &p(&a[2]), &p(&a[3]));
    let two_models = |a: &[String]| PluginPaths {
        optimizer_model: p(&a[0]),
        observer_model: p(&a[1]),
        optimizer: p(&a[2]),
        observer: p(&a[3]),
        simulation: p(&a[4]),
    };
    match args.first().map(String::as_str) {
        Some("-h") | Some("-?") if args.len() == 1 => Ok(GemsCommand::Help),
        Some("-r") => {
            let a = &args[1..];
            let steps = |s: &String| parse_count(s, "STEPS", 1, u64::MAX);
            match a.len() {
                5 => Ok(GemsCommand::Run {
                    paths: one_model(a),
                    steps: steps(&a[4])?,
                }),
                6 => Ok(GemsCommand::Run {
                    paths: two_models(a),
                    steps: steps(&a[5])?,
                }),
                n => Err(usage_error(&format!(
                    "-r takes 4 or 5 libraries and STEPS (5 or 6 arguments), got {n}"
                ))),
            }
        }
        Some("-t") => {
            let a = &args[1..];
            let sizes = |nu: &String, ny: &String| -> Result<Option<(usize, usize)>, Exit> {
                let max = rt_core::supervisor::MAX_COUNT as u64;
                Ok(Some((
                    parse_count(nu, "NU", 0, max)? as usize,
                    parse_count(ny, "NY", 0, max)? as usize,
                )))
            };
            let single = a.first().and_then(|s| match s.as_str() {
                "0" | "1" | "2" | "3" => s.parse::<u8>().ok(),
                _ => None,
            });
            if let Some(which) = single {
                return match (which, a.len()) {
                    (_, 2) => Ok(GemsCommand::TestOne {
                        which,
                        path: p(&a[1]),
                        sizes: None,
                    }),
                    (3, 4) => Ok(GemsCommand::TestOne {
                        which,
                        path: p(&a[1]),
                        sizes: sizes(&a[2], &a[3])?,
                    }),
                    (3, n) => Err(usage_error(&format!(
                        "-t 3 takes SIM [NU NY] (1 or 3 arguments), got {}",
                        n - 1
                    ))),
                    (_, n) => Err(usage_error(&format!(
                        "-t {which} takes one library, got {} arguments",
                        n - 1
                    ))),
                };
            }
            match a.len() {
                4 => Ok(GemsCommand::TestAll {
                    paths: one_model(a),
                    sizes: None,
                }),
                6 => Ok(GemsCommand::TestAll {
                    paths: one_model(a),
                    sizes: sizes(&a[4], &a[5])?,
                }),
                5 | 7 => Ok(GemsCommand::TestAll {
                    paths: two_models(a),
                    sizes: if a.len() == 7 {
                        sizes(&a[5], &a[6])?
                    } else {
                        None
                    },
                }),
                n => Err(usage_error(&format!(
                    "-t takes 4 or 5 libraries [NU NY], or 0|1|2|3 and one library; got {n} arguments"
                ))),
            }
        }
        Some(other) => Err(usage_error(&format!("unknown option '{other}'"))),
        None => Err(usage_error("no arguments")),
    }
}

/// Loads and sets up a supervisor, mapping errors to exit codes: load and count errors are
/// 2, a failing setup function is 1.
pub fn setup(paths: &PluginPaths) -> Result<Supervisor, Exit> {
    let libs = Libraries::load(paths).map_err(|e| Exit::new(ExitCode::Config, e.to_string()))?;
    Supervisor::new(libs).map_err(Exit::from)
}

/// `-r`: GEMS's free-running run, writing `GEMSTrace.log` and `MEAS.log` into `dir`.
pub fn run(paths: &PluginPaths, steps: u64, argv: &[String], dir: &Path) -> Result<String, Exit> {
    crate::run::install_flight_recorder();
    let mut sup = setup(paths)?;
    sup.initialize(InitialMeasurement::Zeros)
        .map_err(Exit::from)?;

    let file = |name: &str| {
        let path = dir.join(name);
        LogFile::create(&path).map_err(|e| {
            Exit::new(
                ExitCode::Config,
                format!("cannot create {}: {e}", path.display()),
            )
        })
    };
    let mut trace_file = file("GEMSTrace.log")?;
    let mut meas_file = file("MEAS.log")?;
    let date = trace::gems_date_today();
    let params = |names: &[String]| -> Vec<ParamLine> {
        names
            .iter()
            .map(|n| ParamLine {
                name: n.clone(),
                value: None,
            })
            .collect()
    };
    let opt_params = params(&sup.names.optimizer_parameters);
    let obs_params = params(&sup.names.observer_parameters);
    trace::write_trace_header(
        trace_file.buf(),
        &TraceHeader {
            date: &date,
            names: &sup.names,
            steps,
            optimizer_parameters: &opt_params,
            observer_parameters: &obs_params,
        },
    )
    .expect("writing to memory");
    trace_file.commit(0);
    meas_file
        .buf()
        .extend_from_slice(trace::version_line(&date).as_bytes());
    meas_file.commit(0);

    let cfg = LoopConfig {
        order: Order::Gems,
        period_ns: 0,
        steps: Some(steps),
        duration_ns: None,
        overrun: Overrun::CatchUp,
        nan: NanPolicy::Stop,
        backpressure: Backpressure::Wait,
        cpu_time: false,
        details_horizon: 0,
        start_delay_ns: 0,
        // GEMS's -r writes only the trace and MEAS.log: no true values to fetch.
        true_values: false,
    };
    let mut logger = Logger {
        outputs: Outputs {
            trace: Some(trace_file),
            meas: Some(meas_file),
            ..Outputs::default()
        },
        stats: Stats::free_run(),
        order: Order::Gems.calls(),
        layout: rt_core::ring::SlotLayout::default(),
        last_step: None,
        figures: None,
    };
    logger.layout = rt_core::ring::SlotLayout {
        nx: sup.counts.states,
        ny: sup.counts.outputs,
        nu: sup.counts.inputs,
        np: sup.counts.parameters,
        details_horizon: 0,
    };
    let status = Status::default();
    let on_abnormal = |logger: &mut Logger, kind: engine::Abnormal, in_flight, _: &[_]| {
        if let Some(f) = logger.outputs.trace.as_mut() {
            trace::write_trace_trailer(f.buf(), argv).expect("writing to memory");
            f.commit(0);
        }
        logger.outputs.finish();
        if !kind.prints_own_line() {
            crate::shell::console::err_line(&format!(
                "rt-runner: {}",
                crate::run::abnormal_words(kind, in_flight, 0).1
            ));
        }
    };
    let emergency = engine::Emergency {
        watchdog_ns: None,
        on_abnormal: &on_abnormal,
    };
    let outcome = engine::execute(
        &mut sup,
        &cfg,
        &RtSettings::none(),
        &mut logger,
        &status,
        crate::logs::logger::LiveTo::Off,
        &emergency,
        Default::default(),
    )
    .map_err(|e| Exit::new(ExitCode::Config, e.to_string()))?;
    // GEMS had no safe stop; the executive applies the controls the plant last accepted.
    let safe_input = crate::run::safe_stop(&mut sup, None, &outcome);
    if let Some(f) = logger.outputs.trace.as_mut() {
        trace::write_trace_trailer(f.buf(), argv).expect("writing to memory");
        f.commit(0);
    }
    logger.outputs.finish();

    let mut rep = report::build(&outcome.summary, &logger.stats, &outcome.rt);
    report::name_signal_stop(&mut rep, outcome.signal, outcome.self_signal);
    rep.order = Order::Gems.name().into();
    rep.overrun = "none".into();
    rep.records_lost = logger.outputs.records_lost();
    rep.records_lost_reason = logger.outputs.first_error();
    rep.last_step = logger.last_step;
    rep.safe_input = safe_input;
    let elapsed = outcome.summary.end_ns.saturating_sub(outcome.summary.t0_ns);
    let mut text = format!(
        "GEMSTrace.log and MEAS.log written to {} ({} steps in {:.3} s, {:.3} us per step)\n",
        if dir == Path::new(".") {
            "the current directory".to_string()
        } else {
            dir.display().to_string()
        },
        outcome.summary.cycles,
        elapsed as f64 / 1e9,
        elapsed as f64 / 1e3 / outcome.summary.cycles.max(1) as f64
    );
    text.push_str(&report::human(&rep));
    let printed = crate::shell::console::out(&text);
    if let Some(err) = &rep.records_lost_reason {
        return Err(Exit::new(
            ExitCode::Failed,
            format!(
                "cannot write the logs: {err}; {} records lost",
                rep.records_lost
            ),
        ));
    }
    report::exit_of(&rep).and_then(|s| printed.map(|()| s))
}
