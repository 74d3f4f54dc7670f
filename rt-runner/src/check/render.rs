//! Rendering: the parent's view of one worker, its events turned into GEMS's result lines
//! and the summary line of each library.

use std::fmt::Write as _;
use std::io::{self, Write};

use rt_core::plugin::{ModelApi, ObserverApi, OptimizerApi, Role, SimulationApi};

use super::estimator::{OBSERVER_ORDER, OPTIMIZER_ORDER};
use super::model::MODEL_ORDER;
use super::simulation::SIMULATION_ORDER;
use super::worker::{signal_name, Ending, TAG};

/// One result line of a numbered function.
pub(super) fn function_line(n: usize, total: usize, symbol: &str, status: &str) -> String {
    format!(
        "** ({n:02}/{total:02}) - {:<36}{status} **",
        format!("{symbol}():")
    )
}

/// One result line of a rule check or a setup check.
pub(super) fn rule_line(label: &str, status: &str) -> String {
    format!("** {label:<46}{status} **")
}

/// The parent's view of one worker: renders its events and counts the results.
pub(super) struct Render<'a> {
    out: &'a mut dyn Write,
    /// `None` for the setup checks.
    role: Option<Role>,
    path: String,
    order: &'static [&'static str],
    required: &'static [&'static str],
    /// The item whose result has not arrived: its number (0 for a rule line) and label.
    item: Option<(usize, String)>,
    /// The function of the last call marker.
    call: Option<String>,
    /// The highest function number seen.
    last_numbered: usize,
    ended: bool,
    passed: usize,
    failed: usize,
    absent: usize,
    skipped: usize,
    not_run: usize,
    rules_passed: usize,
    rules_failed: usize,
    rules_skipped: usize,
    pub(super) required_bad: Vec<String>,
    pub(super) load_failed: bool,
    fatal: Option<String>,
    pub(super) counts: Option<[usize; 4]>,
    /// An optimizer or observer tested without a model library (a NULL model).
    pub(super) without_model: bool,
    /// What to do about the failures: the interfaces a library in the wrong role exports,
    /// or the model an optimizer or observer needs.
    hint: Option<String>,
}

impl<'a> Render<'a> {
    pub(super) fn new(out: &'a mut dyn Write, role: impl Into<Option<Role>>, path: &str) -> Self {
        let role = role.into();
        let (order, required) = match role {
            Some(r) => (order_of(r), required_of(r)),
            None => (&[][..], &[][..]),
        };
        Render {
            out,
            role,
            path: path.to_string(),
            order,
            required,
            item: None,
            call: None,
            last_numbered: 0,
            ended: false,
            passed: 0,
            failed: 0,
            absent: 0,
            skipped: 0,
            not_run: 0,
            rules_passed: 0,
            rules_failed: 0,
            rules_skipped: 0,
            required_bad: Vec::new(),
            load_failed: false,
            fatal: None,
            counts: None,
            without_model: false,
            hint: None,
        }
    }

    fn emit(&mut self, n: usize, label: &str, status: &str) -> io::Result<()> {
        let line = if n > 0 {
            function_line(n, self.order.len(), label, status)
        } else {
            rule_line(label, status)
        };
        writeln!(self.out, "{line}")?;
        self.out.flush()
    }

    /// One line of the worker's stdout.
    pub(super) fn line(&mut self, line: &str) -> io::Result<()> {
        let Some(rest) = line.strip_prefix(TAG) else {
            // The plugin's own output: keep stdout for the test's lines.
            crate::cli::console::err_line(&format!("{} plugin output: {line}", self.who()));
            return Ok(());
        };
        let mut f = rest.split('\t');
        match (f.next().unwrap_or(""), f.next(), f.next()) {
            ("item", Some(n), Some(label)) => {
                let n = n.parse().unwrap_or(0);
                if n > 0 {
                    self.last_numbered = self.last_numbered.max(n);
                }
                self.item = Some((n, label.to_string()));
                self.call = None;
            }
            ("call", Some(sym), _) => self.call = Some(sym.to_string()),
            ("done", Some(class), text) => {
                let text = text.unwrap_or("");
                let (n, label) = self.item.take().unwrap_or((0, String::from("?")));
                self.call = None;
                let required = n > 0 && self.required.contains(&label.as_str());
                let status = match (class, text.is_empty()) {
                    ("pass", true) => "passed".to_string(),
                    ("pass", false) => format!("passed ({text})"),
                    ("fail", _) => format!("failed ({text})"),
                    ("absent", _) if required => "missing (required)".to_string(),
                    ("absent", _) => "missing".to_string(),
                    (_, true) => "skipped".to_string(),
                    (_, false) => format!("skipped ({text})"),
                };
                let setup = self.role.is_none();
                match (n > 0, class) {
                    (true, "pass") => self.passed += 1,
                    (true, "fail") => {
                        self.failed += 1;
                        if required {
                            self.required_bad.push(format!("{label} failed"));
                        }
                    }
                    (true, "absent") => {
                        self.absent += 1;
                        if required {
                            self.required_bad.push(format!("{label} absent"));
                        }
                    }
                    (true, _) => self.skipped += 1,
                    (false, "pass") => self.rules_passed += 1,
                    (false, "fail") => {
                        self.rules_failed += 1;
                        if setup {
                            self.required_bad
                                .push(label.trim_end_matches(':').to_string());
                        }
                    }
                    (false, _) => self.rules_skipped += 1,
                }
                self.emit(n, &label, &status)?;
            }
            ("info", Some(text), _) => {
                writeln!(self.out, "**   {text}")?;
                self.out.flush()?;
            }
            ("counts", Some(np), Some(nx)) => {
                let nu = f.next().and_then(|s| s.parse().ok());
                let ny = f.next().and_then(|s| s.parse().ok());
                if let (Ok(np), Ok(nx), Some(nu), Some(ny)) = (np.parse(), nx.parse(), nu, ny) {
                    self.counts = Some([np, nx, nu, ny]);
                }
            }
            ("exports", Some(text), _) => {
                writeln!(self.out, "**   {text}")?;
                self.out.flush()?;
                self.hint = Some(text.to_string());
            }
            ("loaderror", Some(text), _) => {
                self.load_failed = true;
                self.fatal = Some("cannot be loaded".into());
                writeln!(self.out, "{text}")?;
                self.out.flush()?;
            }
            ("end", _, _) => self.ended = true,
            _ => crate::cli::console::err_line(&format!(
                "{} worker: unknown event '{line}'",
                self.who()
            )),
        }
        Ok(())
    }

    fn who(&self) -> String {
        match self.role {
            Some(r) => format!("{r} {}", self.path),
            None => "setup".into(),
        }
    }

    /// Reports how the worker ended and prints the summary line.
    pub(super) fn finish(&mut self, ending: Ending) -> io::Result<()> {
        let place = self
            .call
            .clone()
            .or_else(|| self.item.as_ref().map(|(_, l)| l.clone()))
            .unwrap_or_else(|| "the worker".into());
        // The worker ends the test with an `end` event and exit status 0: any other exit,
        // status 0 included, is a plugin's exit() (or a crash) in the call it was in.
        let abnormal = match &ending {
            Ending::Exited0 if self.ended => None,
            Ending::Exited0 => Some(format!("exited with status 0 in {place}")),
            Ending::Exited(c) if self.ended => Some(format!(
                "exited with status {c} at exit, after the test (library destructors)"
            )),
            Ending::Exited(c) => Some(format!("exited with status {c} in {place}")),
            Ending::Signal(s) if self.ended => Some(format!(
                "crashed ({}) at exit, after the test (library destructors)",
                signal_name(*s)
            )),
            Ending::Signal(s) => Some(format!("crashed ({}) in {place}", signal_name(*s))),
            Ending::TimedOut(d) => Some(format!(
                "timed out in {place} (killed after {} ms)",
                d.as_millis()
            )),
            Ending::NotStarted(e) => Some(format!("cannot start the test worker: {e}")),
        };
        if let Some(what) = abnormal {
            match self.item.take() {
                Some((n, label)) => {
                    if n > 0 {
                        self.failed += 1;
                    } else {
                        self.rules_failed += 1;
                    }
                    self.emit(n, &label, &what)?;
                }
                None => {
                    let label = format!("{}:", self.who());
                    self.emit(0, &label, &what)?;
                }
            }
            let total = self.order.len();
            for i in self.last_numbered..total {
                let sym = self.order[i];
                self.not_run += 1;
                self.emit(i + 1, sym, "not run")?;
            }
            self.fatal = Some(what);
        }
        writeln!(self.out, "{STARS}")?;
        let mut s = String::new();
        match self.role {
            Some(r) => {
                let _ = write!(
                    s,
                    "{r} {}: {} passed, {} failed, {} absent",
                    self.path, self.passed, self.failed, self.absent
                );
                if self.skipped > 0 {
                    let _ = write!(s, ", {} skipped", self.skipped);
                }
                if self.not_run > 0 {
                    let _ = write!(s, ", {} not run", self.not_run);
                }
                let rules = self.rules_passed + self.rules_failed + self.rules_skipped;
                if rules > 0 {
                    let _ = write!(
                        s,
                        "; rule checks: {} passed, {} failed",
                        self.rules_passed, self.rules_failed
                    );
                    if self.rules_skipped > 0 {
                        let _ = write!(s, ", {} skipped", self.rules_skipped);
                    }
                }
            }
            None => {
                let _ = write!(
                    s,
                    "setup checks: {} passed, {} failed",
                    self.rules_passed, self.rules_failed
                );
                if self.rules_skipped > 0 {
                    let _ = write!(s, ", {} skipped", self.rules_skipped);
                }
            }
        }
        if !self.required_bad.is_empty() && self.role.is_some() {
            let _ = write!(s, "; required: {}", self.required_bad.join(", "));
        }
        if let Some(f) = &self.fatal {
            let _ = write!(s, "; {f}");
        }
        if let (Some(r), true) = (self.role, self.without_model) {
            if self.required_bad.iter().any(|b| b.ends_with(" failed")) {
                self.hint = Some(format!(
                    "this {r} needs its model: rt-runner check --model M --{} O",
                    r.key()
                ));
            }
        }
        if let Some(h) = &self.hint {
            let _ = write!(s, " ({h})");
        }
        writeln!(self.out, "{s}")?;
        self.out.flush()
    }

    /// Why this library fails the test, if it does.
    pub(super) fn failure(&self) -> Option<String> {
        let mut why: Vec<String> = self.required_bad.clone();
        if let Some(f) = &self.fatal {
            why.push(f.clone());
        }
        let hint = self
            .hint
            .as_ref()
            .map_or(String::new(), |h| format!(" ({h})"));
        (!why.is_empty()).then(|| format!("{}: {}{hint}", self.who(), why.join(", ")))
    }
}

pub(super) fn order_of(role: Role) -> &'static [&'static str] {
    match role {
        Role::Model | Role::OptimizerModel | Role::ObserverModel => &MODEL_ORDER,
        Role::Optimizer => &OPTIMIZER_ORDER,
        Role::Observer => &OBSERVER_ORDER,
        Role::Simulation => &SIMULATION_ORDER,
    }
}

fn required_of(role: Role) -> &'static [&'static str] {
    match role {
        Role::Model | Role::OptimizerModel | Role::ObserverModel => ModelApi::REQUIRED,
        Role::Optimizer => OptimizerApi::REQUIRED,
        Role::Observer => ObserverApi::REQUIRED,
        Role::Simulation => SimulationApi::REQUIRED,
    }
}

/// `1 library`, `2 libraries`.
pub(super) fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

pub(super) const STARS: &str = "***********************************************";

pub(super) fn interface_title(role: Role) -> &'static str {
    match role {
        Role::Model | Role::OptimizerModel | Role::ObserverModel => "Model",
        Role::Optimizer => "Optimizer",
        Role::Observer => "Observer",
        Role::Simulation => "SimApp",
    }
}
