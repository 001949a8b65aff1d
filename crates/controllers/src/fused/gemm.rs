//! Matrix products written straight into caller-owned buffers with the gemm kernel candle itself
//! uses (gemm 0.19): overwriting (dst ← A·B) or accumulating (dst ← dst + A·B), with operands
//! read through arbitrary row and column strides. candle's own matmul always allocates a zeroed
//! output and cannot accumulate; the fused GRU step (`gru.rs`) and the deferred weight
//! gradients (`deferred.rs`) need both.

use candle_core::{Layout, WithDType};
use gemm::Parallelism;

/// A read-only 2-D operand: `rows × cols` entries at `data[offset + i·row_stride + j·col_stride]`.
#[derive(Clone, Copy)]
pub(crate) struct Operand<'a, T> {
    pub data: &'a [T],
    pub offset: usize,
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a, T> Operand<'a, T> {
    /// A contiguous row-major `rows × cols` matrix.
    pub fn row_major(data: &'a [T], rows: usize, cols: usize) -> Self {
        Self {
            data,
            offset: 0,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The 2-D tensor `layout` describes over `data`, or `None` for another rank.
    pub fn from_layout(data: &'a [T], layout: &Layout) -> Option<Self> {
        match (layout.dims(), layout.stride()) {
            (&[rows, cols], &[row_stride, col_stride]) => Some(Self {
                data,
                offset: layout.start_offset(),
                rows,
                cols,
                row_stride,
                col_stride,
            }),
            _ => None,
        }
    }

    /// The transpose (a view: strides swapped).
    pub fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
            ..self
        }
    }

    /// Whether every entry lies inside `data`.
    fn in_bounds(&self) -> bool {
        if self.rows == 0 || self.cols == 0 {
            return true;
        }
        let last =
            self.offset + (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride;
        last < self.data.len()
    }
}

/// dst ← lhs · rhs (`accumulate = false`) or dst ← dst + lhs · rhs (`accumulate = true`), with
/// dst a `lhs.rows × rhs.cols` matrix at `dst[i·dst_row_stride + j·dst_col_stride]`.
/// Uses candle's thread count for the kernel's parallelism.
///
/// # Panics
/// Mismatched inner dimensions or an operand or destination reaching outside its slice (the
/// callers build them from candle layouts, so this is a bug check).
pub(crate) fn gemm_into<T: WithDType>(
    dst: &mut [T],
    dst_row_stride: usize,
    dst_col_stride: usize,
    accumulate: bool,
    lhs: Operand<'_, T>,
    rhs: Operand<'_, T>,
) {
    let (m, k, n) = (lhs.rows, lhs.cols, rhs.cols);
    assert_eq!(
        rhs.rows, k,
        "gemm_into: inner dimensions {k} and {}",
        rhs.rows
    );
    let dst_view = Operand {
        data: &*dst,
        offset: 0,
        rows: m,
        cols: n,
        row_stride: dst_row_stride,
        col_stride: dst_col_stride,
    };
    assert!(
        dst_view.in_bounds() && lhs.in_bounds() && rhs.in_bounds(),
        "gemm_into: an operand reaches outside its buffer"
    );
    if m == 0 || n == 0 {
        return;
    }
    let parallelism = match candle_core::utils::get_num_threads() {
        t if t > 1 => Parallelism::Rayon(t),
        _ => Parallelism::None,
    };
    // SAFETY: every index the kernel touches, offset + i·row_stride + j·col_stride for i, j
    // inside each matrix's shape, lies inside its slice (asserted above); dst is borrowed
    // mutably and so cannot alias the operands.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            dst_col_stride as isize,
            dst_row_stride as isize,
            accumulate,
            lhs.data.as_ptr().add(lhs.offset),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr().add(rhs.offset),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            T::from_f64(1.0),
            T::from_f64(1.0),
            false,
            false,
            false,
            parallelism,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Overwrite and accumulate, plain and transposed operands, row- and column-major
    /// destinations, against a triple loop.
    #[test]
    fn products_match_a_triple_loop() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.91).cos()).collect();
        let at: Vec<f64> = (0..k * m).map(|i| a[(i % m) * k + i / m]).collect(); // (k, m)
        let want = |i: usize, j: usize| (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum::<f64>();
        for column_major in [false, true] {
            for transposed_lhs in [false, true] {
                let (rs, cs) = if column_major { (1, m) } else { (n, 1) };
                let lhs = if transposed_lhs {
                    Operand::row_major(&at, k, m).t()
                } else {
                    Operand::row_major(&a, m, k)
                };
                let rhs = Operand::row_major(&b, k, n);
                let mut dst = vec![0.5f64; m * n];
                gemm_into(&mut dst, rs, cs, false, lhs, rhs);
                gemm_into(&mut dst, rs, cs, true, lhs, rhs);
                for i in 0..m {
                    for j in 0..n {
                        let got = dst[i * rs + j * cs];
                        assert!((got - 2.0 * want(i, j)).abs() < 1e-12, "{i} {j}");
                    }
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "outside its buffer")]
    fn an_operand_outside_its_buffer_is_refused() {
        let a = vec![1.0f32; 6];
        let mut dst = vec![0.0f32; 4];
        let lhs = Operand::row_major(&a, 2, 3);
        let rhs = Operand::row_major(&a, 3, 2);
        gemm_into(&mut dst, 3, 1, false, lhs, rhs); // dst rows 3 apart: needs 5 entries
    }
}
