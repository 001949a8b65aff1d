//! [`RunKey`]: the run-identity columns every file starts with.

use controllers::ModelSpec;

/// The identity columns shared by all three files (the first six columns of each).
#[derive(Debug, Clone, PartialEq)]
pub struct RunKey {
    /// The run's id (from its config).
    pub run_id: String,
    /// Controller family and, for `bilateral_cc`, the channel delay δ in steps of 10 ms (columns
    /// `model` and `delay_steps`, null for the other families).
    pub model: ModelSpec,
    /// Energy cost weight λ (dimensionless).
    pub energy_lambda: f64,
    /// Motor-noise gain k (dimensionless).
    pub noise_k: f64,
    /// The run's seed.
    pub seed: u64,
}

impl RunKey {
    /// The identity columns of a resolved run config.
    pub fn from_config(config: &experiment::RunConfig) -> Self {
        Self {
            run_id: config.run_id(),
            model: config.model,
            energy_lambda: config.energy_lambda,
            noise_k: config.noise_k,
            seed: config.seed,
        }
    }
}
