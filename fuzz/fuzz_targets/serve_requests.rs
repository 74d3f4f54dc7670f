//! The service's checks of what clients send (`rt-runner serve`): parameter changes, start
//! requests, live column lists, paths, bundle manifests, a bundle's run file and its
//! archive entries. The first byte picks the check; none may panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let text = String::from_utf8_lossy(rest);
    match which % 8 {
        0 => drop(rt_serve::validate::parameter_changes(rest)),
        1 => drop(rt_serve::validate::start_request(rest)),
        2 => drop(rt_serve::validate::bundle_manifest(rest)),
        3 => drop(rt_serve::validate::bundle_run_file(&text)),
        4 => drop(rt_serve::validate::columns(&text)),
        5 => drop(rt_serve::paths::check_relative(&text)),
        6 => drop(rt_serve::paths::check_name("run", &text)),
        _ => {
            let kind = tar::EntryType::new(rest.first().copied().unwrap_or(b'0'));
            drop(rt_serve::bundle::check_entry(kind, rest.get(1..).unwrap_or(&[])));
        }
    }
});
