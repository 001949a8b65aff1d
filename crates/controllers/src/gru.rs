//! A GRU cell with PyTorch's `GRUCell` equations, gate order and parameter layout.
//!
//! With x (B, in), h (B, H), stacked weights W_ih (3H, in), W_hh (3H, H) and biases b_ih, b_hh
//! (3H), gates in the order (r, z, n):
//!
//! ```text
//! r  = σ(W_ir x + b_ir + W_hr h + b_hr)
//! z  = σ(W_iz x + b_iz + W_hz h + b_hz)
//! n  = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn))
//! h' = (1 − z) ⊙ n + z ⊙ h
//! ```
//!
//! Three implementations of one step, which the tests assert agree in values and gradients:
//! - [`GruCell::step`], the fast path used by the models: the whole step (both gate-stacked
//!   projections with their biases and the gate arithmetic) as one CPU op with a hand-written
//!   backward (`fused/gru.rs`, gate kernel in `fused/gates.rs`). Its weight gradients are
//!   accumulated by [`crate::backward`], which models using it must be differentiated with (a
//!   plain `Tensor::backward` fails with an error saying so). On a non-CPU device it falls back
//!   to the composed path. [`GruCell::step_split`] is the same op for an input that arrives in
//!   two parts ([x; c], the channel model's observation and message), read without
//!   concatenating them.
//! - [`GruCell::step_composed`]: the same two gate-stacked matmuls as composed candle ops
//!   (transposed weights, each bias added as a (B, 1)·(1, 3H) outer product with a ones column,
//!   whose backward is a matmul instead of candle's slow broadcast sum), the gate arithmetic as
//!   candle ops, tanh
//!   computed as 2σ(2x) − 1 (candle's tanh is ~5× slower than its sigmoid, CANDLE_NOTES.md) and
//!   h' = n + z ⊙ (h − n).
//! - [`GruCell::step_reference`]: the readable per-gate equations above, with `broadcast_add`
//!   biases and candle's `tanh`.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::ops::sigmoid;
use rand_chacha::ChaCha8Rng;

use fused::Implementation;

use crate::error::{Error, Result};
use crate::fused::gru::{GruStep, Wiring};
use crate::init::{tensor_from_f64, Init};
use crate::parameters::Parameters;

/// tanh(x) = 2σ(2x) − 1, same shape as `x`.
pub(crate) fn tanh_via_sigmoid(x: &Tensor) -> Result<Tensor> {
    Ok(sigmoid(&x.affine(2.0, 0.0)?)?.affine(2.0, -1.0)?)
}

/// `ones (B, 1) · bias (1, N)`: the bias broadcast to (B, N) through a matmul, whose backward
/// (onesᵀ · grad) is much cheaper than that of `broadcast_add` in candle 0.11.
pub(crate) fn bias_rows(ones: &Tensor, bias: &Tensor) -> Result<Tensor> {
    Ok(ones.matmul(&bias.unsqueeze(0)?)?)
}

/// A (B, 1) column of ones in `like`'s dtype and device.
pub(crate) fn ones_column(batch: usize, like: &Tensor) -> Result<Tensor> {
    Ok(Tensor::ones((batch, 1), like.dtype(), like.device())?)
}

/// Checks that `t` is (batch, `cols`); returns the batch size.
pub(crate) fn check_2d(op: &'static str, t: &Tensor, cols: usize) -> Result<usize> {
    match t.dims() {
        &[b, c] if c == cols => Ok(b),
        other => Err(Error::Shape {
            op,
            expected: format!("(batch, {cols})"),
            got: other.to_vec(),
        }),
    }
}

/// One GRU cell (PyTorch `GRUCell` layout). Parameters, registered under `prefix`:
/// `weight_ih` (3H, in), `weight_hh` (3H, H), `bias_ih` (3H), `bias_hh` (3H).
#[derive(Debug, Clone)]
pub struct GruCell {
    weight_ih: Var,
    weight_hh: Var,
    bias_ih: Var,
    bias_hh: Var,
    input_size: usize,
    hidden_size: usize,
}

impl GruCell {
    /// Creates the cell's four parameters in `params` (in the order `weight_ih`, `weight_hh`,
    /// `bias_ih`, `bias_hh`), drawn from `rng` in that order by `init` ([`Init::gru`]): under
    /// MotorNet's GRU policy W_ih Xavier-uniform on the stacked (3H, in) tensor, W_hh orthogonal
    /// on the stacked (3H, H) tensor (so W_hhᵀ W_hh = I_H), biases zero (drawing nothing); under
    /// PyTorch's defaults all four U(−1/√H, 1/√H).
    ///
    /// # Errors
    /// [`Error::OutOfRange`] for a zero size; candle errors.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn init(
        params: &mut Parameters,
        prefix: &str,
        input_size: usize,
        hidden_size: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        let g = 3 * hidden_size;
        let [w_ih, w_hh, b_ih, b_hh] = init.gru(input_size, hidden_size, rng)?;
        let weight_ih = params.push(
            &format!("{prefix}.weight_ih"),
            tensor_from_f64(w_ih, &[g, input_size], device, dtype)?,
        )?;
        let weight_hh = params.push(
            &format!("{prefix}.weight_hh"),
            tensor_from_f64(w_hh, &[g, hidden_size], device, dtype)?,
        )?;
        let bias_ih = params.push(
            &format!("{prefix}.bias_ih"),
            tensor_from_f64(b_ih, &[g], device, dtype)?,
        )?;
        let bias_hh = params.push(
            &format!("{prefix}.bias_hh"),
            tensor_from_f64(b_hh, &[g], device, dtype)?,
        )?;
        Ok(Self {
            weight_ih,
            weight_hh,
            bias_ih,
            bias_hh,
            input_size,
            hidden_size,
        })
    }

    /// Input width `in`.
    pub fn input_size(&self) -> usize {
        self.input_size
    }

    /// Hidden width H.
    pub fn hidden_size(&self) -> usize {
        self.hidden_size
    }

    /// The stacked input weight W_ih (3H, in).
    pub fn weight_ih(&self) -> &Var {
        &self.weight_ih
    }

    /// The stacked recurrent weight W_hh (3H, H).
    pub fn weight_hh(&self) -> &Var {
        &self.weight_hh
    }

    fn check(&self, x: &Tensor, h: &Tensor) -> Result<usize> {
        let b = check_2d("GruCell::step input x", x, self.input_size)?;
        let bh = check_2d("GruCell::step hidden h", h, self.hidden_size)?;
        if b != bh {
            return Err(Error::Shape {
                op: "GruCell::step hidden h",
                expected: format!("({b}, {})", self.hidden_size),
                got: h.dims().to_vec(),
            });
        }
        Ok(b)
    }

    /// The (B, 3H) projections gi = x W_ihᵀ + b_ih, gh = h W_hhᵀ + b_hh as composed candle ops: transposed-weight
    /// matmuls and each bias added as a ones-column outer product.
    fn projections_composed(
        &self,
        x: &Tensor,
        h: &Tensor,
        batch: usize,
    ) -> Result<(Tensor, Tensor)> {
        let ones = ones_column(batch, x)?;
        let gi = (x.matmul(&self.weight_ih.t()?)? + bias_rows(&ones, &self.bias_ih)?)?;
        let gh = (h.matmul(&self.weight_hh.t()?)? + bias_rows(&ones, &self.bias_hh)?)?;
        Ok((gi, gh))
    }

    /// One step with the chosen implementation: [`GruCell::step`] for [`Implementation::Fused`],
    /// [`GruCell::step_reference`] for [`Implementation::Reference`].
    ///
    /// # Errors
    /// As the chosen step.
    pub fn step_with(&self, kernels: Implementation, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        match kernels {
            Implementation::Fused => self.step(x, h),
            Implementation::Reference => self.step_reference(x, h),
        }
    }

    /// One step, fast path: x (B, in), h (B, H) → h' (B, H), one fused op on the CPU.
    /// Differentiate through it with [`crate::backward`].
    ///
    /// # Errors
    /// [`Error::Shape`] for mismatched inputs; candle errors.
    pub fn step(&self, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        if !x.device().is_cpu() {
            return self.step_composed(x, h);
        }
        self.check(x, h)?;
        let h = h.contiguous()?;
        let op = GruStep::new(
            Wiring::Whole,
            self.weight_hh.as_tensor(),
            self.bias_ih.as_tensor(),
            self.bias_hh.as_tensor(),
            self.hidden_size,
        );
        Ok(x.apply_op3(&h, self.weight_ih.as_tensor(), fused::op::Op3(op))?)
    }

    /// One step whose input arrives in two parts, x (B, in_x) and c (B, in − in_x), with the
    /// chosen implementation: the same as [`GruCell::step_with`] of [x; c]. The fused one takes
    /// the parts as they are ([`GruCell::step_split`]); the reference concatenates them.
    ///
    /// # Errors
    /// As the chosen step.
    pub fn step_split_with(
        &self,
        kernels: Implementation,
        x: &Tensor,
        c: &Tensor,
        h: &Tensor,
    ) -> Result<Tensor> {
        match kernels {
            Implementation::Fused => self.step_split(x, c, h),
            Implementation::Reference => self.step_reference(&Tensor::cat(&[x, c], 1)?, h),
        }
    }

    /// [`GruCell::step`] of the input [x; c] (B, in) given as its parts x (B, in_x) and
    /// c (B, in − in_x), without forming the concatenation: one fused op reads both parts and
    /// returns both their gradients. Values and gradients equal those of `step` of the
    /// concatenation. When neither part nor h is tracked (constants only), it is that step, so
    /// that the op, whose W_ih is then held rather than a graph input, is never left out of the
    /// graph while its weights need gradients.
    ///
    /// # Errors
    /// [`Error::Shape`] for mismatched inputs; candle errors.
    pub fn step_split(&self, x: &Tensor, c: &Tensor, h: &Tensor) -> Result<Tensor> {
        let (batch, in_x) = match x.dims() {
            &[b, w] => (b, w),
            other => {
                return Err(Error::Shape {
                    op: "GruCell::step_split input x",
                    expected: "(batch, in_x)".into(),
                    got: other.to_vec(),
                })
            }
        };
        let in_c = self.input_size.saturating_sub(in_x);
        if in_x > self.input_size || c.dims() != [batch, in_c] {
            return Err(Error::Shape {
                op: "GruCell::step_split input c",
                expected: format!("({batch}, {} − {in_x})", self.input_size),
                got: c.dims().to_vec(),
            });
        }
        let tracked = x.track_op() || c.track_op() || h.track_op();
        if !x.device().is_cpu() || !tracked {
            return self.step(&Tensor::cat(&[x, c], 1)?, h);
        }
        let h = h.contiguous()?;
        check_2d("GruCell::step hidden h", &h, self.hidden_size)?;
        if h.dims()[0] != batch {
            return Err(Error::Shape {
                op: "GruCell::step hidden h",
                expected: format!("({batch}, {})", self.hidden_size),
                got: h.dims().to_vec(),
            });
        }
        let op = GruStep::new(
            Wiring::Split {
                weight_ih: self.weight_ih.as_tensor().clone(),
            },
            self.weight_hh.as_tensor(),
            self.bias_ih.as_tensor(),
            self.bias_hh.as_tensor(),
            self.hidden_size,
        );
        Ok(x.apply_op3(c, &h, fused::op::Op3(op))?)
    }

    /// One step with the gate arithmetic as composed candle ops: x (B, in), h (B, H) → h'
    /// (B, H).
    ///
    /// # Errors
    /// [`Error::Shape`] for mismatched inputs; candle errors.
    pub fn step_composed(&self, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        let b = self.check(x, h)?;
        let hs = self.hidden_size;
        let (gi, gh) = self.projections_composed(x, h, b)?;
        let rz = sigmoid(&(gi.narrow(1, 0, 2 * hs)? + gh.narrow(1, 0, 2 * hs)?)?)?;
        let r = rz.narrow(1, 0, hs)?;
        let z = rz.narrow(1, hs, hs)?;
        let n = tanh_via_sigmoid(&(gi.narrow(1, 2 * hs, hs)? + (r * gh.narrow(1, 2 * hs, hs)?)?)?)?;
        Ok((&n + (z * (h - &n)?)?)?)
    }

    /// One step, readable reference: the equations of the module docs gate by gate, with
    /// `broadcast_add` biases and candle's `tanh`. Same shapes and result as [`GruCell::step`].
    ///
    /// # Errors
    /// [`Error::Shape`] for mismatched inputs; candle errors.
    pub fn step_reference(&self, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        self.check(x, h)?;
        let hs = self.hidden_size;
        let w_ih = self.weight_ih.as_tensor();
        let w_hh = self.weight_hh.as_tensor();
        let b_ih = self.bias_ih.as_tensor();
        let b_hh = self.bias_hh.as_tensor();
        let gate = |k: usize, w: &Tensor, b: &Tensor, v: &Tensor| -> Result<Tensor> {
            let wk = w.narrow(0, k * hs, hs)?;
            let bk = b.narrow(0, k * hs, hs)?;
            Ok(v.matmul(&wk.t()?)?.broadcast_add(&bk)?)
        };
        let r = sigmoid(&(gate(0, w_ih, b_ih, x)? + gate(0, w_hh, b_hh, h)?)?)?;
        let z = sigmoid(&(gate(1, w_ih, b_ih, x)? + gate(1, w_hh, b_hh, h)?)?)?;
        let n = (gate(2, w_ih, b_ih, x)? + (&r * gate(2, w_hh, b_hh, h)?)?)?.tanh()?;
        let one_minus_z = z.affine(-1.0, 1.0)?;
        Ok(((one_minus_z * n)? + (z * h)?)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    use crate::init::xavier_uniform;
    use crate::test_support::{assert_central_differences, values};

    fn sig(v: f64) -> f64 {
        1.0 / (1.0 + (-v).exp())
    }

    /// A cell with 2 inputs and 3 hidden units and the given weights (row-major, PyTorch layout).
    fn small_cell(
        dtype: DType,
        w_ih: &[f64; 18],
        w_hh: &[f64; 27],
        b_ih: &[f64; 9],
        b_hh: &[f64; 9],
    ) -> GruCell {
        let mut params = Parameters::new();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let cell = GruCell::init(
            &mut params,
            "gru",
            2,
            3,
            Init::MotorNet,
            &mut rng,
            &Device::Cpu,
            dtype,
        )
        .unwrap();
        let t = |v: &[f64], s: &[usize]| Tensor::from_vec(v.to_vec(), s, &Device::Cpu).unwrap();
        params.set("gru.weight_ih", &t(w_ih, &[9, 2])).unwrap();
        params.set("gru.weight_hh", &t(w_hh, &[9, 3])).unwrap();
        params.set("gru.bias_ih", &t(b_ih, &[9])).unwrap();
        params.set("gru.bias_hh", &t(b_hh, &[9])).unwrap();
        cell
    }

    /// The hand-computed case: PyTorch's equations written out element by element in f64,
    /// independent of the candle code.
    #[test]
    fn step_matches_a_hand_computed_case() {
        let w_ih: [f64; 18] = [
            0.1, -0.2, 0.3, 0.4, -0.5, 0.6, // r rows
            0.7, -0.8, 0.9, 0.05, -0.15, 0.25, // z rows
            0.35, -0.45, 0.55, 0.65, -0.75, 0.85, // n rows
        ];
        let w_hh: [f64; 27] = [
            0.2, 0.1, -0.1, -0.3, 0.2, 0.4, 0.5, -0.6, 0.1, // r rows
            0.3, -0.2, 0.2, 0.1, 0.1, -0.4, -0.2, 0.3, 0.6, // z rows
            -0.5, 0.4, 0.3, 0.2, -0.1, 0.7, 0.6, 0.2, -0.3, // n rows
        ];
        let b_ih: [f64; 9] = [0.01, -0.02, 0.03, 0.04, -0.05, 0.06, 0.07, -0.08, 0.09];
        let b_hh: [f64; 9] = [-0.03, 0.02, 0.05, -0.01, 0.04, -0.06, 0.02, 0.03, -0.04];
        let xs = [[0.5, -1.0], [2.0, 0.25]];
        let hs = [[0.1, -0.2, 0.3], [-0.7, 0.4, 0.0]];

        let mut expected = Vec::new();
        for (x, h) in xs.iter().zip(&hs) {
            let ix = |row: usize| b_ih[row] + w_ih[2 * row] * x[0] + w_ih[2 * row + 1] * x[1];
            let hh = |row: usize| b_hh[row] + (0..3).map(|c| w_hh[3 * row + c] * h[c]).sum::<f64>();
            for (j, h_j) in h.iter().enumerate() {
                let r = sig(ix(j) + hh(j));
                let z = sig(ix(3 + j) + hh(3 + j));
                let n = (ix(6 + j) + r * hh(6 + j)).tanh();
                expected.push((1.0 - z) * n + z * h_j);
            }
        }

        for (dtype, tol) in [(DType::F64, 1e-12), (DType::F32, 2e-6)] {
            let cell = small_cell(dtype, &w_ih, &w_hh, &b_ih, &b_hh);
            let x = Tensor::new(&xs, &Device::Cpu)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            let h = Tensor::new(&hs, &Device::Cpu)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            for out in [
                cell.step(&x, &h).unwrap(),
                cell.step_reference(&x, &h).unwrap(),
            ] {
                let got: Vec<f64> = out
                    .to_dtype(DType::F64)
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap();
                for (g, e) in got.iter().zip(&expected) {
                    assert!((g - e).abs() < tol, "{dtype:?}: got {g}, expected {e}");
                }
            }
        }
    }

    fn random_tensor(rng: &mut ChaCha8Rng, shape: &[usize]) -> Tensor {
        let n = shape.iter().product();
        let v = xavier_uniform(n, 1, rng).unwrap();
        Tensor::from_vec(v, shape, &Device::Cpu)
            .unwrap()
            .affine(3.0, 0.0)
            .unwrap()
    }

    fn random_cell(rng: &mut ChaCha8Rng, input: usize, hidden: usize) -> (GruCell, Parameters) {
        let mut params = Parameters::new();
        let cell = GruCell::init(
            &mut params,
            "gru",
            input,
            hidden,
            Init::MotorNet,
            rng,
            &Device::Cpu,
            DType::F64,
        )
        .unwrap();
        // Non-zero biases so that their gradients are exercised too.
        params
            .set("gru.bias_ih", &random_tensor(rng, &[3 * hidden]))
            .unwrap();
        params
            .set("gru.bias_hh", &random_tensor(rng, &[3 * hidden]))
            .unwrap();
        (cell, params)
    }

    #[derive(Debug, Clone, Copy)]
    enum Path {
        Fused,
        Composed,
        Reference,
    }

    /// Loss = Σ c ⊙ h₂ after two steps, so gradients go through the recurrence.
    fn two_step_loss(cell: &GruCell, path: Path, x: &Tensor, h0: &Tensor, c: &Tensor) -> Tensor {
        let f = |x: &Tensor, h: &Tensor| match path {
            Path::Fused => cell.step(x, h).unwrap(),
            Path::Composed => cell.step_composed(x, h).unwrap(),
            Path::Reference => cell.step_reference(x, h).unwrap(),
        };
        let h1 = f(x, h0);
        let h2 = f(&x.affine(-0.5, 0.1).unwrap(), &h1);
        (h2 * c).unwrap().sum_all().unwrap()
    }

    #[test]
    fn fused_composed_and_reference_paths_agree_in_values_and_gradients() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let (cell, params) = random_cell(&mut rng, 5, 4);
        let x = Var::from_tensor(&random_tensor(&mut rng, &[3, 5])).unwrap();
        let h0 = Var::from_tensor(&random_tensor(&mut rng, &[3, 4])).unwrap();
        let c = random_tensor(&mut rng, &[3, 4]);
        let lr = two_step_loss(&cell, Path::Reference, &x, &h0, &c);
        let gr = lr.backward().unwrap();
        let lr_v = lr.to_scalar::<f64>().unwrap();
        let mut wrt: Vec<(String, Var)> = params
            .iter()
            .map(|(n, v)| (n.to_string(), v.clone()))
            .collect();
        wrt.push(("x".into(), x.clone()));
        wrt.push(("h0".into(), h0.clone()));
        for path in [Path::Fused, Path::Composed] {
            let lf = two_step_loss(&cell, path, &x, &h0, &c);
            let lf_v = lf.to_scalar::<f64>().unwrap();
            assert!((lf_v - lr_v).abs() < 1e-12, "{path:?}: {lf_v} vs {lr_v}");
            let gf = crate::backward(&lf).unwrap();
            for (name, v) in &wrt {
                let a = gf.get(v).unwrap();
                let b = gr.get(v).unwrap();
                let diff = (a - b)
                    .unwrap()
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f64>()
                    .unwrap();
                assert!(
                    diff < 1e-12,
                    "{path:?} {name}: max gradient difference {diff}"
                );
            }
        }
    }

    /// A plain `Tensor::backward` through the fused step fails and says what to use instead
    /// (its weight gradients exist only through `controllers::backward`).
    #[test]
    fn plain_backward_through_the_fused_step_is_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(44);
        let (cell, _params) = random_cell(&mut rng, 5, 4);
        let x = random_tensor(&mut rng, &[3, 5]);
        let h0 = random_tensor(&mut rng, &[3, 4]);
        let c = random_tensor(&mut rng, &[3, 4]);
        let loss = two_step_loss(&cell, Path::Fused, &x, &h0, &c);
        let err = loss.backward().unwrap_err().to_string();
        assert!(err.contains("controllers::backward"), "{err}");
        assert!(crate::backward(&loss).is_ok());
    }

    /// The fused path agrees with the reference in f32 too (values and gradients, 1e-5).
    #[test]
    fn fused_path_agrees_in_f32() {
        let mut rng = ChaCha8Rng::seed_from_u64(43);
        let mut params = Parameters::new();
        let cell = GruCell::init(
            &mut params,
            "gru",
            6,
            5,
            Init::MotorNet,
            &mut rng,
            &Device::Cpu,
            DType::F32,
        )
        .unwrap();
        let f32t = |t: Tensor| t.to_dtype(DType::F32).unwrap();
        params
            .set("gru.bias_hh", &random_tensor(&mut rng, &[15]))
            .unwrap();
        let x = f32t(random_tensor(&mut rng, &[4, 6]));
        let h0 = Var::from_tensor(&f32t(random_tensor(&mut rng, &[4, 5]))).unwrap();
        let c = f32t(random_tensor(&mut rng, &[4, 5]));
        let lf = two_step_loss(&cell, Path::Fused, &x, &h0, &c);
        let lr = two_step_loss(&cell, Path::Reference, &x, &h0, &c);
        let d = (lf.to_scalar::<f32>().unwrap() - lr.to_scalar::<f32>().unwrap()).abs();
        assert!(d < 1e-5, "{d}");
        let (gf, gr) = (crate::backward(&lf).unwrap(), lr.backward().unwrap());
        for v in params.vars().iter().chain([&h0]) {
            let diff = (gf.get(v).unwrap() - gr.get(v).unwrap())
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-5, "{diff}");
        }
    }

    /// The fast path's gradients against central finite differences, for every parameter entry
    /// (f64, step 1e-6).
    #[test]
    fn fast_path_gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (cell, params) = random_cell(&mut rng, 3, 2);
        let x = random_tensor(&mut rng, &[2, 3]);
        let h0 = random_tensor(&mut rng, &[2, 2]);
        let c = random_tensor(&mut rng, &[2, 2]);
        let grads = crate::backward(&two_step_loss(&cell, Path::Fused, &x, &h0, &c)).unwrap();
        let eps = 1e-6;
        for (name, var) in params.iter() {
            let analytic = values(grads.get(var).unwrap());
            let base = values(var.as_tensor());
            let set = |v: Vec<f64>| {
                params
                    .set(
                        name,
                        &Tensor::from_vec(v, var.dims(), &Device::Cpu).unwrap(),
                    )
                    .unwrap();
            };
            assert_central_differences(name, &analytic, eps, 1e-7, |i, delta| {
                let mut v = base.clone();
                v[i] += delta;
                set(v);
                two_step_loss(&cell, Path::Fused, &x, &h0, &c)
                    .to_scalar::<f64>()
                    .unwrap()
            });
            set(base);
        }
    }

    /// Loss = Σ w ⊙ h₂ after two steps of the input [x; c] (the second from x read through a
    /// transposed, strided layout), given as its parts (`split`) or concatenated.
    fn two_step_split_loss(
        cell: &GruCell,
        split: bool,
        x: &Tensor,
        c: &Tensor,
        h0: &Tensor,
        w: &Tensor,
    ) -> Tensor {
        let f = |x: &Tensor, c: &Tensor, h: &Tensor| {
            if split {
                cell.step_split(x, c, h).unwrap()
            } else {
                cell.step(&Tensor::cat(&[x, c], 1).unwrap(), h).unwrap()
            }
        };
        let h1 = f(x, c, h0);
        let x2 = x.t().unwrap().contiguous().unwrap().t().unwrap();
        assert!(!x2.is_contiguous());
        let h2 = f(
            &x2.affine(-0.5, 0.1).unwrap(),
            &c.affine(0.7, -0.2).unwrap(),
            &h1,
        );
        (h2 * w).unwrap().sum_all().unwrap()
    }

    fn exactly_equal(a: &Tensor, b: &Tensor) -> bool {
        values(a) == values(b)
    }

    /// The split step gives the values and gradients (x, c, h₀ and every parameter) of the step
    /// of the concatenation, bit for bit, in f64 and f32.
    #[test]
    fn split_step_equals_the_step_of_the_concatenation() {
        for dtype in [DType::F64, DType::F32] {
            let mut rng = ChaCha8Rng::seed_from_u64(45);
            let cast = |t: Tensor| t.to_dtype(dtype).unwrap();
            let mut params = Parameters::new();
            let cell = GruCell::init(
                &mut params,
                "gru",
                7,
                4,
                Init::MotorNet,
                &mut rng,
                &Device::Cpu,
                dtype,
            )
            .unwrap();
            for bias in ["gru.bias_ih", "gru.bias_hh"] {
                params
                    .set(bias, &cast(random_tensor(&mut rng, &[12])))
                    .unwrap();
            }
            let x = Var::from_tensor(&cast(random_tensor(&mut rng, &[3, 5]))).unwrap();
            let c = Var::from_tensor(&cast(random_tensor(&mut rng, &[3, 2]))).unwrap();
            let h0 = Var::from_tensor(&cast(random_tensor(&mut rng, &[3, 4]))).unwrap();
            let w = cast(random_tensor(&mut rng, &[3, 4]));
            let split = two_step_split_loss(&cell, true, &x, &c, &h0, &w);
            let whole = two_step_split_loss(&cell, false, &x, &c, &h0, &w);
            assert!(exactly_equal(&split, &whole), "{dtype:?} loss");
            let (gs, gw) = (
                crate::backward(&split).unwrap(),
                crate::backward(&whole).unwrap(),
            );
            let inputs = [("x", &x), ("c", &c), ("h0", &h0)];
            let named = params.iter().chain(inputs);
            for (name, v) in named {
                let (a, b) = (gs.get(v).unwrap(), gw.get(v).unwrap());
                assert!(exactly_equal(a, b), "{dtype:?} gradient of {name}");
            }
        }
    }

    /// With constant parts and state the split step is still in the graph: W_ih and the biases
    /// get their gradients (as from the step of the concatenation).
    #[test]
    fn split_step_of_constants_keeps_its_weight_gradients() {
        let mut rng = ChaCha8Rng::seed_from_u64(46);
        let (cell, params) = random_cell(&mut rng, 6, 3);
        let x = random_tensor(&mut rng, &[2, 4]);
        let c = random_tensor(&mut rng, &[2, 2]);
        let h0 = random_tensor(&mut rng, &[2, 3]);
        let loss = |split: bool| {
            let h = if split {
                cell.step_split(&x, &c, &h0).unwrap()
            } else {
                cell.step(&Tensor::cat(&[&x, &c], 1).unwrap(), &h0).unwrap()
            };
            (h.sqr().unwrap()).sum_all().unwrap()
        };
        let (gs, gw) = (
            crate::backward(&loss(true)).unwrap(),
            crate::backward(&loss(false)).unwrap(),
        );
        for (name, v) in params.iter() {
            let got = gs
                .get(v)
                .unwrap_or_else(|| panic!("no gradient for {name}"));
            assert!(exactly_equal(got, gw.get(v).unwrap()), "{name}");
        }
    }

    #[test]
    fn split_step_rejects_mismatched_parts() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (cell, _) = random_cell(&mut rng, 5, 2);
        let zeros = |r: usize, c: usize| Tensor::zeros((r, c), DType::F64, &Device::Cpu).unwrap();
        let h = zeros(4, 2);
        for (x, c, h) in [
            (zeros(4, 3), zeros(4, 3), &h),           // parts 3 + 3 ≠ 5
            (zeros(4, 6), zeros(4, 0), &h),           // x wider than the input
            (zeros(4, 3), zeros(3, 2), &h),           // c of another batch
            (zeros(4, 3), zeros(4, 2), &zeros(3, 2)), // h of another batch
        ] {
            let x = Var::from_tensor(&x).unwrap();
            let got = cell.step_split(&x, &c, h);
            assert!(matches!(got, Err(Error::Shape { .. })), "{got:?}");
        }
        let x = Var::from_tensor(&zeros(4, 3)).unwrap();
        assert!(cell.step_split(&x, &zeros(4, 2), &h).is_ok());
    }

    #[test]
    fn mismatched_shapes_are_rejected() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (cell, _) = random_cell(&mut rng, 3, 2);
        let x = Tensor::zeros((4, 3), DType::F64, &Device::Cpu).unwrap();
        let bad_x = Tensor::zeros((4, 5), DType::F64, &Device::Cpu).unwrap();
        let h = Tensor::zeros((4, 2), DType::F64, &Device::Cpu).unwrap();
        let bad_h = Tensor::zeros((3, 2), DType::F64, &Device::Cpu).unwrap();
        assert!(matches!(cell.step(&bad_x, &h), Err(Error::Shape { .. })));
        assert!(matches!(cell.step(&x, &bad_h), Err(Error::Shape { .. })));
        assert!(cell.step(&x, &h).is_ok());
    }
}
