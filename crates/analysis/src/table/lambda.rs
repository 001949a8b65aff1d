//! The effect of the energy cost λ: per model variant and pooled over the variants, each λ of
//! the runs above the lowest one (the reference, λ = 0 in every sweep of this project) against
//! the reference, paired by (variant, k, seed) on the (`id`, `none`) rows.
//!
//! A cell is mean ± sample sd over the runs of one variant (or of all of them) at one λ; the test
//! of a λ is the two-sided paired Wilcoxon signed-rank test of its value against the reference
//! λ's at the same (variant, k, seed); Bonferroni per metric × (variants × the λ tested) for the
//! per-variant tests and × (the λ tested) for the pooled ones. The mean difference is the mean
//! over those pairs of value(λ) − value(reference λ), in the metric's unit (`success_rate` a
//! fraction, `energy` the §5 energetic cost). A (variant, k, seed) present at only one of the two
//! λ is left out of that test and named in the notes. Pooling matters because a variant has few
//! pairs (8 in a 4 k × 2 seed grid), and with n pairs no p below 2/2ⁿ exists
//! ([`crate::statistic::smallest_two_sided_p`]). Written as `table_lambda.{md,parquet}`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::paired::{PairedTest, TestColumns};
use super::runs::{Cell, MatchedSetting, RunSet};
use super::spec::{ColumnKind, MetricSpec, POOLED, SIGNIFICANCE_LEVEL, TABLE_METRICS};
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

/// What a λ pairs on: the variant and the matched setting without λ, ordered by variant, k,
/// then seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LambdaPair {
    /// The variant, its index in [`LAMBDA_VARIANTS`].
    pub variant: usize,
    /// Motor-noise gain k.
    pub noise_k: f64,
    /// Seed.
    pub seed: u64,
}

impl Eq for LambdaPair {}

impl Ord for LambdaPair {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.variant
            .cmp(&other.variant)
            .then(self.noise_k.total_cmp(&other.noise_k))
            .then(self.seed.cmp(&other.seed))
    }
}

impl PartialOrd for LambdaPair {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// One cell: a metric of one variant, or of all of them, at one λ.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LambdaCell {
    /// The metric (a `metrics.parquet` column).
    pub metric: &'static str,
    /// The variant's label (as the other tables' column labels, e.g. `Bi w/ CC, d=5`), or
    /// [`POOLED`] for the runs of every variant.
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
    pub test: Option<PairedTest<LambdaPair>>,
    /// Its Bonferroni factor: [`LambdaTable::comparisons`] for a variant,
    /// [`LambdaTable::pooled_comparisons`] pooled.
    pub comparisons: usize,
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
    /// Bonferroni factor of a variant's test, per metric: variants × (λ − 1).
    pub comparisons: usize,
    /// Bonferroni factor of a pooled test, per metric: λ − 1.
    pub pooled_comparisons: usize,
    /// Cells metric-major, then variant in [`LAMBDA_VARIANTS`] order and [`POOLED`] last, then
    /// λ ascending.
    pub cells: Vec<LambdaCell>,
    /// Header lines: run census and exclusions.
    pub notes: Vec<String>,
}

/// Per (k, seed), the `metric` values of the runs at λ = `lambda` of the variant whose
/// [`LAMBDA_VARIANTS`] index is `variant` and whose cells are `cells`.
fn values_at(
    variant: usize,
    cells: &BTreeMap<MatchedSetting, Cell>,
    metric: usize,
    lambda: f64,
) -> BTreeMap<LambdaPair, f64> {
    cells
        .iter()
        .filter(|(s, _)| s.energy_lambda.total_cmp(&lambda).is_eq())
        .filter_map(|(s, c)| {
            c.values[metric].map(|v| {
                (
                    LambdaPair {
                        variant,
                        noise_k: s.noise_k,
                        seed: s.seed,
                    },
                    v,
                )
            })
        })
        .collect()
}

/// One cell from the values at its λ and, above the reference λ, the values at the reference.
fn cell(
    metric: &'static str,
    variant: String,
    energy_lambda: f64,
    values: &BTreeMap<LambdaPair, f64>,
    reference: Option<&BTreeMap<LambdaPair, f64>>,
    comparisons: usize,
) -> Result<LambdaCell, TableError> {
    let v: Vec<f64> = values.values().copied().collect();
    Ok(LambdaCell {
        metric,
        variant,
        energy_lambda,
        n: v.len(),
        mean: mean(&v),
        sd: sample_sd(&v),
        test: reference
            .map(|r| PairedTest::of(values, r, comparisons))
            .transpose()?,
        comparisons,
    })
}

/// The exclusion note of one test, or `None` when nothing was left out.
fn exclusion_note(cell: &LambdaCell, reference_lambda: f64) -> Option<String> {
    let test = cell.test.as_ref()?;
    if test.excluded.is_empty() {
        return None;
    }
    let pooled = cell.variant == POOLED;
    let list: Vec<String> = test
        .excluded
        .iter()
        .map(|s| {
            let variant = if pooled {
                format!("{} ", LAMBDA_VARIANTS[s.variant].label())
            } else {
                String::new()
            };
            format!("{variant}k={}, seed={}", s.noise_k, s.seed)
        })
        .collect();
    Some(format!(
        "excluded from the test of `{}`, {} λ={} vs λ={}: {} {} pair(s) with a run at only one λ: {}",
        cell.metric,
        cell.variant,
        cell.energy_lambda,
        reference_lambda,
        test.excluded.len(),
        if pooled { "(variant, k, seed)" } else { "(k, seed)" },
        list.join("; ")
    ))
}

/// The λ table: per variant of [`LAMBDA_VARIANTS`], then pooled over them, and per metric of
/// [`LAMBDA_METRICS`], each λ of the runs against the lowest, paired by (variant, k, seed).
///
/// # Errors
/// [`TableError::DuplicateCell`] for two runs of one variant at one setting; a failing test.
pub(crate) fn table_lambda(runs: &RunSet) -> Result<LambdaTable, TableError> {
    let lambdas = runs.energy_lambdas();
    let pooled_comparisons = lambdas.len().saturating_sub(1);
    let comparisons = LAMBDA_VARIANTS.len() * pooled_comparisons;
    let by_variant: Vec<_> = LAMBDA_VARIANTS
        .iter()
        .map(|&v| runs.column_cells(v, &LAMBDA_METRICS, Condition::Id))
        .collect::<Result<_, _>>()?;
    let mut cells = Vec::new();
    let mut notes = runs.census_notes(Condition::Id);
    for (mi, metric) in LAMBDA_METRICS.iter().enumerate() {
        // Per λ, the values of each variant, then of all of them (the pooled group).
        let values: Vec<Vec<BTreeMap<LambdaPair, f64>>> = lambdas
            .iter()
            .map(|&lambda| {
                let per_variant: Vec<_> = by_variant
                    .iter()
                    .enumerate()
                    .map(|(vi, column)| values_at(vi, column, mi, lambda))
                    .collect();
                let pooled = per_variant
                    .iter()
                    .flatten()
                    .map(|(k, v)| (*k, *v))
                    .collect();
                per_variant.into_iter().chain([pooled]).collect()
            })
            .collect();
        let groups = LAMBDA_VARIANTS
            .iter()
            .map(|v| (v.label(), comparisons))
            .chain([(POOLED.to_string(), pooled_comparisons)]);
        for (gi, (label, factor)) in groups.enumerate() {
            for (li, &lambda) in lambdas.iter().enumerate() {
                let reference = (li > 0).then(|| &values[0][gi]);
                let cell = cell(
                    metric.name,
                    label.clone(),
                    lambda,
                    &values[li][gi],
                    reference,
                    factor,
                )?;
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
            "λ table: per variant and pooled, each λ against λ = {reference} paired by (variant, k, seed), \
             (id, none) rows; paired Wilcoxon, Bonferroni ×{comparisons} per variant, ×{pooled_comparisons} pooled"
        ),
        lambdas,
        comparisons,
        pooled_comparisons,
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
            "p adjusted",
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
             over those pairs ({POOLED}: the runs of every variant, paired by variant, k and \
             seed). \\* two-sided paired Wilcoxon signed-rank test of the same pairs, Bonferroni \
             ×{} per variant and ×{} {POOLED}, adjusted p < {SIGNIFICANCE_LEVEL}.",
            self.comparisons, self.pooled_comparisons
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
                    comparisons: c.comparisons as i64,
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
        /// The variant's label, or `pooled` for the runs of every variant.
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
        /// (k, seed) pairs in the test ((variant, k, seed) pooled).
        n_paired: Option<i64>,
        /// Pairs left out of the test (a run at only one of the two λ).
        n_excluded: Option<i64>,
        /// The test against the reference λ: value(λ) − value(reference λ) over the pairs, in the
        /// metric's unit, and the Wilcoxon test with its Bonferroni-adjusted p.
        test: TestColumns,
        /// Bonferroni factor: variants × (λ − 1) for a variant, λ − 1 pooled.
        comparisons: i64,
    }
}
