//! Each alternative run against its default-protocol counterpart.
//!
//! A sensitivity run is paired with the run whose resolved config is its own with the changed
//! choice back at the default ([`super::choice::counterpart_config`]): the same model, δ, λ, k
//! and seed and every other key; it is looked up by that config's run id among the default runs.
//! Values are the (`id`, `none`) rows of both runs' `metrics.parquet`, plus the updates each
//! trained. Per alternative and model variant, and pooled over the variants, over the pairs with
//! a value on both sides: the mean default value, the mean alternative value, the mean and sample
//! sd of alternative − default, and the two-sided paired Wilcoxon signed-rank test (the tables'
//! [`crate::table::PairedTest`]), Bonferroni × (alternatives) for the pooled tests
//! and × (alternatives × variants) for the per-variant ones, per metric.

use std::collections::{BTreeMap, BTreeSet};

use controllers::ModelSpec;
use experiment::{RunStatus, SweepRun};

use super::choice::{counterpart_config, identify, Alternative, Choice};
use super::error::SensitivityError;
use super::run_dir::RunDir;
use super::{variant_label, variant_order, SENSITIVITY_METRICS, UPDATES_TRAINED};
use crate::schema::{parquet_row, stored_field};
use crate::statistic::mean;
use crate::table::{PairedTest, TestColumns, POOLED};

parquet_row! {
    /// One sensitivity run (found, or expected by the sweep and not found) and its counterpart:
    /// a row of `sensitivity_runs.parquet`, whose last column `paired` is [`SensitivityRunRow::paired`].
    #[derive(Debug, Clone, PartialEq)]
    pub struct SensitivityRunRow in "sensitivity_runs.parquet" {
        /// The sensitivity run's id.
        run_id: String,
        /// The alternative it trains under.
        alternative: Alternative,
        /// Model and δ.
        model: ModelSpec,
        /// λ.
        energy_lambda: f64,
        /// k.
        noise_k: f64,
        /// Seed.
        seed: u64,
        /// The run's own `hold_force_sampling`, which its evaluation's id and hold conditions use.
        hold_force_sampling: String,
        /// Whether the run has a (`id`, `none`) metrics row (found and evaluated).
        evaluated: bool,
        /// Its status; `None` when its directory was not found or has no status.
        status: Option<RunStatus>,
        /// Its updates trained ([`RunDir::updates_trained`]).
        updates_trained: Option<u32>,
        /// The counterpart's run id (of the config with the choice at its default).
        counterpart_run_id: String,
        /// Whether the counterpart's directory was found among the default runs.
        counterpart_found: bool,
        /// Whether the counterpart has a (`id`, `none`) metrics row.
        counterpart_evaluated: bool,
        /// The counterpart's status.
        counterpart_status: Option<RunStatus>,
        /// The counterpart's updates trained.
        counterpart_updates_trained: Option<u32>,
    }
    derived {
        paired = |r: &SensitivityRunRow| r.paired(),
    }
}

impl SensitivityRunRow {
    /// Whether the run and its counterpart both have metrics: the run is in the paired tests.
    pub fn paired(&self) -> bool {
        self.evaluated && self.counterpart_evaluated
    }

    fn sort_key(&self) -> (Alternative, (u8, usize), u64, u64, u64, String) {
        (
            self.alternative.clone(),
            variant_order(self.model),
            self.energy_lambda.to_bits(),
            self.noise_k.to_bits(),
            self.seed,
            self.run_id.clone(),
        )
    }
}

/// The sensitivity runs `sensitivity` (found) and `expected` (the sweep's, if given) with their
/// counterparts among `defaults`, ordered by alternative, variant, λ, k, seed.
///
/// # Errors
/// A run that changes no choice or more than one ([`identify`]).
pub fn sensitivity_runs(
    sensitivity: &BTreeMap<String, RunDir>,
    defaults: &BTreeMap<String, RunDir>,
    expected: Option<&[SweepRun]>,
) -> Result<Vec<SensitivityRunRow>, SensitivityError> {
    let mut configs: BTreeMap<String, (&experiment::RunConfig, Option<&RunDir>)> = BTreeMap::new();
    for (id, run) in sensitivity {
        configs.insert(id.clone(), (&run.config, Some(run)));
    }
    for run in expected.unwrap_or(&[]) {
        configs
            .entry(run.run_id.clone())
            .or_insert((&run.config, None));
    }
    let mut rows = Vec::with_capacity(configs.len());
    for (run_id, (config, found)) in configs {
        let alternative = identify(config)?;
        let counterpart_run_id = counterpart_config(config, &alternative).run_id();
        let counterpart = defaults.get(&counterpart_run_id);
        rows.push(SensitivityRunRow {
            run_id,
            alternative,
            model: config.model,
            energy_lambda: config.energy_lambda,
            noise_k: config.noise_k,
            seed: config.seed,
            hold_force_sampling: config.hold_force_sampling.as_str().to_string(),
            evaluated: found.is_some_and(|r| r.id_row.is_some()),
            status: found.and_then(|r| r.status),
            updates_trained: found.and_then(|r| r.updates_trained),
            counterpart_run_id,
            counterpart_found: counterpart.is_some(),
            counterpart_evaluated: counterpart.is_some_and(|r| r.id_row.is_some()),
            counterpart_status: counterpart.and_then(|r| r.status),
            counterpart_updates_trained: counterpart.and_then(|r| r.updates_trained),
        });
    }
    rows.sort_by_key(SensitivityRunRow::sort_key);
    Ok(rows)
}

parquet_row! {
    /// One row of `sensitivity_alternatives.parquet`: one metric of one alternative, for one model
    /// variant or pooled over the variants; its last column `pooled` is whether `model` is `None`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct AlternativeRow in "sensitivity_alternatives.parquet" {
        /// The alternative.
        alternative: Alternative,
        /// The variant's label (`Bi w/ CC, d=5`, `Bi w/o CC`, `Monolithic`) or [`POOLED`].
        variant: String,
        /// The variant's model; `None` for a pooled row.
        model: Option<ModelSpec>,
        /// A `metrics.parquet` column of [`SENSITIVITY_METRICS`] or [`UPDATES_TRAINED`].
        metric: String,
        /// Pairs with a value in both runs.
        n_pairs: usize,
        /// Mean over the pairs of the default run's value.
        mean_default: Option<f64>,
        /// Mean over the pairs of the alternative run's value.
        mean_alternative: Option<f64>,
        /// Alternative − default over the pairs, in the metric's unit, and the Wilcoxon test;
        /// null without pairs.
        test: TestColumns,
        /// Bonferroni factor of this row's test.
        comparisons: usize,
    }
    derived {
        pooled = |r: &AlternativeRow| r.model.is_none(),
    }
}

/// The summary over pairs `(alternative value, default value)` of one metric.
fn summarise(
    alternative: &Alternative,
    variant: (String, Option<ModelSpec>),
    metric: &str,
    pairs: &[(f64, f64)],
    comparisons: usize,
) -> Result<AlternativeRow, SensitivityError> {
    let x: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let y: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    let test = PairedTest::<()>::of_pairs(&x, &y, Vec::new(), comparisons)?;
    Ok(AlternativeRow {
        alternative: alternative.clone(),
        variant: variant.0,
        model: variant.1,
        metric: metric.to_string(),
        n_pairs: test.n_paired,
        mean_default: mean(&y),
        mean_alternative: mean(&x),
        test: TestColumns::of(Some(&test).filter(|t| t.n_paired > 0)),
        comparisons,
    })
}

/// The (alternative, default) values of `metric` for one paired run.
fn pair_value(
    row: &SensitivityRunRow,
    metric: &str,
    sensitivity: &BTreeMap<String, RunDir>,
    defaults: &BTreeMap<String, RunDir>,
) -> Option<(f64, f64)> {
    let (a, b) = (
        sensitivity.get(&row.run_id)?,
        defaults.get(&row.counterpart_run_id)?,
    );
    if metric == UPDATES_TRAINED {
        return Some((f64::from(a.updates_trained?), f64::from(b.updates_trained?)));
    }
    Some((
        super::metric_value(a.id_row.as_ref()?, metric)?,
        super::metric_value(b.id_row.as_ref()?, metric)?,
    ))
}

/// The alternatives table: per alternative of `runs`, per variant (in [`variant_order`]) and
/// pooled, per metric of [`SENSITIVITY_METRICS`] then [`UPDATES_TRAINED`].
///
/// The Bonferroni factors count the alternatives and variants of `runs` (found or expected), so
/// they do not shrink while a sweep is still running.
///
/// # Errors
/// A failing test.
pub fn alternatives_table(
    runs: &[SensitivityRunRow],
    sensitivity: &BTreeMap<String, RunDir>,
    defaults: &BTreeMap<String, RunDir>,
) -> Result<Vec<AlternativeRow>, SensitivityError> {
    let alternatives: BTreeSet<&Alternative> = runs.iter().map(|r| &r.alternative).collect();
    let mut variants: Vec<ModelSpec> = runs.iter().map(|r| r.model).collect();
    variants.sort_by_key(|m| variant_order(*m));
    variants.dedup();
    let pooled_comparisons = alternatives.len();
    let variant_comparisons = alternatives.len() * variants.len();
    let metrics: Vec<&str> = SENSITIVITY_METRICS
        .iter()
        .map(|m| m.name)
        .chain([UPDATES_TRAINED])
        .collect();
    let mut out = Vec::new();
    for alternative in alternatives {
        let of_alternative: Vec<&SensitivityRunRow> = runs
            .iter()
            .filter(|r| &r.alternative == alternative && r.paired())
            .collect();
        let scopes = variants
            .iter()
            .map(|&m| ((variant_label(m), Some(m)), variant_comparisons))
            .chain([((POOLED.to_string(), None), pooled_comparisons)]);
        for (scope, comparisons) in scopes {
            let members: Vec<&&SensitivityRunRow> = of_alternative
                .iter()
                .filter(|r| scope.1.is_none_or(|m| r.model == m))
                .collect();
            for metric in &metrics {
                let pairs: Vec<(f64, f64)> = members
                    .iter()
                    .filter_map(|r| pair_value(r, metric, sensitivity, defaults))
                    .collect();
                out.push(summarise(
                    alternative,
                    scope.clone(),
                    metric,
                    &pairs,
                    comparisons,
                )?);
            }
        }
    }
    Ok(out)
}

// ---- Parquet --------------------------------------------------------------------------------

stored_field! {
    /// Columns `choice` (its key) and `value`.
    Alternative {
        append(list, _name, get) => list
            .text("choice", move |r| get(r).choice.key())
            .text("value", move |r| get(r).value.as_str()),
        read(columns, _name) => {
            let choice = columns.parsed("choice", Choice::from_key)?;
            let value = columns.str("value")?;
            Ok(choice
                .into_iter()
                .zip(value)
                .map(|(choice, value)| Alternative {
                    choice,
                    value: value.to_string(),
                })
                .collect())
        },
    }
}
