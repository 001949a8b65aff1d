//! The delayed communication channel between the hemispheres (docs/protocol.md §2, "Bilateral w/
//! CC"): a [`DelayLine`] of each hemisphere's recent hidden states and the bias-free learned maps
//! W_{R→L}, W_{L→R} of the [`Channel`].
//!
//! Timing: at step t hemisphere L receives c_L(t) = W_{R→L} h_R(t − ℓ) and R receives
//! c_R(t) = W_{L→R} h_L(t − ℓ), with lag ℓ = max(δ, 1). Hidden states before t = 0 are zero, so
//! the first ℓ messages are zero. At δ = 0 both hemispheres update simultaneously and the
//! freshest state either can read is the other's previous one (ℓ = 1).

use std::collections::VecDeque;

use candle_core::{DType, Device, Tensor, Var};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::init::{tensor_from_f64, Init};
use crate::lesion::Lesion;
use crate::linear::{linear, linear_reference};
use crate::parameters::Parameters;
use fused::Implementation;

use crate::spec::channel_lag_steps;

/// The messages of one step of the channel, each (B, H) in the GRUs' input units: c_L(t) received by
/// the left hemisphere (from the right) and c_R(t) received by the right (from the left). Also the
/// shape of link noise added to them ([`crate::Controller::step_on_noisy_link`]).
#[derive(Debug, Clone)]
pub struct Messages {
    /// c_L(t) (B, H), what the left hemisphere reads.
    pub to_left: Tensor,
    /// c_R(t) (B, H), what the right hemisphere reads.
    pub to_right: Tensor,
}

/// A hemisphere's last ℓ hidden states, each (B, H): after step t it holds
/// h(t − ℓ + 1) … h(t), oldest first, so [`DelayLine::newest`] is the GRU's own recurrent state
/// h(t) and, at step t + 1, [`DelayLine::oldest`] is h(t + 1 − ℓ), the state the other
/// hemisphere reads. Initially ℓ zero states (h(−ℓ) … h(−1) = 0).
///
/// A step clones the deque of ℓ tensor handles (reference-counted, no tensor data is copied),
/// pushes the new state and drops the oldest: O(ℓ) pointer copies, O(1) tensor work.
#[derive(Debug, Clone)]
pub struct DelayLine {
    states: VecDeque<Tensor>,
}

impl DelayLine {
    /// ℓ = `lag` zero states of shape (`batch`, `hidden`).
    ///
    /// # Errors
    /// [`Error::OutOfRange`] for `lag == 0`; candle errors.
    pub fn zeros(
        lag: usize,
        batch: usize,
        hidden: usize,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        if lag == 0 {
            return Err(Error::OutOfRange {
                op: "DelayLine::zeros",
                name: "lag",
                value: 0.0,
                range: "[1, inf)",
            });
        }
        let zero = Tensor::zeros((batch, hidden), dtype, device)?;
        Ok(Self {
            states: std::iter::repeat_n(zero, lag).collect(),
        })
    }

    /// The lag ℓ (number of stored states).
    pub fn lag(&self) -> usize {
        self.states.len()
    }

    /// The most recent state h(t) (B, H).
    pub fn newest(&self) -> &Tensor {
        self.states.back().expect("a DelayLine is never empty")
    }

    /// The oldest stored state h(t − ℓ + 1) (B, H): what the other hemisphere reads at t + 1.
    pub fn oldest(&self) -> &Tensor {
        self.states.front().expect("a DelayLine is never empty")
    }

    /// The stored states, oldest first.
    pub fn states(&self) -> impl Iterator<Item = &Tensor> {
        self.states.iter()
    }

    /// A new line with `h` appended as the newest state and the oldest dropped.
    pub fn pushed(&self, h: Tensor) -> Self {
        let mut states = self.states.clone();
        states.pop_front();
        states.push_back(h);
        Self { states }
    }

    /// The same states cut from the autograd graph (truncated BPTT).
    pub fn detach(&self) -> Self {
        Self {
            states: self.states.iter().map(Tensor::detach).collect(),
        }
    }

    /// A copy with the state `age` steps old (0 = newest) replaced by `h`, for perturbation
    /// experiments.
    ///
    /// # Errors
    /// [`Error::OutOfRange`] if `age ≥ ℓ`; [`Error::Shape`] if `h` has another shape.
    pub fn with_state(&self, age: usize, h: Tensor) -> Result<Self> {
        let lag = self.states.len();
        if age >= lag {
            return Err(Error::OutOfRange {
                op: "DelayLine::with_state",
                name: "age",
                value: age as f64,
                range: "[0, lag)",
            });
        }
        if h.dims() != self.newest().dims() {
            return Err(Error::Shape {
                op: "DelayLine::with_state",
                expected: format!("{:?}", self.newest().dims()),
                got: h.dims().to_vec(),
            });
        }
        let mut states = self.states.clone();
        states[lag - 1 - age] = h;
        Ok(Self { states })
    }
}

/// The learned, bias-free maps of the communication channel, each (W, H) in PyTorch's
/// `Linear` layout (out, in), W the message width (64 = H by default): `channel_right_to_left.weight`
/// W_{R→L} and `channel_left_to_right.weight` W_{L→R}.
#[derive(Debug, Clone)]
pub struct Channel {
    right_to_left: Var,
    left_to_right: Var,
    lag: usize,
}

impl Channel {
    /// Registers both maps in `params` (W_{R→L} then W_{L→R}, each (`width`, `hidden`), `init`'s
    /// `Linear` weight with fan_in = `hidden`, drawn row-major). `delay_steps` is δ; the lag is
    /// ℓ = max(δ, 1).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn init(
        params: &mut Parameters,
        hidden: usize,
        width: usize,
        delay_steps: usize,
        init: Init,
        rng: &mut ChaCha8Rng,
        device: &Device,
        dtype: DType,
    ) -> Result<Self> {
        let mut map = |name: &str, rng: &mut ChaCha8Rng| -> Result<Var> {
            let w = init.linear_weight(width, hidden, rng)?;
            params.push(name, tensor_from_f64(w, &[width, hidden], device, dtype)?)
        };
        let right_to_left = map("channel_right_to_left.weight", rng)?;
        let left_to_right = map("channel_left_to_right.weight", rng)?;
        Ok(Self {
            right_to_left,
            left_to_right,
            lag: channel_lag_steps(delay_steps),
        })
    }

    /// The lag ℓ = max(δ, 1) in steps.
    pub fn lag(&self) -> usize {
        self.lag
    }

    /// The messages of the coming step, each (B, W): (c_L, c_R) = (W_{R→L} h_R(t − ℓ),
    /// W_{L→R} h_L(t − ℓ)) read from the oldest entries of the delay lines, with the chosen
    /// implementation of the maps (fused affine op or the composed `h.matmul(&w.t())`). A message
    /// whose direction `lesion` closes is zero; `noise` (c_L's, c_R's, each (B, H)), when given, is
    /// added to each message after the lesion (a noisy link transmits noise even when silent).
    /// (Each noise tensor (B, W).)
    pub(crate) fn messages(
        &self,
        kernels: Implementation,
        left: &DelayLine,
        right: &DelayLine,
        lesion: Lesion,
        noise: Option<&Messages>,
    ) -> Result<(Tensor, Tensor)> {
        let send = |open: bool, from: &DelayLine, w: &Var| -> Result<Tensor> {
            let h = from.oldest();
            if open {
                match kernels {
                    Implementation::Fused => linear(h, w, None),
                    Implementation::Reference => linear_reference(h, w, None),
                }
            } else {
                // A silent message, (B, W): as wide as the map's output, not as the state.
                Ok(Tensor::zeros(
                    (h.dims()[0], w.dims()[0]),
                    h.dtype(),
                    h.device(),
                )?)
            }
        };
        let to_left = send(lesion.right_to_left_open(), right, &self.right_to_left)?;
        let to_right = send(lesion.left_to_right_open(), left, &self.left_to_right)?;
        match noise {
            None => Ok((to_left, to_right)),
            Some(n) => {
                check_message("link noise to the left", &n.to_left, &to_left)?;
                check_message("link noise to the right", &n.to_right, &to_right)?;
                Ok(((to_left + &n.to_left)?, (to_right + &n.to_right)?))
            }
        }
    }
}

fn check_message(op: &'static str, noise: &Tensor, message: &Tensor) -> Result<()> {
    if noise.dims() != message.dims() {
        return Err(Error::Shape {
            op,
            expected: format!("{:?}", message.dims()),
            got: noise.dims().to_vec(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar_state(v: f64) -> Tensor {
        Tensor::full(v, (1, 1), &Device::Cpu).unwrap()
    }

    fn value(t: &Tensor) -> f64 {
        t.flatten_all().unwrap().to_vec1::<f64>().unwrap()[0]
    }

    #[test]
    fn delay_line_returns_states_exactly_lag_steps_old() {
        for lag in [1usize, 2, 5] {
            let mut line = DelayLine::zeros(lag, 1, 1, &Device::Cpu, DType::F64).unwrap();
            for t in 0..12usize {
                // At step t the reader sees h(t − lag), zero for t < lag.
                let expected = if t >= lag {
                    (t - lag) as f64 + 1.0
                } else {
                    0.0
                };
                assert_eq!(value(line.oldest()), expected, "lag {lag}, t {t}");
                // h(t) is stored as t + 1.
                line = line.pushed(scalar_state(t as f64 + 1.0));
                assert_eq!(value(line.newest()), t as f64 + 1.0);
                assert_eq!(line.lag(), lag);
            }
        }
        assert!(DelayLine::zeros(0, 1, 1, &Device::Cpu, DType::F64).is_err());
    }

    #[test]
    fn with_state_replaces_by_age() {
        let mut line = DelayLine::zeros(3, 1, 1, &Device::Cpu, DType::F64).unwrap();
        for t in 0..3 {
            line = line.pushed(scalar_state(t as f64));
        }
        let l2 = line.with_state(2, scalar_state(9.0)).unwrap();
        let got: Vec<f64> = l2.states().map(value).collect();
        assert_eq!(got, vec![9.0, 1.0, 2.0]);
        assert!(line.with_state(3, scalar_state(0.0)).is_err());
    }
}
