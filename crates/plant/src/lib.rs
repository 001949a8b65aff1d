//! The bimanual musculoskeletal plant of docs/protocol.md §1 as differentiable candle operations.
//!
//! Two MotorNet `RigidTendonArm26` arms (two-link skeleton, six rigid-tendon Hill muscles,
//! explicit Euler at dt = 0.01 s), simulated as one batch of 2B rows so every operation of a
//! step runs once for both arms; the delayed sensory input of §1.6; and the reach and hold trials
//! of §3 and §5 shared by training and evaluation.
//!
//! Layering (as in MotorNet): [`skeleton`] and [`muscle`] never see each other; [`geometry`]
//! maps joints to muscle paths; [`arm`] composes them and owns the integrator; [`bimanual`]
//! places two mirrored arms in the world; [`sensory`] owns the delays and the observation;
//! [`task`] defines the trials. [`params`] names every published constant once.
//!
//! Everything is dtype-generic (f32 by default, f64 in the gradient tests) and device-generic.
//!
//! Two step paths, chosen at reset ([`Implementation`], kept by every state derived from it):
//! - [`Implementation::Fused`] (the default): on the CPU in f32/f64 the whole arm step (activation
//!   dynamics, muscle, skeleton with joint limits, geometry, hand) is one candle custom op with a
//!   hand-derived backward, over all 2B rows; the state's fields are views of its one output
//!   tensor. Other devices and dtypes fall back to the reference. The fused ops are the private
//!   module `fused/` (`fused/step.rs` the op, `fused/rows.rs` its loops over rows,
//!   `fused/arm_row.rs` the per-row arithmetic, `fused/packed.rs` the output's layout,
//!   `fused/muscle.rs` and `fused/sensory.rs` the muscle and sensory ops).
//! - [`Implementation::Reference`]: the readable composed tensor operations of [`skeleton`],
//!   [`geometry`] and [`muscle::contraction_reference`]. `tests/fused.rs` asserts that both
//!   paths agree on every field and every input gradient over a 30-step rollout (f64 to 1e-10,
//!   f32 to 1e-5, max-norm relative), the golden test runs both.
//!
//! The muscle alone is also available fused ([`muscle::contraction`], used by the fused path's
//! reset) beside its reference ([`muscle::contraction_reference`]).
//!
//! Examples: `cargo run --release --example rollout` (both arms, 1 s, hand paths) and
//! `RAYON_NUM_THREADS=1 cargo run --release --example step_timing` (B = 128 timings of
//! both paths).

pub mod arm;
pub mod bimanual;
mod checks;
pub mod error;
mod fused;
pub mod geometry;
pub mod muscle;
pub mod params;
pub mod sensory;
pub mod skeleton;
pub mod task;

pub use ::fused::Implementation;
pub use arm::{ArmConstants, ArmState};
pub use bimanual::{start_hand_world_m, Bimanual, BimanualState, Side};
pub use error::{PlantError, Result};
pub use geometry::Geometry;
pub use muscle::MuscleState;
pub use sensory::{Sensory, SensorySettings};
pub use skeleton::JointState;
pub use task::{ForceSampling, Task, TrialBatch};
