//! `channel.parquet` and `channel_probe.parquet`: the channel analyses of trained runs
//! (docs/channel.md).
//!
//! `channel.parquet` has one row per run × analysis × setting (× condition for the lesions): the
//! run-key columns, `analysis` (`lesion`, `delay`, `link_noise`), `setting` (the lesion's name, the
//! evaluated delay δ' or the noise multiple, as text), `eval_delay_steps` (the channel lag's δ at
//! inference: the run's own except in `delay` rows), `link_noise_multiple` (null except in
//! `link_noise` rows), `link_rms_to_left` / `link_rms_to_right` (the mean over message elements of
//! each element's RMS over the run's own id rollouts, null except in `link_noise` rows),
//! `parameters_verified`, then the columns of `metrics.parquet` from `condition` on (so every metric
//! is there, computed by the same code).
//!
//! `channel_probe.parquet` has one row per run × direction × quantity: the run-key columns,
//! `direction` (`to_left`: the messages c_L the left hemisphere reads; `to_right`), `quantity`,
//! `dims`, `train_samples`, `test_samples`, `r2` (held-out, variance-weighted over the quantity's
//! dimensions), `parameters_verified`.

use std::path::Path;

use arrow_array::RecordBatch;

use super::column::ColumnList;
use super::io::ParquetTable;
use super::metrics::MetricsRow;
use super::read::Columns;
use super::row::{parquet_row, stored_as_text};
use super::run_key::RunKey;
use crate::error::SchemaError;

/// Which channel analysis a row belongs to (column `analysis`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ChannelAnalysis {
    /// The channel lesions (and the intact model they are paired with), every condition.
    Lesion,
    /// The channel's lag set to another δ' at inference, `id` condition.
    Delay,
    /// Gaussian noise on every message element, `id` condition.
    LinkNoise,
}

impl ChannelAnalysis {
    /// All analyses, in row order.
    pub const ALL: [ChannelAnalysis; 3] = [
        ChannelAnalysis::Lesion,
        ChannelAnalysis::Delay,
        ChannelAnalysis::LinkNoise,
    ];

    /// The column value: `lesion`, `delay`, `link_noise`.
    pub fn as_str(self) -> &'static str {
        match self {
            ChannelAnalysis::Lesion => "lesion",
            ChannelAnalysis::Delay => "delay",
            ChannelAnalysis::LinkNoise => "link_noise",
        }
    }

    /// Parses a column value.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.as_str() == s)
    }
}

stored_as_text! {
    ChannelAnalysis => ChannelAnalysis::parse,
}

/// One row of `channel.parquet` (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelRow {
    /// The analysis.
    pub analysis: ChannelAnalysis,
    /// The setting within it, as text (`channel_cut`, `10`, `0.3`, …).
    pub setting: String,
    /// δ of the channel lag at inference (steps of 10 ms).
    pub eval_delay_steps: u32,
    /// Noise std as a multiple of each element's RMS (`link_noise` rows).
    pub link_noise_multiple: Option<f64>,
    /// Mean over elements of the per-element RMS of c_L over the id rollouts (`link_noise` rows).
    pub link_rms_to_left: Option<f64>,
    /// The same for c_R.
    pub link_rms_to_right: Option<f64>,
    /// Whether `best.safetensors` matched its checksum (`false`: it had none).
    pub parameters_verified: bool,
    /// The metrics of the setting: run key, condition, lesion, status and every metric.
    pub metrics: MetricsRow,
}

impl ParquetTable for ChannelRow {
    const FILE_NAME: &'static str = "channel.parquet";

    fn columns() -> ColumnList<Self> {
        ColumnList::<Self>::new()
            .run_key(|r: &Self| &r.metrics.key)
            .text("analysis", |r| r.analysis.as_str())
            .text("setting", |r| r.setting.as_str())
            .column("eval_delay_steps", |r| i64::from(r.eval_delay_steps))
            .column("link_noise_multiple", |r| r.link_noise_multiple)
            .column("link_rms_to_left", |r| r.link_rms_to_left)
            .column("link_rms_to_right", |r| r.link_rms_to_right)
            .column("parameters_verified", |r| r.parameters_verified)
            .metrics_from_condition(|r: &Self| &r.metrics)
    }

    fn from_batch(batch: &RecordBatch, path: &Path) -> Result<Vec<Self>, SchemaError> {
        let c = Columns::new(batch, path);
        let metrics = MetricsRow::from_columns(&c)?;
        let analysis = c.parsed("analysis", ChannelAnalysis::parse)?;
        let setting = c.str("setting")?;
        let delay = c.i64("eval_delay_steps")?;
        let multiple = c.opt_f64("link_noise_multiple")?;
        let rms_left = c.opt_f64("link_rms_to_left")?;
        let rms_right = c.opt_f64("link_rms_to_right")?;
        let verified = c.bool("parameters_verified")?;
        Ok(metrics
            .into_iter()
            .enumerate()
            .map(|(i, m)| ChannelRow {
                analysis: analysis[i],
                setting: setting[i].to_string(),
                eval_delay_steps: delay[i] as u32,
                link_noise_multiple: multiple[i],
                link_rms_to_left: rms_left[i],
                link_rms_to_right: rms_right[i],
                parameters_verified: verified[i],
                metrics: m,
            })
            .collect())
    }
}

parquet_row! {
    /// One row of `channel_probe.parquet` (see the module docs).
    #[derive(Debug, Clone, PartialEq)]
    pub struct ProbeRow in "channel_probe.parquet" {
        /// The run's identity columns.
        key: RunKey,
        /// `to_left` (regressed on c_L, what the left hemisphere reads) or `to_right`.
        direction: String,
        /// The quantity regressed (see docs/channel.md).
        quantity: String,
        /// Its dimensions.
        dims: u32,
        /// Samples (trial × step) the ridge was fitted on.
        train_samples: usize,
        /// Held-out samples R² is computed on.
        test_samples: usize,
        /// Held-out R², variance-weighted over the dimensions; null when the held-out variance is 0.
        r2: Option<f64>,
        /// Whether `best.safetensors` matched its checksum.
        parameters_verified: bool,
    }
}
