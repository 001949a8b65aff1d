//! The fused fast path of the plant: CPU custom ops with hand-derived backwards for
//! [`crate::Implementation::Fused`], each beside the readable composed ops of the physics files it
//! is tested against. Every op's storage handling (contiguous inputs, f32/f64 dispatch, output
//! tensors) is the shared helper `fused::op` of the `fused` crate.
//!
//! From the bottom up (each file uses only those above it):
//! - `lanes`: one formula on one f64 or on four f64 lanes at once ([`lanes::F64x4`]);
//! - `muscle`: the Hill muscle's element (values and partial derivatives) and the muscle op behind
//!   [`crate::muscle::contraction`];
//! - `sensory`: the sensory input's sample and observe ops behind [`crate::Sensory`];
//! - `packed`: the (14, N, 6) packed state the step writes, its row layouts, and the fields as
//!   views of it;
//! - `arm_row`: one arm's step (activation, muscle, skeleton, geometry, hand), forward with its
//!   tape and reverse, in f64;
//! - `rows`: the loops over the rows of a batch (per-row passes, per-muscle passes four rows at a
//!   time) and their AVX2 builds;
//! - `step`: the custom op of the whole arm step behind [`crate::arm::step`] and
//!   [`crate::Bimanual::step`].

pub(crate) mod arm_row;
pub(crate) mod lanes;
pub(crate) mod muscle;
pub(crate) mod packed;
pub(crate) mod rows;
pub(crate) mod sensory;
pub(crate) mod step;
