//! A stacked rollout ([`closed_loop::run_stacked`]: a reach and a hold batch as one batch of all
//! their rows, each with its own noise tape) against the two batches run apart with a live
//! generator, as training ran them before: the same generator draws in the same order, the same
//! trajectories (bit for bit in f64 and f32, with and without sensory noise), the same gradients
//! up to summation order, and clear errors for batches that cannot be stacked.

use candle_core::{DType, Device, Tensor};
use closed_loop::{Gradients, LoopSettings, NoiseTape, RolloutError, Trajectory, Truncation};
use controllers::{build, Controller, Implementation, Lesion, ModelSpec, SENSORY_INPUTS};
use plant::{task, ForceSampling, SensorySettings, TrialBatch};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 6;
const STEPS: usize = 23;

fn controller(spec: ModelSpec, dtype: DType) -> Box<dyn Controller> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    build(spec, SENSORY_INPUTS, &mut rng, &Device::Cpu, dtype).unwrap()
}

fn reach(rng: &mut ChaCha8Rng, dtype: DType, steps: usize) -> TrialBatch {
    task::reach_training(rng, BATCH, steps, 0.1, &Device::Cpu, dtype).unwrap()
}

fn hold(rng: &mut ChaCha8Rng, dtype: DType, steps: usize) -> TrialBatch {
    task::hold(
        rng,
        BATCH,
        steps,
        2.0,
        ForceSampling::PerStep,
        &Device::Cpu,
        dtype,
    )
    .unwrap()
}

fn settings(sensory_noise_std: f64, gradients: Gradients, details: bool) -> LoopSettings {
    LoopSettings {
        noise_k: 0.1,
        sensory: SensorySettings {
            noise_std: sensory_noise_std,
            ..SensorySettings::default()
        },
        lesion: Lesion::None,
        gradients,
        record_details: details,
    }
}

fn values(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1()
        .unwrap()
}

/// Every recorded tensor of a trajectory, flattened, in a fixed order.
fn fields(t: &Trajectory) -> Vec<Vec<f64>> {
    let mut out = vec![
        values(&t.hand_left_m),
        values(&t.hand_right_m),
        values(&t.commands),
        values(&t.start_m.0),
        values(&t.start_m.1),
    ];
    if let Some(d) = &t.details {
        out.push(values(&d.hand_velocities_m_s.0));
        out.push(values(&d.hand_velocities_m_s.1));
        out.push(values(&d.joint_angles_rad));
        for (l, r) in d.taps.iter().chain(d.messages.iter()) {
            out.push(values(l));
            out.push(values(r));
        }
    }
    out
}

/// The reach and hold batches run apart (live generator) and stacked (tapes), from one seed.
fn both_ways(
    controller: &dyn Controller,
    settings: &LoopSettings,
    dtype: DType,
) -> ([Trajectory; 2], [Trajectory; 2]) {
    let mut live = ChaCha8Rng::seed_from_u64(3);
    let reach_live = reach(&mut live, dtype, STEPS);
    let a = closed_loop::run(controller, &reach_live, settings, &mut live).unwrap();
    let hold_live = hold(&mut live, dtype, STEPS);
    let b = closed_loop::run(controller, &hold_live, settings, &mut live).unwrap();

    let mut taped = ChaCha8Rng::seed_from_u64(3);
    let reach_taped = reach(&mut taped, dtype, STEPS);
    let reach_tape = NoiseTape::draw(&mut taped, BATCH, STEPS, &settings.sensory);
    let hold_taped = hold(&mut taped, dtype, STEPS);
    let hold_tape = NoiseTape::draw(&mut taped, BATCH, STEPS, &settings.sensory);
    assert_eq!(live, taped, "the tapes draw what the live rollouts draw");
    let [c, d]: [Trajectory; 2] = closed_loop::run_stacked(
        controller,
        &[(&reach_taped, &reach_tape), (&hold_taped, &hold_tape)],
        settings,
        Implementation::Fused,
    )
    .unwrap()
    .try_into()
    .unwrap();
    ([a, b], [c, d])
}

#[test]
fn stacked_batches_have_the_trajectories_of_separate_rollouts() {
    for dtype in [DType::F64, DType::F32] {
        for spec in [
            ModelSpec::Monolithic,
            ModelSpec::BilateralCc { delay_steps: 5 },
        ] {
            let controller = controller(spec, dtype);
            for (std, gradients, details) in [
                (0.0, Gradients::Truncated(Truncation::Controller), false),
                (0.01, Gradients::Truncated(Truncation::All), false),
                (0.01, Gradients::None, true),
            ] {
                let s = settings(std, gradients, details);
                let (apart, stacked) = both_ways(controller.as_ref(), &s, dtype);
                for (x, y) in apart.iter().zip(&stacked) {
                    assert_eq!(y.batch, BATCH);
                    assert_eq!(y.details.is_some(), details);
                    assert_eq!(
                        fields(x),
                        fields(y),
                        "{spec:?} {dtype:?} sensory std {std} {gradients:?}"
                    );
                }
            }
        }
    }
}

/// The gradient of one objective over the stacked rollout equals the sum of the two batches'
/// gradients taken apart (f64: equal up to summation order).
#[test]
fn stacked_gradients_equal_the_sum_of_separate_gradients() {
    let dtype = DType::F64;
    let controller = controller(ModelSpec::BilateralCc { delay_steps: 5 }, dtype);
    let s = settings(0.01, Gradients::Truncated(Truncation::Controller), false);
    let (apart, stacked) = both_ways(controller.as_ref(), &s, dtype);
    let objective = |t: &Trajectory| -> Tensor {
        let hands = (t.hand_left_m.sqr().unwrap().sum_all().unwrap()
            + t.hand_right_m.sqr().unwrap().sum_all().unwrap())
        .unwrap();
        (hands + t.commands.sum_all().unwrap()).unwrap()
    };
    let gradients = |loss: &Tensor| -> Vec<Vec<f64>> {
        let store = controllers::backward(loss).unwrap();
        controller
            .vars()
            .iter()
            .map(|v| {
                values(
                    store
                        .get(v.as_tensor())
                        .expect("every parameter takes part"),
                )
            })
            .collect()
    };
    let separate: Vec<Vec<f64>> = gradients(&objective(&apart[0]))
        .into_iter()
        .zip(gradients(&objective(&apart[1])))
        .map(|(a, b)| a.iter().zip(&b).map(|(x, y)| x + y).collect())
        .collect();
    let joint = gradients(&(objective(&stacked[0]) + objective(&stacked[1])).unwrap());
    for (a, b) in separate.iter().zip(&joint) {
        let scale = a.iter().fold(1e-300f64, |m, x| m.max(x.abs()));
        let worst = a
            .iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(worst <= 1e-12 * scale, "worst {worst:e} of {scale:e}");
    }
}

#[test]
fn batches_that_cannot_be_stacked_are_refused() {
    let dtype = DType::F32;
    let controller = controller(ModelSpec::Bilateral, dtype);
    let s = settings(0.0, Gradients::None, false);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let short = reach(&mut rng, dtype, STEPS);
    let long = hold(&mut rng, dtype, STEPS + 1);
    let tape_short = NoiseTape::draw(&mut rng, BATCH, STEPS, &s.sensory);
    let tape_long = NoiseTape::draw(&mut rng, BATCH, STEPS + 1, &s.sensory);
    let refused = |batches: &[(&TrialBatch, &NoiseTape)], says: &str| match closed_loop::run_stacked(
        controller.as_ref(),
        batches,
        &s,
        Implementation::Fused,
    ) {
        Err(RolloutError::Stack(message)) => {
            assert!(message.contains(says), "{message:?} lacks {says:?}")
        }
        other => panic!("expected a stack error, got {:?}", other.map(|t| t.len())),
    };
    refused(&[], "no trial batches");
    refused(
        &[(&short, &tape_short), (&long, &tape_long)],
        "23 and 24 steps",
    );
    refused(&[(&short, &tape_long)], "24 steps, its trials are 6 of 23");
    // A tape drawn without sensory noise is refused by settings that have it.
    let noisy = settings(0.01, Gradients::None, false);
    assert!(closed_loop::run_stacked(
        controller.as_ref(),
        &[(&short, &tape_short)],
        &noisy,
        Implementation::Fused
    )
    .is_err());
}
