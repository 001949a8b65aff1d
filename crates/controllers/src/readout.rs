//! The motor readout u = σ(Σ_k W_k h_k + b) (docs/protocol.md §2): one bias-free weight per hidden
//! state (one for the monolithic model, W_L and W_R for the bilateral ones) and a single shared
//! bias b. u is ordered [left arm's 6 muscles, right arm's 6 muscles].

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::ops::sigmoid;
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::fused::pointwise::sigmoid_bias;
use crate::gru::{bias_rows, ones_column};
use crate::init::{tensor_from_f64, Init};
use crate::linear::{linear, linear_reference};
use crate::parameters::Parameters;
use crate::spec::COMMANDS;
use fused::Implementation;

/// One bias-free readout matrix W (12, H): the contribution v = W h of one hidden state.
#[derive(Debug, Clone)]
pub struct ReadoutWeight {
    weight: Var,
}

impl ReadoutWeight {
    /// Registers `name` (12, `hidden`) in `params` as `init`'s `Linear` weight
    /// ([`Init::linear_weight`]: draws 12·H values row-major).
    pub(crate) fn init(
        params: &mut Parameters,
        name: &str,
        hidden: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        let w = init.linear_weight(COMMANDS, hidden, rng)?;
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

/// The shared readout bias b (12): [`crate::OUTPUT_BIAS_INIT`] = −5 at MotorNet's init,
/// U(−1/√fan_in, 1/√fan_in) at PyTorch's.
#[derive(Debug, Clone)]
pub struct ReadoutBias {
    bias: Var,
}

impl ReadoutBias {
    /// Registers `readout.bias` (12) in `params` for a readout that reads `fan_in` hidden units in
    /// all (128 in every model), drawn by `init` ([`Init::readout_bias`]; MotorNet's draws
    /// nothing).
    pub(crate) fn init(
        params: &mut Parameters,
        fan_in: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        let b = init.readout_bias(COMMANDS, fan_in, rng)?;
        let bias = params.push(
            "readout.bias",
            tensor_from_f64(b, &[COMMANDS], device, dtype)?,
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
