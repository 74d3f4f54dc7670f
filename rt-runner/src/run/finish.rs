//! After the threads have ended: the safe input after an abnormal stop, the logs closed,
//! `report.json`, the plots and the summary.

use super::*;

/// The plots and report.html (report/command.rs), from the run's files; the timing plots
/// from the logger's statistics and `series` when there is one (see [`figures_in_memory`]),
/// else from `timing.csv`.
pub(super) fn write_plots(
    dir: &Path,
    rep: &report::Report,
    stats: &crate::stats::Stats,
    series: Option<&crate::stats::TimingSeries>,
) -> Result<(), String> {
    match series {
        Some(s) => crate::report::command::write_figures_with(dir, rep, Some((stats, s))),
        None => crate::report::command::write_figures(dir, rep),
    }
    .map_err(|e| e.message)
}

/// Whether the run's timing plots come from the logger's statistics and a series it gathers
/// from the records, instead of from reading `timing.csv` back (which took longer than the
/// plots). They are the same figures when the run writes `timing.csv` and has one rate:
/// `rt-runner report` builds them from the file's lines with the same [`Stats::add`] and
/// `TimingSeries::add` calls on the same records, and the slower rates' records, which the
/// logger's statistics also count, are not in that file.
///
/// [`Stats::add`]: crate::stats::Stats::add
pub(super) fn figures_in_memory(cfg: &RunConfig) -> bool {
    cfg.plots && cfg.timing && !cfg.rates.is_multi()
}

/// After the threads have ended: the safe input after an abnormal stop, the logs closed and
/// synced, `report.json` (with the rates, the steal time, the control KPIs) written over the
/// reserved one, and the plots.
#[allow(clippy::too_many_arguments)] // the run's pieces, each from its own step
pub(super) fn final_report(
    cfg: &RunConfig,
    dir: &Path,
    argv: &[String],
    setup: &mut Setup,
    logger: &mut Logger,
    ident: &Identity<'_>,
    outcome: &engine::Outcome,
    (steal0, steal1): (Option<u64>, Option<u64>),
) -> Result<report::Report, Exit> {
    let safe_input = safe_stop(&mut setup.sup, cfg.safe_input.as_deref(), outcome);
    write_trailer(logger, argv);
    let synced = logger.outputs.finish();

    let mut rep = report::build(&outcome.summary, &logger.stats, &outcome.rt);
    report::name_signal_stop(&mut rep, outcome.signal, outcome.self_signal);
    ident.apply(&mut rep);
    if logger.outputs.host_rows.is_some() {
        // A host may have changed a tracked reference: the KPIs follow events.csv.
        if let Some(changes) = optimizer_changes_logged(dir) {
            if let Ok(k) = report::kpi::resolve(
                &cfg.path,
                &cfg.kpi,
                &setup.sup.names,
                &setup.opt_params,
                &changes,
            ) {
                rep.kpi_spec = k;
            }
        }
    }
    rep.sync_ns = Some(synced.as_nanos() as u64);
    rep.records_lost = logger.outputs.records_lost() + outcome.summary.dropped;
    rep.records_lost_reason = logger.outputs.first_error();
    if rep.records_lost_reason.is_some() {
        rep.stop_reason = "write-error".into();
        rep.stop_detail = format!(
            "cannot write the logs: {}",
            rep.records_lost_reason.clone().unwrap_or_default()
        );
    }
    rep.last_step = logger.last_step_on_disk();
    rep.safe_input = safe_input;
    rep.io = setup
        .sup
        .simulation
        .io_stats()
        .map(|s| crate::netio::IoReport::new(cfg.plugins.simulation.display().to_string(), s));
    set_rates(&mut rep, cfg, &outcome.rates, logger, outcome.rt.rt_tid);
    rep.steal_ns = match (steal0, steal1) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a)),
        _ => None,
    };
    // The control KPIs and the plots, from the files just written (off the RT thread, which
    // has ended), at once: each reads its own files (trace.csv; GEMSTrace.log and truth.csv),
    // and neither needs the other (the plots and report.html show no KPI).
    let series = logger
        .figures
        .take()
        .filter(|s| rep.records_lost_reason.is_none() && s.period_ns == rep.period_ns);
    let (stats, series) = (&logger.stats, series.as_deref());
    let (kpi, plots) = std::thread::scope(|scope| {
        let rep = &rep;
        let plots = cfg.plots.then(|| {
            std::thread::Builder::new()
                .name("plots".into())
                .spawn_scoped(scope, move || write_plots(dir, rep, stats, series))
        });
        // With [record], those the logger computed from every record.
        let streamed = logger.outputs.record.as_ref().map(|r| Ok(r.kpis()));
        let kpi = match streamed {
            Some(k) => rep.records_lost_reason.is_none().then_some(k),
            None => (cfg.trace_csv && rep.records_lost_reason.is_none())
                .then(|| crate::report::kpi::control_kpis(dir, rep)),
        };
        let plots = plots.map(|spawned| match spawned {
            Ok(handle) => handle
                .join()
                .unwrap_or_else(|_| Err("the plotting thread panicked".into())),
            // No thread to spare: draw them here.
            Err(_) => write_plots(dir, rep, stats, series),
        });
        (kpi, plots)
    });
    rep.kpi_from_records = cfg.record.as_ref().is_some_and(|r| r.kpis_need_records());
    if let Some(r) = logger.outputs.record.as_ref() {
        rep.captures = r.windows();
        rep.record_budget = r.budget_full();
        if let Some(b) = rep
            .record_budget
            .as_ref()
            .filter(|b| b.action == "stop-run")
        {
            rep.stop_reason = "record-budget".into();
            rep.stop_detail = format!(
                "the recorded files reached [record] max_mb ({} bytes of {}) at step {}",
                b.bytes, b.max_bytes, b.step
            );
        }
        crate::logs::record::write_captures(cfg, dir, &rep.captures);
    }
    match kpi {
        Some(Ok(k)) => rep.kpi = k,
        Some(Err(e)) => console::warning(&format!("no KPIs: {e}")),
        None => {}
    }
    if let Some(Err(e)) = plots {
        console::warning(&format!("no plots: {e}"));
    }
    let report_path = dir.join("report.json");
    let json = serde_json::to_string_pretty(&rep).expect("report serialises");
    write_report(&report_path, &json).map_err(|e| {
        Exit::new(
            ExitCode::Failed,
            format!("cannot write {}: {e}", report_path.display()),
        )
    })?;
    Ok(rep)
}

/// The changes of optimizer parameters in the run's `events.csv`, the run file's and a
/// host's, as `(step, name, value)` in the order applied; `None` when it cannot be read.
pub(super) fn optimizer_changes_logged(dir: &Path) -> Option<Vec<(u64, String, f64)>> {
    let text = std::fs::read_to_string(dir.join("events.csv")).ok()?;
    let rows = crate::logs::events_csv::parse(&text).ok()?;
    Some(
        rows.into_iter()
            .filter(|r| r.target == rt_core::events::Setter::OptimizerParameters.key())
            .flat_map(|r| {
                let step = r.step;
                r.names
                    .into_iter()
                    .zip(r.values)
                    .map(move |(n, v)| (step, n, v))
            })
            .collect(),
    )
}

/// The rate mode and the `rates` of a multi-rate run, from the slower rates' `outcomes`,
/// the logger's figures and the base thread's id `base_tid`, on every stop path.
pub(super) fn set_rates(
    rep: &mut report::Report,
    cfg: &RunConfig,
    outcomes: &[engine::RateOutcome],
    logger: &Logger,
    base_tid: i64,
) {
    if cfg.rates.is_multi() {
        rep.rate_mode = Some(cfg.rates.mode.name().into());
        rep.rates = report::rate_entries(rep, &cfg.rates, outcomes, &logger.stats, base_tid);
    }
}

/// The summary on stdout, whatever happened (an abnormal stop adds one line on stderr), and
/// the run's exit status.
pub(super) fn print_summary(dir: &Path, rep: &report::Report) -> Result<String, Exit> {
    let mut text = report::rt_banner(rep);
    // Without plots (`[output] plots = false`) there is no report.html to name.
    let html = dir.join("report.html");
    let shown = if html.is_file() {
        html
    } else {
        dir.join("report.json")
    };
    text.push_str(&format!(
        "run folder {}\nreport {}\n",
        dir.display(),
        shown.display()
    ));
    text.push_str(&report::summary_body(rep));
    if let Some(io) = &rep.io {
        text.push_str(&io.summary());
    }
    let printed = console::out(&text);
    if rep.records_lost_reason.is_some() {
        return Err(Exit::new(ExitCode::Failed, rep.stop_detail.clone()));
    }
    report::exit_of(rep).and_then(|s| printed.map(|()| s))
}

/// After an abnormal stop that left the RT thread alive (error code, NaN, overrun policy):
/// applies the safe input, `configured` or else the controls the plant last accepted,
/// through one final `makeSimStep`, and returns it (None after a normal stop). A plant that
/// refuses it is named in one line on stderr.
pub(crate) fn safe_stop(
    sup: &mut Supervisor,
    configured: Option<&[f64]>,
    outcome: &engine::Outcome,
) -> Option<Vec<f64>> {
    if outcome.summary.stop.is_normal() {
        return None;
    }
    let u = configured.map_or_else(|| outcome.u_applied.clone(), <[f64]>::to_vec);
    let rc = sup.apply_safe_input(&u);
    if rc != 0 {
        console::err_line(&format!(
            "rt-runner: safe stop: makeSimStep returned {rc} for the safe input"
        ));
    }
    Some(u)
}
