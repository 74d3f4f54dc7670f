//! `timing.csv` as `rt-runner report` reads it back from a run folder.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rt_runner::untrusted::{run_folder_file, RunFile};

fuzz_target!(|data: &[u8]| {
    run_folder_file(RunFile::Timing, data, rt_runner_fuzz::scratch());
});
