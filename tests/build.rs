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
    /// Arguments after the sources (`-D` defines, libraries to link against).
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
    "tests/c/const_model.h",
    "tests/c/misbehave.h",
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
            name: "libfaulty_obs.so",
            sources: &["tests/c/faulty_obs.c"],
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
            name: "libfaulty_opt.so",
            sources: &[
                "tests/c/faulty_opt.c",
                "plugins/c-double-integrator/di_model.c",
            ],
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
        Lib {
            name: "libbare_di.so",
            sources: &["tests/c/bare_di.c"],
            link: vec![],
        },
        Lib {
            name: "libodd_model.so",
            sources: &["tests/c/odd_model.c"],
            link: vec![],
        },
        // One source, two libraries: each one's model instances carry its own masses.
        Lib {
            name: "libtagged_a.so",
            sources: &["tests/c/tagged_di.c"],
            link: vec!["-DTAGGED_MASS=2".to_string()],
        },
        Lib {
            name: "libtagged_b.so",
            sources: &["tests/c/tagged_di.c"],
            link: vec!["-DTAGGED_MASS=3".to_string()],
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

    let fmus = out.join("fmus");
    build_fmus(&compiler, &root, &out.join("fmu-build"), &fmus);

    println!("cargo:rustc-env=EMB_TEST_PLUGINS={}", plugins.display());
    println!("cargo:rustc-env=EMB_TEST_FMUS={}", fmus.display());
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

/// A test FMU: `tests/fmu/<dir>/<dir>.c` and its `modelDescription.xml`, zipped into
/// `<name>.fmu`, with edits to the description and defines for the C compiler (to make
/// the FMUs the error tests need).
struct Fmu {
    name: &'static str,
    dir: &'static str,
    /// `binaries/<platform>/`: `linux64` (FMI 2) or `x86_64-linux` (FMI 3); None: no binary.
    platform: Option<&'static str>,
    /// (from, to) replacements in modelDescription.xml.
    edits: &'static [(&'static str, &'static str)],
    defines: &'static [&'static str],
}

/// The test FMUs, written in this project (no third-party FMU can be fetched here).
const FMUS: &[Fmu] = &[
    Fmu { name: "di2", dir: "di2", platform: Some("linux64"), edits: &[], defines: &[] },
    Fmu {
        name: "di2_nobinary",
        dir: "di2",
        platform: None,
        edits: &[],
        defines: &[],
    },
    Fmu {
        name: "di2_cs_only",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[("<ModelExchange modelIdentifier=\"di2\"/>", "")],
        defines: &[],
    },
    Fmu {
        name: "di2_badguid",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[("guid=\"{5b1c3a7e-di2-0001}\"", "guid=\"{00000000-other}\"")],
        defines: &[],
    },
    Fmu {
        name: "di2_once",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[
            ("<ModelExchange modelIdentifier=\"di2\"/>", "<ModelExchange modelIdentifier=\"di2\" canBeInstantiatedOnlyOncePerProcess=\"true\"/>"),
            ("canHandleVariableCommunicationStepSize=\"true\"", "canHandleVariableCommunicationStepSize=\"true\" canBeInstantiatedOnlyOncePerProcess=\"true\""),
        ],
        defines: &[],
    },
    Fmu {
        name: "bounce2",
        dir: "bounce2",
        platform: Some("linux64"),
        edits: &[],
        defines: &[],
    },
    Fmu {
        name: "lin3",
        dir: "lin3",
        platform: Some("x86_64-linux"),
        edits: &[],
        defines: &[],
    },
    Fmu {
        name: "di2_neither",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[
            ("<ModelExchange modelIdentifier=\"di2\"/>", ""),
            ("<CoSimulation modelIdentifier=\"di2\" canHandleVariableCommunicationStepSize=\"true\"/>", ""),
        ],
        defines: &[],
    },
    Fmu {
        name: "di2_time_event",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[],
        defines: &["-DTEST_TIME_EVENT"],
    },
    Fmu {
        name: "di2_step_event",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[],
        defines: &["-DTEST_STEP_EVENT"],
    },
    Fmu {
        name: "lin3_events",
        dir: "lin3",
        platform: Some("x86_64-linux"),
        edits: &[
            ("<ModelExchange modelIdentifier=\"lin3\"/>", "<ModelExchange modelIdentifier=\"lin3\" needsCompletedIntegratorStep=\"true\"/>"),
            ("<Float64 name=\"gain\"", "<Float64 name=\"z\" valueReference=\"9\" causality=\"local\" variability=\"continuous\"/>\n    <Float64 name=\"gain\""),
            ("<ContinuousStateDerivative valueReference=\"3\"/>", "<ContinuousStateDerivative valueReference=\"3\"/>\n    <EventIndicator valueReference=\"9\"/>"),
        ],
        defines: &["-DTEST_EVENTS"],
    },
    Fmu {
        name: "lin3_step_event",
        dir: "lin3",
        platform: Some("x86_64-linux"),
        edits: &[
            ("<ModelExchange modelIdentifier=\"lin3\"/>", "<ModelExchange modelIdentifier=\"lin3\" needsCompletedIntegratorStep=\"true\"/>"),
            ("<CoSimulation modelIdentifier=\"lin3\"/>\n", ""),
            ("<Float64 name=\"gain\"", "<Float64 name=\"origin\" valueReference=\"10\" causality=\"local\" variability=\"discrete\">\n      <Dimension valueReference=\"1\"/>\n    </Float64>\n    <Float64 name=\"gain\""),
        ],
        defines: &["-DTEST_STEP_EVENT"],
    },
    Fmu {
        name: "lin3_quiet_failure",
        dir: "lin3",
        platform: Some("x86_64-linux"),
        edits: &[],
        defines: &["-DTEST_QUIET_FAILURE"],
    },
    // Every optional attribute of the schema on every variable type, and every type
    // definition (tests/fmu/attrs/).
    Fmu {
        name: "lin3_attrs",
        dir: "lin3",
        platform: Some("x86_64-linux"),
        edits: &[
            ("description=\"Linear", concat!(include_str!("fmu/attrs/model_attrs.txt"), "description=\"Linear")),
            ("  <DefaultExperiment", concat!(include_str!("fmu/attrs/fmi3_types.xml"), "  <DefaultExperiment")),
            ("  </ModelVariables>", concat!(include_str!("fmu/attrs/fmi3_variables.xml"), "  </ModelVariables>")),
        ],
        defines: &[],
    },
    Fmu {
        name: "di2_attrs",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[
            ("description=\"Double", concat!(include_str!("fmu/attrs/model_attrs.txt"), "description=\"Double")),
            ("  <DefaultExperiment", concat!(include_str!("fmu/attrs/fmi2_types.xml"), "  <DefaultExperiment")),
            ("  </ModelVariables>", concat!(include_str!("fmu/attrs/fmi2_variables.xml"), "  </ModelVariables>")),
        ],
        defines: &[],
    },
    Fmu {
        name: "di2_nodostep",
        dir: "di2",
        platform: Some("linux64"),
        edits: &[],
        defines: &["-DTEST_NO_DOSTEP"],
    },
];

/// Builds every test FMU into `dir`: compiles its binary in `work`, zips it with its
/// description.
fn build_fmus(compiler: &cc::Tool, root: &Path, work: &Path, dir: &Path) {
    use std::io::Write;
    for d in [work, dir] {
        fs::create_dir_all(d).unwrap_or_else(|e| panic!("cannot create {}: {e}", d.display()));
    }
    let src = root.join("tests/fmu");
    rerun_if_changed(&src.join("fmi2_common.h"));
    for fmu in FMUS {
        let xml_path = src.join(fmu.dir).join("modelDescription.xml");
        rerun_if_changed(&xml_path);
        let mut xml = fs::read_to_string(&xml_path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", xml_path.display()));
        for (from, to) in fmu.edits {
            assert!(xml.contains(from), "{}: no {from:?} to edit", fmu.name);
            xml = xml.replace(from, to);
        }
        let so = format!("{}.so", fmu.dir);
        let lib_dir = work.join(fmu.name);
        fs::create_dir_all(&lib_dir).expect("create the FMU's build folder");
        let c = format!("tests/fmu/{0}/{0}.c", fmu.dir);
        let lib = Lib {
            name: Box::leak(so.clone().into_boxed_str()),
            sources: Box::leak(vec![&*Box::leak(c.into_boxed_str())].into_boxed_slice()),
            link: fmu
                .defines
                .iter()
                .map(|d| d.to_string())
                .chain(["-fvisibility=hidden".to_string(), "-lm".to_string()])
                .collect(),
        };
        build(compiler, root, std::slice::from_ref(&src), &lib, &lib_dir);
        let path = dir.join(format!("{}.fmu", fmu.name));
        let file = fs::File::create(&path)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        zip.start_file("modelDescription.xml", opts).expect("zip");
        zip.write_all(xml.as_bytes()).expect("zip");
        if let Some(platform) = fmu.platform {
            let bin = fs::read(lib_dir.join(&so)).expect("the FMU's binary");
            zip.start_file(format!("binaries/{platform}/{so}"), opts)
                .expect("zip");
            zip.write_all(&bin).expect("zip");
        }
        zip.finish().expect("zip");
    }
}

fn rerun_if_changed(path: &Path) {
    println!("cargo:rerun-if-changed={}", path.display());
}
