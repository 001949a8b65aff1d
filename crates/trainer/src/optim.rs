//! Adam and global-norm gradient clipping, as PyTorch defines them (docs/protocol.md §3).
//!
//! Written here rather than taken from `candle_nn::AdamW` because a resumed run must restore the
//! moment estimates, which candle keeps private. With the same gradients it computes what
//! `AdamW { weight_decay: 0 }` computes.

use candle_core::{Result, Tensor, Var};

/// Learning rate of Adam (docs/protocol.md §3, **[paper]**).
pub const LEARNING_RATE: f64 = 1e-3;
/// Adam's β1 and β2 (docs/protocol.md §3).
pub const BETAS: (f64, f64) = (0.9, 0.999);
/// Adam's ε, added to √v̂ (docs/protocol.md §3).
pub const EPSILON: f64 = 1e-8;
/// Added to the gradient norm in the clipping scale, as `torch.nn.utils.clip_grad_norm_` does.
pub const CLIP_NORM_EPSILON: f64 = 1e-6;

/// Adam over a fixed list of parameters: m ← β1 m + (1−β1) g, v ← β2 v + (1−β2) g²,
/// p ← p − lr · (m / (1−β1ᵗ)) / (√(v / (1−β2ᵗ)) + ε).
pub struct Adam {
    params: Vec<Var>,
    first_moment: Vec<Tensor>,
    second_moment: Vec<Tensor>,
    steps_taken: u64,
}

impl Adam {
    /// Zero moments for `params` (their order is the order of [`Adam::moments`]).
    ///
    /// # Errors
    /// Tensor allocation failures.
    pub fn new(params: Vec<Var>) -> Result<Self> {
        let zeros = |v: &Var| v.as_tensor().zeros_like();
        let first_moment = params.iter().map(zeros).collect::<Result<Vec<_>>>()?;
        let second_moment = params.iter().map(zeros).collect::<Result<Vec<_>>>()?;
        Ok(Self {
            params,
            first_moment,
            second_moment,
            steps_taken: 0,
        })
    }

    /// The number of steps applied so far (t of the bias correction).
    pub fn steps_taken(&self) -> u64 {
        self.steps_taken
    }

    /// The moment estimates, one (m, v) pair per parameter in order.
    pub fn moments(&self) -> impl Iterator<Item = (&Tensor, &Tensor)> {
        self.first_moment.iter().zip(&self.second_moment)
    }

    /// Restores the state saved from [`Adam::moments`] and [`Adam::steps_taken`].
    ///
    /// # Errors
    /// A moment whose shape differs from its parameter's.
    pub fn restore(&mut self, moments: Vec<(Tensor, Tensor)>, steps_taken: u64) -> Result<()> {
        if moments.len() != self.params.len() {
            candle_core::bail!(
                "Adam restore: {} moment pairs for {} parameters",
                moments.len(),
                self.params.len()
            );
        }
        for (p, (m, v)) in self.params.iter().zip(&moments) {
            if m.dims() != p.dims() || v.dims() != p.dims() {
                candle_core::bail!(
                    "Adam restore: moments {:?}/{:?} for a parameter of shape {:?}",
                    m.dims(),
                    v.dims(),
                    p.dims()
                );
            }
        }
        (self.first_moment, self.second_moment) = moments.into_iter().unzip();
        self.steps_taken = steps_taken;
        Ok(())
    }

    /// One Adam step with `grads`, one entry per parameter in order (a parameter without a
    /// gradient keeps its value and its moments, as PyTorch skips parameters whose `.grad` is
    /// `None`).
    ///
    /// # Errors
    /// Tensor op failures, a gradient list of another length.
    pub fn step(&mut self, grads: &[Option<Tensor>]) -> Result<()> {
        if grads.len() != self.params.len() {
            candle_core::bail!(
                "Adam step: {} gradients for {} parameters",
                grads.len(),
                self.params.len()
            );
        }
        self.steps_taken += 1;
        let (beta1, beta2) = BETAS;
        let t = self.steps_taken as i32;
        let correction1 = 1.0 - beta1.powi(t);
        let correction2 = 1.0 - beta2.powi(t);
        for (((param, m), v), g) in self
            .params
            .iter()
            .zip(&mut self.first_moment)
            .zip(&mut self.second_moment)
            .zip(grads)
        {
            let Some(g) = g else {
                continue;
            };
            *m = ((m.affine(beta1, 0.0)? + g.affine(1.0 - beta1, 0.0)?)?).detach();
            *v = ((v.affine(beta2, 0.0)? + g.sqr()?.affine(1.0 - beta2, 0.0)?)?).detach();
            let m_hat = m.affine(1.0 / correction1, 0.0)?;
            let denom = v
                .affine(1.0 / correction2, 0.0)?
                .sqrt()?
                .affine(1.0, EPSILON)?;
            let update = (m_hat / denom)?.affine(LEARNING_RATE, 0.0)?;
            param.set(&(param.as_tensor() - update)?.detach())?;
        }
        Ok(())
    }
}

/// The parameters' gradients from one backward pass, in parameter order (`None` where a parameter
/// did not take part); the rest of the store (every intermediate's gradient) is dropped.
pub fn parameter_gradients(
    params: &[Var],
    grads: &candle_core::backprop::GradStore,
) -> Vec<Option<Tensor>> {
    params
        .iter()
        .map(|p| grads.get(p.as_tensor()).cloned())
        .collect()
}

/// Adds `more` into `total`, entry by entry (gradient accumulation over task batches).
///
/// # Errors
/// Shape mismatches.
pub fn accumulate(total: &mut [Option<Tensor>], more: Vec<Option<Tensor>>) -> Result<()> {
    for (slot, g) in total.iter_mut().zip(more) {
        *slot = match (slot.take(), g) {
            (Some(a), Some(b)) => Some((a + b)?),
            (a, b) => a.or(b),
        };
    }
    Ok(())
}

/// The global L2 norm of `grads` (missing gradients count as zero), accumulated in f64.
///
/// # Errors
/// Tensor op failures.
pub fn global_grad_norm(grads: &[Option<Tensor>]) -> Result<f64> {
    let mut sum_sq = 0.0f64;
    for g in grads.iter().flatten() {
        {
            sum_sq += g
                .to_dtype(candle_core::DType::F64)?
                .sqr()?
                .sum_all()?
                .to_scalar::<f64>()?;
        }
    }
    Ok(sum_sq.sqrt())
}

/// Scales the gradients in place when their global norm exceeds `max_norm`, by
/// `max_norm / (norm + 1e−6)` (PyTorch's `clip_grad_norm_`). Returns the norm before clipping.
///
/// # Errors
/// Tensor op failures.
pub fn clip_grad_norm(grads: &mut [Option<Tensor>], max_norm: f64) -> Result<f64> {
    let norm = global_grad_norm(grads)?;
    if norm > max_norm {
        let scale = max_norm / (norm + CLIP_NORM_EPSILON);
        for g in grads.iter_mut().flatten() {
            *g = g.affine(scale, 0.0)?;
        }
    }
    Ok(norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// Two Adam steps on f(p) = Σ c·p² against the update computed by hand in f64.
    #[test]
    fn adam_matches_the_formula() -> Result<()> {
        let device = Device::Cpu;
        let start = [0.5f64, -1.5, 2.0];
        let coefficient = [1.0f64, 3.0, 0.25];
        let p = Var::from_slice(&start, 3, &device)?;
        let c = Tensor::from_slice(&coefficient, 3, &device)?;
        let mut adam = Adam::new(vec![p.clone()])?;
        let (mut m, mut v, mut expected) = ([0.0; 3], [0.0; 3], start);
        for t in 1..=2 {
            let loss = (p.as_tensor().sqr()? * &c)?.sum_all()?;
            let grads = parameter_gradients(std::slice::from_ref(&p), &loss.backward()?);
            adam.step(&grads)?;
            for i in 0..3 {
                let g = 2.0 * coefficient[i] * expected[i];
                m[i] = 0.9 * m[i] + 0.1 * g;
                v[i] = 0.999 * v[i] + 0.001 * g * g;
                let m_hat = m[i] / (1.0 - 0.9f64.powi(t));
                let v_hat = v[i] / (1.0 - 0.999f64.powi(t));
                expected[i] -= 1e-3 * m_hat / (v_hat.sqrt() + 1e-8);
            }
        }
        let got = p.as_tensor().to_vec1::<f64>()?;
        for (g, e) in got.iter().zip(&expected) {
            assert!((g - e).abs() < 1e-12, "{got:?} vs {expected:?}");
        }
        assert_eq!(adam.steps_taken(), 2);
        Ok(())
    }

    #[test]
    fn clipping_scales_only_above_the_threshold() -> Result<()> {
        let device = Device::Cpu;
        let a = Var::from_slice(&[3.0f32, 0.0], 2, &device)?;
        let b = Var::from_slice(&[4.0f32], 1, &device)?;
        let params = vec![a.clone(), b.clone()];
        // loss = Σ a·g_a + Σ b·g_b has gradients (3, 0) and (4): norm 5.
        let loss = ((a.as_tensor() * Tensor::new(&[3.0f32, 0.0], &device)?)?.sum_all()?
            + (b.as_tensor() * Tensor::new(&[4.0f32], &device)?)?.sum_all()?)?;
        let mut grads = parameter_gradients(&params, &loss.backward()?);
        let norm = clip_grad_norm(&mut grads, 10.0)?;
        assert!((norm - 5.0).abs() < 1e-6);
        assert_eq!(grads[1].as_ref().unwrap().to_vec1::<f32>()?, [4.0]);
        let norm = clip_grad_norm(&mut grads, 1.0)?;
        assert!((norm - 5.0).abs() < 1e-6);
        let scale = 1.0 / (5.0 + 1e-6);
        let gb = grads[1].as_ref().unwrap().to_vec1::<f32>()?[0] as f64;
        assert!((gb - 4.0 * scale).abs() < 1e-6);
        assert!((global_grad_norm(&grads)? - 5.0 * scale).abs() < 1e-6);
        let mut total = grads.clone();
        accumulate(&mut total, grads)?;
        assert!((global_grad_norm(&total)? - 10.0 * scale).abs() < 1e-5);
        Ok(())
    }
}
