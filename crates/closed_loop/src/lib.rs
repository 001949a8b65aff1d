//! The closed loop of docs/protocol.md §1–§3, shared by training and evaluation: at every step t
//! the controller reads x(t) from the delayed senses, emits u(t), motor noise makes ũ(t), and the
//! plant moves from s_t to s_{t+1} under the trial's endpoint loads. It is MotorNet's environment
//! layer: the plant and the controllers never see each other; this crate joins them.
//!
//! Training runs it with gradients ([`Gradients::Truncated`]: the controller's recurrent state, and
//! with `truncate = "all"` also the plant and the sensory buffers, detached every
//! [`CHUNK_STEPS`] steps); evaluation runs it without ([`Gradients::None`]: everything detached
//! every step, so no graph outlives its step).
//!
//! - `settings.rs`: [`LoopSettings`] (one rollout), [`EvaluationSettings`] (a run's evaluation),
//!   [`Truncation`], [`Gradients`]. `experiment` builds them from a run config, in one place.
//! - `error.rs`: [`RolloutError`], why a rollout failed.
//! - `link.rs`: [`LinkNoise`], noise on the channel's messages (the channel analyses).
//! - `rollout.rs`: [`run`] (and [`run_on_noisy_link`]) and its record, [`Trajectory`] (with [`Details`] for evaluation) and
//!   the hands by role, [`Roles`].

mod error;
mod link;
mod rollout;
mod settings;

pub use error::RolloutError;
pub use link::LinkNoise;
pub use rollout::{run, run_on_noisy_link, run_with_plant_path, Details, Roles, Trajectory};
pub use settings::{EvaluationSettings, Gradients, LoopSettings, Truncation, CHUNK_STEPS};

// The two crates this one joins define the widths of their interface independently (neither
// depends on the other); here they must agree.
const _: () = assert!(controllers::COMMANDS == 2 * plant::params::MUSCLES);
const _: () = assert!(controllers::MUSCLES_PER_ARM == plant::params::MUSCLES);
const _: () = assert!(controllers::SENSORY_INPUTS == plant::params::SENSORY_SIZE);
