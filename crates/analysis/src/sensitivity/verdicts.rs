//! The verdict comparison the report can show: each claim of `docs/reproduction.md` judged on the
//! protocol's single draw and on the draw means (`analysis draw-means`), read from a small TSV.
//!
//! The file has the header line `id<TAB>claim<TAB>verdict_single_draw<TAB>verdict_draw_mean`
//! and one line per claim; blank lines are skipped. Rows are sorted by id: numerically when
//! every id is an unsigned integer, else as text.

use std::path::Path;

use super::error::SensitivityError;

/// The TSV's header columns, in order.
pub const VERDICT_COLUMNS: [&str; 4] = ["id", "claim", "verdict_single_draw", "verdict_draw_mean"];

/// One claim's two verdicts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VerdictRow {
    /// The claim's id in docs/reproduction.md.
    pub id: String,
    /// The claim, in words.
    pub claim: String,
    /// Its verdict on the protocol's single evaluation draw.
    pub verdict_single_draw: String,
    /// Its verdict when each run's metrics are the mean over its 1 + E draws.
    pub verdict_draw_mean: String,
}

impl VerdictRow {
    /// Whether the two verdicts differ.
    pub fn changed(&self) -> bool {
        self.verdict_single_draw != self.verdict_draw_mean
    }
}

/// Parses the TSV text (`path` names it in errors); rows sorted by id.
///
/// # Errors
/// [`SensitivityError::Text`] for a wrong header, a line without exactly four fields, or an id
/// given twice.
pub fn parse_verdicts(text: &str, path: &Path) -> Result<Vec<VerdictRow>, SensitivityError> {
    let err = |line: usize, detail: String| SensitivityError::Text {
        path: path.to_path_buf(),
        detail: format!("line {line}: {detail}"),
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<&str> = lines
        .next()
        .map(|(_, l)| l.split('\t').collect())
        .unwrap_or_default();
    if header != VERDICT_COLUMNS {
        return Err(err(
            1,
            format!("header {:?}, expected {:?}", header, VERDICT_COLUMNS),
        ));
    }
    let mut rows: Vec<VerdictRow> = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split('\t').map(str::trim).collect();
        let [id, claim, single, mean] = f.as_slice() else {
            return Err(err(i + 1, format!("{} fields, expected 4", f.len())));
        };
        if rows.iter().any(|r| r.id == *id) {
            return Err(err(i + 1, format!("id {id:?} given twice")));
        }
        rows.push(VerdictRow {
            id: id.to_string(),
            claim: claim.to_string(),
            verdict_single_draw: single.to_string(),
            verdict_draw_mean: mean.to_string(),
        });
    }
    if rows.iter().all(|r| r.id.parse::<u64>().is_ok()) {
        rows.sort_by_key(|r| r.id.parse::<u64>().unwrap_or(u64::MAX));
    } else {
        rows.sort_by(|a, b| a.id.cmp(&b.id));
    }
    Ok(rows)
}
