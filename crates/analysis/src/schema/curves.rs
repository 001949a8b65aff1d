//! `curves.parquet`: the trainer's learning curve, one row per recorded update.

use super::row::parquet_row;
use super::run_key::RunKey;

parquet_row! {
    /// One row of `curves.parquet`: columns `run_id, model, delay_steps, energy_lambda, noise_k, seed,
    /// update, train_reach_loss, train_hold_loss, val_reach_loss, val_hold_loss, val_loss,
    /// val_success_rate, energy, wall_seconds`. Losses are the un-normalised task losses (m per step
    /// plus the weighted terms, docs/protocol.md §3); a column is null where the update has no such
    /// value (e.g. no training loss at update 0, no validation between validations).
    #[derive(Debug, Clone, PartialEq)]
    pub struct CurveRow in "curves.parquet" {
        /// The run's identity columns (the file's first six).
        key: RunKey,
        /// Number of updates applied before this row's values (0 = untrained).
        update: u32,
        /// L_reach of the update's training batch.
        train_reach_loss: Option<f64>,
        /// L_hold of the update's training batch.
        train_hold_loss: Option<f64>,
        /// L_reach on the validation set.
        val_reach_loss: Option<f64>,
        /// L_hold on the validation set.
        val_hold_loss: Option<f64>,
        /// L_reach + L_hold on the validation set (the early-stopping criterion).
        val_loss: Option<f64>,
        /// Validation SR (0..1).
        val_success_rate: Option<f64>,
        /// Energy E of the update's training batches (mean u² over steps, muscles and trials).
        energy: Option<f64>,
        /// Wall-clock seconds since the run started (s); the one non-reproducible column.
        wall_seconds: f64,
    }
}
