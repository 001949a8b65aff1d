//! Truncated BPTT (docs/protocol.md §3) against an independent computation.
//!
//! The gradient the training path computes (the closed loop of `closed_loop` with
//! `Gradients::Truncated`, the task loss, one backward) must equal central finite differences of
//! a forward function written here, in which at every chunk boundary the controller's recurrent
//! state (hidden states and the delay buffer) is replaced by its value in the *unperturbed*
//! rollout: stop-gradient semantics, while the plant runs on with the perturbed commands. For
//! `truncate = "all"` the plant state and the sensory buffers are held the same way.
//!
//! f64, a bilateral controller with the channel (δ = 5, so the delay buffer crosses the cut),
//! 20 steps (one boundary, at t = 10), 2 trials, motor noise k = 0.1.

use candle_core::{DType, Device, IndexOp, Tensor, Var};
use closed_loop::{Gradients, LoopSettings, Truncation};
use controllers::{
    apply_motor_noise, build, draw_motor_noise, Controller, Lesion, ModelSpec, RecurrentState,
    SENSORY_INPUTS,
};
use plant::{task, Bimanual, BimanualState, Sensory, SensorySettings, TrialBatch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trainer::loss::{task_loss, LossKind, LossWeights, CHUNK_STEPS};

const STEPS: usize = 20;
const BATCH: usize = 2;
const NOISE_K: f64 = 0.1;
const WEIGHTS: LossWeights = LossWeights {
    energy_lambda: 1e-3,
    rest_hand_weight: 1.0,
};

fn setup() -> (Box<dyn Controller>, TrialBatch) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let controller = build(
        ModelSpec::BilateralCc { delay_steps: 5 },
        SENSORY_INPUTS,
        &mut rng,
        &Device::Cpu,
        DType::F64,
    )
    .unwrap();
    // Larger readout weights and bias than the init, so commands are well above a_min and the
    // plant actually moves within 20 steps.
    let params = controller.parameters();
    let bias = params.get("readout.bias").unwrap();
    bias.set(&bias.as_tensor().affine(0.0, -1.0).unwrap())
        .unwrap();
    for name in ["readout_left.weight", "readout_right.weight"] {
        let w = params.get(name).unwrap();
        w.set(&w.as_tensor().affine(4.0, 0.0).unwrap()).unwrap();
    }
    let trials = task::hold(
        &mut rng,
        BATCH,
        STEPS,
        0.5,
        task::ForceSampling::PerStep,
        &Device::Cpu,
        DType::F64,
    )
    .unwrap();
    (controller, trials)
}

fn noise_rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(99)
}

fn loss_of(trials: &TrialBatch, hands: &[Tensor], commands: &[Tensor]) -> candle_core::Result<f64> {
    let hands = Tensor::stack(hands, 0)?; // (T, 2B, 2)
    let left = hands.narrow(1, 0, BATCH)?;
    let right = hands.narrow(1, BATCH, BATCH)?;
    let mask = &trials.left_active_mask;
    let other = mask.affine(-1.0, 1.0)?;
    let pick = |a: &Tensor, b: &Tensor| a.broadcast_mul(mask)? + b.broadcast_mul(&other)?;
    let loss = task_loss(
        LossKind::Hold,
        WEIGHTS,
        &pick(&left, &right)?,
        &pick(&trials.goal_left_m, &trials.goal_right_m)?,
        &pick(&right, &left)?,
        &pick(&trials.goal_right_m, &trials.goal_left_m)?,
        &Tensor::stack(commands, 0)?,
    )?;
    loss.total.to_scalar::<f64>()
}

/// The states held at the boundary, from the unperturbed rollout.
#[derive(Clone)]
struct Held {
    controller: RecurrentState,
    plant: BimanualState,
    senses: Sensory,
}

/// The forward function of the stop-gradient semantics: at t = 10 the controller state (and with
/// `hold_plant` the plant and sensory state) is replaced by `held`'s; returns the loss and, for
/// the unperturbed run, the states at the boundary.
fn forward(
    controller: &dyn Controller,
    trials: &TrialBatch,
    held: Option<&Held>,
    hold_plant: bool,
) -> (f64, Held) {
    let mut rng = noise_rng();
    let mut state = Bimanual::reset(BATCH, &Device::Cpu, DType::F64).unwrap();
    let mut senses = Sensory::new(&state, SensorySettings::default()).unwrap();
    let mut memory = controller.zero_state(BATCH).unwrap();
    let mut boundary = None;
    let (mut hands, mut commands) = (Vec::new(), Vec::new());
    for t in 0..STEPS {
        if t == CHUNK_STEPS {
            boundary = Some(Held {
                controller: memory.clone(),
                plant: state.clone(),
                senses: senses.clone(),
            });
            if let Some(h) = held {
                memory = h.controller.clone();
                if hold_plant {
                    state = h.plant.clone();
                    senses = h.senses.clone();
                }
            }
        }
        let x = senses
            .observe(
                &trials.goal_left_m,
                &trials.goal_right_m,
                &trials.context,
                &mut rng,
            )
            .unwrap();
        let out = controller.step(&x, &memory, Lesion::None).unwrap();
        let eps = draw_motor_noise(&mut rng, BATCH, &Device::Cpu, DType::F64).unwrap();
        let noisy = apply_motor_noise(&out.command, NOISE_K, &eps).unwrap();
        let (l, r) = trials.load_world_n(t);
        state = Bimanual::step(&state, &noisy, &l, &r).unwrap();
        senses.push(&state).unwrap();
        memory = out.state;
        hands.push(state.hand_world_m().clone());
        commands.push(out.command);
    }
    (
        loss_of(trials, &hands, &commands).unwrap(),
        boundary.expect("20 steps cross the boundary"),
    )
}

/// The training path's gradient of the loss with respect to `probe` entries.
fn training_gradient(
    controller: &dyn Controller,
    trials: &TrialBatch,
    mode: Truncation,
    probes: &[(&str, usize)],
) -> Vec<f64> {
    let settings = LoopSettings {
        noise_k: NOISE_K,
        sensory: SensorySettings::default(),
        lesion: Lesion::None,
        gradients: Gradients::Truncated(mode),
        record_details: false,
    };
    let trajectory = closed_loop::run(controller, trials, &settings, &mut noise_rng()).unwrap();
    let roles = trajectory.roles(trials).unwrap();
    let loss = task_loss(
        LossKind::Hold,
        WEIGHTS,
        &roles.active_m,
        &roles.goal_m,
        &roles.rest_m,
        &roles.rest_goal_m,
        &trajectory.commands,
    )
    .unwrap();
    // The backward training runs (`Trainer::update`), weight gradients accumulated in place.
    let grads = controllers::backward(&loss.total).unwrap();
    probes
        .iter()
        .map(|(name, index)| {
            let var = controller.parameters().get(name).unwrap();
            let g = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap();
            g.i(*index).unwrap().to_scalar::<f64>().unwrap()
        })
        .collect()
}

fn nudge(var: &Var, index: usize, delta: f64) {
    let shape = var.as_tensor().shape().clone();
    let mut values = var
        .as_tensor()
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap();
    values[index] += delta;
    var.set(&Tensor::from_vec(values, shape, &Device::Cpu).unwrap())
        .unwrap();
}

fn finite_difference(
    controller: &dyn Controller,
    trials: &TrialBatch,
    hold_plant: bool,
    probes: &[(&str, usize)],
) -> Vec<f64> {
    let (_, held) = forward(controller, trials, None, false);
    let h = 1e-5;
    probes
        .iter()
        .map(|(name, index)| {
            let var = controller.parameters().get(name).unwrap();
            nudge(var, *index, h);
            let (plus, _) = forward(controller, trials, Some(&held), hold_plant);
            nudge(var, *index, -2.0 * h);
            let (minus, _) = forward(controller, trials, Some(&held), hold_plant);
            nudge(var, *index, h);
            (plus - minus) / (2.0 * h)
        })
        .collect()
}

const PROBES: &[(&str, usize)] = &[
    ("readout.bias", 0),
    ("readout.bias", 9),
    ("readout_left.weight", 5),
    ("readout_right.weight", 700),
    ("gru_left.weight_ih", 40),
    ("gru_right.bias_hh", 70),
    ("channel_right_to_left.weight", 130),
    ("channel_left_to_right.weight", 2000),
];

fn assert_close(autodiff: &[f64], numeric: &[f64], what: &str) {
    for ((a, n), (name, index)) in autodiff.iter().zip(numeric).zip(PROBES) {
        let scale = a.abs().max(n.abs()).max(1e-8);
        assert!(
            (a - n).abs() / scale < 1e-5,
            "{what}: d/d{name}[{index}]: autodiff {a:e}, finite differences {n:e}"
        );
    }
}

#[test]
fn controller_truncation_equals_stop_gradient_finite_differences() {
    let (controller, trials) = setup();
    let autodiff = training_gradient(controller.as_ref(), &trials, Truncation::Controller, PROBES);
    let numeric = finite_difference(controller.as_ref(), &trials, false, PROBES);
    assert_close(&autodiff, &numeric, "truncate = controller");
    // The semantics matter: holding the plant as well gives a different gradient.
    let all = finite_difference(controller.as_ref(), &trials, true, PROBES);
    let differs = numeric
        .iter()
        .zip(&all)
        .any(|(a, b)| (a - b).abs() > 1e-4 * a.abs().max(b.abs()));
    assert!(
        differs,
        "controller and all truncation gave the same gradient: {numeric:?}"
    );
}

#[test]
fn all_truncation_equals_stop_gradient_finite_differences() {
    let (controller, trials) = setup();
    let autodiff = training_gradient(controller.as_ref(), &trials, Truncation::All, PROBES);
    let numeric = finite_difference(controller.as_ref(), &trials, true, PROBES);
    assert_close(&autodiff, &numeric, "truncate = all");
}
