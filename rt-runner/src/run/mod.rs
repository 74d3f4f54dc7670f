//! `rt-runner run CONFIG`: a periodic run from a run file.
//!
//! Order of work: validate the run file, make the output folder (writable, never an old run
//! overwritten), set `[env]`, load every library (constructors run here, before any RT
//! priority), create and check the instances, set parameters, compute the initial state, then
//! lock memory and start the RT and logger threads. After the run: a safe input on an
//! abnormal stop, `report.json`, the summary.

pub mod control;
pub mod defaults;
pub mod engine;
pub mod events;
pub mod host;
pub mod names;
pub mod tune;

mod finish;
mod folder;
mod params;

pub(crate) use self::finish::safe_stop;
use self::finish::{figures_in_memory, final_report, print_summary, set_rates};
use self::folder::report_written;
pub use self::folder::{make_output_dir, write_report};
use self::params::apply_params;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;

use rt_core::cycle::{Backpressure, LoopConfig, RunSummary, Status};
use rt_core::events::Setter;
use rt_core::guard::Guarded;
use rt_core::os::crash;
use rt_core::plugin::{CallError, Role};
use rt_core::ring::PluginFn;
use rt_core::ring::SlotLayout;
use rt_core::supervisor::{InitialMeasurement, Libraries, SetupError, Supervisor};

use self::engine::{Abnormal, Emergency, RtSettings};
use crate::config::{self, ConfigError, EstimatorParams, Overrides, RunConfig};
use crate::logs::logger::{self, LogFile, Logger, OutputFile, Outputs, Stats};
use crate::logs::trace::{self, ParamLine, TraceHeader};
use crate::report::{self, Culprit};
use crate::shell::console;
use crate::shell::exit::{Exit, ExitCode};

fn config_exit(e: ConfigError) -> Exit {
    Exit::new(ExitCode::Config, e.0)
}

/// One file of `rt-runner run`: whether the run file asks for it, and its header.
struct OutputSpec {
    file: OutputFile,
    wanted: fn(&RunConfig) -> bool,
    /// What a header is made of: the names, the date, the parameters (`GEMSTrace.log`'s).
    header: fn(&TraceHeader<'_>) -> Vec<u8>,
}

/// The files of `rt-runner run`, in the order they are created. A new file is one more
/// entry here, one more [`OutputFile`] and its line format in the logger.
const OUTPUT_FILES: [OutputSpec; 7] = [
    OutputSpec {
        file: OutputFile::Trace,
        wanted: |c| c.trace,
        header: gems_trace_header,
    },
    OutputSpec {
        file: OutputFile::Meas,
        wanted: |c| c.meas,
        header: |h| trace::version_line(h.date).into_bytes(),
    },
    OutputSpec {
        file: OutputFile::Timing,
        wanted: |c| c.timing,
        header: |_| logger::timing_header().into_bytes(),
    },
    OutputSpec {
        file: OutputFile::TraceCsv,
        wanted: |c| c.trace_csv,
        header: |h| crate::logs::trace_csv::header(h.names),
    },
    OutputSpec {
        file: OutputFile::Truth,
        wanted: |c| c.truth,
        header: |h| logger::truth_header(h.names).into_bytes(),
    },
    OutputSpec {
        file: OutputFile::Details,
        wanted: |c| c.details_horizon > 0 && c.record.as_ref().is_none_or(|r| r.writes_files()),
        header: |h| logger::details_header(h.names).into_bytes(),
    },
    OutputSpec {
        file: OutputFile::Events,
        wanted: |c| !c.events.is_empty() && c.record.as_ref().is_none_or(|r| r.writes_files()),
        header: |_| crate::logs::events_csv::HEADER.as_bytes().to_vec(),
    },
];

fn gems_trace_header(h: &TraceHeader<'_>) -> Vec<u8> {
    let mut b = Vec::new();
    trace::write_trace_header(&mut b, h).expect("writing to memory");
    b
}

/// Creates the files the run file asks for, each with its header written at once, so that
/// even a run that fills the disk at its first record leaves well-formed files.
fn create_outputs(
    cfg: &RunConfig,
    dir: &Path,
    h: &TraceHeader<'_>,
    host_events: bool,
) -> Result<Outputs, Exit> {
    let mut outputs = Outputs::default();
    for OutputSpec {
        file,
        wanted,
        header,
    } in OUTPUT_FILES
    {
        if file == OutputFile::Events && host_events {
            // Layout 2: the run file's rows and the host's, each with its source.
            let header = format!(
                "{}{}",
                crate::logs::events_csv::LAYOUT_2,
                crate::logs::events_csv::HEADER_2
            );
            *outputs.slot(file) = Some(create_output(
                &dir.join(file.file_name()),
                header.as_bytes(),
            )?);
        } else if wanted(cfg) {
            *outputs.slot(file) = Some(create_output(&dir.join(file.file_name()), &header(h))?);
        }
    }
    // One timing_rate<N>.csv per slower rate, beside timing.csv.
    if cfg.timing {
        for divisor in cfg.rates.slower_divisors() {
            let path = dir.join(logger::timing_rate_name(divisor));
            outputs.rates.push(logger::RateFile {
                divisor,
                calls: cfg
                    .rates
                    .slow_calls()
                    .filter(|&c| cfg.rates.divisor(c) == divisor)
                    .collect(),
                file: create_output(&path, logger::timing_rate_header().as_bytes())?,
            });
        }
    }
    Ok(outputs)
}

/// Creates one output file and writes its header.
fn create_output(path: &Path, header: &[u8]) -> Result<LogFile, Exit> {
    let mut f = LogFile::create(path).map_err(|e| {
        Exit::new(
            ExitCode::Config,
            format!("cannot create {}: {e}", path.display()),
        )
    })?;
    f.buf().extend_from_slice(header);
    f.commit(0);
    f.flush();
    if let Some(e) = f.error() {
        return Err(Exit::new(ExitCode::Config, format!("cannot write {e}")));
    }
    Ok(f)
}

/// The report key, a sentence and the culprit for a stop that the RT thread did not return
/// from: a crash, a plugin's `exit()`, the watchdog, a second stop signal.
pub fn abnormal_words(
    kind: Abnormal,
    in_flight: Option<(PluginFn, u64)>,
    period_ns: u64,
) -> (&'static str, String, Culprit) {
    let call = |c: Option<(PluginFn, u64)>| match c {
        Some((call, 0)) => format!(
            "{} {} at step 0; no step had completed",
            call.role(),
            call.function()
        ),
        Some((call, step)) => format!(
            "{} {} at step {step}; steps 0-{} are on disk",
            call.role(),
            call.function(),
            step as i64 - 1
        ),
        None => "outside a plugin call".into(),
    };
    let culprit = Culprit {
        phase: "cycle".into(),
        role: in_flight.map(|(c, _)| c.role().to_string()),
        function: in_flight.map(|(c, _)| c.function().to_string()),
        step: in_flight.map(|(_, s)| s),
        ..Culprit::default()
    };
    match kind {
        Abnormal::Crash { signal } => {
            let name = rt_core::os::crash::signal_name(signal);
            (
                "crash",
                format!("{name} in {}", call(in_flight)),
                Culprit {
                    signal: Some(name.into()),
                    ..culprit
                },
            )
        }
        Abnormal::PluginExit { status } => {
            let words = match in_flight {
                Some((c, step)) => format!(
                    "{} {} called exit({status}) at step {step}{}",
                    c.role(),
                    c.function(),
                    if step == 0 {
                        "; no step had completed".to_string()
                    } else {
                        format!("; steps 0-{} are on disk", step - 1)
                    }
                ),
                None => format!("a plugin called exit({status}) outside a plugin call"),
            };
            (
                "plugin_exit",
                words,
                Culprit {
                    exit_status: Some(status),
                    ..culprit
                },
            )
        }
        Abnormal::Forced => (
            "forced",
            format!(
                "a second stop signal before a cycle boundary: abandoned the RT thread in {}",
                call(in_flight)
            ),
            culprit,
        ),
        Abnormal::Watchdog { stuck_ns } => (
            "watchdog",
            format!(
                "watchdog: no progress for {:.3} s{} in {}",
                stuck_ns as f64 / 1e9,
                stuck_ns
                    .checked_div(period_ns)
                    .map(|n| format!(" ({n} periods)"))
                    .unwrap_or_default(),
                call(in_flight)
            ),
            culprit,
        ),
    }
}

/// The run folder and the reserved report of the run in setup, for [`setup_exit_hook`].
static SETUP_REPORT: std::sync::Mutex<Option<(PathBuf, report::Report)>> =
    std::sync::Mutex::new(None);

/// Called by the exit handler when a plugin calls `exit(status)` during setup (loading a
/// library or a setup call): writes the report, `stop_reason` `plugin_exit`, naming the
/// phase, the library and the function. The handler then prints the last line and ends the
/// process with status 2.
fn setup_exit_hook(call: &crash::SetupCall, status: i32) {
    let Ok(guard) = SETUP_REPORT.try_lock() else {
        return;
    };
    let Some((dir, reserved)) = guard.as_ref() else {
        return;
    };
    let mut rep = reserved.clone();
    rep.stop_reason = "plugin_exit".into();
    rep.stop_detail = crash::describe(call, &format!("called exit({status})"));
    rep.culprit = Some(Culprit {
        phase: call.phase.name().into(),
        role: Some(call.role.clone()),
        library: Some(call.library.clone()),
        function: Some(call.function.clone()),
        exit_status: Some(status),
        ..Culprit::default()
    });
    if let Ok(json) = serde_json::to_string_pretty(&rep) {
        let _ = write_report(&dir.join("report.json"), &json);
    }
}

/// Installs the flight recorder's fault and exit handlers, before the first `dlopen`.
pub fn install_flight_recorder() {
    crash::install_handlers();
    crash::install_exit_handler();
}

/// Runs a run file with overrides; returns the summary text for stdout.
pub fn run(config_path: &Path, ov: &Overrides, argv: &[String]) -> Result<String, Exit> {
    run_with(config_path, ov, argv, None)
}

/// What a run shares with its control socket (`--control`), if it has one.
struct Controlled<'a> {
    control: &'a control::Control,
    tap: Option<Box<crate::logs::live::LiveTap>>,
    stop_request: Arc<AtomicBool>,
}

/// [`run`], with a control socket at `control` when given ([`control`]): bound before the
/// output folder is made, removed when the run ends.
pub fn run_with(
    config_path: &Path,
    ov: &Overrides,
    argv: &[String],
    control: Option<&Path>,
) -> Result<String, Exit> {
    let cfg = config::load(config_path, ov).map_err(config_exit)?;
    let tune_spec = tune::load(&cfg)?;
    tune::check_capture(&cfg, &tune_spec)?;
    let status = Arc::new(Status::default());
    let stop_request = Arc::new(AtomicBool::new(false));
    let (tap, live) = crate::logs::live::tap(cfg.sample_time_s);
    let control = control
        .map(|path| control::Control::start(path, status.clone(), live, stop_request.clone()))
        .transpose()?;
    let started = trace::iso_utc_now();
    let reserved = report::incomplete(Some(cfg.path.display().to_string()), &started);
    let json = serde_json::to_string_pretty(&reserved).expect("report serialises");
    let (dir, renamed) = make_output_dir(&cfg.out_dir, &json)?;
    install_flight_recorder();
    if let Ok(mut r) = SETUP_REPORT.lock() {
        *r = Some((dir.clone(), reserved));
    }
    crash::set_setup_exit_hook(Some(setup_exit_hook));
    let controlled = control.as_ref().map(|control| Controlled {
        control,
        tap: Some(Box::new(tap)),
        stop_request,
    });
    let result = run_in(
        &cfg,
        &dir,
        argv,
        &started,
        (&status, &tune_spec),
        controlled,
    );
    crash::set_setup_exit_hook(None);
    if result.is_err() && !report_written(&dir.join("report.json")) {
        // A run that failed before its first step (no report yet) leaves no half-written
        // folder behind. The folder was new or empty when the run chose it.
        let _ = std::fs::remove_dir_all(&dir);
    }
    // The control socket's clients get their last frames and the end line; then it goes.
    drop(control);
    result.map(|text| {
        if renamed {
            format!(
                "{} exists; this run is in {}\n{text}",
                cfg.out_dir.display(),
                dir.display()
            )
        } else {
            text
        }
    })
}

/// A run in its folder, step by step: set up the plugins, open the logs, run the threads,
/// write the report, print the summary.
fn run_in(
    cfg: &RunConfig,
    dir: &Path,
    argv: &[String],
    started: &str,
    (status, tune_spec): (&Status, &tune::TuneSpec),
    mut controlled: Option<Controlled<'_>>,
) -> Result<String, Exit> {
    let mut setup = set_up(cfg)?;
    // `[tune]` is checked against the plugins with or without a control socket.
    let prepared = tune::prepare(tune_spec, &setup.sup, cfg)?.filter(|_| controlled.is_some());
    let ident = Identity::of(cfg, &setup, started)?;
    let steal0 = report::steal_ns_now();
    let mut logger = open_logs(cfg, dir, &mut setup, prepared.is_some())?;
    crate::logs::record::attach(cfg, &setup.sup.names, &ident.kpi, &mut logger)
        .map_err(|e| Exit::new(ExitCode::Config, e))?;
    crate::logs::record::check_space(cfg, logger.layout, dir)
        .map_err(|e| Exit::new(ExitCode::Config, e))?;
    let (handle, host) = match prepared {
        Some(p) => {
            if let Some(rec) = logger.outputs.record.as_mut() {
                rec.watch_host(p.rows.queue());
            }
            logger.outputs.host_rows = Some(p.rows);
            (p.handle, Some(p.rt))
        }
        None => (tune::TuneHandle::none(), None),
    };
    let stop_request = controlled.as_mut().map(|c| {
        logger.outputs.live = c.tap.take();
        c.control.running(
            control::RunInfo {
                columns: crate::logs::trace_csv::columns(&setup.sup.names),
                period_ns: cfg.period_ns,
                sample_time_s: cfg.sample_time_s,
                steps: cfg
                    .steps
                    .or_else(|| cfg.duration_ns.and_then(|d| d.checked_div(cfg.period_ns))),
            },
            handle,
        );
        c.stop_request.clone()
    });
    let outcome = run_threads(
        cfg,
        dir,
        argv,
        (&mut setup, &mut logger),
        &ident,
        status,
        FromHost { stop_request, host },
    )?;
    let steal1 = report::steal_ns_now();
    let rep = final_report(
        cfg,
        dir,
        argv,
        &mut setup,
        &mut logger,
        &ident,
        &outcome,
        (steal0, steal1),
    )?;
    if let Some(c) = &controlled {
        c.control.finished(&rep.stop_reason, rep.cycles);
    }
    // Without the tap, the subscribers' queues end: they send their end line.
    logger.outputs.live = None;
    print_summary(dir, &rep)
}

/// What setup made: the supervisor with its parameters set and its initial state, the
/// parameter values for the trace header, and the scenario's measurement noise.
struct Setup {
    sup: Supervisor,
    opt_params: Vec<ParamLine>,
    obs_params: Vec<ParamLine>,
    /// `[scenario] noise_std` by output (None: no noise on it).
    noise_std: Vec<Option<f64>>,
    /// The noise generator, handed to the RT thread.
    noise: Option<rt_core::cycle::Noise>,
    /// `[[events]]`: the table for the RT threads, the `events.csv` rows.
    events: events::ScenarioEvents,
}

/// Sets `[env]`, loads every library (constructors run here, before any RT priority),
/// creates and checks the instances, sets the run file's parameters, checks the safe input,
/// and computes the initial state (with the scenario's noise on the first sample).
fn set_up(cfg: &RunConfig) -> Result<Setup, Exit> {
    for (k, v) in &cfg.env {
        // Set before any library is loaded, so constructors and create functions see it.
        std::env::set_var(k, v);
    }
    let libs = Libraries::load(&cfg.plugins)
        .map_err(|e| Exit::new(ExitCode::Config, cfg.load_error(&e)))?;
    let mut sup = Supervisor::with_io(libs, cfg.io).map_err(Exit::from)?;
    let opt_params = apply_params(&mut sup, cfg, true)?;
    let obs_params = apply_params(&mut sup, cfg, false)?;
    let events = events::build(&sup, cfg)?;
    if let Some(u) = &cfg.safe_input {
        if u.len() != sup.counts.inputs {
            return Err(Exit::new(
                ExitCode::Config,
                format!(
                    "{}:{}: safety.safe_input: has {} values, the model has {} inputs",
                    cfg.path.display(),
                    cfg.safe_input_line,
                    u.len(),
                    sup.counts.inputs
                ),
            ));
        }
    }
    let noise_std = config::resolve_named(
        &cfg.path,
        "scenario.noise_std",
        &cfg.scenario.noise_std,
        &sup.names.outputs,
        "y",
    )
    .map_err(config_exit)?;
    let mut noise = noise_std
        .iter()
        .any(|s| s.is_some_and(|v| v > 0.0))
        .then(|| {
            rt_core::cycle::Noise::new(
                cfg.scenario.seed,
                noise_std.iter().map(|s| s.unwrap_or(0.0)).collect(),
            )
        });
    sup.initialize_with_noise(InitialMeasurement::SimStep, noise.as_mut())
        .map_err(Exit::from)?;
    Ok(Setup {
        sup,
        opt_params,
        obs_params,
        noise_std,
        noise,
        events,
    })
}

/// The cycle loop's settings from the run file.
fn loop_config(cfg: &RunConfig) -> LoopConfig {
    LoopConfig {
        order: cfg.order,
        period_ns: cfg.period_ns,
        steps: cfg.steps,
        duration_ns: cfg.duration_ns,
        overrun: cfg.overrun,
        nan: cfg.nan,
        backpressure: if cfg.period_ns == 0 {
            Backpressure::Wait
        } else {
            Backpressure::Drop
        },
        cpu_time: cfg.cpu_time,
        details_horizon: cfg.details_horizon,
        // A periodic run starts one period (at least 1 ms) after setup; free-run at once.
        start_delay_ns: if cfg.period_ns == 0 {
            0
        } else {
            cfg.period_ns.max(1_000_000)
        },
        true_values: true,
    }
}

/// Creates the log files with their headers, and the logger that writes them.
/// With `host_events`, the host may change parameters: `events.csv` is written in layout 2
/// (with its `source` column) even without `[[events]]`.
fn open_logs(
    cfg: &RunConfig,
    dir: &Path,
    s: &mut Setup,
    host_events: bool,
) -> Result<Logger, Exit> {
    let date = trace::gems_date_today();
    let headers = TraceHeader {
        date: &date,
        names: &s.sup.names,
        steps: cfg.steps.unwrap_or(0),
        optimizer_parameters: &s.opt_params,
        observer_parameters: &s.obs_params,
    };
    let mut outputs = create_outputs(cfg, dir, &headers, host_events)?;
    outputs.sample_time_s = cfg.sample_time_s;
    // The events of a slower plugin go to its rate's table (rates::MultiRate::new): their
    // rows too, in the same order.
    for (e, row) in s
        .events
        .table
        .table()
        .iter()
        .zip(std::mem::take(&mut s.events.rows))
    {
        let row = if host_events {
            crate::logs::events_csv::with_source(&row, crate::logs::events_csv::Source::RunFile)
        } else {
            row
        };
        let call = match e.setter.role() {
            "optimizer" => rt_core::ring::Call::Opt,
            _ => rt_core::ring::Call::Obs,
        };
        match cfg.rates.divisor(call) {
            1 => outputs.event_rows.push(row),
            _ => outputs.slow_event_rows[call as usize].push(row),
        }
    }
    if cfg.sample_time_s.is_none() {
        console::err_line(
            "rt-runner: free-run without [cycle] sample_time_s: the simulated time is unknown, so trace.csv's t_s is empty and the plots are by step",
        );
    }
    let c = s.sup.counts;
    Ok(Logger {
        outputs,
        stats: Stats::new(0),
        order: cfg.order.calls(),
        layout: SlotLayout {
            nx: c.states,
            ny: c.outputs,
            nu: c.inputs,
            np: c.parameters,
            details_horizon: cfg.details_horizon,
        },
        last_step: None,
        figures: figures_in_memory(cfg)
            .then(|| Box::new(crate::stats::TimingSeries::new(cfg.period_ns))),
    })
}

/// What every report of this run says besides the figures.
struct Identity<'a> {
    cfg: &'a RunConfig,
    started: &'a str,
    machine: report::Machine,
    plugins: BTreeMap<String, report::PluginEntry>,
    defaults: BTreeMap<String, BTreeMap<String, Option<f64>>>,
    sanitized: Vec<report::SanitizedName>,
    scenario: BTreeMap<String, serde_json::Value>,
    overrun: String,
    kpi: report::kpi::KpiSection,
}

impl<'a> Identity<'a> {
    fn of(cfg: &'a RunConfig, s: &Setup, started: &'a str) -> Result<Self, Exit> {
        let names = &s.sup.names;
        let noise: BTreeMap<String, f64> = names
            .outputs
            .iter()
            .zip(&s.noise_std)
            .filter_map(|(n, v)| v.map(|v| (n.clone(), v)))
            .collect();
        let env: BTreeMap<&str, &str> = cfg
            .env
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        let mut scenario = BTreeMap::new();
        scenario.insert("seed".to_string(), serde_json::json!(cfg.scenario.seed));
        scenario.insert("noise_std".to_string(), serde_json::json!(noise));
        scenario.insert("env".to_string(), serde_json::json!(env));
        if let Some(n) = &cfg.scenario.name {
            scenario.insert("name".to_string(), serde_json::json!(n));
        }
        Ok(Identity {
            cfg,
            started,
            machine: report::Machine::this(),
            plugins: report::plugin_entries(&s.sup),
            defaults: defaults::report(&s.sup)?,
            sanitized: report::sanitized_names(names),
            scenario,
            overrun: match cfg.overrun {
                rt_core::cycle::Overrun::CatchUp => "catch-up".to_string(),
                rt_core::cycle::Overrun::Skip => "skip".to_string(),
                rt_core::cycle::Overrun::StopAfter(n) => format!("stop-after {n}"),
            },
            kpi: report::kpi::resolve(
                &cfg.path,
                &cfg.kpi,
                names,
                &s.opt_params,
                &s.events.optimizer_changes,
            )
            .map_err(config_exit)?,
        })
    }

    /// Writes what identifies the run into `rep`.
    fn apply(&self, rep: &mut report::Report) {
        let cfg = self.cfg;
        rep.run_file = Some(cfg.path.display().to_string());
        rep.start_time = Some(self.started.to_string());
        rep.machine = Some(self.machine.clone());
        rep.period_ns = cfg.period_ns;
        rep.order = cfg.order.name().into();
        rep.overrun = self.overrun.clone();
        rep.plugins = self.plugins.clone();
        rep.parameter_defaults = self.defaults.clone();
        rep.sanitized_names = self.sanitized.clone();
        rep.scenario = self.scenario.clone();
        rep.sample_time_s = cfg.sample_time_s;
        rep.kpi_spec = self.kpi.clone();
    }
}

/// Closes GEMSTrace.log with its `# Arguments:` line.
fn write_trailer(logger: &mut Logger, argv: &[String]) {
    if let Some(f) = logger.outputs.trace.as_mut() {
        trace::write_trace_trailer(f.buf(), argv).expect("writing to memory");
        f.commit(0);
    }
}

/// What the control socket hands to the RT thread: its stop request and the host's
/// parameter changes.
struct FromHost {
    stop_request: Option<Arc<AtomicBool>>,
    host: Option<rt_core::host_changes::HostChanges>,
}

/// Runs the RT threads and the logger ([`engine::execute`]) until the run stops; after a
/// crash, a plugin's `exit()` or the watchdog, the logger thread writes the report itself.
fn run_threads(
    cfg: &RunConfig,
    dir: &Path,
    argv: &[String],
    (setup, logger): (&mut Setup, &mut Logger),
    ident: &Identity<'_>,
    status: &Status,
    from_host: FromHost,
) -> Result<engine::Outcome, Exit> {
    let rt = RtSettings {
        policy: cfg.policy,
        priority: cfg.priority,
        cpu: cfg.cpu,
        lock_memory: cfg.lock_memory,
        require_rt: cfg.require_rt,
        hold_dma_latency: cfg.cpu_dma_latency,
        rates: cfg.rates,
    };
    // What the report can say when the RT thread never returns: the settings asked for.
    let requested_rt = engine::RtReport {
        policy: cfg.policy.name().into(),
        priority: cfg.priority,
        cpu: cfg.cpu,
        warnings: vec!["the RT thread did not return; these are the requested settings".into()],
        ..engine::RtReport::default()
    };
    let on_abnormal = |logger: &mut Logger,
                       kind: Abnormal,
                       in_flight: Option<(PluginFn, u64)>,
                       rates: &[engine::RateOutcome]| {
        write_trailer(logger, argv);
        logger.outputs.finish();
        let (key, what, culprit) = abnormal_words(kind, in_flight, cfg.period_ns);
        let summary = RunSummary {
            cycles: status.cycles.load(Relaxed),
            misses: status.misses.load(Relaxed),
            skipped: status.skipped.load(Relaxed),
            dropped: status.dropped.load(Relaxed),
            nan_events: status.nan_events.load(Relaxed),
            stop: rt_core::cycle::StopReason::Steps,
            t0_ns: 0,
            end_ns: 0,
        };
        let mut rep = report::build(&summary, &logger.stats, &requested_rt);
        ident.apply(&mut rep);
        rep.stop_reason = key.into();
        rep.stop_detail = what.clone();
        rep.culprit = Some(culprit);
        rep.last_step = logger.last_step_on_disk();
        rep.records_lost = logger.outputs.records_lost() + summary.dropped;
        rep.records_lost_reason = logger.outputs.first_error();
        set_rates(&mut rep, cfg, rates, logger, status.rt_tid.load(Relaxed));
        if let Ok(json) = serde_json::to_string_pretty(&rep) {
            let _ = write_report(&dir.join("report.json"), &json);
        }
        if !kind.prints_own_line() {
            console::err_line(&format!("rt-runner: {what}"));
        }
    };
    let watchdog_ns = (cfg.watchdog_periods > 0).then(|| {
        cfg.watchdog_periods.saturating_mul(if cfg.period_ns > 0 {
            cfg.period_ns
        } else {
            10_000_000
        })
    });
    engine::execute(
        &mut setup.sup,
        &loop_config(cfg),
        &rt,
        logger,
        status,
        if logger::live_status_wanted() {
            logger::LiveTo::Stdout
        } else {
            logger::LiveTo::Off
        },
        &Emergency {
            watchdog_ns,
            on_abnormal: &on_abnormal,
        },
        engine::ScenarioInput {
            noise: setup.noise.take(),
            events: std::mem::take(&mut setup.events.table),
            stop_request: from_host.stop_request,
            host: from_host.host,
        },
    )
    .map_err(|e| Exit::new(ExitCode::Config, e.0))
}
