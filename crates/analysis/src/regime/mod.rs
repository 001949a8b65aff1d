//! The energy regime (docs/regime.md): where a controller's evaluated energy ends up under each
//! initialisation, and what the plant allows open-loop at a given energy.
//!
//! - [`open_loop`]: constant zero-torque posture commands scaled to an energy E, held through the
//!   evaluation's hold set, and the table of their hold variance and drift per E and k.

mod error;
pub mod open_loop;

pub use error::RegimeError;
pub use open_loop::{open_loop_table, OpenLoopRow};
