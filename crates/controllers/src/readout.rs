//! The motor readout u = σ(Σ_k W_k h_k + b) (docs/protocol.md §2): one bias-free weight per hidden
//! state (one for the monolithic model, W_L and W_R for the bilateral ones) and a single shared
//! bias b. u is ordered [left arm's 6 muscles, right arm's 6 muscles].

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::ops::sigmoid;
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::fused::pointwise::sigmoid_bias;
use crate::gru::{bias_rows, ones_column};
use crate::init::{tensor_from_f64, xavier_uniform};
use crate::linear::{linear, linear_reference};
use crate::parameters::Parameters;
use crate::spec::{COMMANDS, OUTPUT_BIAS_INIT};
use fused::Implementation;

/// One bias-free readout matrix W (12, H): the contribution v = W h of one hidden state.
#[derive(Debug, Clone)]
pub struct ReadoutWeight {
    weight: Var,
}

impl ReadoutWeight {
    /// Registers `name` (12, `hidden`) in `params`, Xavier-uniform (draws 12·H values row-major).
    pub(crate) fn init(
        params: &mut Parameters,
        name: &str,
        hidden: usize,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        let w = xavier_uniform(COMMANDS, hidden, rng)?;
        let weight = params.push(
            name,
            tensor_from_f64(w, &[COMMANDS, hidden], device, dtype)?,
        )?;
        Ok(Self { weight })
    }

    /// v = h Wᵀ: h (B, H) → (B, 12), in logit units (one fused op, `fused/linear.rs`).
    pub fn contribution(&self, h: &Tensor) -> Result<Tensor> {
        linear(h, &self.weight, None)
    }

    /// v = h Wᵀ with the chosen implementation (the reference is the composed candle matmul).
    pub fn contribution_with(&self, kernels: Implementation, h: &Tensor) -> Result<Tensor> {
        match kernels {
            Implementation::Fused => self.contribution(h),
            Implementation::Reference => linear_reference(h, &self.weight, None),
        }
    }
}

/// The shared readout bias b (12), initialised to [`OUTPUT_BIAS_INIT`] = −5.
#[derive(Debug, Clone)]
pub struct ReadoutBias {
    bias: Var,
}

impl ReadoutBias {
    /// Registers `readout.bias` (12) in `params`; draws nothing.
    pub(crate) fn init(params: &mut Parameters, device: &Device, dtype: DType) -> Result<Self> {
        let bias = params.push(
            "readout.bias",
            Tensor::full(OUTPUT_BIAS_INIT, COMMANDS, device)?.to_dtype(dtype)?,
        )?;
        Ok(Self { bias })
    }

    /// u = σ(v + b): `v` (B, 12) is the sum of the hemispheres' contributions (logit units);
    /// u (B, 12) ∈ (0, 1). On the CPU one fused op with a hand-written backward
    /// (`fused/pointwise.rs`); elsewhere [`ReadoutBias::command_reference`].
    pub fn command(&self, v: &Tensor) -> Result<Tensor> {
        if !v.device().is_cpu() {
            return self.command_reference(v);
        }
        Ok(sigmoid_bias(&v.contiguous()?, &self.bias)?)
    }

    /// u = σ(v + b) as composed candle ops, the bias added as a ones-column outer product
    /// (whose backward is a matmul, cheaper than `broadcast_add`'s): the reference of
    /// [`ReadoutBias::command`].
    pub fn command_reference(&self, v: &Tensor) -> Result<Tensor> {
        let ones = ones_column(v.dim(0)?, v)?;
        Ok(sigmoid(&(v + bias_rows(&ones, &self.bias)?)?)?)
    }

    /// u = σ(v + b) with the chosen implementation.
    pub fn command_with(&self, kernels: Implementation, v: &Tensor) -> Result<Tensor> {
        match kernels {
            Implementation::Fused => self.command(v),
            Implementation::Reference => self.command_reference(v),
        }
    }
}
