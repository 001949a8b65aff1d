//! Two-arm plant: mirror symmetry and the left load's frame, reset with a moving arm,
//! reachability of every target by inverse kinematics, and typed errors for bad inputs.

use candle_core::{DType, Device, Tensor};
use plant::params::{
    GEOMETRY_A1_M, GEOMETRY_A2_M, JOINT_MAX_RAD, JOINT_MIN_RAD, L1_M, L2_M, MUSCLES,
};
use plant::skeleton::{hand_position_f64, inverse_kinematics_f64};
use plant::task::{reach_evaluation, target_world_m};
use plant::{arm, start_hand_world_m, Bimanual, JointState, PlantError, Side};

fn rows(t: &Tensor) -> Vec<Vec<f64>> {
    t.to_dtype(DType::F64).unwrap().to_vec2::<f64>().unwrap()
}

fn t2(values: &[[f32; 2]]) -> Tensor {
    let flat: Vec<f32> = values.iter().flatten().copied().collect();
    Tensor::from_vec(flat, (values.len(), 2), &Device::Cpu).unwrap()
}

/// Commands whose left and right halves are identical: trial b, step t.
fn symmetric_command(batch: usize, t: usize) -> Tensor {
    let v: Vec<f32> = (0..batch)
        .flat_map(|b| {
            let half: Vec<f32> = (0..6)
                .map(|i| (0.1 + 0.6 * (((t * 7 + b * 3 + i * 5) % 11) as f32) / 10.0).min(1.0))
                .collect();
            half.iter().chain(half.iter()).copied().collect::<Vec<_>>()
        })
        .collect();
    Tensor::from_vec(v, (batch, 12), &Device::Cpu).unwrap()
}

#[test]
fn identical_commands_give_mirror_image_trajectories() {
    let batch = 3;
    let mut s = Bimanual::reset(batch, &Device::Cpu, DType::F32).unwrap();
    // World loads: (Fx, Fy) on the left hand, (−Fx, Fy) on the right: the same load in each
    // arm's own frame.
    let left = t2(&[[0.8, -0.3], [0.0, 0.0], [-1.2, 0.6]]);
    let right = t2(&[[-0.8, -0.3], [0.0, 0.0], [1.2, 0.6]]);
    let mut moved = 0.0f64;
    for t in 0..60 {
        s = Bimanual::step(&s, &symmetric_command(batch, t), &left, &right).unwrap();
        let (pl, pr) = s.hand_positions_world_m().unwrap();
        let (vl, vr) = s.hand_velocities_world_m_s().unwrap();
        for (l, r) in [(rows(&pl), rows(&pr)), (rows(&vl), rows(&vr))] {
            for b in 0..batch {
                assert_eq!(l[b][0], -r[b][0], "t={t} b={b}: x is not mirrored");
                assert_eq!(l[b][1], r[b][1], "t={t} b={b}: y differs");
            }
        }
        let start = start_hand_world_m(Side::Right);
        for p in rows(&pr) {
            moved = moved.max(((p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2)).sqrt());
        }
    }
    assert!(
        moved > 0.01,
        "the arms barely moved ({moved} m): the test would be vacuous"
    );
}

#[test]
fn left_world_load_enters_its_frame_mirrored() {
    let dev = Device::Cpu;
    let batch = 2;
    let s0 = Bimanual::reset(batch, &dev, DType::F32).unwrap();
    let command = Tensor::full(0.05f32, (batch, 12), &dev).unwrap();
    let world = t2(&[[1.5, -0.5], [-0.7, 1.0]]);
    let zero = t2(&[[0.0, 0.0], [0.0, 0.0]]);
    let own = t2(&[[-1.5, -0.5], [0.7, 1.0]]);
    let joint = JointState::uniform(
        batch,
        plant::params::START_POSTURE_RAD,
        [0.0; 2],
        &dev,
        DType::F32,
    )
    .unwrap();
    let mut single = arm::reset(&joint).unwrap();
    let mut unmirrored = single.clone();
    let exc = Tensor::full(0.05f32, (batch, 6), &dev).unwrap();
    let mut s = s0.clone();
    for _ in 0..30 {
        s = Bimanual::step(&s, &command, &world, &zero).unwrap();
        single = arm::step(&single, &exc, &own).unwrap();
        unmirrored = arm::step(&unmirrored, &exc, &world).unwrap();
    }
    let left_rows = rows(&s.arms.joint.angle_rad.narrow(0, 0, batch).unwrap());
    assert_eq!(
        left_rows,
        rows(&single.joint.angle_rad),
        "left arm = single arm under (−Fx, Fy)"
    );
    assert_ne!(
        left_rows,
        rows(&unmirrored.joint.angle_rad),
        "an unmirrored load differs"
    );

    // Physically: a world force to the right pushes both hands to the right in the world.
    let push = t2(&[[2.0, 0.0], [2.0, 0.0]]);
    let mut s = s0.clone();
    for _ in 0..20 {
        s = Bimanual::step(&s, &command, &push, &push).unwrap();
    }
    let (l, r) = s.hand_positions_world_m().unwrap();
    assert!(
        rows(&l)[0][0] > start_hand_world_m(Side::Left)[0] + 1e-4,
        "left hand moved +x"
    );
    assert!(
        rows(&r)[0][0] > start_hand_world_m(Side::Right)[0] + 1e-4,
        "right hand moved +x"
    );
}

#[test]
fn reset_honours_nonzero_joint_velocity() {
    let dev = Device::Cpu;
    let (theta, omega) = ([0.9, 1.4], [0.6, -0.8]);
    let moving =
        arm::reset(&JointState::uniform(1, theta, omega, &dev, DType::F64).unwrap()).unwrap();
    let rest =
        arm::reset(&JointState::uniform(1, theta, [0.0; 2], &dev, DType::F64).unwrap()).unwrap();
    // Joint velocity kept.
    assert_eq!(rows(&moving.joint.velocity_rad_s)[0], omega.to_vec());
    // Musculotendon velocity v_i = Σ_j ω_j r_ji, r_ji = a1_ji + 2 a2_ji φ_j, φ = (θ1 − π/2, θ2).
    let phi = [theta[0] - std::f64::consts::FRAC_PI_2, theta[1]];
    let v = &rows(&moving.geometry.mt_velocity_m_s)[0];
    let mv = &rows(&moving.muscle.velocity_m_s)[0];
    for i in 0..MUSCLES {
        let want: f64 = (0..2)
            .map(|j| omega[j] * (GEOMETRY_A1_M[j][i] + 2.0 * GEOMETRY_A2_M[j][i] * phi[j]))
            .sum();
        assert!(
            (v[i] - want).abs() < 1e-15,
            "mt velocity {i}: {} vs {want}",
            v[i]
        );
        assert_eq!(mv[i], v[i], "muscle velocity row of the reset state");
    }
    // Pectoralis: −0.03 · 0.6 = −0.018 m/s; brachioradialis: −0.8 · (−0.014 − 0.008 · 1.4).
    assert!((v[0] + 0.018).abs() < 1e-15 && (v[2] - 0.02016).abs() < 1e-15);
    // Reset forces depend on it: shortening muscles (v < 0) are weaker, lengthening stronger.
    let (fm, fr) = (
        &rows(&moving.muscle.force_n)[0],
        &rows(&rest.muscle.force_n)[0],
    );
    for i in 0..MUSCLES {
        if v[i] < 0.0 {
            assert!(
                fm[i] < fr[i],
                "muscle {i} shortening: {} vs {}",
                fm[i],
                fr[i]
            );
        } else {
            assert!(
                fm[i] > fr[i],
                "muscle {i} lengthening: {} vs {}",
                fm[i],
                fr[i]
            );
        }
    }
    // Hand velocity J ω, written out.
    let hv = &rows(&moving.hand_velocity_m_s().unwrap())[0];
    let (s1, c1) = theta[0].sin_cos();
    let (s12, c12) = (theta[0] + theta[1]).sin_cos();
    let want = [
        -(L1_M * s1 + L2_M * s12) * omega[0] - L2_M * s12 * omega[1],
        (L1_M * c1 + L2_M * c12) * omega[0] + L2_M * c12 * omega[1],
    ];
    assert!((hv[0] - want[0]).abs() < 1e-14 && (hv[1] - want[1]).abs() < 1e-14);
    // And the moving arm's first step moves the angle by ω dt.
    let exc = Tensor::full(0.001f64, (1, 6), &dev).unwrap();
    let zero = Tensor::zeros((1, 2), DType::F64, &dev).unwrap();
    let next = arm::step(&moving, &exc, &zero).unwrap();
    let a = &rows(&next.joint.angle_rad)[0];
    assert!((a[0] - (0.9 + 0.006)).abs() < 1e-15 && (a[1] - (1.4 - 0.008)).abs() < 1e-15);
}

#[test]
fn every_target_is_reachable_within_the_joint_limits() {
    let right = start_hand_world_m(Side::Right);
    let left = start_hand_world_m(Side::Left);
    assert!(
        (right[0] - 0.1830).abs() < 5e-5 && (right[1] - 0.4540).abs() < 5e-5,
        "{right:?}"
    );
    assert!(
        (left[0] + 0.1830).abs() < 5e-5 && (left[1] - 0.4540).abs() < 5e-5,
        "{left:?}"
    );
    // The plant's reset puts the hands there.
    let s = Bimanual::reset(2, &Device::Cpu, DType::F64).unwrap();
    let (l, r) = s.hand_positions_world_m().unwrap();
    for (got, want) in [(rows(&l), left), (rows(&r), right)] {
        for p in got {
            assert!((p[0] - want[0]).abs() < 1e-12 && (p[1] - want[1]).abs() < 1e-12);
        }
    }
    let mut margin = f64::INFINITY;
    for radius in [0.08, 0.16] {
        for side in Side::BOTH {
            for k in 0..8 {
                let world = target_world_m(side, k, radius);
                let own = side.to_own_m(world);
                let q = inverse_kinematics_f64(own)
                    .unwrap_or_else(|| panic!("{side:?} target {k} at {radius} m out of reach"));
                for j in 0..2 {
                    assert!(
                        q[j] > JOINT_MIN_RAD[j] && q[j] < JOINT_MAX_RAD[j],
                        "{side:?} target {k} at {radius} m: joint {j} = {:.1}°",
                        q[j].to_degrees()
                    );
                    margin = margin
                        .min(q[j] - JOINT_MIN_RAD[j])
                        .min(JOINT_MAX_RAD[j] - q[j]);
                }
                let back = side.to_world_m(hand_position_f64(q));
                assert!((back[0] - world[0]).abs() < 1e-12 && (back[1] - world[1]).abs() < 1e-12);
            }
        }
    }
    println!(
        "smallest joint-limit margin over all targets: {:.1}°",
        margin.to_degrees()
    );
    // The evaluation set uses exactly these targets.
    let ev = reach_evaluation(10, 0.16, 1, &Device::Cpu, DType::F64).unwrap();
    for b in 0..ev.batch {
        let side = if ev.left_active[b] {
            Side::Left
        } else {
            Side::Right
        };
        assert_eq!(
            ev.active_goal_m(b),
            target_world_m(side, ev.target_index[b].unwrap(), 0.16)
        );
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let dev = Device::Cpu;
    let b = 2;
    let s = Bimanual::reset(b, &dev, DType::F32).unwrap();
    let ok_cmd = Tensor::full(0.3f32, (b, 12), &dev).unwrap();
    let zero = Tensor::zeros((b, 2), DType::F32, &dev).unwrap();
    let with = |t: &Tensor, row: usize, col: usize, v: f32| {
        let mut x = rows(t);
        x[row][col] = v as f64;
        Tensor::new(x, &dev).unwrap().to_dtype(DType::F32).unwrap()
    };
    let nan_cmd = with(&ok_cmd, 1, 7, f32::NAN);
    let inf_load = with(&zero, 0, 1, f32::INFINITY);
    let neg_inf_load = with(&zero, 1, 0, f32::NEG_INFINITY);

    for (command, load_left, load_right, input) in [
        (&nan_cmd, &zero, &zero, "command"),
        (&ok_cmd, &inf_load, &zero, "load_left_world_n"),
        (&ok_cmd, &zero, &neg_inf_load, "load_right_world_n"),
    ] {
        let err = Bimanual::step(&s, command, load_left, load_right).unwrap_err();
        assert!(
            matches!(err, PlantError::NonFinite { input: i, .. } if i == input),
            "{err}"
        );
    }

    let short = Tensor::full(0.3f32, (b, 11), &dev).unwrap();
    let err = Bimanual::step(&s, &short, &zero, &zero).unwrap_err();
    assert!(
        matches!(&err, PlantError::Shape { input: "command", expected, got, .. }
            if expected == &vec![2, 12] && got == &vec![2, 11]),
        "{err}"
    );
    let tall = Tensor::full(0.3f32, (b + 1, 12), &dev).unwrap();
    assert!(matches!(
        Bimanual::step(&s, &tall, &zero, &zero).unwrap_err(),
        PlantError::Shape { .. }
    ));
    let wide_load = Tensor::zeros((b, 3), DType::F32, &dev).unwrap();
    assert!(matches!(
        Bimanual::step(&s, &ok_cmd, &zero, &wide_load).unwrap_err(),
        PlantError::Shape {
            input: "load_right_world_n",
            ..
        }
    ));
    let f64_cmd = ok_cmd.to_dtype(DType::F64).unwrap();
    assert!(matches!(
        Bimanual::step(&s, &f64_cmd, &zero, &zero).unwrap_err(),
        PlantError::DType {
            input: "command",
            ..
        }
    ));
    // One arm: the same checks.
    let err = arm::step(
        &s.arms,
        &nan_cmd.reshape((2 * b, 6)).unwrap(),
        &zero.repeat((2, 1)).unwrap(),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            PlantError::NonFinite {
                input: "excitation",
                ..
            }
        ),
        "{err}"
    );
    let err = arm::step(&s.arms, &ok_cmd, &zero).unwrap_err();
    assert!(
        matches!(
            err,
            PlantError::Shape {
                input: "excitation",
                ..
            }
        ),
        "{err}"
    );
    // Bad joint states and batch sizes.
    let nan_angle = Tensor::new(&[[f32::NAN, 1.0]], &dev).unwrap();
    assert!(matches!(
        JointState::at_rest(nan_angle).unwrap_err(),
        PlantError::NonFinite {
            input: "angle_rad",
            ..
        }
    ));
    assert!(matches!(
        Bimanual::reset(0, &dev, DType::F32).unwrap_err(),
        PlantError::Parameter { name: "batch", .. }
    ));
    // The state is untouched by the failed steps: a good step from it still works and is finite.
    let next = Bimanual::step(&s, &ok_cmd, &zero, &zero).unwrap();
    let (l, _) = next.hand_positions_world_m().unwrap();
    assert!(rows(&l).iter().flatten().all(|v| v.is_finite()));
}
