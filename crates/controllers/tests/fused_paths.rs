//! The speed-ups may not change a result, controller side: the fused kernels
//! ([`Implementation::Fused`], what training runs) and the readable composed ops
//! ([`Implementation::Reference`]) agree over a 30-step rollout with
//! 10-step truncation, in the commands u(t) and in the gradients of a loss with respect to every
//! parameter and every input x(t) (in training x depends on the plant, so its gradient matters),
//! for every model; and on the parameters after 3 Adam updates. The fused side is differentiated
//! with [`controllers::backward`] (the backward training runs; the fused GRU step's weight
//! gradients exist only through it), the reference side with candle's own backward.
//!
//! Tolerances: 1e-10 in f64 and 1e-5 in f32. Rollout values and
//! gradients are compared entry-wise (max |fused − reference| over a tensor divided by
//! max |reference| of that tensor). Parameters after the Adam updates are compared norm-wise
//! (‖fused − reference‖₂ / ‖reference‖₂ per tensor): Adam divides each gradient entry by its own
//! running magnitude, so an entry whose gradient is at f32 rounding level (gradients agree to
//! ~1e-6 of their largest entry) can move by a visible fraction of lr in one path and not the
//! other. Measured: the largest single-entry difference reaches 1.4e-5 of the tensor's largest
//! entry in f32 (`gru_left.weight_ih`, bilateral), while the norm-wise difference stays far
//! below 1e-5; in f64 both are ~1e-13.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use common::*;
use controllers::{
    Bilateral, Controller, Implementation, Init, Lesion, ModelSpec, Monolithic, COMMANDS,
    SENSORY_INPUTS,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const STEPS: usize = 30;
const TRUNCATE_EVERY: usize = 10;
const BATCH: usize = 8;
const SPECS: [ModelSpec; 4] = [
    ModelSpec::Monolithic,
    ModelSpec::Bilateral,
    ModelSpec::BilateralCc { delay_steps: 0 },
    ModelSpec::BilateralCc { delay_steps: 5 },
];

/// A model initialised from `seed` running `kernels`.
fn model_with(
    spec: ModelSpec,
    seed: u64,
    dtype: DType,
    kernels: Implementation,
) -> Box<dyn Controller> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dev = &Device::Cpu;
    match spec {
        ModelSpec::Monolithic => Box::new(
            Monolithic::new(SENSORY_INPUTS, Init::MotorNet, &mut rng, dev, dtype)
                .unwrap()
                .with_implementation(kernels),
        ),
        ModelSpec::Bilateral => Box::new(
            Bilateral::new(None, SENSORY_INPUTS, Init::MotorNet, &mut rng, dev, dtype)
                .unwrap()
                .with_implementation(kernels),
        ),
        ModelSpec::BilateralCc { delay_steps } => Box::new(
            Bilateral::new(
                Some(delay_steps),
                SENSORY_INPUTS,
                Init::MotorNet,
                &mut rng,
                dev,
                dtype,
            )
            .unwrap()
            .with_implementation(kernels),
        ),
    }
}

/// The fused model and a reference twin sharing the same parameter `Var`s (non-zero biases).
fn twins(spec: ModelSpec, dtype: DType) -> (Box<dyn Controller>, Box<dyn Controller>) {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let dev = &Device::Cpu;
    let (fused, reference): (Box<dyn Controller>, Box<dyn Controller>) = match spec {
        ModelSpec::Monolithic => {
            let m = Monolithic::new(SENSORY_INPUTS, Init::MotorNet, &mut rng, dev, dtype).unwrap();
            (
                Box::new(m.clone()),
                Box::new(m.with_implementation(Implementation::Reference)),
            )
        }
        ModelSpec::Bilateral | ModelSpec::BilateralCc { .. } => {
            let delay = spec.channel_lag().map(|_| match spec {
                ModelSpec::BilateralCc { delay_steps } => delay_steps,
                _ => unreachable!(),
            });
            let m = Bilateral::new(delay, SENSORY_INPUTS, Init::MotorNet, &mut rng, dev, dtype)
                .unwrap();
            (
                Box::new(m.clone()),
                Box::new(m.with_implementation(Implementation::Reference)),
            )
        }
    };
    randomise_biases(fused.as_ref(), 5);
    (fused, reference)
}

/// Runs `xs` through `ctrl` with the state detached every 10 steps; returns u(t) for every step
/// and the loss Σ_t Σ c_t ⊙ u(t)² (so its gradient depends on u, not only on c).
fn rollout(ctrl: &dyn Controller, xs: &[Tensor], cs: &[Tensor]) -> (Vec<Tensor>, Tensor) {
    let mut state = ctrl.zero_state(BATCH).unwrap();
    let mut us = Vec::new();
    let mut terms = Vec::new();
    for (t, (x, c)) in xs.iter().zip(cs).enumerate() {
        if t > 0 && t % TRUNCATE_EVERY == 0 {
            state = state.detach();
        }
        let out = ctrl.step(x, &state, Lesion::None).unwrap();
        terms.push((out.command.sqr().unwrap() * c).unwrap().sum_all().unwrap());
        us.push(out.command);
        state = out.state;
    }
    let loss = Tensor::stack(&terms, 0).unwrap().sum_all().unwrap();
    (us, loss)
}

/// max |a − b| / max |b| over the tensor.
fn rel(a: &Tensor, b: &Tensor) -> f64 {
    let (a, b) = (to_vec(a), to_vec(b));
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    max_abs_diff(&a, &b) / scale.max(1e-300)
}

/// ‖a − b‖₂ / ‖b‖₂ over the tensor.
fn rel_norm(a: &Tensor, b: &Tensor) -> f64 {
    let (a, b) = (to_vec(a), to_vec(b));
    let diff: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum();
    let norm: f64 = b.iter().map(|y| y * y).sum();
    (diff / norm.max(1e-300)).sqrt()
}

fn tolerance(dtype: DType) -> f64 {
    match dtype {
        DType::F64 => 1e-10,
        _ => 1e-5,
    }
}

#[test]
fn fused_and_reference_agree_over_a_truncated_30_step_rollout() {
    for dtype in [DType::F64, DType::F32] {
        let tol = tolerance(dtype);
        for spec in SPECS {
            let (fused, reference) = twins(spec, dtype);
            let xs: Vec<Var> = inputs(3, STEPS, BATCH, dtype)
                .iter()
                .map(|x| Var::from_tensor(x).unwrap())
                .collect();
            let xs_t: Vec<Tensor> = xs.iter().map(|v| v.as_tensor().clone()).collect();
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let cs: Vec<Tensor> = (0..STEPS)
                .map(|_| uniform_tensor(&mut rng, BATCH, COMMANDS, -1.0, 1.0, dtype))
                .collect();
            let (uf, lf) = rollout(fused.as_ref(), &xs_t, &cs);
            let (ur, lr) = rollout(reference.as_ref(), &xs_t, &cs);
            let worst_u = uf
                .iter()
                .zip(&ur)
                .map(|(a, b)| rel(a, b))
                .fold(0.0, f64::max);
            assert!(
                worst_u < tol,
                "{spec} {dtype:?}: commands differ by {worst_u:e}"
            );
            // The fused models are differentiated with the backward training runs (weight
            // gradients accumulated in place); the reference with candle's own.
            let (gf, gr) = (controllers::backward(&lf).unwrap(), lr.backward().unwrap());
            let mut worst_p = 0.0f64;
            for (name, var) in fused.parameters().iter() {
                let e = rel(gf.get(var).unwrap(), gr.get(var).unwrap());
                assert!(
                    e < tol,
                    "{spec} {dtype:?}: gradient of {name} differs by {e:e}"
                );
                worst_p = worst_p.max(e);
            }
            let mut worst_x = 0.0f64;
            for (t, x) in xs.iter().enumerate() {
                let e = rel(gf.get(x).unwrap(), gr.get(x).unwrap());
                assert!(
                    e < tol,
                    "{spec} {dtype:?}: gradient of x({t}) differs by {e:e}"
                );
                worst_x = worst_x.max(e);
            }
            println!(
                "{spec} {dtype:?}: worst relative difference u {worst_u:.1e}, parameter \
                 gradients {worst_p:.1e}, input gradients {worst_x:.1e}"
            );
        }
    }
}

#[test]
fn fused_and_reference_agree_on_parameters_after_three_adam_updates() {
    for dtype in [DType::F64, DType::F32] {
        let tol = tolerance(dtype);
        for spec in SPECS {
            let fused = model_with(spec, 23, dtype, Implementation::Fused);
            let reference = model_with(spec, 23, dtype, Implementation::Reference);
            let adam = || ParamsAdamW {
                lr: 1e-3,
                weight_decay: 0.0,
                ..Default::default()
            };
            let mut opt_f = AdamW::new(fused.vars(), adam()).unwrap();
            let mut opt_r = AdamW::new(reference.vars(), adam()).unwrap();
            for update in 0..3u64 {
                let xs = inputs(100 + update, STEPS, BATCH, dtype);
                let mut rng = ChaCha8Rng::seed_from_u64(200 + update);
                let cs: Vec<Tensor> = (0..STEPS)
                    .map(|_| uniform_tensor(&mut rng, BATCH, COMMANDS, -1.0, 1.0, dtype))
                    .collect();
                let (_, lf) = rollout(fused.as_ref(), &xs, &cs);
                let (_, lr) = rollout(reference.as_ref(), &xs, &cs);
                opt_f.step(&controllers::backward(&lf).unwrap()).unwrap();
                opt_r.backward_step(&lr).unwrap();
            }
            let (mut worst, mut worst_max) = (0.0f64, 0.0f64);
            for ((name, a), (_, b)) in fused.parameters().iter().zip(reference.parameters().iter())
            {
                let e = rel_norm(a.as_tensor(), b.as_tensor());
                assert!(
                    e < tol,
                    "{spec} {dtype:?}: {name} differs by {e:e} after 3 updates"
                );
                worst = worst.max(e);
                worst_max = worst_max.max(rel(a.as_tensor(), b.as_tensor()));
            }
            // The updates did move the parameters (the comparison is not of two initial states).
            let init = model_with(spec, 23, dtype, Implementation::Fused);
            let moved = fused
                .parameters()
                .iter()
                .zip(init.parameters().iter())
                .map(|((_, a), (_, b))| {
                    max_abs_diff(&to_vec(a.as_tensor()), &to_vec(b.as_tensor()))
                })
                .fold(0.0, f64::max);
            assert!(moved > 1e-4, "{spec}: parameters did not move ({moved:e})");
            println!(
                "{spec} {dtype:?}: parameters after 3 Adam updates agree to {worst:.1e} \
                 (norm-wise; largest single entry {worst_max:.1e} of the tensor's max)"
            );
        }
    }
}
