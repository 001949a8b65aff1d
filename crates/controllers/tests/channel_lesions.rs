//! The channel analyses' interventions on the controller (docs/channel.md): channel lesions, link
//! noise, and the messages a step reports.

mod common;

use candle_core::{DType, Tensor};
use common::*;
use controllers::{Controller, Error, Lesion, Messages, ModelSpec, RecurrentState, StepOutput};

const CC5: ModelSpec = ModelSpec::BilateralCc { delay_steps: 5 };
const CC0: ModelSpec = ModelSpec::BilateralCc { delay_steps: 0 };

fn noisy_rollout(ctrl: &dyn Controller, xs: &[Tensor], noise: &[Messages]) -> Vec<StepOutput> {
    let mut state: RecurrentState = ctrl.zero_state(xs[0].dims()[0]).unwrap();
    xs.iter()
        .zip(noise)
        .map(|(x, n)| {
            let out = ctrl.step_on_noisy_link(x, &state, Lesion::None, n).unwrap();
            state = out.state.clone();
            out
        })
        .collect()
}

fn zero_messages(batch: usize) -> Messages {
    let z = Tensor::zeros((batch, 64), DType::F32, &candle_core::Device::Cpu).unwrap();
    Messages {
        to_left: z.clone(),
        to_right: z,
    }
}

/// There is no channel to cut or to make noisy in the models without one: a clear error.
#[test]
fn channel_interventions_are_refused_without_a_channel() {
    let x = &inputs(2, 1, 2, DType::F32)[0];
    for spec in [ModelSpec::Bilateral, ModelSpec::Monolithic] {
        let ctrl = model(spec, 1, DType::F32);
        let s = ctrl.zero_state(2).unwrap();
        for lesion in Lesion::CHANNEL {
            let err = ctrl.step(x, &s, lesion).unwrap_err();
            let shown = err.to_string();
            match spec {
                ModelSpec::Bilateral => {
                    assert!(matches!(err, Error::NoChannel { .. }), "{err}");
                    assert!(shown.contains("no communication channel"), "{shown}");
                    assert!(shown.contains(lesion.as_str()), "{shown}");
                }
                _ => assert!(matches!(err, Error::LesionUnsupported { .. }), "{err}"),
            }
        }
        let err = ctrl
            .step_on_noisy_link(x, &s, Lesion::None, &zero_messages(2))
            .unwrap_err();
        assert!(matches!(err, Error::NoChannel { .. }), "{spec}: {err}");
        println!("{err}");
    }
}

/// With W_{R→L} and W_{L→R} zeroed, every channel lesion gives exactly the intact commands; with
/// trained-like (random) maps each lesion changes them, and cutting one direction leaves the
/// other direction's message intact.
#[test]
fn channel_lesions_zero_exactly_the_messages_they_name() {
    for spec in [CC5, CC0] {
        let ctrl = model(spec, 3, DType::F32);
        randomise_biases(ctrl.as_ref(), 4);
        let xs = inputs(5, 12, 4, DType::F32);
        let intact = rollout(ctrl.as_ref(), &xs, Lesion::None);
        for lesion in Lesion::CHANNEL {
            let cut = rollout(ctrl.as_ref(), &xs, lesion);
            assert!(
                !bits_equal(&intact[11].command, &cut[11].command),
                "{spec} {lesion}: the lesion changed nothing"
            );
            for (t, out) in cut.iter().enumerate() {
                let m = out
                    .messages
                    .as_ref()
                    .expect("the channel model reports messages");
                let zero_l = to_vec(&m.to_left).iter().all(|&v| v == 0.0);
                let zero_r = to_vec(&m.to_right).iter().all(|&v| v == 0.0);
                assert_eq!(zero_l, !lesion.right_to_left_open() || t < ctrl_lag(spec));
                assert_eq!(zero_r, !lesion.left_to_right_open() || t < ctrl_lag(spec));
            }
        }
        for name in [
            "channel_right_to_left.weight",
            "channel_left_to_right.weight",
        ] {
            let w = ctrl.parameters().get(name).unwrap();
            ctrl.parameters()
                .set(name, &w.as_tensor().zeros_like().unwrap())
                .unwrap();
        }
        let silent = rollout(ctrl.as_ref(), &xs, Lesion::None);
        for lesion in Lesion::CHANNEL {
            let cut = rollout(ctrl.as_ref(), &xs, lesion);
            for t in 0..xs.len() {
                assert!(
                    bits_equal(&silent[t].command, &cut[t].command),
                    "{spec} {lesion} t {t}"
                );
            }
        }
    }
}

fn ctrl_lag(spec: ModelSpec) -> usize {
    spec.channel_lag().expect("a channel model")
}

/// Zero link noise is bit-identical to the plain step; non-zero noise enters the messages
/// exactly (message = intact message + noise at the first step, where the intact one is zero) and
/// changes the commands.
#[test]
fn link_noise_is_added_to_the_messages() {
    let ctrl = model(CC5, 7, DType::F32);
    let xs = inputs(8, 10, 3, DType::F32);
    let intact = rollout(ctrl.as_ref(), &xs, Lesion::None);
    let zeros: Vec<Messages> = (0..xs.len()).map(|_| zero_messages(3)).collect();
    let quiet = noisy_rollout(ctrl.as_ref(), &xs, &zeros);
    for t in 0..xs.len() {
        assert!(bits_equal(&intact[t].command, &quiet[t].command), "t {t}");
    }
    let noise: Vec<Messages> = (0..xs.len())
        .map(|t| Messages {
            to_left: inputs(100 + t as u64, 1, 3, DType::F32)[0]
                .narrow(1, 0, 32)
                .unwrap()
                .repeat((1, 2))
                .unwrap(),
            to_right: inputs(200 + t as u64, 1, 3, DType::F32)[0]
                .narrow(1, 0, 32)
                .unwrap()
                .repeat((1, 2))
                .unwrap(),
        })
        .collect();
    let noisy = noisy_rollout(ctrl.as_ref(), &xs, &noise);
    let first = noisy[0].messages.as_ref().unwrap();
    assert!(bits_equal(&first.to_left, &noise[0].to_left));
    assert!(bits_equal(&first.to_right, &noise[0].to_right));
    assert!(!bits_equal(&intact[9].command, &noisy[9].command));
    // Noise of the wrong width is a shape error, not a broadcast.
    let s = ctrl.zero_state(3).unwrap();
    let narrow = Messages {
        to_left: noise[0].to_left.narrow(1, 0, 8).unwrap(),
        to_right: noise[0].to_right.clone(),
    };
    let err = ctrl
        .step_on_noisy_link(&xs[0], &s, Lesion::None, &narrow)
        .unwrap_err();
    assert!(matches!(err, Error::Shape { .. }), "{err}");
}
