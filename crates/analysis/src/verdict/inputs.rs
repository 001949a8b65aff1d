//! What the verdicts are judged from: a results directory's `metrics.parquet` and the six table
//! files `analysis table` wrote, with the guards that refuse tables the verdicts cannot trust (a
//! stale table1, a `significant` or `best` flag that breaks the rules the page states).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::by_k::{column_settings, mean_of};
use crate::report::ReportError;
use crate::schema::Condition;
use crate::schema::{read_parquet, MetricsRow, ParquetTable};
use crate::study::STUDY_COLUMNS;
use crate::table::{LambdaCellRow, TableCellRow, LAMBDA_TABLE_NAME};

/// The table files, in the order the page lists them.
pub(crate) const TABLE_FILES: [&str; 6] = [
    "table1",
    "table_delta",
    "table_ci_ddi",
    "table_reach16",
    "table_hold2",
    LAMBDA_TABLE_NAME,
];

/// The tables that bold a best mean.
const MARKS_BEST: [&str; 4] = ["table1", "table_delta", "table_reach16", "table_hold2"];

/// table1's means against the means recomputed from metrics.parquet (float rounding).
const CONSISTENCY_REL_TOLERANCE: f64 = 1e-9;

/// Whether the highest mean of `metric` is its best (the tables' rule), else the lowest.
pub(crate) fn higher_is_better(metric: &str) -> bool {
    metric == "success_rate"
}

/// "highest" or "lowest", the direction of `metric`'s best mean.
pub(crate) fn direction(metric: &str) -> &'static str {
    if higher_is_better(metric) {
        "highest"
    } else {
        "lowest"
    }
}

/// One of the five Table-1-shaped tables.
#[derive(Debug, Clone)]
pub(crate) struct CellTable {
    pub name: &'static str,
    pub rows: Vec<TableCellRow>,
}

impl CellTable {
    /// The row of (`metric`, `column`), if any.
    pub fn row(&self, metric: &str, column: &str) -> Option<&TableCellRow> {
        self.rows
            .iter()
            .find(|r| r.metric == metric && r.column == column)
    }

    /// The table's Bonferroni multiplicity.
    pub fn comparisons(&self) -> i64 {
        self.rows.first().map_or(1, |r| r.comparisons)
    }
}

/// A results directory as the verdicts and the reproduction page read it.
#[derive(Debug, Clone)]
pub(crate) struct ResultsTables {
    pub dir: PathBuf,
    pub metrics: Vec<MetricsRow>,
    /// The five Table-1-shaped tables, in [`TABLE_FILES`] order.
    pub tables: Vec<CellTable>,
    pub lambda: Vec<LambdaCellRow>,
}

fn input_error(path: &Path, detail: impl Into<String>) -> ReportError {
    ReportError::Input {
        path: path.to_path_buf(),
        detail: detail.into(),
    }
}

impl ResultsTables {
    /// Reads `dir`'s metrics and tables and checks them ([`ResultsTables::check`]).
    ///
    /// # Errors
    /// [`ReportError::Input`] for a missing file, a table with several multiplicities, or a
    /// failed check; read errors.
    pub fn load(dir: &Path, alpha: f64) -> Result<Self, ReportError> {
        let metrics_path = dir.join(MetricsRow::FILE_NAME);
        if !metrics_path.exists() {
            return Err(input_error(
                &metrics_path,
                "no such file: merge the runs first (analysis merge)",
            ));
        }
        let metrics: Vec<MetricsRow> = read_parquet(&metrics_path)?;
        let mut tables = Vec::new();
        let mut lambda = Vec::new();
        for name in TABLE_FILES {
            let path = dir.join(format!("{name}.parquet"));
            if !path.exists() {
                return Err(input_error(
                    &path,
                    format!(
                        "no such file: run `cargo run --release -p analysis -- table {}` first",
                        dir.display()
                    ),
                ));
            }
            if name == LAMBDA_TABLE_NAME {
                lambda = read_parquet(&path)?;
            } else {
                let rows: Vec<TableCellRow> = read_parquet(&path)?;
                let multiplicities: BTreeSet<i64> = rows.iter().map(|r| r.comparisons).collect();
                if multiplicities.len() > 1 {
                    return Err(input_error(
                        &path,
                        format!("several Bonferroni multiplicities {multiplicities:?}"),
                    ));
                }
                tables.push(CellTable { name, rows });
            }
        }
        let results = Self {
            dir: dir.to_path_buf(),
            metrics,
            tables,
            lambda,
        };
        results.check(alpha)?;
        Ok(results)
    }

    /// The table called `name`.
    ///
    /// # Panics
    /// For a name not in [`TABLE_FILES`] (a bug, not an input).
    pub fn table(&self, name: &str) -> &CellTable {
        self.tables
            .iter()
            .find(|t| t.name == name)
            .unwrap_or_else(|| panic!("no table {name}"))
    }

    /// The guards: every `significant` flag is p_adjusted < `alpha`; every `best` flag marks the
    /// highest mean of success_rate and the lowest of every other metric; table1's SR means equal
    /// the means recomputed from metrics.parquet (a stale table1 fails).
    fn check(&self, alpha: f64) -> Result<(), ReportError> {
        let path = |name: &str| self.dir.join(format!("{name}.parquet"));
        for t in &self.tables {
            for r in &t.rows {
                if let (Some(p), Some(s)) = (r.p_adjusted, r.significant) {
                    if s != (p < alpha) {
                        return Err(input_error(
                            &path(t.name),
                            format!("`significant` is not p_adjusted < {alpha}"),
                        ));
                    }
                }
            }
        }
        for r in &self.lambda {
            if let (Some(p), Some(s)) = (r.test.p_adjusted, r.test.significant) {
                if s != (p < alpha) {
                    return Err(input_error(
                        &path(LAMBDA_TABLE_NAME),
                        format!("`significant` is not p_adjusted < {alpha}"),
                    ));
                }
            }
        }
        for t in self.tables.iter().filter(|t| MARKS_BEST.contains(&t.name)) {
            let metrics: BTreeSet<&str> = t.rows.iter().map(|r| r.metric.as_str()).collect();
            for metric in metrics {
                let rows: Vec<&TableCellRow> =
                    t.rows.iter().filter(|r| r.metric == metric).collect();
                let means: Vec<f64> = rows.iter().filter_map(|r| r.mean).collect();
                if means.is_empty() {
                    continue;
                }
                let best = if higher_is_better(metric) {
                    means.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                } else {
                    means.iter().copied().fold(f64::INFINITY, f64::min)
                };
                if !rows.iter().all(|r| r.best == (r.mean == Some(best))) {
                    return Err(input_error(
                        &path(t.name),
                        format!(
                            "`best` of {metric} is not the {} mean, the direction the verdicts judge by",
                            direction(metric)
                        ),
                    ));
                }
            }
        }
        let table1 = self.table("table1");
        for kind in STUDY_COLUMNS {
            let label = kind.label();
            let values = column_settings(&self.metrics, kind, Condition::Id);
            let row = table1.row("success_rate", &label).filter(|r| r.n > 0);
            match (values.is_empty(), row) {
                (true, None) => continue,
                (false, Some(row)) => {
                    let ours = mean_of(values.iter().map(|s| s.success_rate));
                    let theirs = row.mean.unwrap_or(f64::NAN);
                    let close = ours.is_some_and(|m| {
                        (m - theirs).abs() <= CONSISTENCY_REL_TOLERANCE * m.abs().max(theirs.abs())
                    });
                    if !close {
                        return Err(input_error(
                            &path("table1"),
                            format!(
                                "stale: {label} SR mean {theirs:?} there, {ours:?} from metrics.parquet; rerun `analysis table {}`",
                                self.dir.display()
                            ),
                        ));
                    }
                }
                _ => {
                    return Err(input_error(
                        &path("table1"),
                        format!(
                            "table1.parquet and metrics.parquet disagree on whether {label} exists"
                        ),
                    ))
                }
            }
        }
        Ok(())
    }
}
