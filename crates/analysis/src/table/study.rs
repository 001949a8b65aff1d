//! The study's tables (Table 1, the per-δ table, the CI/DDI table, Table 1 at an
//! out-of-distribution condition): [`Table`], built from a [`RunSet`] by [`table1`],
//! [`table_delta`], [`table_ci_ddi`] and [`table_ood`].

use super::paired::PairedTest;
use super::runs::{Cell, MatchedSetting, RunSet};
use super::spec::{
    ColumnKind, MetricSpec, ALL_DELAYS, CI_DDI_METRICS, POSITIVE_DELAYS, TABLE_METRICS,
};
use crate::error::TableError;
use crate::schema::Condition;
use crate::statistic::{mean, sample_sd};

/// One cell: a metric's summary in one column.
#[derive(Debug, Clone, PartialEq)]
pub struct CellStats {
    /// Matched settings with a value.
    pub n: usize,
    /// Mean over those settings.
    pub mean: Option<f64>,
    /// Sample sd (n − 1) over those settings.
    pub sd: Option<f64>,
    /// The test against the reference column (`None` for the reference itself).
    pub test: Option<PairedTest>,
    /// Whether this column has the best mean of the row.
    pub best: bool,
}

/// A finished table: cells per metric and column, plus the notes its header prints.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem (`table1`, `table_delta`, `table_ci_ddi`, `table_reach16`, `table_hold2`).
    pub name: &'static str,
    /// Title line.
    pub title: String,
    /// Column labels.
    pub columns: Vec<String>,
    /// Matched settings with at least one run, per column.
    pub column_settings: Vec<usize>,
    /// Runs feeding each column.
    pub column_runs: Vec<usize>,
    /// Diverged runs feeding each column.
    pub column_diverged: Vec<usize>,
    /// Partial cells (fewer than all of [`POSITIVE_DELAYS`]) per column.
    pub column_partial: Vec<usize>,
    /// Index of the reference column.
    pub reference: usize,
    /// Bonferroni factor.
    pub comparisons: usize,
    /// Metric names, one row each.
    pub metrics: Vec<&'static str>,
    /// `cells[metric][column]`.
    pub cells: Vec<Vec<CellStats>>,
    /// Whether the best mean of a row is marked.
    pub mark_best: bool,
    /// Header lines: run census, partial cells, exclusions.
    pub notes: Vec<String>,
    /// Every exclusion note's parts: the metric and which settings of which columns.
    exclusions: Vec<(&'static str, String)>,
}

impl Table {
    /// Every note that names a setting excluded from a test (for printing).
    pub fn exclusion_notes(&self) -> impl Iterator<Item = &String> {
        self.notes.iter().filter(|n| n.starts_with("excluded"))
    }

    /// The notes for a terminal: as [`Table::notes`], but the exclusions that name the same
    /// settings of the same two columns for several metrics said once, with those metrics.
    pub fn summarised_notes(&self) -> Vec<String> {
        let mut lines: Vec<String> = self
            .notes
            .iter()
            .filter(|n| !n.starts_with("excluded"))
            .cloned()
            .collect();
        let mut groups: Vec<(&str, Vec<&str>)> = Vec::new();
        for (metric, which) in &self.exclusions {
            match groups.iter_mut().find(|(w, _)| w == which) {
                Some((_, metrics)) => metrics.push(metric),
                None => groups.push((which, vec![metric])),
            }
        }
        for (which, metrics) in groups {
            let named: Vec<String> = metrics.iter().map(|m| format!("`{m}`")).collect();
            lines.push(match named.len() {
                1 => format!("excluded from the test of {}, {which}", named[0]),
                n => format!(
                    "excluded from the tests of {n} metrics ({}), {which}",
                    named.join(", ")
                ),
            });
        }
        lines
    }
}

/// What a table holds: `columns[reference]` is the reference; every other column is tested
/// against it with Bonferroni factor `comparisons`.
struct TableSpec<'a> {
    name: &'static str,
    title: String,
    /// The condition whose (condition, `none`) rows fill the cells.
    condition: Condition,
    columns: &'a [ColumnKind],
    reference: usize,
    comparisons: usize,
    metrics: &'a [MetricSpec],
    mark_best: bool,
}

/// Builds the table `spec` describes from the run set.
fn build(runs: &RunSet, spec: TableSpec<'_>) -> Result<Table, TableError> {
    let TableSpec {
        name,
        title,
        condition,
        columns,
        reference,
        comparisons,
        metrics,
        mark_best,
    } = spec;
    let cells_by_column: Vec<std::collections::BTreeMap<MatchedSetting, Cell>> = columns
        .iter()
        .map(|&c| runs.column_cells(c, metrics, condition))
        .collect::<Result<_, _>>()?;
    let labels: Vec<String> = columns.iter().map(|c| c.label()).collect();
    let mut notes = runs.census_notes(condition);
    for (j, col) in cells_by_column.iter().enumerate() {
        let partial: Vec<String> = col
            .iter()
            .filter(|(_, c)| c.partial)
            .map(|(s, c)| format!("{s} (δ {})", join(&c.delays)))
            .collect();
        if !partial.is_empty() {
            notes.push(format!(
                "partial cells in {}: {} matched setting(s) averaged over fewer than δ {}: {}",
                labels[j],
                partial.len(),
                join(&POSITIVE_DELAYS),
                partial.join("; ")
            ));
        }
    }

    let mut cells = Vec::with_capacity(metrics.len());
    let mut exclusions = Vec::new();
    for (mi, metric) in metrics.iter().enumerate() {
        let values: Vec<std::collections::BTreeMap<MatchedSetting, f64>> = cells_by_column
            .iter()
            .map(|col| {
                col.iter()
                    .filter_map(|(s, c)| c.values[mi].map(|v| (*s, v)))
                    .collect()
            })
            .collect();
        let mut row = Vec::with_capacity(columns.len());
        for (j, vals) in values.iter().enumerate() {
            let v: Vec<f64> = vals.values().copied().collect();
            let test = if j == reference {
                None
            } else {
                Some(PairedTest::of(vals, &values[reference], comparisons)?)
            };
            if let Some(t) = &test {
                if !t.excluded.is_empty() {
                    let missing = |s: &MatchedSetting| {
                        if vals.contains_key(s) {
                            labels[reference].as_str()
                        } else {
                            labels[j].as_str()
                        }
                    };
                    let list: Vec<String> = t
                        .excluded
                        .iter()
                        .map(|s| format!("{s} (no {})", missing(s)))
                        .collect();
                    let which = format!(
                        "{} vs {}: {} matched setting(s): {}",
                        labels[j],
                        labels[reference],
                        t.excluded.len(),
                        list.join("; ")
                    );
                    notes.push(format!(
                        "excluded from the test of `{}`, {which}",
                        metric.name
                    ));
                    exclusions.push((metric.name, which));
                }
            }
            row.push(CellStats {
                n: v.len(),
                mean: mean(&v),
                sd: sample_sd(&v),
                test,
                best: false,
            });
        }
        if mark_best {
            mark_best_mean(&mut row, metric.higher_is_better);
        }
        cells.push(row);
    }
    Ok(Table {
        name,
        title,
        columns: labels,
        column_settings: cells_by_column.iter().map(|c| c.len()).collect(),
        column_runs: cells_by_column
            .iter()
            .map(|c| c.values().map(|x| x.runs).sum())
            .collect(),
        column_diverged: cells_by_column
            .iter()
            .map(|c| c.values().map(|x| x.diverged).sum())
            .collect(),
        column_partial: cells_by_column
            .iter()
            .map(|c| c.values().filter(|x| x.partial).count())
            .collect(),
        reference,
        comparisons,
        metrics: metrics.iter().map(|m| m.name).collect(),
        cells,
        mark_best,
        notes,
        exclusions,
    })
}

fn join(v: &[usize]) -> String {
    v.iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Marks the column(s) with the best mean (all of them on an exact tie).
fn mark_best_mean(row: &mut [CellStats], higher_is_better: bool) {
    let best = row.iter().filter_map(|c| c.mean).reduce(|a, b| {
        if higher_is_better {
            a.max(b)
        } else {
            a.min(b)
        }
    });
    if let Some(best) = best {
        for c in row.iter_mut() {
            c.best = c.mean == Some(best);
        }
    }
}

/// Table 1 (docs/protocol.md §6): Bi w/ CC d>0 (reference), Bi w/ CC d=0, Bi w/o CC, Monolithic;
/// Bonferroni ×3.
///
/// # Errors
/// [`TableError`] on duplicate runs in a cell or a failing test.
pub(crate) fn table1(runs: &RunSet) -> Result<Table, TableError> {
    let columns = [
        ColumnKind::CcPositiveDelay,
        ColumnKind::CcDelay(0),
        ColumnKind::Bilateral,
        ColumnKind::Monolithic,
    ];
    build(
        runs,
        TableSpec {
            name: "table1",
            title: "Table 1: matched-setting means ± sd, (id, none) rows; paired Wilcoxon vs Bi w/ CC, d>0, Bonferroni ×3".to_string(),
            condition: Condition::Id,
            columns: &columns,
            reference: 0,
            comparisons: 3,
            metrics: &TABLE_METRICS,
            mark_best: true,
        },
    )
}

/// The per-δ table: Bi w/ CC at each δ ∈ {0, 5, 10, 20}, each tested against Bi w/o CC
/// (the last column, the reference), Bonferroni ×4.
///
/// # Errors
/// As [`table1`].
pub(crate) fn table_delta(runs: &RunSet) -> Result<Table, TableError> {
    let mut columns: Vec<ColumnKind> = ALL_DELAYS.iter().map(|&d| ColumnKind::CcDelay(d)).collect();
    columns.push(ColumnKind::Bilateral);
    build(
        runs,
        TableSpec {
            name: "table_delta",
            title: "Per-δ table: matched-setting means ± sd, (id, none) rows; paired Wilcoxon vs Bi w/o CC, Bonferroni ×4".to_string(),
            condition: Condition::Id,
            columns: &columns,
            reference: ALL_DELAYS.len(),
            comparisons: ALL_DELAYS.len(),
            metrics: &TABLE_METRICS,
            mark_best: true,
        },
    )
}

/// The CI/DDI table at δ = 0: Bi w/ CC d=0 against Bi w/o CC (reference), one comparison.
///
/// # Errors
/// As [`table1`].
pub(crate) fn table_ci_ddi(runs: &RunSet) -> Result<Table, TableError> {
    build(
        runs,
        TableSpec {
            name: "table_ci_ddi",
            title: "CI and DDI at δ = 0: matched-setting means ± sd, (id, none) rows; paired Wilcoxon, Bi w/ CC vs Bi w/o CC".to_string(),
            condition: Condition::Id,
            columns: &[ColumnKind::CcDelay(0), ColumnKind::Bilateral],
            reference: 1,
            comparisons: 1,
            metrics: &CI_DDI_METRICS,
            mark_best: false,
        },
    )
}

/// Table 1's columns, metrics, reference (Bi w/ CC, d>0) and Bonferroni ×3 at an
/// out-of-distribution condition: the cells hold the runs' (`condition`, `none`) rows. File stem
/// `table_reach16` or `table_hold2` ([`OOD_CONDITIONS`](super::OOD_CONDITIONS)).
///
/// # Errors
/// As [`table1`]; [`TableError::NotOod`] for a condition outside [`OOD_CONDITIONS`](super::OOD_CONDITIONS).
pub(crate) fn table_ood(runs: &RunSet, condition: Condition) -> Result<Table, TableError> {
    let name = match condition {
        Condition::Reach16 => "table_reach16",
        Condition::Hold2 => "table_hold2",
        other => return Err(TableError::NotOod(other.as_str())),
    };
    let columns = [
        ColumnKind::CcPositiveDelay,
        ColumnKind::CcDelay(0),
        ColumnKind::Bilateral,
        ColumnKind::Monolithic,
    ];
    let c = condition.as_str();
    build(
        runs,
        TableSpec {
            name,
            title: format!(
                "Table 1 at {c}: matched-setting means ± sd, ({c}, none) rows; paired Wilcoxon vs Bi w/ CC, d>0, Bonferroni ×3"
            ),
            condition,
            columns: &columns,
            reference: 0,
            comparisons: 3,
            metrics: &TABLE_METRICS,
            mark_best: true,
        },
    )
}
