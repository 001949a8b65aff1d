//! The one place a run config becomes the settings of the closed loop: the sensory settings, the
//! loop of a training batch and of a validation, and the settings of the run's evaluation. Every
//! value the loop takes from the config (`noise_k`, the sensory delays and noise, `truncate`, the
//! trial lengths, `hold_force_sampling`, `seed`) is copied here and nowhere else.

use closed_loop::{EvaluationSettings, Gradients, LoopSettings};
use controllers::Lesion;
use plant::SensorySettings;

use crate::config::RunConfig;

impl RunConfig {
    /// The sensory delays and noise (`vision_delay_steps`, `proprio_delay_steps`,
    /// `sensory_noise_std`).
    pub fn sensory_settings(&self) -> SensorySettings {
        SensorySettings {
            vision_delay_steps: self.vision_delay_steps,
            proprio_delay_steps: self.proprio_delay_steps,
            noise_std: self.sensory_noise_std,
        }
    }

    /// The loop of a training batch: gradients truncated as `truncate` says, no lesion, no
    /// details.
    pub fn training_loop(&self) -> LoopSettings {
        LoopSettings {
            noise_k: self.noise_k,
            sensory: self.sensory_settings(),
            lesion: Lesion::None,
            gradients: Gradients::Truncated(self.truncate),
            record_details: false,
        }
    }

    /// The loop of a validation: as an evaluation rollout (no gradients, details recorded), intact.
    pub fn validation_loop(&self) -> LoopSettings {
        self.evaluation_settings().loop_settings(Lesion::None)
    }

    /// The settings of the run's evaluation (docs/protocol.md §5), under the protocol's own draw
    /// (`draw` 0). To evaluate a finished run otherwise (another draw, another noise), change the
    /// fields of the value returned.
    pub fn evaluation_settings(&self) -> EvaluationSettings {
        EvaluationSettings {
            noise_k: self.noise_k,
            sensory: self.sensory_settings(),
            reach_steps: self.reach_steps,
            hold_steps: self.hold_steps,
            force_sampling: self.hold_force_sampling,
            seed: self.seed,
            draw: 0,
        }
    }
}
