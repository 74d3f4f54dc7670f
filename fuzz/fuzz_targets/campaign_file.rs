//! The campaign-file parser and its expansion (`rt-runner campaign FILE.toml`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    rt_runner::untrusted::campaign_file(data, rt_runner_fuzz::scratch());
});
