//! `[env]`: environment variables set before any plugin is loaded.

use std::collections::BTreeMap;

use toml::Spanned;

use super::error::{quoted, ConfigError, Ctx};
use super::parse::base_dir;

/// `[env]`: names that `setenv` accepts, values without NUL; `${CONFIG_DIR}` becomes the
/// run file's folder.
pub(super) fn env(
    cx: &Ctx<'_>,
    raw: &BTreeMap<String, Spanned<String>>,
) -> Result<Vec<(String, String)>, ConfigError> {
    for (k, v) in raw {
        let key = format!("env.{}", quoted(k));
        if k.is_empty() {
            return cx.err(v.span(), "env", "a variable name must not be empty");
        }
        if k.contains(['=', '\0']) {
            return cx.err(
                v.span(),
                &key,
                "a variable name must not contain '=' or a NUL byte",
            );
        }
        if v.get_ref().contains('\0') {
            return cx.err(v.span(), &key, "the value must not contain a NUL byte");
        }
    }
    let dir = base_dir(cx.path).to_string_lossy();
    let dir = if dir.is_empty() { "." } else { &dir };
    Ok(raw
        .iter()
        .map(|(k, v)| (k.clone(), v.get_ref().replace("${CONFIG_DIR}", dir)))
        .collect())
}
