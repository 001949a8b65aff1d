//! Per matched setting and per noise scale: a study column's values on its (condition, `none`)
//! rows. A column averages its variants' rows within each matched setting (λ, k, seed) (Bi w/ CC,
//! d>0 over δ ∈ {5, 10, 20}), then the per-k means average the settings of each k; nulls are
//! skipped at both steps.

use std::collections::BTreeMap;

use controllers::{Lesion, ModelSpec};

use crate::schema::{Condition, MetricsRow};
use crate::table::{ColumnKind, MatchedSetting, POSITIVE_DELAYS};

/// Two values compared as equal noise scales (relative tolerance).
const K_REL_TOLERANCE: f64 = 1e-9;

/// Whether a run of `model` belongs to the column `kind`.
pub(crate) fn belongs(kind: ColumnKind, model: ModelSpec) -> bool {
    match kind {
        ColumnKind::CcPositiveDelay => model
            .delay_steps()
            .is_some_and(|d| POSITIVE_DELAYS.contains(&d)),
        ColumnKind::CcDelay(d) => model == ModelSpec::BilateralCc { delay_steps: d },
        ColumnKind::Bilateral => model == ModelSpec::Bilateral,
        ColumnKind::Monolithic => model == ModelSpec::Monolithic,
    }
}

/// The mean of the defined values, `None` without any.
pub(crate) fn mean_of(values: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let (sum, n) = values
        .into_iter()
        .flatten()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// One matched setting of a column: its metrics averaged over the column's variants.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SettingValues {
    pub setting: MatchedSetting,
    pub success_rate: Option<f64>,
    pub p_reach_left: Option<f64>,
    pub p_reach_right: Option<f64>,
    pub p_hold_left: Option<f64>,
    pub p_hold_right: Option<f64>,
}

/// The column's matched settings on its (`condition`, `none`) rows, in setting order.
pub(crate) fn column_settings(
    metrics: &[MetricsRow],
    kind: ColumnKind,
    condition: Condition,
) -> Vec<SettingValues> {
    let mut by_setting: BTreeMap<MatchedSetting, Vec<&MetricsRow>> = BTreeMap::new();
    for r in metrics.iter().filter(|r| {
        belongs(kind, r.key.model) && r.condition == condition && r.lesion == Lesion::None
    }) {
        by_setting
            .entry(MatchedSetting::of_run(&r.key))
            .or_default()
            .push(r);
    }
    by_setting
        .into_iter()
        .map(|(setting, rows)| {
            let avg = |get: fn(&MetricsRow) -> Option<f64>| mean_of(rows.iter().map(|r| get(r)));
            SettingValues {
                setting,
                success_rate: avg(|r| r.success_rate),
                p_reach_left: avg(|r| r.p_reach_left),
                p_reach_right: avg(|r| r.p_reach_right),
                p_hold_left: avg(|r| r.p_hold_left),
                p_hold_right: avg(|r| r.p_hold_right),
            }
        })
        .collect()
}

/// A column's means at one noise scale over λ and seed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct AtK {
    pub noise_k: f64,
    pub success_rate: Option<f64>,
    /// The active hand's reach success, the mean of the left- and right-active trials'.
    pub p_reach: Option<f64>,
    /// The active hand's hold success, likewise.
    pub p_hold: Option<f64>,
    /// Matched settings at this k.
    pub n: usize,
}

/// Per noise scale k (ascending), the column's means over λ and seed at `condition`.
pub(crate) fn by_k(metrics: &[MetricsRow], kind: ColumnKind, condition: Condition) -> Vec<AtK> {
    // Settings are ordered by λ first: a stable sort by k keeps λ, then seed, within each k.
    let mut settings = column_settings(metrics, kind, condition);
    settings.sort_by(|a, b| a.setting.noise_k.total_cmp(&b.setting.noise_k));
    let mut groups: Vec<(f64, Vec<SettingValues>)> = Vec::new();
    for s in settings {
        match groups.last_mut() {
            Some((k, v)) if *k == s.setting.noise_k => v.push(s),
            _ => groups.push((s.setting.noise_k, vec![s])),
        }
    }
    groups
        .into_iter()
        .map(|(noise_k, v)| {
            let both = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| (a + b) / 2.0);
            AtK {
                noise_k,
                success_rate: mean_of(v.iter().map(|s| s.success_rate)),
                p_reach: mean_of(v.iter().map(|s| both(s.p_reach_left, s.p_reach_right))),
                p_hold: mean_of(v.iter().map(|s| both(s.p_hold_left, s.p_hold_right))),
                n: v.len(),
            }
        })
        .collect()
}

/// The entry of `rows` at noise scale `k` (relative tolerance), if any.
pub(crate) fn at_k(rows: &[AtK], k: f64) -> Option<&AtK> {
    rows.iter().find(|r| {
        r.noise_k == k || (r.noise_k - k).abs() <= K_REL_TOLERANCE * r.noise_k.abs().max(k.abs())
    })
}
