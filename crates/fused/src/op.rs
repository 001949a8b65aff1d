//! What every fused CPU custom op of `plant` and `controllers` does around its arithmetic: read
//! its inputs' CPU storage (contiguous, of one float dtype), check them, and build the output and
//! gradient tensors. Every error names the op.
//!
//! A three-input op implements [`CpuOp3`] (inputs and gradients as arrays) and runs through
//! [`apply3`], a one-input op [`CpuOp1`] through [`apply1`]; the shape of a typical op with this helper (`T` is `f32` or `f64`):
//!
//! ```text
//! forward([(s1, l1), (s2, l2), ..]):  match float_dtype(OP, &[s1, s2])? {
//!                                         Float::F32 => typed::<f32>(contiguous(OP, "x", s1, l1)?, …),
//!                                         Float::F64 => typed::<f64>(…),
//!                                     }         (typed builds T::to_cpu_storage_owned(out))
//! backward([x, y, ..], res, grad):   with_cpu(OP, [&grad.contiguous()?, x], |[(sg, lg), (sx, lx)]| …)
//!                                     if_tracked(x, || tensor_like(dx, x))
//! ```

use candle_core::backend::BackendStorage;
use candle_core::{
    CpuStorage, CustomOp1, CustomOp3, Error, Layout, Result, Shape, Storage, Tensor, WithDType,
};

/// An error of op `op`: `"{op}: {message}"`, with a backtrace when `RUST_BACKTRACE` is set.
pub fn error(op: &str, message: impl std::fmt::Display) -> Error {
    Error::Msg(format!("{op}: {message}")).bt()
}

/// The float dtypes the fused ops run in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Float {
    /// f32 storage.
    F32,
    /// f64 storage.
    F64,
}

/// The dtype all of `storages` hold, f32 or f64.
///
/// # Errors
/// An error of `op` naming the dtypes when they differ or are not f32 or f64.
pub fn float_dtype(op: &str, storages: &[&CpuStorage]) -> Result<Float> {
    let all = |f: fn(&CpuStorage) -> bool| storages.iter().all(|s| f(s));
    if all(|s| matches!(s, CpuStorage::F32(_))) {
        Ok(Float::F32)
    } else if all(|s| matches!(s, CpuStorage::F64(_))) {
        Ok(Float::F64)
    } else {
        let dtypes: Vec<_> = storages.iter().map(|s| s.dtype()).collect();
        Err(error(
            op,
            format!("F32 or F64 inputs of one dtype required, got {dtypes:?}"),
        ))
    }
}

/// The values of the input `what` of `op`: the contiguous part of `storage` that `layout`
/// describes, as `T`.
///
/// # Errors
/// An error of `op` naming `what` for a strided layout or a storage of another dtype.
pub fn contiguous<'a, T: WithDType>(
    op: &str,
    what: &str,
    storage: &'a CpuStorage,
    layout: &Layout,
) -> Result<&'a [T]> {
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| error(op, format!("`{what}` must be contiguous")))?;
    let values = T::cpu_storage_as_slice(storage)
        .map_err(|_| error(op, format!("`{what}` is not {:?}", T::DTYPE)))?;
    Ok(&values[start..end])
}

/// `f` of the CPU storages and layouts of `tensors`, in order (a backward receives tensors, not
/// storages). The storages stay locked for reading while `f` runs.
///
/// # Errors
/// An error of `op` when a tensor is not on the CPU; `f`'s errors.
pub fn with_cpu<const N: usize, R>(
    op: &str,
    tensors: [&Tensor; N],
    f: impl FnOnce([(&CpuStorage, &Layout); N]) -> Result<R>,
) -> Result<R> {
    let guards = tensors.map(Tensor::storage_and_layout);
    let mut cpu = Vec::with_capacity(N);
    for (storage, layout) in &guards {
        match &**storage {
            Storage::Cpu(s) => cpu.push((s, *layout)),
            _ => return Err(error(op, "CPU tensors required")),
        }
    }
    let Ok(cpu) = cpu.try_into() else {
        unreachable!("one entry per tensor")
    };
    f(cpu)
}

/// A tensor of `values` (row-major) with the shape and device of `like`.
///
/// # Errors
/// candle's error when the number of values does not fit the shape.
pub fn tensor_like<T: WithDType>(values: Vec<T>, like: &Tensor) -> Result<Tensor> {
    Tensor::from_vec(values, like.shape(), like.device())
}

/// `gradient()` for an `input` the graph tracks, `None` (and no work) for one it does not.
///
/// # Errors
/// `gradient`'s errors.
pub fn if_tracked(
    input: &Tensor,
    gradient: impl FnOnce() -> Result<Tensor>,
) -> Result<Option<Tensor>> {
    input.track_op().then(gradient).transpose()
}

/// The storages and layouts of a three-input op's inputs, in order.
pub type Inputs3<'a> = [(&'a CpuStorage, &'a Layout); 3];

/// The gradients of a three-input op's inputs, in order (`None` for one without).
pub type Gradients3 = Result<[Option<Tensor>; 3]>;

/// A CPU custom op of three inputs, its storages and gradients as arrays in input order;
/// [`Op3`] makes it a candle `CustomOp3`.
pub trait CpuOp3: Send + Sync {
    /// The op's name, for candle and in errors.
    const NAME: &'static str;

    /// The output's storage and shape from the inputs' storages and layouts.
    ///
    /// # Errors
    /// The op's shape and dtype errors.
    fn forward(&self, inputs: Inputs3<'_>) -> Result<(CpuStorage, Shape)>;

    /// The gradients of `inputs` (`None` for one without) from the op's `result` and ∂result
    /// `grad`.
    ///
    /// # Errors
    /// The op's shape and dtype errors.
    fn backward(&self, inputs: [&Tensor; 3], result: &Tensor, grad: &Tensor) -> Gradients3;
}

/// A [`CpuOp3`] as candle's `CustomOp3`.
pub struct Op3<K>(pub K);

impl<K: CpuOp3> CustomOp3 for Op3<K> {
    fn name(&self) -> &'static str {
        K::NAME
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        self.0.forward([(s1, l1), (s2, l2), (s3, l3)])
    }

    fn bwd(
        &self,
        a: &Tensor,
        b: &Tensor,
        c: &Tensor,
        result: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let [ga, gb, gc] = self.0.backward([a, b, c], result, grad)?;
        Ok((ga, gb, gc))
    }
}

/// `op` of contiguous copies of `inputs` (no copy for an input that is contiguous already).
///
/// # Errors
/// The op's errors; candle's error off the CPU.
pub fn apply3<K: CpuOp3 + 'static>(inputs: [&Tensor; 3], op: K) -> Result<Tensor> {
    let [a, b, c] = inputs;
    a.contiguous()?
        .apply_op3(&b.contiguous()?, &c.contiguous()?, Op3(op))
}

/// A CPU custom op of one input; [`Op1`] makes it a candle `CustomOp1`.
pub trait CpuOp1: Send + Sync {
    /// The op's name, for candle and in errors.
    const NAME: &'static str;

    /// The output's storage and shape from the input's storage and layout.
    ///
    /// # Errors
    /// The op's shape and dtype errors.
    fn forward(&self, input: (&CpuStorage, &Layout)) -> Result<(CpuStorage, Shape)>;

    /// The input's gradient (`None` for none) from the op's `result` and ∂result `grad`.
    ///
    /// # Errors
    /// The op's shape and dtype errors.
    fn backward(&self, input: &Tensor, result: &Tensor, grad: &Tensor) -> Result<Option<Tensor>>;
}

/// A [`CpuOp1`] as candle's `CustomOp1`.
pub struct Op1<K>(pub K);

impl<K: CpuOp1> CustomOp1 for Op1<K> {
    fn name(&self) -> &'static str {
        K::NAME
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        self.0.forward((storage, layout))
    }

    fn bwd(&self, arg: &Tensor, result: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        self.0.backward(arg, result, grad)
    }
}

/// `op` of a contiguous copy of `input` (no copy when it is contiguous already).
///
/// # Errors
/// The op's errors; candle's error off the CPU.
pub fn apply1<K: CpuOp1 + 'static>(input: &Tensor, op: K) -> Result<Tensor> {
    input.contiguous()?.apply_op1(Op1(op))
}
