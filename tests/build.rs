//! Build script of the integration tests: compiles the C plugins that the
//! tests load (the double-integrator example set and the test-only plugins
//! in `tests/c/`) into `$OUT_DIR/plugins/`, and tells the tests where they
//! are through the compile-time variable `EMB_TEST_PLUGINS`.

use std::env;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One shared library to build: its file name, sources and extra link arguments.
struct Lib {
    name: &'static str,
    sources: &'static [&'static str],
    /// Arguments after the sources (libraries to link against).
    link: Vec<String>,
}

/// Flags for every library, after the cc crate's own.
const FLAGS: &[&str] = &[
    "-shared",
    "-fPIC",
    "-std=c99",
    "-Wall",
    "-Werror",
    "-pedantic",
    "-O2",
];

/// Headers that every source may include; a change rebuilds everything.
const HEADERS: &[&str] = &[
    "include/EMBOCON_DataTypes.h",
    "include/EMBOCON_ModelInterface.h",
    "include/EMBOCON_OptimizerInterface.h",
    "include/EMBOCON_ObserverInterface.h",
    "include/EMBOCON_SimulationApplicationInterface.h",
    "plugins/c-double-integrator/di_common.h",
    "plugins/c-double-integrator/di_fault.h",
    "tests/c/pass_obs.h",
];

fn main() {
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let root = manifest
        .parent()
        .expect("tests/ lies inside the repository")
        .to_path_buf();
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    let plugins = out.join("plugins");
    // Link-time only: libunresolved_dep.so needs it, the plugin folder must not have it.
    let gone = out.join("gone-dep");
    for dir in [&plugins, &gone] {
        fs::create_dir_all(dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    }

    let compiler = cc::Build::new()
        .extra_warnings(false) // exactly the warning flags in FLAGS
        .get_compiler();

    let di = "plugins/c-double-integrator";
    let gone_arg = format!("-L{}", gone.display());
    let libs = [
        Lib {
            name: "libdi_model.so",
            sources: &["plugins/c-double-integrator/di_model.c"],
            link: vec![],
        },
        Lib {
            name: "libdi_opt.so",
            sources: &[
                "plugins/c-double-integrator/di_optimizer.c",
                "plugins/c-double-integrator/di_model.c",
            ],
            link: vec![],
        },
        Lib {
            name: "libdi_obs.so",
            sources: &[
                "plugins/c-double-integrator/di_observer.c",
                "plugins/c-double-integrator/di_model.c",
            ],
            link: vec![],
        },
        Lib {
            name: "libdi_sim.so",
            sources: &["plugins/c-double-integrator/di_simulation.c"],
            link: vec![],
        },
        Lib {
            name: "libmissing_required_obs.so",
            sources: &["tests/c/missing_required_obs.c"],
            link: vec![],
        },
        Lib {
            name: "libminimal_obs.so",
            sources: &["tests/c/minimal_obs.c"],
            link: vec![],
        },
        Lib {
            name: "libbadcount_obs.so",
            sources: &["tests/c/badcount_obs.c"],
            link: vec![],
        },
        Lib {
            name: "libbadcount_sim.so",
            sources: &["tests/c/badcount_sim.c"],
            link: vec![],
        },
        Lib {
            name: "libhuge_model.so",
            sources: &["tests/c/huge_model.c"],
            link: vec![],
        },
        Lib {
            name: "libbad_ctor.so",
            sources: &["tests/c/bad_ctor.c"],
            link: vec![],
        },
        Lib {
            name: "libzero_io.so",
            sources: &["tests/c/zero_io.c"],
            link: vec![],
        },
    ];

    for header in HEADERS {
        rerun_if_changed(&root.join(header));
    }
    let includes = [root.join("include"), root.join(di)];

    for lib in &libs {
        build(&compiler, &root, &includes, lib, &plugins);
    }

    // libunresolved_dep.so: DT_NEEDED on libgone_dep.so, which stays out of `plugins`.
    let dep = Lib {
        name: "libgone_dep.so",
        sources: &["tests/c/gone_dep.c"],
        link: vec![],
    };
    build(&compiler, &root, &includes, &dep, &gone);
    let unresolved = Lib {
        name: "libunresolved_dep.so",
        sources: &["tests/c/unresolved_dep.c"],
        link: vec![
            "-Wl,--no-as-needed".to_string(),
            gone_arg,
            "-lgone_dep".to_string(),
        ],
    };
    build(&compiler, &root, &includes, &unresolved, &plugins);

    println!("cargo:rustc-env=EMB_TEST_PLUGINS={}", plugins.display());
    println!("cargo:rerun-if-changed=build.rs");
}

/// Compiles `lib` into `dir`, failing the build with the compiler's output.
fn build(compiler: &cc::Tool, root: &Path, includes: &[PathBuf], lib: &Lib, dir: &Path) {
    let output = dir.join(lib.name);
    let mut cmd: Command = compiler.to_command();
    cmd.args(FLAGS);
    for include in includes {
        cmd.arg(format!("-I{}", include.display()));
    }
    for source in lib.sources {
        let path = root.join(source);
        rerun_if_changed(&path);
        cmd.arg(path);
    }
    cmd.args(&lib.link);
    cmd.arg("-o").arg(&output);
    let result = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler for {}: {e}", lib.name));
    if !result.status.success() {
        panic!(
            "building {} failed ({}):\n{:?}\n{}{}",
            lib.name,
            result.status,
            cmd,
            String::from_utf8_lossy(&result.stdout),
            String::from_utf8_lossy(&result.stderr)
        );
    }
}

fn rerun_if_changed(path: &Path) {
    println!("cargo:rerun-if-changed={}", path.display());
}
