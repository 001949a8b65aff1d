//! The paired test both table kinds use: values paired by key, the Wilcoxon signed-rank test with
//! Bonferroni's factor.

use super::spec::SIGNIFICANCE_LEVEL;
use crate::error::TableError;
use crate::statistic::{bonferroni, wilcoxon_signed_rank};

/// The values of `column` and `reference` at their common keys, in key order, and the keys
/// present in only one of the two.
pub(crate) fn pair_up<K: Ord + Copy>(
    column: &std::collections::BTreeMap<K, f64>,
    reference: &std::collections::BTreeMap<K, f64>,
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
pub(crate) fn wilcoxon_bonferroni(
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
