//! Raw TOML tables before validation: reading a file or text, and command-line `key=value`
//! overrides.

use std::io::Read;
use std::path::Path;

use toml::{Table, Value};

use super::key::key_names;
use crate::error::ConfigError;

/// The largest config or sweep file read (bytes). A real one is a few kB; the cap keeps a device
/// or a runaway file (`--config /dev/zero`) from being read until memory runs out.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// Reads the text of a config or sweep file: a regular file (after following symbolic links) of at
/// most [`MAX_CONFIG_BYTES`].
///
/// # Errors
/// [`ConfigError::NotAFile`] for a directory, device, FIFO or socket; [`ConfigError::TooLarge`]
/// past the cap; [`ConfigError::Io`] when it cannot be read or is not UTF-8.
pub fn read_config_text(path: &Path) -> Result<String, ConfigError> {
    let io = |source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    if !file.metadata().map_err(io)?.is_file() {
        return Err(ConfigError::NotAFile {
            path: path.to_path_buf(),
        });
    }
    let mut bytes = Vec::new();
    file.take(MAX_CONFIG_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_CONFIG_BYTES {
        return Err(ConfigError::TooLarge {
            path: path.to_path_buf(),
            limit: MAX_CONFIG_BYTES,
        });
    }
    String::from_utf8(bytes)
        .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))
}

/// Reads a TOML file into a table (no validation yet).
///
/// # Errors
/// As [`read_config_text`]; [`ConfigError::Parse`] when it is not TOML.
pub fn load_table(path: &Path) -> Result<Table, ConfigError> {
    let text = read_config_text(path)?;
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
