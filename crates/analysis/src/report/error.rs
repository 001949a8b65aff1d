//! What can go wrong rendering a page: an input it cannot be read from or cannot trust.

use std::path::{Path, PathBuf};

use crate::error::SchemaError;

/// Reading a page's inputs; each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading a Parquet file.
    #[error(transparent)]
    Schema(#[from] SchemaError),
    /// Reading or writing a text file.
    #[error("{op} {path}")]
    Io {
        op: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// The study's numbers do not parse or check.
    #[error("study numbers {path}: {detail}")]
    Study { path: PathBuf, detail: String },
    /// An input the page cannot be built from (a missing file, a stale or inconsistent table).
    #[error("{path}: {detail}")]
    Input { path: PathBuf, detail: String },
}

/// The text of a page's input file.
///
/// # Errors
/// [`ReportError::Io`] naming the file.
pub(crate) fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|source| ReportError::Io {
        op: "read",
        path: path.to_path_buf(),
        source,
    })
}
