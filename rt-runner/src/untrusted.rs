//! The product's readers of untrusted files, as one entry point each that takes bytes:
//! the run-file parser, the campaign-file parser (with its expansion), and what `rt-runner report` reads back from a run folder
//! (`GEMSTrace.log`, `timing.csv`, `truth.csv`). The fuzz targets in `fuzz/` and the test
//! that replays their corpus call these, so both exercise exactly the product's code.
//!
//! Each returns whether the input was accepted. Rejecting is fine; a panic, a hang or an
//! unbounded allocation is a bug.
use std::path::Path;

use rt_core::ring::Call;

use crate::config::{self, Overrides};
use crate::report::command;

/// A file of a run folder that `rt-runner report` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunFile {
    /// `GEMSTrace.log`.
    GemsTrace,
    /// `timing.csv`.
    Timing,
    /// `truth.csv` (read against a fixed two-state trace).
    Truth,
}

impl RunFile {
    /// Every kind, with the name of its fuzz target.
    pub const ALL: [(RunFile, &'static str); 3] = [
        (RunFile::GemsTrace, "gems_trace"),
        (RunFile::Timing, "timing_csv"),
        (RunFile::Truth, "truth_csv"),
    ];

    /// The file's name in a run folder.
    pub fn file_name(self) -> &'static str {
        match self {
            RunFile::GemsTrace => "GEMSTrace.log",
            RunFile::Timing => "timing.csv",
            RunFile::Truth => "truth.csv",
        }
    }
}

/// The trace that [`RunFile::Truth`] inputs are read against: two states, one output,
/// one input, one parameter.
const BASE_TRACE: &str = "#GEMS 0.32 (Dec 12 2026) - Generic EMBOCON Minimal Supervisor\n\n\
# GENERAL STATISTICS:\n# number of states: 2\n# number of outputs: 1\n# number of inputs: 1\n\
# number of parameters: 1\n# number of optimizer parameters: 0\n\
# number of observer parameters: 0\n# number of steps: 2\n\n\
#step\tpos\tvel\tpos_meas\tforce\tmass\t\n0\t1\t0\t1\t-2\t1\t\n1\t0.9\t-0.1\t0.9\t-1.5\t1\t\n\n\
# Arguments: rt-runner -r m o b s 2\n";

/// Parses `data` as a run file named `/untrusted/run.toml` (relative paths resolve there;
/// nothing is loaded or created).
pub fn run_file(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    config::parse(
        Path::new("/untrusted/run.toml"),
        text,
        &Overrides::default(),
    )
    .is_ok()
}

/// The base run file that [`campaign_file`] inputs name as `base = "base.toml"`: every
/// section a campaign overlays, with full parameter vectors, and two `[[events]]` (one at a
/// step, one at `t_s`) that a campaign's events are appended to.
pub const CAMPAIGN_BASE: &str = r#"[plugins]
model = "libm.so"
optimizer = "libo.so"
observer = "libb.so"
simulation = "libs.so"
[env]
PLANT = "${CONFIG_DIR}/plant.conf"
[cycle]
period_us = 1000
steps = 100
sample_time_s = 0.001
[realtime]
policy = "fifo"
priority = 80
[optimizer]
parameters = { kp = 2.0, kd = 3.0 }
[observer]
parameters = { q = 0.1, r = 0.2 }
[scenario]
seed = 1
[[events]]
step = 10
optimizer.parameters = { kp = 4.0 }
[[events]]
t_s = 0.05
observer.parameters = { q = 0.3 }
"#;

/// At most this many runs of a campaign input are expanded and checked (a large product is
/// valid, only slow).
pub const CAMPAIGN_MAX_RUNS: usize = 64;

/// Writes `data` as `campaign.toml` next to [`CAMPAIGN_BASE`] (`base.toml`) in the folder
/// `scratch`, loads it as `rt-runner campaign` does, and, when it has at most
/// [`CAMPAIGN_MAX_RUNS`] runs, expands it and checks every expanded run file with the
/// run-file parser, mapping each error back to the campaign or base file. Inputs that name
/// `/proc` or `/sys` are refused unread (a base there could be endless).
///
/// # Panics
/// If `scratch` is not a writable folder.
pub fn campaign_file(data: &[u8], scratch: &Path) -> bool {
    if data.windows(5).any(|w| w == b"/proc" || w == b"/sys/") {
        return false;
    }
    let file = scratch.join("campaign.toml");
    std::fs::write(&file, data).expect("the scratch folder is writable");
    std::fs::write(scratch.join("base.toml"), CAMPAIGN_BASE)
        .expect("the scratch folder is writable");
    let Ok(c) = rt_offline::campaign::load(&file) else {
        return false;
    };
    if c.run_count() > CAMPAIGN_MAX_RUNS {
        return true;
    }
    let Ok(runs) = c.expand(&scratch.join("out")) else {
        return false;
    };
    let mut ok = true;
    for r in &runs {
        let generated = scratch.join("plan").join(format!("{}.toml", r.id));
        if let Err(msg) = crate::commands::campaign::validate(&generated, &r.text) {
            let mapped = r.map_error(&generated, &msg);
            assert!(!mapped.contains('\n'), "a multi-line error: {mapped}");
            ok = false;
        }
    }
    ok
}

/// Writes `data` as `kind`'s file into the folder `scratch` and reads it back as
/// `rt-runner report` does.
///
/// # Panics
/// If `scratch` is not a writable folder.
pub fn run_folder_file(kind: RunFile, data: &[u8], scratch: &Path) -> bool {
    let path = scratch.join(kind.file_name());
    std::fs::write(&path, data).expect("the scratch folder is writable");
    match kind {
        RunFile::GemsTrace => command::read_trace(&path).is_ok(),
        RunFile::Timing => command::read_timing(&path, None, Call::Obs).is_ok(),
        RunFile::Truth => {
            let base = scratch.join("base-GEMSTrace.log");
            std::fs::write(&base, BASE_TRACE).expect("the scratch folder is writable");
            let mut trace = command::read_trace(&base).expect("the base trace is valid");
            command::read_truth(&path, &mut trace).is_ok()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::logs::record::tests::Scratch;

    #[test]
    fn the_base_trace_reads_and_a_matching_truth_file_is_accepted() {
        let scratch = Scratch::new("untrusted");
        let dir = scratch.0.clone();
        let truth = "step,pos,vel,mass\n0,1,0,1\n1,0.9,-0.1,1\n";
        assert!(run_folder_file(RunFile::Truth, truth.as_bytes(), &dir));
        assert!(run_folder_file(
            RunFile::GemsTrace,
            BASE_TRACE.as_bytes(),
            &dir
        ));
        assert!(!run_folder_file(
            RunFile::Timing,
            b"not a timing file\n",
            &dir
        ));
    }

    #[test]
    fn campaign_events_append_to_the_base_s_and_their_errors_name_the_campaign_file() {
        let scratch = Scratch::new("untrusted-campaign");
        let dir = scratch.0.clone();
        let campaign = "[campaign]\nname = \"e\"\nbase = \"base.toml\"\nseeds = [1]\n\
            [[set]]\nname = \"a\"\n[[set.events]]\nstep = 20\noptimizer.parameters = { kd = 1.0 }\n\
            [[scenario]]\nname = \"s\"\n[[scenario.events]]\nt_s = 0.07\nobserver.parameters = { r = 0.5 }\n";
        assert!(campaign_file(campaign.as_bytes(), &dir));
        let c = rt_offline::campaign::load(&dir.join("campaign.toml")).unwrap();
        let runs = c.expand(&dir.join("out")).unwrap();
        let run: toml::Value = toml::from_str(&runs[0].text).unwrap();
        let at: Vec<String> = run["events"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                let t = e.as_table().unwrap();
                let (k, v) = t.iter().find(|(k, _)| *k == "step" || *k == "t_s").unwrap();
                format!("{k}={v}")
            })
            .collect();
        // The base's two, then the set's, then the scenario's.
        assert_eq!(at, ["step=10", "t_s=0.05", "step=20", "t_s=0.07"]);
        // A bad appended event (events[3], after the base's two and the set's) is reported at
        // the campaign file's line 13 that holds it.
        let bad = campaign.replace("t_s = 0.07", "t_s = -1.0");
        let file = dir.join("campaign.toml");
        std::fs::write(&file, &bad).unwrap();
        let c = rt_offline::campaign::load(&file).unwrap();
        let r = &c.expand(&dir.join("out")).unwrap()[0];
        let generated = dir.join("plan.toml");
        let msg = crate::commands::campaign::validate(&generated, &r.text).unwrap_err();
        let mapped = r.map_error(&generated, &msg);
        assert!(
            mapped.starts_with(&format!("{}:13: events[3].t_s:", file.display())),
            "{mapped}"
        );
        assert!(!campaign_file(bad.as_bytes(), &dir));
    }
}
