//! The run's random generators: one ChaCha8 stream per purpose, all derived from the run's `seed`,
//! and their saveable state (docs/protocol.md §3: every draw comes from seeded generators owned by
//! the run and saved in its checkpoint).
//!
//! Streams separate purposes so that, e.g., the validation and evaluation draws depend only on the
//! seed, never on how many numbers training consumed, the model, λ, k or δ (paired tests compare
//! the same trials).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// What a generator is used for; its discriminant is the ChaCha stream number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RngStream {
    /// Parameter initialisation.
    Init = 0,
    /// Training trials (targets, forces), motor and sensory noise during training.
    Training = 1,
    /// The fixed validation reach set's noise (rebuilt identically at every validation).
    ValidationReach = 2,
    /// The fixed validation hold set's forces and noise.
    ValidationHold = 3,
    /// The evaluation reach rollouts' noise (docs/protocol.md §5), shared by every condition and
    /// lesion.
    EvaluationReach = 4,
    /// The evaluation hold rollouts' forces (standard normal, scaled by each condition's σ) and
    /// noise, shared by every condition and lesion.
    EvaluationHold = 5,
    /// The channel analyses' link noise in reach rollouts (docs/channel.md): its own stream, so
    /// the rollout's motor and sensory draws stay those of the noiseless evaluation.
    LinkNoiseReach = 1000,
    /// The channel analyses' link noise in hold rollouts.
    LinkNoiseHold = 1001,
}

/// The generator of `stream` for a run seeded with `seed`, at its start.
pub fn generator(seed: u64, stream: RngStream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64);
    rng
}

/// The exact position of a ChaCha8 generator, for checkpoints: restoring it continues the same
/// sequence of numbers.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte key, hex-encoded.
    pub seed_hex: String,
    /// The stream number.
    pub stream: u64,
    /// The position in the stream in 32-bit words, as a decimal string (a u128).
    pub word_pos: String,
}

impl RngState {
    /// Captures the position of `rng`.
    pub fn capture(rng: &ChaCha8Rng) -> Self {
        Self {
            seed_hex: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// A generator at the captured position; `None` when the state is malformed.
    pub fn restore(&self) -> Option<ChaCha8Rng> {
        if self.seed_hex.len() != 64 {
            return None;
        }
        let mut seed = [0u8; 32];
        for (i, byte) in seed.iter_mut().enumerate() {
            *byte = u8::from_str_radix(self.seed_hex.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos.parse().ok()?);
        Some(rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn restored_generator_continues_the_sequence() {
        let mut rng = generator(42, RngStream::Training);
        for _ in 0..37 {
            rng.next_u32();
        }
        let state = RngState::capture(&rng);
        let expected: Vec<u64> = (0..10).map(|_| rng.next_u64()).collect();
        let mut restored = state.restore().unwrap();
        let got: Vec<u64> = (0..10).map(|_| restored.next_u64()).collect();
        assert_eq!(got, expected);
    }

    #[test]
    fn streams_differ_and_depend_only_on_the_seed() {
        let a = generator(1, RngStream::ValidationReach).next_u64();
        assert_eq!(a, generator(1, RngStream::ValidationReach).next_u64());
        assert_ne!(a, generator(1, RngStream::EvaluationReach).next_u64());
        assert_ne!(a, generator(2, RngStream::ValidationReach).next_u64());
    }
}
