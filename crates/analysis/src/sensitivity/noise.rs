//! Evaluation noise: how much a run's metrics change from one evaluation draw to another, beside
//! how much they change from one seed to another; and each run's metrics as the mean over its
//! 1 + E draws.
//!
//! Draw 0 is a run's `metrics.parquet` (the protocol's draw, the headline); draws 1..=E are its
//! `evaluation_draws.parquet` (`trainer evaluate RUNS --draws E`). For one metric and model
//! variant (model, δ), on the (`id`, `none`) rows:
//! - the **within-run SD** is the mean over the variant's runs of each run's sample SD (n − 1)
//!   across its 1 + E draws;
//! - the **between-seed SD** is the mean over the variant's (λ, k) cells with at least two seeds
//!   of the sample SD across those seeds of the draw-0 value. Seeds differ in training and in the
//!   evaluation draw, so this SD contains the draw-to-draw noise as well.
//!
//! Both use the same runs: those with evaluation draws.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch};
use controllers::{Lesion, ModelSpec};

use super::error::SensitivityError;
use super::{variant_label, variant_order, SENSITIVITY_METRICS};
use crate::error::SchemaError;
use crate::schema::{
    lesion_index, parquet_row, Condition, EvaluationDrawRow, MetricsRow, ParquetTable, RunKey,
    METRICS_COLUMNS,
};
use crate::statistic::{mean, sample_sd};

/// One run's rows under every evaluation draw it has.
#[derive(Debug, Clone, PartialEq)]
pub struct RunDraws {
    /// The run's identity.
    pub key: RunKey,
    /// `draws[e]`: the run's rows under draw e (0: `metrics.parquet`), each in draw 0's
    /// (condition, lesion) order.
    pub draws: Vec<Vec<MetricsRow>>,
    /// Whether every extra draw evaluated parameters that matched their checksum.
    pub parameters_verified: bool,
}

impl RunDraws {
    /// The run's (`id`, `none`) row under each draw, in draw order.
    fn id_rows(&self) -> impl Iterator<Item = &MetricsRow> {
        self.draws.iter().filter_map(|rows| {
            rows.iter()
                .find(|r| r.condition == Condition::Id && r.lesion == Lesion::None)
        })
    }
}

/// What [`collect_draws`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Draws {
    /// The runs with extra draws, by run id.
    pub runs: Vec<RunDraws>,
    /// The runs with metrics but no extra draws, sorted (with their model).
    pub without_draws: Vec<(String, ModelSpec)>,
    /// E, the extra draws of every run (`None` without runs with draws).
    pub extra_draws: Option<u32>,
}

/// A run's identity, its rows by draw and whether every extra draw's parameters were verified.
type Gathered = (RunKey, BTreeMap<u32, Vec<MetricsRow>>, bool);

fn row_key(r: &MetricsRow) -> (Condition, usize) {
    (r.condition, lesion_index(r.lesion))
}

/// Groups `metrics` (draw 0) and `draws` (1..=E) by run and checks them.
///
/// # Errors
/// [`SensitivityError::Draws`] for draws of a run without metrics rows, draws that are not
/// 1..=E, an E that differs between runs, a draw whose (condition, lesion) rows are not draw 0's,
/// or a status that differs from draw 0's; [`SensitivityError::Draws`] also for duplicate rows.
pub fn collect_draws(
    metrics: Vec<MetricsRow>,
    draws: Vec<EvaluationDrawRow>,
) -> Result<Draws, SensitivityError> {
    let mut by_run: BTreeMap<String, Gathered> = BTreeMap::new();
    for row in metrics {
        let entry = by_run
            .entry(row.key.run_id.clone())
            .or_insert_with(|| (row.key.clone(), BTreeMap::new(), true));
        entry.1.entry(0).or_default().push(row);
    }
    for d in draws {
        let run_id = d.metrics.key.run_id.clone();
        let Some(entry) = by_run.get_mut(&run_id) else {
            return Err(SensitivityError::Draws {
                run_id,
                detail: "evaluation_draws.parquet rows without metrics.parquet rows (draw 0)"
                    .to_string(),
            });
        };
        if d.draw == 0 {
            return Err(SensitivityError::Draws {
                run_id,
                detail: "a row of draw 0 (draw 0 is metrics.parquet)".to_string(),
            });
        }
        entry.2 &= d.parameters_verified;
        entry.1.entry(d.draw).or_default().push(d.metrics);
    }
    let mut runs = Vec::new();
    let mut without_draws = Vec::new();
    let mut extra: Option<(u32, String)> = None;
    for (run_id, (key, mut by_draw, verified)) in by_run {
        let err = |detail: String| SensitivityError::Draws {
            run_id: run_id.clone(),
            detail,
        };
        let e = by_draw.keys().copied().max().unwrap_or(0);
        if e == 0 {
            without_draws.push((run_id, key.model));
            continue;
        }
        if by_draw.keys().copied().ne(0..=e) {
            return Err(err(format!(
                "draws {:?}, expected 1..={e}",
                by_draw.keys().filter(|&&d| d > 0).collect::<Vec<_>>()
            )));
        }
        match &extra {
            Some((other, other_run)) if *other != e => {
                return Err(err(format!(
                    "{e} extra draws, but run {other_run} has {other} (every run needs the same E)"
                )))
            }
            Some(_) => {}
            None => extra = Some((e, run_id.clone())),
        }
        let base = by_draw.remove(&0).expect("draw 0 present");
        let order: Vec<(Condition, usize)> = base.iter().map(row_key).collect();
        let mut sorted_order = order.clone();
        sorted_order.sort();
        sorted_order.dedup();
        if sorted_order.len() != order.len() {
            return Err(err(
                "two metrics.parquet rows of one (condition, lesion)".to_string()
            ));
        }
        let status = base[0].status;
        let mut all = vec![base];
        for (draw, mut rows) in by_draw {
            let mut keys: Vec<(Condition, usize)> = rows.iter().map(row_key).collect();
            keys.sort();
            if keys != sorted_order {
                return Err(err(format!(
                    "draw {draw} has other (condition, lesion) rows than metrics.parquet"
                )));
            }
            if rows
                .iter()
                .any(|r| r.status != status || r.key != all[0][0].key)
            {
                return Err(err(format!(
                    "draw {draw} disagrees with metrics.parquet on the run's identity or status"
                )));
            }
            rows.sort_by_key(|r| order.iter().position(|k| *k == row_key(r)));
            all.push(rows);
        }
        runs.push(RunDraws {
            key,
            draws: all,
            parameters_verified: verified,
        });
    }
    Ok(Draws {
        runs,
        without_draws,
        extra_draws: extra.map(|e| e.0),
    })
}

fn arrow_err(op: &'static str) -> impl FnOnce(arrow_schema::ArrowError) -> SchemaError {
    move |source| SchemaError::Arrow { table: op, source }
}

/// Each run's rows with every metric column the mean over its 1 + E draws (over the draws where
/// the value is defined; null where it is in none), everything else as in `metrics.parquet`; runs
/// in run-id order, each run's rows in its `metrics.parquet` order.
///
/// # Errors
/// Arrow errors building the batches.
pub fn draw_means(runs: &[RunDraws]) -> Result<Vec<MetricsRow>, SensitivityError> {
    let path = Path::new("<draw means>");
    let mut out = Vec::new();
    for run in runs {
        let batches: Vec<RecordBatch> = run
            .draws
            .iter()
            .map(|rows| MetricsRow::to_batch(rows))
            .collect::<Result<_, _>>()?;
        let schema = MetricsRow::schema();
        let mut cols: Vec<ArrayRef> = batches[0].columns().to_vec();
        for name in METRICS_COLUMNS {
            let index = schema
                .index_of(name)
                .map_err(arrow_err("draw means column"))?;
            let arrays: Vec<&Float64Array> = batches
                .iter()
                .map(|b| {
                    b.column(index)
                        .as_any()
                        .downcast_ref::<Float64Array>()
                        .expect("metric columns are Float64")
                })
                .collect();
            let means = (0..batches[0].num_rows()).map(|i| {
                let v: Vec<f64> = arrays
                    .iter()
                    .filter(|a| a.is_valid(i))
                    .map(|a| a.value(i))
                    .collect();
                mean(&v)
            });
            cols[index] = Arc::new(Float64Array::from_iter(means));
        }
        let batch = RecordBatch::try_new(schema, cols).map_err(arrow_err("draw means batch"))?;
        out.extend(MetricsRow::from_batch(&batch, path)?);
    }
    Ok(out)
}

parquet_row! {
    /// One row of `sensitivity_noise.parquet`: one metric of one model variant; its last column
    /// `within_to_between` is [`NoiseRow::within_to_between`].
    #[derive(Debug, Clone, PartialEq)]
    pub struct NoiseRow in "sensitivity_noise.parquet" {
        /// A `metrics.parquet` column of [`SENSITIVITY_METRICS`].
        metric: String,
        /// The variant's label.
        variant: String,
        /// Its model and δ.
        model: ModelSpec,
        /// 1 + E: the draws per run.
        draws: u32,
        /// Runs of the variant with extra draws.
        n_runs: usize,
        /// Runs of the variant with metrics but without extra draws (left out).
        runs_without_draws: usize,
        /// Runs whose extra draws evaluated parameters without a verified checksum.
        runs_unverified: usize,
        /// Mean over the runs of each run's sample SD across its 1 + E draws; `None` without runs.
        within_run_sd: Option<f64>,
        /// (λ, k) cells of the variant with at least two seeds.
        n_cells: usize,
        /// Mean over those cells of the sample SD across seeds of the draw-0 value.
        between_seed_sd: Option<f64>,
    }
    derived {
        within_to_between = |r: &NoiseRow| r.within_to_between(),
    }
}

/// The noise table: per metric of [`SENSITIVITY_METRICS`] (in order) and variant (in
/// [`variant_order`]), the within-run and the between-seed SD (module docs).
pub fn noise_table(draws: &Draws) -> Vec<NoiseRow> {
    let mut variants: Vec<ModelSpec> = draws
        .runs
        .iter()
        .map(|r| r.key.model)
        .chain(draws.without_draws.iter().map(|w| w.1))
        .collect();
    variants.sort_by_key(|m| variant_order(*m));
    variants.dedup();
    let mut out = Vec::new();
    for metric in &SENSITIVITY_METRICS {
        for &model in &variants {
            let runs: Vec<&RunDraws> = draws.runs.iter().filter(|r| r.key.model == model).collect();
            let within: Vec<f64> = runs
                .iter()
                .filter_map(|r| {
                    let v: Vec<f64> = r.id_rows().filter_map(|row| (metric.get)(row)).collect();
                    sample_sd(&v)
                })
                .collect();
            let mut cells: BTreeMap<(u64, u64), Vec<f64>> = BTreeMap::new();
            for r in &runs {
                if let Some(v) = r.id_rows().next().and_then(|row| (metric.get)(row)) {
                    cells
                        .entry((r.key.energy_lambda.to_bits(), r.key.noise_k.to_bits()))
                        .or_default()
                        .push(v);
                }
            }
            let between: Vec<f64> = cells.values().filter_map(|v| sample_sd(v)).collect();
            out.push(NoiseRow {
                metric: metric.name.to_string(),
                variant: variant_label(model),
                model,
                draws: draws.extra_draws.map_or(1, |e| e + 1),
                n_runs: runs.len(),
                runs_without_draws: draws.without_draws.iter().filter(|w| w.1 == model).count(),
                runs_unverified: runs.iter().filter(|r| !r.parameters_verified).count(),
                within_run_sd: mean(&within),
                n_cells: between.len(),
                between_seed_sd: mean(&between),
            });
        }
    }
    out
}

impl NoiseRow {
    /// within-run SD / between-seed SD, where both exist and the latter is not zero.
    pub fn within_to_between(&self) -> Option<f64> {
        match (self.within_run_sd, self.between_seed_sd) {
            (Some(w), Some(b)) if b > 0.0 => Some(w / b),
            _ => None,
        }
    }
}
