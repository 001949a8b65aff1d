//! A [`Table`] as Markdown and as Parquet rows; both depend only on the table (no timestamps).

use std::fmt::Write as _;

use super::spec::SIGNIFICANCE_LEVEL;
use super::study::Table;
use crate::schema::parquet_row;
use crate::text::number::{mean_sd, optional};
use crate::text::MdTable;

impl Table {
    /// The Markdown text: title, header notes, the table (mean ± sd, `\*` where significant,
    /// bold best mean), the legend and the tests' details.
    pub(crate) fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# {}\n", self.title);
        for note in &self.notes {
            let _ = writeln!(s, "- {note}");
        }
        for (j, label) in self.columns.iter().enumerate() {
            let _ = writeln!(
                s,
                "- column {label}: {} matched setting(s), {} run(s), {} diverged, {} partial cell(s)",
                self.column_settings[j], self.column_runs[j], self.column_diverged[j], self.column_partial[j]
            );
        }
        s.push('\n');
        let header: Vec<&str> = std::iter::once("metric")
            .chain(self.columns.iter().map(String::as_str))
            .collect();
        let mut table = MdTable::new(&header);
        for (mi, metric) in self.metrics.iter().enumerate() {
            let cells = self.cells[mi].iter().map(|cell| {
                let body = mean_sd(cell.mean, cell.sd);
                let body = if cell.best {
                    format!("**{body}**")
                } else {
                    body
                };
                let star = if cell.test.as_ref().is_some_and(|t| t.significant) {
                    "\\*"
                } else {
                    ""
                };
                format!("{body}{star}")
            });
            table.row(std::iter::once(metric.to_string()).chain(cells));
        }
        s.push_str(&table.render());
        let reference = &self.columns[self.reference];
        let _ = write!(
            s,
            "\n\\* two-sided paired Wilcoxon signed-rank test against {reference} over matched settings, \
             Bonferroni ×{}, adjusted p < {SIGNIFICANCE_LEVEL}.",
            self.comparisons
        );
        if self.mark_best {
            s.push_str(" **Bold**: best mean (highest success_rate, lowest otherwise).");
        }
        s.push_str(" Mean ± sample sd (n − 1) over matched settings (λ, k, seed).\n\n");
        let padj = format!("p ×{}", self.comparisons);
        let mut tests = MdTable::new(&[
            "metric",
            "column",
            "n",
            "n paired",
            "excluded",
            "statistic",
            "p",
            padj.as_str(),
        ])
        .align("llrrrrrr");
        for (mi, metric) in self.metrics.iter().enumerate() {
            for (j, cell) in self.cells[mi].iter().enumerate() {
                let Some(t) = &cell.test else { continue };
                tests.row([
                    metric.to_string(),
                    self.columns[j].clone(),
                    cell.n.to_string(),
                    t.n_paired.to_string(),
                    t.excluded.len().to_string(),
                    optional(t.statistic),
                    optional(t.p_value),
                    optional(t.p_adjusted),
                ]);
            }
        }
        s.push_str(&tests.render());
        s
    }

    /// One [`TableCellRow`] per (metric, column), metric-major.
    pub(crate) fn to_rows(&self) -> Vec<TableCellRow> {
        let mut rows = Vec::new();
        for (mi, metric) in self.metrics.iter().enumerate() {
            for (j, cell) in self.cells[mi].iter().enumerate() {
                let t = cell.test.as_ref();
                rows.push(TableCellRow {
                    table: self.name.to_string(),
                    metric: metric.to_string(),
                    column: self.columns[j].clone(),
                    reference: self.columns[self.reference].clone(),
                    n: cell.n as i64,
                    mean: cell.mean,
                    sd: cell.sd,
                    n_paired: t.map(|t| t.n_paired as i64),
                    n_excluded: t.map(|t| t.excluded.len() as i64),
                    statistic: t.and_then(|t| t.statistic),
                    p_value: t.and_then(|t| t.p_value),
                    p_adjusted: t.and_then(|t| t.p_adjusted),
                    significant: t.map(|t| t.significant),
                    best: cell.best,
                    comparisons: self.comparisons as i64,
                    partial_cells: self.column_partial[j] as i64,
                });
            }
        }
        rows
    }
}

parquet_row! {
    /// One cell of a table as stored in `table1.parquet`, `table_delta.parquet`,
    /// `table_ci_ddi.parquet`. Test columns are null for the reference column.
    #[derive(Debug, Clone, PartialEq)]
    pub(crate) struct TableCellRow in "table1.parquet" {
        /// `table1`, `table_delta` or `table_ci_ddi`.
        table: String,
        /// The metric (a `metrics.parquet` column).
        metric: String,
        /// The column label (e.g. `Bi w/ CC, d>0`).
        column: String,
        /// The reference column's label.
        reference: String,
        /// Matched settings with a value.
        n: i64,
        /// Mean over them.
        mean: Option<f64>,
        /// Sample sd over them.
        sd: Option<f64>,
        /// Settings in the paired test.
        n_paired: Option<i64>,
        /// Settings excluded from the paired test (present in only one of the two columns).
        n_excluded: Option<i64>,
        /// Wilcoxon statistic min(R+, R−).
        statistic: Option<f64>,
        /// Two-sided p-value.
        p_value: Option<f64>,
        /// Bonferroni-adjusted p-value.
        p_adjusted: Option<f64>,
        /// Adjusted p < 0.05.
        significant: Option<bool>,
        /// Best mean of its row.
        best: bool,
        /// Bonferroni factor.
        comparisons: i64,
        /// Partial cells of the column (d>0 settings with fewer than three δ).
        partial_cells: i64,
    }
}
