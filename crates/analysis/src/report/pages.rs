//! The generated pages and what `analysis report` does: judge the verdicts of every committed
//! results set ([`VERDICT_SETS`], each `verdicts.parquet` beside its tables), then render every
//! page of [`PAGES`] from the committed files under the repository's root.
//!
//! A new page is one module with a function `fn(&Path) -> Result<String, ReportError>` that
//! renders it from the files under the root, and one entry in [`PAGES`].

use std::path::Path;

use super::{channel, regime, reproduction, sensitivity, ReportError};
use crate::schema::{read_parquet, ParquetTable};
use crate::study::Study;
use crate::verdict::{verdict_rows, write_verdicts, ResultsTables, VerdictRow};

/// One generated page: where it is written (from the root) and how it is rendered.
pub struct Page {
    /// The page's path from the repository's root.
    pub path: &'static str,
    /// Its text from the committed files under the root.
    pub render: fn(&Path) -> Result<String, ReportError>,
}

/// The study's numbers, from the root.
pub const STUDY: &str = "docs/study_numbers.toml";

/// The results sets judged before the pages are rendered (docs/reproduction.md sets those of
/// `results/reduced_grid` beside those of its part `results/reduced_5000`, docs/sensitivity.md
/// those of `results/reduced_5000` beside those of its draw means).
pub const VERDICT_SETS: [&str; 4] = [
    "results/reduced",
    "results/reduced_5000",
    "results/reduced_grid",
    "results/sensitivity/draw_means",
];

/// Every generated page, in the order they are rendered.
pub const PAGES: [Page; 4] = [
    Page {
        path: "docs/reproduction.md",
        render: |root| reproduction::render_reproduction(root, reproduction::committed_sources()),
    },
    Page {
        path: "docs/sensitivity.md",
        render: sensitivity::render_committed,
    },
    Page {
        path: "docs/channel.md",
        render: channel::render_committed,
    },
    Page {
        path: "docs/regime.md",
        render: regime::render_committed,
    },
];

/// What `analysis report` found for one file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// The file, from the root.
    pub path: String,
    /// Whether its committed bytes differed from what was rendered (and, unless checking, were
    /// replaced).
    pub changed: bool,
}

/// Judges every results set of [`VERDICT_SETS`] and renders every page of [`PAGES`] under
/// `root`. With `check`, writes nothing and only reports which files differ.
///
/// # Errors
/// A page's or a verdict set's inputs cannot be read or trusted; a write fails.
pub fn report(root: &Path, check: bool) -> Result<Vec<Outcome>, ReportError> {
    let study = Study::load(&root.join(STUDY))?;
    let mut out = Vec::new();
    for set in VERDICT_SETS {
        let dir = root.join(set);
        let path = dir.join(VerdictRow::FILE_NAME);
        let committed: Option<Vec<VerdictRow>> = read_parquet(&path).ok();
        let changed = if check {
            let results = ResultsTables::load(&dir, study.alpha())?;
            let rows = verdict_rows(set, &crate::verdict::claims(&results, &study));
            committed.as_ref() != Some(&rows)
        } else {
            let rows = write_verdicts(&dir, set, &study)?;
            committed.as_ref() != Some(&rows)
        };
        out.push(Outcome {
            path: format!("{set}/{}", VerdictRow::FILE_NAME),
            changed,
        });
    }
    for page in &PAGES {
        let text = (page.render)(root)?;
        let path = root.join(page.path);
        let changed = std::fs::read(&path).ok().as_deref() != Some(text.as_bytes());
        if changed && !check {
            experiment::atomic_write(&path, text.as_bytes()).map_err(|source| ReportError::Io {
                op: "write",
                path: path.clone(),
                source,
            })?;
        }
        out.push(Outcome {
            path: page.path.to_string(),
            changed,
        });
    }
    Ok(out)
}

/// The text of the page at `path` (from the root) rendered from the files under `root`.
///
/// # Errors
/// `path` is not a generated page; its inputs cannot be read or trusted.
pub fn render_page(root: &Path, path: &str) -> Result<String, ReportError> {
    let page = PAGES
        .iter()
        .find(|p| p.path == path)
        .ok_or_else(|| ReportError::Input {
            path: path.into(),
            detail: "not a generated page".to_string(),
        })?;
    (page.render)(root)
}
