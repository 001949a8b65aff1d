//! Shared helpers for the integration tests: seeded tensors and an independent plain-f64
//! reference implementation of the three models (loops over samples and units, PyTorch's
//! GRUCell equations written out), used to check the candle models.

#![allow(dead_code)]

use candle_core::{DType, Device, Tensor};
use controllers::{build, Controller, Lesion, ModelSpec, SENSORY_INPUTS};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};

pub fn model(spec: ModelSpec, seed: u64, dtype: DType) -> Box<dyn Controller> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    build(spec, SENSORY_INPUTS, &mut rng, &Device::Cpu, dtype).unwrap()
}

/// U(lo, hi) values, row-major.
pub fn uniform(rng: &mut ChaCha8Rng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    let d = Uniform::new(lo, hi).unwrap();
    (0..n).map(|_| d.sample(rng)).collect()
}

/// A (rows, cols) tensor of U(lo, hi) values.
pub fn uniform_tensor(
    rng: &mut ChaCha8Rng,
    rows: usize,
    cols: usize,
    lo: f64,
    hi: f64,
    dtype: DType,
) -> Tensor {
    Tensor::from_vec(
        uniform(rng, rows * cols, lo, hi),
        (rows, cols),
        &Device::Cpu,
    )
    .unwrap()
    .to_dtype(dtype)
    .unwrap()
}

/// `steps` sensory inputs (batch, 34), U(−1, 1).
pub fn inputs(seed: u64, steps: usize, batch: usize, dtype: DType) -> Vec<Tensor> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..steps)
        .map(|_| uniform_tensor(&mut rng, batch, SENSORY_INPUTS, -1.0, 1.0, dtype))
        .collect()
}

pub fn to_vec(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

pub fn bits_equal(a: &Tensor, b: &Tensor) -> bool {
    let (a, b) = (to_vec(a), to_vec(b));
    a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Gives every GRU bias a non-zero value (their init is 0) so references exercise them.
pub fn randomise_biases(ctrl: &dyn Controller, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (name, var) in ctrl.parameters().iter() {
        if name.contains(".bias") {
            let n = var.elem_count();
            let v = Tensor::from_vec(uniform(&mut rng, n, -0.5, 0.5), n, &Device::Cpu).unwrap();
            ctrl.parameters().set(name, &v).unwrap();
        }
    }
}

fn sigmoid(v: f64) -> f64 {
    1.0 / (1.0 + (-v).exp())
}

/// y = W v for a row-major (rows, cols) W.
fn matvec(w: &[f64], rows: usize, cols: usize, v: &[f64]) -> Vec<f64> {
    assert_eq!(w.len(), rows * cols);
    assert_eq!(v.len(), cols);
    (0..rows)
        .map(|i| (0..cols).map(|j| w[i * cols + j] * v[j]).sum())
        .collect()
}

struct RefGru {
    w_ih: Vec<f64>,
    w_hh: Vec<f64>,
    b_ih: Vec<f64>,
    b_hh: Vec<f64>,
    input: usize,
    hidden: usize,
}

impl RefGru {
    fn load(ctrl: &dyn Controller, prefix: &str, input: usize, hidden: usize) -> Self {
        let p = |n: &str| to_vec(ctrl.parameters().get(&format!("{prefix}.{n}")).unwrap());
        Self {
            w_ih: p("weight_ih"),
            w_hh: p("weight_hh"),
            b_ih: p("bias_ih"),
            b_hh: p("bias_hh"),
            input,
            hidden,
        }
    }

    fn step(&self, x: &[f64], h: &[f64]) -> Vec<f64> {
        let hs = self.hidden;
        let gi = matvec(&self.w_ih, 3 * hs, self.input, x);
        let gh = matvec(&self.w_hh, 3 * hs, hs, h);
        (0..hs)
            .map(|j| {
                let r = sigmoid(gi[j] + self.b_ih[j] + gh[j] + self.b_hh[j]);
                let z = sigmoid(gi[hs + j] + self.b_ih[hs + j] + gh[hs + j] + self.b_hh[hs + j]);
                let n = (gi[2 * hs + j]
                    + self.b_ih[2 * hs + j]
                    + r * (gh[2 * hs + j] + self.b_hh[2 * hs + j]))
                    .tanh();
                (1.0 - z) * n + z * h[j]
            })
            .collect()
    }
}

/// Per-step outputs of the reference: u (B·12 row-major), and for bilateral models h_L, h_R
/// (B·64) and taps v_L, v_R (B·12).
pub struct RefStep {
    pub u: Vec<f64>,
    pub h_left: Vec<f64>,
    pub h_right: Vec<f64>,
    pub v_left: Vec<f64>,
    pub v_right: Vec<f64>,
}

/// Runs the reference model of `ctrl`'s spec with `ctrl`'s parameter values over `xs`.
pub fn reference_rollout(ctrl: &dyn Controller, xs: &[Tensor], lesion: Lesion) -> Vec<RefStep> {
    let xs: Vec<Vec<Vec<f64>>> = xs
        .iter()
        .map(|x| x.to_dtype(DType::F64).unwrap().to_vec2().unwrap())
        .collect();
    let batch = xs[0].len();
    let p = |n: &str| to_vec(ctrl.parameters().get(n).unwrap());
    let bias = p("readout.bias");
    match ctrl.spec() {
        ModelSpec::Monolithic => {
            let gru = RefGru::load(ctrl, "gru", SENSORY_INPUTS, 128);
            let w = p("readout.weight");
            let mut h = vec![vec![0.0; 128]; batch];
            xs.iter()
                .map(|x| {
                    let mut u = Vec::new();
                    for b in 0..batch {
                        h[b] = gru.step(&x[b], &h[b]);
                        let v = matvec(&w, 12, 128, &h[b]);
                        u.extend(v.iter().zip(&bias).map(|(v, c)| sigmoid(v + c)));
                    }
                    RefStep {
                        u,
                        h_left: vec![],
                        h_right: vec![],
                        v_left: vec![],
                        v_right: vec![],
                    }
                })
                .collect()
        }
        spec => {
            let lag = spec.channel_lag();
            let input = SENSORY_INPUTS + if lag.is_some() { 64 } else { 0 };
            let gl = RefGru::load(ctrl, "gru_left", input, 64);
            let gr = RefGru::load(ctrl, "gru_right", input, 64);
            let wl = p("readout_left.weight");
            let wr = p("readout_right.weight");
            let (crl, clr) = if lag.is_some() {
                (
                    p("channel_right_to_left.weight"),
                    p("channel_left_to_right.weight"),
                )
            } else {
                (vec![], vec![])
            };
            // hist[t] = hidden states after step t (per sample), for t = 0, 1, ...
            let mut hist_l: Vec<Vec<Vec<f64>>> = Vec::new();
            let mut hist_r: Vec<Vec<Vec<f64>>> = Vec::new();
            let zero = vec![0.0; 64];
            let mut out = Vec::new();
            for (t, x) in xs.iter().enumerate() {
                let (mut hl_t, mut hr_t) = (Vec::new(), Vec::new());
                let mut step = RefStep {
                    u: vec![],
                    h_left: vec![],
                    h_right: vec![],
                    v_left: vec![],
                    v_right: vec![],
                };
                for b in 0..batch {
                    let prev = |hist: &Vec<Vec<Vec<f64>>>, age: usize| -> Vec<f64> {
                        if t >= age {
                            hist[t - age][b].clone()
                        } else {
                            zero.clone()
                        }
                    };
                    let (hl_prev, hr_prev) = (prev(&hist_l, 1), prev(&hist_r, 1));
                    let (xl, xr) = match lag {
                        None => (x[b].clone(), x[b].clone()),
                        Some(l) => {
                            let mut c_l = matvec(&crl, 64, 64, &prev(&hist_r, l));
                            let mut c_r = matvec(&clr, 64, 64, &prev(&hist_l, l));
                            if !lesion.right_to_left_open() {
                                c_l.iter_mut().for_each(|v| *v = 0.0);
                            }
                            if !lesion.left_to_right_open() {
                                c_r.iter_mut().for_each(|v| *v = 0.0);
                            }
                            ([x[b].clone(), c_l].concat(), [x[b].clone(), c_r].concat())
                        }
                    };
                    let hl = gl.step(&xl, &hl_prev);
                    let hr = gr.step(&xr, &hr_prev);
                    let mut vl = matvec(&wl, 12, 64, &hl);
                    let mut vr = matvec(&wr, 12, 64, &hr);
                    if !lesion.left_acts() {
                        vl.iter_mut().for_each(|v| *v = 0.0);
                    }
                    if !lesion.right_acts() {
                        vr.iter_mut().for_each(|v| *v = 0.0);
                    }
                    for i in 0..12 {
                        step.u.push(sigmoid(vl[i] + vr[i] + bias[i]));
                    }
                    step.h_left.extend(&hl);
                    step.h_right.extend(&hr);
                    step.v_left.extend(&vl);
                    step.v_right.extend(&vr);
                    hl_t.push(hl);
                    hr_t.push(hr);
                }
                hist_l.push(hl_t);
                hist_r.push(hr_t);
                out.push(step);
            }
            out
        }
    }
}

/// The steps of `ctrl` over the inputs `xs` (each (B, 34)) from the zero state under `lesion`.
pub fn rollout(
    ctrl: &dyn Controller,
    xs: &[Tensor],
    lesion: Lesion,
) -> Vec<controllers::StepOutput> {
    let mut state = ctrl.zero_state(xs[0].dim(0).unwrap()).unwrap();
    xs.iter()
        .map(|x| {
            let out = ctrl.step(x, &state, lesion).unwrap();
            state = out.state.clone();
            out
        })
        .collect()
}

/// A bilateral w/ CC model at δ = 5 with `channel_width` W, drawn from seed `seed` (f32, fused).
pub fn cc5_of_width(channel_width: usize, seed: u64) -> controllers::Result<Box<dyn Controller>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    controllers::build_with(
        ModelSpec::BilateralCc { delay_steps: 5 },
        controllers::BuildOptions {
            channel_width,
            ..Default::default()
        },
        SENSORY_INPUTS,
        &mut rng,
        &Device::Cpu,
        DType::F32,
    )
}
