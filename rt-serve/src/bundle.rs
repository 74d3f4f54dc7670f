//! Bundles, the target's "download": a tar.gz of a run file, the libraries and files it
//! names (rewritten to paths inside the bundle), and `bundle.json` naming the run file.
//!
//! `POST /api/v1/bundles` exists only with `--allow-upload`: loading an uploaded library
//! runs the uploader's code. Only regular files and folders are taken, under plain relative
//! names, within the entry-count and size limits; a link, a device, an absolute path or a
//! `..` is refused. A bundle is extracted into a new folder `ROOT/bundles/ID/` and its runs
//! start from there.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

use crate::api::{ApiError, AppState};
use crate::validate;

/// How much an archive may hold.
#[derive(Debug, Clone, Copy)]
pub struct ArchiveLimits {
    /// Most entries.
    pub entries: usize,
    /// Most bytes of file content, unpacked.
    pub unpacked_bytes: u64,
}

/// Checks one entry of an archive: its type (regular file or folder) and its path (plain
/// relative names, no NUL). Returns the path.
pub fn check_entry(kind: tar::EntryType, path: &[u8]) -> Result<PathBuf, String> {
    let shown = String::from_utf8_lossy(path)
        .chars()
        .take(120)
        .collect::<String>();
    if path.contains(&0) {
        return Err(format!("entry {shown:?}: a NUL byte in its name"));
    }
    let text =
        std::str::from_utf8(path).map_err(|_| format!("entry {shown:?}: its name is not UTF-8"))?;
    let text = text.strip_suffix('/').unwrap_or(text);
    if !(kind.is_file() || kind.is_dir()) {
        return Err(format!(
            "entry {shown:?}: a {}; only files and folders are taken",
            match kind {
                tar::EntryType::Symlink => "symbolic link",
                tar::EntryType::Link => "hard link",
                tar::EntryType::Char | tar::EntryType::Block => "device",
                tar::EntryType::Fifo => "FIFO",
                _ => "special entry",
            }
        ));
    }
    crate::paths::check_relative(text).map_err(|e| format!("entry {e}"))
}

/// Extracts a tar.gz into `dest` (a new, empty folder), refusing what [`check_entry`]
/// refuses and what passes `limits`. Files are written with mode 0644 (0755 when the entry
/// was executable); nothing existing is overwritten.
pub fn extract(reader: impl Read, dest: &Path, limits: ArchiveLimits) -> Result<usize, String> {
    let mut archive = tar::Archive::new(flate2::read::GzDecoder::new(reader));
    let mut count = 0usize;
    let mut total = 0u64;
    for entry in archive
        .entries()
        .map_err(|e| format!("not a tar.gz: {e}"))?
    {
        let mut entry = entry.map_err(|e| format!("not a tar.gz: {e}"))?;
        count += 1;
        if count > limits.entries {
            return Err(format!("more than {} entries", limits.entries));
        }
        let kind = entry.header().entry_type();
        // PAX headers and GNU long names are read by `tar` into the entry's path.
        if matches!(
            kind,
            tar::EntryType::XGlobalHeader | tar::EntryType::XHeader
        ) {
            continue;
        }
        let rel = check_entry(kind, &entry.path_bytes())?;
        let to = dest.join(&rel);
        if kind.is_dir() {
            std::fs::create_dir_all(&to).map_err(|e| format!("entry {}: {e}", rel.display()))?;
            continue;
        }
        let size = entry
            .header()
            .size()
            .map_err(|e| format!("entry {}: {e}", rel.display()))?;
        total = total.saturating_add(size);
        if total > limits.unpacked_bytes {
            return Err(format!(
                "more than {} bytes unpacked",
                limits.unpacked_bytes
            ));
        }
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("entry {}: {e}", rel.display()))?;
        }
        let exec = entry
            .header()
            .mode()
            .map(|m| m & 0o111 != 0)
            .unwrap_or(false);
        let mut f = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(if exec { 0o755 } else { 0o644 })
                .open(&to)
                .map_err(|e| format!("entry {}: {e}", rel.display()))?
        };
        let copied = std::io::copy(&mut (&mut entry).take(size), &mut f)
            .map_err(|e| format!("entry {}: {e}", rel.display()))?;
        if copied != size {
            return Err(format!(
                "entry {}: the archive ends within it",
                rel.display()
            ));
        }
    }
    Ok(count)
}

/// Checks an extracted bundle: `bundle.json`, its run file, and that every library the run
/// file names lies inside the bundle. Returns the run file's path relative to the bundle.
pub fn check_bundle(dir: &Path) -> Result<String, String> {
    let manifest = std::fs::read(dir.join("bundle.json"))
        .map_err(|_| "the bundle has no bundle.json".to_string())?;
    let m = validate::bundle_manifest(&manifest)?;
    let run_file = crate::paths::confine(dir, &m.run_file)
        .map_err(|e| format!("bundle.json: run_file {e}"))?;
    let text = std::fs::read_to_string(&run_file).map_err(|e| format!("{}: {e}", m.run_file))?;
    let libs = validate::bundle_run_file(&text)?;
    let base = run_file.parent().unwrap_or(dir);
    for lib in libs {
        let p = std::fs::canonicalize(base.join(&lib))
            .map_err(|_| format!("{}: the bundle lacks {}", m.run_file, lib.display()))?;
        if !p.starts_with(dir) {
            return Err(format!(
                "{}: {} leads out of the bundle",
                m.run_file,
                lib.display()
            ));
        }
    }
    Ok(m.run_file)
}

/// The run file of bundle `id` under the root: its absolute path, and the path the run
/// list shows (`bundles/ID/run.toml`).
pub fn run_file_of(root: &Path, id: &str) -> Result<(PathBuf, String), String> {
    crate::paths::check_name("bundle", id)?;
    let dir = std::fs::canonicalize(root.join("bundles").join(id))
        .map_err(|_| format!("bundle {id}: no such bundle"))?;
    let rel = check_bundle(&dir).map_err(|e| format!("bundle {id}: {e}"))?;
    Ok((dir.join(&rel), format!("bundles/{id}/{rel}")))
}

/// `POST /api/v1/bundles`.
pub async fn upload(State(st): State<Arc<AppState>>, req: Request) -> Response {
    match upload_inner(st, req).await {
        Ok(r) => r,
        Err(e) => e.into_response(),
    }
}

async fn upload_inner(st: Arc<AppState>, req: Request) -> Result<Response, ApiError> {
    if !st.cfg.allow_upload {
        return Err(ApiError::new(
            403,
            "uploads are off: the service was started without --allow-upload",
        ));
    }
    let body = crate::api::read_body(&st, req.into_body(), st.cfg.limits.bundle_bytes).await?;
    let bundles = st.cfg.root.join("bundles");
    let limits = ArchiveLimits {
        entries: st.cfg.limits.bundle_entries,
        unpacked_bytes: st.cfg.limits.bundle_unpacked_bytes,
    };
    let made = tokio::task::spawn_blocking(move || -> Result<(String, String), String> {
        let id = format!(
            "{}-{}",
            crate::time::now_compact(),
            crate::auth::random_hex(4)
        );
        let tmp = bundles.join(format!(".{id}.tmp"));
        std::fs::create_dir(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
        let checked = extract(&body[..], &tmp, limits).and_then(|_| {
            let real = std::fs::canonicalize(&tmp).map_err(|e| e.to_string())?;
            check_bundle(&real)
        });
        match checked {
            Ok(run_file) => {
                let dir = bundles.join(&id);
                std::fs::rename(&tmp, &dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                Ok((id, run_file))
            }
            Err(e) => {
                let _ = std::fs::remove_dir_all(&tmp);
                Err(e)
            }
        }
    })
    .await
    .map_err(|e| ApiError::new(500, e.to_string()))?;
    let (id, run_file) = made.map_err(|e| ApiError::new(400, format!("bundle: {e}")))?;
    Ok((
        StatusCode::CREATED,
        Json(json!({"id": id, "run_file": run_file})),
    )
        .into_response())
}

/// Packs a local run file into a bundle: its `[plugins]` go to `lib/`, files its `[env]`
/// values name (`${CONFIG_DIR}/...` or absolute) go to `files/`, the run file is rewritten to
/// `run.toml` with those paths, and `bundle.json` names it. Returns the tar.gz.
pub fn pack(run_file: &Path) -> Result<Vec<u8>, String> {
    let text =
        std::fs::read_to_string(run_file).map_err(|e| format!("{}: {e}", run_file.display()))?;
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        format!(
            "{}: {}",
            run_file.display(),
            e.message().lines().next().unwrap_or("")
        )
    })?;
    let base = run_file.parent().unwrap_or(Path::new("."));
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    let add =
        |dir: &str, path: &Path, files: &mut Vec<(String, PathBuf)>| -> Result<String, String> {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .ok_or_else(|| format!("{}: no file name", path.display()))?;
            let inside = format!("{dir}/{name}");
            if let Some((_, other)) = files.iter().find(|(i, _)| *i == inside) {
                if other != path {
                    return Err(format!(
                        "{} and {} have the same name",
                        other.display(),
                        path.display()
                    ));
                }
            } else {
                if !path.is_file() {
                    return Err(format!("{}: no such file", path.display()));
                }
                files.push((inside.clone(), path.to_path_buf()));
            }
            Ok(inside)
        };
    if let Some(plugins) = table.get_mut("plugins").and_then(|p| p.as_table_mut()) {
        for (role, v) in plugins.iter_mut() {
            let Some(s) = v.as_str() else {
                return Err(format!(
                    "{}: plugins.{role}: not a string",
                    run_file.display()
                ));
            };
            let p = base.join(s);
            *v = toml::Value::String(add("lib", &p, &mut files)?);
        }
    }
    if let Some(env) = table.get_mut("env").and_then(|p| p.as_table_mut()) {
        for (_, v) in env.iter_mut() {
            let Some(s) = v.as_str() else { continue };
            let local = if let Some(rest) = s.strip_prefix("${CONFIG_DIR}/") {
                Some(base.join(rest))
            } else if s.starts_with('/') {
                Some(PathBuf::from(s))
            } else {
                None
            };
            if let Some(p) = local.filter(|p| p.is_file()) {
                let inside = add("files", &p, &mut files)?;
                *v = toml::Value::String(format!("${{CONFIG_DIR}}/{inside}"));
            }
        }
    }
    table.remove("output");
    let run_toml = toml::to_string(&table).map_err(|e| e.to_string())?;
    let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    let mut tar = tar::Builder::new(gz);
    let mut put = |name: &str, data: &[u8], mode: u32| -> Result<(), String> {
        let mut h = tar::Header::new_gnu();
        h.set_size(data.len() as u64);
        h.set_mode(mode);
        h.set_entry_type(tar::EntryType::Regular);
        h.set_cksum();
        tar.append_data(&mut h, name, data)
            .map_err(|e| e.to_string())
    };
    put("bundle.json", b"{\"run_file\": \"run.toml\"}\n", 0o644)?;
    put("run.toml", run_toml.as_bytes(), 0o644)?;
    for (inside, path) in &files {
        let data = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        put(inside, &data, 0o644)?;
    }
    let gz = tar.into_inner().map_err(|e| e.to_string())?;
    gz.finish().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tar_gz(entries: &[(&str, tar::EntryType, &[u8])]) -> Vec<u8> {
        let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        let mut t = tar::Builder::new(gz);
        for (name, kind, data) in entries {
            let mut h = tar::Header::new_old();
            {
                // Write the name raw: tar's own setters refuse `..` and absolute names.
                let bytes = h.as_old_mut();
                bytes.name[..name.len()].copy_from_slice(name.as_bytes());
            }
            h.set_size(data.len() as u64);
            h.set_entry_type(*kind);
            h.set_mode(0o644);
            if *kind == tar::EntryType::Symlink {
                h.set_link_name("/etc/passwd").unwrap();
            }
            h.set_cksum();
            t.append(&h, *data).unwrap();
        }
        t.into_inner().unwrap().finish().unwrap()
    }

    #[test]
    fn hostile_entries_are_refused() {
        let limits = ArchiveLimits {
            entries: 8,
            unpacked_bytes: 1000,
        };
        let dir = std::env::temp_dir().join(format!("rt-serve-bundle-{}", std::process::id()));
        for (entries, says) in [
            (
                vec![("../evil", tar::EntryType::Regular, &b"x"[..])],
                "`..`",
            ),
            (
                vec![("/etc/evil", tar::EntryType::Regular, &b"x"[..])],
                "absolute",
            ),
            (
                vec![("link", tar::EntryType::Symlink, &b""[..])],
                "symbolic link",
            ),
            (vec![("dev", tar::EntryType::Char, &b""[..])], "device"),
            (
                vec![("big", tar::EntryType::Regular, &[0u8; 1001][..])],
                "bytes unpacked",
            ),
            (
                (0..9)
                    .map(|_| ("a", tar::EntryType::Directory, &b""[..]))
                    .collect(),
                "more than 8 entries",
            ),
        ] {
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            let e = extract(&tar_gz(&entries)[..], &dir, limits).unwrap_err();
            let outside = dir.parent().unwrap().join("evil").exists();
            let _ = std::fs::remove_dir_all(&dir);
            assert!(e.contains(says), "{e}");
            assert!(!outside);
        }
        std::fs::create_dir_all(&dir).unwrap();
        let ok = extract(
            &tar_gz(&[("a/b.txt", tar::EntryType::Regular, b"hi")])[..],
            &dir,
            limits,
        );
        let read = std::fs::read(dir.join("a/b.txt"));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(ok, Ok(1));
        assert_eq!(read.unwrap(), b"hi");
    }
}
