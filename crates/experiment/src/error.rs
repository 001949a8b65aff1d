//! Errors of configuration loading and validation. Every variant names the key or the path.

use std::path::PathBuf;

/// A configuration or sweep file that cannot be used. Messages name the offending key (or path) and,
/// where it applies, the allowed values.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read `{path}`")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The path names something other than a regular file (a directory, a device, a FIFO).
    #[error("`{path}` is not a regular file")]
    NotAFile { path: PathBuf },
    /// The file is larger than any config or sweep file (a runaway or wrong file).
    #[error("`{path}` is larger than {limit} bytes, the most a config or sweep file may hold")]
    TooLarge { path: PathBuf, limit: u64 },
    /// The text is not valid TOML.
    #[error("`{origin}` is not valid TOML: {message}")]
    Parse { origin: String, message: String },
    /// A key this project does not know (often a typo).
    #[error("unknown key `{key}` in {origin}; allowed keys: {allowed}")]
    UnknownKey {
        key: String,
        origin: String,
        allowed: String,
    },
    /// A key whose value has the wrong TOML type.
    #[error("key `{key}` must be {expected}, found {found}")]
    WrongType {
        key: String,
        expected: &'static str,
        found: String,
    },
    /// A key whose value is outside its allowed range or set.
    #[error("key `{key}` = {value} is out of range; allowed: {allowed}")]
    OutOfRange {
        key: String,
        value: String,
        allowed: String,
    },
    /// A required key is absent.
    #[error("key `{key}` is required in {origin}")]
    Missing { key: String, origin: String },
    /// Keys that are individually valid but contradict each other.
    #[error("key `{key}`: {message}")]
    Conflict { key: String, message: String },
    /// A `--set key=value` override that is not of that form.
    #[error("override `{text}` is not of the form key=value")]
    BadOverride { text: String },
}
