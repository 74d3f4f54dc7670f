//! Paths a client names, confined to the service's root.
//!
//! A client's path is relative, made of plain names (no `..`, no `.`-only tricks, no NUL,
//! no absolute path), and once symlinks are resolved it still lies under the folder it is
//! taken from.

use std::path::{Component, Path, PathBuf};

/// Checks a relative path a client gives: not empty, at most 1024 bytes, no NUL, not
/// absolute, only plain names (no `..` or `.`). Returns the path.
pub fn check_relative(text: &str) -> Result<PathBuf, String> {
    if text.is_empty() {
        return Err("empty path".to_string());
    }
    if text.len() > 1024 {
        return Err(format!("path of {} bytes: at most 1024", text.len()));
    }
    if text.contains('\0') {
        return Err("path with a NUL byte".to_string());
    }
    let p = Path::new(text);
    if p.is_absolute() {
        return Err(format!(
            "{text}: an absolute path; give one relative to the root"
        ));
    }
    // Path::components drops inner `.` components: look at the text's own.
    for part in text.split('/') {
        match part {
            "." => return Err(format!("{text}: a `.` component")),
            ".." => return Err(format!("{text}: a `..` component")),
            _ => {}
        }
    }
    if p.components().any(|c| !matches!(c, Component::Normal(_))) {
        return Err(format!("{text}: a `..` component"));
    }
    Ok(p.to_path_buf())
}

/// A client's path under `base` (an absolute, canonical folder), with symlinks resolved:
/// the file must exist and its real path must lie under `base`.
pub fn confine(base: &Path, text: &str) -> Result<PathBuf, String> {
    let rel = check_relative(text)?;
    let joined = base.join(&rel);
    let real = std::fs::canonicalize(&joined).map_err(|e| format!("{text}: {e}"))?;
    if !real.starts_with(base) {
        return Err(format!("{text}: leads out of the root"));
    }
    Ok(real)
}

/// Checks one name (a run id, a bundle id, a file of a run folder): 1 to 128 of
/// `A-Z a-z 0-9 . _ -`, not starting with a dot.
pub fn check_name(what: &str, name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{what} {:?}: must be 1 to 128 of A-Z a-z 0-9 . _ -, not starting with a dot",
            name.chars().take(140).collect::<String>()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths() {
        assert!(check_relative("config/crane.toml").is_ok());
        for bad in ["", "/etc/passwd", "../x", "a/../../x", "a/./b", "a\0b"] {
            assert!(check_relative(bad).is_err(), "{bad:?} passed");
        }
    }

    #[test]
    fn names() {
        assert!(check_name("run", "20261222-101010-crane").is_ok());
        for bad in ["", ".hidden", "a/b", "..", "a b", "é"] {
            assert!(check_name("run", bad).is_err(), "{bad:?} passed");
        }
    }

    #[test]
    fn symlink_out_of_the_base_is_refused() {
        let dir = std::env::temp_dir().join(format!("rt-serve-paths-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("root")).unwrap();
        std::fs::write(dir.join("outside.toml"), "x").unwrap();
        std::fs::write(dir.join("root/inside.toml"), "x").unwrap();
        std::os::unix::fs::symlink(dir.join("outside.toml"), dir.join("root/link.toml")).unwrap();
        let base = std::fs::canonicalize(dir.join("root")).unwrap();
        let inside = confine(&base, "inside.toml");
        let link = confine(&base, "link.toml");
        let _ = std::fs::remove_dir_all(&dir);
        assert!(inside.is_ok());
        assert!(link.unwrap_err().contains("leads out of the root"));
    }
}
