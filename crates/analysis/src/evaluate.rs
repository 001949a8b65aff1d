//! The evaluation of a trained controller (docs/protocol.md §5): every rollout
//! [`required_rollouts`] lists, run without gradients on the fixed evaluation sets, turned into
//! [`RolloutRecord`]s, and a few trials kept as [`TrajectoryRow`]s for figures.
//!
//! Common random numbers: every reach rollout (each condition, each lesion) starts from the same
//! state of the run's evaluation reach stream, and every hold rollout from the same state of its
//! evaluation hold stream, whose first draws are the standard-normal forces (scaled by each
//! condition's σ) and the rest the noise. Batch and length are the same in each task, so all
//! rollouts of a task see identical draws, and the draws depend only on the run's `seed` and the
//! settings' `draw`: draw 0 (the protocol's, `metrics.parquet`) uses the streams `EvaluationReach`
//! and `EvaluationHold`, draw e ≥ 1 a pair of its own ([`experiment::evaluation_streams`]).

use candle_core::{DType, Device, Tensor};
use controllers::{Controller, Lesion};
use experiment::evaluation_generators;
use plant::bimanual::Side;
use plant::params::L1_M;
use plant::{task, TrialBatch};

use crate::error::EvaluationError;
use crate::record::{RolloutRecord, StepInput, TrialLayout};
use crate::schema::{required_rollouts, Condition, EvaluationRecords, Hand, RunKey, TrajectoryRow};
use closed_loop::{EvaluationSettings, Trajectory};
use plant::Task;

/// Repetitions of every target × side in the reach evaluation set (8 × 2 × 16 = 256 trials).
pub const REACH_REPETITIONS: usize = 16;
/// Trials of the hold evaluation set (128 per side).
pub const HOLD_TRIALS: usize = 256;

/// A run's evaluation: the records of every required rollout and the trajectory rows.
pub struct Evaluation {
    /// Records keyed by (condition, lesion, task).
    pub records: EvaluationRecords,
    /// A few `id`/`none` trials of each task, every step, both hands.
    pub trajectories: Vec<TrajectoryRow>,
}

/// The evaluation trial set of `task` under `condition`, and the generator positioned after the
/// set's own draws (its noise continues from there): the reach or hold generator of
/// (`settings.seed`, `settings.draw`) ([`experiment::evaluation_generators`]).
///
/// # Errors
/// Plant parameter errors.
pub(crate) fn evaluation_trials(
    task: Task,
    condition: Condition,
    settings: &EvaluationSettings,
    device: &Device,
    dtype: DType,
) -> Result<(TrialBatch, rand_chacha::ChaCha8Rng), EvaluationError> {
    let (reach_rng, mut hold_rng) = evaluation_generators(settings.seed, settings.draw);
    Ok(match task {
        Task::Reach => {
            let radius = condition
                .reach_radius_m()
                .expect("conditions with a reach rollout have a radius");
            let trials = task::reach_evaluation(
                settings.reach_steps,
                radius,
                REACH_REPETITIONS,
                device,
                dtype,
            )?;
            (trials, reach_rng)
        }
        Task::Hold => {
            let sigma = condition
                .hold_force_std_n()
                .expect("conditions with a hold rollout have a force std");
            let trials = task::hold(
                &mut hold_rng,
                HOLD_TRIALS,
                settings.hold_steps,
                sigma,
                settings.force_sampling,
                device,
                dtype,
            )?;
            (trials, hold_rng)
        }
    })
}

/// Runs every rollout [`required_rollouts`] lists for `key.model` (see the module docs).
///
/// # Errors
/// Rollout, plant and record failures.
pub fn evaluate_run(
    controller: &dyn Controller,
    key: &RunKey,
    settings: &EvaluationSettings,
) -> Result<Evaluation, EvaluationError> {
    let device = controller.device().clone();
    let dtype = controller.dtype();
    let mut records = EvaluationRecords::new();
    let mut trajectories = Vec::new();
    for (condition, lesion, task) in required_rollouts(key.model) {
        let (trials, mut rng) = evaluation_trials(task, condition, settings, &device, dtype)?;
        let loop_settings = settings.loop_settings(lesion);
        let trajectory = closed_loop::run(controller, &trials, &loop_settings, &mut rng)?;
        if condition == Condition::Id && lesion == Lesion::None {
            trajectories.extend(trajectory_rows(key, task, &trials, &trajectory)?);
        }
        records.insert(
            condition,
            lesion,
            rollout_record(task, &trials, &trajectory)?,
        );
    }
    Ok(Evaluation {
        records,
        trajectories,
    })
}

fn host_pairs(t: &Tensor) -> candle_core::Result<Vec<f64>> {
    t.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()
}

/// The host record of one rollout (the trajectory must have been recorded with details).
///
/// # Errors
/// Tensor and record failures.
pub fn rollout_record(
    task: Task,
    trials: &TrialBatch,
    trajectory: &Trajectory,
) -> Result<RolloutRecord, EvaluationError> {
    let batch = trials.batch;
    let details = trajectory
        .details
        .as_ref()
        .expect("evaluation rollouts record details");
    let (start_left, start_right) = (
        host_pairs(&trajectory.start_m.0)?,
        host_pairs(&trajectory.start_m.1)?,
    );
    let pair = |v: &[f64], b: usize| [v[2 * b], v[2 * b + 1]];
    let mut layout = TrialLayout {
        left_active: trials.left_active.clone(),
        target_index: trials.target_index.clone(),
        active_start_m: Vec::with_capacity(batch),
        active_target_m: Vec::with_capacity(batch),
        rest_start_m: Vec::with_capacity(batch),
    };
    for b in 0..batch {
        let (active_start, rest_start) = if trials.left_active[b] {
            (pair(&start_left, b), pair(&start_right, b))
        } else {
            (pair(&start_right, b), pair(&start_left, b))
        };
        layout.active_start_m.push(active_start);
        layout.active_target_m.push(trials.active_goal_m(b));
        layout.rest_start_m.push(rest_start);
    }
    let taps = details.taps.is_some();
    let mut record = RolloutRecord::new(task, layout, trials.steps, taps)?;
    let left = host_pairs(&trajectory.hand_left_m)?;
    let right = host_pairs(&trajectory.hand_right_m)?;
    let left_v = host_pairs(&details.hand_velocities_m_s.0)?;
    let right_v = host_pairs(&details.hand_velocities_m_s.1)?;
    let commands = host_pairs(&trajectory.commands)?;
    let tap_values = match &details.taps {
        Some((l, r)) => Some((host_pairs(l)?, host_pairs(r)?)),
        None => None,
    };
    let (w2, w12) = (2 * batch, 12 * batch);
    for t in 0..trials.steps {
        record.push_step(StepInput {
            left_hand_m: &left[t * w2..(t + 1) * w2],
            right_hand_m: &right[t * w2..(t + 1) * w2],
            left_velocity_m_s: &left_v[t * w2..(t + 1) * w2],
            right_velocity_m_s: &right_v[t * w2..(t + 1) * w2],
            command: &commands[t * w12..(t + 1) * w12],
            taps: tap_values
                .as_ref()
                .map(|(l, r)| (&l[t * w12..(t + 1) * w12], &r[t * w12..(t + 1) * w12])),
        })?;
    }
    Ok(record)
}

/// The trials kept for figures: of reach, the first repetition of every target on each side
/// (16 trials); of hold, the first trial of each side.
fn kept_trials(task: Task, trials: &TrialBatch) -> Vec<usize> {
    let half = trials.batch / 2;
    match task {
        Task::Reach => (0..8).chain(half..half + 8).collect(),
        Task::Hold => vec![0, half],
    }
}

/// Trajectory rows (s_0 … s_T, both hands) of the kept trials.
fn trajectory_rows(
    key: &RunKey,
    task: Task,
    trials: &TrialBatch,
    trajectory: &Trajectory,
) -> Result<Vec<TrajectoryRow>, EvaluationError> {
    let batch = trials.batch;
    let details = trajectory
        .details
        .as_ref()
        .expect("evaluation rollouts record details");
    let angles = host_pairs(&details.joint_angles_rad)?; // (T, 2B, 2)
    let hands = [
        host_pairs(&trajectory.hand_left_m)?,
        host_pairs(&trajectory.hand_right_m)?,
    ];
    let starts = [
        host_pairs(&trajectory.start_m.0)?,
        host_pairs(&trajectory.start_m.1)?,
    ];
    let start_angles = plant::params::START_POSTURE_RAD;
    let mut rows = Vec::new();
    for b in kept_trials(task, trials) {
        for (side_index, side) in Side::BOTH.into_iter().enumerate() {
            let hand = if side_index == 0 {
                Hand::Left
            } else {
                Hand::Right
            };
            let row = side_index * batch + b;
            let target = if side_index == 0 {
                trials.goal_left_host_m[b]
            } else {
                trials.goal_right_host_m[b]
            };
            for step in 0..=trials.steps {
                let (theta1, hand_m) = if step == 0 {
                    let s = &starts[side_index];
                    (start_angles[0], [s[2 * b], s[2 * b + 1]])
                } else {
                    let t = step - 1;
                    let h = &hands[side_index];
                    (
                        angles[(t * 2 * batch + row) * 2],
                        [h[(t * batch + b) * 2], h[(t * batch + b) * 2 + 1]],
                    )
                };
                let shoulder = side.shoulder_world_m();
                let elbow = side.to_world_m([L1_M * theta1.cos(), L1_M * theta1.sin()]);
                rows.push(TrajectoryRow {
                    key: key.clone(),
                    task,
                    trial: b as u32,
                    left_active: trials.left_active[b],
                    target_index: trials.target_index[b].map(|i| i as u32),
                    step: step as u32,
                    hand,
                    shoulder_x_m: shoulder[0],
                    shoulder_y_m: shoulder[1],
                    elbow_x_m: elbow[0],
                    elbow_y_m: elbow[1],
                    hand_x_m: hand_m[0],
                    hand_y_m: hand_m[1],
                    target_x_m: target[0],
                    target_y_m: target[1],
                });
            }
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant::params::HOLD_FORCE_STD_N;
    use plant::{ForceSampling, SensorySettings};
    use rand::Rng;

    fn settings(seed: u64) -> EvaluationSettings {
        EvaluationSettings {
            noise_k: 0.1,
            sensory: SensorySettings::default(),
            reach_steps: 20,
            hold_steps: 20,
            force_sampling: ForceSampling::PerStep,
            seed,
            draw: 0,
        }
    }

    /// The evaluation settings of a run of `model` with λ `lambda` and k `noise_k`, seed 3, under
    /// draw `draw`.
    fn run_settings(model: &str, lambda: f64, noise_k: f64, draw: u32) -> EvaluationSettings {
        let text = format!(
            "model = \"{model}\"\nseed = 3\nenergy_lambda = {lambda}\nnoise_k = {noise_k}\n\
             reach_steps = 20\nhold_steps = 20\n"
        );
        let table = experiment::parse_table(&text, "test").unwrap();
        let config = experiment::RunConfig::from_table(&table, "test").unwrap();
        EvaluationSettings {
            draw,
            ..config.evaluation_settings()
        }
    }

    /// Every force of a hold set, (step, trial) order.
    fn forces(trials: &TrialBatch) -> Vec<[f64; 2]> {
        (0..trials.steps)
            .flat_map(|t| (0..trials.batch).map(move |b| (t, b)))
            .map(|(t, b)| trials.active_force_world_n(t, b))
            .collect()
    }

    /// The hold set and the next reach and hold noise numbers of `settings` (condition `id`).
    fn draw_of(settings: &EvaluationSettings) -> (Vec<[f64; 2]>, u64, u64) {
        let (device, dtype) = (Device::Cpu, DType::F64);
        let (hold, mut hold_rng) =
            evaluation_trials(Task::Hold, Condition::Id, settings, &device, dtype).unwrap();
        let (_, mut reach_rng) =
            evaluation_trials(Task::Reach, Condition::Id, settings, &device, dtype).unwrap();
        (forces(&hold), reach_rng.next_u64(), hold_rng.next_u64())
    }

    /// Extra evaluation draws (`draw` ≥ 1) keep common random numbers across the runs of a seed:
    /// two runs of one seed with other λ, k and model meet the same forces and noise in draw 1;
    /// another draw meets others; draw 0 is exactly the protocol's streams 4 and 5.
    #[test]
    fn runs_of_one_seed_share_every_draw_and_draw_zero_is_the_protocols() {
        let a = run_settings("bilateral_cc", 1e-3, 0.1, 1);
        let b = run_settings("monolithic", 1e-2, 0.2, 1);
        assert_ne!(a, b, "the two runs' settings should differ (k)");
        let (draw1_a, draw1_b) = (draw_of(&a), draw_of(&b));
        assert_eq!(draw1_a, draw1_b, "runs of one seed must share draw 1");
        let draw2 = draw_of(&EvaluationSettings { draw: 2, ..a });
        let draw0 = draw_of(&EvaluationSettings { draw: 0, ..a });
        for (name, other) in [("draw 2", &draw2), ("draw 0", &draw0)] {
            assert_ne!(draw1_a.0, other.0, "{name} repeated draw 1's forces");
            assert_ne!(draw1_a.1, other.1, "{name} repeated draw 1's reach noise");
            assert_ne!(draw1_a.2, other.2, "{name} repeated draw 1's hold noise");
        }
        // Draw 0 is the protocol's draw: the streams EvaluationReach (4) and EvaluationHold (5).
        let (device, dtype) = (Device::Cpu, DType::F64);
        let mut old_hold = experiment::generator(3, experiment::RngStream::EvaluationHold);
        let protocol_hold = task::hold(
            &mut old_hold,
            HOLD_TRIALS,
            a.hold_steps,
            HOLD_FORCE_STD_N,
            a.force_sampling,
            &device,
            dtype,
        )
        .unwrap();
        let mut old_reach = experiment::generator(3, experiment::RngStream::EvaluationReach);
        assert_eq!(
            draw0,
            (
                forces(&protocol_hold),
                old_reach.next_u64(),
                old_hold.next_u64()
            )
        );
    }

    /// Common random numbers (docs/protocol.md §5): every hold condition sees the same
    /// standard-normal force draws scaled by its σ, and its noise stream continues from the same
    /// state; every reach condition starts its noise from the same state; all of it depends on the
    /// seed only.
    #[test]
    fn conditions_share_their_draws() {
        let (device, dtype) = (Device::Cpu, DType::F64);
        let s = settings(5);
        let (id_hold, mut id_rng) =
            evaluation_trials(Task::Hold, Condition::Id, &s, &device, dtype).unwrap();
        let id_next = id_rng.next_u64();
        for (condition, ratio) in [
            (Condition::Hold1_5, 3.0),
            (Condition::Hold2, 4.0),
            (Condition::Hold4, 8.0),
        ] {
            let (trials, mut rng) =
                evaluation_trials(Task::Hold, condition, &s, &device, dtype).unwrap();
            assert_eq!(
                rng.next_u64(),
                id_next,
                "{condition:?}: noise stream differs"
            );
            for t in [0, 7, 19] {
                for b in [0, 100, 200, 255] {
                    let (a, f) = (
                        id_hold.active_force_world_n(t, b),
                        trials.active_force_world_n(t, b),
                    );
                    for i in 0..2 {
                        assert!((f[i] - ratio * a[i]).abs() <= 1e-12 * f[i].abs().max(1.0));
                    }
                }
            }
        }
        let (id_reach, mut r1) =
            evaluation_trials(Task::Reach, Condition::Id, &s, &device, dtype).unwrap();
        let (far, mut r2) =
            evaluation_trials(Task::Reach, Condition::Reach16, &s, &device, dtype).unwrap();
        assert_eq!(r1.next_u64(), r2.next_u64());
        assert_eq!(id_reach.target_index, far.target_index);
        assert_eq!(id_reach.left_active, far.left_active);
        // Another seed draws other forces; the same seed the same ones.
        let (again, _) = evaluation_trials(Task::Hold, Condition::Id, &s, &device, dtype).unwrap();
        let (other, _) =
            evaluation_trials(Task::Hold, Condition::Id, &settings(6), &device, dtype).unwrap();
        assert_eq!(
            again.active_force_world_n(3, 3),
            id_hold.active_force_world_n(3, 3)
        );
        assert_ne!(
            other.active_force_world_n(3, 3),
            id_hold.active_force_world_n(3, 3)
        );
    }
}
