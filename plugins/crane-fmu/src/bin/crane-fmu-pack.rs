//! Packs `libcrane_fmu.so` and its `modelDescription.xml` into `crane.fmu`:
//! `crane-fmu-pack LIBRARY OUTPUT.fmu` (used by `scripts/build-fmu.sh`).

use std::io::Write;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: crane-fmu-pack libcrane_fmu.so crane.fmu");
        std::process::exit(2);
    }
    if let Err(e) = pack(&args[1], &args[2]) {
        eprintln!("crane-fmu-pack: {e}");
        std::process::exit(1);
    }
}

fn pack(lib: &str, out: &str) -> Result<(), String> {
    let bin = std::fs::read(lib).map_err(|e| format!("{lib}: {e}"))?;
    let file = std::fs::File::create(out).map_err(|e| format!("{out}: {e}"))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let z = |e: zip::result::ZipError| format!("{out}: {e}");
    let w = |e: std::io::Error| format!("{out}: {e}");
    zip.start_file("modelDescription.xml", opts).map_err(z)?;
    zip.write_all(crane_fmu::MODEL_DESCRIPTION.as_bytes())
        .map_err(w)?;
    zip.start_file("binaries/linux64/crane.so", opts.unix_permissions(0o755))
        .map_err(z)?;
    zip.write_all(&bin).map_err(w)?;
    zip.finish().map_err(z)?;
    Ok(())
}
