//! The settings of a closed loop: what one rollout needs ([`LoopSettings`]) and what a run's
//! evaluation needs ([`EvaluationSettings`]). Both are plain data, built from a run's config in one
//! place (`experiment`'s `RunConfig::training_loop`, `RunConfig::evaluation_settings`); an
//! evaluation under other settings (other seeds, another noise) changes the fields of a copy.

use std::fmt;

use controllers::Lesion;
use plant::{ForceSampling, SensorySettings};

/// Steps per truncation chunk of the 10-step truncated BPTT **[paper]**.
pub const CHUNK_STEPS: usize = 10;

/// What truncated BPTT detaches at every [`CHUNK_STEPS`]-step chunk boundary (config key
/// `truncate`, docs/protocol.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Truncation {
    /// The controller's recurrent state only (GRU hidden states and the channel's delay buffer).
    Controller,
    /// Also the plant state and the sensory delay buffers (the literal reading).
    All,
}

impl Truncation {
    /// The config spelling of every variant, in order.
    pub const NAMES: &'static [&'static str] = &["controller", "all"];

    /// The config spelling: `"controller"` or `"all"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Truncation::Controller => "controller",
            Truncation::All => "all",
        }
    }

    /// The variant spelled `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        [Truncation::Controller, Truncation::All]
            .into_iter()
            .find(|t| t.as_str() == name)
    }
}

impl fmt::Display for Truncation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Whether a rollout keeps a graph for backpropagation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gradients {
    /// Keep the graph, truncated every [`CHUNK_STEPS`] steps as given.
    Truncated(Truncation),
    /// Evaluation: detach everything every step.
    None,
}

/// The fixed settings of a closed loop.
#[derive(Clone, Copy, Debug)]
pub struct LoopSettings {
    /// Motor noise gain k.
    pub noise_k: f64,
    /// Sensory delays and noise.
    pub sensory: SensorySettings,
    /// The lesion applied to the controller.
    pub lesion: Lesion,
    /// Gradient mode.
    pub gradients: Gradients,
    /// Record the velocities and the contribution taps (evaluation).
    pub record_details: bool,
}

impl LoopSettings {
    /// These settings under `lesion`.
    pub fn with_lesion(self, lesion: Lesion) -> Self {
        Self { lesion, ..self }
    }
}

/// What a run's evaluation needs from its config (docs/protocol.md §5): the closed loop's noise
/// and senses, the trial lengths, how hold forces are drawn, and the seed and draw index of the
/// evaluation's random streams.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvaluationSettings {
    /// Motor noise gain k (the run's).
    pub noise_k: f64,
    /// Sensory delays and noise (the run's).
    pub sensory: SensorySettings,
    /// Steps of a reach trial.
    pub reach_steps: usize,
    /// Steps of a hold trial.
    pub hold_steps: usize,
    /// How hold forces are drawn (the run's).
    pub force_sampling: ForceSampling,
    /// The seed of the evaluation streams (the run's; with `draw`, the only source of the
    /// evaluation's trials and noise).
    pub seed: u64,
    /// Which evaluation draw (docs/protocol.md §5): 0 is the protocol's own (the streams
    /// `EvaluationReach` and `EvaluationHold`, what `metrics.parquet` holds); e ≥ 1 an extra draw
    /// of other trials and noise from its own pair of streams, which depends on (seed, e) only
    /// (the mapping: `experiment::evaluation_streams`).
    pub draw: u32,
}

impl EvaluationSettings {
    /// The closed loop of an evaluation rollout under `lesion`: no gradients, details recorded.
    pub fn loop_settings(&self, lesion: Lesion) -> LoopSettings {
        LoopSettings {
            noise_k: self.noise_k,
            sensory: self.sensory,
            lesion,
            gradients: Gradients::None,
            record_details: true,
        }
    }
}
