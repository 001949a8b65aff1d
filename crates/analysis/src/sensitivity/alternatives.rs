//! Each alternative run against its default-protocol counterpart.
//!
//! A sensitivity run is paired with the run whose resolved config is its own with the changed
//! choice back at the default ([`super::choice::counterpart_config`]): the same model, δ, λ, k
//! and seed and every other key; it is looked up by that config's run id among the default runs.
//! Values are the (`id`, `none`) rows of both runs' `metrics.parquet`, plus the updates each
//! trained. Per alternative and model variant, and pooled over the variants, over the pairs with
//! a value on both sides: the mean default value, the mean alternative value, the mean and sample
//! sd of alternative − default, and the two-sided paired Wilcoxon signed-rank test
//! ([`crate::statistic::wilcoxon_signed_rank`]), Bonferroni × (alternatives) for the pooled tests
//! and × (alternatives × variants) for the per-variant ones, per metric.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use arrow_array::{RecordBatch, StringArray};
use controllers::ModelSpec;
use experiment::{RunStatus, SweepRun};

use super::choice::{counterpart_config, identify, Alternative};
use super::error::SensitivityError;
use super::run_dir::RunDir;
use super::{variant_label, variant_order, SENSITIVITY_METRICS, UPDATES_TRAINED};
use crate::error::SchemaError;
use crate::schema::{ColumnList, Columns, ParquetTable};
use crate::statistic::{bonferroni, mean, sample_sd, wilcoxon_signed_rank};
use crate::table::SIGNIFICANCE_LEVEL;

/// The `variant` of a pooled row of [`AlternativeRow`].
pub const POOLED: &str = "pooled";

/// One sensitivity run (found, or expected by the sweep and not found) and its counterpart:
/// a row of `sensitivity_runs.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct SensitivityRunRow {
    /// The sensitivity run's id.
    pub run_id: String,
    /// The alternative it trains under.
    pub alternative: Alternative,
    /// Model and δ.
    pub model: ModelSpec,
    /// λ.
    pub energy_lambda: f64,
    /// k.
    pub noise_k: f64,
    /// Seed.
    pub seed: u64,
    /// The run's own `hold_force_sampling`, which its evaluation's id and hold conditions use.
    pub hold_force_sampling: String,
    /// Whether the run has a (`id`, `none`) metrics row (found and evaluated).
    pub evaluated: bool,
    /// Its status; `None` when its directory was not found or has no status.
    pub status: Option<RunStatus>,
    /// Its updates trained ([`RunDir::updates_trained`]).
    pub updates_trained: Option<u32>,
    /// The counterpart's run id (of the config with the choice at its default).
    pub counterpart_run_id: String,
    /// Whether the counterpart's directory was found among the default runs.
    pub counterpart_found: bool,
    /// Whether the counterpart has a (`id`, `none`) metrics row.
    pub counterpart_evaluated: bool,
    /// The counterpart's status.
    pub counterpart_status: Option<RunStatus>,
    /// The counterpart's updates trained.
    pub counterpart_updates_trained: Option<u32>,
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

/// One row of `sensitivity_alternatives.parquet`: one metric of one alternative, for one model
/// variant or pooled over the variants.
#[derive(Debug, Clone, PartialEq)]
pub struct AlternativeRow {
    /// The alternative.
    pub alternative: Alternative,
    /// The variant's label (`Bi w/ CC, d=5`, `Bi w/o CC`, `Monolithic`) or [`POOLED`].
    pub variant: String,
    /// The variant's model; `None` for a pooled row.
    pub model: Option<ModelSpec>,
    /// A `metrics.parquet` column of [`SENSITIVITY_METRICS`] or [`UPDATES_TRAINED`].
    pub metric: String,
    /// Pairs with a value in both runs.
    pub n_pairs: usize,
    /// Mean over the pairs of the default run's value.
    pub mean_default: Option<f64>,
    /// Mean over the pairs of the alternative run's value.
    pub mean_alternative: Option<f64>,
    /// Mean over the pairs of alternative − default, in the metric's unit.
    pub mean_difference: Option<f64>,
    /// Sample sd (n − 1) of those differences.
    pub sd_difference: Option<f64>,
    /// Wilcoxon statistic min(R+, R−); `None` without pairs.
    pub statistic: Option<f64>,
    /// Two-sided p-value; `None` without pairs.
    pub p_value: Option<f64>,
    /// min(1, p · comparisons).
    pub p_adjusted: Option<f64>,
    /// `p_adjusted` < 0.05.
    pub significant: Option<bool>,
    /// Bonferroni factor of this row's test.
    pub comparisons: usize,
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
    let d: Vec<f64> = pairs.iter().map(|p| p.0 - p.1).collect();
    let test = if pairs.is_empty() {
        None
    } else {
        Some(wilcoxon_signed_rank(&x, &y)?)
    };
    let p_adjusted = test.map(|t| bonferroni(t.p_value, comparisons));
    Ok(AlternativeRow {
        alternative: alternative.clone(),
        variant: variant.0,
        model: variant.1,
        metric: metric.to_string(),
        n_pairs: pairs.len(),
        mean_default: mean(&y),
        mean_alternative: mean(&x),
        mean_difference: mean(&d),
        sd_difference: sample_sd(&d),
        statistic: test.map(|t| t.statistic),
        p_value: test.map(|t| t.p_value),
        p_adjusted,
        significant: p_adjusted.map(|p| p < SIGNIFICANCE_LEVEL),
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

pub(super) fn arrow_err(op: &'static str) -> impl FnOnce(arrow_schema::ArrowError) -> SchemaError {
    move |source| SchemaError::Arrow { table: op, source }
}

pub(super) fn bad(path: &Path, column: &'static str, row: usize, detail: String) -> SchemaError {
    SchemaError::BadValue {
        path: path.to_path_buf(),
        column,
        row,
        detail,
    }
}

/// Optional string values of column `name` (a nullable Utf8 column).
pub(super) fn opt_str<'a>(
    batch: &'a RecordBatch,
    path: &Path,
    name: &'static str,
) -> Result<Vec<Option<&'a str>>, SchemaError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .map(|a| a.iter().collect())
        .ok_or_else(|| SchemaError::SchemaMismatch {
            path: path.to_path_buf(),
            detail: format!("column `{name}` missing or of the wrong type"),
        })
}

fn status_of(
    path: &Path,
    column: &'static str,
    row: usize,
    s: Option<&str>,
) -> Result<Option<RunStatus>, SchemaError> {
    s.map(|s| {
        s.parse::<RunStatus>()
            .map_err(|e| bad(path, column, row, e))
    })
    .transpose()
}

fn model_of(
    path: &Path,
    row: usize,
    name: &str,
    delay: Option<i64>,
) -> Result<ModelSpec, SchemaError> {
    let delay_steps = delay.map(|d| d.max(0) as usize).unwrap_or(0);
    ModelSpec::named(name, delay_steps)
        .ok_or_else(|| bad(path, "model", row, format!("unknown model {name:?}")))
}

/// The columns of `sensitivity_runs.parquet`, in order.
pub const SENSITIVITY_RUN_COLUMNS: [&str; 18] = [
    "run_id",
    "choice",
    "value",
    "model",
    "delay_steps",
    "energy_lambda",
    "noise_k",
    "seed",
    "hold_force_sampling",
    "evaluated",
    "status",
    "updates_trained",
    "counterpart_run_id",
    "counterpart_found",
    "counterpart_evaluated",
    "counterpart_status",
    "counterpart_updates_trained",
    "paired",
];

impl ParquetTable for SensitivityRunRow {
    const FILE_NAME: &'static str = "sensitivity_runs.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::<Self>::new()
            .text("run_id", |r| r.run_id.as_str())
            .text("choice", |r| r.alternative.choice.key())
            .text("value", |r| r.alternative.value.as_str())
            .text("model", |r| r.model.name())
            .column("delay_steps", |r| r.model.delay_steps().map(|d| d as i64))
            .column("energy_lambda", |r| r.energy_lambda)
            .column("noise_k", |r| r.noise_k)
            .column("seed", |r| r.seed)
            .text("hold_force_sampling", |r| r.hold_force_sampling.as_str())
            .column("evaluated", |r| r.evaluated)
            .column("status", |r| r.status.map(|st| st.as_str().to_string()))
            .column("updates_trained", |r| r.updates_trained.map(i64::from))
            .text("counterpart_run_id", |r| r.counterpart_run_id.as_str())
            .column("counterpart_found", |r| r.counterpart_found)
            .column("counterpart_evaluated", |r| r.counterpart_evaluated)
            .column("counterpart_status", |r| {
                r.counterpart_status.map(|st| st.as_str().to_string())
            })
            .column("counterpart_updates_trained", |r| {
                r.counterpart_updates_trained.map(i64::from)
            })
            .column("paired", |r| r.paired())
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let run_id = c.str("run_id")?;
        let choice = c.str("choice")?;
        let value = c.str("value")?;
        let model = c.str("model")?;
        let delay = c.opt_i64("delay_steps")?;
        let lambda = c.f64("energy_lambda")?;
        let k = c.f64("noise_k")?;
        let seed = c.u64("seed")?;
        let force = c.str("hold_force_sampling")?;
        let evaluated = c.bool("evaluated")?;
        let status = opt_str(batch, path, "status")?;
        let updates = c.opt_i64("updates_trained")?;
        let cp_id = c.str("counterpart_run_id")?;
        let cp_found = c.bool("counterpart_found")?;
        let cp_eval = c.bool("counterpart_evaluated")?;
        let cp_status = opt_str(batch, path, "counterpart_status")?;
        let cp_updates = c.opt_i64("counterpart_updates_trained")?;
        let u32_of = |column: &'static str, row: usize, v: Option<i64>| {
            v.map(|v| {
                u32::try_from(v).map_err(|_| bad(path, column, row, format!("{v} out of range")))
            })
            .transpose()
        };
        (0..batch.num_rows())
            .map(|i| {
                Ok(SensitivityRunRow {
                    run_id: run_id[i].to_string(),
                    alternative: Alternative::from_key_value(choice[i], value[i]).ok_or_else(
                        || bad(path, "choice", i, format!("unknown choice {:?}", choice[i])),
                    )?,
                    model: model_of(path, i, model[i], delay[i])?,
                    energy_lambda: lambda[i],
                    noise_k: k[i],
                    seed: seed[i],
                    hold_force_sampling: force[i].to_string(),
                    evaluated: evaluated[i],
                    status: status_of(path, "status", i, status[i])?,
                    updates_trained: u32_of("updates_trained", i, updates[i])?,
                    counterpart_run_id: cp_id[i].to_string(),
                    counterpart_found: cp_found[i],
                    counterpart_evaluated: cp_eval[i],
                    counterpart_status: status_of(path, "counterpart_status", i, cp_status[i])?,
                    counterpart_updates_trained: u32_of(
                        "counterpart_updates_trained",
                        i,
                        cp_updates[i],
                    )?,
                })
            })
            .collect()
    }
}

/// The columns of `sensitivity_alternatives.parquet`, in order.
pub const ALTERNATIVE_COLUMNS: [&str; 17] = [
    "choice",
    "value",
    "variant",
    "model",
    "delay_steps",
    "metric",
    "n_pairs",
    "mean_default",
    "mean_alternative",
    "mean_difference",
    "sd_difference",
    "statistic",
    "p_value",
    "p_adjusted",
    "significant",
    "comparisons",
    "pooled",
];

impl ParquetTable for AlternativeRow {
    const FILE_NAME: &'static str = "sensitivity_alternatives.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::<Self>::new()
            .text("choice", |r| r.alternative.choice.key())
            .text("value", |r| r.alternative.value.as_str())
            .text("variant", |r| r.variant.as_str())
            .column("model", |r| r.model.map(|m| m.name().to_string()))
            .column("delay_steps", |r| {
                r.model.and_then(|m| m.delay_steps()).map(|d| d as i64)
            })
            .text("metric", |r| r.metric.as_str())
            .column("n_pairs", |r| r.n_pairs as i64)
            .column("mean_default", |r| r.mean_default)
            .column("mean_alternative", |r| r.mean_alternative)
            .column("mean_difference", |r| r.mean_difference)
            .column("sd_difference", |r| r.sd_difference)
            .column("statistic", |r| r.statistic)
            .column("p_value", |r| r.p_value)
            .column("p_adjusted", |r| r.p_adjusted)
            .column("significant", |r| r.significant)
            .column("comparisons", |r| r.comparisons as i64)
            .column("pooled", |r| r.model.is_none())
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let choice = c.str("choice")?;
        let value = c.str("value")?;
        let variant = c.str("variant")?;
        let model = opt_str(batch, path, "model")?;
        let delay = c.opt_i64("delay_steps")?;
        let metric = c.str("metric")?;
        let n_pairs = c.i64("n_pairs")?;
        let mean_default = c.opt_f64("mean_default")?;
        let mean_alternative = c.opt_f64("mean_alternative")?;
        let mean_difference = c.opt_f64("mean_difference")?;
        let sd_difference = c.opt_f64("sd_difference")?;
        let statistic = c.opt_f64("statistic")?;
        let p_value = c.opt_f64("p_value")?;
        let p_adjusted = c.opt_f64("p_adjusted")?;
        let significant = c.opt_bool("significant")?;
        let comparisons = c.i64("comparisons")?;
        (0..batch.num_rows())
            .map(|i| {
                Ok(AlternativeRow {
                    alternative: Alternative::from_key_value(choice[i], value[i]).ok_or_else(
                        || bad(path, "choice", i, format!("unknown choice {:?}", choice[i])),
                    )?,
                    variant: variant[i].to_string(),
                    model: model[i]
                        .map(|m| model_of(path, i, m, delay[i]))
                        .transpose()?,
                    metric: metric[i].to_string(),
                    n_pairs: n_pairs[i].max(0) as usize,
                    mean_default: mean_default[i],
                    mean_alternative: mean_alternative[i],
                    mean_difference: mean_difference[i],
                    sd_difference: sd_difference[i],
                    statistic: statistic[i],
                    p_value: p_value[i],
                    p_adjusted: p_adjusted[i],
                    significant: significant[i],
                    comparisons: comparisons[i].max(0) as usize,
                })
            })
            .collect()
    }
}
