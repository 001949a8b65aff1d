//! Run ids: a readable name derived from the resolved config, plus a hash of all of it.
//!
//! `bilateral_cc-d5-lam0.001-k0.1-seed0-3f2a9c01b7de` — model, delay (channel models only), the
//! channel width and init when not the default (`-w16`, `-init_pytorch`), λ, k and seed for
//! humans, then 48 bits of the FNV-1a hash of [`RunConfig::to_toml_string`], so two configs that
//! differ in any key (batch size, truncation, …) never share a directory.
//!
//! λ and k are written in their plain decimal form (`0.001`, `0.2`) when it has at most
//! [`MAX_PLAIN_NUMBER_CHARS`] characters, else in Rust's shortest exponent form (`1e-300`,
//! `1.5e-11`): every id that had a short number keeps it, and no valid value makes an id too long
//! for a file name (its readable part stays under 160 bytes; a file name may have 255).

use crate::config::RunConfig;

/// The longest plain decimal form of λ or k written into a run id (`0.0000000001`, 1e-10, is the
/// longest); longer ones are written as exponents.
pub const MAX_PLAIN_NUMBER_CHARS: usize = 12;

/// A number as a run id writes it (see the module docs).
fn id_number(x: f64) -> String {
    let plain = x.to_string();
    if plain.len() <= MAX_PLAIN_NUMBER_CHARS {
        plain
    } else {
        format!("{x:e}")
    }
}

const FNV_OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// The 64-bit FNV-1a hash of `bytes`: small, stable across platforms and Rust versions (unlike
/// `std`'s `DefaultHasher`), which is what a name on disk needs.
pub fn fnv1a_64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(FNV_OFFSET_BASIS, |hash, &byte| {
        (hash ^ u64::from(byte)).wrapping_mul(FNV_PRIME)
    })
}

impl RunConfig {
    /// The run's id, derived from the resolved config only (see the module docs).
    pub fn run_id(&self) -> String {
        let delay = self
            .model
            .delay_steps()
            .map(|d| format!("-d{d}"))
            .unwrap_or_default();
        let width = self
            .non_default_channel_width()
            .map(|w| format!("-w{w}"))
            .unwrap_or_default();
        let init = self
            .non_default_init()
            .map(|i| format!("-init_{i}"))
            .unwrap_or_default();
        let hash = fnv1a_64(self.to_toml_string().as_bytes()) >> 16;
        format!(
            "{}{delay}{width}{init}-lam{}-k{}-seed{}-{hash:012x}",
            self.model.name(),
            id_number(self.energy_lambda),
            id_number(self.noise_k),
            self.seed
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controllers::ModelSpec;

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // Test vectors of the FNV reference (Fowler, Noll, Vo): "" and "a", "foobar".
        assert_eq!(fnv1a_64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a_64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a_64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn run_ids_are_readable_and_distinct() {
        let base = RunConfig::default();
        let id = base.run_id();
        assert!(
            id.starts_with("bilateral_cc-d5-lam0.001-k0.1-seed0-"),
            "{id}"
        );
        assert_eq!(id, RunConfig::default().run_id());
        let other_batch = RunConfig {
            batch_size: 64,
            ..RunConfig::default()
        };
        assert_ne!(other_batch.run_id(), id);
        let mono = RunConfig {
            model: ModelSpec::Monolithic,
            ..RunConfig::default()
        };
        assert!(mono.run_id().starts_with("monolithic-lam0.001-k0.1-seed0-"));
    }
}
