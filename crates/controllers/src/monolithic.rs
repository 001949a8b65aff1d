//! The monolithic controller (docs/protocol.md §2): one GRU of 128 units fed x(t), readout
//! u = σ(W h + b). It has no hemispheres, so lesions other than `none` and contribution taps
//! are rejected with typed errors.

use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::controller::{Controller, StepOutput};
use crate::error::check_dtype;
use crate::error::{Error, Result};
use crate::gru::GruCell;
use crate::init::Init;
use crate::lesion::Lesion;
use crate::parameters::Parameters;
use crate::readout::{ReadoutBias, ReadoutWeight};
use crate::spec::{ModelSpec, MONOLITHIC_HIDDEN};
use crate::state::RecurrentState;
use fused::Implementation;

/// One GRU (128) and a readout. Parameters, in order: `gru.weight_ih` (384, in),
/// `gru.weight_hh` (384, 128), `gru.bias_ih` (384), `gru.bias_hh` (384), `readout.weight`
/// (12, 128), `readout.bias` (12).
#[derive(Debug, Clone)]
pub struct Monolithic {
    gru: GruCell,
    readout: ReadoutWeight,
    bias: ReadoutBias,
    params: Parameters,
    kernels: Implementation,
    device: Device,
    dtype: DType,
}

impl Monolithic {
    /// Builds the model with the parameters `init` draws (order: the GRU's tensors, the readout
    /// weight, the readout bias; see [`Init`]).
    ///
    /// # Errors
    /// [`Error::UnsupportedDType`], [`Error::OutOfRange`] for `inputs == 0`, candle errors.
    pub fn new(
        inputs: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        check_dtype("Monolithic::new", dtype)?;
        let mut params = Parameters::new();
        let gru = GruCell::init(
            &mut params,
            "gru",
            inputs,
            MONOLITHIC_HIDDEN,
            init,
            rng,
            device,
            dtype,
        )?;
        let readout = ReadoutWeight::init(
            &mut params,
            "readout.weight",
            MONOLITHIC_HIDDEN,
            init,
            rng,
            device,
            dtype,
        )?;
        let bias = ReadoutBias::init(&mut params, MONOLITHIC_HIDDEN, init, rng, device, dtype)?;
        Ok(Self {
            gru,
            readout,
            bias,
            params,
            kernels: Implementation::Fused,
            device: device.clone(),
            dtype,
        })
    }

    /// The same model (sharing its parameter `Var`s) running `kernels`.
    pub fn with_implementation(mut self, kernels: Implementation) -> Self {
        self.kernels = kernels;
        self
    }

    /// The implementation this model runs.
    pub fn implementation(&self) -> Implementation {
        self.kernels
    }
}

impl Controller for Monolithic {
    fn spec(&self) -> ModelSpec {
        ModelSpec::Monolithic
    }

    fn input_size(&self) -> usize {
        self.gru.input_size()
    }

    fn device(&self) -> &Device {
        &self.device
    }

    fn dtype(&self) -> DType {
        self.dtype
    }

    fn zero_state(&self, batch: usize) -> Result<RecurrentState> {
        Ok(RecurrentState::Monolithic {
            hidden: Tensor::zeros((batch, MONOLITHIC_HIDDEN), self.dtype, &self.device)?,
        })
    }

    fn step(&self, x: &Tensor, state: &RecurrentState, lesion: Lesion) -> Result<StepOutput> {
        if lesion != Lesion::None {
            return Err(Error::LesionUnsupported {
                spec: self.spec(),
                lesion,
            });
        }
        let RecurrentState::Monolithic { hidden } = state else {
            return Err(Error::StateMismatch {
                spec: self.spec(),
                state: state.describe(),
            });
        };
        let h = self.gru.step_with(self.kernels, x, hidden)?;
        let v = self.readout.contribution_with(self.kernels, &h)?;
        let command = self.bias.command_with(self.kernels, &v)?;
        Ok(StepOutput {
            command,
            state: RecurrentState::Monolithic { hidden: h },
            taps: None,
            messages: None,
        })
    }

    fn parameters(&self) -> &Parameters {
        &self.params
    }
}
