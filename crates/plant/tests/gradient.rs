//! Gradient test: d(hand positions after 20 steps)/d(every excitation of every step) by candle's
//! autodiff equals central finite differences, in f64, through the whole two-arm plant
//! (command split, mirrored loads, muscles, skeleton, geometry, world frame).

use candle_core::{Device, Tensor, Var};
use plant::{Bimanual, BimanualState, JointState};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STEPS: usize = 20;
const BATCH: usize = 2;
const H: f64 = 1e-6;

struct Setup {
    initial: BimanualState,
    /// STEPS × (BATCH × 12) excitations, row-major per step.
    commands: Vec<Vec<f64>>,
    load_left: Tensor,
    load_right: Tensor,
    /// (BATCH, 4) weights of [left x, left y, right x, right y] in the objective.
    weights: Tensor,
}

fn setup() -> Setup {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Four different joint states (2B rows: left arm rows 0..B, right B..2B), two of them moving.
    let angle = Tensor::new(&[[0.8f64, 1.5], [1.0, 1.2], [0.6, 1.9], [0.9, 1.4]], &dev).unwrap();
    let velocity =
        Tensor::new(&[[0.0f64, 0.0], [0.5, -0.7], [0.0, 0.0], [-0.3, 0.4]], &dev).unwrap();
    let joint = JointState::new(angle, velocity).unwrap();
    let initial = Bimanual::reset_to(BATCH, &joint).unwrap();
    let commands = (0..STEPS)
        .map(|_| {
            (0..BATCH * 12)
                .map(|_| rng.random_range(0.05..0.6))
                .collect()
        })
        .collect();
    let load_left = Tensor::new(&[[0.7f64, -0.4], [0.0, 0.0]], &dev).unwrap();
    let load_right = Tensor::new(&[[-0.2f64, 0.3], [1.1, 0.5]], &dev).unwrap();
    let w: Vec<f64> = (0..BATCH * 4)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let weights = Tensor::from_vec(w, (BATCH, 4), &dev).unwrap();
    Setup {
        initial,
        commands,
        load_left,
        load_right,
        weights,
    }
}

/// Objective Σ w ∘ [left hand, right hand] (world, m) after STEPS steps.
fn objective(s: &Setup, commands: &[Tensor]) -> Tensor {
    let mut state = s.initial.clone();
    for c in commands {
        state = Bimanual::step(&state, c, &s.load_left, &s.load_right).unwrap();
    }
    let (l, r) = state.hand_positions_world_m().unwrap();
    Tensor::cat(&[l, r], 1)
        .unwrap()
        .mul(&s.weights)
        .unwrap()
        .sum_all()
        .unwrap()
}

fn tensor(values: &[f64]) -> Tensor {
    Tensor::from_slice(values, (BATCH, 12), &Device::Cpu).unwrap()
}

#[test]
fn gradient_matches_finite_differences() {
    let s = setup();
    let vars: Vec<Var> = s
        .commands
        .iter()
        .map(|c| Var::from_tensor(&tensor(c)).unwrap())
        .collect();
    let inputs: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().clone()).collect();
    let grads = objective(&s, &inputs).backward().unwrap();

    let (mut worst, mut largest, mut checked) = (0.0f64, 0.0f64, 0);
    for (t, var) in vars.iter().enumerate() {
        // The hand position of s_20 depends on commands u(0..=17) only: u(t) sets a(t+1), whose
        // force accelerates the joints in step t+1, which moves the angle in step t+2. The
        // last two commands have no path in the graph, and their finite differences must be 0.
        let g = match grads.get(var.as_tensor()) {
            Some(g) => g.flatten_all().unwrap().to_vec1::<f64>().unwrap(),
            None => {
                assert!(t >= STEPS - 2, "no gradient for the command of step {t}");
                vec![0.0; BATCH * 12]
            }
        };
        for i in 0..BATCH * 12 {
            let eval = |delta: f64| {
                let cmds: Vec<Tensor> = (0..STEPS)
                    .map(|u| {
                        let mut c = s.commands[u].clone();
                        if u == t {
                            c[i] += delta;
                        }
                        tensor(&c)
                    })
                    .collect();
                objective(&s, &cmds).to_scalar::<f64>().unwrap()
            };
            let fd = (eval(H) - eval(-H)) / (2.0 * H);
            let err = (g[i] - fd).abs();
            worst = worst.max(err / fd.abs().max(1e-3));
            largest = largest.max(fd.abs());
            assert!(
                err <= 1e-8 + 1e-5 * fd.abs(),
                "step {t} input {i}: autodiff {} vs finite difference {fd} (|diff| {err:.3e})",
                g[i]
            );
            checked += 1;
        }
    }
    // The check is not vacuous: late commands have little effect, early ones a lot.
    assert!(largest > 1e-3, "largest sensitivity {largest}");
    println!("checked {checked} gradients, worst |diff| / max(|fd|, 1e-3) = {worst:.2e}, largest |fd| = {largest:.3e}");
}
