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
/// section a campaign overlays, with a full parameter vector.
pub const CAMPAIGN_BASE: &str = "[plugins]\nmodel = \"libm.so\"\noptimizer = \"libo.so\"\n\
observer = \"libb.so\"\nsimulation = \"libs.so\"\n[env]\nPLANT = \"${CONFIG_DIR}/plant.conf\"\n\
[cycle]\nperiod_us = 1000\nsteps = 100\n[realtime]\npolicy = \"fifo\"\npriority = 80\n\
[optimizer]\nparameters = { kp = 2.0, kd = 3.0 }\n[scenario]\nseed = 1\n";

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

    #[test]
    fn the_base_trace_reads_and_a_matching_truth_file_is_accepted() {
        let dir = std::env::temp_dir().join(format!("untrusted-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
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
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
