//! What the plant allows without feedback: constant commands that hold the start posture with zero
//! net joint torque, scaled to an energy E, run through the evaluation's hold set (σ = 0.5 N,
//! per-step forces) under motor noise k. Open loop is an upper bound on the hold variance feedback
//! must beat at the same energy: a controller can always emit the constant command (and do better
//! by correcting).
//!
//! The posture commands. At the start posture θ₀ at rest (v = 0, so the force–velocity factor is 1)
//! a muscle's force is affine in its activation, f_i = a_i F_max,i f_ce,i(ℓ) + F_max,i f_pe,i(ℓ),
//! so the joint torque of one arm is affine in its six activations: τ(a) = M a + τ_p, M (2 × 6),
//! τ_p the passive torque. Of the commands with τ = 0 this takes the least-squares change of a
//! uniform co-contraction s·1: u(s) = s (I − M⁺M) 1 − M⁺ τ_p (M⁺ = Mᵀ(M Mᵀ)⁻¹), with s ≥ 0 chosen
//! so that both arms together (the same u on each: the arms are mirror images in their own frames)
//! have energy Σ_{12 muscles} u² = E. Where u leaves [a_min, 1] it is clipped, as the plant clips
//! excitations, and the torque left over is reported.

use candle_core::{DType, Device, Tensor};
use controllers::{
    Controller, Lesion, ModelSpec, Parameters, RecurrentState, StepOutput, COMMANDS,
    MUSCLES_PER_ARM,
};
use nalgebra::{Matrix2, SMatrix, SVector};
use plant::params::{A_MIN, START_POSTURE_RAD};
use plant::skeleton::JointState;
use plant::{geometry, muscle, ArmConstants, SensorySettings, Task};

use super::error::RegimeError;
use crate::evaluate::{evaluation_trials, rollout_record};
use crate::metric::effort::energy_sum_u2;
use crate::metric::kinematics::hold_variance_m2;
use crate::metric::success::hold_success_rate_per_side;
use crate::metric::{distance, mean};
use crate::schema::{parquet_row, Condition};
use closed_loop::EvaluationSettings;

/// The energies E (Σ over the 12 muscles of u², per step) of the open-loop table: the converged
/// default-init controllers' range (0.001–0.045) up to a command of 0.5 everywhere (3.0).
pub const OPEN_LOOP_ENERGIES: [f64; 7] = [0.01, 0.03, 0.1, 0.3, 1.0, 2.0, 3.0];
/// The motor-noise gains k of the open-loop table.
pub const OPEN_LOOP_NOISE_K: [f64; 3] = [0.0, 0.1, 0.2];
/// The evaluation seeds of the open-loop table (each its own hold set and noise).
pub const OPEN_LOOP_SEEDS: [u64; 4] = [0, 1, 2, 3];
/// Steps of an open-loop hold trial (the protocol's `hold_steps`).
pub const OPEN_LOOP_HOLD_STEPS: usize = 100;

/// One arm's torque map at the start posture: τ(a) = M a + τ_p (N·m) for activations a (6).
#[derive(Debug, Clone, Copy)]
pub struct PostureTorque {
    /// ∂τ/∂a (2 × 6): row 0 shoulder, row 1 elbow (N·m per unit activation).
    pub gain: SMatrix<f64, 2, 6>,
    /// τ at a = 0, the passive muscles' torque (N·m).
    pub passive: SVector<f64, 2>,
}

/// The joint torque (N·m, [shoulder, elbow]) of one arm at the start posture at rest with muscle
/// activations `activation`, computed by the plant's own geometry and muscle model (f64).
///
/// # Errors
/// Plant errors.
pub fn start_posture_torque(activation: &[f64; 6]) -> Result<[f64; 2], RegimeError> {
    resting_torque(START_POSTURE_RAD, activation)
}

/// The joint torque (N·m) of one arm at rest at joint angles `angle_rad` ([shoulder, elbow]) with
/// muscle activations `activation` (the plant's geometry and muscle model, f64).
///
/// # Errors
/// Plant errors.
pub fn resting_torque(angle_rad: [f64; 2], activation: &[f64; 6]) -> Result<[f64; 2], RegimeError> {
    let device = Device::Cpu;
    let constants = ArmConstants::new(&device, DType::F64)?;
    let angle = Tensor::from_vec(angle_rad.to_vec(), (1, 2), &device)?;
    let joint = JointState::at_rest(angle)?;
    let geometry = geometry::compute(&constants.geometry, &joint)?;
    let a = Tensor::from_vec(activation.to_vec(), (1, MUSCLES_PER_ARM), &device)?;
    let state = muscle::contraction(
        &constants.muscle,
        &a,
        &geometry.mt_length_m,
        &geometry.mt_velocity_m_s,
    )?;
    let torque = geometry::muscle_torque(&state.force_n, &geometry.moment_arm_m)?;
    let v = torque.flatten_all()?.to_vec1::<f64>()?;
    Ok([v[0], v[1]])
}

impl PostureTorque {
    /// The affine map, from the torque at a = 0 and at each unit activation (the map is affine at
    /// rest; the tests check it on random activations).
    ///
    /// # Errors
    /// Plant errors.
    pub fn at_start_posture() -> Result<Self, RegimeError> {
        let passive = SVector::<f64, 2>::from(start_posture_torque(&[0.0; 6])?);
        let mut gain = SMatrix::<f64, 2, 6>::zeros();
        for i in 0..MUSCLES_PER_ARM {
            let mut a = [0.0; 6];
            a[i] = 1.0;
            let t = SVector::<f64, 2>::from(start_posture_torque(&a)?);
            gain.set_column(i, &(t - passive));
        }
        Ok(Self { gain, passive })
    }

    /// τ(a) = M a + τ_p (N·m).
    pub fn torque(&self, activation: &[f64; 6]) -> [f64; 2] {
        let t = self.gain * SVector::<f64, 6>::from(*activation) + self.passive;
        [t[0], t[1]]
    }

    /// The zero-torque command of one arm whose two arms together have energy `energy` (Σ of u²
    /// over 12 muscles), before clipping (module docs); `None` when no s ≥ 0 reaches that energy
    /// on the line u(s) (the energy is below the line's least, at its closest point to 0).
    pub fn zero_torque_command(&self, energy: f64) -> Option<[f64; 6]> {
        let m = self.gain;
        let mmt: Matrix2<f64> = m * m.transpose();
        let pinv = m.transpose() * mmt.try_inverse()?;
        let null = SMatrix::<f64, 6, 6>::identity() - pinv * m;
        let n = null * SVector::<f64, 6>::repeat(1.0);
        let w = pinv * self.passive;
        // |s n − w|² = E / 2 per arm: s² |n|² − 2 s n·w + |w|² − E/2 = 0, the larger root.
        let (a, b, c) = (n.norm_squared(), n.dot(&w), w.norm_squared() - energy / 2.0);
        let disc = b * b - a * c;
        if a <= 0.0 || disc < 0.0 {
            return None;
        }
        let s = (b + disc.sqrt()) / a;
        if s < 0.0 {
            return None;
        }
        let u = n * s - w;
        Some(std::array::from_fn(|i| u[i]))
    }
}

/// The joint stiffness K = −∂τ/∂θ (N·m/rad, 2 × 2) of one arm held at rest at the start posture
/// with fixed activations `activation`, by central differences (step 1e−5 rad): the change of the
/// muscles' lengths and moment arms with the posture. The posture is a stable equilibrium of the
/// held activations (ignoring damping) only if the symmetric part of K is positive definite.
///
/// # Errors
/// Plant errors.
pub fn posture_stiffness(activation: &[f64; 6]) -> Result<[[f64; 2]; 2], RegimeError> {
    const STEP_RAD: f64 = 1e-5;
    let mut k = [[0.0; 2]; 2];
    for j in 0..2 {
        let (mut up, mut down) = (START_POSTURE_RAD, START_POSTURE_RAD);
        up[j] += STEP_RAD;
        down[j] -= STEP_RAD;
        let (tu, td) = (
            resting_torque(up, activation)?,
            resting_torque(down, activation)?,
        );
        for i in 0..2 {
            k[i][j] = -(tu[i] - td[i]) / (2.0 * STEP_RAD);
        }
    }
    Ok(k)
}

/// The smaller eigenvalue of the symmetric part of a 2 × 2 matrix.
pub fn least_symmetric_eigenvalue(k: [[f64; 2]; 2]) -> f64 {
    let (a, d, b) = (k[0][0], k[1][1], 0.5 * (k[0][1] + k[1][0]));
    0.5 * (a + d) - (0.25 * (a - d).powi(2) + b * b).sqrt()
}

/// A command as the plant takes it: clipped to [a_min, 1].
pub fn clip_to_plant(u: &[f64; 6]) -> [f64; 6] {
    u.map(|x| x.clamp(A_MIN, 1.0))
}

/// A controller that ignores its input and emits the same command u (12) every step: the open
/// loop run through [`closed_loop::run`], so that forces, noise and metrics are exactly the
/// evaluation's.
#[derive(Debug)]
pub struct ConstantCommand {
    command: [f64; COMMANDS],
    parameters: Parameters,
}

impl ConstantCommand {
    /// Both arms at the same per-arm command `arm` (6, each in its own frame).
    pub fn both_arms(arm: [f64; 6]) -> Self {
        let mut command = [0.0; COMMANDS];
        command[..MUSCLES_PER_ARM].copy_from_slice(&arm);
        command[MUSCLES_PER_ARM..].copy_from_slice(&arm);
        Self {
            command,
            parameters: Parameters::default(),
        }
    }
}

impl Controller for ConstantCommand {
    fn spec(&self) -> ModelSpec {
        // No hemispheres and no channel: the loop asks nothing of it but commands.
        ModelSpec::Monolithic
    }

    fn input_size(&self) -> usize {
        controllers::SENSORY_INPUTS
    }

    fn device(&self) -> &Device {
        &Device::Cpu
    }

    fn dtype(&self) -> DType {
        DType::F32
    }

    fn zero_state(&self, batch: usize) -> controllers::Result<RecurrentState> {
        Ok(RecurrentState::Monolithic {
            hidden: Tensor::zeros((batch, 1), DType::F32, &Device::Cpu)?,
        })
    }

    fn step(
        &self,
        x: &Tensor,
        state: &RecurrentState,
        _lesion: Lesion,
    ) -> controllers::Result<StepOutput> {
        let batch = x.dims()[0];
        let row = Tensor::from_vec(
            self.command.map(|v| v as f32).to_vec(),
            (1, COMMANDS),
            &Device::Cpu,
        )?;
        Ok(StepOutput {
            command: row.broadcast_as((batch, COMMANDS))?.contiguous()?,
            state: state.clone(),
            taps: None,
            messages: None,
        })
    }

    fn parameters(&self) -> &Parameters {
        &self.parameters
    }
}

parquet_row! {
    /// One row of `open_loop.parquet`: the constant zero-torque command of energy
    /// `energy_target` held open-loop over the evaluation's hold set of `seed` under motor noise
    /// `noise_k` (module docs).
    #[derive(Debug, Clone, PartialEq)]
    pub struct OpenLoopRow in "open_loop.parquet" {
        /// The energy asked for (Σ over the 12 muscles of u², per step).
        energy_target: f64,
        /// Motor-noise gain k.
        noise_k: f64,
        /// The evaluation seed (its hold set and noise).
        seed: u64,
        /// The evaluated energy of the rollout (the metric of `metrics.parquet`, before the noise;
        /// equal to the target unless clipping changed the command).
        energy: f64,
        /// The largest of the six per-arm commands after clipping.
        max_command: f64,
        /// |τ| left over after clipping at the start posture (N·m, Euclidean over the 2 joints).
        residual_torque_n_m: f64,
        /// The least eigenvalue of the symmetric part of the posture's joint stiffness −∂τ/∂θ
        /// under the held command (N·m/rad; negative: the posture is not a stable equilibrium of
        /// that command).
        stiffness_min_n_m_rad: f64,
        /// Hold variance Var_t(x) + Var_t(y) of the active hand (m², mean over trials).
        hold_variance_m2: Option<f64>,
        /// Fraction of trials under the hold threshold 2.5e−5 m² (mean of the two sides).
        p_hold: Option<f64>,
        /// The active hand's distance from its start, mean over the samples and trials (m).
        drift_m: Option<f64>,
    }
}

/// The active hand's mean distance from its start over the samples s_1 … s_T and the trials (m).
fn active_drift_m(rec: &crate::record::RolloutRecord) -> Option<f64> {
    mean((0..rec.trials).filter_map(|b| {
        let start = rec.layout.active_start_m[b];
        mean(
            rec.trial_samples(&rec.active_position_m, b)
                .map(|&p| distance(p, start)),
        )
    }))
}

/// The open-loop table: every energy of [`OPEN_LOOP_ENERGIES`] × k of [`OPEN_LOOP_NOISE_K`] ×
/// seed of [`OPEN_LOOP_SEEDS`], each over the evaluation's 256 hold trials of that seed (draw 0,
/// the protocol's per-step forces of σ = 0.5 N, the default sensory settings, which a constant
/// command ignores).
///
/// # Errors
/// Plant, rollout and metric errors; [`RegimeError::NoCommand`] for an energy no zero-torque
/// command reaches.
pub fn open_loop_table() -> Result<Vec<OpenLoopRow>, RegimeError> {
    let torque = PostureTorque::at_start_posture()?;
    let mut rows = Vec::new();
    for &energy_target in &OPEN_LOOP_ENERGIES {
        let u = torque
            .zero_torque_command(energy_target)
            .ok_or(RegimeError::NoCommand { energy_target })?;
        let clipped = clip_to_plant(&u);
        let residual = torque.torque(&clipped);
        let stiffness = least_symmetric_eigenvalue(posture_stiffness(&clipped)?);
        let controller = ConstantCommand::both_arms(clipped);
        for &noise_k in &OPEN_LOOP_NOISE_K {
            for &seed in &OPEN_LOOP_SEEDS {
                let settings = EvaluationSettings {
                    noise_k,
                    sensory: SensorySettings::default(),
                    reach_steps: OPEN_LOOP_HOLD_STEPS,
                    hold_steps: OPEN_LOOP_HOLD_STEPS,
                    force_sampling: plant::ForceSampling::PerStep,
                    seed,
                    draw: 0,
                };
                let (trials, mut rng) = evaluation_trials(
                    Task::Hold,
                    Condition::Id,
                    &settings,
                    &Device::Cpu,
                    DType::F32,
                )?;
                let trajectory = closed_loop::run(
                    &controller,
                    &trials,
                    &settings.loop_settings(Lesion::None),
                    &mut rng,
                )?;
                let rec = rollout_record(Task::Hold, &trials, &trajectory)?;
                let p_hold = hold_success_rate_per_side(&rec)?;
                rows.push(OpenLoopRow {
                    energy_target,
                    noise_k,
                    seed,
                    energy: energy_sum_u2(&rec)?,
                    max_command: clipped.iter().fold(0.0, |m: f64, &x| m.max(x)),
                    residual_torque_n_m: residual[0].hypot(residual[1]),
                    stiffness_min_n_m_rad: stiffness,
                    hold_variance_m2: hold_variance_m2(&rec)?,
                    p_hold: mean([p_hold.left, p_hold.right].into_iter().flatten()),
                    drift_m: active_drift_m(&rec),
                });
            }
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At rest the torque is affine in the activations: the map from 7 evaluations predicts the
    /// plant's torque at scattered activations to 1e−9 N·m.
    #[test]
    fn the_posture_torque_is_affine_in_the_activations() {
        let map = PostureTorque::at_start_posture().unwrap();
        for k in 1..=5 {
            let a: [f64; 6] = std::array::from_fn(|i| (0.37 * (k * 7 + i * 3) as f64).fract());
            let direct = start_posture_torque(&a).unwrap();
            let affine = map.torque(&a);
            for j in 0..2 {
                assert!(
                    (direct[j] - affine[j]).abs() < 1e-9,
                    "{direct:?} vs {affine:?}"
                );
            }
        }
        // Muscles pull: some activation moves each joint.
        assert!(map.gain.row(0).amax() > 0.1 && map.gain.row(1).amax() > 0.1);
    }

    /// The command has the energy asked for and zero net torque (before clipping), and the larger
    /// energy is the larger co-contraction.
    #[test]
    fn zero_torque_commands_have_the_asked_energy_and_no_torque() {
        let map = PostureTorque::at_start_posture().unwrap();
        let mut last = 0.0;
        for &e in &[0.3, 1.0, 3.0] {
            let u = map.zero_torque_command(e).unwrap();
            let energy = 2.0 * u.iter().map(|x| x * x).sum::<f64>();
            assert!((energy - e).abs() < 1e-9 * e.max(1.0), "E {energy} vs {e}");
            let t = map.torque(&u);
            assert!(t[0].abs() < 1e-9 && t[1].abs() < 1e-9, "{t:?}");
            let total: f64 = u.iter().sum();
            assert!(total > last);
            last = total;
        }
    }

    /// The whole table: every (E, k, seed) once, each row at the energy asked for (the commands
    /// are f32 in the loop), with no torque left at the start posture (no command is clipped),
    /// and every hold metric defined.
    #[test]
    fn the_open_loop_table_holds_every_setting_at_its_energy() {
        let rows = open_loop_table().unwrap();
        let n = OPEN_LOOP_ENERGIES.len() * OPEN_LOOP_NOISE_K.len() * OPEN_LOOP_SEEDS.len();
        assert_eq!(rows.len(), n);
        for r in &rows {
            assert!((r.energy / r.energy_target - 1.0).abs() < 1e-5, "{r:?}");
            assert!(r.residual_torque_n_m < 1e-9, "{r:?}");
            assert!(r.max_command < 1.0, "{r:?}");
            assert!(r.hold_variance_m2.is_some() && r.p_hold.is_some() && r.drift_m.is_some());
        }
        // Without motor noise the trials of one seed differ from another's only in their forces.
        let at = |e: f64, k: f64, seed: u64| {
            rows.iter()
                .find(|r| r.energy_target == e && r.noise_k == k && r.seed == seed)
                .unwrap()
        };
        assert_ne!(
            at(1.0, 0.0, 0).hold_variance_m2,
            at(1.0, 0.0, 1).hold_variance_m2
        );
    }

    /// The eigenvalue of a hand-computed symmetric part: [[2, 1], [3, 4]] → [[2, 2], [2, 4]],
    /// eigenvalues 3 ± √5.
    #[test]
    fn least_eigenvalue_of_the_symmetric_part() {
        let e = least_symmetric_eigenvalue([[2.0, 1.0], [3.0, 4.0]]);
        assert!((e - (3.0 - 5f64.sqrt())).abs() < 1e-12, "{e}");
    }

    /// The constant controller emits its command for every trial whatever its input.
    #[test]
    fn the_constant_controller_ignores_its_input() {
        let c = ConstantCommand::both_arms([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
        let x = Tensor::ones((3, controllers::SENSORY_INPUTS), DType::F32, &Device::Cpu).unwrap();
        let state = c.zero_state(3).unwrap();
        let out = c.step(&x, &state, Lesion::None).unwrap();
        let u = out.command.to_vec2::<f32>().unwrap();
        assert_eq!(u.len(), 3);
        for row in u {
            assert_eq!(row[0], 0.1);
            assert_eq!(row[11], 0.6);
            assert_eq!(row[6], 0.1);
        }
    }
}
