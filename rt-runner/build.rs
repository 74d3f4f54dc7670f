//! Build script: compiles the built-in no-op plugins of `rt-runner bench` (`c/trivial.c`, one
//! library implementing all four EMBOCON interfaces) into `$OUT_DIR/libnoop.so`, which the
//! binary embeds (`rt_runner::bench::NOOP_LIBRARY`).

use std::env;
use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let include = manifest
        .parent()
        .expect("rt-runner lies inside the repository")
        .join("include");
    let source = manifest.join("c").join("trivial.c");
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR")).join("libnoop.so");
    println!("cargo:rerun-if-changed={}", source.display());
    println!("cargo:rerun-if-changed={}", include.display());

    let mut cmd = cc::Build::new()
        .extra_warnings(false)
        .get_compiler()
        .to_command();
    cmd.args(["-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Werror"])
        .arg(format!("-I{}", include.display()))
        .arg(&source)
        .arg("-o")
        .arg(&out);
    let status = cmd
        .status()
        .unwrap_or_else(|e| panic!("cannot run the C compiler ({cmd:?}): {e}"));
    assert!(
        status.success(),
        "compiling {} failed ({status}): {cmd:?}",
        source.display()
    );
}
