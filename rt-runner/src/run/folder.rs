//! The run folder: claimed once, never an old run overwritten, and `report.json` reserved
//! at the start and written over at the end.

use super::*;

/// Claims the output folder: `dir` if it can be created (or is an existing empty folder),
/// else the first free `dir.1`, `dir.2`, ... A previous run is never overwritten, and two
/// runs started at the same moment never share a folder: a folder is made with one `mkdir`
/// (no `-p` semantics; `EEXIST` moves on to the next suffix) and claimed by creating its
/// `report.json` with `O_CREAT | O_EXCL`, which only one process can do. The claimed
/// `report.json` holds `reserved`, padded to the reserved size. Returns the folder and whether it
/// had to pick another name.
pub fn make_output_dir(dir: &Path, reserved: &str) -> Result<(PathBuf, bool), Exit> {
    if dir.as_os_str().is_empty() {
        return Err(Exit::new(
            ExitCode::Config,
            "output folder: the name is empty (it would write into the current folder)",
        ));
    }
    let cannot = |d: &Path, what: &str, e: std::io::Error| {
        Exit::new(
            ExitCode::Config,
            format!("output folder {}: {what}: {e}", d.display()),
        )
    };
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| {
            cannot(
                dir,
                &format!("cannot create its parent {}", parent.display()),
                e,
            )
        })?;
    }
    for n in 0u64.. {
        let chosen = if n == 0 {
            dir.to_path_buf()
        } else {
            let mut name = dir.as_os_str().to_owned();
            name.push(format!(".{n}"));
            PathBuf::from(name)
        };
        let created = match std::fs::create_dir(&chosen) {
            Ok(()) => true,
            // An existing folder is used only when it is empty, and only by the process
            // whose exclusive create of report.json succeeds.
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let empty = std::fs::read_dir(&chosen).is_ok_and(|mut it| it.next().is_none());
                if !empty {
                    continue;
                }
                false
            }
            Err(e) => return Err(cannot(&chosen, "cannot create", e)),
        };
        let report = chosen.join("report.json");
        match reserve_report(&report, reserved) {
            Ok(()) => return Ok((chosen, n > 0)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                // Nothing of a run may stay behind: not the half-written reservation, not the
                // folder made for it.
                let _ = std::fs::remove_file(&report);
                if created {
                    let _ = std::fs::remove_dir(&chosen);
                }
                return Err(cannot(&chosen, "cannot reserve report.json", e));
            }
        }
    }
    unreachable!("u64 suffixes run out")
}

/// Bytes reserved for `report.json` when a run starts, so that the report can still be
/// written over them when the disk fills up during the run.
pub(super) const REPORT_RESERVE: usize = 32 << 10;

/// Creates `report.json` exclusively (`O_EXCL`) holding `json`, padded with JSON whitespace
/// to `REPORT_RESERVE` bytes. `json` is a valid report that says `"stop_reason":
/// "incomplete"`: what a process that dies without writing its report (`kill -9`) leaves.
pub(super) fn reserve_report(path: &Path, json: &str) -> std::io::Result<()> {
    use std::io::Write;
    let mut bytes = json.as_bytes().to_vec();
    bytes.resize(REPORT_RESERVE.max(json.len() + 1), b' ');
    let last = bytes.len() - 1;
    bytes[last] = b'\n';
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)?;
    f.write_all(&bytes)
}

/// Whether `report.json` holds a final report (not missing, not the reserved one).
pub(super) fn report_written(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| {
        serde_json::from_slice::<serde_json::Value>(&b).is_ok_and(|v| {
            v.get("stop_reason").and_then(serde_json::Value::as_str) != Some(report::INCOMPLETE)
        })
    })
}

/// Writes `json` over the reserved `report.json` (no new disk space needed when it fits)
/// and cuts the file to its length.
pub fn write_report(path: &Path, json: &str) -> std::io::Result<()> {
    use std::io::{Seek, Write};
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)?;
    f.seek(std::io::SeekFrom::Start(0))?;
    f.write_all(json.as_bytes())?;
    f.write_all(b"\n")?;
    f.set_len(json.len() as u64 + 1)?;
    f.sync_data()
}
