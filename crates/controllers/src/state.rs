//! The recurrent state carried between controller steps: GRU hidden states and, for the
//! channel model, the delay buffer.

use candle_core::Tensor;

use crate::channel::DelayLine;

/// A controller's recurrent state between steps. Built by [`crate::Controller::zero_state`],
/// returned by each step, cut from the graph by [`RecurrentState::detach`].
#[derive(Debug, Clone)]
pub enum RecurrentState {
    /// The monolithic GRU's hidden state h (B, 128).
    Monolithic {
        /// h (B, H).
        hidden: Tensor,
    },
    /// Each hemisphere's recent hidden states, each (B, 64). Without the channel the lines hold
    /// one state (the current h); with it, ℓ = max(δ, 1) states, the newest being the current
    /// h and the oldest the one the other hemisphere reads at the next step.
    Bilateral {
        /// h_L(t − ℓ + 1) … h_L(t).
        left: DelayLine,
        /// h_R(t − ℓ + 1) … h_R(t).
        right: DelayLine,
    },
}

impl RecurrentState {
    /// The same state with every tensor (hidden states and the whole delay buffer) detached
    /// from the autograd graph, for truncated BPTT. Values are unchanged.
    pub fn detach(&self) -> Self {
        match self {
            RecurrentState::Monolithic { hidden } => RecurrentState::Monolithic {
                hidden: hidden.detach(),
            },
            RecurrentState::Bilateral { left, right } => RecurrentState::Bilateral {
                left: left.detach(),
                right: right.detach(),
            },
        }
    }

    /// Batch size B.
    pub fn batch_size(&self) -> usize {
        let h = match self {
            RecurrentState::Monolithic { hidden } => hidden,
            RecurrentState::Bilateral { left, .. } => left.newest(),
        };
        h.dims()[0]
    }

    /// A short description for error messages: `"monolithic"` or `"bilateral (lag 5)"`.
    pub fn describe(&self) -> String {
        match self {
            RecurrentState::Monolithic { .. } => "monolithic".to_string(),
            RecurrentState::Bilateral { left, .. } => format!("bilateral (lag {})", left.lag()),
        }
    }
}
