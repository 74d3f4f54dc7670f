//! Compiles the FMU logger callbacks (`c/log_shim.c`): FMI 2.0's logger is C-variadic,
//! which stable Rust cannot define.

fn main() {
    println!("cargo:rerun-if-changed=c/log_shim.c");
    cc::Build::new()
        .file("c/log_shim.c")
        .flag_if_supported("-std=c99")
        .warnings(true)
        .compile("embocon_fmu_log_shim");
}
