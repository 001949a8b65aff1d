//! Trial generators: layout (left-active half first, goals, context, loads), the evaluation
//! set's deterministic order, and the documented number and order of random draws.

#![allow(clippy::needless_range_loop)] // index loops over trials read clearer in these checks

use candle_core::{DType, Device, Tensor};
use plant::task::{hold, reach_evaluation, reach_training, target_world_m};
use plant::{start_hand_world_m, ForceSampling, PlantError, Side, Task, TrialBatch};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn rows(t: &Tensor) -> Vec<Vec<f64>> {
    t.to_vec2::<f64>().unwrap()
}

fn dev() -> Device {
    Device::Cpu
}

/// Layout shared by every batch: halves, context, resting goals and resting loads.
fn check_layout(tb: &TrialBatch) {
    let b = tb.batch;
    let hold = if tb.kind == Task::Hold { 1.0 } else { 0.0 };
    let (ctx, mask) = (rows(&tb.context), rows(&tb.left_active_mask));
    let (gl, gr) = (rows(&tb.goal_left_m), rows(&tb.goal_right_m));
    for i in 0..b {
        let left = i < b / 2;
        assert_eq!(tb.left_active[i], left);
        assert_eq!(ctx[i], vec![hold, if left { 1.0 } else { 0.0 }]);
        assert_eq!(mask[i], vec![if left { 1.0 } else { 0.0 }]);
        // The resting hand's goal is its start.
        let (rest, rest_side) = if left {
            (&gr[i], Side::Right)
        } else {
            (&gl[i], Side::Left)
        };
        assert_eq!(rest[..], start_hand_world_m(rest_side)[..]);
        assert_eq!(gl[i][..], tb.goal_left_host_m[i][..]);
        assert_eq!(gr[i][..], tb.goal_right_host_m[i][..]);
        for t in 0..tb.steps {
            let (ll, lr) = tb.load_world_n(t);
            let rest_load = if left { rows(&lr) } else { rows(&ll) };
            assert_eq!(
                rest_load[i],
                vec![0.0, 0.0],
                "the resting hand gets no load"
            );
        }
    }
}

#[test]
fn reach_training_layout_and_draws() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut twin = rng.clone();
    let tb = reach_training(&mut rng, 8, 5, 0.08, &dev(), DType::F64).unwrap();
    check_layout(&tb);
    // Exactly B u32 draws, target = top 3 bits.
    let want: Vec<Option<usize>> = (0..8)
        .map(|_| Some((twin.next_u32() >> 29) as usize))
        .collect();
    assert_eq!(tb.target_index, want);
    assert_eq!(
        rng.next_u64(),
        twin.next_u64(),
        "generator advanced by exactly B u32"
    );
    for i in 0..8 {
        let side = if i < 4 { Side::Left } else { Side::Right };
        assert_eq!(
            tb.active_goal_m(i),
            target_world_m(side, want[i].unwrap(), 0.08)
        );
        let (l, r) = tb.load_world_n(i % 5);
        assert!(rows(&l)
            .iter()
            .chain(rows(&r).iter())
            .flatten()
            .all(|&v| v == 0.0));
    }
    // Target k at k · 45°, distance 0.08 m from the start.
    let t2 = target_world_m(Side::Right, 2, 0.08);
    let s = start_hand_world_m(Side::Right);
    assert!((t2[0] - s[0]).abs() < 1e-15 && (t2[1] - s[1] - 0.08).abs() < 1e-15);
    // Uniform over the 8 targets.
    let big = reach_training(&mut rng, 8000, 1, 0.08, &dev(), DType::F32).unwrap();
    let mut counts = [0usize; 8];
    big.target_index
        .iter()
        .for_each(|k| counts[k.unwrap()] += 1);
    assert!(
        counts.iter().all(|&c| (850..1150).contains(&c)),
        "{counts:?}"
    );
    // Seeded: the same seed gives the same batch.
    let seeded = || {
        reach_training(
            &mut ChaCha8Rng::seed_from_u64(5),
            16,
            3,
            0.08,
            &dev(),
            DType::F32,
        )
        .unwrap()
    };
    assert_eq!(seeded().target_index, seeded().target_index);
}

#[test]
fn reach_evaluation_covers_every_target_and_side_in_order() {
    let tb = reach_evaluation(100, 0.08, 16, &dev(), DType::F64).unwrap();
    assert_eq!((tb.batch, tb.steps, tb.kind), (256, 100, Task::Reach));
    check_layout(&tb);
    let mut counts = [[0usize; 8]; 2];
    for i in 0..256 {
        let k = tb.target_index[i].unwrap();
        assert_eq!(k, i % 8, "trial {i}");
        counts[usize::from(!tb.left_active[i])][k] += 1;
    }
    assert!(counts.iter().flatten().all(|&c| c == 16), "{counts:?}");
    assert_eq!(tb.radius_m, Some(0.08));
}

#[test]
fn hold_forces_layout_draws_and_scaling() {
    let (b, steps, std) = (6, 4, 0.5);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut twin = rng.clone();
    let tb = hold(
        &mut rng,
        b,
        steps,
        std,
        ForceSampling::PerStep,
        &dev(),
        DType::F64,
    )
    .unwrap();
    check_layout(&tb);
    assert_eq!(tb.target_index, vec![None; b]);
    for i in 0..b {
        assert_eq!(tb.goal_left_host_m[i], start_hand_world_m(Side::Left));
        assert_eq!(tb.goal_right_host_m[i], start_hand_world_m(Side::Right));
    }
    // Step-major, then trial, then (x, y), scaled by σ; the active hand gets it.
    for t in 0..steps {
        let (l, r) = tb.load_world_n(t);
        let (l, r) = (rows(&l), rows(&r));
        for i in 0..b {
            let x: f64 = twin.sample(StandardNormal);
            let y: f64 = twin.sample(StandardNormal);
            let active = if i < b / 2 { &l[i] } else { &r[i] };
            assert_eq!(active, &vec![std * x, std * y], "t={t} trial {i}");
            assert_eq!(tb.active_force_world_n(t, i), [std * x, std * y]);
        }
    }
    assert_eq!(
        rng.next_u64(),
        twin.next_u64(),
        "exactly 2·B·T normals drawn"
    );

    // Per trial: one force per trial, constant over the steps; same seed, σ doubled → 2× forces.
    let per_trial = |std_n: f64| {
        hold(
            &mut ChaCha8Rng::seed_from_u64(4),
            b,
            steps,
            std_n,
            ForceSampling::PerTrial,
            &dev(),
            DType::F64,
        )
        .unwrap()
    };
    let (a, c) = (per_trial(1.0), per_trial(2.0));
    let first = rows(&a.load_world_n(0).0);
    for t in 1..steps {
        assert_eq!(rows(&a.load_world_n(t).0), first);
    }
    for i in 0..b {
        let (fa, fc) = (a.active_force_world_n(2, i), c.active_force_world_n(2, i));
        assert_eq!([2.0 * fa[0], 2.0 * fa[1]], fc);
        assert!(fa[0] != 0.0 && fa[1] != 0.0);
    }
    // The empirical std of per-step forces is σ.
    let big = hold(
        &mut rng,
        200,
        50,
        std,
        ForceSampling::PerStep,
        &dev(),
        DType::F64,
    )
    .unwrap();
    let f: Vec<f64> = (0..50)
        .flat_map(|t| (0..200).map(move |i| (t, i)))
        .flat_map(|(t, i)| big.active_force_world_n(t, i))
        .collect();
    let sd = (f.iter().map(|v| v * v).sum::<f64>() / f.len() as f64).sqrt();
    assert!((sd - std).abs() < 0.02, "force sd {sd}");
}

#[test]
fn bad_parameters_are_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let odd = reach_training(&mut rng, 7, 10, 0.08, &dev(), DType::F32).unwrap_err();
    assert!(
        matches!(odd, PlantError::Parameter { name: "batch", .. }),
        "{odd}"
    );
    assert!(matches!(
        hold(
            &mut rng,
            0,
            10,
            0.5,
            ForceSampling::PerStep,
            &dev(),
            DType::F32
        )
        .unwrap_err(),
        PlantError::Parameter { name: "batch", .. }
    ));
    assert!(matches!(
        hold(
            &mut rng,
            4,
            10,
            f64::NAN,
            ForceSampling::PerStep,
            &dev(),
            DType::F32
        )
        .unwrap_err(),
        PlantError::Parameter {
            name: "force_std_n",
            ..
        }
    ));
    assert!(matches!(
        reach_training(&mut rng, 4, 0, 0.08, &dev(), DType::F32).unwrap_err(),
        PlantError::Parameter { name: "steps", .. }
    ));
    assert!(matches!(
        reach_evaluation(10, -0.1, 16, &dev(), DType::F32).unwrap_err(),
        PlantError::Parameter {
            name: "radius_m",
            ..
        }
    ));
    assert!(matches!(
        reach_evaluation(10, 0.08, 0, &dev(), DType::F32).unwrap_err(),
        PlantError::Parameter {
            name: "repetitions",
            ..
        }
    ));
}
