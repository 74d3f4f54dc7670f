//! The run-file parser (`rt-runner run FILE.toml`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rt_runner::untrusted::run_file(data);
});
