//! The C side of the plugin ABI, checked without loading anything:
//!
//! - every C source of the repository compiles against `include/` as strict C99;
//! - every header compiles on its own and together, as C99 and as C++, and
//!   declares each interface function with exactly the signature of the
//!   specification (a wrong parameter type is a compile error here);
//! - a GEMS-era-style source compiles unchanged as C99 and as C++, with C linkage;
//! - the built plugin libraries export the symbols of their interfaces
//!   (`nm -D --defined-only`), and the test-only libraries miss exactly what they
//!   claim to miss;
//! - the double-integrator sources, linked into a small C driver without dlopen,
//!   compute what their README says (trajectory, names, details, clones), match
//!   the GEMS 0.32 trace rows of `tests/fixtures/gems-0.32`, and obey `EMB_FAULT`.

mod common;

use std::collections::BTreeSet;
use std::fs;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::thread;
use std::time::{Duration, Instant};

use common::{di_gems_trajectory, output, output_ok, plugin, DiStep};

/// One C function of an interface: name, return type, parameter list.
type Sig = (&'static str, &'static str, &'static str);

const NAME_PARAMS_MODEL: &str = "emb_model, int, char *, size_t, size_t *";
const NAME_PARAMS_OPT: &str = "emb_optimizer, int, char *, size_t, size_t *";
const NAME_PARAMS_OBS: &str = "emb_observer, int, char *, size_t, size_t *";

/// The 15 functions of the Model interface (specification 5.2).
const MODEL: &[Sig] = &[
    ("createModel", "emb_model", "void"),
    ("freeModel", "void", "emb_model"),
    ("getParameterCount", "emb_size_type", "emb_model"),
    ("getStateCount", "emb_size_type", "emb_model"),
    ("getInputCount", "emb_size_type", "emb_model"),
    ("getOutputCount", "emb_size_type", "emb_model"),
    ("getStateType", "int", "emb_model, int *"),
    ("setParameter", "int", "emb_model, const double *"),
    ("getInitialInputs", "int", "emb_model, double *"),
    (
        "getInitialState",
        "int",
        "emb_model, const double *, const double *, double *",
    ),
    (
        "getDerivatives",
        "int",
        "emb_model, const double *, const double *, double *, double *",
    ),
    ("getParameterName", "int", NAME_PARAMS_MODEL),
    ("getStateName", "int", NAME_PARAMS_MODEL),
    ("getInputName", "int", NAME_PARAMS_MODEL),
    ("getOutputName", "int", NAME_PARAMS_MODEL),
];

/// The 21 functions of the Optimizer interface (specification 5.3).
const OPTIMIZER: &[Sig] = &[
    ("createOptimizer", "emb_optimizer", "emb_model"),
    ("freeOptimizer", "void", "emb_optimizer"),
    ("initOptContext", "emb_opt_context", "emb_optimizer"),
    (
        "cloneOptContext",
        "emb_opt_context",
        "emb_optimizer, emb_opt_context",
    ),
    ("freeOptContext", "void", "emb_optimizer, emb_opt_context"),
    ("getOptModelParameterCount", "emb_size_type", "emb_optimizer"),
    ("getOptModelStateCount", "emb_size_type", "emb_optimizer"),
    ("getOptModelInputCount", "emb_size_type", "emb_optimizer"),
    ("getOptModelOutputCount", "emb_size_type", "emb_optimizer"),
    ("getOptModelStateType", "int", "emb_optimizer, int *"),
    (
        "setOptModelParameter",
        "int",
        "emb_optimizer, emb_opt_context, const double *, const int *",
    ),
    (
        "setOptModelParameterUncertainty",
        "int",
        "emb_optimizer, const int *, const double *, const double *, const double *",
    ),
    ("getOptParameterCount", "emb_size_type", "emb_optimizer"),
    (
        "setOptParameter",
        "int",
        "emb_optimizer, emb_opt_context, const double *",
    ),
    (
        "makeOptStep",
        "int",
        "emb_optimizer, emb_opt_context, const double *, const double *, double *",
    ),
    (
        "getOptStepDetails",
        "int",
        "emb_optimizer, emb_opt_context, emb_size_type, emb_size_type *, double *, double *, double *",
    ),
    ("getOptModelParameterName", "int", NAME_PARAMS_OPT),
    ("getOptModelStateName", "int", NAME_PARAMS_OPT),
    ("getOptModelInputName", "int", NAME_PARAMS_OPT),
    ("getOptModelOutputName", "int", NAME_PARAMS_OPT),
    ("getOptParameterName", "int", NAME_PARAMS_OPT),
];

/// The 21 functions of the Observer interface (specification 5.4).
const OBSERVER: &[Sig] = &[
    ("createObserver", "emb_observer", "emb_model"),
    ("freeObserver", "void", "emb_observer"),
    ("initObsContext", "emb_obs_context", "emb_observer"),
    (
        "cloneObsContext",
        "emb_obs_context",
        "emb_observer, emb_obs_context",
    ),
    ("freeObsContext", "void", "emb_observer, emb_obs_context"),
    ("getObsModelParameterCount", "emb_size_type", "emb_observer"),
    ("getObsModelStateCount", "emb_size_type", "emb_observer"),
    ("getObsModelInputCount", "emb_size_type", "emb_observer"),
    ("getObsModelOutputCount", "emb_size_type", "emb_observer"),
    ("getObsModelStateType", "int", "emb_observer, int *"),
    (
        "setObsModelParameter",
        "int",
        "emb_observer, emb_obs_context, const double *, const int *",
    ),
    (
        "setObsModelParameterUncertainty",
        "int",
        "emb_observer, const int *, const double *, const double *, const double *",
    ),
    ("getObsParameterCount", "emb_size_type", "emb_observer"),
    (
        "setObsParameter",
        "int",
        "emb_observer, emb_obs_context, const double *",
    ),
    (
        "makeObsStep",
        "int",
        "emb_observer, emb_obs_context, const double *, const double *, const double *, double *",
    ),
    (
        "getObsStepDetails",
        "int",
        "emb_observer, emb_obs_context, emb_size_type, emb_size_type *, double *, double *, double *",
    ),
    ("getObsModelParameterName", "int", NAME_PARAMS_OBS),
    ("getObsModelStateName", "int", NAME_PARAMS_OBS),
    ("getObsModelInputName", "int", NAME_PARAMS_OBS),
    ("getObsModelOutputName", "int", NAME_PARAMS_OBS),
    ("getObsParameterName", "int", NAME_PARAMS_OBS),
];

/// The 8 functions of the SimulationApplication interface (specification 5.5).
const SIMULATION: &[Sig] = &[
    ("createSimApp", "emb_simapp", "void"),
    ("freeSimApp", "void", "emb_simapp"),
    ("initSimApp", "void", "emb_simapp"),
    (
        "makeSimStep",
        "int",
        "emb_simapp, const double *, double *, double *",
    ),
    ("getSimParameterCount", "emb_size_type", "emb_simapp"),
    ("getSimStateCount", "emb_size_type", "emb_simapp"),
    ("getTrueStates", "int", "emb_simapp, double *"),
    ("getTrueParameters", "int", "emb_simapp, double *"),
];

/// The observer functions the cycle cannot do without (tests/c/README.md).
const OBSERVER_REQUIRED: &[&str] = &[
    "createObserver",
    "freeObserver",
    "initObsContext",
    "freeObsContext",
    "getObsModelParameterCount",
    "getObsModelStateCount",
    "getObsModelInputCount",
    "getObsModelOutputCount",
    "getObsParameterCount",
    "makeObsStep",
];

const HEADERS: &[&str] = &[
    "EMBOCON_DataTypes.h",
    "EMBOCON_ModelInterface.h",
    "EMBOCON_OptimizerInterface.h",
    "EMBOCON_ObserverInterface.h",
    "EMBOCON_SimulationApplicationInterface.h",
];

const DI_SOURCES: &[&str] = &[
    "di_model.c",
    "di_optimizer.c",
    "di_observer.c",
    "di_simulation.c",
];

// ---------------------------------------------------------------------------
// Helpers

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lies inside the repository")
        .to_path_buf()
}

fn include_dir() -> PathBuf {
    repo().join("include")
}

fn di_dir() -> PathBuf {
    repo().join("plugins/c-double-integrator")
}

/// A scratch folder for this test file, below cargo's per-target temp dir.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("headers")
        .join(name);
    fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

fn names(sigs: &[Sig]) -> Vec<&'static str> {
    sigs.iter().map(|s| s.0).collect()
}

/// `gcc -std=c99 -Wall -Werror -pedantic -c` of one file against include/.
fn gcc_c99(source: &Path, object: &Path) -> Command {
    let mut cmd = Command::new("gcc");
    cmd.args(["-std=c99", "-Wall", "-Werror", "-pedantic", "-c"])
        .arg(format!("-I{}", include_dir().display()))
        .arg(source)
        .arg("-o")
        .arg(object);
    cmd
}

/// `g++ -x c++ -Wall -Werror -pedantic -c` of one file against include/.
fn gxx(source: &Path, object: &Path) -> Command {
    let mut cmd = Command::new("g++");
    cmd.args(["-x", "c++", "-Wall", "-Werror", "-pedantic", "-c"])
        .arg(format!("-I{}", include_dir().display()))
        .arg(source)
        .arg("-o")
        .arg(object);
    cmd
}

/// The `.c` files of a folder, sorted.
fn c_sources(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "c"))
        .collect();
    files.sort();
    files
}

/// Text symbols (`T`) a shared library defines in its dynamic symbol table.
fn exported(lib: &str) -> BTreeSet<String> {
    let path = plugin(lib);
    assert!(path.is_file(), "{} was not built", path.display());
    let out = output_ok(
        Command::new("nm").args(["-D", "--defined-only"]).arg(&path),
        "nm",
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| {
            let fields: Vec<&str> = line.split_whitespace().collect();
            match fields.as_slice() {
                [_, "T", name] => Some((*name).to_string()),
                _ => None,
            }
        })
        .collect()
}

fn assert_exports_all(lib: &str, want: &[&str]) {
    let have = exported(lib);
    let missing: Vec<&&str> = want.iter().filter(|n| !have.contains(**n)).collect();
    assert!(
        missing.is_empty(),
        "{lib} does not export {missing:?}; it exports {have:?}"
    );
}

// ---------------------------------------------------------------------------
// (a) every C source compiles against include/

#[test]
fn every_c_source_compiles_against_the_headers_as_strict_c99() {
    let out_dir = scratch("sources");
    let mut sources = c_sources(&di_dir());
    let di_count = sources.len();
    sources.extend(c_sources(&repo().join("tests/c")));
    for name in DI_SOURCES {
        assert!(
            sources.iter().any(|p| p.ends_with(name)),
            "{name} is missing from plugins/c-double-integrator"
        );
    }
    assert_eq!(
        di_count,
        DI_SOURCES.len(),
        "unexpected sources in the DI folder"
    );
    assert!(
        sources.len() > di_count + 8,
        "tests/c has fewer sources than expected"
    );
    for source in &sources {
        let stem = source.file_stem().expect("file name").to_string_lossy();
        let object = out_dir.join(format!("{stem}.o"));
        output_ok(
            &mut gcc_c99(source, &object),
            &format!("compiling {}", source.display()),
        );
        assert!(object.is_file(), "no object for {}", source.display());
    }
}

// Headers: alone, twice, together; C99 and C++; exact signatures.

#[test]
fn each_header_compiles_alone_and_twice_as_c99_and_cxx() {
    let dir = scratch("alone");
    for header in HEADERS {
        let stem = header.trim_end_matches(".h");
        let source = dir.join(format!("{stem}.c"));
        // Twice: the include guards must make the second inclusion empty.
        fs::write(
            &source,
            format!(
                "#include \"{header}\"\n#include \"{header}\"\nint embocon_unit_is_not_empty;\n"
            ),
        )
        .expect("write test source");
        output_ok(
            &mut gcc_c99(&source, &dir.join(format!("{stem}.c.o"))),
            &format!("C99 with {header}"),
        );
        output_ok(
            &mut gxx(&source, &dir.join(format!("{stem}.cxx.o"))),
            &format!("C++ with {header}"),
        );
    }
}

/// A C file that assigns every interface function to a pointer of exactly the
/// specified type: any difference in a return or parameter type does not compile.
fn signature_check_source() -> String {
    let mut src = String::new();
    for header in HEADERS {
        src.push_str(&format!("#include \"{header}\"\n"));
    }
    src.push_str("\nvoid embocon_signature_check(void);\nvoid embocon_signature_check(void)\n{\n");
    for (i, (name, ret, params)) in MODEL
        .iter()
        .chain(OPTIMIZER)
        .chain(OBSERVER)
        .chain(SIMULATION)
        .enumerate()
    {
        src.push_str(&format!(
            "    {ret} (*p{i})({params}) = {name};\n    (void)p{i};\n"
        ));
    }
    src.push_str("}\n");
    src
}

#[test]
fn headers_declare_every_function_with_the_specified_signature() {
    assert_eq!(MODEL.len(), 15);
    assert_eq!(OPTIMIZER.len(), 21);
    assert_eq!(OBSERVER.len(), 21);
    assert_eq!(SIMULATION.len(), 8);
    let dir = scratch("signatures");
    let source = dir.join("signatures.c");
    fs::write(&source, signature_check_source()).expect("write test source");
    output_ok(
        &mut gcc_c99(&source, &dir.join("c.o")),
        "C99 signature check",
    );
    output_ok(&mut gxx(&source, &dir.join("cxx.o")), "C++ signature check");

    // The check has teeth: one wrong parameter type must fail to compile.
    let wrong = signature_check_source().replace(
        "int (*p7)(emb_model, const double *) = setParameter;",
        "int (*p7)(emb_model, float *) = setParameter;",
    );
    assert_ne!(
        wrong,
        signature_check_source(),
        "the replacement must apply"
    );
    let bad = dir.join("wrong.c");
    fs::write(&bad, wrong).expect("write test source");
    let out = output(&mut gcc_c99(&bad, &dir.join("wrong.o")));
    assert!(
        !out.status.success(),
        "a wrong signature compiled: the check proves nothing"
    );
}

#[test]
fn headers_keep_gems_era_conventions() {
    let read = |h: &str| {
        fs::read_to_string(include_dir().join(h)).unwrap_or_else(|e| panic!("read {h}: {e}"))
    };
    let types = read("EMBOCON_DataTypes.h");
    for decl in [
        "typedef unsigned int emb_size_type;",
        "typedef void *emb_handle;",
        "typedef emb_handle emb_model;",
        "typedef emb_handle emb_optimizer;",
        "typedef emb_handle emb_opt_context;",
        "typedef emb_handle emb_observer;",
        "typedef emb_handle emb_obs_context;",
        "typedef emb_handle emb_simapp;",
        "#include <stddef.h>",
    ] {
        assert!(types.contains(decl), "EMBOCON_DataTypes.h lacks `{decl}`");
    }
    // Empty parentheses, as GEMS-era sources define them.
    assert!(read("EMBOCON_ModelInterface.h").contains("emb_model createModel();"));
    assert!(read("EMBOCON_SimulationApplicationInterface.h").contains("emb_simapp createSimApp();"));
    for header in HEADERS {
        let text = read(header);
        assert!(
            text.contains("#ifndef EMBOCON_"),
            "{header}: no include guard"
        );
        assert!(text.contains("extern \"C\" {"), "{header}: no extern \"C\"");
        assert!(
            text.contains("#include <stddef.h>"),
            "{header}: no stddef.h"
        );
    }
    // "Not available" is documented where the specification defines it.
    for (header, function) in [
        ("EMBOCON_SimulationApplicationInterface.h", "getTrueStates"),
        (
            "EMBOCON_SimulationApplicationInterface.h",
            "getTrueParameters",
        ),
        ("EMBOCON_OptimizerInterface.h", "getOptStepDetails"),
        ("EMBOCON_ObserverInterface.h", "getObsStepDetails"),
    ] {
        let text = read(header);
        let at = text
            .find(&format!("int {function}("))
            .unwrap_or_else(|| panic!("{header} does not declare {function}"));
        let comment = &text[text[..at].rfind("/*").expect("a comment before it")..at];
        assert!(
            comment.contains("1 if") && comment.contains("not available"),
            "{header}: the comment of {function} does not document 1 = not available"
        );
    }
}

// ---------------------------------------------------------------------------
// (b) a GEMS-era source compiles unchanged, as C99 and as C++

#[test]
fn gems_era_fixture_compiles_unchanged_as_c99_and_as_cxx_with_c_linkage() {
    let dir = scratch("gems-era");
    let fixture = repo().join("tests/c/gems_era_fixture.c");
    let text = fs::read_to_string(&fixture).expect("read the fixture");
    assert!(
        text.contains("emb_model createModel()\n"),
        "the fixture must use ()"
    );
    assert!(
        !text.contains("#include <stdlib.h>"),
        "the fixture must rely on the headers"
    );

    let c_obj = dir.join("fixture.c.o");
    output_ok(&mut gcc_c99(&fixture, &c_obj), "C99 build of the fixture");
    let cxx_obj = dir.join("fixture.cxx.o");
    output_ok(&mut gxx(&fixture, &cxx_obj), "C++ build of the fixture");

    // Built as C++, the definitions still have C names (extern "C" in the headers).
    let out = output_ok(Command::new("nm").arg("--defined-only").arg(&cxx_obj), "nm");
    let symbols = String::from_utf8_lossy(&out.stdout);
    let defined: BTreeSet<&str> = symbols
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2))
        .collect();
    for name in [
        "createModel",
        "freeModel",
        "getStateCount",
        "getStateName",
        "createOptimizer",
        "makeOptStep",
        "getOptStepDetails",
        "createObserver",
        "createSimApp",
        "getTrueStates",
        "testfct",
    ] {
        assert!(
            defined.contains(name),
            "C++ object lacks the C symbol {name}: {defined:?}"
        );
    }
    assert!(
        !defined.iter().any(|s| s.starts_with("_Z")),
        "an interface function got C++ linkage: {defined:?}"
    );
}

// ---------------------------------------------------------------------------
// (c) the built libraries export their interfaces

#[test]
fn double_integrator_libraries_export_their_whole_interface() {
    assert_exports_all("libdi_model.so", &names(MODEL));
    assert_exports_all("libdi_opt.so", &names(OPTIMIZER));
    assert_exports_all("libdi_obs.so", &names(OBSERVER));
    assert_exports_all("libdi_sim.so", &names(SIMULATION));
    // GEMS-era style: the optimizer and the observer carry their own model copy.
    assert_exports_all("libdi_opt.so", &names(MODEL));
    assert_exports_all("libdi_obs.so", &names(MODEL));
    // The fault-injection and helper code adds no exported function.
    let sim = exported("libdi_sim.so");
    assert_eq!(
        sim.len(),
        SIMULATION.len(),
        "libdi_sim.so exports extra symbols: {sim:?}"
    );
    let model = exported("libdi_model.so");
    assert_eq!(
        model.len(),
        MODEL.len(),
        "libdi_model.so exports extra symbols: {model:?}"
    );
}

#[test]
fn test_plugins_export_exactly_what_they_claim() {
    // Missing exactly the required makeObsStep.
    let missing = exported("libmissing_required_obs.so");
    let all_but_step: Vec<&str> = names(OBSERVER)
        .into_iter()
        .filter(|n| *n != "makeObsStep")
        .collect();
    assert_exports_all("libmissing_required_obs.so", &all_but_step);
    assert!(!missing.contains("makeObsStep"));

    // Only the required observer functions, none of the optional ones.
    let minimal = exported("libminimal_obs.so");
    let want: BTreeSet<String> = OBSERVER_REQUIRED.iter().map(|s| s.to_string()).collect();
    assert_eq!(
        minimal, want,
        "libminimal_obs.so must export only the required set"
    );

    assert_exports_all("libbadcount_obs.so", &names(OBSERVER));
    assert_exports_all("libbadcount_sim.so", &names(SIMULATION));
    assert_exports_all("libhuge_model.so", &names(MODEL));
    // One library for all four roles, with zero outputs.
    for sigs in [MODEL, OPTIMIZER, OBSERVER, SIMULATION] {
        assert_exports_all("libzero_io.so", &names(sigs));
    }
}

#[test]
fn unresolved_dep_needs_a_library_that_is_not_there() {
    let lib = plugin("libunresolved_dep.so");
    let out = output_ok(Command::new("readelf").arg("-d").arg(&lib), "readelf");
    let dynamic = String::from_utf8_lossy(&out.stdout);
    assert!(
        dynamic
            .lines()
            .any(|l| l.contains("(NEEDED)") && l.contains("[libgone_dep.so]")),
        "libunresolved_dep.so has no DT_NEEDED on libgone_dep.so:\n{dynamic}"
    );
    assert!(
        !dynamic.contains("RPATH") && !dynamic.contains("RUNPATH"),
        "a run path could let the loader find the dependency"
    );
    assert!(
        !plugin("libgone_dep.so").exists(),
        "libgone_dep.so must not be in the plugin folder"
    );
    assert_exports_all("libunresolved_dep.so", &names(MODEL));
}

// ---------------------------------------------------------------------------
// The double-integrator sources, linked into a C driver (no dlopen)

/// Builds tests/c/di_driver.c with the four DI sources, once per test run.
fn driver() -> &'static Path {
    static DRIVER: OnceLock<PathBuf> = OnceLock::new();
    DRIVER.get_or_init(|| {
        let exe = scratch("driver").join("di_driver");
        let mut cmd = Command::new("gcc");
        cmd.args(["-std=c99", "-Wall", "-Werror", "-pedantic", "-O2"])
            .arg(format!("-I{}", include_dir().display()))
            .arg(format!("-I{}", di_dir().display()))
            .arg(repo().join("tests/c/di_driver.c"));
        for source in DI_SOURCES {
            cmd.arg(di_dir().join(source));
        }
        cmd.arg("-o").arg(&exe);
        output_ok(&mut cmd, "building the DI driver");
        exe
    })
}

/// Runs the driver with EMB_FAULT set to `fault` (None: unset).
fn drive(args: &[&str], fault: Option<&str>) -> Output {
    let mut cmd = Command::new(driver());
    cmd.args(args).env_remove("EMB_FAULT");
    if let Some(value) = fault {
        cmd.env("EMB_FAULT", value);
    }
    output(&mut cmd)
}

fn stdout_of(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Parses a `%.17g` double, including glibc's `nan`, `-nan`, `inf`, `-inf`.
fn parse_f64(s: &str) -> f64 {
    match s {
        "nan" | "-nan" => f64::NAN,
        "inf" => f64::INFINITY,
        "-inf" => f64::NEG_INFINITY,
        _ => s
            .parse()
            .unwrap_or_else(|e| panic!("not a number: {s:?}: {e}")),
    }
}

/// One trace row: x0 x1 y0 y1 u p.
type Row = [f64; 6];

/// The `row` lines of a `gems` run, checked to be numbered 0, 1, 2, ...
fn rows(stdout: &str) -> Vec<Row> {
    stdout
        .lines()
        .filter(|l| l.starts_with("row "))
        .enumerate()
        .map(|(k, line)| {
            let f: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(f.len(), 8, "bad row: {line}");
            assert_eq!(f[1], k.to_string(), "rows out of order: {line}");
            let mut row = [0.0; 6];
            for (slot, text) in row.iter_mut().zip(&f[2..]) {
                *slot = parse_f64(text);
            }
            row
        })
        .collect()
}

/// The expected GEMS-order trajectory, computed from the README's equations
/// (see [`di_gems_trajectory`]): x0 x1 y0 y1 u p per step.
fn expected_rows(steps: usize) -> Vec<Row> {
    di_gems_trajectory(steps)
        .iter()
        .map(DiStep::values)
        .collect()
}

fn assert_rows_bitwise(got: &[Row], want: &[Row]) {
    assert_eq!(got.len(), want.len(), "row count");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        for c in 0..6 {
            assert_eq!(
                g[c].to_bits(),
                w[c].to_bits(),
                "row {k} column {c}: {} != {}",
                g[c],
                w[c]
            );
        }
    }
}

#[test]
fn di_set_gives_the_independent_trajectory_bit_for_bit() {
    let out = drive(&["gems", "500"], None);
    assert!(out.status.success(), "driver failed: {out:?}");
    assert!(out.stderr.is_empty(), "unexpected stderr: {out:?}");
    assert_rows_bitwise(&rows(&stdout_of(&out)), &expected_rows(500));
}

#[test]
fn di_set_reproduces_the_gems_trace_rows_of_the_fixture() {
    // The data rows of GEMS 0.32's trace (tests/fixtures/gems-0.32/README.md): the step,
    // then x, y, u, p rounded to 5 decimals.
    let gems: Vec<Row> = include_str!("../fixtures/gems-0.32/di-r-3-steps.excerpt")
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .map(|l| {
            let v: Vec<f64> = l
                .split_terminator('\t')
                .skip(1)
                .map(|f| f.parse().expect("a number"))
                .collect();
            v.try_into().expect("six values")
        })
        .collect();
    assert_eq!(gems.len(), 3, "the fixture's rows");
    let out = drive(&["gems", "3"], None);
    assert!(out.status.success(), "driver failed: {out:?}");
    let got = rows(&stdout_of(&out));
    assert_eq!(got.len(), 3);
    for (k, (g, w)) in got.iter().zip(&gems).enumerate() {
        for c in 0..6 {
            let rounded = (g[c] * 1e5).round() / 1e5;
            assert!(
                (rounded - w[c]).abs() < 1e-12,
                "row {k} column {c}: {} rounds to {rounded}, GEMS wrote {}",
                g[c],
                w[c]
            );
        }
    }
}

/// Expected names of each name function ([] where there are none).
fn expected_names(function: &str) -> &'static [&'static str] {
    match function {
        "getParameterName" | "getOptModelParameterName" | "getObsModelParameterName" => &["mass"],
        "getStateName" | "getOptModelStateName" | "getObsModelStateName" => &["pos", "vel"],
        "getInputName" | "getOptModelInputName" | "getObsModelInputName" => &["force"],
        "getOutputName" | "getOptModelOutputName" | "getObsModelOutputName" => {
            &["pos_meas", "vel_meas"]
        }
        "getOptParameterName" => &["kp", "kd"],
        "getObsParameterName" => &[],
        other => panic!("unknown name function {other}"),
    }
}

#[test]
fn name_functions_follow_specification_5_2() {
    let out = drive(&["names"], None);
    assert!(out.status.success(), "driver failed: {out:?}");
    let text = stdout_of(&out);
    let mut checked = BTreeSet::new();
    let mut lines = 0;
    for line in text.lines().filter(|l| l.starts_with("name ")) {
        lines += 1;
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f.len(), 7, "bad line: {line}");
        let (function, idx, maxlen) = (
            f[1],
            f[2].parse::<i64>().unwrap(),
            f[3].parse::<usize>().unwrap(),
        );
        let (rc, reqlen) = (f[4].parse::<i64>().unwrap(), f[5].parse::<usize>().unwrap());
        let buf: Vec<u8> = (0..16)
            .map(|i| u8::from_str_radix(&f[6][2 * i..2 * i + 2], 16).unwrap())
            .collect();
        checked.insert(function.to_string());
        let table = expected_names(function);
        let valid = idx >= 0 && (idx as usize) < table.len();
        if !valid {
            assert_ne!(rc, 0, "{line}: an index out of range must fail");
            assert_eq!(reqlen, 999, "{line}: reqlen touched on failure");
            assert!(
                buf.iter().all(|b| *b == b'#'),
                "{line}: buffer touched on failure"
            );
            continue;
        }
        let name = table[idx as usize].as_bytes();
        assert_eq!(rc, 0, "{line}");
        assert_eq!(reqlen, name.len() + 1, "{line}: reqlen is strlen + 1");
        let mut want = vec![b'#'; 16];
        if maxlen > 0 {
            let n = name.len().min(maxlen - 1);
            want[..n].copy_from_slice(&name[..n]);
            want[n] = 0;
        }
        assert_eq!(buf, want, "{line}: buffer contents");
    }
    assert_eq!(
        checked.len(),
        14,
        "all 14 name functions probed: {checked:?}"
    );
    assert_eq!(lines, 14 * 16);
    // A NULL reqlen is allowed.
    for line in text.lines().filter(|l| l.starts_with("namenullreqlen ")) {
        let f: Vec<&str> = line.split_whitespace().collect();
        let want = if f[1] == "getObsParameterName" {
            "3"
        } else {
            "0"
        };
        assert_eq!(f[2], want, "{line}");
    }
}

#[test]
fn di_counts_parameters_details_and_clones_are_as_documented() {
    let out = drive(&["details"], None);
    assert!(out.status.success(), "driver failed: {out:?}");
    let text = stdout_of(&out);
    let get = |key: &str| -> Vec<String> {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(key))
            .unwrap_or_else(|| panic!("no line {key} in:\n{text}"));
        line.split_whitespace()
            .skip(1)
            .map(str::to_string)
            .collect()
    };
    let nums = |key: &str| -> Vec<f64> { get(key).iter().map(|s| parse_f64(s)).collect() };

    // np nx nu ny n(opt/obs)p
    assert_eq!(get("optcounts"), ["1", "2", "1", "2", "2"]);
    assert_eq!(get("obscounts"), ["1", "2", "1", "2", "0"]);
    assert_eq!(get("modelcounts"), ["1", "2", "1", "2"]);
    assert_eq!(get("simcounts"), ["1", "2"]);
    assert_eq!(get("optstatetype"), ["0", "0", "0"]);
    assert_eq!(get("obsstatetype"), ["0", "0", "0"]);
    assert_eq!(get("statetype"), ["0", "0", "0"]);

    // Before a step the details hold u0 = [0] and x0 = y0 = [1, 0].
    assert_eq!(nums("optdetails0"), [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
    // u = -(2 * 0.5 + 3 * -0.25) = -0.25
    assert_eq!(nums("optstep1"), [0.0, -0.25]);
    // predHor 3, actHor 1: only row 0 written (u[1] stays 0); y = x.
    assert_eq!(
        nums("optdetails1"),
        [0.0, 1.0, -0.25, 0.0, 0.5, -0.25, 0.5, -0.25]
    );
    // predHor 0: actHor still written, nothing else.
    assert_eq!(nums("optdetailsH0"), [0.0, 1.0, 42.0]);
    assert_ne!(nums("optdetailsnullact")[0], 0.0, "actHor NULL is an error");
    let u_clone = -(2.0 * 0.1 + 3.0 * 0.2);
    assert_eq!(nums("optclonestep"), [0.0, 0.0, u_clone, u_clone]);
    assert_eq!(get("optclonedetails"), ["0", "0", "1"]);
    assert_eq!(nums("optcloneindependent"), [u_clone, 0.1, 0.2]);
    assert_eq!(get("setoptparam"), ["0"]);
    // kp = 1, kd = 0.5 at x = (2, 4): u = -(2 + 2)
    assert_eq!(nums("optstepgains"), [0.0, -4.0]);
    assert_eq!(get("setoptmodelparam"), ["0"]);
    assert_ne!(get("setoptmodelparambad"), ["0"], "mass 0 must be refused");
    assert_eq!(get("setoptunc"), ["0"]);

    assert_eq!(nums("obsdetails0"), [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
    assert_eq!(nums("obsstep"), [0.0, 0.3, -0.4]);
    assert_eq!(
        nums("obsdetails1"),
        [0.0, 1.0, 0.7, 0.0, 0.3, -0.4, 0.3, -0.4]
    );
    assert_ne!(get("obsdetailsnullact"), ["0"]);
    assert_eq!(get("obsclonestep"), ["0", "0", "1"]);
    assert_eq!(get("setobsparam"), ["0"]);
    assert_eq!(get("setobsmodelparam"), ["0"]);
    assert_eq!(get("setobsunc"), ["0"]);

    assert_eq!(nums("simtrue0"), [0.0, 0.0, 1.0, 0.0, 1.0]);
    let (pos, vel) = (1.0 + (0.0 * 0.01 + 0.5 * -2.0 * 0.01 * 0.01), -2.0 * 0.01);
    assert_eq!(nums("simstep"), [0.0, pos, vel, 1.0]);
    assert_eq!(nums("simtrue1"), [0.0, pos, vel]);
    assert_eq!(nums("simtrueinit"), [0.0, 1.0, 0.0]);

    assert_eq!(get("setparam"), ["0"]);
    assert_eq!(nums("initialinputs"), [0.0, 0.0]);
    assert_eq!(nums("initialstate"), [0.0, 1.0, 0.0]);
    // d pos = vel, d vel = u / mass, objective = pos^2
    assert_eq!(nums("derivatives"), [0.0, 2.0, 3.0, 0.25]);
    assert_eq!(nums("derivativesmass2"), [0.0, 2.0, 1.5, 0.25]);
    assert!(text.ends_with("done\n"));
}

// ---------------------------------------------------------------------------
// EMB_FAULT

#[test]
fn fault_rc_returns_the_code_at_that_call_only() {
    let out = drive(&["gems", "10"], Some("makeOptStep@4=rc:7"));
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let text = stdout_of(&out);
    assert_rows_bitwise(&rows(&text), &expected_rows(4));
    assert!(text.ends_with("rc makeOptStep 4 7\n"), "{text}");

    let out = drive(&["gems", "10"], Some("makeSimStep@0=rc:-12"));
    assert_eq!(out.status.code(), Some(3));
    assert_eq!(stdout_of(&out), "rc makeSimStep 0 -12\n");
}

#[test]
fn fault_nan_and_inf_poison_one_element_and_return_zero() {
    // makeSimStep's output is meascur: y0 of step 2 is NaN; u of step 2 came
    // from the clean x of step 1, and the pass-through copies the NaN into x0.
    let out = drive(&["gems", "3"], Some("makeSimStep@2=nan:0"));
    assert!(out.status.success(), "{out:?}");
    let got = rows(&stdout_of(&out));
    let want = expected_rows(3);
    assert_rows_bitwise(&got[..2], &want[..2]);
    assert!(got[2][2].is_nan() && got[2][0].is_nan(), "{:?}", got[2]);
    assert_eq!(got[2][3], want[2][3]);
    assert_eq!(got[2][4], want[2][4]);

    // Every 2nd observer call (indices 1, 3, ...) writes +Inf into x1.
    let out = drive(&["gems", "2"], Some("makeObsStep@%2=inf:1"));
    assert!(out.status.success(), "{out:?}");
    let got = rows(&stdout_of(&out));
    assert_rows_bitwise(&got[..1], &want[..1]);
    assert_eq!(got[1][1], f64::INFINITY);
    assert_eq!(got[1][0], want[1][0]);
    assert_eq!(got[1][3], want[1][3], "the measurement itself stays clean");

    // Optimizer: its only output is ucur[0].
    let out = drive(&["gems", "1"], Some("makeOptStep@0=inf:0"));
    assert!(out.status.success(), "{out:?}");
    assert_eq!(rows(&stdout_of(&out))[0][4], f64::INFINITY);
}

#[test]
fn fault_every_mth_call_fires_on_indices_m_minus_1_mod_m() {
    let out = drive(&["gems", "20"], Some("makeSimStep@%5=rc:9"));
    assert_eq!(out.status.code(), Some(3));
    assert!(stdout_of(&out).ends_with("rc makeSimStep 4 9\n"));
    let out = drive(&["gems", "20"], Some("makeOptStep@%1=rc:2"));
    assert_eq!(stdout_of(&out), "rc makeOptStep 0 2\n");
}

#[test]
fn fault_sleep_delays_and_then_runs_normally() {
    let start = Instant::now();
    let out = drive(
        &["gems", "3"],
        Some(" makeObsStep@1=sleep:150000 , makeSimStep@0=sleep:100000"),
    );
    let elapsed = start.elapsed();
    assert!(out.status.success(), "{out:?}");
    assert!(
        elapsed >= Duration::from_millis(250),
        "slept only {elapsed:?}"
    );
    assert_rows_bitwise(&rows(&stdout_of(&out)), &expected_rows(3));
}

#[test]
fn fault_crashes_raise_the_named_signal_after_the_completed_steps() {
    for (kind, signal) in [
        ("segv", libc::SIGSEGV),
        ("bus", libc::SIGBUS),
        ("fpe", libc::SIGFPE),
        ("abort", libc::SIGABRT),
    ] {
        for function in ["makeOptStep", "makeSimStep", "makeObsStep"] {
            let spec = format!("{function}@3={kind}");
            let out = drive(&["gems", "10"], Some(&spec));
            assert_eq!(out.status.signal(), Some(signal), "{spec}: {out:?}");
            assert_rows_bitwise(&rows(&stdout_of(&out)), &expected_rows(3));
        }
    }
}

#[test]
fn fault_hang_never_returns() {
    let mut child = Command::new(driver())
        .args(["gems", "10"])
        .env("EMB_FAULT", "makeObsStep@2=hang")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the driver");
    thread::sleep(Duration::from_millis(500));
    let status = child.try_wait().expect("poll the driver");
    assert!(status.is_none(), "the hanging step returned: {status:?}");
    child.kill().expect("kill the driver");
    child.wait().expect("reap the driver");
}

#[test]
fn malformed_fault_specs_are_reported_once_per_library_and_ignored() {
    for spec in [
        "makeOptStep@x=rc:1",
        "makeOptStep@1=rc:",
        "makeOptStep@1=rc:99999999999",
        "makeOptStep@%0=rc:1",
        "makeOptStep@1",
        "makeOptStep1=rc:1",
        "makeFooStep@1=rc:1",
        "makeOptStep@1=nan:1",
        "makeSimStep@1=inf:2",
        "makeSimStep@1=explode",
        "makeSimStep@1=segvx",
        "makeOptStep@1=rc:1,",
        "makeOptStep@1=rc:1,,makeSimStep@2=rc:1",
        "makeOptStep@-1=rc:1",
        "makeOptStep@1=sleep:-5",
    ] {
        let out = drive(&["gems", "3"], Some(spec));
        assert!(out.status.success(), "{spec:?} was not ignored: {out:?}");
        assert_rows_bitwise(&rows(&stdout_of(&out)), &expected_rows(3));
        let stderr = String::from_utf8_lossy(&out.stderr);
        let line = format!("EMB_FAULT: cannot parse '{spec}'");
        // The driver links three instrumented sources (opt, obs, sim), each
        // with its own copy of the parser, as the three libraries have.
        assert_eq!(
            stderr.lines().collect::<Vec<_>>(),
            vec![line.as_str(); 3],
            "{spec:?}"
        );
    }
    // Unset and empty: no faults, no message.
    for spec in [None, Some(""), Some("  ")] {
        let out = drive(&["gems", "3"], spec);
        assert!(out.status.success());
        assert!(out.stderr.is_empty(), "{spec:?}: {out:?}");
        assert_rows_bitwise(&rows(&stdout_of(&out)), &expected_rows(3));
    }
}
