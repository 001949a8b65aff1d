//! Safetensors files that prove their integrity: the SHA-256 of their tensors, stored in the file's
//! metadata when it is written and verified when it is read, so that a flipped bit or a torn copy is
//! refused instead of silently resumed from.
//!
//! The digest covers every tensor in name order: its name, its dtype, its shape and its bytes
//! (see [`tensor_digest`]). It is stored under the metadata key [`CHECKSUM_KEY`] as 64 lowercase
//! hex digits. Readers that ignore metadata (PyTorch's `safetensors.torch.load_file`) read the
//! files as before.
//!
//! `best.safetensors` is bound to its run's config as well: its digest also covers the resolved
//! config (`config.toml`'s text, [`Binding::Config`]), so weights are never reported under a config
//! they were not trained with. Files written before the binding (the converged sweep's, landed
//! under `results/`) carry the digest of their tensors alone and still verify ([`Binding::Tensors`]);
//! for them the run id derived from `config.toml`, which must name the run's directory, is the
//! check ([`crate::finished`]).
//!
//! Files are written whole into memory, then with [`experiment::atomic_write`]: a temporary file
//! (mode 0644 under the usual umask, like every other result file), synced, renamed into place, the
//! directory synced.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use safetensors::tensor::{Dtype, SafeTensors, View};
use sha2::{Digest, Sha256};

/// The metadata key holding the digest.
pub const CHECKSUM_KEY: &str = "bilateral_motor.sha256";

/// Why a checked safetensors file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum IntegrityError {
    /// The file could not be read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid safetensors file (torn, truncated, not safetensors).
    #[error("{} is not a readable safetensors file ({message})", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// The file has no checksum: written by a build from before checksums (or by another program).
    #[error("{} has no checksum (written by an earlier build, or not by the trainer), so its integrity cannot be proven", path.display())]
    NoChecksum {
        /// The file.
        path: PathBuf,
    },
    /// The tensors (with the run's config, for best parameters) do not match the checksum recorded
    /// when the file was written.
    #[error("{} is corrupt: its tensors do not match the checksum recorded when it was written (for best parameters: or they belong to another config than the run's config.toml)", path.display())]
    Mismatch {
        /// The file.
        path: PathBuf,
    },
    /// A tensor could not be converted to or from its bytes.
    #[error("{}: tensor conversion failed", path.display())]
    Tensor {
        /// The file.
        path: PathBuf,
        #[source]
        source: Box<candle_core::Error>,
    },
}

/// What a verified digest covered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Binding {
    /// The tensors alone (checkpoints; `best.safetensors` written before the binding).
    Tensors,
    /// The tensors and the run's resolved config.
    Config,
}

/// The SHA-256 of `(name, dtype, shape, bytes)` items, taken in the order given (callers sort by
/// name), as 64 lowercase hex digits. Each item contributes its name's length and bytes, the
/// dtype's name's length and bytes, the rank and each dimension (u64 little endian), then the
/// data's length and bytes, so that no two different sets of tensors share one input.
pub fn tensor_digest<'a>(
    items: impl IntoIterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
) -> String {
    bound_digest(items, None)
}

/// As [`tensor_digest`], followed, when `config` is given, by one more item: the name
/// `__config__`, the type field `toml` (no dtype is named so, so no tensor gives this item), no
/// dimensions, and the config's text as data.
pub fn bound_digest<'a>(
    items: impl IntoIterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
    config: Option<&str>,
) -> String {
    let mut hash = Sha256::new();
    let mut field = |bytes: &[u8]| {
        hash.update((bytes.len() as u64).to_le_bytes());
        hash.update(bytes);
    };
    for (name, dtype, shape, data) in items {
        field(name.as_bytes());
        field(dtype.to_string().as_bytes());
        let dims: Vec<u8> = shape
            .iter()
            .flat_map(|&d| (d as u64).to_le_bytes())
            .collect();
        field(&dims);
        field(data);
    }
    if let Some(text) = config {
        field(b"__config__");
        field(b"toml");
        field(&[]);
        field(text.as_bytes());
    }
    hash.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The digest of in-memory tensors (as [`bound_digest`]).
fn digest_of(tensors: &HashMap<String, Tensor>, config: Option<&str>) -> String {
    let mut named: Vec<(&String, &Tensor)> = tensors.iter().collect();
    named.sort_by_key(|(name, _)| *name);
    let bytes: Vec<_> = named.iter().map(|(_, t)| View::data(*t)).collect();
    bound_digest(
        named
            .iter()
            .zip(&bytes)
            .map(|((name, t), b)| (name.as_str(), View::dtype(*t), t.dims(), b.as_ref())),
        config,
    )
}

/// Writes `tensors` to `path` atomically, with their digest in the metadata.
///
/// # Errors
/// [`IntegrityError::Malformed`] when safetensors refuses the tensors; [`IntegrityError::Io`].
pub fn save(path: &Path, tensors: &HashMap<String, Tensor>) -> Result<(), IntegrityError> {
    save_bound(path, tensors, None)
}

/// As [`save`], the digest also covering the resolved config's text `config` when given
/// ([`bound_digest`]; one metadata key either way, so identical files have identical bytes).
///
/// # Errors
/// As [`save`].
pub fn save_bound(
    path: &Path,
    tensors: &HashMap<String, Tensor>,
    config: Option<&str>,
) -> Result<(), IntegrityError> {
    let metadata = HashMap::from([(CHECKSUM_KEY.to_string(), digest_of(tensors, config))]);
    let bytes = safetensors::tensor::serialize(tensors, Some(metadata)).map_err(|e| {
        IntegrityError::Malformed {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    })?;
    experiment::atomic_write(path, &bytes).map_err(|source| IntegrityError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads the tensors of `path` onto `device` after verifying their digest.
///
/// # Errors
/// [`IntegrityError::NoChecksum`] for a file without one, [`IntegrityError::Mismatch`] when the
/// tensors differ from it; [`IntegrityError::Malformed`], [`IntegrityError::Io`].
pub fn load(path: &Path, device: &Device) -> Result<HashMap<String, Tensor>, IntegrityError> {
    let bytes = std::fs::read(path).map_err(|source| IntegrityError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    verify(path, &bytes)?;
    candle_core::safetensors::load_buffer(&bytes, device).map_err(|source| IntegrityError::Tensor {
        path: path.to_path_buf(),
        source: Box::new(source),
    })
}

/// Verifies the digest of a safetensors file's `bytes` (read from `path`, named in errors).
///
/// # Errors
/// As [`load`].
pub fn verify(path: &Path, bytes: &[u8]) -> Result<(), IntegrityError> {
    verify_bound(path, bytes, None).map(|_| ())
}

/// Verifies a file whose digest may cover the resolved config `config` as well: it matches either
/// its tensors alone (a file from before the binding) or, when `config` is given, its tensors
/// and `config`; which one it matched is returned.
///
/// # Errors
/// [`IntegrityError::Mismatch`] when neither matches (a corrupt file, or weights of another
/// config); otherwise as [`load`].
pub fn verify_bound(
    path: &Path,
    bytes: &[u8],
    config: Option<&str>,
) -> Result<Binding, IntegrityError> {
    let malformed = |e: safetensors::SafeTensorError| IntegrityError::Malformed {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let (_, metadata) = SafeTensors::read_metadata(bytes).map_err(malformed)?;
    let Some(recorded) = metadata
        .metadata()
        .as_ref()
        .and_then(|m| m.get(CHECKSUM_KEY))
    else {
        return Err(IntegrityError::NoChecksum {
            path: path.to_path_buf(),
        });
    };
    let file = SafeTensors::deserialize(bytes).map_err(malformed)?;
    let mut views = file.tensors();
    views.sort_by(|a, b| a.0.cmp(&b.0));
    let digest = |config| {
        bound_digest(
            views
                .iter()
                .map(|(name, view)| (name.as_str(), view.dtype(), view.shape(), view.data())),
            config,
        )
    };
    if &digest(None) == recorded {
        return Ok(Binding::Tensors);
    }
    if config.is_some() && &digest(config) == recorded {
        return Ok(Binding::Config);
    }
    Err(IntegrityError::Mismatch {
        path: path.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("trainer-integrity-{name}-{}", std::process::id()))
    }

    fn tensors() -> HashMap<String, Tensor> {
        let device = Device::Cpu;
        HashMap::from([
            (
                "a".to_string(),
                Tensor::new(&[[1.5f32, -2.0], [0.25, 8.0]], &device).unwrap(),
            ),
            ("b".to_string(), Tensor::new(&[7u8, 8, 9], &device).unwrap()),
        ])
    }

    #[test]
    fn a_saved_file_loads_back_and_any_flipped_bit_of_a_tensor_is_refused() {
        let path = scratch("flip");
        save(&path, &tensors()).unwrap();
        let loaded = load(&path, &Device::Cpu).unwrap();
        assert_eq!(
            loaded["a"].to_vec2::<f32>().unwrap(),
            vec![vec![1.5, -2.0], vec![0.25, 8.0]]
        );
        let clean = std::fs::read(&path).unwrap();
        // Every bit of the data section (after the 8-byte length and the header).
        let header = 8 + u64::from_le_bytes(clean[..8].try_into().unwrap()) as usize;
        for byte in header..clean.len() {
            for bit in 0..8 {
                let mut flipped = clean.clone();
                flipped[byte] ^= 1 << bit;
                assert!(
                    matches!(
                        verify(&path, &flipped),
                        Err(IntegrityError::Mismatch { .. })
                    ),
                    "byte {byte} bit {bit} not detected"
                );
            }
        }
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_file_without_checksum_is_refused_naming_it() {
        let path = scratch("old");
        candle_core::safetensors::save(&tensors(), &path).unwrap();
        let err = load(&path, &Device::Cpu).unwrap_err();
        assert!(matches!(err, IntegrityError::NoChecksum { .. }));
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "{err}"
        );
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn digests_tell_names_shapes_and_dtypes_apart() {
        let one = tensor_digest([("ab", Dtype::F32, &[1usize][..], &[0u8; 4][..])]);
        let renamed = tensor_digest([("ba", Dtype::F32, &[1usize][..], &[0u8; 4][..])]);
        let reshaped = tensor_digest([("ab", Dtype::F32, &[1usize, 1][..], &[0u8; 4][..])]);
        let retyped = tensor_digest([("ab", Dtype::I32, &[1usize][..], &[0u8; 4][..])]);
        assert_eq!(one.len(), 64);
        for other in [renamed, reshaped, retyped] {
            assert_ne!(one, other);
        }
    }
}
