//! The sensory input's two per-step operations as candle ops with hand-written backwards, for
//! [`crate::Implementation::Fused`] (`crate::sensory` keeps the composed ops as [`crate::Implementation::Reference`]).
//!
//! - [`sample`]: one state's sensed values, (B, 28) per trial
//!   `[hand_L (2), hand_R (2), len_L/l_opt (6), v_L/(v_max l_opt) (6), len_R/l_opt (6),
//!   v_R/(v_max l_opt) (6)]` from the hand positions (2B, 2) and the muscle lengths and velocities
//!   (2B, 6), rows [left arm b, right arm b] (world hand positions, m; lengths m, velocities m/s),
//!   read from three blocks of one (K, 2B, 6) tensor ([`SensedBlocks`]): the fused step's packed
//!   output itself, so that the backward writes one gradient of the packed state instead of
//!   three narrowed views each padding theirs to its full size. Replaces nine composed ops
//!   (narrows, concatenations, a broadcast division) per step.
//! - [`observe`]: x (B, 34) = `[goal_L, goal_R, vision, proprio, context]` from the vision columns
//!   of the sample taken `vision_delay` steps ago, the proprioceptive columns of the one taken
//!   `proprio_delay` steps ago, and a constant (B, 34) holding the goals, the context and the
//!   sensory noise (zero in the sensed columns when there is none). Replaces three ops.
//!
//! Same arithmetic as the composed ops (a division by the same rounded scale, noise + value), so
//! the values are bit-identical; the tests compare values and gradients with the reference path
//! and check the gradients against central finite differences.

use candle_core::{CpuStorage, Layout, Shape, Tensor, WithDType};
use fused::op::{self, CpuOp1, CpuOp3, Float, Inputs3};

use crate::fused::packed::{SensedBlocks, W};
use crate::params::MUSCLES;

/// Columns of a sample: hands (4), then per arm lengths and velocities (2 · 2 · 6).
pub(crate) const SAMPLE_COLUMNS: usize = 4 + 4 * MUSCLES;
/// Columns of x (docs/protocol.md §1.6): goals (4), sample (28), context (2).
const X_COLUMNS: usize = 4 + SAMPLE_COLUMNS + 2;
/// The first sensed column of x.
const SENSED_START: usize = 4;

/// The arithmetic of a three-input op on contiguous slices of one float dtype.
trait Kernel3: CpuOp3 {
    /// The output from the three inputs.
    fn forward_values<T: WithDType>(&self, a: &[T], b: &[T], c: &[T]) -> Vec<T>;
    /// The gradients of the inputs that have one, flat, in input order, from ∂output.
    fn backward_values<T: WithDType>(&self, grad: &[T]) -> Vec<Vec<T>>;
}

/// [`Kernel3::forward_values`] on the storages' dtype (F32 or F64, all three the same).
fn forward3<K: Kernel3>(kernel: &K, inputs: Inputs3<'_>) -> candle_core::Result<CpuStorage> {
    fn typed<K: Kernel3, T: WithDType>(
        kernel: &K,
        [(s1, l1), (s2, l2), (s3, l3)]: Inputs3<'_>,
    ) -> candle_core::Result<CpuStorage> {
        let op = K::NAME;
        Ok(T::to_cpu_storage_owned(kernel.forward_values::<T>(
            op::contiguous(op, "input 1", s1, l1)?,
            op::contiguous(op, "input 2", s2, l2)?,
            op::contiguous(op, "input 3", s3, l3)?,
        )))
    }
    let storages = inputs.map(|(s, _)| s);
    match op::float_dtype(K::NAME, &storages)? {
        Float::F32 => typed::<K, f32>(kernel, inputs),
        Float::F64 => typed::<K, f64>(kernel, inputs),
    }
}

/// [`Kernel3::backward_values`] on `grad`'s dtype: the gradient of each of the first N inputs, shaped
/// like it, `None` for an untracked one.
fn input_gradients<K: Kernel3, const N: usize>(
    kernel: &K,
    grad: &Tensor,
    inputs: [&Tensor; N],
) -> candle_core::Result<[Option<Tensor>; N]> {
    fn typed<K: Kernel3, T: WithDType, const N: usize>(
        kernel: &K,
        (storage, layout): (&CpuStorage, &Layout),
        inputs: [&Tensor; N],
    ) -> candle_core::Result<[Option<Tensor>; N]> {
        let grad = op::contiguous::<T>(K::NAME, "grad", storage, layout)?;
        let mut out = std::array::from_fn(|_| None);
        for ((slot, input), g) in out.iter_mut().zip(inputs).zip(kernel.backward_values(grad)) {
            *slot = op::if_tracked(input, || op::tensor_like(g, input))?;
        }
        Ok(out)
    }
    let grad = grad.contiguous()?;
    op::with_cpu(K::NAME, [&grad], |[g]| {
        match op::float_dtype(K::NAME, &[g.0])? {
            Float::F32 => typed::<K, f32, N>(kernel, g, inputs),
            Float::F64 => typed::<K, f64, N>(kernel, g, inputs),
        }
    })
}

/// The sensed values of one state (module docs) → (B, 28), from the (K, 2B, 6) tensor `sensed`
/// whose blocks `blocks` hold the world hand position (columns 0 and 1), the lengths and the
/// velocities. `scale` holds l_opt (6) then v_max · l_opt (6), already rounded to the dtype as the
/// reference's constant tensor is.
pub(crate) fn sample(
    sensed: &Tensor,
    blocks: SensedBlocks,
    scale: [f64; 2 * MUSCLES],
) -> candle_core::Result<Tensor> {
    op::apply1(sensed, Sample { blocks, scale })
}

/// x (B, 34) from the delayed samples and the constant columns (module docs). `noisy` says
/// whether `base` holds noise in the sensed columns (added) or zeros (the values are copied, as
/// the reference concatenates them).
pub(crate) fn observe(
    vision_sample: &Tensor,
    proprio_sample: &Tensor,
    base: &Tensor,
    noisy: bool,
) -> candle_core::Result<Tensor> {
    op::apply3([vision_sample, proprio_sample, base], Observe { noisy })
}

struct Sample {
    blocks: SensedBlocks,
    scale: [f64; 2 * MUSCLES],
}

impl Sample {
    /// The (2B, 2) hand, (2B, 6) length and velocity slices of a (K, 2B, 6) block tensor.
    fn fields<'a, T>(&self, sensed: &'a [T], rows: usize) -> [&'a [T]; 3] {
        let block = |k: usize| &sensed[k * rows * W..(k + 1) * rows * W];
        [
            block(self.blocks.hand),
            block(self.blocks.length),
            block(self.blocks.velocity),
        ]
    }

    /// The scales in dtype `T`: (l_opt, v_max · l_opt), 6 each.
    fn scales<T: WithDType>(&self) -> ([T; MUSCLES], [T; MUSCLES]) {
        let s = |i: usize| T::from_f64(self.scale[i]);
        (
            std::array::from_fn(s),
            std::array::from_fn(|i| s(MUSCLES + i)),
        )
    }

    /// The (B, 28) samples from the block tensor's values (2B rows).
    fn forward_values<T: WithDType>(&self, sensed: &[T], rows: usize) -> Vec<T> {
        let batch = rows / 2;
        let [hand, length, velocity] = self.fields(sensed, rows);
        let (len_scale, vel_scale) = self.scales::<T>();
        let mut out = Vec::with_capacity(batch * SAMPLE_COLUMNS);
        for b in 0..batch {
            for arm_row in [b, batch + b] {
                out.extend_from_slice(&hand[W * arm_row..W * arm_row + 2]);
            }
            for arm_row in [b, batch + b] {
                let row = W * arm_row..W * (arm_row + 1);
                out.extend(
                    length[row.clone()]
                        .iter()
                        .zip(&len_scale)
                        .map(|(&l, &s)| l / s),
                );
                out.extend(velocity[row].iter().zip(&vel_scale).map(|(&v, &s)| v / s));
            }
        }
        out
    }

    /// ∂sensed (K, 2B, 6) from ∂sample (B, 28): nonzero only in the three blocks read.
    fn backward_values<T: WithDType>(&self, grad: &[T], blocks_total: usize) -> Vec<T> {
        let batch = grad.len() / SAMPLE_COLUMNS;
        let rows = 2 * batch;
        let (len_scale, vel_scale) = self.scales::<T>();
        let mut d = vec![T::zero(); blocks_total * rows * W];
        let at = |k: usize, row: usize| k * rows * W + row * W;
        for (b, g) in grad.chunks_exact(SAMPLE_COLUMNS).enumerate() {
            for (side, arm_row) in [b, batch + b].into_iter().enumerate() {
                let hand = at(self.blocks.hand, arm_row);
                d[hand..hand + 2].copy_from_slice(&g[2 * side..2 * side + 2]);
                let base = 4 + side * 2 * MUSCLES;
                let length = at(self.blocks.length, arm_row);
                for ((d, &gv), &s) in d[length..length + MUSCLES]
                    .iter_mut()
                    .zip(&g[base..base + MUSCLES])
                    .zip(&len_scale)
                {
                    *d = gv / s;
                }
                let velocity = at(self.blocks.velocity, arm_row);
                for ((d, &gv), &s) in d[velocity..velocity + MUSCLES]
                    .iter_mut()
                    .zip(&g[base + MUSCLES..base + 2 * MUSCLES])
                    .zip(&vel_scale)
                {
                    *d = gv / s;
                }
            }
        }
        d
    }
}

impl CpuOp1 for Sample {
    const NAME: &'static str = "sensory-sample";

    fn forward(
        &self,
        (storage, layout): (&CpuStorage, &Layout),
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        const OP: &str = Sample::NAME;
        let SensedBlocks {
            hand,
            length,
            velocity,
        } = self.blocks;
        let rows = match layout.dims() {
            &[k, n, w] if w == W && n > 0 && n % 2 == 0 && hand.max(length).max(velocity) < k => n,
            dims => {
                return Err(op::error(
                    OP,
                    format!(
                        "expected a (K, 2B, {W}) tensor with K > {} (blocks {:?}), got {dims:?}",
                        hand.max(length).max(velocity),
                        self.blocks
                    ),
                ))
            }
        };
        let out = match op::float_dtype(OP, &[storage])? {
            Float::F32 => f32::to_cpu_storage_owned(
                self.forward_values(op::contiguous::<f32>(OP, "sensed", storage, layout)?, rows),
            ),
            Float::F64 => f64::to_cpu_storage_owned(
                self.forward_values(op::contiguous::<f64>(OP, "sensed", storage, layout)?, rows),
            ),
        };
        Ok((out, Shape::from((rows / 2, SAMPLE_COLUMNS))))
    }

    fn backward(
        &self,
        input: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        const OP: &str = Sample::NAME;
        let blocks = input.dims()[0];
        let grad = grad.contiguous()?;
        op::with_cpu(OP, [&grad], |[(sg, lg)]| {
            op::if_tracked(input, || match op::float_dtype(OP, &[sg])? {
                Float::F32 => op::tensor_like(
                    self.backward_values(op::contiguous::<f32>(OP, "grad", sg, lg)?, blocks),
                    input,
                ),
                Float::F64 => op::tensor_like(
                    self.backward_values(op::contiguous::<f64>(OP, "grad", sg, lg)?, blocks),
                    input,
                ),
            })
        })
    }
}

struct Observe {
    noisy: bool,
}

impl Kernel3 for Observe {
    /// The delayed samples (B, 28) twice and base (B, 34) → x (B, 34).
    fn forward_values<T: WithDType>(&self, vision: &[T], proprio: &[T], base: &[T]) -> Vec<T> {
        let mut x = base.to_vec();
        for ((row, v), p) in x
            .chunks_exact_mut(X_COLUMNS)
            .zip(vision.chunks_exact(SAMPLE_COLUMNS))
            .zip(proprio.chunks_exact(SAMPLE_COLUMNS))
        {
            let sensed = &mut row[SENSED_START..SENSED_START + SAMPLE_COLUMNS];
            let sources = v[..4].iter().chain(&p[4..]);
            if self.noisy {
                for (xv, &s) in sensed.iter_mut().zip(sources) {
                    *xv += s;
                }
            } else {
                for (xv, &s) in sensed.iter_mut().zip(sources) {
                    *xv = s;
                }
            }
        }
        x
    }

    /// (∂vision sample, ∂proprio sample) from ∂x; the constant columns get none.
    fn backward_values<T: WithDType>(&self, grad: &[T]) -> Vec<Vec<T>> {
        let rows = grad.len() / X_COLUMNS;
        let mut d_vision = vec![T::zero(); rows * SAMPLE_COLUMNS];
        let mut d_proprio = vec![T::zero(); rows * SAMPLE_COLUMNS];
        for ((g, dv), dp) in grad
            .chunks_exact(X_COLUMNS)
            .zip(d_vision.chunks_exact_mut(SAMPLE_COLUMNS))
            .zip(d_proprio.chunks_exact_mut(SAMPLE_COLUMNS))
        {
            let sensed = &g[SENSED_START..SENSED_START + SAMPLE_COLUMNS];
            dv[..4].copy_from_slice(&sensed[..4]);
            dp[4..].copy_from_slice(&sensed[4..]);
        }
        vec![d_vision, d_proprio]
    }
}

impl CpuOp3 for Observe {
    const NAME: &'static str = "sensory-observe";

    fn forward(&self, inputs: Inputs3<'_>) -> candle_core::Result<(CpuStorage, Shape)> {
        const OP: &str = Observe::NAME;
        let [(_, l1), (_, l2), (_, l3)] = inputs;
        let (batch, cols) = l1.shape().dims2()?;
        if cols != SAMPLE_COLUMNS
            || l2.shape().dims2()? != (batch, SAMPLE_COLUMNS)
            || l3.shape().dims2()? != (batch, X_COLUMNS)
        {
            return Err(op::error(
                OP,
                format!(
                    "expected samples (B, {SAMPLE_COLUMNS}) and base (B, {X_COLUMNS}); got {:?}, {:?}, {:?}",
                    l1.dims(),
                    l2.dims(),
                    l3.dims()
                ),
            ));
        }
        let out = forward3(self, inputs)?;
        Ok((out, Shape::from((batch, X_COLUMNS))))
    }

    fn backward(&self, inputs: [&Tensor; 3], _res: &Tensor, grad: &Tensor) -> op::Gradients3 {
        let [vision, proprio, _base] = inputs;
        // The same sample may feed both inputs (vision and proprioception delays equal): candle
        // adds the two gradients into its slot.
        let [vision, proprio] = input_gradients(self, grad, [vision, proprio])?;
        Ok([vision, proprio, None])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    const B: usize = 3;

    fn values(t: &Tensor) -> Vec<f64> {
        t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
    }

    fn filled(rows: usize, cols: usize, phase: f64) -> Var {
        let v: Vec<f64> = (0..rows * cols)
            .map(|i| (i as f64 * 0.731 + phase).sin())
            .collect();
        Var::from_vec(v, (rows, cols), &Device::Cpu).unwrap()
    }

    fn scale() -> [f64; 2 * MUSCLES] {
        let mut s = [0.0; 2 * MUSCLES];
        for (i, v) in s.iter_mut().enumerate() {
            *v = 0.05 + 0.01 * i as f64;
        }
        s
    }

    /// The finite-difference step. Both ops are linear and the test losses quadratic, so central
    /// differences are exact at any step; a large one keeps the loss's rounding (~1e-14 of ~70)
    /// small against the difference.
    const STEP: f64 = 1e-3;

    /// Central differences of `loss` with respect to every entry of `var` against the analytic
    /// gradient `grad` (f64).
    fn check_gradient(var: &Var, grad: &Tensor, loss: &dyn Fn() -> f64) {
        let analytic = values(grad);
        let base = values(var.as_tensor());
        for i in 0..base.len() {
            let at = |d: f64| {
                let mut v = base.clone();
                v[i] += d;
                var.set(&Tensor::from_vec(v, var.dims(), &Device::Cpu).unwrap())
                    .unwrap();
                loss()
            };
            let numeric = (at(STEP) - at(-STEP)) / (2.0 * STEP);
            at(0.0);
            assert!(
                (numeric - analytic[i]).abs() < 1e-8 * (1.0 + numeric.abs()),
                "entry {i}: analytic {} vs numeric {numeric}",
                analytic[i]
            );
        }
    }

    /// The sample's layout written out by hand, read from blocks in an arbitrary order of a
    /// four-block tensor; its gradients against central differences, zero wherever it reads
    /// nothing (the unused block, the hand block's columns 2..6).
    #[test]
    fn sample_values_and_gradients() {
        let blocks = SensedBlocks {
            hand: 3,
            length: 0,
            velocity: 2,
        };
        let rows = 2 * B;
        let sensed = Var::from_vec(
            (0..4 * rows * W)
                .map(|i| (i as f64 * 0.731 + 0.1).sin())
                .collect::<Vec<f64>>(),
            (4, rows, W),
            &Device::Cpu,
        )
        .unwrap();
        let out = sample(&sensed, blocks, scale()).unwrap();
        let (all, o) = (values(&sensed), values(&out));
        let at = |k: usize, row: usize, col: usize| all[(k * rows + row) * W + col];
        let s = scale();
        for b in 0..B {
            let row = &o[b * SAMPLE_COLUMNS..(b + 1) * SAMPLE_COLUMNS];
            let mut want = vec![at(3, b, 0), at(3, b, 1), at(3, B + b, 0), at(3, B + b, 1)];
            for arm in [b, B + b] {
                want.extend((0..MUSCLES).map(|i| at(0, arm, i) / s[i]));
                want.extend((0..MUSCLES).map(|i| at(2, arm, i) / s[MUSCLES + i]));
            }
            assert_eq!(row, want.as_slice(), "trial {b}");
        }
        let weights = filled(B, SAMPLE_COLUMNS, 2.9);
        let loss_of = || {
            (sample(&sensed, blocks, scale()).unwrap().sqr().unwrap() * weights.as_tensor())
                .unwrap()
                .sum_all()
                .unwrap()
        };
        let grads = loss_of().backward().unwrap();
        let grad = grads.get(&sensed).unwrap();
        let g = values(grad);
        for row in 0..rows {
            for col in 0..W {
                assert_eq!(g[(rows + row) * W + col], 0.0, "unused block");
                if col >= 2 {
                    assert_eq!(g[(3 * rows + row) * W + col], 0.0, "hand column {col}");
                }
            }
        }
        check_gradient(&sensed, grad, &|| loss_of().to_scalar::<f64>().unwrap());
    }

    /// A block index outside the tensor is refused with the op's name.
    #[test]
    fn sample_refuses_a_block_outside_the_tensor() {
        let sensed = Tensor::zeros((3, 2 * B, W), candle_core::DType::F64, &Device::Cpu).unwrap();
        let blocks = SensedBlocks {
            hand: 3,
            length: 0,
            velocity: 1,
        };
        let err = sample(&sensed, blocks, scale()).unwrap_err().to_string();
        assert!(err.contains("sensory-sample"), "{err}");
    }

    /// x = base with the vision columns of one sample and the proprioceptive columns of another
    /// placed (added with noise, copied without); gradients against central differences.
    #[test]
    fn observe_values_and_gradients() {
        let (vision, proprio) = (
            filled(B, SAMPLE_COLUMNS, 0.3),
            filled(B, SAMPLE_COLUMNS, 1.9),
        );
        let base = filled(B, X_COLUMNS, 4.1);
        for noisy in [true, false] {
            let x = values(&observe(&vision, &proprio, &base, noisy).unwrap());
            let (v, p, c) = (values(&vision), values(&proprio), values(&base));
            for b in 0..B {
                for j in 0..X_COLUMNS {
                    let sensed = match j {
                        4..8 => Some(v[b * SAMPLE_COLUMNS + j - 4]),
                        8..32 => Some(p[b * SAMPLE_COLUMNS + j - 4]),
                        _ => None,
                    };
                    let want = match (sensed, noisy) {
                        (Some(s), true) => c[b * X_COLUMNS + j] + s,
                        (Some(s), false) => s,
                        (None, _) => c[b * X_COLUMNS + j],
                    };
                    assert_eq!(x[b * X_COLUMNS + j], want, "trial {b} column {j}");
                }
            }
        }
        let weights = filled(B, X_COLUMNS, 0.5);
        let loss_of = |x: Tensor| {
            (x.sqr().unwrap() * weights.as_tensor())
                .unwrap()
                .sum_all()
                .unwrap()
        };
        let grads = loss_of(observe(&vision, &proprio, base.as_tensor(), true).unwrap())
            .backward()
            .unwrap();
        assert!(
            grads.get(&base).is_none(),
            "the constant columns get no gradient"
        );
        let loss = || -> f64 {
            loss_of(observe(&vision, &proprio, base.as_tensor(), true).unwrap())
                .to_scalar::<f64>()
                .unwrap()
        };
        for var in [&vision, &proprio] {
            check_gradient(var, grads.get(var).unwrap(), &loss);
        }
    }
}
