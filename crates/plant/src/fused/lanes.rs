//! A minimal numeric abstraction so one formula runs on one f64 or on [`LANES`] f64 at once.
//!
//! [`F64x4`] is four f64 lanes as a plain array whose operations are lane-wise loops; inlined into
//! a function compiled with AVX2 they become 256-bit vector instructions, elsewhere the compiler
//! uses two SSE2 halves. Every operation is the IEEE operation of each lane (no fused
//! multiply-add, no reassociation), so a formula gives bit-identical results on either type.
//! Branches are written as [`Num::select`] of both sides, as the composed reference's
//! `where_cond` does.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Lanes of [`F64x4`].
pub(crate) const LANES: usize = 4;

/// A number type: f64, or [`LANES`] f64 lanes.
pub(crate) trait Num:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Lane-wise truth values.
    type Mask: Copy;
    /// `x` in every lane.
    fn splat(x: f64) -> Self;
    /// `self < o` per lane.
    fn lt(self, o: Self) -> Self::Mask;
    /// `self > o` per lane.
    fn gt(self, o: Self) -> Self::Mask;
    /// `self >= o` per lane.
    fn ge(self, o: Self) -> Self::Mask;
    /// `a` where `m`, else `b`, per lane.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Num for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
}

/// Four f64 lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct F64x4(pub [f64; LANES]);

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F64x4 {
            type Output = Self;
            #[inline(always)]
            fn $method(self, o: Self) -> Self {
                let mut r = [0.0; LANES];
                for i in 0..LANES {
                    r[i] = self.0[i] $op o.0[i];
                }
                F64x4(r)
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl Neg for F64x4 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        F64x4(self.0.map(|x| -x))
    }
}

impl Num for F64x4 {
    type Mask = [bool; LANES];
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F64x4([x; LANES])
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self::Mask {
        std::array::from_fn(|i| self.0[i] < o.0[i])
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        std::array::from_fn(|i| self.0[i] > o.0[i])
    }
    #[inline(always)]
    fn ge(self, o: Self) -> Self::Mask {
        std::array::from_fn(|i| self.0[i] >= o.0[i])
    }
    #[inline(always)]
    fn select(m: Self::Mask, a: Self, b: Self) -> Self {
        F64x4(std::array::from_fn(|i| if m[i] { a.0[i] } else { b.0[i] }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fused::muscle::{element, BLOCKS};
    use crate::params::{L_CE_OPT_M, L_SE_M, MUSCLES, V_MAX_PER_L_CE_PER_S};
    use rand::{RngExt, SeedableRng};

    /// The Hill element on four lanes equals the scalar element bit for bit, values and
    /// derivatives, on inputs spanning every branch (slack, floor, stretch, a below and above
    /// q_crit, shortening and lengthening up to ±1.2 v_max).
    #[test]
    fn four_lanes_equal_four_scalars_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let m = rng.random_range(0..MUSCLES);
            let draw = |rng: &mut rand_chacha::ChaCha8Rng| {
                (
                    rng.random_range(0.001..1.0),
                    L_SE_M[m] + rng.random_range(-0.1..1.9) * L_CE_OPT_M[m],
                    rng.random_range(-1.2..1.2) * V_MAX_PER_L_CE_PER_S * L_CE_OPT_M[m],
                )
            };
            let x: [(f64, f64, f64); LANES] = std::array::from_fn(|_| draw(&mut rng));
            let v = element(
                m,
                F64x4(x.map(|x| x.0)),
                F64x4(x.map(|x| x.1)),
                F64x4(x.map(|x| x.2)),
            );
            for (i, &(a, l, vel)) in x.iter().enumerate() {
                let s = element(m, a, l, vel);
                for k in 0..BLOCKS {
                    assert_eq!(v.out[k].0[i].to_bits(), s.out[k].to_bits(), "out {k}");
                    for j in 0..3 {
                        assert_eq!(v.d[k][j].0[i].to_bits(), s.d[k][j].to_bits(), "d {k} {j}");
                    }
                }
            }
        }
    }
}
