//! The published constants of the plant (docs/protocol.md §1), each named once with its unit and
//! source.
//!
//! Sources: "MotorNet" is MotorNet 0.3.0's `RigidTendonArm26` / `RigidTendonHillMuscle`
//! (Codol et al. 2024), whose muscle model follows Kistemaker, Wong & Gribble (2010),
//! J Neurophysiol 104:2985; "paper" is the study this project reproduces; "choice" is a
//! documented project choice of docs/protocol.md. Muscle order everywhere: pectoralis (SF),
//! deltoid (SE), brachioradialis (EF), triceps lateral (EE), biceps (BF), triceps long (BE).

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Number of muscles per arm.
pub const MUSCLES: usize = 6;
/// Number of joints per arm (shoulder, elbow).
pub const JOINTS: usize = 2;

// ---------------------------------------------------------------- integration

/// Integration time step (s); explicit Euler, one ministep (MotorNet default, docs/protocol.md §1).
pub const DT_S: f64 = 0.01;

// ---------------------------------------------------------------- skeleton (§1.1, MotorNet)

/// Upper-arm mass (kg).
pub const M1_KG: f64 = 1.82;
/// Forearm-and-hand mass (kg).
pub const M2_KG: f64 = 1.43;
/// Shoulder to upper-arm centre of mass (m).
pub const L1G_M: f64 = 0.135;
/// Elbow to forearm centre of mass (m).
pub const L2G_M: f64 = 0.165;
/// Upper-arm moment of inertia about its centre of mass (kg·m²).
pub const I1_KG_M2: f64 = 0.051;
/// Forearm moment of inertia about its centre of mass (kg·m²).
pub const I2_KG_M2: f64 = 0.057;
/// Upper-arm length (m).
pub const L1_M: f64 = 0.309;
/// Forearm length, elbow to hand (m).
pub const L2_M: f64 = 0.333;

/// Lower joint limits [shoulder, elbow] (rad): 0° and 0°.
pub const JOINT_MIN_RAD: [f64; JOINTS] = [0.0, 0.0];
/// Upper joint limits [shoulder, elbow] (rad): 135° and 155°.
pub const JOINT_MAX_RAD: [f64; JOINTS] = [135.0 * PI / 180.0, 155.0 * PI / 180.0];
/// Joint velocity bound, applied symmetrically (rad/s).
pub const JOINT_VELOCITY_LIMIT_RAD_S: f64 = 1000.0;

/// Constant part of the inertia matrix, C11 = m1 l1g² + I1 + m2 (l2g² + L1²) + I2 (kg·m²).
pub const INERTIA_C11_KG_M2: f64 =
    M1_KG * L1G_M * L1G_M + I1_KG_M2 + M2_KG * (L2G_M * L2G_M + L1_M * L1_M) + I2_KG_M2;
/// Constant part of the inertia matrix, C12 = C21 = C22 = m2 l2g² + I2 (kg·m²).
pub const INERTIA_C12_KG_M2: f64 = M2_KG * L2G_M * L2G_M + I2_KG_M2;
/// cos θ2 coefficient of M11, D11 = 2 m2 L1 l2g (kg·m²).
pub const INERTIA_D11_KG_M2: f64 = 2.0 * M2_KG * L1_M * L2G_M;
/// cos θ2 coefficient of M12 = M21 (and of the Coriolis terms), D12 = m2 L1 l2g (kg·m²).
pub const INERTIA_D12_KG_M2: f64 = M2_KG * L1_M * L2G_M;

// ---------------------------------------------------------------- geometry (§1.2, MotorNet)

/// Offset of the polynomial's joint coordinates, φ = θ − offset, [shoulder, elbow] (rad).
pub const GEOMETRY_ANGLE_OFFSET_RAD: [f64; JOINTS] = [FRAC_PI_2, 0.0];
/// Musculotendon length at φ = 0, per muscle (m).
pub const GEOMETRY_A0_M: [f64; MUSCLES] = [0.151, 0.2322, 0.2859, 0.2355, 0.3329, 0.2989];
/// Linear moment-arm coefficients, rows [shoulder, elbow] (m/rad).
pub const GEOMETRY_A1_M: [[f64; MUSCLES]; JOINTS] = [
    [-0.03, 0.03, 0.0, 0.0, -0.03, 0.03],
    [0.0, 0.0, -0.014, 0.025, -0.016, 0.03],
];
/// Quadratic coefficients, rows [shoulder, elbow] (m/rad²).
pub const GEOMETRY_A2_M: [[f64; MUSCLES]; JOINTS] = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, -4e-3, -2.2e-3, -5.7e-3, -3.2e-3],
];

// ---------------------------------------------------------------- muscle (§1.3, MotorNet / Kistemaker 2010)

/// Maximum isometric force per muscle (N).
pub const F_MAX_N: [f64; MUSCLES] = [838.0, 1207.0, 1422.0, 1549.0, 414.0, 603.0];
/// Tendon (series elastic) slack length per muscle; rigid here (m).
pub const L_SE_M: [f64; MUSCLES] = [0.039, 0.066, 0.172, 0.187, 0.204, 0.217];
/// Optimal contractile-element length per muscle (m).
pub const L_CE_OPT_M: [f64; MUSCLES] = [0.134, 0.140, 0.092, 0.093, 0.137, 0.127];
/// Passive-element slack length as a multiple of the optimal length (1): l_pe = 1.4 l_ce.
pub const PE_SLACK_RATIO: f64 = 1.4;
/// Normalised length at which the passive force reaches F_max (1); sets k_pe.
pub const PE_FULL_FORCE_RATIO: f64 = 1.66;
/// Passive stiffness k_pe = 1 / (1.66 − 1.4)² (1, force in units of F_max per normalised strain²).
pub const PE_STIFFNESS: f64 =
    1.0 / ((PE_FULL_FORCE_RATIO - PE_SLACK_RATIO) * (PE_FULL_FORCE_RATIO - PE_SLACK_RATIO));
/// Maximum shortening velocity in optimal lengths per second (1/s): v_max = 10 l_ce.
pub const V_MAX_PER_L_CE_PER_S: f64 = 10.0;
/// Width of the parabolic active force–length curve (1, normalised length): 0.66.
pub const FL_WIDTH: f64 = 0.66;
/// Floor of the active force–length factor (1).
pub const FL_MIN: f64 = 0.01;
/// Hill constant a_rel (1) of the concentric force–velocity curve.
pub const FV_A_REL: f64 = 0.41;
/// Hill constant b_rel at full activation (1/s in normalised units).
pub const FV_B_REL: f64 = 5.2;
/// Activation below which b_rel is reduced (1), Kistemaker's q_crit.
pub const FV_Q_CRIT: f64 = 0.3;
/// Activation at which the b_rel reduction is anchored (1).
pub const FV_Q_LOW: f64 = 0.005;
/// Strength of the b_rel reduction (1).
pub const FV_B_REL_REDUCTION: f64 = 0.9;
/// Eccentric slope parameter s_as (1).
pub const FV_SLOPE_AS: f64 = 0.001;
/// Eccentric force asymptote relative to the isometric force (1): p3 = −1.5 f_iso.
pub const FV_ECCENTRIC_ASYMPTOTE: f64 = 1.5;

/// Minimum activation and excitation (1).
pub const A_MIN: f64 = 0.001;
/// Activation time constant (s).
pub const TAU_ACT_S: f64 = 0.015;
/// Deactivation time constant (s).
pub const TAU_DEACT_S: f64 = 0.05;
/// Activation-dependent time-constant scale s = 0.5 + 1.5 a: the offset (1).
pub const TAU_SCALE_OFFSET: f64 = 0.5;
/// Activation-dependent time-constant scale s = 0.5 + 1.5 a: the slope (1).
pub const TAU_SCALE_SLOPE: f64 = 1.5;

// ---------------------------------------------------------------- two arms (§1.5)

/// Shoulder of the left arm in the world frame (m) \[paper: shoulders 0.4 m apart].
pub const SHOULDER_LEFT_WORLD_M: [f64; 2] = [-0.2, 0.0];
/// Shoulder of the right arm in the world frame (m) \[paper: shoulders 0.4 m apart].
pub const SHOULDER_RIGHT_WORLD_M: [f64; 2] = [0.2, 0.0];
/// Start posture of both arms in their own frames, [shoulder, elbow] (rad) \[choice].
pub const START_POSTURE_RAD: [f64; JOINTS] = [FRAC_PI_4, FRAC_PI_2];

// ---------------------------------------------------------------- sensory input (§1.6)

/// Default vision delay (steps): 50 ms \[choice, key `vision_delay_steps`].
pub const VISION_DELAY_STEPS: usize = 5;
/// Default proprioceptive delay (steps): 20 ms \[choice, key `proprio_delay_steps`].
pub const PROPRIO_DELAY_STEPS: usize = 2;
/// Default sensory noise std (same units as each value) \[choice, key `sensory_noise_std`].
pub const SENSORY_NOISE_STD: f64 = 0.0;
/// Length of the sensory vector x(t) (values).
pub const SENSORY_SIZE: usize = 34;

// ---------------------------------------------------------------- tasks (§3, §5)

/// Number of reach targets, evenly spaced on a circle around the start (paper).
pub const TARGET_COUNT: usize = 8;
/// Reach target radius of training and the `id` condition (m) \[paper].
pub const REACH_RADIUS_M: f64 = 0.08;
/// Std of the hold endpoint force per component (N) \[paper σ].
pub const HOLD_FORCE_STD_N: f64 = 0.5;
