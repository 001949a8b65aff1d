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
    generator_on(seed, stream as u64)
}

/// The generator of ChaCha stream number `stream` for a run seeded with `seed`, at its start.
fn generator_on(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// The first ChaCha stream number of the extra evaluation draws (2³²): far above the
/// [`RngStream`] purposes (0–5), so that a purpose added later cannot meet a draw's stream.
pub const EVALUATION_DRAW_STREAM_BASE: u64 = 1 << 32;

/// The ChaCha stream numbers `(reach, hold)` of evaluation draw `draw` (docs/protocol.md §5), the
/// one place the mapping is defined.
///
/// - Draw 0 is the protocol's own evaluation: [`RngStream::EvaluationReach`] (4) and
///   [`RngStream::EvaluationHold`] (5), so every `metrics.parquet` is that draw.
/// - Draw e ≥ 1 (the re-evaluations of `trainer evaluate --draws E`) is the pair
///   `(BASE + 2(e − 1), BASE + 2(e − 1) + 1)` with `BASE` = [`EVALUATION_DRAW_STREAM_BASE`] = 2³².
///
/// The map is injective: no two draws share a stream and no draw e ≥ 1 meets streams 0–5 (its
/// streams lie in [2³², 2³³)). The streams depend on the draw only, and the generators on
/// (seed, draw) only, so all runs of one seed (any model, λ, k, δ) meet the same trials and noise
/// in every draw (common random numbers).
pub fn evaluation_streams(draw: u32) -> (u64, u64) {
    match draw {
        0 => (
            RngStream::EvaluationReach as u64,
            RngStream::EvaluationHold as u64,
        ),
        e => {
            let reach = EVALUATION_DRAW_STREAM_BASE + 2 * (u64::from(e) - 1);
            (reach, reach + 1)
        }
    }
}

/// The evaluation generators `(reach, hold)` of draw `draw` for a run seeded with `seed`, at their
/// start (streams of [`evaluation_streams`]). Draw 0 equals
/// `(generator(seed, RngStream::EvaluationReach), generator(seed, RngStream::EvaluationHold))`.
pub fn evaluation_generators(seed: u64, draw: u32) -> (ChaCha8Rng, ChaCha8Rng) {
    let (reach, hold) = evaluation_streams(draw);
    (generator_on(seed, reach), generator_on(seed, hold))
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

    #[test]
    fn draw_zero_is_the_protocols_evaluation_streams() {
        assert_eq!(evaluation_streams(0), (4, 5));
        let (mut reach, mut hold) = evaluation_generators(7, 0);
        let (mut old_reach, mut old_hold) = (
            generator(7, RngStream::EvaluationReach),
            generator(7, RngStream::EvaluationHold),
        );
        for _ in 0..8 {
            assert_eq!(reach.next_u64(), old_reach.next_u64());
            assert_eq!(hold.next_u64(), old_hold.next_u64());
        }
    }

    #[test]
    fn draw_streams_never_collide() {
        let purposes = [0u64, 1, 2, 3, 4, 5];
        let mut seen = std::collections::BTreeSet::new();
        for draw in (0..=1000).chain([u32::MAX - 1, u32::MAX]) {
            let (reach, hold) = evaluation_streams(draw);
            assert!(
                seen.insert(reach) && seen.insert(hold),
                "draw {draw} reuses a stream"
            );
            if draw > 0 {
                assert!(
                    !purposes.contains(&reach) && !purposes.contains(&hold),
                    "draw {draw}"
                );
            }
        }
        // Same (seed, draw): same numbers; another draw or seed: other numbers.
        let first = |seed, draw| evaluation_generators(seed, draw).1.next_u64();
        assert_eq!(first(3, 2), first(3, 2));
        assert_ne!(first(3, 2), first(3, 1));
        assert_ne!(first(3, 2), first(4, 2));
        assert_ne!(first(3, 1), first(3, 0));
    }
}
