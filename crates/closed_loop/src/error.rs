//! Why a closed-loop rollout failed ([`RolloutError`]).

/// Why a closed-loop rollout failed.
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    /// The plant refused its input (e.g. a non-finite command: the run diverged).
    #[error(transparent)]
    Plant(#[from] plant::PlantError),
    /// The controller refused its input, state or lesion.
    #[error(transparent)]
    Controller(#[from] controllers::Error),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// Link noise that cannot be used.
    #[error("link noise: {0}")]
    Link(String),
}

impl RolloutError {
    /// Whether a non-finite value reached the plant (the controller diverged).
    pub fn is_non_finite(&self) -> bool {
        matches!(
            self,
            RolloutError::Plant(plant::PlantError::NonFinite { .. })
        )
    }
}
