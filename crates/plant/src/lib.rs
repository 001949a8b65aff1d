//! The bimanual musculoskeletal plant of PROTOCOL.md §1 as differentiable candle operations.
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
//! On the CPU the muscle force runs as one fused custom op with an analytic backward
//! ([`muscle::contraction`]); the composed-operation version ([`muscle::contraction_reference`])
//! stays beside it, runs on other devices, and a test asserts that both agree.
//!
//! Examples: `cargo run --release -p plant --example rollout` (both arms, 1 s, hand paths) and
//! `RAYON_NUM_THREADS=1 cargo run --release -p plant --example step_timing` (B = 128 timings).

pub mod arm;
pub mod bimanual;
mod checks;
pub mod error;
pub mod geometry;
mod lanes;
pub mod muscle;
mod muscle_fused;
pub mod params;
pub mod sensory;
pub mod skeleton;
mod step_fused;
mod step_kernel;
pub mod task;

pub use arm::{ArmConstants, ArmState, StepPath};
pub use bimanual::{start_hand_world_m, Bimanual, BimanualState, Side};
pub use error::{PlantError, Result};
pub use geometry::Geometry;
pub use muscle::MuscleState;
pub use sensory::{Sensory, SensorySettings};
pub use skeleton::JointState;
pub use task::{ForceSampling, TaskKind, TrialBatch};
