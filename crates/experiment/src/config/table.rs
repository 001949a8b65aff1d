//! Raw TOML tables before validation: reading a file or text, and command-line `key=value`
//! overrides.

use std::path::Path;

use toml::{Table, Value};

use super::key::key_names;
use crate::error::ConfigError;

/// Reads a TOML file into a table (no validation yet).
///
/// # Errors
/// [`ConfigError::Io`] when the file cannot be read, [`ConfigError::Parse`] when it is not TOML.
pub fn load_table(path: &Path) -> Result<Table, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_table(&text, &path.display().to_string())
}

/// Parses TOML text into a table; `origin` names the text in errors (a path, or "the embedded
/// default config").
///
/// # Errors
/// [`ConfigError::Parse`] when the text is not TOML.
pub fn parse_table(text: &str, origin: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>().map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: e.to_string().trim().to_string(),
    })
}

/// Applies a command-line override `key=value` to a raw config table. The value is read as a TOML
/// value (`noise_k=0.2`, `truncate="all"`); a bare word that is not TOML is taken as a string
/// (`model=bilateral`). The key must be a config key (so a typo is blamed on the override, not
/// on the file it overrides); its value is checked later, by [`RunConfig::from_table`].
///
/// # Errors
/// [`ConfigError::BadOverride`] when the text has no `=` or an empty key;
/// [`ConfigError::UnknownKey`] (origin: the override) for a key that is not a config key.
pub fn apply_override(table: &mut Table, text: &str) -> Result<(), ConfigError> {
    let (key, raw) = text
        .split_once('=')
        .map(|(k, v)| (k.trim(), v.trim()))
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| ConfigError::BadOverride {
            text: text.to_string(),
        })?;
    if !key_names().any(|known| known == key) {
        return Err(ConfigError::UnknownKey {
            key: key.to_string(),
            origin: format!("the override --set {text}"),
            allowed: key_names().collect::<Vec<_>>().join(", "),
        });
    }
    let value = format!("value = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("value"))
        .unwrap_or_else(|| Value::String(raw.to_string()));
    table.insert(key.to_string(), value);
    Ok(())
}
