//! The paired test every comparison uses ([`PairedTest`]): values paired by key, their
//! differences, the two-sided Wilcoxon signed-rank test with Bonferroni's factor.

use std::collections::BTreeMap;

use super::runs::MatchedSetting;
use super::spec::SIGNIFICANCE_LEVEL;
use crate::error::TableError;
use crate::schema::stored_struct;
use crate::statistic::{bonferroni, mean, sample_sd, wilcoxon_signed_rank};

/// The paired test of one column against its reference, for one metric, over the keys `K` both
/// have a value at (the study's tables pair by [`MatchedSetting`], the λ table by (k, seed)).
#[derive(Debug, Clone, PartialEq)]
pub struct PairedTest<K = MatchedSetting> {
    /// Keys with a value in both columns.
    pub n_paired: usize,
    /// Keys with a value in only one of the two columns (excluded from the test).
    pub excluded: Vec<K>,
    /// Mean over the pairs of column − reference, in the metric's unit; `None` without pairs.
    pub mean_difference: Option<f64>,
    /// Sample sd (n − 1) of those differences; `None` with fewer than two pairs.
    pub sd_difference: Option<f64>,
    /// Wilcoxon statistic min(R+, R−); `None` without pairs.
    pub statistic: Option<f64>,
    /// Two-sided p-value; `None` without pairs.
    pub p_value: Option<f64>,
    /// min(1, p · comparisons); `None` without pairs.
    pub p_adjusted: Option<f64>,
    /// `p_adjusted <` [`SIGNIFICANCE_LEVEL`] (`false` without pairs).
    pub significant: bool,
}

impl<K: Ord + Copy> PairedTest<K> {
    /// The test of `column` against `reference` at their common keys, Bonferroni ×`comparisons`.
    ///
    /// # Errors
    /// A failing Wilcoxon test.
    pub(crate) fn of(
        column: &BTreeMap<K, f64>,
        reference: &BTreeMap<K, f64>,
        comparisons: usize,
    ) -> Result<Self, TableError> {
        let (x, y, excluded) = pair_up(column, reference);
        Self::of_pairs(&x, &y, excluded, comparisons)
    }
}

impl<K> PairedTest<K> {
    /// The test of the pairs (`x[i]`, `y[i]`) (column, reference), Bonferroni ×`comparisons`,
    /// with the keys `excluded` from them.
    ///
    /// # Errors
    /// A failing Wilcoxon test (`x` and `y` of different lengths).
    pub(crate) fn of_pairs(
        x: &[f64],
        y: &[f64],
        excluded: Vec<K>,
        comparisons: usize,
    ) -> Result<Self, TableError> {
        let differences: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
        let test = wilcoxon_bonferroni(x, y, comparisons)?;
        Ok(PairedTest {
            n_paired: x.len(),
            excluded,
            mean_difference: mean(&differences),
            sd_difference: sample_sd(&differences),
            statistic: test.map(|t| t.0),
            p_value: test.map(|t| t.1),
            p_adjusted: test.map(|t| t.2),
            significant: test.is_some_and(|t| t.3),
        })
    }
}

stored_struct! {
    /// A [`PairedTest`] as a table file stores it: the differences and the test's result, each
    /// null where there is no test (columns `mean_difference` … `significant`).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct TestColumns {
        /// Mean over the pairs of column − reference, in the metric's unit.
        mean_difference: Option<f64>,
        /// Sample sd (n − 1) of those differences.
        sd_difference: Option<f64>,
        /// Wilcoxon statistic min(R+, R−).
        statistic: Option<f64>,
        /// Two-sided p-value.
        p_value: Option<f64>,
        /// min(1, p · comparisons).
        p_adjusted: Option<f64>,
        /// `p_adjusted <` [`SIGNIFICANCE_LEVEL`].
        significant: Option<bool>,
    }
}

impl TestColumns {
    /// The columns of `test`; all null for `None`.
    pub(crate) fn of<K>(test: Option<&PairedTest<K>>) -> Self {
        Self {
            mean_difference: test.and_then(|t| t.mean_difference),
            sd_difference: test.and_then(|t| t.sd_difference),
            statistic: test.and_then(|t| t.statistic),
            p_value: test.and_then(|t| t.p_value),
            p_adjusted: test.and_then(|t| t.p_adjusted),
            significant: test.map(|t| t.significant),
        }
    }
}

/// The values of `column` and `reference` at their common keys, in key order, and the keys
/// present in only one of the two.
fn pair_up<K: Ord + Copy>(
    column: &BTreeMap<K, f64>,
    reference: &BTreeMap<K, f64>,
) -> (Vec<f64>, Vec<f64>, Vec<K>) {
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut excluded = Vec::new();
    let all: std::collections::BTreeSet<&K> = column.keys().chain(reference.keys()).collect();
    for s in all {
        match (column.get(s), reference.get(s)) {
            (Some(a), Some(b)) => {
                x.push(*a);
                y.push(*b);
            }
            _ => excluded.push(*s),
        }
    }
    (x, y, excluded)
}

/// The two-sided paired Wilcoxon test of `x` against `y`, Bonferroni ×`comparisons`:
/// (statistic, p, adjusted p, adjusted p < [`SIGNIFICANCE_LEVEL`]); `None` without pairs.
fn wilcoxon_bonferroni(
    x: &[f64],
    y: &[f64],
    comparisons: usize,
) -> Result<Option<(f64, f64, f64, bool)>, TableError> {
    if x.is_empty() {
        return Ok(None);
    }
    let w = wilcoxon_signed_rank(x, y)?;
    let p_adjusted = bonferroni(w.p_value, comparisons);
    Ok(Some((
        w.statistic,
        w.p_value,
        p_adjusted,
        p_adjusted < SIGNIFICANCE_LEVEL,
    )))
}
