//! One rollout of the closed loop ([`run`]) and what it records ([`Trajectory`]).
//!
//! Draw order per step, from the one generator passed in: sensory noise (only when its std is
//! positive), then motor noise ε (B × 12, row-major). The trial's loads were drawn when the trial
//! was made. Rollouts that start from equal generator states and have the same batch and length
//! therefore see the same noise whatever the controller, lesion or condition (common random
//! numbers, docs/protocol.md §5).

use candle_core::{Result as CandleResult, Tensor};
use controllers::{apply_motor_noise, draw_motor_noise, Controller};
use plant::{Bimanual, Implementation, Sensory, TrialBatch};
use rand_chacha::ChaCha8Rng;

use crate::error::RolloutError;
use crate::link::LinkNoise;
use crate::settings::{Gradients, LoopSettings, Truncation, CHUNK_STEPS};

/// A rollout's record, stacked over the samples s_1 … s_T. World frame, metres.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// Trials B.
    pub batch: usize,
    /// Left hand positions (T, B, 2).
    pub hand_left_m: Tensor,
    /// Right hand positions (T, B, 2).
    pub hand_right_m: Tensor,
    /// Commands u before noise (T, B, 12), [left arm 6, right arm 6].
    pub commands: Tensor,
    /// Details recorded for evaluation (`LoopSettings::record_details`).
    pub details: Option<Details>,
    /// The hand positions of s_0 (left, right), (B, 2) each.
    pub start_m: (Tensor, Tensor),
}

/// What an evaluation rollout records beyond positions and commands (all detached).
#[derive(Clone, Debug)]
pub struct Details {
    /// Left and right hand velocities (T, B, 2) each, world frame, m/s.
    pub hand_velocities_m_s: (Tensor, Tensor),
    /// Joint angles of both arms (T, 2B, 2), rad, rows as the plant's (left arm rows 0..B in its
    /// own mirrored frame, then the right arm).
    pub joint_angles_rad: Tensor,
    /// Contribution taps v_L, v_R (T, B, 12) each, on bilateral models.
    pub taps: Option<(Tensor, Tensor)>,
    /// The messages read by the left and by the right hemisphere, c_L and c_R (T, B, W) each
    /// (after lesions and link noise), on the model with the channel.
    pub messages: Option<(Tensor, Tensor)>,
}

/// Runs `trials` through the closed loop of `controller` and the plant (its fused step).
///
/// # Errors
/// A controller or plant error (the plant refuses non-finite commands), a lesion on the monolithic
/// model.
pub fn run(
    controller: &dyn Controller,
    trials: &TrialBatch,
    settings: &LoopSettings,
    rng: &mut ChaCha8Rng,
) -> Result<Trajectory, RolloutError> {
    run_with_plant_path(controller, trials, settings, rng, Implementation::Fused)
}

/// As [`run`], with `link` noise added to the channel's messages at every step (the link's own
/// generator; `rng`'s draws are those of [`run`]).
///
/// # Errors
/// As [`run`]; [`controllers::Error::NoChannel`] (as [`RolloutError::Controller`]) for a model
/// without the channel, [`RolloutError::Link`] for noise of another width than the messages.
pub fn run_on_noisy_link(
    controller: &dyn Controller,
    trials: &TrialBatch,
    settings: &LoopSettings,
    rng: &mut ChaCha8Rng,
    link: &mut LinkNoise,
) -> Result<Trajectory, RolloutError> {
    rollout(
        controller,
        trials,
        settings,
        rng,
        Implementation::Fused,
        Some(link),
    )
}

/// As [`run`], with the plant's step implementation chosen: [`Implementation::Fused`] (what training
/// and evaluation use) or [`Implementation::Reference`] (the composed ops the fused step is tested
/// against).
///
/// # Errors
/// As [`run`].
pub fn run_with_plant_path(
    controller: &dyn Controller,
    trials: &TrialBatch,
    settings: &LoopSettings,
    rng: &mut ChaCha8Rng,
    plant_path: Implementation,
) -> Result<Trajectory, RolloutError> {
    rollout(controller, trials, settings, rng, plant_path, None)
}

fn rollout(
    controller: &dyn Controller,
    trials: &TrialBatch,
    settings: &LoopSettings,
    rng: &mut ChaCha8Rng,
    plant_path: Implementation,
    mut link: Option<&mut LinkNoise>,
) -> Result<Trajectory, RolloutError> {
    let batch = trials.batch;
    let device = controller.device().clone();
    let dtype = controller.dtype();
    let mut state = Bimanual::reset_using(batch, &device, dtype, plant_path)?;
    let start_m = state.hand_positions_world_m()?;
    let mut senses = Sensory::new(&state, settings.sensory)?;
    let mut memory = controller.zero_state(batch)?;
    let taps_wanted = settings.record_details && controller.spec().is_bilateral();

    let steps = trials.steps;
    let mut hands = Vec::with_capacity(steps);
    let mut commands = Vec::with_capacity(steps);
    let mut velocities = Vec::new();
    let mut angles = Vec::new();
    let mut taps = Vec::new();
    let mut messages = Vec::new();
    for t in 0..steps {
        if let Gradients::Truncated(mode) = settings.gradients {
            if t > 0 && t.is_multiple_of(CHUNK_STEPS) {
                memory = memory.detach();
                if mode == Truncation::All {
                    state = state.detach();
                    senses = senses.detach();
                }
            }
        }
        let x = senses.observe(
            &trials.goal_left_m,
            &trials.goal_right_m,
            &trials.context,
            rng,
        )?;
        let out = match link.as_deref_mut() {
            None => controller.step(&x, &memory, settings.lesion)?,
            Some(link) => {
                let noise = link.draw(batch, &device, dtype)?;
                controller.step_on_noisy_link(&x, &memory, settings.lesion, &noise)?
            }
        };
        let eps = draw_motor_noise(rng, batch, &device, dtype)?;
        let noisy = apply_motor_noise(&out.command, settings.noise_k, &eps)?;
        let (load_left, load_right) = trials.load_world_n(t);
        state = Bimanual::step(&state, &noisy, &load_left, &load_right)?;
        memory = out.state;
        let mut command = out.command;
        if settings.gradients == Gradients::None {
            state = state.detach();
            senses = senses.detach();
            memory = memory.detach();
            command = command.detach();
        }
        senses.push(&state)?;
        hands.push(senses.newest_hands_world_m()?);
        commands.push(command);
        if settings.record_details {
            let (l, r) = state.hand_velocities_world_m_s()?;
            velocities.push((l.detach(), r.detach()));
            angles.push(state.arms.joint.angle_rad.detach());
            if taps_wanted {
                let t = out.taps.expect("bilateral models return taps");
                taps.push((t.left.detach(), t.right.detach()));
            }
            if let Some(m) = out.messages {
                messages.push((m.to_left.detach(), m.to_right.detach()));
            }
        }
    }
    // (T, B, 4): one stack, then one narrow per hand, instead of two narrows per step.
    let hands = Tensor::stack(&hands, 0)?;
    let stack_pairs = |pairs: Vec<(Tensor, Tensor)>| -> CandleResult<(Tensor, Tensor)> {
        let (l, r): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
        Ok((Tensor::stack(&l, 0)?, Tensor::stack(&r, 0)?))
    };
    let details = if settings.record_details {
        Some(Details {
            hand_velocities_m_s: stack_pairs(velocities)?,
            joint_angles_rad: Tensor::stack(&angles, 0)?,
            taps: if taps_wanted {
                Some(stack_pairs(taps)?)
            } else {
                None
            },
            messages: if messages.is_empty() {
                None
            } else {
                Some(stack_pairs(messages)?)
            },
        })
    } else {
        None
    };
    Ok(Trajectory {
        batch,
        hand_left_m: hands.narrow(2, 0, 2)?,
        hand_right_m: hands.narrow(2, 2, 2)?,
        commands: Tensor::stack(&commands, 0)?,
        details,
        start_m,
    })
}

/// The hands split by role in each trial: the active hand and its target, the resting hand and its
/// start. World frame, metres.
#[derive(Clone, Debug)]
pub struct Roles {
    /// Active hand over s_1 … s_T, (T, B, 2).
    pub active_m: Tensor,
    /// Active hand's target, (B, 2).
    pub goal_m: Tensor,
    /// Resting hand over s_1 … s_T, (T, B, 2).
    pub rest_m: Tensor,
    /// Resting hand's target (its start), (B, 2).
    pub rest_goal_m: Tensor,
}

impl Trajectory {
    /// Splits the hands by each trial's active side (`trials.left_active_mask`).
    ///
    /// # Errors
    /// Shape mismatches between the trajectory and the trials.
    pub fn roles(&self, trials: &TrialBatch) -> CandleResult<Roles> {
        let left = &trials.left_active_mask;
        let right = left.affine(-1.0, 1.0)?;
        let pick = |a: &Tensor, b: &Tensor| -> CandleResult<Tensor> {
            a.broadcast_mul(left)? + b.broadcast_mul(&right)?
        };
        Ok(Roles {
            active_m: pick(&self.hand_left_m, &self.hand_right_m)?,
            goal_m: pick(&trials.goal_left_m, &trials.goal_right_m)?,
            rest_m: pick(&self.hand_right_m, &self.hand_left_m)?,
            rest_goal_m: pick(&trials.goal_right_m, &trials.goal_left_m)?,
        })
    }
}
