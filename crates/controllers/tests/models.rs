//! What the controller models must be: parameter names, shapes and counts; init (orthogonality,
//! Xavier bounds, determinism); agreement with an independent f64 reference; exact channel
//! delay; δ = 0 with a zero channel equals the no-channel model; lesions; taps; safetensors
//! round trip; truncated-BPTT detach; typed errors.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use common::*;
use controllers::{DelayLine, Error, Lesion, ModelSpec, RecurrentState, StepOutput, COMMANDS};

const CC5: ModelSpec = ModelSpec::BilateralCc { delay_steps: 5 };
const CC0: ModelSpec = ModelSpec::BilateralCc { delay_steps: 0 };
const ALL_SPECS: [ModelSpec; 3] = [ModelSpec::Monolithic, ModelSpec::Bilateral, CC5];

fn hidden(state: &RecurrentState) -> (Tensor, Tensor) {
    match state {
        RecurrentState::Bilateral { left, right } => {
            (left.newest().clone(), right.newest().clone())
        }
        RecurrentState::Monolithic { hidden } => (hidden.clone(), hidden.clone()),
    }
}

#[test]
fn parameter_names_shapes_and_counts_match_the_protocol() {
    let gru = |p: &str, input: usize, h: usize| {
        vec![
            (format!("{p}.weight_ih"), vec![3 * h, input]),
            (format!("{p}.weight_hh"), vec![3 * h, h]),
            (format!("{p}.bias_ih"), vec![3 * h]),
            (format!("{p}.bias_hh"), vec![3 * h]),
        ]
    };
    let bilateral = |input: usize| {
        let mut v = gru("gru_left", input, 64);
        v.extend(gru("gru_right", input, 64));
        v.push(("readout_left.weight".into(), vec![12, 64]));
        v.push(("readout_right.weight".into(), vec![12, 64]));
        v.push(("readout.bias".into(), vec![12]));
        v
    };
    let mut mono = gru("gru", 34, 128);
    mono.push(("readout.weight".into(), vec![12, 128]));
    mono.push(("readout.bias".into(), vec![12]));
    let mut cc = bilateral(98);
    cc.push(("channel_right_to_left.weight".into(), vec![64, 64]));
    cc.push(("channel_left_to_right.weight".into(), vec![64, 64]));
    let expected = [
        (ModelSpec::Monolithic, mono, 64_524usize),
        (ModelSpec::Bilateral, bilateral(34), 39_948),
        (CC5, cc, 72_716),
    ];
    for (spec, layout, count) in expected {
        let ctrl = model(spec, 0, DType::F32);
        let got: Vec<(String, Vec<usize>)> = ctrl
            .parameters()
            .iter()
            .map(|(n, v)| (n.to_string(), v.dims().to_vec()))
            .collect();
        assert_eq!(got, layout, "{spec}");
        assert_eq!(ctrl.parameter_count(), count, "{spec}");
        assert_eq!(spec.parameter_count(34), count);
        assert_eq!(ctrl.vars().len(), layout.len());
        let from_vars: usize = ctrl.vars().iter().map(|v| v.elem_count()).sum();
        assert_eq!(from_vars, count);
    }
    println!("parameters = 64524 / 39948 / 72716 (monolithic / bilateral / bilateral_cc)");

    // Narrower channels (`channel_width` W): each GRU reads 34 + W values, each map is (W, 64).
    // By hand, 2 · (3·64·(34 + W + 64) + 2·3·64) + 2·12·64 + 12 + 2·W·64:
    //   W = 1:  2 · (19,008 + 384) + 1,536 + 12 + 128   = 40,460
    //   W = 4:  2 · (19,584 + 384) + 1,536 + 12 + 512   = 41,996
    //   W = 16: 2 · (21,888 + 384) + 1,536 + 12 + 2,048 = 48,140
    // (W = 64 is the default model's 72,716 above).
    for (width, count) in [(1, 40_460), (4, 41_996), (16, 48_140)] {
        let mut narrow = bilateral(34 + width);
        narrow.push(("channel_right_to_left.weight".into(), vec![width, 64]));
        narrow.push(("channel_left_to_right.weight".into(), vec![width, 64]));
        let ctrl = cc5_of_width(width, 0).unwrap();
        let got: Vec<(String, Vec<usize>)> = ctrl
            .parameters()
            .iter()
            .map(|(n, v)| (n.to_string(), v.dims().to_vec()))
            .collect();
        assert_eq!(got, narrow, "W = {width}");
        assert_eq!(ctrl.parameter_count(), count, "W = {width}");
        assert_eq!(CC5.parameter_count_with_channel_width(34, width), count);
        // A step of the narrow model works and reports W-wide messages.
        let x = &inputs(1, 1, 2, DType::F32)[0];
        let out = ctrl
            .step(x, &ctrl.zero_state(2).unwrap(), Lesion::None)
            .unwrap();
        assert_eq!(out.messages.unwrap().to_left.dims(), &[2, width]);
        // Silenced messages are W wide too (a lesioned or cut direction sends W zeros).
        for lesion in [Lesion::Left, Lesion::Right, Lesion::ChannelCut] {
            let out = ctrl.step(x, &ctrl.zero_state(2).unwrap(), lesion).unwrap();
            let m = out.messages.unwrap();
            assert_eq!(
                (m.to_left.dims(), m.to_right.dims()),
                (&[2, width][..], &[2, width][..])
            );
        }
    }
    // The default width is exactly the default model, draw for draw.
    let wide = cc5_of_width(64, 9).unwrap();
    let plain = model(CC5, 9, DType::F32);
    for ((n, a), (_, b)) in wide.parameters().iter().zip(plain.parameters().iter()) {
        assert!(bits_equal(a.as_tensor(), b.as_tensor()), "{n}");
    }
    assert!(cc5_of_width(0, 0).is_err());
}

#[test]
fn init_follows_the_protocol() {
    for spec in [ModelSpec::Monolithic, ModelSpec::Bilateral, CC5] {
        let ctrl = model(spec, 3, DType::F32);
        let mut worst_orth = 0.0f64;
        for (name, var) in ctrl.parameters().iter() {
            let v = to_vec(var.as_tensor());
            let dims = var.dims();
            if name.ends_with("weight_hh") {
                // Stacked (3H, H): WᵀW = I_H to 1e-5 on the f32 tensor.
                let (rows, cols) = (dims[0], dims[1]);
                for i in 0..cols {
                    for j in 0..cols {
                        let dot: f64 = (0..rows).map(|k| v[k * cols + i] * v[k * cols + j]).sum();
                        let target = if i == j { 1.0 } else { 0.0 };
                        worst_orth = worst_orth.max((dot - target).abs());
                    }
                }
            } else if name.ends_with("bias_ih") || name.ends_with("bias_hh") {
                assert!(v.iter().all(|&x| x == 0.0), "{name} not zero");
            } else if name == "readout.bias" {
                assert!(v.iter().all(|&x| x == -5.0), "{name} not -5");
            } else {
                // Xavier-uniform on the whole matrix: |w| ≤ √(6 / (rows + cols)), and the
                // empirical variance near a²/3.
                let a = (6.0 / (dims[0] + dims[1]) as f64).sqrt();
                assert!(
                    v.iter().all(|x| x.abs() <= a * (1.0 + 1e-6)),
                    "{name} exceeds {a}"
                );
                let var_emp = v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64;
                let rel = var_emp / (a * a / 3.0) - 1.0;
                assert!(rel.abs() < 0.15, "{name}: variance off by {rel}");
            }
        }
        assert!(worst_orth < 1e-5, "{spec}: |WᵀW − I| = {worst_orth}");
        println!("{spec}: max |W_hhᵀ W_hh − I| = {worst_orth:.2e}");
    }
}

#[test]
fn init_is_deterministic_per_seed_and_differs_across_seeds() {
    for spec in ALL_SPECS {
        let a = model(spec, 17, DType::F32);
        let b = model(spec, 17, DType::F32);
        let c = model(spec, 18, DType::F32);
        for ((name, va), ((_, vb), (_, vc))) in a
            .parameters()
            .iter()
            .zip(b.parameters().iter().zip(c.parameters().iter()))
        {
            assert!(bits_equal(va.as_tensor(), vb.as_tensor()), "{spec} {name}");
            let random = name.contains("weight");
            assert_eq!(
                !bits_equal(va.as_tensor(), vc.as_tensor()),
                random,
                "{spec} {name}: seed dependence"
            );
        }
    }
}

/// Every model against the plain-f64 reference, 8 steps, B = 3, non-zero GRU biases, every
/// lesion the model supports (f64: agreement to 1e-12; f32: to 1e-5).
#[test]
fn models_match_the_independent_reference() {
    let specs = [
        ModelSpec::Monolithic,
        ModelSpec::Bilateral,
        CC0,
        ModelSpec::BilateralCc { delay_steps: 2 },
    ];
    for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 1e-5)] {
        for spec in specs {
            let ctrl = model(spec, 5, dtype);
            randomise_biases(ctrl.as_ref(), 6);
            let xs = inputs(7, 8, 3, dtype);
            let lesions: &[Lesion] = match spec {
                ModelSpec::BilateralCc { .. } => &Lesion::ALL,
                ModelSpec::Bilateral => &Lesion::HEMISPHERE,
                ModelSpec::Monolithic => &[Lesion::None],
            };
            for &lesion in lesions {
                let got = rollout(ctrl.as_ref(), &xs, lesion);
                let want = reference_rollout(ctrl.as_ref(), &xs, lesion);
                let mut worst = 0.0f64;
                for (g, w) in got.iter().zip(&want) {
                    assert_eq!(g.command.dims(), &[3, COMMANDS]);
                    worst = worst.max(max_abs_diff(&to_vec(&g.command), &w.u));
                    if spec.is_bilateral() {
                        let (hl, hr) = hidden(&g.state);
                        worst = worst.max(max_abs_diff(&to_vec(&hl), &w.h_left));
                        worst = worst.max(max_abs_diff(&to_vec(&hr), &w.h_right));
                        let taps = g.taps.as_ref().unwrap();
                        worst = worst.max(max_abs_diff(&to_vec(&taps.left), &w.v_left));
                        worst = worst.max(max_abs_diff(&to_vec(&taps.right), &w.v_right));
                    } else {
                        assert!(g.taps.is_none());
                    }
                }
                assert!(worst < tol, "{spec} {lesion} {dtype:?}: max diff {worst}");
                println!("{spec} {lesion} {dtype:?}: max |candle − reference| = {worst:.2e}");
            }
        }
    }
}

/// Perturbs h_R after step `t0` and returns, for each later step, whether h_L differs from the
/// unperturbed run (bitwise).
fn h_left_changed_after_perturbing_h_right(spec: ModelSpec, t0: usize, steps: usize) -> Vec<bool> {
    let ctrl = model(spec, 9, DType::F32);
    let xs = inputs(10, steps, 4, DType::F32);
    let base = rollout(ctrl.as_ref(), &xs, Lesion::None);
    let RecurrentState::Bilateral { left, right } = &base[t0].state else {
        panic!("bilateral state expected");
    };
    let bumped = (right.newest() + 0.25).unwrap();
    let mut state = RecurrentState::Bilateral {
        left: left.clone(),
        right: right.with_state(0, bumped).unwrap(),
    };
    let mut changed = Vec::new();
    for t in t0 + 1..steps {
        let out = ctrl.step(&xs[t], &state, Lesion::None).unwrap();
        let (hl, _) = hidden(&out.state);
        let (hl_base, _) = hidden(&base[t].state);
        changed.push(!bits_equal(&hl, &hl_base));
        state = out.state;
    }
    changed
}

#[test]
fn channel_delay_is_exact_on_the_recurrent_state() {
    let t0 = 3;
    // δ = 5: h_R(t0) first reaches h_L at step t0 + 5.
    let changed = h_left_changed_after_perturbing_h_right(CC5, t0, 15);
    let first = changed.iter().position(|&c| c).map(|i| t0 + 1 + i);
    assert_eq!(first, Some(t0 + 5), "δ = 5: {changed:?}");
    assert!(changed[4..].iter().all(|&c| c));
    // δ = 0: lag 1, h_L changes at t0 + 1.
    let changed = h_left_changed_after_perturbing_h_right(CC0, t0, 10);
    assert_eq!(
        changed.iter().position(|&c| c).map(|i| t0 + 1 + i),
        Some(t0 + 1)
    );
    // δ = 10 and 20: exact as well.
    for d in [10usize, 20] {
        let spec = ModelSpec::BilateralCc { delay_steps: d };
        let changed = h_left_changed_after_perturbing_h_right(spec, t0, t0 + d + 3);
        let first = changed.iter().position(|&c| c).map(|i| t0 + 1 + i);
        assert_eq!(first, Some(t0 + d), "δ = {d}");
    }
    // Without the channel h_L never hears of it.
    let changed = h_left_changed_after_perturbing_h_right(ModelSpec::Bilateral, t0, 15);
    assert!(changed.iter().all(|&c| !c));
}

/// δ = 0 with W_{R→L} = W_{L→R} = 0 and the no-channel model's weights in the first 34 input
/// columns (the 64 message columns keep random values: they only ever meet zero messages)
/// reproduces the no-channel model step for step.
#[test]
fn zero_channel_at_delay_zero_equals_the_no_channel_model() {
    for (dtype, tol) in [(DType::F64, 1e-13), (DType::F32, 1e-6)] {
        let plain = model(ModelSpec::Bilateral, 21, dtype);
        let cc = model(CC0, 22, dtype);
        randomise_biases(plain.as_ref(), 23);
        for (name, var) in plain.parameters().iter() {
            if name.ends_with("weight_ih") {
                let target = cc.parameters().get(name).unwrap().as_tensor();
                let msg_cols = target.narrow(1, 34, 64).unwrap();
                let merged = Tensor::cat(&[var.as_tensor(), &msg_cols], 1).unwrap();
                cc.parameters().set(name, &merged).unwrap();
            } else {
                cc.parameters().set(name, var.as_tensor()).unwrap();
            }
        }
        for name in [
            "channel_right_to_left.weight",
            "channel_left_to_right.weight",
        ] {
            let w = cc
                .parameters()
                .get(name)
                .unwrap()
                .as_tensor()
                .zeros_like()
                .unwrap();
            cc.parameters().set(name, &w).unwrap();
        }
        let xs = inputs(24, 30, 5, dtype);
        let a = rollout(plain.as_ref(), &xs, Lesion::None);
        let b = rollout(cc.as_ref(), &xs, Lesion::None);
        let mut worst = 0.0f64;
        for (sa, sb) in a.iter().zip(&b) {
            worst = worst.max(max_abs_diff(&to_vec(&sa.command), &to_vec(&sb.command)));
            let ((la, ra), (lb, rb)) = (hidden(&sa.state), hidden(&sb.state));
            worst = worst.max(max_abs_diff(&to_vec(&la), &to_vec(&lb)));
            worst = worst.max(max_abs_diff(&to_vec(&ra), &to_vec(&rb)));
        }
        assert!(worst < tol, "{dtype:?}: {worst}");
        println!(
            "δ = 0, zero channel vs no channel, {dtype:?}: max diff over 30 steps = {worst:.2e}"
        );
    }
}

/// Under `Lesion::Left`, replacing the left hemisphere's whole state (its hidden state and every
/// delayed copy in the buffer) by other values changes neither u nor h_R at any later step: it
/// contributes nothing to u and sends nothing to R. Under `Lesion::None` the same perturbation
/// does change u. Mirrored for `Lesion::Right`.
#[test]
fn a_lesioned_hemisphere_neither_acts_nor_speaks() {
    for spec in [ModelSpec::Bilateral, CC0, CC5] {
        let ctrl = model(spec, 31, DType::F64);
        randomise_biases(ctrl.as_ref(), 32);
        let xs = inputs(33, 14, 4, DType::F64);
        for lesion in [Lesion::Left, Lesion::Right] {
            let t0 = 2;
            let run = |lesion: Lesion, perturb: bool| -> Vec<StepOutput> {
                let mut state = ctrl.zero_state(4).unwrap();
                let mut outs = Vec::new();
                for (t, x) in xs.iter().enumerate() {
                    let out = ctrl.step(x, &state, lesion).unwrap();
                    state = out.state.clone();
                    if perturb && t == t0 {
                        let RecurrentState::Bilateral { left, right } = &state else {
                            panic!()
                        };
                        let scramble = |line: &DelayLine| -> DelayLine {
                            let mut l = line.clone();
                            for age in 0..line.lag() {
                                let h = (line.newest().ones_like().unwrap()
                                    * (0.9 - 0.1 * age as f64))
                                    .unwrap();
                                l = l.with_state(age, h).unwrap();
                            }
                            l
                        };
                        state = match lesion {
                            Lesion::Left => RecurrentState::Bilateral {
                                left: scramble(left),
                                right: right.clone(),
                            },
                            _ => RecurrentState::Bilateral {
                                left: left.clone(),
                                right: scramble(right),
                            },
                        };
                    }
                    outs.push(out);
                }
                outs
            };
            let base = run(lesion, false);
            let pert = run(lesion, true);
            for t in t0 + 1..xs.len() {
                assert!(
                    bits_equal(&base[t].command, &pert[t].command),
                    "{spec} {lesion} u at {t}"
                );
                let ((bl, br), (pl, pr)) = (hidden(&base[t].state), hidden(&pert[t].state));
                let (intact_base, intact_pert, lesioned_base, lesioned_pert) = match lesion {
                    Lesion::Left => (br, pr, bl, pl),
                    _ => (bl, pl, br, pr),
                };
                assert!(
                    bits_equal(&intact_base, &intact_pert),
                    "{spec} {lesion} intact h at {t}"
                );
                assert!(!bits_equal(&lesioned_base, &lesioned_pert));
                let taps = base[t].taps.as_ref().unwrap();
                let silent = if lesion == Lesion::Left {
                    &taps.left
                } else {
                    &taps.right
                };
                assert!(to_vec(silent).iter().all(|&v| v == 0.0));
            }
            // Sanity: without the lesion the perturbation does reach u.
            let intact_base = run(Lesion::None, false);
            let intact_pert = {
                let ctrl_ref = &ctrl;
                let mut state = ctrl_ref.zero_state(4).unwrap();
                let mut last = None;
                for (t, x) in xs.iter().enumerate() {
                    let out = ctrl_ref.step(x, &state, Lesion::None).unwrap();
                    state = out.state.clone();
                    if t == t0 {
                        let RecurrentState::Bilateral { left, right } = &state else {
                            panic!()
                        };
                        let h = (left.newest().ones_like().unwrap() * 0.9).unwrap();
                        let r = (right.newest().ones_like().unwrap() * 0.9).unwrap();
                        state = RecurrentState::Bilateral {
                            left: left.with_state(0, h).unwrap(),
                            right: right.with_state(0, r).unwrap(),
                        };
                    }
                    last = Some(out);
                }
                last.unwrap()
            };
            assert!(!bits_equal(
                &intact_base.last().unwrap().command,
                &intact_pert.command
            ));
        }
    }
}

/// Building and using the lesion masks leaves the intact model unchanged: `Lesion::None`
/// rollouts before and after lesioned rollouts are bit-identical (and match the reference, see
/// `models_match_the_independent_reference`).
#[test]
fn lesions_do_not_alter_the_intact_model() {
    for spec in [ModelSpec::Bilateral, CC5] {
        let ctrl = model(spec, 41, DType::F32);
        let xs = inputs(42, 10, 6, DType::F32);
        let before = rollout(ctrl.as_ref(), &xs, Lesion::None);
        let left = rollout(ctrl.as_ref(), &xs, Lesion::Left);
        let right = rollout(ctrl.as_ref(), &xs, Lesion::Right);
        let after = rollout(ctrl.as_ref(), &xs, Lesion::None);
        for t in 0..xs.len() {
            assert!(bits_equal(&before[t].command, &after[t].command));
        }
        // The lesions do change the command.
        assert!(!bits_equal(&before[9].command, &left[9].command));
        assert!(!bits_equal(&before[9].command, &right[9].command));
    }
}

#[test]
fn monolithic_rejects_lesions_and_taps() {
    let ctrl = model(ModelSpec::Monolithic, 1, DType::F32);
    let x = &inputs(2, 1, 2, DType::F32)[0];
    let s = ctrl.zero_state(2).unwrap();
    for lesion in [Lesion::Left, Lesion::Right] {
        let err = ctrl.step(x, &s, lesion).unwrap_err();
        assert!(matches!(err, Error::LesionUnsupported { .. }), "{err}");
        println!("{err}");
    }
    let err = ctrl.step_tapped(x, &s, Lesion::None).unwrap_err();
    assert!(matches!(err, Error::TapsUnsupported { .. }), "{err}");
    println!("{err}");
    assert!(ctrl.step(x, &s, Lesion::None).unwrap().taps.is_none());
    // Bilateral models deliver taps whose sum plus b gives u's logits.
    let bi = model(CC5, 1, DType::F64);
    let x64 = x.to_dtype(DType::F64).unwrap();
    let out = bi
        .step_tapped(&x64, &bi.zero_state(2).unwrap(), Lesion::None)
        .unwrap();
    let b = bi
        .parameters()
        .get("readout.bias")
        .unwrap()
        .as_tensor()
        .clone();
    let logits = (out.taps.left + out.taps.right)
        .unwrap()
        .broadcast_add(&b)
        .unwrap();
    let u = candle_nn::ops::sigmoid(&logits).unwrap();
    assert!(max_abs_diff(&to_vec(&u), &to_vec(&out.command)) < 1e-15);
}

#[test]
fn wrong_states_and_inputs_are_typed_errors() {
    let mono = model(ModelSpec::Monolithic, 1, DType::F32);
    let cc5 = model(CC5, 1, DType::F32);
    let cc0 = model(CC0, 1, DType::F32);
    let x = &inputs(2, 1, 3, DType::F32)[0];
    // Another model's (or delay's) state.
    for (ctrl, other) in [(&cc5, &mono), (&cc0, &cc5), (&mono, &cc5)] {
        let err = ctrl
            .step(x, &other.zero_state(3).unwrap(), Lesion::None)
            .unwrap_err();
        assert!(matches!(err, Error::StateMismatch { .. }), "{err}");
    }
    // A narrow input; a state of another batch.
    let narrow = x.narrow(1, 0, 30).unwrap();
    for ctrl in [&mono, &cc5] {
        for (input, batch) in [(&narrow, 3), (x, 4)] {
            let err = ctrl
                .step(input, &ctrl.zero_state(batch).unwrap(), Lesion::None)
                .unwrap_err();
            assert!(matches!(err, Error::Shape { .. }), "{err}");
        }
    }
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let err = controllers::build(CC5, 34, &mut rng, &Device::Cpu, DType::BF16).unwrap_err();
    assert!(matches!(err, Error::UnsupportedDType { .. }), "{err}");
}

#[test]
fn safetensors_round_trip_reproduces_outputs_exactly() {
    let dir = std::env::temp_dir().join(format!("controllers-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for spec in ALL_SPECS {
        let path = dir.join(format!("{}.safetensors", spec.name()));
        let a = model(spec, 51, DType::F32);
        randomise_biases(a.as_ref(), 52);
        a.save_safetensors(&path).unwrap();
        // The file holds exactly the PyTorch-style names and layouts.
        let stored = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
        assert_eq!(stored.len(), a.parameters().len());
        for (name, var) in a.parameters().iter() {
            assert_eq!(stored[name].dims(), var.dims(), "{name}");
            assert_eq!(stored[name].dtype(), DType::F32);
        }
        let b = model(spec, 53, DType::F32);
        let xs = inputs(54, 12, 4, DType::F32);
        let lesion = if spec.is_bilateral() {
            Lesion::Right
        } else {
            Lesion::None
        };
        let ra = rollout(a.as_ref(), &xs, lesion);
        let rb = rollout(b.as_ref(), &xs, lesion);
        assert!(!bits_equal(&ra[11].command, &rb[11].command));
        b.load_safetensors(&path).unwrap();
        let rb = rollout(b.as_ref(), &xs, lesion);
        for t in 0..xs.len() {
            assert!(
                bits_equal(&ra[t].command, &rb[t].command),
                "{spec} step {t}"
            );
        }
    }
    // A file of another model is rejected and leaves the target untouched.
    let bi = model(ModelSpec::Bilateral, 55, DType::F32);
    let before = bi.parameters().snapshot().unwrap();
    let err = bi
        .load_safetensors(&dir.join("bilateral_cc.safetensors"))
        .unwrap_err();
    assert!(matches!(err, Error::UnexpectedTensor { .. }), "{err}");
    let err = bi
        .load_safetensors(&dir.join("monolithic.safetensors"))
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::UnexpectedTensor { .. } | Error::MissingTensor { .. }
        ),
        "{err}"
    );
    for (t, (_, v)) in before.iter().zip(bi.parameters().iter()) {
        assert!(bits_equal(t, v.as_tensor()));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn snapshot_and_restore_recover_parameters() {
    let ctrl = model(CC5, 61, DType::F32);
    let snap = ctrl.parameters().snapshot().unwrap();
    let other = model(CC5, 62, DType::F32);
    ctrl.parameters()
        .restore(&other.parameters().snapshot().unwrap())
        .unwrap();
    assert!(!bits_equal(
        &snap[0],
        ctrl.parameters().get("gru_left.weight_ih").unwrap()
    ));
    ctrl.parameters().restore(&snap).unwrap();
    for (t, (_, v)) in snap.iter().zip(ctrl.parameters().iter()) {
        assert!(bits_equal(t, v.as_tensor()));
    }
    assert!(matches!(
        ctrl.parameters().restore(&snap[1..]),
        Err(Error::SnapshotLength { .. })
    ));
}

/// Truncated BPTT: after `detach`, no gradient reaches an input from before the cut, neither
/// through the GRU state nor through the delay buffer (δ = 5: steps 3..7 read h_R(−2..2) from
/// the buffer, which depend on x_0); without the cut it does. Every parameter receives a
/// non-zero gradient from an uncut rollout.
#[test]
fn detach_cuts_hidden_states_and_the_delay_buffer() {
    for spec in ALL_SPECS {
        let ctrl = model(spec, 71, DType::F32);
        let xs = inputs(72, 8, 3, DType::F32);
        let x0 = Var::from_tensor(&xs[0]).unwrap();
        for cut in [false, true] {
            let mut state = ctrl.zero_state(3).unwrap();
            let mut loss = None::<Tensor>;
            for (t, x) in xs.iter().enumerate() {
                let x = if t == 0 { x0.as_tensor() } else { x };
                let out = ctrl.step(x, &state, Lesion::None).unwrap();
                state = if cut && t == 2 {
                    out.state.detach()
                } else {
                    out.state
                };
                if t >= 3 {
                    let s = out.command.sqr().unwrap().sum_all().unwrap();
                    loss = Some(match loss {
                        None => s,
                        Some(l) => (l + s).unwrap(),
                    });
                }
            }
            let grads = controllers::backward(&loss.unwrap()).unwrap();
            let g = grads
                .get(&x0)
                .map(|g| to_vec(g).iter().map(|v| v.abs()).sum::<f64>());
            if cut {
                assert!(
                    g.is_none_or(|s| s == 0.0),
                    "{spec}: gradient leaked through the cut"
                );
            } else {
                assert!(g.unwrap() > 0.0, "{spec}: no gradient without the cut");
                for (name, var) in ctrl.parameters().iter() {
                    let gv = grads
                        .get(var)
                        .map(|g| to_vec(g).iter().map(|v| v.abs()).sum::<f64>());
                    assert!(gv.unwrap_or(0.0) > 0.0, "{spec}: no gradient for {name}");
                }
            }
        }
    }
}
