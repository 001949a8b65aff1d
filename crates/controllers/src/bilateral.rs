//! The bilateral controllers (docs/protocol.md §2): two GRUs of 64 units (left L, right R), both
//! fed x(t), and the shared readout u = σ(W_L h_L + W_R h_R + b). With the channel
//! ([`ModelSpec::BilateralCc`]) each GRU's input is [x(t); c(t)], with
//! c_L(t) = W_{R→L} h_R(t − ℓ) and c_R(t) = W_{L→R} h_L(t − ℓ), ℓ = max(δ, 1)
//! (see [`crate::channel`]); without it ([`ModelSpec::Bilateral`]) the input is x(t) alone.
//!
//! Lesions ([`Lesion`]) zero the lesioned hemisphere's motor contribution and outgoing message;
//! the taps report the contributions as they entered u (so the lesioned side's tap is zero).

use candle_core::{DType, Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::channel::{Channel, DelayLine, Messages};
use crate::controller::{Controller, StepOutput, Taps};
use crate::error::check_dtype;
use crate::error::{Error, Result};
use crate::gru::{check_2d, GruCell};
use crate::init::Init;
use crate::lesion::Lesion;
use crate::parameters::Parameters;
use crate::readout::{ReadoutBias, ReadoutWeight};
use crate::spec::{ModelSpec, COMMANDS, DEFAULT_CHANNEL_WIDTH, HEMISPHERE_HIDDEN};
use crate::state::RecurrentState;
use fused::Implementation;

/// Two hemispheres with an optional delayed channel. Parameters, in order:
/// `gru_left.{weight_ih, weight_hh, bias_ih, bias_hh}`, the same for `gru_right`
/// (weight_ih (192, in) with in = 34, or 98 with the channel; weight_hh (192, 64); biases
/// (192)), `readout_left.weight` (12, 64), `readout_right.weight` (12, 64), `readout.bias` (12),
/// and with the channel `channel_right_to_left.weight` (64, 64),
/// `channel_left_to_right.weight` (64, 64).
#[derive(Debug, Clone)]
pub struct Bilateral {
    spec: ModelSpec,
    inputs: usize,
    gru_left: GruCell,
    gru_right: GruCell,
    readout_left: ReadoutWeight,
    readout_right: ReadoutWeight,
    bias: ReadoutBias,
    channel: Option<Channel>,
    params: Parameters,
    kernels: Implementation,
    device: Device,
    dtype: DType,
}

impl Bilateral {
    /// Builds the model with the parameters `init` draws; `delay_steps` = `Some(δ)` adds the
    /// channel with lag max(δ, 1) and messages as wide as the hidden state
    /// ([`DEFAULT_CHANNEL_WIDTH`]). Draw order: gru_left's tensors, gru_right's; readout_left;
    /// readout_right; the readout bias; W_{R→L}; W_{L→R} (see [`Init`]: MotorNet's draws the GRU
    /// weights but not its biases, nor the readout bias).
    ///
    /// # Errors
    /// [`Error::UnsupportedDType`], [`Error::OutOfRange`] for `inputs == 0`, candle errors.
    pub fn new(
        delay_steps: Option<usize>,
        inputs: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        Self::with_channel_width(
            delay_steps,
            DEFAULT_CHANNEL_WIDTH,
            inputs,
            init,
            rng,
            device,
            dtype,
        )
    }

    /// As [`Bilateral::new`] with messages of `channel_width` values W (each GRU then reads
    /// inputs + W values, each channel map is (W × 64)); ignored without the channel. The default
    /// width gives exactly [`Bilateral::new`]'s model and draws.
    ///
    /// # Errors
    /// As [`Bilateral::new`]; [`Error::OutOfRange`] for `channel_width == 0`.
    pub fn with_channel_width(
        delay_steps: Option<usize>,
        channel_width: usize,
        inputs: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        check_dtype("Bilateral::new", dtype)?;
        if delay_steps.is_some() && channel_width == 0 {
            return Err(Error::OutOfRange {
                op: "Bilateral::with_channel_width",
                name: "channel_width",
                value: 0.0,
                range: "[1, inf)",
            });
        }
        let spec = match delay_steps {
            Some(delay_steps) => ModelSpec::BilateralCc { delay_steps },
            None => ModelSpec::Bilateral,
        };
        let h = HEMISPHERE_HIDDEN;
        let gru_input = if delay_steps.is_some() {
            inputs + channel_width
        } else {
            inputs
        };
        let mut params = Parameters::new();
        let mut gru = |name: &str, rng: &mut ChaCha8Rng| {
            GruCell::init(&mut params, name, gru_input, h, init, rng, device, dtype)
        };
        let gru_left = gru("gru_left", rng)?;
        let gru_right = gru("gru_right", rng)?;
        let mut readout = |name: &str, rng: &mut ChaCha8Rng| {
            ReadoutWeight::init(&mut params, name, h, init, rng, device, dtype)
        };
        let readout_left = readout("readout_left.weight", rng)?;
        let readout_right = readout("readout_right.weight", rng)?;
        // The shared bias reads both hemispheres' 2H hidden units.
        let bias = ReadoutBias::init(&mut params, 2 * h, init, rng, device, dtype)?;
        let channel = match delay_steps {
            Some(d) => Some(Channel::init(
                &mut params,
                h,
                channel_width,
                d,
                init,
                rng,
                device,
                dtype,
            )?),
            None => None,
        };
        Ok(Self {
            spec,
            inputs,
            gru_left,
            gru_right,
            readout_left,
            readout_right,
            bias,
            channel,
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

    /// The delay lines' length: ℓ = max(δ, 1) with the channel, 1 without.
    pub fn lag(&self) -> usize {
        self.channel.as_ref().map_or(1, Channel::lag)
    }

    /// The left hemisphere's GRU.
    pub fn gru_left(&self) -> &GruCell {
        &self.gru_left
    }

    /// The right hemisphere's GRU.
    pub fn gru_right(&self) -> &GruCell {
        &self.gru_right
    }

    /// One step (see [`Controller::step`]) with optional link noise added to the messages.
    fn step_on_link(
        &self,
        x: &Tensor,
        state: &RecurrentState,
        lesion: Lesion,
        noise: Option<&Messages>,
    ) -> Result<StepOutput> {
        if self.channel.is_none() && (lesion.is_channel() || noise.is_some()) {
            return Err(Error::NoChannel {
                spec: self.spec,
                what: match noise {
                    Some(_) => "link noise".to_string(),
                    None => format!("lesion `{lesion}`"),
                },
            });
        }
        let (left, right) = match state {
            RecurrentState::Bilateral { left, right }
                if left.lag() == self.lag() && right.lag() == self.lag() =>
            {
                (left, right)
            }
            other => {
                return Err(Error::StateMismatch {
                    spec: self.spec,
                    state: other.describe(),
                })
            }
        };
        let batch = check_2d("Bilateral::step input x", x, self.inputs)?;
        if state.batch_size() != batch {
            return Err(Error::Shape {
                op: "Bilateral::step recurrent state",
                expected: format!("({batch}, {HEMISPHERE_HIDDEN})"),
                got: left.newest().dims().to_vec(),
            });
        }
        let k = self.kernels;
        let (h_left, h_right, messages) = match &self.channel {
            None => (
                self.gru_left.step_with(k, x, left.newest())?,
                self.gru_right.step_with(k, x, right.newest())?,
                None,
            ),
            Some(channel) => {
                let (to_left, to_right) = channel.messages(k, left, right, lesion, noise)?;
                // Each hemisphere reads [x; c], given to the GRU as its two parts.
                (
                    self.gru_left
                        .step_split_with(k, x, &to_left, left.newest())?,
                    self.gru_right
                        .step_split_with(k, x, &to_right, right.newest())?,
                    Some(Messages { to_left, to_right }),
                )
            }
        };
        let zero = || Tensor::zeros((batch, COMMANDS), self.dtype, &self.device);
        let v_left = if lesion.left_acts() {
            self.readout_left.contribution_with(k, &h_left)?
        } else {
            zero()?
        };
        let v_right = if lesion.right_acts() {
            self.readout_right.contribution_with(k, &h_right)?
        } else {
            zero()?
        };
        let v = match (lesion.left_acts(), lesion.right_acts()) {
            (true, true) => (&v_left + &v_right)?,
            (false, _) => v_right.clone(),
            (true, false) => v_left.clone(),
        };
        let command = self.bias.command_with(self.kernels, &v)?;
        Ok(StepOutput {
            command,
            state: RecurrentState::Bilateral {
                left: left.pushed(h_left),
                right: right.pushed(h_right),
            },
            taps: Some(Taps {
                left: v_left,
                right: v_right,
            }),
            messages,
        })
    }
}

impl Controller for Bilateral {
    fn spec(&self) -> ModelSpec {
        self.spec
    }

    fn input_size(&self) -> usize {
        self.inputs
    }

    fn device(&self) -> &Device {
        &self.device
    }

    fn dtype(&self) -> DType {
        self.dtype
    }

    fn zero_state(&self, batch: usize) -> Result<RecurrentState> {
        let line = DelayLine::zeros(
            self.lag(),
            batch,
            HEMISPHERE_HIDDEN,
            &self.device,
            self.dtype,
        )?;
        Ok(RecurrentState::Bilateral {
            left: line.clone(),
            right: line,
        })
    }

    fn step(&self, x: &Tensor, state: &RecurrentState, lesion: Lesion) -> Result<StepOutput> {
        self.step_on_link(x, state, lesion, None)
    }

    fn step_on_noisy_link(
        &self,
        x: &Tensor,
        state: &RecurrentState,
        lesion: Lesion,
        noise: &Messages,
    ) -> Result<StepOutput> {
        self.step_on_link(x, state, lesion, Some(noise))
    }

    fn parameters(&self) -> &Parameters {
        &self.params
    }
}
