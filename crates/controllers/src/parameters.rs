//! The trainable parameters of a controller: named candle [`Var`]s in a fixed order, with
//! PyTorch-style names and layouts, saved and loaded as safetensors.
//!
//! Order (used by [`Parameters::vars`], snapshots and checkpoints, and also the order in which
//! the initialisers draw from the generator):
//! - monolithic: `gru.weight_ih` \[384, 34\], `gru.weight_hh` \[384, 128\], `gru.bias_ih` \[384\],
//!   `gru.bias_hh` \[384\], `readout.weight` \[12, 128\], `readout.bias` \[12\];
//! - bilateral: `gru_left.weight_ih` \[192, in\], `gru_left.weight_hh` \[192, 64\],
//!   `gru_left.bias_ih` \[192\], `gru_left.bias_hh` \[192\], the same four for `gru_right`,
//!   `readout_left.weight` \[12, 64\], `readout_right.weight` \[12, 64\], `readout.bias` \[12\], and
//!   with the channel `channel_right_to_left.weight` \[64, 64\], `channel_left_to_right.weight`
//!   \[64, 64\]; in = 34 without and 34 + 64 = 98 with the channel.
//!
//! GRU weights are stacked by gate in PyTorch's order (r, z, n): rows 0..H are the reset gate,
//! H..2H the update gate, 2H..3H the candidate.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Tensor, Var};

use crate::error::{Error, Result};

/// Named trainable variables in their fixed order (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct Parameters {
    entries: Vec<(String, Var)>,
}

impl Parameters {
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// Appends a parameter initialised to `value` and returns its `Var`.
    pub(crate) fn push(&mut self, name: &str, value: Tensor) -> Result<Var> {
        debug_assert!(self.get(name).is_none(), "duplicate parameter {name}");
        let var = Var::from_tensor(&value)?;
        self.entries.push((name.to_string(), var.clone()));
        Ok(var)
    }

    /// `(name, var)` pairs in the fixed order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Var)> {
        self.entries.iter().map(|(n, v)| (n.as_str(), v))
    }

    /// Parameter names in the fixed order.
    pub fn names(&self) -> Vec<&str> {
        self.entries.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The trainable variables in the fixed order (cheap handles sharing storage with the model:
    /// an optimizer updating them updates the model).
    pub fn vars(&self) -> Vec<Var> {
        self.entries.iter().map(|(_, v)| v.clone()).collect()
    }

    /// The variable called `name`, if any.
    pub fn get(&self, name: &str) -> Option<&Var> {
        self.entries.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    /// Number of parameter tensors.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Total number of trainable scalars.
    pub fn count(&self) -> usize {
        self.entries.iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// Deep copies of the current values, in the fixed order (for "best parameters so far";
    /// unaffected by later optimizer steps).
    ///
    /// # Errors
    /// candle errors from the copy.
    pub fn snapshot(&self) -> Result<Vec<Tensor>> {
        self.entries
            .iter()
            .map(|(_, v)| Ok(v.as_tensor().copy()?))
            .collect()
    }

    /// Writes `values` (same order, same shapes) into the variables in place.
    ///
    /// # Errors
    /// [`Error::SnapshotLength`], [`Error::ParameterShape`], candle errors.
    pub fn restore(&self, values: &[Tensor]) -> Result<()> {
        if values.len() != self.entries.len() {
            return Err(Error::SnapshotLength {
                expected: self.entries.len(),
                got: values.len(),
            });
        }
        for ((name, var), value) in self.entries.iter().zip(values) {
            set_checked(name, var, value)?;
        }
        Ok(())
    }

    /// Sets the parameter `name` to `value` (converted to the parameter's dtype and device).
    ///
    /// # Errors
    /// [`Error::MissingTensor`] (path `"<set>"`) for an unknown name, [`Error::ParameterShape`].
    pub fn set(&self, name: &str, value: &Tensor) -> Result<()> {
        let var = self.get(name).ok_or_else(|| Error::MissingTensor {
            path: "<set>".to_string(),
            name: name.to_string(),
        })?;
        set_checked(name, var, value)
    }

    /// The current values by name (shared storage, not copies).
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        self.entries
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect()
    }

    /// Saves every parameter to a safetensors file under its PyTorch-style name, in the model's
    /// dtype.
    ///
    /// # Errors
    /// candle I/O and serialisation errors.
    pub fn save_safetensors(&self, path: impl AsRef<Path>) -> Result<()> {
        candle_core::safetensors::save(&self.tensors(), path.as_ref())?;
        Ok(())
    }

    /// Loads a safetensors file written by [`Parameters::save_safetensors`] (or by PyTorch with
    /// the same names and layouts) into the variables in place. Every parameter must be present
    /// with its exact shape and no other tensor may be in the file; values of another float
    /// dtype are converted to the model's dtype.
    ///
    /// # Errors
    /// [`Error::MissingTensor`], [`Error::UnexpectedTensor`], [`Error::ParameterShape`], candle
    /// I/O errors.
    pub fn load_safetensors(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let device = match self.entries.first() {
            Some((_, v)) => v.device().clone(),
            None => return Ok(()),
        };
        let loaded = candle_core::safetensors::load(path, &device)?;
        self.load_tensors(&loaded, &path.display().to_string())
    }

    /// Writes `loaded` (tensors by name, read from the file `shown`) into the variables in place,
    /// under the rules of [`Parameters::load_safetensors`]: every parameter present with its exact
    /// shape, no other tensor; nothing is written unless all of them fit.
    ///
    /// # Errors
    /// [`Error::MissingTensor`], [`Error::UnexpectedTensor`], [`Error::ParameterShape`], candle
    /// errors.
    pub fn load_tensors(&self, loaded: &HashMap<String, Tensor>, shown: &str) -> Result<()> {
        let mut extra: Vec<&String> = loaded
            .keys()
            .filter(|k| self.get(k.as_str()).is_none())
            .collect();
        extra.sort();
        if let Some(name) = extra.first() {
            return Err(Error::UnexpectedTensor {
                path: shown.to_string(),
                name: name.to_string(),
            });
        }
        // Check everything before writing anything, so a bad file leaves the model untouched.
        for (name, var) in &self.entries {
            let value = loaded.get(name).ok_or_else(|| Error::MissingTensor {
                path: shown.to_string(),
                name: name.clone(),
            })?;
            check_shape(name, var, value)?;
        }
        for (name, var) in &self.entries {
            set_checked(name, var, &loaded[name])?;
        }
        Ok(())
    }
}

fn check_shape(name: &str, var: &Var, value: &Tensor) -> Result<()> {
    if var.dims() != value.dims() {
        return Err(Error::ParameterShape {
            name: name.to_string(),
            expected: var.dims().to_vec(),
            got: value.dims().to_vec(),
        });
    }
    Ok(())
}

fn set_checked(name: &str, var: &Var, value: &Tensor) -> Result<()> {
    check_shape(name, var, value)?;
    // A copy: `Var::set` refuses a tensor that shares the variable's own storage.
    let value = value
        .to_device(var.device())?
        .to_dtype(var.dtype())?
        .copy()?;
    var.set(&value)?;
    Ok(())
}
