//! Seeded initialisers (docs/protocol.md §2 "Init"), drawn on the CPU in f64 from a caller-owned
//! [`ChaCha8Rng`] and only then turned into tensors of the model's dtype, and the two schemes a
//! model can start from ([`Init`], config key `init`).
//!
//! Draw order (part of the reproducibility contract): every initialiser consumes the generator
//! for one `(rows, cols)` matrix (or vector) in row-major order, and the models call them in the
//! documented parameter order of [`crate::Parameters`]. Zero and constant initialisers draw nothing.

use candle_core::{DType, Device, Tensor};
use nalgebra::DMatrix;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};

use crate::error::{Error, Result};
use crate::spec::OUTPUT_BIAS_INIT;

/// Where every parameter starts (config key `init`; docs/protocol.md §2, a choice the study left
/// open: it says only that it trained with PyTorch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Init {
    /// MotorNet's GRU policy: GRU input weights Xavier-uniform and recurrent weights orthogonal on
    /// the stacked (3H, ·) tensors, GRU biases 0, readout and channel weights Xavier-uniform,
    /// readout bias −5 (σ(−5) ≈ 0.007: a nearly silent start). The default.
    #[default]
    MotorNet,
    /// PyTorch's own defaults for the modules the study would use: every `GRUCell` tensor
    /// U(−1/√H, 1/√H); every `Linear` weight (readouts, channel maps) U(−1/√fan_in, 1/√fan_in),
    /// fan_in its input width (H of the hidden state it reads); the shared readout bias
    /// U(−1/√128, 1/√128), as the bias of one `Linear(128, 12)` over all 128 hidden units the
    /// readout reads ([h_L; h_R] for the bilateral models). Commands start near σ(0) = 0.5.
    PyTorch,
}

impl Init {
    /// The config spelling of every scheme, in order.
    pub const NAMES: &'static [&'static str] = &["motornet", "pytorch"];

    /// The config spelling: `"motornet"` or `"pytorch"`.
    pub fn name(self) -> &'static str {
        match self {
            Init::MotorNet => "motornet",
            Init::PyTorch => "pytorch",
        }
    }

    /// The scheme spelled `name`, `None` for an unknown name.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "motornet" => Some(Init::MotorNet),
            "pytorch" => Some(Init::PyTorch),
            _ => None,
        }
    }

    /// A GRU cell's four tensors in PyTorch's order (W_ih (3H, in), W_hh (3H, H), b_ih (3H),
    /// b_hh (3H)), row-major, drawn in that order. MotorNet draws the two weights only (its biases
    /// are zero).
    pub(crate) fn gru(
        self,
        input_size: usize,
        hidden_size: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<[Vec<f64>; 4]> {
        let g = 3 * hidden_size;
        Ok(match self {
            Init::MotorNet => [
                xavier_uniform(g, input_size, rng)?,
                orthogonal(g, hidden_size, rng)?,
                vec![0.0; g],
                vec![0.0; g],
            ],
            Init::PyTorch => {
                let a = pytorch_bound(hidden_size);
                [
                    symmetric_uniform("GRUCell weight_ih", g, input_size, a, rng)?,
                    symmetric_uniform("GRUCell weight_hh", g, hidden_size, a, rng)?,
                    symmetric_uniform("GRUCell bias_ih", g, 1, a, rng)?,
                    symmetric_uniform("GRUCell bias_hh", g, 1, a, rng)?,
                ]
            }
        })
    }

    /// A bias-free `Linear` weight (`rows`, `cols`) = (out, in), row-major: Xavier-uniform
    /// (MotorNet) or U(−1/√in, 1/√in) (PyTorch).
    pub(crate) fn linear_weight(
        self,
        rows: usize,
        cols: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<f64>> {
        match self {
            Init::MotorNet => xavier_uniform(rows, cols, rng),
            Init::PyTorch => {
                symmetric_uniform("Linear weight", rows, cols, pytorch_bound(cols), rng)
            }
        }
    }

    /// The shared readout bias (`len`) of a readout reading `fan_in` hidden units: the constant
    /// [`OUTPUT_BIAS_INIT`] (MotorNet, draws nothing) or U(−1/√fan_in, 1/√fan_in) (PyTorch).
    pub(crate) fn readout_bias(
        self,
        len: usize,
        fan_in: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<f64>> {
        match self {
            Init::MotorNet => Ok(vec![OUTPUT_BIAS_INIT; len]),
            Init::PyTorch => symmetric_uniform("Linear bias", len, 1, pytorch_bound(fan_in), rng),
        }
    }
}

impl std::fmt::Display for Init {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// PyTorch's default bound 1/√fan_in (`GRUCell`: fan_in = H; `Linear`: its input width; the
/// `kaiming_uniform_(a = √5)` of a `Linear` weight reduces to the same bound).
pub fn pytorch_bound(fan_in: usize) -> f64 {
    1.0 / (fan_in as f64).sqrt()
}

/// U(−a, a) values for a `(rows, cols)` matrix, row-major.
///
/// # Errors
/// [`Error::OutOfRange`] for an empty shape or a bound that is not positive and finite.
pub fn symmetric_uniform(
    op: &'static str,
    rows: usize,
    cols: usize,
    a: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f64>> {
    check_shape(op, rows, cols)?;
    let dist = Uniform::new(-a, a).map_err(|_| Error::OutOfRange {
        op,
        name: "bound",
        value: a,
        range: "(0, inf)",
    })?;
    Ok((0..rows * cols).map(|_| dist.sample(rng)).collect())
}

/// Xavier/Glorot-uniform bound a = gain · √(6 / (fan_in + fan_out)) with gain 1, for a
/// `(rows, cols)` = (fan_out, fan_in) weight, as PyTorch's `xavier_uniform_`.
pub fn xavier_bound(rows: usize, cols: usize) -> f64 {
    (6.0 / (rows + cols) as f64).sqrt()
}

/// Xavier-uniform values U(−a, a), a = [`xavier_bound`], for a `(rows, cols)` matrix, row-major.
///
/// # Errors
/// [`Error::OutOfRange`] for an empty shape.
pub fn xavier_uniform(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
    symmetric_uniform("xavier_uniform", rows, cols, xavier_bound(rows, cols), rng)
}

/// Orthogonal values for a `(rows, cols)` matrix, row-major, as PyTorch's `orthogonal_` (gain 1):
/// draw G ~ N(0, 1)^{rows×cols} row-major, transpose it if rows < cols, take the thin QR
/// decomposition G = Q R (nalgebra, f64), multiply column j of Q by sign(R_jj) (so the result is
/// unique given G; an exact zero, probability 0, counts as +1), and transpose back.
/// For rows ≥ cols the columns are orthonormal: Wᵀ W = I_cols (the stacked recurrent
/// (3H × H) GRU weight satisfies W_hhᵀ W_hh = I_H).
///
/// # Errors
/// [`Error::OutOfRange`] for an empty shape.
pub fn orthogonal(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
    check_shape("orthogonal", rows, cols)?;
    let draws: Vec<f64> = (0..rows * cols)
        .map(|_| StandardNormal.sample(&mut *rng))
        .collect();
    let g = DMatrix::from_row_slice(rows, cols, &draws);
    let transposed = rows < cols;
    let g = if transposed { g.transpose() } else { g };
    let qr = g.qr();
    let mut q = qr.q();
    let r = qr.r();
    for j in 0..q.ncols() {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let q = if transposed { q.transpose() } else { q };
    debug_assert_eq!((q.nrows(), q.ncols()), (rows, cols));
    let mut out = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        for j in 0..cols {
            out.push(q[(i, j)]);
        }
    }
    Ok(out)
}

/// A `shape` tensor of `dtype` on `device` from row-major f64 values.
///
/// # Errors
/// candle errors (length mismatch, device).
pub fn tensor_from_f64(
    values: Vec<f64>,
    shape: &[usize],
    device: &Device,
    dtype: DType,
) -> Result<Tensor> {
    Ok(Tensor::from_vec(values, shape, device)?.to_dtype(dtype)?)
}

fn check_shape(op: &'static str, rows: usize, cols: usize) -> Result<()> {
    if rows == 0 || cols == 0 {
        return Err(Error::OutOfRange {
            op,
            name: "rows * cols",
            value: (rows * cols) as f64,
            range: "[1, inf)",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn xavier_values_respect_the_bound_and_variance() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (rows, cols) = (192, 98);
        let v = xavier_uniform(rows, cols, &mut rng).unwrap();
        let a = (6.0f64 / 290.0).sqrt();
        assert!(v.iter().all(|x| x.abs() <= a));
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        // U(-a, a) has variance a²/3; with 18,816 draws the relative sd of the estimate is ~0.9%.
        assert!((var / (a * a / 3.0) - 1.0).abs() < 0.05, "var {var}");
        assert!(mean.abs() < 0.01 * a, "mean {mean}");
    }

    #[test]
    fn orthogonal_is_orthonormal_and_sign_corrected() {
        for &(rows, cols) in &[(192usize, 64usize), (5, 3), (3, 5), (4, 4)] {
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let mut replay = rng.clone();
            let w = orthogonal(rows, cols, &mut rng).unwrap();
            let w = DMatrix::from_row_slice(rows, cols, &w);
            let gram = if rows >= cols {
                w.transpose() * &w
            } else {
                &w * w.transpose()
            };
            let k = rows.min(cols);
            let err = (gram - DMatrix::<f64>::identity(k, k)).abs().max();
            assert!(err < 1e-12, "{rows}x{cols}: {err}");
            // Sign correction: with G the same Gaussian draws, Qᵀ G = R must be upper triangular
            // with a positive diagonal (tall case; the wide case is the transpose).
            let g: Vec<f64> = (0..rows * cols)
                .map(|_| StandardNormal.sample(&mut replay))
                .collect();
            let g = DMatrix::from_row_slice(rows, cols, &g);
            let (q, g) = if rows >= cols {
                (w, g)
            } else {
                (w.transpose(), g.transpose())
            };
            let r = q.transpose() * g;
            for i in 0..r.nrows() {
                assert!(r[(i, i)] > 0.0, "R[{i},{i}] = {}", r[(i, i)]);
                for j in 0..i.min(r.ncols()) {
                    assert!(r[(i, j)].abs() < 1e-10, "R[{i},{j}] = {}", r[(i, j)]);
                }
            }
        }
    }

    #[test]
    fn initialisers_are_deterministic_per_seed() {
        let a = orthogonal(12, 4, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        let b = orthogonal(12, 4, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        let c = orthogonal(12, 4, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(a.iter().zip(&c).any(|(x, y)| x != y));
        assert!(xavier_uniform(0, 4, &mut ChaCha8Rng::seed_from_u64(5)).is_err());
    }
}
