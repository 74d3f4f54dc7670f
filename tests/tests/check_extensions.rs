//! The connection test and the optional extensions of `EMBOCON_Extensions.h`: a model's
//! `getOutputs` is reported as optional, and called and checked when the library exports
//! it (the crane model, the FMU adapter's model role); a model without it passes as before.

mod common;

use std::ffi::OsString;
use std::path::Path;

use common::{artifact, plugin, run_in, TempDir};

fn check_model(lib: &Path, env: &[(&str, &str)]) -> String {
    let dir = TempDir::new("check-ext");
    let args: Vec<OsString> = vec!["check".into(), "--model".into(), lib.into()];
    let r = run_in(dir.path(), &args, env);
    r.expect_code(0);
    r.stdout.clone()
}

fn line<'a>(out: &'a str, start: &str) -> &'a str {
    out.lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starting {start:?} in\n{out}"))
}

#[test]
fn get_outputs_is_tested_when_exported() {
    let out = check_model(&artifact("libcrane_model.so"), &[]);
    let l = line(&out, "** getOutputs (extension)");
    assert!(l.ends_with("passed (y = [0.0, 0.5, 0.0]) **"), "{l}");
    assert!(out.contains("rule checks: 5 passed, 0 failed"), "{out}");
}

#[test]
fn get_outputs_of_the_fmu_adapter_is_tested() {
    let fmu = Path::new(env!("EMB_TEST_FMUS")).join("vanderpol.fmu");
    let fmu = fmu.to_str().unwrap();
    let out = check_model(
        &artifact("libembocon_fmu.so"),
        &[("EMBOCON_FMU_MODEL", fmu)],
    );
    let l = line(&out, "** getOutputs (extension)");
    assert!(l.ends_with("passed (y = [2.0]) **"), "{l}");
}

#[test]
fn a_model_without_get_outputs_is_told_it_is_optional() {
    let out = check_model(&plugin("libdi_model.so"), &[]);
    assert!(
        out.lines()
            .any(|l| l == "**   getOutputs (extension, optional) is not exported"),
        "{out}"
    );
    assert!(!out.contains("** getOutputs (extension)  "), "{out}");
    assert!(out.contains("connection test passed"), "{out}");
}

/// GEMS's `-r` form sets no parameter: its trace names the defaults in force when the
/// plugin tells them (`get*ParameterDefaults`), and `default` when it does not.
#[test]
fn gems_r_traces_the_defaults_in_force() {
    let dir = TempDir::new("gems-defaults");
    let libs = [
        plugin("libdi_model.so"),
        artifact("libembocon_nmpc.so"),
        plugin("libdi_obs.so"),
        plugin("libdi_sim.so"),
    ];
    run_in(dir.path(), &common::gems_args(&libs, "3"), &[]).expect_code(0);
    let trace = std::fs::read_to_string(dir.join("GEMSTrace.log")).unwrap();
    let comments: Vec<&str> = trace.lines().filter(|l| l.starts_with("# ")).collect();
    for want in [
        "# optimizer parameter horizon=20",
        "# optimizer parameter sample_time_s=0.02",
        "# optimizer parameter r.force=1",
    ] {
        assert!(comments.contains(&want), "no {want:?} in {comments:#?}");
    }
    // the C double integrator's optimizer has no defaults extension
    let libs = [
        plugin("libdi_model.so"),
        plugin("libdi_opt.so"),
        plugin("libdi_obs.so"),
        plugin("libdi_sim.so"),
    ];
    let dir = TempDir::new("gems-no-defaults");
    run_in(dir.path(), &common::gems_args(&libs, "3"), &[]).expect_code(0);
    let trace = std::fs::read_to_string(dir.join("GEMSTrace.log")).unwrap();
    for want in [
        "# optimizer parameter kp=default",
        "# optimizer parameter kd=default",
    ] {
        assert!(trace.lines().any(|l| l == want), "no {want:?} in\n{trace}");
    }
}
