//! The effect of the energy cost λ: per model variant, each λ of the runs above the
//! lowest one (the reference, λ = 0 in every sweep of this project) against the reference,
//! paired by (k, seed) on the (`id`, `none`) rows.
//!
//! A cell is mean ± sample sd over the runs of one variant at one λ; the test of a λ is the
//! two-sided paired Wilcoxon signed-rank test of its value against the reference λ's at the same
//! (k, seed), Bonferroni × (variants × the λ tested) per metric; the mean difference is the mean
//! over those pairs of value(λ) − value(reference λ), in the metric's unit (`success_rate` a
//! fraction, `energy` the §5 energetic cost). A (k, seed) present at only one of the two λ is
//! left out of that test and named in the notes. Written as `table_lambda.{md,parquet}`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::paired::{PairedTest, TestColumns};
use super::runs::{Cell, MatchedSetting, RunSet};
use super::spec::{ColumnKind, MetricSpec, SIGNIFICANCE_LEVEL, TABLE_METRICS};
use crate::error::TableError;
use crate::schema::{parquet_row, Condition};
use crate::statistic::{mean, sample_sd};
use crate::text::number::{mean_sd, number, optional};
use crate::text::MdTable;

/// The table's file stem.
pub const LAMBDA_TABLE_NAME: &str = "table_lambda";

/// The metrics of the λ table: success rate and energy (Table 1's rows of those names).
pub(crate) const LAMBDA_METRICS: [MetricSpec; 2] = [TABLE_METRICS[0], TABLE_METRICS[5]];

/// The model variants, one row group each: Bi w/ CC at each δ, Bi w/o CC, Monolithic.
pub(crate) const LAMBDA_VARIANTS: [ColumnKind; 6] = [
    ColumnKind::CcDelay(0),
    ColumnKind::CcDelay(5),
    ColumnKind::CcDelay(10),
    ColumnKind::CcDelay(20),
    ColumnKind::Bilateral,
    ColumnKind::Monolithic,
];

/// What a λ pairs on: the matched setting without λ, ordered by k, then seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NoiseSeed {
    /// Motor-noise gain k.
    pub noise_k: f64,
    /// Seed.
    pub seed: u64,
}

impl Eq for NoiseSeed {}

impl Ord for NoiseSeed {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.noise_k
            .total_cmp(&other.noise_k)
            .then(self.seed.cmp(&other.seed))
    }
}

impl PartialOrd for NoiseSeed {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// One cell: a metric of one variant at one λ.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LambdaCell {
    /// The metric (a `metrics.parquet` column).
    pub metric: &'static str,
    /// The variant's label (as the other tables' column labels, e.g. `Bi w/ CC, d=5`).
    pub variant: String,
    /// This cell's λ.
    pub energy_lambda: f64,
    /// Runs with a value.
    pub n: usize,
    /// Mean over them.
    pub mean: Option<f64>,
    /// Sample sd over them.
    pub sd: Option<f64>,
    /// The test against the reference λ (`None` for the reference λ itself).
    pub test: Option<PairedTest<NoiseSeed>>,
}

/// The finished λ table.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LambdaTable {
    /// File stem, [`LAMBDA_TABLE_NAME`].
    pub name: &'static str,
    /// Title line.
    pub title: String,
    /// The λ of the runs, ascending; the first is the reference (none if there are no runs).
    pub lambdas: Vec<f64>,
    /// Bonferroni factor per metric: variants × (λ − 1).
    pub comparisons: usize,
    /// Cells metric-major, then variant in [`LAMBDA_VARIANTS`] order, then λ ascending.
    pub cells: Vec<LambdaCell>,
    /// Header lines: run census and exclusions.
    pub notes: Vec<String>,
}

/// Per (k, seed), the `metric` values of `variant`'s runs at λ = `lambda`.
fn values_at(
    cells: &BTreeMap<MatchedSetting, Cell>,
    metric: usize,
    lambda: f64,
) -> BTreeMap<NoiseSeed, f64> {
    cells
        .iter()
        .filter(|(s, _)| s.energy_lambda.total_cmp(&lambda).is_eq())
        .filter_map(|(s, c)| {
            c.values[metric].map(|v| {
                (
                    NoiseSeed {
                        noise_k: s.noise_k,
                        seed: s.seed,
                    },
                    v,
                )
            })
        })
        .collect()
}

/// The exclusion note of one test, or `None` when nothing was left out.
fn exclusion_note(cell: &LambdaCell, reference_lambda: f64) -> Option<String> {
    let test = cell.test.as_ref()?;
    if test.excluded.is_empty() {
        return None;
    }
    let list: Vec<String> = test
        .excluded
        .iter()
        .map(|s| format!("k={}, seed={}", s.noise_k, s.seed))
        .collect();
    Some(format!(
        "excluded from the test of `{}`, {} λ={} vs λ={}: {} (k, seed) pair(s) with a run at only one λ: {}",
        cell.metric,
        cell.variant,
        cell.energy_lambda,
        reference_lambda,
        test.excluded.len(),
        list.join("; ")
    ))
}

/// The λ table: per variant of [`LAMBDA_VARIANTS`] and metric of [`LAMBDA_METRICS`],
/// each λ of the runs against the lowest, paired by (k, seed).
///
/// # Errors
/// [`TableError::DuplicateCell`] for two runs of one variant at one setting; a failing test.
pub(crate) fn table_lambda(runs: &RunSet) -> Result<LambdaTable, TableError> {
    let lambdas = runs.energy_lambdas();
    let comparisons = LAMBDA_VARIANTS.len() * lambdas.len().saturating_sub(1);
    let by_variant: Vec<_> = LAMBDA_VARIANTS
        .iter()
        .map(|&v| runs.column_cells(v, &LAMBDA_METRICS, Condition::Id))
        .collect::<Result<_, _>>()?;
    let mut cells = Vec::new();
    let mut notes = runs.census_notes(Condition::Id);
    for (mi, metric) in LAMBDA_METRICS.iter().enumerate() {
        for (variant, column) in LAMBDA_VARIANTS.iter().zip(&by_variant) {
            let reference = lambdas.first().map(|&l| values_at(column, mi, l));
            for (li, &lambda) in lambdas.iter().enumerate() {
                let values = values_at(column, mi, lambda);
                let v: Vec<f64> = values.values().copied().collect();
                let test = match (&reference, li) {
                    (Some(r), li) if li > 0 => Some(PairedTest::of(&values, r, comparisons)?),
                    _ => None,
                };
                let cell = LambdaCell {
                    metric: metric.name,
                    variant: variant.label(),
                    energy_lambda: lambda,
                    n: v.len(),
                    mean: mean(&v),
                    sd: sample_sd(&v),
                    test,
                };
                notes.extend(exclusion_note(&cell, lambdas[0]));
                cells.push(cell);
            }
        }
    }
    let reference = lambdas
        .first()
        .map_or_else(|| "–".to_string(), |&l| number(l));
    Ok(LambdaTable {
        name: LAMBDA_TABLE_NAME,
        title: format!(
            "λ table: per variant, each λ against λ = {reference} paired by (k, seed), (id, none) rows; \
             paired Wilcoxon, Bonferroni ×{comparisons}"
        ),
        lambdas,
        comparisons,
        cells,
        notes,
    })
}

impl LambdaTable {
    /// The reference λ (the lowest), if there are runs.
    pub fn reference_lambda(&self) -> Option<f64> {
        self.lambdas.first().copied()
    }

    /// The Markdown text: title, notes, one line per (metric, variant, λ) with the mean ± sd,
    /// and for λ above the reference the pairs, the mean difference ± sd, the test and `\*`
    /// where significant; then the legend.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# {}\n", self.title);
        for note in &self.notes {
            let _ = writeln!(s, "- {note}");
        }
        let padj = format!("p ×{}", self.comparisons);
        let mut table = MdTable::new(&[
            "metric",
            "variant",
            "λ",
            "n",
            "mean ± sd",
            "pairs",
            "mean difference ± sd",
            "statistic",
            "p",
            padj.as_str(),
        ])
        .align("llrrrrrrrr");
        for c in &self.cells {
            let (pairs, diff, stat, p, padj) = match &c.test {
                Some(t) => (
                    t.n_paired.to_string(),
                    format!(
                        "{}{}",
                        mean_sd(t.mean_difference, t.sd_difference),
                        if t.significant { "\\*" } else { "" }
                    ),
                    optional(t.statistic),
                    optional(t.p_value),
                    optional(t.p_adjusted),
                ),
                None => (
                    "reference".to_string(),
                    String::new(),
                    String::new(),
                    String::new(),
                    String::new(),
                ),
            };
            table.row([
                c.metric.to_string(),
                c.variant.clone(),
                number(c.energy_lambda),
                c.n.to_string(),
                mean_sd(c.mean, c.sd),
                pairs,
                diff,
                stat,
                p,
                padj,
            ]);
        }
        s.push('\n');
        s.push_str(&table.render());
        let _ = writeln!(
            s,
            "\nMean ± sample sd (n − 1) over the runs of a variant at one λ. Mean difference: \
             value at λ minus value at the reference λ of the same (k, seed), mean ± sample sd \
             over those pairs. \\* two-sided paired Wilcoxon signed-rank test of the same pairs, \
             Bonferroni ×{}, adjusted p < {SIGNIFICANCE_LEVEL}.",
            self.comparisons
        );
        s
    }

    /// One [`LambdaCellRow`] per cell, in cell order.
    pub fn to_rows(&self) -> Vec<LambdaCellRow> {
        let reference = self.reference_lambda().unwrap_or(f64::NAN);
        self.cells
            .iter()
            .map(|c| {
                let t = c.test.as_ref();
                LambdaCellRow {
                    table: self.name.to_string(),
                    metric: c.metric.to_string(),
                    variant: c.variant.clone(),
                    energy_lambda: c.energy_lambda,
                    reference_lambda: reference,
                    n: c.n as i64,
                    mean: c.mean,
                    sd: c.sd,
                    n_paired: t.map(|t| t.n_paired as i64),
                    n_excluded: t.map(|t| t.excluded.len() as i64),
                    test: TestColumns::of(t),
                    comparisons: self.comparisons as i64,
                }
            })
            .collect()
    }
}

parquet_row! {
    /// One cell of the λ table as stored in `table_lambda.parquet`. Test columns are null at the
    /// reference λ.
    #[derive(Debug, Clone, PartialEq)]
    pub(crate) struct LambdaCellRow in "table_lambda.parquet" {
        /// `table_lambda`.
        table: String,
        /// The metric (`success_rate` or `energy`).
        metric: String,
        /// The variant's label.
        variant: String,
        /// This row's λ.
        energy_lambda: f64,
        /// The reference λ (the lowest of the runs).
        reference_lambda: f64,
        /// Runs with a value.
        n: i64,
        /// Mean over them.
        mean: Option<f64>,
        /// Sample sd over them.
        sd: Option<f64>,
        /// (k, seed) pairs in the test.
        n_paired: Option<i64>,
        /// (k, seed) left out of the test (a run at only one of the two λ).
        n_excluded: Option<i64>,
        /// The test against the reference λ: value(λ) − value(reference λ) over the pairs, in the
        /// metric's unit, and the Wilcoxon test with its Bonferroni-adjusted p.
        test: TestColumns,
        /// Bonferroni factor.
        comparisons: i64,
    }
}
