//! The fused step (`Implementation::Fused`) against the composed reference (`Implementation::Reference`) and
//! against central finite differences.
//!
//! A 30-step rollout of 4 trials (8 arm rows) that visits every non-smooth branch: excitations
//! below a_min, above 1 and exactly at both bounds, activations held at a_min, arms that start
//! exactly at a joint limit (θ at the bound, ω = 0) or run into one, a joint velocity beyond the
//! ±1000 rad/s bound, shortening and lengthening muscles, slack and stretched ones. Every output
//! field of every state enters a weighted objective, so the gradients cover every block of the
//! fused op. Inputs with gradients: every command, every left and right load, the initial joint
//! angles and velocities.
//!
//! Tolerances: "relative" is relative to the largest magnitude of the compared quantity (one
//! field over the whole rollout, or one gradient tensor), i.e. max-norm relative error.

use candle_core::{DType, Device, Tensor, Var};
use plant::params::{JOINT_MAX_RAD, MUSCLES};
use plant::{Bimanual, BimanualState, Implementation, JointState};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STEPS: usize = 30;
const BATCH: usize = 4;
const ROWS: usize = 2 * BATCH;

/// Inputs of the rollout as host values (f64).
struct Inputs {
    /// (2B, 2) joint angles and velocities of s_0.
    angle: Vec<f64>,
    velocity: Vec<f64>,
    /// STEPS × (B × 12) commands.
    commands: Vec<Vec<f64>>,
    /// STEPS × (B × 2) world loads on the left and right hands (N).
    loads_left: Vec<Vec<f64>>,
    loads_right: Vec<Vec<f64>>,
}

fn inputs() -> Inputs {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    // Rows 0..4 left arm, 4..8 right arm. Row 1 starts exactly at the shoulder's lower limit at
    // rest, row 2 exactly at the elbow's upper limit at rest, row 3 near the shoulder's lower
    // limit moving into it, row 5 with an elbow velocity beyond the bound, row 6 at rest exactly
    // at θ1 = 0 and θ2 = upper limit.
    let angle = vec![
        0.8,
        1.5, //
        0.0,
        1.2, //
        0.6,
        JOINT_MAX_RAD[1], //
        0.02,
        1.9, //
        0.9,
        1.4, //
        1.0,
        1.0, //
        0.0,
        JOINT_MAX_RAD[1], //
        1.3,
        0.4, //
    ];
    let velocity = vec![
        0.0, 0.0, //
        0.0, 0.0, //
        0.0, 0.0, //
        -4.0, 0.5, //
        -0.3, 0.4, //
        0.2, -1200.0, //
        0.0, 0.0, //
        1.5, -2.0, //
    ];
    let mut commands = Vec::new();
    let mut loads_left = Vec::new();
    let mut loads_right = Vec::new();
    for t in 0..STEPS {
        let mut c: Vec<f64> = (0..BATCH * 2 * MUSCLES)
            .map(|_| rng.random_range(-0.15..1.15))
            .collect();
        // Exact bounds and a held minimum: trial 0's left arm gets a_min, 1 and 0 in turn.
        c[0] = plant::params::A_MIN;
        c[1] = 1.0;
        c[2] = 0.0;
        if t < 10 {
            // Trial 1's left arm (row 1) and trial 2's right arm (row 6) rest at a_min first, so
            // their activation is held at a_min (e = â) while they sit at their limits.
            for i in 0..MUSCLES {
                c[12 + i] = 0.0;
                c[2 * 12 + MUSCLES + i] = plant::params::A_MIN;
            }
        }
        commands.push(c);
        loads_left.push(
            (0..BATCH * 2)
                .map(|_| rng.random_range(-3.0..3.0))
                .collect(),
        );
        loads_right.push(
            (0..BATCH * 2)
                .map(|_| rng.random_range(-3.0..3.0))
                .collect(),
        );
    }
    Inputs {
        angle,
        velocity,
        commands,
        loads_left,
        loads_right,
    }
}

fn tensor(values: &[f64], dims: (usize, usize), dtype: DType) -> Tensor {
    Tensor::from_slice(values, dims, &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap()
}

/// Every output field of a state, in a fixed order.
fn fields(s: &BimanualState) -> Vec<Tensor> {
    let (vl, vr) = s.hand_velocities_world_m_s().unwrap();
    let a = &s.arms;
    let m = &a.muscle;
    let g = &a.geometry;
    vec![
        s.hand_world_m().clone(),
        vl,
        vr,
        a.joint.angle_rad.clone(),
        a.joint.velocity_rad_s.clone(),
        a.hand_position_m(),
        a.hand_velocity_m_s().unwrap(),
        m.activation.clone(),
        m.length_m.clone(),
        m.velocity_m_s.clone(),
        m.f_pe.clone(),
        m.f_ce.clone(),
        m.active.clone(),
        m.force_n.clone(),
        g.mt_length_m.clone(),
        g.mt_velocity_m_s.clone(),
        g.moment_arm_m.clone(),
    ]
}

/// Fixed pseudo-random weights for every field of every state (s_1 … s_T), scaled so each field
/// contributes O(1) per element (forces are O(100) N).
fn weights(dtype: DType, like: &[Vec<Tensor>]) -> Vec<Vec<Tensor>> {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    like.iter()
        .map(|fs| {
            fs.iter()
                .enumerate()
                .map(|(k, f)| {
                    let scale = if k == 13 { 1e-3 } else { 1.0 };
                    let n = f.elem_count();
                    let w: Vec<f64> = (0..n)
                        .map(|_| scale * rng.random_range(-1.0..1.0))
                        .collect();
                    Tensor::from_vec(w, f.shape(), &Device::Cpu)
                        .unwrap()
                        .to_dtype(dtype)
                        .unwrap()
                })
                .collect()
        })
        .collect()
}

struct Rollout {
    /// Per state s_1 … s_T, every field.
    states: Vec<Vec<Tensor>>,
}

/// Runs the rollout on `path` from the given input tensors.
fn rollout(
    path: Implementation,
    angle: &Tensor,
    velocity: &Tensor,
    commands: &[Tensor],
    loads_left: &[Tensor],
    loads_right: &[Tensor],
) -> Rollout {
    let joint = JointState::new(angle.clone(), velocity.clone()).unwrap();
    let mut state = Bimanual::reset_to_using(BATCH, &joint, path).unwrap();
    assert_eq!(state.arms.path(), path);
    let mut states = Vec::new();
    for t in 0..STEPS {
        state = Bimanual::step(&state, &commands[t], &loads_left[t], &loads_right[t]).unwrap();
        states.push(fields(&state));
    }
    Rollout { states }
}

fn objective(r: &Rollout, w: &[Vec<Tensor>]) -> Tensor {
    let mut total: Option<Tensor> = None;
    for (fs, ws) in r.states.iter().zip(w) {
        for (f, wf) in fs.iter().zip(ws) {
            let term = (f * wf).unwrap().sum_all().unwrap();
            total = Some(match total {
                None => term,
                Some(t) => (t + term).unwrap(),
            });
        }
    }
    total.unwrap()
}

fn host(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

/// Max-norm relative difference of `got` against `want`, and the largest |want|.
fn rel_diff(got: &[f64], want: &[f64]) -> (f64, f64) {
    assert_eq!(got.len(), want.len());
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = got
        .iter()
        .zip(want)
        .fold(0.0f64, |m, (g, w)| m.max((g - w).abs()));
    (diff / scale.max(f64::MIN_POSITIVE), scale)
}

/// All differentiable inputs as Vars of `dtype`.
struct Vars {
    angle: Var,
    velocity: Var,
    commands: Vec<Var>,
    loads_left: Vec<Var>,
    loads_right: Vec<Var>,
}

impl Vars {
    fn new(x: &Inputs, dtype: DType) -> Self {
        let v = |values: &[f64], dims| Var::from_tensor(&tensor(values, dims, dtype)).unwrap();
        Self {
            angle: v(&x.angle, (ROWS, 2)),
            velocity: v(&x.velocity, (ROWS, 2)),
            commands: x
                .commands
                .iter()
                .map(|c| v(c, (BATCH, 2 * MUSCLES)))
                .collect(),
            loads_left: x.loads_left.iter().map(|l| v(l, (BATCH, 2))).collect(),
            loads_right: x.loads_right.iter().map(|l| v(l, (BATCH, 2))).collect(),
        }
    }

    fn run(&self, path: Implementation) -> Rollout {
        let t = |v: &[Var]| -> Vec<Tensor> { v.iter().map(|v| v.as_tensor().clone()).collect() };
        rollout(
            path,
            self.angle.as_tensor(),
            self.velocity.as_tensor(),
            &t(&self.commands),
            &t(&self.loads_left),
            &t(&self.loads_right),
        )
    }

    /// Every input tensor with a name, in a fixed order.
    fn named(&self) -> Vec<(String, &Tensor)> {
        let mut out = vec![
            ("initial angle".to_string(), self.angle.as_tensor()),
            ("initial velocity".to_string(), self.velocity.as_tensor()),
        ];
        for (t, v) in self.commands.iter().enumerate() {
            out.push((format!("command {t}"), v.as_tensor()));
        }
        for (t, v) in self.loads_left.iter().enumerate() {
            out.push((format!("left load {t}"), v.as_tensor()));
        }
        for (t, v) in self.loads_right.iter().enumerate() {
            out.push((format!("right load {t}"), v.as_tensor()));
        }
        out
    }
}

/// The fused and reference rollouts agree on every field of every state and on the gradient of
/// the objective with respect to every input, within `tol` (max-norm relative).
fn fused_matches_reference(dtype: DType, tol: f64) {
    let x = inputs();
    let vars = Vars::new(&x, dtype);
    let fused = vars.run(Implementation::Fused);
    let reference = vars.run(Implementation::Reference);

    // Branch coverage, read from the reference trajectory.
    let field = |r: &Rollout, k: usize| -> Vec<f64> {
        r.states.iter().flat_map(|fs| host(&fs[k])).collect()
    };
    let angles = field(&reference, 3);
    let max_rad: Vec<f64> = JOINT_MAX_RAD
        .iter()
        .map(|&m| host(&tensor(&[m], (1, 1), dtype))[0])
        .collect();
    assert!(
        angles.iter().step_by(2).any(|&a| a == 0.0),
        "shoulder at its lower limit"
    );
    assert!(
        angles.iter().skip(1).step_by(2).any(|&a| a == max_rad[1]),
        "elbow at its upper limit"
    );
    let activation = field(&reference, 7);
    let a_min = host(&tensor(&[plant::params::A_MIN], (1, 1), dtype))[0];
    assert!(activation.contains(&a_min), "activation held at a_min");
    assert!(activation.contains(&1.0), "activation saturated at 1");
    let velocity = field(&reference, 9);
    assert!(velocity.iter().any(|&v| v < 0.0) && velocity.iter().any(|&v| v > 0.0));
    assert!(
        field(&reference, 12).contains(&0.0),
        "active force clipped at 0"
    );

    let names = [
        "hand world",
        "hand velocity left",
        "hand velocity right",
        "angle",
        "velocity",
        "hand own",
        "hand velocity own",
        "activation",
        "length",
        "muscle velocity",
        "f_pe",
        "f_ce",
        "active",
        "force",
        "mt length",
        "mt velocity",
        "moment arm",
    ];
    let mut worst_value = 0.0f64;
    for (k, name) in names.iter().enumerate() {
        let (d, scale) = rel_diff(&field(&fused, k), &field(&reference, k));
        worst_value = worst_value.max(d);
        assert!(
            d <= tol,
            "{dtype:?} values of `{name}`: max-norm relative difference {d:.3e} (scale {scale:.3e})"
        );
    }

    let w = weights(dtype, &reference.states);
    let gf = objective(&fused, &w).backward().unwrap();
    let gr = objective(&reference, &w).backward().unwrap();
    let mut worst_grad = 0.0f64;
    let mut compared = 0;
    for (name, t) in vars.named() {
        let a = gf.get(t).map(host);
        let b = gr.get(t).map(host);
        match (a, b) {
            (Some(a), Some(b)) => {
                let (d, scale) = rel_diff(&a, &b);
                worst_grad = worst_grad.max(d);
                assert!(
                    d <= tol,
                    "{dtype:?} gradient of `{name}`: max-norm relative difference {d:.3e} (scale {scale:.3e})\nfused     {a:?}\nreference {b:?}"
                );
                compared += a.len();
            }
            (None, None) => {}
            (a, b) => panic!(
                "{dtype:?} gradient of `{name}`: fused {} vs reference {}",
                a.is_some(),
                b.is_some()
            ),
        }
    }
    assert!(compared > 1000, "only {compared} gradient values compared");
    println!(
        "{dtype:?}: {STEPS} steps, {} fields: worst value difference {worst_value:.2e}, worst gradient difference {worst_grad:.2e} over {compared} gradient values (max-norm relative)",
        names.len()
    );
}

#[test]
fn fused_matches_reference_f64() {
    fused_matches_reference(DType::F64, 1e-10);
}

#[test]
fn fused_matches_reference_f32() {
    fused_matches_reference(DType::F32, 1e-5);
}

/// Central finite differences of the fused path in f64, for a sample of the inputs (every
/// initial-state value, 24 command values spread over the steps, 16 load values).
#[test]
fn fused_gradient_matches_finite_differences() {
    const H: f64 = 1e-6;
    let x = inputs();
    let vars = Vars::new(&x, DType::F64);
    let w = weights(DType::F64, &vars.run(Implementation::Reference).states);
    let grads = objective(&vars.run(Implementation::Fused), &w)
        .backward()
        .unwrap();

    // Evaluate the objective with one host input perturbed.
    let eval = |edit: &dyn Fn(&mut Inputs)| -> f64 {
        let mut y = inputs();
        edit(&mut y);
        let t = |v: &[Vec<f64>], dims| -> Vec<Tensor> {
            v.iter().map(|c| tensor(c, dims, DType::F64)).collect()
        };
        let r = rollout(
            Implementation::Fused,
            &tensor(&y.angle, (ROWS, 2), DType::F64),
            &tensor(&y.velocity, (ROWS, 2), DType::F64),
            &t(&y.commands, (BATCH, 2 * MUSCLES)),
            &t(&y.loads_left, (BATCH, 2)),
            &t(&y.loads_right, (BATCH, 2)),
        );
        objective(&r, &w).to_scalar::<f64>().unwrap()
    };
    let fd = |edit: &dyn Fn(&mut Inputs, f64)| {
        (eval(&|y| edit(y, H)) - eval(&|y| edit(y, -H))) / (2.0 * H)
    };
    let grad_of = |t: &Tensor, i: usize| -> f64 { grads.get(t).map(|g| host(g)[i]).unwrap_or(0.0) };

    let (mut checked, mut worst, mut largest) = (0, 0.0f64, 0.0f64);
    let mut check = |what: String, g: f64, f: f64| {
        let err = (g - f).abs();
        worst = worst.max(err / f.abs().max(1e-2));
        largest = largest.max(f.abs());
        assert!(
            err <= 1e-6 + 1e-5 * f.abs(),
            "{what}: autodiff {g} vs finite difference {f} (|diff| {err:.3e})"
        );
        checked += 1;
    };
    for i in 0..2 * ROWS {
        // Rows 1, 2 and 6 start exactly at a joint limit at rest: a perturbation of their angle
        // or velocity crosses the limit's kink, where finite differences are not a derivative.
        if [1, 2, 6].contains(&(i / 2)) {
            continue;
        }
        let f = fd(&|y, h| y.angle[i] += h);
        check(
            format!("initial angle {i}"),
            grad_of(vars.angle.as_tensor(), i),
            f,
        );
        // A row at rest has musculotendon velocity exactly 0, the kink of the force–velocity
        // curve between its shortening and lengthening branches (one-sided derivatives differ,
        // e.g. 1.546 and 1.606 for row 0's ω1): no finite difference there either.
        if x.velocity[2 * (i / 2)] == 0.0 && x.velocity[2 * (i / 2) + 1] == 0.0 {
            continue;
        }
        let f = fd(&|y, h| y.velocity[i] += h);
        check(
            format!("initial velocity {i}"),
            grad_of(vars.velocity.as_tensor(), i),
            f,
        );
    }
    for k in 0..24 {
        let (t, i) = ((k * 7) % (STEPS - 2), (k * 5 + 3) % (BATCH * 2 * MUSCLES));
        let c = x.commands[t][i];
        // Skip excitations within 1e-5 of a clip bound (kinks); clipped ones stay (both 0).
        if (c - plant::params::A_MIN).abs() < 1e-5 || (c - 1.0).abs() < 1e-5 {
            continue;
        }
        let f = fd(&|y, h| y.commands[t][i] += h);
        check(
            format!("command {t}[{i}]"),
            grad_of(vars.commands[t].as_tensor(), i),
            f,
        );
    }
    for k in 0..8 {
        let (t, i) = ((k * 3) % STEPS, k % (BATCH * 2));
        let f = fd(&|y, h| y.loads_left[t][i] += h);
        check(
            format!("left load {t}[{i}]"),
            grad_of(vars.loads_left[t].as_tensor(), i),
            f,
        );
        let f = fd(&|y, h| y.loads_right[t][i] += h);
        check(
            format!("right load {t}[{i}]"),
            grad_of(vars.loads_right[t].as_tensor(), i),
            f,
        );
    }
    assert!(checked >= 40, "only {checked} inputs checked");
    assert!(largest > 1e-2, "largest sensitivity {largest}");
    println!("checked {checked} gradients against central differences, worst |diff| / max(|fd|, 1e-2) = {worst:.2e}, largest |fd| = {largest:.3e}");
}

/// The per-arm layout (`arm::step`: excitation (N, 6), load (N, 2) in the arm's frame) agrees
/// with the reference in f64, values and gradients, over 12 steps of 6 arms.
#[test]
fn arm_layout_matches_reference() {
    use plant::{arm, ArmConstants};
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = 6;
    let steps = 12;
    let mut draw = |len: usize, lo: f64, hi: f64| -> Vec<f64> {
        (0..len).map(|_| rng.random_range(lo..hi)).collect()
    };
    let angle = Var::from_tensor(&tensor(&draw(2 * n, 0.3, 1.8), (n, 2), DType::F64)).unwrap();
    let velocity = Var::from_tensor(&tensor(&draw(2 * n, -2.0, 2.0), (n, 2), DType::F64)).unwrap();
    let excitation: Vec<Var> = (0..steps)
        .map(|_| Var::from_tensor(&tensor(&draw(n * 6, -0.1, 1.1), (n, 6), DType::F64)).unwrap())
        .collect();
    let load: Vec<Var> = (0..steps)
        .map(|_| Var::from_tensor(&tensor(&draw(n * 2, -2.0, 2.0), (n, 2), DType::F64)).unwrap())
        .collect();
    let weights: Vec<Tensor> = (0..4)
        .map(|k| {
            tensor(&draw(n * 6, -1.0, 1.0), (n, 6), DType::F64)
                .affine(if k == 2 { 1e-3 } else { 1.0 }, 0.0)
                .unwrap()
        })
        .collect();
    let run = |path: Implementation| -> (Vec<Vec<f64>>, Tensor) {
        let c = ArmConstants::new(&dev, DType::F64).unwrap();
        let joint =
            JointState::new(angle.as_tensor().clone(), velocity.as_tensor().clone()).unwrap();
        let mut s = arm::reset_using(&c, &joint, path).unwrap();
        let mut values = Vec::new();
        let mut loss = Tensor::zeros((), DType::F64, &dev).unwrap();
        for t in 0..steps {
            s = arm::step(&s, excitation[t].as_tensor(), load[t].as_tensor()).unwrap();
            let out = Tensor::cat(
                &[
                    &s.joint.angle_rad,
                    &s.joint.velocity_rad_s,
                    &s.hand_position_m(),
                ],
                1,
            )
            .unwrap();
            let fields = [
                out,
                s.muscle.activation.clone(),
                s.muscle.force_n.clone(),
                s.geometry.mt_velocity_m_s.clone(),
            ];
            for (f, w) in fields.iter().zip(&weights) {
                loss = (loss + (f * w).unwrap().sum_all().unwrap()).unwrap();
                values.push(host(f));
            }
        }
        (values, loss)
    };
    let (vf, lf) = run(Implementation::Fused);
    let (vr, lr) = run(Implementation::Reference);
    for (a, b) in vf.iter().zip(&vr) {
        let (d, _) = rel_diff(a, b);
        assert!(d <= 1e-10, "arm layout values differ by {d:.3e}");
    }
    let (gf, gr) = (lf.backward().unwrap(), lr.backward().unwrap());
    let mut inputs = vec![angle.as_tensor(), velocity.as_tensor()];
    inputs.extend(excitation.iter().map(|v| v.as_tensor()));
    inputs.extend(load.iter().map(|v| v.as_tensor()));
    let mut worst = 0.0f64;
    for t in inputs {
        match (gf.get(t), gr.get(t)) {
            (Some(a), Some(b)) => {
                let (d, _) = rel_diff(&host(a), &host(b));
                worst = worst.max(d);
                assert!(d <= 1e-10, "arm layout gradient differs by {d:.3e}");
            }
            (None, None) => {}
            _ => panic!("gradient present on one path only"),
        }
    }
    println!("arm layout: worst gradient difference {worst:.2e}");
}

/// A state whose field was replaced after a fused step is stepped from its fields, not from the
/// stale packed tensor; `detach` keeps the fused packing and changes no value.
#[test]
fn replaced_fields_and_detach() {
    let x = inputs();
    let dtype = DType::F64;
    let joint = JointState::new(
        tensor(&x.angle, (ROWS, 2), dtype),
        tensor(&x.velocity, (ROWS, 2), dtype),
    )
    .unwrap();
    let c = |t: usize| tensor(&x.commands[t], (BATCH, 12), dtype);
    let l = |t: usize| tensor(&x.loads_left[t], (BATCH, 2), dtype);
    let r = |t: usize| tensor(&x.loads_right[t], (BATCH, 2), dtype);
    let step = |s: &BimanualState, t: usize| Bimanual::step(s, &c(t), &l(t), &r(t)).unwrap();
    let fused = step(&Bimanual::reset_to(BATCH, &joint).unwrap(), 0);

    // Replace the joint velocity of the fused state; the reference gets the same fields.
    let mut edited = fused.clone();
    edited.arms.joint.velocity_rad_s = (&fused.arms.joint.velocity_rad_s * 0.5).unwrap();
    let reference_start =
        Bimanual::reset_to_using(BATCH, &joint, Implementation::Reference).unwrap();
    let mut reference = step(&reference_start, 0);
    reference.arms.joint = edited.arms.joint.clone();
    reference.arms.muscle = edited.arms.muscle.clone();
    reference.arms.geometry = edited.arms.geometry.clone();
    let a = host(step(&edited, 1).hand_world_m());
    let b = host(step(&reference, 1).hand_world_m());
    let stale = host(step(&fused, 1).hand_world_m());
    let (d, _) = rel_diff(&a, &b);
    assert!(d <= 1e-12, "edited fused state vs reference: {d:.3e}");
    let (d_stale, _) = rel_diff(&stale, &b);
    assert!(d_stale > 1e-9, "the edit must matter ({d_stale:.3e})");

    // Detach: bit-identical continuation.
    let mut s1 = fused.clone();
    let mut s2 = fused.detach();
    for t in 1..10 {
        s1 = step(&s1, t);
        s2 = step(&s2.detach(), t);
    }
    let bits = |s: &BimanualState| -> Vec<u64> {
        fields(s).iter().flat_map(host).map(f64::to_bits).collect()
    };
    assert_eq!(bits(&s1), bits(&s2), "detach changed a value");
}
