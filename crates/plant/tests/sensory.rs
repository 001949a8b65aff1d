//! Sensory input: the delays are exact on a moving arm, the 34 values sit in the protocol's
//! order, and noise is drawn only when asked, on the sensory columns only, redrawn every read.

#![allow(clippy::needless_range_loop)] // index loops over trials read clearer in these checks

use candle_core::{DType, Device, Tensor};
use plant::params::{L_CE_OPT_M, MUSCLES, V_MAX_PER_L_CE_PER_S};
use plant::{Bimanual, BimanualState, PlantError, Sensory, SensorySettings};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const B: usize = 3;

fn rows(t: &Tensor) -> Vec<Vec<f32>> {
    t.to_vec2::<f32>().unwrap()
}

fn command(t: usize) -> Tensor {
    let v: Vec<f32> = (0..B * 12)
        .map(|i| {
            if (i + t / 4).is_multiple_of(3) {
                0.9
            } else {
                0.05
            }
        })
        .collect();
    Tensor::from_vec(v, (B, 12), &Device::Cpu).unwrap()
}

/// The 28 sensory values of trial b expected from the states `vision_state` and `proprio_state`,
/// computed on the host from the states' fields.
fn expected(vision_state: &BimanualState, proprio_state: &BimanualState, b: usize) -> Vec<f32> {
    let (l, r) = vision_state.hand_positions_world_m().unwrap();
    let mut out = vec![];
    out.extend(&rows(&l)[b]);
    out.extend(&rows(&r)[b]);
    let m = &proprio_state.arms.muscle;
    let (len, vel) = (rows(&m.length_m), rows(&m.velocity_m_s));
    for row in [b, B + b] {
        for i in 0..MUSCLES {
            out.push(len[row][i] / L_CE_OPT_M[i] as f32);
        }
        for i in 0..MUSCLES {
            out.push(vel[row][i] / (V_MAX_PER_L_CE_PER_S * L_CE_OPT_M[i]) as f32);
        }
    }
    out
}

fn goals() -> (Tensor, Tensor, Tensor) {
    let dev = Device::Cpu;
    let gl = Tensor::from_vec(vec![-0.1f32, 0.5, -0.2, 0.45, -0.15, 0.4], (B, 2), &dev).unwrap();
    let gr = Tensor::from_vec(vec![0.1f32, 0.5, 0.2, 0.45, 0.15, 0.4], (B, 2), &dev).unwrap();
    let ctx = Tensor::from_vec(vec![1f32, 1.0, 0.0, 1.0, 1.0, 0.0], (B, 2), &dev).unwrap();
    (gl, gr, ctx)
}

fn check_delays(settings: SensorySettings) {
    let (dv, dp) = (settings.vision_delay_steps, settings.proprio_delay_steps);
    let (gl, gr, ctx) = goals();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let zero = Tensor::zeros((B, 2), DType::F32, &Device::Cpu).unwrap();
    let mut states = vec![Bimanual::reset(B, &Device::Cpu, DType::F32).unwrap()];
    let mut sensory = Sensory::new(&states[0], settings).unwrap();
    let mut changed = false;
    for t in 0..20usize {
        let x = rows(&sensory.observe(&gl, &gr, &ctx, &mut rng).unwrap());
        let vision_state = &states[t.saturating_sub(dv)];
        let proprio_state = &states[t.saturating_sub(dp)];
        for b in 0..B {
            assert_eq!(x[b].len(), 34);
            assert_eq!(&x[b][0..2], &rows(&gl)[b][..], "goal_L");
            assert_eq!(&x[b][2..4], &rows(&gr)[b][..], "goal_R");
            let want = expected(vision_state, proprio_state, b);
            assert_eq!(
                &x[b][4..8],
                &want[0..4],
                "t={t} b={b}: vision of s_{}",
                t.saturating_sub(dv)
            );
            assert_eq!(
                &x[b][8..32],
                &want[4..28],
                "t={t} b={b}: proprio of s_{}",
                t.saturating_sub(dp)
            );
            assert_eq!(&x[b][32..34], &rows(&ctx)[b][..], "context");
            // The delayed values really are delayed: they differ from the current state's.
            if t > dv.max(dp) && dv > 0 && dp > 0 {
                let now = expected(&states[t], &states[t], b);
                changed |= now[0..4] != x[b][4..8] && now[4..28] != x[b][8..32];
            }
        }
        let next = Bimanual::step(&states[t], &command(t), &zero, &zero).unwrap();
        sensory.push(&next).unwrap();
        states.push(next);
    }
    if dv > 0 && dp > 0 {
        assert!(
            changed,
            "the arm did not move enough for the delays to matter"
        );
    }
}

#[test]
fn delays_are_exact_on_a_moving_arm() {
    check_delays(SensorySettings::default());
    assert_eq!(SensorySettings::default().vision_delay_steps, 5);
    assert_eq!(SensorySettings::default().proprio_delay_steps, 2);
    assert_eq!(SensorySettings::default().noise_std, 0.0);
    check_delays(SensorySettings {
        vision_delay_steps: 0,
        proprio_delay_steps: 7,
        noise_std: 0.0,
    });
}

#[test]
fn noise_only_when_asked_only_on_sensory_values_redrawn_every_read() {
    let (gl, gr, ctx) = goals();
    let s0 = Bimanual::reset(B, &Device::Cpu, DType::F32).unwrap();
    // No noise: nothing drawn.
    let quiet = Sensory::new(&s0, SensorySettings::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut twin = rng.clone();
    let clean = rows(&quiet.observe(&gl, &gr, &ctx, &mut rng).unwrap());
    assert_eq!(
        rng.next_u64(),
        twin.next_u64(),
        "noise-free observe must not draw"
    );

    let std = 0.01;
    let settings = SensorySettings {
        noise_std: std,
        ..Default::default()
    };
    let noisy = Sensory::new(&s0, settings).unwrap();
    let a = rows(&noisy.observe(&gl, &gr, &ctx, &mut rng).unwrap());
    let b = rows(&noisy.observe(&gl, &gr, &ctx, &mut rng).unwrap());
    let mut diffs = vec![];
    for trial in 0..B {
        assert_eq!(&a[trial][0..4], &clean[trial][0..4], "goals are not noisy");
        assert_eq!(
            &a[trial][32..34],
            &clean[trial][32..34],
            "context is not noisy"
        );
        for j in 4..32 {
            assert_ne!(a[trial][j], b[trial][j], "redrawn at every read");
            diffs.push((a[trial][j] - clean[trial][j]) as f64);
        }
    }
    let n = diffs.len() as f64;
    let sd = (diffs.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
    assert!(
        (sd - std).abs() < 0.3 * std,
        "noise sd {sd} for std {std} over {n} values"
    );
    // Same seed, same noise.
    let mut r1 = ChaCha8Rng::seed_from_u64(9);
    let mut r2 = ChaCha8Rng::seed_from_u64(9);
    assert_eq!(
        rows(&noisy.observe(&gl, &gr, &ctx, &mut r1).unwrap()),
        rows(&noisy.observe(&gl, &gr, &ctx, &mut r2).unwrap())
    );
}

#[test]
fn bad_settings_and_shapes_are_errors() {
    let s0 = Bimanual::reset(B, &Device::Cpu, DType::F32).unwrap();
    let bad = SensorySettings {
        noise_std: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        Sensory::new(&s0, bad).unwrap_err(),
        PlantError::Parameter {
            name: "noise_std",
            ..
        }
    ));
    let sensory = Sensory::new(&s0, SensorySettings::default()).unwrap();
    let (gl, gr, _) = goals();
    let wide = Tensor::zeros((B, 3), DType::F32, &Device::Cpu).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert!(matches!(
        sensory.observe(&gl, &gr, &wide, &mut rng).unwrap_err(),
        PlantError::Shape {
            input: "context",
            ..
        }
    ));
    // A state of another batch size cannot be pushed.
    let other = Bimanual::reset(B + 1, &Device::Cpu, DType::F32).unwrap();
    let mut sensory = sensory.detach();
    assert!(matches!(
        sensory.push(&other).unwrap_err(),
        PlantError::Shape { .. }
    ));
}
